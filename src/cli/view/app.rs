//! The viewer's window: winit events, the swapchain (recreated on resize, skipped while
//! minimized), two frames in flight, playback, recording and screenshots.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use glam::Vec3;
use raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

use vastworld::gpu::frame::RawImage;
use vastworld::gpu::swapchain::{FramesInFlight, PresentMode, Presented, Surface, Swapchain, surface_extensions};
use vastworld::gpu::{Buffer, ContextOptions, Frame, GpuContext, Image, InstanceOptions, MemoryLocation, vk};

use super::fly::{Fly, Held};
use super::overlay::{Overlay, OverlayInput, Stats};
use super::scene::{Prepared, Scene, Settings};
use super::{Present, ViewArgs};
use vastworld::passes::dag_raycast::gpu_resolve::HostImage;

/// Frames the CPU may prepare ahead of the GPU.
const IN_FLIGHT: usize = 2;

/// Per frame slot: the frame's bytes on their way to the GPU, and the image they are
/// copied into before it is scaled to the window (one per slot: a frame's copy must not
/// overwrite an image the previous frame is still scaling).
struct SlotImages {
    /// A frame read back is copied up through it.
    staging: Option<Buffer>,
    image: Image,
    /// A frame kept on the GPU: its ray caster's output, read by the resolve.
    raycast: Option<vastworld::passes::dag_raycast::RaycastFrame>,
}

/// Everything that lives with the window, dropped in this order.
struct Windowed {
    overlay: Overlay,
    slots: Vec<Option<SlotImages>>,
    frames: FramesInFlight,
    swapchain: Option<Swapchain>,
    surface: Surface,
    window: Window,
}

struct App<'s> {
    a: &'s ViewArgs,
    ctx: &'s GpuContext,
    scene: &'s mut Scene,
    settings: Settings,
    fly: Fly,
    held: Held,
    path: Option<Vec<(Vec3, Vec3, f32)>>,
    render_scale: f32,
    /// Ray-cast frames are recorded into the window's frame, not read back.
    gpu_resident: bool,
    win: Option<Windowed>,
    /// The swapchain no longer matches the window.
    stale: bool,
    overlay_on: bool,
    frame: usize,
    last: Instant,
    dragging: Option<(f64, f64)>,
    screenshot: bool,
    screenshots: usize,
    recorded: Vec<String>,
    stats: Stats,
    /// Sums of frame, render-call and GPU milliseconds over `timed` frames (the first,
    /// which compiles pipelines, left out).
    sums: (f64, f64, f64),
    timed: usize,
    error: Option<anyhow::Error>,
}

