//! The GPU DAG ray caster against the CPU reference on lavapipe (validation on), for every
//! geometry encoding alone and combined, with plain and palette-compressed attributes.
//!
//! Metric: the hit (grid coordinates, level, attribute index) identical on ≥ 99.9 % of
//! pixels, colors within 2/255 on those pixels. A pixel may differ when its ray grazes a
//! voxel edge: the GPU compiler may contract the ray-direction arithmetic (fused
//! multiply-add), so the two rays can differ in the last bit and fall on either side.

mod common;

use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::testing::gpu_test;
use vastworld::passes::dag_raycast::raycast::{agreement, reference};
use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag, TraceOptions};

fn monument() -> vastworld::dag::Dag {
    common::vox_dag("monument.vox")
}

/// Pixels whose packed sRGB8 colors differ by at most 2/255 in every channel.
fn colors_within_2(a: &[u32], b: &[u32]) -> usize {
    a.iter()
        .zip(b)
        .filter(|(a, b)| {
            [0, 8, 16]
                .iter()
                .all(|s| ((**a >> s) as u8).abs_diff((**b >> s) as u8) <= 2)
        })
        .count()
}

#[test]
fn gpu_raycast_matches_cpu_for_every_encoding() {
    let dag = monument();
    gpu_test("gpu_raycast_matches_cpu_for_every_encoding", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let cam = Camera::look_at(
            Vec3::new(120.0, 100.0, 130.0),
            Vec3::new(40.0, 55.0, 40.0),
            Vec3::Y,
            50.0,
            96,
            80,
        )?;
        let mut rows = vec![];
        for lod in [0.0f32, 1.5] {
            let opts = TraceOptions {
                lod_pixels: lod,
                ..Default::default()
            };
            let cpu = reference(&dag, &cam, &opts);
            let hits = cpu.hits.iter().filter(|h| h.is_some()).count();
            assert!(hits > cpu.hits.len() / 4, "the scene must fill the view: {hits}");
            if lod > 0.0 {
                assert!(
                    cpu.hits.iter().flatten().any(|h| h.1 < dag.levels),
                    "LOD must stop above the leaves"
                );
            }
            for (name, o) in EncodeOptions::table_2_3_rows() {
                for layout in [AttrLayout::Plain, AttrLayout::Palette] {
                    let mut g = GpuDag::upload(ctx, &dag, o, layout)?;
                    assert!(g.reads_texels(), "a small DAG is read through texel views");
                    // Both read paths: texel views, and buffer references (the path of DAGs
                    // beyond maxTexelBufferElements).
                    for texels in [true, false] {
                        if !texels {
                            g.read_by_reference();
                        }
                        let img = pass.render(ctx, &g, &cam, &opts)?;
                        let (same, worst) = agreement(&img, &cpu);
                        rows.push(format!(
                            "lod {lod} {name:<20} {layout:?} texels {texels}: {:.4}% identical, Δcolor {worst}",
                            same * 100.0
                        ));
                        assert!(same >= 0.999, "{}", rows.last().unwrap());
                        assert!(worst <= 2, "{}", rows.last().unwrap());
                    }
                }
            }
        }
        println!("{}", rows.join("\n"));
        Ok(())
    });
}

