//! `vastworld city prep|render` and `vastworld bench city`: canonical-angle city views.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use glam::Vec3;
use vastworld::camera::{Camera, parse_vec3};
use vastworld::city::City;
use vastworld::city::prep::{PrepOptions, prepare};
use vastworld::gpu::{DeviceSelector, GpuContext};
use vastworld::image_io;
use vastworld::passes::city::shear::DEFAULT_CANONICAL_ANGLE;
use vastworld::passes::city::{CONTEXT_ID, CityImage, CityPass, CityView, GpuCity, NONE_ID};

use super::numbered;
use super::voxel_cmds::{parse_camera_path, parse_size};

#[derive(Subcommand)]
pub enum CityCommand {
    /// Preprocess a city (CityJSON, or glTF/OBJ with one building per node/object) into a
    /// .vwcity: world frame, per-building boxes and footprints, overlapping footprints fused.
    Prep(PrepArgs),
    /// Render a city (.vwcity, or any input `prep` takes) with canonical-angle buildings.
    Render(RenderArgs),
}

#[derive(Args)]
pub struct PrepArgs {
    pub input: PathBuf,
    #[arg(short, long)]
    pub output: PathBuf,
    /// CityJSON LoD to use (as written, e.g. 1 or 2.2); default: each object's highest.
    #[arg(long)]
    pub lod: Option<String>,
    /// Footprints with more vertices are simplified.
    #[arg(long, default_value_t = 64)]
    pub max_footprint_vertices: usize,
}

#[derive(Args, Clone)]
pub struct ViewArgs {
    /// Vulkan device: index or (part of) its name.
    #[arg(long, default_value = "auto")]
    pub device: DeviceSelector,
    /// Khronos validation (and synchronization validation) on.
    #[arg(long)]
    pub validation: bool,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, default_value = "0,1,0")]
    pub up: Vec3,
    #[arg(long, default_value_t = 60.0)]
    pub fovy: f32,
    /// Image size WxH.
    #[arg(long, default_value = "1024x768", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Canonical angle θc in radians (seed §4.3.3).
    #[arg(long, default_value_t = DEFAULT_CANONICAL_ANGLE)]
    pub canonical_angle: f32,
    /// CityJSON LoD when the input is not a .vwcity.
    #[arg(long)]
    pub lod: Option<String>,
}

#[derive(Args)]
pub struct RenderArgs {
    pub file: PathBuf,
    #[command(flatten)]
    pub view: ViewArgs,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, required_unless_present = "camera_path")]
    pub eye: Option<Vec3>,
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3, required_unless_present = "camera_path")]
    pub target: Option<Vec3>,
    /// The plain view: no shear, one ordinary z-buffer pass.
    #[arg(long)]
    pub off: bool,
    /// Plain (left) and canonical (right) views side by side in one image.
    #[arg(long, conflicts_with = "off")]
    pub side_by_side: bool,
    /// Building ids as a false-color PNG (context gray, background black).
    #[arg(long)]
    pub ids: Option<PathBuf>,
    /// Pass 1's footprint mask as a false-color PNG.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Render a numbered sequence (OUT_0000.png, …) from a CSV camera path:
    /// eye_x,eye_y,eye_z,target_x,target_y,target_z[,fovy] per line.
    #[arg(long)]
    pub camera_path: Option<PathBuf>,
    /// Print per-pass GPU times.
    #[arg(long)]
    pub timings: bool,
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Args)]
pub struct BenchCityArgs {
    pub file: PathBuf,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Frames per camera and mode.
    #[arg(long, default_value_t = 9)]
    pub frames: usize,
    /// JSON output.
    #[arg(long, default_value = "out/bench_city.json")]
    pub json: PathBuf,
}

pub fn city_cmd(c: &CityCommand) -> Result<()> {
    match c {
        CityCommand::Prep(a) => prep_cmd(a),
        CityCommand::Render(a) => render_cmd(a),
    }
}

