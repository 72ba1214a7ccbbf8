//! Attribute encodings of the plain (uncompressed) attribute arrays: 24-bit sRGB color
//! and 32-bit octahedral normals (16 bits per coordinate, ≈ lossless). The compressed
//! encodings (palettes, quantization) build on these.

use glam::{Vec2, Vec3};

use crate::image_io::{encode_srgb8, srgb_to_linear};

/// Packs linear RGB as sRGB8: r | g << 8 | b << 16 | 0xff << 24.
pub fn pack_color(c: Vec3) -> u32 {
    encode_srgb8(c.x) as u32 | (encode_srgb8(c.y) as u32) << 8 | (encode_srgb8(c.z) as u32) << 16 | 0xff << 24
}

/// Unpacks to linear RGB.
pub fn unpack_color(v: u32) -> Vec3 {
    let ch = |s: u32| srgb_to_linear(((v >> s) & 0xff) as f32 / 255.0);
    Vec3::new(ch(0), ch(8), ch(16))
}

/// The sRGB8 bytes of a packed color.
pub fn color_bytes(v: u32) -> [u8; 3] {
    [v as u8, (v >> 8) as u8, (v >> 16) as u8]
}

/// Octahedral mapping of a unit vector to [-1, 1]² (Meyer et al. 2010).
pub fn oct_encode(n: Vec3) -> Vec2 {
    let n = n / (n.x.abs() + n.y.abs() + n.z.abs()).max(1e-30);
    if n.z >= 0.0 {
        Vec2::new(n.x, n.y)
    } else {
        let s = |v: f32| if v >= 0.0 { 1.0 } else { -1.0 };
        Vec2::new((1.0 - n.y.abs()) * s(n.x), (1.0 - n.x.abs()) * s(n.y))
    }
}

pub fn oct_decode(e: Vec2) -> Vec3 {
    let mut n = Vec3::new(e.x, e.y, 1.0 - e.x.abs() - e.y.abs());
    if n.z < 0.0 {
        let s = |v: f32| if v >= 0.0 { 1.0 } else { -1.0 };
        n.x = (1.0 - e.y.abs()) * s(e.x);
        n.y = (1.0 - e.x.abs()) * s(e.y);
    }
    n.normalize_or(Vec3::Y)
}

/// Packs a unit normal as two 16-bit snorm octahedral coordinates (x low, y high).
pub fn pack_normal(n: Vec3) -> u32 {
    let e = oct_encode(if n.is_finite() { n } else { Vec3::Y });
    let q = |v: f32| ((v.clamp(-1.0, 1.0) * 32767.0).round() as i32 as i16) as u16 as u32;
    q(e.x) | q(e.y) << 16
}

pub fn unpack_normal(v: u32) -> Vec3 {
    let d = |b: u32| ((b as u16 as i16) as f32 / 32767.0).max(-1.0);
    oct_decode(Vec2::new(d(v & 0xffff), d(v >> 16)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_round_trip_within_a_hundredth_of_a_degree() {
        let mut worst = 0.0f32;
        for i in 0..2000 {
            let t = i as f32 * 0.618_034;
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
            let r = (1.0 - z * z).sqrt();
            let n = Vec3::new(
                r * (t * std::f32::consts::TAU).cos(),
                r * (t * std::f32::consts::TAU).sin(),
                z,
            );
            let back = unpack_normal(pack_normal(n));
            // 2·asin(|a − b| / 2) in f64: acos of a dot product near 1 cannot resolve 0.01°.
            let d = (n.as_dvec3().normalize() - back.as_dvec3()).length();
            worst = worst.max((2.0 * (d / 2.0).asin()).to_degrees() as f32);
        }
        assert!(worst < 0.01, "worst {worst}°");
        assert!((unpack_normal(pack_normal(-Vec3::Z)) + Vec3::Z).length() < 1e-4);
    }

    #[test]
    fn colors_round_trip_exactly_in_srgb8() {
        for v in [0u32, 0xff00_0000, 0xff12_3456, 0xffff_ffff, 0xff80_40c0] {
            assert_eq!(pack_color(unpack_color(v)), v | 0xff00_0000);
        }
    }
}
