//! The fused shadow maps the gathering reads: `f32[n_views · 2 · R · R]`, view-major in the
//! views' order, each view's dual paraboloid map at
//! [`direction_to_pixel`](crate::passes::megaviews::paraboloid::direction_to_pixel)
//! (hemisphere · R² + j · R + i), the value = distance from the view's position to the
//! nearest voxel center in that direction, `+inf` where empty. [`GpuMapMaker`] makes them on
//! the GPU (the GPU view tree build, traversal and fusion of
//! [`crate::passes::megaviews::gpu_traverse`], bit-identical to the CPU reference); [`cpu_maps`] on
//! the CPU, for the CPU references and for [`upload_maps`].

use super::GpuVpls;
use super::{RadiosityError, bad};
use crate::gpu::{Buffer, GpuContext, GpuError, GpuResult, MemoryLocation, vk};
use crate::gpu::{Frame, Timing};
use crate::passes::megaviews::gpu_traverse::{
    GpuFrame, GpuOptions, GpuScene, GpuSceneDag, GpuSceneTree, GpuViews, MegaViewsGpu, Method, PendingFrame,
};
use crate::passes::megaviews::gpu_view_tree::GpuViewTreeBuilder;
use crate::passes::megaviews::{
    Fusion, SceneHierarchy, SceneTree, TraversalOptions, View, ViewTree, brute_force, fuse, manylods, megaviews,
    view_map,
};

/// How the maps are made (on the CPU by [`cpu_maps`], on the GPU by
/// [`GpuMapMaker::maps_by`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapMethod {
    /// The MegaViews traversal + fusion with the seed's hole filling.
    MegaViews,
    /// The scene hierarchy against each view alone [HREB11] (no view hierarchy).
    ManyLoDs,
    /// Every leaf voxel center into every view (the ground truth; O(voxels · views)).
    BruteForce,
}

/// Largest map resolution the passes accept.
pub const MAX_RES: u32 = 256;

pub fn check_res(res: u32) -> Result<u32, RadiosityError> {
    if (1..=MAX_RES).contains(&res) {
        Ok(res)
    } else {
        bad("map resolution", res, "1..=256")
    }
}

/// Floats in the maps of `views` views at resolution `res`.
pub fn map_len(views: u64, res: u32) -> u64 {
    views * 2 * res as u64 * res as u64
}

/// Checks that `len` floats are the maps of `views` views at `res`.
pub fn check_maps(len: u64, views: u64, res: u32) -> Result<(), RadiosityError> {
    check_res(res)?;
    let expected = map_len(views, res);
    if len != expected {
        return Err(RadiosityError::MapSize {
            got: len,
            expected,
            views,
            res,
        });
    }
    Ok(())
}

/// The fused maps of `views` over `scene` on the CPU (the view octree spans the scene grid,
/// so every view must lie in [0, 2^levels)³; VPLs and particles do).
/// The scene is the DAG itself ([`crate::passes::megaviews::DagScene`]) or its expanded SVO:
/// the maps are the same.
pub fn cpu_maps<S: SceneHierarchy>(
    scene: &S,
    views: &[View],
    res: u32,
    method: MapMethod,
) -> Result<Vec<f32>, RadiosityError> {
    check_res(res)?;
    if views.is_empty() {
        return Ok(Vec::new());
    }
    let per_view: Vec<Vec<f32>> = match method {
        MapMethod::MegaViews => {
            let tree = ViewTree::new(views, scene.levels())?;
            let opts = TraversalOptions {
                res,
                ..Default::default()
            };
            let r = megaviews(scene, &tree, &opts)?;
            fuse(&tree, &r, Fusion::SeedHoleFill)
                .into_iter()
                .map(|f| f.map.depth)
                .collect()
        }
        // Each view's own map, pushed down and limited to its frustum (as the GPU does).
        MapMethod::ManyLoDs => {
            let opts = TraversalOptions {
                res,
                ..Default::default()
            };
            let maps = manylods(scene, views, &opts)?.0;
            maps.iter()
                .zip(views)
                .map(|(m, v)| view_map(m, v))
                .collect::<Result<_, _>>()?
        }
        MapMethod::BruteForce => {
            let maps = brute_force(scene, views, res)?;
            maps.iter()
                .zip(views)
                .map(|(m, v)| view_map(m, v))
                .collect::<Result<_, _>>()?
        }
    };
    Ok(per_view.concat())
}

/// Uploads maps into a device-local storage buffer (reached by device address; at least 4
/// bytes when there are no views).
pub fn upload_maps(ctx: &GpuContext, maps: &[f32]) -> GpuResult<Buffer> {
    let mut b = Buffer::new(
        ctx,
        "fused shadow maps",
        (std::mem::size_of_val(maps) as u64).max(4),
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
    )?;
    ctx.upload(&mut b, 0, maps)?;
    Ok(b)
}

/// The fused maps on the GPU: MegaViews over one DAG, as its own scene hierarchy
/// ([`GpuMapMaker::from_dag`]) or expanded ([`GpuMapMaker::new`]).
pub struct GpuMapMaker {
    pass: MegaViewsGpu,
    builder: GpuViewTreeBuilder,
    scene: GpuScene,
    pub levels: u32,
    /// Pair queue memory of each frame (the seed's memory bound; more passes when a frame
    /// needs more).
    pub max_queue_bytes: u64,
}

