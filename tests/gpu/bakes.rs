//! The GPU backend against the CPU reference (SPEC 9).

use std::sync::Arc;

use dispbake::{compare, Backend, Baker, Bounds, Gpu, GpuMode, Mesh, Pair, TreeKind};
use proptest::prelude::*;

use crate::common::*;
use crate::run_cases;

/// A baker of `pair` with `kind` on the shared device.
fn baker(g: &Arc<Gpu>, pair: Pair, kind: TreeKind) -> Baker {
    let b = Baker::new(pair, kind);
    b.use_gpu(Arc::clone(g));
    b
}

/// The backend of a GPU mode.
fn gpu(mode: GpuMode) -> Backend {
    Backend::Gpu(mode)
}

pub fn exact_mode_matches_the_cpu_on_random_pairs(g: &Arc<Gpu>) {
    for seed in 0..20 {
        let (high, low) = adversarial_pair(seed, 150);
        let b = baker(g, Pair::new(&high, &low).unwrap(), TreeKind::Octree);
        for (size, cull) in [(32, false), (64, true)] {
            let c = bake_with(&b, Backend::Cpu, size, 0.3, cull);
            let g = bake_with(&b, Backend::GPU_EXACT, size, 0.3, cull);
            assert_eq!(g.counts.overlap, c.counts.overlap, "seed {seed}");
            assert_same_bits(&c.map, &g.map, &format!("seed {seed} size {size}"));
        }
    }
}

