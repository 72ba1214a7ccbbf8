//! MegaViews through the C ABI: many omnidirectional (or cone-limited) depth maps of a
//! scene at once, by MegaViews, ManyLoDs or brute force, fused per view into the host's
//! memory. The scene hierarchy is the loaded DAG itself (uploaded for MegaViews on first use).

use std::sync::{Arc, Mutex};

use glam::Vec3;

use super::scene::{SceneData, VwScene};
use super::{Fail, VwStatus, call, desc, invalid, non_null};
use crate::dag::encode::EncodeOptions;
use crate::passes::megaviews::View;
use crate::passes::megaviews::gpu_traverse::{GpuOptions, GpuScene, GpuSceneDag, GpuViews, MegaViewsGpu, Method};
use crate::passes::megaviews::gpu_view_tree::{GpuViewTreeBuilder, MAX_CAPACITY};
use crate::passes::megaviews::view_tree::ViewTree;

/// The views: `count` positions, and per view a unit direction and a half angle φ of its
/// cone (NULL directions: omnidirectional, φ = π).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwViews {
    pub struct_size: u32,
    /// 0: positions in the scene's world space (depths are returned in world units);
    /// 1: grid space (voxels).
    pub grid_space: u32,
    pub count: u32,
    /// 3 floats per view.
    pub positions: *const f32,
    /// NULL, or 3 floats per view (unit length).
    pub directions: *const f32,
    /// NULL (with directions: π/2, a hemisphere), or 1 float per view in (0, π].
    pub phi: *const f32,
}

/// How the maps are made.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct VwViewsOptions {
    pub struct_size: u32,
    /// `VW_VIEWS_MEGAVIEWS`, `VW_VIEWS_MANYLODS` or `VW_VIEWS_BRUTE_FORCE`.
    pub method: u32,
    /// R: each hemisphere is R × R texels; a power of two, 4..=256.
    pub resolution: u32,
}

pub const VW_VIEWS_MEGAVIEWS: u32 = 0;
pub const VW_VIEWS_MANYLODS: u32 = 1;
pub const VW_VIEWS_BRUTE_FORCE: u32 = 2;

/// What MegaViews keeps per scene: the pipelines (per context) and the DAG's traversal
/// upload, made on first use.
pub(crate) struct ViewsState {
    pass: MegaViewsGpu,
    builder: GpuViewTreeBuilder,
    /// (with the leaf list brute force needs, scene)
    scene: Option<(bool, GpuScene)>,
}

fn views_of(v: &VwViews, to_grid: impl Fn(Vec3) -> Vec3) -> Result<Vec<View>, Fail> {
    if v.count == 0 {
        return Err(invalid("VwViews.count is 0: there is nothing to render"));
    }
    if v.count > MAX_CAPACITY {
        return Err(invalid(format!("VwViews.count {}: at most {MAX_CAPACITY}", v.count)));
    }
    if v.positions.is_null() {
        return Err(invalid("VwViews.positions is NULL"));
    }
    if v.directions.is_null() && !v.phi.is_null() {
        return Err(invalid("VwViews.phi needs directions"));
    }
    let n = v.count as usize;
    let pos = unsafe { std::slice::from_raw_parts(v.positions, 3 * n) };
    let dir = (!v.directions.is_null()).then(|| unsafe { std::slice::from_raw_parts(v.directions, 3 * n) });
    let phi = (!v.phi.is_null()).then(|| unsafe { std::slice::from_raw_parts(v.phi, n) });
    (0..n)
        .map(|i| {
            let p = to_grid(Vec3::from_slice(&pos[3 * i..]));
            Ok(match dir {
                None => View::omni(p),
                Some(d) => {
                    let a = phi.map_or(std::f32::consts::FRAC_PI_2, |f| f[i]);
                    if !(a > 0.0 && a <= std::f32::consts::PI) {
                        return Err(invalid(format!("VwViews.phi[{i}] = {a}: must lie in (0, π]")));
                    }
                    View {
                        pos: p,
                        dir: Vec3::from_slice(&d[3 * i..]),
                        phi: a,
                    }
                }
            })
        })
        .collect()
}

