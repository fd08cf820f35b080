//! The low mesh set up for one map size (SPEC 3 and 4): what every backend
//! shares, built once per size and reused by re-bakes.

use std::sync::Arc;

use rayon::prelude::*;

use crate::input::LowTri;
use crate::owner::{owner_map, OwnedRuns};
use crate::projection::{LowProjection, Skip};
use crate::raster::Rect;

/// The low mesh set up for one map size: a projection per triangle, the
/// owner of every texel, and the counts the report needs. It does not depend
/// on `D` or on back-face culling, so a re-bake at the same size reuses it.
#[derive(Clone, Debug)]
pub struct LowSetup {
    /// Map width in texels.
    pub width: u32,
    /// Map height in texels.
    pub height: u32,
    /// Per low triangle: its projection, or why it was skipped.
    pub(crate) projections: Vec<Result<LowProjection, Skip>>,
    /// Per low triangle: the texels it may own (bounding box within the map).
    pub(crate) rects: Vec<Option<Rect>>,
    /// Owner of each texel, row-major, [`NONE`](crate::NONE) when empty.
    pub owner: Arc<Vec<u32>>,
    /// Texels covered by more than one low triangle.
    pub overlap: u64,
    /// Per low triangle: the texel centres it covers.
    pub(crate) covered: Vec<u32>,
    /// Per low triangle: the texels it owns.
    pub(crate) owned: Vec<u32>,
    /// Per low triangle: its owned texels as a run a row, where they are.
    pub(crate) runs: OwnedRuns,
    /// The low triangles in the order of their rectangles along a
    /// Z-order curve over the map, so that triangles baked one after
    /// another meet texels near each other.
    pub(crate) order: Vec<u32>,
}

/// How many low triangles own no texel of the map, and why.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LowSkips {
    /// Zero area in 3D.
    pub degenerate_3d: usize,
    /// Zero area on screen after snapping.
    pub degenerate_uv: usize,
    /// UVs so far outside the map that they cannot be rasterized exactly.
    pub out_of_range: usize,
    /// Wholly outside the map's UV square (a UV tile other than this one).
    pub outside_map: usize,
    /// Inside the map, but covering no texel centre (smaller than a texel,
    /// or a sliver between centres).
    pub between_texel_centres: usize,
    /// Covering texel centres that lower-indexed triangles own (SPEC 4:
    /// overlapping or stacked UV islands).
    pub covered_by_lower: usize,
}

impl LowSkips {
    /// All low triangles that own no texel.
    #[must_use]
    pub fn total(&self) -> usize {
        self.degenerate_3d
            + self.degenerate_uv
            + self.out_of_range
            + self.outside_map
            + self.between_texel_centres
            + self.covered_by_lower
    }

    /// The triangles skipped before rasterizing: degenerate, or beyond
    /// exact arithmetic.
    #[must_use]
    pub fn unusable(&self) -> usize {
        self.degenerate_3d + self.degenerate_uv + self.out_of_range
    }

    /// The counts as words, the largest first: `3 degenerate in 3D, 2
    /// outside the map`.
    #[must_use]
    pub fn describe(&self) -> String {
        let mut parts = [
            (
                self.degenerate_3d,
                "degenerate in 3D (all corners on a line)",
            ),
            (
                self.degenerate_uv,
                "degenerate in UV (zero area on the map)",
            ),
            (self.out_of_range, "with UVs too far outside the map"),
            (self.outside_map, "outside the map's UV square"),
            (self.between_texel_centres, "covering no texel centre"),
            (
                self.covered_by_lower,
                "covered by lower-indexed triangles (overlapping UVs)",
            ),
        ];
        parts.sort_by_key(|p| std::cmp::Reverse(p.0));
        let words: Vec<String> = parts
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, what)| format!("{n} {what}"))
            .collect();
        words.join(", ")
    }
}