fn cpu_and_gpu(
    g: &Arc<Gpu>,
    seed: u64,
    n_high: usize,
    size: u32,
    d: f64,
    cull: bool,
    mode: GpuMode,
) {
    // The portable bounds hold for surfaces whose triangles meet at edges;
    // a soup of intersecting triangles has depth ties anywhere.
    let (high, low) = match mode {
        GpuMode::Exact => adversarial_pair(seed, n_high),
        GpuMode::Portable => heightfield_pair(seed, 2 + n_high as u32 / 8),
    };
    let b = baker(g, Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let c = bake_with(&b, Backend::Cpu, size, d, cull);
    let g = bake_with(&b, gpu(mode), size, d, cull);
    let bounds = Bounds::between(Backend::Cpu, gpu(mode));
    let setup = b.low_setup(size, size);
    let cmp = compare(&c.map, &g.map, b.pair(), &setup, bounds);
    assert!(
        cmp.within_bounds,
        "seed {seed} size {size} D {d} cull {cull} {mode:?}: {:?}",
        cmp.failures
    );
    if mode == GpuMode::Exact {
        assert_same_bits(&c.map, &g.map, "exact");
        assert_eq!(g.counts.overlap, setup.overlap);
    }
}

pub fn portable_owner_of_low_triangles_far_outside_the_map(g: &Arc<Gpu>) {
    // Found by the property test below: low triangles with UVs at 1e7 were
    // clipped by the viewport in the portable owner pass.
    cpu_and_gpu(g, 138905698708200699, 1, 53, 0.2, false, GpuMode::Portable);
    cpu_and_gpu(g, 138939619513779620, 1, 53, 0.2, false, GpuMode::Portable);
}

pub fn gpu_exact_is_bit_for_bit(g: &Arc<Gpu>) {
    let strategy = (
        any::<u64>(),
        1usize..250,
        prop_oneof![1u32..16, 16u32..96],
        0.02f64..0.5,
        any::<bool>(),
    );
    run_cases(40, strategy, |(seed, n_high, size, d, cull)| {
        cpu_and_gpu(g, seed, n_high, size, d, cull, GpuMode::Exact)
    });
}

/// D down to 1% of the unit-square scene: surfaces steep against D, where
/// one corner snapped a unit away from the CPU's breaks the bound.
pub fn gpu_portable_is_within_the_portable_bounds(g: &Arc<Gpu>) {
    let strategy = (
        any::<u64>(),
        1usize..250,
        prop_oneof![Just(256u32), 16u32..128],
        0.01f64..0.5,
        any::<bool>(),
    );
    run_cases(64, strategy, |(seed, n_high, size, d, cull)| {
        cpu_and_gpu(g, seed, n_high, size, d, cull, GpuMode::Portable)
    });
}

fn bunny() -> Pair {
    let dir = meshes_dir();
    let high = Mesh::load(&dir.join("stanford-bunny.obj"))
        .unwrap()
        .split_in_two();
    let low = Mesh::load(&dir.join("bunny_low.obj")).unwrap();
    Pair::new(&high, &low).unwrap()
}

pub fn bunny_on_the_gpu_within_the_bounds_of_each_mode(g: &Arc<Gpu>) {
    let pair = bunny();
    let d = pair.default_max_dist();
    let b = baker(g, pair, TreeKind::Octree);
    for size in [256, 1024] {
        let c = bake_with(&b, Backend::Cpu, size, d, false);
        for mode in [GpuMode::Exact, GpuMode::Portable] {
            let g = bake_with(&b, gpu(mode), size, d, false);
            let bounds = Bounds::between(Backend::Cpu, gpu(mode));
            let cmp = compare(&c.map, &g.map, b.pair(), &b.low_setup(size, size), bounds);
            eprintln!(
                "bunny {size} {mode:?}: owner {}/{} winner {}/{} p99.9 {:.3e} D max {:.3e} D",
                cmp.owner_agree,
                cmp.owned,
                cmp.winner_agree,
                cmp.hit_both,
                cmp.p999_diff / d,
                cmp.max_diff / d
            );
            assert!(
                cmp.within_bounds,
                "bunny {size} {mode:?}: {:?}",
                cmp.failures
            );
        }
    }
}

pub fn bunny_gpu_with_tree_equals_gpu_without(g: &Arc<Gpu>) {
    let pair = bunny();
    let d = pair.default_max_dist();
    let b = baker(g, pair, TreeKind::Octree);
    for (size, mode) in [
        (256, GpuMode::Exact),
        (1024, GpuMode::Exact),
        (256, GpuMode::Portable),
    ] {
        let t = bake_with(&b, gpu(mode), size, d, false);
        let mut p = params(size, d, false);
        p.use_tree = false;
        let start = std::time::Instant::now();
        let a = b.bake_with(gpu(mode), &p).unwrap();
        let timings = a.gpu.as_ref().unwrap().timings_ms;
        eprintln!(
            "no tree {size} {mode:?}: {} pairs in {} batches, {:.0} ms",
            timings.pairs,
            timings.batches,
            start.elapsed().as_secs_f64() * 1e3
        );
        assert_same_bits(
            &t.map,
            &a.map,
            &format!("GPU {mode:?} tree vs no tree at {size}"),
        );
    }
}

pub fn gpu_with_either_tree_equals_gpu_without_on_random_pairs(g: &Arc<Gpu>) {
    for seed in 0..8 {
        for mode in [GpuMode::Exact, GpuMode::Portable] {
            let (high, low) = heightfield_pair(seed, 12);
            let pair = Pair::new(&high, &low).unwrap();
            let octree = baker(g, pair.clone(), TreeKind::Octree);
            let bvh = baker(g, pair, TreeKind::Bvh);
            let cull = seed % 2 == 0;
            let t = bake_with(&octree, gpu(mode), 96, 0.2, cull);
            let mut p = params(96, 0.2, cull);
            p.use_tree = false;
            let a = octree.bake_with(gpu(mode), &p).unwrap();
            let b = bake_with(&bvh, gpu(mode), 96, 0.2, cull);
            assert!(t.map.winner.iter().any(|&w| w != dispbake::NONE));
            assert_same_bits(
                &t.map,
                &a.map,
                &format!("seed {seed} {mode:?}: tree vs no tree"),
            );
            assert_same_bits(
                &t.map,
                &b.map,
                &format!("seed {seed} {mode:?}: octree vs BVH"),
            );
        }
    }
}
