//! Canonical-angle city views (seed chapter 4): every building sheared toward the
//! canonical angle in the vertex shader, then the two-pass footprint occlusion test —
//! pass 1 draws the footprint-depth building-id mask, pass 2 the ordinary z-buffer with
//! fragments of other buildings discarded. The plain view is pass 2 alone, unsheared.

pub mod footprint_depth;
pub mod frame;
pub mod geometry;
pub mod gpu_view;
pub mod shear;
pub mod view;

pub use frame::CityView;
pub use geometry::{CONTEXT_ID, CityGeometry, NONE_ID};
pub use gpu_view::*;
