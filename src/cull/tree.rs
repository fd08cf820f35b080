//! The shape both culling trees share: nodes whose triangles are one
//! contiguous run, boxes as `f64` centres and half extents, and the one
//! prism query, statistics and validation that serve either builder
//! ([`super::octree`], [`super::bvh`]).

use serde::Serialize;

use super::{PlaneMask, Prism};
use crate::input::HighMesh;

/// Which culling structure to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TreeKind {
    /// The paper's octree.
    Octree,
    /// A bounding volume hierarchy (obvhs): the same bits, another shape.
    Bvh,
    /// No tree: every bake is brute force.
    None,
}

impl TreeKind {
    /// The name reports and the command line use.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            TreeKind::Octree => "octree",
            TreeKind::Bvh => "bvh",
            TreeKind::None => "none",
        }
    }
}

/// One node. Its triangles are the run `start..end` of the tree's arrays;
/// an inner node's `count` children are the nodes `first..first + count`,
/// whose runs split its own in order. A leaf has no children.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Node {
    pub(crate) centre: [f64; 3],
    pub(crate) half: [f64; 3],
    pub(crate) first: u32,
    pub(crate) count: u32,
    pub(crate) start: u32,
    pub(crate) end: u32,
}

impl Node {
    pub(crate) fn is_leaf(&self) -> bool {
        self.count == 0
    }

    pub(crate) fn children(&self) -> std::ops::Range<u32> {
        self.first..self.first + self.count
    }

    pub(crate) fn run(&self) -> std::ops::Range<usize> {
        self.start as usize..self.end as usize
    }
}

/// A culling tree over the high triangles, built once per pair.
#[derive(Clone, Debug)]
pub struct Tree {
    pub(crate) kind: TreeKind,
    pub(crate) nodes: Vec<Node>,
    /// Triangle corners in tree order.
    pub(crate) tris: Vec<[[f32; 3]; 3]>,
    /// Index in the `HighMesh` arrays of each triangle in tree order.
    pub(crate) index: Vec<u32>,
    /// The input index (`HighMesh::ids`) of each triangle in tree order,
    /// so that a bake reads it beside the corners rather than from a
    /// random place in the mesh's array.
    pub(crate) ids: Vec<u32>,
    /// The corners again, an array per corner and axis, for leaf tests
    /// four triangles at a time.
    pub(crate) corners: Corners,
}

/// Triangle corners as nine arrays (`[3 * corner + axis][triangle]`),
/// each with three elements beyond the last triangle so that four
/// triangles can be read from any of them.
#[derive(Clone, Debug, Default)]
pub(crate) struct Corners {
    axes: [Vec<f32>; 9],
}

impl Corners {
    fn new(tris: &[[[f32; 3]; 3]]) -> Corners {
        use rayon::prelude::*;
        let mut axes: [Vec<f32>; 9] = Default::default();
        axes.par_iter_mut().enumerate().for_each(|(k, v)| {
            let (c, a) = (k / 3, k % 3);
            v.reserve_exact(tris.len() + 3);
            v.extend(tris.iter().map(|t| t[c][a]));
            v.extend([0.0; 3]);
        });
        Corners { axes }
    }
}

/// Sizes of a built tree, for reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct TreeStats {
    /// `octree` or `bvh`.
    pub kind: TreeKind,
    /// All nodes.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Deepest level (the root is 0).
    pub depth: usize,
    /// Triangles stored.
    pub triangles: usize,
}

impl Tree {
    /// Builds a tree of `kind` over every triangle of `high`; `None` for
    /// [`TreeKind::None`].
    #[must_use]
    pub fn build(high: &HighMesh, kind: TreeKind) -> Option<Tree> {
        match kind {
            TreeKind::Octree => Some(super::octree::build(high)),
            TreeKind::Bvh => Some(super::bvh::build(high)),
            TreeKind::None => None,
        }
        .map(|mut tree| {
            tree.corners = Corners::new(&tree.tris);
            tree.ids = tree.index.iter().map(|&k| high.ids[k as usize]).collect();
            tree
        })
    }

    /// Which builder made it.
    #[must_use]
    pub fn kind(&self) -> TreeKind {
        self.kind
    }

    /// Calls `f(corners, k)` for every triangle that may project onto the
    /// prism's triangle: those in nodes not wholly outside a plane, and not
    /// themselves wholly outside one. `k` indexes the `HighMesh` arrays; the
    /// input index is `high.ids[k]`.
    #[inline]
    pub fn query(&self, prism: &Prism, mut f: impl FnMut(&[[f32; 3]; 3], u32)) {
        self.walk(prism, |t| f(&self.tris[t], self.index[t]));
    }

