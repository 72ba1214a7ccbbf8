//! Ray casting a scene: in one call, or as a frame recorded into a host command buffer.

use std::sync::Arc;

use ash::vk;
use glam::Vec3;

use super::scene::{SceneData, VwScene};
use super::{Fail, VwStatus, call, desc, invalid, non_null};
use crate::camera::Camera;
use crate::gpu::{Frame, Recorded};
use crate::passes::dag_raycast::{GpuImage, RaycastFrame, TraceOptions};

/// A pinhole camera (DESIGN.md's model).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwCamera {
    pub struct_size: u32,
    /// 0: `eye`, `target` in the scene's world space; 1: in grid space (voxels).
    pub grid_space: u32,
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    /// Vertical field of view, (0, 180).
    pub fovy_degrees: f32,
    pub width: u32,
    pub height: u32,
}

/// Shading options; `vw_trace_options_default` fills the library's defaults.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwTraceOptions {
    pub struct_size: u32,
    /// Stop descending below this projected node size in pixels (0: always to the leaves).
    pub lod_pixels: f32,
    /// Direction towards the light (any length > 0).
    pub light_dir: [f32; 3],
    pub ambient: f32,
    /// Linear RGB of misses.
    pub background: [f32; 3],
    pub shadows: u32,
    pub reflections: u32,
    /// Color-bleeding samples per pixel, 0..=4096.
    pub gi_samples: u32,
}

/// A frame prepared for recording into a host command buffer.
pub struct VwFrame {
    /// The recorded work, waiting for the host's command buffer to complete. Declared first:
    /// dropped before the frame and scene it borrows.
    pub(crate) recorded: Option<Recorded<'static>>,
    /// Counts the frame in its context's frames in flight while `recorded` is Some.
    pub(crate) flight: Option<super::context::InFlight>,
    /// Recorded (and not yet reported complete).
    pub(crate) used: bool,
    pub(crate) frame: RaycastFrame,
    pub(crate) scene: Arc<SceneData>,
    /// The camera (grid space) and grid units per unit of the camera's space.
    pub(crate) camera: Camera,
    pub(crate) grid_scale: f32,
    /// The host's depth convention, when the camera came from its projection matrix.
    pub(crate) depth: Option<crate::passes::dag_raycast::resolve::DepthConvention>,
}

/// Fills `out` with the defaults (shadows and reflections off, no color bleeding).
///
/// # Safety
/// `out` is NULL (nothing is written) or a writable `VwTraceOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_trace_options_default(out: *mut VwTraceOptions) {
    let d = TraceOptions::default();
    if let Some(o) = unsafe { out.as_mut() } {
        *o = VwTraceOptions {
            struct_size: std::mem::size_of::<VwTraceOptions>() as u32,
            lod_pixels: d.lod_pixels,
            light_dir: d.light_dir.to_array(),
            ambient: d.ambient,
            background: d.background.to_array(),
            shadows: d.shadows as u32,
            reflections: d.reflections as u32,
            gi_samples: d.gi_samples,
        };
    }
}

/// Grid units per unit of a camera's space (1 in grid space).
pub(crate) fn grid_scale(s: &SceneData, grid_space: u32) -> f32 {
    if grid_space != 0 { 1.0 } else { s.dag.grid.scale as f32 }
}

pub(crate) fn camera(s: &SceneData, c: &VwCamera) -> Result<Camera, Fail> {
    let (eye, target) = (Vec3::from(c.eye), Vec3::from(c.target));
    let to_grid = |v: Vec3| {
        if c.grid_space != 0 {
            v
        } else {
            s.dag.grid.to_grid(v.as_dvec3()).as_vec3()
        }
    };
    Camera::look_at(
        to_grid(eye),
        to_grid(target),
        Vec3::from(c.up),
        c.fovy_degrees,
        c.width,
        c.height,
    )
    .map_err(|e| invalid(format!("VwCamera: {e}")))
}