pub fn run(a: &ViewArgs, settings: Settings, path: Option<Vec<(Vec3, Vec3, f32)>>) -> Result<()> {
    let event_loop = EventLoop::new().map_err(|e| anyhow!("opening the display (DISPLAY / WAYLAND_DISPLAY): {e}"))?;
    let display = event_loop
        .display_handle()
        .map_err(|e| anyhow!("the display's handle: {e}"))?
        .as_raw();
    let ctx = super::super::gpu_context_with(&ContextOptions {
        instance: InstanceOptions {
            validation: a.validation,
            sync_validation: a.validation,
            extensions: surface_extensions(display)?,
        },
        device: a.device.clone(),
        swapchain: true,
        ..Default::default()
    })?;
    // A scene that fails to load ends the run here, before a window opens.
    let (file, _built) = super::scene_file(a)?;
    let mut scene = Scene::load(&ctx, &file)?;
    let render_scale = a
        .render_scale
        .unwrap_or(if ctx.info().device_type == vk::PhysicalDeviceType::CPU {
            0.5
        } else {
            1.0
        });
    let size = a.size;
    let (eye, target) = match (a.eye, a.target) {
        (Some(e), Some(t)) => (e, t),
        _ => scene.framing(a.fovy, size),
    };
    let speed = a.speed.unwrap_or_else(|| scene.extent() / 8.0);
    println!(
        "GPU: {}; window {}x{}, rendering at {:.0}% ({} frames in flight)",
        ctx.info().name,
        size.0,
        size.1,
        render_scale * 100.0,
        IN_FLIGHT
    );
    let mut app = App {
        a,
        ctx: &ctx,
        scene: &mut scene,
        settings,
        fly: Fly::new(eye, target, a.fovy, speed),
        held: Held::default(),
        path,
        render_scale,
        gpu_resident: match a.frame_path {
            super::FramePath::Gpu => true,
            super::FramePath::Host => false,
            super::FramePath::Auto => ctx.info().device_type != vk::PhysicalDeviceType::CPU,
        },
        win: None,
        stale: false,
        overlay_on: !a.no_overlay,
        frame: 0,
        last: Instant::now(),
        dragging: None,
        screenshot: false,
        screenshots: 0,
        recorded: Vec::new(),
        stats: Stats::default(),
        sums: (0.0, 0.0, 0.0),
        timed: 0,
        error: None,
    };
    event_loop.set_control_flow(ControlFlow::Poll);
    let r = event_loop.run_app(&mut app);
    // The window's GPU objects go before the context (and its validation verdict).
    let mut teardown = Ok(());
    if let Some(mut w) = app.win.take() {
        teardown = w.frames.idle().map_err(anyhow::Error::from);
        // The last frames kept on the GPU: their loop guards, as a slot's next frame would.
        for rf in w.slots.iter_mut().flatten().filter_map(|s| s.raycast.as_mut()) {
            if teardown.is_ok() {
                teardown = rf.check(&ctx).map_err(anyhow::Error::from);
            }
        }
    }
    let error = app.error.take().or(teardown.err());
    let recorded = std::mem::take(&mut app.recorded);
    r.context("the window's event loop")?;
    if let Some(p) = &a.record {
        write_text(p, &(recorded.join("\n") + "\n"))?;
        println!("recorded {} camera(s) -> {}", recorded.len(), p.display());
    }
    if let Some(e) = error {
        return Err(e);
    }
    let n = app.timed.max(1) as f64;
    // On a CPU device the timestamps behind the overlay's raster work are not the passes'.
    let gpu = if ctx.info().device_type == vk::PhysicalDeviceType::CPU && !a.no_overlay {
        "GPU n/a on a CPU device with the overlay".to_string()
    } else {
        format!("GPU {:.1} ms", app.sums.2 / n)
    };
    println!(
        "{} frame(s) shown; mean of the frames after the first: frame {:.1} ms, render call {:.1} ms, {gpu}",
        app.frame,
        app.sums.0 / n,
        app.sums.1 / n,
    );
    Ok(())
}

