//! Canonical-angle city views through the C ABI: a city loaded from a .vwcity or CityJSON,
//! its canonical or plain view rendered in one call, or recorded into the host's command
//! buffer and color (and depth) images.

use std::ffi::c_char;
use std::sync::Arc;

use ash::vk;
use glam::Vec3;

use super::context::{Shared, VwContext, shared};
use super::images::{VwDepthRange, VwImageTarget, host_image};
use super::{Fail, VwStatus, call, desc, give, invalid, non_null, string};
use crate::camera::Camera;
use crate::gpu::{Frame, Recorded};
use crate::passes::city::frame::CityView;
use crate::passes::city::gpu_view::{CityPass, CityTargets, GpuCity};

pub(crate) struct CityData {
    pass: CityPass,
    city: GpuCity,
    shared: Arc<Shared>,
}

/// An opaque city handle.
pub struct VwCity(Arc<CityData>);

/// A city view (world space: x east, y up, z south of the city's origin).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwCityView {
    pub struct_size: u32,
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    pub fovy_degrees: f32,
    pub width: u32,
    pub height: u32,
    /// 1: canonical view (buildings sheared toward θc, footprint depth test); 0: plain.
    pub canonical: u32,
    /// θc in radians, [0, π/2).
    pub canonical_angle: f32,
}

/// A city view recorded into a host command buffer; destroyed once that has completed.
pub struct VwCityFrame {
    /// Declared first: dropped before what it borrows.
    recorded: Option<Recorded<'static>>,
    /// Counts the frame in its context's frames in flight until it is destroyed.
    _flight: super::context::InFlight,
    /// What the recorded work reads and writes, kept alive until it has completed.
    _targets: Box<CityTargets>,
    _city: Arc<CityData>,
}

fn view(v: &VwCityView) -> Result<CityView, Fail> {
    let cam = Camera::look_at(
        Vec3::from(v.eye),
        Vec3::from(v.target),
        Vec3::from(v.up),
        v.fovy_degrees,
        v.width,
        v.height,
    )
    .map_err(|e| invalid(format!("VwCityView: {e}")))?;
    let mut cv = CityView::new(cam, v.canonical != 0);
    cv.canonical_angle = v.canonical_angle;
    cv.validate().map_err(|e| invalid(format!("VwCityView: {e}")))?;
    Ok(cv)
}

/// Loads a city: a .vwcity (`vastworld city prep`) as saved, anything else as CityJSON
/// (prepared on the fly, each object's highest LoD).
///
/// # Safety
/// `ctx` is live, `path` a NUL-terminated string, `out` a writable handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_city_load(ctx: *const VwContext, path: *const c_char, out: *mut *mut VwCity) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let shared = unsafe { shared(ctx)? };
        let p = std::path::Path::new(unsafe { string(path, "path")? });
        if out.is_null() {
            return Err(invalid("the output handle pointer is NULL"));
        }
        let city = if p.extension().is_some_and(|e| e == "vwcity") {
            crate::city::file::load(p)
        } else {
            crate::city::prep::prepare(p, &Default::default()).map(|(c, _)| c)
        }
        .map_err(|e| Fail(VwStatus::Format, e.to_string()))?;
        let _serial = shared.serial();
        let data = CityData {
            pass: CityPass::new(&shared.ctx)?,
            city: GpuCity::upload(&shared.ctx, &city)?,
            shared: shared.clone(),
        };
        unsafe { give(out, VwCity(Arc::new(data))) }
    })
}

/// Renders a city view and waits: `pixels` = width · height sRGB-encoded RGBA8 values (r
/// in the low byte) in `rgba`.
///
/// # Safety
/// `city` is live, `v` a filled struct, `rgba` holds `pixels` values; the host does not use
/// the context's queue meanwhile.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_city_render(
    city: *const VwCity,
    v: *const VwCityView,
    rgba: *mut u32,
    pixels: usize,
) -> VwStatus {
    call(|| {
        let c = &unsafe { non_null(city, "the city")? }.0;
        let cv = view(unsafe { desc(v, "VwCityView")? })?;
        let n = cv.camera.width as usize * cv.camera.height as usize;
        if pixels != n {
            return Err(invalid(format!("rgba holds {pixels} pixels, the view has {n}")));
        }
        if rgba.is_null() {
            return Err(invalid("rgba is NULL"));
        }
        let img = {
            let _serial = c.shared.serial();
            c.pass.render(&c.shared.ctx, &c.city, &cv)?
        };
        let out = unsafe { std::slice::from_raw_parts_mut(rgba, n) };
        for (o, p) in out.iter_mut().zip(img.color.chunks_exact(4)) {
            *o = u32::from_le_bytes([p[0], p[1], p[2], p[3]]);
        }
        Ok(())
    })
}

