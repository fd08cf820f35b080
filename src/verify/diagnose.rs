//! Why a map fails, where its file cannot say: another reading of its
//! values (a convention), a larger distance, back faces treated the other
//! way, another texel grid or another projection, each named only where
//! it agrees far better than the map as read; and where most of the
//! texels that differ lie, overlapping UVs or high triangles beyond
//! 32-bit floats.

use std::cell::OnceCell;

use rayon::prelude::*;

use super::{displacement_at, displacements, within, Encoding, MapFile, Reading};
use crate::bake::{BakeParams, Baker};
use crate::map::TexelMap;

/// A map out of bounds as the diagnoses see it: the verdict's bake
/// parameters and reference, the map as read, the tolerance (a fraction
/// of `D`), the memory a diagnosis's bakes may take, and where each bake
/// is announced before it starts.
pub(super) struct Evidence<'a> {
    params: &'a BakeParams,
    reference: &'a TexelMap,
    read: &'a [f32],
    tol: f64,
    /// The map's share as judged (within `tol`).
    agree: f64,
    memory: u64,
    log: &'a dyn Fn(&str),
    /// The map's share as judged at [`Evidence::loose_tol`], made once for
    /// the diagnoses that hold other bakes against it.
    base: OnceCell<f64>,
}

impl<'a> Evidence<'a> {
    pub(super) fn new(
        params: &'a BakeParams,
        reference: &'a TexelMap,
        read: &'a [f32],
        tol: f64,
        agree: f64,
        memory: u64,
        log: &'a dyn Fn(&str),
    ) -> Evidence<'a> {
        Evidence {
            params,
            reference,
            read,
            tol,
            agree,
            memory,
            log,
            base: OnceCell::new(),
        }
    }

    /// The tolerance the bake-based diagnoses compare at: the verdict's,
    /// and at least `1e-3 D` (a map judged for bits still differs from a
    /// convention's bake by more than rounding).
    fn loose_tol(&self) -> f64 {
        self.tol.max(1e-3)
    }

    /// The map's share as judged, at [`Evidence::loose_tol`].
    fn base(&self) -> f64 {
        *self
            .base
            .get_or_init(|| share(self.reference, self.read, self.loose_tol()))
    }

    /// The compared texels split by `flag`, at the verdict's tolerance.
    fn split(&self, flag: impl Fn(usize) -> bool) -> Split {
        Split::new(self.reference, self.read, self.tol, flag)
    }

    /// The map's share at [`Evidence::loose_tol`] against another bake's
    /// displacement `at(t)` of each texel (the back faces treated the
    /// other way),
    /// where the texels that bake misses and the reference hits count
    /// against it if the map holds a surface there (a value beyond the
    /// tolerance from 0, the value a miss is written as): else a bake
    /// that misses where the map and the reference differ would agree on
    /// what is left (back faces culled, 93% of 453 texels against 51% of
    /// 552, where the map had found surfaces on 99 of those it dropped).
    fn alternative_share(&self, at: impl Fn(usize) -> Option<f64>) -> f64 {
        let (d, tol) = (self.reference.max_dist, self.loose_tol());
        let mut tally = Tally::default();
        for (t, &m) in self.read.iter().enumerate() {
            match at(t) {
                None if self.reference.displacement(t).is_some()
                    && !m.is_nan()
                    && f64::from(m).abs() > tol * d =>
                {
                    tally.compared += 1;
                }
                r => tally.add(r, m, d, tol),
            }
        }
        tally.share()
    }

    /// Whether `best`, a share at [`Evidence::loose_tol`], agrees far better
    /// than the map as judged.
    fn far_better(&self, best: f64) -> bool {
        far_better(best, self.base())
    }
}

/// The compared texels (those the verdict compares) split by a flag:
/// those beyond the tolerance, how many of them are flagged, how many
/// flagged texels were compared, and how many of the others agree.
struct Split {
    beyond: u64,
    beyond_flagged: u64,
    flagged: u64,
    others: u64,
    others_agree: u64,
}

impl Split {
    fn new(reference: &TexelMap, read: &[f32], tol: f64, flag: impl Fn(usize) -> bool) -> Split {
        let d = reference.max_dist;
        let mut s = Split {
            beyond: 0,
            beyond_flagged: 0,
            flagged: 0,
            others: 0,
            others_agree: 0,
        };
        for (t, &m) in read.iter().enumerate() {
            let (Some(r), false) = (reference.displacement(t), m.is_nan()) else {
                continue;
            };
            let (ok, f) = (within(r, m, d, tol), flag(t));
            s.flagged += u64::from(f);
            s.beyond += u64::from(!ok);
            s.beyond_flagged += u64::from(!ok && f);
            s.others += u64::from(!f);
            s.others_agree += u64::from(!f && ok);
        }
        s
    }

    /// Whether half or more of the texels beyond the tolerance are flagged.
    fn explains(&self) -> bool {
        self.beyond_flagged > 0 && 2 * self.beyond_flagged >= self.beyond
    }

    /// The sentence's end: the share of the others that agrees.
    fn without(&self) -> String {
        if self.others == 0 {
            "every compared texel lies there".to_string()
        } else {
            format!(
                "without them, {:.3}% of the other {} agree",
                100.0 * self.others_agree as f64 / self.others as f64,
                self.others
            )
        }
    }
}

/// Where most of the compared texels beyond the tolerance lie where low
/// triangles overlap in UV: SPEC 4's owner (the lowest index) against
/// another baker's choice (often the last drawn), which is a convention
/// the file cannot show. Says how many, and the share that agrees
/// without them; the verdict stands.
pub(super) fn where_uvs_overlap(evidence: &Evidence<'_>, overlapped: &[bool]) -> Option<String> {
    let s = evidence.split(|t| overlapped[t]);
    s.explains().then(|| {
        format!(
            "{} of the {} compared texels beyond the tolerance lie where two or more low triangles cover the texel's centre (overlapping UVs; {} such texels compared): SPEC 4 gives each to the lowest-indexed of them, and a baker that gives it to another differs there; {}",
            s.beyond_flagged, s.beyond, s.flagged, s.without()
        )
    })
}

/// The largest magnitude of a triangle's coordinates: a 32-bit float holds
/// such a coordinate, and what is computed from it, to about that times
/// `f32::EPSILON`.
fn magnitude(c: &[[f32; 3]; 3]) -> f64 {
    c.iter()
        .flatten()
        .map(|v| f64::from(v.abs()))
        .fold(0.0, f64::max)
}

impl Baker {
    /// Where most of the compared texels beyond the tolerance lie under
    /// high triangles with corners so far from the origin that 32-bit
    /// floats step there by more than the tolerance: a baker that computes
    /// in them (most ray casters do) cannot place its hits there within
    /// it, where the reference computes in 64 bits. A texel is under such
    /// a triangle where the triangle covers its centre within the depth
    /// range, the winner or not (rounding can make it one): what a bake of
    /// those triangles alone reaches, made where half of `memory` holds
    /// it. Says how many, and the share that agrees without them; the
    /// verdict stands.
    pub(super) fn where_floats_fall_short(&self, evidence: &Evidence<'_>) -> Option<String> {
        let Evidence {
            params,
            reference,
            tol,
            memory,
            log,
            ..
        } = *evidence;
        let step = tol * reference.max_dist;
        // (The exact profile asks for bits; a verdict out on coverage alone
        // has no texel to explain.)
        if step <= 0.0 || evidence.split(|_| false).beyond == 0 {
            return None;
        }
        let high = &self.pair().high;
        let far: Vec<usize> = (0..high.tris.len())
            .filter(|&k| magnitude(&high.tris[k]) * f64::from(f32::EPSILON) > step)
            .collect();
        if far.is_empty() {
            return None;
        }
        let from = step / f64::from(f32::EPSILON);
        let reached = if far.len() == high.tris.len() {
            reference.winner.clone()
        } else {
            params.check_memory(memory / 2).ok()?;
            log(&format!("the values are out of bounds, and {} high triangles have corners {from:.1e} or more from the origin: baking them alone, to say where 32-bit floats fall short", far.len()));
            self.bake_part(params, &high.part(&far)).winner
        };
        let s = evidence.split(|t| reached[t] != crate::NONE);
        let most = far
            .iter()
            .map(|&k| magnitude(&high.tris[k]))
            .fold(0.0, f64::max);
        s.explains().then(|| {
            format!(
                "{} of the {} compared texels beyond the tolerance lie under high triangles with corners {from:.1e} or more from the origin (up to {most:.1e}; {} such texels compared), where 32-bit floats step by more than the tolerance ({tol} D): a baker computing in them cannot place its hits there within it, where SPEC's reference computes in 64 bits; {}",
                s.beyond_flagged, s.beyond, s.flagged, s.without()
            )
        })
    }
}

