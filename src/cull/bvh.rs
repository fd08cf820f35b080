//! A BVH as the culling tree, next to the paper's octree: the same prism
//! test on node boxes, the same triangles out.
//!
//! `obvhs` builds the hierarchy (PLOC over Morton-sorted boxes, with
//! reinsertion); this module only lays it out for the prism query: the
//! triangles are reordered so that every subtree is one contiguous run
//! (a node wholly inside the prism hands out its run without descending),
//! and the node boxes are recomputed from the triangles themselves (obvhs's
//! own boxes can miss a corner by rounding, which a conservative cull
//! cannot allow) and kept as `f64` centres and half extents.

use std::time::Duration;

use glam::DVec3;
use obvhs::bvh2::Bvh2;

use super::{Prism, Side};
use crate::input::HighMesh;

/// Largest number of triangles in a leaf.
pub const BVH_LEAF_SIZE: u32 = 16;

#[derive(Clone, Copy, Debug)]
struct Node {
    centre: [f64; 3],
    half: [f64; 3],
    /// Inner: first child (the second follows). Leaf: unused.
    child: u32,
    /// Triangles of the subtree, a run `[start, end)` of `tris`.
    start: u32,
    end: u32,
    leaf: bool,
}

/// A bounding volume hierarchy over the high triangles.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle corners in tree order.
    tris: Vec<[[f32; 3]; 3]>,
    /// Index in the `HighMesh` arrays of each triangle in tree order.
    index: Vec<u32>,
}

/// Sizes of a built BVH, for reports.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct BvhStats {
    /// All nodes.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Deepest level (the root is 0).
    pub depth: usize,
    /// Triangles stored.
    pub triangles: usize,
}

impl Bvh {
    /// Builds the hierarchy over every triangle of `high`.
    #[must_use]
    pub fn build(high: &HighMesh) -> Bvh {
        if high.tris.is_empty() {
            return Bvh {
                nodes: Vec::new(),
                tris: Vec::new(),
                index: Vec::new(),
            };
        }
        let prims = high.obvhs_triangles();
        let params = obvhs::BvhBuildParams {
            max_prims_per_leaf: BVH_LEAF_SIZE,
            ..obvhs::BvhBuildParams::very_fast_build()
        };
        let bvh =
            obvhs::bvh2::builder::build_bvh2_from_tris(&prims, params, &mut Duration::default());
        Bvh::lay_out(&bvh, high)
    }

    /// Depth-first order of obvhs's nodes, so that each subtree's
    /// triangles are contiguous.
    fn lay_out(bvh: &Bvh2, high: &HighMesh) -> Bvh {
        let mut out = Bvh {
            nodes: Vec::with_capacity(bvh.nodes.len()),
            tris: Vec::with_capacity(high.tris.len()),
            index: Vec::with_capacity(high.tris.len()),
        };
        // (obvhs node, our slot); children get adjacent slots.
        let mut stack = vec![(0usize, 0usize)];
        out.nodes.push(Node {
            centre: [0.0; 3],
            half: [0.0; 3],
            child: 0,
            start: 0,
            end: 0,
            leaf: false,
        });
        // Runs and boxes of inner nodes need their children's: record the
        // visit order and fill them bottom-up.
        let mut order = Vec::with_capacity(bvh.nodes.len());
        while let Some((src, dst)) = stack.pop() {
            let n = &bvh.nodes[src];
            let node = &mut out.nodes[dst];
            order.push(dst);
            if n.prim_count > 0 {
                node.leaf = true;
                node.start = out.tris.len() as u32;
                for &p in &bvh.primitive_indices
                    [n.first_index as usize..(n.first_index + n.prim_count) as usize]
                {
                    out.tris.push(high.tris[p as usize]);
                    out.index.push(p);
                }
                node.end = out.tris.len() as u32;
            } else {
                let child = out.nodes.len();
                out.nodes[dst].child = child as u32;
                for _ in 0..2 {
                    out.nodes.push(out.nodes[dst]);
                }
                // The second child is visited after the whole first
                // subtree, so triangles stay in depth-first order.
                stack.push((n.first_index as usize + 1, child + 1));
                stack.push((n.first_index as usize, child));
            }
        }
        // Children before parents: runs and exact boxes.
        let mut boxes = vec![([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]); out.nodes.len()];
        for &dst in order.iter().rev() {
            let n = out.nodes[dst];
            let mut b = boxes[dst];
            if n.leaf {
                for p in out.tris[n.start as usize..n.end as usize].iter().flatten() {
                    for (k, &c) in p.iter().enumerate() {
                        b.0[k] = b.0[k].min(c);
                        b.1[k] = b.1[k].max(c);
                    }
                }
            } else {
                let (c0, c1) = (n.child as usize, n.child as usize + 1);
                out.nodes[dst].start = out.nodes[c0].start.min(out.nodes[c1].start);
                out.nodes[dst].end = out.nodes[c0].end.max(out.nodes[c1].end);
                for c in [c0, c1] {
                    for k in 0..3 {
                        b.0[k] = b.0[k].min(boxes[c].0[k]);
                        b.1[k] = b.1[k].max(boxes[c].1[k]);
                    }
                }
            }
            boxes[dst] = b;
            let (lo, hi) = (
                glam::Vec3::from(b.0).as_dvec3(),
                glam::Vec3::from(b.1).as_dvec3(),
            );
            out.nodes[dst].centre = ((lo + hi) * 0.5).to_array();
            out.nodes[dst].half = ((hi - lo) * 0.5).to_array();
        }
        out
    }

