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

/// The least share of the owner texels and of the pairs that the GPU
/// itself must compute over a property run (the rest is the CPU fallback
/// for low triangles and pairs beyond the viewport).
const GPU_LEAST: f64 = 0.5;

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

/// A grid of high triangles whose projected corners all lie on ties of the
/// snapping grid (`k + 1/2` units of 1/256 texel, `k` odd and even), over a
/// square low mesh that maps world `x, y` to the texels exactly.
fn tie_grid(seed: u64, n: u32, size: u32) -> (Mesh, Mesh) {
    let mut rng = dispbake::samples::Rng::new(seed);
    let units = 256.0 * size as f64;
    let at = |i: u32, rng: &mut dispbake::samples::Rng| {
        let k =
            (units * (i as f64 / n as f64 * 1.1 - 0.05)).floor() + rng.range(-40.0, 40.0).floor();
        ((k + 0.5) / units) as f32
    };
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (at(i, &mut rng), at(j, &mut rng));
            positions.push([x, y, rng.range(0.0, 0.2) as f32]);
        }
    }
    let id = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (p, q, r, s) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            triangles.extend([[p, s, r], [p, r, q]]);
        }
    }
    let high = Mesh {
        source: "tie grid".into(),
        positions,
        uvs: None,
        triangles,
        uvs_missing: None,
    };
    let low = Mesh {
        source: "unit square".into(),
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
        ],
        uvs: Some(vec![[0.0, 1.0], [1.0, 1.0], [0.0, 0.0], [1.0, 0.0]]),
        triangles: vec![[0, 2, 1], [1, 2, 3]],
        uvs_missing: None,
    };
    (high, low)
}

