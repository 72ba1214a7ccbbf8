//! VPL generation on the GPU (glsl/radiosity/vpl.comp + vpl_scan.comp), the twin of
//! [`super::vpl::generate_vpls_cpu`]: one thread per light-ray slot writes its VPLs to fixed
//! slots, a two-level prefix sum over the per-slot counts gives each VPL its index in
//! (slot, bounce) order, and a scatter copies them into the output buffer up to its
//! capacity. The header (`count, total, capacity, overflow`) stays on the GPU as well.

use super::RadiosityPass;
use super::gpu_scene::{DagRef, GiScene, Push, addr, device_buffer, params, v4};
use super::vpl::{LightFrame, Vpl, VplOptions, light_frame};
use crate::dag::Dag;
use crate::gpu::{Buffer, Frame, GpuContext, GpuError, GpuResult, LoopGuard, Timing};
use crate::passes::megaviews::View;
use crate::passes::megaviews::gpu_view_tree::GpuMadeViews;

/// Every VPL's half field of view: a hemisphere (vpl.comp writes the same f32).
pub const VPL_PHI: f32 = std::f32::consts::FRAC_PI_2;

/// `Params` of glsl/radiosity/vpl.comp and vpl_scan.comp (std430).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct VplParams {
    dag: DagRef,
    slots: u64,
    counts: u64,
    offsets: u64,
    blocks: u64,
    out: u64,
    header: u64,
    /// The [`LoopGuard`] flag (vpl.comp).
    guard: u64,
    /// w = 1 for a spot (see [`LightFrame`]).
    corner: [f32; 4],
    /// w: a spot's cos α.
    du: [f32; 4],
    dv: [f32; 4],
    dir: [f32; 4],
    flux: [f32; 4],
    side: u32,
    tiles_x: u32,
    n_slots: u32,
    bounces: u32,
    seed_mix: u32,
    capacity: u32,
    n_blocks: u32,
    pad1: u32,
}
const _: () = assert!(std::mem::offset_of!(VplParams, corner) == 176);
const _: () = assert!(std::mem::offset_of!(VplParams, side) == 256);
const _: () = assert!(std::mem::size_of::<VplParams>() == 288);

/// Slots per block of the prefix sum (`BLOCK` in vpl_scan.comp).
const SCAN_BLOCK: u32 = 1024;

/// VPLs on the GPU: `buffer` holds `count` [`Vpl`]s (64 bytes each, the MegaViews views:
/// position at byte 0, φ at 12, direction at 16) in (light-ray slot, bounce) order.
pub struct GpuVpls {
    pub buffer: Buffer,
    /// `[count, total, capacity, overflow]` as u32 (the GPU counter).
    pub header: Buffer,
    /// The header's fields, once read ([`GpuVpls::read_header`]); until then `count` is 0
    /// and later passes of the same submission read the count on the GPU.
    pub count: u32,
    pub total: u32,
    pub capacity: u32,
    /// VPLs dropped because the buffer was full.
    pub overflow: u32,
    pub frame: LightFrame,
    pub timings: Vec<Timing>,
    /// Whether the header has been read.
    pub known: bool,
    /// The generation's params, descriptor sets and temporaries (alive until it has run).
    work: Option<VplWork>,
}

struct VplWork {
    params: Buffer,
    /// Slots, counts, offsets, block sums.
    temporaries: [Buffer; 4],
    n_blocks: u32,
    guard: LoopGuard,
}

impl GpuVpls {
    /// Reads the header after the submission that generated the VPLs.
    pub fn read_header(&mut self, ctx: &GpuContext) -> GpuResult<()> {
        if let Some(w) = &mut self.work {
            w.guard.check(ctx, "vpl trace")?;
        }
        let h: Vec<u32> = ctx.readback(&mut self.header, 0, 4)?;
        (self.count, self.total, self.capacity, self.overflow) = (h[0], h[1], h[2], h[3]);
        self.known = true;
        Ok(())
    }

    /// The VPLs, read back (after [`GpuVpls::read_header`]).
    pub fn read(&mut self, ctx: &GpuContext) -> GpuResult<Vec<Vpl>> {
        if !self.known {
            return Err(GpuError::Invalid("the VPL count has not been read yet".into()));
        }
        ctx.readback(&mut self.buffer, 0, self.count as usize)
    }

    /// Their MegaViews views, read back.
    pub fn views(&mut self, ctx: &GpuContext) -> GpuResult<Vec<View>> {
        Ok(super::vpl::views(&self.read(ctx)?))
    }

    /// The most VPLs later passes may read: the count once known, else the capacity.
    pub fn bound(&self) -> u32 {
        if self.known { self.count } else { self.capacity }
    }

