//! Judging a map made by another baker against the CPU reference (SPEC 9,
//! the `verify` row): read the map and its conventions, bake the reference
//! at the map's size, compare texel by texel and UV island by UV island
//! against a profile's bounds, and say which other reading of the file
//! would agree far better (the usual first mistake is a convention).

use std::path::Path;

use serde::Serialize;

use crate::bake::{BakeParams, Baker};
use crate::error::{Error, Result};

mod diagnose;
mod file;
mod judge;

use diagnose::{
    another_projection, beyond_max_dist, hint, infinite_values, where_nothing_was_found,
    where_uvs_overlap, Evidence,
};
pub use file::{MapFile, Samples};
use judge::{judge, JudgeBounds};

/// Bytes a verdict holds per texel beside the reference's bake: the map
/// as read and the reference as `f32`, the difference picture (RGB) and
/// each texel's island.
const VERDICT_BYTES_PER_TEXEL: u64 = 4 + 4 + 3 + 8;

/// Which bounds a map is judged by (SPEC 9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// The same `f32` bits as the CPU reference (`cpu`, `gpu-exact`).
    Exact,
    /// SPEC 9's portable GPU row: within `1e-4 D` on 99.9% of the compared
    /// texels, and on 99.9% of every island's.
    Rasterizer,
    /// A ray-casting baker: within `1e-3 D` on 99% of the compared texels,
    /// and on 90% of every island of 64 texels or more (sample positions a
    /// fraction of a texel apart differ more at silhouettes and creases).
    Ray,
}

impl Profile {
    /// `(tolerance as a fraction of D, least share overall, least share
    /// per island)`.
    #[must_use]
    pub fn bounds(self) -> (f64, f64, f64) {
        match self {
            Profile::Exact => (0.0, 1.0, 1.0),
            Profile::Rasterizer => (1e-4, 0.999, 0.999),
            Profile::Ray => (1e-3, 0.99, 0.9),
        }
    }
}

/// Islands smaller than this are judged only in the overall share.
pub const ISLAND_TEXELS: u64 = 64;

/// How the file's values encode the displacement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// World units.
    Raw,
    /// `[0, 1]` maps to `[-D, D]` (the `displacement.png` convention).
    Normalized,
}

/// How to read and judge a map.
#[derive(Clone, Debug)]
pub struct VerifyOptions {
    /// The bounds.
    pub profile: Profile,
    /// Overrides the profile's tolerance (a fraction of `D`).
    pub tolerance: Option<f64>,
    /// Overrides the profile's least overall share.
    pub min_agree: Option<f64>,
    /// The `D` the map was baked with.
    pub max_dist: f64,
    /// How the values encode the displacement (`None`: PNG normalized, EXR
    /// raw).
    pub encoding: Option<Encoding>,
    /// The world-unit displacements the file's values 0 and 1 stand for
    /// (a baker's own normalization); overrides `encoding`.
    pub range: Option<[f64; 2]>,
    /// The file's first row is `v = 0`.
    pub flip_v: bool,
    /// The map's positive direction is inward.
    pub negate: bool,
    /// The file's values went out through the sRGB transfer function (a
    /// map saved as a colour image): decoded to linear before anything
    /// else.
    pub srgb: bool,
    /// The map was baked ignoring back faces.
    pub cull_backfaces: bool,
    /// The most bytes the reference's bake and the verdict may take
    /// (`None`: the memory the system has available); a larger map is
    /// refused before the reference is baked.
    pub max_memory: Option<u64>,
}

impl VerifyOptions {
    /// `profile`'s bounds for a map baked with `max_dist`, read as its file
    /// says (PNG normalized, EXR raw; first row at `v = 1`; positive
    /// outward), every face seen: the options a caller changes from.
    #[must_use]
    pub fn new(profile: Profile, max_dist: f64) -> VerifyOptions {
        VerifyOptions {
            profile,
            tolerance: None,
            min_agree: None,
            max_dist,
            encoding: None,
            range: None,
            flip_v: false,
            negate: false,
            srgb: false,
            cull_backfaces: false,
            max_memory: None,
        }
    }
}

/// One reading of the file: its conventions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Reading {
    /// The value encoding.
    pub encoding: Encoding,
    /// The displacements values 0 and 1 stand for, where given: a value
    /// `v` is `lo + v (hi - lo)`, whatever the encoding.
    pub range: Option<[f64; 2]>,
    /// Rows read bottom first.
    pub flip_v: bool,
    /// Sign flipped.
    pub negate: bool,
    /// Values decoded from the sRGB transfer function first.
    pub srgb: bool,
}