fn prep_cmd(a: &PrepArgs) -> Result<()> {
    if a.max_footprint_vertices < 3 {
        bail!("--max-footprint-vertices {}: at least 3", a.max_footprint_vertices);
    }
    let opts = PrepOptions {
        lod: a.lod.clone(),
        max_footprint_vertices: a.max_footprint_vertices,
        load: super::scene_options(),
        ..Default::default()
    };
    let t0 = Instant::now();
    let (city, report) = prepare(&a.input, &opts)?;
    let secs = t0.elapsed().as_secs_f64();
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    vastworld::city::file::save(&city, &a.output)?;
    let edges: usize = city.buildings.iter().map(|b| b.footprint.edge_count()).sum();
    println!("{}", report.world_frame);
    println!(
        "{} buildings read, {} after fusing {} groups ({} buildings merged), {} skipped, {} warnings",
        report.input_buildings,
        city.buildings.len(),
        report.fused_groups,
        report.fusions,
        report.skipped,
        report.warnings.len()
    );
    println!(
        "{} building triangles, {} context triangles, {edges} footprint edges; prepared in {secs:.2} s",
        city.buildings.iter().map(|b| b.mesh.triangle_count()).sum::<usize>(),
        report.context_triangles
    );
    println!("wrote {}", a.output.display());
    Ok(())
}

/// A .vwcity as saved, or any other input prepared on the fly.
pub fn load_city(path: &Path, lod: &Option<String>) -> Result<City> {
    if path.extension().is_some_and(|e| e == "vwcity") {
        if lod.is_some() {
            bail!("--lod applies to CityJSON input, not to a prepared .vwcity");
        }
        return Ok(vastworld::city::file::load(path)?);
    }
    let opts = PrepOptions {
        lod: lod.clone(),
        load: super::scene_options(),
        ..Default::default()
    };
    let (city, report) = prepare(path, &opts)?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(city)
}

fn context(v: &ViewArgs) -> Result<GpuContext> {
    super::gpu_context(&v.device, v.validation)
}

fn check_view_args(v: &ViewArgs) -> Result<()> {
    let a = v.canonical_angle;
    if !(a.is_finite() && (0.0..std::f32::consts::FRAC_PI_2).contains(&a)) {
        bail!("--canonical-angle {a}: must lie in [0, π/2) radians");
    }
    Ok(())
}

/// A false color per id: buildings hashed, context gray, nothing black.
pub fn id_color(id: u32) -> [u8; 4] {
    match id {
        NONE_ID => [0, 0, 0, 255],
        CONTEXT_ID => [90, 90, 90, 255],
        b => {
            let h = vastworld::hash::hash32(b.wrapping_add(0x9e37_79b9));
            [
                64 + (h & 0xBF) as u8,
                64 + ((h >> 8) & 0xBF) as u8,
                64 + ((h >> 16) & 0xBF) as u8,
                255,
            ]
        }
    }
}

fn id_image(ids: &[u32]) -> Vec<u8> {
    ids.iter().flat_map(|&i| id_color(i)).collect()
}

/// Places `right` beside `left` (both w×h RGBA8).
fn side_by_side(w: u32, h: u32, left: &[u8], right: &[u8]) -> Vec<u8> {
    let row = 4 * w as usize;
    let mut out = Vec::with_capacity(left.len() * 2);
    for j in 0..h as usize {
        out.extend_from_slice(&left[j * row..(j + 1) * row]);
        out.extend_from_slice(&right[j * row..(j + 1) * row]);
    }
    out
}

fn print_timings(prefix: &str, img: &CityImage) {
    for t in &img.timings {
        println!("  {prefix}{}: {:.3} ms", t.name, t.ms);
    }
}

