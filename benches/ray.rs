//! The ray-cast oracle's speed: rays per second over the owned texels of the
//! paper's pairs (issue target: 10 million rays per second on 2 cores). The
//! owner map is set up once, outside the timing; the oracle's BVH too.
//!
//! `cargo bench --bench ray`; criterion prints the throughput in elements
//! (rays) per second. The bunny needs `../shared/meshes` (or
//! `DISPBAKE_MESHES`), and is left out, saying so, when it is absent.

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dispbake::backend::ray::RayOracle;
use dispbake::LowSetup;

fn bench(c: &mut Criterion) {
    for (name, pair) in common::pairs() {
        let mut g = c.benchmark_group(format!("ray_{name}"));
        g.sample_size(10);
        let oracle = RayOracle::build(&pair.high);
        let d = pair.default_max_dist();
        for size in [256u32, 1024, 2048] {
            let setup = LowSetup::new(&pair.low, size, size);
            let (_, rays) = oracle.bake(&pair.high, &setup, d, false);
            g.throughput(Throughput::Elements(rays));
            g.bench_function(format!("{size}"), |b| {
                b.iter(|| oracle.bake(&pair.high, &setup, d, false))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
