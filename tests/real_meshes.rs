//! The bunny pair from the test meshes: the bake runs, hits nearly every
//! owned texel, and neither tree changes anything.

mod common;

use common::*;
use dispbake::{BakeParams, Baker, Mesh, Pair, TreeKind};

fn bunny(split: bool) -> Pair {
    let dir = meshes_dir();
    let mut high = Mesh::load(&dir.join("stanford-bunny.obj")).unwrap();
    assert_eq!(high.triangles.len(), 69451);
    if split {
        high = high.split_in_two();
        assert_eq!(high.triangles.len(), 138902, "the paper's count");
    }
    let low = Mesh::load(&dir.join("bunny_low.obj")).unwrap();
    assert_eq!(low.triangles.len(), 1698);
    Pair::new(&high, &low).unwrap()
}

fn check(split: bool, size: u32) {
    let pair = bunny(split);
    let d = pair.default_max_dist();
    let bvh = Baker::new(pair.clone(), TreeKind::Bvh);
    let baker = Baker::new(pair, TreeKind::Octree);
    let t = baker.tree().expect("an octree");
    assert_eq!(t.kind(), TreeKind::Octree);
    t.validate(&baker.pair().high).unwrap();
    let mut p = BakeParams::new(size, size, d);
    let tree = baker.bake(&p).unwrap();
    let c = tree.counts;
    assert!(c.owned > (size as u64 * size as u64) / 5, "{c:?}");
    assert!(
        c.hit as f64 >= 0.99 * c.owned as f64,
        "only {} of {} owned texels hit",
        c.hit,
        c.owned
    );
    p.use_tree = false;
    let brute = baker.bake(&p).unwrap();
    assert_same_bits(&tree.map, &brute.map, "bunny: tree vs no tree");
    p.use_tree = true;
    assert_same_bits(
        &tree.map,
        &bvh.bake(&p).unwrap().map,
        "bunny: octree vs BVH",
    );
    p.use_tree = true;
    p.threads = Some(1);
    let one = baker.bake(&p).unwrap();
    assert_same_bits(&tree.map, &one.map, "bunny: threads");
    p.cull_backfaces = true;
    let culled = baker.bake(&p).unwrap();
    p.use_tree = false;
    p.threads = None;
    let culled_brute = baker.bake(&p).unwrap();
    assert_same_bits(
        &culled.map,
        &culled_brute.map,
        "bunny culled: tree vs no tree",
    );
}

#[test]
fn bunny_scan_hits_and_tree_changes_nothing() {
    // 256 is a size SPEC 9 names.
    check(false, 256);
    check(false, 512);
}

#[test]
fn bunny_split_to_the_papers_count_hits_and_tree_changes_nothing() {
    check(true, 1024);
}

#[test]
fn split_in_two_keeps_the_surface() {
    let dir = meshes_dir();
    let high = Mesh::load(&dir.join("stanford-bunny.obj")).unwrap();
    let split = high.split_in_two();
    let area = |m: &Mesh| -> f64 {
        (0..m.triangles.len())
            .map(|t| dispbake::area_vector(&m.corners(t)).length() / 2.0)
            .sum()
    };
    let (a, b) = (area(&high), area(&split));
    // Midpoints are rounded to f32.
    assert!((a - b).abs() < 1e-6 * a, "{a} vs {b}");
    assert_eq!(high.bounds(), split.bounds());
}

/// The bunny's low mesh moved onto UDIM tile 1024 (three tiles right, two
/// up) bakes, as that tile, the same bits as where it was, and owns no
/// texel of tile 1001. Its UVs are first rounded to 2^-16, so that the
/// move there is exact too.
#[test]
fn a_udim_tile_bakes_as_the_uv_square() {
    let mut pair = bunny_pair();
    for t in &mut pair.low {
        for uv in &mut t.uv {
            *uv = uv.map(|c| (c * 65536.0).round() / 65536.0);
        }
    }
    let p = BakeParams::new(256, 256, pair.default_max_dist());
    let here = Baker::new(pair.clone(), TreeKind::Octree)
        .bake(&p)
        .unwrap()
        .map;
    let mut moved = pair;
    for t in &mut moved.low {
        for uv in &mut t.uv {
            *uv = [uv[0] + 3.0, uv[1] + 2.0];
        }
    }
    let err = Baker::new(moved.clone(), TreeKind::Octree)
        .bake(&p)
        .unwrap_err();
    assert!(
        err.to_string().contains("outside the map's UV square"),
        "{err}"
    );
    let tile = moved.on_tile(1024).unwrap();
    let there = Baker::new(tile, TreeKind::Octree).bake(&p).unwrap().map;
    assert!(here.counts().hit > 20_000, "{:?}", here.counts());
    assert_same_bits(&here, &there, "tile 1024");
    assert_eq!(dispbake::udim_corner(1024).unwrap(), [3, 2]);
    for tile in [1000, 1101, 0] {
        let err = dispbake::udim_corner(tile).unwrap_err().to_string();
        assert!(err.contains(&format!("UDIM tile {tile}:")), "{err}");
    }
}

/// Every UV within a tile comes onto the map's square exactly: moved back,
/// it is the UV it was, for random UVs over all of tiles 1002 to 1100.
#[test]
fn the_move_onto_a_tile_is_exact() {
    let mut rng = dispbake::samples::Rng::new(7);
    let mut bunny = bunny_pair();
    bunny.low.truncate(64);
    for tile in 1002..=1100 {
        let [a, b] = dispbake::udim_corner(tile).unwrap().map(|c| c as f32);
        let mut pair = bunny.clone();
        for t in &mut pair.low {
            for uv in &mut t.uv {
                let f = |r: u64| (r >> 40) as f32 / (1u64 << 24) as f32;
                *uv = [a + f(rng.next_u64()), b + f(rng.next_u64())];
            }
        }
        let moved = pair.clone().on_tile(tile).unwrap();
        for (t, m) in pair.low.iter().zip(&moved.low) {
            for (uv, q) in t.uv.iter().zip(&m.uv) {
                assert!((0.0..=1.0).contains(&q[0]) && (0.0..=1.0).contains(&q[1]));
                assert_eq!([q[0] + a, q[1] + b], *uv, "tile {tile}");
            }
        }
    }
}