/// The exact mode snaps a corner on a tie as the CPU does, to even (a fuzz
/// find: llvmpipe's `f64` `round` breaks ties toward zero).
pub fn exact_mode_snaps_ties_to_even(g: &Arc<Gpu>) {
    let size = 128;
    let (high, low) = tie_grid(5, 24, size);
    let b = baker(g, Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    // Every projected corner is a tie, half of them on odd units.
    let setup = b.low_setup(size, size);
    let lp = setup.projection(0).unwrap();
    let (mut ties, mut odd) = (0, 0);
    for t in &b.pair().high.tris {
        for c in t {
            let (x, y, _) = lp.project(*c);
            for v in [x * 256.0, y * 256.0] {
                ties += (v.fract().abs() == 0.5) as u32;
                odd += (v.fract().abs() == 0.5 && v.floor().rem_euclid(2.0) == 1.0) as u32;
            }
        }
    }
    let corners = 6 * b.pair().high.tris.len() as u32;
    assert_eq!(ties, corners, "every coordinate a tie");
    assert!(
        odd > corners / 4 && odd < 3 * corners / 4,
        "{odd} odd of {corners}"
    );
    let c = bake_with(&b, Backend::Cpu, size, 0.3, false);
    assert!(c.counts.hit > c.counts.owned / 2, "{:?}", c.counts);
    let gb = bake_with(&b, Backend::GPU_EXACT, size, 0.3, false);
    assert_same_bits(&c.map, &gb.map, "ties");
}

/// Bakes one random pair on the CPU and the GPU and checks the bounds of
/// `mode`; returns `(owned texels, owner texels from the CPU fallback,
/// pairs, pairs from the CPU fallback)`, so that a run can say how much of
/// its comparisons the GPU itself computed.
fn cpu_and_gpu(
    g: &Arc<Gpu>,
    seed: u64,
    n_high: usize,
    size: u32,
    d: f64,
    cull: bool,
    mode: GpuMode,
) -> [u64; 4] {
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
    if mode == GpuMode::Exact {
        assert_same_bits(&c.map, &g.map, "exact");
        assert_eq!(g.counts.overlap, setup.overlap);
    }
    if cmp.hit_both == 0 {
        // Nothing hit by both: they must miss the same texels, and the
        // comparator must say there was nothing to compare.
        assert_eq!(
            cmp.hit_agree, cmp.owned,
            "seed {seed}: one hits, one misses"
        );
        assert!(!cmp.within_bounds, "an empty comparison passed");
    } else {
        assert!(
            cmp.within_bounds,
            "seed {seed} size {size} D {d} cull {cull} {mode:?}: {:?}",
            cmp.failures
        );
    }
    let t = g.gpu.as_ref().unwrap().timings_ms;
    [
        g.counts.owned,
        t.fallback_owner_texels,
        t.pairs,
        t.fallback_pairs,
    ]
}

/// Sums of [`cpu_and_gpu`]'s counts over a run.
#[derive(Default)]
struct Shares(std::sync::Mutex<[u64; 4]>);

impl Shares {
    fn add(&self, c: [u64; 4]) {
        let mut s = self.0.lock().unwrap();
        for (sum, v) in s.iter_mut().zip(c) {
            *sum += v;
        }
    }

    /// Fails unless the GPU computed at least `least` of the owner texels
    /// and of the pairs over the run.
    fn check(&self, what: &str, least: f64) {
        let [owned, fb_owned, pairs, fb_pairs] = *self.0.lock().unwrap();
        let owners = 1.0 - fb_owned as f64 / owned.max(1) as f64;
        let pair_share = 1.0 - fb_pairs as f64 / pairs.max(1) as f64;
        eprintln!(
            "{what}: the GPU computed {:.2}% of {owned} owner texels and {:.2}% of {pairs} pairs",
            100.0 * owners,
            100.0 * pair_share
        );
        assert!(owned > 0 && pairs > 0, "{what}: nothing compared");
        assert!(
            owners >= least && pair_share >= least,
            "{what}: the GPU computed too little of the comparison itself"
        );
    }
}

pub fn portable_owner_of_low_triangles_far_outside_the_map(g: &Arc<Gpu>) {
    // Found by the property test below: low triangles with UVs at 1e7 were
    // clipped by the viewport in the portable owner pass.
    // Their owner texels come from the CPU; the depths from the GPU.
    for seed in [138905698708200699, 138939619513779620] {
        let [owned, fb_owned, pairs, fb_pairs] =
            cpu_and_gpu(g, seed, 1, 53, 0.2, false, GpuMode::Portable);
        assert!(fb_owned > 0 && fb_owned < owned, "{fb_owned} of {owned}");
        assert!(fb_pairs < pairs);
    }
}

/// Cases the property tests once shrank failures to (saved explicitly, so
/// that a change of their strategies cannot lose them), in both modes.
pub fn saved_property_cases_still_hold(g: &Arc<Gpu>) {
    for (seed, n_high, size, d) in [
        (10508131126335442824, 17, 256, 0.02),
        (489011401068213324, 192, 256, 0.02),
        (692878330152131817, 1, 256, 0.1),
        (4034249686673285753, 1, 256, 0.3836168701538596),
    ] {
        for mode in [GpuMode::Exact, GpuMode::Portable] {
            cpu_and_gpu(g, seed, n_high, size, d, false, mode);
        }
    }
}

pub fn gpu_exact_is_bit_for_bit(g: &Arc<Gpu>) {
    let strategy = (
        any::<u64>(),
        1usize..250,
        prop_oneof![1u32..16, 16u32..96],
        0.02f64..0.5,
        any::<bool>(),
    );
    let shares = Shares::default();
    run_cases(40, strategy, |(seed, n_high, size, d, cull)| {
        shares.add(cpu_and_gpu(g, seed, n_high, size, d, cull, GpuMode::Exact))
    });
    shares.check("exact", GPU_LEAST);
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
    let shares = Shares::default();
    run_cases(64, strategy, |(seed, n_high, size, d, cull)| {
        shares.add(cpu_and_gpu(
            g,
            seed,
            n_high,
            size,
            d,
            cull,
            GpuMode::Portable,
        ))
    });
    shares.check("portable", GPU_LEAST);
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
            assert_all_by_gpu(&g, &format!("bunny {size} {mode:?}"));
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

/// On the bunny (the paper's 138902 high triangles) onto every eighth of
/// its low triangles, spread over the map: without the tree that is 29
/// million pairs, 5 to 12 s a bake on lavapipe (all 1698 took four
/// minutes for the three bakes).
pub fn bunny_gpu_with_tree_equals_gpu_without(g: &Arc<Gpu>) {
    let mut pair = bunny();
    pair.low = pair.low.into_iter().step_by(8).collect();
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

/// Asserts that the GPU computed all of a bake: no pair and no owner
/// texel from the CPU fallback.
fn assert_all_by_gpu(b: &dispbake::Bake, what: &str) {
    let t = b.gpu.as_ref().expect("a GPU bake").timings_ms;
    assert_eq!(
        (t.fallback_pairs, t.fallback_owner_texels),
        (0, 0),
        "{what}"
    );
    assert!(t.pairs > 0, "{what}: no pair drawn");
}

pub fn the_sphere_is_baked_by_the_gpu_alone(g: &Arc<Gpu>) {
    let pair = sphere_pair();
    let d = pair.default_max_dist();
    let b = baker(g, pair, TreeKind::Octree);
    for size in [256, 1024] {
        for mode in [GpuMode::Exact, GpuMode::Portable] {
            let bake = bake_with(&b, gpu(mode), size, d, false);
            assert_all_by_gpu(&bake, &format!("sphere {size} {mode:?}"));
        }
    }
}
