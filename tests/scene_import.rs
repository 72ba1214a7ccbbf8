//! Scene importers on the repository's fixtures (tests/data and the generated .vox scenes),
//! on the benchmarks' data set (`#[ignore]`d, `$VASTWORLD_DATA`) and on small generated
//! files, valid and hostile.

mod common;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use common::vox_fixtures::chunk;
use glam::{Vec2, Vec3, Vec4};
use vastworld::scene::{self, AlphaMode, Scene, SceneData, SceneError, TriangleScene, VoxelScene};

fn triangles(s: &Scene) -> &TriangleScene {
    match &s.data {
        SceneData::Triangles(t) => t,
        SceneData::Voxels(_) => panic!("expected triangles"),
    }
}

fn voxels(s: &Scene) -> &VoxelScene {
    match &s.data {
        SceneData::Voxels(v) => v,
        SceneData::Triangles(_) => panic!("expected voxels"),
    }
}

fn linear(c: u8) -> f32 {
    vastworld::image_io::srgb_to_linear(c as f32 / 255.0)
}

/// An independent minimal reader of single-level .vox files: models and palette.
struct RawVox {
    models: Vec<([u32; 3], Vec<[u8; 4]>)>,
    palette: [[u8; 4]; 256],
    has_scene_graph: bool,
}

fn raw_vox(bytes: &[u8]) -> RawVox {
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
    assert_eq!(&bytes[0..4], b"VOX ");
    assert_eq!(&bytes[8..12], b"MAIN");
    let mut pos = 20 + u32_at(12) as usize;
    let (mut models, mut palette, mut size, mut graph) = (Vec::new(), None, [0; 3], false);
    while pos < bytes.len() {
        let (id, n, m) = (&bytes[pos..pos + 4], u32_at(pos + 4) as usize, u32_at(pos + 8) as usize);
        let c = &bytes[pos + 12..pos + 12 + n];
        match id {
            b"SIZE" => size = [0, 4, 8].map(|o| u32::from_le_bytes(c[o..o + 4].try_into().unwrap())),
            b"XYZI" => {
                let k = u32::from_le_bytes(c[0..4].try_into().unwrap()) as usize;
                models.push((
                    size,
                    c[4..4 + 4 * k]
                        .chunks_exact(4)
                        .map(|v| [v[0], v[1], v[2], v[3]])
                        .collect(),
                ));
            }
            b"RGBA" => {
                let mut p = [[0u8; 4]; 256];
                for (e, px) in p.iter_mut().zip(c.chunks_exact(4)) {
                    e.copy_from_slice(px);
                }
                palette = Some(p);
            }
            b"nTRN" | b"nGRP" | b"nSHP" => graph = true,
            _ => {}
        }
        pos += 12 + n + m;
    }
    RawVox {
        models,
        palette: palette.unwrap_or_else(scene::vox::default_palette),
        has_scene_graph: graph,
    }
}

#[test]
fn vox_fixture_files() {
    let dir = common::vox_fixtures::dir();
    check_vox_files(common::vox_fixtures::NAMES.iter().map(|n| dir.join(n)).collect());
}

/// The 8 real .vox scenes of the benchmarks' data set.
#[test]
#[ignore = "reads the benchmarks' data set: VASTWORLD_DATA=… cargo test --test scene_import -- --ignored"]
fn vox_data_set_files() {
    let dir = common::bench_data("vox");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "vox"))
        .collect();
    names.sort();
    assert_eq!(names.len(), 8, "expected the 8 .vox files in {}", dir.display());
    check_vox_files(names);
}

