//! Light shafts through the C ABI: a scene's ray-cast frame composed with stylized single
//! scattering from the sun, in one submission (the frame of `vastworld render --shafts`).

use std::ffi::c_char;
use std::sync::Mutex;

use glam::Vec3;

use super::render::{VwCamera, VwTraceOptions, camera, options};
use super::scene::VwScene;
use super::{Fail, VwStatus, call, desc, invalid, non_null};
use crate::passes::shafts::dag_source::dag_bounds;
use crate::passes::shafts::frame::{ShaftFrame, default_sigma_t};
use crate::passes::shafts::gpu_dag_source::DagShaftScene;
use crate::passes::shafts::gpu_over_raycast::RaycastShaftsPass;
use crate::passes::shafts::gpu_tf::GpuTf;
use crate::passes::shafts::noise::HoleParams;
use crate::passes::shafts::render::{Epipolar, Occluders, ShaftOptions, Visibility};
use crate::passes::shafts::tf::{KeyframedTf, TransferFunction};

/// The medium and the stylization; `vw_shaft_options_default` fills `render --shafts`'
/// defaults.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwShaftOptions {
    pub struct_size: u32,
    /// Scattering shadow-map resolution, 16..=16384.
    pub shadow_size: u32,
    /// Extinction per grid unit (voxel); 0: 0.75 / the occupied box's diagonal.
    pub sigma_t: f32,
    pub albedo: f32,
    /// Henyey–Greenstein anisotropy, (−1, 1).
    pub g: f32,
    pub light_radiance: f32,
    /// Sun irradiance of the surfaces.
    pub sun: f32,
    pub bias: f32,
    /// Hole filling: 2D closing radius in texels (0: off).
    pub fill: f32,
    /// 1D epipolar dilation kernel in texels (0: off).
    pub epipolar_dilate: u32,
    /// 1D epipolar closure kernel (0: off; not with dilation).
    pub epipolar_close: u32,
    /// Hole creation: on when `holes_octaves` > 0 (Perlin fBm, Eq. 5.4–5.5).
    pub holes_octaves: u32,
    pub holes_frequency: f32,
    pub holes_persistence: f32,
    pub holes_threshold: f32,
    pub holes_grid: f32,
    pub holes_seed: u64,
}

/// What light shafts keep per scene: the pipelines and the scene's shaft upload.
pub(crate) type ShaftsCell = Mutex<Option<(RaycastShaftsPass, DagShaftScene)>>;

/// Fills `out` with `render --shafts`' defaults (no stylization).
///
/// # Safety
/// `out` is NULL (nothing is written) or a writable `VwShaftOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_shaft_options_default(out: *mut VwShaftOptions) {
    if let Some(o) = unsafe { out.as_mut() } {
        *o = VwShaftOptions {
            struct_size: std::mem::size_of::<VwShaftOptions>() as u32,
            shadow_size: 1024,
            sigma_t: 0.0,
            albedo: 0.8,
            g: 0.6,
            light_radiance: 6.0,
            sun: 2.5,
            bias: 2e-3,
            fill: 0.0,
            epipolar_dilate: 0,
            epipolar_close: 0,
            holes_octaves: 0,
            holes_frequency: 1.0,
            holes_persistence: 0.5,
            holes_threshold: 0.0,
            holes_grid: 8.0,
            holes_seed: 1,
        };
    }
}

fn shaft_options(o: &VwShaftOptions) -> Result<ShaftOptions, Fail> {
    if !(16..=16384).contains(&o.shadow_size) {
        return Err(invalid(format!(
            "VwShaftOptions.shadow_size {}: 16..=16384",
            o.shadow_size
        )));
    }
    if o.epipolar_dilate > 0 && o.epipolar_close > 0 {
        return Err(invalid(
            "VwShaftOptions: epipolar_dilate and epipolar_close exclude each other",
        ));
    }
    if !(o.fill.is_finite() && o.fill >= 0.0) {
        return Err(invalid(format!("VwShaftOptions.fill {}: finite, ≥ 0", o.fill)));
    }
    let holes = (o.holes_octaves > 0)
        .then_some(HoleParams {
            frequency: o.holes_frequency,
            octaves: o.holes_octaves,
            persistence: o.holes_persistence,
            threshold: o.holes_threshold,
            grid: o.holes_grid,
            seed: o.holes_seed,
        })
        .map(|p| p.validate().map(|_| p))
        .transpose()
        .map_err(|e| invalid(format!("VwShaftOptions holes: {e}")))?;
    Ok(ShaftOptions {
        shadow_size: o.shadow_size,
        visibility: Visibility::Epipolar(
            (2 * o.shadow_size).clamp(8, crate::passes::shafts::epipolar_minmax::MAX_SLICES),
        ),
        occluders: Occluders {
            fill: (o.fill > 0.0).then_some(o.fill),
            epipolar: match (o.epipolar_dilate, o.epipolar_close) {
                (0, 0) => None,
                (k, 0) => Some(Epipolar::Dilate(k)),
                (_, k) => Some(Epipolar::Close(k)),
            },
            holes,
            holes_angle: None,
        },
        intermediates: false,
        stage_wall: false,
    })
}

