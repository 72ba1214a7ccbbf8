//! CPU twin of glsl/shafts/composite.comp: the surface lit through the original shadow
//! map and attenuated by the medium, plus single scattering (Eq. 5.2) tinted by the
//! transfer function and scaled by the heterogeneity term.

use glam::{Vec3, Vec4};

use super::frame::ShaftFrame;
use super::map::Map;
use super::raster::CpuGBuffer;
use super::scatter::hg_phase;
use super::shadow_map::lit_at;

/// Linear RGBA per pixel. `tint` (rgb per pixel) and `hetero` default to white and 1;
/// `lm_scatter` (the light-map in-scattering S per pixel) replaces the homogeneous
/// in-scattering by Lᵢ·S.
pub fn composite(
    f: &ShaftFrame,
    surface_shadow: &Map,
    g: &CpuGBuffer,
    vis: &Map,
    tint: Option<&[Vec4]>,
    hetero: Option<&Map>,
    lm_scatter: Option<&Map>,
) -> Vec<Vec4> {
    let cam = &f.camera;
    let l = f.light.dir;
    let mut out = Vec::with_capacity(g.albedo.len());
    for j in 0..cam.height {
        for i in 0..cam.width {
            let o = (j * cam.width + i) as usize;
            let dir = cam.ray_dir(i, j);
            let s = f.ray_length(i, j, g.depth.data[o]);
            let mut surface = f.sky;
            if g.albedo[o].w > 0.0 {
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