pub(crate) fn options(o: &VwTraceOptions) -> Result<TraceOptions, Fail> {
    let light = Vec3::from(o.light_dir);
    if !(light.is_finite() && light.length_squared() > 0.0) {
        return Err(invalid("VwTraceOptions.light_dir must be finite and non-zero"));
    }
    if !(o.lod_pixels.is_finite() && o.lod_pixels >= 0.0) {
        return Err(invalid(format!(
            "VwTraceOptions.lod_pixels {} must be finite, ≥ 0",
            o.lod_pixels
        )));
    }
    if !(o.ambient.is_finite() && Vec3::from(o.background).is_finite()) {
        return Err(invalid("VwTraceOptions.ambient and background must be finite"));
    }
    if o.gi_samples > 4096 {
        return Err(invalid(format!(
            "VwTraceOptions.gi_samples {}: at most 4096",
            o.gi_samples
        )));
    }
    Ok(TraceOptions {
        lod_pixels: o.lod_pixels,
        background: Vec3::from(o.background),
        light_dir: light.normalize(),
        ambient: o.ambient,
        shadows: o.shadows != 0,
        reflections: o.reflections != 0,
        gi_samples: o.gi_samples,
    })
}

/// Copies an image out: packed sRGB8 color (r in the low byte), and where `depth` is not
/// NULL the world-space distance along each ray (−1 for a miss).
unsafe fn write_out(s: &SceneData, img: &GpuImage, rgba: *mut u32, depth: *mut f32, pixels: usize) -> Result<(), Fail> {
    let n = img.color.len();
    if pixels != n {
        return Err(invalid(format!(
            "the output holds {pixels} pixels, the image has {}x{} = {n}",
            img.width, img.height
        )));
    }
    if rgba.is_null() {
        return Err(invalid("rgba is NULL"));
    }
    let (a, d) = (rgba as usize, depth as usize);
    if !depth.is_null() && a < d + 4 * n && d < a + 4 * n {
        return Err(invalid("rgba and depth overlap"));
    }
    unsafe { std::slice::from_raw_parts_mut(rgba, n) }.copy_from_slice(&img.color);
    if !depth.is_null() {
        let scale = s.dag.grid.scale as f32;
        let out = unsafe { std::slice::from_raw_parts_mut(depth, n) };
        for (d, h) in out.iter_mut().zip(&img.hits) {
            *d = h.map_or(-1.0, |h| h.3 / scale);
        }
    }
    Ok(())
}

/// Renders `scene` on the context's queue and waits: `pixels` (= width · height) values in
/// `rgba` and, unless NULL, in `depth`.
///
/// # Safety
/// `scene` is live; `cam` and `opts` are filled structs; `rgba` (and `depth` unless NULL)
/// hold `pixels` values. The host does not use the context's queue meanwhile.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_render(
    scene: *const VwScene,
    cam: *const VwCamera,
    opts: *const VwTraceOptions,
    rgba: *mut u32,
    depth: *mut f32,
    pixels: usize,
) -> VwStatus {
    call(|| {
        let s = &unsafe { non_null(scene, "the scene")? }.0;
        let camera = camera(s, unsafe { desc(cam, "VwCamera")? })?;
        let o = options(unsafe { desc(opts, "VwTraceOptions")? })?;
        if pixels != camera.width as usize * camera.height as usize {
            return Err(invalid(format!(
                "the output holds {pixels} pixels, the camera has {}x{}",
                camera.width, camera.height
            )));
        }
        let img = {
            let _serial = s.shared.serial();
            s.shared.raycast.render(&s.shared.ctx, &s.gpu, &camera, &o)?
        };
        unsafe { write_out(s, &img, rgba, depth, pixels) }
    })
}

/// Prepares a frame (its output buffer, parameters and descriptor set) for
/// `vw_frame_record`.
///
/// # Safety
/// `scene` is live; `cam` and `opts` are filled structs; `out` a writable handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_create(
    scene: *const VwScene,
    cam: *const VwCamera,
    opts: *const VwTraceOptions,
    out: *mut *mut VwFrame,
) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let s = &unsafe { non_null(scene, "the scene")? }.0;
        let c = unsafe { desc(cam, "VwCamera")? };
        let camera = camera(s, c)?;
        let o = options(unsafe { desc(opts, "VwTraceOptions")? })?;
        unsafe { super::images::create_frame(s, camera, grid_scale(s, c.grid_space), None, &o, out) }
    })
}