/// The scene's frame for `render --shafts`: the camera, the sun along `trace`'s light
/// direction, the medium of `o`.
pub fn shaft_frame(
    cam: crate::camera::Camera,
    light_dir: Vec3,
    (lo, hi): (Vec3, Vec3),
    o: &VwShaftOptions,
) -> Result<ShaftFrame, String> {
    let mut f = ShaftFrame::new(cam, light_dir, lo, hi).map_err(|e| e.to_string())?;
    f.medium.sigma_t = if o.sigma_t > 0.0 {
        o.sigma_t
    } else {
        default_sigma_t(lo, hi)
    };
    f.medium.albedo = o.albedo;
    f.medium.g = o.g;
    f.light_radiance = o.light_radiance;
    f.sun = o.sun;
    f.bias = o.bias;
    f.validate().map_err(|e| e.to_string())?;
    Ok(f)
}

/// Renders the scene with light shafts composed over it and waits: `pixels` packed sRGB8
/// values in `rgba` (the image `vastworld render --shafts` writes). `tf_json`: NULL, or a
/// transfer function as JSON text (layers, or key frames {"keys": […]} evaluated at
/// `tf_time`) tinting the scattering.
///
/// # Safety
/// `scene` is live; the structs are filled; `tf_json` is NULL or NUL-terminated; `rgba`
/// holds `pixels` values. The host does not use the context's queue meanwhile.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_render_shafts(
    scene: *const VwScene,
    cam: *const VwCamera,
    trace: *const VwTraceOptions,
    shafts: *const VwShaftOptions,
    tf_json: *const c_char,
    tf_time: f32,
    rgba: *mut u32,
    pixels: usize,
) -> VwStatus {
    call(|| {
        let s = &unsafe { non_null(scene, "the scene")? }.0;
        let cam = camera(s, unsafe { desc(cam, "VwCamera")? })?;
        let t = options(unsafe { desc(trace, "VwTraceOptions")? })?;
        let so = unsafe { desc(shafts, "VwShaftOptions")? };
        let opts = shaft_options(so)?;
        let frame =
            shaft_frame(cam, t.light_dir, dag_bounds(&s.dag), so).map_err(|e| invalid(format!("light shafts: {e}")))?;
        let tf = if tf_json.is_null() {
            None
        } else {
            let text = unsafe { super::string(tf_json, "tf_json")? };
            let keyed = serde_json::from_str::<serde_json::Value>(text).is_ok_and(|v| v.get("keys").is_some());
            let baked = if keyed {
                KeyframedTf::from_json(text).and_then(|k| k.eval(tf_time))
            } else {
                TransferFunction::from_json(text).and_then(|t| t.bake())
            };
            Some(baked.map_err(|e| invalid(format!("tf_json: {e}")))?)
        };
        let n = cam.width as usize * cam.height as usize;
        if pixels != n {
            return Err(invalid(format!("rgba holds {pixels} pixels, the camera has {n}")));
        }
        if rgba.is_null() {
            return Err(invalid("rgba is NULL"));
        }
        let ctx = &s.shared.ctx;
        let color = {
            let _serial = s.shared.serial();
            let mut cell = s.shafts.lock().unwrap_or_else(|e| e.into_inner());
            if cell.is_none() {
                *cell = Some((RaycastShaftsPass::new(ctx)?, DagShaftScene::upload(ctx, &s.dag)?));
            }
            let (pass, dscene) = cell.as_ref().expect("made above");
            let gtf = tf.as_ref().map(|t| GpuTf::upload(ctx, t)).transpose()?;
            pass.render(ctx, &s.gpu, dscene, &frame, &t, &opts, gtf.as_ref())?
                .shafts
                .color
        };
        let linear: Vec<[f32; 4]> = color.iter().map(|c| c.to_array()).collect();
        let bytes = crate::image_io::linear_to_srgb8(&linear);
        let out = unsafe { std::slice::from_raw_parts_mut(rgba, n) };
        for (o, p) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *o = u32::from_le_bytes([p[0], p[1], p[2], p[3]]);
        }
        Ok(())
    })
}
