//! Arbitrary low meshes over a heightfield, baked on the CPU and the GPU
//! (one device for the whole run; lavapipe on a machine without a GPU):
//! bit for bit in the exact mode, within SPEC 9's portable bounds in the
//! portable one.
#![no_main]

use std::sync::{Arc, OnceLock};

use dispbake::Gpu;
use libfuzzer_sys::fuzz_target;

fn gpu() -> &'static Arc<Gpu> {
    static GPU: OnceLock<Arc<Gpu>> = OnceLock::new();
    GPU.get_or_init(|| {
        Arc::new(Gpu::acquire().expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)"))
    })
}

fuzz_target!(|data: &[u8]| {
    dispbake::fuzzing::tally(&dispbake::fuzzing::gpu_vs_cpu(gpu(), data));
});
