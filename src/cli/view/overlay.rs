//! The overlay: frame times, resolution, device, memory and scene statistics, and the
//! controls (effect toggles, LOD pixels, GI samples, σt, θc, the shaft stylization), drawn
//! with egui over the swapchain image by egui-ash-renderer.

use anyhow::{Result, anyhow};
use egui_ash_renderer::{DynamicRendering, Options, RenderMode, Renderer};
use winit::event::WindowEvent;
use winit::window::Window;

use vastworld::gpu::{GpuContext, vk};

use super::fly::Fly;
use super::scene::{Scene, Settings};

/// What the last frame measured.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stats {
    /// The passes' GPU time (timestamps).
    pub gpu_ms: f64,
    /// Host time of the render call (submission, wait and readback included).
    pub render_ms: f64,
    /// Host time of the whole frame (render, overlay, copy, present).
    pub frame_ms: f64,
    pub internal: (u32, u32),
    pub window: (u32, u32),
}

/// Buttons pressed this frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct Actions {
    pub screenshot: bool,
    pub save_camera: bool,
    pub frame_scene: bool,
}

/// What the overlay may change.
pub struct OverlayInput<'a> {
    pub settings: &'a mut Settings,
    pub fly: &'a mut Fly,
    pub render_scale: &'a mut f32,
    pub actions: Actions,
}

pub struct Overlay {
    egui: egui::Context,
    state: egui_winit::State,
    renderer: Renderer<egui_ash_renderer::allocator::GpuAllocator>,
    /// The frame's triangles, recorded by [`Overlay::draw`].
    primitives: Vec<egui::ClippedPrimitive>,
    pixels_per_point: f32,
    /// Textures egui let go of, freed once the frames that drew with them are done.
    to_free: Vec<egui::TextureId>,
    pool: vk::CommandPool,
    queue: vk::Queue,
}

impl Overlay {
    pub fn new(ctx: &GpuContext, window: &Window, format: vk::Format, in_flight: usize) -> Result<Self> {
        let egui = egui::Context::default();
        let state = egui_winit::State::new(
            egui.clone(),
            egui::ViewportId::ROOT,
            window,
            Some(window.scale_factor() as f32),
            None,
            Some(ctx.limits().max_image_dimension2_d as usize),
        );
        let srgb = matches!(format, vk::Format::B8G8R8A8_SRGB | vk::Format::R8G8B8A8_SRGB);
        // On the context's own allocator: the overlay's buffers and font texture come out of
        // the same device-memory blocks as the passes'.
        let renderer = Renderer::with_gpu_allocator(
            ctx.shared.shared_allocator(),
            ctx.device().clone(),
            RenderMode::DynamicRendering(DynamicRendering {
                color_attachment_format: format,
                depth_attachment_format: None,
                stencil_attachment_format: None,
            }),
            Options {
                in_flight_frames: in_flight,
                srgb_framebuffer: srgb,
                ..Default::default()
            },
        )
        .map_err(|e| anyhow!("the overlay's renderer: {e}"))?;
        Ok(Self {
            egui,
            state,
            renderer,
            primitives: Vec::new(),
            pixels_per_point: 1.0,
            to_free: Vec::new(),
            pool: ctx.command_pool(),
            queue: ctx.queue,
        })
    }

    /// Passes a window event to egui; true when egui took it (the camera ignores it then).
    pub fn on_event(&mut self, window: &Window, event: &WindowEvent) -> bool {
        self.state.on_window_event(window, event).consumed
    }

    /// Lays out this frame's overlay and uploads the textures it needs.
    pub fn build(
        &mut self,
        window: &Window,
        scene: &Scene,
        stats: &Stats,
        ctx: &GpuContext,
        input: &mut OverlayInput<'_>,
    ) -> Result<()> {
        let raw = self.state.take_egui_input(window);
        let mut out = self.egui.run_ui(raw, |ui| panel(ui, scene, stats, ctx, input));
        self.state.handle_platform_output(window, out.platform_output);
        self.pixels_per_point = out.pixels_per_point;
        self.primitives = self.egui.tessellate(out.shapes, out.pixels_per_point);
        for (id, deltas) in out.textures_delta.set.drain() {
            for delta in &deltas {
                self.renderer
                    .set_texture(self.queue, self.pool, id, delta)
                    .map_err(|e| anyhow!("the overlay's textures: {e}"))?;
            }
        }
        self.to_free.extend(out.textures_delta.free.drain());
        Ok(())
    }

    /// Records the overlay's draws (inside the recorder's rendering on the target).
    pub fn draw(&mut self, cmd: vk::CommandBuffer, extent: vk::Extent2D) -> vastworld::gpu::GpuResult<()> {
        self.renderer
            .cmd_draw(cmd, extent, self.pixels_per_point, &self.primitives)
            .map_err(|e| vastworld::gpu::GpuError::Invalid(format!("drawing the overlay: {e}")))
    }

    /// After a frame was submitted: textures egui dropped go once no frame can use them
    /// (the caller's frames in flight have been waited for when this frees any).
    pub fn frame_done(&mut self) {
        self.primitives.clear();
    }

    /// Frees the textures egui dropped; call only when no frame in flight uses them.
    pub fn free_textures(&mut self) -> Result<()> {
        if !self.to_free.is_empty() {
            for id in std::mem::take(&mut self.to_free) {
                self.renderer
                    .free_texture(id)
                    .map_err(|e| anyhow!("freeing the overlay's textures: {e}"))?;
            }
        }
        Ok(())
    }

