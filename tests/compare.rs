//! The comparator fails on deliberately wrong buffers (one texel off, one
//! winner swapped, one hit turned into a miss, one owner moved).

mod common;

use common::*;
use dispbake::{compare, Bounds};
use dispbake::{BakeParams, Baker, Pair, TexelMap, TreeKind, NONE};

fn baked() -> (Baker, TexelMap) {
    let (high, low) = adversarial_pair(5, 400);
    let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let map = baker.bake(&BakeParams::new(64, 64, 0.3)).unwrap().map;
    assert!(map.winner.iter().filter(|&&w| w != NONE).count() > 1000);
    (baker, map)
}

fn check(baker: &Baker, a: &TexelMap, b: &TexelMap, bounds: Bounds) -> dispbake::Comparison {
    let setup = baker.low_setup(a.width, a.height);
    compare(a, b, baker.pair(), &setup, bounds)
}

/// A hit texel in the middle of a low triangle, away from its edges.
fn interior_hit(baker: &Baker, map: &TexelMap) -> usize {
    (0..map.owner.len())
        .find(|&t| {
            let o = map.owner[t];
            let w = map.width as usize;
            map.winner[t] != NONE
                && (t % w) > 2
                && (t / w) > 2
                && [1, w, w + 1, w - 1]
                    .iter()
                    .all(|&d| map.owner.get(t + d) == Some(&o) && map.owner.get(t - d) == Some(&o))
                && (o as usize) < baker.pair().low.len()
        })
        .expect("an interior hit")
}

#[test]
fn identical_maps_are_within_every_bound() {
    let (baker, map) = baked();
    for bounds in [Bounds::EXACT, Bounds::PORTABLE] {
        let c = check(&baker, &map, &map, bounds);
        assert!(c.within_bounds, "{:?}", c.failures);
        assert_eq!(c.owner_agree, c.owned);
        assert_eq!(c.max_diff, 0.0);
    }
}

#[test]
fn one_texel_off_fails_the_exact_bounds() {
    let (baker, map) = baked();
    let t = interior_hit(&baker, &map);
    let mut wrong = map.clone();
    wrong.depth[t] = f64::from_bits(wrong.depth[t].to_bits() ^ 1);
    let c = check(&baker, &map, &wrong, Bounds::EXACT);
    assert!(!c.within_bounds);
    assert_eq!(c.depth_bits_differ, 1);
    // Off by more than the tolerance on many texels fails the portable ones.
    let mut far = map.clone();
    for t in 0..far.depth.len() {
        if far.winner[t] != NONE {
            far.depth[t] = (far.depth[t] + 0.01).min(1.0);
        }
    }
    let c = check(&baker, &map, &far, Bounds::PORTABLE);
    assert!(!c.within_bounds && c.max_diff > 1e-3, "{:?}", c.failures);
}

#[test]
fn one_winner_swapped_fails() {
    let (baker, map) = baked();
    let t = interior_hit(&baker, &map);
    let mut wrong = map.clone();
    // A triangle that shares no edge with the true winner.
    let other = *map
        .winner
        .iter()
        .find(|&&w| w != NONE && w != map.winner[t] && w.abs_diff(map.winner[t]) > 3)
        .unwrap();
    wrong.winner[t] = other;
    for bounds in [Bounds::EXACT, Bounds::PORTABLE] {
        let c = check(&baker, &map, &wrong, bounds);
        assert!(!c.within_bounds, "{bounds:?}");
        assert_eq!(c.winner_agree + 1, c.hit_both);
    }
    let c = check(&baker, &map, &wrong, Bounds::PORTABLE);
    assert_eq!(c.winner_far, 1, "{:?}", c.failures);
}

#[test]
fn one_hit_turned_into_a_miss_fails() {
    let (baker, map) = baked();
    let t = interior_hit(&baker, &map);
    let mut wrong = map.clone();
    wrong.winner[t] = NONE;
    wrong.depth[t] = f64::NAN;
    let c = check(&baker, &map, &wrong, Bounds::EXACT);
    assert!(!c.within_bounds);
    assert_eq!(c.hit_agree + 1, c.owned);
}

#[test]
fn one_owner_moved_fails() {
    let (baker, map) = baked();
    let t = interior_hit(&baker, &map);
    let mut wrong = map.clone();
    let mut owner = (*wrong.owner).clone();
    owner[t] = (owner[t] + 1) % baker.pair().low.len() as u32;
    wrong.owner = std::sync::Arc::new(owner);
    for bounds in [Bounds::EXACT, Bounds::PORTABLE] {
        let c = check(&baker, &map, &wrong, bounds);
        assert!(!c.within_bounds, "{bounds:?}");
    }
    let c = check(&baker, &map, &wrong, Bounds::PORTABLE);
    assert_eq!(c.owner_far, 1, "{:?}", c.failures);
}

