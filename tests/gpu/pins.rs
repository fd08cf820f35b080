//! The GPU modes' pinned maps, the GPU fuzz regressions, and the adapter's
//! self-test of the portable projection.

use std::sync::Arc;

use dispbake::{fuzzing, Backend, Baker, Gpu, GpuMode, TreeKind};

use crate::common::*;

pub fn gpu_maps_are_pinned(gpu: &Arc<Gpu>) {
    for (name, pair, size, pins) in [
        (
            "bunny",
            bunny_pair(),
            512,
            [0xa130_ce67_167f_5880, BUNNY_512],
        ),
        (
            "sphere",
            sphere_pair(),
            256,
            [0x95c0_e0a5_2fb5_d504, SPHERE_256],
        ),
    ] {
        let d = pair.default_max_dist();
        let baker = Baker::new(pair, TreeKind::Octree);
        baker.use_gpu(Arc::clone(gpu));
        for (mode, want) in [(GpuMode::Portable, pins[0]), (GpuMode::Exact, pins[1])] {
            let m = bake_with(&baker, Backend::Gpu(mode), size, d, false).map;
            check_pin(&format!("{name} gpu {mode:?} {size}"), &m, want);
        }
    }
}

pub fn gpu_fuzz_regressions_stay_within_the_gpu_bounds(gpu: &Arc<Gpu>) {
    assert!(replay("gpu_vs_cpu", |d| fuzzing::gpu_vs_cpu(gpu, d)) > 0);
}

pub fn the_portable_shader_snaps_as_the_cpu(gpu: &Arc<Gpu>) {
    let check = gpu.check_portable_projection().unwrap();
    assert!(check.coordinates > 10_000, "{check:?}");
}

/// The GPU backends' written maps pass `verify` with their profiles
/// (`exact` for `gpu-exact`, `rasterizer` for `gpu`), and a mutated copy
/// does not.
pub fn the_gpu_maps_pass_verify(gpu: &Arc<Gpu>) {
    use dispbake::{BakeParams, MapFile, Profile, VerifyOptions};
    let baker = Baker::new(bunny_pair(), TreeKind::Octree);
    baker.use_gpu(Arc::clone(gpu));
    let d = baker.pair().default_max_dist();
    for (mode, profile) in [
        (GpuMode::Exact, Profile::Exact),
        (GpuMode::Portable, Profile::Rasterizer),
    ] {
        let dir = temp_dir(&format!("gpu-verify-{mode:?}"));
        let b = baker
            .bake_with(Backend::Gpu(mode), &BakeParams::new(256, 256, d))
            .unwrap();
        write_outputs(&b.map, &dir);
        let file = MapFile::read(&dir.join("displacement.exr"), None, None).unwrap();
        let opts = VerifyOptions::new(profile, d);
        let v = baker.verify(&file, &opts).unwrap();
        assert!(v.within_bounds, "{mode:?}: {:?}", v.failures);
        let mut wrong = file.clone();
        wrong
            .values
            .iter_mut()
            .for_each(|x| *x += (2e-4 * d) as f32);
        let v = baker.verify(&wrong, &opts).unwrap();
        assert!(!v.within_bounds, "{mode:?}: a map moved by 2e-4 D passed");
    }
}