impl Reading {
    /// How the file was read, in words, with the options that read it so.
    #[must_use]
    pub fn describe(&self) -> String {
        let mut parts = vec![match (self.range, self.encoding) {
            (Some([lo, hi]), _) => format!("values 0 and 1 as {lo} and {hi} (--range)"),
            (None, Encoding::Raw) => "world units (--encoding raw)".into(),
            (None, Encoding::Normalized) => "[0, 1] as [-D, D] (--encoding normalized)".into(),
        }];
        if self.flip_v {
            parts.push("the first row at v = 0 (--flip-v)".into());
        }
        if self.negate {
            parts.push("negated (--negate)".into());
        }
        if self.srgb {
            parts.push("decoded from sRGB (--srgb)".into());
        }
        parts.join(", ")
    }
}

/// A texel that differs much.
#[derive(Clone, Debug, Serialize)]
pub struct Worst {
    /// Column.
    pub x: u32,
    /// Row (0 at the top, `v = 1`).
    pub y: u32,
    /// The reference's displacement.
    pub reference: f64,
    /// The map's, as read.
    pub map: f64,
    /// `|map - reference| / D`.
    pub diff: f64,
    /// The owning low triangle.
    pub low_triangle: u32,
    /// The reference's winning high triangle.
    pub high_triangle: u32,
}

/// One UV island: a connected set of owned texels.
#[derive(Clone, Debug, Serialize)]
pub struct Island {
    /// Its index, by first texel in row order.
    pub index: usize,
    /// A low triangle in it.
    pub low_triangle: u32,
    /// Its first texel, `(x, y)`.
    pub first: (u32, u32),
    /// Owned texels.
    pub texels: u64,
    /// Texels compared.
    pub compared: u64,
    /// Of those, within the tolerance.
    pub agree: u64,
    /// Texels inside the island (their four neighbours owned) where the
    /// reference hits.
    pub inside: u64,
    /// Of those, the texels where the map has no value.
    pub inside_missing: u64,
    /// Whether the island meets the per-island share, of its compared
    /// texels within the tolerance and of its inside texels with a value
    /// (islands below [`ISLAND_TEXELS`] always do).
    pub within_bounds: bool,
}

/// Texels by who has a value.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Coverage {
    /// The reference hits, the map has a value.
    pub both: u64,
    /// The reference hits, the map's mask says it has none.
    pub only_reference: u64,
    /// The map's mask says it has a value, the reference misses.
    pub only_map: u64,
    /// The reference misses and the file has no mask to say: not judged.
    pub reference_misses_unjudged: u64,
    /// Not owned by any low triangle (padding lives there): not judged.
    pub unowned: u64,
    /// Texels the reference hits inside UV islands (their four
    /// neighbours owned), where whether a texel is covered does not
    /// hang on a rasterizer's convention at an edge.
    pub inside: u64,
    /// Of those, the texels where the map has no value: judged under
    /// every profile, so that a map lacking islands cannot pass on the
    /// texels it has.
    pub inside_missing: u64,
}

/// The verdict on a map (`verify.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    /// Within the profile's bounds, overall and on every island.
    pub within_bounds: bool,
    /// The map's width in texels: the reference's, at the map's size.
    pub width: u32,
    /// The map's height in texels.
    pub height: u32,
    /// Share of the compared texels within the tolerance.
    pub agree: f64,
    /// Texels compared.
    pub compared: u64,
    /// The tolerance, a fraction of `D`.
    pub tolerance: f64,
    /// The least overall share.
    pub min_agree: f64,
    /// The least share per island of [`ISLAND_TEXELS`] or more.
    pub min_island_agree: f64,
    /// The profile.
    pub profile: Profile,
    /// `D`.
    pub max_dist: f64,
    /// How the file was read.
    pub reading: Reading,
    /// Who has a value where.
    pub coverage: Coverage,
    /// The 99.9th percentile of `|d| / D` over the compared texels.
    pub p999: f64,
    /// The largest `|d| / D`.
    pub max: f64,
    /// The texels that differ most (20 at most).
    pub worst: Vec<Worst>,
    /// Islands, those holding most of the disagreement first.
    pub islands: Vec<Island>,
    /// Islands that fail their share.
    pub failed_islands: usize,
    /// Another reading that agrees far better, if one does, naming the
    /// options: the usual first mistake is a convention.
    pub hint: Option<String>,
    /// The reading the hint names, for a script to apply (its options are
    /// [`VerifyOptions`]' `encoding`, `range`, `flip_v`, `negate`, `srgb`).
    pub hint_reading: Option<Reading>,
    /// What fails, in words, and then why where a diagnosis can say: the
    /// file's rounding, another reading (the hint), a larger distance,
    /// back faces treated the other way, another grid or projection,
    /// infinite values, misses read as 0 (a smaller distance), overlapping
    /// UVs, high triangles beyond 32-bit floats; and from the command
    /// line, a file named for another UDIM tile.
    pub failures: Vec<String>,
    /// The share of the compared texels that a map of zeros (with this
    /// map's values' places) has within the tolerance: the share of the
    /// reference's displacements smaller than the tolerance.
    pub blank_agree: f64,
    /// Where a map of zeros, judged so, is within bounds too: the verdict
    /// cannot tell this map from a blank one, and says so here.
    pub caveat: Option<String>,
    /// Per texel, as RGB: grey within, magenta beyond, blue only the
    /// reference, cyan only the map, black not judged.
    #[serde(skip)]
    pub picture: Vec<u8>,
    /// The map as read, in world units (NaN where it has no value).
    #[serde(skip)]
    pub read: Vec<f32>,
    /// The reference's displacements (NaN where it misses).
    #[serde(skip)]
    pub reference: Vec<f32>,
}

