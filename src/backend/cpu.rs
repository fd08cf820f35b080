//! The CPU reference rasterizer (SPEC 5 and 6), with or without the tree.
//!
//! Low triangles are baked in parallel, in the Z-order of their texels.
//! Each writes only the texels it owns (the owner map says which), so no
//! two tasks touch the same texel and the result is the same bits for any
//! thread count and any order. Within a texel the winner is the smallest
//! `(z, h)`, which does not depend on the order in which candidates arrive
//! (tree order or input order). Without the tree every pair is looked at,
//! through [`outcodes`]: a pair whose corners lie beyond one side of the
//! low triangle's depth range or texels is passed over, as the exact test
//! would pass it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use rayon::prelude::*;

use super::{candidates, Job};
use crate::input::area_vector;
use crate::limits::NONE;
use crate::map::TexelMap;
use crate::owner::Runs;
use crate::projection::{depth, LowProjection};
use crate::raster::{snap_round, snapped, Fixed, Rect, Setup};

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
    /// The texels `i` owns in each row of `rect`, where they are one run a
    /// row: then a texel in its row's run needs no owner test.
    pub(crate) runs: Option<Runs<'a>>,
    pub(crate) max_dist: f64,
    pub(crate) cull_backfaces: bool,
}

/// The bake of low triangle `i` against one high triangle: project, reject,
/// snap, scan the texels it covers within `rect`, and call `sample(t, z)`
/// at each that `i` owns with a depth in `[0, 1]`. A [`Batch`] of one,
/// for the GPU backend's pairs left to the CPU and for the tests.
#[cfg_attr(not(feature = "gpu"), allow(dead_code))]
#[inline(always)]
pub(crate) fn bake_pair(
    target: &Target<'_>,
    tri: &[[f32; 3]; 3],
    mut sample: impl FnMut(usize, f64),
) {
    let mut one = Batch::<1>::new();
    one.push(tri, 0);
    one.flush(target, |t, z, _| sample(t, z));
}

/// The candidate high triangles of one low triangle, gathered to be baked
/// `N` at a time: their corners' projections, depths and snapping are
/// independent of each other, so they run in vector registers and
/// overlap, where one pair at a time waits on each step in turn.
///
/// The steps and their order within a pair match
/// `shaders/exact_setup.wgsl` and `shaders/exact_raster.wgsl`; the
/// rejections (depth range, back face, snapping, area, texels) leave a
/// pair without samples in any order.
pub(crate) struct Batch<const N: usize> {
    len: usize,
    /// Each pair's high index.
    h: [u32; N],
    /// The corners, `[corner][axis][pair]`.
    corners: [[[f32; N]; 3]; 3],
    /// Each corner's screen position in 1/256 texel, rounded (`snap_round`),
    /// `[corner][x or y][pair]`,
    snapped: [[[f64; N]; 2]; 3],
    /// and its depth.
    z: [[f64; N]; 3],
}

impl<const N: usize> Batch<N> {
    /// An empty batch.
    pub(crate) fn new() -> Batch<N> {
        Batch {
            len: 0,
            h: [0; N],
            corners: [[[0.0; N]; 3]; 3],
            snapped: [[[0.0; N]; 2]; 3],
            z: [[0.0; N]; 3],
        }
    }

    /// Adds a pair; whether the batch is now full.
    #[inline(always)]
    pub(crate) fn push(&mut self, tri: &[[f32; 3]; 3], h: u32) -> bool {
        let k = self.len;
        for (c, corner) in tri.iter().enumerate() {
            for (a, &v) in corner.iter().enumerate() {
                self.corners[c][a][k] = v;
            }
        }
        self.h[k] = h;
        self.len += 1;
        self.len == N
    }

