//! A directional light's orthographic shadow map (depth only), rendered with the CPU
//! reference rasterizer.
//!
//! Light space (same conventions as [`crate::camera::Camera`]): F = −light_dir (the
//! direction the light travels), R = normalize(F × up_ref), U = R × F with up_ref = +Y
//! (or +Z when the light is within ~8° of vertical). The orthographic box is fitted to
//! the mesh bounds (8 corners projected on R, U, F, padded by 1 %). Vulkan clip: NDC x
//! right, NDC y down (texel row 0 is the box's +U side), depth z = (F·p − f_min) /
//! (f_max − f_min) ∈ [0, 1], nearer the light = smaller.

use glam::{Mat4, Vec3, Vec4};

use super::error::{ShaftsError, param};
use super::map::{Map, check_size};
use crate::mesh::Mesh;
use crate::passes::raster::rasterize;

/// Sub-pixel precision the shadow rasterization snaps to (a common device value).
pub const SUBPIXEL_BITS: u32 = 8;

/// The light's orthographic view: basis, fitted box and Vulkan clip transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightView {
    /// Unit direction toward the light.
    pub dir: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// Unit F = −dir.
    pub forward: Vec3,
    /// Box extents along R, U, F (world units): [min, max] each.
    pub min: Vec3,
    pub max: Vec3,
    /// World → Vulkan clip (w = 1).
    pub view_proj: Mat4,
}

impl LightView {
    /// Fits an orthographic box around the axis-aligned bounds `lo`..`hi`.
    pub fn fit(light_dir: Vec3, lo: Vec3, hi: Vec3) -> Result<Self, ShaftsError> {
        if !light_dir.is_finite() || light_dir.length_squared() < 1e-12 {
            return param(format!("light direction {light_dir} must be finite and non-zero"));
        }
        if !lo.is_finite() || !hi.is_finite() || lo.cmpgt(hi).any() {
            return param(format!("light box bounds {lo}..{hi} are invalid"));
        }
        let dir = light_dir.normalize();
        let forward = -dir;
        let up_ref = if dir.y.abs() > 0.99 { Vec3::Z } else { Vec3::Y };
        let right = forward.cross(up_ref).normalize();
        let up = right.cross(forward);
        let (mut bmin, mut bmax) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            let q = Vec3::new(right.dot(c), up.dot(c), forward.dot(c));
            bmin = bmin.min(q);
            bmax = bmax.max(q);
        }
        // Pad so geometry on the box faces is not clipped and flat meshes get a depth range.
        let pad = ((bmax - bmin).length() * 0.01).max(1e-3);
        let (bmin, bmax) = (bmin - Vec3::splat(pad), bmax + Vec3::splat(pad));
        let e = bmax - bmin;
        // Rows: ndc x = 2(R·p − xmin)/ex − 1, ndc y = 1 − 2(U·p − ymin)/ey, z = (F·p − zmin)/ez.
        let rows = [
            (right * (2.0 / e.x)).extend(-2.0 * bmin.x / e.x - 1.0),
            (up * (-2.0 / e.y)).extend(2.0 * bmin.y / e.y + 1.0),
            (forward / e.z).extend(-bmin.z / e.z),
            Vec4::new(0.0, 0.0, 0.0, 1.0),
        ];
        let view_proj = Mat4::from_cols(rows[0], rows[1], rows[2], rows[3]).transpose();
        Ok(Self {
            dir,
            right,
            up,
            forward,
            min: bmin,
            max: bmax,
            view_proj,
        })
    }

    /// World point → (NDC x, NDC y, depth).
    pub fn to_ndc(&self, p: Vec3) -> Vec3 {
        (self.view_proj * p.extend(1.0)).truncate()
    }

    /// World point → continuous texel coordinates (u, v) of a `w`×`h` map (texel (i, j)
    /// covers [i, i+1)×[j, j+1), as the rasterizer samples centers i + ½) and depth.
    pub fn to_texel(&self, p: Vec3, w: u32, h: u32) -> Vec3 {
        let n = self.to_ndc(p);
        Vec3::new((n.x + 1.0) * 0.5 * w as f32, (n.y + 1.0) * 0.5 * h as f32, n.z)
    }
}

/// A rendered shadow map with the light view it was rendered with.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowMap {
    pub light: LightView,
    /// Depth in [0, 1]; 1.0 where no occluder was drawn.
    pub depth: Map,
}

/// Axis-aligned bounds of a mesh's vertices.
pub fn mesh_bounds(mesh: &Mesh) -> Option<(Vec3, Vec3)> {
    let mut it = mesh.vertices.iter().map(|v| Vec3::from(v.position));
    let first = it.next()?;
    Some(it.fold((first, first), |(a, b), p| (a.min(p), b.max(p))))
}

impl ShadowMap {
    /// Renders `mesh` from the directional light `light_dir` (toward the light) into a
    /// `size`×`size` depth map with the box fitted to the mesh bounds.
    pub fn render(mesh: &Mesh, light_dir: Vec3, size: u32) -> Result<Self, ShaftsError> {
        check_size(size, size)?;
        if mesh.triangle_count() == 0 {
            return param("shadow-map mesh has no triangles");
        }
        mesh.validate()
            .map_err(|e| ShaftsError::Param(format!("shadow-map mesh: {e}")))?;
        let (lo, hi) = mesh_bounds(mesh).expect("a mesh with triangles has vertices");
        let light = LightView::fit(light_dir, lo, hi)?;
        let r = rasterize(mesh, light.view_proj, size, size, SUBPIXEL_BITS);
        Ok(Self {
            light,
            depth: Map {
                width: size,
                height: size,
                data: r.depth,
            },
        })
    }

