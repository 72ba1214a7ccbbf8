//! Glowing particles on the GPU (glsl/radiosity/particles.comp), twin of
//! [`super::particles::shade_cpu`]. The particles are placed on the CPU
//! ([`super::particles::place_particles`], a few hashes each) and uploaded per frame.

use super::gpu_gather::GpuGBuffer;
use super::gpu_scene::{addr, device_buffer, v4};
use super::particles::{ParticleImage, ParticleOptions, ParticleParams};
use super::vpl::Vpl;
use super::{RadiosityError, RadiosityPass, maps};
use crate::gpu::{Buffer, Frame, GpuContext, GpuError, GpuResult, LoopGuard, vk};
use crate::passes::megaviews::paraboloid::pixel_angle_bound;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ParticleGpuParams {
    pixels: u64,
    parts: u64,
    groups: u64,
    supers: u64,
    maps: u64,
    glow: u64,
    spots: u64,
    color: u64,
    eye: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    light: [f32; 4],
    background: [f32; 4],
    width: u32,
    height: u32,
    n_parts: u32,
    n_supers: u32,
    res: u32,
    shadows: u32,
    /// The [`LoopGuard`] flag.
    guard: u64,
    tan_half: f32,
    aspect: f32,
    radius: f32,
    clamp2: f32,
    depth_bias: f32,
    slope_bias: f32,
    pab: f32,
    spot_radius: f32,
    spot_intensity: f32,
    pad1: [f32; 3],
}
const _: () = assert!(std::mem::offset_of!(ParticleGpuParams, eye) == 64);
const _: () = assert!(std::mem::offset_of!(ParticleGpuParams, width) == 160);
const _: () = assert!(std::mem::offset_of!(ParticleGpuParams, tan_half) == 192);
const _: () = assert!(std::mem::size_of::<ParticleGpuParams>() == 240);

/// Particles on the GPU: `count` [`Vpl`]s (views with φ = π, glow color in `radiance`).
pub struct GpuParticles {
    pub buffer: Buffer,
    pub count: u32,
}

impl GpuParticles {
    pub fn upload(ctx: &GpuContext, particles: &[Vpl]) -> GpuResult<Self> {
        let mut buffer = device_buffer(ctx, "particles", std::mem::size_of_val(particles) as u64)?;
        ctx.upload(&mut buffer, 0, particles)?;
        Ok(Self {
            buffer,
            count: particles.len() as u32,
        })
    }
}

