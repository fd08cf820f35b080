//! The verdict's counts: texel by texel and UV island by UV island, which
//! texels agree within the tolerance, which the map or the reference
//! lacks, and what fails the profile's bounds.

use super::{within, Coverage, Island, MapFile, Profile, Reading, Verdict, Worst, ISLAND_TEXELS};
use crate::limits::NONE;
use crate::map::TexelMap;

/// The UV islands of a map: connected (4-neighbour) sets of owned texels;
/// per texel its island, `usize::MAX` where unowned.
fn islands(owner: &[u32], w: usize, h: usize) -> (Vec<usize>, Vec<usize>) {
    let mut island = vec![usize::MAX; w * h];
    let mut firsts = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if owner[start] == NONE || island[start] != usize::MAX {
            continue;
        }
        let id = firsts.len();
        firsts.push(start);
        island[start] = id;
        stack.push(start);
        while let Some(t) = stack.pop() {
            let (x, y) = (t % w, t / w);
            let near = [
                (x > 0).then(|| t - 1),
                (x + 1 < w).then(|| t + 1),
                (y > 0).then(|| t - w),
                (y + 1 < h).then(|| t + w),
            ];
            for u in near.into_iter().flatten() {
                if owner[u] != NONE && island[u] == usize::MAX {
                    island[u] = id;
                    stack.push(u);
                }
            }
        }
    }
    (island, firsts)
}

impl Verdict {
    /// Whether the values the map has are out of bounds, overall or on an
    /// island, whatever the texels it lacks: what the notes on how the
    /// values came about explain.
    pub(super) fn values_out(&self) -> bool {
        let short = |i: &Island| i.values_short(self.min_island_agree);
        self.compared > 0 && (self.agree < self.min_agree || self.islands.iter().any(short))
    }
}

impl Island {
    /// Judged (of [`ISLAND_TEXELS`] or more), and fewer than `share` of
    /// its compared texels within the tolerance.
    fn values_short(&self, share: f64) -> bool {
        self.texels >= ISLAND_TEXELS
            && self.compared > 0
            && (self.agree as f64 / self.compared as f64) < share
    }

    /// Judged, and a value on fewer than `share` of the texels inside it
    /// that the reference hits.
    fn coverage_short(&self, share: f64) -> bool {
        self.texels >= ISLAND_TEXELS && 1.0 - lacking(self.inside_missing, self.inside) < share
    }
}

/// The share of `inside` texels the map lacks (`missing` of them); 0 where
/// there are none.
fn lacking(missing: u64, inside: u64) -> f64 {
    missing as f64 / inside.max(1) as f64
}

/// The bounds a verdict applies.
#[derive(Clone, Copy, Debug)]
pub(super) struct JudgeBounds {
    pub(super) tol: f64,
    pub(super) min_agree: f64,
    pub(super) island_agree: f64,
    pub(super) profile: Profile,
}

/// What the texel pass counts.
struct Counts {
    islands: Vec<Island>,
    coverage: Coverage,
    picture: Vec<u8>,
    diffs: Vec<f64>,
    worst: Vec<Worst>,
    /// Per island (as `islands`), its compared texels that a map of zeros
    /// has within the tolerance.
    zeros: Vec<u64>,
}

/// Each island's verdict, and what the islands that fail say: too few
/// of their compared texels within the tolerance, or a value on too few
/// of the texels inside them.
fn island_failures(islands: &mut [Island], island_agree: f64) -> Vec<String> {
    let mut failures = Vec::new();
    let (short, bare): (Vec<bool>, Vec<bool>) = islands
        .iter()
        .map(|i| (i.values_short(island_agree), i.coverage_short(island_agree)))
        .unzip();
    for (isl, (&short, &bare)) in islands.iter_mut().zip(short.iter().zip(&bare)) {
        isl.within_bounds = !short && !bare;
    }
    let first = |of: &[bool]| {
        of.iter()
            .position(|&f| f)
            .map(|k| (of.iter().filter(|&&f| f).count(), &islands[k]))
    };
    if let Some((n, first)) = first(&short) {
        failures.push(format!(
            "{n} UV islands below {:.1}% within the tolerance (the first: island {} at texel {:?}, low triangle {}, {} of {} texels)",
            100.0 * island_agree,
            first.index,
            first.first,
            first.low_triangle,
            first.agree,
            first.compared
        ));
    }
    if let Some((n, first)) = first(&bare) {
        failures.push(format!(
            "{n} UV islands with a value on fewer than {:.1}% of the texels inside them that the reference hits (the first: island {} at texel {:?}, low triangle {}, {} of {} without)",
            100.0 * island_agree,
            first.index,
            first.first,
            first.low_triangle,
            first.inside_missing,
            first.inside
        ));
    }
    failures
}

