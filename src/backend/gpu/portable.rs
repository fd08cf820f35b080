//! The integer projection of the portable mode, on the CPU: the records
//! `shaders/portable_setup.wgsl` reads, and a port of the shader's
//! arithmetic ([`snap_row`]) to be read beside it, which the tests hold
//! against the CPU reference's `f64` projection and against the shader
//! itself.
//!
//! World positions are 64-bit integers times `2^-exp`, so that differences
//! are exact, with `|position| < 2^61`. The shader projects `P - origin`,
//! with the origin at the centre of the high mesh's box: the rows' rounding
//! then scales with the high mesh's extent, not with how far a low
//! triangle's `P0` lies from it (a low corner 1360 units away moved 0.5% of
//! the corners by one snap unit when projected from `P0`).
//!
//! # The portable projection
//!
//! The portable bounds of SPEC 9 are tight where it matters: on a surface
//! steep against `D`, a corner snapped one unit (1/256 texel) away from the
//! CPU's moves the depths of its triangles by more than `1e-4 D`. Projecting in
//! `f32` does that often: `P - P0` alone loses `2^-24` of the coordinates'
//! magnitude, a few thousandths of a snap unit at 256, so about 1% of the
//! corners snapped elsewhere and up to 5% of the texels of a steep heightfield
//! broke the bound. Error-free `f32` transforms (double-`f32`) would do, but
//! shader compilers simplify them away (Mesa's NIR reassociates inexact float
//! algebra; naga emits no `NoContraction`). Integer arithmetic is exact on
//! every adapter and no compiler may change it, so the portable set-up pass
//! (`portable_setup.wgsl`) projects in integers:
//!
//! - every position is a 64-bit integer times `2^-E`, one `E` per bake such
//!   that the largest coordinate stays below `2^61`: `P - origin` is exact
//!   (for any `f32` input whose exponents span under ~38 binades);
//! - the origin is the centre of the high mesh's box, not the low triangle's
//!   `P0`: the CPU computes, in `f64`, where the origin projects,
//!   `S0 + r . (origin - P0)`, and its height `N . (origin - P0)`;
//! - each row `r` of the projection, in snap units per world unit, is a 31-bit
//!   integer times `2^-F`, one `F` per row, plus its remainder as a 31-bit
//!   integer times `2^-(F + 31)` (relative error `2^-62`: a sliver whose narrow
//!   side spans hundreds of maps has rows of millions of units per world unit,
//!   and 31 bits of them moved 0.1% of its corners);
//! - the three products `r . (P - origin)` are summed in 96 bits (u32 limbs,
//!   16-bit partial products), shifted to 32 fraction bits, the origin's
//!   screen position added, and rounded to even.
//!
//! The result differs from the CPU's `f64` only when the exact value lies
//! within about `2^-62 |r| |P - origin|` of a half unit, where the CPU's own
//! rounding decides. The origin matters: with `P - P0`, a low triangle with a
//! corner 1360 units from the surface and UVs 785 maps wide (a fuzz find) had
//! a rounding of a sixtieth of a unit, 0.5% of the corners snapped elsewhere
//! and 0.18% of its texels broke the bound
//! (`a_low_triangle_far_from_the_high_mesh_snaps_as_the_cpu`). `the_portable_shader_snaps_as_the_cpu` runs the
//! shader's arithmetic on the adapter and checks it against an `i128`
//! emulation (equal always) and the CPU (equal but within `1e-6` units of a
//! tie); the property test covers `D` from 1% of its scene on steep
//! heightfields. On the bunny at 1024 the 99.9th percentile is `1.9e-7 D` and
//! the largest difference `3.4e-7 D` (it was `8.2e-5 D` with `f32` snapping).
//! Depths stay `f32`: what is left is their interpolation. The fragment
//! shader computes the edge functions at the texel centre exactly, as 64-bit
//! products of the snapped integer offsets (u32 limbs again), and rounds each
//! once to `f32`: a high triangle seen edge-on projects thousands of texels
//! across, and `f32` products of its offsets lost its barycentric weights
//! (a fuzz find: 6% of a sliver's texels beyond `1e-4 D`, up to `7e-4 D`).
//! With exact edge functions the weights carry `2^-23` relative error, and the
//! depth stays within about `1e-7` of the CPU's. The cost is the
//! set-up pass, about twice the exact mode's on lavapipe.

use glam::DVec3;

use super::layout::PortableLow;
use crate::input::HighMesh;
use crate::projection::LowProjection;

/// The fixed-point grid of one bake.
pub(crate) struct FixedGrid {
    pub(crate) exp: i32,
    /// The high mesh's box centre, on the grid.
    origin: DVec3,
}

