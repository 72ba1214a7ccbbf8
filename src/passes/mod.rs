//! GPU passes. Each owns its pipelines and resources and has its CPU reference beside it
//! (`*_cpu.rs` or `cpu.rs`).

pub mod city;
pub mod dag_raycast;
pub mod megaviews;
pub mod radiosity;
pub mod selftest;
pub mod shafts;
