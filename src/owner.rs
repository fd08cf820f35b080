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

/// Per low triangle that owns texels and every centre it covers (all but
/// those overlapped by lower-indexed ones), its covered run in each row,
/// which is then the run of texels it owns, so that a bake can scan just
/// those instead of testing the owner of each texel. Only rows with owned
/// texels are kept: never more rows than owned texels.
#[derive(Clone, Debug, Default)]
pub(crate) struct OwnedRuns {
    /// Per low triangle: where its rows start in `runs` ([`NONE`]: no
    /// runs), its first row, and how many rows.
    at: Vec<[u32; 3]>,
    /// The rows' owned texels `x0..x1`.
    runs: Vec<[u32; 2]>,
}

/// One low triangle's [`OwnedRuns`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Runs<'a> {
    y0: u32,
    rows: &'a [[u32; 2]],
}

impl Runs<'_> {
    /// The texels `x0..x1` owned in row `y` (an empty run outside the
    /// rows with any).
    #[inline]
    pub(crate) fn row(&self, y: u32) -> [u32; 2] {
        let k = y.wrapping_sub(self.y0) as usize;
        self.rows.get(k).copied().unwrap_or([0, 0])
    }

    /// The owned texels a row at a time, as ranges of texel indices in a
    /// map `width` texels wide; rows without owned texels left out.
    pub(crate) fn texels(&self, width: u32) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        let w = width as usize;
        (self.y0 as usize..)
            .zip(self.rows)
            .filter(|(_, [x0, x1])| x0 < x1)
            .map(move |(y, &[x0, x1])| y * w + x0 as usize..y * w + x1 as usize)
    }
}

impl OwnedRuns {
    /// Low triangle `i`'s runs, where it has them.
    #[inline]
    pub(crate) fn of(&self, i: usize) -> Option<Runs<'_>> {
        let [start, y0, len] = *self.at.get(i)?;
        (start != NONE).then(|| Runs {
            y0,
            rows: &self.runs[start as usize..][..len as usize],
        })
    }

    /// How many rows are kept, for all triangles.
    #[cfg(test)]
    pub(crate) fn stored_rows(&self) -> usize {
        self.runs.len()
    }

    /// The runs from each band's `(triangle, whole, rows)` lists (`whole`:
    /// it owns every centre it covers there; `rows` as `[y, x0, x1]`,
    /// those with covered centres), for the triangles whole in every band
    /// and owning texels.
    fn gather(per_band: &[BandRuns], owned: &[u32]) -> OwnedRuns {
        let n = owned.len();
        let mut span = vec![[u32::MAX, 0u32]; n];
        let mut whole: Vec<bool> = owned.iter().map(|&o| o > 0).collect();
        for (runs, rows) in per_band {
            for (i, is_whole, range) in runs {
                let i = *i as usize;
                whole[i] &= is_whole;
                // A band's rows of a triangle come in order.
                let run = &rows[range.clone()];
                if let (Some(first), Some(last)) = (run.first(), run.last()) {
                    span[i] = [span[i][0].min(first[0]), span[i][1].max(last[0] + 1)];
                }
            }
        }
        let mut next = 0u32;
        let at: Vec<[u32; 3]> = (0..n)
            .map(|i| {
                let [y0, y1] = span[i];
                if !whole[i] || y0 >= y1 {
                    return [NONE, 0, 0];
                }
                next += y1 - y0;
                [next - (y1 - y0), y0, y1 - y0]
            })
            .collect();
        let mut runs = vec![[0, 0]; next as usize];
        for (band_runs, rows) in per_band {
            for (i, _, range) in band_runs {
                let [start, y0, _] = at[*i as usize];
                if start != NONE {
                    for &[y, x0, x1] in &rows[range.clone()] {
                        runs[(start + y - y0) as usize] = [x0, x1];
                    }
                }
            }
        }
        OwnedRuns { at, runs }
    }
}

/// One band's runs for [`OwnedRuns::gather`]: per low triangle scanned in
/// it, whether it owns every centre it covers there and its rows' range
/// in the list of `[y, x0, x1]` that follows.
type BandRuns = (Vec<(u32, bool, std::ops::Range<usize>)>, Vec<[u32; 3]>);

/// Texel `o` claimed by low triangle `i` in the band being scanned: its
/// owner if it has none (counted in `owned`), else marked covered twice
/// (counted in `twice` the first time).
#[inline(always)]
fn claim(o: &mut u32, i: u32, owned: &mut u32, twice: &mut u64) {
    if *o == NONE {
        *o = i;
        *owned += 1;
    } else if *o & TWICE == 0 {
        *o |= TWICE;
        *twice += 1;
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
    let (owner, per_band) = crate::buffers::filled_by_chunks(None, n, band_len, NONE, |b, band| {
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
            let mut band_rows = [[0u32; 3]; BAND_ROWS as usize];
            let mut n_rows = 0;
            p.setup.row_spans(&r, |y, run| {
                let [x0, x1] = run.map(|x| x as usize);
                let at = (y - y0) as usize * width as usize;
                // Eight texels at a time where all eight are empty, as
                // most of a run is: one compare and store in vectors.
                let mut eights = band[at + x0..at + x1].chunks_exact_mut(8);
                for eight in &mut eights {
                    if eight.iter().all(|&o| o == NONE) {
                        eight.fill(i);
                        owned += 8;
                    } else {
                        for o in eight {
                            claim(o, i, &mut owned, &mut twice);
                        }
                    }
                }
                for o in eights.into_remainder() {
                    claim(o, i, &mut owned, &mut twice);
                }
                covered += run[1] - run[0];
                band_rows[n_rows] = [y, run[0], run[1]];
                n_rows += 1;
            });
            if covered > 0 {
                counts.push([i, covered, owned]);
            }
            // Where the triangle owns every centre it covers (no lower
            // triangle overlaps it here), its owned texels are its runs.
            let whole = owned == covered;
            let first = rows.len();
            if whole {
                rows.extend_from_slice(&band_rows[..n_rows]);
            }
            runs.push((i, whole, first..rows.len()));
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
    let mut band_runs = Vec::with_capacity(per_band.len());
    for (twice, counts, runs, rows) in per_band {
        map.overlap += twice;
        for [i, covered, owned] in counts {
            map.covered[i as usize] += covered;
            map.owned[i as usize] += owned;
        }
        band_runs.push((runs, rows));
    }
    map.runs = OwnedRuns::gather(&band_runs, &map.owned);
    map
}
