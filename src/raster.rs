//! The rasterization rule of SPEC 6: fixed point with 8 fractional bits,
//! exact integer edge functions, the top-left rule, both windings.
//!
//! One set of edge functions serves the owner map (low triangles) and the
//! CPU bake (high triangles projected onto a low triangle), so the two can
//! never disagree about which texel centres a triangle covers: the bake
//! tests them texel by texel ([`Setup::scan`]), the owner map takes each
//! row's run straight from them ([`Setup::row_spans`], the scan's rows, by
//! a test on random triangles). `shaders/exact_*.wgsl` follow the scan's
//! steps in the same order.
//!
//! Edge functions are exact: in `i64` when every snapped coordinate is
//! within `±2^29` (2^21 texels), else in `i128` up to [`COORD_LIMIT`]. A
//! triangle with a vertex beyond that (more than 2^53 texels from the map)
//! covers nothing; see ARCHITECTURE.md.

use std::ops::{Add, AddAssign, BitOr, Mul, Sub, SubAssign};

/// Fractional bits of the fixed-point screen positions.
pub const SUBPIXEL_BITS: u32 = 8;
/// One texel in fixed point.
pub const ONE: i64 = 1 << SUBPIXEL_BITS;
/// The centre of a texel, relative to its corner, in fixed point.
pub const HALF: i64 = ONE / 2;
/// The largest magnitude of a snapped coordinate (in 1/256 texel) for which
/// the edge functions are computed exactly.
pub const COORD_LIMIT: i64 = 1 << 61;
const FAST_LIMIT: i64 = 1 << 29;

/// A screen position in fixed point (1/256 texel), `y` down.
pub type Fixed = [i64; 2];

/// Snaps a screen coordinate (in texels) to fixed point, rounding to nearest
/// with ties to even as the hardware does. `None` for non-finite values and
/// for values beyond [`COORD_LIMIT`].
#[inline]
#[must_use]
pub fn snap(v: f64) -> Option<i64> {
    snapped(snap_round(v))
}

/// [`snap`]'s first step: `v` in units of 1/256 texel, rounded to an
/// integer value (as `f64`, so that many can be rounded in vector
/// registers).
#[inline(always)]
#[must_use]
pub fn snap_round(v: f64) -> f64 {
    round_ties_even(v * ONE as f64)
}

/// [`snap`]'s second step: a rounded value as fixed point, `None` where
/// it is not finite or lies beyond [`COORD_LIMIT`].
#[inline(always)]
#[must_use]
pub fn snapped(r: f64) -> Option<i64> {
    if r.abs() <= COORD_LIMIT as f64 {
        // SAFETY: `r` is finite and within ±2^61 (an integer value), so
        // the conversion is exact; unchecked, it needs none of the fixes
        // a saturating `as` adds for values beyond `i64`.
        Some(unsafe { r.to_int_unchecked::<i64>() })
    } else {
        None
    }
}

/// `f64::round_ties_even` without a library call on targets lacking a
/// rounding instruction: adding and removing `2^52` rounds to an integer in
/// the default (nearest, ties to even) mode; larger values are integers.
#[inline(always)]
#[must_use]
pub fn round_ties_even(x: f64) -> f64 {
    const BIG: f64 = 4_503_599_627_370_496.0; // 2^52
    if x.abs() < BIG {
        let c = BIG.copysign(x);
        // Keep the sign of zero results, as round_ties_even does.
        ((x + c) - c).copysign(x)
    } else {
        x
    }
}

/// Snaps a screen position; `None` as for [`snap`].
#[inline]
#[must_use]
pub fn snap2(s: [f64; 2]) -> Option<Fixed> {
    Some([snap(s[0])?, snap(s[1])?])
}

/// A half-open rectangle of texels, `x0 <= x < x1`, `y0 <= y < y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl Rect {
    /// The whole map.
    #[must_use]
    pub const fn full(width: u32, height: u32) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// The common part of two rectangles, `None` if empty.
    #[must_use]
    pub fn intersect(&self, o: &Rect) -> Option<Rect> {
        let r = Rect {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }
}

/// A triangle set up for scanning: vertices in positive (y-down) winding,
/// twice its area, and which input vertex each setup vertex is.
#[derive(Clone, Copy, Debug)]
pub struct Setup {
    v: [Fixed; 3],
    /// Twice the area, positive, rounded to `f64` when set up: from an
    /// `i64` where it fits, without the library call of a 128-bit
    /// conversion.
    area_f64: f64,
    /// `order[k]` is the input index of setup vertex `k`: `[0, 1, 2]`, or
    /// `[0, 2, 1]` when the input was wound the other way.
    pub order: [usize; 3],
    wide: bool,
}