impl RadiosityPass {
    /// Shades `parts` at the pixels of `gb` with their fused `maps` (ignored, and may be
    /// empty, when `opts.shadows` is off).
    pub fn render_particles(
        &self,
        ctx: &GpuContext,
        gb: &GpuGBuffer,
        parts: &GpuParticles,
        maps_buf: &Buffer,
        opts: &ParticleOptions,
    ) -> GpuResult<ParticleImage> {
        let pp = ParticleParams::from_options(opts)?;
        let n = parts.count;
        if pp.shadows {
            let need = maps::map_len(n as u64, pp.res) * 4;
            if maps_buf.size < need {
                return Err(RadiosityError::MapSize {
                    got: maps_buf.size / 4,
                    expected: need / 4,
                    views: n as u64,
                    res: pp.res,
                }
                .into());
            }
            if n > 0 && maps_buf.address.is_none() {
                return Err(GpuError::Invalid("the fused map buffer has no device address".into()));
            }
        }
        let light = match &opts.light {
            Some(l) => l.checked()?.color,
            None => glam::Vec3::ZERO,
        };
        let cam = gb.camera;
        let (w, h) = (cam.width, cam.height);
        let pixels = w as u64 * h as u64;
        let mut glow = device_buffer(ctx, "particle glow", pixels * 16)?;
        let mut spots = device_buffer(ctx, "particle spots", pixels * 16)?;
        let mut color = device_buffer(ctx, "particle color", pixels * 16)?;
        let mut guard = LoopGuard::new(ctx)?;
        let mut f = Frame::begin(ctx)?;
        let t = f.begin_span("particle groups")?;
        let groups = self.record_groups(&mut f, &parts.buffer, n, None)?;
        f.end_span(t);
        let p = ParticleGpuParams {
            pixels: addr(&gb.buffer)?,
            parts: addr(&parts.buffer)?,
            groups: addr(f.buffer(groups.groups.into()))?,
            supers: addr(f.buffer(groups.supers.into()))?,
            maps: addr(maps_buf)?,
            glow: addr(&glow)?,
            spots: addr(&spots)?,
            color: addr(&color)?,
            eye: v4(cam.eye, 0.0),
            forward: v4(cam.forward, 0.0),
            right: v4(cam.right, 0.0),
            up: v4(cam.up, 0.0),
            light: v4(light, opts.ambient),
            background: v4(opts.background, 0.0),
            width: w,
            height: h,
            n_parts: n,
            n_supers: groups.n_supers,
            res: pp.res,
            shadows: pp.shadows as u32,
            guard: guard.address(),
            tan_half: (cam.fovy * 0.5).tan(),
            aspect: cam.aspect(),
            radius: pp.radius,
            clamp2: pp.clamp2,
            depth_bias: pp.depth_bias,
            slope_bias: pp.slope_bias,
            pab: pixel_angle_bound(pp.res),
            spot_radius: pp.spot_radius,
            spot_intensity: pp.spot_intensity,
            pad1: [0.0; 3],
        };
        let pbuf = f.transient_from(
            "particle params",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            std::slice::from_ref(&p),
        )?;
        let t = f.begin_span("particles")?;
        f.compute(&self.particles)
            .buffer(0, pbuf)
            .reads(&gb.buffer)
            .reads(&parts.buffer)
            .reads(groups.groups)
            .reads(groups.supers)
            .reads(maps_buf)
            .writes(&glow)
            .writes(&spots)
            .writes(&color)
            .writes(guard.buffer())
            .push(&[0u32; 4])
            .dispatch_for((w as u64, h as u64), (8, 8))?;
        f.end_span(t);
        let timings = f.submit()?.timings;
        guard.check(ctx, "particles")?;
        let n_px = pixels as usize;
        Ok(ParticleImage {
            width: w,
            height: h,
            glow: ctx.readback(&mut glow, 0, n_px)?,
            spots: ctx.readback(&mut spots, 0, n_px)?,
            color: ctx.readback(&mut color, 0, n_px)?,
            particles: n,
            timings,
        })
    }
}

/// One particle frame: placement on the CPU, maps by the GPU MegaViews (`gpu_maps`) or, when
/// None, by the CPU reference (`opts.maps`), G-buffer and shading on the GPU.
pub fn render_particles_gpu(
    ctx: &GpuContext,
    pass: &RadiosityPass,
    scene: &super::GiScene,
    gpu_maps: Option<&maps::GpuMapMaker>,
    dag: &crate::dag::Dag,
    camera: &crate::camera::Camera,
    opts: &ParticleOptions,
) -> GpuResult<ParticleImage> {
    let set = super::particles::place_particles(dag, opts)?;
    let views = super::vpl::views(&set.particles);
    let frame;
    let uploaded;
    let maps_buf = match gpu_maps {
        Some(m) if opts.shadows && !views.is_empty() => {
            frame = m.maps(ctx, &views, opts.map_res)?;
            &frame.fused
        }
        _ => {
            let cpu_maps = if opts.shadows && !views.is_empty() {
                let tree = crate::passes::megaviews::DagScene::new(dag).map_err(RadiosityError::from)?;
                maps::cpu_maps(&tree, &views, opts.map_res, opts.maps)?
            } else {
                Vec::new()
            };
            uploaded = maps::upload_maps(ctx, &cpu_maps)?;
            &uploaded
        }
    };
    let parts = GpuParticles::upload(ctx, &set.particles)?;
    let light = opts.light.unwrap_or(super::Light {
        color: glam::Vec3::ZERO,
        ..Default::default()
    });
    let gb = pass.gbuffer(ctx, scene, camera, &light)?;
    let mut img = pass.render_particles(ctx, &gb, &parts, maps_buf, opts)?;
    let mut t = gb.timings.clone();
    t.append(&mut img.timings);
    img.timings = t;
    Ok(img)
}