fn check_vox_files(names: Vec<PathBuf>) {
    for path in names {
        let s = scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let v = voxels(&s);
        let raw = raw_vox(&std::fs::read(&path).unwrap());
        let xyzi_sum: usize = raw.models.iter().map(|(_, m)| m.len()).sum();
        let distinct: HashSet<[u32; 3]> = v.voxels.iter().map(|(p, _)| *p).collect();
        println!(
            "{}: {} models, XYZI sum {xyzi_sum}, distinct voxels {}, size {:?}, warnings {:?}",
            path.file_name().unwrap().to_string_lossy(),
            raw.models.len(),
            distinct.len(),
            v.size,
            s.warnings
        );
        assert_eq!(
            v.voxels.len(),
            distinct.len(),
            "{}: duplicate positions",
            path.display()
        );
        // None of the data files has overlapping voxels, so every XYZI entry is one voxel.
        assert_eq!(distinct.len(), xyzi_sum, "{}", path.display());
        for axis in 0..3 {
            assert!(v.voxels.iter().all(|(p, _)| p[axis] < v.size[axis]));
            assert_eq!(v.voxels.iter().map(|(p, _)| p[axis]).min(), Some(0), "min corner at 0");
            assert_eq!(v.voxels.iter().map(|(p, _)| p[axis]).max(), Some(v.size[axis] - 1));
        }
        // Every file here is one model without a scene graph: check each voxel exactly,
        // (x, y, z) Z-up → (x − min x, z − min z, max y − y), color = palette[index − 1].
        assert!(raw.models.len() == 1 && !raw.has_scene_graph);
        let model = &raw.models[0].1;
        let lo = [0, 1, 2].map(|a| model.iter().map(|v| v[a] as u32).min().unwrap());
        let hi_y = model.iter().map(|v| v[1] as u32).max().unwrap();
        let got: HashMap<[u32; 3], Vec3> = v.voxels.iter().copied().collect();
        for m in model {
            let g = [m[0] as u32 - lo[0], m[2] as u32 - lo[2], hi_y - m[1] as u32];
            let p = raw.palette[m[3] as usize - 1];
            let want = Vec3::new(linear(p[0]), linear(p[1]), linear(p[2]));
            assert_eq!(got.get(&g), Some(&want), "{}: voxel {m:?}", path.display());
        }
    }
}

