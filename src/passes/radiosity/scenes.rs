//! Small box scenes with explicit normals for the radiosity and particle tests and demos:
//! a leaf source over a list of voxels whose normal is the sum of the axis directions of its
//! empty 6-neighbors (cells outside the grid count as empty), +Y when it has none.

use glam::Vec3;

use crate::dag::Dag;
use crate::voxel::{GridTransform, LeafAttr, LeafSource, Leaves, morton};

/// Leaf voxels in a 2^levels grid, Morton sorted.
pub struct VoxelList {
    levels: u32,
    voxels: Vec<(u64, LeafAttr)>,
}

impl VoxelList {
    /// `voxels`: (position, linear RGB); a later duplicate replaces an earlier one.
    pub fn new(levels: u32, voxels: &[([u32; 3], Vec3)]) -> Result<Self, String> {
        crate::voxel::grid::check_levels(levels)?;
        if voxels.is_empty() {
            return Err("no voxels".into());
        }
        let mut map = std::collections::BTreeMap::new();
        for (p, c) in voxels {
            if p.iter().any(|&x| x as u64 >= 1u64 << levels) {
                return Err(format!("voxel {p:?} outside the 2^{levels} grid"));
            }
            map.insert(morton::encode(p[0], p[1], p[2]), (*p, *c));
        }
        let filled = |q: [i64; 3]| {
            q.iter().all(|&c| c >= 0 && c < 1i64 << levels)
                && map.contains_key(&morton::encode(q[0] as u32, q[1] as u32, q[2] as u32))
        };
        let list = map
            .iter()
            .map(|(&code, &(p, color))| {
                let mut n = Vec3::ZERO;
                for (axis, s) in [(0, 1i64), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)] {
                    let mut q = [p[0] as i64, p[1] as i64, p[2] as i64];
                    q[axis] += s;
                    if !filled(q) {
                        n[axis] += s as f32;
                    }
                }
                let normal = n.try_normalize().unwrap_or(Vec3::Y);
                (
                    code,
                    LeafAttr {
                        color,
                        normal,
                        reflectance: 0.0,
                    },
                )
            })
            .collect();
        Ok(Self { levels, voxels: list })
    }

    /// The DAG of these voxels (grid = world).
    pub fn build(&self) -> Result<Dag, crate::dag::build::BuildError> {
        crate::dag::build::build(self, GridTransform::identity(self.levels), &Default::default())
    }
}

impl LeafSource for VoxelList {
    fn levels(&self) -> u32 {
        self.levels
    }

    fn estimated_voxels(&self) -> u64 {
        self.voxels.len() as u64
    }

    fn cubes(&self, sub_levels: u32) -> Vec<(u64, Vec<usize>)> {
        let mut out: Vec<(u64, Vec<usize>)> = Vec::new();
        for (k, &(m, _)) in self.voxels.iter().enumerate() {
            let c = m >> (3 * sub_levels);
            match out.last_mut() {
                Some((lc, items)) if *lc == c => items.push(k),
                _ => out.push((c, vec![k])),
            }
        }
        out
    }

    fn leaves(&self, cube: u64, sub_levels: u32, items: &[usize]) -> Leaves {
        let mut leaves = Leaves::default();
        for &k in items {
            let (m, attr) = self.voxels[k];
            leaves.codes.push(m - (cube << (3 * sub_levels)));
            leaves.attrs.push(attr);
        }
        leaves
    }
}

/// Voxels of axis-aligned boxes [lo, hi) with colors (later boxes win where they overlap).
pub fn boxes(list: &[([u32; 3], [u32; 3], Vec3)]) -> Vec<([u32; 3], Vec3)> {
    let mut out = Vec::new();
    for &(lo, hi, c) in list {
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    out.push(([x, y, z], c));
                }
            }
        }
    }
    out
}

pub const WHITE: Vec3 = Vec3::new(0.8, 0.8, 0.8);
pub const RED: Vec3 = Vec3::new(0.8, 0.05, 0.05);

/// A white floor (2 voxels thick), a red wall (2 thick, half the grid high) along x = 0..2
/// and a white wall along z = 0..2: the color-bleeding scene. `extra` boxes are added on top.
pub fn red_wall_room(levels: u32, extra: &[([u32; 3], [u32; 3], Vec3)]) -> Result<Dag, String> {
    let s = 1u32 << levels;
    let mut list = vec![
        ([0, 0, 0], [s, 2, s], WHITE),
        ([0, 2, 0], [2, s / 2, s], RED),
        ([2, 2, 0], [s, s / 2, 2], WHITE),
    ];
    list.extend_from_slice(extra);
    VoxelList::new(levels, &boxes(&list))?
        .build()
        .map_err(|e| e.to_string())
}
