//! Runs both reference pipelines and compares each with its CPU reference.

use glam::Vec3;

use crate::camera::Camera;
use crate::gpu::{GpuContext, Timing};
use crate::mesh::Mesh;

use super::compact::{Predicate, compact_reference, test_values};
use super::gpu_compact::CompactPass;
use super::gpu_raster::{RasterOutput, RasterPass};
use crate::passes::raster::rasterize;

/// Elements of the compute check (≥ 1M, deliberately not a multiple of the group size).
pub const COMPACT_N: usize = (1 << 20) + 12_345;
/// Required share of pixels whose triangle id matches the CPU rasterizer.
pub const MIN_COVERAGE_AGREEMENT: f64 = 0.999;
/// Largest allowed depth difference on agreeing pixels.
pub const MAX_DEPTH_ERROR: f32 = 1e-5;

/// The agreement metrics of the self-test.
pub struct SelftestReport {
    pub compact_n: usize,
    pub compact_queued: usize,
    /// Elements whose result differs from the CPU, plus queue entries that differ after sorting.
    pub compact_mismatches: usize,
    pub raster_pixels: usize,
    pub raster_id_agreement: f64,
    pub raster_max_depth_error: f32,
    pub raster_covered: usize,
    /// The device's rounding of sqrt and division: information, not a criterion (Vulkan
    /// allows GPUs to round less exactly than the CPU).
    pub rounding: super::gpu_rounding::RoundingReport,
    pub timings: Vec<Timing>,
    pub image: RasterOutput,
}

impl SelftestReport {
    /// Every failed criterion, named; empty when the self-test passed.
    pub fn failures(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.compact_mismatches > 0 {
            f.push(format!(
                "compute: {} of {} elements differ from the CPU",
                self.compact_mismatches, self.compact_n
            ));
        }
        if self.raster_id_agreement < MIN_COVERAGE_AGREEMENT {
            f.push(format!(
                "raster: triangle ids agree on {:.4}% of pixels (need ≥ {:.1}%)",
                self.raster_id_agreement * 100.0,
                MIN_COVERAGE_AGREEMENT * 100.0
            ));
        }
        if self.raster_max_depth_error > MAX_DEPTH_ERROR {
            f.push(format!(
                "raster: depth differs by up to {:e} (limit {MAX_DEPTH_ERROR:e})",
                self.raster_max_depth_error
            ));
        }
        if self.raster_covered < self.raster_pixels / 4 {
            f.push(format!(
                "raster: only {} of {} pixels covered — the mesh is not in view",
                self.raster_covered, self.raster_pixels
            ));
        }
        f
    }
}

/// The self-test camera: the demo mesh from above and to the side, 256×256.
pub fn selftest_camera(width: u32, height: u32) -> Camera {
    Camera::look_at(
        Vec3::new(4.2, 3.4, 5.2),
        Vec3::new(0.0, 0.5, 0.0),
        Vec3::Y,
        45.0,
        width,
        height,
    )
    .expect("constant camera is valid")
}

pub const NEAR: f32 = 0.1;
pub const FAR: f32 = 50.0;
pub const LIGHT_DIR: Vec3 = Vec3::new(0.4, 0.8, 0.3);

/// Runs the compute and raster checks on `ctx`.
pub fn run_selftest(ctx: &GpuContext, width: u32, height: u32) -> anyhow::Result<SelftestReport> {
    // Compute: work-queue compaction of ≥ 1M elements vs the CPU.
    let values = test_values(COMPACT_N, 0x5eed);
    let pred = Predicate {
        modulus: 7,
        keep_below: 3,
    };
    let pass = CompactPass::new(ctx)?;
    let gpu = pass.run(ctx, &values, pred)?;
    let (cpu_queue, cpu_result) = compact_reference(&values, pred);
    let mut gpu_queue = gpu.queue.clone();
    gpu_queue.sort_unstable(); // order between workgroups is not defined; contents are
    let queue_mismatch = if gpu_queue.len() == cpu_queue.len() {
        gpu_queue.iter().zip(&cpu_queue).filter(|(a, b)| a != b).count()
    } else {
        gpu_queue.len().abs_diff(cpu_queue.len()).max(1)
    };
    let result_mismatch = gpu.result.iter().zip(&cpu_result).filter(|(a, b)| a != b).count();

    // Raster: the demo mesh vs the CPU rasterizer at the device's sub-pixel precision.
    let mesh = Mesh::demo();
    let camera = selftest_camera(width, height);
    let raster = RasterPass::new(ctx)?;
    let img = raster.render(ctx, &mesh, &camera, NEAR, FAR, LIGHT_DIR)?;
    let bits = ctx.limits().sub_pixel_precision_bits.clamp(1, 16);
    let cpu = rasterize(&mesh, camera.view_proj(NEAR, FAR)?, width, height, bits);
    let pixels = img.ids.len();
    let agree = img.ids.iter().zip(&cpu.ids).filter(|(a, b)| a == b).count();
    let max_depth_error = img
        .ids
        .iter()
        .zip(&cpu.ids)
        .zip(img.depth.iter().zip(&cpu.depth))
        .filter(|((a, b), _)| a == b)
        .map(|(_, (g, c))| (g - c).abs())
        .fold(0.0f32, f32::max);
    let covered = img.ids.iter().filter(|&&i| i != u32::MAX).count();

    let rounding = super::gpu_rounding::probe_rounding(ctx)?;
    let mut timings = gpu.timings;
    timings.extend(img.timings.iter().cloned());
    Ok(SelftestReport {
        compact_n: values.len(),
        compact_queued: gpu.queue.len(),
        compact_mismatches: queue_mismatch + result_mismatch,
        raster_pixels: pixels,
        raster_id_agreement: agree as f64 / pixels as f64,
        raster_max_depth_error: max_depth_error,
        raster_covered: covered,
        rounding,
        timings,
        image: img,
    })
}