/// The share of texels where the reference hits and the map has a value
/// that agree within `tol` (a fraction of `D`).
fn share(reference: &TexelMap, read: &[f32], tol: f64) -> f64 {
    share_by(|t| reference.displacement(t), read, reference.max_dist, tol)
}

/// [`share`] against the reference's displacement `at(t)` of each texel.
fn share_by(at: impl Fn(usize) -> Option<f64>, read: &[f32], d: f64, tol: f64) -> f64 {
    tally_by(at, read, d, tol).share()
}

/// The [`Tally`] whose share [`share_by`] is.
fn tally_by(at: impl Fn(usize) -> Option<f64>, read: &[f32], d: f64, tol: f64) -> Tally {
    let mut tally = Tally::default();
    for (t, &m) in read.iter().enumerate() {
        tally.add(at(t), m, d, tol);
    }
    tally
}

/// [`share`] of the file read as `reading`, made a row at a time in
/// parallel without the map read so in memory: what the hint's many
/// readings of a large map are judged by.
fn reading_share(reference: &TexelMap, file: &MapFile, reading: Reading, tol: f64) -> f64 {
    reading_tally(reference, file, reading, tol).share()
}

/// The [`Tally`] whose share [`reading_share`] is.
fn reading_tally(reference: &TexelMap, file: &MapFile, reading: Reading, tol: f64) -> Tally {
    let (w, d) = (file.width as usize, reference.max_dist);
    (0..file.height as usize)
        .into_par_iter()
        .map(|y| {
            let mut tally = Tally::default();
            for x in 0..w {
                let m = displacement_at(file, reading, d, [x, y]);
                tally.add(reference.displacement(y * w + x), m, d, tol);
            }
            tally
        })
        .reduce(Tally::default, |a, b| Tally {
            compared: a.compared + b.compared,
            agree: a.agree + b.agree,
        })
}

/// The texels a share counts: compared where the reference hits and the
/// map has a value, and of those, the ones within the tolerance.
#[derive(Clone, Copy, Default)]
struct Tally {
    compared: u64,
    agree: u64,
}

impl Tally {
    /// Counts a texel with the reference's displacement `r` (none: a miss)
    /// and the map's value `m` (NaN: none).
    #[inline]
    fn add(&mut self, r: Option<f64>, m: f32, d: f64, tol: f64) {
        if let (Some(r), false) = (r, m.is_nan()) {
            self.compared += 1;
            self.agree += u64::from(within(r, m, d, tol));
        }
    }

    /// The share that agrees; 0 where nothing was compared.
    fn share(self) -> f64 {
        if self.compared == 0 {
            0.0
        } else {
            self.agree as f64 / self.compared as f64
        }
    }
}

/// A texel grid a baker may sample on instead of SPEC 1's centres: texel
/// `(x, y)` sampled at `u = (x + cu) / W` and `v = 1 - (y + cv) / H`, or,
/// where `ends`, at `u = x / (W - 1)` and `v = 1 - y / (H - 1)` (the first
/// and last texels' samples on the map's edges); where `sub` is more than
/// 1, the mean of `sub x sub` samples spread evenly over the texel around
/// that point (antialiasing by supersampling).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Grid {
    cu: f64,
    cv: f64,
    ends: bool,
    sub: u32,
}

impl Grid {
    /// SPEC 1's grid.
    const CENTRES: Grid = Grid {
        cu: 0.5,
        cv: 0.5,
        ends: false,
        sub: 1,
    };

    /// The grids tried: a half or a whole texel off each way (those whole
    /// texels off both ways by moving the reference's texels, the others
    /// by baking it again), the grid with samples on the edges, and 2 x 2
    /// and 4 x 4 samples a texel.
    fn others() -> Vec<Grid> {
        let mut grids = Vec::new();
        for step in [0.5, 1.0] {
            for du in [-step, 0.0, step] {
                for dv in [-step, 0.0, step] {
                    if (du, dv) != (0.0, 0.0) {
                        grids.push(Grid {
                            cu: 0.5 + du,
                            cv: 0.5 + dv,
                            ..Grid::CENTRES
                        });
                    }
                }
            }
        }
        grids.push(Grid {
            ends: true,
            ..Grid::CENTRES
        });
        for sub in [2, 4] {
            grids.push(Grid {
                sub,
                ..Grid::CENTRES
            });
        }
        grids
    }

    /// Whole texels off both ways: the reference's texel `(x - dx, y -
    /// dy)` is this grid's `(x, y)`.
    fn whole(self) -> Option<[i64; 2]> {
        let (du, dv) = (self.cu - 0.5, self.cv - 0.5);
        (!self.ends && self.sub == 1 && du.fract() == 0.0 && dv.fract() == 0.0)
            .then(|| [-du as i64, -dv as i64])
    }

    /// Where texel `(x, y)` is sampled, as a formula.
    fn describe(self) -> String {
        if self.ends {
            return "u = x / (W - 1), v = 1 - y / (H - 1)".into();
        }
        if self.sub > 1 {
            let k = self.sub;
            return format!(
                "u = (x + (i + 0.5) / {k}) / W, v = 1 - (y + (j + 0.5) / {k}) / H for i, j < {k}"
            );
        }
        let term = |c: f64, x: &str, n: &str| match c {
            0.0 => format!("{x} / {n}"),
            c if c < 0.0 => format!("({x} - {}) / {n}", -c),
            c => format!("({x} + {c}) / {n}"),
        };
        format!(
            "u = {}, v = 1 - {}",
            term(self.cu, "x", "W"),
            term(self.cv, "y", "H")
        )
    }

    /// What the grid says of the map's baker.
    fn cause(self) -> &'static str {
        match (self.ends, self.sub, self.whole()) {
            (true, _, _) => "its baker puts the first and last texels' samples on the map's edges (a grid of W - 1 steps), not at the texels' centres",
            (_, 2.., _) => "its baker averages several samples a texel (antialiasing): bake with one sample a texel, at its centre, to judge it",
            (_, _, Some(_)) => "its texels lie a whole texel off: rows or columns moved where the file was made or written (a flip off by one?)",
            _ => "its baker samples half a texel off the texels' centres (a convention of texel corners)",
        }
    }

    /// The move of a low UV that makes the reference's texel centres
    /// sample this grid's points: `uv` such that the centre at `c` meets
    /// the surface where the grid samples.
    fn moved(self, [w, h]: [f64; 2]) -> impl Fn([f32; 2]) -> [f32; 2] {
        let axis = move |n: f64, c: f64| -> (f64, f64) {
            if self.ends {
                // Centre (x + 0.5) / n to x / (n - 1).
                ((n - 1.0) / n, 0.5 / n)
            } else {
                (1.0, (0.5 - c) / n)
            }
        };
        let (au, bu) = axis(w, self.cu);
        let (av, mut bv) = axis(h, self.cv);
        if !self.ends {
            // v runs up, rows down: a sample further down is at a lower v.
            bv = -bv;
        }
        move |[u, v]: [f32; 2]| {
            [
                (au * f64::from(u) + bu) as f32,
                (av * f64::from(v) + bv) as f32,
            ]
        }
    }
}

