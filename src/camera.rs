//! The pinhole camera shared by every CPU reference and GPU pass (DESIGN.md §2).
//!
//! Pixel (i, j), j = 0 at the top, has the direction
//! `normalize(F + ((2(i+0.5)/W − 1)·tan(fovy/2)·W/H)·R + ((1 − 2(j+0.5)/H)·tan(fovy/2))·U)`
//! with `R = normalize(F × U_world)`, `U = R × F`. [`Camera::view_proj`] is the matching
//! Vulkan clip transform (NDC y down, depth in [0, 1]), so a raster pass and a ray caster
//! see the same pixel through the same ray.

use glam::{Mat4, Vec3, Vec4};

/// A view of the box [lo, hi] for commands run without --eye/--target, as viewers frame a
/// scene: the target is the box's center and the eye looks at it from above one corner
/// (direction (1, 0.6, 1)), far enough that the box's bounding sphere fits the narrower of
/// the vertical and horizontal fields of view. Returns (eye, target).
pub fn frame_bounds(lo: Vec3, hi: Vec3, fovy_deg: f32, width: u32, height: u32) -> (Vec3, Vec3) {
    let center = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-3);
    let half_y = (fovy_deg.to_radians() * 0.5).clamp(1e-3, 1.5);
    let half_x = (half_y.tan() * width as f32 / height.max(1) as f32).atan();
    let dist = radius / half_y.min(half_x).sin();
    (center + Vec3::new(1.0, 0.6, 1.0).normalize() * dist, center)
}

/// Largest camera coordinate magnitude: squares stay far below f32::MAX (3.4e38).
pub const MAX_COORDINATE: f32 = 1e18;

