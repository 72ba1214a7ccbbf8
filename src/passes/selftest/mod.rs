//! The two reference pipelines of the backend self-test, seeds of the later passes:
//! a work-queue compute kernel ([`compact`]) and an indexed-mesh raster pass ([`raster`]),
//! each checked against its CPU reference; and a probe of the device's rounding ([`rounding`]).

pub mod compact;
pub mod compact_cpu;
pub mod raster;
pub mod rounding;
pub mod run;

pub use run::{SelftestReport, run_selftest};
