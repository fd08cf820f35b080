//! Which low triangle owns each texel (SPEC 4), and the per-size set-up of
//! the low mesh that every backend shares.
//!
//! The map is cut into bands of rows, baked in parallel; within a band the
//! low triangles are visited in index order, so the lowest index owns a
//! texel that several cover, whatever the thread count.

use std::sync::Arc;

use rayon::prelude::*;

use crate::input::LowTri;
use crate::projection::{LowProjection, Skip};
use crate::raster::Rect;

/// The value of an empty texel in the owner and winner maps.
pub const NONE: u32 = u32::MAX;

const BAND_ROWS: u32 = 16;

/// Marks a texel covered more than once while a band is scanned; low
/// triangle indices stay below it (see [`MAX_LOW_TRIANGLES`]).
const TWICE: u32 = 1 << 31;

/// The most low triangles a mesh may have.
pub const MAX_LOW_TRIANGLES: usize = TWICE as usize - 1;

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
    pub projections: Vec<Result<LowProjection, Skip>>,
    /// Per low triangle: the texels it may own (bounding box within the map).
    pub rects: Vec<Option<Rect>>,
    /// Owner of each texel, row-major, [`NONE`] when empty.
    pub owner: Arc<Vec<u32>>,
    /// Texels covered by more than one low triangle.
    pub overlap: u64,
}

/// How many low triangles were skipped, and why.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LowSkips {
    /// Zero area in 3D.
    pub degenerate_3d: usize,
    /// Zero area on screen after snapping.
    pub degenerate_uv: usize,
    /// UVs too far outside the map.
    pub out_of_range: usize,
}

impl LowSkips {
    /// All skipped triangles.
    #[must_use]
    pub fn total(&self) -> usize {
        self.degenerate_3d + self.degenerate_uv + self.out_of_range
    }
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
        let bands = height.div_ceil(BAND_ROWS) as usize;
        let mut binned: Vec<Vec<u32>> = vec![Vec::new(); bands];
        for (i, r) in rects.iter().enumerate() {
            if let Some(r) = r {
                for b in (r.y0 / BAND_ROWS)..r.y1.div_ceil(BAND_ROWS) {
                    binned[b as usize].push(i as u32);
                }
            }
        }
        let n = width as usize * height as usize;
        let mut owner = Vec::with_capacity(n);
        owner.par_extend(rayon::iter::repeat_n(NONE, n));
        let band_len = (BAND_ROWS * width) as usize;
        let overlap: u64 = owner
            .par_chunks_mut(band_len.max(1))
            .zip(binned.par_iter())
            .enumerate()
            .map(|(b, (band, tris))| {
                let y0 = b as u32 * BAND_ROWS;
                let clip = Rect {
                    x0: 0,
                    y0,
                    x1: width,
                    y1: (y0 + BAND_ROWS).min(height),
                };
                for &i in tris {
                    let (Ok(p), Some(r)) = (&projections[i as usize], rects[i as usize]) else {
                        continue;
                    };
                    let Some(r) = r.intersect(&clip) else {
                        continue;
                    };
                    p.setup.scan(&r, |x, y, _| {
                        let t = ((y - y0) * width + x) as usize;
                        if band[t] == NONE {
                            band[t] = i;
                        } else {
                            band[t] |= TWICE;
                        }
                    });
                }
                // Count and clear the marks.
                let mut twice = 0;
                for o in band.iter_mut() {
                    if *o != NONE && *o & TWICE != 0 {
                        twice += 1;
                        *o &= !TWICE;
                    }
                }
                twice
            })
            .sum();
        LowSetup {
            width,
            height,
            projections,
            rects,
            owner: Arc::new(owner),
            overlap,
        }
    }

    /// Counts of skipped low triangles.
    #[must_use]
    pub fn skips(&self) -> LowSkips {
        let mut s = LowSkips::default();
        for p in &self.projections {
            match p {
                Err(Skip::Degenerate3d) => s.degenerate_3d += 1,
                Err(Skip::DegenerateUv) => s.degenerate_uv += 1,
                Err(Skip::OutOfRange) => s.out_of_range += 1,
                Ok(_) => {}
            }
        }
        s
    }
}
