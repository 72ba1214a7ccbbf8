//! Per-frame parameters of the city passes (std430 `CityFrame`), derived from a camera
//! and the city's bounds identically for the GPU and its CPU reference.

use glam::{Mat4, Vec3};

use crate::camera::Camera;

use super::geometry::CityGeometry;

/// What one city view draws.
#[derive(Clone, Copy, Debug)]
pub struct CityView {
    pub camera: Camera,
    /// Canonical angle θc in radians.
    pub canonical_angle: f32,
    /// Shear + footprint occlusion test (`false`: the plain view, one ordinary pass).
    pub canonical: bool,
    /// Unit direction towards the light.
    pub light_dir: Vec3,
    pub ambient: f32,
    /// The near and far planes of the depth buffer (standard Z, [0, 1]); None: chosen from
    /// the city's bounds. A host engine that composites against the view's depth sets its own.
    pub planes: Option<(f32, f32)>,
}

impl CityView {
    pub fn new(camera: Camera, canonical: bool) -> Self {
        Self {
            camera,
            canonical_angle: super::shear::DEFAULT_CANONICAL_ANGLE,
            canonical,
            light_dir: Vec3::new(0.35, 0.85, 0.4).normalize(),
            ambient: 0.3,
            planes: None,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let a = self.canonical_angle;
        if !(a.is_finite() && (0.0..std::f32::consts::FRAC_PI_2).contains(&a)) {
            return Err(format!("canonical angle {a} rad must lie in [0, π/2)"));
        }
        if !self.light_dir.is_finite() || self.light_dir.length() < 1e-6 {
            return Err("light direction must be a finite non-zero vector".into());
        }
        if !(0.0..=1.0).contains(&self.ambient) {
            return Err(format!("ambient {} must lie in [0, 1]", self.ambient));
        }
        if let Some((n, f)) = self.planes
            && !(n.is_finite() && f.is_finite() && n > 0.0 && f > n)
        {
            return Err(format!("depth planes {n}..{f}: need 0 < near < far, both finite"));
        }
        Ok(())
    }
}

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuFrame {
    pub view_proj: [f32; 16],
    pub eye: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    pub forward: [f32; 4],
    pub light: [f32; 4],
    pub flags: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuFrame>() == 160);

/// Clip planes and the footprint depth range for a view of `geo`.
pub struct FrameSetup {
    pub view_proj: Mat4,
    pub near: f32,
    pub far: f32,
    /// 1 / (the largest footprint distance the view can meet).
    pub inv_depth_range: f32,
    pub gpu: GpuFrame,
}

pub fn setup(geo: &CityGeometry, view: &CityView) -> Result<FrameSetup, String> {
    view.validate()?;
    let cam = &view.camera;
    let (lo, hi) = geo.bounds();
    // A sheared building leans by less than its height (|s| < 1), so growing the box by
    // its height in x and z bounds every transformed vertex.
    let grow = (hi.y - lo.y).max(0.0);
    let (lo, hi) = (lo - Vec3::new(grow, 0.0, grow), hi + Vec3::new(grow, 0.0, grow));
    let mut far = 0.0f32;
    let mut horizontal = 0.0f32;
    for k in 0..8 {
        let c = Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        far = far.max((c - cam.eye).length());
        horizontal = horizontal.max(glam::Vec2::new(c.x - cam.eye.x, c.z - cam.eye.z).length());
    }
    let (near, far) = view.planes.unwrap_or_else(|| {
        let far = far * 1.01 + 1.0;
        ((far * 1e-4).max(0.05).min(far * 0.5), far)
    });
    let inv_depth_range = 1.0 / (horizontal * 1.01 + 1.0);
    let view_proj = cam.view_proj(near, far).map_err(|e| e.to_string())?;
    let t = (cam.fovy * 0.5).tan();
    let l = view.light_dir.normalize();
    let gpu = GpuFrame {
        view_proj: view_proj.to_cols_array(),
        eye: cam.eye.extend(view.canonical_angle).into(),
        right: cam.right.extend(t * cam.aspect()).into(),
        up: cam.up.extend(t).into(),
        forward: cam.forward.extend(inv_depth_range).into(),
        light: l.extend(view.ambient).into(),
        flags: [view.canonical as u32, view.canonical as u32, cam.width, cam.height],
    };
    Ok(FrameSetup {
        view_proj,
        near,
        far,
        inv_depth_range,
        gpu,
    })
}