impl Baker {
    /// Where a map out of bounds agrees far better with the reference
    /// sampled on another texel grid than SPEC 1's centres ([`Grid`]): a
    /// baker or a writer off by half a texel or a whole one, or averaging
    /// samples. Each grid but the whole-texel shifts bakes the reference
    /// again (at the map's size, or `sub` times it), where memory allows;
    /// only for a map out of bounds, each bake where half of `memory`
    /// holds it. Tells `log` before it bakes.
    pub(super) fn another_grid(&self, evidence: &Evidence<'_>) -> Option<String> {
        let Evidence {
            params,
            reference,
            read,
            memory,
            log,
            ..
        } = *evidence;
        let tol = evidence.loose_tol();
        let d = reference.max_dist;
        let size = [f64::from(params.width), f64::from(params.height)];
        // Nine bakes of the map's size and more: up to 4096 x 4096 (a few
        // seconds at that size here).
        if size[0] * size[1] > SUPERSAMPLED_TEXELS as f64 {
            return None;
        }
        let memory = memory / 2;
        if params.check_memory(memory).is_ok() {
            log("the values are out of bounds and no other reading fits them: baking the reference on other texel grids, to say why");
        }
        let (best, grid) = Grid::others()
            .into_iter()
            .filter_map(|g| {
                if let Some(by) = g.whole() {
                    let at = shifted(reference, by);
                    return Some((share_by(at, read, d, tol), g));
                }
                let mut p = params.clone();
                (p.width, p.height) = (params.width * g.sub, params.height * g.sub);
                // Supersampled up to 4096 x 4096 samples (2 x 2 of a 2048
                // map, 4 x 4 of a 1024 one): a second at most here.
                if g.sub > 1 && u64::from(p.width) * u64::from(p.height) > SUPERSAMPLED_TEXELS {
                    return None;
                }
                p.check_memory(memory).ok()?;
                let map = self.bake_moved(&p, g.moved(size));
                // (Not `alternative_share`: a grid's islands are the
                // reference's moved by up to a texel, and a map padded
                // beyond them has values where they end.)
                let s = if g.sub == 1 {
                    share(&map, read, tol)
                } else {
                    let mean = box_mean(&map, g.sub);
                    share_by(|t| (!mean[t].is_nan()).then_some(mean[t]), read, d, tol)
                };
                Some((s, g))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))?;
        if !evidence.far_better(best) {
            return None;
        }
        let how = match grid.sub {
            1 => format!("at {}", grid.describe()),
            k => format!("{k} x {k} times a texel and averaged ({})", grid.describe()),
        };
        Some(format!(
            "the map agrees far better with the reference sampled {how} than at SPEC 1's texel centres, {}: {:.1}% within {tol} D against {:.1}%; {}",
            Grid::CENTRES.describe(),
            100.0 * best,
            100.0 * evidence.base(),
            grid.cause()
        ))
    }
}

/// Whether a share agrees far better than the map's as judged (`base`):
/// at least half, and a quarter of the texels out at most of those out
/// as judged, a hundredth more in.
fn far_better(best: f64, base: f64) -> bool {
    best >= 0.5 && 4.0 * (1.0 - best) <= 1.0 - base && best >= base + 0.01
}

impl Baker {
    /// Where the map agrees far better with the reference baked with back
    /// faces treated the other way (culled where they were not, or kept
    /// where they were): its baker's choice, which the file cannot show.
    /// One bake, where half of `memory` holds it; tells `log` first.
    pub(super) fn other_faces(&self, evidence: &Evidence<'_>) -> Option<String> {
        let tol = evidence.loose_tol();
        let mut p = evidence.params.clone();
        p.cull_backfaces = !p.cull_backfaces;
        p.check_memory(evidence.memory / 2).ok()?;
        let (with, how) = if p.cull_backfaces {
            (
                "with --cull-backfaces",
                "ignores high triangles facing away from the low one",
            )
        } else {
            (
                "without --cull-backfaces",
                "keeps high triangles facing away from the low one",
            )
        };
        (evidence.log)(&format!("the values are out of bounds and no other reading fits them: baking the reference {with}, to say why"));
        let other = self.bake(&p).ok()?.map;
        let best = evidence.alternative_share(|t| other.displacement(t));
        evidence.far_better(best).then(|| {
            format!(
                "the map agrees far better with the reference baked {with}: {:.1}% within {tol} D against {:.1}%; its baker {how}",
                100.0 * best,
                100.0 * evidence.base()
            )
        })
    }
}

/// The most texels of a map that [`Baker::another_grid`] looks at, and
/// the most samples a supersampled grid of it bakes.
const SUPERSAMPLED_TEXELS: u64 = 4096 * 4096;

/// Per texel of a map `k` times smaller each way than `fine`, the mean of
/// the displacements of its `k x k` texels of `fine` that hit, in row
/// order; NaN where none does.
fn box_mean(fine: &TexelMap, k: u32) -> Vec<f64> {
    let (fw, k) = (fine.width as usize, k as usize);
    let (w, h) = (fw / k, fine.height as usize / k);
    let mut out = vec![f64::NAN; w * h];
    for (t, o) in out.iter_mut().enumerate() {
        let (x, y) = (t % w, t / w);
        let (mut sum, mut n) = (0.0, 0u32);
        for j in 0..k {
            for i in 0..k {
                if let Some(v) = fine.displacement((y * k + j) * fw + x * k + i) {
                    (sum, n) = (sum + v, n + 1);
                }
            }
        }
        if n > 0 {
            *o = sum / f64::from(n);
        }
    }
    out
}

/// The reference's displacement of texel `(x - dx, y - dy)` as texel
/// `t = (x, y)`'s: the reference moved by whole texels.
fn shifted(reference: &TexelMap, [dx, dy]: [i64; 2]) -> impl Fn(usize) -> Option<f64> + '_ {
    let (w, h) = (i64::from(reference.width), i64::from(reference.height));
    move |t: usize| {
        let (x, y) = (t as i64 % w - dx, t as i64 / w - dy);
        let inside = (0..w).contains(&x) && (0..h).contains(&y);
        inside
            .then(|| reference.displacement((y * w + x) as usize))
            .flatten()
    }
}

/// Where a map out of bounds under every reading still agrees with the
/// reference to ten times the tolerance (at least `1e-2 D`) on nine texels
/// in ten: the same surface, measured another way, and what that usually
/// is. Blender's bake of the bunny along smooth normals agreed on 72% of
/// the texels within `1e-3 D` and on 98% within `1e-2 D`.
///
/// Only where the looser tolerance takes in half or more of the texels
/// beyond the verdict's: a map right on nine texels in ten and far off on
/// the rest is not near everywhere.
pub(super) fn another_projection(evidence: &Evidence<'_>) -> Option<String> {
    let tol = evidence.tol;
    let loose = (10.0 * tol).max(1e-2);
    let near = share(evidence.reference, evidence.read, loose);
    let strict = evidence.agree;
    (near >= 0.9 && near - strict >= 0.5 * (1.0 - strict)).then(|| {
        format!(
            "{:.1}% of the compared texels agree within {loose} D, though not within {tol} D: the same surface, measured another way; the usual cause is a baker casting along the low mesh's interpolated (smooth) normals or a cage, where SPEC 5 projects along each low triangle's flat face normal: bake with face normals (flat shading); else the baker's precision (--tolerance)",
            100.0 * near
        )
    })
}