#[test]
fn tree_gltf_leaf_cutoff() {
    let s = scene::load(&common::data("mesh/tree/scene.gltf")).unwrap();
    let t = triangles(&s);
    assert_eq!(t.triangles.len(), 778);
    let leaf = t
        .materials
        .iter()
        .find(|m| m.name == "Leav_material")
        .expect("leaf material");
    assert_eq!(leaf.alpha, AlphaMode::Cutoff(0.5));
    let tex = &t.textures[leaf.texture.expect("leaf texture")];
    let clear = tex.texels.iter().filter(|c| c.w < 0.5).count() as f64 / tex.texels.len() as f64;
    println!(
        "tree: leaf texture {}×{}, {:.0}% below alpha 0.5",
        tex.width,
        tex.height,
        clear * 100.0
    );
    assert!(
        (0.5..0.9).contains(&clear),
        "the leaf texture should be mostly transparent: {clear}"
    );
    let trunk = t.materials.iter().find(|m| m.name == "tree_material").unwrap();
    assert_eq!(trunk.alpha, AlphaMode::Opaque);
    assert!(trunk.texture.is_some(), "JPEG trunk texture decodes");
    assert!(t.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
}

/// The jungle (13 MB of textures) stays in the benchmarks' data set.
#[test]
#[ignore = "reads the benchmarks' data set: VASTWORLD_DATA=… cargo test --test scene_import -- --ignored"]
fn jungle_gltf_textures() {
    let s = scene::load(&common::bench_data("mesh/jungle/scene.gltf")).unwrap();
    let t = triangles(&s);
    println!(
        "jungle: {} triangles, {} textures, warnings {:?}",
        t.triangles.len(),
        t.textures.len(),
        s.warnings
    );
    assert!((18_000..19_000).contains(&t.triangles.len()));
    assert_eq!(t.textures.len(), 16, "one per base-color texture (JPEG and PNG)");
    assert!(t.textures.iter().all(|x| x.width == 1024 && x.height == 1024));
    assert_eq!(t.materials.len(), 16);
    let rays = t.materials.iter().find(|m| m.name == "Material_25").unwrap();
    assert_eq!(rays.alpha, AlphaMode::Cutoff(0.5));
    let (lo, hi) = t.bounds().unwrap();
    assert!(lo.is_finite() && hi.is_finite() && (hi - lo).min_element() > 0.0);
    assert!(t.uvs.iter().any(|uv| *uv != Vec2::ZERO));
}

#[test]
fn sponza_gltf_computed_normals() {
    let s = scene::load(&common::data("mesh/Sponza_LowPoly.gltf")).unwrap();
    let t = triangles(&s);
    println!(
        "sponza: {} triangles, {} vertices",
        t.triangles.len(),
        t.positions.len()
    );
    assert!((62_000..64_000).contains(&t.triangles.len()));
    assert_eq!(t.materials.len(), 1, "no materials in the file → the default one");
    assert!(t.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
    // Computed normals vary (not all the +Y fallback).
    let up = t.normals.iter().filter(|n| (**n - Vec3::Y).length() < 1e-6).count();
    assert!(up < t.normals.len() / 2, "{up} of {} normals are +Y", t.normals.len());
    // The node scale 0.008 is applied.
    let (lo, hi) = t.bounds().unwrap();
    assert!((hi - lo).max_element() < 100.0, "{lo} {hi}");
}

// ---------------------------------------------------------------------------------------
// Generated files.

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn vox_file(children: &[Vec<u8>]) -> Vec<u8> {
    let mut v = b"VOX ".to_vec();
    v.extend(200u32.to_le_bytes());
    v.extend(chunk(b"MAIN", &[], &children.concat()));
    v
}

fn size_chunk(s: [u32; 3]) -> Vec<u8> {
    chunk(
        b"SIZE",
        &s.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<_>>(),
        &[],
    )
}

fn xyzi_chunk(v: &[[u8; 4]]) -> Vec<u8> {
    let mut c = (v.len() as u32).to_le_bytes().to_vec();
    c.extend(v.iter().flatten());
    chunk(b"XYZI", &c, &[])
}

/// nTRN with an empty attribute dictionary and one frame (`_t` only when given).
fn ntrn(id: i32, child: i32, t: Option<&str>) -> Vec<u8> {
    let mut c = id.to_le_bytes().to_vec();
    c.extend(0u32.to_le_bytes());
    c.extend(child.to_le_bytes());
    c.extend((-1i32).to_le_bytes());
    c.extend(0i32.to_le_bytes());
    c.extend(1u32.to_le_bytes());
    match t {
        Some(t) => {
            c.extend(1u32.to_le_bytes());
            for s in ["_t", t] {
                c.extend((s.len() as u32).to_le_bytes());
                c.extend(s.as_bytes());
            }
        }
        None => c.extend(0u32.to_le_bytes()),
    }
    chunk(b"nTRN", &c, &[])
}

fn ngrp(id: i32, children: &[i32]) -> Vec<u8> {
    let mut c = id.to_le_bytes().to_vec();
    c.extend(0u32.to_le_bytes());
    c.extend((children.len() as u32).to_le_bytes());
    c.extend(children.iter().flat_map(|v| v.to_le_bytes()));
    chunk(b"nGRP", &c, &[])
}

fn nshp(id: i32, model: i32) -> Vec<u8> {
    let mut c = id.to_le_bytes().to_vec();
    c.extend(0u32.to_le_bytes());
    c.extend(1u32.to_le_bytes());
    c.extend(model.to_le_bytes());
    c.extend(0u32.to_le_bytes());
    chunk(b"nSHP", &c, &[])
}

fn load_err(path: &Path) -> String {
    match scene::load(path) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("{} imported, expected an error", path.display()),
    }
}

#[test]
fn vox_scene_graph_and_hostile_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two 2×2×2 models side by side through the graph: T0 → G1 → {T2 → S3, T4 (+2 x) → S5}.
    let good = vox_file(&[
        size_chunk([2, 2, 2]),
        xyzi_chunk(&[[0, 0, 0, 1], [1, 1, 1, 1]]),
        ntrn(0, 1, None),
        ngrp(1, &[2, 4]),
        ntrn(2, 3, None),
        nshp(3, 0),
        ntrn(4, 5, Some("2 0 0")),
        nshp(5, 0),
    ]);
    let s = scene::load(&write(d, "good.vox", &good)).unwrap();
    let v = voxels(&s);
    assert_eq!(v.size, [4, 2, 2]);
    let mut p: Vec<_> = v.voxels.iter().map(|(p, _)| *p).collect();
    p.sort();
    // World (x, y, z) (pivot 1): (−1,−1,−1), (0,0,0), (1,−1,−1), (2,0,0) → grid (x+1, z+1, 0−y).
    assert_eq!(p, vec![[0, 0, 1], [1, 1, 0], [2, 0, 1], [3, 1, 0]]);

    for cut in 0..good.len() {
        assert!(scene::load(&write(d, "cut.vox", &good[..cut])).is_err(), "cut at {cut}");
        // And with MAIN's size patched to the cut, so the inner chunks are what is cut.
        if cut >= 20 {
            let mut t = good[..cut].to_vec();
            t[16..20].copy_from_slice(&((cut - 20) as u32).to_le_bytes());
            let _ = scene::load(&write(d, "cut.vox", &t));
        }
    }
    let mut wrong = good.clone();
    wrong[0..4].copy_from_slice(b"VOXL");
    assert!(load_err(&write(d, "magic.vox", &wrong)).contains("magic"));

    let mut absurd = 0xFFFF_FFF0u32.to_le_bytes().to_vec();
    absurd.extend([0, 0, 0, 1]);
    let e = load_err(&write(
        d,
        "absurd.vox",
        vox_file(&[size_chunk([2, 2, 2]), chunk(b"XYZI", &absurd, &[])]),
    ));
    assert!(e.contains("XYZI") && e.contains("4294967280"), "{e}");

    let mut past = vox_file(&[size_chunk([2, 2, 2]), xyzi_chunk(&[[0, 0, 0, 1]])]);
    let at = past.len() - 20;
    past[at + 4..at + 8].copy_from_slice(&1000u32.to_le_bytes());
    let e = load_err(&write(d, "past.vox", &past));
    assert!(e.contains("XYZI") && e.contains("1000"), "{e}");

    let model = [size_chunk([1, 1, 1]), xyzi_chunk(&[[0, 0, 0, 1]])];
    let cycle = vox_file(&[&model[..], &[ntrn(0, 1, None), ngrp(1, &[2]), ntrn(2, 1, None)]].concat());
    assert!(load_err(&write(d, "cycle.vox", &cycle)).contains("cycle"));
    let e = load_err(&write(
        d,
        "empty.vox",
        vox_file(&[size_chunk([4, 4, 4]), xyzi_chunk(&[])]),
    ));
    assert!(e.contains("empty"), "{e}");
}