/// Shadows, mirror reflections and color bleeding on the GPU vs the CPU: the same sample
/// sequence (hash twins), the same secondary-ray rules.
#[test]
fn gpu_effects_match_cpu() {
    use vastworld::dag::encode::EncodeOptions;
    use vastworld::scene::Material;
    let mut scene = vastworld::mesh::Mesh::demo().to_scene();
    scene.materials.push(Material {
        reflectance: 0.7,
        ..Default::default()
    });
    // The sphere (after the 144 ground cells of 2 triangles) reflects.
    for m in &mut scene.triangle_material[288..288 + 1600] {
        *m = 1;
    }
    let src = vastworld::voxel::MeshSource::new(&scene, 7).unwrap();
    let dag = vastworld::dag::build::build(&src, src.grid, &Default::default()).unwrap();
    assert!(!dag.attributes.reflectance.is_empty());
    let g = |v: Vec3| dag.grid.to_grid(v.as_dvec3()).as_vec3();
    let cam = Camera::look_at(
        g(Vec3::new(4.2, 3.4, 5.2)),
        g(Vec3::new(0.0, 0.5, 0.0)),
        Vec3::Y,
        45.0,
        80,
        80,
    )
    .unwrap();
    gpu_test("gpu_effects_match_cpu", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let gdag = GpuDag::upload(ctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?;
        // Each effect changes the image (the test would be empty otherwise).
        let mut previous = reference(&dag, &cam, &TraceOptions::default()).color;
        for (shadows, reflections, gi) in [(true, false, 0), (true, true, 0), (true, true, 4)] {
            let opts = TraceOptions {
                shadows,
                reflections,
                gi_samples: gi,
                ..Default::default()
            };
            let c = reference(&dag, &cam, &opts).color;
            let changed = c.iter().zip(&previous).filter(|(a, b)| a != b).count();
            assert!(
                changed > 50,
                "effect ({shadows}, {reflections}, {gi}) changed only {changed} pixels"
            );
            previous = c;
        }
        for (shadows, reflections, gi) in [(true, false, 0), (true, true, 0), (true, true, 4)] {
            let opts = TraceOptions {
                shadows,
                reflections,
                gi_samples: gi,
                ..Default::default()
            };
            let cpu = reference(&dag, &cam, &opts);
            let img = pass.render(ctx, &gdag, &cam, &opts)?;
            let (same, worst) = agreement(&img, &cpu);
            let close = colors_within_2(&img.color, &cpu.color) as f64 / img.color.len() as f64;
            println!(
                "shadows {shadows} reflections {reflections} gi {gi}: {:.3}% hits, {:.3}% colors ≤ 2/255, worst {worst}",
                same * 100.0,
                close * 100.0
            );
            assert!(same >= 0.999);
            assert!(close >= 0.99, "colors within 2/255 on only {:.3}%", close * 100.0);
        }
        Ok(())
    });
}

/// The colored-DAG baseline layout renders the same image (geometry and colors; it has no
/// attribute indices).
#[test]
fn gpu_cdag_matches_cpu() {
    let dag = monument();
    gpu_test("gpu_cdag_matches_cpu", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let cam = Camera::look_at(
            Vec3::new(120.0, 100.0, 130.0),
            Vec3::new(40.0, 55.0, 40.0),
            Vec3::Y,
            50.0,
            96,
            80,
        )?;
        for (lod, shadows) in [(0.0f32, false), (1.5, true)] {
            let opts = TraceOptions {
                lod_pixels: lod,
                shadows,
                ..Default::default()
            };
            let cpu = reference(&dag, &cam, &opts);
            let g = GpuDag::upload_cdag(ctx, &dag, 1 << 24)?;
            assert_eq!(g.kind, vastworld::passes::dag_raycast::GeometryKind::Cdag);
            let img = pass.render(ctx, &g, &cam, &opts)?;
            let n = img.hits.len();
            let mut same = 0;
            let mut worst = 0u8;
            for i in 0..n {
                let geo = |h: Option<vastworld::passes::dag_raycast::PixelHit>| h.map(|h| (h.0, h.1));
                if geo(img.hits[i]) == geo(cpu.hits[i]) {
                    same += 1;
                    for s in [0, 8, 16] {
                        worst = worst.max(((img.color[i] >> s) as u8).abs_diff((cpu.color[i] >> s) as u8));
                    }
                }
            }
            assert!(same as f64 / n as f64 >= 0.999, "{same} of {n}");
            assert!(worst <= 2, "color difference {worst}");
        }
        Ok(())
    });
}

/// The plain SVO layout: the identical hits, attribute indices included.
#[test]
fn gpu_svo_matches_cpu() {
    let dag = monument();
    gpu_test("gpu_svo_matches_cpu", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let cam = Camera::look_at(
            Vec3::new(120.0, 100.0, 130.0),
            Vec3::new(40.0, 55.0, 40.0),
            Vec3::Y,
            50.0,
            96,
            80,
        )?;
        let g = GpuDag::upload_svo(ctx, &dag, 1 << 24)?;
        for lod in [0.0f32, 1.5] {
            let opts = TraceOptions {
                lod_pixels: lod,
                shadows: true,
                ..Default::default()
            };
            let (same, worst) = agreement(&pass.render(ctx, &g, &cam, &opts)?, &reference(&dag, &cam, &opts));
            assert!(same >= 0.999 && worst <= 2, "{same} {worst}");
        }
        Ok(())
    });
}