impl GpuMapMaker {
    /// Uploads the scene hierarchy (the expanded SVO, ≤ 11 levels) and creates the pipelines.
    pub fn new(ctx: &GpuContext, scene: &SceneTree) -> GpuResult<Self> {
        Ok(Self {
            pass: MegaViewsGpu::new(ctx)?,
            builder: GpuViewTreeBuilder::new(ctx)?,
            scene: GpuSceneTree::upload(ctx, scene)?.into(),
            levels: scene.levels,
            max_queue_bytes: GpuOptions::default().max_queue_bytes,
        })
    }

    /// Uploads the DAG as the scene hierarchy (any level up to 17; its geometry in
    /// `options`' encoding, with the leaf list when brute force will be asked for).
    pub fn from_dag(
        ctx: &GpuContext,
        dag: &crate::dag::Dag,
        options: crate::dag::encode::EncodeOptions,
        brute_force: bool,
    ) -> GpuResult<Self> {
        Ok(Self {
            pass: MegaViewsGpu::new(ctx)?,
            builder: GpuViewTreeBuilder::new(ctx)?,
            scene: GpuSceneDag::upload(ctx, dag, options, brute_force)?.into(),
            levels: dag.levels,
            max_queue_bytes: GpuOptions::default().max_queue_bytes,
        })
    }

    /// The scene component's bytes on the GPU.
    pub fn scene_bytes(&self) -> u64 {
        self.scene.bytes()
    }

    /// Builds the view tree of `views` on the GPU, traverses and fuses at resolution `res`
    /// (a power of two): `frame.fused` holds the maps in the views' order. `views` must not
    /// be empty (use [`upload_maps`] of nothing then).
    pub fn maps(&self, ctx: &GpuContext, views: &[View], res: u32) -> GpuResult<GpuFrame> {
        check_res(res)?;
        let gv =
            GpuViews::build(ctx, &self.builder, views, self.levels).map_err(|e| GpuError::Invalid(e.to_string()))?;
        let opts = GpuOptions {
            res,
            max_queue_bytes: self.max_queue_bytes,
            ..Default::default()
        };
        self.pass
            .traverse_and_fuse(ctx, &self.scene, &gv, &opts, Method::MegaViews)
    }

    /// The maps of `views` made by `method`: MegaViews as [`Self::maps`]; ManyLoDs and brute
    /// force over one-view trees (the baselines of `bench views`).
    pub fn maps_by(&self, ctx: &GpuContext, views: &[View], res: u32, method: MapMethod) -> GpuResult<GpuFrame> {
        if method == MapMethod::MegaViews {
            return self.maps(ctx, views, res);
        }
        check_res(res)?;
        let gv = GpuViews::flat(ctx, views)?;
        let opts = GpuOptions {
            res,
            max_queue_bytes: self.max_queue_bytes,
            ..Default::default()
        };
        match method {
            MapMethod::BruteForce => self.pass.brute_force(ctx, &self.scene, &gv, &opts),
            _ => self
                .pass
                .traverse_and_fuse(ctx, &self.scene, &gv, &opts, Method::ManyLods),
        }
    }

    /// The maps of VPLs the GPU generates in the same submission: the view hierarchy and the
    /// frame's buffers, sized for the VPLs' capacity. Record with [`Self::record`] after the
    /// VPLs, finish with [`Self::finish`] after the submission.
    pub fn prepare(&self, ctx: &GpuContext, vpls: &GpuVpls, res: u32) -> GpuResult<GpuVplMaps> {
        check_res(res)?;
        let views = GpuViews::for_gpu_made(ctx, &self.builder, vpls.made_views()?, self.levels)?;
        let opts = GpuOptions {
            res,
            max_queue_bytes: self.max_queue_bytes,
            ..Default::default()
        };
        let frame = self.pass.prepare(ctx, &self.scene, &views, &opts, Method::MegaViews)?;
        Ok(GpuVplMaps { views, frame })
    }

    /// Records the check and hierarchy of the VPLs' views (span "view hierarchy") and the
    /// MegaViews frame (spans "traversal", "push", "fusion").
    pub fn record<'a>(&'a self, f: &mut Frame<'a>, m: &'a GpuVplMaps, vpls: &'a GpuVpls) -> GpuResult<()> {
        let made_from = [&vpls.buffer, &vpls.header];
        let t = f.begin_span("view hierarchy")?;
        m.views.record_build(f, &self.builder, &made_from)?;
        f.end_span(t);
        self.pass.record(f, &m.frame, (&self.scene, &m.views), &made_from)
    }

    /// After the submission (whose `spans` these are): the error of any bad VPL view (as the
    /// CPU check gives it), then the frame ([`MegaViewsGpu::finish`]; more passes when the
    /// pair queue overflowed).
    pub fn finish(
        &self,
        ctx: &GpuContext,
        m: GpuVplMaps,
        vpls: &mut GpuVpls,
        spans: Vec<Timing>,
    ) -> GpuResult<GpuFrame> {
        let GpuVplMaps { mut views, frame } = m;
        views
            .check_report(ctx, &mut vpls.buffer, 0)
            .map_err(|e| GpuError::Invalid(format!("VPL views: {e}")))?;
        let made_from = [&vpls.buffer, &vpls.header];
        self.pass.finish(ctx, frame, (&self.scene, &views), &made_from, spans)
    }
}

/// A MegaViews frame over GPU-generated VPLs ([`GpuMapMaker::prepare`]).
pub struct GpuVplMaps {
    views: GpuViews,
    frame: PendingFrame,
}

impl GpuVplMaps {
    /// The fused maps the frame writes (one per VPL slot of the capacity).
    pub fn fused(&self) -> &Buffer {
        self.frame.fused()
    }
}