/// Records the frame into the host's command buffer `cmd` (recording, of the context's
/// queue family), once; the host submits it once. Its last command is a barrier from the
/// compute shader's writes to transfer and host reads; a host that reads
/// `vw_frame_output`'s buffer in its own shaders adds its barrier after it. The compute
/// pipeline, descriptor set 0 and push constants of `cmd` are left bound to the frame's.
///
/// # Safety
/// `cmd` is recording; it finishes executing before the frame is destroyed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_record(frame: *mut VwFrame, cmd: vk::CommandBuffer) -> VwStatus {
    call(|| {
        let f = unsafe { frame.as_mut() }.ok_or_else(|| invalid("the frame is NULL"))?;
        if cmd == vk::CommandBuffer::null() {
            return Err(invalid("the command buffer is VK_NULL_HANDLE"));
        }
        f.record_with(cmd, |rec, frame, s| frame.record(&s.shared.raycast, &s.gpu, rec))
    })
}

impl VwFrame {
    /// Records the frame into the host's `cmd` with `record`, once it has no recording in
    /// flight, and counts it in its context's frames in flight until completion is reported.
    pub(crate) fn record_with(
        &mut self,
        cmd: vk::CommandBuffer,
        record: impl for<'a> FnOnce(&mut Frame<'a>, &'a RaycastFrame, &'a SceneData) -> crate::gpu::GpuResult<()>,
    ) -> Result<(), Fail> {
        if self.recorded.is_some() {
            return Err(invalid(
                "the frame is recorded and has not completed (vw_frame_read, vw_frame_completed or \
                 vw_frame_completed_timeline report that)",
            ));
        }
        let s = &*self.scene;
        let flight = s.shared.begin_frame()?;
        let mut rec = Frame::record_into(&s.shared.ctx, cmd);
        record(&mut rec, &self.frame, s)?;
        let rec = rec.finish()?;
        // Safety: the frame and its scene (held by `self`) outlive `recorded`, dropped first.
        self.recorded = Some(unsafe { rec.detach() });
        self.flight = Some(flight);
        self.used = true;
        Ok(())
    }
}

/// The frame's output buffer and size: per pixel 8 u32 (packed sRGB8 color, voxel x, y, z,
/// level, attribute index lo, hi, grid-space distance as float bits; level 0xffffffff for
/// a miss).
///
/// # Safety
/// `frame` is live; `buffer` and `size` are writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_output(frame: *const VwFrame, buffer: *mut vk::Buffer, size: *mut u64) -> VwStatus {
    call(|| {
        let f = unsafe { non_null(frame, "the frame")? };
        if buffer.is_null() || size.is_null() {
            return Err(invalid("buffer or size is NULL"));
        }
        let (b, n) = f.frame.output();
        unsafe { (*buffer, *size) = (b, n) };
        Ok(())
    })
}

/// Reads the frame's image as `vw_render` returns it, after the command buffer it was
/// recorded into has finished executing (before that: an error, not a wait).
///
/// # Safety
/// `frame` is live; `rgba` (and `depth` unless NULL) hold `pixels` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_read(
    frame: *mut VwFrame,
    rgba: *mut u32,
    depth: *mut f32,
    pixels: usize,
) -> VwStatus {
    call(|| {
        let f = unsafe { frame.as_mut() }.ok_or_else(|| invalid("the frame is NULL"))?;
        if !f.used {
            return Err(invalid("the frame has not been recorded (vw_frame_record) yet"));
        }
        let timings = match f.recorded.take() {
            Some(rec) if !rec.available()? => {
                f.recorded = Some(rec);
                return Err(invalid(
                    "the frame's command buffer has not been submitted, or has not finished executing",
                ));
            }
            // Safety: its timestamps are written, so the command buffer has executed.
            Some(rec) => {
                f.flight = None;
                unsafe { rec.completed()? }.timings
            }
            None => Vec::new(),
        };
        let img = {
            let _serial = f.scene.shared.serial();
            f.frame.read(&f.scene.shared.ctx, timings)?
        };
        unsafe { write_out(&f.scene, &img, rgba, depth, pixels) }
    })
}

/// Destroys a frame (NULL: nothing).
///
/// # Safety
/// `frame` is NULL or live, its command buffer done executing, and not used again.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_destroy(frame: *mut VwFrame) {
    unsafe { super::destroy(frame) }
}