    /// The VPLs as views the GPU made, for a MegaViews hierarchy built in the same
    /// submission ([`crate::passes::megaviews::GpuViews::for_gpu_made`]).
    pub fn made_views(&self) -> GpuResult<GpuMadeViews> {
        Ok(GpuMadeViews {
            records: addr(&self.buffer)?,
            stride: 16,
            count: addr(&self.header)?,
            capacity: self.capacity,
            phi: VPL_PHI,
        })
    }
}

impl RadiosityPass {
    /// Generates VPLs for `dag` (uploaded as `scene`) on the GPU and reads the header. The
    /// light grid is computed on the host from `dag` ([`light_frame`]); everything else runs
    /// on the GPU.
    pub fn generate_vpls(&self, ctx: &GpuContext, scene: &GiScene, dag: &Dag, opts: &VplOptions) -> GpuResult<GpuVpls> {
        let mut v = self.prepare_vpls(ctx, scene, dag, opts)?;
        let mut f = Frame::begin(ctx)?;
        self.record_vpls(&mut f, scene, &v)?;
        v.timings = f.submit()?.timings;
        v.read_header(ctx)?;
        Ok(v)
    }

    /// The buffers and params of a VPL generation, to be recorded with [`Self::record_vpls`].
    pub fn prepare_vpls(&self, ctx: &GpuContext, scene: &GiScene, dag: &Dag, opts: &VplOptions) -> GpuResult<GpuVpls> {
        let f = light_frame(dag, opts)?;
        let capacity = opts.capacity();
        let b = opts.bounces;
        let n_blocks = f.slots.div_ceil(SCAN_BLOCK);
        let slots = device_buffer(ctx, "vpl slots", f.slots as u64 * b as u64 * 64)?;
        let counts = device_buffer(ctx, "vpl counts", f.slots as u64 * 4)?;
        let offsets = device_buffer(ctx, "vpl offsets", f.slots as u64 * 4)?;
        let blocks = device_buffer(ctx, "vpl block sums", n_blocks as u64 * 4)?;
        let out = device_buffer(ctx, "vpls", capacity as u64 * 64)?;
        let header = device_buffer(ctx, "vpl header", 16)?;
        let guard = LoopGuard::new(ctx)?;
        let p = VplParams {
            dag: scene.dag,
            slots: addr(&slots)?,
            counts: addr(&counts)?,
            offsets: addr(&offsets)?,
            blocks: addr(&blocks)?,
            out: addr(&out)?,
            header: addr(&header)?,
            guard: guard.address(),
            corner: v4(f.corner, f.spot_cos.is_some() as u32 as f32),
            du: v4(f.du, f.spot_cos.unwrap_or(0.0)),
            dv: v4(f.dv, 0.0),
            dir: v4(f.dir, f.grid_max),
            flux: v4(f.flux, opts.push_off),
            side: f.side,
            tiles_x: f.tiles_x,
            n_slots: f.slots,
            bounces: b,
            seed_mix: f.seed_mix,
            capacity,
            n_blocks,
            pad1: 0,
        };
        let pbuf = params(ctx, "vpl params", &p)?;
        Ok(GpuVpls {
            buffer: out,
            header,
            count: 0,
            total: 0,
            capacity,
            overflow: 0,
            frame: f,
            timings: Vec::new(),
            known: false,
            work: Some(VplWork {
                params: pbuf,
                temporaries: [slots, counts, offsets, blocks],
                n_blocks,
                guard,
            }),
        })
    }

    /// Records the generation (spans "vpl trace", "vpl compact") of VPLs prepared for `scene`.
    pub fn record_vpls<'a>(&'a self, f: &mut Frame<'a>, scene: &'a GiScene, v: &'a GpuVpls) -> GpuResult<()> {
        let w = v
            .work
            .as_ref()
            .ok_or_else(|| GpuError::Invalid("these VPLs were not prepared for recording".into()))?;
        let slots = v.frame.slots as u64;
        // Every pass may write the scratch arrays, the VPLs and the header.
        let written = w.temporaries.iter().chain([&v.buffer, &v.header, w.guard.buffer()]);
        f.fill(&v.header, 0);
        let t = f.begin_span("vpl trace")?;
        f.compute(&self.vpl)
            .buffer(0, &w.params)
            .reads_all(scene.buffers())
            .writes_all(written.clone())
            .push(&[0u32; 4] as &Push)
            .dispatch_for((slots, 1), (64, 1))?;
        f.end_span(t);
        let t = f.begin_span("vpl compact")?;
        for (mode, n) in [(0u32, w.n_blocks as u64), (1, 1), (2, slots)] {
            f.compute(&self.vpl_scan)
                .buffer(0, &w.params)
                .writes_all(written.clone())
                .push(&[mode, 0, 0, 0])
                .dispatch_for((n, 1), (64, 1))?;
        }
        f.end_span(t);
        Ok(())
    }
}
