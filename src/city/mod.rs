//! 3D city models for canonical-angle views (seed chapter 4): buildings with bounding
//! boxes and ground footprints, plus context geometry drawn plainly.
//!
//! World frame (DESIGN.md §2, +Y up): a CityJSON point (x east, y north, z up) maps to
//! `(x − cx, z − z_min, −(y − cy))`, the origin at the center of the city's bounding box
//! on the ground. Footprints live in the ground plane as world (x, z) pairs.

pub mod file;
pub mod flat;
pub mod footprint;
pub mod fuse;
pub mod generate;
pub mod prep;

use std::path::PathBuf;

use crate::mesh::Mesh;
use crate::scene::SceneError;

/// Errors of city preparation and of `.vwcity` files; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CityError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: unsupported city format (expected .json, .city.json, .gltf, .glb or .obj)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: no usable building ({msg})")]
    NoBuildings { path: PathBuf, msg: String },
    #[error("{path}: invalid .vwcity file: {msg}")]
    File { path: PathBuf, msg: String },
}

/// A prepared city: what `vastworld city prep` writes and the viewer loads.
#[derive(Clone, Debug, Default)]
pub struct City {
    /// Buildings after fusion (buildings with overlapping footprints are one).
    pub buildings: Vec<Building>,
    /// Non-building objects (terrain, roads, water, plants) in world space.
    pub context: Mesh,
    /// Source coordinates of the world origin `(cx, cy, z_min)`.
    pub origin: [f64; 3],
}

/// One building (or several fused ones) in world space.
#[derive(Clone, Debug, Default)]
pub struct Building {
    /// Source id(s); fused buildings join theirs with `+`.
    pub name: String,
    pub mesh: Mesh,
    /// Axis-aligned bounding box of `mesh`.
    pub bbox_min: [f32; 3],
    pub bbox_max: [f32; 3],
    pub footprint: Footprint,
}

impl Building {
    /// Sets `bbox_min`/`bbox_max` to the bounds of the mesh's vertices (zero when empty).
    pub fn update_bbox(&mut self) {
        let (lo, hi) = mesh_bounds(&self.mesh).unwrap_or(([0.0; 3], [0.0; 3]));
        self.bbox_min = lo;
        self.bbox_max = hi;
    }
}

/// Axis-aligned bounds of a mesh's vertices; None when it has none.
pub fn mesh_bounds(mesh: &Mesh) -> Option<([f32; 3], [f32; 3])> {
    let mut it = mesh.vertices.iter().map(|v| v.position);
    let first = it.next()?;
    Some(it.fold((first, first), |(lo, hi), p| {
        ([0, 1, 2].map(|k| lo[k].min(p[k])), [0, 1, 2].map(|k| hi[k].max(p[k])))
    }))
}

/// The outline of a building projected to the ground: closed rings of world (x, z)
/// points (the last point is not repeated), outer boundaries and holes alike; a point is
/// inside under the even–odd rule.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Footprint {
    pub rings: Vec<Vec<[f32; 2]>>,
}

impl Footprint {
    /// Number of boundary edges over all rings.
    pub fn edge_count(&self) -> usize {
        self.rings.iter().map(|r| r.len()).sum()
    }

    /// The edges of every ring as (start, end) pairs.
    pub fn edges(&self) -> impl Iterator<Item = ([f32; 2], [f32; 2])> + '_ {
        self.rings
            .iter()
            .flat_map(|r| (0..r.len()).map(move |k| (r[k], r[(k + 1) % r.len()])))
    }

    /// Even–odd point-in-footprint test.
    pub fn contains(&self, p: [f32; 2]) -> bool {
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                if p[0] < x {
                    inside = !inside;
                }
            }
        }
        inside
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn even_odd_handles_holes() {
        let f = Footprint {
            rings: vec![
                vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]],
                vec![[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]],
            ],
        };
        assert!(f.contains([0.5, 0.5]));
        assert!(!f.contains([2.0, 2.0]), "inside the hole");
        assert!(!f.contains([5.0, 2.0]));
        assert_eq!(f.edge_count(), 8);
    }
}