/// A file's compressed sections uploaded as loaded render exactly what a fresh encoding
/// and compression of the decoded DAG renders.
#[test]
fn loaded_compressed_sections_upload_as_they_are() {
    use vastworld::dag::format::{FileEncoding, from_bytes_compressed, to_bytes_with};
    let dag = monument();
    let enc = FileEncoding {
        geometry: Some(EncodeOptions::all()),
        palette: true,
    };
    let (loaded, got, pre) = from_bytes_compressed(&to_bytes_with(&dag, enc).unwrap()).unwrap();
    assert_eq!(got, enc);
    assert!(pre.geometry.is_some() && pre.colors.is_some() && pre.normals.is_some());
    gpu_test("loaded_compressed_sections_upload_as_they_are", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let cam = Camera::look_at(
            Vec3::new(120.0, 100.0, 130.0),
            Vec3::new(40.0, 55.0, 40.0),
            Vec3::Y,
            50.0,
            64,
            48,
        )?;
        let opts = TraceOptions::default();
        let a = pass.render(
            ctx,
            &GpuDag::upload_with(ctx, &loaded, EncodeOptions::all(), AttrLayout::Palette, &pre)?,
            &cam,
            &opts,
        )?;
        let b = pass.render(
            ctx,
            &GpuDag::upload(ctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?,
            &cam,
            &opts,
        )?;
        assert_eq!(a.color, b.color);
        assert_eq!(a.hits, b.hits);
        Ok(())
    });
}

/// Color bleeding split over dispatches (lavapipe's loop limit: `LAVAPIPE_GI_CHUNK` samples
/// per dispatch) gives the same image bit for bit as one dispatch, with the CPU's hits; a
/// pixel that runs past lavapipe's 65,535 loop iterations is an error, not a cut-short image,
/// and the default split renders 4096 samples with the CPU's colors (within 2/255).
#[test]
fn color_bleeding_split_over_dispatches_is_the_same() {
    use vastworld::gpu::GpuError;
    let scene = vastworld::mesh::Mesh::demo().to_scene();
    let src = vastworld::voxel::MeshSource::new(&scene, 7).unwrap();
    let dag = vastworld::dag::build::build(&src, src.grid, &Default::default()).unwrap();
    let g = |v: Vec3| dag.grid.to_grid(v.as_dvec3()).as_vec3();
    let cam = |px| {
        Camera::look_at(
            g(Vec3::new(4.2, 3.4, 5.2)),
            g(Vec3::new(0.0, 0.5, 0.0)),
            Vec3::Y,
            45.0,
            px,
            px,
        )
    };
    gpu_test("color_bleeding_split_over_dispatches_is_the_same", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let gdag = GpuDag::upload(ctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?;
        let small = cam(24)?;
        let opts = TraceOptions {
            shadows: true,
            gi_samples: 40,
            ..Default::default()
        };
        let whole = pass.render_in_chunks(ctx, &gdag, &small, &opts, 40)?;
        for chunk in [16, 7] {
            let split = pass.render_in_chunks(ctx, &gdag, &small, &opts, chunk)?;
            assert!(
                split.color == whole.color,
                "{chunk} samples per dispatch changed the colors"
            );
            assert!(
                split.hits == whole.hits,
                "{chunk} samples per dispatch changed the hits"
            );
        }
        let cpu = reference(&dag, &small, &opts);
        let (same, _) = agreement(&whole, &cpu);
        assert!(same >= 0.999, "hits agree on {same}");

        // 4096 samples with shadows: 8193 rays per pixel, past 65,535 trips on lavapipe.
        let big = TraceOptions {
            shadows: true,
            gi_samples: 4096,
            ..Default::default()
        };
        let tiny = cam(16)?;
        let one = pass.render_in_chunks(ctx, &gdag, &tiny, &big, 4096);
        if ctx.info().has_loop_limit() {
            match one {
                Err(GpuError::LoopLimit { pass, .. }) => assert_eq!(pass, "dag raycast"),
                other => panic!(
                    "4096 samples in one dispatch: expected the loop limit, got {:?}",
                    other.map(|_| ())
                ),
            }
        } else {
            one?;
        }
        let img = pass.render(ctx, &gdag, &tiny, &big)?;
        let cpu = reference(&dag, &tiny, &big);
        let close = colors_within_2(&img.color, &cpu.color);
        assert!(
            close + 2 >= img.color.len(),
            "4096 samples: {close} of {} colors within 2/255",
            img.color.len()
        );
        Ok(())
    });
}