fn b64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            s.push(if k <= c.len() {
                A[(n >> (18 - 6 * k) & 63) as usize] as char
            } else {
                '='
            });
        }
    }
    s
}

/// A triangle with float RGBA vertex colors and UVs under a translated, scaled node.
fn tiny_gltf(position_accessor: usize) -> String {
    let mut data: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        .iter()
        .flat_map(|f| f.to_le_bytes())
        .collect();
    data.extend(
        [1.0f32, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.25]
            .iter()
            .flat_map(|f| f.to_le_bytes()),
    );
    data.extend([0.0f32, 0.0, 1.0, 0.0, 0.0, 1.0].iter().flat_map(|f| f.to_le_bytes()));
    format!(
        r#"{{"asset": {{"version": "2.0"}},
            "buffers": [{{"byteLength": {}, "uri": "data:application/gltf-buffer;base64,{}"}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}}, {{"buffer": 0, "byteOffset": 36, "byteLength": 48}},
                            {{"buffer": 0, "byteOffset": 84, "byteLength": 24}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}},
                          {{"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC4"}},
                          {{"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC2"}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": {position_accessor}, "COLOR_0": 1, "TEXCOORD_0": 2}}}}]}}],
            "nodes": [{{"translation": [0, 5, 0], "children": [1]}}, {{"scale": [3, 3, 3], "mesh": 0}}],
            "scenes": [{{"nodes": [0]}}], "scene": 0}}"#,
        data.len(),
        b64(&data)
    )
}

#[test]
fn gltf_generated_and_malformed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = scene::load(&write(d, "tiny.gltf", tiny_gltf(0))).unwrap();
    let t = triangles(&s);
    assert_eq!(
        t.positions,
        vec![
            Vec3::new(0.0, 5.0, 0.0),
            Vec3::new(3.0, 5.0, 0.0),
            Vec3::new(0.0, 5.0, 3.0)
        ]
    );
    // Counter-clockwise seen from below: (x, z) winding gives a −Y face normal.
    assert!(
        t.normals.iter().all(|n| (*n + Vec3::Y).length() < 1e-6),
        "{:?}",
        t.normals
    );
    assert_eq!(t.colors[1], Vec4::new(0.0, 1.0, 0.0, 0.5));
    assert_eq!(t.uvs[1], Vec2::new(1.0, 0.0));

    assert!(load_err(&write(d, "bad.gltf", "{\"asset\": ")).contains("JSON"));
    let e = load_err(&write(d, "range.gltf", tiny_gltf(42)));
    assert!(e.contains("accessor 42"), "{e}");
    let e = load_err(&write(
        d,
        "nobuf.gltf",
        r#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 4, "uri": "nothere.bin"}]}"#,
    ));
    assert!(e.contains("nothere.bin"), "{e}");
    assert!(matches!(
        scene::load(&write(d, "x.dae", "")),
        Err(SceneError::UnknownFormat { .. })
    ));
}

