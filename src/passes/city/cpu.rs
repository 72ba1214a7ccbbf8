//! CPU reference of the city passes: the same shear, the footprint-depth mask pass and the
//! masked z-buffer pass, on the foundation's reference rasterizer.

use glam::{Vec3, Vec4};

use crate::passes::selftest::raster_cpu::rasterize_fragments;

use super::footprint_depth::footprint_distance;
use super::frame::{CityView, setup};
use super::geometry::{CONTEXT_ID, CityGeometry, NONE_ID};
use super::shear::building_shear;

/// Per-pixel results (row-major, j = 0 on top).
#[derive(Clone, Debug)]
pub struct CityRaster {
    pub width: u32,
    pub height: u32,
    /// Pass 1: the building whose footprint comes first ([`NONE_ID`] if none, and
    /// everywhere in the plain view).
    pub mask: Vec<u32>,
    /// Pass 2: building id, [`CONTEXT_ID`] or [`NONE_ID`].
    pub ids: Vec<u32>,
    /// Pass 2 depth.
    pub depth: Vec<f32>,
}

/// The transformed vertex positions of `geo` for `view` (the vertex shader's work).
pub fn transformed_positions(geo: &CityGeometry, view: &CityView) -> Vec<Vec3> {
    let eye = view.camera.eye;
    let shears: Vec<_> = geo
        .buildings
        .iter()
        .map(|b| {
            let (lo, hi) = ([b.bmin[0], b.bmin[1], b.bmin[2]], [b.bmax[0], b.bmax[1], b.bmax[2]]);
            building_shear(lo, hi, eye, view.canonical_angle, view.canonical)
        })
        .collect();
    geo.vertices
        .iter()
        .zip(&geo.vertex_building)
        .map(|(v, &b)| {
            let p = Vec3::from(v.position);
            match shears.get(b as usize).copied().flatten() {
                Some(s) => s.apply(p),
                None => p,
            }
        })
        .collect()
}

pub fn reference(geo: &CityGeometry, view: &CityView, subpixel_bits: u32) -> Result<CityRaster, String> {
    let f = setup(geo, view)?;
    let cam = &view.camera;
    let (w, h) = (cam.width, cam.height);
    let n = (w * h) as usize;
    let pos = transformed_positions(geo, view);
    let clip: Vec<[Vec4; 3]> = geo
        .indices
        .chunks_exact(3)
        .map(|t| {
            let p = |k: usize| f.view_proj * pos[t[k] as usize].extend(1.0);
            [p(0), p(1), p(2)]
        })
        .collect();
    let mut mask = vec![NONE_ID; n];
    if view.canonical {
        let building_tris = geo.building_indices as usize / 3;
        let mut depth = vec![1.0f32; n];
        // Footprint distances per (pixel, building), computed once per pair.
        let mut memo: rustc_hash::FxHashMap<(usize, u32), f32> = Default::default();
        rasterize_fragments(&clip[..building_tris], w, h, subpixel_bits, |t, o, _| {
            let b = geo.triangle_building(t);
            let z = *memo.entry((o, b)).or_insert_with(|| {
                let (i, j) = ((o % w as usize) as u32, (o / w as usize) as u32);
                let g = &geo.buildings[b as usize];
                let edges = &geo.edges[g.edges[0] as usize..(g.edges[0] + g.edges[1]) as usize];
                let dir = cam.ray_dir(i, j);
                (footprint_distance(edges, cam.eye, dir) * f.inv_depth_range).clamp(0.0, 1.0)
            });
            if z < depth[o] {
                depth[o] = z;
                mask[o] = b;
            }
        });
    }
    let mut ids = vec![NONE_ID; n];
    let mut depth = vec![1.0f32; n];
    rasterize_fragments(&clip, w, h, subpixel_bits, |t, o, z| {
        let b = geo.triangle_building(t);
        if view.canonical && b != CONTEXT_ID && mask[o] != b {
            return;
        }
        if z < depth[o] {
            depth[o] = z;
            ids[o] = b;
        }
    });
    Ok(CityRaster {
        width: w,
        height: h,
        mask,
        ids,
        depth,
    })
}
