//! One light-shaft frame on the GPU, in one submission (or one per stage, timed on the
//! host): shadow map → G-buffer → occluder manipulation of the scattering shadow map →
//! ray parameters, heterogeneity → average visibility (epipolar 1D min–max, 2D min–max or
//! naive) → light-map in-scattering, TF tint → composite. The stages' passes live beside
//! this file.

use glam::Vec4;

use super::epipolar::epipole;
use super::epipolar_minmax::rows_in_view;
use super::frame::ShaftFrame;
use super::gpu_dag_source::{DagShaftPasses, DagShaftScene, DagStages};
use super::gpu_epipolar::{EpipolarFilter, EpipolarPass};
use super::gpu_hetero::{GpuHeteroVolumes, HeteroParams, HeteroPass};
use super::gpu_map::GpuMap;
use super::gpu_morph::MorphPass;
use super::gpu_noise::{Compose, GpuNoiseTables, HolesPass};
use super::gpu_raster::{GBuffer, GpuShaftScene, RasterPasses, ShadowTarget};
use super::gpu_scatter::{CompositeInputs, EpipolarTarget, EpipolarVisibility, MinMaxTarget, ScatterPasses};
use super::gpu_tf::{GpuRgbaMap, GpuTf, TfLookupPass};
use super::gpu_upsample::UpsamplePass;
use super::gpu_util::dispatch;
use super::hetero::Bounds;
use super::map::Map;
use super::noise::HoleParams;
use super::scene::ShaftScene;
use super::shadow_map::ShadowMap;
use crate::camera::Camera;
use crate::gpu::{Buffer, ComputePipeline, Frame, GpuContext, GpuError, GpuResult, MemoryLocation, PushBlock, Timing};
use crate::gpu::{shaders, vk};

/// The largest shadow map side for min–max visibility on lavapipe (its loop limit:
/// a segment's descent visits up to about 8·side blocks).
pub const LAVAPIPE_MAX_MINMAX_SHADOW: u32 = 4096;

/// How V̄ is computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Visibility {
    /// Ray marching with N steps (the reference).
    Naive(u32),
    /// Min–max mipmaps: the exact lit fraction of each segment.
    MinMax,
    /// Epipolar rectification into `slices` rows with 1D min–max trees (rays snap to
    /// the nearest row).
    Epipolar(u32),
}

/// Silhouette enhancement along epipolar lines (seed §5.4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Epipolar {
    /// 1D dilation with the sloped kernel of Eq. 5.3 (kernel in texels).
    Dilate(u32),
    /// Dilation then the adjoint erosion (the 1D closure).
    Close(u32),
}

/// Occluder manipulation of the scattering shadow map only (surfaces keep the original),
/// applied in this order: hole filling, epipolar enhancement, hole creation.
#[derive(Clone, Debug, Default)]
pub struct Occluders {
    /// 2D morphological closing radius in texels.
    pub fill: Option<f32>,
    pub epipolar: Option<Epipolar>,
    /// Perlin fBm hole creation (Eq. 5.4–5.5) and the animation angle of the two-step
    /// rotated lookup.
    pub holes: Option<HoleParams>,
    pub holes_angle: Option<f32>,
}

#[derive(Clone, Debug)]
pub struct ShaftOptions {
    pub shadow_size: u32,
    pub visibility: Visibility,
    pub occluders: Occluders,
    /// Read every intermediate back (tests); otherwise only the final color.
    pub intermediates: bool,
    /// Submit each stage on its own and time it on the host ([`ShaftOutput::wall`]).
    pub stage_wall: bool,
}

impl Default for ShaftOptions {
    fn default() -> Self {
        Self {
            shadow_size: 1024,
            visibility: Visibility::Epipolar(2048),
            occluders: Occluders::default(),
            intermediates: false,
            stage_wall: false,
        }
    }
}

