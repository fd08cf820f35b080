//! The stages of the whole process beyond the raster, on the bunny pair
//! (69451 / 1698, `tests/data`) at 2048: reading the OBJ files, padding
//! (16 rings, the default), and each encoder of the default outputs.
//!
//! `cargo bench --bench stages`.

use std::path::PathBuf;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use dispbake::{BakeParams, Baker, ExrCompression, Mesh, Pair, TreeKind};

/// The command line's allocator, so that the stages meet memory as there.
#[global_allocator]
static ALLOC: dispbake::HugePageAlloc = dispbake::HugePageAlloc;

fn bench(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let (high, low) = (dir.join("stanford-bunny.obj"), dir.join("bunny_low.obj"));
    let mut g = c.benchmark_group("stages_bunny");
    g.sample_size(20);
    g.bench_function("load_high", |b| b.iter(|| Mesh::load(&high).unwrap()));
    g.bench_function("load_pair", |b| b.iter(|| Pair::load(&high, &low).unwrap()));
    let pair = Pair::load(&high, &low).unwrap();
    let d = pair.default_max_dist();
    let baker = Baker::new(Arc::new(pair), TreeKind::Octree);
    let map = baker.bake(&BakeParams::new(2048, 2048, d)).unwrap().map;
    g.bench_function("padding_16_2048", |b| b.iter(|| map.padded(16)));
    let padded = map.padded(16);
    for compression in [
        ExrCompression::Rle,
        ExrCompression::None,
        ExrCompression::Zip,
    ] {
        g.bench_function(format!("exr_{compression:?}_2048").to_lowercase(), |b| {
            b.iter(|| dispbake::encode_exr_with(2048, 2048, &padded, compression).unwrap())
        });
    }
    let png: Vec<u16> = padded
        .iter()
        .map(|&v| dispbake::png16_value(v, map.max_dist))
        .collect();
    g.bench_function("png16_2048", |b| {
        b.iter(|| dispbake::encode_png16(2048, 2048, &png).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
