//! DAG ray casting (seed §2.5): the GPU pass ([`gpu_raycast`]) and its CPU reference
//! ([`raycast`]), with shadows, reflections, color bleeding and level of detail; the
//! output resolved into a host's color and depth images ([`resolve`]).

pub mod gpu_raycast;
pub mod gpu_resolve;
pub mod raycast;
pub mod resolve;

pub use gpu_raycast::*;
