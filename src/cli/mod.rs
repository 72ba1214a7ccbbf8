//! Subcommands of the CLI beyond the backend ones in main.rs.
pub mod bench_cmds;
pub mod city_cmds;
pub mod shafts_cmds;
pub mod voxel_cmds;