impl Verdict {
    /// The names of the files [`Verdict::files`] makes.
    pub const FILES: [&'static str; 3] = ["verify.json", "diff.png", "report.html"];

    /// The files of a verdict as one set: `verify.json`, `diff.png` and
    /// `report.html` ([`Verdict::FILES`]).
    ///
    /// # Errors
    /// When one cannot be encoded.
    pub fn files(&self, dir: &Path, title: &str) -> Result<crate::OutputSet> {
        let [json, diff, page] = Self::FILES;
        let mut files = crate::OutputSet::new();
        files.add(json, crate::json_bytes(&dir.join(json), self)?);
        files.encode(
            dir,
            diff,
            crate::encode_png_rgb(self.width, self.height, &self.picture),
        )?;
        files.add(page, crate::verify_page(self, title).into_bytes());
        Ok(files)
    }

    /// One line for a person: the share, the differences, the islands and
    /// the verdict.
    #[must_use]
    pub fn summary(&self, name: &str) -> String {
        let verdict = if self.within_bounds {
            match &self.caveat {
                Some(c) => format!("within bounds (but {c})"),
                None => "within bounds".to_string(),
            }
        } else {
            format!("OUT OF BOUNDS ({})", self.failures.join("; "))
        };
        format!(
            "{name}: {:.3}% of {} compared texels within {} D ({:?} profile), p99.9 {:.3e} D, max {:.3e} D, {} of {} islands out: {verdict}",
            100.0 * self.agree,
            self.compared,
            self.tolerance,
            self.profile,
            self.p999,
            self.max,
            self.failed_islands,
            self.islands.len(),
        )
    }
}

/// The file's values as displacements under `reading`, row 0 at the top.
fn displacements(file: &MapFile, reading: Reading, d: f64) -> Vec<f32> {
    let (w, h) = (file.width as usize, file.height as usize);
    let mut out = vec![f32::NAN; w * h];
    for (y, row) in out.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        for (x, o) in row.iter_mut().enumerate() {
            *o = displacement_at(file, reading, d, [x, y]);
        }
    }
    out
}

/// Texel `(x, y)`'s value (row 0 at the top) as a displacement under
/// `reading`; NaN where the file's mask says it has none.
#[inline]
fn displacement_at(file: &MapFile, reading: Reading, d: f64, [x, y]: [usize; 2]) -> f32 {
    let (w, h) = (file.width as usize, file.height as usize);
    let src = if reading.flip_v { h - 1 - y } else { y };
    let t = src * w + x;
    if file.mask.as_ref().is_some_and(|m| !m[t]) {
        return f32::NAN;
    }
    decoded(file.values[t], file.samples, reading, d)
}

/// A stored value as a displacement under `reading`.
fn decoded(stored: f32, samples: Samples, reading: Reading, d: f64) -> f32 {
    let v = if reading.srgb {
        srgb_decoded(stored, samples)
    } else {
        f64::from(stored)
    };
    let disp = match (reading.range, reading.encoding) {
        (Some([lo, hi]), _) => lo + v * (hi - lo),
        (None, Encoding::Raw) => v,
        (None, Encoding::Normalized) => (2.0 * v - 1.0) * d,
    };
    (if reading.negate { -disp } else { disp }) as f32
}