#[test]
fn one_depth_beyond_the_snapping_allowance_fails_the_ray_bounds() {
    let (baker, map) = baked();
    let c = check(&baker, &map, &map, Bounds::RAY);
    assert!(c.within_bounds, "{:?}", c.failures);
    let t = interior_hit(&baker, &map);
    let setup = baker.low_setup(map.width, map.height);
    let pair = baker.pair();
    let k = pair.high.ids.binary_search(&map.winner[t]).unwrap();
    let d = map.max_dist;
    let allowance = dispbake::snap_allowance(&pair.high.tris[k], map.owner[t], &setup, d);
    assert!(allowance.is_finite());
    // Within 1e-4 D plus the allowance: still within; just beyond: out.
    let dz = |disp: f64| disp / (2.0 * d);
    for (by, within) in [(0.99, true), (1.01, false)] {
        let mut moved = map.clone();
        moved.depth[t] += dz(by * (1e-4 * d + allowance));
        let c = check(&baker, &map, &moved, Bounds::RAY);
        assert_eq!(c.within_bounds, within, "{by}: {:?}", c.failures);
        // The literal share counts it beyond 1e-4 D either way.
        assert_eq!(c.disp_within_plain + 1, c.winner_agree);
    }
}

#[test]
fn an_oracle_that_misses_everything_fails_the_ray_bounds() {
    let (baker, map) = baked();
    let mut none = map.clone();
    none.winner.iter_mut().for_each(|w| *w = NONE);
    none.depth.iter_mut().for_each(|d| *d = f64::NAN);
    let c = check(&baker, &map, &none, Bounds::RAY);
    assert!(!c.within_bounds);
    assert_eq!(c.hit_both, 0);
    let text = c.failures.join("; ");
    assert!(text.contains("hit/miss agrees on 0.0000%"), "{text}");
    assert!(text.contains("nothing to compare"), "{text}");
    // Two maps that both hit nothing have nothing to compare either.
    let c = check(&baker, &none, &none, Bounds::EXACT);
    assert!(!c.within_bounds, "{:?}", c.failures);
}

/// A steep heightfield under the unit square, optionally moved by `dx`.
fn steep_pair(dx: f32) -> Pair {
    let mut rng = dispbake::samples::Rng::new(3);
    let mut high = dispbake::samples::heightfield(&mut rng, 10, 0.0);
    for p in &mut high.positions {
        p[0] += dx;
    }
    Pair::new(&high, &unit_square_low()).unwrap()
}

#[test]
fn a_map_shifted_by_half_a_texel_fails_the_ray_bounds() {
    let size = 64;
    let d = 0.3;
    let exact = Baker::new(steep_pair(0.0), TreeKind::Octree);
    let ray = bake_with(&exact, dispbake::Backend::RAY, size, d, false).map;
    let raster = bake_with(&exact, dispbake::Backend::Cpu, size, d, false).map;
    let c = check(&exact, &raster, &ray, Bounds::RAY);
    assert!(c.within_bounds, "unshifted: {:?}", c.failures);
    let shifted = Baker::new(steep_pair(0.5 / size as f32), TreeKind::Octree);
    let moved = bake_with(&shifted, dispbake::Backend::Cpu, size, d, false).map;
    let c = check(&exact, &moved, &ray, Bounds::RAY);
    assert!(!c.within_bounds);
    assert!(c.disp_within < c.winner_agree, "{:?}", c.failures);
}

#[test]
fn differences_on_an_edge_pass_where_the_bounds_exempt_them() {
    // The low square's diagonal and the high plane's shared edge both run
    // through texel centres (x, size - 1 - x): there the two sides of an
    // edge are equally right.
    let size = 128u32;
    let pair = Pair::new(&big_plane(|_, _| 0.1, false), &unit_square_low()).unwrap();
    let baker = Baker::new(pair, TreeKind::Octree);
    let map = bake_with(&baker, dispbake::Backend::Cpu, size, 0.3, false).map;
    let on_edge = |x: usize| (size as usize - 1 - x) * size as usize + x;
    let t = on_edge(40);
    let mut owner = (*map.owner).clone();
    owner[t] = 1 - owner[t];
    let mut moved = map.clone();
    moved.owner = std::sync::Arc::new(owner);
    let c = check(&baker, &map, &moved, Bounds::PORTABLE);
    assert_eq!((c.owner_agree + 1, c.owner_far), (c.owned, 0));
    assert!(c.within_bounds, "owner on the edge: {:?}", c.failures);
    // The same texel's winner swapped to the other high triangle: on
    // their shared edge.
    let mut swapped = map.clone();
    let ids = &baker.pair().high.ids;
    swapped.winner[t] = if map.winner[t] == ids[0] {
        ids[1]
    } else {
        ids[0]
    };
    let c = check(&baker, &map, &swapped, Bounds::PORTABLE);
    assert_eq!((c.winner_agree + 1, c.winner_far), (c.hit_both, 0));
    assert!(c.within_bounds, "winner on the edge: {:?}", c.failures);
    // Off the edge, the same changes fail.
    let t = on_edge(40) - 5;
    let mut far = map.clone();
    far.winner[t] = if map.winner[t] == ids[0] {
        ids[1]
    } else {
        ids[0]
    };
    let c = check(&baker, &map, &far, Bounds::PORTABLE);
    assert_eq!(c.winner_far, 1, "{:?}", c.failures);
    assert!(!c.within_bounds);
}