impl FixedGrid {
    /// The grid of `high`: only the high corners and the origin (the centre
    /// of their box) are put on it, so its exponent follows their
    /// magnitude alone. (A low triangle's corner far from the surface,
    /// `P0` at 1.5e14 beside a mesh of size 1, once coarsened the grid for
    /// every pair to 2^-13 world units, two snap units at that map: a fuzz
    /// find.)
    pub(crate) fn new(high: &HighMesh) -> FixedGrid {
        let (lo, hi) = high.bounds;
        let big = lo
            .iter()
            .chain(&hi)
            .fold(0f64, |m, &c| m.max((c as f64).abs()));
        // |c| < 2^(e + 1) <= 2^61 after scaling by 2^(60 - e).
        let exp = if big > 0.0 { 60 - exponent(big) } else { 0 };
        let centre = (DVec3::from(lo.map(f64::from)) + DVec3::from(hi.map(f64::from))) * 0.5;
        let on_grid = |c: f64| (c * pow2(exp)).round_ties_even() * pow2(-exp);
        FixedGrid {
            exp,
            origin: DVec3::new(on_grid(centre.x), on_grid(centre.y), on_grid(centre.z)),
        }
    }

    /// A coordinate as two's complement limbs, low first.
    pub(crate) fn limbs(&self, c: f64) -> [u32; 2] {
        let q = (c * pow2(self.exp)).round_ties_even() as i64;
        [q as u32, (q >> 32) as u32]
    }

    /// The corners of a high triangle on the grid, as the shader reads them.
    pub(crate) fn corner_limbs(&self, p: [f32; 3]) -> [[u32; 2]; 3] {
        p.map(|c| self.limbs(c as f64))
    }

    /// The shader's record of one low triangle.
    pub(crate) fn low_record(&self, lp: &LowProjection) -> PortableLow {
        let mut rec = PortableLow {
            origin: self.origin.to_array().map(|c| self.limbs(c)),
            n: lp.n.to_array().map(|c| c as f32),
            valid: 1,
            ..PortableLow::default()
        };
        // The projection at the origin, in f64: S0 + r . (origin - P0).
        let to_origin = self.origin - lp.p0;
        for (row, (r, s0)) in [(lp.rx, lp.s[0].x), (lp.ry, lp.s[0].y)]
            .into_iter()
            .enumerate()
        {
            let s_origin = s0 + r.dot(to_origin);
            // The row in units (1/256 texel) per world unit, as 31-bit
            // integers times 2^-f and the remainder as 31-bit integers
            // times 2^-(f + 31) (the row to 62 bits: a sliver's rows reach
            // millions of units per world unit, and 31 bits of them moved
            // corners by a hundredth of a unit); products carry exp + f
            // fraction bits, shifted down to 32.
            let r = r * 256.0;
            let big = r.abs().max_element();
            let mut f = if big > 0.0 { 30 - exponent(big) } else { 0 };
            // Only for a row beyond 2^(exp - 2) units per world unit, that
            // is never for triangles that f32 positions can tell apart.
            f = f.max(32 - self.exp);
            for (k, c) in r.to_array().into_iter().enumerate() {
                let scaled = c * pow2(f);
                let m = scaled.round_ties_even();
                rec.rows[row][k] = saturate_i32(m);
                // Exact: |scaled - m| <= 1/2 when m is not clamped.
                rec.rows_lo[row][k] = saturate_i32(((scaled - m) * pow2(31)).round_ties_even());
            }
            rec.shift[row] = (self.exp + f - 32).clamp(0, 95) as u32;
            rec.s0[row] = limbs96(s_origin * 256.0);
        }
        // N as a third row, for the height c = N . (P - origin) + N .
        // (origin - P0); no screen offset.
        let big = lp.n.abs().max_element();
        let f = (if big > 0.0 { 30 - exponent(big) } else { 0 }).max(32 - self.exp);
        rec.nrow =
            lp.n.to_array()
                .map(|c| saturate_i32((c * pow2(f)).round_ties_even()));
        rec.nshift = (self.exp + f - 32).clamp(0, 95) as u32;
        rec.c0 = limbs96(lp.n.dot(to_origin));
        rec
    }
}

/// The snapped screen coordinate (`row` 0 for x, 1 for y, in 1/256 texel)
/// of a high corner given on the grid, as `snap_row` in
/// `shaders/portable_setup.wgsl` computes it: `sum row . (P - origin)` in
/// exact integers, shifted, plus the origin's screen position, rounded to
/// even.
#[must_use]
pub(crate) fn snap_row(rec: &PortableLow, corner: [[u32; 2]; 3], row: usize) -> i64 {
    let fixed = |l: [u32; 2]| ((l[1] as u64) << 32 | l[0] as u64) as i64 as i128;
    let (mut acc, mut rest) = (0i128, 0i128);
    for (c, (&p, &o)) in corner.iter().zip(&rec.origin).enumerate() {
        let d = fixed(p) - fixed(o);
        acc += rec.rows[row][c] as i128 * d;
        rest += rec.rows_lo[row][c] as i128 * d;
    }
    acc += rest >> 31;
    let s = rec.s0[row];
    let s0 = (s[0] as i128) | (s[1] as i128) << 32 | ((s[2] as i32 as i128) << 64);
    let v = (acc >> rec.shift[row]) + s0;
    let (int, frac) = (v >> 32, v & 0xffff_ffff);
    let up = frac > 1 << 31 || (frac == 1 << 31 && int & 1 == 1);
    (int + up as i128) as i64
}

