//! The low mesh set up for one map size (SPEC 3 and 4): what every backend
//! shares, built once per size and reused by re-bakes.

use std::sync::Arc;

use rayon::prelude::*;

use crate::input::LowTri;
use crate::owner::owner_map;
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
        let (owner, overlap) = owner_map(&projections, &rects, width, height);
        LowSetup {
            width,
            height,
            projections,
            rects,
            owner: Arc::new(owner),
            overlap,
        }
    }

    /// The projection of low triangle `i`, `None` where it was skipped.
    #[must_use]
    pub fn projection(&self, i: usize) -> Option<&LowProjection> {
        self.projections.get(i)?.as_ref().ok()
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