/// Errors of camera parameters.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("camera {0} is not finite")]
    NotFinite(&'static str),
    #[error("camera eye and target coincide")]
    ZeroForward,
    #[error("camera {0} has a coordinate of magnitude {1:e}, over the 1e18 that f32 arithmetic can square")]
    TooLarge(&'static str, f32),
    #[error("camera forward is parallel to the world up vector")]
    ParallelUp,
    #[error("fovy {0}° must lie in (0, 180)")]
    Fovy(f32),
    #[error("image size {0}x{1} must be at least 1x1 and at most 16384x16384")]
    Size(u32, u32),
    #[error("near {0} / far {1} must satisfy 0 < near < far")]
    Clip(f32, f32),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    /// Unit forward F.
    pub forward: Vec3,
    /// Unit right R.
    pub right: Vec3,
    /// Unit up U = R × F.
    pub up: Vec3,
    /// Vertical field of view in radians.
    pub fovy: f32,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `world_up` (usually +Y) and `fovy_deg`.
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        world_up: Vec3,
        fovy_deg: f32,
        width: u32,
        height: u32,
    ) -> Result<Self, CameraError> {
        for (v, what) in [(eye, "eye"), (target, "target"), (world_up, "up")] {
            if !v.is_finite() {
                return Err(CameraError::NotFinite(what));
            }
        }
        if !(fovy_deg > 0.0 && fovy_deg < 180.0) {
            return Err(CameraError::Fovy(fovy_deg));
        }
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(CameraError::Size(width, height));
        }
        let f = target - eye;
        // |f|² must stay finite for normalize: with |v| ≤ 1e18, |f|² ≤ 1.2e37 < f32::MAX,
        // and every product of the projection stays finite too.
        for (v, what) in [(eye, "eye"), (target, "target")] {
            if v.abs().max_element() > MAX_COORDINATE {
                return Err(CameraError::TooLarge(what, v.abs().max_element()));
            }
        }
        if f.length_squared() <= f32::MIN_POSITIVE {
            return Err(CameraError::ZeroForward);
        }
        let forward = f.normalize();
        let r = forward.cross(world_up);
        if r.length() < 1e-6 * world_up.length().max(1e-30) {
            return Err(CameraError::ParallelUp);
        }
        let right = r.normalize();
        Ok(Self {
            eye,
            forward,
            right,
            up: right.cross(forward),
            fovy: fovy_deg.to_radians(),
            width,
            height,
        })
    }

    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }

    /// The unit direction through the center of pixel (i, j), j = 0 at the top.
    pub fn ray_dir(&self, i: u32, j: u32) -> Vec3 {
        self.ray_dir_at(i as f32 + 0.5, j as f32 + 0.5)
    }

    /// The unit direction through the continuous image point (x, y) in pixels.
    pub fn ray_dir_at(&self, x: f32, y: f32) -> Vec3 {
        let t = (self.fovy * 0.5).tan();
        let sx = (2.0 * x / self.width as f32 - 1.0) * t * self.aspect();
        let sy = (1.0 - 2.0 * y / self.height as f32) * t;
        (self.forward + sx * self.right + sy * self.up).normalize()
    }

    /// World → camera: rows R, U, F (x right, y up, z forward = view depth).
    pub fn view(&self) -> Mat4 {
        let (r, u, f, e) = (self.right, self.up, self.forward, self.eye);
        Mat4::from_cols(
            Vec4::new(r.x, u.x, f.x, 0.0),
            Vec4::new(r.y, u.y, f.y, 0.0),
            Vec4::new(r.z, u.z, f.z, 0.0),
            Vec4::new(-r.dot(e), -u.dot(e), -f.dot(e), 1.0),
        )
    }

    /// Camera → Vulkan clip space: w = view depth, NDC y down (row j = 0 on top),
    /// depth z/w = far·(d − near) / ((far − near)·d) ∈ [0, 1].
    pub fn proj(&self, near: f32, far: f32) -> Result<Mat4, CameraError> {
        if !(near > 0.0 && far > near && far.is_finite()) {
            return Err(CameraError::Clip(near, far));
        }
        let t = (self.fovy * 0.5).tan();
        let a = far / (far - near);
        Ok(Mat4::from_cols(
            Vec4::new(1.0 / (t * self.aspect()), 0.0, 0.0, 0.0),
            Vec4::new(0.0, -1.0 / t, 0.0, 0.0),
            Vec4::new(0.0, 0.0, a, 1.0),
            Vec4::new(0.0, 0.0, -a * near, 0.0),
        ))
    }

    pub fn view_proj(&self, near: f32, far: f32) -> Result<Mat4, CameraError> {
        Ok(self.proj(near, far)? * self.view())
    }
}

