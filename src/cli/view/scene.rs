//! What the viewer shows, rendered by the same passes and calls as `vastworld render` and
//! `vastworld city render`, so a frame's bytes are theirs for the same camera.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use glam::Vec3;

use vastworld::camera::Camera;
use vastworld::dag::trace::TraceOptions;
use vastworld::dag::{Dag, format};
use vastworld::gpu::GpuContext;
use vastworld::passes::city::frame::CityView;
use vastworld::passes::city::gpu_view::{CityPass, GpuCity};
use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag};
use vastworld::passes::shafts::dag_source::dag_bounds;
use vastworld::passes::shafts::gpu_dag_source::DagShaftScene;
use vastworld::passes::shafts::gpu_over_raycast::RaycastShaftsPass;
use vastworld::passes::shafts::gpu_tf::GpuTf;

use crate::cli::shafts_cmds::ShaftStyle;

/// The effects a frame has, changed by the overlay and the keys.
#[derive(Clone)]
pub struct Settings {
    pub shadows: bool,
    pub reflections: bool,
    /// Color-bleeding samples when `gi` is on.
    pub gi: bool,
    pub gi_samples: u32,
    pub lod_pixels: f32,
    pub background: Vec3,
    pub light_dir: Vec3,
    pub shafts: bool,
    /// The light-shaft stylization (fill, dilation, holes, σt, …) as `render --shafts` takes it.
    pub style: ShaftStyle,
    /// City: the canonical view (false: the plain one) and its angle θc.
    pub canonical: bool,
    pub canonical_angle: f32,
}

impl Settings {
    pub fn trace(&self) -> TraceOptions {
        TraceOptions {
            lod_pixels: self.lod_pixels,
            background: self.background,
            shadows: self.shadows,
            reflections: self.reflections,
            gi_samples: if self.gi { self.gi_samples } else { 0 },
            light_dir: self.light_dir,
            ..Default::default()
        }
    }
}

/// One rendered frame: sRGB-encoded RGBA8, top row first.
pub struct Rendered {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
    pub gpu_ms: f64,
}

/// A frame as the viewer gets it: rendered and read back (light shafts, cities), or
/// prepared to be recorded into the window's frame, its output staying on the GPU.
pub enum Prepared<'s> {
    Host(Rendered),
    Gpu(Box<GpuFrame<'s>>),
}

/// A ray-cast frame to record: the ray caster's dispatches, then the resolve of its output
/// into the window's image (the same bytes `render` writes).
pub struct GpuFrame<'s> {
    pub frame: vastworld::passes::dag_raycast::RaycastFrame,
    pub push: vastworld::passes::dag_raycast::resolve::ResolvePush,
    pub pass: &'s DagRaycastPass,
    pub resolve: &'s vastworld::passes::dag_raycast::gpu_resolve::ResolvePass,
    pub dag: &'s GpuDag,
}

pub struct DagScene {
    pub dag: Dag,
    gdag: GpuDag,
    pass: DagRaycastPass,
    resolve: vastworld::passes::dag_raycast::gpu_resolve::ResolvePass,
    /// Made on the first frame with shafts: the shafts' pipelines and their copy of the DAG.
    shafts: Option<(RaycastShaftsPass, DagShaftScene)>,
    tf: Option<GpuTf>,
    tf_path: Option<PathBuf>,
    bounds: (Vec3, Vec3),
    pub file_bytes: u64,
}

pub struct CityScene {
    pub buildings: usize,
    pub triangles: usize,
    gcity: GpuCity,
    pass: CityPass,
    pub bounds: (Vec3, Vec3),
}

pub enum Scene {
    Dag(Box<DagScene>),
    City(Box<CityScene>),
}