pub fn render_cmd(a: &RenderArgs) -> Result<()> {
    check_view_args(&a.view)?;
    let city = load_city(&a.file, &a.view.lod)?;
    let (w, h) = a.view.size;
    let cameras: Vec<(Camera, usize)> = match &a.camera_path {
        None => vec![(
            Camera::look_at(
                a.eye.context("--eye is required")?,
                a.target.context("--target is required")?,
                a.view.up,
                a.view.fovy,
                w,
                h,
            )?,
            0,
        )],
        Some(path) => parse_camera_path(path, a.view.fovy)?
            .into_iter()
            .enumerate()
            .map(|(i, (eye, target, fovy))| {
                Ok((
                    Camera::look_at(eye, target, a.view.up, fovy, w, h)
                        .with_context(|| format!("{} frame {i}", path.display()))?,
                    i,
                ))
            })
            .collect::<Result<_>>()?,
    };
    let ctx = context(&a.view)?;
    let pass = CityPass::new(&ctx)?;
    let gcity = GpuCity::upload(&ctx, &city)?;
    println!(
        "GPU: {}; {} buildings, {} triangles",
        ctx.info().name,
        city.buildings.len(),
        gcity.geometry.indices.len() / 3
    );
    let seq = a.camera_path.is_some();
    let path_for = |p: &Path, i: usize| if seq { numbered(p, i) } else { p.to_path_buf() };
    for (cam, i) in cameras {
        let view = |canonical| {
            let mut v = CityView::new(cam, canonical);
            v.canonical_angle = a.view.canonical_angle;
            v
        };
        let main = pass.render(&ctx, &gcity, &view(!a.off))?;
        let gpu_ms: f64 = main.timings.iter().map(|t| t.ms).sum();
        let (color, ids, width) = if a.side_by_side {
            let plain = pass.render(&ctx, &gcity, &view(false))?;
            if a.timings {
                print_timings("plain: ", &plain);
            }
            (
                side_by_side(w, h, &plain.color, &main.color),
                side_by_side(w, h, &id_image(&plain.ids), &id_image(&main.ids)),
                2 * w,
            )
        } else {
            (main.color.clone(), id_image(&main.ids), w)
        };
        let out = path_for(&a.output, i);
        let mask = id_image(&main.mask);
        let mut outputs: Vec<super::Output> = vec![(
            out.clone(),
            Box::new(|p: &Path| Ok(image_io::write_png_rgba8(p, width, h, &color)?)),
        )];
        if let Some(p) = &a.ids {
            outputs.push((
                path_for(p, i),
                Box::new(|p: &Path| Ok(image_io::write_png_rgba8(p, width, h, &ids)?)),
            ));
        }
        if let Some(p) = &a.mask {
            outputs.push((
                path_for(p, i),
                Box::new(|p: &Path| Ok(image_io::write_png_rgba8(p, w, h, &mask)?)),
            ));
        }
        super::write_together(outputs)?;
        println!("wrote {} (GPU {gpu_ms:.3} ms)", out.display());
        if a.timings {
            print_timings("", &main);
        }
    }
    Ok(())
}

