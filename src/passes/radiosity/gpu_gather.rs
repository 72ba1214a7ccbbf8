//! The G-buffer, the gathering, the bilateral filter and the composite on the GPU
//! (glsl/radiosity/{gbuffer,groups,gather,bilateral}.comp), twins of [`super::gather`].

use super::gather::{GBuffer, GPixel, GROUP, GatherParams, GiImage};
use super::gpu_scene::{DagRef, GiScene, addr, device_buffer, params, v4};
use super::vpl::Light;
use super::{GpuVpls, RadiosityError, RadiosityOptions, RadiosityPass, maps};
use crate::camera::Camera;
use crate::gpu::{Buffer, Frame, GpuContext, GpuError, GpuResult, LoopGuard, Timing, Transient, vk};
use crate::passes::megaviews::paraboloid::pixel_angle_bound;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GBufferParams {
    dag: DagRef,
    out: u64,
    eye: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    /// xyz towards the light (a sun) or the spot's −axis; w = 1 for a spot.
    light: [f32; 4],
    /// xyz the spot's position, w cos of its half angle.
    spot: [f32; 4],
    width: u32,
    height: u32,
    tan_half: f32,
    aspect: f32,
    /// The [`LoopGuard`] flag.
    guard: u64,
}
const _: () = assert!(std::mem::offset_of!(GBufferParams, eye) == 128);
const _: () = assert!(std::mem::size_of::<GBufferParams>() == 248);

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GroupsParams {
    views: u64,
    groups: u64,
    supers: u64,
    n_views: u32,
    n_groups: u32,
    n_supers: u32,
    pad: u32,
    /// A u32 view count on the GPU (the VPL header), or 0: `n_views`.
    count: u64,
}
const _: () = assert!(std::mem::size_of::<GroupsParams>() == 48);

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GatherGpuParams {
    pixels: u64,
    vpls: u64,
    groups: u64,
    supers: u64,
    maps: u64,
    out: u64,
    width: u32,
    height: u32,
    n_vpl: u32,
    n_groups: u32,
    n_supers: u32,
    samples: u32,
    res: u32,
    culling: u32,
    cutoff: f32,
    clamp2: f32,
    depth_bias: f32,
    slope_bias: f32,
    pab: f32,
    seed_mix: u32,
    /// A u32 VPL count on the GPU (the VPL header), or 0: `n_vpl`.
    count_addr: u64,
    /// The [`LoopGuard`] flag.
    guard: u64,
}
const _: () = assert!(std::mem::size_of::<GatherGpuParams>() == 120);

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct BilateralParams {
    pixels: u64,
    input: u64,
    filtered: u64,
    color: u64,
    light: [f32; 4],
    background: [f32; 4],
    width: u32,
    height: u32,
    radius: u32,
    enabled: u32,
    sigma_s: f32,
    sigma_d: f32,
    normal_power: f32,
    pad: f32,
}
const _: () = assert!(std::mem::size_of::<BilateralParams>() == 96);

/// A G-buffer on the GPU ([`GPixel`] per pixel, row-major).
pub struct GpuGBuffer {
    pub buffer: Buffer,
    pub camera: Camera,
    pub timings: Vec<Timing>,
}

impl GpuGBuffer {
    pub fn read(&mut self, ctx: &GpuContext) -> GpuResult<GBuffer> {
        let n = (self.camera.width * self.camera.height) as usize;
        Ok(GBuffer {
            camera: self.camera,
            pixels: ctx.readback::<GPixel>(&mut self.buffer, 0, n)?,
        })
    }
}

/// A view array's two-level grouping (see [`super::gather::build_hierarchy`]), in buffers of
/// the frame that recorded it.
pub(crate) struct GpuGroups {
    pub groups: Transient,
    pub supers: Transient,
    pub n_groups: u32,
    pub n_supers: u32,
}

/// A G-buffer's params, to be recorded with [`RadiosityPass::record_gbuffer`].
pub struct GBufferWork {
    gb: GpuGBuffer,
    params: Buffer,
    guard: LoopGuard,
}

impl GBufferWork {
    /// After the submission: an error if a pixel's rays ran past lavapipe's loop limit.
    pub fn check(&mut self, ctx: &GpuContext) -> GpuResult<()> {
        self.guard.check(ctx, "gbuffer")
    }

    pub fn gbuffer(&self) -> &GpuGBuffer {
        &self.gb
    }
}

