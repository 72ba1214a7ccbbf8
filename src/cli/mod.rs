//! Subcommands of the CLI beyond the backend ones in main.rs.
pub mod voxel_cmds;
