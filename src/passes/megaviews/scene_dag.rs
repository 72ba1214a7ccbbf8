//! The DAG as the scene hierarchy (seed §3.6: "use the DAG as the scene hierarchy"): an entry
//! is a DAG node at a position — its node, level, integer cell and the attribute index the
//! decoupled offsets give along its path (seed §2.4.1). Nothing is expanded: the bounds an
//! entry needs are its cell (from the position) and the box of its leaves, which depends only
//! on the node's subtree, so it is computed once per DAG node, relative to the node's cell.
//! A DAG node shared by many positions stands for all of them at the cost of one box.
//!
//! The bounds are the expanded [`super::SceneTree`]'s, bit for bit: the same cell sphere, the
//! same leaf box (and the cell as box above [`MAX_BOX_SIDE`]), so the traversal over either
//! makes the same decisions and writes the same depths. Map sources are attribute indices
//! (the SVO's pre-order), which name a (level, cell) as uniquely as the expanded node index.

use glam::Vec3;

use super::MegaViewsError;
use super::hierarchy::SceneHierarchy;
use super::scene_tree::{MAX_BOX_SIDE, SceneNode};
use crate::dag::Dag;
use crate::dag::attr::{unpack_color, unpack_normal};

/// Most levels of a DAG scene: cells pack in 17 bits per axis on the GPU (128K³, the seed's
/// largest world).
pub const MAX_DAG_SCENE_LEVELS: u32 = 17;

/// The node of an entry that is a leaf voxel (leaves are implicit in their parent's mask).
pub const LEAF: u32 = u32::MAX;

/// A DAG node at a position.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DagEntry {
    /// DAG node id in its level ([`LEAF`] at level `levels`).
    pub node: u32,
    pub level: u32,
    /// Cell at `level`, in units of the cell side 2^(levels − level).
    pub cell: [u32; 3],
    /// Attribute index: the sum of the offsets along the path (0 at the root).
    pub attr: u64,
}

/// Packs a leaf box given as offsets from the cell's low corner (`lo`) and from its high
/// corner (`hi`), 10 bits per axis (x | y << 10 | z << 20): the layout of
/// [`super::gpu_traverse::pack_boxes`] and glsl `vw_cell_box`.
pub fn pack_box(lo: [u32; 3], hi: [u32; 3]) -> [u32; 2] {
    [lo[0] | lo[1] << 10 | lo[2] << 20, hi[0] | hi[1] << 10 | hi[2] << 20]
}

fn unpack(w: u32) -> [u32; 3] {
    [w & 0x3FF, w >> 10 & 0x3FF, w >> 20]
}

/// The DAG scene hierarchy: the DAG and one packed leaf box per DAG node.
pub struct DagScene<'a> {
    pub dag: &'a Dag,
    /// `boxes[d][i]`: the leaf box of node i of level d ([`pack_box`]), [0, 0] (the cell)
    /// where the cell side exceeds [`MAX_BOX_SIDE`].
    pub boxes: Vec<Vec<[u32; 2]>>,
    /// The box of every voxel, grid units: lo, hi (exclusive).
    pub root_box: ([u32; 3], [u32; 3]),
}

impl<'a> DagScene<'a> {
    /// Computes the per-node boxes bottom-up (one pass over the DAG's nodes).
    pub fn new(dag: &'a Dag) -> Result<Self, MegaViewsError> {
        let levels = dag.levels;
        if levels == 0 || levels > MAX_DAG_SCENE_LEVELS || dag.nodes.len() != levels as usize {
            return Err(MegaViewsError::BadDagLevels(levels));
        }
        if dag.voxel_count() == 0 || dag.nodes[0].is_empty() {
            return Err(MegaViewsError::EmptyScene);
        }
        let mut boxes: Vec<Vec<[u32; 2]>> = vec![Vec::new(); levels as usize];
        // The local boxes (lo, hi within [0, side]) of the level below, while going up.
        let mut below: Vec<[u32; 6]> = Vec::new();
        for d in (0..levels).rev() {
            let lvl = &dag.nodes[d as usize];
            let side = 1u32 << (levels - d);
            let half = side / 2;
            let mut local = Vec::with_capacity(lvl.len());
            for i in 0..lvl.len() {
                let mask = lvl.masks[i];
                let (mut lo, mut hi) = ([u32::MAX; 3], [0u32; 3]);
                for (rank, k) in (0..8u32).filter(|k| mask >> k & 1 == 1).enumerate() {
                    let o = [k & 1, k >> 1 & 1, k >> 2 & 1].map(|b| b * half);
                    let (clo, chi) = if d + 1 == levels {
                        ([0; 3], [1; 3])
                    } else {
                        let child = lvl.children[lvl.first[i] as usize + rank] as usize;
                        let b = below.get(child).ok_or(MegaViewsError::BadDag {
                            level: d,
                            node: i as u32,
                        })?;
                        ([b[0], b[1], b[2]], [b[3], b[4], b[5]])
                    };
                    for a in 0..3 {
                        lo[a] = lo[a].min(o[a] + clo[a]);
                        hi[a] = hi[a].max(o[a] + chi[a]);
                    }
                }
                if mask == 0 {
                    return Err(MegaViewsError::BadDag {
                        level: d,
                        node: i as u32,
                    });
                }
                local.push([lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]]);
            }
            boxes[d as usize] = if side > MAX_BOX_SIDE {
                vec![[0, 0]; local.len()]
            } else {
                local
                    .iter()
                    .map(|b| pack_box([b[0], b[1], b[2]], [side - b[3], side - b[4], side - b[5]]))
                    .collect()
            };
            below = local;
        }
        let b = below[0];
        Ok(DagScene {
            dag,
            boxes,
            root_box: ([b[0], b[1], b[2]], [b[3], b[4], b[5]]),
        })
    }

    /// Bytes of the per-node boxes (what the DAG scene adds to the DAG).
    pub fn box_bytes(&self) -> u64 {
        8 * self.boxes.iter().map(|b| b.len() as u64).sum::<u64>()
    }

    fn mask(&self, e: &DagEntry) -> u8 {
        if e.node == LEAF {
            0
        } else {
            self.dag.nodes[e.level as usize].masks[e.node as usize]
        }
    }
}