#[inline]
fn orient(a: Fixed, b: Fixed, p: Fixed) -> i128 {
    let w = |v: i64| v as i128;
    (w(b[0]) - w(a[0])) * (w(p[1]) - w(a[1])) - (w(b[1]) - w(a[1])) * (w(p[0]) - w(a[0]))
}

/// [`orient`] for coordinates within [`FAST_LIMIT`], where the differences
/// are below `2^30` and their products below `2^60`.
#[inline]
fn orient_i64(a: Fixed, b: Fixed, p: Fixed) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

impl Setup {
    /// Sets up a snapped triangle; `None` when its snapped area is zero.
    /// Vertices must come from [`snap`] (within [`COORD_LIMIT`]).
    #[inline(always)]
    #[must_use]
    pub fn new(v: [Fixed; 3]) -> Option<Setup> {
        let wide = v.iter().flatten().any(|c| c.abs() > FAST_LIMIT);
        // Within the fast limit every product fits an `i64`: the same
        // value without 128-bit multiplies.
        let (sign, area_f64) = if wide {
            let a = orient(v[0], v[1], v[2]);
            (a.signum() as i8, a.abs() as f64)
        } else {
            let a = orient_i64(v[0], v[1], v[2]);
            (a.signum() as i8, a.abs() as f64)
        };
        let (v, order) = match sign {
            0 => return None,
            1 => (v, [0, 1, 2]),
            _ => ([v[0], v[2], v[1]], [0, 2, 1]),
        };
        Some(Setup {
            v,
            area_f64,
            order,
            wide,
        })
    }

    /// Twice the area as `f64` (positive), rounded once.
    #[inline]
    #[must_use]
    pub fn area2_f64(&self) -> f64 {
        self.area_f64
    }

