//! CPU references of the stylized light-shaft passes (seed chapter 5, issue #6): the
//! light's shadow map, single scattering with naive and min–max accelerated visibility,
//! occluder manipulation (closing, epipolar dilation, Perlin holes), transfer functions,
//! heterogeneity and light-map optimization. Pure Rust; the GPU passes are checked
//! against these.

pub mod composite;
pub mod epipolar;
pub mod error;
pub mod frame;
pub mod gpu_map;
pub mod gpu_raster;
pub mod gpu_scatter;
pub mod hetero;
pub mod lightmap;
pub mod map;
pub mod morph;
pub mod noise;
pub mod render;
pub mod scatter;
pub mod scene;
pub mod scene_raster;
pub mod shadow_map;
pub mod tf;

pub use error::ShaftsError;
pub use map::Map;