/// Where half or more of the compared texels beyond the tolerance hold
/// values beyond `±D` (by more than the tolerance), which SPEC 5 cannot
/// give: no surface farther than `D` along the normal is looked for, so
/// the map was baked with a larger distance (its rays found outer
/// surfaces the reference's did not), or is scaled otherwise. Names the
/// largest value as the distance to try.
pub(super) fn beyond_max_dist(evidence: &Evidence<'_>) -> Option<String> {
    let (read, d) = (evidence.read, evidence.reference.max_dist);
    let limit = (1.0 + evidence.tol) * d;
    // (Infinities are no distance: `infinite_values` names them.)
    let outside = |m: f32| m.is_finite() && f64::from(m).abs() > limit;
    let s = evidence.split(|t| outside(read[t]));
    let (mut all, mut largest) = (0u64, 0.0f64);
    for &m in read.iter().filter(|m| !m.is_nan()) {
        if outside(m) {
            all += 1;
            largest = largest.max(f64::from(m).abs());
        }
    }
    s.explains().then(|| {
        format!(
            "{} of the {} compared texels beyond the tolerance hold values outside [-D, D] ({all} of the map's texels in all, the largest {} D): SPEC 5 looks for no surface farther than D = {d} along the normal, so the map was baked with a larger distance (--max-dist {} or more?) or is scaled otherwise",
            s.beyond_flagged,
            s.beyond,
            short(largest / d),
            short(largest)
        )
    })
}

/// Where half or more of the compared texels beyond the tolerance hold
/// one value where the reference finds a surface: what bakers write
/// where their rays find nothing, 0 most often (within `zero`, the file's
/// rounding as read, it is called 0), or the file's own 0 (`file_zero` as
/// read: `-D` for a fraction of `[-D, D]`). Where one distance parts the
/// surfaces under those texels from those under the texels the map
/// agrees on, its baker looked less far than `D` (a smaller distance, ray
/// length or cage), and the note names that distance; else its rays
/// missed there. The verdict stands.
pub(super) fn where_nothing_was_found(
    evidence: &Evidence<'_>,
    zero: f64,
    file_zero: f32,
) -> Option<String> {
    let Evidence {
        reference,
        read,
        tol,
        ..
    } = *evidence;
    let d = reference.max_dist;
    let value = most_common_beyond(evidence)?;
    let blank = |t: usize| read[t] == value;
    let s = evidence.split(blank);
    if !s.explains() {
        return None;
    }
    // How far out the surfaces lie under the texels the map agrees on
    // with a value of its own (a 0 within the tolerance may be a miss),
    // and under those it reads 0 at beyond the tolerance.
    let (mut agreed, mut missed) = (Vec::new(), Vec::new());
    for (t, &m) in read.iter().enumerate() {
        let (Some(r), false) = (reference.displacement(t), m.is_nan()) else {
            continue;
        };
        match (within(r, m, d, tol), blank(t)) {
            (true, false) => agreed.push(r.abs()),
            (false, true) => missed.push(r.abs()),
            _ => (),
        }
    }
    // (With room for the value's own rounding to `f32` when read.)
    let what = if f64::from(value).abs() <= zero * (1.0 + 1e-3) {
        "0".to_string()
    } else if value == file_zero {
        format!("{} (the file's 0)", short(f64::from(value)))
    } else {
        short(f64::from(value))
    };
    let why = match split_distance(agreed, missed) {
        _ if s.others == 0 => "the map holds it at every compared texel: nothing baked, or the wrong file, channel or layer".to_string(),
        Some(split) => {
            // Judged at a distance the baker may have used, it may pass.
            let judge_at = split.agreed.map_or(String::new(), |a| {
                format!(
                    "; judged at such a distance, --max-dist {}?",
                    exact(round_between(a, split.missed))
                )
            });
            let but = match split.wrong {
                0 => String::new(),
                n => format!(" (all but {n} of those texels)"),
            };
            // A value as far out as the split is where the baker clamps.
            let v = f64::from(value).abs();
            let clamped = v >= 0.99 * split.agreed.unwrap_or(f64::INFINITY) && v <= 1.01 * split.missed;
            let (what_it_is, how) = if clamped {
                ("a clamp", "clamps its values at the distance it looks to")
            } else {
                ("what bakers write for a miss", "looked for surfaces only that far")
            };
            format!(
                "{what_it_is}: the texels it agrees on have their surfaces within {} of the low one and those it reads {what} at {} or farther{but}: its baker {how} (a smaller --max-dist, ray length or cage), where SPEC 5 looks to D = {d}{judge_at}",
                short(split.agreed.unwrap_or(0.0)),
                short(split.missed)
            )
        }
        None => "what bakers write for a miss: its baker found no surface there (rays that miss, or a cage that does not reach it), where SPEC 5's projection finds one within D".to_string(),
    };
    // (A blank map has no others to count.)
    let without = match s.others {
        0 => String::new(),
        _ => format!("; {}", s.without()),
    };
    Some(format!(
        "{} of the {} compared texels beyond the tolerance read one value, {what}, where the reference finds a surface ({} of the compared texels read it): {why}{without}",
        s.beyond_flagged, s.beyond, s.flagged
    ))
}

/// The finite value most of the compared texels beyond the tolerance
/// hold, if half or more of them hold one (`0.0` for `-0.0`; infinite
/// values have a note of their own).
fn most_common_beyond(evidence: &Evidence<'_>) -> Option<f32> {
    let (reference, read, d) = (
        evidence.reference,
        evidence.read,
        evidence.reference.max_dist,
    );
    let mut beyond: Vec<u32> = (0..read.len())
        .filter_map(|t| {
            let (r, m) = (reference.displacement(t)?, read[t]);
            (!m.is_nan() && !within(r, m, d, evidence.tol)).then_some((m + 0.0).to_bits())
        })
        .collect();
    beyond.sort_unstable();
    let (bits, run) = beyond
        .chunk_by(|a, b| a == b)
        .filter(|run| f32::from_bits(run[0]).is_finite())
        .map(|run| (run[0], run.len()))
        .max_by_key(|&(_, n)| n)?;
    (2 * run >= beyond.len()).then_some(f32::from_bits(bits))
}

/// How many of the map's values, as read, are infinite (no displacement
/// is), where any are.
pub(super) fn infinite_values(read: &[f32]) -> Option<String> {
    let n = read.iter().filter(|m| m.is_infinite()).count();
    (n > 0).then(|| {
        format!("{n} of the map's values are infinite, which no displacement is: a division by zero in its baker, or a value it writes for a miss (a mask would say so)")
    })
}

/// Another reading of the file that agrees far better than `reading`.
/// `read` is the map as `reading` gives it (already computed). The hint in
/// words, and the reading.
pub(super) fn hint(
    reference: &TexelMap,
    file: &MapFile,
    (reading, read): (Reading, &[f32]),
    tol: f64,
    agree: f64,
) -> Option<(String, Reading)> {
    // Conventions are judged at the ray profile's tolerance at least: the
    // question is which reading the map was meant in, not its precision.
    let tol = tol.max(1e-3);
    let as_read = tally_by(|t| reference.displacement(t), read, reference.max_dist, tol);
    let base = as_read.share();
    // No reading can then agree by the fifth more asked below (a share is
    // at most 1): the readings are not made. Most maps judged are so.
    if base + 0.2 > 1.0 {
        return None;
    }
    let (s, r) = best_reading(reference, file, (reading, as_read.compared), tol)?;
    if s < base + 0.2 || s < 0.5 {
        return None;
    }
    let mut text = format!(
        "the map reads better another way: read {}, {:.1}% agree (against {:.1}% as read)",
        options_between(reading, r).join(" "),
        100.0 * s,
        100.0 * agree.max(base)
    );
    // A range symmetric about 0 is the normalized encoding of another D.
    if let Some([lo, hi]) = r
        .range
        .filter(|[lo, hi]| (lo + hi).abs() <= 1e-3 * (hi - lo).abs())
    {
        let other = six_digits(0.5 * (hi - lo).abs());
        text.push_str(&format!(
            "; a range of -{other} to {other} is the normalized encoding with D = {other}: was the map baked with --max-dist {other}?"
        ));
    }
    Some((text, r))
}