    /// Calls `f(corners, k)` for every triangle that may project onto the
    /// prism's triangle, as [`super::Octree::query`] does: `k` indexes the
    /// `HighMesh` arrays.
    #[inline]
    pub fn query(&self, prism: &Prism, mut f: impl FnMut(&[[f32; 3]; 3], u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = Vec::with_capacity(64);
        stack.push(0u32);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            match prism.classify(node.centre, node.half) {
                Side::Outside => {}
                Side::Inside => {
                    for t in node.start as usize..node.end as usize {
                        f(&self.tris[t], self.index[t]);
                    }
                }
                Side::Partial if node.leaf => {
                    for t in node.start as usize..node.end as usize {
                        if prism.may_touch(&self.tris[t]) {
                            f(&self.tris[t], self.index[t]);
                        }
                    }
                }
                Side::Partial => stack.extend([node.child + 1, node.child]),
            }
        }
    }

    /// The nearest point of the mesh to `p`: its squared distance and the
    /// index `k` of its triangle in the `HighMesh` arrays; `None` for an
    /// empty tree. Best first, pruning nodes whose boxes lie farther than
    /// the best so far.
    #[must_use]
    pub fn closest(&self, p: DVec3) -> Option<(f64, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let box_dist2 = |n: &Node| -> f64 {
            let c = DVec3::from(n.centre);
            let h = DVec3::from(n.half);
            let d = ((p - c).abs() - h).max(DVec3::ZERO);
            d.length_squared()
        };
        let mut best = (f64::INFINITY, u32::MAX);
        let mut stack = vec![(0.0, 0u32)];
        while let Some((d2, n)) = stack.pop() {
            if d2 >= best.0 {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.leaf {
                for t in node.start as usize..node.end as usize {
                    let q = closest_on_triangle(p, &self.tris[t]);
                    let e = (q - p).length_squared();
                    if e < best.0 {
                        best = (e, self.index[t]);
                    }
                }
            } else {
                let (a, b) = (node.child, node.child + 1);
                let (da, db) = (
                    box_dist2(&self.nodes[a as usize]),
                    box_dist2(&self.nodes[b as usize]),
                );
                // The nearer child is popped first.
                if da <= db {
                    stack.extend([(db, b), (da, a)]);
                } else {
                    stack.extend([(da, a), (db, b)]);
                }
            }
        }
        Some(best)
    }

    /// Node, leaf and triangle counts.
    #[must_use]
    pub fn stats(&self) -> BvhStats {
        let mut depth = vec![0usize; self.nodes.len()];
        let (mut leaves, mut max_depth) = (0, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            max_depth = max_depth.max(depth[i]);
            if n.leaf {
                leaves += 1;
            } else {
                depth[n.child as usize] = depth[i] + 1;
                depth[n.child as usize + 1] = depth[i] + 1;
            }
        }
        BvhStats {
            nodes: self.nodes.len(),
            leaves,
            depth: max_depth,
            triangles: self.tris.len(),
        }
    }

    /// Checks the invariants: every triangle exactly once, each subtree a
    /// contiguous run split between its children, every box holding its
    /// triangles.
    ///
    /// # Errors
    /// What is broken, in words.
    pub fn validate(&self, high: &HighMesh) -> Result<(), String> {
        let mut seen = vec![false; high.tris.len()];
        for &k in &self.index {
            let slot = seen
                .get_mut(k as usize)
                .ok_or(format!("triangle index {k} out of range"))?;
            if std::mem::replace(slot, true) {
                return Err(format!("triangle {k} stored twice"));
            }
        }
        if let Some(k) = seen.iter().position(|s| !s) {
            return Err(format!("triangle {k} missing"));
        }
        for (i, n) in self.nodes.iter().enumerate() {
            if !n.leaf {
                let (a, b) = (
                    self.nodes[n.child as usize],
                    self.nodes[n.child as usize + 1],
                );
                if a.start != n.start || a.end != b.start || b.end != n.end {
                    return Err(format!("node {i}: children do not split its run"));
                }
            }
            for t in &self.tris[n.start as usize..n.end as usize] {
                for p in t {
                    // Centre and half extent round in f64 when the box's
                    // ends differ by more than 2^29 in magnitude.
                    let out = (0..3).any(|k| {
                        let slack = 1e-12 * (n.centre[k].abs() + n.half[k]);
                        (p[k] as f64 - n.centre[k]).abs() > n.half[k] + slack
                    });
                    if out {
                        return Err(format!("node {i}: box misses a corner"));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The point of triangle `t` nearest to `p` (Ericson, "Real-Time Collision
/// Detection", 5.1.5), in `f64`.
#[must_use]
pub fn closest_on_triangle(p: DVec3, t: &[[f32; 3]; 3]) -> DVec3 {
    let [a, b, c] = t.map(|v| glam::Vec3::from(v).as_dvec3());
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}
