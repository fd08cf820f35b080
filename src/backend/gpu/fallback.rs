//! What the GPU cannot rasterize without clipping, done on the CPU and
//! merged: the owner fragments of low triangles reaching beyond the
//! viewport, and the pairs the set-up pass lists as reaching beyond it
//! (UV slivers and vertices far outside the map). Both are counted in the
//! bake's report, so a comparison can say how much of the map the GPU
//! itself computed.

use super::layout::{OwnerFragment, PairIndex};
use crate::backend::cpu::{bake_pair, keep_min, Target};
use crate::backend::Job;
use crate::setup::LowSetup;

/// The owner fragments the CPU rasterizes for low triangles with a snapped
/// corner beyond `guard`, and whether the GPU's owner pass draws each low
/// triangle.
pub(crate) fn owner_fragments(setup: &LowSetup, guard: i64) -> (Vec<OwnerFragment>, Vec<bool>) {
    let mut extra = Vec::new();
    let drawn = setup
        .projections
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let Ok(lp) = p else { return false };
            let inside = lp.snapped.iter().flatten().all(|c| c.abs() <= guard);
            if let (false, Some(r)) = (inside, setup.rects[i]) {
                lp.setup.scan(&r, |x, y, _| {
                    extra.push([y * setup.width + x, i as u32]);
                });
            }
            inside
        })
        .collect();
    (extra, drawn)
}

/// Bakes the listed `(low, high)` pairs on the CPU into the GPU's depths
/// and winners.
pub(crate) fn bake_pairs(
    job: &Job<'_>,
    pairs: &[PairIndex],
    owner: &[u32],
    depth: &mut [f64],
    winner: &mut [u32],
) {
    let setup = job.setup;
    for &[i, k] in pairs {
        let (i, k) = (i as usize, k as usize);
        if let (Ok(lp), Some(rect)) = (&setup.projections[i], setup.rects[i]) {
            let target = Target {
                lp,
                i: i as u32,
                rect,
                width: setup.width,
                owner,
                runs: None,
                max_dist: job.max_dist,
                cull_backfaces: job.cull_backfaces,
            };
            let h = job.high.ids[k];
            bake_pair(&target, &job.high.tris[k], |t, z| {
                keep_min(&mut depth[t], &mut winner[t], z, h);
            });
        }
    }
}
