//! Culling (SPEC 7): which high triangles may project onto a low triangle.
//!
//! For low triangle `i`, a [`Prism`] of five planes: three through its edges
//! perpendicular to it (the paper's), and the caps `c = +D` and `c = -D`
//! (ours). Anything wholly outside one plane cannot reach a texel that `i`
//! owns. The planes are written in screen units (texels) and heights, so
//! their safety margins are stated in the units that snapping moves things
//! by. A [`Tree`], built as the paper's octree or as a BVH, applies the test
//! to whole nodes.

mod bvh;
mod octree;
mod tree;

pub(crate) use tree::Node;
pub use tree::{Tree, TreeKind, TreeStats};

use glam::DVec3;

use crate::projection::LowProjection;

/// How far outside an edge plane, in texels, a point must lie to be culled.
/// Snapping moves a low and a high vertex by up to `sqrt(2)/512` texel each;
/// this is four times their sum.
pub const EDGE_MARGIN_TEXELS: f64 = 1.0 / 45.0;

/// One plane of a prism: `f(P) = g . P + g0`, inside where `f >= -margin`.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    g: DVec3,
    g_abs: DVec3,
    g0: f64,
    margin: f64,
}

impl Plane {
    fn new(g: DVec3, g0: f64, margin: f64) -> Plane {
        Plane {
            g,
            g_abs: g.abs(),
            g0,
            margin,
        }
    }

    #[inline(always)]
    fn eval(&self, p: [f32; 3]) -> f64 {
        self.g.x * p[0] as f64 + self.g.y * p[1] as f64 + self.g.z * p[2] as f64 + self.g0
    }
}

/// Where a box lies relative to a prism.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Wholly outside one plane: nothing in it can project onto the triangle.
    Outside,
    /// Wholly inside every plane: everything in it needs the exact test.
    Inside,
    /// Neither.
    Partial,
}

/// A set of a prism's planes, a bit each (at most five).
pub(crate) type PlaneMask = u8;

/// The five culling planes of one low triangle for a given `D`.
#[derive(Clone, Debug)]
pub struct Prism {
    planes: Vec<Plane>,
    /// The planes again, a lane each, for [`Prism::straddled_avx2`].
    lanes: Lanes,
}

/// A prism's planes as arrays of their terms, plane `k` in lane `k`; the
/// lanes beyond the last plane are zeros (and never asked about).
#[derive(Clone, Debug, Default)]
struct Lanes {
    g: [[f64; 8]; 3],
    g_abs: [[f64; 8]; 3],
    g0: [f64; 8],
    margin: [f64; 8],
}

impl Lanes {
    fn new(planes: &[Plane]) -> Lanes {
        let mut l = Lanes::default();
        for (k, p) in planes.iter().enumerate() {
            for a in 0..3 {
                l.g[a][k] = p.g[a];
                l.g_abs[a][k] = p.g_abs[a];
            }
            (l.g0[k], l.margin[k]) = (p.g0, p.margin);
        }
        l
    }
}

