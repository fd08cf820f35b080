//! The maps of the bunny and the Sphere on every backend, pinned by content
//! hashes ([`dispbake::TexelMap::fingerprint`]). A change that moves one
//! bit of one of them is a change of behaviour, and must say so here.

mod common;

use std::sync::Arc;

use common::*;
use dispbake::{Backend, Baker, Gpu, GpuMode, Mesh, Pair, TexelMap, TreeKind};

/// The CPU's map of the bunny (69451 / 1698) at 512 and 2048, the same
/// with the octree, the BVH and no tree, and from the exact GPU mode.
const BUNNY_512: u64 = 0x6e38_e365_0753_876d;
const BUNNY_2048: u64 = 0x8393_cec8_2eb4_93f2;
/// The exact GPU mode's map of the Sphere at 256 (the CPU's bits).
const SPHERE_256: u64 = 0x2846_d5b8_dd74_16e2;

fn bunny() -> Pair {
    let dir = meshes_dir().expect("the test meshes");
    let high = Mesh::load(&dir.join("stanford-bunny.obj")).unwrap();
    let low = Mesh::load(&dir.join("bunny_low.obj")).unwrap();
    Pair::new(&high, &low).unwrap()
}

fn sphere() -> Pair {
    let (h, l) = dispbake::samples::sphere_pair();
    Pair::new(&h, &l).unwrap()
}

fn check(what: &str, map: &TexelMap, want: u64) {
    let got = map.fingerprint();
    eprintln!("PIN {what} {got:#018x}");
    if std::env::var_os("DISPBAKE_PRINT_PINS").is_none() {
        assert_eq!(
            got, want,
            "{what}: fingerprint {got:#018x}, pinned {want:#018x}"
        );
    }
}

#[test]
fn cpu_maps_are_pinned() {
    let pair = Arc::new(bunny());
    let d = pair.default_max_dist();
    for kind in [TreeKind::Octree, TreeKind::Bvh, TreeKind::None] {
        let baker = Baker::new(Arc::clone(&pair), kind);
        for (size, want) in [(512, BUNNY_512), (2048, BUNNY_2048)] {
            let m = bake_with(&baker, Backend::Cpu, size, d, false).map;
            check(&format!("bunny cpu {} {size}", kind.label()), &m, want);
        }
    }
    let sphere = Baker::new(sphere(), TreeKind::Octree);
    let d = sphere.pair().default_max_dist();
    let m = bake_with(&sphere, Backend::Cpu, 1024, d, false).map;
    check("sphere cpu octree 1024", &m, 0xefbf_1ca1_2393_d4ef);
    let m = bake_with(&sphere, Backend::Cpu, 256, d, false).map;
    check("sphere cpu octree 256", &m, SPHERE_256);
}

#[test]
fn ray_maps_are_pinned() {
    for (name, pair, size, want) in [
        ("bunny", bunny(), 512, 0x33b7_e3ef_1d64_96c3u64),
        ("sphere", sphere(), 256, 0x625e_1ba8_8ed0_b03d),
    ] {
        let d = pair.default_max_dist();
        let baker = Baker::new(pair, TreeKind::None);
        let m = bake_with(&baker, Backend::RAY, size, d, false).map;
        check(&format!("{name} ray {size}"), &m, want);
    }
}

#[test]
fn gpu_maps_are_pinned() {
    let gpu = Arc::new(Gpu::acquire().unwrap());
    for (name, pair, size, pins) in [
        ("bunny", bunny(), 512, [0xa130_ce67_167f_5880, BUNNY_512]),
        ("sphere", sphere(), 256, [0x95c0_e0a5_2fb5_d504, SPHERE_256]),
    ] {
        let d = pair.default_max_dist();
        let baker = Baker::new(pair, TreeKind::Octree);
        baker.use_gpu(Arc::clone(&gpu));
        for (mode, want) in [(GpuMode::Portable, pins[0]), (GpuMode::Exact, pins[1])] {
            let m = bake_with(&baker, Backend::Gpu(mode), size, d, false).map;
            check(&format!("{name} gpu {mode:?} {size}"), &m, want);
        }
    }
}

#[test]
fn the_padded_image_is_pinned() {
    let baker = Baker::new(bunny(), TreeKind::Octree);
    let d = baker.pair().default_max_dist();
    let m = bake_with(&baker, Backend::Cpu, 2048, d, false).map;
    let mut h = dispbake::Fnv1a::default();
    for v in m.padded(16) {
        h.write(&v.to_bits().to_le_bytes());
    }
    eprintln!("PIN padded {:#018x}", h.0);
    if std::env::var_os("DISPBAKE_PRINT_PINS").is_none() {
        assert_eq!(
            h.0, 0xf265_d7fb_2bbb_acca,
            "padded bunny 2048: {:#018x}",
            h.0
        );
    }
}