/// [`srgb_to_linear`] of a stored value, from a table where the file holds
/// 8- or 16-bit fractions (the same numbers: each entry is the value the
/// reader makes of an integer, and the function of it), a `powf` a texel
/// costing a hint's sRGB readings most of their time.
fn srgb_decoded(stored: f32, samples: Samples) -> f64 {
    static TABLES: [std::sync::OnceLock<Vec<(f32, f64)>>; 2] =
        [std::sync::OnceLock::new(), std::sync::OnceLock::new()];
    let (table, largest) = match samples {
        Samples::Fraction(8) => (&TABLES[0], 255u16),
        Samples::Fraction(16) => (&TABLES[1], u16::MAX),
        _ => return srgb_to_linear(f64::from(stored)),
    };
    let table = table.get_or_init(|| {
        (0..=largest)
            .map(|k| {
                let v = f32::from(k) / f32::from(largest);
                (v, srgb_to_linear(f64::from(v)))
            })
            .collect()
    });
    let k = (stored * f32::from(largest)).round();
    match table.get(k as usize) {
        Some(&(v, linear)) if v == stored && k >= 0.0 => linear,
        _ => srgb_to_linear(f64::from(stored)),
    }
}

/// The sRGB transfer function undone (IEC 61966-2-1's decoding), odd
/// about 0 for the values outside `[0, 1]` that a float file may hold.
fn srgb_to_linear(v: f64) -> f64 {
    let a = v.abs();
    let linear = if a <= 0.04045 {
        a / 12.92
    } else {
        ((a + 0.055) / 1.055).powf(2.4)
    };
    linear.copysign(v)
}

/// The steepest slope of [`srgb_to_linear`] on `[0, 1]` (at 1): how much
/// a step between stored values can grow when decoded.
const SRGB_STEEPEST: f64 = 2.4 / 1.055;

/// Whether the map's value agrees with the reference: the same `f32` bits
/// at tolerance 0 (the exact profile), else within `tol D`.
fn within(reference: f64, map: f32, d: f64, tol: f64) -> bool {
    if tol == 0.0 {
        (reference as f32).to_bits() == map.to_bits() || (reference == 0.0 && map == 0.0)
    } else {
        (reference - map as f64).abs() <= tol * d
    }
}

impl Baker {
    /// Judges `file` against the CPU reference at its size (SPEC 9, the
    /// `verify` row).
    ///
    /// # Errors
    /// [`Error::InvalidParams`] for a range that is not two different
    /// finite numbers, or a map whose reference and verdict need more
    /// memory than [`VerifyOptions::max_memory`]; as [`Baker::bake`], for
    /// the reference.
    pub fn verify(&self, file: &MapFile, opts: &VerifyOptions) -> Result<Verdict> {
        self.verify_with_progress(file, opts, &|_| {})
    }

