//! The maps of the bunny and the Sphere on every backend, pinned by content
//! hashes ([`dispbake::TexelMap::fingerprint`]). A change that moves one
//! bit of one of them is a change of behaviour, and must say so here.

mod common;

use common::*;
use dispbake::backend::cpu::{self, Candidates};
use dispbake::backend::gpu::{self, Gpu, GpuMode, GpuPairs};
use dispbake::backend::ray::RayOracle;
use dispbake::cull::{Bvh, Octree};
use dispbake::{LowSetup, Mesh, Pair, TexelMap};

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
        assert_eq!(got, want, "{what}: fingerprint {got:#018x}, pinned {want:#018x}");
    }
}

#[test]
fn cpu_maps_are_pinned() {
    let pair = bunny();
    let d = pair.default_max_dist();
    let octree = Octree::build(&pair.high);
    let bvh = Bvh::build(&pair.high);
    for (size, pins) in [(512, [BUNNY_512; 3]), (2048, [BUNNY_2048; 3])] {
        let setup = LowSetup::new(&pair.low, size, size);
        for (c, name, want) in [
            (Candidates::Octree(&octree), "octree", pins[0]),
            (Candidates::Bvh(&bvh), "bvh", pins[1]),
            (Candidates::All, "none", pins[2]),
        ] {
            let m = cpu::bake(&pair.high, &setup, c, d, false, &|_| {});
            check(&format!("bunny cpu {name} {size}"), &m, want);
        }
    }
    let pair = sphere();
    let setup = LowSetup::new(&pair.low, 1024, 1024);
    let octree = Octree::build(&pair.high);
    let m = cpu::bake(
        &pair.high,
        &setup,
        Candidates::Octree(&octree),
        pair.default_max_dist(),
        false,
        &|_| {},
    );
    check("sphere cpu octree 1024", &m, 0xefbf_1ca1_2393_d4ef);
}

#[test]
fn ray_maps_are_pinned() {
    for (name, pair, size, want) in [
        ("bunny", bunny(), 512, 0x33b7_e3ef_1d64_96c3u64),
        ("sphere", sphere(), 256, 0x625e_1ba8_8ed0_b03d),
    ] {
        let setup = LowSetup::new(&pair.low, size, size);
        let oracle = RayOracle::build(&pair.high);
        let (m, _) = oracle.bake(&pair.high, &setup, pair.default_max_dist(), false);
        check(&format!("{name} ray {size}"), &m, want);
    }
}

#[test]
fn gpu_maps_are_pinned() {
    let gpu = Gpu::acquire().unwrap();
    for (name, pair, size, pins) in [
        ("bunny", bunny(), 512, [0xa130_ce67_167f_5880, BUNNY_512]),
        ("sphere", sphere(), 256, [0x95c0_e0a5_2fb5_d504, SPHERE_256]),
    ] {
        let setup = LowSetup::new(&pair.low, size, size);
        let octree = Octree::build(&pair.high);
        for (mode, want) in [(GpuMode::Portable, pins[0]), (GpuMode::Exact, pins[1])] {
            let g = gpu::bake(
                &gpu,
                mode,
                &pair.high,
                &setup,
                GpuPairs::Tree(&octree),
                pair.default_max_dist(),
                false,
            )
            .unwrap();
            check(&format!("{name} gpu {mode:?} {size}"), &g.map, want);
        }
    }
}

#[test]
fn the_padded_image_is_pinned() {
    let pair = bunny();
    let setup = LowSetup::new(&pair.low, 2048, 2048);
    let octree = Octree::build(&pair.high);
    let m = cpu::bake(
        &pair.high,
        &setup,
        Candidates::Octree(&octree),
        pair.default_max_dist(),
        false,
        &|_| {},
    );
    let mut h = dispbake::map::Fnv1a::default();
    for v in m.padded(16) {
        h.write(&v.to_bits().to_le_bytes());
    }
    eprintln!("PIN padded {:#018x}", h.0);
    if std::env::var_os("DISPBAKE_PRINT_PINS").is_none() {
        assert_eq!(h.0, 0xf265_d7fb_2bbb_acca, "padded bunny 2048: {:#018x}", h.0);
    }
}