/// Cameras orbiting the city's center at three elevations, looking at the center.
fn bench_cameras(city: &City, v: &ViewArgs) -> Result<Vec<Camera>> {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for b in &city.buildings {
        lo = lo.min(b.bbox_min.into());
        hi = hi.max(b.bbox_max.into());
    }
    if !lo.is_finite() {
        bail!("the city has no buildings to look at");
    }
    let center = Vec3::new(0.5 * (lo.x + hi.x), 0.0, 0.5 * (lo.z + hi.z));
    let radius = 0.5 * Vec3::new(hi.x - lo.x, 0.0, hi.z - lo.z).length().max(1.0);
    let mut out = Vec::new();
    for (k, elev) in [30.0f32, 55.0, 80.0].iter().enumerate() {
        let az = (40.0 + 110.0 * k as f32).to_radians();
        let e = elev.to_radians();
        let d = 0.9 * radius;
        let eye = center + d * Vec3::new(e.cos() * az.cos(), e.sin(), e.cos() * az.sin());
        out.push(Camera::look_at(eye, center, v.up, v.fovy, v.size.0, v.size.1)?);
    }
    Ok(out)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn bench_city(a: &BenchCityArgs) -> Result<()> {
    check_view_args(&a.view)?;
    if a.frames == 0 || a.frames > 10_000 {
        bail!("--frames {}: 1..=10000", a.frames);
    }
    let t0 = Instant::now();
    let city = load_city(&a.file, &a.view.lod)?;
    let load_s = t0.elapsed().as_secs_f64();
    let what = if a.file.extension().is_some_and(|e| e == "vwcity") {
        "load"
    } else {
        "prep"
    };
    let ctx = context(&a.view)?;
    let pass = CityPass::new(&ctx)?;
    let gcity = GpuCity::upload(&ctx, &city)?;
    let cams = bench_cameras(&city, &a.view)?;
    println!(
        "{}: {} buildings, {} triangles, {}x{}; GPU {}; {what} {load_s:.2} s",
        a.file.display(),
        city.buildings.len(),
        gcity.geometry.indices.len() / 3,
        a.view.size.0,
        a.view.size.1,
        ctx.info().name
    );
    println!(
        "{:<8} {:>12} {:>12} {:>12} {:>12} {:>7}",
        "camera", "plain ms", "pass 1 ms", "pass 2 ms", "canonical ms", "ratio"
    );
    let pb = indicatif::ProgressBar::new((cams.len() * a.frames * 2) as u64);
    let mut rows = Vec::new();
    for (k, cam) in cams.iter().enumerate() {
        let (mut plain, mut p1, mut p2, mut canon) = (vec![], vec![], vec![], vec![]);
        for _ in 0..a.frames {
            // Alternate the two modes so drift on a shared machine hits both alike.
            for canonical in [false, true] {
                let mut v = CityView::new(*cam, canonical);
                v.canonical_angle = a.view.canonical_angle;
                let img = pass.render(&ctx, &gcity, &v)?;
                let ms: Vec<f64> = img.timings.iter().map(|t| t.ms).collect();
                if canonical {
                    p1.push(ms[0]);
                    p2.push(ms[1]);
                    canon.push(ms[0] + ms[1]);
                } else {
                    plain.push(ms[0]);
                }
                pb.inc(1);
            }
        }
        let (pm, m1, m2, cm) = (median(&mut plain), median(&mut p1), median(&mut p2), median(&mut canon));
        pb.suspend(|| println!("{:<8} {pm:>12.3} {m1:>12.3} {m2:>12.3} {cm:>12.3} {:>6.2}x", k, cm / pm));
        rows.push(serde_json::json!({
            "camera": k, "eye": cam.eye.to_array(), "plain_ms": pm, "pass1_ms": m1,
            "pass2_ms": m2, "canonical_ms": cm, "ratio": cm / pm,
        }));
    }
    pb.finish_and_clear();
    let ratios: Vec<f64> = rows.iter().map(|r| r["ratio"].as_f64().unwrap_or(f64::NAN)).collect();
    let worst = ratios.iter().cloned().fold(0.0, f64::max);
    println!("worst canonical/plain ratio {worst:.2}x (target ≤ 2.5x)");
    let report = serde_json::json!({
        "file": a.file.display().to_string(), "device": ctx.info().name, "size": [a.view.size.0, a.view.size.1],
        "frames": a.frames, "load_or_prep_s": load_s, "what": what, "rows": rows, "worst_ratio": worst,
    });
    if let Some(dir) = a.json.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = a.json.clone();
    image_io::write_atomic(
        &a.json,
        |f| serde_json::to_writer_pretty(f, &report).map_err(std::io::Error::other),
        |source| image_io::ImageIoError::Io { path: json, source },
    )?;
    println!("wrote {}", a.json.display());
    Ok(())
}

/// `make demo`: a generated city block grid, saved as a .vwcity and rendered plain and
/// canonical side by side (out/city_canonical.png, ids in out/city_ids.png).
pub fn demo_city(device: &DeviceSelector, out: &Path) -> Result<()> {
    let grid = vastworld::city::generate::grid_city(4, 4, 7);
    let file = out.join("city.vwcity");
    vastworld::city::file::save(&grid.city, &file)?;
    println!("wrote {} ({} buildings)", file.display(), grid.city.buildings.len());
    // A steep look down a street: the view that hides facades without the shear.
    let x = grid.street_x[grid.street_x.len() / 2];
    let z0 = grid.street_z[0];
    render_cmd(&RenderArgs {
        file,
        view: ViewArgs {
            device: device.clone(),
            validation: true,
            up: Vec3::Y,
            fovy: 60.0,
            size: (640, 480),
            canonical_angle: DEFAULT_CANONICAL_ANGLE,
            lod: None,
        },
        eye: Some(Vec3::new(x + 6.0, 140.0, z0 - 40.0)),
        target: Some(Vec3::new(x, 0.0, 0.3 * z0)),
        off: false,
        side_by_side: true,
        ids: Some(out.join("city_ids.png")),
        mask: None,
        camera_path: None,
        timings: true,
        output: out.join("city_canonical.png"),
    })
}