/// Writes `text` to `path` through a temporary file: a failed run leaves the old file.
fn write_text(path: &Path, text: &str) -> Result<()> {
    let dir = super::super::voxel_cmds::output_dir(path)?;
    let mut tmp = tempfile::NamedTempFile::new_in(&dir).with_context(|| format!("writing {}", path.display()))?;
    std::io::Write::write_all(&mut tmp, text.as_bytes())?;
    tmp.persist(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn is_bgra(f: vk::Format) -> bool {
    matches!(f, vk::Format::B8G8R8A8_UNORM | vk::Format::B8G8R8A8_SRGB)
}

/// RGBA ↔ BGRA, in place (its own inverse).
fn swap_red_blue(bytes: &mut [u8]) {
    for p in bytes.chunks_exact_mut(4) {
        p.swap(0, 2);
    }
}

impl App<'_> {
    fn open(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let title = format!("vastworld — {}", self.a.scene.display());
        let attrs = Window::default_attributes()
            .with_title(title)
            .with_inner_size(winit::dpi::PhysicalSize::new(self.a.size.0, self.a.size.1));
        let window = el.create_window(attrs).context("opening the window")?;
        let display = window.display_handle().map_err(|e| anyhow!("{e}"))?.as_raw();
        let handle = window.window_handle().map_err(|e| anyhow!("{e}"))?.as_raw();
        // SAFETY: the window lives in the same struct and is dropped after the surface.
        let surface = unsafe { Surface::new(self.ctx, display, handle)? };
        let frames = FramesInFlight::new(self.ctx, IN_FLIGHT)?;
        let size = window.inner_size();
        let mode = self.present_mode();
        let want = vk::Extent2D {
            width: size.width,
            height: size.height,
        };
        let swapchain = Swapchain::new(self.ctx, &surface, want, mode, None)?;
        let format = swapchain.as_ref().map_or(vk::Format::B8G8R8A8_UNORM, |s| s.format());
        let overlay = Overlay::new(self.ctx, &window, format, IN_FLIGHT)?;
        self.win = Some(Windowed {
            overlay,
            slots: (0..IN_FLIGHT).map(|_| None).collect(),
            frames,
            swapchain,
            surface,
            window,
        });
        Ok(())
    }

    fn present_mode(&self) -> PresentMode {
        match self.a.present {
            Present::Fifo => PresentMode::Fifo,
            Present::Mailbox => PresentMode::Mailbox,
        }
    }

    /// A new swapchain for the window's current size (None while it has no area).
    fn recreate(&mut self) -> Result<()> {
        let mode = self.present_mode();
        let w = self.win.as_mut().expect("a window");
        w.frames.idle()?;
        let size = w.window.inner_size();
        let want = vk::Extent2D {
            width: size.width,
            height: size.height,
        };
        let new = Swapchain::new(self.ctx, &w.surface, want, mode, w.swapchain.as_ref())?;
        w.swapchain = new;
        self.stale = false;
        Ok(())
    }

    /// The camera of this frame: the path's, or the fly camera's.
    fn camera(&self) -> (Vec3, Vec3, f32) {
        match &self.path {
            Some(p) => p[self.frame % p.len()],
            None => (self.fly.eye, self.fly.target, self.fly.fovy),
        }
    }

    fn redraw(&mut self, el: &ActiveEventLoop) -> Result<()> {
        if self.stale || self.win.as_ref().is_some_and(|w| w.swapchain.is_none()) {
            self.recreate()?;
        }
        let Some(extent) = self.win.as_ref().and_then(|w| w.swapchain.as_ref()).map(|s| s.extent()) else {
            // Minimized: nothing to draw into; look again shortly, without spinning.
            el.set_control_flow(ControlFlow::wait_duration(std::time::Duration::from_millis(50)));
            return Ok(());
        };
        el.set_control_flow(ControlFlow::Poll);
        let now = Instant::now();
        let dt = now.duration_since(self.last).as_secs_f32().min(0.25);
        self.last = now;
        if self.path.is_none() {
            self.fly.step(self.held, dt);
        }
        // The overlay shows the previous frame's figures; its controls apply to this one.
        let overlay_on = self.overlay_on;
        if overlay_on {
            let w = self.win.as_mut().expect("a window");
            let mut input = OverlayInput {
                settings: &mut self.settings,
                fly: &mut self.fly,
                render_scale: &mut self.render_scale,
                actions: Default::default(),
            };
            w.overlay
                .build(&w.window, self.scene, &self.stats, self.ctx, &mut input)?;
            let act = input.actions;
            self.apply(act)?;
        }
        let (eye, target, fovy) = self.camera();
        let scale = self.render_scale;
        let size = (
            ((extent.width as f32 * scale).round() as u32).max(1),
            ((extent.height as f32 * scale).round() as u32).max(1),
        );
        if self.a.record.is_some() {
            self.recorded.push(Fly::new(eye, target, fovy, 1.0).csv_line());
        }
        let shot = self.screenshot || self.a.screenshot_dir.is_some() && self.a.frames.is_some();
        self.screenshot = false;
        let t0 = Instant::now();
        let prepared = self
            .scene
            .prepare(self.ctx, (eye, target, fovy), size, &self.settings, self.gpu_resident)
            .with_context(|| format!("frame {}", self.frame))?;
        let render_ms = t0.elapsed().as_secs_f64() * 1e3;
        let host_gpu_ms = match &prepared {
            Prepared::Host(r) => Some(r.gpu_ms),
            Prepared::Gpu(_) => None,
        };
        let w = self.win.as_mut().expect("a window");
        let (presented, previous) = submit(self.ctx, self.a, w, overlay_on, prepared, shot, &mut self.screenshots)?;
        if presented == Presented::Stale {
            self.stale = true;
        }
        // A frame kept on the GPU reports its time when its slot comes round again.
        let gpu_ms = host_gpu_ms.unwrap_or_else(|| previous.iter().map(|t| t.ms).sum());
        self.stats.render_ms = render_ms;
        self.stats.gpu_ms = gpu_ms;
        self.stats.internal = size;
        self.stats.window = (extent.width, extent.height);
        self.stats.frame_ms = t0.elapsed().as_secs_f64() * 1e3;
        if self.frame > 0 {
            self.sums.0 += self.stats.frame_ms;
            self.sums.1 += render_ms;
            self.sums.2 += gpu_ms;
            self.timed += 1;
        }
        self.frame += 1;
        if self.a.frames.is_some_and(|n| self.frame >= n) {
            el.exit();
        }
        Ok(())
    }

    /// What the overlay's buttons asked for.
    fn apply(&mut self, act: super::overlay::Actions) -> Result<()> {
        if act.screenshot {
            self.screenshot = true;
        }
        if act.save_camera {
            self.save_camera()?;
        }
        if act.frame_scene {
            self.frame_scene();
        }
        Ok(())
    }

    fn frame_scene(&mut self) {
        let size = self.stats.window;
        let (e, t) = self.scene.framing(self.fly.fovy, size);
        self.fly.eye = e;
        self.fly.target = t;
    }

    /// Appends the current camera to --save-camera as a --camera-path line.
    fn save_camera(&mut self) -> Result<()> {
        let p = &self.a.save_camera;
        let mut text = std::fs::read_to_string(p).unwrap_or_default();
        if !text.is_empty() && !text.ends_with('\n') {
            text.push('\n');
        }
        let (eye, target, fovy) = self.camera();
        text += &Fly::new(eye, target, fovy, 1.0).csv_line();
        text.push('\n');
        write_text(p, &text)?;
        println!("camera -> {}", p.display());
        Ok(())
    }

    fn key(&mut self, code: KeyCode, pressed: bool) -> Result<()> {
        let h = &mut self.held;
        match code {
            KeyCode::KeyW | KeyCode::ArrowUp => h.forward = pressed,
            KeyCode::KeyS | KeyCode::ArrowDown => h.back = pressed,
            KeyCode::KeyA | KeyCode::ArrowLeft => h.left = pressed,
            KeyCode::KeyD | KeyCode::ArrowRight => h.right = pressed,
            KeyCode::KeyE | KeyCode::Space => h.up = pressed,
            KeyCode::KeyQ => h.down = pressed,
            KeyCode::ShiftLeft | KeyCode::ShiftRight => h.fast = pressed,
            _ if !pressed => {}
            KeyCode::Tab => self.overlay_on = !self.overlay_on,
            KeyCode::KeyF => self.frame_scene(),
            KeyCode::KeyP | KeyCode::F12 => self.screenshot = true,
            KeyCode::KeyC => self.save_camera()?,
            KeyCode::Digit1 => self.settings.shadows = !self.settings.shadows,
            KeyCode::Digit2 => self.settings.reflections = !self.settings.reflections,
            KeyCode::KeyG => self.settings.gi = !self.settings.gi,
            KeyCode::KeyL => self.settings.shafts = !self.settings.shafts,
            KeyCode::KeyV => self.settings.canonical = !self.settings.canonical,
            KeyCode::BracketRight => self.settings.lod_pixels = (self.settings.lod_pixels * 2.0).clamp(0.25, 64.0),
            KeyCode::BracketLeft => {
                self.settings.lod_pixels = if self.settings.lod_pixels <= 0.25 {
                    0.0
                } else {
                    self.settings.lod_pixels / 2.0
                }
            }
            _ => {}
        }
        Ok(())
    }
}

impl ApplicationHandler for App<'_> {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.win.is_none()
            && let Err(e) = self.open(el)
        {
            self.error = Some(e);
            el.exit();
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(w) = self.win.as_mut() else { return };
        let taken = self.overlay_on && w.overlay.on_event(&w.window, &event);
        let r = match event {
            WindowEvent::CloseRequested => {
                el.exit();
                Ok(())
            }
            WindowEvent::Resized(_) | WindowEvent::ScaleFactorChanged { .. } => {
                self.stale = true;
                Ok(())
            }
            WindowEvent::KeyboardInput { event, .. } if !taken => match event.physical_key {
                PhysicalKey::Code(KeyCode::Escape) if event.state == ElementState::Pressed => {
                    el.exit();
                    Ok(())
                }
                PhysicalKey::Code(code) => self.key(code, event.state == ElementState::Pressed),
                _ => Ok(()),
            },
            WindowEvent::MouseInput {
                button: MouseButton::Left | MouseButton::Right,
                state,
                ..
            } => {
                if state == ElementState::Released {
                    self.dragging = None;
                } else if !taken {
                    self.dragging = Some((f64::NAN, f64::NAN));
                }
                Ok(())
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let Some((x, y)) = self.dragging {
                    if x.is_finite() && self.path.is_none() {
                        let k = 0.004;
                        self.fly.turn((position.x - x) as f32 * k, -(position.y - y) as f32 * k);
                    }
                    self.dragging = Some((position.x, position.y));
                }
                Ok(())
            }
            WindowEvent::RedrawRequested => self.redraw(el),
            _ => Ok(()),
        };
        if let Err(e) = r {
            self.error = Some(e);
            el.exit();
        }
    }

    fn about_to_wait(&mut self, _el: &ActiveEventLoop) {
        // Continuous rendering: the next frame as soon as this one is presented.
        if let Some(w) = &self.win {
            w.window.request_redraw();
        }
    }
}