#[test]
fn obj_generated_and_malformed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = scene::load(&write(
        d,
        "t.obj",
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nvt 0 0.25\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    ))
    .unwrap();
    let t = triangles(&s);
    assert_eq!(
        t.uvs,
        vec![Vec2::new(0.0, 0.75), Vec2::new(1.0, 1.0), Vec2::new(0.0, 0.0)]
    );
    assert!(t.normals.iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
    assert_eq!(t.colors[1], Vec4::new(0.0, 1.0, 0.0, 1.0));

    let e = load_err(&write(d, "nan.obj", "v 0 0 0\nv 0 NaN 0\nv 0 1 0\nf 1 2 3\n"));
    assert!(e.contains("vertex 1"), "{e}");
    let e = load_err(&write(d, "range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 30\n"));
    assert!(e.contains("line 4") && e.contains("30"), "{e}");
    let s = scene::load(&write(
        d,
        "nomtl.obj",
        "mtllib nope.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    ))
    .unwrap();
    assert!(s.warnings.iter().any(|w| w.contains("nope.mtl")), "{:?}", s.warnings);
    assert!(matches!(
        scene::load(&write(d, "empty.obj", "")),
        Err(SceneError::Empty { .. })
    ));
}

/// A triangle whose one buffer (36 bytes of positions) is the file `uri`.
fn gltf_with_buffer_uri(uri: &str) -> String {
    format!(
        r#"{{"asset": {{"version": "2.0"}},
            "buffers": [{{"byteLength": 36, "uri": "{uri}"}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
            "nodes": [{{"mesh": 0}}], "scenes": [{{"nodes": [0]}}], "scene": 0}}"#
    )
}

/// glTF buffer URIs read at most byteLength bytes of a regular file inside the asset's
/// directory tree; devices, absolute paths and `..` are refused (external files only with
/// `LoadOptions::allow_external_uris`), and so are OBJ material libraries outside the tree.
#[test]
fn referenced_files_stay_inside_the_asset_and_are_read_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let (asset, outside) = (dir.path().join("asset"), dir.path().join("outside"));
    std::fs::create_dir_all(asset.join("sub")).unwrap();
    std::fs::create_dir_all(&outside).unwrap();
    let tri: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        .iter()
        .flat_map(|f| f.to_le_bytes())
        .collect();
    // A buffer file far longer than byteLength: only 36 bytes are used.
    let mut long = tri.clone();
    long.resize(1 << 20, 7);
    write(&asset.join("sub"), "tri.bin", &long);
    write(&outside, "tri.bin", &tri);
    let inside = write(&asset, "in.gltf", gltf_with_buffer_uri("sub/tri.bin"));
    assert_eq!(triangles(&scene::load(&inside).unwrap()).positions.len(), 3);

    let external = scene::LoadOptions {
        allow_external_uris: true,
    };
    let up = write(&asset, "up.gltf", gltf_with_buffer_uri("../outside/tri.bin"));
    let e = load_err(&up);
    assert!(
        e.contains("lies outside the asset's directory") && e.contains("--allow-external-uris"),
        "{e}"
    );
    assert!(scene::load_with(&up, external).is_ok());
    let abs = outside.join("tri.bin");
    let abs = write(&asset, "abs.gltf", gltf_with_buffer_uri(abs.to_str().unwrap()));
    assert!(load_err(&abs).contains("lies outside"), "{}", load_err(&abs));
    // A symbolic link inside the tree that leaves it is outside too.
    std::os::unix::fs::symlink(outside.join("tri.bin"), asset.join("link.bin")).unwrap();
    let link = write(&asset, "link.gltf", gltf_with_buffer_uri("link.bin"));
    assert!(load_err(&link).contains("lies outside"), "{}", load_err(&link));
    assert!(scene::load_with(&link, external).is_ok());
    // Devices and directories are not files, even when external files are allowed.
    for (name, uri) in [("zero.gltf", "/dev/zero"), ("dir.gltf", "sub")] {
        let p = write(&asset, name, gltf_with_buffer_uri(uri));
        let e = scene::load_with(&p, external).unwrap_err().to_string();
        assert!(e.contains("is not a regular file"), "{uri}: {e}");
    }
    // OBJ: a material library outside the tree is refused (a warning; default material).
    write(&outside, "m.mtl", "newmtl red\nKd 1 0 0\n");
    let obj = write(
        &asset,
        "m.obj",
        "mtllib ../outside/m.mtl\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    );
    let s = scene::load(&obj).unwrap();
    assert!(
        s.warnings.iter().any(|w| w.contains("lies outside")),
        "{:?}",
        s.warnings
    );
    let s = scene::load_with(&obj, external).unwrap();
    assert!(
        !s.warnings.iter().any(|w| w.contains("lies outside")),
        "{:?}",
        s.warnings
    );
}