/// What one frame produced (row-major, j = 0 on top).
pub struct ShaftOutput {
    /// Linear RGBA.
    pub color: Vec<Vec4>,
    /// Intermediates when asked for: the shadow map, the manipulated scattering shadow
    /// map, G-buffer depth / albedo / normal, V̄.
    pub shadow: Option<Map>,
    pub scatter_shadow: Option<Map>,
    pub depth: Option<Map>,
    pub albedo: Option<Vec<Vec4>>,
    pub normal: Option<Vec<Vec4>>,
    pub visibility: Option<Map>,
    /// The heterogeneity term and the TF tint per pixel.
    pub hetero: Option<Map>,
    pub tint: Option<Vec<Vec4>>,
    /// The light-map in-scattering S per pixel (with a light map).
    pub lm_scatter: Option<Map>,
    pub timings: Vec<Timing>,
    /// Host time of each separately submitted stage (with `stage_wall`).
    pub wall: Vec<Timing>,
}

/// Bytes per pixel of a [`SurfaceImage`]: the DAG ray caster's output (8 words per pixel,
/// the packed sRGB8 color first; [`crate::passes::dag_raycast::RaycastFrame`]).
pub const SURFACE_STRIDE_BYTES: u64 = 32;

/// A surface image rendered in the same frame (the DAG ray caster's, with its shadows,
/// reflections and color bleeding) that the composite attenuates and adds the scattering
/// to, instead of shading the G-buffer itself.
#[derive(Clone, Copy)]
pub struct SurfaceImage<'a> {
    pub buffer: &'a Buffer,
    pub width: u32,
    pub height: u32,
}

/// The color stages of a frame: a baked transfer function (tint of the scattering by
/// (V̄, linearized depth)) and the heterogeneity term.
#[derive(Default)]
pub struct ShaftExtras<'a> {
    /// The surfaces' radiance from another pass of the frame (see [`SurfaceImage`]).
    pub surface: Option<SurfaceImage<'a>>,
    pub tf: Option<&'a GpuTf>,
    pub hetero: Option<HeteroStage<'a>>,
    /// A light map (e.g. optimized from painted strokes) scaling the light per texel of the
    /// light's view, and the ray-marching steps of its in-scattering.
    pub lightmap: Option<(&'a GpuMap, u32)>,
}

/// Heterogeneity (seed §5.4.3): the average of the blended noise along each ray,
/// computed at 1/`downsample` resolution per axis (1, 2 or 4: 1, 4 or 16 times fewer
/// pixels) and brought back by depth-aware upsampling.
pub struct HeteroStage<'a> {
    pub volumes: &'a GpuHeteroVolumes,
    pub bounds: Bounds,
    pub steps: u32,
    pub downsample: u32,
    /// Depth similarity scale of the upsampling (linearized depth units).
    pub sigma: f32,
}

pub struct ShaftRenderer {
    pub raster: RasterPasses,
    pub scatter: ScatterPasses,
    pub tf: TfLookupPass,
    pub hetero: HeteroPass,
    pub upsample: UpsamplePass,
    pub epipolar_vis: EpipolarVisibility,
    ray_params: ComputePipeline,
    pub morph: MorphPass,
    pub epipolar: EpipolarPass,
    pub holes: HolesPass,
}

/// Where a frame's shadow map and G-buffer come from.
#[derive(Clone, Copy)]
pub enum ShaftSource<'s> {
    /// A mesh scene, rasterized.
    Mesh(&'s ShaftGpuScene),
    /// A voxel DAG, ray cast (the frame's camera and light in grid units).
    Dag {
        passes: &'s DagShaftPasses,
        scene: &'s DagShaftScene,
    },
}

impl<'s> ShaftSource<'s> {
    /// The (chosen objects, the rest) of restricted hole creation.
    fn split(self) -> Option<&'s (GpuShaftScene, GpuShaftScene)> {
        match self {
            ShaftSource::Mesh(scene) => scene.split.as_ref(),
            ShaftSource::Dag { .. } => None,
        }
    }
}