/// The share of the compared texels a map of zeros (where the map has
/// values) has within the tolerance, and where such a map is within
/// bounds as well as this one (the same coverage, its shares judged as
/// the map's), the caveat that the verdict cannot tell the map from a
/// blank one: a pair with less relief than the tolerance, a fraction of
/// `D`, almost everywhere. A verdict a blank map earns as well says
/// little.
fn blank(
    islands: &[Island],
    zeros: &[u64],
    compared: u64,
    within_bounds: bool,
    b: &JudgeBounds,
) -> (f64, Option<String>) {
    let agree = zeros.iter().sum::<u64>() as f64 / compared.max(1) as f64;
    let short = islands.iter().zip(zeros).any(|(i, &z)| {
        let as_zeros = Island {
            agree: z,
            ..i.clone()
        };
        as_zeros.values_short(b.island_agree)
    });
    let passes = within_bounds && agree >= b.min_agree && !short;
    let caveat = passes.then(|| {
        format!(
            "a map of zeros would be within bounds too: the reference's displacement is below the tolerance ({} D) at {:.3}% of the compared texels, so this verdict cannot tell the map from a blank one; a smaller --max-dist (the tolerance is a fraction of D) or --tolerance can",
            b.tol,
            100.0 * agree
        )
    });
    (agree, caveat)
}

/// Compares the map as read with the reference.
pub(super) fn judge(
    reference: &TexelMap,
    file: &MapFile,
    read: Vec<f32>,
    reading: Reading,
    b: JudgeBounds,
) -> Verdict {
    let JudgeBounds {
        tol,
        min_agree,
        island_agree,
        profile,
    } = b;
    let d = reference.max_dist;
    let Counts {
        mut islands,
        coverage: cov,
        picture,
        mut diffs,
        mut worst,
        zeros,
    } = count(reference, file, &read, tol);
    worst.sort_by(|a, b| b.diff.total_cmp(&a.diff));
    worst.truncate(20);
    let agreeing: u64 = islands.iter().map(|i| i.agree).sum();
    let compared = cov.both;
    let agree = if compared == 0 {
        0.0
    } else {
        agreeing as f64 / compared as f64
    };
    let mut failures: Vec<String> = share_failure(agree, &cov, &b).into_iter().collect();
    failures.extend(island_failures(&mut islands, island_agree));
    failures.extend(coverage_failures(&cov, &b));
    let failed_islands = islands.iter().filter(|i| !i.within_bounds).count();
    let (blank_agree, caveat) = blank(&islands, &zeros, compared, failures.is_empty(), &b);
    // Islands holding most of the disagreement first.
    islands.sort_by_key(|i| std::cmp::Reverse(i.compared - i.agree + i.inside_missing));
    let (max, p999) = max_and_p999(&mut diffs);
    Verdict {
        within_bounds: failures.is_empty(),
        width: reference.width,
        height: reference.height,
        agree,
        compared,
        tolerance: tol,
        min_agree,
        min_island_agree: island_agree,
        profile,
        max_dist: d,
        reading,
        coverage: cov,
        p999,
        max,
        worst,
        islands,
        failed_islands,
        hint: None,
        hint_reading: None,
        blank_agree,
        caveat,
        failures,
        picture,
        read,
        reference: (0..reference.winner.len())
            .map(|t| reference.displacement(t).map_or(f32::NAN, |d| d as f32))
            .collect(),
    }
}

/// Where the overall share within the tolerance fails the bounds, or
/// there was nothing to compare, in words.
fn share_failure(agree: f64, cov: &Coverage, b: &JudgeBounds) -> Option<String> {
    if cov.both == 0 {
        Some("nothing to compare: the map has no value where the reference hits".into())
    } else if agree < b.min_agree {
        Some(format!(
            "{:.3}% of the compared texels within {} D, fewer than {:.1}%",
            100.0 * agree,
            b.tol,
            100.0 * b.min_agree
        ))
    } else {
        None
    }
}

