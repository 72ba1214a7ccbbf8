//! Stylized light shafts (seed chapter 5, issue #6). CPU references in pure Rust — the
//! light's shadow map, single scattering with naive and min–max accelerated visibility,
//! occluder manipulation (closing, epipolar dilation, Perlin holes), transfer functions,
//! heterogeneity, depth-aware upsampling and light-map optimization — and the GPU passes
//! checked against them (`gpu_*`, on [`gpu_map::GpuMap`]s); [`render`] runs a whole frame
//! in one submission.

pub mod composite;
pub mod dag_source;
pub mod epipolar;
pub mod epipolar_minmax;
pub mod error;
pub mod frame;
pub mod gpu_dag_source;
pub mod gpu_epipolar;
pub mod gpu_hetero;
pub mod gpu_lightmap;
pub mod gpu_map;
pub mod gpu_morph;
pub mod gpu_noise;
pub mod gpu_occluders;
pub mod gpu_over_raycast;
pub mod gpu_raster;
pub mod gpu_scatter;
pub mod gpu_tf;
pub mod gpu_upsample;
pub mod gpu_util;
pub mod hetero;
pub mod lightmap;
pub mod map;
pub mod morph;
pub mod noise;
pub mod raster;
pub mod render;
pub mod scatter;
pub mod scene;
pub mod shadow_map;
pub mod tf;
pub mod upsample;

pub use error::ShaftsError;
pub use map::Map;