    /// Projects the first `n` pairs' corners: their snapped positions,
    /// not yet fixed point, and their depths.
    #[inline(always)]
    fn project(&mut self, target: &Target<'_>, n: usize) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2.
            return unsafe { self.project_avx2(target, n) };
        }
        self.project_with(target, n);
    }

    /// [`Batch::project`] in 256-bit vectors: the same operations on each
    /// corner, so the same bits (no contraction into fused multiply-adds).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn project_avx2(&mut self, target: &Target<'_>, n: usize) {
        self.project_with(target, n);
    }

    #[inline(always)]
    fn project_with(&mut self, target: &Target<'_>, n: usize) {
        let (lp, max_dist) = (target.lp, target.max_dist);
        for c in 0..3 {
            let [xs, ys, hs] = &self.corners[c];
            let [sx, sy] = &mut self.snapped[c];
            let out = sx[..n]
                .iter_mut()
                .zip(&mut sy[..n])
                .zip(&mut self.z[c][..n]);
            let corners = xs[..n].iter().zip(&ys[..n]).zip(&hs[..n]);
            for (((sx, sy), z), ((&x, &y), &h)) in out.zip(corners) {
                let (x, y, h) = lp.project([x, y, h]);
                (*sx, *sy, *z) = (snap_round(x), snap_round(y), depth(h, max_dist));
            }
        }
    }

    /// Bakes and empties the batch, calling `sample(t, z, h)` at each
    /// owned texel a pair covers with a depth in `[0, 1]`. Not inlined: a
    /// call every `N` pairs costs nothing, and inlined into the loops that
    /// gather pairs it crowds them (the brute force's loop over every
    /// high triangle ran 13% slower).
    #[inline(never)]
    pub(crate) fn flush(&mut self, target: &Target<'_>, sample: impl FnMut(usize, f64, u32)) {
        self.project(target, self.len);
        self.bake_projected(target, sample);
    }

    /// [`Batch::flush`] once the pairs are projected.
    #[inline(always)]
    fn bake_projected(&mut self, target: &Target<'_>, mut sample: impl FnMut(usize, f64, u32)) {
        let n = self.len;
        self.len = 0;
        let lp = target.lp;
        for k in 0..n {
            let z = [self.z[0][k], self.z[1][k], self.z[2][k]];
            // All corners in front of the near plane, or all clearly behind
            // the far one: no covered sample can have a depth in [0, 1]
            // (see ARCHITECTURE.md).
            if (z[0] < 0.0 && z[1] < 0.0 && z[2] < 0.0) || (z[0] > FAR && z[1] > FAR && z[2] > FAR)
            {
                continue;
            }
            if target.cull_backfaces {
                let tri = [0, 1, 2].map(|c| [0, 1, 2].map(|a| self.corners[c][a][k]));
                if area_vector(&tri).dot(lp.n) <= 0.0 {
                    continue;
                }
            }
            let fixed = |c: usize| {
                Some([
                    snapped(self.snapped[c][0][k])?,
                    snapped(self.snapped[c][1][k])?,
                ])
            };
            let (Some(a), Some(b), Some(c)) = (fixed(0), fixed(1), fixed(2)) else {
                continue;
            };
            let h = self.h[k];
            scan_pair(target, [a, b, c], z, |t, z| sample(t, z, h));
        }
    }
}

/// The texels of a pair with snapped corners `v` and corner depths `z`:
/// set up, bounded, scanned within the target's rectangle (and its owned
/// runs, or with the owner test), `sample(t, z)` at each owned texel with
/// a depth in `[0, 1]`.
#[inline(always)]
fn scan_pair(target: &Target<'_>, v: [Fixed; 3], z: [f64; 3], mut sample: impl FnMut(usize, f64)) {
    let Target {
        i,
        ref rect,
        width,
        owner,
        runs,
        ..
    } = *target;
    let Some(setup) = Setup::new(v) else {
        return;
    };
    let Some(r) = setup.texel_bounds(rect) else {
        return;
    };
    let zs = setup.order.map(|k| z[k]);
    let area = setup.area2_f64();
    let mut owned = |t: usize, e: [f64; 3]| {
        let zt = (e[0] * zs[0] + e[1] * zs[1] + e[2] * zs[2]) / area;
        if (0.0..=1.0).contains(&zt) {
            sample(t, zt);
        }
    };
    match runs {
        Some(runs) => setup.scan_runs(
            &r,
            |y| runs.row(y),
            |x, y, e| owned((y * width + x) as usize, e),
        ),
        None => setup.scan(&r, |x, y, e| {
            let t = (y * width + x) as usize;
            if owner[t] == i {
                owned(t, e);
            }
        }),
    }
}

/// Depths beyond this, at every corner, reject a pair.
const FAR: f64 = 1.0 + 1e-9;

/// The high mesh as distinct vertices (equal bits merged, within runs of
/// [`INDEX_RUN`] triangles) and each triangle's indices into them, for the
/// brute force: there every low triangle meets every high triangle, and
/// almost all are rejected by where their corners lie, which [`outcodes`]
/// then works out once per vertex rather than once per corner.
struct Indexed {
    /// The vertices' coordinates, a list per axis, so that the loop over
    /// them in [`outcodes`] runs in vector registers.
    xyz: [Vec<f32>; 3],
    tris: Vec<[u32; 3]>,
    /// The largest magnitude of any coordinate, which bounds the rounding
    /// errors of the vertices' projections in `f32` (see [`Bounds32`]).
    bound: f64,
}

/// High triangles indexed together: equal corners are merged within such
/// a run of the mesh's triangles, whose table of corners stays in cache;
/// a corner shared with another run is coded once for each, to the same
/// code. Files list neighbouring triangles near each other, so a run is
/// mostly a patch of the surface; where they do not, runs merge less and
/// code more vertices (at most three per triangle), with the same result.
const INDEX_RUN: usize = 4096;

impl Indexed {
    fn new(tris: &[[[f32; 3]; 3]]) -> Indexed {
        let runs: Vec<Indexed> = tris.par_chunks(INDEX_RUN).map(Indexed::run).collect();
        let mut xyz: [Vec<f32>; 3] = Default::default();
        let mut all = Vec::with_capacity(tris.len());
        for run in &runs {
            let first = xyz[0].len() as u32;
            all.extend(run.tris.iter().map(|t| t.map(|v| first + v)));
            for (axis, part) in xyz.iter_mut().zip(&run.xyz) {
                axis.extend_from_slice(part);
            }
        }
        Indexed {
            xyz,
            tris: all,
            bound: runs.iter().fold(0.0, |m, r| r.bound.max(m)),
        }
    }

