//! CPU twin of glsl/shafts/composite.comp: the surface lit through the original shadow
//! map and attenuated by the medium, plus single scattering (Eq. 5.2) tinted by the
//! transfer function and scaled by the heterogeneity term.

use glam::{Vec3, Vec4};

use super::frame::ShaftFrame;
use super::map::Map;
use super::raster::CpuGBuffer;
use super::scatter::hg_phase;
use super::shadow_map::lit_at;
use crate::image_io::srgb_to_linear;

/// The per-pixel inputs of the color stages beside visibility; `None` is neutral.
#[derive(Clone, Copy, Default)]
pub struct CompositeExtras<'a> {
    /// The TF tint (rgb per pixel; default white).
    pub tint: Option<&'a [Vec4]>,
    /// The heterogeneity term (default 1).
    pub hetero: Option<&'a Map>,
    /// The light-map in-scattering S per pixel: replaces the homogeneous in-scattering by Lᵢ·S.
    pub lm_scatter: Option<&'a Map>,
    /// Packed sRGB8 surface colors (the ray caster's) instead of shading the G-buffer.
    pub surface: Option<&'a [u32]>,
}

/// Linear RGBA per pixel.
pub fn composite(f: &ShaftFrame, surface_shadow: &Map, g: &CpuGBuffer, vis: &Map, x: CompositeExtras<'_>) -> Vec<Vec4> {
    let CompositeExtras {
        tint,
        hetero,
        lm_scatter,
        surface: surface_image,
    } = x;
    let cam = &f.camera;
    let l = f.light.dir;
    let mut out = Vec::with_capacity(g.albedo.len());
    for j in 0..cam.height {
        for i in 0..cam.width {
            let o = (j * cam.width + i) as usize;
            let dir = cam.ray_dir(i, j);
            let s = f.ray_length(i, j, g.depth.data[o]);
            let mut surface = f.sky;
            if let Some(px) = surface_image {
                let c = |s: u32| srgb_to_linear((px[o] >> s & 0xff) as f32 / 255.0);
                surface = Vec3::new(c(0), c(8), c(16));
            } else if g.albedo[o].w > 0.0 {
                let x = cam.eye + dir * s;
                let ndl = g.normal[o].truncate().dot(l).abs();
                let t = f.light.to_texel(x, surface_shadow.width, surface_shadow.height);
                let v = lit_at(surface_shadow, t, f.bias);
                surface = g.albedo[o].truncate() * (f.ambient + f.sun * ndl * v);
            }
            let m = &f.medium;
            let transmit = (-m.sigma_t * s).exp();
            let h = hetero.map_or(1.0, |h| h.data[o]);
            let scatter = match lm_scatter {
                Some(lm) => f.light_radiance * lm.data[o] * h,
                None => m.albedo * hg_phase(m.g, dir.dot(l)) * f.light_radiance * (1.0 - transmit) * vis.data[o] * h,
            };
            let tint = tint.map_or(Vec3::ONE, |t| t[o].truncate());
            out.push((surface * transmit + scatter * tint).extend(1.0));
        }
    }
    out
}