/// Records a city view into the host's command buffer `cmd`: its color into `color`
/// (VK_FORMAT_R8G8B8A8_UNORM or _SRGB) and, unless NULL, its depth into `depth`
/// (VK_FORMAT_D32_SFLOAT, standard Z between `range`'s planes, which it then needs;
/// reversed Z is not supported for cities). `out` holds the recorded work: destroy it once
/// `cmd` has finished executing. Every image is checked before anything is recorded.
///
/// # Safety
/// `city` is live; `cmd` is recording, of the context's queue family; the images are the
/// host's live images as described; `out` is a writable handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_city_record_images(
    city: *const VwCity,
    v: *const VwCityView,
    cmd: vk::CommandBuffer,
    color: *const VwImageTarget,
    depth: *const VwImageTarget,
    range: *const VwDepthRange,
    out: *mut *mut VwCityFrame,
) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let c = &unsafe { non_null(city, "the city")? }.0;
        let mut cv = view(unsafe { desc(v, "VwCityView")? })?;
        if cmd == vk::CommandBuffer::null() {
            return Err(invalid("the command buffer is VK_NULL_HANDLE"));
        }
        if out.is_null() {
            return Err(invalid("the output handle pointer is NULL"));
        }
        let (w, h) = (cv.camera.width, cv.camera.height);
        let color = host_image(unsafe { desc(color, "the color VwImageTarget")? });
        color.check("the color image", w, h, false).map_err(invalid)?;
        if !matches!(
            color.image.format,
            vk::Format::R8G8B8A8_UNORM | vk::Format::R8G8B8A8_SRGB
        ) {
            return Err(invalid(format!(
                "the color image: format {:?}; a city view is copied into R8G8B8A8 (UNORM or SRGB) images",
                color.image.format
            )));
        }
        let depth = if depth.is_null() {
            None
        } else {
            let d = host_image(unsafe { desc(depth, "the depth VwImageTarget")? });
            d.check("the depth image", w, h, true).map_err(invalid)?;
            let r = unsafe { desc(range, "VwDepthRange (a depth image needs it)")? };
            if r.reversed_z != 0 {
                return Err(invalid("VwDepthRange: reversed Z is not supported for city views"));
            }
            cv.planes = Some((r.near_plane, r.far_plane));
            cv.validate().map_err(|e| invalid(format!("VwDepthRange: {e}")))?;
            Some(d)
        };
        let flight = c.shared.begin_frame()?;
        let _serial = c.shared.serial();
        let ctx = &c.shared.ctx;
        let targets = Box::new(CityTargets::new(ctx, w, h)?);
        let recorded = {
            // Safety of the borrows: `targets` is boxed (its address is stable) and lives in
            // the returned frame with the city, both dropped after the recorded work.
            let t: &'static CityTargets = unsafe { &*(targets.as_ref() as *const CityTargets) };
            let cd: &'static CityData = unsafe { &*(Arc::as_ptr(c)) };
            let mut f = Frame::record_into(ctx, cmd);
            cd.pass.record(&mut f, &cd.city, &cv, t)?;
            for (img, src) in std::iter::once((&color, &t.color)).chain(depth.as_ref().map(|d| (d, &t.depth))) {
                let target = crate::gpu::frame::RawImage {
                    extent: vk::Extent2D { width: w, height: h },
                    ..img.image
                };
                f.import_image(target.image, target.aspect(), 1, img.layout, img.before);
                f.copy_image(src, &target)?;
                f.hand_over_image(target.image, target.aspect(), 1, img.final_layout, img.after);
            }
            unsafe { f.finish()?.detach() }
        };
        unsafe {
            give(
                out,
                VwCityFrame {
                    recorded: Some(recorded),
                    _flight: flight,
                    _targets: targets,
                    _city: c.clone(),
                },
            )
        }
    })
}

/// Destroys a recorded city frame (NULL: nothing).
///
/// # Safety
/// `frame` is NULL or live, and its command buffer has finished executing.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_city_frame_destroy(frame: *mut VwCityFrame) {
    if let Some(f) = unsafe { frame.as_mut() }
        && let Some(r) = f.recorded.take()
    {
        // Safety: the caller says its command buffer has completed.
        let _ = unsafe { r.completed() };
    }
    unsafe { super::destroy(frame) }
}

/// Destroys a city (NULL: nothing).
///
/// # Safety
/// `city` is NULL or live and not used again.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_city_destroy(city: *mut VwCity) {
    unsafe { super::destroy(city) }
}