    /// One run's distinct corners (equal bits merged), in the order they
    /// first appear.
    fn run(tris: &[[[f32; 3]; 3]]) -> Indexed {
        // A fast hash, seeded afresh by each process (SipHash took twice
        // as long).
        let mut at =
            foldhash::HashMap::with_capacity_and_hasher(2 * tris.len(), Default::default());
        let mut xyz: [Vec<f32>; 3] = Default::default();
        let tris = tris
            .iter()
            .map(|t| {
                t.map(|p| {
                    *at.entry(p.map(f32::to_bits)).or_insert_with(|| {
                        for (axis, v) in xyz.iter_mut().zip(p) {
                            axis.push(v);
                        }
                        (xyz[0].len() - 1) as u32
                    })
                })
            })
            .collect();
        let bound = xyz.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
        Indexed {
            xyz,
            tris,
            bound: f64::from(bound),
        }
    }
}

const BEFORE: u8 = 1;
const BEYOND: u8 = 2;
const LEFT: u8 = 4;
const RIGHT: u8 = 8;
const ABOVE: u8 = 16;
const BELOW: u8 = 32;

/// Where each vertex lies for `target`: a bit for each side of the depth
/// range and for each side of the target's texels, a texel or more beyond
/// them (snapping moves a corner by 1/512 texel at most). A
/// triangle whose three corners share a bit is one [`bake_pair`] would
/// leave before its first sample, so it need not be called: each bit is
/// set only where `bake_pair`'s own arithmetic is sure to reject. Its
/// depth is `(D - c) / 2D`; without the division, `D - c` (the same
/// bits) below `-2D * 1e-300` gives a negative quotient that cannot
/// round to zero, and above `2D (FAR + 1e-12)` one beyond `FAR` whatever
/// the rounding of the product and the quotient.
///
/// The projections are made in `f32`, sixteen vertices a vector with
/// AVX-512 and eight with AVX2, against bounds widened by what that
/// rounding can move them ([`Bounds32`]); for coordinates too large for
/// such bounds, in `bake_pair`'s own `f64`. The codes are written to
/// `codes` and into byte `lane` of each vertex's word in `lanes`.
fn outcodes(
    target: &Target<'_>,
    ix: &Indexed,
    codes: &mut Vec<u8>,
    lanes: &mut [u64],
    lane: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512bw")
    {
        // SAFETY: the processor has AVX-512 F and BW.
        return unsafe { outcodes_avx512(target, ix, codes, lanes, lane) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2.
        return unsafe { outcodes_avx2(target, ix, codes, lanes, lane) };
    }
    outcodes_with(target, ix, codes, lanes, lane);
}

/// [`outcodes`] in 512-bit vectors: the same operations on each vertex,
/// so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn outcodes_avx512(
    target: &Target<'_>,
    ix: &Indexed,
    codes: &mut Vec<u8>,
    lanes: &mut [u64],
    lane: usize,
) {
    outcodes_with(target, ix, codes, lanes, lane);
}

/// [`outcodes`] in 256-bit vectors: the same operations on each vertex,
/// so the same bits (no contraction into fused multiply-adds).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn outcodes_avx2(
    target: &Target<'_>,
    ix: &Indexed,
    codes: &mut Vec<u8>,
    lanes: &mut [u64],
    lane: usize,
) {
    outcodes_with(target, ix, codes, lanes, lane);
}

#[inline(always)]
fn outcodes_with(
    target: &Target<'_>,
    ix: &Indexed,
    codes: &mut Vec<u8>,
    lanes: &mut [u64],
    lane: usize,
) {
    vertex_codes(target, ix, codes);
    for (word, &c) in lanes.iter_mut().zip(codes.iter()) {
        *word |= u64::from(c) << (8 * lane);
    }
}

/// Each vertex's code into `codes`.
#[inline(always)]
fn vertex_codes(target: &Target<'_>, ix: &Indexed, codes: &mut Vec<u8>) {
    codes.clear();
    codes.resize(ix.xyz[0].len(), 0);
    let vertices = ix.xyz[0].iter().zip(&ix.xyz[1]).zip(&ix.xyz[2]);
    let code = |t: [bool; 6]| {
        (u8::from(t[0]) * BEFORE)
            | (u8::from(t[1]) * BEYOND)
            | (u8::from(t[2]) * LEFT)
            | (u8::from(t[3]) * RIGHT)
            | (u8::from(t[4]) * ABOVE)
            | (u8::from(t[5]) * BELOW)
    };
    let sides = Sides::new(target);
    let Some(b) = Bounds32::new(target, &sides, ix.bound) else {
        let (lp, d, Sides { x, y, near, far }) = (target.lp, target.max_dist, sides);
        for (out, ((&px, &py), &pz)) in codes.iter_mut().zip(vertices) {
            let (px, py, c) = lp.project([px, py, pz]);
            let t = d - c;
            *out = code([
                t < near,
                t > far,
                px < x[0],
                px > x[1],
                py < y[0],
                py > y[1],
            ]);
        }
        return;
    };
    for (out, ((&px, &py), &pz)) in codes.iter_mut().zip(vertices) {
        let d = [px - b.p0[0], py - b.p0[1], pz - b.p0[2]];
        let dot = |r: [f32; 3]| r[0] * d[0] + r[1] * d[1] + r[2] * d[2];
        let (x, y, c) = (b.s0[0] + dot(b.rx), b.s0[1] + dot(b.ry), dot(b.n));
        *out = code([
            c > b.c[1],
            c < b.c[0],
            x < b.x[0],
            x > b.x[1],
            y < b.y[0],
            y > b.y[1],
        ]);
    }
}

