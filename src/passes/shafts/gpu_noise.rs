//! GPU Perlin hole creation (seed §5.4.1, Eq. 5.4/5.5; CPU reference [`super::noise`]):
//! the fBm hole map with its optional animated rotated lookup, the max composition that
//! pushes hole texels of the chosen objects' shadow map to the far plane
//! ([`super::noise::apply_holes`]) and the min composition with the rest of the scene
//! ([`super::noise::compose_min`]).

use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuResult, PushBlock, Timing, shaders, vk};

use super::error::{ShaftsError, param};
use super::gpu_map::GpuMap;
use super::gpu_occluders::{check_maps, dispatch, invalid};
use super::map::{Map, check_size};
use super::noise::{HoleParams, Perlin};

/// Most octaves [`HoleParams::validate`] allows: the weight table's length.
const MAX_OCTAVES: usize = 16;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct HolesPush {
    width: u32,
    height: u32,
    octaves: u32,
    flags: u32,
    grid: f32,
    frequency: f32,
    center: f32,
    cos_a: f32,
    sin_a: f32,
    threshold: f32,
}
crate::push_constants!(HolesPush {
    width,
    height,
    octaves,
    flags,
    grid,
    frequency,
    center,
    cos_a,
    sin_a,
    threshold
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ComposePush {
    width: u32,
    height: u32,
    take_max: u32,
    pad: u32,
}
crate::push_constants!(ComposePush {
    width,
    height,
    take_max,
    pad
});

const ANIMATED: u32 = 1;
const WRITE_NOISE: u32 = 2;

/// How two maps combine texel by texel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compose {
    /// [`super::noise::apply_holes`]: max(depth, hole map), holes go to the far plane.
    Max,
    /// [`super::noise::compose_min`]: the nearer occluder wins.
    Min,
}

/// The noise tables of one seed, octave count and persistence, computed on the CPU exactly
/// as [`Perlin`] and [`super::noise::fbm`] use them: the permutation (512 entries as u32),
/// the 8 unit gradients (cos, sin of k·π/4) and the octave weights pⁱ.
pub struct GpuNoiseTables {
    perm: Buffer,
    tables: Buffer,
    seed: u64,
    octaves: u32,
    persistence: f32,
}

impl GpuNoiseTables {
    pub fn upload(ctx: &GpuContext, p: &HoleParams) -> GpuResult<Self> {
        p.validate().map_err(invalid)?;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let perm: Vec<u32> = Perlin::new(p.seed).perm().iter().map(|&v| v as u32).collect();
        let mut tables = [0f32; 16 + MAX_OCTAVES];
        for k in 0..8 {
            let a = k as f32 * std::f32::consts::FRAC_PI_4;
            tables[2 * k] = a.cos();
            tables[2 * k + 1] = a.sin();
        }
        for i in 0..MAX_OCTAVES {
            tables[16 + i] = p.persistence.powi(i as i32);
        }
        Ok(Self {
            perm: ctx.buffer_from("perlin permutation", storage, &perm)?,
            tables: ctx.buffer_from("perlin gradients and octave weights", storage, &tables)?,
            seed: p.seed,
            octaves: p.octaves,
            persistence: p.persistence,
        })
    }

    fn check(&self, p: &HoleParams) -> Result<(), ShaftsError> {
        p.validate()?;
        if (p.seed, p.octaves, p.persistence) != (self.seed, self.octaves, self.persistence) {
            return param(format!(
                "hole params (seed {}, octaves {}, persistence {}) differ from the uploaded noise tables' \
                 (seed {}, octaves {}, persistence {})",
                p.seed, p.octaves, p.persistence, self.seed, self.octaves, self.persistence
            ));
        }
        Ok(())
    }
}

fn check_angle(angle: Option<f32>) -> Result<(), ShaftsError> {
    match angle {
        Some(a) if !a.is_finite() => param(format!("holes animation angle {a} is not finite")),
        _ => Ok(()),
    }
}

/// The hole map and the fBm values it thresholded.
pub struct HoleMapOutput {
    pub holes: Map,
    pub noise: Map,
    pub timings: Vec<Timing>,
}

/// Holes on chosen objects: their holed shadow map and the scattering shadow map.
pub struct ObjectHolesOutput {
    pub holes: Map,
    /// max(objects, holes).
    pub holed_objects: Map,
    /// min(rest of the scene, holed objects).
    pub shadow_map: Map,
    pub timings: Vec<Timing>,
}

pub struct HolesPass {
    holes: ComputePipeline,
    compose: ComputePipeline,
}

impl HolesPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let holes =
            ComputePipeline::over_storage_buffers(ctx, shaders::SHAFTS_HOLES_COMP, 4, PushBlock::of::<HolesPush>())?;
        let compose = ComputePipeline::over_storage_buffers(
            ctx,
            shaders::SHAFTS_COMPOSE_COMP,
            3,
            PushBlock::of::<ComposePush>(),
        )?;
        Ok(Self { holes, compose })
    }

    /// Records the hole map H of Eq. 5.4 (1 = hole) into `holes` and, when given, the fBm
    /// N into `noise`; `angle` = Some(a) selects the animated lookup. Span "hole map" or
    /// "hole map animated".
    pub fn record_hole_map<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (tables, p): (&'a GpuNoiseTables, &HoleParams),
        angle: Option<f32>,
        holes: &'a GpuMap,
        noise: Option<&'a GpuMap>,
    ) -> GpuResult<()> {
        tables.check(p).map_err(invalid)?;
        check_angle(angle).map_err(invalid)?;
        let mut maps = vec![("holes", holes)];
        maps.extend(noise.map(|n| ("noise", n)));
        check_maps(f.ctx(), &maps)?;
        // Without a noise output the (never written) binding aliases the hole map.
        let noise_buf = noise.unwrap_or(holes);
        let rot = glam::Vec2::from_angle(angle.unwrap_or(0.0));
        let push = HolesPush {
            width: holes.width,
            height: holes.height,
            octaves: p.octaves,
            flags: if angle.is_some() { ANIMATED } else { 0 } | if noise.is_some() { WRITE_NOISE } else { 0 },
            grid: p.grid,
            frequency: p.frequency,
            center: 0.5 * p.grid * p.frequency,
            cos_a: rot.x,
            sin_a: rot.y,
            threshold: p.threshold,
        };
        let t = f.begin_span(if angle.is_some() {
            "hole map animated"
        } else {
            "hole map"
        })?;
        let buffers = [&tables.perm, &tables.tables, &holes.buffer, &noise_buf.buffer];
        dispatch(f, &self.holes, &buffers, &push, (holes.width, holes.height))?;
        f.end_span(t);
        Ok(())
    }

    /// Records `output` = op(`a`, `b`) texel by texel. Span "apply holes (max)" or
    /// "compose (min)".
    pub fn record_compose<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (a, b, output): (&'a GpuMap, &'a GpuMap, &'a GpuMap),
        op: Compose,
    ) -> GpuResult<()> {
        check_maps(f.ctx(), &[("a", a), ("b", b), ("output", output)])?;
        let push = ComposePush {
            width: a.width,
            height: a.height,
            take_max: (op == Compose::Max) as u32,
            pad: 0,
        };
        let t = f.begin_span(if op == Compose::Max {
            "apply holes (max)"
        } else {
            "compose (min)"
        })?;
        let buffers = [&a.buffer, &b.buffer, &output.buffer];
        dispatch(f, &self.compose, &buffers, &push, (a.width, a.height))?;
        f.end_span(t);
        Ok(())
    }

    /// Records holes restricted to chosen objects: the hole map into `holes`,
    /// `holed` = max(`objects`, holes) and `output` = min(`rest`, holed), where `objects`
    /// is the shadow map of the chosen objects alone and `rest` that of everything else.
    pub fn record_holes_on_objects<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (tables, p): (&'a GpuNoiseTables, &HoleParams),
        angle: Option<f32>,
        (objects, rest): (&'a GpuMap, &'a GpuMap),
        (holes, holed, output): (&'a GpuMap, &'a GpuMap, &'a GpuMap),
    ) -> GpuResult<()> {
        tables.check(p).map_err(invalid)?;
        check_angle(angle).map_err(invalid)?;
        let maps = [
            ("objects", objects),
            ("rest", rest),
            ("holes", holes),
            ("holed", holed),
            ("output", output),
        ];
        check_maps(f.ctx(), &maps)?;
        self.record_hole_map(f, (tables, p), angle, holes, None)?;
        self.record_compose(f, (objects, holes, holed), Compose::Max)?;
        self.record_compose(f, (rest, holed, output), Compose::Min)
    }

    /// The `width`×`height` hole map and its noise, read back.
    pub fn run_hole_map(
        &self,
        ctx: &GpuContext,
        width: u32,
        height: u32,
        p: &HoleParams,
        angle: Option<f32>,
    ) -> GpuResult<HoleMapOutput> {
        check_size(width, height).map_err(invalid)?;
        check_angle(angle).map_err(invalid)?;
        let tables = GpuNoiseTables::upload(ctx, p)?;
        let mut holes = GpuMap::new(ctx, "hole map", width, height)?;
        let mut noise = GpuMap::new(ctx, "hole noise", width, height)?;
        let done = Frame::run(ctx, |f| {
            self.record_hole_map(f, (&tables, p), angle, &holes, Some(&noise))
        })?;
        Ok(HoleMapOutput {
            holes: holes.download(ctx)?,
            noise: noise.download(ctx)?,
            timings: done.timings,
        })
    }

    /// Holes in the chosen `objects`' shadow map composed with the `rest` of the scene
    /// (both the same size), in one submission.
    pub fn run_holes_on_objects(
        &self,
        ctx: &GpuContext,
        rest: &Map,
        objects: &Map,
        p: &HoleParams,
        angle: Option<f32>,
    ) -> GpuResult<ObjectHolesOutput> {
        if (rest.width, rest.height) != (objects.width, objects.height) {
            return Err(invalid(ShaftsError::Param(format!(
                "map sizes {}x{} and {}x{} differ",
                rest.width, rest.height, objects.width, objects.height
            ))));
        }
        check_angle(angle).map_err(invalid)?;
        let tables = GpuNoiseTables::upload(ctx, p)?;
        let (w, h) = (rest.width, rest.height);
        let objects = GpuMap::upload(ctx, "holes objects", objects)?;
        let rest = GpuMap::upload(ctx, "holes rest", rest)?;
        let mut holes = GpuMap::new(ctx, "hole map", w, h)?;
        let mut holed = GpuMap::new(ctx, "holed objects", w, h)?;
        let mut output = GpuMap::new(ctx, "holed shadow map", w, h)?;
        let done = Frame::run(ctx, |f| {
            self.record_holes_on_objects(f, (&tables, p), angle, (&objects, &rest), (&holes, &holed, &output))
        })?;
        Ok(ObjectHolesOutput {
            holes: holes.download(ctx)?,
            holed_objects: holed.download(ctx)?,
            shadow_map: output.download(ctx)?,
            timings: done.timings,
        })
    }
}
