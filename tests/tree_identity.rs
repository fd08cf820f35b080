//! The culling tree is conservative (SPEC 7): with the octree, with the BVH
//! and without a tree, and with one thread or several, a bake gives the
//! same bits.

mod common;

use common::*;
use dispbake::{BakeParams, Baker, Pair, Tree, TreeKind};
use proptest::prelude::*;

fn check(seed: u64, n_high: usize, size: u32, d: f64, cull: bool) -> dispbake::Bake {
    let (high, low) = adversarial_pair(seed, n_high);
    let pair = Pair::new(&high, &low).unwrap();
    let bvh = Baker::new(pair.clone(), TreeKind::Bvh);
    let t = bvh.tree().expect("a BVH");
    assert_eq!(t.kind(), TreeKind::Bvh);
    t.validate(&bvh.pair().high).unwrap();
    let baker = Baker::new(pair, TreeKind::Octree);
    let t = baker.tree().expect("an octree");
    assert_eq!(t.kind(), TreeKind::Octree);
    t.validate(&baker.pair().high).unwrap();
    let mut p = BakeParams::new(size, size, d);
    p.cull_backfaces = cull;
    // A random layout may own nothing; the identity holds all the same.
    p.allow_empty = true;
    p.threads = Some(1);
    let tree_one = baker.bake(&p).unwrap();
    p.threads = Some(3);
    let tree_many = baker.bake(&p).unwrap();
    p.use_tree = false;
    let brute_many = baker.bake(&p).unwrap();
    assert_same_bits(&tree_one.map, &tree_many.map, "one thread vs three");
    assert_same_bits(&tree_one.map, &brute_many.map, "tree vs no tree");
    p.use_tree = true;
    let bvh_many = bvh.bake(&p).unwrap();
    assert_same_bits(&tree_one.map, &bvh_many.map, "octree vs BVH");
    tree_one
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn tree_equals_no_tree_and_threads_do_not_matter(
        seed in any::<u64>(),
        n_high in 1usize..300,
        size in prop_oneof![1u32..8, 8u32..80],
        d in prop_oneof![Just(0.3), 0.01f64..0.5],
        cull in any::<bool>(),
    ) {
        check(seed, n_high, size, d, cull);
    }
}

/// A case the property test once shrank a failure to (saved explicitly, so
/// that a change of the strategy cannot lose it).
#[test]
fn saved_property_cases_still_hold() {
    check(11325042497487374486, 8, 1, 0.3, false);
}

#[test]
fn the_random_pairs_do_hit() {
    // The property above means something only if bakes hit texels.
    let hits: u64 = (0..20)
        .map(|s| check(s, 200, 64, 0.3, false).counts.hit)
        .sum();
    assert!(hits > 10_000, "{hits} hits");
}

#[test]
fn octree_invariants_hold() {
    let (high, low) = adversarial_pair(7, 2000);
    let pair = Pair::new(&high, &low).unwrap();
    let tree = Tree::build(&pair.high, TreeKind::Octree).unwrap();
    tree.validate(&pair.high).unwrap();
    let s = tree.stats();
    assert_eq!(s.triangles, pair.high.tris.len());
    assert!(s.leaves > 1 && s.depth >= 1);
    // A single triangle, and a mesh of identical triangles, build too.
    for m in [1, 50] {
        let one = Pair::new(
            &mesh(
                "h",
                vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                None,
                vec![[0, 1, 2]; m],
            ),
            &low,
        )
        .unwrap();
        for kind in [TreeKind::Octree, TreeKind::Bvh] {
            let t = Tree::build(&one.high, kind).unwrap();
            t.validate(&one.high).unwrap();
        }
    }
}

#[test]
fn bvh_invariants_hold() {
    let (high, low) = adversarial_pair(7, 2000);
    let pair = Pair::new(&high, &low).unwrap();
    let tree = Tree::build(&pair.high, TreeKind::Bvh).unwrap();
    tree.validate(&pair.high).unwrap();
    let s = tree.stats();
    assert_eq!(s.triangles, pair.high.tris.len());
    assert!(s.leaves > 1 && s.depth >= 1);
    assert_eq!(s.nodes, 2 * s.leaves - 1);
}