/// Of the readings other than `reading` (every encoding, flip and sign,
/// and the range fitted with the rows either way; each also decoded from
/// sRGB where the file holds fractions, as an image saved as colour
/// does), the one that agrees within `tol D` on the most texels, with its
/// share. Only
/// readings that compare half as many texels as `reading` does
/// (`compared`) or more count: a map with texels without a value,
/// flipped, can put them over most of the reference's hits and agree on
/// the two texels left (a map right but for its misses, read flipped:
/// 100% of 2 compared against 75% of 262); nor do fitted ranges that
/// make every value one number.
fn best_reading(
    reference: &TexelMap,
    file: &MapFile,
    (reading, compared): (Reading, u64),
    tol: f64,
) -> Option<(f64, Reading)> {
    // Readings are ranked by how many texels they agree on (a share of
    // the reference's hits), which a reading that moves the map's values
    // off the reference's cannot raise; the share is what the hint says.
    let hits = reference.counts().hit.max(1) as f64;
    let score = |t: Tally| t.agree as f64 / hits;
    let enough = |r: Reading| {
        let t = reading_tally(reference, file, r, tol);
        (2 * t.compared >= compared).then_some(t)
    };
    let mut best: Option<(Tally, Reading)> = None;
    let transfers: &[bool] = if file.holds_fractions() || reading.srgb {
        &[false, true]
    } else {
        &[false]
    };
    for &srgb in transfers {
        for encoding in [Encoding::Raw, Encoding::Normalized] {
            for flip_v in [false, true] {
                for negate in [false, true] {
                    let r = Reading {
                        encoding,
                        range: None,
                        flip_v,
                        negate,
                        srgb,
                    };
                    if r == reading {
                        continue;
                    }
                    let Some(t) = enough(r) else {
                        continue;
                    };
                    if best.is_none_or(|(b, _)| score(t) > score(b)) {
                        best = Some((t, r));
                    }
                }
            }
        }
    }
    for &srgb in transfers {
        for flip_v in [false, true] {
            let Some(range) = fitted_range(reference, file, (flip_v, srgb), tol) else {
                continue;
            };
            // A range within ten tolerances reads every value as about one
            // number: a constant map, which agrees where the reference is
            // flat at it, not a reading.
            if (range[1] - range[0]).abs() < 10.0 * tol * reference.max_dist {
                continue;
            }
            let r = Reading {
                encoding: reading.encoding,
                range: Some(range),
                flip_v,
                negate: false,
                srgb,
            };
            let Some(t) = enough(r) else {
                continue;
            };
            // Only where the conventions above fall short: a fit always
            // agrees a little better than the reading it approximates.
            if best.is_none_or(|(b, _)| score(t) > score(b) + 0.01) {
                best = Some(round_range(reference, file, (t, r), tol));
            }
        }
    }
    best.map(|(t, r)| (t.share(), r))
}

/// The options that turn reading `from` into `to`, as a hint names them
/// (`with --flip-v`, `without --negate`, `with --range 0 2`).
fn options_between(from: Reading, to: Reading) -> Vec<String> {
    let flag = |on: bool, option: &str| {
        if on {
            format!("with {option}")
        } else {
            format!("without {option}")
        }
    };
    let mut opts = Vec::new();
    if to.flip_v != from.flip_v {
        opts.push(flag(to.flip_v, "--flip-v"));
    }
    if to.negate != from.negate {
        opts.push(flag(to.negate, "--negate"));
    }
    if to.srgb != from.srgb {
        opts.push(flag(to.srgb, "--srgb"));
    }
    match (to.range, from.range) {
        (Some([lo, hi]), _) => opts.push(format!("with --range {lo} {hi}")),
        (None, given) => {
            if given.is_some() {
                opts.push("without --range".into());
            }
            if to.encoding != from.encoding || given.is_some() {
                opts.push(match to.encoding {
                    Encoding::Raw => "with --encoding raw".into(),
                    Encoding::Normalized => "with --encoding normalized".into(),
                });
            }
        }
    }
    opts
}

/// The range `[lo, hi]` (to six significant digits) that best maps the
/// file's values onto the reference's displacements, rows flipped where
/// `flip_v` and values decoded from sRGB where `srgb`: a least-squares line, fitted twice more on the texels within
/// `20 tol D` of the last (silhouettes and creases pull a plain fit off).
/// `None` where fewer than 16 texels or a single value are there.
fn fitted_range(
    reference: &TexelMap,
    file: &MapFile,
    (flip_v, srgb): (bool, bool),
    tol: f64,
) -> Option<[f64; 2]> {
    let raw = Reading {
        encoding: Encoding::Raw,
        range: None,
        flip_v,
        negate: false,
        srgb,
    };
    let values = displacements(file, raw, reference.max_dist);
    // Each texel with a value in both, as (value, reference); not kept in
    // a list, which at 16384 texels a side would take gigabytes.
    let pairs = || {
        values
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_nan())
            .filter_map(|(t, &v)| Some((f64::from(v), reference.displacement(t)?)))
    };
    // About the means, so that values far from 0 with a small spread
    // (a normalized map near 0.5) keep their digits.
    let fit = |keep: &dyn Fn(f64, f64) -> bool| {
        let (mut n, mut sv, mut sr) = (0.0, 0.0, 0.0);
        for (v, r) in pairs().filter(|&(v, r)| keep(v, r)) {
            (n, sv, sr) = (n + 1.0, sv + v, sr + r);
        }
        let (mv, mr) = (sv / n, sr / n);
        let (mut vv, mut vr) = (0.0, 0.0);
        for (v, r) in pairs().filter(|&(v, r)| keep(v, r)) {
            (vv, vr) = (vv + (v - mv) * (v - mv), vr + (v - mv) * (r - mr));
        }
        (n >= 16.0 && vv > 0.0).then(|| {
            let a = vr / vv;
            (a, mr - a * mv)
        })
    };
    let near = 20.0 * tol * reference.max_dist;
    let mut line = fit(&|_, _| true)?;
    for _ in 0..2 {
        let (a, b) = line;
        line = fit(&|v, r| (a * v + b - r).abs() <= near).unwrap_or(line);
    }
    let (a, b) = line;
    let (lo, hi) = (b, a + b);
    // Both ends to one decimal step: six digits of the larger, and never
    // coarser than a tenth of the tolerance (which moves a displacement
    // by a twentieth of it at most), so that an end the fit puts at 1e-15
    // of the other reads 0, and the rounding costs no texel.
    let step = (1e-6 * lo.abs().max(hi.abs())).min(0.1 * tol * reference.max_dist);
    let (lo, hi) = (to_step(lo, step), to_step(hi, step));
    (lo.is_finite() && hi.is_finite() && lo != hi).then_some([lo, hi])
}

/// A fitted reading `r` (with its tally `t`) with its range's ends at
/// the fewest significant digits (of the larger end, up to six) that
/// agree on as large a share, and at a tenth of the tolerance too (so
/// that the rounding does not move the displacements much within it),
/// with its tally: a fit to 16-bit values of `[0.3, -0.3]` lands on
/// `0.2999994 -0.2999993`, and reads `0.3 -0.3`.
fn round_range(
    reference: &TexelMap,
    file: &MapFile,
    (t, r): (Tally, Reading),
    tol: f64,
) -> (Tally, Reading) {
    let Some([lo, hi]) = r.range else {
        return (t, r);
    };
    let tight = reading_share(reference, file, r, 0.1 * tol);
    let top = lo.abs().max(hi.abs());
    for digits in 1..=6 {
        let step = 10f64.powi(top.log10().floor() as i32 + 1 - digits);
        let range = [to_step(lo, step), to_step(hi, step)];
        if range[0] == range[1] {
            continue;
        }
        let c = Reading {
            range: Some(range),
            ..r
        };
        let ct = reading_tally(reference, file, c, tol);
        if ct.share() >= t.share() && reading_share(reference, file, c, 0.1 * tol) >= tight {
            return (ct, c);
        }
    }
    (t, r)
}

/// `x` rounded to a multiple of the power of ten at or below `step`, as a
/// hint prints it (`0`, never `-0`).
fn to_step(x: f64, step: f64) -> f64 {
    if !(step > 0.0 && step.is_finite() && x.is_finite()) {
        return x;
    }
    let digits = -step.log10().floor() as i32;
    // Divided by a power of ten rather than multiplied by its inverse,
    // which is not exact: `0.3`, not `0.30000000000000004`.
    let r = if digits >= 0 {
        let scale = 10f64.powi(digits);
        (x * scale).round() / scale
    } else {
        let scale = 10f64.powi(-digits);
        (x / scale).round() * scale
    };
    r + 0.0
}

