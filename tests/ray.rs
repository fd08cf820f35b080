//! The ray-cast oracle against the rasterizer (SPEC 9, CPU raster vs ray)
//! and against an analytic sphere.

mod common;

use common::*;
use dispbake::{compare, Backend, Baker, Bounds, Pair, RayWalk, TreeKind};
use proptest::prelude::*;

fn cpu_and_ray(seed: u64, n: u32, size: u32, d: f64, cull: bool) -> dispbake::Comparison {
    let (high, low) = heightfield_pair(seed, n);
    let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let c = bake_with(&baker, Backend::Cpu, size, d, cull).map;
    let r = bake_with(&baker, Backend::RAY, size, d, cull).map;
    let setup = baker.low_setup(size, size);
    let cmp = compare(&c, &r, baker.pair(), &setup, Bounds::RAY);
    if cmp.hit_both == 0 {
        // A surface beyond D everywhere: nothing to compare but that both
        // miss it everywhere (the comparator says so, and fails).
        assert_eq!(
            cmp.hit_agree, cmp.owned,
            "seed {seed}: one hits, one misses"
        );
        assert!(c
            .winner
            .iter()
            .chain(&r.winner)
            .all(|&w| w == dispbake::NONE));
        assert!(!cmp.within_bounds, "an empty comparison passed");
        return cmp;
    }
    assert!(
        cmp.within_bounds,
        "seed {seed} n {n} size {size} D {d} cull {cull}: {:?}",
        cmp.failures
    );
    cmp
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    // Surfaces (heightfields under random low triangles), from 8 to 1800
    // triangles, steep against D or not.
    #[test]
    fn cpu_and_ray_agree_within_the_bounds(seed in any::<u64>(), n in 2u32..30, size in prop_oneof![Just(256u32), 64u32..200], d in 0.02f64..0.5, cull in any::<bool>()) {
        let _ = cpu_and_ray(seed, n, size, d, cull);
    }
}

#[test]
fn the_random_surfaces_are_hit() {
    let hit: u64 = (0..8)
        .map(|s| cpu_and_ray(s, 20, 128, 0.2, false).hit_both)
        .sum();
    assert!(hit > 20_000, "{hit}");
}

#[test]
fn the_oracle_on_the_sphere_over_the_icosahedron_is_the_icosphere() {
    // Every ray from a face of the icosahedron along its normal meets the
    // icosphere at the first face it crosses; compare its distance with the
    // exact intersection with the unit sphere. The icosphere lies inside
    // the sphere by at most 1 minus the smallest distance of a triangle's
    // plane from the centre (its sagitta, ~6e-5 at level 6), seen along the
    // face normal at most 37.4 degrees off the sphere's.
    let (high, low) = dispbake::samples::icosahedron_pair(6);
    let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::None);
    let pair = baker.pair();
    let d = 0.25;
    let bake = bake_with(&baker, Backend::RAY, 256, d, false);
    let map = bake.map;
    assert!(bake.ray.unwrap().rays > 10_000);
    let setup = baker.low_setup(256, 256);
    let sagitta = pair
        .high
        .tris
        .iter()
        .map(|t| {
            let n = dispbake::area_vector(t).normalize();
            1.0 - n.dot(glam::Vec3::from(t[0]).as_dvec3())
        })
        .fold(0.0f64, f64::max);
    let bound = sagitta / 37.38f64.to_radians().cos() + 1e-7;
    let mut worst = 0.0f64;
    for t in 0..map.winner.len() {
        let Some(disp) = map.displacement(t) else {
            continue;
        };
        let lp = setup.projection(map.owner[t] as usize).unwrap();
        let (x, y) = ((t % 256) as f64 + 0.5, (t / 256) as f64 + 0.5);
        let s = lp.s;
        let area = (s[1] - s[0]).perp_dot(s[2] - s[0]);
        let c = glam::DVec2::new(x, y);
        let b1 = (c - s[0]).perp_dot(s[2] - s[0]) / area;
        let b2 = (s[1] - s[0]).perp_dot(c - s[0]) / area;
        let p = lp.corners[0]
            + b1 * (lp.corners[1] - lp.corners[0])
            + b2 * (lp.corners[2] - lp.corners[0]);
        // p + t N on the unit sphere: t^2 + 2 (p.N) t + |p|^2 - 1 = 0.
        let (pn, pp) = (p.dot(lp.n), p.length_squared());
        let exact = -pn + (pn * pn - pp + 1.0).sqrt();
        worst = worst.max((disp - exact).abs());
    }
    assert!(worst <= bound, "worst {worst} above {bound}");
    assert!(worst > 0.0, "the icosphere is not the sphere");
}

#[test]
fn binned_oracle_equals_the_traversal() {
    for seed in 0..12u64 {
        let (high, low) = if seed % 2 == 0 {
            heightfield_pair(seed, 14)
        } else {
            adversarial_pair(seed, 300)
        };
        let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::None);
        for (size, cull) in [(64u32, false), (150, true)] {
            let a = bake_with(&baker, Backend::Ray(RayWalk::Binned), size, 0.2, cull);
            let b = bake_with(&baker, Backend::Ray(RayWalk::PerRay), size, 0.2, cull);
            assert_eq!(a.ray.unwrap().rays, b.ray.unwrap().rays);
            assert_same_bits(
                &a.map,
                &b.map,
                &format!("seed {seed} size {size}: binned vs traversal"),
            );
        }
    }
    // And on the bunny.
    let dir = meshes_dir();
    let pair = Pair::load(&dir.join("stanford-bunny.obj"), &dir.join("bunny_low.obj")).unwrap();
    let d = pair.default_max_dist();
    let baker = Baker::new(pair, TreeKind::None);
    let a = bake_with(&baker, Backend::Ray(RayWalk::Binned), 512, d, false);
    let b = bake_with(&baker, Backend::Ray(RayWalk::PerRay), 512, d, false);
    assert_same_bits(&a.map, &b.map, "bunny 512: binned vs traversal");
}

/// A case the property test drew in a CI run: the surface beyond D at every
/// texel, so the comparison has nothing to compare (kept explicitly).
#[test]
fn a_surface_beyond_d_everywhere_has_nothing_to_compare() {
    let cmp = cpu_and_ray(1002281284254169025, 17, 144, 0.04107476266879362, false);
    assert_eq!(cmp.hit_both, 0);
}
