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
