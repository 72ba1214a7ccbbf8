//! Per-frame parameters shared by the light-shaft compute passes and their CPU twins:
//! the camera, the light's orthographic view, clip planes, medium and shading constants.

use glam::Vec3;

use super::error::ShaftsError;
use super::scatter::Medium;
use super::shadow_map::LightView;
use crate::camera::Camera;

/// The default σt of a scene with bounds [lo, hi]: 0.75 / diagonal (`bench shafts`' rule).
pub fn default_sigma_t(lo: Vec3, hi: Vec3) -> f32 {
    0.75 / (hi - lo).length().max(1e-6)
}

/// Everything one light-shaft frame needs besides the scene and the maps.
#[derive(Clone, Copy, Debug)]
pub struct ShaftFrame {
    pub camera: Camera,
    pub light: LightView,
    pub near: f32,
    pub far: f32,
    /// Shadow test bias in light depth units ([0, 1] over the light box).
    pub bias: f32,
    pub medium: Medium,
    /// Radiance of the light scattered by the medium (Lᵢ of Eq. 5.2).
    pub light_radiance: f32,
    /// Surface shading: sun irradiance and ambient term.
    pub sun: f32,
    pub ambient: f32,
    /// Background radiance (linear RGB) where a view ray leaves the scene.
    pub sky: Vec3,
}

impl ShaftFrame {
    /// A frame for `camera` and a light toward `light_dir`, the light box and the clip
    /// planes fitted to the scene bounds `lo..hi`.
    pub fn new(camera: Camera, light_dir: Vec3, lo: Vec3, hi: Vec3) -> Result<Self, ShaftsError> {
        let light = LightView::fit(light_dir, lo, hi)?;
        let mut far = 0.0f32;
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            far = far.max((c - camera.eye).length());
        }
        let far = far * 1.01 + 1e-3;
        Ok(Self {
            camera,
            light,
            near: (far * 1e-4).max(1e-3),
            far,
            bias: 2e-3,
            medium: Medium {
                sigma_t: 0.05,
                albedo: 0.8,
                g: 0.6,
            },
            light_radiance: 6.0,
            sun: 2.5,
            ambient: 0.25,
            sky: Vec3::new(0.55, 0.68, 0.85),
        })
    }

    pub fn validate(&self) -> Result<(), ShaftsError> {
        self.medium.validate()?;
        for (name, v, lo, hi) in [
            ("bias", self.bias, 0.0, 1.0),
            ("light radiance", self.light_radiance, 0.0, 1e6),
            ("sun", self.sun, 0.0, 1e6),
            ("ambient", self.ambient, 0.0, 1e6),
        ] {
            super::error::check_range(name, v, lo, hi)?;
        }
        if !self.sky.is_finite() {
            return Err(ShaftsError::Param("sky color is not finite".into()));
        }
        Ok(())
    }

    /// View depth → ray length along pixel (i, j): s = d / (ray · F).
    pub fn ray_length(&self, i: u32, j: u32, z: f32) -> f32 {
        let (n, f) = (self.near, self.far);
        let d = n * f / (f - z.clamp(0.0, 1.0) * (f - n));
        d / self.camera.ray_dir(i, j).dot(self.camera.forward)
    }

    /// The shader's view of the frame; `lightmap`: the composite takes the light-map
    /// in-scattering instead of the homogeneous one.
    pub fn gpu(&self, shadow_size: u32, steps: u32, lightmap: bool) -> GpuShaftFrame {
        let c = &self.camera;
        GpuShaftFrame {
            light_vp: self.light.view_proj.to_cols_array(),
            eye: c.eye.extend((c.fovy * 0.5).tan()).into(),
            right: c.right.extend(c.aspect()).into(),
            up: c.up.extend(self.near).into(),
            forward: c.forward.extend(self.far).into(),
            light_dir: self.light.dir.extend(self.bias).into(),
            size: [c.width, c.height, shadow_size, steps],
            medium: [
                self.medium.sigma_t,
                self.medium.albedo,
                self.medium.g,
                self.light_radiance,
            ],
            shading: [self.sun, self.ambient, lightmap as u32 as f32, 0.0],
            sky: self.sky.extend(0.0).into(),
        }
    }
}

/// std430 `ShaftFrame` of glsl/include/shafts_frame.glsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuShaftFrame {
    pub light_vp: [f32; 16],
    pub eye: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    pub forward: [f32; 4],
    pub light_dir: [f32; 4],
    pub size: [u32; 4],
    pub medium: [f32; 4],
    pub shading: [f32; 4],
    pub sky: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuShaftFrame>() == 208);
