//! Light-map optimization on the GPU (seed §5.4.2), matching [`LightTransport`]:
//! - weights: one pass over every (ray, step) stores its light-map texel and weight w_kj
//!   (the sparse T, rays × steps entries), so the operators below only read them;
//! - T x: one thread per ray sums its steps in order (as `apply`);
//! - Tᵀ b: float atomics are unavailable, so a scatter pass adds w_kj b_k to its texel
//!   as 64-bit fixed point with scale 2^[`FIXED_POINT_BITS`] (quantum 2.3e-10) by
//!   `atomicAdd`, and a resolve pass converts to f32 and clears. Range check: a
//!   contribution of magnitude ≥ 2^31 / entries would let a sum overflow int64; such a
//!   contribution is dropped and flags an overflow, reported as an error;
//! - CGLS as `solve`, all on the GPU: dot products by a one-workgroup reduction, the
//!   scalars α, β, γ and the stop test in a one-thread pass (so iterations need no
//!   readback), axpy passes. The host submits chunks of [`CG_CHUNK`] iterations and reads
//!   only the done flag between them. Dots are f32 (the CPU's are f64).

use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, PushBlock, Timing, shaders};

use super::gpu_map::GpuMap;
use super::gpu_util::{dispatch, invalid, storage, storage_from};
use super::lightmap::LightTransport;

pub const FIXED_POINT_BITS: u32 = 32;
/// CG iterations per submission.
pub const CG_CHUNK: usize = 16;
/// Most (ray, step) entries: one dispatch of 65535 groups of 64.
pub const MAX_ENTRIES: u64 = 65535 * 64;
/// Scalar slots of the CG state buffer (see glsl/shafts/cg_scalars.comp).
const S_DONE: usize = 8;
const S_ITER: usize = 9;
const S_LEN: usize = 10;