impl Scene {
    /// A .vwdag as `render` loads it, a .vwcity (or CityJSON) as `city render` does.
    pub fn load(ctx: &GpuContext, path: &Path) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext == "vwcity" || ext == "json" {
            let city = crate::cli::city_cmds::load_city(path, &None)?;
            let gcity = GpuCity::upload(ctx, &city)?;
            let mut lo = Vec3::splat(f32::INFINITY);
            let mut hi = Vec3::splat(f32::NEG_INFINITY);
            for b in &city.buildings {
                lo = lo.min(Vec3::from(b.bbox_min));
                hi = hi.max(Vec3::from(b.bbox_max));
            }
            if !lo.is_finite() {
                bail!("{}: the city has no buildings", path.display());
            }
            return Ok(Scene::City(Box::new(CityScene {
                buildings: city.buildings.len(),
                triangles: gcity.geometry.indices.len() / 3,
                pass: CityPass::new(ctx)?,
                gcity,
                bounds: (lo, hi),
            })));
        }
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let file_bytes = bytes.len() as u64;
        let (dag, enc, compressed) =
            format::from_bytes_compressed(&bytes).map_err(|m| anyhow::anyhow!("{}: {m}", path.display()))?;
        drop(bytes);
        // As `render` uploads it: the file's compressed sections, as loaded.
        let geometry = enc.geometry.unwrap_or_else(vastworld::dag::encode::EncodeOptions::all);
        let layout = if enc.palette {
            AttrLayout::Palette
        } else {
            AttrLayout::Plain
        };
        let gdag = GpuDag::upload_with(ctx, &dag, geometry, layout, &compressed)?;
        Ok(Scene::Dag(Box::new(DagScene {
            bounds: dag_bounds(&dag),
            dag,
            gdag,
            pass: DagRaycastPass::new(ctx)?,
            resolve: vastworld::passes::dag_raycast::gpu_resolve::ResolvePass::new(ctx)?,
            shafts: None,
            tf: None,
            tf_path: None,
            file_bytes,
        })))
    }

    /// World units → the units the passes take (grid units for a DAG).
    pub fn to_pass(&self, v: Vec3) -> Vec3 {
        match self {
            Scene::Dag(d) => d.dag.grid.to_grid(v.as_dvec3()).as_vec3(),
            Scene::City(_) => v,
        }
    }

    /// The view that frames the scene, in world units.
    pub fn framing(&self, fovy: f32, size: (u32, u32)) -> (Vec3, Vec3) {
        match self {
            Scene::Dag(d) => {
                let (lo, hi) = d.dag.occupied_box(6).unwrap_or(([0; 3], [1 << d.dag.levels; 3]));
                let f = |v: [u32; 3]| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
                let (e, t) = vastworld::camera::frame_bounds(f(lo), f(hi), fovy, size.0, size.1);
                let w = |v: Vec3| d.dag.grid.to_world(v.as_dvec3()).as_vec3();
                (w(e), w(t))
            }
            Scene::City(c) => {
                let (e, t) = vastworld::camera::frame_bounds(c.bounds.0, c.bounds.1, fovy, size.0, size.1);
                // Cities are seen from above: lift the eye over the center.
                let lift = (c.bounds.1 - c.bounds.0).length() * 0.35;
                (e + Vec3::Y * lift, t)
            }
        }
    }

    /// Scene units per world unit (a DAG's grid scale): the fly speed's scale.
    pub fn extent(&self) -> f32 {
        match self {
            Scene::Dag(d) => {
                let (lo, hi) = d.bounds;
                (hi - lo).length() / d.dag.grid.scale as f32
            }
            Scene::City(c) => (c.bounds.1 - c.bounds.0).length(),
        }
    }

    /// Lines of scene statistics for the overlay.
    pub fn stats(&self) -> Vec<String> {
        match self {
            Scene::Dag(d) => vec![
                format!(
                    "DAG: L = {}, {} voxels, {} DAG nodes",
                    d.dag.levels,
                    d.dag.voxel_count(),
                    d.dag.dag_node_count()
                ),
                format!(
                    "file {:.1} MiB, on the GPU {:.1} MiB",
                    d.file_bytes as f64 / 1048576.0,
                    d.gpu_bytes() as f64 / 1048576.0
                ),
            ],
            Scene::City(c) => vec![format!("city: {} buildings, {} triangles", c.buildings, c.triangles)],
        }
    }

    pub fn gpu_bytes(&self) -> u64 {
        match self {
            Scene::Dag(d) => d.gpu_bytes(),
            Scene::City(c) => c.gcity.bytes(),
        }
    }

    /// One frame seen from `eye` toward `target` (world units), as `render` makes it: a ray
    /// cast without light shafts stays on the GPU (`gpu_resident`), anything else is
    /// rendered and read back.
    pub fn prepare(
        &mut self,
        ctx: &GpuContext,
        (eye, target, fovy): (Vec3, Vec3, f32),
        size: (u32, u32),
        s: &Settings,
        gpu_resident: bool,
    ) -> Result<Prepared<'_>> {
        if gpu_resident
            && !s.shafts
            && let Scene::Dag(d) = self
        {
            use vastworld::passes::dag_raycast::resolve::{DepthConvention, ResolvePush};
            let g = |v: Vec3| d.dag.grid.to_grid(v.as_dvec3()).as_vec3();
            let cam = Camera::look_at(g(eye), g(target), Vec3::Y, fovy, size.0, size.1)?;
            // Color only: the depth convention is unused.
            let conv = DepthConvention::new(1.0, 2.0, false).map_err(anyhow::Error::msg)?;
            return Ok(Prepared::Gpu(Box::new(GpuFrame {
                frame: d.pass.prepare(ctx, &d.gdag, &cam, &s.trace())?,
                push: ResolvePush::new(&cam, d.dag.grid.scale as f32, &conv, false),
                pass: &d.pass,
                resolve: &d.resolve,
                dag: &d.gdag,
            })));
        }
        self.render(ctx, eye, target, fovy, size, s).map(Prepared::Host)
    }

    /// One frame seen from `eye` toward `target` (world units), as `render` makes it.
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        eye: Vec3,
        target: Vec3,
        fovy: f32,
        size: (u32, u32),
        s: &Settings,
    ) -> Result<Rendered> {
        let cam = Camera::look_at(self.to_pass(eye), self.to_pass(target), Vec3::Y, fovy, size.0, size.1)?;
        match self {
            Scene::Dag(d) => d.render(ctx, &cam, s),
            Scene::City(c) => {
                let mut v = CityView::new(cam, s.canonical);
                v.canonical_angle = s.canonical_angle;
                let img = c.pass.render(ctx, &c.gcity, &v)?;
                Ok(Rendered {
                    width: img.width,
                    height: img.height,
                    gpu_ms: img.timings.iter().map(|t| t.ms).sum(),
                    rgba: img.color,
                })
            }
        }
    }
}

