//! What the traversals need of a scene hierarchy: a root entry, the bounds of an entry (as a
//! [`SceneNode`], which the pair decisions read), its children and a name for the maps'
//! `source`. Two hierarchies implement it: the expanded SVO ([`SceneTree`], an entry is a node
//! index) and the DAG itself ([`super::scene_dag::DagScene`], an entry is a DAG node at a
//! position). Both give the same bounds for the same cell, so every decision, and every map
//! depth, is the same.

use super::scene_tree::{SceneNode, SceneTree};

pub trait SceneHierarchy {
    type Entry: Copy;
    /// Leaves are at this level (grid 2^levels).
    fn levels(&self) -> u32;
    fn root(&self) -> Self::Entry;
    /// The entry's bounds and attributes.
    fn node(&self, e: &Self::Entry) -> SceneNode;
    /// Appends the children of `e` (whose bounds are `n`) in child order.
    fn children(&self, e: &Self::Entry, n: &SceneNode, out: &mut Vec<Self::Entry>);
    /// The name of a rendered entry in the maps' `source` (and in `rendered`).
    fn id(&self, e: &Self::Entry) -> u32;
    /// Every leaf voxel as (id, bounds), for brute force.
    fn leaves(&self) -> Vec<(u32, SceneNode)>;
}

impl SceneHierarchy for SceneTree {
    type Entry = u32;
    fn levels(&self) -> u32 {
        self.levels
    }
    fn root(&self) -> u32 {
        0
    }
    fn node(&self, e: &u32) -> SceneNode {
        self.nodes[*e as usize]
    }
    fn children(&self, _: &u32, n: &SceneNode, out: &mut Vec<u32>) {
        out.extend(n.children());
    }
    fn id(&self, e: &u32) -> u32 {
        *e
    }
    fn leaves(&self) -> Vec<(u32, SceneNode)> {
        self.leaf_nodes.iter().map(|&n| (n, self.nodes[n as usize])).collect()
    }
}