/// T on the GPU: the stored weights and the Tᵀ accumulator.
pub struct GpuLightTransport {
    idx: Buffer,
    weights: Buffer,
    acc: Buffer,
    overflow: Buffer,
    pub rays: u32,
    pub steps: u32,
    pub texels: u32,
    /// Per-contribution magnitude limit of the fixed-point scatter.
    pub limit: f32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct WeightsPush {
    view_proj: [f32; 16],
    light_bias: [f32; 4],
    sizes: [u32; 4],
    counts: [u32; 4],
    medium: [f32; 4],
}
crate::push_constants!(WeightsPush {
    view_proj,
    light_bias,
    sizes,
    counts,
    medium
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push4 {
    a: u32,
    b: u32,
    c: u32,
    d: u32,
}
crate::push_constants!(Push4 { a, b, c, d });

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ScatterPush {
    steps: u32,
    nrays: u32,
    limit: f32,
    pad: u32,
}
crate::push_constants!(ScatterPush {
    steps,
    nrays,
    limit,
    pad
});

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ScalarPush {
    phase: u32,
    tol2: f32,
}
crate::push_constants!(ScalarPush { phase, tol2 });

/// Outcome of [`LightMapPass::solve`].
#[derive(Clone, Debug)]
pub struct GpuSolution {
    pub x: Vec<f32>,
    /// ‖b − Tx‖ before each iteration and after the last.
    pub residuals: Vec<f64>,
    pub iterations: usize,
    pub timings: Vec<Timing>,
}

pub struct LightMapPass {
    weights: ComputePipeline,
    apply: ComputePipeline,
    scatter: ComputePipeline,
    resolve: ComputePipeline,
    dot: ComputePipeline,
    scalars: ComputePipeline,
    vec: ComputePipeline,
}

fn f32_vec(ctx: &GpuContext, name: &str, data: &[f32]) -> GpuResult<Buffer> {
    let mut b = storage(ctx, name, (data.len() * 4) as u64)?;
    ctx.upload(&mut b, 0, data)?;
    Ok(b)
}

impl LightMapPass {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let k = |spirv: &[u32], n: u32, push: PushBlock| ComputePipeline::over_storage_buffers(ctx, spirv, n, push);
        Ok(Self {
            weights: k(shaders::SHAFTS_LM_WEIGHTS_COMP, 4, PushBlock::of::<WeightsPush>())?,
            apply: k(shaders::SHAFTS_LM_APPLY_COMP, 5, PushBlock::of::<Push4>())?,
            scatter: k(shaders::SHAFTS_LM_SCATTER_COMP, 5, PushBlock::of::<ScatterPush>())?,
            resolve: k(shaders::SHAFTS_LM_RESOLVE_COMP, 2, PushBlock::of::<u32>())?,
            dot: k(shaders::SHAFTS_DOT_COMP, 3, PushBlock::of::<[u32; 2]>())?,
            scalars: k(shaders::SHAFTS_CG_SCALARS_COMP, 2, PushBlock::of::<ScalarPush>())?,
            vec: k(shaders::SHAFTS_CG_VEC_COMP, 6, PushBlock::of::<Push4>())?,
        })
    }

    /// Uploads the shadow map and rays of `lt` and computes its weights on the GPU.
    pub fn build(&self, ctx: &GpuContext, lt: &LightTransport) -> GpuResult<GpuLightTransport> {
        let (rays, steps) = (lt.rays.len() as u64, lt.steps as u64);
        let entries = rays * steps;
        if rays == 0 || steps == 0 || entries > MAX_ENTRIES {
            return invalid(format!(
                "light transport of {rays} rays × {steps} steps: entries must be 1..={MAX_ENTRIES}"
            ));
        }
        // lm_apply.comp loops once per step; lavapipe ends every loop of an invocation after
        // 65,535.
        if steps > 60_000 && ctx.info().has_loop_limit() {
            return invalid(format!(
                "light transport of {steps} steps per ray: at most 60000 on lavapipe ({}), which stops a shader \
                 after 65,535 loop iterations",
                ctx.info().name
            ));
        }
        lt.medium.validate().map_err(|e| GpuError::Invalid(e.to_string()))?;
        if !lt.bias.is_finite() {
            return invalid(format!("shadow bias {} is not finite", lt.bias));
        }
        let texels = lt.width as u64 * lt.height as u64;
        // Each of dot.comp's 256 threads loops over 1/256 of a CG vector: texels, or rays (at
        // most MAX_ENTRIES, 16,384 trips).
        if texels > 60_000 * 256 && ctx.info().has_loop_limit() {
            return invalid(format!(
                "light map of {}×{} texels: at most {} texels on lavapipe ({}), which stops a shader \
                 after 65,535 loop iterations",
                lt.width,
                lt.height,
                60_000 * 256,
                ctx.info().name
            ));
        }
        let ray_data: Vec<[f32; 8]> = lt
            .rays
            .iter()
            .map(|r| {
                [
                    r.origin.x, r.origin.y, r.origin.z, r.length, r.dir.x, r.dir.y, r.dir.z, 0.0,
                ]
            })
            .collect();
        let ray_buf = storage_from(ctx, "lightmap rays", &ray_data)?;
        let shadow = GpuMap::upload(ctx, "lightmap shadow depth", &lt.sm.depth)?;
        let t = GpuLightTransport {
            idx: storage(ctx, "lightmap texel per entry", entries * 4)?,
            weights: storage(ctx, "lightmap weight per entry", entries * 4)?,
            acc: storage(ctx, "lightmap fixed-point accumulator", texels * 8)?,
            overflow: storage(ctx, "lightmap overflow flag", 4)?,
            rays: rays as u32,
            steps: steps as u32,
            texels: texels as u32,
            limit: 2f32.powi(31) / entries as f32,
        };
        let l = &lt.sm.light;
        let push = WeightsPush {
            view_proj: l.view_proj.to_cols_array(),
            light_bias: [l.dir.x, l.dir.y, l.dir.z, lt.bias],
            sizes: [lt.sm.depth.width, lt.sm.depth.height, lt.width, lt.height],
            counts: [lt.steps, rays as u32, 0, 0],
            medium: [lt.medium.sigma_t, lt.medium.albedo, lt.medium.g, 0.0],
        };
        Frame::run(ctx, |f| {
            f.fill(&t.acc, 0);
            f.fill(&t.overflow, 0);
            let buffers = [&ray_buf, &shadow.buffer, &t.idx, &t.weights];
            dispatch(f, &self.weights, &buffers, &push, (entries as u32, 1), (64, 1))
        })?;
        Ok(t)
    }

    fn rec_apply<'a>(
        &'a self,
        f: &mut Frame<'a>,
        t: &'a GpuLightTransport,
        x: &'a Buffer,
        residual_of: Option<&'a Buffer>,
        out: &'a Buffer,
    ) -> GpuResult<()> {
        let push = Push4 {
            a: t.steps,
            b: t.rays,
            c: residual_of.is_some() as u32,
            d: 0,
        };
        let buffers = [&t.idx, &t.weights, x, residual_of.unwrap_or(x), out];
        dispatch(f, &self.apply, &buffers, &push, (t.rays, 1), (64, 1))
    }

    fn rec_apply_t<'a>(
        &'a self,
        f: &mut Frame<'a>,
        t: &'a GpuLightTransport,
        b: &'a Buffer,
        out: &'a Buffer,
    ) -> GpuResult<()> {
        let push = ScatterPush {
            steps: t.steps,
            nrays: t.rays,
            limit: t.limit,
            pad: 0,
        };
        let buffers = [&t.idx, &t.weights, b, &t.acc, &t.overflow];
        dispatch(f, &self.scatter, &buffers, &push, (t.rays * t.steps, 1), (64, 1))?;
        dispatch(f, &self.resolve, &[&t.acc, out], &t.texels, (t.texels, 1), (64, 1))
    }