/// The sides [`outcodes`] codes a vertex against, from `bake_pair`'s
/// arithmetic: screen `x` and `y` beyond which a corner is a texel or more
/// outside the target's texels, and the ends of the depth range on `D - c`.
struct Sides {
    x: [f64; 2],
    y: [f64; 2],
    near: f64,
    far: f64,
}

impl Sides {
    fn new(target: &Target<'_>) -> Sides {
        let (r, d) = (target.rect, target.max_dist);
        Sides {
            x: [f64::from(r.x0) - 0.5, f64::from(r.x1) + 0.5],
            y: [f64::from(r.y0) - 0.5, f64::from(r.y1) + 0.5],
            near: -(2.0 * d) * 1e-300,
            far: (2.0 * d) * (FAR + 1e-12),
        }
    }
}

/// A target's projection in `f32` and the bounds [`outcodes`] compares its
/// vertices' projections with. A projection's `f32` rounding moves it by at
/// most `2^-21 M` from the exact value (and `f64`'s much less), where `M`
/// is its origin's magnitude plus the row's absolute values times `A + 2
/// |P0|`, with `A` the largest coordinate, and underflow below `f32`'s
/// smallest normal by less than `2^-120`: each bound is widened by `2^-18
/// M + 2^-120` and rounded outwards into `f32`, so that a side is marked
/// only where the `f64` projection is beyond it too.
struct Bounds32 {
    p0: [f32; 3],
    s0: [f32; 2],
    rx: [f32; 3],
    ry: [f32; 3],
    n: [f32; 3],
    /// Below `x[0]`: left of the texels; above `x[1]`: right of them.
    x: [f32; 2],
    y: [f32; 2],
    /// Heights `c` below `c[0]` are beyond the depth range, above `c[1]`
    /// before it.
    c: [f32; 2],
}

impl Bounds32 {
    /// `None` where the magnitudes exceed `2^100`, so far from `f32`'s
    /// largest value that nothing in the loop can overflow below it.
    fn new(target: &Target<'_>, sides: &Sides, bound: f64) -> Option<Bounds32> {
        let (lp, d) = (target.lp, target.max_dist);
        let reach = bound + 2.0 * lp.p0.abs().max_element();
        let m = |origin: f64, row: glam::DVec3| origin.abs() + row.abs().element_sum() * reach;
        let (mx, my, mc) = (m(lp.s[0].x, lp.rx), m(lp.s[0].y, lp.ry), m(0.0, lp.n));
        if [mx, my, mc]
            .iter()
            .any(|m| m.is_nan() || *m >= 2f64.powi(100))
        {
            return None;
        }
        // The absolute term covers what results below `f32`'s smallest
        // normal lose to underflow, which no relative bound does.
        let slack = |m: f64| m * 2f64.powi(-18) + 2f64.powi(-120);
        // Rounded outwards, after a nudge for the rounding of `v` itself.
        let below = |v: f64| down32(v - v.abs() * 2f64.powi(-40));
        let above = |v: f64| -down32(-v - v.abs() * 2f64.powi(-40));
        let Sides { x, y, far, .. } = *sides;
        // Before: c > D makes D - c negative and not tiny, below `near`.
        // Beyond: D - c above `far` by a relative 2^-50 stays above it
        // once rounded.
        let f = |v: glam::DVec3| v.to_array().map(|c| c as f32);
        Some(Bounds32 {
            p0: f(lp.p0),
            s0: [lp.s[0].x as f32, lp.s[0].y as f32],
            rx: f(lp.rx),
            ry: f(lp.ry),
            n: f(lp.n),
            x: [below(x[0] - slack(mx)), above(x[1] + slack(mx))],
            y: [below(y[0] - slack(my)), above(y[1] + slack(my))],
            c: [
                below(d - far * (1.0 + 2f64.powi(-50)) - slack(mc)),
                above(d + slack(mc)),
            ],
        })
    }
}

/// The largest `f32` at most `v`.
fn down32(v: f64) -> f32 {
    let f = v as f32;
    if f64::from(f) > v {
        f.next_down()
    } else {
        f
    }
}

/// Keeps the smallest `(z, h)` in a texel: the winner rule of SPEC 5.
/// Returns whether the texel had no winner before: its first hit.
#[inline(always)]
pub(crate) fn keep_min(depth: &mut f64, winner: &mut u32, z: f64, h: u32) -> bool {
    let first = *winner == NONE;
    if first || z < *depth || (z == *depth && h < *winner) {
        *depth = z;
        *winner = h;
    }
    first
}

/// Pairs baked together (see [`Batch`]).
const BATCH: usize = 64;

/// Low triangles the brute force codes the high vertices for at once: a
/// byte each in a word per vertex (see [`bake_block`]).
const LANES: usize = 8;

/// Every side marked: a lane without a low triangle, which no high
/// triangle's corners then pass.
const ALL_SIDES: u8 = BEFORE | BEYOND | LEFT | RIGHT | ABOVE | BELOW;

