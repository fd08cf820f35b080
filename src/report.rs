//! The JSON report of a bake (SPEC 8).

use serde::Serialize;

use crate::backend::GpuReport;
use crate::cull::TreeStats;
use crate::map::TexelCounts;
use crate::setup::LowSkips;

/// Texel counts as the report shows them.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TexelReport {
    /// Texels of the map.
    pub total: u64,
    /// Owned by a low triangle.
    pub owned: u64,
    /// Owned and hit.
    pub hit: u64,
    /// Owned and missed.
    pub miss: u64,
    /// Covered by more than one low triangle.
    pub overlap: u64,
    /// Owned by none.
    pub empty: u64,
}

impl From<TexelCounts> for TexelReport {
    fn from(c: TexelCounts) -> Self {
        TexelReport {
            total: c.total,
            owned: c.owned,
            hit: c.hit,
            miss: c.miss,
            overlap: c.overlap,
            empty: c.total - c.owned,
        }
    }
}

/// Skipped low triangles, with the total.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SkipReport {
    /// All skipped.
    pub total: usize,
    /// By reason.
    #[serde(flatten)]
    pub by_reason: LowSkips,
}

/// Milliseconds per stage.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timings {
    /// Reading and validating both meshes.
    pub load: f64,
    /// Building the culling tree (0 without one).
    pub tree: f64,
    /// The bake: low set-up plus raster.
    pub bake: f64,
    /// Of the bake: projections and owner map.
    pub setup: f64,
    /// Of the bake: rasterizing the high mesh.
    pub raster: f64,
    /// Padding and encoding the outputs (and measuring the quality, when
    /// asked); the files are written after the report is made.
    pub output: f64,
    /// Of the output: padding.
    pub padding: f64,
    /// Of the output: encoding the images.
    pub encode: f64,
}

/// Everything `report.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The program and its version.
    pub generator: String,
    /// The high mesh (a path or the name of a built-in sample).
    pub high: String,
    /// The low mesh.
    pub low: String,
    /// Which backend baked.
    pub backend: String,
    /// `D` in world units.
    pub max_dist: f64,
    /// Where `D` came from.
    pub max_dist_source: String,
    /// The UDIM tile baked (1001: the UV square `[0, 1]`, the default).
    pub tile: u32,
    /// Map width.
    pub width: u32,
    /// Map height.
    pub height: u32,
    /// Back-face culling on or off.
    pub cull_backfaces: bool,
    /// `octree`, `bvh` or `none`.
    pub tree: String,
    /// Sizes of the tree, when there is one.
    pub tree_stats: Option<TreeStats>,
    /// Worker threads.
    pub threads: usize,
    /// High triangles in the input.
    pub high_triangles: usize,
    /// Low triangles in the input.
    pub low_triangles: usize,
    /// Texel counts.
    pub texels: TexelReport,
    /// Low triangles skipped.
    pub skipped_low_triangles: SkipReport,
    /// Zero-area high triangles skipped.
    pub skipped_high_triangles: usize,
    /// Rings of padding applied.
    pub padding: u32,
    /// Stage timings.
    pub timings_ms: Timings,
    /// The GPU backend's adapter, mode and stage timings, when it baked.
    pub gpu: Option<GpuReport>,
    /// The reconstruction's distances to the high mesh and the coverage
    /// loss (SPEC 10), with `--quality`.
    pub quality: Option<QualityReport>,
    /// Files written, relative to the output folder.
    pub outputs: Vec<String>,
    /// What a person should know about the bake (printed as warnings too).
    pub warnings: Vec<String>,
}

/// The quality figures of a bake (SPEC 10).
#[derive(Clone, Debug, Serialize)]
pub struct QualityReport {
    /// Reconstruction against the high mesh, both ways, as fractions of
    /// its bounding-box diagonal.
    pub reconstruction: crate::quality::Quality,
    /// The share of the high surface no texel can show.
    pub coverage: crate::quality::Coverage,
    /// Milliseconds the measurements took.
    pub ms: f64,
}

impl QualityReport {
    /// Measures a bake's padded map (SPEC 10): the reconstruction both ways
    /// and the coverage loss; also the coverage picture as a PNG.
    ///
    /// # Errors
    /// As [`crate::quality()`].
    pub fn measure(
        pair: &crate::Pair,
        map: &crate::TexelMap,
        padded: &[f32],
    ) -> crate::Result<(QualityReport, std::result::Result<Vec<u8>, String>)> {
        let start = std::time::Instant::now();
        let image = crate::DisplacementImage {
            width: map.width,
            height: map.height,
            data: padded.to_vec(),
        };
        let recon = crate::reconstruct(&pair.low, &image);
        let reconstruction = crate::quality(&recon, &pair.high)?;
        let coverage = crate::coverage(&pair.high, &pair.low, map.max_dist, 512);
        let v = coverage.view;
        let picture = crate::encode_png_rgb(3 * v, v, &coverage.picture);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let q = QualityReport {
            reconstruction,
            coverage,
            ms,
        };
        Ok((q, picture))
    }

