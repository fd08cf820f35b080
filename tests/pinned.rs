//! The maps of the bunny and the Sphere on every backend, pinned by content
//! hashes ([`dispbake::TexelMap::fingerprint`]). A change that moves one
//! bit of one of them is a change of behaviour, and must say so here. The
//! GPU modes' pins are in the GPU tests (`tests/gpu/`), the shared constants
//! in `tests/common`.

mod common;

use std::sync::Arc;

use common::*;
use dispbake::{Backend, Baker, TreeKind};

#[test]
fn cpu_maps_are_pinned() {
    let pair = Arc::new(bunny_pair());
    let d = pair.default_max_dist();
    for kind in [TreeKind::Octree, TreeKind::Bvh, TreeKind::None] {
        let baker = Baker::new(Arc::clone(&pair), kind);
        for (size, want) in [(512, BUNNY_512), (2048, BUNNY_2048)] {
            let m = bake_with(&baker, Backend::Cpu, size, d, false).map;
            check_pin(&format!("bunny cpu {} {size}", kind.label()), &m, want);
        }
    }
    let sphere = Baker::new(sphere_pair(), TreeKind::Octree);
    let d = sphere.pair().default_max_dist();
    let m = bake_with(&sphere, Backend::Cpu, 1024, d, false).map;
    check_pin("sphere cpu octree 1024", &m, 0xefbf_1ca1_2393_d4ef);
    let m = bake_with(&sphere, Backend::Cpu, 256, d, false).map;
    check_pin("sphere cpu octree 256", &m, SPHERE_256);
}

#[test]
fn ray_maps_are_pinned() {
    for (name, pair, size, want) in [
        ("bunny", bunny_pair(), 512, 0xbc47_63d1_93e6_f038u64),
        ("sphere", sphere_pair(), 256, 0x2f5c_b2ec_fca1_c3c0),
    ] {
        let d = pair.default_max_dist();
        let baker = Baker::new(pair, TreeKind::None);
        let m = bake_with(&baker, Backend::RAY, size, d, false).map;
        check_pin(&format!("{name} ray {size}"), &m, want);
    }
}

#[test]
fn the_padded_image_is_pinned() {
    let baker = Baker::new(bunny_pair(), TreeKind::Octree);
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
