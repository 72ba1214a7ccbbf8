//! The GPU DAG ray caster against the CPU reference on lavapipe (validation on), for every
//! geometry encoding alone and combined, with plain and palette-compressed attributes.
//!
//! Metric: the hit (grid coordinates, level, attribute index) identical on ≥ 99.9 % of
//! pixels, colors within 2/255 on those pixels. A pixel may differ when its ray grazes a
//! voxel edge: the GPU compiler may contract the ray-direction arithmetic (fused
//! multiply-add), so the two rays can differ in the last bit and fall on either side.

use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::testing::gpu_test;
use vastworld::passes::dag_raycast::cpu::{agreement, reference};
use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag, TraceOptions};
use vastworld::voxel::{GridTransform, VoxSource};

fn monu1() -> vastworld::dag::Dag {
    let base = std::env::var("VASTWORLD_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let p = base.join("vox/monu1.vox");
    let scene = vastworld::scene::load(&p).unwrap_or_else(|e| panic!("test data {}: {e}", p.display()));
    let vastworld::scene::SceneData::Voxels(v) = scene.data else {
        panic!("not voxels")
    };
    let src = VoxSource::new(&v, None).unwrap();
    let l = vastworld::voxel::LeafSource::levels(&src);
    vastworld::dag::build::build(&src, GridTransform::identity(l), &Default::default()).unwrap()
}

#[test]
fn gpu_raycast_matches_cpu_for_every_encoding() {
    let dag = monu1();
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
                    let g = GpuDag::upload(ctx, &dag, o, layout)?;
                    let img = pass.render(ctx, &g, &cam, &opts)?;
                    let (same, worst) = agreement(&img, &cpu);
                    rows.push(format!(
                        "lod {lod} {name:<20} {layout:?}: {:.4}% identical, Δcolor {worst}",
                        same * 100.0
                    ));
                    assert!(same >= 0.999, "{}", rows.last().unwrap());
                    assert!(worst <= 2, "{}", rows.last().unwrap());
                }
            }
        }
        println!("{}", rows.join("\n"));
        Ok(())
    });
}
