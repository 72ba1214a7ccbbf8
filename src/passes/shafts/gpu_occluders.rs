//! What the GPU occluder-manipulation passes ([`super::gpu_morph`], [`super::gpu_epipolar`],
//! [`super::gpu_noise`]) share: parameter checks before any GPU work, one 2D compute
//! dispatch over maps, and the 2D-closing vs 1D-epipolar-closure timing of seed Table 5.2.

use glam::Vec3;

use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, PushConstants, Timing};

use super::error::ShaftsError;
use super::gpu_epipolar::EpipolarPass;
use super::gpu_map::GpuMap;
use super::gpu_morph::MorphPass;
use super::map::Map;

/// Workgroup side of every occluder shader (8×8 threads, one texel each).
pub const GROUP_SIDE: u32 = 8;

/// A map's output and the GPU spans that produced it.
pub struct MapOutput {
    pub map: Map,
    pub timings: Vec<Timing>,
}

pub(crate) fn invalid(e: ShaftsError) -> GpuError {
    GpuError::Invalid(e.to_string())
}

/// A data-less [`Map`] of `m`'s size, for the CPU references' parameter checks.
pub(crate) fn shape(m: &GpuMap) -> Map {
    Map {
        width: m.width,
        height: m.height,
        data: Vec::new(),
    }
}

/// Every map must have `first`'s size and fit one storage-buffer binding.
pub(crate) fn check_maps(ctx: &GpuContext, maps: &[(&str, &GpuMap)]) -> GpuResult<()> {
    let Some(&(_, first)) = maps.first() else {
        return Ok(());
    };
    let range = ctx.limits().max_storage_buffer_range as u64;
    for &(name, m) in maps {
        if (m.width, m.height) != (first.width, first.height) {
            return Err(GpuError::Invalid(format!(
                "map `{name}` is {}x{}, expected {}x{}",
                m.width, m.height, first.width, first.height
            )));
        }
        if m.texels() as u64 * 4 > range {
            return Err(GpuError::Invalid(format!(
                "map `{name}` of {}x{} exceeds the {range}-byte storage buffer range",
                m.width, m.height
            )));
        }
    }
    Ok(())
}

/// Records `pipe` over `buffers` (bindings 0..n) with `push`, one thread per texel of
/// `w`×`h`.
pub(crate) fn dispatch<'a, P: PushConstants + 'static>(
    f: &mut Frame<'a>,
    pipe: &'a ComputePipeline,
    buffers: &[&'a Buffer],
    push: &P,
    (w, h): (u32, u32),
) -> GpuResult<()> {
    super::gpu_util::dispatch(f, pipe, buffers, push, (w, h), (GROUP_SIDE, GROUP_SIDE))
}

/// GPU times of the two hole-filling closures at equal kernel extent (seed Table 5.2).
#[derive(Clone, Debug)]
pub struct ClosingComparison {
    pub size: u32,
    /// 2D disc radius (kernel − 1)/2: the disc spans `kernel` texels.
    pub radius: f32,
    pub kernel: u32,
    pub closing_2d_ms: f64,
    pub epipolar_ms: f64,
    pub timings: Vec<Timing>,
}

/// A `size`² test shadow map: scattered discs and bars of occluder (depth 0.3–0.6) with
/// holes, over the far plane.
pub fn comparison_map(size: u32) -> Result<Map, ShaftsError> {
    let s = size as f32;
    Map::from_fn(size, size, |i, j| {
        let (x, y) = (i as f32 / s, j as f32 / s);
        let cell = ((x * 8.0).floor() + 8.0 * (y * 8.0).floor()) as u32;
        let (fx, fy) = ((x * 8.0).fract() - 0.5, (y * 8.0).fract() - 0.5);
        let rho = (fx * fx + fy * fy).sqrt();
        let occluder = match cell % 3 {
            0 => (0.15..0.4).contains(&rho),
            1 => fx.abs() < 0.3 && (fy * 10.0).fract().abs() < 0.6,
            _ => rho < 0.35 && ((fx * 23.0).sin() * (fy * 17.0).cos()) > -0.5,
        };
        if occluder {
            0.3 + 0.3 * (cell % 5) as f32 / 4.0
        } else {
            1.0
        }
    })
}

/// Times the 2D closing of radius (kernel − 1)/2 against the epipolar closure with
/// `kernel` samples on a `size`² map ([`comparison_map`]; epipole outside the map's left
/// edge, camera depth 0), each in its own submission. Spans: "closing 2D r=R" and
/// "epipolar closure k=K".
pub fn compare_closing(ctx: &GpuContext, size: u32, kernel: u32) -> GpuResult<ClosingComparison> {
    if kernel == 0 || kernel > size {
        return Err(GpuError::Invalid(format!(
            "comparison kernel {kernel} must lie in 1..={size} (the map side)"
        )));
    }
    let map = comparison_map(size).map_err(invalid)?;
    let radius = ((kernel - 1) / 2) as f32;
    let l = Vec3::new(-0.5 * size as f32, 0.5 * size as f32, 0.0);
    let morph = MorphPass::new(ctx)?;
    let epi = EpipolarPass::new(ctx)?;
    let c2 = morph.run_closing(ctx, &map, radius)?;
    let c1 = epi.run_closing(ctx, &map, l, kernel)?;
    let total = |t: &[Timing]| t.iter().map(|t| t.ms).sum::<f64>();
    Ok(ClosingComparison {
        size,
        radius,
        kernel,
        closing_2d_ms: total(&c2.timings),
        epipolar_ms: total(&c1.timings),
        timings: c2.timings.into_iter().chain(c1.timings).collect(),
    })
}
