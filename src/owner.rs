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
    /// Per low triangle: the texels it owns in each row, as runs.
    pub(crate) runs: OwnedRuns,
}

/// Per low triangle whose owned texels form one run in every row of its
/// rectangle (every triangle, but where lower-indexed ones take texels
/// from the middle of a row): those runs, so that a bake can scan just
/// them instead of testing the owner of each texel it covers.
#[derive(Clone, Debug, Default)]
pub(crate) struct OwnedRuns {
    /// Per low triangle: where its rows start in `runs`, or [`NONE`].
    start: Vec<u32>,
    /// Per row of each rectangle, the owned texels `x0..x1` (`x0 >= x1`
    /// where there are none).
    runs: Vec<[u32; 2]>,
}

impl OwnedRuns {
    /// Low triangle `i`'s runs, a row of its rectangle each, where they
    /// are runs.
    #[inline]
    pub(crate) fn of(&self, i: usize, rect: &Rect) -> Option<&[[u32; 2]]> {
        let start = *self.start.get(i)?;
        (start != NONE).then(|| &self.runs[start as usize..][..(rect.y1 - rect.y0) as usize])
    }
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
        let (mut runs, mut rows) = (Vec::new(), Vec::new());
        let mut twice = 0u64;
        for &i in &binned[b] {
            let (Ok(p), Some(r)) = (&projections[i as usize], rects[i as usize]) else {
                continue;
            };
            let Some(r) = r.intersect(&clip) else {
                continue;
            };
            let (mut covered, mut owned) = (0u32, 0u32);
            // At most a band's rows, in an array: no call in the scan.
            let mut band_rows = [[0u32; 2]; BAND_ROWS as usize];
            p.setup.row_spans(&r, |y, run| {
                let [x0, x1] = run.map(|x| x as usize);
                let at = (y - y0) as usize * width as usize;
                for o in &mut band[at + x0..at + x1] {
                    if *o == NONE {
                        *o = i;
                        owned += 1;
                    } else if *o & TWICE == 0 {
                        *o |= TWICE;
                        twice += 1;
                    }
                }
                covered += run[1] - run[0];
                band_rows[(y - y0) as usize] = run;
            });
            let first = rows.len();
            rows.extend(
                (r.y0..r.y1)
                    .zip(&band_rows[(r.y0 - y0) as usize..])
                    .map(|(y, &[x0, x1])| [y, x0, x1]),
            );
            if covered > 0 {
                counts.push([i, covered, owned]);
            }
            // Where the triangle owns every centre it covers (no lower
            // triangle overlaps it here), its owned texels are its runs.
            runs.push((i, owned == covered, first..rows.len()));
        }
        // Clear the marks, where there are any (overlapping UVs).
        if twice > 0 {
            for o in band.iter_mut() {
                if *o != NONE {
                    *o &= !TWICE;
                }
            }
        }
        (twice, counts, runs, rows)
    });
    let mut map = OwnerMap {
        owner,
        overlap: 0,
        covered: vec![0; projections.len()],
        owned: vec![0; projections.len()],
        runs: OwnedRuns::default(),
    };
    // Each rectangle's rows, one after another.
    let mut next = 0u32;
    map.runs.start = rects
        .iter()
        .map(|r| {
            r.map_or(NONE, |r| {
                next += r.y1 - r.y0;
                next - (r.y1 - r.y0)
            })
        })
        .collect();
    map.runs.runs = vec![[0, 0]; next as usize];
    for (twice, counts, runs, rows) in per_band {
        map.overlap += twice;
        for [i, covered, owned] in counts {
            map.covered[i as usize] += covered;
            map.owned[i as usize] += owned;
        }
        for (i, whole, range) in runs {
            let (i, y0) = (i as usize, rects[i as usize].map_or(0, |r| r.y0));
            if !whole {
                map.runs.start[i] = NONE;
            } else if map.runs.start[i] != NONE {
                let start = map.runs.start[i] as usize;
                for &[y, x0, x1] in &rows[range] {
                    map.runs.runs[start + (y - y0) as usize] = [x0, x1];
                }
            }
        }
    }
    map
}
