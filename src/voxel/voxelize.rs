//! Surface voxelization of triangle scenes, one Morton-ordered sub-cube at a time.
//!
//! A voxel exists where a triangle overlaps its closed box (exact SAT test, so the result
//! is conservative / 26-separating) and the material is not cut out there. Attribute rule
//! (deterministic): every overlapping triangle contributes with weight = the area of its
//! part inside the voxel; its color and normal are evaluated at the centroid of that part
//! (base color × vertex color × bilinear texture; interpolated vertex normal). The voxel
//! color is the weighted mean in linear RGB; the normal the normalized weighted sum.
//! A triangle whose part inside the voxel has zero area (it only touches the box) gets a
//! weight of 1e-12 so that a voxel touched by nothing else still has attributes.
//! Contributions are summed in triangle order within each voxel, and each sub-cube is
//! processed by one thread, so the output is identical for any thread count.

use glam::{DVec3, Vec2, Vec3, Vec4};

use super::grid::GridTransform;
use super::morton;
use super::overlap::{clipped_area, tri_box_overlap};
use super::{LeafAttr, LeafSource, Leaves};
use crate::scene::{AlphaMode, TriangleScene};

const TOUCH_WEIGHT: f64 = 1e-12;

/// A triangle scene prepared for voxelization at one level count.
pub struct MeshSource<'a> {
    scene: &'a TriangleScene,
    pub grid: GridTransform,
    /// Triangle corners in grid space; degenerate triangles are left out.
    tris: Vec<(u32, [DVec3; 3])>,
    pub degenerate: usize,
}

impl<'a> MeshSource<'a> {
    pub fn new(scene: &'a TriangleScene, levels: u32) -> Result<Self, String> {
        super::grid::check_levels(levels)?;
        let (lo, hi) = scene.bounds().ok_or("the scene has no triangles")?;
        let grid = GridTransform::fit(lo, hi, levels)?;
        let mut tris = Vec::with_capacity(scene.triangles.len());
        let mut degenerate = 0;
        for (t, idx) in scene.triangles.iter().enumerate() {
            let p = idx.map(|i| grid.to_grid(scene.positions[i as usize].as_dvec3()));
            if (p[1] - p[0]).cross(p[2] - p[0]).length_squared() <= 0.0 {
                degenerate += 1;
                continue;
            }
            tris.push((t as u32, p));
        }
        if tris.is_empty() {
            return Err(format!(
                "all {} triangles have zero area: nothing to voxelize",
                scene.triangles.len()
            ));
        }
        Ok(Self {
            scene,
            grid,
            tris,
            degenerate,
        })
    }

