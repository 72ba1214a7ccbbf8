//! Voxelization + DAG build of the procedural demo mesh (CPU). The scaling table on real
//! scenes is `vastworld bench build` (one process per configuration, with peak RSS).

use criterion::{Criterion, criterion_group, criterion_main};
use vastworld::dag::build::{BuildOptions, build};
use vastworld::mesh::Mesh;
use vastworld::voxel::MeshSource;

fn bench(c: &mut Criterion) {
    let scene = Mesh::demo().to_scene();
    let mut g = c.benchmark_group("voxelize+build demo mesh");
    g.sample_size(10);
    for levels in [7u32, 8, 9] {
        g.bench_function(format!("L={levels}"), |b| {
            b.iter(|| {
                let src = MeshSource::new(&scene, levels).unwrap();
                build(&src, src.grid, &BuildOptions::default()).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
