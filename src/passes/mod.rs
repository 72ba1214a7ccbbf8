//! GPU passes. Each owns its pipelines and resources and has its CPU reference beside it:
//! `<system>/<name>.rs` is the CPU reference, `<system>/gpu_<name>.rs` (or a folder
//! `gpu_<name>/`) the GPU pass; every pass records through [`crate::gpu::Frame`]. CPU
//! references several systems share live here ([`raster`]: the rasterizer of the
//! self-test, the light shafts' shadow maps and G-buffers, and the city passes).

pub mod city;
pub mod dag_raycast;
pub mod megaviews;
pub mod radiosity;
pub mod raster;
pub mod selftest;
pub mod shafts;