    /// The texels whose centres lie in the triangle's bounding box, within
    /// `clip`; `None` if there are none.
    #[inline]
    #[must_use]
    pub fn texel_bounds(&self, clip: &Rect) -> Option<Rect> {
        let lo = |k: usize| self.v.iter().map(|p| p[k]).min().unwrap_or(0);
        let hi = |k: usize| self.v.iter().map(|p| p[k]).max().unwrap_or(0);
        // Texel x is sampled at ONE * x + HALF.
        let first =
            |m: i64| (m - HALF).div_euclid(ONE) + i64::from((m - HALF).rem_euclid(ONE) != 0);
        let last = |m: i64| (m - HALF).div_euclid(ONE);
        let clamp = |v: i64, hi: u32| v.clamp(0, hi as i64) as u32;
        let r = Rect {
            x0: clamp(first(lo(0)), clip.x1).max(clip.x0),
            y0: clamp(first(lo(1)), clip.y1).max(clip.y0),
            x1: clamp(last(hi(0)) + 1, clip.x1),
            y1: clamp(last(hi(1)) + 1, clip.y1),
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }

    /// Calls `f(x, y, e)` for every texel in `rect` whose centre the
    /// triangle covers, in row order; `e[k]` is the edge function opposite
    /// setup vertex `k` (its barycentric weight times twice the area, [`Setup::area2_f64`]),
    /// converted to `f64`.
    #[inline]
    pub fn scan(&self, rect: &Rect, f: impl FnMut(u32, u32, [f64; 3])) {
        self.scan_runs(rect, |_| [rect.x0, rect.x1], f);
    }

    /// [`Setup::scan`] over the texels `run(y)` (`x0..x1`, within
    /// `rect`'s columns) of each row `y` only.
    #[inline]
    pub fn scan_runs(
        &self,
        rect: &Rect,
        run: impl Fn(u32) -> [u32; 2],
        f: impl FnMut(u32, u32, [f64; 3]),
    ) {
        if self.wide {
            self.scan_with::<i128>(rect, run, f);
        } else {
            self.scan_with::<i64>(rect, run, f);
        }
    }

    /// Calls `f(y, [x0, x1])` for every row `y` of `rect` in which the
    /// triangle covers centres, those being `x0..x1`: [`Setup::scan`]'s
    /// texels a row at a time, found from the edge functions without a
    /// test per texel (for long rows, as the owner map's are).
    #[inline]
    pub fn row_spans(&self, rect: &Rect, f: impl FnMut(u32, [u32; 2])) {
        if self.wide {
            self.spans_with::<i128>(rect, f);
        } else {
            self.spans_with::<i64>(rect, f);
        }
    }

    #[inline(always)]
    fn spans_with<T: EdgeInt>(&self, rect: &Rect, mut f: impl FnMut(u32, [u32; 2])) {
        let [row, step_x, step_y, bias] = self.edges::<T>(rect);
        // Centre `j` of a row (counted from the rectangle's first column)
        // passes edge `k` where `n + j sx >= 0`, `n` the edge function at
        // `j = 0` plus its bias; with `s = |sx|` and `q = floor(n / s)`
        // that is `j >= -q` (`sx > 0`) or `j <= q` (`sx < 0`), and a
        // level edge (`sx = 0`) passes the whole row or none of it. `q`
        // and `n mod s` move on by constant steps from row to row.
        let last = T::from(i64::from(rect.x1 - rect.x0) - 1);
        let mut n = [T::ZERO; 3];
        let (mut q, mut r, mut s) = ([T::ZERO; 3], [T::ZERO; 3], [T::ONE; 3]);
        let (mut dq, mut dr) = ([T::ZERO; 3], [T::ZERO; 3]);
        for k in 0..3 {
            n[k] = row[k] + bias[k];
            if step_x[k] != T::ZERO {
                s[k] = step_x[k].abs();
                (q[k], r[k]) = n[k].floor_div(s[k]);
                (dq[k], dr[k]) = step_y[k].floor_div(s[k]);
            }
        }
        for y in rect.y0..rect.y1 {
            let (mut lo, mut hi) = (T::ZERO, last);
            for k in 0..3 {
                if step_x[k] > T::ZERO {
                    lo = lo.max(T::ZERO - q[k]);
                } else if step_x[k] < T::ZERO {
                    hi = hi.min(q[k]);
                } else if n[k] < T::ZERO {
                    hi = T::MINUS_ONE;
                }
            }
            if lo <= hi {
                f(y, [rect.x0 + lo.to_u32(), rect.x0 + hi.to_u32() + 1]);
            }
            for k in 0..3 {
                n[k] += step_y[k];
                q[k] += dq[k];
                r[k] += dr[k];
                if r[k] >= s[k] {
                    r[k] -= s[k];
                    q[k] += T::ONE;
                }
            }
        }
    }

    /// The edge functions at the centre of `rect`'s first texel, their
    /// steps one texel right and one down, and the top-left rule's bias
    /// (0, or -1 where a zero value is outside).
    #[inline(always)]
    fn edges<T: EdgeInt>(&self, rect: &Rect) -> [[T; 3]; 4] {
        let v = self.v;
        let px0 = rect.x0 as i64 * ONE + HALF;
        let py0 = rect.y0 as i64 * ONE + HALF;
        let mut row = [T::ZERO; 3];
        let mut step_x = [T::ZERO; 3];
        let mut step_y = [T::ZERO; 3];
        let mut bias = [T::ZERO; 3];
        for k in 0..3 {
            // Edge k runs from vertex k+1 to vertex k+2, opposite vertex k.
            let a = v[(k + 1) % 3];
            let b = v[(k + 2) % 3];
            let (dx, dy) = (T::from(b[0] - a[0]), T::from(b[1] - a[1]));
            row[k] = dx * T::from(py0 - a[1]) - dy * T::from(px0 - a[0]);
            step_x[k] = T::ZERO - dy * T::from(ONE);
            step_y[k] = dx * T::from(ONE);
            let top = a[1] == b[1] && b[0] > a[0];
            let left = b[1] < a[1];
            bias[k] = if top || left { T::ZERO } else { T::MINUS_ONE };
        }
        [row, step_x, step_y, bias]
    }

    #[inline(always)]
    fn scan_with<T: EdgeInt>(
        &self,
        rect: &Rect,
        run: impl Fn(u32) -> [u32; 2],
        mut f: impl FnMut(u32, u32, [f64; 3]),
    ) {
        let [mut row, step_x, step_y, bias] = self.edges::<T>(rect);
        for y in rect.y0..rect.y1 {
            let [x0, x1] = run(y);
            let x0 = x0.max(rect.x0);
            let x1 = x1.min(rect.x1).max(x0);
            let skip = T::from(i64::from(x0 - rect.x0));
            let mut e = [0, 1, 2].map(|k| row[k] + skip * step_x[k]);
            // A triangle is convex: the centres it covers in a row are one
            // run, so the row ends where the run does.
            let mut inside = false;
            for x in x0..x1 {
                if ((e[0] + bias[0]) | (e[1] + bias[1]) | (e[2] + bias[2])) >= T::ZERO {
                    inside = true;
                    f(x, y, [e[0].to_f64(), e[1].to_f64(), e[2].to_f64()]);
                } else if inside {
                    break;
                }
                for k in 0..3 {
                    e[k] += step_x[k];
                }
            }
            for k in 0..3 {
                row[k] += step_y[k];
            }
        }
    }
}

/// The integer types the edge functions are evaluated in.
trait EdgeInt:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + AddAssign
    + SubAssign
    + BitOr<Output = Self>
    + From<i64>
    + Ord
{
    const ZERO: Self;
    const ONE: Self;
    const MINUS_ONE: Self;
    fn to_f64(self) -> f64;
    fn abs(self) -> Self;
    /// `(floor(self / d), self - d floor(self / d))`, for `d > 0`.
    fn floor_div(self, d: Self) -> (Self, Self);
    /// The value, known to lie in `0..=u32::MAX`.
    fn to_u32(self) -> u32;
}

/// The same methods for both widths.
macro_rules! edge_int {
    ($($t:ty),*) => {$(
        impl EdgeInt for $t {
            const ZERO: Self = 0;
            const ONE: Self = 1;
            const MINUS_ONE: Self = -1;
            #[inline(always)]
            fn abs(self) -> Self {
                self.abs()
            }
            #[inline(always)]
            fn floor_div(self, d: Self) -> (Self, Self) {
                (self.div_euclid(d), self.rem_euclid(d))
            }
            #[inline(always)]
            fn to_u32(self) -> u32 {
                self as u32
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}

edge_int!(i64, i128);

#[cfg(test)]
mod tests {
    use super::*;

    fn covered(v: [Fixed; 3], size: u32) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        if let Some(s) = Setup::new(v) {
            if let Some(r) = s.texel_bounds(&Rect::full(size, size)) {
                s.scan(&r, |x, y, _| out.push((x, y)));
            }
        }
        out
    }

    #[test]
    fn round_ties_even_matches_std() {
        let mut v = vec![
            0.0,
            -0.0,
            0.5,
            1.5,
            2.5,
            -0.5,
            -1.5,
            -2.5,
            1e300,
            -1e300,
            4503599627370495.5,
            4503599627370497.0,
        ];
        let mut x = 0.123f64;
        for _ in 0..100_000 {
            x = (x * 997.0 + 0.37).fract();
            v.push((x - 0.5) * 2f64.powi((x * 120.0) as i32 - 20));
            v.push(((x * 1e6).round() + 0.5) * if x > 0.5 { 1.0 } else { -1.0 });
        }
        for x in v {
            assert_eq!(
                round_ties_even(x).to_bits(),
                x.round_ties_even().to_bits(),
                "{x}"
            );
        }
    }

    #[test]
    fn ties_round_to_even() {
        assert_eq!(snap(0.5 / 256.0), Some(0));
        assert_eq!(snap(1.5 / 256.0), Some(2));
        assert_eq!(snap(-0.5 / 256.0), Some(0));
        assert_eq!(snap(f64::NAN), None);
        assert_eq!(snap(1e300), None);
    }

    #[test]
    fn both_windings_cover_the_same_texels() {
        let a = [[0, 0], [4 * ONE, 0], [0, 4 * ONE]];
        let b = [a[0], a[2], a[1]];
        let ca = covered(a, 8);
        assert_eq!(ca, covered(b, 8));
        // Centres with x + y < 3; those on the hypotenuse (a right edge) are out.
        assert_eq!(ca.len(), 6);
    }

    #[test]
    fn top_left_rule_on_shared_edge() {
        // A square split along its diagonal through texel centres.
        let p = |x: i64, y: i64| [x * ONE + HALF, y * ONE + HALF];
        let t1 = [p(0, 0), p(4, 0), p(4, 4)];
        let t2 = [p(0, 0), p(4, 4), p(0, 4)];
        let c1 = covered(t1, 8);
        let c2 = covered(t2, 8);
        for t in &c1 {
            assert!(!c2.contains(t), "{t:?} covered twice");
        }
        // Each centre of the closed square is either covered once, or lies on
        // the square's right or bottom edge.
        for y in 0..=4 {
            for x in 0..=4 {
                let n = c1.contains(&(x, y)) as u32 + c2.contains(&(x, y)) as u32;
                let outer = x == 4 || y == 4;
                assert_eq!(n, u32::from(!outer), "texel ({x},{y})");
            }
        }
    }

    /// Coverage straight from the definition, one texel at a time.
    fn reference(v: [Fixed; 3], size: u32) -> Vec<(u32, u32)> {
        let mut v = v;
        if orient(v[0], v[1], v[2]) < 0 {
            v.swap(1, 2);
        }
        let mut out = Vec::new();
        for y in 0..size {
            for x in 0..size {
                let p = [x as i64 * ONE + HALF, y as i64 * ONE + HALF];
                let inside = (0..3).all(|k| {
                    let (a, b) = (v[(k + 1) % 3], v[(k + 2) % 3]);
                    let e = orient(a, b, p);
                    let top_left = (a[1] == b[1] && b[0] > a[0]) || b[1] < a[1];
                    e > 0 || (e == 0 && top_left)
                });
                if inside && orient(v[0], v[1], v[2]) != 0 {
                    out.push((x, y));
                }
            }
        }
        out
    }

    #[test]
    fn fast_and_wide_paths_match_the_definition() {
        let far = 1i64 << 40;
        let tris = [
            [[-far, -far], [far, -3 * ONE], [HALF, far]],
            [
                [-(1 << 20), -(1 << 20)],
                [1 << 20, -3 * ONE],
                [HALF, 1 << 20],
            ],
            [
                [HALF, HALF],
                [7 * ONE + HALF, 3 * ONE + HALF],
                [2 * ONE, 9 * ONE + 3],
            ],
            [
                [COORD_LIMIT, 0],
                [-COORD_LIMIT, COORD_LIMIT],
                [0, -COORD_LIMIT],
            ],
        ];
        for tri in tris {
            let want = reference(tri, 16);
            let s = Setup::new(tri).unwrap();
            let mut wide = Vec::new();
            let all = |_| [0, 16];
            s.scan_with::<i128>(&Rect::full(16, 16), all, |x, y, _| wide.push((x, y)));
            assert_eq!(wide, want, "{tri:?}");
            if !s.wide {
                let mut fast = Vec::new();
                s.scan_with::<i64>(&Rect::full(16, 16), all, |x, y, _| fast.push((x, y)));
                assert_eq!(fast, want, "{tri:?}");
            }
            assert_eq!(covered(tri, 16), want);
            // By rows, in both integer widths.
            fn by_rows(spans: impl FnOnce(&mut dyn FnMut(u32, [u32; 2]))) -> Vec<(u32, u32)> {
                let mut out = Vec::new();
                spans(&mut |y, [x0, x1]| out.extend((x0..x1).map(|x| (x, y))));
                out
            }
            let full = Rect::full(16, 16);
            assert_eq!(by_rows(|f| s.spans_with::<i128>(&full, f)), want, "{tri:?}");
            assert_eq!(by_rows(|f| s.row_spans(&full, f)), want, "{tri:?}");
            if !s.wide {
                assert_eq!(by_rows(|f| s.spans_with::<i64>(&full, f)), want, "{tri:?}");
            }
        }
    }

    /// Rows found from the edges are the scan's rows, for random triangles
    /// (many with edges through centres, level or upright) in random
    /// rectangles.
    #[test]
    fn row_spans_are_the_scans_rows() {
        let mut rng = crate::samples::Rng::new(11);
        let mut rows = 0;
        for k in 0..20_000 {
            // Half of them on the half-texel grid: edges through centres.
            let grid = if k % 2 == 0 { HALF } else { 1 };
            let mut c =
                || (rng.next_u64() % (80 * ONE as u64 / grid as u64)) as i64 * grid - 20 * ONE;
            let v = [[c(), c()], [c(), c()], [c(), c()]];
            let Some(s) = Setup::new(v) else { continue };
            let (x0, y0) = ((rng.next_u64() % 30) as u32, (rng.next_u64() % 30) as u32);
            let clip = Rect {
                x0,
                y0,
                x1: x0 + 1 + (rng.next_u64() % 30) as u32,
                y1: y0 + 1 + (rng.next_u64() % 30) as u32,
            };
            let Some(r) = s.texel_bounds(&clip) else {
                continue;
            };
            let mut want = Vec::new();
            s.scan(&r, |x, y, _| want.push((x, y)));
            let mut got = Vec::new();
            s.row_spans(&r, |y, [a, b]| {
                assert!(a < b);
                got.extend((a..b).map(|x| (x, y)));
                rows += 1;
            });
            assert_eq!(got, want, "{v:?} in {r:?}");
        }
        assert!(rows > 50_000, "{rows}");
    }
}
