//! CPU reference implementations of the self-test passes (criterion). GPU passes are timed
//! with timestamp queries by `vastworld selftest` instead.

use criterion::{Criterion, criterion_group, criterion_main};
use vastworld::mesh::Mesh;
use vastworld::passes::raster::rasterize;
use vastworld::passes::selftest::compact::{Predicate, compact_reference, test_values};
use vastworld::passes::selftest::run::{FAR, NEAR, selftest_camera};

fn bench(c: &mut Criterion) {
    let values = test_values(1 << 20, 1);
    let p = Predicate {
        modulus: 7,
        keep_below: 3,
    };
    c.bench_function("compact_reference 1M", |b| b.iter(|| compact_reference(&values, p)));
    let mesh = Mesh::demo();
    let cam = selftest_camera(256, 256);
    let vp = cam.view_proj(NEAR, FAR).unwrap();
    c.bench_function("rasterize demo mesh 256x256", |b| {
        b.iter(|| rasterize(&mesh, vp, 256, 256, 8))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
