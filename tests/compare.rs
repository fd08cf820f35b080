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