/// What a gathering reads: the G-buffer, the VPLs (their header while the count is on the
/// GPU) and their fused maps.
#[derive(Clone, Copy)]
pub struct GatherInputs<'a> {
    pub gbuffer: &'a GpuGBuffer,
    pub vpls: &'a GpuVpls,
    pub maps: &'a Buffer,
}

/// A gathering's buffers and params ([`RadiosityPass::prepare_gather`]); recorded with
/// [`RadiosityPass::record_gather`], read with [`GatherWork::read`].
pub struct GatherWork {
    indirect: Buffer,
    filtered: Buffer,
    color: Buffer,
    gather_params: GatherGpuParams,
    bilateral_params: Buffer,
    /// The VPL count is read from the VPL header on the GPU (it was unknown when prepared).
    count_on_gpu: bool,
    bound: u32,
    width: u32,
    height: u32,
    guard: LoopGuard,
}

impl GatherWork {
    /// The images, after the submission; `vpl_count` is the VPLs gathered from.
    pub fn read(mut self, ctx: &GpuContext, vpl_count: u32, timings: Vec<Timing>) -> GpuResult<GiImage> {
        self.guard.check(ctx, "gather")?;
        let n_px = self.width as usize * self.height as usize;
        Ok(GiImage {
            width: self.width,
            height: self.height,
            indirect: ctx.readback(&mut self.indirect, 0, n_px)?,
            filtered: ctx.readback(&mut self.filtered, 0, n_px)?,
            color: ctx.readback(&mut self.color, 0, n_px)?,
            vpl_count,
            map_steps: 0,
            timings,
        })
    }
}

impl RadiosityPass {
    /// The G-buffer of `camera` (grid space) with shadow rays towards `light`.
    pub fn gbuffer(&self, ctx: &GpuContext, scene: &GiScene, camera: &Camera, light: &Light) -> GpuResult<GpuGBuffer> {
        let mut w = self.prepare_gbuffer(ctx, scene, camera, light)?;
        let mut f = Frame::begin(ctx)?;
        self.record_gbuffer(&mut f, scene, &w)?;
        let timings = f.submit()?.timings;
        w.check(ctx)?;
        let mut gb = w.gb;
        gb.timings = timings;
        Ok(gb)
    }

    /// The buffer and params of a G-buffer ([`Self::gbuffer`]), to be recorded.
    pub fn prepare_gbuffer(
        &self,
        ctx: &GpuContext,
        scene: &GiScene,
        camera: &Camera,
        light: &Light,
    ) -> GpuResult<GBufferWork> {
        let l = light.checked()?;
        let (w, h) = (camera.width, camera.height);
        let buffer = device_buffer(ctx, "gi gbuffer", w as u64 * h as u64 * 64)?;
        let guard = LoopGuard::new(ctx)?;
        let p = GBufferParams {
            dag: scene.dag,
            out: addr(&buffer)?,
            eye: v4(camera.eye, 0.0),
            forward: v4(camera.forward, 0.0),
            right: v4(camera.right, 0.0),
            up: v4(camera.up, 0.0),
            light: v4(l.to_light, l.spot.is_some() as u32 as f32),
            spot: l.spot.map_or([0.0; 4], |s| v4(s.pos, s.half_angle.cos())),
            width: w,
            height: h,
            tan_half: (camera.fovy * 0.5).tan(),
            aspect: camera.aspect(),
            guard: guard.address(),
        };
        let pbuf = params(ctx, "gbuffer params", &p)?;
        Ok(GBufferWork {
            gb: GpuGBuffer {
                buffer,
                camera: *camera,
                timings: Vec::new(),
            },
            params: pbuf,
            guard,
        })
    }

