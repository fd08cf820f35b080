//! Analytic cases with known answers (SPEC 5): planes over the unit square.

mod common;

use common::*;
use dispbake::{BakeParams, Baker, Mesh, Pair, TreeKind, NONE};

fn bake(high: &Mesh, size: u32, d: f64, cull: bool) -> dispbake::Bake {
    let pair = Pair::new(high, &unit_square_low()).unwrap();
    let baker = Baker::new(pair, TreeKind::Octree);
    let mut p = BakeParams::new(size, size, d);
    p.cull_backfaces = cull;
    let tree = baker.bake(&p).unwrap();
    p.use_tree = false;
    let brute = baker.bake(&p).unwrap();
    assert_same_bits(&tree.map, &brute.map, "tree vs no tree");
    tree
}

#[test]
fn parallel_plane_gives_its_height_exactly() {
    for (h, d) in [(0.25f32, 1.0), (-0.125, 0.5), (0.0, 1.0), (0.75, 1.0)] {
        let b = bake(&big_plane(|_, _| h, false), 64, d, false);
        assert_eq!(b.counts.owned, 64 * 64, "the square owns every texel");
        assert_eq!(b.counts.hit, b.counts.owned);
        for t in 0..b.map.owner.len() {
            assert_eq!(b.map.displacement(t), Some(h as f64), "h = {h}, texel {t}");
        }
    }
}

#[test]
fn tilted_plane_gives_the_linear_field() {
    let (a, c, h0) = (0.3f32, -0.2f32, 0.05f32);
    let size = 128;
    let b = bake(
        &big_plane(|x, y| a * x + c * y + h0, false),
        size,
        1.0,
        false,
    );
    assert_eq!(b.counts.hit, b.counts.owned);
    // Snapping moves each projected corner by at most sqrt(2)/512 texel, so
    // the interpolated plane is off by at most |grad| * sqrt(2)/512 texel,
    // which is |grad| * sqrt(2) / (512 * size) in world units along the
    // square; the depth is also measured along the tilted normal.
    let grad = ((a * a + c * c) as f64).sqrt();
    let bound = grad * 2f64.sqrt() / (512.0 * size as f64) + 1e-12;
    let mut worst: f64 = 0.0;
    for y in 0..size {
        for x in 0..size {
            let t = (y * size + x) as usize;
            let (px, py) = (
                (x as f64 + 0.5) / size as f64,
                1.0 - (y as f64 + 0.5) / size as f64,
            );
            let want = a as f64 * px + c as f64 * py + h0 as f64;
            let got = b.map.displacement(t).unwrap();
            worst = worst.max((got - want).abs());
        }
    }
    assert!(
        worst <= bound,
        "largest error {worst} above the bound {bound}"
    );
}

#[test]
fn surface_beyond_d_misses() {
    for h in [0.6f32, -0.6] {
        let b = bake(&big_plane(|_, _| h, false), 32, 0.5, false);
        assert_eq!(b.counts.hit, 0, "h = {h}");
        assert_eq!(b.counts.miss, b.counts.owned);
    }
    // Just inside the range on either side: hits.
    for h in [0.5f32, -0.5] {
        let b = bake(&big_plane(|_, _| h, false), 32, 0.5, false);
        assert_eq!(b.counts.hit, b.counts.owned, "h = {h}");
    }
}

#[test]
fn two_layers_give_the_outer_one() {
    let inner = big_plane(|_, _| 0.125, false);
    let outer = big_plane(|_, _| 0.375, false);
    for order in [[&inner, &outer], [&outer, &inner]] {
        let b = bake(
            &concat(&[order[0].clone(), order[1].clone()]),
            32,
            1.0,
            false,
        );
        for t in 0..b.map.owner.len() {
            assert_eq!(b.map.displacement(t), Some(0.375));
        }
    }
}

#[test]
fn ties_go_to_the_lowest_high_triangle() {
    let p = big_plane(|_, _| 0.25, false);
    let b = bake(&concat(&[p.clone(), p]), 32, 1.0, false);
    for t in 0..b.map.owner.len() {
        assert!(
            b.map.winner[t] < 2,
            "texel {t} won by copy {}",
            b.map.winner[t]
        );
    }
}

#[test]
fn backface_culling_drops_reversed_triangles() {
    let reversed = big_plane(|_, _| 0.25, true);
    let with = bake(&reversed, 32, 1.0, true);
    assert_eq!(with.counts.hit, 0);
    assert!(with.map.winner.iter().all(|&w| w == NONE));
    let without = bake(&reversed, 32, 1.0, false);
    assert_eq!(without.counts.hit, without.counts.owned);
    // Facing the right way, culling keeps it.
    let facing = bake(&big_plane(|_, _| 0.25, false), 32, 1.0, true);
    assert_eq!(facing.counts.hit, facing.counts.owned);
    // A reversed outer layer is skipped in favour of a facing inner one.
    let both = concat(&[
        big_plane(|_, _| 0.125, false),
        big_plane(|_, _| 0.375, true),
    ]);
    let b = bake(&both, 32, 1.0, true);
    assert!((0..b.map.owner.len()).all(|t| b.map.displacement(t) == Some(0.125)));
}

#[test]
fn rebake_reuses_the_tree_and_matches_a_fresh_baker() {
    let high = concat(&[
        big_plane(|x, y| 0.1 * x - 0.05 * y, false),
        big_plane(|_, _| 0.3, true),
    ]);
    let low = unit_square_low();
    let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let first = baker.bake(&BakeParams::new(32, 32, 1.0)).unwrap();
    assert!(first.counts.hit > 0);
    for (size, d, cull) in [(48, 0.25, false), (32, 0.5, true), (32, 1.0, false)] {
        let mut p = BakeParams::new(size, size, d);
        p.cull_backfaces = cull;
        let again = baker.bake(&p).unwrap();
        let fresh = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree)
            .bake(&p)
            .unwrap();
        assert_same_bits(&again.map, &fresh.map, "re-bake vs fresh");
    }
}

#[test]
fn the_ray_oracle_finds_the_analytic_planes() {
    for (h, flip, cull, want_hit) in [
        (0.25f32, false, false, true),
        (-0.125, false, true, true),
        (0.25, true, true, false),
        (0.6, false, false, false),
    ] {
        let pair = Pair::new(&big_plane(|_, _| h, flip), &unit_square_low()).unwrap();
        let baker = Baker::new(pair, TreeKind::None);
        let mut p = BakeParams::new(32, 32, 0.5);
        p.cull_backfaces = cull;
        let bake = baker.bake_with(dispbake::Backend::RAY, &p).unwrap();
        let map = bake.map;
        assert_eq!(bake.ray.unwrap().rays, 32 * 32);
        for t in 0..map.owner.len() {
            match map.displacement(t) {
                Some(d) => {
                    assert!(want_hit, "h = {h}: unexpected hit");
                    assert!((d - h as f64).abs() < 1e-12, "h = {h}: d = {d}");
                }
                None => assert!(!want_hit, "h = {h}: texel {t} missed"),
            }
        }
    }
}
