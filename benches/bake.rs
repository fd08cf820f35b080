//! Tree build and bake times for the paper's pairs (issue targets: bunny
//! tree and 2048 bake <= 50 ms, Sphere <= 100 ms each, on 2 cores).
//!
//! `cargo bench --bench bake`; the bunny needs `../shared/meshes` (or
//! `DISPBAKE_MESHES`), and is left out, saying so, when it is absent.

mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use dispbake::backend::cpu::{self, Candidates};
use dispbake::cull::Octree;
use dispbake::LowSetup;

fn bench(c: &mut Criterion) {
    for (name, pair) in common::pairs() {
        let mut g = c.benchmark_group(name);
        g.sample_size(20);
        g.bench_function("tree", |b| b.iter(|| Octree::build(&pair.high)));
        let tree = Octree::build(&pair.high);
        let d = pair.default_max_dist();
        for size in [512u32, 2048] {
            g.bench_function(format!("bake_{size}"), |b| {
                b.iter(|| {
                    let setup = LowSetup::new(&pair.low, size, size);
                    cpu::bake(
                        &pair.high,
                        &setup,
                        Candidates::Octree(&tree),
                        d,
                        false,
                        &|_| {},
                    )
                })
            });
            let setup = LowSetup::new(&pair.low, size, size);
            g.bench_function(format!("rebake_{size}"), |b| {
                b.iter(|| {
                    cpu::bake(
                        &pair.high,
                        &setup,
                        Candidates::Octree(&tree),
                        0.5 * d,
                        false,
                        &|_| {},
                    )
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
