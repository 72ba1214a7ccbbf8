//! Frames into a host's own images: cameras from the host's view and projection matrices,
//! depth in the host's convention, color and depth written into the host's VkImages in its
//! command buffer and handed back in the layouts it asks for; the host reports completion
//! explicitly or by a timeline semaphore value.

use std::sync::Arc;

use ash::vk;
use glam::{Mat4, Vec3, Vec4Swizzles};

use super::render::{VwFrame, VwTraceOptions, grid_scale, options};
use super::scene::{SceneData, VwScene};
use super::{Fail, VwStatus, call, desc, give, invalid, non_null};
use crate::camera::Camera;
use crate::gpu::Scope;
use crate::gpu::frame::RawImage;
use crate::passes::dag_raycast::TraceOptions;
use crate::passes::dag_raycast::gpu_resolve::HostImage;
use crate::passes::dag_raycast::resolve::{DepthConvention, ResolvePush};

/// A camera as a host engine holds it: column-major view (world → view, right-handed,
/// looking down −Z) and projection (Vulkan clip space, depth [0, 1]) matrices.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwMatrixCamera {
    pub struct_size: u32,
    /// 0: the view matrix maps the scene's world space; 1: grid space (voxels).
    pub grid_space: u32,
    pub view: [f32; 16],
    pub proj: [f32; 16],
    pub width: u32,
    pub height: u32,
}

/// The depth convention of a frame made from a `VwCamera` (eye/target): the distances of
/// the near and far planes (far may be INFINITY), standard (near 0, far 1) or reversed Z.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwDepthRange {
    pub struct_size: u32,
    pub near_plane: f32,
    pub far_plane: f32,
    pub reversed_z: u32,
}

/// A host image the frame writes: handle, format, extent and usage as created, its layout
/// and last access before the frame, and the layout and access it is handed back for.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwImageTarget {
    pub struct_size: u32,
    pub image: vk::Image,
    pub format: vk::Format,
    pub width: u32,
    pub height: u32,
    pub usage: vk::ImageUsageFlags,
    pub layout: vk::ImageLayout,
    pub stage: vk::PipelineStageFlags2,
    pub access: vk::AccessFlags2,
    pub final_layout: vk::ImageLayout,
    pub final_stage: vk::PipelineStageFlags2,
    pub final_access: vk::AccessFlags2,
}

/// A frame of `camera` (grid space) prepared for recording.
pub(crate) unsafe fn create_frame(
    s: &Arc<SceneData>,
    camera: Camera,
    grid_scale: f32,
    depth: Option<DepthConvention>,
    o: &TraceOptions,
    out: *mut *mut VwFrame,
) -> Result<(), Fail> {
    if out.is_null() {
        return Err(invalid("the output handle pointer is NULL"));
    }
    let frame = {
        let _serial = s.shared.serial();
        s.shared.raycast.prepare(&s.shared.ctx, &s.gpu, &camera, o)?
    };
    unsafe {
        give(
            out,
            VwFrame {
                recorded: None,
                flight: None,
                used: false,
                frame,
                scene: s.clone(),
                camera,
                grid_scale,
                depth,
            },
        )
    }
}

