//! MegaViews (seed ch. 3, DESIGN Appendix B): many-view rendering by a concurrent traversal
//! of a scene hierarchy and a view hierarchy. The CPU reference (hierarchies, dual
//! paraboloid maps with mip levels, the pair-queue traversal, the ManyLoDs and brute-force
//! baselines, queries and fusion) and its GPU twins: [`gpu_view_tree`] builds the view
//! hierarchy every frame, [`gpu_traverse`] runs the traversal, the push, the fusion and the baselines.
//! The pair decisions are in [`exact`] arithmetic, so GPU and CPU agree bit for bit.
//! Everything is in grid units (DESIGN §2: voxel (x,y,z) covers [x,x+1]×[y,y+1]×[z,z+1]).
//!
//! Bounds the tests check (R = map resolution, a = 2√2/R the angle from a pixel's center to
//! any direction in it, a pair (s, v) rendered with t = |c_s − c_v|):
//! - culling is conservative: every (leaf, view) that brute force draws is covered by exactly
//!   one rendered pair (s ∋ leaf, v ∋ view);
//! - point splatting of a shared node moves a brute-force pixel by at most
//!   asin((r_s + r_v)/t) + 2a (so coverage is exact per pair, not per pixel: ~0.1% of
//!   brute-force pixels land in a neighboring pixel on the test scenes);
//! - a value pushed down from mip level l (a near leaf splatted coarser) uses a = 2·2√2/(R/2^l);
//! - a leaf × point-view pair (rendered without an equivalence test) is drawn only when the
//!   leaf's center may be in a view's frustum, brute force's rule; texels outside a view's
//!   frustum are empty in every method's maps. With both, VPL views (hemispheres) agree with
//!   brute force on empty/non-empty at least as well as random views do: ≥ 99 % of the
//!   texels on the test scenes, no mostly-empty hemisphere filled (tests/megaviews_vpl.rs);
//! - a fused depth is within r_s + t·a of the distance from the view to every leaf of the
//!   scene node that wrote it; with [`Fusion::MinDepth`] the fused depth at the covering
//!   pixel is ≤ brute force + r_s + 2·r_v + t·a.

pub mod exact;
pub mod fusion;
pub mod gpu_traverse;
pub mod gpu_view_tree;
pub mod hierarchy;
pub mod map_pages;
pub mod octree;
pub mod paraboloid;
pub mod scene_dag;
pub mod scene_tree;
pub mod traverse;
pub mod view_tree;

#[cfg(test)]
pub(crate) mod tests;

pub use fusion::{FusedMap, Fusion, fuse, query, texel_in_frustum, view_map};
pub use hierarchy::SceneHierarchy;
pub use paraboloid::{DualParaboloidMap, EMPTY};
pub use scene_dag::{DagEntry, DagScene};
pub use scene_tree::{SceneNode, SceneTree, Voxel};
pub use traverse::{IterationCounts, TraversalOptions, TraversalResult, brute_force, manylods, megaviews};
pub use view_tree::{View, ViewNode, ViewTree};

/// Bad input to the MegaViews reference: every entry point checks before allocating.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MegaViewsError {
    #[error("no views: MegaViews needs at least one view")]
    NoViews,
    #[error("view {index}: {what} is not finite")]
    NonFinite { index: usize, what: &'static str },
    #[error("view {index}: direction has zero length")]
    ZeroDirection { index: usize },
    #[error("view {index}: half field of view {phi} outside (0, π]")]
    BadFov { index: usize, phi: f32 },
    #[error("view {index}: half field of view {phi}, but these views must all have {expected}")]
    MixedFov { index: usize, phi: f32, expected: f32 },
    #[error("view tree levels {0} outside 1..=17 (the view octree spans the scene grid [0, 2^levels)³)")]
    BadViewLevels(u32),
    #[error("view {index} at {pos:?} outside the scene grid [0, 2^{levels})³ (grid units)")]
    ViewOutside { index: usize, pos: [f32; 3], levels: u32 },
    #[error("scene levels {0} outside 1..=11 (the scene hierarchy is expanded in memory)")]
    BadLevels(u32),
    #[error("DAG scene of {0} levels: the DAG scene hierarchy takes 1..=17 levels")]
    BadDagLevels(u32),
    #[error("DAG level {level} node {node}: no children or a child outside the level below")]
    BadDag { level: u32, node: u32 },
    #[error("voxel {index} at {pos:?} outside the 2^{levels} grid")]
    VoxelOutside { index: usize, pos: [u32; 3], levels: u32 },
    #[error("empty scene: no voxels")]
    EmptyScene,
    #[error("pair queue of {pairs} pairs exceeds the capacity of {max} pairs")]
    QueueOverflow { pairs: usize, max: usize },
    #[error("map resolution {0} outside 1..=4096")]
    BadResolution(u32),
}
