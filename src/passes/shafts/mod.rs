//! CPU references of the stylized light-shaft passes (seed chapter 5, issue #6): the
//! light's shadow map, single scattering with naive and min–max accelerated visibility,
//! occluder manipulation (closing, epipolar dilation, Perlin holes), transfer functions,
//! heterogeneity and light-map optimization. Pure Rust; the GPU passes are checked
//! against these. The `gpu_*` modules hold the compute passes (TF lookup, heterogeneity,
//! depth-aware upsampling, light-map operators and CG), tested in tests/gpu_shafts_color.rs.

pub mod epipolar;
pub mod error;
pub mod gpu_hetero;
pub mod gpu_lightmap;
pub mod gpu_map;
pub mod gpu_tf;
pub mod gpu_upsample;
pub mod gpu_util;
pub mod hetero;
pub mod lightmap;
pub mod map;
pub mod morph;
pub mod noise;
pub mod scatter;
pub mod shadow_map;
pub mod tf;
pub mod upsample;

pub use error::ShaftsError;
pub use map::Map;