    /// Records a prepared G-buffer of `scene` (span "gbuffer").
    pub fn record_gbuffer<'a>(&'a self, f: &mut Frame<'a>, scene: &'a GiScene, w: &'a GBufferWork) -> GpuResult<()> {
        let c = &w.gb.camera;
        let t = f.begin_span("gbuffer")?;
        f.compute(&self.gbuffer)
            .buffer(0, &w.params)
            .reads_all(scene.buffers())
            .writes(&w.gb.buffer)
            .writes(w.guard.buffer())
            .push(&[0u32; 4])
            .dispatch_for((c.width as u64, c.height as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }

    /// Records the grouping of `n` views in `views` (or, with `count`, of as many as the
    /// u32 there says, at most `n`; written earlier in the same frame) into buffers of the
    /// frame. Two dispatches.
    pub(crate) fn record_groups<'a>(
        &'a self,
        f: &mut Frame<'a>,
        views: &'a Buffer,
        n: u32,
        count: Option<&'a Buffer>,
    ) -> GpuResult<GpuGroups> {
        let n_groups = n.div_ceil(GROUP);
        let n_supers = n_groups.div_ceil(GROUP);
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let groups = f.transient("view groups", (n_groups as u64 * 64).max(16), storage)?;
        let supers = f.transient("view super-groups", (n_supers as u64 * 64).max(16), storage)?;
        let p = GroupsParams {
            views: addr(views)?,
            groups: addr(f.buffer(groups.into()))?,
            supers: addr(f.buffer(supers.into()))?,
            n_views: n,
            n_groups,
            n_supers,
            pad: 0,
            count: count.map(addr).transpose()?.unwrap_or(0),
        };
        let pbuf = f.transient_from("groups params", storage, std::slice::from_ref(&p))?;
        if n > 0 {
            for (mode, items) in [(0u32, n_groups), (1, n_supers)] {
                let mut d = f
                    .compute(&self.groups)
                    .buffer(0, pbuf)
                    .reads(views)
                    .writes(groups)
                    .writes(supers);
                if let Some(c) = count {
                    d = d.reads(c);
                }
                d.push(&[mode, 0, 0, 0]).dispatch_for((items as u64, 1), (64, 1))?;
            }
        }
        Ok(GpuGroups {
            groups,
            supers,
            n_groups,
            n_supers,
        })
    }

    /// Gathers `vpls` with their fused `maps` (`f32[count · 2 · R · R]`, R = `opts.map_res`,
    /// see [`maps`]) at the pixels of `gb`, filters and composites. `opts.light` must be the
    /// light the G-buffer was made with.
    pub fn gather(
        &self,
        ctx: &GpuContext,
        gb: &GpuGBuffer,
        vpls: &GpuVpls,
        maps_buf: &Buffer,
        opts: &RadiosityOptions,
    ) -> GpuResult<GiImage> {
        let w = self.prepare_gather(ctx, gb, vpls, maps_buf, opts)?;
        let mut f = Frame::begin(ctx)?;
        let inputs = GatherInputs {
            gbuffer: gb,
            vpls,
            maps: maps_buf,
        };
        self.record_gather(&mut f, &w, inputs)?;
        let timings = f.submit()?.timings;
        w.read(ctx, vpls.count, timings)
    }

    /// The buffers and params of a gathering ([`Self::gather`]). Until `vpls`' header is
    /// read, the GPU's count is used, and `maps_buf` must hold maps for their capacity.
    pub fn prepare_gather(
        &self,
        ctx: &GpuContext,
        gb: &GpuGBuffer,
        vpls: &GpuVpls,
        maps_buf: &Buffer,
        opts: &RadiosityOptions,
    ) -> GpuResult<GatherWork> {
        let g = GatherParams::from_options(opts)?;
        let n = vpls.bound();
        let need = maps::map_len(n as u64, g.res) * 4;
        if maps_buf.size < need {
            return Err(RadiosityError::MapSize {
                got: maps_buf.size / 4,
                expected: need / 4,
                views: n as u64,
                res: g.res,
            }
            .into());
        }
        if n > 0 && maps_buf.address.is_none() {
            return Err(GpuError::Invalid(
                "the fused map buffer has no device address (not a storage buffer)".into(),
            ));
        }
        let light = opts.light.checked()?;
        let (w, h) = (gb.camera.width, gb.camera.height);
        let pixels = w as u64 * h as u64;
        let indirect = device_buffer(ctx, "gi indirect", pixels * 16)?;
        let filtered = device_buffer(ctx, "gi filtered", pixels * 16)?;
        let color = device_buffer(ctx, "gi color", pixels * 16)?;
        let bl = opts.bilateral.unwrap_or_default();
        let bp = BilateralParams {
            pixels: addr(&gb.buffer)?,
            input: addr(&indirect)?,
            filtered: addr(&filtered)?,
            color: addr(&color)?,
            light: v4(light.color, opts.ambient),
            background: v4(opts.background, 0.0),
            width: w,
            height: h,
            radius: bl.radius,
            enabled: opts.bilateral.is_some() as u32,
            sigma_s: bl.sigma_spatial,
            sigma_d: bl.sigma_depth,
            normal_power: bl.normal_power,
            pad: 0.0,
        };
        let bbuf = params(ctx, "bilateral params", &bp)?;
        // 0: the count is known (n_vpl); else the GPU's header holds it.
        let count = if vpls.known { 0 } else { addr(&vpls.header)? };
        let guard = LoopGuard::new(ctx)?;
        let gather_params = GatherGpuParams {
            pixels: addr(&gb.buffer)?,
            vpls: addr(&vpls.buffer)?,
            // Filled when recorded (the groups are buffers of that frame).
            groups: 0,
            supers: 0,
            // 0 only without VPLs: the shader then reads no map.
            maps: if n > 0 { addr(maps_buf)? } else { 0 },
            out: addr(&indirect)?,
            width: w,
            height: h,
            n_vpl: n,
            n_groups: 0,
            n_supers: 0,
            samples: g.samples,
            res: g.res,
            culling: g.culling as u32,
            cutoff: g.cutoff,
            clamp2: g.clamp2,
            depth_bias: g.depth_bias,
            slope_bias: g.slope_bias,
            pab: pixel_angle_bound(g.res),
            seed_mix: g.seed_mix,
            count_addr: count,
            guard: guard.address(),
        };
        Ok(GatherWork {
            indirect,
            filtered,
            color,
            gather_params,
            bilateral_params: bbuf,
            count_on_gpu: !vpls.known,
            bound: n,
            width: w,
            height: h,
            guard,
        })
    }