    /// World point → (u, v, depth) in this map's texel space.
    pub fn to_texel(&self, p: Vec3) -> Vec3 {
        self.light.to_texel(p, self.depth.width, self.depth.height)
    }

    /// The texel containing `p`'s projection, `None` outside the map.
    pub fn texel_of(&self, p: Vec3) -> Option<(u32, u32)> {
        let t = self.to_texel(p);
        self.depth.at_point(t.x, t.y)?;
        Some((t.x.floor() as u32, t.y.floor() as u32))
    }

    /// Light visibility of `p`: 1 when its depth ≤ stored depth + `bias` or it projects
    /// outside the map, 0 otherwise.
    pub fn visibility(&self, p: Vec3, bias: f32) -> f32 {
        let t = self.to_texel(p);
        lit_at(&self.depth, t, bias)
    }
}

/// The shadow test shared by every visibility method.
pub(crate) fn lit_at(depth: &Map, t: Vec3, bias: f32) -> f32 {
    match depth.at_point(t.x, t.y) {
        Some(z) if t.z > z + bias => 0.0,
        _ => 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Vertex;

    /// A 2×2 roof at y = 1 over a 4×4 ground at y = 0.
    pub(crate) fn roof_and_ground() -> Mesh {
        let mut m = Mesh::default();
        for (y, h) in [(0.0f32, 2.0f32), (1.0, 1.0)] {
            let b = m.vertices.len() as u32;
            for (x, z) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
                m.vertices.push(Vertex {
                    position: [x, y, z],
                    normal: [0.0, 1.0, 0.0],
                    color: [1.0; 3],
                });
            }
            m.indices.extend([b, b + 1, b + 2, b, b + 2, b + 3]);
        }
        m
    }

    #[test]
    fn light_from_top_sees_the_roof_over_the_ground() {
        let sm = ShadowMap::render(&roof_and_ground(), Vec3::Y, 64).unwrap();
        let (zr, zg) = (sm.to_texel(Vec3::new(0.0, 1.0, 0.0)).z, sm.to_texel(Vec3::ZERO).z);
        assert!(zr < zg && zr > 0.0 && zg < 1.0);
        let (i, j) = sm.texel_of(Vec3::new(0.3, 1.0, 0.2)).unwrap();
        assert!((sm.depth.get(i, j) - zr).abs() < 1e-5);
        let (i, j) = sm.texel_of(Vec3::new(1.6, 0.0, -1.7)).unwrap();
        assert!((sm.depth.get(i, j) - zg).abs() < 1e-5);
        // Roof covers a quarter of the ground (4 of 16 m²), the ground ~all of the map
        // (1 % padding on each side: (1 − 2·0.01·|diag|/ext)² ≈ 0.97).
        let roof = sm.depth.data.iter().filter(|&&z| (z - zr).abs() < 1e-4).count() as f32;
        let ground = sm.depth.data.iter().filter(|&&z| (z - zg).abs() < 1e-4).count() as f32;
        assert!((roof / (roof + ground) - 0.25).abs() < 0.02, "{roof} {ground}");
        assert!(sm.visibility(Vec3::new(0.0, 0.0, 0.0), 1e-4) == 0.0);
        assert!(sm.visibility(Vec3::new(1.5, 0.0, 1.5), 1e-4) == 1.0);
        assert!(sm.visibility(Vec3::new(0.0, 1.5, 0.0), 1e-4) == 1.0);
        assert!(
            sm.visibility(Vec3::new(0.0, 1.0, 0.0), 1e-4) == 1.0,
            "the roof lights itself"
        );
        assert!(
            sm.visibility(Vec3::new(9.0, 0.0, 0.0), 1e-4) == 1.0,
            "outside the map is lit"
        );
    }

    #[test]
    fn view_proj_uses_vulkan_clip_conventions() {
        let lv = LightView::fit(Vec3::new(1.0, 2.0, 0.5), Vec3::splat(-1.0), Vec3::splat(1.0)).unwrap();
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { -1.0 } else { 1.0 },
                if k & 2 == 0 { -1.0 } else { 1.0 },
                if k & 4 == 0 { -1.0 } else { 1.0 },
            );
            let n = lv.to_ndc(c);
            assert!(n.x.abs() < 1.0 && n.y.abs() < 1.0 && n.z > 0.0 && n.z < 1.0, "{n}");
        }
        // Nearer the light = smaller depth; +U is the top row (NDC y down).
        assert!(lv.to_ndc(lv.dir).z < lv.to_ndc(-lv.dir).z);
        assert!(lv.to_ndc(lv.up * 0.5).y < 0.0);
        assert!(lv.to_ndc(lv.right * 0.5).x > 0.0);
        assert!((lv.to_ndc(lv.dir).z - lv.to_ndc(lv.dir + lv.right * 0.3).z).abs() < 1e-6);
    }

    #[test]
    fn bad_input_is_an_error() {
        let m = roof_and_ground();
        assert!(
            ShadowMap::render(&m, Vec3::ZERO, 64)
                .unwrap_err()
                .to_string()
                .contains("light direction")
        );
        assert!(ShadowMap::render(&m, Vec3::new(f32::NAN, 1.0, 0.0), 64).is_err());
        assert!(
            ShadowMap::render(&m, Vec3::Y, 0)
                .unwrap_err()
                .to_string()
                .contains("size")
        );
        assert!(ShadowMap::render(&m, Vec3::Y, 16385).is_err());
        assert!(
            ShadowMap::render(&Mesh::default(), Vec3::Y, 64)
                .unwrap_err()
                .to_string()
                .contains("no triangles")
        );
    }
}