impl Prism {
    /// Builds the prism of `lp` for displacements within `[-D, D]`; `scale`
    /// bounds the magnitude of the coordinates tested (for rounding margins).
    #[must_use]
    pub fn new(lp: &LowProjection, max_dist: f64, scale: f64) -> Prism {
        let rel = 1e-9 * (scale + lp.p0.abs().max_element());
        let mut planes = Vec::with_capacity(5);
        let s = lp.s;
        let area = (s[1] - s[0]).perp_dot(s[2] - s[0]);
        // An unsnapped triangle of zero area has no inside to speak of: only
        // the caps cull for it.
        if area != 0.0 && area.is_finite() {
            for k in 0..3 {
                let (a, b) = (s[k], s[(k + 1) % 3]);
                let e = b - a;
                // Inward normal: towards the third vertex.
                let mut n2 = glam::DVec2::new(-e.y, e.x) / e.length();
                if area < 0.0 {
                    n2 = -n2;
                }
                if !n2.is_finite() {
                    continue;
                }
                // f(P) = n2 . (S0 + R (P - P0) - a)
                let g = lp.rx * n2.x + lp.ry * n2.y;
                let g0 = n2.dot(s[0] - a) - g.dot(lp.p0);
                // Rounding scales with the terms, not with g: the rows can
                // nearly cancel along an edge (a UV corner at 1e12 beside
                // others near 0, found by fuzzing), and g then carries their
                // rounding, times the coordinates' magnitude.
                let terms = lp.rx.abs() * n2.x.abs() + lp.ry.abs() * n2.y.abs();
                let margin = EDGE_MARGIN_TEXELS
                    + rel * terms.element_sum()
                    + 1e-9 * (s[0].abs().max_element() + a.abs().max_element());
                if g.is_finite() && g0.is_finite() {
                    planes.push(Plane::new(g, g0, margin));
                }
            }
        }
        // Caps: D - c >= 0 and c + D >= 0, with c = N . (P - P0).
        let m = 1e-6 * max_dist + rel;
        let np0 = lp.n.dot(lp.p0);
        planes.push(Plane::new(-lp.n, max_dist + np0, m));
        planes.push(Plane::new(lp.n, max_dist - np0, m));
        let lanes = Lanes::new(&planes);
        Prism { planes, lanes }
    }

    /// Classifies the box of centre `c` and half extent `h`.
    #[inline]
    #[must_use]
    pub fn classify(&self, c: [f64; 3], h: [f64; 3]) -> Side {
        match self.straddled(c, h, self.all_planes()) {
            None => Side::Outside,
            Some(0) => Side::Inside,
            Some(_) => Side::Partial,
        }
    }

    /// Whether a triangle may project onto the low triangle: `false` only
    /// when all three corners lie outside one plane.
    #[inline]
    #[must_use]
    pub fn may_touch(&self, t: &[[f32; 3]; 3]) -> bool {
        self.may_touch_within(t, self.all_planes())
    }

    /// Every plane, a bit each: bit `k` for plane `k`.
    #[inline]
    pub(crate) fn all_planes(&self) -> PlaneMask {
        (1 << self.planes.len()) - 1
    }

    /// The box of centre `c` and half extent `h` against the planes in
    /// `mask`: `None` when it lies wholly outside one of them, else those
    /// of them it is not wholly inside. A box inside a plane holds boxes
    /// and triangles inside it too, so a walk down a tree tests at each
    /// node only the planes its parent straddled (0: none left, everything
    /// below is inside).
    #[inline]
    #[must_use]
    pub(crate) fn straddled(&self, c: [f64; 3], h: [f64; 3], mask: PlaneMask) -> Option<PlaneMask> {
        let (c, h) = (DVec3::from(c), DVec3::from(h));
        let mut left = mask;
        let mut out = 0;
        while left != 0 {
            let k = left.trailing_zeros() as usize;
            left &= left - 1;
            let p = &self.planes[k];
            let mid = p.g.dot(c) + p.g0;
            let reach = p.g_abs.dot(h);
            if mid + reach < -p.margin {
                return None;
            }
            if mid - reach < p.margin {
                out |= 1 << k;
            }
        }
        Some(out)
    }

