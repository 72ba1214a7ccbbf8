//! The ray caster's output resolved for a host engine's images: tightly packed color in the
//! image's byte order, and depth in the host's convention (standard or reversed Z, finite or
//! infinite far plane, Vulkan's [0, 1] clip range), so the host can composite its own
//! rasterized geometry against it. CPU reference of glsl/dag/resolve.comp.

use crate::camera::Camera;

/// How a view-space distance d > 0 (world units, along the camera's forward axis) becomes
/// a depth value: depth = p32 / d − p22, the projection's third row over w = d (z_view =
/// −d; p22 and p32 are the matrix entries). Any perspective projection of Vulkan's clip
/// space has this form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthConvention {
    pub p22: f32,
    pub p32: f32,
    /// Reversed Z: near is 1, far (and misses) 0.
    pub reversed: bool,
}

impl DepthConvention {
    /// Standard (near → 0, far → 1) or reversed (near → 1, far → 0) Z between `near` and
    /// `far` (f32::INFINITY: an infinite far plane).
    pub fn new(near: f32, far: f32, reversed: bool) -> Result<Self, String> {
        if !(near.is_finite() && near > 0.0) {
            return Err(format!("depth: near {near} must be finite and > 0"));
        }
        if far.is_nan() || far <= near {
            return Err(format!("depth: far {far} must exceed near {near}"));
        }
        let (p22, p32) = match (reversed, far.is_finite()) {
            (false, true) => (far / (near - far), near * far / (near - far)),
            (true, true) => (near / (far - near), near * far / (far - near)),
            (false, false) => (-1.0, -near),
            (true, false) => (0.0, near),
        };
        Ok(Self { p22, p32, reversed })
    }

    /// The convention of a host's projection matrix (column-major, Vulkan clip space, the
    /// view looking down −Z): its entries (2, 2) and (2, 3), i.e. column 2 and 3 of row 2.
    /// Reversed Z is p32 > 0 (the near plane maps above the far one).
    pub fn from_projection(m: &glam::Mat4) -> Result<Self, String> {
        let (p22, p32) = (m.z_axis.z, m.w_axis.z);
        if !(p22.is_finite() && p32.is_finite()) || p32 == 0.0 {
            return Err(format!(
                "projection: depth terms ({p22}, {p32}) are not a perspective's (finite, p32 ≠ 0)"
            ));
        }
        Ok(Self {
            p22,
            p32,
            reversed: p32 > 0.0,
        })
    }

    /// The value of the far plane, given to rays that hit nothing.
    pub fn far_value(&self) -> f32 {
        if self.reversed { 0.0 } else { 1.0 }
    }

    /// The depth of view distance `d` (world units), clamped to [0, 1].
    pub fn depth(&self, d: f32) -> f32 {
        (self.p32 / d - self.p22).clamp(0.0, 1.0)
    }
}

/// The shader's per-frame constants.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ResolvePush {
    pub width: u32,
    pub height: u32,
    pub bgra: u32,
    pub far_value: f32,
    pub sx_scale: f32,
    pub sy_scale: f32,
    pub grid_scale: f32,
    pub p22: f32,
    pub p32: f32,
    pub pad0: u32,
    pub pad1: u32,
    pub pad2: u32,
}
crate::push_constants!(ResolvePush {
    width,
    height,
    bgra,
    far_value,
    sx_scale,
    sy_scale,
    grid_scale,
    p22,
    p32,
    pad0,
    pad1,
    pad2
});

impl ResolvePush {
    pub fn new(cam: &Camera, grid_scale: f32, depth: &DepthConvention, bgra: bool) -> Self {
        let t = (cam.fovy * 0.5).tan();
        Self {
            width: cam.width,
            height: cam.height,
            bgra: bgra as u32,
            far_value: depth.far_value(),
            sx_scale: t * cam.aspect(),
            sy_scale: t,
            grid_scale,
            p22: depth.p22,
            p32: depth.p32,
            pad0: 0,
            pad1: 0,
            pad2: 0,
        }
    }
}