fn saturate_i32(m: f64) -> i32 {
    m.clamp(-(i32::MAX as f64), i32::MAX as f64) as i32
}

/// `x` times `2^32`, rounded to even, as 96-bit two's complement limbs
/// (low first), saturated at `2^95`: beyond it a value is far outside any
/// viewport or depth range anyway.
fn limbs96(x: f64) -> [u32; 3] {
    let limit = (1i128 << 95) - 1;
    let s = ((x * pow2(32)).round_ties_even() as i128).clamp(-limit, limit);
    [s as u32, (s >> 32) as u32, (s >> 64) as u32]
}

/// `floor(log2(x))` of a positive finite `x`.
fn exponent(x: f64) -> i32 {
    x.log2().floor() as i32
}

/// `2^e` for any `e` of an `f64` exponent's range.
fn pow2(e: i32) -> f64 {
    2f64.powi(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{Mesh, Pair};
    use crate::raster::snap;
    use crate::setup::LowSetup;

    /// Every high corner of `pair` against every low record: `(corners
    /// that snap elsewhere than the CPU's, all)`, ties within `1e-6` of a
    /// unit not counted when `ties_ok`.
    fn mismatches(pair: &Pair, size: u32, ties_ok: bool) -> (u32, u32) {
        let setup = LowSetup::new(&pair.low, size, size);
        let grid = FixedGrid::new(&pair.high);
        let (mut bad, mut all) = (0, 0);
        for lp in setup.projections.iter().flatten() {
            let rec = grid.low_record(lp);
            for p in pair.high.tris.iter().flatten() {
                let h = grid.corner_limbs(*p);
                let (x, y, _) = lp.project(*p);
                for (row, s) in [x, y].into_iter().enumerate() {
                    all += 1;
                    let tie = ties_ok && ((s * 256.0).fract().abs() - 0.5).abs() < 1e-6;
                    bad += (snap(s).unwrap() != snap_row(&rec, h, row) && !tie) as u32;
                }
            }
        }
        (bad, all)
    }

    #[test]
    fn the_portable_integer_projection_snaps_as_the_cpu() {
        let (high, low) = crate::samples::random_pair(7, 40, 200);
        let (bad, all) = mismatches(&Pair::new(&high, &low).unwrap(), 64, false);
        assert!(all > 1000);
        assert_eq!(bad, 0, "{bad} of {all} corners snap elsewhere");
    }

    /// Low triangles with a corner a thousand units from the high mesh and
    /// UVs hundreds of maps wide (fuzz finds): the rows' rounding times
    /// `P - P0` was a sixtieth of a snap unit and moved 0.5% of the
    /// corners; projected from the high mesh's centre it stays far below.
    /// Slivers whose narrow side spans hundreds of maps have rows of
    /// millions of units per world unit, beyond what 31 bits hold.
    #[test]
    fn a_low_triangle_far_from_the_high_mesh_snaps_as_the_cpu() {
        let (high, _) = crate::samples::random_pair(3, 20, 400);
        let mut rng = crate::samples::Rng::new(5);
        let mut low = Mesh {
            source: "far corners".into(),
            positions: Vec::new(),
            uvs: Some(Vec::new()),
            triangles: Vec::new(),
            uvs_missing: None,
        };
        for t in 0..20u32 {
            let far = rng.range(300.0, 3000.0) as f32;
            let (x, y) = (rng.range(0.0, 1.0) as f32, rng.range(0.0, 1.0) as f32);
            low.positions
                .extend([[far, far, far], [x, y, 0.0], [x + 0.5, y, 0.0]]);
            let uv = low.uvs.as_mut().unwrap();
            // Half of them slivers whose narrow side spans hundreds of maps.
            let side = if t % 2 == 0 { 0.5 } else { far / 2.0 };
            uv.extend([[far, far], [0.0, side], [0.0, 0.0]]);
            low.triangles.push([3 * t, 3 * t + 1, 3 * t + 2]);
        }
        let (bad, all) = mismatches(&Pair::new(&high, &low).unwrap(), 91, true);
        assert!(all > 40_000, "{all} corners");
        assert_eq!(bad, 0, "{bad} of {all} corners snap elsewhere");
    }
}