/// Records the frame into the next slot: a frame read back is copied up from the slot's
/// staging buffer, a frame kept on the GPU is recorded (ray caster and resolve) into the
/// slot's image; either is scaled to the swapchain image, the overlay drawn over it, and
/// the result read back for a screenshot; then presents. Returns what presenting found and
/// the GPU spans of the frame the slot ran before.
fn submit(
    ctx: &GpuContext,
    a: &ViewArgs,
    w: &mut Windowed,
    overlay_on: bool,
    prepared: Prepared<'_>,
    shot: bool,
    screenshots: &mut usize,
) -> Result<(Presented, Vec<vastworld::gpu::Timing>)> {
    let sc = w.swapchain.as_ref().expect("checked by redraw");
    let Some(mut acq) = w.frames.begin(sc)? else {
        return Ok((Presented::Stale, Vec::new()));
    };
    let previous = std::mem::take(&mut acq.previous);
    let target = sc.images[acq.image as usize];
    let format = target.format;
    let (width, height) = match &prepared {
        Prepared::Host(r) => (r.width, r.height),
        Prepared::Gpu(g) => (g.push.width, g.push.height),
    };
    // This slot's previous frame has completed (begin waited for it): its buffers, image
    // and ray-cast frame may be checked, rewritten or replaced.
    let slot = &mut w.slots[acq.slot];
    if let Some(rf) = slot.as_mut().and_then(|s| s.raycast.as_mut()) {
        rf.check(ctx)?;
    }
    if slot
        .as_ref()
        .is_none_or(|s| s.image.extent.width != width || s.image.extent.height != height || s.image.format != format)
    {
        *slot = Some(SlotImages {
            staging: None,
            image: Image::new_2d(ctx, "viewer frame", format, width, height, vk::ImageUsageFlags::SAMPLED)?,
            raycast: None,
        });
    }
    let s = slot.as_mut().expect("made above");
    let gpu = match prepared {
        Prepared::Host(r) => {
            let bytes = r.rgba.len() as u64;
            if s.staging.as_ref().is_none_or(|b| b.size < bytes) {
                s.staging = Some(Buffer::new(
                    ctx,
                    "viewer frame upload",
                    bytes,
                    vk::BufferUsageFlags::TRANSFER_SRC,
                    MemoryLocation::CpuToGpu,
                )?);
            }
            let mut pixels = r.rgba;
            if is_bgra(format) {
                swap_red_blue(&mut pixels);
            }
            ctx.upload(s.staging.as_mut().expect("made above"), 0, &pixels)?;
            s.raycast = None;
            None
        }
        Prepared::Gpu(g) => {
            s.raycast = Some(g.frame);
            Some((g.push, g.pass, g.resolve, g.dag))
        }
    };
    let readback = if shot {
        let n = target.extent.width as u64 * target.extent.height as u64 * 4;
        Some(Buffer::new(
            ctx,
            "viewer screenshot",
            n,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?)
    } else {
        None
    };
    let s = &*s;
    let frame_image = RawImage {
        image: s.image.raw,
        view: s.image.view,
        format,
        extent: s.image.extent,
    };
    let mut f = Frame::record_into(ctx, acq.cmd);
    FramesInFlight::import(&mut f, &target);
    match gpu {
        None => {
            f.import_image(
                frame_image.image,
                vk::ImageAspectFlags::COLOR,
                1,
                vk::ImageLayout::UNDEFINED,
                vastworld::gpu::Scope::NONE,
            );
            f.copy_buffer_to_image(s.staging.as_ref().expect("uploaded above"), &frame_image)?;
        }
        Some((push, pass, resolve, dag)) => {
            let host = HostImage {
                image: frame_image,
                usage: vk::ImageUsageFlags::TRANSFER_DST | vk::ImageUsageFlags::TRANSFER_SRC,
                layout: vk::ImageLayout::UNDEFINED,
                before: vastworld::gpu::Scope::NONE,
                final_layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                after: vastworld::gpu::Scope::TRANSFER_READ,
            };
            let rf = s.raycast.as_ref().expect("stored above");
            resolve.record_to_images(&mut f, pass, dag, rf, &push, &host, None)?;
        }
    }
    let filter = if frame_image.extent == target.extent {
        vk::Filter::NEAREST
    } else {
        vk::Filter::LINEAR
    };
    f.blit(&frame_image, &target, filter);
    if overlay_on {
        let ov = &mut w.overlay;
        f.draw_over(&target, |cmd| ov.draw(cmd, target.extent))?;
    }
    if let Some(buf) = &readback {
        f.copy_raw_image_to_buffer(&target, buf)?;
    }
    // SAFETY: the frame borrows the slot's staging buffer, image and ray-cast frame, which
    // are replaced only after this slot's fence (begin), the scene's passes and DAG, which
    // outlive the window, and the readback, which is waited for below.
    let presented = unsafe { w.frames.submit(ctx, sc, acq, f)? };
    if let Some(mut buf) = readback {
        w.frames.idle()?;
        let n = buf.size as usize;
        let mut px: Vec<u8> = ctx.readback(&mut buf, 0, n)?;
        if is_bgra(format) {
            swap_red_blue(&mut px);
        }
        let dir = a.screenshot_dir.clone().unwrap_or_else(|| PathBuf::from("."));
        let p = dir.join(format!("view_{:04}.png", *screenshots));
        vastworld::image_io::write_png_rgba8(&p, target.extent.width, target.extent.height, &px)?;
        *screenshots += 1;
        if a.frames.is_none() {
            println!("screenshot -> {}", p.display());
        }
    }
    w.overlay.frame_done();
    if w.overlay.has_textures_to_free() {
        w.frames.idle()?;
        w.overlay.free_textures()?;
    }
    Ok((presented, previous))
}
