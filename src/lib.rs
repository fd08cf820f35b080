//! dispbake bakes displacement maps from a detailed (high) mesh onto a
//! simplified (low) mesh with UVs, following Tisevich and Ignatenko (2005):
//! each low triangle projects the high mesh orthographically along its
//! normal onto its image in the texture, and the depth buffer there is the
//! displacement. An octree culls the high triangles that cannot reach a low
//! triangle. The contract every backend reproduces is `SPEC.md`; the data
//! flows one way:
//!
//! ```text
//! input -> Pair -> culling tree (built once) -> LowSetup (projection + owner map)
//!       -> backend (cpu) -> TexelMap -> padding -> EXR / PNG16 / JSON
//! ```
//!
//! ```no_run
//! use dispbake::{Baker, BakeParams, Pair, TreeKind};
//! let pair = Pair::load("high.obj".as_ref(), "low.obj".as_ref())?;
//! let baker = Baker::new(pair, TreeKind::Octree);
//! let params = BakeParams::new(1024, 1024, baker.pair().default_max_dist());
//! let bake = baker.bake(&params)?;
//! println!("{} texels hit", bake.map.counts().hit);
//! # Ok::<(), dispbake::Error>(())
//! ```

pub mod backend;
pub mod compare;
pub mod cull;
pub mod error;
pub mod fuzzing;
pub mod input;
pub mod map;
pub mod owner;
pub mod projection;
pub mod quality;
pub mod raster;
pub mod report;
pub mod samples;
pub mod table;

use std::sync::{Arc, Mutex};
use std::time::Instant;

pub use error::{Error, Result};
pub use input::{Mesh, Pair};
pub use map::{TexelCounts, TexelMap};
pub use owner::{LowSetup, LowSkips, NONE};

use backend::cpu::{self, Candidates};
use cull::Tree;

/// The largest side of a map (SPEC 1).
pub const MAX_SIZE: u32 = 16384;

/// Bytes of working memory a bake needs per texel (owner, winner, depth,
/// and the output images).
pub const BYTES_PER_TEXEL: u64 = 4 + 4 + 8 + 4 + 4 + 2;

/// Which culling structure a [`Baker`] builds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TreeKind {
    /// The paper's octree.
    Octree,
    /// A bounding volume hierarchy (obvhs): the same bits, another shape.
    Bvh,
    /// No tree: every bake is brute force.
    None,
}

/// The parameters of one bake; everything that may change between
/// re-bakes of one pair.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeParams {
    /// Map width in texels, 1..=16384.
    pub width: u32,
    /// Map height in texels, 1..=16384.
    pub height: u32,
    /// `D > 0`, the largest displacement looked for, in world units.
    pub max_dist: f64,
    /// Ignore high triangles facing away from the low triangle.
    pub cull_backfaces: bool,
    /// Use the culling tree (when the baker has one); `false` bakes brute
    /// force over every high triangle, with the same bits.
    pub use_tree: bool,
    /// Worker threads; `None` for rayon's default (one per core).
    pub threads: Option<usize>,
}

impl BakeParams {
    /// A bake of `width x height` with `D = max_dist`, the tree on, no
    /// back-face culling.
    #[must_use]
    pub fn new(width: u32, height: u32, max_dist: f64) -> BakeParams {
        BakeParams {
            width,
            height,
            max_dist,
            cull_backfaces: false,
            use_tree: true,
            threads: None,
        }
    }

    /// Checks the ranges of SPEC 1.
    ///
    /// # Errors
    /// [`Error::InvalidParams`] saying which parameter and why.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(1..=MAX_SIZE).contains(&v) {
                return Err(Error::InvalidParams(format!(
                    "map {name} {v} is outside 1..={MAX_SIZE}"
                )));
            }
        }
        if !(self.max_dist > 0.0 && self.max_dist.is_finite()) {
            return Err(Error::InvalidParams(format!(
                "max distance D = {} must be a positive finite number",
                self.max_dist
            )));
        }
        if self.threads == Some(0) {
            return Err(Error::InvalidParams(
                "thread count must be at least 1".into(),
            ));
        }
        Ok(())
    }

    /// Bytes of memory the bake will need for its texels.
    #[must_use]
    pub fn texel_bytes(&self) -> u64 {
        self.width as u64 * self.height as u64 * BYTES_PER_TEXEL
    }

    /// Refuses, before anything is allocated, a map whose texels need more
    /// than `limit` bytes, saying how much it would need.
    ///
    /// # Errors
    /// [`Error::InvalidParams`] with both figures.
    pub fn check_memory(&self, limit: u64) -> Result<()> {
        let need = self.texel_bytes();
        if need > limit {
            return Err(Error::InvalidParams(format!(
                "a {}x{} map needs {} of memory for its texels, more than the {} available",
                self.width,
                self.height,
                human_bytes(need),
                human_bytes(limit)
            )));
        }
        Ok(())
    }
}

