//! Scenes: a .vwdag file loaded and uploaded in the encodings it holds.

use std::ffi::c_char;
use std::sync::Arc;

use super::context::{Shared, VwContext, shared};
use super::{Fail, VwStatus, call, check_size, give, non_null, string};
use crate::dag::Dag;
use crate::dag::format;
use crate::passes::dag_raycast::{AttrLayout, GpuDag};

pub(crate) struct SceneData {
    /// MegaViews' pipelines and traversal upload (vw_views_render), made on first use.
    pub views: super::views::ViewsCell,
    /// Light shafts' pipelines and the scene's shaft upload (vw_render_shafts), on first use.
    pub shafts: super::shafts::ShaftsCell,
    pub shared: Arc<Shared>,
    pub dag: Dag,
    pub gpu: GpuDag,
}

/// An opaque scene handle.
pub struct VwScene(pub(crate) Arc<SceneData>);

/// What `vw_scene_info` reports.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwSceneInfo {
    pub struct_size: u32,
    pub levels: u32,
    /// Leaf voxels.
    pub voxels: u64,
    /// Λ: SVO nodes, leaves included (attribute entries).
    pub svo_nodes: u64,
    /// Inner DAG nodes after merging.
    pub dag_nodes: u64,
    /// Device memory of the uploaded scene.
    pub gpu_bytes: u64,
    /// The world→grid transform: grid = (world − origin) · scale.
    pub grid_origin: [f64; 3],
    pub grid_scale: f64,
}

/// Loads a .vwdag file and uploads it: the geometry in the file's encoding (all
/// compressions for NODES files), attributes plain or palette-compressed as stored.
///
/// # Safety
/// `ctx` is a live context, `path` a NUL-terminated string, `out` a writable handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_scene_load(ctx: *const VwContext, path: *const c_char, out: *mut *mut VwScene) -> VwStatus {
    unsafe { super::clear(out) };
    call(|| {
        let shared = unsafe { shared(ctx)? };
        let path = unsafe { string(path, "path")? };
        if out.is_null() {
            return Err(super::invalid("the output handle pointer is NULL"));
        }
        let bytes = std::fs::read(path).map_err(|e| Fail(VwStatus::Io, format!("{path}: {e}")))?;
        let (dag, enc, compressed) =
            format::from_bytes_compressed(&bytes).map_err(|m| Fail(VwStatus::Format, format!("{path}: {m}")))?;
        drop(bytes);
        let geometry = enc.geometry.unwrap_or_else(crate::dag::encode::EncodeOptions::all);
        let layout = if enc.palette {
            AttrLayout::Palette
        } else {
            AttrLayout::Plain
        };
        let gpu = {
            let _serial = shared.serial();
            GpuDag::upload_with(&shared.ctx, &dag, geometry, layout, &compressed)?
        };
        unsafe {
            give(
                out,
                VwScene(Arc::new(SceneData {
                    views: Default::default(),
                    shafts: Default::default(),
                    shared,
                    dag,
                    gpu,
                })),
            )
        }
    })
}

/// Fills `info` (its `struct_size` set by the caller).
///
/// # Safety
/// `scene` is a live scene, `info` a writable `VwSceneInfo`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_scene_info(scene: *const VwScene, info: *mut VwSceneInfo) -> VwStatus {
    call(|| {
        let s = &unsafe { non_null(scene, "the scene")? }.0;
        unsafe { check_size(info as *const VwSceneInfo, "VwSceneInfo")? };
        let d = &s.dag;
        let g = d.grid;
        unsafe {
            std::ptr::write_unaligned(
                info,
                VwSceneInfo {
                    struct_size: std::mem::size_of::<VwSceneInfo>() as u32,
                    levels: d.levels,
                    voxels: d.voxel_count(),
                    svo_nodes: d.svo_node_count(),
                    dag_nodes: d.nodes.iter().map(|l| l.masks.len() as u64).sum(),
                    gpu_bytes: s.gpu.bytes,
                    grid_origin: g.origin.to_array(),
                    grid_scale: g.scale,
                },
            )
        };
        Ok(())
    })
}

/// Destroys a scene handle (NULL: nothing); frames made from it keep it alive.
///
/// # Safety
/// `scene` is NULL or a live scene, not used again.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_scene_destroy(scene: *mut VwScene) {
    unsafe { super::destroy(scene) }
}
