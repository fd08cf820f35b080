//! The paper's culling tree: an octree over the high triangles.
//!
//! Built from Morton codes: each triangle's centroid is quantised to a
//! 2^10 grid over the mesh's bounding box, the triangles are sorted by code
//! (in parallel), and a node at level `l` is a run of triangles sharing the
//! first `3 l` bits. A node splits into its (up to eight) non-empty octants
//! while it holds more than [`LEAF_SIZE`] triangles (8 and 16 were measured
//! slower: more node tests per query). Node boxes are the tight boxes of
//! their triangles (a loose octree), so the tree culls better than the
//! octant cells.

use rayon::prelude::*;

use super::tree::{corner_box, query_box, Node, Tree, TreeKind};
use crate::input::HighMesh;

/// Largest number of triangles in a leaf (unless the codes run out).
pub const LEAF_SIZE: usize = 32;
const LEVELS: u32 = 10;

fn spread(v: u32) -> u64 {
    let mut x = v as u64 & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

fn merge(a: &mut ([f32; 3], [f32; 3]), b: &([f32; 3], [f32; 3])) {
    for k in 0..3 {
        a.0[k] = a.0[k].min(b.0[k]);
        a.1[k] = a.1[k].max(b.1[k]);
    }
}

/// The Morton code of each triangle's centroid, sorted, with its index.
fn sorted_codes(high: &HighMesh) -> Vec<u64> {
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
    keyed
}

/// The builder's state: nodes with `f32` boxes, turned into query boxes
/// once the splitting is done.
struct Builder<'a> {
    nodes: Vec<Node>,
    bounds: Vec<([f32; 3], [f32; 3])>,
    codes: &'a [u32],
    boxes: &'a [([f32; 3], [f32; 3])],
}

/// Builds the octree over every triangle of `high`.
#[must_use]
pub(crate) fn build(high: &HighMesh) -> Tree {
    let keyed = sorted_codes(high);
    let index: Vec<u32> = keyed.iter().map(|k| *k as u32).collect();
    let codes: Vec<u32> = keyed.iter().map(|k| (k >> 32) as u32).collect();
    let tris: Vec<[[f32; 3]; 3]> = index.par_iter().map(|&i| high.tris[i as usize]).collect();
    let boxes: Vec<([f32; 3], [f32; 3])> = tris.par_iter().map(corner_box).collect();
    let mut b = Builder {
        nodes: Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1),
        bounds: Vec::new(),
        codes: &codes,
        boxes: &boxes,
    };
    b.push(0, codes.len());
    b.split(0, 0);
    let mut nodes = b.nodes;
    for (n, &(lo, hi)) in nodes.iter_mut().zip(&b.bounds) {
        (n.centre, n.half) = query_box(lo, hi);
    }
    Tree {
        kind: TreeKind::Octree,
        nodes,
        tris,
        index,
        ids: Vec::new(),
        corners: Default::default(),
    }
}

impl Builder<'_> {
    fn push(&mut self, start: usize, end: usize) {
        self.nodes.push(Node {
            centre: [0.0; 3],
            half: [0.0; 3],
            first: 0,
            count: 0,
            start: start as u32,
            end: end as u32,
        });
        self.bounds.push(([0.0; 3], [0.0; 3]));
    }

    /// Splits node `n` (at `level`) recursively and sets its box.
    fn split(&mut self, n: usize, level: u32) {
        let (start, end) = (self.nodes[n].start as usize, self.nodes[n].end as usize);
        if end - start <= LEAF_SIZE || level == LEVELS {
            let mut b = self.boxes[start];
            for bx in &self.boxes[start + 1..end] {
                merge(&mut b, bx);
            }
            self.bounds[n] = b;
            return;
        }
        let shift = 3 * (LEVELS - 1 - level);
        let first_child = self.nodes.len();
        let mut s = start;
        while s < end {
            let digit = (self.codes[s] >> shift) & 7;
            let e = s + self.codes[s..end].partition_point(|c| (c >> shift) & 7 <= digit);
            self.push(s, e);
            s = e;
        }
        let count = self.nodes.len() - first_child;
        if count == 1 {
            // All in one octant: descend without a node of its own.
            self.nodes.pop();
            self.bounds.pop();
            self.split(n, level + 1);
            return;
        }
        for c in first_child..first_child + count {
            self.split(c, level + 1);
        }
        let mut b = self.bounds[first_child];
        for c in first_child + 1..first_child + count {
            merge(&mut b, &self.bounds[c]);
        }
        self.bounds[n] = b;
        self.nodes[n].first = first_child as u32;
        self.nodes[n].count = count as u32;
    }
}