/// `x` to six significant digits as a message prints it: in decimal
/// between 1e-4 and 1e6, else with an exponent (`5e30`, not thirty-one
/// digits).
fn short(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-4..1e6).contains(&a) {
        six_digits(x).to_string()
    } else {
        let text = format!("{x:.5e}");
        let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        format!("{mantissa}e{exponent}")
    }
}

/// Where the surfaces under the texels a map agrees on (`agreed`, their
/// distances from the low surface) and under those it reads 0 at
/// (`missed`) part at one distance: the fewest on the wrong side of it
/// that any distance gives, and of the distances that give so few, the
/// one with the fewest digits, with the farthest agreed surface below it
/// (if any) and the nearest missed one at or beyond it. `None` where more
/// than one in a hundred of `missed` are on the wrong side, or nothing
/// agrees: then no distance tells them apart. A baker's own rounding at the end of its
/// rays puts a few there (9 of Blender's 1517 on the bunny at `D =
/// 0.0004`, which is also a distance with the fewest).
fn split_distance(mut agreed: Vec<f64>, mut missed: Vec<f64>) -> Option<DistanceSplit> {
    if agreed.is_empty() {
        return None;
    }
    agreed.sort_by(f64::total_cmp);
    missed.sort_by(f64::total_cmp);
    // Split below `missed[i]`: the `i` nearer missed ones and the agreed
    // ones at `missed[i]` or farther are on the wrong side.
    let splits: Vec<DistanceSplit> = (0..missed.len())
        .map(|i| {
            let below = agreed.partition_point(|&a| a < missed[i]);
            DistanceSplit {
                agreed: below.checked_sub(1).map(|k| agreed[k]).filter(|&a| a > 0.0),
                missed: missed[i],
                wrong: i + agreed.len() - below,
            }
        })
        .collect();
    let fewest = splits.iter().map(|s| s.wrong).min()?;
    if 100 * fewest > missed.len() {
        return None;
    }
    splits
        .into_iter()
        .filter(|s| s.wrong == fewest)
        .min_by_key(|s| {
            s.agreed
                .map_or(usize::MAX, |a| digits(round_between(a, s.missed)))
        })
}

/// See [`split_distance`].
struct DistanceSplit {
    agreed: Option<f64>,
    missed: f64,
    wrong: usize,
}

/// The significant digits of `x` as printed (its shortest form).
fn digits(x: f64) -> usize {
    let text = format!("{:e}", x.abs());
    let mantissa = text.split_once('e').map_or(text.as_str(), |(m, _)| m);
    mantissa.bytes().filter(u8::is_ascii_digit).count()
}

/// The number with the fewest significant digits in `[a, b)` (`0 < a <
/// b`): `0.0004` between `0.00039999` and `0.000400022`; `a` where no
/// shorter one lies between.
fn round_between(a: f64, b: f64) -> f64 {
    let first = a.log10().floor() as i32;
    (0..17)
        .map(|k| {
            // Up to the next multiple of the power of ten, divided by one
            // rather than multiplied by its inverse (see `to_step`).
            let p = first - k;
            if p >= 0 {
                (a / 10f64.powi(p)).ceil() * 10f64.powi(p)
            } else {
                (a * 10f64.powi(-p)).ceil() / 10f64.powi(-p)
            }
        })
        .find(|&x| a <= x && x < b)
        .unwrap_or(a)
}