    /// [`Prism::straddled`] for every plane at once, four a vector: the
    /// same products and sums for each plane, so the same answers, without
    /// a branch a plane.
    ///
    /// # Safety
    /// The processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(crate) unsafe fn straddled_avx2(
        &self,
        c: [f64; 3],
        h: [f64; 3],
        mask: PlaneMask,
    ) -> Option<PlaneMask> {
        use std::arch::x86_64::*;
        let l = &self.lanes;
        let (mut outside, mut straddled) = (0, 0);
        for half in [0, 4] {
            // SAFETY: each array holds eight lanes.
            let at = |a: &[f64; 8]| unsafe { _mm256_loadu_pd(a.as_ptr().add(half)) };
            // `(gx x + gy y) + gz z`: `DVec3::dot`'s order.
            let dot = |g: &[[f64; 8]; 3], v: [f64; 3]| {
                let t = |a: usize| _mm256_mul_pd(at(&g[a]), _mm256_set1_pd(v[a]));
                _mm256_add_pd(_mm256_add_pd(t(0), t(1)), t(2))
            };
            let mid = _mm256_add_pd(dot(&l.g, c), at(&l.g0));
            let reach = dot(&l.g_abs, h);
            let margin = at(&l.margin);
            let minus = _mm256_sub_pd(_mm256_setzero_pd(), margin);
            let out = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_add_pd(mid, reach), minus);
            let cut = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_sub_pd(mid, reach), margin);
            outside |= (_mm256_movemask_pd(out) as u8) << half;
            straddled |= (_mm256_movemask_pd(cut) as u8) << half;
        }
        (outside & mask == 0).then_some(straddled & mask)
    }

    /// [`Prism::may_touch_within`] for the `len` (at most 32) triangles
    /// from `start` of corner arrays laid out as `tree::Corners`, a bit
    /// each, four triangles a step: the same products and sums on each
    /// corner, so the same answers.
    ///
    /// # Safety
    /// The processor has AVX2; every array holds `start + len + 3`
    /// elements or more.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(crate) unsafe fn touches_avx2(
        &self,
        axes: &[Vec<f32>; 9],
        mask: PlaneMask,
        start: usize,
        len: usize,
    ) -> u32 {
        use std::arch::x86_64::*;
        debug_assert!(len <= 32 && axes.iter().all(|a| a.len() >= start + len + 3));
        let mut touch = 0u32;
        let mut k = 0;
        while k < len {
            let mut xyz = [[_mm256_setzero_pd(); 3]; 3];
            for (a, v) in axes.iter().enumerate() {
                // SAFETY: elements `start + k .. + 4` exist (the caller's
                // promise).
                xyz[a / 3][a % 3] =
                    _mm256_cvtps_pd(unsafe { _mm_loadu_ps(v.as_ptr().add(start + k)) });
            }
            let mut outside = _mm256_setzero_pd();
            let mut left = mask;
            while left != 0 {
                let p = &self.planes[left.trailing_zeros() as usize];
                left &= left - 1;
                let (gx, gy, gz) = (
                    _mm256_set1_pd(p.g.x),
                    _mm256_set1_pd(p.g.y),
                    _mm256_set1_pd(p.g.z),
                );
                let (g0, m) = (_mm256_set1_pd(p.g0), _mm256_set1_pd(-p.margin));
                let mut all = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
                for v in &xyz {
                    // ((gx x + gy y) + gz z) + g0: `Plane::eval`'s order.
                    let f = _mm256_add_pd(
                        _mm256_add_pd(
                            _mm256_add_pd(_mm256_mul_pd(gx, v[0]), _mm256_mul_pd(gy, v[1])),
                            _mm256_mul_pd(gz, v[2]),
                        ),
                        g0,
                    );
                    all = _mm256_and_pd(all, _mm256_cmp_pd::<_CMP_LT_OQ>(f, m));
                }
                outside = _mm256_or_pd(outside, all);
            }
            let bits = !_mm256_movemask_pd(outside) as u32 & 0xf;
            touch |= bits << k;
            k += 4;
        }
        if len < 32 {
            touch &= (1u32 << len) - 1;
        }
        touch
    }

    /// [`Prism::may_touch`] against the planes in `mask` only: those a
    /// triangle's node straddles (it lies inside the others).
    #[inline]
    #[must_use]
    pub(crate) fn may_touch_within(&self, t: &[[f32; 3]; 3], mask: PlaneMask) -> bool {
        let mut left = mask;
        while left != 0 {
            let k = left.trailing_zeros() as usize;
            left &= left - 1;
            let p = &self.planes[k];
            let m = -p.margin;
            if p.eval(t[0]) < m && p.eval(t[1]) < m && p.eval(t[2]) < m {
                return false;
            }
        }
        true
    }
}