    pub fn has_textures_to_free(&self) -> bool {
        !self.to_free.is_empty()
    }
}

fn panel(ui: &mut egui::Ui, scene: &Scene, stats: &Stats, ctx: &GpuContext, input: &mut OverlayInput<'_>) {
    egui::Window::new("vastworld")
        .default_pos([8.0, 8.0])
        .resizable(false)
        .show(ui.ctx(), |ui| {
            let fps = if stats.frame_ms > 0.0 {
                1e3 / stats.frame_ms
            } else {
                0.0
            };
            // lavapipe resolves timestamps behind the overlay's raster work late: on a CPU
            // device the render call's host time is the passes' time.
            let gpu = if ctx.info().device_type == vk::PhysicalDeviceType::CPU {
                "GPU n/a (CPU device)".to_string()
            } else {
                format!("GPU {:.1} ms", stats.gpu_ms)
            };
            ui.label(format!(
                "frame {:.1} ms ({fps:.1} fps): render call {:.1} ms, {gpu}",
                stats.frame_ms, stats.render_ms
            ));
            ui.label(format!(
                "{}x{} rendered, window {}x{}",
                stats.internal.0, stats.internal.1, stats.window.0, stats.window.1
            ));
            ui.label(format!("device: {}", ctx.info().name));
            let rss = resident_bytes().map_or("?".to_string(), |b| format!("{:.0} MiB", b as f64 / 1048576.0));
            ui.label(format!(
                "resident: process {rss}, scene on the GPU {:.1} MiB",
                scene.gpu_bytes() as f64 / 1048576.0
            ));
            for line in scene.stats() {
                ui.label(line);
            }
            ui.separator();
            let s = &mut *input.settings;
            match scene {
                Scene::Dag(_) => {
                    ui.checkbox(&mut s.shadows, "shadows (1)");
                    ui.checkbox(&mut s.reflections, "reflections (2)");
                    ui.checkbox(&mut s.gi, "color bleeding (G)");
                    ui.add(egui::Slider::new(&mut s.gi_samples, 1..=64).text("GI samples"));
                    ui.add(egui::Slider::new(&mut s.lod_pixels, 0.0..=16.0).text("LOD pixels ([ ])"));
                    ui.checkbox(&mut s.shafts, "light shafts (L)");
                    if s.shafts {
                        shaft_controls(ui, s);
                    }
                }
                Scene::City(_) => {
                    ui.checkbox(&mut s.canonical, "canonical view (V)");
                    ui.add(egui::Slider::new(&mut s.canonical_angle, 0.0..=1.5).text("θc (rad)"));
                }
            }
            ui.add(egui::Slider::new(input.render_scale, 0.1..=1.0).text("render scale"));
            ui.add(
                egui::Slider::new(&mut input.fly.speed, 0.01..=10_000.0)
                    .logarithmic(true)
                    .text("speed (units/s)"),
            );
            ui.horizontal(|ui| {
                input.actions.screenshot |= ui.button("screenshot (P)").clicked();
                input.actions.save_camera |= ui.button("save camera (C)").clicked();
                input.actions.frame_scene |= ui.button("frame scene (F)").clicked();
            });
            ui.label("WASD/QE fly, Shift faster, drag to look, Tab hides this, Esc quits");
        });
}

fn shaft_controls(ui: &mut egui::Ui, s: &mut Settings) {
    let st = &mut s.style;
    let mut sigma = st.sigma_t.unwrap_or(0.0);
    let auto = st.sigma_t.is_none();
    ui.horizontal(|ui| {
        let mut set = !auto;
        ui.checkbox(&mut set, "σt");
        if set {
            if sigma <= 0.0 {
                sigma = 1e-3;
            }
            ui.add(egui::Slider::new(&mut sigma, 1e-5..=0.1).logarithmic(true));
            st.sigma_t = Some(sigma);
        } else {
            ui.label("(from the scene's size)");
            st.sigma_t = None;
        }
    });
    optional_slider(ui, "hole filling (texels)", &mut st.fill, 2.0, 0.5..=16.0);
    optional_slider(ui, "epipolar dilation (texels)", &mut st.epipolar_dilate, 8, 1..=64);
    if st.epipolar_dilate.is_some() {
        st.epipolar_close = None;
    }
    let mut holes = st.holes.is_some();
    ui.checkbox(&mut holes, "hole creation");
    match (holes, &mut st.holes) {
        (true, Some(h)) => {
            ui.add(egui::Slider::new(&mut h.0, 0.25..=8.0).text("frequency"));
            ui.add(egui::Slider::new(&mut h.3, -1.0..=1.0).text("threshold"));
        }
        (true, None) => st.holes = Some((1.0, 4, 0.5, 0.0)),
        (false, _) => st.holes = None,
    }
}

/// A checkbox that turns an option on (at `default`) or off, with a slider while on.
fn optional_slider<T: egui::emath::Numeric>(
    ui: &mut egui::Ui,
    label: &str,
    v: &mut Option<T>,
    default: T,
    range: std::ops::RangeInclusive<T>,
) {
    ui.horizontal(|ui| {
        let mut on = v.is_some();
        ui.checkbox(&mut on, label);
        match (on, v.as_mut()) {
            (true, Some(x)) => {
                ui.add(egui::Slider::new(x, range));
            }
            (true, None) => *v = Some(default),
            (false, _) => *v = None,
        }
    });
}

/// The process's resident set (Linux /proc/self/statm).
fn resident_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}