/// The teapot fixture (L = 7), small enough to render all 32 encodings and hundreds of
/// mutants at a few hundred pixels each.
fn teapot() -> vastworld::dag::Dag {
    common::vox_dag("teapot.vox")
}

fn teapot_camera(w: u32, h: u32) -> Camera {
    Camera::look_at(
        Vec3::new(140.0, 90.0, 120.0),
        Vec3::new(63.0, 30.0, 40.0),
        Vec3::Y,
        45.0,
        w,
        h,
    )
    .unwrap()
}

/// Every one of the 32 geometry encodings (not only Table 2.3's rows) on the GPU, palette
/// attributes, each against the CPU with the metric above.
#[test]
fn gpu_raycast_matches_cpu_for_all_32_encodings() {
    let dag = teapot();
    gpu_test("gpu_raycast_matches_cpu_for_all_32_encodings", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let cam = teapot_camera(48, 40);
        let opts = TraceOptions::default();
        let cpu = reference(&dag, &cam, &opts);
        assert!(
            cpu.hits.iter().filter(|h| h.is_some()).count() > 200,
            "the teapot fills the view"
        );
        for bits in 0..32 {
            let g = GpuDag::upload(ctx, &dag, EncodeOptions::from_bits(bits), AttrLayout::Palette)?;
            let (same, worst) = agreement(&pass.render(ctx, &g, &cam, &opts)?, &cpu);
            assert!(
                same >= 0.999 && worst <= 2,
                "encoding {bits}: {same} identical, Δcolor {worst}"
            );
        }
        Ok(())
    });
}

/// The GEOMETRY section of a file: header length, data length, header, data words.
fn geometry_section(header: &[u32], words: &[u32]) -> Vec<u8> {
    let mut s = Vec::with_capacity(8 + 4 * (header.len() + words.len()));
    s.extend((header.len() as u32).to_le_bytes());
    s.extend((words.len() as u32).to_le_bytes());
    s.extend(header.iter().chain(words).flat_map(|w| w.to_le_bytes()));
    s
}

/// The repro of the outside check: a plain encoding (option bits 0) whose root level stores
/// its offsets in 8 bytes, everything else (later levels' bases) moved to match.
fn root_with_8_byte_offsets(dag: &vastworld::dag::Dag) -> (Vec<u32>, Vec<u32>) {
    use vastworld::dag::encode::*;
    let e = encode(dag, EncodeOptions::plain()).unwrap();
    let (mut header, words) = (e.header.clone(), e.words.clone());
    let rec = |h: &[u32], d: usize| h[HEADER_WORDS + LEVEL_WORDS * d..][..LEVEL_WORDS].to_vec();
    let r0 = rec(&header, 0);
    assert_eq!((r0[F_MASK_BYTES], r0[F_OFFSET_BYTES], r0[F_POINTER_MODE]), (4, 4, 4));
    // Root: mask word, n offset words, n pointer words → mask, n offsets as (lo, 0), pointers.
    let old = &words[r0[F_DATA_BASE] as usize..][..r0[F_DATA_BYTES] as usize / 4];
    let n = old[0].count_ones() as usize;
    assert_eq!(old.len(), 1 + 2 * n, "one root node");
    let mut root = vec![old[0]];
    for i in 0..n {
        root.extend([old[1 + i], 0]);
    }
    root.extend(&old[1 + n..]);
    let grow = (root.len() - old.len()) as u32;
    let mut out = words[..r0[F_DATA_BASE] as usize].to_vec();
    out.extend(&root);
    out.extend(&words[(r0[F_DATA_BASE] + r0[F_DATA_BYTES] / 4) as usize..]);
    for d in 0..dag.levels as usize {
        let at = HEADER_WORDS + LEVEL_WORDS * d;
        if d == 0 {
            header[at + F_OFFSET_BYTES] = 8;
            header[at + F_DATA_BYTES] += 4 * grow;
            header[at + F_TABLE_BASE] += grow;
        } else {
            header[at + F_DATA_BASE] += grow;
            header[at + F_TABLE_BASE] += grow;
        }
    }
    header[3] = out.len() as u32;
    (header, out)
}