    /// One line for a person.
    #[must_use]
    pub fn summary(&self) -> String {
        format!(
            "quality: reconstruction RMS {:.3e}, max {:.3e} of the diagonal; coverage loss {:.4}% of the high surface",
            self.reconstruction.rms,
            self.reconstruction.max,
            100.0 * self.coverage.lost_fraction
        )
    }
}

/// What a run knows about a bake that the bake itself does not: where the
/// meshes and `D` came from, and the stages around the bake.
#[derive(Clone, Debug, Default)]
pub struct RunInfo {
    /// The high mesh (a path or the name of a built-in sample).
    pub high: String,
    /// The low mesh.
    pub low: String,
    /// Where `D` came from.
    pub max_dist_source: String,
    /// The UDIM tile baked.
    pub tile: u32,
    /// Rings of padding applied.
    pub padding: u32,
    /// Reading and validating both meshes, ms.
    pub load_ms: f64,
    /// Padding, encoding (and quality), ms.
    pub output_ms: f64,
    /// Of the output: padding, ms.
    pub padding_ms: f64,
    /// Of the output: encoding the images, ms.
    pub encode_ms: f64,
    /// The quality figures, when measured.
    pub quality: Option<QualityReport>,
    /// Files written, relative to the output folder.
    pub outputs: Vec<String>,
}

impl Report {
    /// The report of `bake`, made by `baker` with `params`.
    #[must_use]
    pub fn new(
        run: RunInfo,
        baker: &crate::Baker,
        bake: &crate::Bake,
        params: &crate::BakeParams,
    ) -> Report {
        let pair = baker.pair();
        let c = bake.counts;
        Report {
            generator: format!("dispbake {}", env!("CARGO_PKG_VERSION")),
            high: run.high,
            low: run.low,
            backend: bake.backend.label().into(),
            max_dist: params.max_dist,
            max_dist_source: run.max_dist_source,
            tile: run.tile,
            width: params.width,
            height: params.height,
            cull_backfaces: params.cull_backfaces,
            tree: if bake.used_tree {
                baker.tree_kind().label().into()
            } else {
                "none".into()
            },
            tree_stats: baker.tree().filter(|_| bake.used_tree).map(|t| t.stats()),
            threads: params.threads.unwrap_or_else(rayon::current_num_threads),
            high_triangles: pair.high.input_triangles,
            low_triangles: pair.low.len(),
            texels: c.into(),
            skipped_low_triangles: SkipReport {
                total: bake.low_skips.total(),
                by_reason: bake.low_skips,
            },
            skipped_high_triangles: pair.high.skipped_degenerate,
            padding: run.padding,
            timings_ms: Timings {
                load: run.load_ms,
                tree: baker.tree_ms(),
                bake: bake.timings.total_ms(),
                setup: bake.timings.setup_ms,
                raster: bake.timings.raster_ms,
                output: run.output_ms,
                padding: run.padding_ms,
                encode: run.encode_ms,
            },
            gpu: bake.gpu.clone(),
            quality: run.quality,
            outputs: run.outputs,
            warnings: bake.warnings.clone(),
        }
    }
}

/// One pair of backends in `compare.json`.
#[derive(Clone, Debug, Serialize)]
pub struct PairReport {
    /// The first backend's label.
    pub a: String,
    /// The second's.
    pub b: String,
    /// The figures, against the bounds of SPEC 9 between the two.
    pub comparison: crate::Comparison,
    /// The difference picture's file.
    pub picture: String,
}

/// One backend in `compare.json`.
#[derive(Clone, Debug, Serialize)]
pub struct BackendSummary {
    /// Its label.
    pub backend: String,
    /// Its texel counts.
    pub texels: TexelReport,
    /// Its bake time, set-up included.
    pub bake_ms: f64,
    /// The GPU's report, with how much of the map the CPU computed.
    pub gpu: Option<GpuReport>,
}

/// Everything `compare.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct CompareReport {
    /// The program and its version.
    pub generator: String,
    /// The high mesh.
    pub high: String,
    /// The low mesh.
    pub low: String,
    /// `D`.
    pub max_dist: f64,
    /// Map width.
    pub width: u32,
    /// Map height.
    pub height: u32,
    /// Back-face culling on or off.
    pub cull_backfaces: bool,
    /// Every backend baked.
    pub backends: Vec<BackendSummary>,
    /// Every pair of them.
    pub pairs: Vec<PairReport>,
    /// Whether every pair is within its bounds.
    pub within_bounds: bool,
    /// What the colours of the difference pictures mean.
    pub legend: String,
}

/// What the colours of a difference picture mean.
pub const PICTURE_LEGEND: &str = "grey: agree; red: owner differs; yellow: winner differs; blue: hit vs miss; magenta: displacement beyond the tolerance; orange: beyond 1e-4 D but within the snapping allowance (CPU vs ray)";

impl BackendSummary {
    /// The summary of one labelled bake.
    #[must_use]
    pub fn new(label: &str, bake: &crate::Bake) -> BackendSummary {
        BackendSummary {
            backend: label.into(),
            texels: bake.counts.into(),
            bake_ms: bake.timings.total_ms(),
            gpu: bake.gpu.clone(),
        }
    }
}
