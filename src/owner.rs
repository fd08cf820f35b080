//! Which low triangle owns each texel (SPEC 4).
//!
//! The map is cut into bands of rows, baked in parallel; within a band the
//! low triangles are visited in index order, so the lowest index owns a
//! texel that several cover, whatever the thread count.

use crate::limits::{MAX_LOW_TRIANGLES, NONE};
use crate::projection::{LowProjection, Skip};
use crate::raster::Rect;

const BAND_ROWS: u32 = 16;

/// Marks a texel covered more than once while a band is scanned; low
/// triangle indices stay below it.
const TWICE: u32 = 1 << 31;
const _: () = assert!(MAX_LOW_TRIANGLES < TWICE as usize);

/// The owner map and what it says about each low triangle.
pub(crate) struct OwnerMap {
    /// The owner of every texel, row-major, [`NONE`] when empty.
    pub(crate) owner: Vec<u32>,
    /// Texels covered more than once.
    pub(crate) overlap: u64,
    /// Per low triangle: the texel centres it covers.
    pub(crate) covered: Vec<u32>,
    /// Per low triangle: the texels it owns.
    pub(crate) owned: Vec<u32>,
}

/// The owner of every texel, and the texels each low triangle covers and
/// owns.
pub(crate) fn owner_map(
    projections: &[Result<LowProjection, Skip>],
    rects: &[Option<Rect>],
    width: u32,
    height: u32,
) -> OwnerMap {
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
    let band_len = (BAND_ROWS * width) as usize;
    // Per band: the texels covered more than once, and (low triangle,
    // texels covered, texels owned) for each triangle that covers any. Each
    // band is emptied (NONE) by the thread that scans it, in its cache.
    let (owner, per_band) = crate::buffers::filled_by_chunks(n, band_len, NONE, |b, band| {
        let y0 = b as u32 * BAND_ROWS;
        let clip = Rect {
            x0: 0,
            y0,
            x1: width,
            y1: (y0 + BAND_ROWS).min(height),
        };
        let mut counts = Vec::new();
        let mut twice = 0u64;
        for &i in &binned[b] {
            let (Ok(p), Some(r)) = (&projections[i as usize], rects[i as usize]) else {
                continue;
            };
            let Some(r) = r.intersect(&clip) else {
                continue;
            };
            let (mut covered, mut owned) = (0u32, 0u32);
            p.setup.scan(&r, |x, y, _| {
                let t = ((y - y0) * width + x) as usize;
                covered += 1;
                if band[t] == NONE {
                    band[t] = i;
                    owned += 1;
                } else if band[t] & TWICE == 0 {
                    band[t] |= TWICE;
                    twice += 1;
                }
            });
            if covered > 0 {
                counts.push([i, covered, owned]);
            }
        }
        // Clear the marks, where there are any (overlapping UVs).
        if twice > 0 {
            for o in band.iter_mut() {
                if *o != NONE {
                    *o &= !TWICE;
                }
            }
        }
        (twice, counts)
    });
    let mut map = OwnerMap {
        owner,
        overlap: 0,
        covered: vec![0; projections.len()],
        owned: vec![0; projections.len()],
    };
    for (twice, counts) in per_band {
        map.overlap += twice;
        for [i, covered, owned] in counts {
            map.covered[i as usize] += covered;
            map.owned[i as usize] += owned;
        }
    }
    map
}