    /// Records a prepared gathering of `inputs`: the VPL grouping, the gathering and the
    /// bilateral filter with the composite (three spans). Can be recorded again (after an
    /// overflowed MegaViews frame rewrote the maps).
    pub fn record_gather<'a>(
        &'a self,
        f: &mut Frame<'a>,
        w: &'a GatherWork,
        inputs: GatherInputs<'a>,
    ) -> GpuResult<()> {
        let vpls = inputs.vpls;
        let count = w.count_on_gpu.then_some(&vpls.header);
        let t = f.begin_span("vpl groups")?;
        let groups = self.record_groups(f, &vpls.buffer, w.bound, count)?;
        f.end_span(t);
        let gp = GatherGpuParams {
            groups: addr(f.buffer(groups.groups.into()))?,
            supers: addr(f.buffer(groups.supers.into()))?,
            n_groups: groups.n_groups,
            n_supers: groups.n_supers,
            ..w.gather_params
        };
        let gbuf = f.transient_from(
            "gather params",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            std::slice::from_ref(&gp),
        )?;
        let t = f.begin_span("gather")?;
        let mut d = f
            .compute(&self.gather)
            .buffer(0, gbuf)
            .reads(&inputs.gbuffer.buffer)
            .reads(&vpls.buffer)
            .reads(groups.groups)
            .reads(groups.supers)
            .reads(inputs.maps)
            .writes(&w.indirect)
            .writes(w.guard.buffer());
        if let Some(c) = count {
            d = d.reads(c);
        }
        d.push(&[0u32; 4])
            .dispatch_for((w.width as u64, w.height as u64), (8, 8))?;
        f.end_span(t);
        let t = f.begin_span("bilateral + composite")?;
        f.compute(&self.bilateral)
            .buffer(0, &w.bilateral_params)
            .reads(&inputs.gbuffer.buffer)
            .reads(&w.indirect)
            .writes(&w.filtered)
            .writes(&w.color)
            .push(&[0u32; 4])
            .dispatch_for((w.width as u64, w.height as u64), (8, 8))?;
        f.end_span(t);
        Ok(())
    }
}