    /// Records out = T x (span "shafts light map T x").
    pub fn record_apply<'a>(
        &'a self,
        f: &mut Frame<'a>,
        t: &'a GpuLightTransport,
        x: &'a Buffer,
        out: &'a Buffer,
    ) -> GpuResult<()> {
        let s = f.begin_span("shafts light map T x")?;
        self.rec_apply(f, t, x, None, out)?;
        f.end_span(s);
        Ok(())
    }

    /// Records out = Tᵀ b (span "shafts light map Tᵀ b").
    pub fn record_apply_t<'a>(
        &'a self,
        f: &mut Frame<'a>,
        t: &'a GpuLightTransport,
        b: &'a Buffer,
        out: &'a Buffer,
    ) -> GpuResult<()> {
        let s = f.begin_span("shafts light map Tᵀ b")?;
        self.rec_apply_t(f, t, b, out)?;
        f.end_span(s);
        Ok(())
    }

    pub fn check_overflow(&self, ctx: &GpuContext, t: &mut GpuLightTransport) -> GpuResult<()> {
        let f = ctx.readback::<u32>(&mut t.overflow, 0, 1)?[0];
        if f != 0 {
            ctx.upload(&mut t.overflow, 0, &[0u32])?;
            return invalid(format!(
                "Tᵀ b: a contribution |w·b| ≥ {} exceeds the fixed-point range (scale 2^{FIXED_POINT_BITS})",
                t.limit
            ));
        }
        Ok(())
    }

    fn check_len(what: &str, v: &[f32], n: u32) -> GpuResult<()> {
        if v.len() != n as usize {
            return invalid(format!("{what} has {} values, expected {n}", v.len()));
        }
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return invalid(format!("{what}[{k}] is not finite"));
        }
        Ok(())
    }

    /// T x for a light map `x`.
    pub fn apply(&self, ctx: &GpuContext, t: &GpuLightTransport, x: &[f32]) -> GpuResult<(Vec<f32>, Vec<Timing>)> {
        Self::check_len("light map x", x, t.texels)?;
        let xb = f32_vec(ctx, "lightmap x", x)?;
        let mut out = storage(ctx, "lightmap T x", t.rays as u64 * 4)?;
        let done = Frame::run(ctx, |f| self.record_apply(f, t, &xb, &out))?;
        Ok((ctx.readback(&mut out, 0, t.rays as usize)?, done.timings))
    }

    /// Tᵀ b for ray values `b`.
    pub fn apply_t(
        &self,
        ctx: &GpuContext,
        t: &mut GpuLightTransport,
        b: &[f32],
    ) -> GpuResult<(Vec<f32>, Vec<Timing>)> {
        Self::check_len("ray values b", b, t.rays)?;
        let bb = f32_vec(ctx, "lightmap b", b)?;
        let mut out = storage(ctx, "lightmap Tᵀ b", t.texels as u64 * 4)?;
        let done = Frame::run(ctx, |f| self.record_apply_t(f, t, &bb, &out))?;
        self.check_overflow(ctx, t)?;
        Ok((ctx.readback(&mut out, 0, t.texels as usize)?, done.timings))
    }

    /// CGLS for min ½‖T x − b‖² from `x0`, as [`LightTransport::solve`]: until
    /// ‖Tᵀ r‖ ≤ tol · ‖Tᵀ b‖ or `max_iter` iterations.
    pub fn solve(
        &self,
        ctx: &GpuContext,
        t: &mut GpuLightTransport,
        b: &[f32],
        x0: &[f32],
        max_iter: usize,
        tol: f64,
    ) -> GpuResult<GpuSolution> {
        Self::check_len("ray values b", b, t.rays)?;
        Self::check_len("initial light map x0", x0, t.texels)?;
        if !(tol.is_finite() && tol >= 0.0) || max_iter > 1 << 20 {
            return invalid(format!("CG tol {tol} must be finite ≥ 0, max_iter {max_iter} ≤ 2^20"));
        }
        let (nt, nr) = (t.texels, t.rays);
        let x = f32_vec(ctx, "cg x", x0)?;
        let bb = f32_vec(ctx, "cg b", b)?;
        let mut xb = x;
        let p = storage(ctx, "cg p", nt as u64 * 4)?;
        let s = storage(ctx, "cg s", nt as u64 * 4)?;
        let r = storage(ctx, "cg r", nr as u64 * 4)?;
        let q = storage(ctx, "cg q", nr as u64 * 4)?;
        let mut sc = f32_vec(ctx, "cg scalars", &[0.0; S_LEN])?;
        let mut res = storage(ctx, "cg residuals", (max_iter as u64 + 1) * 4)?;
        let tol2 = (tol * tol) as f32;
        let n = nt.max(nr);
        let mut timings = Vec::new();
        {
            let (t, xb, bb) = (&*t, &xb, &bb);
            let mut f = Frame::begin(ctx)?;
            let span = f.begin_span("shafts CG start")?;
            self.rec_apply_t(&mut f, t, bb, &s)?;
            self.cg_dot(&mut f, (&s, &s, &sc), nt, 4)?;
            self.rec_apply(&mut f, t, xb, Some(bb), &r)?;
            self.rec_apply_t(&mut f, t, &r, &s)?;
            self.cg_vec(&mut f, [xb, &p, &r, &q, &s, &sc], (nt, nr, n), 2)?;
            self.cg_dot(&mut f, (&s, &s, &sc), nt, 0)?;
            self.cg_dot(&mut f, (&r, &r, &sc), nr, 3)?;
            self.cg_scalars(&mut f, (&sc, &res), 0, tol2)?;
            f.end_span(span);
            timings.extend(f.submit()?.timings);
        }
        let mut recorded = 0;
        while recorded < max_iter {
            let chunk = CG_CHUNK.min(max_iter - recorded);
            {
                let (t, xb) = (&*t, &xb);
                let mut f = Frame::begin(ctx)?;
                let span = f.begin_span("shafts CG iterations")?;
                for _ in 0..chunk {
                    self.rec_apply(&mut f, t, &p, None, &q)?;
                    self.cg_dot(&mut f, (&q, &q, &sc), nr, 1)?;
                    self.cg_scalars(&mut f, (&sc, &res), 1, tol2)?;
                    self.cg_vec(&mut f, [xb, &p, &r, &q, &s, &sc], (nt, nr, n), 0)?;
                    self.rec_apply_t(&mut f, t, &r, &s)?;
                    self.cg_dot(&mut f, (&s, &s, &sc), nt, 2)?;
                    self.cg_dot(&mut f, (&r, &r, &sc), nr, 3)?;
                    self.cg_scalars(&mut f, (&sc, &res), 2, tol2)?;
                    self.cg_vec(&mut f, [xb, &p, &r, &q, &s, &sc], (nt, nr, n), 1)?;
                }
                f.end_span(span);
                timings.extend(f.submit()?.timings);
            }
            recorded += chunk;
            if ctx.readback::<f32>(&mut sc, 0, S_LEN)?[S_DONE] != 0.0 {
                break;
            }
        }
        self.check_overflow(ctx, t)?;
        let iterations = ctx.readback::<f32>(&mut sc, 0, S_LEN)?[S_ITER] as usize;
        let residuals = ctx
            .readback::<f32>(&mut res, 0, iterations + 1)?
            .into_iter()
            .map(f64::from)
            .collect();
        Ok(GpuSolution {
            x: ctx.readback(&mut xb, 0, nt as usize)?,
            residuals,
            iterations,
            timings,
        })
    }

    /// The dot product of `a` and `b` (`len` values) into scalar `slot` of `sc`.
    fn cg_dot<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (a, b, sc): (&'a Buffer, &'a Buffer, &'a Buffer),
        len: u32,
        slot: u32,
    ) -> GpuResult<()> {
        dispatch(f, &self.dot, &[a, b, sc], &[len, slot], (1, 1), (1, 1))
    }

    /// The CG scalars of `phase` (α, β, γ and the stop test) from `sc`, residuals into `res`.
    fn cg_scalars<'a>(
        &'a self,
        f: &mut Frame<'a>,
        (sc, res): (&'a Buffer, &'a Buffer),
        phase: u32,
        tol2: f32,
    ) -> GpuResult<()> {
        dispatch(
            f,
            &self.scalars,
            &[sc, res],
            &ScalarPush { phase, tol2 },
            (1, 1),
            (1, 1),
        )
    }

    /// The CG vector update of `phase` over x, p, r, q, s with the scalars.
    fn cg_vec<'a>(
        &'a self,
        f: &mut Frame<'a>,
        v: [&'a Buffer; 6],
        (nt, nr, n): (u32, u32, u32),
        phase: u32,
    ) -> GpuResult<()> {
        let push = Push4 {
            a: nt,
            b: nr,
            c: phase,
            d: 0,
        };
        dispatch(f, &self.vec, &v, &push, (n, 1), (64, 1))
    }
}
