//! Every test that needs a GPU adapter, in one binary on one shared device.
//!
//! The policy of well-kept GPU crates: on a machine with no adapter these
//! tests are reported as ignored in the runner's summary (this is a
//! `harness = false` binary on `libtest-mimic`, which can mark tests
//! ignored at run time), and `DISPBAKE_REQUIRE_GPU=1` (set by `.ci/run`)
//! turns a missing adapter into a failure of every one of them.

#[path = "../common/mod.rs"]
mod common;

mod bakes;
mod cli;
mod pins;

use std::sync::Arc;

use dispbake::Gpu;
use libtest_mimic::{Arguments, Failed, Trial};

/// A GPU test: what it checks, on the shared device.
type GpuTest = fn(&Arc<Gpu>);

const TESTS: &[(&str, GpuTest)] = &[
    (
        "exact_mode_matches_the_cpu_on_random_pairs",
        bakes::exact_mode_matches_the_cpu_on_random_pairs,
    ),
    (
        "exact_mode_snaps_ties_to_even",
        bakes::exact_mode_snaps_ties_to_even,
    ),
    (
        "portable_owner_of_low_triangles_far_outside_the_map",
        bakes::portable_owner_of_low_triangles_far_outside_the_map,
    ),
    (
        "saved_property_cases_still_hold",
        bakes::saved_property_cases_still_hold,
    ),
    ("gpu_exact_is_bit_for_bit", bakes::gpu_exact_is_bit_for_bit),
    (
        "gpu_portable_is_within_the_portable_bounds",
        bakes::gpu_portable_is_within_the_portable_bounds,
    ),
    (
        "bunny_on_the_gpu_within_the_bounds_of_each_mode",
        bakes::bunny_on_the_gpu_within_the_bounds_of_each_mode,
    ),
    (
        "bunny_gpu_with_tree_equals_gpu_without",
        bakes::bunny_gpu_with_tree_equals_gpu_without,
    ),
    (
        "gpu_with_either_tree_equals_gpu_without_on_random_pairs",
        bakes::gpu_with_either_tree_equals_gpu_without_on_random_pairs,
    ),
    (
        "the_sphere_is_baked_by_the_gpu_alone",
        bakes::the_sphere_is_baked_by_the_gpu_alone,
    ),
    ("gpu_maps_are_pinned", pins::gpu_maps_are_pinned),
    ("the_gpu_maps_pass_verify", pins::the_gpu_maps_pass_verify),
    (
        "gpu_fuzz_regressions_stay_within_the_gpu_bounds",
        pins::gpu_fuzz_regressions_stay_within_the_gpu_bounds,
    ),
    (
        "the_portable_shader_snaps_as_the_cpu",
        pins::the_portable_shader_snaps_as_the_cpu,
    ),
    (
        "compare_writes_figures_and_pictures_and_passes_within_bounds",
        cli::compare_writes_figures_and_pictures_and_passes_within_bounds,
    ),
    (
        "bake_on_the_gpu_reports_its_stages",
        cli::bake_on_the_gpu_reports_its_stages,
    ),
];

/// Runs property-test cases with a fixed seed, so that a failure
/// regenerates the same cases on the next run.
pub fn run_cases<S: proptest::strategy::Strategy>(cases: u32, strategy: S, test: impl Fn(S::Value))
where
    S::Value: std::fmt::Debug,
{
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    let config = Config {
        failure_persistence: None,
        ..Config::with_cases(cases)
    };
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(config, rng);
    if let Err(e) = runner.run(&strategy, |v| {
        test(v);
        Ok(())
    }) {
        panic!("{e}");
    }
}

fn main() {
    let args = Arguments::from_args();
    let gpu = Gpu::acquire().map(Arc::new);
    let required = std::env::var("DISPBAKE_REQUIRE_GPU").is_ok_and(|v| v == "1");
    match &gpu {
        Ok(g) => eprintln!("GPU: {}", g.describe()),
        Err(e) if required => eprintln!("no GPU adapter, and DISPBAKE_REQUIRE_GPU=1: {e}"),
        Err(e) => eprintln!("no GPU adapter: the GPU tests are ignored ({e})"),
    }
    let trials = TESTS
        .iter()
        .map(|&(name, test)| match &gpu {
            Ok(g) => {
                let g = Arc::clone(g);
                Trial::test(name, move || {
                    test(&g);
                    Ok(())
                })
            }
            Err(e) => {
                let why = format!("no GPU adapter: {e}");
                Trial::test(name, move || Err(Failed::from(why))).with_ignored_flag(!required)
            }
        })
        .collect();
    libtest_mimic::run(&args, trials).exit();
}