/// The camera of a view and a projection matrix, checked: a rigid view (rotation and
/// translation), a symmetric perspective with square pixels for `width` × `height`.
pub fn camera_from_matrices(
    m: &VwMatrixCamera,
    to_grid: impl Fn(Vec3) -> Vec3,
) -> Result<(Camera, DepthConvention), String> {
    if !m.view.iter().chain(&m.proj).all(|x| x.is_finite()) {
        return Err("VwMatrixCamera: the matrices must be finite".into());
    }
    let view = Mat4::from_cols_array(&m.view);
    let proj = Mat4::from_cols_array(&m.proj);
    let r3 = glam::Mat3::from_mat4(view);
    let ortho = (r3 * r3.transpose() - glam::Mat3::IDENTITY)
        .to_cols_array()
        .iter()
        .all(|x| x.abs() < 1e-4);
    if !ortho || r3.determinant() < 0.0 || view.row(3) != glam::Vec4::W {
        return Err("VwMatrixCamera.view: not a rigid transform (rotation and translation only)".into());
    }
    let inv = view.inverse();
    let eye = inv.w_axis.xyz();
    let forward = -inv.z_axis.xyz();
    let up = inv.y_axis.xyz();
    let (sx, sy) = (proj.x_axis.x, proj.y_axis.y);
    let zero = [
        proj.x_axis.y,
        proj.x_axis.z,
        proj.x_axis.w,
        proj.y_axis.x,
        proj.y_axis.z,
        proj.y_axis.w,
        proj.z_axis.x,
        proj.z_axis.y,
        proj.w_axis.x,
        proj.w_axis.y,
        proj.w_axis.w,
    ];
    if zero.iter().any(|&v| v != 0.0) || proj.z_axis.w != -1.0 || sx <= 0.0 || sy == 0.0 {
        return Err("VwMatrixCamera.proj: not a symmetric Vulkan perspective (looking down −Z, w = −z)".into());
    }
    if m.width == 0 || m.height == 0 {
        return Err(format!("VwMatrixCamera: size {}x{}", m.width, m.height));
    }
    let aspect = m.width as f32 / m.height as f32;
    if ((sy.abs() / sx) / aspect - 1.0).abs() > 1e-4 {
        return Err(format!(
            "VwMatrixCamera.proj: aspect {} differs from the image's {}x{} ({aspect}); pixels must be square",
            sy.abs() / sx,
            m.width,
            m.height
        ));
    }
    let fovy = 2.0 * (1.0 / sy.abs()).atan();
    let depth = DepthConvention::from_projection(&proj).map_err(|e| format!("VwMatrixCamera.{e}"))?;
    let e = to_grid(eye);
    // A projection with sy > 0 puts view-space up at the bottom of a Vulkan framebuffer;
    // the image is flipped to match, so the host's raster lines up with it.
    let flip = sy > 0.0;
    let mut cam = Camera::look_at(e, e + forward, up, fovy.to_degrees(), m.width, m.height)
        .map_err(|e| format!("VwMatrixCamera: {e}"))?;
    if flip {
        cam.up = -cam.up;
    }
    Ok((cam, depth))
}

/// Prepares a frame seen by the host's matrices; its depth follows the projection.
///
/// # Safety
/// `scene` is live; `cam` and `opts` are filled structs; `out` a writable handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_create_from_matrices(
    scene: *const VwScene,
    cam: *const VwMatrixCamera,
    opts: *const VwTraceOptions,
    out: *mut *mut VwFrame,
) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let s = &unsafe { non_null(scene, "the scene")? }.0;
        let m = unsafe { desc(cam, "VwMatrixCamera")? };
        let o = options(unsafe { desc(opts, "VwTraceOptions")? })?;
        let grid = m.grid_space != 0;
        let (camera, depth) = camera_from_matrices(m, |v| {
            if grid {
                v
            } else {
                s.dag.grid.to_grid(v.as_dvec3()).as_vec3()
            }
        })
        .map_err(invalid)?;
        unsafe { create_frame(s, camera, grid_scale(s, m.grid_space), Some(depth), &o, out) }
    })
}

pub(crate) fn host_image(t: &VwImageTarget) -> HostImage {
    HostImage {
        image: RawImage {
            image: t.image,
            view: vk::ImageView::null(),
            format: t.format,
            extent: vk::Extent2D {
                width: t.width,
                height: t.height,
            },
        },
        usage: t.usage,
        layout: t.layout,
        before: Scope::new(t.stage, t.access),
        final_layout: t.final_layout,
        after: Scope::new(t.final_stage, t.final_access),
    }
}

