//! The ray-cast oracle's speed: rays per second over the owned texels of the
//! paper's pairs (issue target: 10 million rays per second on 2 cores). The
//! owner map is set up once, outside the timing; the oracle's BVH too.
//!
//! `cargo bench --bench ray`; criterion prints the throughput in elements
//! (rays) per second. The bunny is read from `tests/data` (or
//! `DISPBAKE_MESHES`).

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dispbake::{Backend, BakeParams, Baker, TreeKind};

fn bench(c: &mut Criterion) {
    for (name, pair) in common::pairs() {
        let mut g = c.benchmark_group(format!("ray_{name}"));
        g.sample_size(10);
        let d = pair.default_max_dist();
        let baker = Baker::new(pair, TreeKind::None);
        for size in [256u32, 1024, 2048] {
            let params = BakeParams::new(size, size, d);
            // The first bake builds the oracle's BVH and the set-up.
            let rays = baker
                .bake_with(Backend::RAY, &params)
                .unwrap()
                .ray
                .unwrap()
                .rays;
            g.throughput(Throughput::Elements(rays));
            g.bench_function(format!("{size}"), |b| {
                b.iter(|| baker.bake_with(Backend::RAY, &params).unwrap())
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
