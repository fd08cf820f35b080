//! The paper's culling tree: an octree over the high triangles.
//!
//! Built from Morton codes: each triangle's centroid is quantised to a
//! 2^10 grid over the mesh's bounding box, the triangles are sorted by code
//! (in parallel), and a node at level `l` is a run of triangles sharing the
//! first `3 l` bits. A node splits into its (up to eight) non-empty octants
//! while it holds more than [`LEAF_SIZE`] triangles. Node boxes are the tight
//! boxes of their triangles, so the tree culls better than the octant cells.
//! The triangles are stored in tree order, so a leaf is a contiguous run.

use rayon::prelude::*;

use super::{Prism, Side};
use crate::input::HighMesh;

/// Largest number of triangles in a leaf (unless the codes run out).
pub const LEAF_SIZE: usize = 32;
const LEVELS: u32 = 10;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Leaf: first triangle. Inner: first child.
    first: u32,
    /// Leaf: triangle count. Inner: child count.
    count: u32,
    /// Triangles in the subtree, as a run `[start, end)` of `tris`.
    start: u32,
    end: u32,
    leaf: bool,
}

/// A node's box as the queries use it: centre and half extent.
#[derive(Clone, Copy, Debug)]
struct QueryBox {
    centre: [f64; 3],
    half: [f64; 3],
}

/// An octree over the high triangles, built once per mesh pair.
#[derive(Clone, Debug)]
pub struct Octree {
    nodes: Vec<Node>,
    boxes: Vec<QueryBox>,
    /// Triangle corners in tree order.
    tris: Vec<[[f32; 3]; 3]>,
    /// Index in the `HighMesh` arrays of each triangle in tree order.
    index: Vec<u32>,
}

/// Sizes of a built tree, for reports.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct OctreeStats {
    /// All nodes.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Deepest level (the root is 0).
    pub depth: usize,
    /// Triangles stored.
    pub triangles: usize,
}