/// What fails the bounds in what the map has values on: the texels it
/// lacks inside islands and, but for the ray profile, those only one of
/// the two has a value on.
fn coverage_failures(cov: &Coverage, b: &JudgeBounds) -> Vec<String> {
    let min_agree = b.min_agree;
    let mut failures = Vec::new();
    let lacks = lacking(cov.inside_missing, cov.inside);
    if 1.0 - lacks < min_agree {
        failures.push(format!(
            "the map has no value on {:.3}% of the texels inside UV islands that the reference hits ({} of {}), more than {:.1}%: skipped triangles or islands?",
            100.0 * lacks,
            cov.inside_missing,
            cov.inside,
            100.0 * (1.0 - min_agree)
        ));
    }
    if cov.only_reference + cov.only_map > 0 && b.profile != Profile::Ray {
        let n = cov.both + cov.only_reference + cov.only_map;
        let hit_share = cov.both as f64 / n as f64;
        if hit_share < min_agree {
            failures.push(format!(
                "the map and the reference have values on {:.3}% of the same texels",
                100.0 * hit_share
            ));
        }
    }
    failures
}

/// The largest of the differences, and their 99.9th percentile as the
/// sorted list's element, found without sorting a million of them; 0
/// where there are none.
fn max_and_p999(diffs: &mut [f64]) -> (f64, f64) {
    let max = diffs.iter().copied().max_by(f64::total_cmp).unwrap_or(0.0);
    let p999 = match ((diffs.len() as f64 * 0.999).ceil() as usize).checked_sub(1) {
        Some(k) if k < diffs.len() => *diffs.select_nth_unstable_by(k, f64::total_cmp).1,
        _ => 0.0,
    };
    (max, p999)
}

/// Whether owned texel `t`'s four neighbours are owned too: a texel whose
/// coverage no rasterizer's convention at an edge decides.
fn inside(owner: &[u32], t: usize, w: usize, h: usize) -> bool {
    let (x, y) = (t % w, t / w);
    x > 0
        && x + 1 < w
        && y > 0
        && y + 1 < h
        && [t - 1, t + 1, t - w, t + w]
            .iter()
            .all(|&u| owner[u] != NONE)
}

/// One pass over the texels: islands, coverage, the picture, the
/// differences and the texels beyond the tolerance.
fn count(reference: &TexelMap, file: &MapFile, read: &[f32], tol: f64) -> Counts {
    let (w, h) = (reference.width as usize, reference.height as usize);
    let d = reference.max_dist;
    let (island_of, firsts) = islands(&reference.owner, w, h);
    let mut islands: Vec<Island> = firsts
        .iter()
        .enumerate()
        .map(|(index, &t)| Island {
            index,
            low_triangle: reference.owner[t],
            first: ((t % w) as u32, (t / w) as u32),
            texels: 0,
            compared: 0,
            agree: 0,
            inside: 0,
            inside_missing: 0,
            within_bounds: true,
        })
        .collect();
    let mut zeros = vec![0u64; islands.len()];
    let mut cov = Coverage::default();
    let mut picture = vec![0u8; 3 * w * h];
    let mut diffs = Vec::new();
    let mut worst: Vec<Worst> = Vec::new();
    for t in 0..w * h {
        let colour: [u8; 3];
        let m = read[t];
        if reference.owner[t] == NONE {
            cov.unowned += 1;
            colour = [0, 0, 0];
        } else {
            let isl = &mut islands[island_of[t]];
            isl.texels += 1;
            let hit = reference.displacement(t);
            if hit.is_some() && inside(&reference.owner, t, w, h) {
                let missing = u64::from(m.is_nan());
                (isl.inside, isl.inside_missing) = (isl.inside + 1, isl.inside_missing + missing);
                (cov.inside, cov.inside_missing) = (cov.inside + 1, cov.inside_missing + missing);
            }
            match (hit, m.is_nan()) {
                (Some(r), false) => {
                    cov.both += 1;
                    isl.compared += 1;
                    let diff = (r - m as f64).abs() / d;
                    diffs.push(diff);
                    let ok = within(r, m, d, tol);
                    isl.agree += ok as u64;
                    zeros[island_of[t]] += u64::from(within(r, 0.0, d, tol));
                    colour = if ok { [96, 96, 96] } else { [255, 0, 255] };
                    if !ok {
                        worst.push(Worst {
                            x: (t % w) as u32,
                            y: (t / w) as u32,
                            reference: r,
                            map: m as f64,
                            diff,
                            low_triangle: reference.owner[t],
                            high_triangle: reference.winner[t],
                        });
                    }
                }
                (Some(_), true) => {
                    cov.only_reference += 1;
                    colour = [0, 96, 255];
                }
                (None, false) if file.mask.is_some() => {
                    cov.only_map += 1;
                    colour = [0, 255, 255];
                }
                (None, _) => {
                    cov.reference_misses_unjudged += 1;
                    colour = [40, 40, 40];
                }
            }
        }
        picture[3 * t..3 * t + 3].copy_from_slice(&colour);
    }
    Counts {
        islands,
        coverage: cov,
        picture,
        diffs,
        worst,
        zeros,
    }
}