/// One instant-radiosity frame on the GPU. With `gpu_maps`, one submission: VPL generation,
/// the GPU check and hierarchy of their views, the MegaViews traversal, push and fusion, the
/// G-buffer, gathering and filter, every size read from the GPU's counters; the host reads
/// only the results (and, when the pair queue overflows, finishes the traversal in more
/// passes and gathers again). Without, the maps are made by the CPU reference (`opts.maps`)
/// from the VPLs read back, and uploaded.
pub fn render_gi_gpu(
    ctx: &GpuContext,
    pass: &RadiosityPass,
    scene: &GiScene,
    gpu_maps: Option<&maps::GpuMapMaker>,
    dag: &crate::dag::Dag,
    camera: &Camera,
    opts: &RadiosityOptions,
) -> GpuResult<GiImage> {
    opts.check()?;
    let Some(maker) = gpu_maps.filter(|_| opts.maps == maps::MapMethod::MegaViews) else {
        return render_gi_readback_maps(ctx, pass, scene, gpu_maps, dag, camera, opts);
    };
    let mut vpls = pass.prepare_vpls(ctx, scene, dag, &opts.vpl_options())?;
    let mv = maker.prepare(ctx, &vpls, opts.map_res)?;
    let mut gbw = pass.prepare_gbuffer(ctx, scene, camera, &opts.light)?;
    let gw = pass.prepare_gather(ctx, gbw.gbuffer(), &vpls, mv.fused(), opts)?;
    let mut f = Frame::begin(ctx)?;
    pass.record_vpls(&mut f, scene, &vpls)?;
    maker.record(&mut f, &mv, &vpls)?;
    pass.record_gbuffer(&mut f, scene, &gbw)?;
    let inputs = GatherInputs {
        gbuffer: gbw.gbuffer(),
        vpls: &vpls,
        maps: mv.fused(),
    };
    pass.record_gather(&mut f, &gw, inputs)?;
    let spans = f.submit()?.timings;
    vpls.read_header(ctx)?;
    gbw.check(ctx)?;
    // The MegaViews spans become its stages (below); the frame's other spans stay.
    let is_megaviews = |t: &Timing| matches!(t.name.as_str(), "traversal" | "push" | "fusion");
    let mut timings: Vec<Timing> = spans.iter().filter(|t| !is_megaviews(t)).cloned().collect();
    let frame = maker.finish(ctx, mv, &mut vpls, spans)?;
    // The MegaViews stages come after the hierarchy span.
    let at = timings
        .iter()
        .position(|t| t.name == "view hierarchy")
        .map_or(0, |i| i + 1);
    for (k, (name, ms)) in frame.stages.iter().enumerate() {
        timings.insert(
            at + k,
            Timing {
                name: format!("megaviews {name}"),
                ms: *ms,
            },
        );
    }
    let mut gw = gw;
    if frame.rewritten {
        // The traversal needed more steps than recorded: the gathering read unfinished maps.
        // Only the rerun's loop counts matter.
        gw.guard.reset(ctx)?;
        let mut f = Frame::begin(ctx)?;
        let inputs = GatherInputs {
            gbuffer: gbw.gbuffer(),
            vpls: &vpls,
            maps: &frame.fused,
        };
        pass.record_gather(&mut f, &gw, inputs)?;
        let redone = f.submit()?.timings;
        for t in &mut timings {
            if let Some(r) = redone.iter().find(|r| r.name == t.name) {
                t.ms += r.ms;
            }
        }
    }
    let mut img = gw.read(ctx, vpls.count, timings)?;
    img.map_steps = frame.steps;
    Ok(img)
}

/// [`render_gi_gpu`] with the VPLs read back for their maps: made by the CPU reference
/// (`maker` None), or on the GPU by a baseline (ManyLoDs, brute force) in a submission of
/// their own, so the GI of each method can be compared. VPLs, G-buffer and gathering run on
/// the GPU.
fn render_gi_readback_maps(
    ctx: &GpuContext,
    pass: &RadiosityPass,
    scene: &GiScene,
    maker: Option<&maps::GpuMapMaker>,
    dag: &crate::dag::Dag,
    camera: &Camera,
    opts: &RadiosityOptions,
) -> GpuResult<GiImage> {
    let mut vpls = pass.generate_vpls(ctx, scene, dag, &opts.vpl_options())?;
    let views = vpls.views(ctx)?;
    let mut timings = std::mem::take(&mut vpls.timings);
    let uploaded = match maker {
        _ if views.is_empty() => maps::upload_maps(ctx, &[])?,
        None => {
            let tree = crate::passes::megaviews::DagScene::new(dag).map_err(RadiosityError::from)?;
            maps::upload_maps(ctx, &maps::cpu_maps(&tree, &views, opts.map_res, opts.maps)?)?
        }
        Some(m) => {
            let frame = m.maps_by(ctx, &views, opts.map_res, opts.maps)?;
            let name = match opts.maps {
                maps::MapMethod::BruteForce => "brute force",
                maps::MapMethod::ManyLoDs => "manylods",
                maps::MapMethod::MegaViews => "megaviews",
            };
            timings.extend(frame.stages.iter().map(|(stage, ms)| Timing {
                name: format!("{name} {stage}"),
                ms: *ms,
            }));
            frame.fused
        }
    };
    let gb = pass.gbuffer(ctx, scene, camera, &opts.light)?;
    let mut img = pass.gather(ctx, &gb, &vpls, &uploaded, opts)?;
    timings.extend(gb.timings.iter().cloned());
    timings.append(&mut img.timings);
    img.timings = timings;
    Ok(img)
}