/// The triangles' indices sorted by the Z-order (Morton) code of their
/// rectangles' corners; those without a rectangle last.
fn z_order(rects: &[Option<Rect>]) -> Vec<u32> {
    let spread = |v: u32| {
        let mut x = u64::from(v.min(0xffff));
        x = (x | (x << 8)) & 0x00ff_00ff;
        x = (x | (x << 4)) & 0x0f0f_0f0f;
        x = (x | (x << 2)) & 0x3333_3333;
        (x | (x << 1)) & 0x5555_5555
    };
    let mut keyed: Vec<(u64, u32)> = rects
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let key = r.map_or(u64::MAX, |r| spread(r.x0) | (spread(r.y0) << 1));
            (key, i as u32)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

impl LowSetup {
    /// Projects every low triangle and computes the owner map.
    #[must_use]
    pub fn new(low: &[LowTri], width: u32, height: u32) -> LowSetup {
        let projections: Vec<_> = low
            .par_iter()
            .map(|t| LowProjection::new(t, width, height))
            .collect();
        let rects: Vec<Option<Rect>> = projections
            .iter()
            .map(|p| p.as_ref().ok().and_then(|p| p.texel_rect(width, height)))
            .collect();
        let map = owner_map(&projections, &rects, width, height);
        let order = z_order(&rects);
        LowSetup {
            order,
            width,
            height,
            projections,
            rects,
            owner: Arc::new(map.owner),
            overlap: map.overlap,
            covered: map.covered,
            owned: map.owned,
            runs: map.runs,
        }
    }

    /// Per texel, whether two or more low triangles cover its centre
    /// (SPEC 4 gives it to the lowest-indexed of them). A pass over the
    /// triangles' rows for a diagnosis, not kept with the owner map.
    #[must_use]
    pub(crate) fn overlapped(&self) -> Vec<bool> {
        let w = self.width as usize;
        let mut count = vec![0u8; w * self.height as usize];
        for (p, r) in self.projections.iter().zip(&self.rects) {
            if let (Ok(p), Some(r)) = (p, r) {
                p.setup.row_spans(r, |y, [x0, x1]| {
                    let row = y as usize * w;
                    for c in &mut count[row + x0 as usize..row + x1 as usize] {
                        *c = c.saturating_add(1);
                    }
                });
            }
        }
        count.into_iter().map(|c| c > 1).collect()
    }

    /// The projection of low triangle `i`, `None` where it was skipped.
    #[must_use]
    pub fn projection(&self, i: usize) -> Option<&LowProjection> {
        self.projections.get(i)?.as_ref().ok()
    }

    /// Why each low triangle that owns no texel owns none, counted.
    #[must_use]
    pub fn skips(&self) -> LowSkips {
        let mut s = LowSkips::default();
        for (i, p) in self.projections.iter().enumerate() {
            match p {
                Err(Skip::Degenerate3d) => s.degenerate_3d += 1,
                Err(Skip::DegenerateUv) => s.degenerate_uv += 1,
                Err(Skip::OutOfRange) => s.out_of_range += 1,
                Ok(lp) if self.rects[i].is_none() && !self.overlaps_map(lp) => s.outside_map += 1,
                Ok(_) if self.rects[i].is_none() => s.between_texel_centres += 1,
                Ok(_) if self.covered[i] == 0 => s.between_texel_centres += 1,
                Ok(_) if self.owned[i] == 0 => s.covered_by_lower += 1,
                Ok(_) => {}
            }
        }
        s
    }

    /// Whether the triangle's screen bounding box meets the map.
    fn overlaps_map(&self, lp: &LowProjection) -> bool {
        let (lo, hi) = lp.s.iter().fold(
            (
                glam::DVec2::splat(f64::INFINITY),
                glam::DVec2::splat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        lo.x < self.width as f64 && lo.y < self.height as f64 && hi.x > 0.0 && hi.y > 0.0
    }

    /// Texels owned by a low triangle.
    #[must_use]
    pub fn owned_texels(&self) -> u64 {
        self.owned.iter().map(|&n| n as u64).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_order_is_a_permutation_along_the_curve() {
        let at = |x0: u32, y0: u32| {
            Some(Rect {
                x0,
                y0,
                x1: x0 + 1,
                y1: y0 + 1,
            })
        };
        // A 2 x 2 block of quadrants, listed out of order, and one
        // triangle without a rectangle.
        let rects = [at(1, 1), None, at(0, 1), at(1, 0), at(0, 0), at(9, 0)];
        let order = z_order(&rects);
        assert_eq!(order, vec![4, 3, 2, 0, 5, 1]);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..rects.len() as u32).collect::<Vec<_>>());
    }

    /// Where a triangle's owned texels are given as runs, they are exactly
    /// its texels in the owner map; the hard pairs' overlapping triangles
    /// have none, and no more rows are kept than texels owned.
    #[test]
    fn owned_runs_are_the_owned_texels() {
        let (mut with_runs, mut without) = (0, 0);
        for seed in 0..20 {
            let (high, low) = crate::samples::adversarial_pair(seed, 10);
            let pair = crate::Pair::new(&high, &low).unwrap();
            for (w, h) in [(64, 64), (37, 23)] {
                let setup = LowSetup::new(&pair.low, w, h);
                // Never more rows kept than texels owned.
                assert!(setup.runs.stored_rows() as u64 <= setup.owned_texels());
                for (i, rect) in setup.rects.iter().enumerate() {
                    let Some(rect) = rect else { continue };
                    let Some(runs) = setup.runs.of(i) else {
                        without += usize::from(setup.owned[i] < setup.covered[i]);
                        continue;
                    };
                    with_runs += 1;
                    for y in rect.y0..rect.y1 {
                        let [x0, x1] = runs.row(y);
                        for x in rect.x0..rect.x1 {
                            let owns = setup.owner[(y * w + x) as usize] == i as u32;
                            assert_eq!(
                                owns,
                                (x0..x1).contains(&x),
                                "seed {seed}, {i} at ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
        assert!(with_runs > 100 && without > 10, "{with_runs} {without}");
    }

    /// Hundreds of low triangles stacked on one UV island keep the rows of
    /// the one that owns them only (a bound on memory for such files).
    #[test]
    fn stacked_triangles_keep_no_rows() {
        let big = LowTri {
            p: [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            uv: [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
        };
        let setup = LowSetup::new(&vec![big; 300], 256, 256);
        assert!(setup.runs.of(0).is_some() && setup.runs.of(1).is_none());
        assert!(setup.owned_texels() > 30_000);
        assert!(
            setup.runs.stored_rows() <= 256,
            "{}",
            setup.runs.stored_rows()
        );
    }
}
