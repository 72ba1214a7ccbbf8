//! A city packed the way both the GPU pass and its CPU reference read it: every
//! building's triangles first (so pass 1 draws one index range), then the context.

use crate::city::City;
use crate::mesh::Vertex;

use super::footprint_depth::edge_list;

/// Building id of context geometry (matches `CITY_CONTEXT` in city.glsl).
pub const CONTEXT_ID: u32 = 0xFFFF_FFFE;
/// Cleared id: nothing drawn (matches `CITY_NONE`).
pub const NONE_ID: u32 = 0xFFFF_FFFF;

/// Per-building GPU record (std430 `CityBuilding`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuBuilding {
    pub bmin: [f32; 4],
    pub bmax: [f32; 4],
    /// First footprint edge, edge count, 0, 0.
    pub edges: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuBuilding>() == 48);

#[derive(Clone, Debug, Default)]
pub struct CityGeometry {
    pub vertices: Vec<Vertex>,
    /// Building index per vertex, [`CONTEXT_ID`] for context.
    pub vertex_building: Vec<u32>,
    pub indices: Vec<u32>,
    /// Indices `0..building_indices` are buildings' triangles, the rest context.
    pub building_indices: u32,
    pub buildings: Vec<GpuBuilding>,
    /// Footprint edges (ax, az, bx, bz) of all buildings.
    pub edges: Vec<[f32; 4]>,
}

/// The largest city the packed format takes: ids stay below [`CONTEXT_ID`], counts in u32.
const MAX_ITEMS: usize = CONTEXT_ID as usize;

/// Footprint edges per building: the footprint depth test (glsl/include/city.glsl) loops over
/// them at most twice per fragment, well inside lavapipe's 65,535 loop iterations.
pub const MAX_FOOTPRINT_EDGES: usize = 16_384;

impl CityGeometry {
    pub fn pack(city: &City) -> Result<Self, String> {
        let mut g = CityGeometry::default();
        if city.buildings.len() >= MAX_ITEMS {
            return Err(format!("{} buildings: at most {}", city.buildings.len(), MAX_ITEMS - 1));
        }
        for (b, building) in city.buildings.iter().enumerate() {
            building
                .mesh
                .validate()
                .map_err(|e| format!("building {b} `{}`: {e}", building.name))?;
            let edges = edge_list(&building.footprint);
            if edges.is_empty() {
                return Err(format!("building {b} `{}` has an empty footprint", building.name));
            }
            if edges.len() > MAX_FOOTPRINT_EDGES {
                return Err(format!(
                    "building {b} `{}` has {} footprint edges: at most {MAX_FOOTPRINT_EDGES} (the depth test loops \
                     over them twice per fragment, and lavapipe stops a shader after 65,535 loop iterations)",
                    building.name,
                    edges.len()
                ));
            }
            let bad = |v: &[f32; 3]| v.iter().any(|c| !c.is_finite());
            if bad(&building.bbox_min) || bad(&building.bbox_max) || edges.iter().flatten().any(|c| !c.is_finite()) {
                return Err(format!(
                    "building {b} `{}` has a non-finite box or footprint",
                    building.name
                ));
            }
            g.buildings.push(GpuBuilding {
                bmin: [building.bbox_min[0], building.bbox_min[1], building.bbox_min[2], 0.0],
                bmax: [building.bbox_max[0], building.bbox_max[1], building.bbox_max[2], 0.0],
                edges: [g.edges.len() as u32, edges.len() as u32, 0, 0],
            });
            g.edges.extend(edges);
            g.append(&building.mesh, b as u32)?;
        }
        g.building_indices = g.indices.len() as u32;
        city.context.validate().map_err(|e| format!("context geometry: {e}"))?;
        g.append(&city.context, CONTEXT_ID)?;
        if g.indices.is_empty() {
            return Err("the city has no triangles".into());
        }
        Ok(g)
    }

    fn append(&mut self, mesh: &crate::mesh::Mesh, id: u32) -> Result<(), String> {
        let base = self.vertices.len();
        if base + mesh.vertices.len() >= MAX_ITEMS || self.indices.len() + mesh.indices.len() >= MAX_ITEMS {
            return Err("the city has more than 2³² vertices or indices".into());
        }
        self.vertices.extend_from_slice(&mesh.vertices);
        self.vertex_building
            .extend(std::iter::repeat_n(id, mesh.vertices.len()));
        self.indices.extend(mesh.indices.iter().map(|&i| i + base as u32));
        Ok(())
    }

    /// Building id of triangle `t`.
    pub fn triangle_building(&self, t: usize) -> u32 {
        self.vertex_building[self.indices[3 * t] as usize]
    }

    /// Bounds of all geometry (sheared buildings stay inside the box grown by their
    /// height in x and z, which [`Self::depth_range`] accounts for).
    pub fn bounds(&self) -> (glam::Vec3, glam::Vec3) {
        let mut lo = glam::Vec3::splat(f32::INFINITY);
        let mut hi = glam::Vec3::splat(f32::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.min(v.position.into());
            hi = hi.max(v.position.into());
        }
        (lo, hi)
    }
}