/// Which of a frame's scratch maps ends up holding the scattering shadow map (None: the
/// shadow map itself), following [`ShaftRenderer::record`]'s stages.
fn scatter_map_index(occ: &Occluders) -> Option<usize> {
    let mut cur = None;
    if occ.fill.is_some() {
        cur = Some(1);
    }
    if occ.epipolar.is_some() {
        cur = Some(if cur == Some(1) { 3 } else { 1 });
    }
    if occ.holes.is_some() {
        cur = Some(5);
    }
    cur
}

/// One frame's resources and parameters ([`ShaftRenderer::prepare`]), recorded by
/// [`ShaftRenderer::record`] and read by [`ShaftRenderer::finish`].
pub struct ShaftWork {
    visibility: Visibility,
    occluders: Occluders,
    intermediates: bool,
    lightmap: bool,
    scatter_index: Option<usize>,
    pixels: usize,
    frame_buf: Buffer,
    no_surface: Option<Buffer>,
    shadow: ShadowTarget,
    g: GBuffer,
    vis: GpuMap,
    mips: Option<MinMaxTarget>,
    epi: Option<EpipolarTarget>,
    epipolar_rows: Option<(u32, u32)>,
    tint: GpuRgbaMap,
    hetero: GpuMap,
    ray_len: GpuMap,
    lm_scatter: GpuMap,
    lin_depth: GpuMap,
    low: Option<(HeteroParams, GpuMap, GpuMap, GpuMap)>,
    out: Buffer,
    maps: Vec<GpuMap>,
    split_shadows: Option<(ShadowTarget, ShadowTarget)>,
    dag_stages: Option<DagStages>,
    tables: Option<GpuNoiseTables>,
    light_vp: glam::Mat4,
    view_proj: glam::Mat4,
    epipole: glam::Vec3,
}

/// A scene on the GPU, with the chosen objects of restricted hole creation split off.
pub struct ShaftGpuScene {
    pub all: GpuShaftScene,
    /// (chosen objects, the rest) when holes are restricted to some materials.
    pub split: Option<(GpuShaftScene, GpuShaftScene)>,
}

