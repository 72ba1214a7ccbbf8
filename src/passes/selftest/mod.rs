//! The two reference pipelines of the backend self-test, seeds of the later passes:
//! a work-queue compute kernel ([`gpu_compact`], CPU reference [`compact`]) and an
//! indexed-mesh raster pass ([`gpu_raster`], CPU reference [`crate::passes::raster`]);
//! and a probe of the device's rounding ([`gpu_rounding`]).

pub mod compact;
pub mod gpu_compact;
pub mod gpu_raster;
pub mod gpu_rounding;
pub mod run;

pub use run::{SelftestReport, run_selftest};