    /// [`Baker::verify`], telling `log` a line before each stage that can
    /// take seconds: the reference's bake, and the bakes that a map out of
    /// bounds may get, with back faces treated the other way, on other
    /// texel grids, or of the high triangles beyond 32-bit floats alone
    /// (see [`Verdict::failures`]).
    ///
    /// # Errors
    /// As [`Baker::verify`].
    pub fn verify_with_progress(
        &self,
        file: &MapFile,
        opts: &VerifyOptions,
        log: &dyn Fn(&str),
    ) -> Result<Verdict> {
        if let Some([lo, hi]) = opts.range {
            if !(lo.is_finite() && hi.is_finite() && lo != hi) {
                return Err(Error::InvalidParams(format!(
                    "range {lo} {hi}: the displacements of values 0 and 1 must be two different finite numbers"
                )));
            }
        }
        let mut params = BakeParams::new(file.width, file.height, opts.max_dist);
        params.cull_backfaces = opts.cull_backfaces;
        let limit = opts.max_memory.unwrap_or_else(crate::available_memory);
        let texels = u64::from(file.width) * u64::from(file.height);
        let verdict_bytes = VERDICT_BYTES_PER_TEXEL.saturating_mul(texels);
        params.check_memory_beside(verdict_bytes, " and the verdict's images", limit)?;
        let held = params.texel_bytes().saturating_add(verdict_bytes);
        log(&format!(
            "baking the CPU reference at {}x{} (D = {})",
            file.width, file.height, opts.max_dist
        ));
        let reference = self.bake(&params)?.map;
        let (tol0, agree0, island_agree) = opts.profile.bounds();
        let tol = opts.tolerance.unwrap_or(tol0);
        let min_agree = opts.min_agree.unwrap_or(agree0);
        let reading = Reading {
            encoding: opts.encoding.unwrap_or(if file.holds_fractions() {
                Encoding::Normalized
            } else {
                Encoding::Raw
            }),
            range: opts.range,
            flip_v: opts.flip_v,
            negate: opts.negate,
            srgb: opts.srgb,
        };
        let read = displacements(file, reading, opts.max_dist);
        let bounds = JudgeBounds {
            tol,
            min_agree,
            island_agree,
            profile: opts.profile,
        };
        let mut v = judge(&reference, file, read, reading, bounds);
        let rounding = file.samples.rounding(reading, opts.max_dist);
        if !v.within_bounds && rounding > tol * opts.max_dist {
            v.failures.push(format!(
                "the file's {} samples, read so, hold a displacement only to within {:.2e} D, more than the tolerance of {tol} D: --tolerance {:.1e} allows for that rounding",
                file.samples.describe(),
                rounding / opts.max_dist,
                // Rounded to two digits, still above the rounding.
                (rounding / opts.max_dist * 1.1).max(tol)
            ));
        }
        if let Some((text, r)) = hint(&reference, file, (reading, &v.read), tol, v.agree) {
            v.failures.push(text.clone());
            (v.hint, v.hint_reading) = (Some(text), Some(r));
        }
        // What is left of the budget, the reference and verdict held.
        let memory = crate::available_memory().min(limit.saturating_sub(held));
        let evidence = Evidence::new(&params, &reference, &v.read, tol, v.agree, memory, log);
        let mut why = Vec::new();
        if v.hint.is_none() && v.values_out() && opts.profile != Profile::Exact {
            // (The exact profile asks for bits, not for a convention.)
            // A map baked with a larger distance needs no other grid.
            why.extend(
                beyond_max_dist(&evidence)
                    .or_else(|| self.other_faces(&evidence))
                    .or_else(|| self.another_grid(&evidence))
                    .or_else(|| another_projection(&evidence)),
            );
        }
        if !v.within_bounds {
            why.extend(infinite_values(&v.read));
            if v.hint.is_none() {
                // (Under a better reading, its zeros are elsewhere.)
                let file_zero = decoded(0.0, file.samples, reading, opts.max_dist);
                why.extend(where_nothing_was_found(&evidence, rounding, file_zero));
            }
            let overlapped = self.low_setup(file.width, file.height).overlapped();
            why.extend(where_uvs_overlap(&evidence, &overlapped));
            why.extend(self.where_floats_fall_short(&evidence));
        }
        v.failures.extend(why);
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_is_decoded_as_iec_61966_2_1() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-15);
        assert!((srgb_to_linear(0.5) - 0.214_041_140_482_232_55).abs() < 1e-12);
        assert_eq!(srgb_to_linear(0.04), 0.04 / 12.92);
        assert_eq!(srgb_to_linear(-0.5), -srgb_to_linear(0.5));
        // Steepest at 1, as the rounding bound takes it.
        let slope = |v: f64| (srgb_to_linear(v) - srgb_to_linear(v - 1e-7)) / 1e-7;
        assert!((slope(1.0) - SRGB_STEEPEST).abs() < 1e-5, "{}", slope(1.0));
        assert!((0..100).all(|k| slope(0.01 * f64::from(k) + 1e-6) < SRGB_STEEPEST));
    }

    /// The table gives the function's own numbers, for every 8- and
    /// 16-bit value and for values no integer makes.
    #[test]
    fn srgb_tables_are_the_function() {
        for (bits, largest) in [(8, 255u16), (16, u16::MAX)] {
            for k in 0..=largest {
                let v = f32::from(k) / f32::from(largest);
                let decoded = srgb_decoded(v, Samples::Fraction(bits));
                assert_eq!(decoded.to_bits(), srgb_to_linear(f64::from(v)).to_bits());
            }
            for v in [0.3f32, -0.2, 1.5, f32::NAN] {
                let decoded = srgb_decoded(v, Samples::Fraction(bits));
                assert_eq!(decoded.to_bits(), srgb_to_linear(f64::from(v)).to_bits());
            }
        }
    }

    #[test]
    fn a_reading_is_described_by_its_options() {
        let mut r = Reading {
            encoding: Encoding::Raw,
            range: None,
            flip_v: false,
            negate: false,
            srgb: false,
        };
        assert_eq!(r.describe(), "world units (--encoding raw)");
        (r.encoding, r.flip_v, r.negate) = (Encoding::Normalized, true, true);
        assert_eq!(
            r.describe(),
            "[0, 1] as [-D, D] (--encoding normalized), the first row at v = 0 (--flip-v), negated (--negate)"
        );
        r.srgb = true;
        assert!(r.describe().ends_with(", decoded from sRGB (--srgb)"));
        r.range = Some([-0.5, 2.0]);
        assert!(r
            .describe()
            .starts_with("values 0 and 1 as -0.5 and 2 (--range)"));
    }
}