/// Bytes in MiB or GiB, for messages.
#[must_use]
pub fn human_bytes(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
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

/// Time spent in each stage of a bake, in milliseconds.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct BakeTimings {
    /// Projections and owner map (reused by re-bakes at the same size).
    pub setup_ms: f64,
    /// Rasterizing the high mesh into the owned texels.
    pub raster_ms: f64,
}

/// A finished bake: the map and what the report needs.
#[derive(Clone, Debug)]
pub struct Bake {
    /// The per-texel result.
    pub map: TexelMap,
    /// Texel counts, overlap included.
    pub counts: TexelCounts,
    /// Low triangles skipped, by reason.
    pub low_skips: LowSkips,
    /// Stage timings.
    pub timings: BakeTimings,
}

/// Bakes one pair again and again: the culling tree is built once, and the
/// low set-up is kept for re-bakes at the same size (the paper's point about
/// interactive tuning).
#[derive(Debug)]
pub struct Baker {
    pair: Pair,
    tree: Option<Tree>,
    tree_ms: f64,
    setup: Mutex<Option<Arc<LowSetup>>>,
}

impl Baker {
    /// Builds the culling tree of `kind` for `pair`.
    #[must_use]
    pub fn new(pair: Pair, kind: TreeKind) -> Baker {
        let start = Instant::now();
        let tree = match kind {
            TreeKind::Octree => Some(Tree::octree(&pair.high)),
            TreeKind::Bvh => Some(Tree::bvh(&pair.high)),
            TreeKind::None => None,
        };
        Baker {
            pair,
            tree,
            tree_ms: start.elapsed().as_secs_f64() * 1e3,
            setup: Mutex::new(None),
        }
    }

    /// The pair being baked.
    #[must_use]
    pub fn pair(&self) -> &Pair {
        &self.pair
    }

    /// The culling tree, if one was built.
    #[must_use]
    pub fn tree(&self) -> Option<&Tree> {
        self.tree.as_ref()
    }

    /// Milliseconds it took to build the tree.
    #[must_use]
    pub fn tree_ms(&self) -> f64 {
        self.tree_ms
    }

    /// The low set-up for a size, from the cache or fresh.
    #[must_use]
    pub fn low_setup(&self, width: u32, height: u32) -> Arc<LowSetup> {
        let mut cache = self.setup.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = cache.as_ref() {
            if s.width == width && s.height == height {
                return Arc::clone(s);
            }
        }
        let s = Arc::new(LowSetup::new(&self.pair.low, width, height));
        *cache = Some(Arc::clone(&s));
        s
    }

    /// Bakes with `params`.
    ///
    /// # Errors
    /// [`Error::InvalidParams`] when the parameters are out of range.
    pub fn bake(&self, params: &BakeParams) -> Result<Bake> {
        self.bake_with_progress(params, &|_| {})
    }

    /// Bakes with `params`, calling `progress(n)` as low triangles finish
    /// (from worker threads).
    ///
    /// # Errors
    /// [`Error::InvalidParams`] when the parameters are out of range.
    pub fn bake_with_progress(
        &self,
        params: &BakeParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Bake> {
        params.validate()?;
        let run = || {
            let start = Instant::now();
            let setup = self.low_setup(params.width, params.height);
            let setup_ms = start.elapsed().as_secs_f64() * 1e3;
            let start = Instant::now();
            let candidates = match (&self.tree, params.use_tree) {
                (Some(t), true) => Candidates::from(t),
                _ => Candidates::All,
            };
            let map = cpu::bake(
                &self.pair.high,
                &setup,
                candidates,
                params.max_dist,
                params.cull_backfaces,
                progress,
            );
            let raster_ms = start.elapsed().as_secs_f64() * 1e3;
            let mut counts = map.counts();
            counts.overlap = setup.overlap;
            Bake {
                map,
                counts,
                low_skips: setup.skips(),
                timings: BakeTimings {
                    setup_ms,
                    raster_ms,
                },
            }
        };
        Ok(match params.threads {
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::InvalidParams(format!("cannot start {n} threads: {e}")))?
                .install(run),
            None => run(),
        })
    }
}
