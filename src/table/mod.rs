//! The paper's Table 1 (SPEC 11) on this machine: `dispbake table`.
//!
//! Every cell is timed as the paper defines it: `T tree` builds the culling
//! tree, `R` bakes without it, `RT` with it, at 512 and 2048. A bake cell
//! includes the low set-up (projections and owner map) that a first bake at
//! a size needs; the re-bake cells reuse it, as `Baker` does when only `D`
//! or the back-face setting changes. Each CPU bake's map is handed back for
//! the next to write into (`Baker::recycle`), as a session re-baking a pair
//! does: the cells time the bake, not the system's first touches of fresh
//! buffers (what a one-off bake pays, `reports/bench-e2e.md` times). A cell
//! is the median of `repeats` runs after one warm-up, except that a cell
//! whose warm-up takes longer than [`SLOW_CELL_MS`] is that one run.

mod markdown;
mod plot;
mod scaling;

pub use markdown::{commit, machine, markdown, today, RunHeader};
pub use plot::plot;
pub use scaling::{scaling, scaling_by_high, scaling_by_size, scaling_text, Series};

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use std::sync::Arc;

use crate::backend::gpu::Gpu;
use crate::cull::{Tree, TreeKind};
use crate::error::Result;
use crate::{samples, Backend, BakeParams, Baker, Mesh, Pair};

/// A cell whose first run takes longer than this (ms) is not repeated.
pub const SLOW_CELL_MS: f64 = 10_000.0;

/// Pairs above which the GPU's bake without the tree is left out on a
/// software rasterizer (the Sphere's 4.3 billion take minutes on lavapipe).
pub const GPU_BRUTE_FORCE_PAIRS: u64 = 1_000_000_000;

/// The paper's figures for one model (ms, SPEC 11).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PaperRow {
    /// Building the tree.
    pub t_tree_ms: f64,
    /// Bake without the tree at 512.
    pub r512_ms: f64,
    /// With the tree at 512.
    pub rt512_ms: f64,
    /// Without the tree at 2048.
    pub r2048_ms: f64,
    /// With the tree at 2048.
    pub rt2048_ms: f64,
}

/// One model of the table.
pub struct Model {
    /// As the paper names it.
    pub name: String,
    /// The pair baked.
    pub pair: Arc<Pair>,
    /// What the pair is, when it is not the paper's own model.
    pub note: String,
    /// The paper's row.
    pub paper: PaperRow,
}

/// One row: a model baked by one backend with one tree.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// Sphere, Sword or Bunny.
    pub model: String,
    /// High triangles in the input.
    pub high_tris: usize,
    /// Low triangles.
    pub low_tris: usize,
    /// `cpu` or `gpu` (the portable GPU mode).
    pub backend: String,
    /// `octree`, `bvh` or `none`.
    pub tree: String,
    /// Building the tree (none for `none`).
    pub t_tree_ms: Option<f64>,
    /// Bake without the tree at 512.
    pub r512_ms: Option<f64>,
    /// Bake with the row's tree at 512.
    pub rt512_ms: Option<f64>,
    /// Bake without the tree at 2048.
    pub r2048_ms: Option<f64>,
    /// Bake with the row's tree at 2048.
    pub rt2048_ms: Option<f64>,
    /// Re-bake at 2048 with `D` halved, the set-up and tree kept.
    pub rebake_d_ms: Option<f64>,
    /// Re-bake at 2048 with back-face culling turned on.
    pub rebake_cull_ms: Option<f64>,
    /// Peak resident memory of the process during each bake cell (its
    /// meshes and trees included), MiB.
    pub peak_rss_mib: std::collections::BTreeMap<String, f64>,
    /// The paper's figures for the model.
    pub paper: PaperRow,
}

/// How the table is measured.
pub struct Options<'a> {
    /// Timed runs per cell (after a warm-up).
    pub repeats: usize,
    /// The GPU, for the GPU rows.
    pub gpu: Option<&'a Arc<Gpu>>,
    /// Leave out the GPU's bakes without the tree (the quick mode does).
    pub gpu_brute_force: bool,
}

/// A pair of the user's as a model of the table: its rows have no
/// figures of the paper's beside them.
///
/// # Errors
/// When a mesh cannot be read.
pub fn user_model(high: &Path, low: &Path) -> Result<Model> {
    let pair = Pair::load(high, low)?;
    let name = high
        .file_stem()
        .map_or("yours".into(), |s| s.to_string_lossy().into_owned());
    let none = f64::NAN;
    Ok(Model {
        name,
        pair: Arc::new(pair),
        note: format!("{} onto {}", high.display(), low.display()),
        paper: PaperRow {
            t_tree_ms: none,
            r512_ms: none,
            rt512_ms: none,
            r2048_ms: none,
            rt2048_ms: none,
        },
    })
}