    /// Color (linear RGBA) and normal of triangle `t` at grid-space point `p`.
    fn shade(&self, t: u32, corners: &[DVec3; 3], p: DVec3) -> (Vec4, Vec3) {
        let s = self.scene;
        let idx = s.triangles[t as usize];
        let [a, b, c] = *corners;
        // Barycentrics of p (inside the triangle by construction).
        let (v0, v1, v2) = (b - a, c - a, p - a);
        let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
        let (d20, d21) = (v2.dot(v0), v2.dot(v1));
        let den = d00 * d11 - d01 * d01;
        let (w1, w2) = if den > 0.0 {
            ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den)
        } else {
            (1.0 / 3.0, 1.0 / 3.0)
        };
        let w = [(1.0 - w1 - w2) as f32, w1 as f32, w2 as f32];
        let lerp2 = |f: &dyn Fn(usize) -> Vec2| w[0] * f(0) + w[1] * f(1) + w[2] * f(2);
        let uv = lerp2(&|k| s.uvs[idx[k] as usize]);
        let vc = w[0] * s.colors[idx[0] as usize] + w[1] * s.colors[idx[1] as usize] + w[2] * s.colors[idx[2] as usize];
        let n =
            w[0] * s.normals[idx[0] as usize] + w[1] * s.normals[idx[1] as usize] + w[2] * s.normals[idx[2] as usize];
        let m = &s.materials[s.triangle_material[t as usize] as usize];
        let mut color = m.base_color * vc;
        if let Some(tex) = m.texture {
            color *= s.textures[tex].sample(uv);
        }
        let n = if n.length_squared() > 0.0 {
            n.normalize()
        } else {
            v0.cross(v1).normalize().as_vec3()
        };
        (color, n)
    }

    fn recurse(&self, lo: [u32; 3], size: u32, tris: &[usize], out: &mut Vec<(u64, LeafAttr)>) {
        let blo = DVec3::new(lo[0] as f64, lo[1] as f64, lo[2] as f64);
        let bhi = blo + DVec3::splat(size as f64);
        let here: Vec<usize> = tris
            .iter()
            .copied()
            .filter(|&k| {
                let [a, b, c] = self.tris[k].1;
                tri_box_overlap(a, b, c, blo, bhi)
            })
            .collect();
        if here.is_empty() {
            return;
        }
        if size == 1 {
            if let Some(attr) = self.voxel_attr(&here, blo, bhi) {
                out.push((morton::encode(lo[0], lo[1], lo[2]), attr));
            }
            return;
        }
        let h = size / 2;
        for child in 0..8u32 {
            let c = [
                lo[0] + (child & 1) * h,
                lo[1] + (child >> 1 & 1) * h,
                lo[2] + (child >> 2 & 1) * h,
            ];
            self.recurse(c, h, &here, out);
        }
    }

    fn voxel_attr(&self, tris: &[usize], lo: DVec3, hi: DVec3) -> Option<LeafAttr> {
        let (mut wsum, mut csum, mut nsum, mut rsum) = (0.0f64, DVec3::ZERO, DVec3::ZERO, 0.0f64);
        for &k in tris {
            let (t, corners) = &self.tris[k];
            let (area, centroid) = clipped_area(corners[0], corners[1], corners[2], lo, hi);
            let (color, n) = self.shade(*t, corners, centroid);
            let m = &self.scene.materials[self.scene.triangle_material[*t as usize] as usize];
            if let AlphaMode::Cutoff(cut) = m.alpha
                && color.w < cut
            {
                continue;
            }
            let w = if area > 0.0 { area } else { TOUCH_WEIGHT };
            wsum += w;
            csum += color.truncate().as_dvec3() * w;
            nsum += n.as_dvec3() * w;
            rsum += m.reflectance as f64 * w;
        }
        if wsum <= 0.0 {
            return None;
        }
        let normal = if nsum.length_squared() > 0.0 {
            nsum.normalize().as_vec3()
        } else {
            Vec3::Y
        };
        Some(LeafAttr {
            color: (csum / wsum).as_vec3().clamp(Vec3::ZERO, Vec3::ONE),
            normal,
            reflectance: (rsum / wsum).clamp(0.0, 1.0) as f32,
        })
    }
}

