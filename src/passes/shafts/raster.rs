//! CPU references of the light-shaft raster passes: the shadow map with alpha cutout and
//! the camera G-buffer, on the foundation rasterizer (nearest-texel alpha test as the GPU).

use glam::{Mat4, Vec3, Vec4};

use super::map::Map;
use super::scene::ShaftScene;
use crate::passes::raster::rasterize_fragments_bary;

fn clip(scene: &ShaftScene, view_proj: Mat4) -> Vec<[Vec4; 3]> {
    scene
        .indices
        .chunks_exact(3)
        .map(|t| {
            let p = |k: usize| view_proj * Vec3::from(scene.vertices[t[k] as usize].position).extend(1.0);
            [p(0), p(1), p(2)]
        })
        .collect()
}

/// Light depth per texel (1 where nothing was drawn), alpha-cutout fragments skipped.
pub fn shadow_depth(scene: &ShaftScene, view_proj: Mat4, size: u32, subpixel_bits: u32) -> Map {
    let mut depth = vec![1.0f32; size as usize * size as usize];
    rasterize_fragments_bary(&clip(scene, view_proj), size, size, subpixel_bits, |t, o, z, b| {
        if z < depth[o] && scene.surface(t, b).is_some() {
            depth[o] = z;
        }
    });
    Map {
        width: size,
        height: size,
        data: depth,
    }
}

/// The G-buffer: depth (z/w, 1 = background), albedo (rgb, 1) and normal (xyz, 1), zero
/// vectors on the background.
pub struct CpuGBuffer {
    pub depth: Map,
    pub albedo: Vec<Vec4>,
    pub normal: Vec<Vec4>,
}

pub fn gbuffer(scene: &ShaftScene, view_proj: Mat4, width: u32, height: u32, subpixel_bits: u32) -> CpuGBuffer {
    let n = width as usize * height as usize;
    let mut g = CpuGBuffer {
        depth: Map {
            width,
            height,
            data: vec![1.0; n],
        },
        albedo: vec![Vec4::ZERO; n],
        normal: vec![Vec4::ZERO; n],
    };
    rasterize_fragments_bary(&clip(scene, view_proj), width, height, subpixel_bits, |t, o, z, b| {
        if z >= g.depth.data[o] {
            return;
        }
        if let Some(albedo) = scene.surface(t, b) {
            let v = |k: usize| Vec3::from(scene.vertices[scene.indices[3 * t + k] as usize].normal);
            let nrm = (v(0) * b.x + v(1) * b.y + v(2) * b.z).normalize_or_zero();
            g.depth.data[o] = z;
            g.albedo[o] = albedo.extend(1.0);
            g.normal[o] = nrm.extend(1.0);
        }
    });
    g
}
