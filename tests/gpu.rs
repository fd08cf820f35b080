//! The GPU backend against the CPU reference (SPEC 9), on one shared device.

mod common;

use std::sync::OnceLock;

use common::*;
use dispbake::backend::cpu::{self, Candidates};
use dispbake::backend::gpu::{self, Gpu, GpuMode, GpuPairs};
use dispbake::cull::Octree;
use dispbake::{LowSetup, Pair};

/// The device every test shares; `None` (the test then says it was skipped)
/// only when `DISPBAKE_NO_GPU` says on purpose that there is none.
fn device() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    GPU.get_or_init(|| match Gpu::acquire() {
        Ok(g) => {
            eprintln!("GPU: {}", g.describe());
            Some(g)
        }
        Err(e) if std::env::var_os("DISPBAKE_NO_GPU").is_some() => {
            eprintln!("SKIPPED: no GPU and DISPBAKE_NO_GPU is set ({e})");
            None
        }
        Err(e) => panic!("{e} (set DISPBAKE_NO_GPU=1 to skip the GPU tests on purpose)"),
    })
    .as_ref()
}

#[test]
fn exact_mode_matches_the_cpu_on_random_pairs() {
    let Some(gpu) = device() else { return };
    for seed in 0..20 {
        let (high, low) = adversarial_pair(seed, 150);
        let pair = Pair::new(&high, &low).unwrap();
        let tree = Octree::build(&pair.high);
        for (size, cull) in [(32, false), (64, true)] {
            let setup = LowSetup::new(&pair.low, size, size);
            let c = cpu::bake(
                &pair.high,
                &setup,
                Candidates::Octree(&tree),
                0.3,
                cull,
                &|_| {},
            );
            let g = gpu::bake(
                gpu,
                GpuMode::Exact,
                &pair.high,
                &setup,
                GpuPairs::Tree(&tree),
                0.3,
                cull,
            )
            .unwrap();
            assert_eq!(g.overlap, setup.overlap, "seed {seed}");
            assert_same_bits(&c, &g.map, &format!("seed {seed} size {size}"));
        }
    }
}

use dispbake::compare::{compare, Bounds};
use dispbake::Mesh;
use proptest::prelude::*;

fn cpu_and_gpu(seed: u64, n_high: usize, size: u32, d: f64, cull: bool, mode: GpuMode) {
    let Some(gpu) = device() else { return };
    // The portable bounds hold for surfaces whose triangles meet at edges;
    // a soup of intersecting triangles has depth ties anywhere.
    let (high, low) = match mode {
        GpuMode::Exact => adversarial_pair(seed, n_high),
        GpuMode::Portable => heightfield_pair(seed, 2 + n_high as u32 / 8),
    };
    let pair = Pair::new(&high, &low).unwrap();
    let tree = Octree::build(&pair.high);
    let setup = LowSetup::new(&pair.low, size, size);
    let c = cpu::bake(
        &pair.high,
        &setup,
        Candidates::Octree(&tree),
        d,
        cull,
        &|_| {},
    );
    let g = gpu::bake(
        gpu,
        mode,
        &pair.high,
        &setup,
        GpuPairs::Tree(&tree),
        d,
        cull,
    )
    .unwrap();
    let bounds = if mode == GpuMode::Exact {
        Bounds::EXACT
    } else {
        Bounds::PORTABLE
    };
    let cmp = compare(&c, &g.map, &pair, &setup, bounds);
    assert!(
        cmp.within_bounds,
        "seed {seed} size {size} D {d} cull {cull} {mode:?}: {:?}",
        cmp.failures
    );
    if mode == GpuMode::Exact {
        assert_same_bits(&c, &g.map, "exact");
        assert_eq!(g.overlap, setup.overlap);
    }
}

