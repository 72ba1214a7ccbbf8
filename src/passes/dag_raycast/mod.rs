//! DAG ray casting (seed §2.5): the GPU pass ([`gpu_raycast`]) and its CPU reference
//! ([`raycast`]), with shadows, reflections, color bleeding and level of detail.

pub mod gpu_raycast;
pub mod raycast;

pub use gpu_raycast::*;