/// `x` in the fewest digits that read back as `x` (a distance between two
/// close ones must not be rounded out of their interval), as [`short`]
/// lays numbers out: `0.0004`, `5.01e-6`.
fn exact(x: f64) -> String {
    if x == 0.0 || (1e-4..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// `x` to six significant digits, as a hint prints it.
fn six_digits(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(5 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::verify::{Profile, Samples, VerifyOptions};

    /// A small heightfield pair's baker.
    fn heightfield_baker() -> Baker {
        let (high, low) = crate::samples::heightfield_pair(3, 12);
        Baker::new(
            crate::Pair::new(&high, &low).unwrap(),
            crate::TreeKind::Octree,
        )
    }

    /// The ray profile for a map of world units baked with `d`.
    fn ray_options(d: f64) -> VerifyOptions {
        VerifyOptions {
            encoding: Some(Encoding::Raw),
            ..VerifyOptions::new(Profile::Ray, d)
        }
    }

    /// A square map of `f32` values, without a mask.
    fn square_map(size: u32, values: Vec<f32>) -> MapFile {
        MapFile {
            width: size,
            height: size,
            values,
            mask: None,
            samples: Samples::F32,
        }
    }

    /// The verdict's failure line that contains `what`, if it has one.
    fn said<'a>(v: &'a crate::Verdict, what: &str) -> Option<&'a String> {
        v.failures.iter().find(|f| f.contains(what))
    }

    /// A square map's displacements as a file holds them (`f32`, NaN where
    /// it misses).
    fn map_of(m: &TexelMap) -> MapFile {
        let values = (0..m.winner.len())
            .map(|t| m.displacement(t).map_or(f32::NAN, |v| v as f32))
            .collect();
        square_map(m.width, values)
    }

    /// A heightfield with a second one `offset` above it (wound inward
    /// where `inward`), under a small low mesh.
    fn layered_baker(seed: u64, offset: f64, inward: bool) -> Baker {
        let mut rng = crate::samples::Rng::new(seed);
        let mut high = crate::samples::heightfield(&mut rng, 10, 0.0);
        let outer = crate::samples::heightfield(&mut rng, 10, offset);
        let base = high.positions.len() as u32;
        high.positions.extend(&outer.positions);
        high.triangles
            .extend(outer.triangles.iter().map(|&[a, b, c]| {
                if inward {
                    [a + base, c + base, b + base]
                } else {
                    [a + base, b + base, c + base]
                }
            }));
        let (_, low) = crate::samples::heightfield_pair(3, 2);
        Baker::new(
            crate::Pair::new(&high, &low).unwrap(),
            crate::TreeKind::Octree,
        )
    }

    /// The reference, except where low triangles overlap in UV: there
    /// another value, as a baker that gives those texels to another
    /// triangle has. Out of bounds, and the overlaps named, with the
    /// share that agrees without them; the same change elsewhere is not
    /// put down to them.
    #[test]
    fn disagreement_where_uvs_overlap_is_named() {
        let baker = heightfield_baker();
        let (size, d) = (96, 0.2);
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let setup = baker.low_setup(size, size);
        let overlapped = setup.overlapped();
        // The owner map counts them its own way.
        assert_eq!(
            overlapped.iter().filter(|&&o| o).count() as u64,
            setup.overlap
        );
        let exact = map_of(&reference).values;
        let hits = |o: bool| -> Vec<usize> {
            (0..exact.len())
                .filter(|&t| !exact[t].is_nan() && overlapped[t] == o)
                .collect()
        };
        let there = hits(true);
        assert!(there.len() > 100, "{}", there.len());
        let map_with = |texels: &[usize]| {
            let mut values = exact.clone();
            for &t in texels {
                values[t] += (0.5 * d) as f32;
            }
            square_map(size, values)
        };
        let opts = ray_options(d);
        let v = baker.verify(&map_with(&there), &opts).unwrap();
        assert!(!v.within_bounds);
        let line = said(&v, "overlapping UVs").unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(
            line.starts_with(&format!("{n} of the {n} compared", n = there.len()))
                && line.contains("without them, 100.000%"),
            "{line}"
        );
        let elsewhere = &hits(false)[..there.len()];
        let v = baker.verify(&map_with(elsewhere), &opts).unwrap();
        assert!(!v.within_bounds);
        assert!(said(&v, "overlapping UVs").is_none(), "{:?}", v.failures);
    }

    /// A high triangle with corners a million units away lies over half
    /// of the map: where a map differs under it, the verdict says 32-bit
    /// floats fall short there, with the share that agrees without those
    /// texels; where a map differs as much elsewhere, it does not, and
    /// nor under a triangle whose corners 32-bit floats hold closely
    /// enough (a thousand units away).
    #[test]
    fn disagreement_under_far_triangles_is_named() {
        let (size, d) = (96, 0.2);
        let with_triangle = |reach: f32| {
            let (mut high, low) = crate::samples::heightfield_pair(3, 12);
            let far = [[0.5, -reach, 0.0], [0.5, reach, 0.0], [-reach, 0.0, 0.0]];
            let n = high.positions.len() as u32;
            high.positions.extend(far);
            high.triangles.push([n, n + 1, n + 2]);
            let alone = crate::Mesh {
                positions: far.to_vec(),
                triangles: vec![[0, 1, 2]],
                ..crate::Mesh::default()
            };
            let under = Baker::new(
                crate::Pair::new(&alone, &low).unwrap(),
                crate::TreeKind::Octree,
            )
            .bake(&BakeParams::new(size, size, d))
            .unwrap()
            .map
            .winner;
            let pair = crate::Pair::new(&high, &low).unwrap();
            (Baker::new(pair, crate::TreeKind::Octree), under)
        };
        let named = |reach: f32, differ_under: bool| {
            let (baker, under) = with_triangle(reach);
            let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
            let mut values = map_of(&reference).values;
            let texels: Vec<usize> = (0..values.len())
                .filter(|&t| !values[t].is_nan() && (under[t] != crate::NONE) == differ_under)
                .collect();
            assert!(texels.len() > 1000, "{}", texels.len());
            for &t in &texels[..1000] {
                values[t] += (0.5 * d) as f32;
            }
            let v = baker
                .verify(&square_map(size, values), &ray_options(d))
                .unwrap();
            assert!(!v.within_bounds);
            said(&v, "32-bit floats").cloned()
        };
        let line = named(1e6, true).expect("the far triangle named");
        assert!(
            line.starts_with("1000 of the 1000 compared texels beyond the tolerance lie under high triangles with corners 1.7e3 or more from the origin (up to 1.0e6;")
                && line.contains("without them, 100.000%"),
            "{line}"
        );
        assert_eq!(named(1e6, false), None);
        assert_eq!(named(1e3, true), None);
        // The whole pair far from the origin: every texel lies under far
        // triangles (found without another bake).
        let (mut high, mut low) = crate::samples::heightfield_pair(3, 12);
        for p in high.positions.iter_mut().chain(low.positions.iter_mut()) {
            p[0] += 3e4;
        }
        let baker = Baker::new(
            crate::Pair::new(&high, &low).unwrap(),
            crate::TreeKind::Octree,
        );
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let values = (0..reference.winner.len())
            .map(|t| {
                reference
                    .displacement(t)
                    .map_or(f32::NAN, |v| (v + 0.5 * d) as f32)
            })
            .collect();
        let logged = std::cell::Cell::new(0);
        let v = baker
            .verify_with_progress(&square_map(size, values), &ray_options(d), &|_| {
                logged.set(logged.get() + 1);
            })
            .unwrap();
        let line = said(&v, "32-bit floats");
        assert!(
            line.is_some_and(|f| f.ends_with("every compared texel lies there")),
            "{:?}",
            v.failures
        );
        // The reference's bake alone: a range fits (the hint), so no grid
        // is baked, and the part is not either.
        assert_eq!(logged.get(), 1);
        assert!(v.hint.is_some());
    }

    /// A second surface 2.5 D out over the first: a map baked with 4 D
    /// finds it, SPEC 5 with D does not, and the verdict names the larger
    /// distance; a map as wrong but within [-D, D] is not put down to it.
    #[test]
    fn a_map_baked_farther_out_is_named() {
        let baker = layered_baker(7, 0.5, false);
        let (size, d) = (64, 0.2);
        let far = baker
            .bake(&BakeParams::new(size, size, 4.0 * d))
            .unwrap()
            .map;
        let v = baker.verify(&map_of(&far), &ray_options(d)).unwrap();
        assert!(!v.within_bounds);
        let line = said(&v, "outside [-D, D]");
        assert!(
            line.is_some_and(
                |f| f.contains("so the map was baked with a larger distance (--max-dist 0.")
            ),
            "{:?}",
            v.failures
        );
        let mut wrong = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        for z in wrong.depth.iter_mut().step_by(3) {
            *z = 1.0 - *z;
        }
        let v = baker.verify(&map_of(&wrong), &ray_options(d)).unwrap();
        assert!(!v.within_bounds);
        assert!(said(&v, "outside [-D, D]").is_none(), "{:?}", v.failures);
    }

    /// An outer layer wound inward over the surface: with back faces
    /// culled the surface wins, else the layer. A map baked one way and
    /// judged the other is out of bounds, and the verdict names the
    /// option; judged as baked, it passes.
    #[test]
    fn a_map_baked_with_back_faces_treated_otherwise_is_named() {
        let baker = layered_baker(11, 0.12, true);
        let (size, d) = (64, 0.3);
        let baked = |cull: bool| {
            let mut p = BakeParams::new(size, size, d);
            p.cull_backfaces = cull;
            map_of(&baker.bake(&p).unwrap().map)
        };
        let judged = |map: &MapFile, cull: bool| {
            let opts = VerifyOptions {
                cull_backfaces: cull,
                ..ray_options(d)
            };
            baker.verify(map, &opts).unwrap()
        };
        for cull in [false, true] {
            let map = baked(cull);
            assert!(judged(&map, cull).within_bounds);
            let v = judged(&map, !cull);
            assert!(!v.within_bounds);
            let with = if cull { "with" } else { "without" };
            let start = format!("the map agrees far better with the reference baked {with} --cull-backfaces: 100.0% within 0.001 D");
            assert!(
                v.failures.iter().any(|f| f.starts_with(&start)),
                "{:?}",
                v.failures
            );
        }
    }

    /// A baker that looked less far than `D` writes 0 where the reference
    /// finds the farther surfaces: named, with a distance between the two
    /// that judges the map as baked (it then passes), and not taken for
    /// the same surface measured another way. Zeros scattered over the
    /// map are named without a distance; a map wrong but nowhere 0 is not
    /// put down to misses.
    #[test]
    fn a_map_that_found_nothing_where_the_reference_does_is_named() {
        let baker = heightfield_baker();
        let (size, d) = (96, 0.2);
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let mut far: Vec<f64> = (0..reference.winner.len())
            .filter_map(|t| reference.displacement(t).map(f64::abs))
            .collect();
        far.sort_by(f64::total_cmp);
        // A distance that leaves the farthest twelfth of the surface out:
        // the rest agrees, more than nine texels in ten, and no looser
        // tolerance takes the twelfth in.
        let near = round_between(far[far.len() * 11 / 12], 1.0);
        let baked_with = |d: f64| -> Vec<f32> {
            let m = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
            (0..m.winner.len())
                .map(|t| match (m.displacement(t), reference.owner[t]) {
                    (Some(v), _) => v as f32,
                    (None, crate::NONE) => f32::NAN,
                    (None, _) => 0.0,
                })
                .collect()
        };
        let judged = |values: Vec<f32>, d: f64| {
            baker
                .verify(&square_map(size, values), &ray_options(d))
                .unwrap()
        };
        let v = judged(baked_with(near), d);
        assert!(!v.within_bounds);
        let line =
            said(&v, "what bakers write for a miss").unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(
            line.contains("its baker looked for surfaces only that far")
                && line.contains("without them, 100.000%"),
            "{line}"
        );
        assert!(said(&v, "the same surface").is_none(), "{:?}", v.failures);
        let (_, named) = line.split_once("--max-dist ").unwrap();
        let named: f64 = named.split_once('?').unwrap().0.parse().unwrap();
        assert!(judged(baked_with(near), named).within_bounds, "{named}");

        let mut scattered = map_of(&reference).values;
        for (k, m) in scattered.iter_mut().filter(|m| m.abs() > 0.01).enumerate() {
            if k % 5 == 0 {
                *m = 0.0;
            }
        }
        let v = judged(scattered, d);
        let line =
            said(&v, "what bakers write for a miss").unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(line.contains("its baker found no surface there"), "{line}");

        let mut wrong = map_of(&reference).values;
        for m in wrong.iter_mut().step_by(2) {
            *m += (0.5 * d) as f32;
        }
        let v = judged(wrong, d);
        assert!(!v.within_bounds);
        assert!(said(&v, "read one value").is_none(), "{:?}", v.failures);

        // Clamped at the distance instead of 0: a clamp, the same distance.
        let clamped = map_of(&reference)
            .values
            .iter()
            .map(|m| m.clamp(-near as f32, near as f32))
            .collect();
        let v = judged(clamped, d);
        let line = said(&v, "read one value").unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(
            line.contains("a clamp: ") && line.contains("its baker clamps its values"),
            "{line}"
        );

        // Zeros everywhere: a blank map, not a distance.
        let blank = map_of(&reference).values.iter().map(|m| m * 0.0).collect();
        let v = judged(blank, d);
        let line = said(&v, "read one value").unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(
            line.contains("read one value, 0, where")
                && line.ends_with("the map holds it at every compared texel: nothing baked, or the wrong file, channel or layer"),
            "{line}"
        );

        // A 16-bit fraction of [-D, D] with its misses black: the file's
        // 0, -D as read, is the one value; the distance the same.
        let stored = baked_with(near)
            .iter()
            .map(|&m| match m {
                0.0 => 0.0,
                m => ((f64::from(m) / d + 1.0) / 2.0 * 65535.0).round() as f32 / 65535.0,
            })
            .collect();
        let file = MapFile {
            samples: Samples::Fraction(16),
            ..square_map(size, stored)
        };
        let opts = VerifyOptions::new(Profile::Ray, d);
        let v = baker.verify(&file, &opts).unwrap();
        let line =
            said(&v, "what bakers write for a miss").unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(
            line.contains("read one value, -0.2 (the file's 0), where")
                && line.contains(&format!("--max-dist {named}?")),
            "{line}"
        );
    }

    /// A split with a few on the wrong side is one (at its roundest
    /// distance); surfaces mixed at every distance are none.
    #[test]
    fn surfaces_part_at_one_distance_or_none() {
        let agreed: Vec<f64> = (0..300).map(|k| 0.001 * f64::from(k)).collect();
        let mut missed: Vec<f64> = (0..200).map(|k| 0.4 + 0.001 * f64::from(k)).collect();
        let split = split_distance(agreed.clone(), missed.clone()).unwrap();
        assert_eq!(
            (split.agreed, split.missed, split.wrong),
            (Some(0.299), 0.4, 0)
        );
        assert_eq!(round_between(0.299, 0.4), 0.3);
        missed.push(0.2);
        let split = split_distance(agreed.clone(), missed.clone()).unwrap();
        assert_eq!(split.wrong, 1);
        let mixed: Vec<f64> = agreed.iter().map(|a| a + 0.0005).collect();
        assert!(split_distance(agreed, mixed).is_none());
    }

    /// Judged with a `D` so large that the tolerance exceeds the relief, a
    /// map of zeros passes as well as the reference: the verdict says so,
    /// for the reference and for a blank map alike; at the pair's own `D`
    /// it does not, and a blank map fails.
    #[test]
    fn a_verdict_a_blank_map_earns_as_well_says_so() {
        let baker = heightfield_baker();
        let size = 64;
        for (d, blank_passes) in [(0.2, false), (500.0, true)] {
            let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
            let exact = map_of(&reference);
            let v = baker.verify(&exact, &ray_options(d)).unwrap();
            assert!(v.within_bounds);
            let blank_agree = v.blank_agree;
            assert_eq!(v.caveat.is_some(), blank_passes, "{d}: {:?}", v.caveat);
            assert_eq!(blank_agree >= 0.99, blank_passes, "{blank_agree}");
            let zeros = exact.values.iter().map(|m| m * 0.0).collect();
            let v = baker
                .verify(&square_map(size, zeros), &ray_options(d))
                .unwrap();
            assert_eq!(v.within_bounds, blank_passes);
            if blank_passes {
                let summary = v.summary("blank");
                assert!(
                    summary
                        .contains("within bounds (but a map of zeros would be within bounds too"),
                    "{summary}"
                );
            }
        }
    }

    #[test]
    fn a_distance_between_two_is_printed_short() {
        assert_eq!(round_between(0.000_399_99, 0.000_400_022), 0.0004);
        assert_eq!(round_between(0.12, 0.5), 0.2);
        assert_eq!(round_between(1.5, 1.6), 1.5);
        assert_eq!(round_between(123.0, 150.0), 130.0);
        assert_eq!(round_between(0.3, 0.3 + 1e-17), 0.3);
        // Printed as it is: six digits would leave the interval.
        let (a, b) = (0.030_542_456_561_375_72, 0.030_542_456_6);
        let x = round_between(a, b);
        assert!(
            (a..b).contains(&exact(x).parse::<f64>().unwrap()),
            "{}",
            exact(x)
        );
        assert_eq!(exact(0.0004), "0.0004");
        assert_eq!(exact(5.01e-6), "5.01e-6");
    }

    /// Infinite values are counted as such, not taken for a distance.
    #[test]
    fn infinite_values_are_named_as_such() {
        let baker = heightfield_baker();
        let (size, d) = (64, 0.2);
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let values: Vec<f32> = (0..reference.winner.len())
            .map(|t| match reference.displacement(t) {
                Some(_) if t % 4 == 0 => f32::INFINITY,
                Some(v) => v as f32,
                None => f32::NAN,
            })
            .collect();
        let n = values.iter().filter(|v| v.is_infinite()).count();
        assert!(n > 100, "{n}");
        let v = baker
            .verify(&square_map(size, values), &ray_options(d))
            .unwrap();
        assert!(!v.within_bounds);
        let start = format!("{n} of the map's values are infinite");
        assert!(
            v.failures.iter().any(|f| f.starts_with(&start)),
            "{:?}",
            v.failures
        );
        assert!(said(&v, "outside [-D, D]").is_none(), "{:?}", v.failures);
        assert!(said(&v, "read one value").is_none(), "{:?}", v.failures);
    }

    /// A raw map at half scale fits the range 0 to 2 (in world units), and
    /// the hint prints those ends as such, not the fit's `-1.7e-15`.
    #[test]
    fn a_fitted_range_is_printed_in_round_numbers() {
        let baker = heightfield_baker();
        let (size, d) = (96, 0.2);
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let values = (0..reference.winner.len())
            .map(|t| {
                reference
                    .displacement(t)
                    .map_or(f32::NAN, |v| 0.5 * v as f32)
            })
            .collect();
        let file = square_map(size, values);
        let opts = ray_options(d);
        let v = baker.verify(&file, &opts).unwrap();
        assert!(!v.within_bounds);
        let hint = v.hint.expect("a hint");
        assert!(
            hint.contains("read with --range 0 2, 100.0% agree"),
            "{hint}"
        );
        assert_eq!(to_step(-1.7e-15, 1e-6).to_bits(), 0.0f64.to_bits());
        assert_eq!(to_step(0.1 + 0.2, 1e-6).to_string(), "0.3");
        assert_eq!(to_step(1_234_567.0, 20.0), 1_234_570.0);
        assert_eq!(to_step(-0.000_050_049_34, 2e-6), -0.000_05);
        for (x, text) in [
            (3.9971234, "3.99712"),
            (0.0200038, "0.0200038"),
            (5e30, "5e30"),
            (-1.234567e-7, "-1.23457e-7"),
            (0.0, "0"),
        ] {
            assert_eq!(short(x), text);
        }
    }
}
