//! A BVH as the culling tree, next to the paper's octree: the same prism
//! test on node boxes, the same triangles out.
//!
//! `obvhs` builds the hierarchy (PLOC over Morton-sorted boxes, with
//! reinsertion); this module only lays it out in the shape of
//! [`super::Tree`]: the triangles reordered so that every subtree is one
//! contiguous run (a node wholly inside the prism hands out its run without
//! descending), and the node boxes recomputed from the triangles themselves
//! (obvhs's own boxes can miss a corner by rounding, which a conservative
//! cull cannot allow).

use std::time::Duration;

use obvhs::bvh2::Bvh2;

use super::tree::{corner_box, query_box, Node, Tree, TreeKind};
use crate::input::HighMesh;

/// Largest number of triangles in a leaf.
pub const BVH_LEAF_SIZE: u32 = 16;

/// Builds the hierarchy over every triangle of `high`.
#[must_use]
pub(crate) fn build(high: &HighMesh) -> Tree {
    let mut out = Tree {
        kind: TreeKind::Bvh,
        nodes: Vec::new(),
        tris: Vec::with_capacity(high.tris.len()),
        index: Vec::with_capacity(high.tris.len()),
        ids: Vec::new(),
        corners: Default::default(),
    };
    if high.tris.is_empty() {
        return out;
    }
    let prims = high.obvhs_triangles();
    let params = obvhs::BvhBuildParams {
        max_prims_per_leaf: BVH_LEAF_SIZE,
        ..obvhs::BvhBuildParams::very_fast_build()
    };
    let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(&prims, params, &mut Duration::default());
    let order = lay_out(&bvh, high, &mut out);
    fill_boxes(&mut out, &order);
    out
}

/// Depth-first order of obvhs's nodes, so that each subtree's triangles
/// are contiguous; children get adjacent slots. Returns the order in which
/// slots were visited (parents before children).
fn lay_out(bvh: &Bvh2, high: &HighMesh, out: &mut Tree) -> Vec<usize> {
    let blank = Node {
        centre: [0.0; 3],
        half: [0.0; 3],
        first: 0,
        count: 0,
        start: 0,
        end: 0,
    };
    out.nodes.push(blank);
    let mut stack = vec![(0usize, 0usize)];
    let mut order = Vec::with_capacity(bvh.nodes.len());
    while let Some((src, dst)) = stack.pop() {
        let n = &bvh.nodes[src];
        order.push(dst);
        if n.prim_count > 0 {
            let start = out.tris.len() as u32;
            for &p in &bvh.primitive_indices
                [n.first_index as usize..(n.first_index + n.prim_count) as usize]
            {
                out.tris.push(high.tris[p as usize]);
                out.index.push(p);
            }
            let node = &mut out.nodes[dst];
            (node.start, node.end) = (start, out.tris.len() as u32);
        } else {
            let child = out.nodes.len();
            (out.nodes[dst].first, out.nodes[dst].count) = (child as u32, 2);
            out.nodes.extend([blank, blank]);
            // The second child is visited after the whole first subtree,
            // so triangles stay in depth-first order.
            stack.push((n.first_index as usize + 1, child + 1));
            stack.push((n.first_index as usize, child));
        }
    }
    order
}

/// Children before parents: each inner node's run and every exact box.
fn fill_boxes(out: &mut Tree, order: &[usize]) {
    let mut boxes = vec![([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]); out.nodes.len()];
    for &dst in order.iter().rev() {
        let n = out.nodes[dst];
        let b = if n.is_leaf() {
            corner_box(out.tris[n.run()].iter().flatten())
        } else {
            let (c0, c1) = (n.first as usize, n.first as usize + 1);
            out.nodes[dst].start = out.nodes[c0].start.min(out.nodes[c1].start);
            out.nodes[dst].end = out.nodes[c0].end.max(out.nodes[c1].end);
            corner_box([&boxes[c0].0, &boxes[c0].1, &boxes[c1].0, &boxes[c1].1])
        };
        boxes[dst] = b;
        (out.nodes[dst].centre, out.nodes[dst].half) = query_box(b.0, b.1);
    }
}
