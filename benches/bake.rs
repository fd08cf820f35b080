//! Tree build and bake times for the paper's pairs (issue targets: bunny
//! tree and 2048 bake <= 50 ms, Sphere <= 100 ms each, on 2 cores).
//!
//! `cargo bench --bench bake`; the bunny is read from `tests/data` (or
//! `DISPBAKE_MESHES`).

mod common;

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use dispbake::{BakeParams, Baker, Tree, TreeKind};

/// The command line's allocator, so that bakes meet memory as there.
#[global_allocator]
static ALLOC: dispbake::HugePageAlloc = dispbake::HugePageAlloc;

fn bench(c: &mut Criterion) {
    for (name, pair) in common::pairs() {
        let mut g = c.benchmark_group(name);
        g.sample_size(20);
        g.bench_function("tree", |b| {
            b.iter(|| Tree::build(&pair.high, TreeKind::Octree))
        });
        let d = pair.default_max_dist();
        let baker = Baker::new(Arc::new(pair), TreeKind::Octree);
        for size in [512u32, 2048] {
            let params = BakeParams::new(size, size, d);
            // Each bake writes into the map of the bake before, as the
            // table's cells do (`Baker::recycle`).
            g.bench_function(format!("bake_{size}"), |b| {
                b.iter(|| {
                    baker.forget_setup();
                    baker.recycle(baker.bake(&params).unwrap().map);
                })
            });
            let params = BakeParams::new(size, size, 0.5 * d);
            drop(baker.low_setup(size, size));
            g.bench_function(format!("rebake_{size}"), |b| {
                b.iter(|| baker.recycle(baker.bake(&params).unwrap().map))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
