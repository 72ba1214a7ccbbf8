//! vastworld: a Vulkan-native renderer for large virtual worlds.
//!
//! Data flows one way: scene → voxel → dag → passes → image. The [`gpu`] backend knows
//! nothing of voxels; each pass in [`passes`] owns its pipelines and has its CPU
//! reference beside it.

pub mod camera;
pub mod city;
pub mod dag;
pub mod ffi;
pub mod gpu;
pub mod hash;
pub mod image_compare;
pub mod image_io;
pub mod image_text;
pub mod mesh;
pub mod passes;
pub mod scene;
pub mod voxel;