/// Parses "x,y,z" (CLI vectors).
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<_> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("`{s}`: expected three comma-separated numbers x,y,z"));
    }
    let mut v = [0f32; 3];
    for (o, p) in v.iter_mut().zip(&parts) {
        *o = p.parse().map_err(|_| format!("`{s}`: `{p}` is not a number"))?;
        if !o.is_finite() {
            return Err(format!("`{s}`: `{p}` is not finite"));
        }
    }
    Ok(Vec3::from(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::look_at(
            Vec3::new(1.0, 2.0, 5.0),
            Vec3::new(0.0, 0.5, 0.0),
            Vec3::Y,
            50.0,
            64,
            48,
        )
        .unwrap()
    }

    #[test]
    fn framing_sees_the_whole_box() {
        let (lo, hi) = (Vec3::new(-3.0, 0.0, -1.0), Vec3::new(5.0, 2.0, 7.0));
        for (w, h) in [(64, 48), (48, 96)] {
            let (eye, target) = frame_bounds(lo, hi, 50.0, w, h);
            let c = Camera::look_at(eye, target, Vec3::Y, 50.0, w, h).unwrap();
            let m = c.view_proj(0.01, 1000.0).unwrap();
            for k in 0..8 {
                let p = Vec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                );
                let clip = m * p.extend(1.0);
                let ndc = clip.truncate() / clip.w;
                assert!(
                    clip.w > 0.0 && ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0,
                    "{w}x{h} corner {k}: {ndc}"
                );
            }
        }
    }

    /// `--eye -1e30,5,5` overflows |target − eye|²: reported as such, not as a forward
    /// parallel to the up vector.
    #[test]
    fn huge_coordinates_are_named_overflows() {
        let e = Camera::look_at(Vec3::new(-1e30, 5.0, 5.0), Vec3::ZERO, Vec3::Y, 50.0, 8, 8).unwrap_err();
        assert_eq!(e, CameraError::TooLarge("eye", 1e30));
        assert!(e.to_string().contains("magnitude 1e30"), "{e}");
        let e = Camera::look_at(Vec3::ZERO, Vec3::new(0.0, 0.0, 3e18), Vec3::Y, 50.0, 8, 8).unwrap_err();
        assert!(matches!(e, CameraError::TooLarge("target", _)), "{e}");
        assert!(Camera::look_at(Vec3::new(1e17, 5.0, 5.0), Vec3::ZERO, Vec3::Y, 50.0, 8, 8).is_ok());
    }

    #[test]
    fn basis_is_orthonormal_and_right_handed() {
        let c = cam();
        assert!((c.right.cross(c.forward) - c.up).length() < 1e-6);
        assert!(c.right.dot(c.forward).abs() < 1e-6 && c.up.dot(c.forward).abs() < 1e-6);
        assert!(c.up.y > 0.0);
    }

    #[test]
    fn projection_maps_pixel_rays_to_pixel_centers() {
        let c = cam();
        let m = c.view_proj(0.1, 100.0).unwrap();
        for &(i, j) in &[(0, 0), (63, 0), (10, 47), (32, 24)] {
            let p = c.eye + c.ray_dir(i, j) * 7.0;
            let clip = m * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            let x = (ndc.x + 1.0) * 0.5 * c.width as f32;
            let y = (ndc.y + 1.0) * 0.5 * c.height as f32;
            assert!((x - (i as f32 + 0.5)).abs() < 1e-3, "x {x} for pixel {i}");
            assert!((y - (j as f32 + 0.5)).abs() < 1e-3, "y {y} for pixel {j}");
            assert!(ndc.z > 0.0 && ndc.z < 1.0);
        }
        // Depth bounds: near → 0, far → 1.
        let pn = m * (c.eye + c.forward * 0.1).extend(1.0);
        let pf = m * (c.eye + c.forward * 100.0).extend(1.0);
        // (f32 cancellation: d = f·p − f·e with |e| ≈ 5.5 costs ~1e-6 absolute in d.)
        assert!((pn.z / pn.w).abs() < 1e-4 && (pf.z / pf.w - 1.0).abs() < 1e-5);
    }

    #[test]
    fn bad_parameters_are_errors() {
        let e = Vec3::ZERO;
        assert_eq!(
            Camera::look_at(e, e, Vec3::Y, 45.0, 8, 8),
            Err(CameraError::ZeroForward)
        );
        assert_eq!(
            Camera::look_at(e, Vec3::Y, Vec3::Y, 45.0, 8, 8),
            Err(CameraError::ParallelUp)
        );
        assert_eq!(
            Camera::look_at(e, Vec3::X, Vec3::Y, 180.0, 8, 8),
            Err(CameraError::Fovy(180.0))
        );
        assert!(Camera::look_at(e, Vec3::X, Vec3::Y, f32::NAN, 8, 8).is_err());
        assert!(Camera::look_at(Vec3::splat(f32::NAN), Vec3::X, Vec3::Y, 45.0, 8, 8).is_err());
        assert_eq!(
            Camera::look_at(e, Vec3::X, Vec3::Y, 45.0, 0, 8),
            Err(CameraError::Size(0, 8))
        );
        assert!(cam().proj(0.0, 1.0).is_err() && cam().proj(2.0, 1.0).is_err());
        assert!(parse_vec3("1,2").is_err() && parse_vec3("1,x,2").is_err() && parse_vec3("1,inf,2").is_err());
        assert_eq!(parse_vec3(" 1, 2.5,-3").unwrap(), Vec3::new(1.0, 2.5, -3.0));
    }
}