    /// [`Tree::query`] handing out each triangle's input index
    /// (`high.ids[k]`, the `h` of SPEC 5) instead of `k`.
    #[inline]
    pub(crate) fn query_ids(&self, prism: &Prism, mut f: impl FnMut(&[[f32; 3]; 3], u32)) {
        self.walk(prism, |t| f(&self.tris[t], self.ids[t]));
    }

    /// Calls `f(t)` for the tree-order position `t` of every triangle
    /// [`Tree::query`] hands out.
    #[inline(always)]
    fn walk(&self, prism: &Prism, f: impl FnMut(usize)) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2.
            return unsafe { self.walk_avx2(prism, f) };
        }
        self.walk_with::<false>(prism, f);
    }

    /// [`Tree::walk`] with each node's planes tested in vectors
    /// ([`Prism::straddled_avx2`]).
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn walk_avx2(&self, prism: &Prism, f: impl FnMut(usize)) {
        self.walk_with::<true>(prism, f);
    }

    /// [`Tree::walk`], testing nodes with [`Prism::straddled_avx2`] where
    /// `AVX2` (the caller's promise that the processor has it).
    #[inline(always)]
    fn walk_with<const AVX2: bool>(&self, prism: &Prism, mut f: impl FnMut(usize)) {
        if self.nodes.is_empty() {
            return;
        }
        // Each node with the planes its parent straddled: those it lies
        // inside need no test below it (see `Prism::straddled`).
        let mut stack = Vec::with_capacity(64);
        stack.push((0u32, prism.all_planes()));
        while let Some((n, mask)) = stack.pop() {
            let node = &self.nodes[n as usize];
            let side = 'side: {
                #[cfg(target_arch = "x86_64")]
                if AVX2 {
                    // SAFETY: `AVX2` only where the processor has it (the
                    // callers).
                    break 'side unsafe { prism.straddled_avx2(node.centre, node.half, mask) };
                }
                prism.straddled(node.centre, node.half, mask)
            };
            match side {
                None => {}
                Some(0) => node.run().for_each(&mut f),
                Some(mask) if node.is_leaf() => {
                    for start in node.run().step_by(32) {
                        let len = (node.end as usize - start).min(32);
                        let mut touch = self.leaf_touches(prism, mask, start, len);
                        while touch != 0 {
                            f(start + touch.trailing_zeros() as usize);
                            touch &= touch - 1;
                        }
                    }
                }
                // The first child is popped first.
                Some(mask) => stack.extend(node.children().rev().map(|c| (c, mask))),
            }
        }
    }

    /// Which of the `len` (at most 32) triangles from `start` in tree
    /// order [`Prism::may_touch_within`] `mask`, a bit each.
    #[inline]
    fn leaf_touches(&self, prism: &Prism, mask: PlaneMask, start: usize, len: usize) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2")
            && self.corners.axes[0].len() == self.tris.len() + 3
        {
            // SAFETY: the processor has AVX2, and the corners are the
            // triangles' (built with the tree, three beyond the last).
            return unsafe { prism.touches_avx2(&self.corners.axes, mask, start, len) };
        }
        self.leaf_touches_plain(prism, mask, start, len)
    }

    /// [`Tree::leaf_touches`] one triangle at a time.
    fn leaf_touches_plain(&self, prism: &Prism, mask: PlaneMask, start: usize, len: usize) -> u32 {
        (0..len).fold(0, |bits, k| {
            bits | u32::from(prism.may_touch_within(&self.tris[start + k], mask)) << k
        })
    }

    /// Node, leaf and triangle counts.
    #[must_use]
    pub fn stats(&self) -> TreeStats {
        let mut depth = vec![0usize; self.nodes.len()];
        let (mut leaves, mut max_depth) = (0, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            max_depth = max_depth.max(depth[i]);
            if n.is_leaf() {
                leaves += 1;
            }
            for c in n.children() {
                depth[c as usize] = depth[i] + 1;
            }
        }
        TreeStats {
            kind: self.kind,
            nodes: self.nodes.len(),
            leaves,
            depth: max_depth,
            triangles: self.tris.len(),
        }
    }

    /// Checks the invariants: every triangle of `high` stored exactly once
    /// with its own corners, each inner node's run split in order among
    /// its 2 to 8 children, every box holding its triangles.
    ///
    /// # Errors
    /// What is broken, in words.
    pub fn validate(&self, high: &HighMesh) -> Result<(), String> {
        self.validate_triangles(high)?;
        for (i, n) in self.nodes.iter().enumerate() {
            if n.start > n.end || n.end as usize > self.tris.len() {
                return Err(format!("node {i} has run {}..{}", n.start, n.end));
            }
            if !n.is_leaf() {
                if !(2..=8).contains(&n.count) || n.end as usize > self.tris.len() {
                    return Err(format!("inner node {i} has {} children", n.count));
                }
                let mut at = n.start;
                for c in n.children() {
                    let ch = self
                        .nodes
                        .get(c as usize)
                        .ok_or(format!("node {i}: child {c} out of range"))?;
                    if ch.start != at {
                        return Err(format!("node {i}: children do not split its run"));
                    }
                    at = ch.end;
                }
                if at != n.end {
                    return Err(format!("node {i}: children do not split its run"));
                }
            }
            if self.tris[n.run()].iter().flatten().any(|p| outside(n, p)) {
                return Err(format!("node {i}: box misses a corner"));
            }
        }
        if let Some(root) = self.nodes.first() {
            if root.run() != (0..self.tris.len()) {
                return Err("the root does not hold every triangle".into());
            }
        }
        Ok(())
    }

    fn validate_triangles(&self, high: &HighMesh) -> Result<(), String> {
        if self.tris.len() != self.index.len() {
            return Err("corners and indices differ in length".into());
        }
        let mut seen = vec![false; high.tris.len()];
        for (t, &k) in self.index.iter().enumerate() {
            let slot = seen
                .get_mut(k as usize)
                .ok_or(format!("triangle index {k} out of range"))?;
            if std::mem::replace(slot, true) {
                return Err(format!("triangle {k} stored twice"));
            }
            if self.tris[t] != high.tris[k as usize] {
                return Err(format!("triangle {k} stored with other corners"));
            }
        }
        match seen.iter().position(|s| !s) {
            Some(k) => Err(format!("triangle {k} missing")),
            None => Ok(()),
        }
    }
}