/// Records the frame into the host's command buffer `cmd`, writing its color into `color`
/// and, unless NULL, its depth into `depth` (VK_FORMAT_D32_SFLOAT). `range` gives the depth
/// convention of a frame from `vw_frame_create` and must be NULL for one from
/// `vw_frame_create_from_matrices` (its projection gives it). Every image is checked before
/// anything is recorded. Recorded once until the host reports completion.
///
/// # Safety
/// `frame` is live; `cmd` is recording, of the context's queue family; the images are the
/// host's live images as described; `cmd` finishes executing before the frame is destroyed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_record_images(
    frame: *mut VwFrame,
    cmd: vk::CommandBuffer,
    color: *const VwImageTarget,
    depth: *const VwImageTarget,
    range: *const VwDepthRange,
) -> VwStatus {
    call(|| {
        let f = unsafe { frame.as_mut() }.ok_or_else(|| invalid("the frame is NULL"))?;
        if cmd == vk::CommandBuffer::null() {
            return Err(invalid("the command buffer is VK_NULL_HANDLE"));
        }
        let color = host_image(unsafe { desc(color, "the color VwImageTarget")? });
        let depth = if depth.is_null() {
            None
        } else {
            Some(host_image(unsafe { desc(depth, "the depth VwImageTarget")? }))
        };
        let conv = match (f.depth, range.is_null()) {
            (Some(_), false) => {
                return Err(invalid(
                    "VwDepthRange given for a frame from matrices: its projection sets the depth (pass NULL)",
                ));
            }
            (Some(c), true) => c,
            (None, false) => {
                let r = unsafe { desc(range, "VwDepthRange")? };
                DepthConvention::new(r.near_plane, r.far_plane, r.reversed_z != 0)
                    .map_err(|e| invalid(format!("VwDepthRange: {e}")))?
            }
            (None, true) if depth.is_some() => {
                return Err(invalid(
                    "a depth image needs a VwDepthRange for a frame from a VwCamera",
                ));
            }
            // Color only: the depth convention is unused.
            (None, true) => DepthConvention::new(1.0, 2.0, false).expect("valid"),
        };
        let push = ResolvePush::new(&f.camera, f.grid_scale, &conv, false);
        f.record_with(cmd, |rec, frame, s| {
            let sh = &s.shared;
            sh.resolve
                .record_to_images(rec, &sh.raycast, &s.gpu, frame, &push, &color, depth.as_ref())
        })
    })
}

/// The host reports that the command buffer the frame was recorded into has finished
/// executing: what the frame's work held is released, and it may be read or recorded again.
///
/// # Safety
/// `frame` is live, and its command buffer has completed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_completed(frame: *mut VwFrame) -> VwStatus {
    call(|| {
        let f = unsafe { frame.as_mut() }.ok_or_else(|| invalid("the frame is NULL"))?;
        let rec = f
            .recorded
            .take()
            .ok_or_else(|| invalid("the frame is not recorded (or already completed)"))?;
        f.flight = None;
        unsafe { rec.completed()? };
        Ok(())
    })
}

/// As `vw_frame_completed`, once the host's timeline semaphore `semaphore` has reached
/// `value` (signaled by the submission of the frame's command buffer). Never waits: a
/// timeline short of `value` is an error naming its current value.
///
/// # Safety
/// `frame` is live; `semaphore` is a timeline semaphore of the context's device.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_frame_completed_timeline(
    frame: *mut VwFrame,
    semaphore: vk::Semaphore,
    value: u64,
) -> VwStatus {
    call(|| {
        let f = unsafe { frame.as_mut() }.ok_or_else(|| invalid("the frame is NULL"))?;
        if semaphore == vk::Semaphore::null() {
            return Err(invalid("the semaphore is VK_NULL_HANDLE"));
        }
        if f.recorded.is_none() {
            return Err(invalid("the frame is not recorded (or already completed)"));
        }
        let now = unsafe { f.scene.shared.ctx.device().get_semaphore_counter_value(semaphore) }
            .map_err(|r| Fail(VwStatus::Gpu, format!("vkGetSemaphoreCounterValue: {r}")))?;
        if now < value {
            return Err(invalid(format!(
                "the frame has not completed: the timeline is at {now}, the frame completes at {value}"
            )));
        }
        let rec = f.recorded.take().expect("checked above");
        f.flight = None;
        unsafe { rec.completed()? };
        Ok(())
    })
}
