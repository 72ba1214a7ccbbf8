//! Imported voxel scenes (.vox) as a leaf source. The smallest L holding the scene is the
//! default; a larger L scales every voxel to a cube of 2^(L − L_min) leaves.
//!
//! Normals are not in the file; each voxel gets the normalized sum of the unit directions
//! to its empty 26-neighbors (its outward "openness"), +Y when it has none.

use glam::Vec3;

use super::{LeafAttr, LeafSource, Leaves, grid, morton};
use crate::scene::VoxelScene;

pub struct VoxSource {
    levels: u32,
    /// Each input voxel covers 2^scale leaves per side.
    scale: u32,
    /// (Morton code at base resolution, attributes), ascending.
    voxels: Vec<(u64, LeafAttr)>,
}

/// Smallest L with 2^L ≥ every side of `size`.
pub fn min_levels(size: [u32; 3]) -> u32 {
    let m = size.iter().copied().max().unwrap_or(1).max(2);
    32 - (m - 1).leading_zeros()
}

impl VoxSource {
    pub fn new(scene: &VoxelScene, levels: Option<u32>) -> Result<Self, String> {
        if scene.voxels.is_empty() {
            return Err("the voxel scene is empty".into());
        }
        let base = min_levels(scene.size);
        let levels = levels.unwrap_or(base);
        grid::check_levels(levels)?;
        if levels < base {
            return Err(format!(
                "levels = {levels} is too small for a voxel scene of {:?} (needs ≥ {base})",
                scene.size
            ));
        }
        let occupied: rustc_hash::FxHashSet<[u32; 3]> = scene.voxels.iter().map(|(p, _)| *p).collect();
        let mut voxels: Vec<(u64, LeafAttr)> = scene
            .voxels
            .iter()
            .map(|&(p, color)| {
                let mut n = Vec3::ZERO;
                for dz in -1i32..=1 {
                    for dy in -1i32..=1 {
                        for dx in -1i32..=1 {
                            if (dx, dy, dz) == (0, 0, 0) {
                                continue;
                            }
                            let q = [
                                p[0] as i64 + dx as i64,
                                p[1] as i64 + dy as i64,
                                p[2] as i64 + dz as i64,
                            ];
                            let empty = q.iter().any(|&c| c < 0 || c > u32::MAX as i64)
                                || !occupied.contains(&[q[0] as u32, q[1] as u32, q[2] as u32]);
                            if empty {
                                n += Vec3::new(dx as f32, dy as f32, dz as f32).normalize();
                            }
                        }
                    }
                }
                let normal = if n.length_squared() > 1e-12 {
                    n.normalize()
                } else {
                    Vec3::Y
                };
                (
                    morton::encode(p[0], p[1], p[2]),
                    LeafAttr {
                        color,
                        normal,
                        reflectance: 0.0,
                    },
                )
            })
            .collect();
        voxels.sort_by_key(|v| v.0);
        voxels.dedup_by_key(|v| v.0);
        Ok(Self {
            levels,
            scale: levels - base,
            voxels,
        })
    }
}

impl LeafSource for VoxSource {
    fn levels(&self) -> u32 {
        self.levels
    }

    fn estimated_voxels(&self) -> u64 {
        // Exact: each input voxel becomes a solid block of 8^scale leaves.
        (self.voxels.len() as u64).saturating_mul(1u64 << (3 * self.scale).min(63))
    }

    fn cubes(&self, sub_levels: u32) -> Vec<(u64, Vec<usize>)> {
        // A base voxel at code m covers leaf codes [m << 3s, (m + 1) << 3s).
        let mut out: Vec<(u64, Vec<usize>)> = Vec::new();
        for (k, &(m, _)) in self.voxels.iter().enumerate() {
            let (first, last) = if self.scale >= sub_levels {
                let per = 3 * (self.scale - sub_levels);
                (m << per, ((m + 1) << per) - 1)
            } else {
                let c = m >> (3 * (sub_levels - self.scale));
                (c, c)
            };
            for c in first..=last {
                match out.last_mut() {
                    Some((lc, items)) if *lc == c => items.push(k),
                    _ => out.push((c, vec![k])),
                }
            }
        }
        out
    }

    fn leaves(&self, cube: u64, sub_levels: u32, items: &[usize]) -> Leaves {
        let mut leaves = Leaves::default();
        for &k in items {
            let (m, attr) = self.voxels[k];
            // The voxel's leaves relative to the sub-cube origin.
            let (start, count) = if self.scale >= sub_levels {
                (0u64, 1u64 << (3 * sub_levels))
            } else {
                let s = 3 * self.scale;
                let local = (m << s) - (cube << (3 * sub_levels));
                (local, 1u64 << s)
            };
            for c in start..start + count {
                leaves.codes.push(c);
                leaves.attrs.push(attr);
            }
        }
        leaves
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> VoxelScene {
        VoxelScene {
            size: [3, 2, 1],
            voxels: vec![([0, 0, 0], Vec3::X), ([2, 1, 0], Vec3::Y), ([1, 0, 0], Vec3::Z)],
        }
    }

    #[test]
    fn levels_and_expansion() {
        assert_eq!(min_levels([3, 2, 1]), 2);
        assert_eq!(min_levels([256, 1, 1]), 8);
        assert_eq!(min_levels([257, 1, 1]), 9);
        assert_eq!(min_levels([1, 1, 1]), 1);
        let s = VoxSource::new(&scene(), None).unwrap();
        let cubes = s.cubes(2);
        assert_eq!(cubes.len(), 1);
        assert_eq!(s.leaves(cubes[0].0, 2, &cubes[0].1).codes.len(), 3);
        // Scaled by 2 levels: every voxel becomes 64 leaves.
        let s = VoxSource::new(&scene(), Some(4)).unwrap();
        let total: usize = s.cubes(3).iter().map(|(c, it)| s.leaves(*c, 3, it).codes.len()).sum();
        assert_eq!(total, 3 * 64);
        let total: usize = s.cubes(1).iter().map(|(c, it)| s.leaves(*c, 1, it).codes.len()).sum();
        assert_eq!(total, 3 * 64);
        assert!(VoxSource::new(&scene(), Some(1)).is_err());
        assert!(VoxSource::new(&scene(), Some(18)).is_err());
    }
}
