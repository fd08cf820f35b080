//! Arbitrary low meshes over a heightfield, rasterized on the CPU and
//! ray-cast by the oracle: within SPEC 9's CPU/ray bounds.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    dispbake::fuzzing::tally(&dispbake::fuzzing::ray_vs_cpu(data));
});