/// The three pairs: the Sphere sample, the bunny split to the paper's count
/// (from `meshes`), and the generated Sword.
///
/// # Errors
/// When the bunny's files cannot be read.
pub fn models(meshes: &Path) -> Result<Vec<Model>> {
    let (h, l) = samples::sphere_pair();
    let sphere = Pair::new(&h, &l)?;
    let (h, l) = samples::sword_pair();
    let sword = Pair::new(&h, &l)?;
    let bunny_high = Mesh::load(&meshes.join("stanford-bunny.obj"))?.split_in_two();
    let bunny_low = Mesh::load(&meshes.join("bunny_low.obj"))?;
    let bunny = Pair::new(&bunny_high, &bunny_low)?;
    let row = |t, r5, rt5, r2, rt2| PaperRow {
        t_tree_ms: t,
        r512_ms: r5,
        rt512_ms: rt5,
        r2048_ms: r2,
        rt2048_ms: rt2,
    };
    Ok(vec![
        Model {
            name: "Sphere".into(),
            pair: Arc::new(sphere),
            note: "built-in latitude-longitude pair (samples::sphere_pair)".into(),
            paper: row(118724.9, 131838.6, 126.3, 170696.3, 139.3),
        },
        Model {
            name: "Sword".into(),
            pair: Arc::new(sword),
            note: "generated stand-in (samples::sword_pair): the paper's model is not public"
                .into(),
            paper: row(3531.8, 4076.8, 24.9, 4738.4, 27.8),
        },
        Model {
            name: "Bunny".into(),
            pair: Arc::new(bunny),
            note: "Stanford bunny scan split in two (138902), bunny_low.obj".into(),
            paper: row(5463.3, 3325.8, 24.0, 3511.1, 24.5),
        },
    ])
}

/// Resets the kernel's peak-RSS mark (Linux; elsewhere a no-op).
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// A figure of `/proc/self/status` in MiB (Linux; 0 elsewhere).
fn status_mib(key: &str) -> f64 {
    crate::proc_kib("/proc/self/status", key).map_or(0.0, |kb| kb as f64 / 1024.0)
}

/// Peak resident memory since the last reset, MiB.
#[must_use]
pub fn peak_rss_mib() -> f64 {
    status_mib("VmHWM:")
}

/// Times `f`: a warm-up, then the median of `repeats` runs; a warm-up
/// slower than [`SLOW_CELL_MS`] is the answer. Also the process's peak
/// resident set during the warm-up (the kernel's mark is reset first), the
/// loaded meshes and trees included: the allocator keeps freed memory
/// resident, so a difference against the set before would say little.
pub(crate) fn cell(repeats: usize, mut f: impl FnMut()) -> (f64, f64) {
    reset_peak();
    let start = Instant::now();
    f();
    let first = start.elapsed().as_secs_f64() * 1e3;
    let mib = peak_rss_mib();
    if first > SLOW_CELL_MS || repeats == 0 {
        return (first, mib);
    }
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], mib)
}

/// A first bake at `size`: the low set-up included, as a bake at a new
/// size costs it. A CPU bake's map is handed back for the next to write
/// into (`Baker::recycle`), as a session baking a pair again and again
/// does.
pub(crate) fn first_bake(baker: &Baker, backend: Backend, size: u32, d: f64) -> Result<()> {
    baker.forget_setup();
    let bake = std::hint::black_box(baker.bake_with(backend, &BakeParams::new(size, size, d))?);
    if backend == Backend::Cpu {
        baker.recycle(bake.map);
    }
    Ok(())
}

