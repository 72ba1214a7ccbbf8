//! The voxel commands end to end through the binary, on the repository's fixtures and on bad
//! input.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::data;

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vastworld"))
        .args(args)
        .output()
        .expect("run vastworld")
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr)
}

/// The generated teapot built into `dir`/teapot.vwdag with the default options.
fn built_teapot(dir: &Path) -> PathBuf {
    let dag = dir.join("teapot.vwdag");
    let o = run(&[
        "build",
        data("vox/teapot.vox").to_str().unwrap(),
        "-o",
        dag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    dag
}

/// A GPU command test with no Vulkan driver and `VASTWORLD_ALLOW_NO_GPU=1`: skipped, loudly.
fn skip_without_gpu() -> bool {
    let skip = vastworld::gpu::testing::allow_no_gpu() && std::env::var("VK_ICD_FILENAMES").is_ok_and(|v| v.is_empty());
    if skip {
        eprintln!("SKIPPED: no Vulkan driver (VK_ICD_FILENAMES empty) and VASTWORLD_ALLOW_NO_GPU=1");
    }
    skip
}

#[test]
fn build_stats_verify_render_a_vox_scene() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("teapot.vwdag");
    let vox = data("vox/teapot.vox");
    let o = run(&["build", vox.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));

    let o = run(&["stats", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["levels"], 7);
    let voxels = j["voxels"].as_u64().unwrap();
    assert!(voxels > 10_000);
    assert_eq!(j["per_level"][7]["svo_nodes"].as_u64().unwrap(), voxels);

    let o = run(&["verify", out.to_str().unwrap(), "--against", vox.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("0 missing, 0 attribute mismatches"));

    let png = dir.path().join("t.png");
    let aov = dir.path().join("t.exr");
    let render = |size: &str, aov: &Path| {
        run(&[
            "render",
            out.to_str().unwrap(),
            "--cpu",
            "--space",
            "grid",
            "--eye",
            "180,140,200",
            "--target",
            "64,40,64",
            "--fovy",
            "45",
            "--size",
            size,
            "-o",
            png.to_str().unwrap(),
            "--aov",
            aov.to_str().unwrap(),
        ])
    };
    let o = render("96x64", &aov);
    assert!(o.status.success(), "{}", text(&o));
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (96, 64));
    assert!(img.pixels().any(|p| p.0 != [0, 0, 0]), "the teapot is in view");
    let layers = exr::prelude::read_all_flat_layers_from_file(&aov).unwrap();
    let names: Vec<String> = layers.layer_data[0]
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    for n in ["x", "y", "z", "level", "index_lo", "index_hi", "depth"] {
        assert!(names.iter().any(|m| m == n), "channel {n} missing: {names:?}");
    }
    // An AOV that cannot be written fails the run before the image is replaced, and
    // leaves no temporary file behind.
    std::fs::write(&png, b"precious").unwrap();
    let missing = dir.path().join("missing/t.exr");
    let o = render("32x16", &missing);
    assert!(
        !o.status.success() && text(&o).contains("missing/t.exr"),
        "{}",
        text(&o)
    );
    assert_eq!(std::fs::read(&png).unwrap(), b"precious");
    let stray: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
}

#[test]
fn bad_arguments_are_clear_errors_and_keep_existing_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keep.vwdag");
    std::fs::write(&out, b"precious").unwrap();
    let vox = data("vox/teapot.vox");
    for (levels, needle) in [("0", "levels"), ("18", "levels"), ("3", "too small")] {
        let o = run(&[
            "build",
            vox.to_str().unwrap(),
            "--levels",
            levels,
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success());
        assert!(text(&o).contains(needle), "levels {levels}: {}", text(&o));
    }
    let o = run(&["build", "/nonexistent/scene.vox", "-o", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && text(&o).contains("/nonexistent/scene.vox"),
        "{}",
        text(&o)
    );
    let bad = dir.path().join("scene.xyz");
    std::fs::write(&bad, b"hello").unwrap();
    let o = run(&["build", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && text(&o).contains("unsupported scene format"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        b"precious",
        "a failed build must not touch the output"
    );

    let o = run(&["stats", out.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("magic"), "{}", text(&o));
    let o = run(&[
        "render",
        out.to_str().unwrap(),
        "--cpu",
        "--eye",
        "0,0,0",
        "--target",
        "1,0,0",
        "--size",
        "0x4",
        "-o",
        "x.png",
    ]);
    assert!(!o.status.success(), "{}", text(&o));
}

/// The errors `--quality` reports are recomputed here independently: per entry, from the
/// lossless and the quantized builds of the same scene (same geometry → same pre-order).
#[test]
fn quantization_quality_is_recomputed_independently() {
    let dir = tempfile::tempdir().unwrap();
    let vox = data("vox/monument_pack.vox");
    let (exact, lossy) = (dir.path().join("e.vwdag"), dir.path().join("q.vwdag"));
    let o = run(&[
        "build",
        vox.to_str().unwrap(),
        "-o",
        exact.to_str().unwrap(),
        "--palette",
        "--color-bits",
        "24",
        "--normal-bits",
        "32",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&[
        "build",
        vox.to_str().unwrap(),
        "-o",
        lossy.to_str().unwrap(),
        "--color-bits",
        "5",
        "--normal-bits",
        "8",
        "--geometry",
        "byte-offsets,mask8",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let e = vastworld::dag::format::load(&exact).unwrap();
    let q = vastworld::dag::format::load(&lossy).unwrap();
    assert_eq!(e.nodes, q.nodes);
    let mine = vastworld::dag::quantize::quality(
        &e.attributes.colors,
        &q.attributes.colors,
        &e.attributes.normals,
        &q.attributes.normals,
    );
    let o = run(&["stats", lossy.to_str().unwrap(), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rep: vastworld::dag::quantize::Quality = serde_json::from_value(j["build"]["quality"].clone()).unwrap();
    assert!(mine.delta_e94_mean > 0.0, "5-bit colors must lose something");
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(1.0);
    assert!(close(mine.delta_e94_mean, rep.delta_e94_mean), "{mine:?} vs {rep:?}");
    assert!(close(mine.delta_e94_max, rep.delta_e94_max), "{mine:?} vs {rep:?}");
    assert_eq!(mine.rgb_max, rep.rgb_max);
    for k in 0..3 {
        assert!(close(mine.rgb_mean[k], rep.rgb_mean[k]));
    }
    assert!(
        close(mine.normal_deg_mean, rep.normal_deg_mean) && close(mine.normal_deg_max, rep.normal_deg_max),
        "{mine:?} vs {rep:?}"
    );
    let distinct: std::collections::HashSet<u32> = q.attributes.colors.iter().copied().collect();
    assert!(distinct.len() <= 32);
    let o = run(&["stats", lossy.to_str().unwrap(), "--quality"]);
    assert!(text(&o).contains("CIE94"), "{}", text(&o));
}

#[test]
fn camera_paths_render_numbered_frames_and_bad_paths_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let dag = dir.path().join("c.vwdag");
    let o = run(&["build", "@courtyard", "--levels", "6", "-o", dag.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let path = dir.path().join("path.csv");
    std::fs::write(&path, "# eye, target, fovy\n8,5,9,0,1,0\n\n-8,5,9,0,1,0,40\n").unwrap();
    let out = dir.path().join("f.png");
    let o = run(&[
        "render",
        dag.to_str().unwrap(),
        "--cpu",
        "--camera-path",
        path.to_str().unwrap(),
        "--size",
        "32x24",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for f in ["f_0000.png", "f_0001.png"] {
        assert_eq!(
            image::open(dir.path().join(f)).unwrap().to_rgb8().dimensions(),
            (32, 24)
        );
    }
    for bad in ["1,2,3\n", "1,2,3,4,5,x\n", "# nothing\n", "1,2,3,4,5,6,inf\n"] {
        std::fs::write(&path, bad).unwrap();
        let o = run(&[
            "render",
            dag.to_str().unwrap(),
            "--cpu",
            "--camera-path",
            path.to_str().unwrap(),
            "-o",
            "x.png",
        ]);
        assert!(
            !o.status.success() && text(&o).contains("path.csv"),
            "{bad:?}: {}",
            text(&o)
        );
    }
}

/// `city prep` + `city render` end to end on Delft (small image, lavapipe), and bad input.
#[test]
fn city_prep_and_render_and_bad_city_input() {
    if skip_without_gpu() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let city = dir.path().join("delft.vwcity");
    let o = run(&[
        "city",
        "prep",
        data("city/delft.json").to_str().unwrap(),
        "-o",
        city.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("world = (x − cx, z − z_min, −(y − cy))"), "{t}");
    assert!(t.contains("160 buildings read"), "{t}");

    let png = dir.path().join("d.png");
    let ids = dir.path().join("ids.png");
    let o = run(&[
        "city",
        "render",
        city.to_str().unwrap(),
        "--eye",
        "30,90,70",
        "--target",
        "0,0,-10",
        "--size",
        "96x64",
        "--side-by-side",
        "--ids",
        ids.to_str().unwrap(),
        "--validation",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (192, 64), "side by side doubles the width");
    assert!(ids.exists());

    // A camera path renders a numbered sequence.
    let path = dir.path().join("path.csv");
    std::fs::write(&path, "# eye, target\n30,90,70,0,0,-10\n-40,60,50,0,0,0,45\n").unwrap();
    let seq = dir.path().join("seq.png");
    let o = run(&[
        "city",
        "render",
        city.to_str().unwrap(),
        "--camera-path",
        path.to_str().unwrap(),
        "--size",
        "48x32",
        "-o",
        seq.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(dir.path().join("seq_0000.png").exists() && dir.path().join("seq_0001.png").exists());
    assert_eq!(
        text(&o).matches("(GPU ").count(),
        2,
        "per-frame GPU times: {}",
        text(&o)
    );

    // Bad input: clear errors, and an existing output is kept.
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        br#"{"type": "CityJSON", "version": "2.0", "CityObjects": {}, "vertices": []"#,
    )
    .unwrap();
    let keep = dir.path().join("keep.vwcity");
    std::fs::write(&keep, b"precious").unwrap();
    let o = run(&["city", "prep", bad.to_str().unwrap(), "-o", keep.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("bad.json"), "{}", text(&o));
    assert_eq!(std::fs::read(&keep).unwrap(), b"precious");
    let o = run(&[
        "city",
        "render",
        keep.to_str().unwrap(),
        "--eye",
        "0,9,9",
        "--target",
        "0,0,0",
        "-o",
        "x.png",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("invalid .vwcity"), "{}", text(&o));
    let o = run(&[
        "city",
        "render",
        city.to_str().unwrap(),
        "--eye",
        "0,9,9",
        "--target",
        "0,0,0",
        "--canonical-angle",
        "NaN",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--canonical-angle"), "{}", text(&o));
}

/// `vastworld shafts` end to end on the courtyard: stylization flags, a TF, heterogeneity
/// strokes and a light map optimized from a painted mask; and bad inputs.
#[test]
fn shafts_stylized_and_lightmap_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let tf = repo.join("examples/shafts/sunset_tf.json");
    let strokes = repo.join("examples/shafts/strokes.json");
    let png = dir.path().join("s.png");
    let base = [
        "shafts",
        "@courtyard",
        "--eye",
        "8,3,9",
        "--target",
        "0,2,0",
        "--size",
        "64x40",
        "--shadow-size",
        "128",
        "--validation",
    ];
    let mut args: Vec<&str> = base.to_vec();
    args.extend([
        "--fill",
        "2",
        "--epipolar-close",
        "5",
        "--holes",
        "2,3,0.5,0.4",
        "--tf",
        tf.to_str().unwrap(),
        "--hetero",
        strokes.to_str().unwrap(),
        "--hetero-size",
        "16",
        "--stage-wall",
        "-o",
        png.to_str().unwrap(),
    ]);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    for stage in [
        "hole filling",
        "epipolar enhancement",
        "hole creation",
        "heterogeneity",
        "TF lookup",
    ] {
        assert!(t.contains(stage), "stage `{stage}` timed: {t}");
    }
    assert_eq!(image::open(&png).unwrap().width(), 64);
    let mut args: Vec<&str> = base.to_vec();
    args.extend(["--probe", "10,20", "--probe", "63,39", "-o", png.to_str().unwrap()]);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("pixel (10, 20): average visibility"), "{}", text(&o));
    let mut args: Vec<&str> = base.to_vec();
    args.extend(["--probe", "64,0", "-o", png.to_str().unwrap()]);
    let before = std::fs::read(&png).unwrap();
    assert!(text(&run(&args)).contains("outside the 64x40 image"));
    assert_eq!(
        std::fs::read(&png).unwrap(),
        before,
        "a refused probe left the image alone"
    );

    // A light map from a painted mask: the left half of the view asks for bright shafts.
    let mask = dir.path().join("mask.png");
    let mut img = image::RgbaImage::new(32, 20);
    for (i, _, p) in img.enumerate_pixels_mut() {
        *p = if i < 16 {
            image::Rgba([255, 255, 255, 255])
        } else {
            image::Rgba([0, 0, 0, 0])
        };
    }
    img.save(&mask).unwrap();
    let spec = dir.path().join("lm.json");
    std::fs::write(
        &spec,
        r#"{"lightmap_size": 8, "steps": 16, "iterations": 50,
            "views": [{"eye": [8, 3, 9], "target": [0, 2, 0], "mask": "mask.png", "scale": 0.3}]}"#,
    )
    .unwrap();
    let mut args: Vec<&str> = base.to_vec();
    args.extend([
        "--lightmap-strokes",
        spec.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
    ]);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("light map 8x8 from 320 constraint pixels in 1 views: CG"),
        "{}",
        text(&o)
    );

    // Bad input.
    std::fs::write(
        &spec,
        r#"{"views": [{"eye": [8, 3, 9], "target": [0, 2, 0], "mask": "nope.png"}]}"#,
    )
    .unwrap();
    let o = run(&args);
    assert!(!o.status.success() && text(&o).contains("nope.png"), "{}", text(&o));
    let bad_tf = dir.path().join("tf.json");
    std::fs::write(
        &bad_tf,
        r#"{"width": 8, "height": 4, "layers": [{"blend": "alpha", "layer": {"type": "plasma"}}]}"#,
    )
    .unwrap();
    let mut args: Vec<&str> = base.to_vec();
    args.extend(["--tf", bad_tf.to_str().unwrap(), "-o", png.to_str().unwrap()]);
    let o = run(&args);
    assert!(!o.status.success() && text(&o).contains("tf.json"), "{}", text(&o));
    for (flag, value, want) in [
        ("--light-dir", "0,0,0", "light direction"),
        ("--fill", "500", "radius"),
        ("--sigma-t", "NaN", "sigma_t"),
        ("--holes", "2,3,0.5", "f,o,p,h"),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend([flag, value, "-o", png.to_str().unwrap()]);
        let o = run(&args);
        assert!(!o.status.success(), "{flag} {value} must fail");
        assert!(text(&o).contains(want), "{flag} {value}: {}", text(&o));
    }
}

/// `vastworld views`, `bench views`, `gi` and `particles` end to end on a small scene
/// (validation on), and bad input.
#[test]
fn views_bench_gi_particles_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let dag = built_teapot(dir.path());
    let d = dag.to_str().unwrap();
    let exr = dir.path().join("maps.exr");
    for (method, dist) in [
        ("megaviews", "random"),
        ("manylods", "random"),
        ("brute", "random"),
        ("megaviews", "vpl1"),
    ] {
        // VPLs from a low sun (--light-dir) for one of the runs.
        let light = if dist == "vpl1" { "1,0.4,0.2" } else { "0.35,1,0.25" };
        let o = run(&[
            "views",
            d,
            "--views",
            "300",
            "--method",
            method,
            "--distribution",
            dist,
            "--light-dir",
            light,
            "-o",
            exr.to_str().unwrap(),
            "--timings",
            "--validation",
        ]);
        assert!(o.status.success(), "{method} {dist}: {}", text(&o));
        assert!(text(&o).contains("memory: pair queue"), "{}", text(&o));
        assert!(std::fs::metadata(&exr).unwrap().len() > 1000);
    }
    // The DAG (the default) and the expanded SVO as scene hierarchy: the same atlas, byte for
    // byte; the expanded one names its scene component so.
    let exr2 = dir.path().join("maps_expanded.exr");
    let mut atlas = Vec::new();
    for (h, out) in [("dag", &exr), ("expanded", &exr2)] {
        let o = run(&[
            "views",
            d,
            "--views",
            "300",
            "--hierarchy",
            h,
            "--timings",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{h}: {}", text(&o));
        let want = if h == "dag" {
            "scene (DAG words + bounds)"
        } else {
            "scene (expanded hierarchy)"
        };
        assert!(text(&o).contains(want), "{}", text(&o));
        atlas.push(std::fs::read(out).unwrap());
    }
    assert_eq!(
        atlas[0], atlas[1],
        "the DAG and the expanded hierarchy give the same maps"
    );
    // --levels only voxelizes: a built DAG keeps its own.
    let o = run(&["views", d, "--levels", "5", "-o", exr2.to_str().unwrap()]);
    assert!(
        !o.status.success() && text(&o).contains("--levels only voxelizes"),
        "{}",
        text(&o)
    );
    // VPLs from a spot light above the teapot.
    let spot = ["--distribution", "vpl1", "--spot", "64,110,64", "--spot-angle", "50"];
    let mut args = vec![
        "views",
        d,
        "--views",
        "300",
        "-o",
        exr.to_str().unwrap(),
        "--validation",
    ];
    args.extend(spot);
    let o = run(&args);
    assert!(o.status.success(), "spot: {}", text(&o));
    // A tiny queue: levels in more chunks, same maps (checked exactly in
    // tests/gpu_megaviews.rs).
    let steps = |queue_mb: &str| -> u32 {
        let o = run(&[
            "views",
            d,
            "--views",
            "300",
            "--max-queue-mb",
            queue_mb,
            "-o",
            exr.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
            .split(" traversal steps")
            .next()
            .and_then(|s| s.rsplit(", ").next())
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or_else(|| panic!("no step count in {}", text(&o)))
    };
    let (big, tiny) = (steps("512"), steps("1"));
    assert!(tiny > big, "{tiny} steps with a 1 MiB queue, {big} with 512 MiB");

    let json = dir.path().join("bv.json");
    let o = run(&[
        "bench",
        "views",
        d,
        "--counts",
        "64,256",
        // Brute force extrapolated beyond the first count, ManyLoDs measured at both.
        "--max-baseline-s",
        "0",
        "--max-manylods-s",
        "1000",
        "--repeat",
        "3",
        "--hierarchy",
        "both",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(j["rows"].as_array().unwrap().len(), 2);
    assert!(j["rows"][1]["megaviews_ms"].as_f64().unwrap() > 0.0);
    // Three MegaViews runs, sorted; the reported time is the median one.
    let runs: Vec<f64> = j["rows"][1]["megaviews_runs_ms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    assert_eq!(runs.len(), 3);
    assert!(runs[0] <= runs[1] && runs[1] <= runs[2], "{runs:?}");
    assert_eq!(j["rows"][1]["megaviews_ms"].as_f64().unwrap(), runs[1]);
    assert_eq!(j["rows"][1]["brute_extrapolated"], true);
    assert_eq!(j["rows"][1]["manylods_extrapolated"], false);
    assert!(json.with_extension("png").exists());
    assert!(json.with_extension("memory.png").exists());
    // MegaViews over the expanded SVO beside it, with the same pair counts and a larger scene.
    let e = &j["rows"][1]["megaviews_expanded"];
    assert!(e["ms"].as_f64().unwrap() > 0.0);
    assert_eq!(
        e["detail"]["pairs_per_iteration"],
        j["rows"][1]["megaviews"]["pairs_per_iteration"]
    );
    assert!(j["expanded_scene_bytes"].as_u64().unwrap() > j["scene_bytes"].as_u64().unwrap());

    let png = dir.path().join("gi.png");
    let shot = [
        "--space",
        "grid",
        "--eye",
        "64,60,150",
        "--target",
        "64,30,64",
        "--size",
        "48x32",
        "--validation",
    ];
    let mut args = vec!["gi", d, "--vpls", "1024", "-o", png.to_str().unwrap()];
    args.extend(shot);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    let mut args = vec![
        "gi",
        d,
        "--vpls",
        "1024",
        "--spot",
        "64,110,64",
        "-o",
        png.to_str().unwrap(),
    ];
    args.extend(shot);
    let o = run(&args);
    assert!(o.status.success(), "gi with a spot: {}", text(&o));
    let mut args = vec![
        "particles",
        d,
        "--count",
        "32",
        "--radius",
        "20",
        "-o",
        png.to_str().unwrap(),
    ];
    args.extend(shot);
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));

    // Bad input: clear errors, the existing output untouched.
    let before = std::fs::read(&exr).unwrap();
    for (args, want) in [
        (vec!["views", d, "--views", "0"], "--views 0: must be 1..=16777216"),
        (vec!["views", d, "--views", "4000000000"], "must be 1..=16777216"),
        (
            vec!["bench", "views", d, "--counts", "18014398509481985k"],
            "outside 1..=16M",
        ),
        (vec!["views", d, "--view-res", "12"], "power of two"),
        (vec!["views", d, "--max-queue-mb", "0"], "at least 64"),
        (vec!["bench", "views", d, "--counts", "0"], "outside 1..=16M"),
        (vec!["bench", "views", d, "--repeat", "0"], "not in 1..=99"),
        (
            vec!["views", d, "--distribution", "vpl1", "--light-dir", "0,0,0"],
            "--light-dir must be",
        ),
        (vec!["views", d, "--light-dir", "1,nan,0"], "three finite numbers"),
        (
            vec![
                "views",
                d,
                "--distribution",
                "vpl1",
                "--spot",
                "1,2,3",
                "--spot-angle",
                "0",
            ],
            "--spot-angle must be in (0, 180]",
        ),
        (
            vec![
                "views",
                d,
                "--distribution",
                "vpl4",
                "--spot",
                "1,2,3",
                "--spot-dir",
                "0,0,0",
            ],
            "--spot-dir must not be zero",
        ),
    ] {
        let mut a = args.clone();
        if a[0] == "views" {
            a.extend(["-o", exr.to_str().unwrap()]);
        }
        let o = run(&a);
        assert!(!o.status.success() && text(&o).contains(want), "{args:?}: {}", text(&o));
    }
    assert_eq!(std::fs::read(&exr).unwrap(), before);
    let mut args = vec!["gi", d, "--vpl-samples", "0", "-o", png.to_str().unwrap()];
    args.extend(shot);
    let o = run(&args);
    assert!(!o.status.success(), "{}", text(&o));
}

/// The same input built from two directories (by absolute and by relative path, outputs in
/// two directories) gives byte-identical files, which record the input's file name and
/// SHA-256 and no directory.
#[test]
fn builds_from_two_directories_are_byte_identical() {
    use sha2::Digest;
    let root = tempfile::tempdir().unwrap();
    let vox = std::fs::read(data("vox/teapot.vox")).unwrap();
    let (a, b) = (root.path().join("a"), root.path().join("elsewhere/deeper/b"));
    let mut files = Vec::new();
    for (i, d) in [&a, &b].into_iter().enumerate() {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("teapot.vox"), &vox).unwrap();
        // One build by absolute paths, one from inside its directory by relative ones.
        let o = if i == 0 {
            run(&[
                "build",
                d.join("teapot.vox").to_str().unwrap(),
                "--palette",
                "-o",
                d.join("t.vwdag").to_str().unwrap(),
            ])
        } else {
            Command::new(env!("CARGO_BIN_EXE_vastworld"))
                .current_dir(d)
                .args(["build", "teapot.vox", "--palette", "-o", "t.vwdag"])
                .output()
                .unwrap()
        };
        assert!(o.status.success(), "{}", text(&o));
        files.push(std::fs::read(d.join("t.vwdag")).unwrap());
    }
    assert!(files[0] == files[1], "the two builds differ");
    let hex: String = sha2::Sha256::digest(&vox).iter().map(|b| format!("{b:02x}")).collect();
    let dag = vastworld::dag::format::load(&a.join("t.vwdag")).unwrap();
    let info: serde_json::Value = serde_json::from_str(&dag.build_info).unwrap();
    assert_eq!(info["input"], "teapot.vox", "{info}");
    assert_eq!(info["input_sha256"], hex.as_str(), "{info}");
    let bytes = String::from_utf8_lossy(&files[0]);
    let root_name = root.path().file_name().unwrap().to_string_lossy();
    assert!(!bytes.contains(&*root_name), "the file names its build directory");
}

/// A binary copied away from the tree it was built in behaves the same: no default reads a
/// path of the build machine. `bench shafts` without scenes needs `$VASTWORLD_DATA` and says
/// so, or names the file it did not find there; a build gives the same bytes as the
/// original binary's.
#[test]
fn a_copied_binary_uses_no_build_machine_paths() {
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("vastworld");
    std::fs::copy(env!("CARGO_BIN_EXE_vastworld"), &exe).unwrap();
    let copied = |args: &[&str], data: Option<&Path>| {
        let mut c = Command::new(&exe);
        c.current_dir(dir.path()).args(args).env_remove("VASTWORLD_DATA");
        if let Some(d) = data {
            c.env("VASTWORLD_DATA", d);
        }
        c.output().unwrap()
    };
    let repo = env!("CARGO_MANIFEST_DIR");
    let o = copied(&["bench", "shafts"], None);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("VASTWORLD_DATA is not set"), "{}", text(&o));
    assert!(!text(&o).contains(repo), "{}", text(&o));
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = copied(&["bench", "shafts"], Some(&empty));
    assert!(!o.status.success(), "{}", text(&o));
    let want = empty.join("mesh/Sponza_LowPoly.gltf");
    assert!(text(&o).contains(want.to_str().unwrap()), "{}", text(&o));
    let o = copied(&["build", "@courtyard", "--levels", "6", "-o", "c.vwdag"], None);
    assert!(o.status.success(), "{}", text(&o));
    let here = dir.path().join("here.vwdag");
    let o = run(&["build", "@courtyard", "--levels", "6", "-o", here.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(std::fs::read(dir.path().join("c.vwdag")).unwrap() == std::fs::read(&here).unwrap());
}

/// A closed stdout (`vastworld … | head`) is a quiet exit, not a panic; a build into a
/// directory that does not exist names it before any work.
#[test]
fn closed_stdout_is_quiet_and_missing_output_directories_are_named() {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = Command::new(env!("CARGO_BIN_EXE_vastworld"))
        .args(["build", "@courtyard", "--levels", "5", "-o"])
        .arg(tempfile::tempdir().unwrap().path().join("c.vwdag"))
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked") && !err.contains("Broken pipe"), "{err}");
    assert_eq!(o.status.signal(), Some(libc::SIGPIPE), "{:?}: {err}", o.status);

    let o = run(&["build", "@courtyard", "--levels", "5", "-o", "/nonexistent/x.vwdag"]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("output directory /nonexistent does not exist"),
        "{}",
        text(&o)
    );
}

/// Usability findings of the outside check: small VPL counts work, a .vox is voxelized at
/// the level count `build` picks, vector options take a leading minus, an unknown device
/// is a usage error that lists the devices, and --background is refused out of 0–1.
#[test]
fn views_and_vector_options_usability() {
    let dir = tempfile::tempdir().unwrap();
    let vox = data("vox/teapot.vox");
    let v = vox.to_str().unwrap();
    let exr = dir.path().join("m.exr");
    for n in ["2", "4", "5", "8"] {
        let o = run(&[
            "views",
            v,
            "--views",
            n,
            "--distribution",
            "vpl1",
            "-o",
            exr.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "--views {n}: {}", text(&o));
        // L = 7 (the teapot's 126 voxels), as `build` picks, not 10.
        assert!(text(&o).contains("L = 7,"), "{}", text(&o));
    }
    let png = dir.path().join("g.png");
    let o = run(&[
        "gi",
        v,
        "--vpls",
        "64",
        "--space",
        "grid",
        "--eye",
        "-40,60,-40",
        "--target",
        "64,30,40",
        "--light-dir",
        "-0.3,1,0.2",
        "--size",
        "24x16",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "leading minus: {}", text(&o));
    let dag = dir.path().join("t.vwdag");
    assert!(run(&["build", v, "-o", dag.to_str().unwrap()]).status.success());
    let render = |extra: &[&str]| {
        let mut args = vec![
            "render",
            dag.to_str().unwrap(),
            "--space",
            "grid",
            "--eye",
            "-40,60,-40",
            "--target",
            "64,30,40",
            "--size",
            "16x16",
            "-o",
            png.to_str().unwrap(),
        ];
        args.extend(extra);
        run(&args)
    };
    // Without --eye/--target the view frames the scene; the image shows it.
    let o = run(&[
        "render",
        dag.to_str().unwrap(),
        "--cpu",
        "--size",
        "32x24",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(
        o.status.success() && text(&o).contains("framing the scene"),
        "{}",
        text(&o)
    );
    let img = image::open(&png).unwrap().to_rgb8();
    let lit = img.pixels().filter(|p| p.0 != [0, 0, 0]).count();
    assert!(lit > 32 * 24 / 10, "framed view: {lit} pixels hit");
    let o = run(&[
        "render",
        dag.to_str().unwrap(),
        "--cpu",
        "--eye",
        "1,2,3",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("both --eye and --target"),
        "{}",
        text(&o)
    );
    for o in [
        render(&["--device", "no-such-gpu"]),
        run(&["devices", "--device", "no-such-gpu"]),
    ] {
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(
            text(&o).contains("no-such-gpu") && text(&o).contains("the devices are"),
            "{}",
            text(&o)
        );
    }
    let o = render(&["--cpu", "--background", "40,40,60"]);
    assert!(!o.status.success() && text(&o).contains("0–1"), "{}", text(&o));
    let o = run(&[
        "render",
        dag.to_str().unwrap(),
        "--cpu",
        "--eye",
        "-1e30,5,5",
        "--target",
        "0,0,0",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && text(&o).contains("magnitude"), "{}", text(&o));
}

/// `views --views-out` writes every view (grid and world units, direction, φ) and the atlas
/// layout; `--views-in` renders exactly those views again (JSON and CSV): the same atlas,
/// byte for byte; and bad view files are clear errors.
#[test]
fn views_out_and_in_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let dag = dir.path().join("t.vwdag");
    let vox = data("vox/teapot.vox");
    assert!(
        run(&["build", vox.to_str().unwrap(), "-o", dag.to_str().unwrap()])
            .status
            .success()
    );
    let d = dag.to_str().unwrap();
    let p = |n: &str| dir.path().join(n);
    for out in ["v.json", "v.csv"] {
        let o = run(&[
            "views",
            d,
            "--views",
            "40",
            "--distribution",
            "vpl1",
            "-o",
            p(&format!("{out}.placed.exr")).to_str().unwrap(),
            "--views-out",
            p(out).to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(p("v.json")).unwrap()).unwrap();
    let views = j["views"].as_array().unwrap();
    assert_eq!(views.len(), 40);
    assert!(j["atlas"].as_str().unwrap().contains("column k mod 32"));
    let phi = views[0]["phi"].as_f64().unwrap();
    assert!(
        (phi - std::f64::consts::FRAC_PI_2).abs() < 1e-6,
        "VPLs are hemispheres: {phi}"
    );
    let lines = std::fs::read_to_string(p("v.csv")).unwrap();
    assert_eq!(lines.lines().count(), 41, "header + a line per view");
    assert!(lines.starts_with("index,grid_x,grid_y,grid_z,world_x"));
    // Each file against the atlas of the run that wrote it, byte for byte (EXR blocks are
    // written in order, so the same maps give the same file).
    for input in ["v.json", "v.csv"] {
        let placed = std::fs::read(p(&format!("{input}.placed.exr"))).unwrap();
        let again = p(&format!("{input}.exr"));
        let o = run(&[
            "views",
            d,
            "--views-in",
            p(input).to_str().unwrap(),
            "-o",
            again.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).starts_with("40 views"), "{}", text(&o));
        assert!(
            std::fs::read(&again).unwrap() == placed,
            "{input}: the views read back render other maps"
        );
    }
    // Bad view files: a clear error naming what is wrong.
    let refused = |body: &str, needle: &str| {
        let bad = p("bad.csv");
        std::fs::write(
            &bad,
            format!("index,grid_x,grid_y,grid_z,dir_x,dir_y,dir_z,phi\n{body}\n"),
        )
        .unwrap();
        let o = run(&[
            "views",
            d,
            "--views-in",
            bad.to_str().unwrap(),
            "-o",
            p("x.exr").to_str().unwrap(),
        ]);
        assert!(!o.status.success() && text(&o).contains(needle), "{body}: {}", text(&o));
    };
    refused("0,1,2,x,0,1,0,1.5", "`x` (grid_z) is not a number");
    refused("0,1,2,3000,0,1,0,1.5", "outside the scene grid");
}

/// `bench shafts` with its default heterogeneity reference runs on lavapipe too: the step
/// count is the most the device's loop limit allows there, and the output says so.
#[test]
fn bench_shafts_default_hetero_steps_run_on_every_device() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("b.json");
    let tree = data("mesh/tree/scene.gltf");
    let o = run(&[
        "bench",
        "shafts",
        tree.to_str().unwrap(),
        "--size",
        "48x32",
        "--shadow-size",
        "128",
        "--naive",
        "64",
        "--kernel",
        "9",
        "--repeats",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let steps = j["rows"][0]["hetero_steps"].as_u64().unwrap();
    if text(&o).contains("llvmpipe") {
        assert!(
            text(&o).contains("heterogeneity reference:") && steps < 2048,
            "{steps}: {}",
            text(&o)
        );
    } else {
        assert_eq!(steps, 2048);
    }
}

/// `gi --maps`: the same frame with MegaViews, ManyLoDs and brute-force shadow maps; the
/// MegaViews image is close to the brute-force one (SSIM, as the note measures on larger
/// scenes).
#[test]
fn gi_maps_of_every_method_compare() {
    let dir = tempfile::tempdir().unwrap();
    let dag = dir.path().join("t.vwdag");
    let vox = data("vox/teapot.vox");
    assert!(
        run(&["build", vox.to_str().unwrap(), "-o", dag.to_str().unwrap()])
            .status
            .success()
    );
    let png = |m: &str| dir.path().join(format!("{m}.png"));
    for m in ["megaviews", "manylods", "brute"] {
        let o = run(&[
            "gi",
            dag.to_str().unwrap(),
            "--maps",
            m,
            "--vpls",
            "256",
            "--spot",
            "64,110,40",
            "--space",
            "grid",
            "--size",
            "64x48",
            "-o",
            png(m).to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{m}: {}", text(&o));
    }
    let c = vastworld::image_compare::compare_files(&png("megaviews"), &png("brute")).unwrap();
    assert!(c.ssim >= 0.95, "MegaViews vs brute-force maps: SSIM {}", c.ssim);
    let c = vastworld::image_compare::compare_files(&png("manylods"), &png("brute")).unwrap();
    assert!(c.ssim >= 0.95, "ManyLoDs vs brute-force maps: SSIM {}", c.ssim);
}

/// `shafts` without a camera frames the scene, and without --sigma-t scales σt to it
/// (0.75 / the diagonal, printed); --sigma-t still sets it.
#[test]
fn shafts_frame_the_scene_and_scale_sigma_t() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("s.png");
    let base = ["shafts", "@courtyard", "--size", "32x20", "--shadow-size", "64", "-o"];
    let mut args = base.to_vec();
    args.push(png.to_str().unwrap());
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("framing the scene"), "{}", text(&o));
    let sigma: f64 = text(&o)
        .split("σt = ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no σt in {}", text(&o)));
    assert!(
        sigma > 0.0 && sigma < 0.75,
        "σt {sigma} for a scene larger than one unit"
    );
    args.extend(["--sigma-t", "0.2"]);
    let o = run(&args);
    assert!(o.status.success() && !text(&o).contains("σt = "), "{}", text(&o));
}

/// `--validation` means the same for every command: a validation message (injected here at
/// context creation) is printed and fails the run, through the one exit path in main.
#[test]
fn every_validated_command_fails_on_a_validation_message() {
    if skip_without_gpu() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let dag = built_teapot(dir.path());
    let city = dir.path().join("delft.vwcity");
    let o = run(&[
        "city",
        "prep",
        data("city/delft.json").to_str().unwrap(),
        "-o",
        city.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (d, c) = (dag.to_str().unwrap(), city.to_str().unwrap());
    let out = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (png, exr, json) = (out("o.png"), out("o.exr"), out("o.json"));
    let commands: Vec<Vec<&str>> = vec![
        vec!["render", d, "--size", "32x24", "-o", &png],
        vec![
            "render",
            d,
            "--shafts",
            "--shadow-size",
            "64",
            "--size",
            "32x24",
            "-o",
            &png,
        ],
        vec!["shafts", d, "--size", "32x24", "--shadow-size", "64", "-o", &png],
        vec!["views", d, "--views", "40", "-o", &exr],
        vec!["gi", d, "--size", "32x24", "--vpls", "32", "-o", &png],
        vec!["particles", d, "--size", "32x24", "--count", "8", "-o", &png],
        vec![
            "shafts",
            "@courtyard",
            "--size",
            "32x24",
            "--shadow-size",
            "64",
            "-o",
            &png,
        ],
        vec![
            "city", "render", c, "--eye", "30,90,70", "--target", "0,0,-10", "--size", "32x24", "-o", &png,
        ],
        vec!["bench", "views", d, "--counts", "16", "--repeat", "1", "--json", &json],
        vec!["bench", "city", c, "--size", "32x24", "--frames", "1", "--json", &json],
    ];
    for args in commands {
        let mut args = args.clone();
        args.push("--validation");
        let ok = run(&args);
        assert!(ok.status.success(), "{args:?} without a message: {}", text(&ok));
        let o = Command::new(env!("CARGO_BIN_EXE_vastworld"))
            .args(&args)
            .env("VASTWORLD_TEST_INJECT_VALIDATION_MESSAGE", "1")
            .output()
            .expect("run vastworld");
        let t = text(&o);
        assert!(!o.status.success(), "{args:?} passed with a validation message: {t}");
        assert!(
            t.contains("validation: [ERROR] VASTWORLD-injected") && t.contains("1 validation message(s)"),
            "{args:?}: {t}"
        );
    }
}

/// `render FILE.vwdag --shafts`: the ray-cast frame composed with light shafts in one
/// submission; shaft options without --shafts, --shafts with --cpu and a bad sun are refused
/// before anything is written.
#[test]
fn render_with_shafts_composes_one_frame_and_refuses_bad_input() {
    if skip_without_gpu() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let dag = built_teapot(dir.path());
    let d = dag.to_str().unwrap();
    let (plain, composed) = (dir.path().join("plain.png"), dir.path().join("composed.png"));
    let base = [
        "render",
        d,
        "--size",
        "40x30",
        "--light-dir",
        "0.4,0.8,-0.3",
        "--shadows",
    ];
    let with = |extra: &[&str], out: &Path| {
        let mut a = base.to_vec();
        a.extend_from_slice(extra);
        a.extend(["-o", out.to_str().unwrap()]);
        run(&a)
    };
    let o = with(&[], &plain);
    assert!(o.status.success(), "{}", text(&o));
    let shafts = [
        "--shafts",
        "--shadow-size",
        "64",
        "--sigma-t",
        "0.01",
        "--fill",
        "2",
        "--timings",
    ];
    let o = with(&shafts, &composed);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("with light shafts") && t.contains("dag raycast") && t.contains("composite"),
        "{t}"
    );
    let (p, c) = (
        image::open(&plain).unwrap().to_rgb8(),
        image::open(&composed).unwrap().to_rgb8(),
    );
    assert_eq!(p.dimensions(), (40, 30));
    let brighter = p
        .pixels()
        .zip(c.pixels())
        .filter(|(a, b)| b[0] as u32 + b[1] as u32 + b[2] as u32 > a[0] as u32 + a[1] as u32 + a[2] as u32 + 6)
        .count();
    assert!(
        brighter > 100,
        "the medium's in-scattering brightens {brighter} of 1200 pixels"
    );
    let before = std::fs::read(&composed).unwrap();
    for (extra, msg) in [
        (vec!["--fill", "2"], "--fill is a light-shaft option: add --shafts"),
        (vec!["--shafts", "--cpu"], "cannot be used with"),
        (vec!["--shafts", "--shadow-size", "4"], "--shadow-size 4"),
        (vec!["--shafts", "--holes", "1,20,0.5,0.3"], "holes octaves 20"),
    ] {
        let o = with(&extra, &composed);
        assert!(!o.status.success() && text(&o).contains(msg), "{extra:?}: {}", text(&o));
        assert_eq!(
            std::fs::read(&composed).unwrap(),
            before,
            "{extra:?} touched the output"
        );
    }
    // A sun that points nowhere (the base arguments already name a good one).
    let o = run(&[
        "render",
        d,
        "--shafts",
        "--light-dir",
        "0,0,0",
        "-o",
        composed.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("--light-dir 0,0,0"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read(&composed).unwrap(),
        before,
        "--light-dir 0,0,0 touched the output"
    );
}
