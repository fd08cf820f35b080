//! One door to every backend: [`Baker`] keeps what a pair's bakes share
//! (the culling tree, the low set-up of the last size, the oracle's BVH and
//! the GPU device) and bakes with any [`Backend`] from [`BakeParams`].

use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use crate::backend::{self, Backend, GpuReport, Job, RayReport};
use crate::cull::{Tree, TreeKind};
use crate::error::{Error, Result};
use crate::input::{HighMesh, LowTri, Pair};
use crate::limits::{BYTES_PER_TEXEL, MAX_SIZE};
use crate::map::{TexelCounts, TexelMap};
use crate::setup::{LowSetup, LowSkips};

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
    /// Bake even when no low triangle owns a texel (one tile of a
    /// multi-tile layout, on purpose); otherwise that is
    /// [`Error::EmptyBake`].
    pub allow_empty: bool,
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
            allow_empty: false,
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
        self.check_memory_beside(0, "", limit)
    }

    /// [`BakeParams::check_memory`] for work that holds `extra` bytes
    /// beside the map's texels, `what` in words (` and the verdict's
    /// images`): `verify`'s verdict, `compare`'s other maps.
    ///
    /// # Errors
    /// [`Error::InvalidParams`] with both figures.
    pub fn check_memory_beside(&self, extra: u64, what: &str, limit: u64) -> Result<()> {
        let need = self.texel_bytes().saturating_add(extra);
        if need > limit {
            return Err(Error::InvalidParams(format!(
                "a {}x{} map needs {} of memory for its texels{what}, more than the {} available",
                self.width,
                self.height,
                crate::human_bytes(need),
                crate::human_bytes(limit)
            )));
        }
        Ok(())
    }
}

/// Time spent in each stage of a bake, in milliseconds.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct BakeTimings {
    /// Projections and owner map (reused by re-bakes at the same size).
    pub setup_ms: f64,
    /// Computing the owned texels: rasterizing (CPU, GPU) or casting (ray).
    pub raster_ms: f64,
}

impl BakeTimings {
    /// The whole bake.
    #[must_use]
    pub fn total_ms(&self) -> f64 {
        self.setup_ms + self.raster_ms
    }
}

/// A finished bake: the map, and what the report needs.
#[derive(Clone, Debug)]
pub struct Bake {
    /// The backend that baked it.
    pub backend: Backend,
    /// Whether the culling tree found the candidates.
    pub used_tree: bool,
    /// The per-texel result.
    pub map: TexelMap,
    /// Texel counts, overlap included.
    pub counts: TexelCounts,
    /// Low triangles skipped, by reason.
    pub low_skips: LowSkips,
    /// Stage timings.
    pub timings: BakeTimings,
    /// The GPU backend's own report, when it baked.
    pub gpu: Option<GpuReport>,
    /// The oracle's own report, when it baked.
    pub ray: Option<RayReport>,
    /// What a person should know: many low triangles owning no texel, few
    /// owned texels hit.
    pub warnings: Vec<String>,
}

impl Bake {
    /// The map, leaving in its place one of no texels (with the same `D`):
    /// for a caller done with the per-texel values before it is done with
    /// the rest, so that their memory (12 bytes a texel) can be freed.
    pub fn take_map(&mut self) -> TexelMap {
        let none = TexelMap {
            width: 0,
            height: 0,
            max_dist: self.map.max_dist,
            owner: Arc::default(),
            winner: Vec::new(),
            depth: Vec::new(),
        };
        std::mem::replace(&mut self.map, none)
    }
}

/// Above this share of low triangles owning no texel, a bake warns.
pub const WARN_SKIPPED_SHARE: f64 = 0.05;

/// Below this share of owned texels hit, a bake warns.
pub const WARN_HIT_SHARE: f64 = 0.05;

/// Bakes one pair again and again: the culling tree is built once, and the
/// low set-up is kept for re-bakes at the same size (the paper's point about
/// interactive tuning).
pub struct Baker {
    pair: Arc<Pair>,
    tree: Option<Tree>,
    kind: TreeKind,
    tree_ms: f64,
    setup: Mutex<Option<Arc<LowSetup>>>,
    /// The depths and winners of the map last handed back.
    spare: Mutex<Option<(Vec<f64>, Vec<u32>)>>,
    oracle: OnceLock<backend::ray::RayOracle>,
    #[cfg(feature = "gpu")]
    gpu: OnceLock<Arc<backend::gpu::Gpu>>,
}

impl std::fmt::Debug for Baker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Baker")
            .field("tree", &self.kind)
            .field("high", &self.pair.high.tris.len())
            .field("low", &self.pair.low.len())
            .finish_non_exhaustive()
    }
}