impl DagScene {
    fn gpu_bytes(&self) -> u64 {
        self.gdag.bytes
    }

    fn render(&mut self, ctx: &GpuContext, cam: &Camera, s: &Settings) -> Result<Rendered> {
        let opts = s.trace();
        if !s.shafts {
            let img = self.pass.render(ctx, &self.gdag, cam, &opts)?;
            return Ok(Rendered {
                width: img.width,
                height: img.height,
                gpu_ms: img.timings.iter().map(|t| t.ms).sum(),
                rgba: img.color.iter().flat_map(|c| c.to_le_bytes()).collect(),
            });
        }
        if self.shafts.is_none() {
            self.shafts = Some((RaycastShaftsPass::new(ctx)?, DagShaftScene::upload(ctx, &self.dag)?));
        }
        // The transfer function is read once per file named.
        if self.tf_path != s.style.tf {
            self.tf = s
                .style
                .transfer_function()?
                .map(|t| GpuTf::upload(ctx, &t))
                .transpose()?;
            self.tf_path = s.style.tf.clone();
        }
        let (pass, scene) = self.shafts.as_ref().expect("made above");
        let sopts = s.style.options(false)?;
        let (lo, hi) = self.bounds;
        let frame = s.style.frame(s.light_dir, lo, hi, *cam)?;
        let r = pass.render(ctx, &self.gdag, scene, &frame, &opts, &sopts, self.tf.as_ref())?;
        let color: Vec<[f32; 4]> = r.shafts.color.iter().map(|c| c.to_array()).collect();
        Ok(Rendered {
            width: r.image.width,
            height: r.image.height,
            gpu_ms: r.image.timings.iter().map(|t| t.ms).sum(),
            rgba: vastworld::image_io::linear_to_srgb8(&color),
        })
    }
}