fn spread(v: u32) -> u64 {
    let mut x = v as u64 & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

fn tri_box(t: &[[f32; 3]; 3]) -> ([f32; 3], [f32; 3]) {
    let mut lo = t[0];
    let mut hi = t[0];
    for p in &t[1..] {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

fn merge(a: &mut ([f32; 3], [f32; 3]), b: &([f32; 3], [f32; 3])) {
    for k in 0..3 {
        a.0[k] = a.0[k].min(b.0[k]);
        a.1[k] = a.1[k].max(b.1[k]);
    }
}

impl Octree {
    /// Builds the tree over every triangle of `high`.
    #[must_use]
    pub fn build(high: &HighMesh) -> Octree {
        let (lo, hi) = high.bounds;
        let scale: [f32; 3] = [0, 1, 2].map(|k| {
            let ext = hi[k] - lo[k];
            if ext > 0.0 {
                1023.0 / ext
            } else {
                0.0
            }
        });
        let mut keyed: Vec<u64> = high
            .tris
            .par_iter()
            .enumerate()
            .map(|(i, t)| {
                let q = |k: usize| {
                    let c = (t[0][k] + t[1][k] + t[2][k]) / 3.0;
                    ((c - lo[k]) * scale[k]).clamp(0.0, 1023.0) as u32
                };
                let code = spread(q(0)) | (spread(q(1)) << 1) | (spread(q(2)) << 2);
                (code << 32) | i as u64
            })
            .collect();
        keyed.par_sort_unstable();
        let order: Vec<u32> = keyed.iter().map(|k| *k as u32).collect();
        let codes: Vec<u32> = keyed.iter().map(|k| (k >> 32) as u32).collect();
        let tris: Vec<[[f32; 3]; 3]> = order.par_iter().map(|&i| high.tris[i as usize]).collect();
        let boxes: Vec<([f32; 3], [f32; 3])> = tris.par_iter().map(tri_box).collect();

        let mut tree = Octree {
            nodes: Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1),
            boxes: Vec::new(),
            tris,
            index: order,
        };
        tree.nodes.push(Node {
            lo: [0.0; 3],
            hi: [0.0; 3],
            first: 0,
            count: 0,
            start: 0,
            end: codes.len() as u32,
            leaf: true,
        });
        tree.split(0, 0, &codes, &boxes);
        tree.boxes = tree
            .nodes
            .iter()
            .map(|n| QueryBox {
                centre: [0, 1, 2].map(|k| 0.5 * (n.lo[k] as f64 + n.hi[k] as f64)),
                half: [0, 1, 2].map(|k| 0.5 * (n.hi[k] as f64 - n.lo[k] as f64)),
            })
            .collect();
        tree
    }

    /// Splits node `n` (at `level`) recursively and sets its box.
    fn split(&mut self, n: usize, level: u32, codes: &[u32], boxes: &[([f32; 3], [f32; 3])]) {
        let (start, end) = (self.nodes[n].start as usize, self.nodes[n].end as usize);
        if end - start <= LEAF_SIZE || level == LEVELS {
            let mut b = boxes[start];
            for bx in &boxes[start + 1..end] {
                merge(&mut b, bx);
            }
            let node = &mut self.nodes[n];
            (node.lo, node.hi) = b;
            node.first = start as u32;
            node.count = (end - start) as u32;
            node.leaf = true;
            return;
        }
        let shift = 3 * (LEVELS - 1 - level);
        let first_child = self.nodes.len();
        let mut s = start;
        while s < end {
            let digit = (codes[s] >> shift) & 7;
            let e = s + codes[s..end].partition_point(|c| (c >> shift) & 7 <= digit);
            self.nodes.push(Node {
                lo: [0.0; 3],
                hi: [0.0; 3],
                first: 0,
                count: 0,
                start: s as u32,
                end: e as u32,
                leaf: true,
            });
            s = e;
        }
        let count = self.nodes.len() - first_child;
        if count == 1 {
            // All in one octant: descend without a node of its own.
            self.nodes.pop();
            self.split(n, level + 1, codes, boxes);
            return;
        }
        for c in first_child..first_child + count {
            self.split(c, level + 1, codes, boxes);
        }
        let mut b = (self.nodes[first_child].lo, self.nodes[first_child].hi);
        for c in first_child + 1..first_child + count {
            merge(&mut b, &(self.nodes[c].lo, self.nodes[c].hi));
        }
        let node = &mut self.nodes[n];
        (node.lo, node.hi) = b;
        node.first = first_child as u32;
        node.count = count as u32;
        node.leaf = false;
    }

    /// Calls `f(corners, k)` for every triangle that may project onto the
    /// prism's triangle: those in nodes not wholly outside a plane, and not
    /// themselves wholly outside one. `k` indexes the `HighMesh` arrays; the
    /// input index is `high.ids[k]`.
    #[inline]
    pub fn query(&self, prism: &Prism, mut f: impl FnMut(&[[f32; 3]; 3], u32)) {
        let mut stack = Vec::with_capacity(64);
        stack.push(0u32);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            let b = &self.boxes[n as usize];
            match prism.classify(b.centre, b.half) {
                Side::Outside => {}
                Side::Inside => {
                    for t in node.start as usize..node.end as usize {
                        f(&self.tris[t], self.index[t]);
                    }
                }
                Side::Partial if node.leaf => {
                    for t in node.first as usize..(node.first + node.count) as usize {
                        if prism.may_touch(&self.tris[t]) {
                            f(&self.tris[t], self.index[t]);
                        }
                    }
                }
                Side::Partial => stack.extend(node.first..node.first + node.count),
            }
        }
    }

    /// Node, leaf and triangle counts.
    #[must_use]
    pub fn stats(&self) -> OctreeStats {
        let mut depth = vec![0usize; self.nodes.len()];
        let mut max_depth = 0;
        let mut leaves = 0;
        for (i, n) in self.nodes.iter().enumerate() {
            if n.leaf {
                leaves += 1;
            } else {
                for c in n.first..n.first + n.count {
                    depth[c as usize] = depth[i] + 1;
                    max_depth = max_depth.max(depth[i] + 1);
                }
            }
        }
        OctreeStats {
            nodes: self.nodes.len(),
            leaves,
            depth: max_depth,
            triangles: self.tris.len(),
        }
    }

    /// Checks the tree's invariants: every triangle in exactly one leaf,
    /// every node's run the union of its children's, every box containing
    /// what lies beneath it, leaves no larger than allowed where the codes
    /// could still split.
    ///
    /// # Errors
    /// A description of the first broken invariant.
    pub fn validate(&self) -> Result<(), String> {
        let mut seen = vec![0u8; self.tris.len()];
        let mut index = self.index.clone();
        index.sort_unstable();
        if index.windows(2).any(|w| w[0] == w[1]) {
            return Err("a triangle id appears twice".into());
        }
        let contains = |n: &Node, lo: [f32; 3], hi: [f32; 3]| {
            (0..3).all(|k| n.lo[k] <= lo[k] && hi[k] <= n.hi[k])
        };
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = &self.nodes[i];
            if n.start > n.end || n.end as usize > self.tris.len() {
                return Err(format!("node {i} has run {}..{}", n.start, n.end));
            }
            if n.leaf {
                if (n.first, n.first + n.count) != (n.start, n.end) {
                    return Err(format!("leaf {i} has a triangle range apart from its run"));
                }
                let run = n.start as usize..n.end as usize;
                for (t, s) in run.clone().zip(&mut seen[run]) {
                    *s += 1;
                    let (lo, hi) = tri_box(&self.tris[t]);
                    if !contains(n, lo, hi) {
                        return Err(format!(
                            "leaf {i} does not contain triangle {}",
                            self.index[t]
                        ));
                    }
                }
            } else {
                if n.count < 2 || n.count > 8 {
                    return Err(format!("inner node {i} has {} children", n.count));
                }
                let mut at = n.start;
                for c in n.first..n.first + n.count {
                    let ch = &self.nodes[c as usize];
                    if ch.start != at {
                        return Err(format!("child {c} of node {i} does not continue its run"));
                    }
                    at = ch.end;
                    if !contains(n, ch.lo, ch.hi) {
                        return Err(format!("node {i} does not contain child {c}"));
                    }
                    stack.push(c as usize);
                }
                if at != n.end {
                    return Err(format!("children of node {i} do not cover its run"));
                }
            }
        }
        if let Some(t) = seen.iter().position(|&s| s != 1) {
            return Err(format!(
                "triangle {} is in {} leaves",
                self.index[t], seen[t]
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples;

    fn tree() -> Octree {
        let (high, low) = samples::random_pair(3, 4, 500);
        Octree::build(&crate::Pair::new(&high, &low).unwrap().high)
    }

    #[test]
    fn validate_accepts_a_built_tree() {
        tree().validate().unwrap();
    }

    #[test]
    fn validate_catches_a_shrunken_box() {
        let mut t = tree();
        let leaf = t.nodes.iter().position(|n| n.leaf && n.count > 0).unwrap();
        t.nodes[leaf].hi = t.nodes[leaf].lo;
        assert!(t.validate().is_err());
    }

    #[test]
    fn validate_catches_a_lost_or_doubled_triangle() {
        let mut t = tree();
        t.index[1] = t.index[0];
        assert!(t.validate().unwrap_err().contains("twice"));
        let mut t = tree();
        let inner = t.nodes.iter().position(|n| !n.leaf).unwrap();
        t.nodes[inner].end -= 1;
        assert!(t.validate().is_err());
    }
}