impl ShaftRenderer {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        Ok(Self {
            raster: RasterPasses::new(ctx)?,
            scatter: ScatterPasses::new(ctx)?,
            morph: MorphPass::new(ctx)?,
            epipolar: EpipolarPass::new(ctx)?,
            holes: HolesPass::new(ctx)?,
            tf: TfLookupPass::new(ctx)?,
            hetero: HeteroPass::new(ctx)?,
            upsample: UpsamplePass::new(ctx)?,
            epipolar_vis: EpipolarVisibility::new(ctx)?,
            ray_params: ComputePipeline::over_storage_buffers(
                ctx,
                shaders::SHAFTS_RAY_PARAMS_COMP,
                4,
                PushBlock::of::<[u32; 2]>(),
            )?,
        })
    }

    /// Records ray lengths and linearized depths of a `width`×`height` image of the frame's
    /// camera from the full-res G-buffer depth.
    fn record_ray_params<'a>(
        &'a self,
        f: &mut Frame<'a>,
        frame: &'a Buffer,
        depth: &'a GpuMap,
        (ray_len, lin_depth): (&'a GpuMap, &'a GpuMap),
    ) -> GpuResult<()> {
        let buffers = [frame, &depth.buffer, &ray_len.buffer, &lin_depth.buffer];
        let size = (ray_len.width, ray_len.height);
        dispatch(
            f,
            &self.ray_params,
            &buffers,
            &[ray_len.width, ray_len.height],
            size,
            (8, 8),
        )
    }

    /// Uploads `scene`; `hole_materials` (if not empty) restricts hole creation to the
    /// triangles of those materials (seed: per-object masks by a separate shadow map).
    pub fn upload(&self, ctx: &GpuContext, scene: &ShaftScene, hole_materials: &[u32]) -> GpuResult<ShaftGpuScene> {
        let split = if hole_materials.is_empty() {
            None
        } else {
            if let Some(m) = hole_materials.iter().find(|&&m| m as usize >= scene.materials.len()) {
                return Err(GpuError::Invalid(format!(
                    "hole material {m}: the scene has {} materials",
                    scene.materials.len()
                )));
            }
            let (objects, rest) = (scene.subset(hole_materials, true), scene.subset(hole_materials, false));
            if objects.indices.is_empty() || rest.indices.is_empty() {
                return Err(GpuError::Invalid(format!(
                    "hole materials {hole_materials:?} select {} of {} triangles: need some and not all",
                    objects.indices.len() / 3,
                    scene.indices.len() / 3
                )));
            }
            Some((
                GpuShaftScene::upload(ctx, &objects)?,
                GpuShaftScene::upload(ctx, &rest)?,
            ))
        };
        Ok(ShaftGpuScene {
            all: GpuShaftScene::upload(ctx, scene)?,
            split,
        })
    }

    pub fn render(
        &self,
        ctx: &GpuContext,
        scene: &ShaftGpuScene,
        frame: &ShaftFrame,
        opts: &ShaftOptions,
    ) -> GpuResult<ShaftOutput> {
        self.render_with(ctx, scene, frame, opts, &ShaftExtras::default())
    }

    /// [`Self::render`] with the color stages.
    pub fn render_with(
        &self,
        ctx: &GpuContext,
        scene: &ShaftGpuScene,
        frame: &ShaftFrame,
        opts: &ShaftOptions,
        extras: &ShaftExtras<'_>,
    ) -> GpuResult<ShaftOutput> {
        self.render_source(ctx, ShaftSource::Mesh(scene), frame, opts, extras)
    }

    /// [`Self::render_with`] of a frame whose shadow map and G-buffer come from `source`:
    /// a mesh (rasterized) or a voxel DAG (ray cast; the frame in grid units). One
    /// submission (or one per stage with `stage_wall`): [`Self::prepare`], [`Self::record`],
    /// [`Self::finish`].
    pub fn render_source(
        &self,
        ctx: &GpuContext,
        source: ShaftSource<'_>,
        frame: &ShaftFrame,
        opts: &ShaftOptions,
        extras: &ShaftExtras<'_>,
    ) -> GpuResult<ShaftOutput> {
        let work = self.prepare(ctx, source, frame, opts, extras)?;
        let mut f = Frame::begin_split(ctx, opts.stage_wall)?;
        self.record(&mut f, &work, source, extras)?;
        let done = f.submit()?;
        let wall = done.wall.into_iter().map(|(name, ms)| Timing { name, ms }).collect();
        self.finish(ctx, work, done.timings, wall)
    }

    /// A frame's resources and parameters, checked before anything is recorded.
    pub fn prepare(
        &self,
        ctx: &GpuContext,
        source: ShaftSource<'_>,
        frame: &ShaftFrame,
        opts: &ShaftOptions,
        extras: &ShaftExtras<'_>,
    ) -> GpuResult<ShaftWork> {
        frame.validate().map_err(|e| GpuError::Invalid(e.to_string()))?;
        let steps = match opts.visibility {
            Visibility::Naive(0) => return Err(GpuError::Invalid("naive ray marching needs ≥ 1 step".into())),
            Visibility::Naive(n) if n > 1 << 16 => {
                return Err(GpuError::Invalid(format!("{n} naive steps: at most 65536")));
            }
            // Lavapipe ends every loop of a shader invocation after 65,535 iterations in all.
            Visibility::Naive(n) if n > 60_000 && ctx.info().has_loop_limit() => {
                return Err(GpuError::Invalid(format!(
                    "{n} naive steps: at most 60000 on lavapipe ({}), which stops a shader after 65,535 loop \
                     iterations",
                    ctx.info().name
                )));
            }
            Visibility::Naive(n) => n,
            Visibility::MinMax | Visibility::Epipolar(_) => 0,
        };
        // Lavapipe ends every loop of a shader invocation after 65,535 iterations in all; the
        // min–max descent of one segment visits up to about 4·(|Δx| + |Δy|) ≤ 8·size blocks.
        if matches!(opts.visibility, Visibility::MinMax)
            && opts.shadow_size > LAVAPIPE_MAX_MINMAX_SHADOW
            && ctx.info().has_loop_limit()
        {
            return Err(GpuError::Invalid(format!(
                "shadow map {0}²: min–max visibility on lavapipe ({1}) takes at most {LAVAPIPE_MAX_MINMAX_SHADOW}² (a \
                 segment across it could pass the 65,535 loop iterations a shader may run there); use epipolar \
                 visibility or a smaller map",
                opts.shadow_size,
                ctx.info().name
            )));
        }
        let cam = &frame.camera;
        let (w, h) = (cam.width, cam.height);
        let n = w as usize * h as usize;
        let size = opts.shadow_size;
        let mut gpu_frame = frame.gpu(size, steps, extras.lightmap.is_some());
        if let Some(s) = &extras.surface {
            if (s.width, s.height) != (w, h) || s.buffer.size < n as u64 * SURFACE_STRIDE_BYTES {
                return Err(GpuError::Invalid(format!(
                    "surface image {}x{} ({} bytes) for a {w}x{h} frame (needs {} bytes)",
                    s.width,
                    s.height,
                    s.buffer.size,
                    n as u64 * SURFACE_STRIDE_BYTES
                )));
            }
            gpu_frame.shading[3] = 1.0;
        }
        let frame_buf = ctx.buffer_from(
            "shaft frame",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            std::slice::from_ref(&gpu_frame),
        )?;
        // Bound but never read without a surface image.
        let no_surface = match extras.surface {
            Some(_) => None,
            None => Some(ctx.buffer_from("no surface image", vk::BufferUsageFlags::STORAGE_BUFFER, &[0u32; 8])?),
        };
        let shadow = ShadowTarget::new(ctx, size)?;
        let g = GBuffer::new(ctx, w, h)?;
        let vis = GpuMap::new(ctx, "average visibility", w, h)?;
        let mips = match opts.visibility {
            Visibility::MinMax => Some(MinMaxTarget::new(ctx, size)?),
            Visibility::Naive(_) | Visibility::Epipolar(_) => None,
        };
        let epi = match opts.visibility {
            Visibility::Epipolar(slices) => Some(EpipolarTarget::new(ctx, size, slices)?),
            _ => None,
        };
        // Neutral tint and heterogeneity (filled with 1.0 on the GPU) unless a stage writes them.
        let tint = GpuRgbaMap::new(ctx, "scatter tint", w, h)?;
        let hetero = GpuMap::new(ctx, "heterogeneity", w, h)?;
        let ray_len = GpuMap::new(ctx, "ray length", w, h)?;
        let lm_scatter = match extras.lightmap {
            Some(_) => GpuMap::new(ctx, "light-map in-scattering", w, h)?,
            // Bound but never read without a light map.
            None => GpuMap::new(ctx, "light-map in-scattering", 1, 1)?,
        };
        let lin_depth = GpuMap::new(ctx, "linear depth", w, h)?;
        // Heterogeneity at low resolution: its camera, maps and the upsampling inputs.
        let low = match &extras.hetero {
            Some(hs) => {
                if !matches!(hs.downsample, 1 | 2 | 4) {
                    return Err(GpuError::Invalid(format!(
                        "heterogeneity downsampling {}: 1, 2 or 4",
                        hs.downsample
                    )));
                }
                let (lw, lh) = (w.div_ceil(hs.downsample), h.div_ceil(hs.downsample));
                let camera = Camera::look_at(cam.eye, cam.eye + cam.forward, cam.up, cam.fovy.to_degrees(), lw, lh)
                    .map_err(|e| GpuError::Invalid(e.to_string()))?;
                let params = HeteroParams {
                    camera,
                    bounds: hs.bounds,
                    steps: hs.steps,
                };
                params.validate()?;
                Some((
                    params,
                    GpuMap::new(ctx, "low-res ray length", lw, lh)?,
                    GpuMap::new(ctx, "low-res linear depth", lw, lh)?,
                    GpuMap::new(ctx, "low-res heterogeneity", lw, lh)?,
                ))
            }
            None => None,
        };
        let out = Buffer::new(
            ctx,
            "shaft color",
            n as u64 * 16,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let occ = &opts.occluders;
        // Scratch and result maps of the occluder manipulations, only when one applies.
        let manipulated = occ.fill.is_some() || occ.epipolar.is_some() || occ.holes.is_some();
        let maps: Vec<GpuMap> = (0..if manipulated { 6 } else { 0 })
            .map(|k| GpuMap::new(ctx, &format!("scatter shadow map {k}"), size, size))
            .collect::<GpuResult<_>>()?;
        let split_shadows = match source.split() {
            Some(_) if occ.holes.is_some() => Some((ShadowTarget::new(ctx, size)?, ShadowTarget::new(ctx, size)?)),
            _ => None,
        };
        let dag_stages = match source {
            ShaftSource::Dag { passes, scene } => Some(passes.prepare(ctx, scene, frame, size)?),
            ShaftSource::Mesh(_) => None,
        };
        let tables = occ.holes.as_ref().map(|p| GpuNoiseTables::upload(ctx, p)).transpose()?;
        let light_vp = frame.light.view_proj;
        let view_proj = cam
            .view_proj(frame.near, frame.far)
            .map_err(|e| GpuError::Invalid(e.to_string()))?;
        // The light's texel grid (no data): where the epipole and the epipolar rows lie.
        let empty_map = |size| ShadowMap {
            light: frame.light,
            depth: Map {
                width: size,
                height: size,
                data: vec![],
            },
        };
        let epipole = epipole(&empty_map(size), cam.eye);
        let epipolar_rows = epi.as_ref().map(|e| rows_in_view(&empty_map(size), cam, e.slices));
        Ok(ShaftWork {
            visibility: opts.visibility,
            scatter_index: scatter_map_index(occ),
            lightmap: extras.lightmap.is_some(),
            occluders: opts.occluders.clone(),
            intermediates: opts.intermediates,
            pixels: n,
            frame_buf,
            no_surface,
            shadow,
            g,
            vis,
            mips,
            epi,
            epipolar_rows,
            tint,
            hetero,
            ray_len,
            lm_scatter,
            lin_depth,
            low,
            out,
            maps,
            split_shadows,
            dag_stages,
            tables,
            light_vp,
            view_proj,
            epipole,
        })
    }

    /// Records the frame prepared as `w` into `f` (of the same `source` and `extras`).
    pub fn record<'a>(
        &'a self,
        f: &mut Frame<'a>,
        w: &'a ShaftWork,
        source: ShaftSource<'a>,
        extras: &ShaftExtras<'a>,
    ) -> GpuResult<()> {
        let ShaftWork {
            frame_buf,
            shadow,
            g,
            vis,
            mips,
            epi,
            tint,
            hetero,
            ray_len,
            lm_scatter,
            lin_depth,
            low,
            out,
            maps,
            split_shadows,
            dag_stages,
            tables,
            light_vp,
            view_proj,
            epipole,
            ..
        } = w;
        let (light_vp, view_proj, epipole) = (*light_vp, *view_proj, *epipole);
        let occ = &w.occluders;
        let split = source.split();
        f.fill(&tint.buffer, 1.0f32.to_bits());
        f.fill(&hetero.buffer, 1.0f32.to_bits());
        match (source, dag_stages) {
            (ShaftSource::Dag { passes, scene }, Some(st)) => {
                passes.record_shadow(f, scene, st, &shadow.depth)?;
                f.cut("shadow map")?;
                passes.record_gbuffer(f, scene, st, frame_buf, g)?;
                f.cut("G-buffer")?;
            }
            (ShaftSource::Mesh(scene), _) => {
                self.raster.record_shadow(f, &scene.all, light_vp, shadow)?;
                f.cut("shadow map")?;
                self.raster.record_gbuffer(f, &scene.all, view_proj, g)?;
                f.cut("G-buffer")?;
            }
            (ShaftSource::Dag { .. }, None) => {
                return Err(GpuError::Invalid(
                    "a DAG frame recorded from a mesh frame's preparation".into(),
                ));
            }
        }
        // Hole creation restricted to chosen objects starts from their own shadow maps.
        let restricted = match (split, split_shadows) {
            (Some((objects, rest)), Some((so, sr))) => {
                self.raster.record_shadow(f, objects, light_vp, so)?;
                self.raster.record_shadow(f, rest, light_vp, sr)?;
                f.cut("object shadow maps")?;
                Some((so, sr))
            }
            _ => None,
        };
        // Fill and epipolar enhancement apply to the whole map, or to the rest only
        // when holes are restricted (the chosen objects get holes, not filling).
        let mut cur: Option<usize> = None;
        let base = restricted.map_or(&shadow.depth, |(_, sr)| &sr.depth);
        let input = |cur: Option<usize>| cur.map_or(base, |k| &maps[k]);
        if let Some(r) = occ.fill {
            self.morph.record_closing(f, input(cur), &maps[0], &maps[1], r)?;
            cur = Some(1);
            f.cut("hole filling (2D closing)")?;
        }
        if let Some(e) = occ.epipolar {
            let out = if cur == Some(1) { 3 } else { 1 };
            match e {
                Epipolar::Dilate(k) => {
                    let io = (input(cur), &maps[out]);
                    self.epipolar.record_filter(f, io, EpipolarFilter::Dilate, epipole, k)?
                }
                Epipolar::Close(k) => {
                    let io = (input(cur), &maps[2], &maps[out]);
                    self.epipolar.record_closing(f, io, epipole, k)?
                }
            }
            cur = Some(out);
            f.cut("epipolar enhancement")?;
        }
        if let (Some(p), Some(t)) = (&occ.holes, tables) {
            match restricted {
                Some((so, _)) => self.holes.record_holes_on_objects(
                    f,
                    (t, p),
                    occ.holes_angle,
                    (&so.depth, input(cur)),
                    (&maps[4], &maps[2], &maps[5]),
                )?,
                None => {
                    self.holes.record_hole_map(f, (t, p), occ.holes_angle, &maps[4], None)?;
                    self.holes
                        .record_compose(f, (input(cur), &maps[4], &maps[5]), Compose::Max)?;
                }
            }
            cur = Some(5);
            f.cut("hole creation")?;
        }
        self.record_ray_params(f, frame_buf, &g.depth, (ray_len, lin_depth))?;
        f.cut("ray parameters")?;
        if let (Some(hs), Some((params, low_len, low_lin, low_h))) = (&extras.hetero, low) {
            if hs.downsample == 1 {
                self.hetero.record(f, hs.volumes, (ray_len, hetero), params)?;
            } else {
                self.record_ray_params(f, frame_buf, &g.depth, (low_len, low_lin))?;
                self.hetero.record(f, hs.volumes, (low_len, low_h), params)?;
                self.upsample.record(f, (low_h, low_lin), lin_depth, hetero, hs.sigma)?;
            }
            f.cut("heterogeneity")?;
        }
        debug_assert_eq!(cur, w.scatter_index, "scatter_map_index follows the stages");
        let scatter_map = input(cur);
        let s = &self.scatter;
        match (mips, epi) {
            (Some(m), _) => {
                s.record_minmax_build(f, scatter_map, m)?;
                s.record_minmax(f, frame_buf, (m, &g.depth), vis)?;
            }
            (None, Some(e)) => {
                let ep = glam::Vec2::new(epipole.x, epipole.y);
                let rows = w.epipolar_rows.unwrap_or((0, e.slices));
                self.epipolar_vis.record_build(f, scatter_map, ep, rows, e)?;
                f.cut("epipolar rectification")?;
                self.epipolar_vis
                    .record_visibility(f, frame_buf, e, (scatter_map, &g.depth), vis)?;
            }
            (None, None) => s.record_naive(f, frame_buf, (scatter_map, &g.depth), vis)?,
        }
        f.cut(match w.visibility {
            Visibility::MinMax => "visibility (min-max mipmaps)",
            Visibility::Naive(_) => "visibility (naive)",
            Visibility::Epipolar(_) => "visibility (epipolar 1D min-max)",
        })?;
        if let Some((x, lm_steps)) = extras.lightmap {
            s.record_lightmap_scatter(f, frame_buf, (scatter_map, &g.depth, x), lm_steps, lm_scatter)?;
            f.cut("scattering with the light map")?;
        }
        if let Some(tf) = extras.tf {
            self.tf.record(f, (vis, lin_depth), tf, tint)?;
            f.cut("TF lookup")?;
        }
        let surface = match (extras.surface, &w.no_surface) {
            (Some(s), None) => s.buffer,
            (None, Some(none)) => none,
            _ => {
                return Err(GpuError::Invalid(
                    "a frame recorded with other extras than it was prepared with (surface image)".into(),
                ));
            }
        };
        let inputs = CompositeInputs {
            surface_shadow: &shadow.depth,
            g,
            vis,
            tint: &tint.buffer,
            hetero,
            lm_scatter,
            surface,
        };
        s.record_composite(f, frame_buf, inputs, out)?;
        f.cut("composite")?;
        Ok(())
    }

    /// The frame's output, once the work recorded from `w` has completed: its `timings`
    /// and host-timed stages `wall`.
    pub fn finish(
        &self,
        ctx: &GpuContext,
        w: ShaftWork,
        timings: Vec<Timing>,
        wall: Vec<Timing>,
    ) -> GpuResult<ShaftOutput> {
        let ShaftWork {
            mut dag_stages,
            mut out,
            shadow,
            g,
            mut vis,
            hetero,
            tint,
            lm_scatter,
            maps,
            pixels: n,
            ..
        } = w;
        let scatter_index = w.scatter_index;
        if let Some(st) = &mut dag_stages {
            st.check(ctx)?;
        }
        let color: Vec<[f32; 4]> = ctx.readback(&mut out, 0, n)?;
        let color = color.into_iter().map(Vec4::from).collect();
        let mut result = ShaftOutput {
            color,
            shadow: None,
            scatter_shadow: None,
            depth: None,
            albedo: None,
            normal: None,
            visibility: None,
            hetero: None,
            tint: None,
            lm_scatter: None,
            timings,
            wall,
        };
        if w.intermediates {
            let mut shadow = shadow;
            let mut g = g;
            let mut maps = maps;
            result.shadow = Some(shadow.depth.download(ctx)?);
            result.scatter_shadow = Some(match scatter_index {
                Some(k) => maps[k].download(ctx)?,
                None => result.shadow.clone().expect("just set"),
            });
            result.depth = Some(g.depth.download(ctx)?);
            let v4 = |b: &mut Buffer| -> GpuResult<Vec<Vec4>> {
                Ok(ctx.readback::<[f32; 4]>(b, 0, n)?.into_iter().map(Vec4::from).collect())
            };
            result.albedo = Some(v4(&mut g.albedo)?);
            result.normal = Some(v4(&mut g.normal)?);
            result.visibility = Some(vis.download(ctx)?);
            let (mut hetero, mut tint) = (hetero, tint);
            result.hetero = Some(hetero.download(ctx)?);
            if w.lightmap {
                let mut lm_scatter = lm_scatter;
                result.lm_scatter = Some(lm_scatter.download(ctx)?);
            }
            result.tint = Some(tint.download(ctx)?.into_iter().map(Vec4::from).collect());
        }
        Ok(result)
    }
}