/// Files the loader accepts never mislead the GPU: a few hundred CRC-valid structural
/// mutants of small files (the outside check's 8-byte-offset repro, then random changes to
/// GEOMETRY header fields and data bytes under every encoding) are each rejected by the
/// loader, or ray cast on the GPU as the CPU casts the DAG the loader decoded.
#[test]
fn gpu_raycast_of_structural_mutants_is_rejected_or_identical() {
    use vastworld::dag::encode::{EncodeOptions, HEADER_WORDS, LEVEL_WORDS, encode};
    use vastworld::dag::format::{FileEncoding, from_bytes_compressed, to_bytes_with};
    const GEOMETRY: u32 = 7;
    let dag = teapot();
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    let plain = to_bytes_with(
        &dag,
        FileEncoding {
            geometry: Some(EncodeOptions::plain()),
            palette: false,
        },
    )
    .unwrap();
    let (h, w) = root_with_8_byte_offsets(&dag);
    files.push((
        "root offsets 8 B, option bits 0".into(),
        common::patch_section(&plain, GEOMETRY, |s| *s = geometry_section(&h, &w)),
    ));
    // The loader now refuses it, naming the level (the GPU would read 4-byte offsets).
    let Err(e) = from_bytes_compressed(&files[0].1) else {
        panic!("the repro must be refused")
    };
    assert!(e.contains("level 0 stores 8-byte offsets"), "{e}");
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move |n: u64| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng % n
    };
    for bits in 0..32u32 {
        let opts = EncodeOptions::from_bits(bits);
        let enc = FileEncoding {
            geometry: Some(opts),
            palette: bits % 2 == 0,
        };
        let base = to_bytes_with(&dag, enc).unwrap();
        let e = encode(&dag, opts).unwrap();
        for k in 0..10 {
            let (mut header, mut words) = (e.header.clone(), e.words.clone());
            let what = if k < 5 {
                // A level record's field: a small value, a neighbor of the true one, or 0.
                let d = next(dag.levels as u64) as usize;
                let f = next(LEVEL_WORDS as u64) as usize;
                let at = HEADER_WORDS + LEVEL_WORDS * d + f;
                let old = header[at];
                header[at] = match next(3) {
                    0 => next(9) as u32,
                    1 => old.wrapping_add(1 + next(4) as u32),
                    _ => old.wrapping_sub(1 + next(4) as u32),
                };
                format!("bits {bits}: level {d} field {f} {old} → {}", header[at])
            } else {
                // A data byte.
                let i = next(words.len() as u64) as usize;
                let b = next(4) * 8;
                words[i] ^= ((1 + next(255)) as u32) << b;
                format!("bits {bits}: word {i} byte {}", b / 8)
            };
            files.push((
                what,
                common::patch_section(&base, GEOMETRY, |s| *s = geometry_section(&header, &words)),
            ));
        }
    }
    gpu_test("gpu_raycast_of_structural_mutants_is_rejected_or_identical", |ctx| {
        let pass = DagRaycastPass::new(ctx)?;
        let cam = teapot_camera(32, 24);
        let opts = TraceOptions::default();
        let (mut rejected, mut rendered) = (0, 0);
        for (what, bytes) in &files {
            let Ok((loaded, enc, compressed)) = from_bytes_compressed(bytes) else {
                rejected += 1;
                continue;
            };
            let layout = if enc.palette {
                AttrLayout::Palette
            } else {
                AttrLayout::Plain
            };
            let g = match GpuDag::upload_with(ctx, &loaded, enc.geometry.unwrap(), layout, &compressed) {
                Ok(g) => g,
                Err(vastworld::gpu::GpuError::Invalid(_)) => {
                    rejected += 1;
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let cpu = reference(&loaded, &cam, &opts);
            let (same, worst) = agreement(&pass.render(ctx, &g, &cam, &opts)?, &cpu);
            assert!(
                same >= 0.99 && worst <= 2,
                "{what}: GPU and CPU agree on {same} of the pixels, Δcolor {worst}"
            );
            rendered += 1;
        }
        println!(
            "{} mutants: {rejected} rejected, {rendered} rendered as on the CPU",
            files.len()
        );
        assert!(rendered > 0 && rejected > 0, "the mutants must exercise both outcomes");
        Ok(())
    });
}