/// A task's buffers, kept from one low triangle (or block of them) to the
/// next.
struct Scratch {
    /// One low triangle's vertex codes (the brute force),
    codes: Vec<u8>,
    /// and the codes of a block's low triangles, a byte each per vertex.
    lanes: Vec<u64>,
    /// A batch per low triangle of a block (the tree uses the first).
    batches: [Box<Batch<BATCH>>; LANES],
}

impl Scratch {
    fn new() -> Scratch {
        Scratch {
            codes: Vec::new(),
            lanes: Vec::new(),
            batches: std::array::from_fn(|_| Box::new(Batch::new())),
        }
    }
}

/// [`keep_min`] on texel `t` of `out`; whether it was the texel's first
/// hit.
///
/// # Safety
/// Texel `t` is within the map and owned by the calling task's target:
/// no other task touches it.
#[inline(always)]
unsafe fn keep_at(out: &Out, t: usize, z: f64, h: u32) -> bool {
    // SAFETY: the caller's promise.
    unsafe { keep_min(&mut *out.depth.add(t), &mut *out.winner.add(t), z, h) }
}

/// The sample of a texel the target owns, kept where it wins.
#[inline(always)]
fn keep(out: &Out) -> impl FnMut(usize, f64, u32) + '_ {
    |t: usize, z: f64, h: u32| {
        // SAFETY: the bake samples only texels the target owns.
        unsafe { keep_at(out, t, z, h) };
    }
}

/// [`keep`], counting in `hits` the texels given their first winner.
#[inline(always)]
fn keep_counting<'a>(out: &'a Out, hits: &'a mut u64) -> impl FnMut(usize, f64, u32) + 'a {
    |t: usize, z: f64, h: u32| {
        // SAFETY: as in `keep`.
        *hits += u64::from(unsafe { keep_at(out, t, z, h) });
    }
}

/// Bakes one low triangle's texels against the tree's candidates; the
/// texels that it owns and that have a winner. With owned runs, those
/// are counted after the bake, while the runs are in cache (a count in
/// the texel loop costs it registers); without, as they are first hit.
fn bake_low(job: &Job<'_>, target: &Target<'_>, scratch: &mut Scratch, out: &Out) -> u64 {
    let batch = &mut scratch.batches[0];
    prefetch_owned(target, out);
    match target.runs {
        Some(runs) => {
            bake_candidates(job, target, batch, keep(out));
            owned_hits(target, runs, out)
        }
        None => {
            let mut hits = 0;
            bake_candidates(job, target, batch, keep_counting(out, &mut hits));
            hits
        }
    }
}

/// The tree's candidates for the target, gathered into `batch` and baked.
#[inline(always)]
fn bake_candidates(
    job: &Job<'_>,
    target: &Target<'_>,
    batch: &mut Batch<BATCH>,
    mut sample: impl FnMut(usize, f64, u32),
) {
    candidates(job, target.lp, |tri, h| {
        if batch.push(tri, h) {
            batch.flush(target, &mut sample);
        }
    });
    batch.flush(target, sample);
}

/// The texels of the target's owned runs that have a winner.
fn owned_hits(target: &Target<'_>, runs: Runs<'_>, out: &Out) -> u64 {
    runs.texels(target.width)
        .map(|run| {
            // SAFETY: the run's texels are the target's, within the map,
            // and only its task touches them.
            let winners =
                unsafe { std::slice::from_raw_parts(out.winner.add(run.start), run.len()) };
            winners.iter().filter(|&&h| h != NONE).count() as u64
        })
        .sum()
}

/// Bakes up to [`LANES`] low triangles against every high triangle that
/// the corners' codes leave (see [`outcodes`]). Each vertex's codes for
/// the block are the bytes of one word, so a high triangle is tested
/// against all of them with three loads: the lanes where the AND of its
/// corners' words is zero. Each low triangle meets its pairs in the
/// order of the high triangles, as one at a time it did. Returns the
/// texels they own that have a winner.
fn bake_block(
    job: &Job<'_>,
    ix: &Indexed,
    targets: &[Target<'_>],
    scratch: &mut Scratch,
    out: &Out,
) -> u64 {
    let Scratch {
        codes,
        lanes,
        batches,
    } = scratch;
    let empty = u64::from_le_bytes(std::array::from_fn(|k| {
        if k < targets.len() {
            0
        } else {
            ALL_SIDES
        }
    }));
    lanes.clear();
    lanes.resize(ix.xyz[0].len(), empty);
    for (k, target) in targets.iter().enumerate() {
        prefetch_owned(target, out);
        outcodes(target, ix, codes, lanes, k);
    }
    // Codes use the low six bits of a byte, so adding 0x7f to each sets
    // its top bit, without a carry, exactly where it is not zero.
    const LOW: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const TOP: u64 = 0x8080_8080_8080_8080;
    let mut hits = 0;
    for (h, c) in ix.tris.iter().enumerate() {
        // SAFETY: every index `Indexed::new` made is below the count of
        // its vertices, one word each.
        let word = |v: u32| unsafe { *lanes.get_unchecked(v as usize) };
        let shared = word(c[0]) & word(c[1]) & word(c[2]);
        let mut open = !shared.wrapping_add(LOW) & TOP;
        while open != 0 {
            let k = open.trailing_zeros() as usize / 8;
            if batches[k].push(&job.high.tris[h], job.high.ids[h]) {
                batches[k].flush(&targets[k], keep_counting(out, &mut hits));
            }
            open &= open - 1;
        }
    }
    for (batch, target) in batches.iter_mut().zip(targets) {
        batch.flush(target, keep_counting(out, &mut hits));
    }
    hits
}

/// Asks for the cache lines of the target's owned texels, depths and
/// winners, before its candidates are gathered: the samples' first reads
/// of a texel otherwise wait on memory (the map is larger than the
/// caches). Only a hint: nothing is read or written.
#[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
fn prefetch_owned(target: &Target<'_>, out: &Out) {
    #[cfg(target_arch = "x86_64")]
    if let Some(runs) = target.runs {
        for run in runs.texels(target.width) {
            prefetch_lines(out.depth.wrapping_add(run.start).cast(), run.len() * 8);
            prefetch_lines(out.winner.wrapping_add(run.start).cast(), run.len() * 4);
        }
    }
}

/// Prefetches the cache lines of the `bytes` (at least one) from `start`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn prefetch_lines(start: *const u8, bytes: usize) {
    use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
    let offset = start as usize % 64;
    let line = start.wrapping_sub(offset);
    for k in 0..(offset + bytes).div_ceil(64) {
        // SAFETY: a prefetch is only a hint; it never faults.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(line.wrapping_add(64 * k).cast()) };
    }
}

