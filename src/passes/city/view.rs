//! CPU reference of the city passes: the same shear, the footprint-depth mask pass and the
//! masked z-buffer pass with its shading, on the foundation's reference rasterizer.

use glam::{Vec3, Vec4};

use crate::passes::raster::{rasterize_fragments, rasterize_fragments_bary};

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
    /// Pass 2: the triangle drawn at each pixel (index into the triangle list; u32::MAX for
    /// none).
    pub triangles: Vec<u32>,
    /// Pass 2 color as glsl/city/shade.frag writes it: sRGB-encoded RGBA8, the clear color
    /// where nothing is drawn.
    pub color: Vec<u8>,
}

/// The clear color of the city's color target (linear RGBA; `CityPass::render`'s).
pub const CLEAR_COLOR: [f32; 4] = [0.62, 0.72, 0.85, 1.0];

/// Every building's shear for `view` (None: drawn unsheared).
fn shears(geo: &CityGeometry, view: &CityView) -> Vec<Option<super::shear::Shear>> {
    let eye = view.camera.eye;
    geo.buildings
        .iter()
        .map(|b| {
            let (lo, hi) = ([b.bmin[0], b.bmin[1], b.bmin[2]], [b.bmax[0], b.bmax[1], b.bmax[2]]);
            building_shear(lo, hi, eye, view.canonical_angle, view.canonical)
        })
        .collect()
}

/// What building.vert outputs for every vertex of `geo` in `view`: the sheared position,
/// the sheared normal (n.y − (k.x·n.x + k.y·n.z), k the shear per height; not normalized,
/// shade.frag normalizes the interpolated one) and the color.
fn vertex_stage(geo: &CityGeometry, view: &CityView) -> Vec<(Vec3, Vec3, Vec3)> {
    let shears = shears(geo, view);
    geo.vertices
        .iter()
        .zip(&geo.vertex_building)
        .map(|(v, &b)| {
            let (p, n) = (Vec3::from(v.position), Vec3::from(v.normal));
            match shears.get(b as usize).copied().flatten() {
                Some(s) => (
                    s.apply(p),
                    Vec3::new(n.x, n.y - (s.per_height.x * n.x + s.per_height.y * n.z), n.z),
                    Vec3::from(v.color),
                ),
                None => (p, n, Vec3::from(v.color)),
            }
        })
        .collect()
}

/// The transformed vertex positions of `geo` for `view` (the vertex shader's work).
pub fn transformed_positions(geo: &CityGeometry, view: &CityView) -> Vec<Vec3> {
    vertex_stage(geo, view).into_iter().map(|(p, ..)| p).collect()
}

pub fn reference(geo: &CityGeometry, view: &CityView, subpixel_bits: u32) -> Result<CityRaster, String> {
    let f = setup(geo, view)?;
    let cam = &view.camera;
    let (w, h) = (cam.width, cam.height);
    let n = (w * h) as usize;
    let vertices = vertex_stage(geo, view);
    let clip: Vec<[Vec4; 3]> = geo
        .indices
        .chunks_exact(3)
        .map(|t| {
            let p = |k: usize| f.view_proj * vertices[t[k] as usize].0.extend(1.0);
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
    // The fragment that wins each pixel: its triangle and perspective-correct barycentrics.
    let mut winner: Vec<Option<(usize, Vec3)>> = vec![None; n];
    rasterize_fragments_bary(&clip, w, h, subpixel_bits, |t, o, z, bary| {
        let b = geo.triangle_building(t);
        if view.canonical && b != CONTEXT_ID && mask[o] != b {
            return;
        }
        if z < depth[o] {
            depth[o] = z;
            ids[o] = b;
            winner[o] = Some((t, bary));
        }
    });
    // shade.frag: color · (ambient + (1 − ambient)·|n̂·l|), two-sided.
    let light = view.light_dir.normalize();
    let ambient = view.ambient;
    let mut color = Vec::with_capacity(4 * n);
    for win in &winner {
        let rgba = match *win {
            None => CLEAR_COLOR,
            Some((t, bary)) => {
                let v = |k: usize| vertices[geo.indices[3 * t + k] as usize];
                let (a, b, c) = (v(0), v(1), v(2));
                let normal = (a.1 * bary.x + b.1 * bary.y + c.1 * bary.z).normalize_or_zero();
                let albedo = a.2 * bary.x + b.2 * bary.y + c.2 * bary.z;
                let lit = albedo * (ambient + (1.0 - ambient) * normal.dot(light).abs());
                [lit.x, lit.y, lit.z, 1.0]
            }
        };
        color.extend([
            crate::image_io::encode_srgb8(rgba[0]),
            crate::image_io::encode_srgb8(rgba[1]),
            crate::image_io::encode_srgb8(rgba[2]),
            (rgba[3].clamp(0.0, 1.0) * 255.0 + 0.5) as u8,
        ]);
    }
    let triangles = winner.iter().map(|w| w.map_or(u32::MAX, |(t, _)| t as u32)).collect();
    Ok(CityRaster {
        width: w,
        height: h,
        mask,
        ids,
        depth,
        triangles,
        color,
    })
}
