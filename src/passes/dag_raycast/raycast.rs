//! CPU reference of the GPU ray caster: [`crate::dag::trace::render`] with its colors
//! packed the way the shader packs them (sRGB8), and the agreement metrics.

use super::GpuImage;
use crate::camera::Camera;
use crate::dag::Dag;
use crate::dag::trace::{TraceOptions, render};
use crate::image_io::encode_srgb8;

/// The CPU image in the GPU's output format.
pub fn reference(dag: &Dag, camera: &Camera, opts: &TraceOptions) -> GpuImage {
    let img = render(dag, camera, opts);
    GpuImage {
        width: img.width,
        height: img.height,
        color: img
            .color
            .iter()
            .map(|c| {
                encode_srgb8(c[0]) as u32
                    | (encode_srgb8(c[1]) as u32) << 8
                    | (encode_srgb8(c[2]) as u32) << 16
                    | 0xff << 24
            })
            .collect(),
        hits: img
            .hits
            .iter()
            .map(|h| h.map(|h| (h.coords, h.node.level, h.node.index, h.t)))
            .collect(),
        timings: vec![],
    }
}

/// Share of pixels with the identical hit (coordinates, level, attribute index; or both
/// misses), and the largest color difference (per channel, 0..255) on those pixels.
pub fn agreement(gpu: &GpuImage, cpu: &GpuImage) -> (f64, u8) {
    let mut same = 0usize;
    let mut worst = 0u8;
    for i in 0..gpu.hits.len() {
        let (g, c) = (gpu.hits[i], cpu.hits[i]);
        let equal = match (g, c) {
            (None, None) => true,
            (Some(a), Some(b)) => a.0 == b.0 && a.1 == b.1 && a.2 == b.2,
            _ => false,
        };
        if equal {
            same += 1;
            for s in [0, 8, 16] {
                worst = worst.max(((gpu.color[i] >> s) as u8).abs_diff((cpu.color[i] >> s) as u8));
            }
        }
    }
    (same as f64 / gpu.hits.len().max(1) as f64, worst)
}