/// Bakes every owned texel on the CPU, into `spare`'s depths and winners
/// where they have room (see [`crate::Baker::recycle`]). Returns the map
/// and its hits (owned texels with a winner), counted by each task for
/// its own texels (see [`bake_low`]): no pass over the map after the
/// bake.
#[must_use]
pub(crate) fn bake(job: &Job<'_>, spare: Option<(Vec<f64>, Vec<u32>)>) -> (TexelMap, u64) {
    let setup = job.setup;
    let (width, height) = (setup.width, setup.height);
    let n = width as usize * height as usize;
    let (depth_buf, winner) = spare.unzip();
    let (mut depth_buf, mut winner) = rayon::join(
        || crate::buffers::refilled(depth_buf, n, f64::NAN),
        || crate::buffers::refilled(winner, n, NONE),
    );
    let out = Out {
        depth: depth_buf.as_mut_ptr(),
        winner: winner.as_mut_ptr(),
    };
    let lows = setup.projections.len();
    let done = AtomicU64::new(0);
    let finished = |count: u64| {
        let d = done.fetch_add(count, Ordering::Relaxed) + count;
        if (d - count) / 64 != d / 64 {
            (job.progress)(d);
        }
    };
    // Borrowed whole: the closure must capture the Sync wrapper, not its fields.
    let out = &out;
    let target = |k: usize| {
        let i = setup.order[k] as usize;
        let (Ok(lp), Some(rect)) = (&setup.projections[i], setup.rects[i]) else {
            return None;
        };
        Some(Target {
            lp,
            i: i as u32,
            rect,
            width,
            owner: &setup.owner,
            runs: setup.runs.of(i),
            max_dist: job.max_dist,
            cull_backfaces: job.cull_backfaces,
        })
    };
    let hits: u64 = match job.tree {
        Some(_) => (0..lows)
            .into_par_iter()
            .map_init(Scratch::new, |scratch, k| {
                let hits = target(k).map_or(0, |t| bake_low(job, &t, scratch, out));
                finished(1);
                hits
            })
            .sum(),
        None => {
            let ix = Indexed::new(&job.high.tris);
            (0..lows.div_ceil(LANES))
                .into_par_iter()
                .map_init(Scratch::new, |scratch, b| {
                    let ks = b * LANES..(b * LANES + LANES).min(lows);
                    let targets: Vec<Target<'_>> = ks.clone().filter_map(target).collect();
                    let hits = bake_block(job, &ix, &targets, scratch, out);
                    finished(ks.len() as u64);
                    hits
                })
                .sum()
        }
    };
    (job.progress)(lows as u64);
    let map = TexelMap {
        width,
        height,
        max_dist: job.max_dist,
        owner: Arc::clone(&setup.owner),
        winner,
        depth: depth_buf,
    };
    (map, hits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::LowTri;

    /// A small generator for the test's coordinates.
    struct Rng(u64);

    impl Rng {
        fn unit(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }

        /// A random low triangle over the unit square (a fixed UV
        /// triangle), projected, and its texels; `None` where it has none.
        fn low(&mut self, width: u32, height: u32) -> Option<(LowProjection, Rect)> {
            let mut p = || [self.unit(), self.unit(), 0.2 * self.unit()];
            let low = LowTri {
                p: [p(), p(), p()],
                uv: [[0.1, 0.1], [0.9, 0.2], [0.3, 0.8]],
            };
            let lp = LowProjection::new(&low, width, height).ok()?;
            let rect = lp.texel_rect(width, height)?;
            Some((lp, rect))
        }
    }

    /// A batch bakes what its pairs baked one at a time do, with the vector
    /// projection and the plain one, across every way a pair is rejected:
    /// beyond the depth range, back faces, corners beyond the snapping's
    /// limit or not finite, zero snapped area, no texel centre.
    #[test]
    fn a_batch_bakes_as_its_pairs_one_at_a_time() {
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let (width, height) = (48u32, 48u32);
        let owner = vec![0u32; (width * height) as usize];
        let mut kinds = [0u32; 4];
        for round in 0..120 {
            let Some((lp, rect)) = rng.low(width, height) else {
                continue;
            };
            let target = Target {
                lp: &lp,
                i: 0,
                rect,
                width,
                owner: &owner,
                runs: None,
                max_dist: 0.02 + 0.2 * rng.unit() as f64,
                cull_backfaces: round % 2 == 1,
            };
            let tris: Vec<[[f32; 3]; 3]> = (0..150)
                .map(|k| {
                    let base = [rng.unit(), rng.unit(), 0.4 * rng.unit() - 0.2];
                    let mut t = [0, 1, 2].map(|_| base.map(|b| b + 0.1 * (rng.unit() - 0.5)));
                    match k % 10 {
                        0 => t[1][0] = 3e18,
                        1 => t[2][1] = f32::NAN,
                        2 => t[2] = t[1],
                        _ => {}
                    }
                    t
                })
                .collect();
            let mut one = Vec::new();
            for (h, t) in tris.iter().enumerate() {
                let before = one.len();
                bake_pair(&target, t, |t, z| one.push((t, z.to_bits(), h as u32)));
                kinds[(h % 10).min(3)] += (one.len() > before) as u32;
            }
            for plain in [false, true] {
                let mut batch = Box::new(Batch::<16>::new());
                let mut many = Vec::new();
                let mut flush = |b: &mut Batch<16>| {
                    let sample = |t, z: f64, h| many.push((t, z.to_bits(), h));
                    if plain {
                        b.project_with(&target, b.len);
                        b.bake_projected(&target, sample);
                    } else {
                        b.flush(&target, sample);
                    }
                };
                for (h, t) in tris.iter().enumerate() {
                    if batch.push(t, h as u32) {
                        flush(&mut batch);
                    }
                }
                flush(&mut batch);
                assert_eq!(one, many, "round {round}, plain projection {plain}");
            }
        }
        // The pairs with a corner far off, not finite or doubled bake
        // nothing; the others do.
        assert_eq!(kinds[..3], [0, 0, 0]);
        assert!(kinds[3] > 500, "{kinds:?}");
    }

    type OutcodesFn = fn(&Target<'_>, &Indexed, &mut Vec<u8>, &mut [u64], usize);

    /// Every pair the brute force skips by its corners' codes is one that
    /// `bake_pair` leaves without a sample; and it skips most of them.
    #[test]
    fn outcodes_skip_only_pairs_without_samples() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (width, height) = (64u32, 64u32);
        let owner = vec![0u32; (width * height) as usize];
        let (mut skipped, mut sampled) = (0, 0);
        let mut differ = 0;
        for _ in 0..300 {
            let Some((lp, rect)) = rng.low(width, height) else {
                continue;
            };
            let max_dist = 0.02 + 0.1 * rng.unit() as f64;
            let target = Target {
                lp: &lp,
                i: 0,
                rect,
                width,
                owner: &owner,
                runs: None,
                max_dist,
                cull_backfaces: false,
            };
            // Small high triangles near the low one and across its
            // borders, some at exactly the heights the depth range ends at.
            let tris: Vec<[[f32; 3]; 3]> = (0..400)
                .map(|k| {
                    let base = [rng.unit(), rng.unit(), 0.3 * rng.unit() - 0.05];
                    let mut corner = |_| {
                        let v = base.map(|b| b + 0.05 * (rng.unit() - 0.5));
                        let (x, y, c) = lp.project(v);
                        // Onto the height D (depth 0) or -D (depth 1), or
                        // the left or lower bound of the codes.
                        let (shift, dir) = match k % 7 {
                            0 => (max_dist - c, lp.n),
                            1 => (-max_dist - c, lp.n),
                            2 => (f64::from(rect.x0) - 0.5 - x, lp.rx / lp.rx.length_squared()),
                            3 => (f64::from(rect.y1) + 0.5 - y, lp.ry / lp.ry.length_squared()),
                            _ => (0.0, glam::DVec3::ZERO),
                        };
                        std::array::from_fn(|a| v[a] + (shift * dir[a]) as f32)
                    };
                    [corner(0), corner(1), corner(2)]
                })
                .collect();
            let ix = Indexed::new(&tris);
            // The codes, also given to one byte (the sixth) of each
            // vertex's word, whose other bytes are left as they were.
            let coded = |ix: &Indexed, f: OutcodesFn| {
                const OTHERS: u64 = 0x3f3f_003f_3f3f_3f3f;
                let (mut codes, mut words) = (Vec::new(), vec![OTHERS; ix.xyz[0].len()]);
                f(&target, ix, &mut codes, &mut words, 5);
                assert_eq!(codes.len(), words.len());
                for (w, &c) in words.iter().zip(&codes) {
                    assert_eq!(*w, OTHERS | u64::from(c) << 40);
                }
                codes
            };
            let codes = coded(&ix, outcodes);
            // The vector path where the processor has one, and the plain.
            assert_eq!(codes, coded(&ix, outcodes_with));
            // The `f32` codes mark a side only where `bake_pair`'s `f64`
            // projection (taken for coordinates without a bound) is
            // beyond it, and miss one only within a hair of it.
            let exact = Indexed {
                bound: f64::INFINITY,
                ..ix
            };
            let plain = coded(&exact, outcodes);
            for (v, (c, e)) in codes.iter().zip(&plain).enumerate() {
                assert_eq!(c & !e, 0, "an f32 code {c:#b} beyond the f64 {e:#b}");
                if c != e {
                    let (x, y, h) = lp.project(exact.xyz.each_ref().map(|axis| axis[v]));
                    let Sides {
                        x: [x0, x1],
                        y: [y0, y1],
                        ..
                    } = Sides::new(&target);
                    let gap =
                        [x - x0, x - x1, y - y0, y - y1, h - max_dist, h + max_dist].map(f64::abs);
                    assert!(gap.iter().any(|&g| g < 1e-2), "{c:#b} {e:#b} {gap:?}");
                    differ += 1;
                }
            }
            let ix = exact;
            for (t, c) in tris.iter().zip(&ix.tris) {
                let mut n = 0;
                bake_pair(&target, t, |_, _| n += 1);
                let code = codes[c[0] as usize] & codes[c[1] as usize] & codes[c[2] as usize];
                if code != 0 {
                    assert_eq!(n, 0, "a skipped pair has samples: {t:?}");
                    skipped += 1;
                } else if n > 0 {
                    sampled += 1;
                }
            }
        }
        assert!(
            sampled > 1000 && skipped > 5 * sampled,
            "{skipped} {sampled}"
        );
        assert!(differ > 1000, "{differ}");
    }

    /// Coordinates beyond what the `f32` bounds can hold leave the codes
    /// to `bake_pair`'s `f64`.
    #[test]
    fn outcodes_of_huge_coordinates_are_made_in_f64() {
        let mut rng = Rng(7);
        let (lp, rect) = std::iter::repeat_with(|| rng.low(64, 64))
            .flatten()
            .next()
            .unwrap();
        let owner = vec![0u32; 64 * 64];
        let target = Target {
            lp: &lp,
            i: 0,
            rect,
            width: 64,
            owner: &owner,
            runs: None,
            max_dist: 0.05,
            cull_backfaces: false,
        };
        let sides = Sides::new(&target);
        assert!(Bounds32::new(&target, &sides, 1.0).is_some());
        assert!(Bounds32::new(&target, &sides, 1e20).is_some());
        assert!(Bounds32::new(&target, &sides, 1e35).is_none());
        assert!(Bounds32::new(&target, &sides, f64::INFINITY).is_none());
        assert!(Indexed::new(&[[[3e34, 0.0, 0.0]; 3]]).bound == 3e34f32 as f64);
    }

    #[test]
    fn indexed_merges_equal_corners_only() {
        let a = [0.0, 1.0, 2.0];
        let b = [0.0, 1.0, 2.5];
        let z = [-0.0, 1.0, 2.0];
        let ix = Indexed::new(&[[a, b, z], [b, a, a]]);
        assert_eq!(ix.tris, vec![[0, 1, 2], [1, 0, 0]]);
        assert_eq!(ix.xyz[2], vec![2.0, 2.5, 2.0]);
        // Within a run of triangles only: the next run's corners are its
        // own, and every triangle keeps its coordinates.
        let tris = vec![[a, b, z]; INDEX_RUN + 10];
        let ix = Indexed::new(&tris);
        assert_eq!(ix.xyz[0].len(), 6);
        assert_eq!(ix.tris[INDEX_RUN - 1], [0, 1, 2]);
        assert_eq!(ix.tris[INDEX_RUN], [3, 4, 5]);
        for (t, c) in tris.iter().zip(&ix.tris) {
            let at = |v: u32| ix.xyz.each_ref().map(|axis| axis[v as usize].to_bits());
            assert_eq!(t.map(|p| p.map(f32::to_bits)), c.map(at));
        }
    }

    /// A triangle's owned runs give the samples its owner test gives.
    #[test]
    fn owned_runs_bake_as_the_owner_test() {
        let (mut pairs, mut samples) = (0, 0);
        for seed in 0..6 {
            let (high, low) = crate::samples::adversarial_pair(seed, 300);
            let pair = crate::Pair::new(&high, &low).unwrap();
            let setup = crate::LowSetup::new(&pair.low, 48, 48);
            for (i, lp) in setup.projections.iter().enumerate() {
                let (Ok(lp), Some(rect)) = (lp, setup.rects[i]) else {
                    continue;
                };
                let Some(runs) = setup.runs.of(i) else {
                    continue;
                };
                let mut target = Target {
                    lp,
                    i: i as u32,
                    rect,
                    width: 48,
                    owner: &setup.owner,
                    runs: Some(runs),
                    max_dist: pair.default_max_dist(),
                    cull_backfaces: false,
                };
                for tri in &pair.high.tris {
                    let mut by_runs = Vec::new();
                    bake_pair(&target, tri, |t, z| by_runs.push((t, z.to_bits())));
                    target.runs = None;
                    let mut by_owner = Vec::new();
                    bake_pair(&target, tri, |t, z| by_owner.push((t, z.to_bits())));
                    target.runs = Some(runs);
                    assert_eq!(by_runs, by_owner, "seed {seed}, low {i}");
                    pairs += 1;
                    samples += by_runs.len();
                }
            }
        }
        assert!(pairs > 10_000 && samples > 1000, "{pairs} {samples}");
    }
}