impl Baker {
    /// Builds the culling tree of `kind` for `pair`.
    #[must_use]
    pub fn new(pair: impl Into<Arc<Pair>>, kind: TreeKind) -> Baker {
        let pair = pair.into();
        let start = Instant::now();
        let tree = Tree::build(&pair.high, kind);
        Baker {
            tree_ms: ms(start),
            pair,
            tree,
            kind,
            setup: Mutex::new(None),
            spare: Mutex::new(None),
            oracle: OnceLock::new(),
            #[cfg(feature = "gpu")]
            gpu: OnceLock::new(),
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

    /// The kind of tree asked for.
    #[must_use]
    pub fn tree_kind(&self) -> TreeKind {
        self.kind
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

    /// Drops the cached low set-up, so that the next bake builds its own
    /// (what a first bake at a size costs, as the table measures it).
    pub fn forget_setup(&self) {
        *self.setup.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }

    /// Hands a map back for the next CPU bake to write into, in place of
    /// fresh buffers: its depths' and winners' memory is in use already,
    /// where a fresh map's is faulted in and zeroed by the system page by
    /// page first (with glibc's default settings, a sixth of a bunny
    /// bake's time at 2048 on the benchmark machine). For sessions that
    /// bake a pair again and again and are done with each map: what the
    /// map holds is not read, only the last map handed back is kept, and
    /// the next bake takes it, on any backend.
    pub fn recycle(&self, map: TexelMap) {
        *self.spare.lock().unwrap_or_else(|e| e.into_inner()) = Some((map.depth, map.winner));
    }

    /// The GPU device the GPU backends use: the one given to
    /// [`Baker::use_gpu`], else the default adapter, acquired once.
    ///
    /// # Errors
    /// [`Error::Gpu`] when there is no adapter.
    #[cfg(feature = "gpu")]
    pub fn gpu(&self) -> Result<&Arc<backend::gpu::Gpu>> {
        if let Some(g) = self.gpu.get() {
            return Ok(g);
        }
        let g = Arc::new(backend::gpu::Gpu::acquire()?);
        Ok(self.gpu.get_or_init(|| g))
    }

    /// Bakes on `gpu` rather than on a device of the baker's own; `false`
    /// when the baker already has one.
    #[cfg(feature = "gpu")]
    pub fn use_gpu(&self, gpu: Arc<backend::gpu::Gpu>) -> bool {
        self.gpu.set(gpu).is_ok()
    }

    /// Bakes with the CPU reference.
    ///
    /// # Errors
    /// [`Error::InvalidParams`] when the parameters are out of range.
    pub fn bake(&self, params: &BakeParams) -> Result<Bake> {
        self.bake_with(Backend::Cpu, params)
    }

    /// Bakes with `backend`.
    ///
    /// # Errors
    /// [`Error::InvalidParams`] when the parameters are out of range;
    /// [`Error::Gpu`] when a GPU backend has no device or the device fails.
    pub fn bake_with(&self, backend: Backend, params: &BakeParams) -> Result<Bake> {
        self.bake_with_progress(backend, params, &|_| {})
    }

    /// Bakes with `backend`, calling `progress(n)` as low triangles finish
    /// (from worker threads; the CPU backend only).
    ///
    /// # Errors
    /// As [`Baker::bake_with`].
    pub fn bake_with_progress(
        &self,
        backend: Backend,
        params: &BakeParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Bake> {
        params.validate()?;
        match params.threads {
            Some(n) => rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::InvalidParams(format!("cannot start {n} threads: {e}")))?
                .install(|| self.run(backend, params, progress)),
            None => self.run(backend, params, progress),
        }
    }

    fn run(
        &self,
        backend: Backend,
        params: &BakeParams,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Bake> {
        let start = Instant::now();
        let setup = self.low_setup(params.width, params.height);
        let setup_ms = ms(start);
        let skips = setup.skips();
        if setup.owned_texels() == 0 && !params.allow_empty {
            return Err(Error::EmptyBake {
                path: self.pair.low_source.clone(),
                triangles: self.pair.low.len(),
                width: params.width,
                height: params.height,
                reasons: skips.describe(),
                outside_map: skips.outside_map,
            });
        }
        let used_tree = params.use_tree && self.tree.is_some() && backend.uses_tree();
        let job = Job {
            high: &self.pair.high,
            setup: &setup,
            tree: self.tree.as_ref().filter(|_| used_tree),
            max_dist: params.max_dist,
            cull_backfaces: params.cull_backfaces,
            progress,
        };
        // A map handed back serves this bake, or no other: only the CPU
        // backend writes into one.
        let spare = self.spare.lock().unwrap_or_else(|e| e.into_inner()).take();
        let spare = spare.filter(|_| backend == Backend::Cpu);
        let start = Instant::now();
        let (map, gpu, ray, counts) = match backend {
            Backend::Cpu => {
                // The owner map is the set-up's, whose owned texels are
                // counted already, and the bake counts its hits: no pass
                // over the map's tens of megabytes for them.
                let (m, hit) = backend::cpu::bake(&job, spare);
                let owned = setup.owned_texels();
                let counts = TexelCounts {
                    total: m.winner.len() as u64,
                    owned,
                    hit,
                    miss: owned - hit,
                    overlap: setup.overlap,
                };
                (m, None, None, counts)
            }
            Backend::Gpu(mode) => {
                let (m, report, overlap) = self.bake_gpu(mode, &job)?;
                let counts = TexelCounts {
                    overlap,
                    ..m.counts()
                };
                (m, Some(report), None, counts)
            }
            Backend::Ray(walk) => {
                let (m, report) = self.bake_ray(walk, &job);
                let counts = TexelCounts {
                    overlap: setup.overlap,
                    ..m.counts()
                };
                (m, None, Some(report), counts)
            }
        };
        let warnings = warnings(&skips, self.pair.low.len(), &counts);
        Ok(Bake {
            backend,
            used_tree,
            map,
            counts,
            low_skips: skips,
            timings: BakeTimings {
                setup_ms,
                raster_ms: ms(start),
            },
            gpu,
            ray,
            warnings,
        })
    }

    /// The CPU reference with every low UV moved by `uv`, set up apart
    /// from the cached set-up: the same surface sampled on another texel
    /// grid, which `verify` holds a map out of bounds against.
    pub(crate) fn bake_moved(
        &self,
        params: &BakeParams,
        uv: impl Fn([f32; 2]) -> [f32; 2],
    ) -> TexelMap {
        let low: Vec<LowTri> = (self.pair.low.iter())
            .map(|t| LowTri {
                p: t.p,
                uv: t.uv.map(&uv),
            })
            .collect();
        let setup = LowSetup::new(&low, params.width, params.height);
        let job = Job {
            high: &self.pair.high,
            setup: &setup,
            tree: self.tree.as_ref().filter(|_| params.use_tree),
            max_dist: params.max_dist,
            cull_backfaces: params.cull_backfaces,
            progress: &|_| {},
        };
        backend::cpu::bake(&job, None).0
    }

    /// The CPU bake of `part` alone (some of the pair's high triangles,
    /// with their input indices) onto the same low mesh: the texels those
    /// triangles reach, for a verdict's diagnosis.
    pub(crate) fn bake_part(&self, params: &BakeParams, part: &HighMesh) -> TexelMap {
        let setup = self.low_setup(params.width, params.height);
        let tree = Tree::build(part, self.kind);
        let job = Job {
            high: part,
            setup: &setup,
            tree: tree.as_ref().filter(|_| params.use_tree),
            max_dist: params.max_dist,
            cull_backfaces: params.cull_backfaces,
            progress: &|_| {},
        };
        backend::cpu::bake(&job, None).0
    }

    #[cfg(feature = "gpu")]
    fn bake_gpu(
        &self,
        mode: backend::GpuMode,
        job: &Job<'_>,
    ) -> Result<(TexelMap, GpuReport, u64)> {
        let gpu = self.gpu()?;
        let g = backend::gpu::bake(gpu, mode, job)?;
        let report = GpuReport {
            adapter: gpu.describe(),
            mode: Backend::Gpu(mode).label().into(),
            timings_ms: g.timings,
        };
        Ok((g.map, report, g.overlap))
    }

    #[cfg(not(feature = "gpu"))]
    fn bake_gpu(&self, _: backend::GpuMode, _: &Job<'_>) -> Result<(TexelMap, GpuReport, u64)> {
        Err(Error::Gpu(
            "this build of dispbake has no GPU backend (cargo feature `gpu`)".into(),
        ))
    }

    fn bake_ray(&self, walk: backend::RayWalk, job: &Job<'_>) -> (TexelMap, RayReport) {
        let start = Instant::now();
        let mut bvh_ms = 0.0;
        let oracle = self.oracle.get_or_init(|| {
            let o = backend::ray::RayOracle::build(job.high);
            bvh_ms = ms(start);
            o
        });
        let start = Instant::now();
        let (map, rays) = oracle.bake(walk, job.high, job.setup, job.max_dist, job.cull_backfaces);
        let report = RayReport {
            bvh_ms,
            rays,
            cast_ms: ms(start),
        };
        (map, report)
    }
}

/// The warnings of a bake: many low triangles owning no texel, or few owned
/// texels hit.
fn warnings(skips: &LowSkips, low: usize, counts: &TexelCounts) -> Vec<String> {
    let mut out = Vec::new();
    let skipped = skips.total();
    if skipped as f64 > WARN_SKIPPED_SHARE * low as f64 {
        out.push(format!(
            "{skipped} of the {low} low triangles ({:.1}%) own no texel: {}",
            100.0 * skipped as f64 / low.max(1) as f64,
            skips.describe()
        ));
    }
    if counts.owned > 0 && (counts.hit as f64) < WARN_HIT_SHARE * counts.owned as f64 {
        out.push(format!(
            "only {} of the {} owned texels ({:.2}%) hit the high mesh: is D too small, or is it the wrong mesh?",
            counts.hit,
            counts.owned,
            100.0 * counts.hit as f64 / counts.owned as f64
        ));
    }
    out
}

/// Milliseconds since `start`.
pub(crate) fn ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bake into a map handed back is the bake into fresh buffers, bit
    /// for bit, whatever the map held and whatever its size: a larger
    /// map's memory is used, a smaller one's is not.
    #[test]
    fn bakes_into_maps_handed_back_are_fresh_bakes() {
        let (high, low) = crate::samples::random_pair(4, 30, 2000);
        let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
        let d = baker.pair().default_max_dist();
        let params = BakeParams::new(64, 48, d);
        let want = baker.bake(&params).unwrap().map;
        assert!(want.counts().hit > 500);
        let bits = |m: &TexelMap| m.depth.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
        for (w, h, dist) in [
            (64, 48, 3.0 * d),
            (64, 48, d),
            (100, 90, 0.3 * d),
            (20, 20, d),
        ] {
            let other = baker.bake(&BakeParams::new(w, h, dist)).unwrap().map;
            let room = other.depth.capacity() >= 64 * 48;
            baker.recycle(other);
            let got = baker.bake(&params).unwrap().map;
            assert_eq!(bits(&got), bits(&want), "after a {w}x{h} map at D {dist}");
            assert_eq!(got.winner, want.winner, "after a {w}x{h} map at D {dist}");
            assert_eq!(got.fingerprint(), want.fingerprint());
            // The larger buffers were written into, not fresh ones.
            assert_eq!(got.depth.capacity() >= 100 * 90, w == 100, "{w}x{h}");
            assert!(room || got.depth.capacity() == 64 * 48);
        }
    }

    /// The CPU bake's counts, taken from the set-up and from the samples
    /// as they are kept, are the counts of its map, with and without the
    /// tree, where UVs overlap and D leaves texels missed.
    #[test]
    fn the_cpu_bakes_counts_are_its_maps() {
        let (mut overlaps, mut misses) = (0, 0);
        for seed in 0..8 {
            let (high, low) = crate::samples::adversarial_pair(seed, 25);
            let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
            let d = baker.pair().default_max_dist();
            for (dist, use_tree) in [(d, true), (0.05 * d, true), (0.05 * d, false)] {
                let mut params = BakeParams::new(96, 80, dist);
                params.use_tree = use_tree;
                params.allow_empty = true;
                let bake = baker.bake(&params).unwrap();
                let want = TexelCounts {
                    overlap: bake.counts.overlap,
                    ..bake.map.counts()
                };
                assert_eq!(bake.counts, want, "seed {seed}, D {dist}, tree {use_tree}");
                overlaps += u32::from(want.overlap > 0);
                misses += u32::from(want.miss > 0 && want.hit > 0);
                baker.recycle(bake.map);
            }
        }
        assert!(
            overlaps > 0 && misses > 0,
            "{overlaps} with overlaps, {misses} with misses"
        );
    }

    #[test]
    fn a_taken_map_is_the_bakes_and_leaves_no_texels() {
        let (high, low) = crate::samples::sphere_pair_sized(16, 8);
        let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
        let mut bake = baker.bake(&BakeParams::new(32, 32, 0.1)).unwrap();
        let whole = bake.map.clone();
        let map = bake.take_map();
        assert_eq!(map, whole);
        let left = &bake.map;
        assert_eq!((left.width, left.height, left.max_dist), (0, 0, 0.1));
        assert!(left.winner.is_empty() && left.depth.is_empty() && left.owner.is_empty());
        // What the report reads stays.
        assert_eq!(bake.counts.total, 32 * 32);
    }
}
