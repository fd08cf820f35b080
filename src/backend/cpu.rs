//! The CPU reference rasterizer (SPEC 5 and 6), with or without the tree.
//!
//! Low triangles are baked in parallel. Each writes only the texels it owns
//! (the owner map says which), so no two tasks touch the same texel and the
//! result is the same bits for any thread count. Within a
//! texel the winner is the smallest `(z, h)`, which does not depend on the
//! order in which candidates arrive (tree order or input order).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use rayon::prelude::*;

use super::{candidates, Job};
use crate::input::area_vector;
use crate::limits::NONE;
use crate::map::TexelMap;
use crate::projection::{depth, LowProjection};
use crate::raster::{snap2, Rect, Setup};

/// The output buffers, shared by the tasks. Each texel is written only by
/// the task of its owner.
struct Out {
    depth: *mut f64,
    winner: *mut u32,
}

// SAFETY: tasks write disjoint texels (see `bake`); the pointers outlive them.
unsafe impl Sync for Out {}
unsafe impl Send for Out {}

/// One low triangle as [`bake_pair`] sees it: its projection, index and
/// texel rectangle, the owner map, and the bake's parameters.
pub(crate) struct Target<'a> {
    pub(crate) lp: &'a LowProjection,
    pub(crate) i: u32,
    pub(crate) rect: Rect,
    pub(crate) width: u32,
    pub(crate) owner: &'a [u32],
    pub(crate) max_dist: f64,
    pub(crate) cull_backfaces: bool,
}

/// The bake of low triangle `i` against one high triangle: project, reject,
/// snap, scan the texels it covers within `rect`, and call `sample(t, z)`
/// at each that `i` owns with a depth in `[0, 1]`.
///
/// The ordering of steps matches `shaders/exact_setup.wgsl` and
/// `shaders/exact_raster.wgsl`.
#[inline(always)]
pub(crate) fn bake_pair(
    target: &Target<'_>,
    tri: &[[f32; 3]; 3],
    mut sample: impl FnMut(usize, f64),
) {
    let Target {
        lp,
        i,
        ref rect,
        width,
        owner,
        max_dist,
        cull_backfaces,
    } = *target;
    let p = tri.map(|v| lp.project(v));
    let z = p.map(|q| depth(q.2, max_dist));
    // All corners in front of the near plane, or all clearly behind the far
    // one: no covered sample can have a depth in [0, 1] (see ARCHITECTURE.md).
    if (z[0] < 0.0 && z[1] < 0.0 && z[2] < 0.0)
        || (z[0] > 1.0 + 1e-9 && z[1] > 1.0 + 1e-9 && z[2] > 1.0 + 1e-9)
    {
        return;
    }
    if cull_backfaces && area_vector(tri).dot(lp.n) <= 0.0 {
        return;
    }
    let (Some(a), Some(b), Some(c)) = (
        snap2([p[0].0, p[0].1]),
        snap2([p[1].0, p[1].1]),
        snap2([p[2].0, p[2].1]),
    ) else {
        return;
    };
    let Some(setup) = Setup::new([a, b, c]) else {
        return;
    };
    let Some(r) = setup.texel_bounds(rect) else {
        return;
    };
    let zs = setup.order.map(|k| z[k]);
    let area = setup.area2() as f64;
    setup.scan(&r, |x, y, e| {
        let t = (y * width + x) as usize;
        if owner[t] != i {
            return;
        }
        let zt = (e[0] * zs[0] + e[1] * zs[1] + e[2] * zs[2]) / area;
        if (0.0..=1.0).contains(&zt) {
            sample(t, zt);
        }
    });
}

/// Keeps the smallest `(z, h)` in a texel: the winner rule of SPEC 5.
#[inline(always)]
pub(crate) fn keep_min(depth: &mut f64, winner: &mut u32, z: f64, h: u32) {
    if *winner == NONE || z < *depth || (z == *depth && h < *winner) {
        *depth = z;
        *winner = h;
    }
}

/// Bakes every owned texel on the CPU.
#[must_use]
pub(crate) fn bake(job: &Job<'_>) -> TexelMap {
    let setup = job.setup;
    let (width, height) = (setup.width, setup.height);
    let n = width as usize * height as usize;
    let (mut depth_buf, mut winner) = rayon::join(
        || crate::buffers::filled(n, f64::NAN),
        || crate::buffers::filled(n, NONE),
    );
    let out = Out {
        depth: depth_buf.as_mut_ptr(),
        winner: winner.as_mut_ptr(),
    };
    let done = AtomicU64::new(0);
    // Borrowed whole: the closure must capture the Sync wrapper, not its fields.
    let out = &out;
    (0..setup.projections.len()).into_par_iter().for_each(|k| {
        let i = setup.order[k] as usize;
        let (Ok(lp), Some(rect)) = (&setup.projections[i], setup.rects[i]) else {
            return;
        };
        let target = Target {
            lp,
            i: i as u32,
            rect,
            width,
            owner: &setup.owner,
            max_dist: job.max_dist,
            cull_backfaces: job.cull_backfaces,
        };
        candidates(job, lp, |tri, k| {
            let h = job.high.ids[k as usize];
            bake_pair(&target, tri, |t, z| {
                // SAFETY: texel t is owned by i, and only the task of i
                // touches it.
                unsafe { keep_min(&mut *out.depth.add(t), &mut *out.winner.add(t), z, h) }
            });
        });
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        if d % 64 == 0 {
            (job.progress)(d);
        }
    });
    (job.progress)(setup.projections.len() as u64);
    TexelMap {
        width,
        height,
        max_dist: job.max_dist,
        owner: Arc::clone(&setup.owner),
        winner,
        depth: depth_buf,
    }
}
