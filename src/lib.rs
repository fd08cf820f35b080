//! dispbake bakes displacement maps from a detailed (high) mesh onto a
//! simplified (low) mesh with UVs, following Tisevich and Ignatenko (2005):
//! each low triangle projects the high mesh orthographically along its
//! normal onto its image in the texture, and the depth buffer there is the
//! displacement. A culling tree drops the high triangles that cannot reach
//! a low triangle. The contract every backend reproduces is `SPEC.md`; the
//! data flows one way:
//!
//! ```text
//! input -> Pair -> culling tree (built once) -> LowSetup (projection + owner map)
//!       -> Baker::bake_with(Backend): cpu | gpu | ray -> TexelMap
//!       -> compare / quality ; output: padding, EXR / PNG16 / JSON (one set)
//! ```
//!
//! ```no_run
//! use dispbake::{Backend, BakeParams, Baker, Pair, TreeKind};
//! let pair = Pair::load("high.obj".as_ref(), "low.obj".as_ref())?;
//! let baker = Baker::new(pair, TreeKind::Octree);
//! let params = BakeParams::new(1024, 1024, baker.pair().default_max_dist());
//! let cpu = baker.bake(&params)?;
//! let ray = baker.bake_with(Backend::RAY, &params)?;
//! let c = dispbake::compare(&cpu.map, &ray.map, baker.pair(), &baker.low_setup(1024, 1024),
//!     dispbake::Bounds::between(Backend::Cpu, Backend::RAY));
//! println!("{} texels hit, within bounds: {}", cpu.counts.hit, c.within_bounds);
//! # Ok::<(), dispbake::Error>(())
//! ```
//!
//! Cargo features, all on by default: `gpu` (the wgpu backend), `cli` (the
//! command line) and `table` (the paper's table and its plots).
#![warn(missing_docs)]
#![warn(clippy::too_many_lines)]

mod backend;
mod bake;
mod buffers;
mod cases;
mod compare;
mod cull;
mod error;
pub mod fuzzing;
mod input;
mod limits;
mod map;
mod output;
mod owner;
mod page;
mod projection;
mod quality;
mod raster;
mod report;
pub mod samples;
mod setup;
#[cfg(feature = "table")]
pub mod table;
mod verify;

#[cfg(feature = "gpu")]
pub use backend::gpu::{Gpu, ProjectionCheck, Shader};
pub use backend::{Backend, GpuMode, GpuReport, GpuTimings, RayReport, RayWalk};
pub use bake::{Bake, BakeParams, BakeTimings, Baker};
pub use buffers::HugePageAlloc;
pub use cases::{cases, read_cases, verify_cases, write_cases, Case, CaseEntry};
pub use compare::{compare, compare_where, snap_allowance, Bounds, Comparison};
pub use cull::{Prism, Tree, TreeKind, TreeStats};
pub use error::{Error, Result};
pub use input::{
    area_vector, move_to_tile, udim_corner, udim_in_name, HighMesh, LowTri, Mesh, Pair,
    DEFAULT_MAX_DIST_FRACTION, UDIM_TILES,
};
pub use limits::{BYTES_PER_TEXEL, MAX_LOW_TRIANGLES, MAX_SIZE, NONE};
pub use map::{Fnv1a, TexelCounts, TexelMap};
pub use output::{
    bake_outputs, encode_exr, encode_exr_u32, encode_exr_with, encode_png16, encode_png_rgb,
    folder_names, json_bytes, png16_value, prepare_folder, temp_name, write_atomic, ExrCompression,
    OutputSet,
};
pub use page::{compare_page, verify_page};
pub use projection::{LowProjection, Skip};
pub use quality::{
    coverage, quality, reconstruct, to_obj, Coverage, DisplacementImage, Distances, Quality,
};
pub use report::{
    BackendSummary, CompareReport, PairReport, QualityReport, Report, RunInfo, SkipReport,
    TexelReport, Timings, PICTURE_LEGEND,
};
pub use setup::{LowSetup, LowSkips};
pub use verify::{
    Coverage as VerifyCoverage, Encoding, Island, MapFile, Profile, Reading, Samples, Verdict,
    VerifyOptions, Worst, ISLAND_TEXELS,
};

/// Bytes in KiB, MiB or GiB, for messages.
#[must_use]
pub fn human_bytes(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64)
    } else if b >= 1 << 20 {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
    } else {
        format!("{:.1} KiB", b as f64 / 1024.0)
    }
}

/// The memory this machine has free for a bake (Linux: `MemAvailable`);
/// `u64::MAX` where it cannot tell.
#[must_use]
pub fn available_memory() -> u64 {
    proc_kib("/proc/meminfo", "MemAvailable:").map_or(u64::MAX, |kb| kb * 1024)
}

/// One `key: value kB` figure of a `/proc` file (`/proc/meminfo`,
/// `/proc/self/status`), in KiB; `None` where the file or the line is not
/// there (not Linux).
#[must_use]
pub fn proc_kib(file: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(file).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