/// A cell of bakes that may fail (the GPU's): the first error ends it.
fn try_cell(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<(f64, f64)> {
    let mut err = None;
    let out = cell(repeats, || {
        if err.is_none() {
            err = f().err();
        }
    });
    err.map_or(Ok(out), Err)
}

/// Sets the bake cell `name` (`r512`, `rt512`, `r2048`, `rt2048`) of a row.
fn set_cell(row: &mut Row, name: &str, ms: f64, mib: f64) {
    let slot = match name {
        "r512" => &mut row.r512_ms,
        "rt512" => &mut row.rt512_ms,
        "r2048" => &mut row.r2048_ms,
        _ => &mut row.rt2048_ms,
    };
    *slot = Some(ms);
    row.peak_rss_mib.insert(name.into(), mib);
}

fn new_row(model: &Model, backend: &str, tree: &str) -> Row {
    Row {
        model: model.name.clone(),
        high_tris: model.pair.high.input_triangles,
        low_tris: model.pair.low.len(),
        backend: backend.into(),
        tree: tree.into(),
        t_tree_ms: None,
        r512_ms: None,
        rt512_ms: None,
        r2048_ms: None,
        rt2048_ms: None,
        rebake_d_ms: None,
        rebake_cull_ms: None,
        peak_rss_mib: Default::default(),
        paper: model.paper,
    }
}

/// The CPU row of one tree: its build, its bakes, and the re-bakes that
/// keep the set-up at 2048 and the tree.
fn cpu_tree_row(
    model: &Model,
    kind: TreeKind,
    none: &Row,
    r: usize,
    log: &dyn Fn(&str),
) -> Result<Row> {
    let (t, _) = cell(r, || {
        std::hint::black_box(Tree::build(&model.pair.high, kind));
    });
    let baker = Baker::new(Arc::clone(&model.pair), kind);
    let d = model.pair.default_max_dist();
    let mut row = new_row(model, "cpu", kind.label());
    row.t_tree_ms = Some(t);
    row.r512_ms = none.r512_ms;
    row.r2048_ms = none.r2048_ms;
    for (size, name) in [(512u32, "rt512"), (2048, "rt2048")] {
        let (ms, mib) = try_cell(r, || first_bake(&baker, Backend::Cpu, size, d))?;
        set_cell(&mut row, name, ms, mib);
        log(&format!(
            "{} cpu {} {name}: {ms:.2} ms",
            model.name,
            kind.label()
        ));
    }
    let rebake = |p: BakeParams| {
        try_cell(r, || {
            baker.recycle(std::hint::black_box(baker.bake(&p)?).map);
            Ok(())
        })
        .map(|c| c.0)
    };
    drop(baker.low_setup(2048, 2048));
    row.rebake_d_ms = Some(rebake(BakeParams::new(2048, 2048, 0.5 * d))?);
    let mut cull = BakeParams::new(2048, 2048, d);
    cull.cull_backfaces = true;
    row.rebake_cull_ms = Some(rebake(cull)?);
    log(&format!("{}: {} {t:.1} ms", model.name, kind.label()));
    Ok(row)
}

/// The GPU row (portable mode, the octree), with the brute-force cells
/// where they take minutes at most.
fn gpu_row(
    model: &Model,
    gpu: &Arc<Gpu>,
    opts: &Options<'_>,
    t_octree: Option<f64>,
    log: &dyn Fn(&str),
) -> Result<Row> {
    let pair = &model.pair;
    let d = pair.default_max_dist();
    let mut row = new_row(model, "gpu", "octree");
    row.t_tree_ms = t_octree;
    let tree = Baker::new(Arc::clone(pair), TreeKind::Octree);
    let none = Baker::new(Arc::clone(pair), TreeKind::None);
    tree.use_gpu(Arc::clone(gpu));
    none.use_gpu(Arc::clone(gpu));
    let pairs = pair.high.tris.len() as u64 * pair.low.len() as u64;
    let brute = opts.gpu_brute_force && pairs <= GPU_BRUTE_FORCE_PAIRS;
    for (size, rt, r) in [(512u32, "rt512", "r512"), (2048, "rt2048", "r2048")] {
        for (baker, name) in [(&tree, rt), (&none, r)] {
            if name == r && !brute {
                continue;
            }
            let (ms, mib) = try_cell(opts.repeats, || first_bake(baker, Backend::GPU, size, d))?;
            set_cell(&mut row, name, ms, mib);
            log(&format!("{} gpu {name}: {ms:.1} ms", model.name));
        }
    }
    Ok(row)
}

/// Measures every row of one model, reporting progress through `log`.
///
/// # Errors
/// When a GPU bake fails.
pub fn measure(model: &Model, opts: &Options<'_>, log: &dyn Fn(&str)) -> Result<Vec<Row>> {
    let d = model.pair.default_max_dist();
    let r = opts.repeats;
    // The CPU without a tree: one set of R cells for every CPU row. Its
    // baker, and the map it keeps for the next bake, go before the next
    // row's cells.
    let mut none = new_row(model, "cpu", "none");
    {
        let brute = Baker::new(Arc::clone(&model.pair), TreeKind::None);
        for (size, name) in [(512u32, "r512"), (2048, "r2048")] {
            let (ms, mib) = try_cell(r, || first_bake(&brute, Backend::Cpu, size, d))?;
            set_cell(&mut none, name, ms, mib);
            log(&format!("{} cpu {name}: {ms:.1} ms", model.name));
        }
    }
    let mut rows = Vec::new();
    for kind in [TreeKind::Octree, TreeKind::Bvh] {
        rows.push(cpu_tree_row(model, kind, &none, r, log)?);
    }
    rows.push(none);
    if let Some(g) = opts.gpu {
        let t_octree = rows[0].t_tree_ms;
        rows.push(gpu_row(model, g, opts, t_octree, log)?);
    }
    Ok(rows)
}
