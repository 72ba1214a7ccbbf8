//! Voxels: Morton order, the world → grid transform, surface voxelization of triangle
//! scenes, and imported voxel scenes — all delivered as Morton-ordered sub-cubes of leaves
//! through [`LeafSource`], which the DAG builder consumes.

pub mod grid;
pub mod morton;
pub mod overlap;
pub mod vox_source;
pub mod voxelize;

use glam::Vec3;

pub use grid::{GridTransform, MAX_LEVELS};
pub use vox_source::VoxSource;
pub use voxelize::MeshSource;

/// Attributes of one leaf voxel (before encoding).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeafAttr {
    /// Linear RGB in [0, 1].
    pub color: Vec3,
    /// Unit normal.
    pub normal: Vec3,
    /// Mirror reflectance in [0, 1].
    pub reflectance: f32,
}

/// The leaves of one sub-cube: local Morton codes (ascending) and their attributes.
#[derive(Clone, Debug, Default)]
pub struct Leaves {
    pub codes: Vec<u64>,
    pub attrs: Vec<LeafAttr>,
}

/// Something that yields leaf voxels one sub-cube at a time.
pub trait LeafSource: Sync {
    /// L: the grid has 2^L voxels per side.
    fn levels(&self) -> u32;
    /// The sub-cubes of side 2^sub_levels that may hold voxels, ascending by Morton code
    /// of the sub-cube coordinates, each with the items (triangles, voxels) touching it.
    fn cubes(&self, sub_levels: u32) -> Vec<(u64, Vec<usize>)>;
    /// The leaves of sub-cube `cube` (codes relative to the sub-cube).
    fn leaves(&self, cube: u64, sub_levels: u32, items: &[usize]) -> Leaves;
    /// An upper estimate of the leaf count, computed without voxelizing (a build's
    /// resource estimate before it starts).
    fn estimated_voxels(&self) -> u64;
}