#[test]
fn portable_owner_of_low_triangles_far_outside_the_map() {
    // Found by the property test below: low triangles with UVs at 1e7 were
    // clipped by the viewport in the portable owner pass.
    cpu_and_gpu(138905698708200699, 1, 53, 0.2, false, GpuMode::Portable);
    cpu_and_gpu(138939619513779620, 1, 53, 0.2, false, GpuMode::Portable);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]
    #[test]
    fn gpu_exact_is_bit_for_bit(seed in any::<u64>(), n_high in 1usize..250, size in prop_oneof![1u32..16, 16u32..96], d in 0.02f64..0.5, cull in any::<bool>()) {
        cpu_and_gpu(seed, n_high, size, d, cull, GpuMode::Exact);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    // D down to 1% of the unit-square scene: surfaces steep against D, where
    // one corner snapped a unit away from the CPU's breaks the bound.
    #[test]
    fn gpu_portable_is_within_the_portable_bounds(seed in any::<u64>(), n_high in 1usize..250, size in prop_oneof![Just(256u32), 16u32..128], d in 0.01f64..0.5, cull in any::<bool>()) {
        cpu_and_gpu(seed, n_high, size, d, cull, GpuMode::Portable);
    }
}

fn bunny() -> Option<Pair> {
    let dir = meshes_dir()?;
    let high = Mesh::load(&dir.join("stanford-bunny.obj"))
        .unwrap()
        .split_in_two();
    let low = Mesh::load(&dir.join("bunny_low.obj")).unwrap();
    Some(Pair::new(&high, &low).unwrap())
}

#[test]
fn bunny_on_the_gpu_within_the_bounds_of_each_mode() {
    let Some(gpu) = device() else { return };
    let Some(pair) = bunny() else { return };
    let tree = Octree::build(&pair.high);
    let d = pair.default_max_dist();
    for size in [256, 1024] {
        let setup = LowSetup::new(&pair.low, size, size);
        let c = cpu::bake(
            &pair.high,
            &setup,
            Candidates::Octree(&tree),
            d,
            false,
            &|_| {},
        );
        for (mode, bounds) in [
            (GpuMode::Exact, Bounds::EXACT),
            (GpuMode::Portable, Bounds::PORTABLE),
        ] {
            let g = gpu::bake(
                gpu,
                mode,
                &pair.high,
                &setup,
                GpuPairs::Tree(&tree),
                d,
                false,
            )
            .unwrap();
            let cmp = compare(&c, &g.map, &pair, &setup, bounds);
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

#[test]
fn bunny_gpu_with_tree_equals_gpu_without() {
    let Some(gpu) = device() else { return };
    let Some(pair) = bunny() else { return };
    let tree = Octree::build(&pair.high);
    let d = pair.default_max_dist();
    for (size, mode) in [
        (256, GpuMode::Exact),
        (1024, GpuMode::Exact),
        (256, GpuMode::Portable),
    ] {
        let setup = LowSetup::new(&pair.low, size, size);
        let t = gpu::bake(
            gpu,
            mode,
            &pair.high,
            &setup,
            GpuPairs::Tree(&tree),
            d,
            false,
        )
        .unwrap();
        let start = std::time::Instant::now();
        let a = gpu::bake(gpu, mode, &pair.high, &setup, GpuPairs::All, d, false).unwrap();
        eprintln!(
            "no tree {size} {mode:?}: {} pairs in {} batches, {:.0} ms",
            a.timings.pairs,
            a.timings.batches,
            start.elapsed().as_secs_f64() * 1e3
        );
        assert_same_bits(
            &t.map,
            &a.map,
            &format!("GPU {mode:?} tree vs no tree at {size}"),
        );
    }
}

#[test]
fn gpu_with_either_tree_equals_gpu_without_on_random_pairs() {
    let Some(gpu) = device() else { return };
    for seed in 0..8 {
        for mode in [GpuMode::Exact, GpuMode::Portable] {
            let (high, low) = heightfield_pair(seed, 12);
            let pair = Pair::new(&high, &low).unwrap();
            let tree = Octree::build(&pair.high);
            let setup = LowSetup::new(&pair.low, 96, 96);
            let t = gpu::bake(
                gpu,
                mode,
                &pair.high,
                &setup,
                GpuPairs::Tree(&tree),
                0.2,
                seed % 2 == 0,
            )
            .unwrap();
            let a = gpu::bake(
                gpu,
                mode,
                &pair.high,
                &setup,
                GpuPairs::All,
                0.2,
                seed % 2 == 0,
            )
            .unwrap();
            let bvh = dispbake::cull::Bvh::build(&pair.high);
            let b = gpu::bake(
                gpu,
                mode,
                &pair.high,
                &setup,
                GpuPairs::Bvh(&bvh),
                0.2,
                seed % 2 == 0,
            )
            .unwrap();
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