/// Whether corner `p` lies outside the node's box. Centre and half extent
/// round in `f64` when the box's ends differ by more than 2^29 in
/// magnitude: a relative slack covers that.
fn outside(n: &Node, p: &[f32; 3]) -> bool {
    (0..3).any(|k| {
        let slack = 1e-12 * (n.centre[k].abs() + n.half[k]);
        (p[k] as f64 - n.centre[k]).abs() > n.half[k] + slack
    })
}

/// A node box from `f32` corners, exact in `f64`.
pub(crate) fn query_box(lo: [f32; 3], hi: [f32; 3]) -> ([f64; 3], [f64; 3]) {
    (
        [0, 1, 2].map(|k| 0.5 * (lo[k] as f64 + hi[k] as f64)),
        [0, 1, 2].map(|k| 0.5 * (hi[k] as f64 - lo[k] as f64)),
    )
}

/// The tight box of a set of corners.
pub(crate) fn corner_box<'a>(
    corners: impl IntoIterator<Item = &'a [f32; 3]>,
) -> ([f32; 3], [f32; 3]) {
    let mut b = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in corners {
        for (k, &c) in p.iter().enumerate() {
            b.0[k] = b.0[k].min(c);
            b.1[k] = b.1[k].max(c);
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples;

    /// `f(kind, tree, i, prism)` for both trees of `pair`'s high mesh and
    /// the prism of each low triangle `i` projected at `size`, thin and
    /// thick in turn: the caps cut some nodes, not others.
    fn each_prism(
        (high, low): (crate::Mesh, crate::Mesh),
        size: u32,
        mut f: impl FnMut(TreeKind, &Tree, usize, &Prism),
    ) {
        let pair = crate::Pair::new(&high, &low).unwrap();
        for kind in [TreeKind::Octree, TreeKind::Bvh] {
            let tree = Tree::build(&pair.high, kind).unwrap();
            for (i, tri) in pair.low.iter().enumerate() {
                let Ok(lp) = crate::projection::LowProjection::new(tri, size, size) else {
                    continue;
                };
                let d = pair.default_max_dist() * [0.05, 1.0, 20.0][i % 3];
                f(
                    kind,
                    &tree,
                    i,
                    &Prism::new(&lp, d, pair.high.coordinate_bound()),
                );
            }
        }
    }

    fn trees() -> (HighMesh, Vec<Tree>) {
        let (high, low) = samples::random_pair(3, 4, 500);
        let high = crate::Pair::new(&high, &low).unwrap().high;
        let trees = [TreeKind::Octree, TreeKind::Bvh]
            .map(|k| Tree::build(&high, k).unwrap())
            .into();
        (high, trees)
    }

    #[test]
    fn validate_accepts_built_trees() {
        let (high, trees) = trees();
        for t in &trees {
            t.validate(&high).unwrap();
            assert_eq!(t.stats().triangles, high.tris.len());
        }
    }

    #[test]
    fn validate_catches_a_shrunken_box() {
        let (high, trees) = trees();
        for mut t in trees {
            let leaf = t.nodes.iter().position(|n| n.is_leaf() && n.end > n.start);
            t.nodes[leaf.unwrap()].half = [0.0; 3];
            assert!(t.validate(&high).unwrap_err().contains("misses a corner"));
        }
    }

    #[test]
    fn validate_catches_a_lost_or_doubled_triangle() {
        let (high, trees) = trees();
        for t in &trees {
            let mut bad = t.clone();
            bad.index[1] = bad.index[0];
            assert!(bad.validate(&high).unwrap_err().contains("twice"));
            let mut bad = t.clone();
            let inner = bad.nodes.iter().position(|n| !n.is_leaf()).unwrap();
            bad.nodes[inner].end -= 1;
            assert!(bad.validate(&high).is_err());
        }
    }

    /// The walk as it reads without plane masks: every plane at every
    /// node, every plane for each triangle of a straddling leaf.
    fn query_every_plane(tree: &Tree, prism: &Prism) -> Vec<u32> {
        use super::super::Side;
        let mut out = Vec::new();
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &tree.nodes[n as usize];
            match prism.classify(node.centre, node.half) {
                Side::Outside => {}
                Side::Inside => out.extend(node.run().map(|t| tree.index[t])),
                Side::Partial if node.is_leaf() => out.extend(
                    node.run()
                        .filter(|&t| prism.may_touch(&tree.tris[t]))
                        .map(|t| tree.index[t]),
                ),
                Side::Partial => stack.extend(node.children().rev()),
            }
        }
        out
    }

    /// The node test in vectors answers as the plain one, for every node
    /// of both trees and every set of planes, for boxes of every size
    /// down to points on the triangles' corners; and the walks built on
    /// each hand out the same triangles. (Where the processor lacks AVX2,
    /// the vector test is never used, and there is nothing to compare.)
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn node_tests_in_vectors_are_the_plain_ones() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (mut outside, mut straddled) = (0, 0);
        each_prism(
            samples::random_pair(11, 30, 2000),
            128,
            |kind, tree, i, prism| {
                let points = tree.tris.iter().flatten();
                let points = points.map(|p| (p.map(f64::from), [0.0; 3]));
                let boxes = tree.nodes.iter().map(|n| (n.centre, n.half));
                for (c, h) in boxes.chain(points.step_by(7)) {
                    for mask in 0..=prism.all_planes() {
                        let want = prism.straddled(c, h, mask);
                        // SAFETY: the processor has AVX2 (tested above).
                        let got = unsafe { prism.straddled_avx2(c, h, mask) };
                        assert_eq!(
                            got, want,
                            "{kind:?}, low {i}, box {c:?} {h:?}, planes {mask:b}"
                        );
                        outside += usize::from(want.is_none());
                        straddled += usize::from(want.is_some_and(|m| m != 0));
                    }
                }
                let (mut plain, mut vector) = (Vec::new(), Vec::new());
                tree.walk_with::<false>(prism, |t| plain.push(t));
                tree.walk(prism, |t| vector.push(t));
                assert_eq!(plain, vector, "{kind:?}, low {i}");
            },
        );
        assert!(
            outside > 10_000 && straddled > 10_000,
            "{outside} {straddled}"
        );
    }

    #[test]
    fn plane_masks_deliver_what_every_plane_would() {
        let (mut delivered, mut culled) = (0, 0);
        each_prism(
            samples::random_pair(5, 40, 3000),
            256,
            |kind, tree, i, prism| {
                let mut got = Vec::new();
                tree.query(prism, |_, k| got.push(k));
                // Four triangles a step and one at a time, on runs of every
                // length and start, with every plane.
                let all = prism.all_planes();
                for (start, len) in [(0, 32), (i % 29, 1 + i % 32), (7, 3), (1, 4)] {
                    if start + len <= tree.tris.len() {
                        assert_eq!(
                            tree.leaf_touches(prism, all, start, len),
                            tree.leaf_touches_plain(prism, all, start, len)
                        );
                    }
                }
                let want = query_every_plane(tree, prism);
                assert_eq!(got, want, "{kind:?}, low triangle {i}");
                delivered += got.len();
                culled += tree.tris.len() - got.len();
            },
        );
        assert!(
            delivered > 1000 && culled > 10 * delivered,
            "{delivered} {culled}"
        );
    }
}
