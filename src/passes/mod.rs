//! GPU passes. Each owns its pipelines and resources and has its CPU reference beside it
//! (`*_cpu.rs` or `cpu.rs`); every pass records through [`crate::gpu::Frame`]. CPU
//! references several systems share live here ([`raster_cpu`]: the rasterizer of the
//! self-test, the light shafts' shadow maps and G-buffers, and the city passes).

pub mod city;
pub mod dag_raycast;
pub mod megaviews;
pub mod radiosity;
pub mod raster_cpu;
pub mod selftest;
pub mod shafts;
