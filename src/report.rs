//! The JSON report of a bake (SPEC 8).

use serde::Serialize;

use crate::backend::gpu::GpuTimings;
use crate::cull::TreeStats;
use crate::map::TexelCounts;
use crate::owner::LowSkips;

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
    /// Padding, encoding and writing the outputs.
    pub output: f64,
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

/// What a GPU bake reports.
#[derive(Clone, Debug, Serialize)]
pub struct GpuReport {
    /// Adapter, backend and driver.
    pub adapter: String,
    /// `gpu` or `gpu-exact`.
    pub mode: String,
    /// Upload, culling, GPU time and readback, separately.
    pub timings_ms: GpuTimings,
}