impl LeafSource for MeshSource<'_> {
    fn levels(&self) -> u32 {
        self.grid.levels
    }

    fn estimated_voxels(&self) -> u64 {
        // A plane with unit normal n crosses about |n_x| + |n_y| + |n_z| voxels per unit of
        // area (grid units); a triangle touches at least one. Voxels shared by triangles
        // are counted once per triangle, so this over-estimates.
        let v: f64 = self
            .tris
            .iter()
            .map(|(_, p)| {
                let c = (p[1] - p[0]).cross(p[2] - p[0]);
                let area2 = c.length();
                let l1 = if area2 > 0.0 {
                    (c.x.abs() + c.y.abs() + c.z.abs()) / area2
                } else {
                    0.0
                };
                0.5 * area2 * l1 + 1.0
            })
            .sum();
        v.min(8f64.powi(self.grid.levels as i32)) as u64
    }

    fn cubes(&self, sub_levels: u32) -> Vec<(u64, Vec<usize>)> {
        let side = 1u32 << sub_levels;
        let max = (1u64 << self.grid.levels) as f64;
        let n_side = 1u32 << (self.grid.levels - sub_levels);
        let mut bins: std::collections::BTreeMap<u64, Vec<usize>> = Default::default();
        for (k, (_, p)) in self.tris.iter().enumerate() {
            let lo = p[0].min(p[1]).min(p[2]).clamp(DVec3::ZERO, DVec3::splat(max));
            let hi = p[0].max(p[1]).max(p[2]).clamp(DVec3::ZERO, DVec3::splat(max));
            let c0 = (lo / side as f64)
                .floor()
                .as_uvec3()
                .min(glam::UVec3::splat(n_side - 1));
            let c1 = (hi / side as f64)
                .floor()
                .as_uvec3()
                .min(glam::UVec3::splat(n_side - 1));
            for z in c0.z..=c1.z {
                for y in c0.y..=c1.y {
                    for x in c0.x..=c1.x {
                        let blo = DVec3::new(x as f64, y as f64, z as f64) * side as f64;
                        if tri_box_overlap(p[0], p[1], p[2], blo, blo + DVec3::splat(side as f64)) {
                            bins.entry(morton::encode(x, y, z)).or_default().push(k);
                        }
                    }
                }
            }
        }
        bins.into_iter().collect()
    }

    fn leaves(&self, cube: u64, sub_levels: u32, items: &[usize]) -> Leaves {
        let side = 1u32 << sub_levels;
        let c = morton::decode(cube);
        let lo = [c[0] * side, c[1] * side, c[2] * side];
        let mut out = Vec::new();
        self.recurse(lo, side, items, &mut out);
        // Recursion visits children in child order, so codes come out sorted.
        debug_assert!(out.windows(2).all(|w| w[0].0 < w[1].0));
        let base = morton::encode(lo[0], lo[1], lo[2]);
        Leaves {
            codes: out.iter().map(|(m, _)| m - base).collect(),
            attrs: out.into_iter().map(|(_, a)| a).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Material;

    fn scene(points: &[[f32; 3]]) -> TriangleScene {
        let n = points.len();
        TriangleScene {
            positions: points.iter().map(|&p| Vec3::from(p)).collect(),
            normals: vec![Vec3::Y; n],
            uvs: vec![Vec2::ZERO; n],
            colors: vec![Vec4::ONE; n],
            triangles: (0..n as u32 / 3).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect(),
            triangle_material: vec![0; n / 3],
            materials: vec![Material::default()],
            textures: vec![],
        }
    }

    #[test]
    fn degenerate_and_bad_inputs_are_errors() {
        // Only zero-area triangles.
        let s = scene(&[[0.0; 3], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]);
        assert!(MeshSource::new(&s, 4).err().unwrap().contains("zero area"));
        // Levels out of range.
        let s = scene(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        assert!(MeshSource::new(&s, 0).is_err() && MeshSource::new(&s, 18).is_err());
        // Empty.
        assert!(MeshSource::new(&scene(&[]), 4).is_err());
        // A mix: the degenerate triangle is counted and skipped.
        let s = scene(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0; 3], [0.0; 3], [0.0; 3]]);
        assert_eq!(MeshSource::new(&s, 4).unwrap().degenerate, 1);
    }

    #[test]
    fn a_flat_quad_voxelizes_to_one_layer_with_its_color() {
        // Two triangles spanning the unit square at z = 0.3 → 2^L × 2^L voxels in one layer.
        let mut s = scene(&[
            [0.0, 0.0, 0.3],
            [1.0, 0.0, 0.3],
            [1.0, 1.0, 0.3],
            [0.0, 0.0, 0.3],
            [1.0, 1.0, 0.3],
            [0.0, 1.0, 0.3],
        ]);
        s.colors = vec![Vec4::new(0.25, 0.5, 0.75, 1.0); 6];
        let src = MeshSource::new(&s, 3).unwrap();
        let cubes = src.cubes(3);
        let leaves = src.leaves(cubes[0].0, 3, &cubes[0].1);
        assert_eq!(
            leaves.codes.len(),
            64,
            "8×8 voxels, one layer (the bounds' z extent is 0)"
        );
        assert!(
            leaves
                .attrs
                .iter()
                .all(|a| (a.color - Vec3::new(0.25, 0.5, 0.75)).abs().max_element() < 1e-6)
        );
    }
}