impl SceneHierarchy for DagScene<'_> {
    type Entry = DagEntry;

    fn levels(&self) -> u32 {
        self.dag.levels
    }

    fn root(&self) -> DagEntry {
        DagEntry {
            node: 0,
            level: 0,
            cell: [0; 3],
            attr: 0,
        }
    }

    /// The expanded node's fields, computed as [`super::SceneTree::from_voxels`] does.
    fn node(&self, e: &DagEntry) -> SceneNode {
        let side_u = 1u32 << (self.dag.levels - e.level);
        let side = side_u as f32;
        let cell = Vec3::new(e.cell[0] as f32, e.cell[1] as f32, e.cell[2] as f32);
        let packed = if e.node == LEAF {
            [0, 0]
        } else {
            self.boxes[e.level as usize][e.node as usize]
        };
        let (lo_off, hi_off) = (unpack(packed[0]), unpack(packed[1]));
        let (color, normal) = self.dag.attributes_at(e.attr).unwrap_or((0, 0));
        SceneNode {
            center: (cell + 0.5) * side,
            radius: side * super::exact::HALF_SQRT3,
            side,
            level: e.level,
            color: unpack_color(color),
            normal: unpack_normal(normal),
            first_child: 0,
            child_mask: self.mask(e),
            parent: u32::MAX,
            leaf_begin: 0,
            leaf_end: 0,
            lo: std::array::from_fn(|k| e.cell[k] * side_u + lo_off[k]),
            hi: std::array::from_fn(|k| (e.cell[k] + 1) * side_u - hi_off[k]),
        }
    }

    fn children(&self, e: &DagEntry, n: &SceneNode, out: &mut Vec<DagEntry>) {
        for k in (0..8u32).filter(|k| n.child_mask >> k & 1 == 1) {
            let (child, off) = self.dag.child(e.level, e.node, k).expect("the mask has bit k");
            out.push(DagEntry {
                node: child,
                level: e.level + 1,
                cell: [
                    e.cell[0] * 2 + (k & 1),
                    e.cell[1] * 2 + (k >> 1 & 1),
                    e.cell[2] * 2 + (k >> 2 & 1),
                ],
                attr: e.attr + off,
            });
        }
    }

    fn id(&self, e: &DagEntry) -> u32 {
        e.attr as u32
    }

    fn leaves(&self) -> Vec<(u32, SceneNode)> {
        self.dag
            .leaves()
            .into_iter()
            .map(|(pos, attr)| {
                let e = DagEntry {
                    node: LEAF,
                    level: self.dag.levels,
                    cell: pos,
                    attr,
                };
                (attr as u32, self.node(&e))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passes::megaviews::SceneTree;
    use crate::passes::megaviews::tests::dag_of;

    /// Every entry reached from the root has the bounds of the expanded node at its cell.
    #[test]
    fn entries_have_the_expanded_nodes_bounds() {
        let dag = dag_of(5, &crate::passes::megaviews::tests::scattered(5, 300, 7));
        let scene = DagScene::new(&dag).unwrap();
        let tree = SceneTree::from_dag(&dag).unwrap();
        let by_cell: std::collections::HashMap<(u32, [u32; 3]), &SceneNode> =
            tree.nodes.iter().map(|n| ((n.level, n.cell()), n)).collect();
        let mut stack = vec![scene.root()];
        let mut seen = 0;
        while let Some(e) = stack.pop() {
            let n = scene.node(&e);
            let x = by_cell[&(e.level, e.cell)];
            assert_eq!((n.center, n.radius, n.side), (x.center, x.radius, x.side));
            assert_eq!((n.lo, n.hi, n.child_mask), (x.lo, x.hi, x.child_mask), "{e:?}");
            scene.children(&e, &n, &mut stack);
            seen += 1;
        }
        assert_eq!(seen, tree.nodes.len());
        assert!(scene.box_bytes() < 8 * tree.nodes.len() as u64);
    }
}