/// Packed RGBA8 (red in the low byte) → BGRA8 byte order.
pub fn to_bgra(c: u32) -> u32 {
    (c & 0xFF00_FF00) | ((c & 0xFF) << 16) | ((c >> 16) & 0xFF)
}

/// Resolves the ray caster's output words (8 per pixel) as the shader does.
pub fn reference(words: &[u32], p: &ResolvePush) -> (Vec<u32>, Vec<f32>) {
    let n = p.width as usize * p.height as usize;
    let mut color = Vec::with_capacity(n);
    let mut depth = Vec::with_capacity(n);
    for (i, px) in words.chunks_exact(8).take(n).enumerate() {
        let (x, y) = ((i % p.width as usize) as u32, (i / p.width as usize) as u32);
        color.push(if p.bgra != 0 { to_bgra(px[0]) } else { px[0] });
        if px[4] == u32::MAX {
            depth.push(p.far_value);
            continue;
        }
        let t = f32::from_bits(px[7]);
        let sx = (2.0 * (x as f32 + 0.5) / p.width as f32 - 1.0) * p.sx_scale;
        let sy = (1.0 - 2.0 * (y as f32 + 0.5) / p.height as f32) * p.sy_scale;
        let len = (1.0 + sx * sx + sy * sy).sqrt();
        let d = t / len / p.grid_scale;
        depth.push((p.p32 / d - p.p22).clamp(0.0, 1.0));
    }
    (color, depth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_map_near_and_far_to_their_ends() {
        for reversed in [false, true] {
            for far in [50.0f32, f32::INFINITY] {
                let c = DepthConvention::new(0.5, far, reversed).unwrap();
                let (near_v, far_v) = if reversed { (1.0, 0.0) } else { (0.0, 1.0) };
                assert!((c.depth(0.5) - near_v).abs() < 1e-6, "{c:?}");
                let at_far = if far.is_finite() { c.depth(far) } else { c.depth(1e30) };
                assert!((at_far - far_v).abs() < 1e-5, "{c:?}: {at_far}");
                // Monotone between: nearer is smaller in standard Z, larger in reversed.
                let (a, b) = (c.depth(1.0), c.depth(10.0));
                assert!(if reversed { a > b } else { a < b }, "{c:?}");
                assert_eq!(c.far_value(), far_v);
            }
        }
        assert!(DepthConvention::new(0.0, 10.0, false).is_err());
        assert!(DepthConvention::new(1.0, 1.0, false).is_err());
        assert!(DepthConvention::new(f32::NAN, 10.0, true).is_err());
        assert!(DepthConvention::new(1.0, f32::NAN, true).is_err());
    }

    #[test]
    fn the_standard_convention_is_a_vulkan_perspective_matrix() {
        // glam's right-handed [0, 1] perspective: z_ndc = (P22 z + P32) / −z for z = −d.
        let (near, far) = (0.25f32, 80.0f32);
        let m = glam::Mat4::perspective_rh(1.0, 1.5, near, far);
        let c = DepthConvention::new(near, far, false).unwrap();
        for d in [0.3f32, 1.0, 7.5, 79.0] {
            let clip = m * glam::Vec4::new(0.0, 0.0, -d, 1.0);
            assert!((clip.z / clip.w - c.depth(d)).abs() < 1e-5, "d {d}");
        }
        let r = glam::Mat4::perspective_infinite_reverse_rh(1.0, 1.5, near);
        let c = DepthConvention::new(near, f32::INFINITY, true).unwrap();
        for d in [0.3f32, 1.0, 7.5, 1e4] {
            let clip = r * glam::Vec4::new(0.0, 0.0, -d, 1.0);
            assert!((clip.z / clip.w - c.depth(d)).abs() < 1e-6, "d {d}");
        }
    }

    #[test]
    fn bgra_swaps_red_and_blue() {
        assert_eq!(to_bgra(0x4433_2211), 0x4411_2233);
    }
}
