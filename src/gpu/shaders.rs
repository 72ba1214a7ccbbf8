//! SPIR-V of every shader in glsl/, compiled by spirv_build.rs.
#![allow(missing_docs)]
include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
