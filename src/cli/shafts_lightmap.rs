//! `shafts --lightmap-strokes`: the light map optimized on the GPU from painted views
//! (seed §5.4.2).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::gpu::GpuContext;
use vastworld::passes::shafts::render::{ShaftOptions, ShaftRenderer};
use vastworld::passes::shafts::scene::ShaftScene;

use super::shafts_cmds::ShaftArgs;

/// `--lightmap-strokes`: painted target radiance per view.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LightMapStrokes {
    /// Light-map side (texels over the light's view).
    #[serde(default = "default_lm_size")]
    lightmap_size: u32,
    /// Ray-marching steps of T and of the final in-scattering.
    #[serde(default = "default_lm_steps")]
    steps: u32,
    #[serde(default = "default_lm_iterations")]
    iterations: usize,
    #[serde(default = "default_lm_tolerance")]
    tolerance: f64,
    views: Vec<StrokeView>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StrokeView {
    eye: [f32; 3],
    target: [f32; 3],
    #[serde(default)]
    fovy: Option<f32>,
    /// PNG (relative to the JSON file): pixels with alpha ≥ 128 are constraints whose
    /// target in-scattered radiance is `scale` × the pixel's linear luminance.
    mask: PathBuf,
    #[serde(default = "default_scale")]
    scale: f32,
}

fn default_lm_size() -> u32 {
    32
}
fn default_lm_steps() -> u32 {
    32
}
fn default_lm_iterations() -> usize {
    200
}
fn default_lm_tolerance() -> f64 {
    1e-4
}
fn default_scale() -> f32 {
    1.0
}

/// Solves min ½‖Tx − b‖² on the GPU (CGLS) for the light map x from the painted views.
#[allow(clippy::too_many_arguments)]
pub fn optimize_lightmap(
    a: &ShaftArgs,
    path: &std::path::Path,
    scene: &ShaftScene,
    ctx: &GpuContext,
    r: &ShaftRenderer,
    gs: &vastworld::passes::shafts::render::ShaftGpuScene,
    opts: &ShaftOptions,
) -> Result<(vastworld::passes::shafts::gpu_map::GpuMap, u32)> {
    use vastworld::passes::shafts::gpu_lightmap::LightMapPass;
    use vastworld::passes::shafts::lightmap::{LightTransport, rays_from_pixels};
    use vastworld::passes::shafts::map::Map;
    use vastworld::passes::shafts::shadow_map::ShadowMap;
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let spec: LightMapStrokes =
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: light-map strokes: {e}", path.display()))?;
    if !(1..=1024).contains(&spec.lightmap_size) || !(1..=4096).contains(&spec.steps) {
        bail!("{}: lightmap_size must be 1..=1024 and steps 1..=4096", path.display());
    }
    if spec.views.is_empty() || spec.iterations == 0 || !(spec.tolerance > 0.0 && spec.tolerance.is_finite()) {
        bail!(
            "{}: needs ≥ 1 view, iterations ≥ 1 and a finite tolerance > 0",
            path.display()
        );
    }
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let (mut rays, mut b) = (Vec::new(), Vec::new());
    let mut shadow: Option<(vastworld::passes::shafts::shadow_map::LightView, Map)> = None;
    let mut frame0 = None;
    for (k, v) in spec.views.iter().enumerate() {
        let mask_path = dir.join(&v.mask);
        let img = image::open(&mask_path)
            .with_context(|| format!("{}: view {k}: mask {}", path.display(), mask_path.display()))?
            .to_rgba8();
        if !v.scale.is_finite() || v.scale < 0.0 {
            bail!("{}: view {k}: scale must be finite and ≥ 0", path.display());
        }
        let cam = Camera::look_at(
            Vec3::from(v.eye),
            Vec3::from(v.target),
            a.up,
            v.fovy.unwrap_or(a.fovy),
            img.width(),
            img.height(),
        )
        .with_context(|| format!("{}: view {k}", path.display()))?;
        let f = a.frame(scene, cam)?;
        let out = r.render(
            ctx,
            gs,
            &f,
            &ShaftOptions {
                intermediates: true,
                ..opts.clone()
            },
        )?;
        let depth = out.depth.expect("asked for intermediates");
        let ray_len = Map::from_fn(img.width(), img.height(), |i, j| f.ray_length(i, j, depth.get(i, j)))?;
        let mut pixels = Vec::new();
        for (i, j, p) in img.enumerate_pixels() {
            if p[3] >= 128 {
                pixels.push((i, j));
                let lin = |c: u8| vastworld::image_io::srgb_to_linear(c as f32 / 255.0);
                let lum = 0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2]);
                b.push(v.scale * lum / f.light_radiance.max(1e-12));
            }
        }
        rays.extend(rays_from_pixels(&cam, &ray_len, &pixels)?);
        if shadow.is_none() {
            shadow = Some((f.light, out.scatter_shadow.expect("asked for intermediates")));
            frame0 = Some(f);
        }
    }
    if rays.is_empty() {
        bail!("{}: the masks mark no constraint pixel (alpha ≥ 128)", path.display());
    }
    let (light, depth) = shadow.expect("at least one view");
    let f = frame0.expect("at least one view");
    let sm = ShadowMap { light, depth };
    let n = spec.lightmap_size;
    let lt = LightTransport::new(&sm, f.medium, n, n, spec.steps, f.bias, rays)?;
    let pass = LightMapPass::new(ctx)?;
    let mut t = pass.build(ctx, &lt)?;
    let x0 = vec![1.0f32; (n * n) as usize];
    let sol = pass.solve(ctx, &mut t, &b, &x0, spec.iterations, spec.tolerance)?;
    println!(
        "light map {n}x{n} from {} constraint pixels in {} views: CG {} iterations, residual {:.3e} -> {:.3e}",
        b.len(),
        spec.views.len(),
        sol.iterations,
        sol.residuals.first().copied().unwrap_or(f64::NAN),
        sol.residuals.last().copied().unwrap_or(f64::NAN)
    );
    // Negative light is not light: clamp (the solve is unconstrained).
    let x: Vec<f32> = sol.x.iter().map(|v| v.max(0.0)).collect();
    let map = Map {
        width: n,
        height: n,
        data: x,
    };
    Ok((
        vastworld::passes::shafts::gpu_map::GpuMap::upload(ctx, "light map", &map)?,
        spec.steps,
    ))
}
