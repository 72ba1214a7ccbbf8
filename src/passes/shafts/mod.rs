//! CPU references of the stylized light-shaft passes (seed chapter 5, issue #6): the
//! light's shadow map, single scattering with naive and min–max accelerated visibility,
//! occluder manipulation (closing, epipolar dilation, Perlin holes), transfer functions,
//! heterogeneity and light-map optimization, in pure Rust, and the GPU passes checked
//! against them (`gpu_*`: occluder manipulation on [`gpu_map::GpuMap`]s).

pub mod epipolar;
pub mod error;
pub mod gpu_epipolar;
pub mod gpu_map;
pub mod gpu_morph;
pub mod gpu_noise;
pub mod gpu_occluders;
pub mod hetero;
pub mod lightmap;
pub mod map;
pub mod morph;
pub mod noise;
pub mod scatter;
pub mod shadow_map;
pub mod tf;

pub use error::ShaftsError;
pub use map::Map;