/// Renders the views' depth maps and waits. `maps` receives `floats` = count · 2 · R²
/// values: per view (in the caller's order) two R × R hemispheres, h = 0 for directions with
/// x ≥ 0 and h = 1 for x < 0; a direction d (unit) falls in texel h·R² + j·R + i with
/// (i, j) = ⌊((d.y, d.z) / (1 + |d.x|) + 1) / 2 · R⌋; each texel the distance to the
/// nearest surface seen through it (world units, or grid units for grid-space views),
/// +INFINITY where nothing is seen.
///
/// # Safety
/// `scene` is live; `views` and `opts` are filled structs whose arrays hold `count` views;
/// `maps` holds `floats` values. The host does not use the context's queue meanwhile.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn vw_views_render(
    scene: *const VwScene,
    views: *const VwViews,
    opts: *const VwViewsOptions,
    maps: *mut f32,
    floats: usize,
) -> VwStatus {
    call(|| {
        let s = &unsafe { non_null(scene, "the scene")? }.0;
        let v = unsafe { desc(views, "VwViews")? };
        let o = unsafe { desc(opts, "VwViewsOptions")? };
        let method = match o.method {
            VW_VIEWS_MEGAVIEWS => Method::MegaViews,
            VW_VIEWS_MANYLODS => Method::ManyLods,
            VW_VIEWS_BRUTE_FORCE => Method::BruteForce,
            m => {
                return Err(invalid(format!(
                    "VwViewsOptions.method {m}: 0 MegaViews, 1 ManyLoDs, 2 brute force"
                )));
            }
        };
        let r = o.resolution;
        if !(r.is_power_of_two() && (4..=256).contains(&r)) {
            return Err(invalid(format!(
                "VwViewsOptions.resolution {r}: a power of two in 4..=256"
            )));
        }
        let world = v.grid_space == 0;
        let grid = &s.dag.grid;
        let list = views_of(v, |p| if world { grid.to_grid(p.as_dvec3()).as_vec3() } else { p })?;
        ViewTree::check(&list, s.dag.levels).map_err(|e| invalid(format!("VwViews: {e}")))?;
        let want = v.count as usize * 2 * (r * r) as usize;
        if floats != want {
            return Err(invalid(format!(
                "maps holds {floats} floats; {} views of 2·{r}² need {want}",
                v.count
            )));
        }
        if maps.is_null() {
            return Err(invalid("maps is NULL"));
        }
        let fused = render(s, &list, method, r)?;
        let out = unsafe { std::slice::from_raw_parts_mut(maps, want) };
        let scale = if world { 1.0 / grid.scale as f32 } else { 1.0 };
        for (o, d) in out.iter_mut().zip(&fused) {
            *o = if d.is_finite() { d * scale } else { *d };
        }
        Ok(())
    })
}

fn render(s: &Arc<SceneData>, views: &[View], method: Method, res: u32) -> Result<Vec<f32>, Fail> {
    let ctx = &s.shared.ctx;
    let _serial = s.shared.serial();
    let mut guard = s.views.lock().unwrap_or_else(|e| e.into_inner());
    if guard.is_none() {
        *guard = Some(ViewsState {
            pass: MegaViewsGpu::new(ctx)?,
            builder: GpuViewTreeBuilder::new(ctx)?,
            scene: None,
        });
    }
    let st = guard.as_mut().expect("made above");
    let brute = method == Method::BruteForce;
    // Brute force needs the leaf list: upload again with it when the cached scene lacks it.
    if st.scene.as_ref().is_none_or(|(has_leaves, _)| brute && !has_leaves) {
        st.scene = None;
        st.scene = Some((
            brute,
            GpuSceneDag::upload(ctx, &s.dag, EncodeOptions::all(), brute)?.into(),
        ));
    }
    let scene = &st.scene.as_ref().expect("uploaded above").1;
    let opts = GpuOptions {
        res,
        ..Default::default()
    };
    let gv = match method {
        Method::MegaViews => {
            GpuViews::build(ctx, &st.builder, views, scene.levels()).map_err(|e| invalid(format!("VwViews: {e}")))?
        }
        _ => GpuViews::flat(ctx, views)?,
    };
    let mut frame = match method {
        Method::BruteForce => st.pass.brute_force(ctx, scene, &gv, &opts)?,
        m => st.pass.traverse_and_fuse(ctx, scene, &gv, &opts, m)?,
    };
    Ok(frame.read_fused(ctx)?)
}

/// Per scene: MegaViews' state, made by the first `vw_views_render`.
pub(crate) type ViewsCell = Mutex<Option<ViewsState>>;
