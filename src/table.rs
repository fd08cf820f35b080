//! The paper's Table 1 (SPEC 11) on this machine: `dispbake table`.
//!
//! Every cell is timed as the paper defines it: `T tree` builds the culling
//! tree, `R` bakes without it, `RT` with it, at 512 and 2048. A bake cell
//! includes the low set-up (projections and owner map) that a first bake at
//! a size needs; the re-bake cells reuse it, as `Baker` does when only `D`
//! or the back-face setting changes. A cell is the median of `repeats`
//! runs after one warm-up, except that a cell whose warm-up takes longer
//! than [`SLOW_CELL_MS`] is that one run.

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
    pub name: &'static str,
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
            name: "Sphere",
            pair: Arc::new(sphere),
            note: "built-in latitude-longitude pair (samples::sphere_pair)".into(),
            paper: row(118724.9, 131838.6, 126.3, 170696.3, 139.3),
        },
        Model {
            name: "Sword",
            pair: Arc::new(sword),
            note: "generated stand-in (samples::sword_pair): the paper's model is not public"
                .into(),
            paper: row(3531.8, 4076.8, 24.9, 4738.4, 27.8),
        },
        Model {
            name: "Bunny",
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
fn cell(repeats: usize, mut f: impl FnMut()) -> (f64, f64) {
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
/// size costs it.
fn first_bake(baker: &Baker, backend: Backend, size: u32, d: f64) -> Result<()> {
    baker.forget_setup();
    std::hint::black_box(baker.bake_with(backend, &BakeParams::new(size, size, d))?);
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
        model: model.name.into(),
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
            std::hint::black_box(baker.bake(&p)?);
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
    // The CPU without a tree: one set of R cells for every CPU row.
    let brute = Baker::new(Arc::clone(&model.pair), TreeKind::None);
    let mut none = new_row(model, "cpu", "none");
    for (size, name) in [(512u32, "r512"), (2048, "r2048")] {
        let (ms, mib) = try_cell(r, || first_bake(&brute, Backend::Cpu, size, d))?;
        set_cell(&mut none, name, ms, mib);
        log(&format!("{} cpu {name}: {ms:.1} ms", model.name));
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

/// `ours (paper, ratio)` for one cell; the ratio says how many times faster
/// this machine is.
fn cell_text(ours: Option<f64>, paper: f64) -> String {
    match ours {
        Some(v) => format!("{} ({}, {:.1}x)", fmt_ms(v), fmt_ms(paper), paper / v),
        None => format!("- ({})", fmt_ms(paper)),
    }
}

fn fmt_ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// The table for a person to read.
#[must_use]
pub fn markdown(rows: &[Row], models: &[Model], header: &str) -> String {
    let mut s = String::new();
    s.push_str("# The paper's Table 1, reproduced\n\n");
    s.push_str(header);
    s.push_str(
        "\nEach cell: this machine's median in ms (the paper's figure, and how many times faster \
         this machine is). `T tree` builds the tree; `R` bakes without it, `RT` with the row's \
         tree; bakes include the low set-up a first bake at a size needs. The re-bake columns \
         keep the set-up and the tree at 2048 and change `D` (halved) or turn back-face culling \
         on. Peak RSS: the process's largest peak resident set over the row's bake cells, the \
         loaded meshes and trees included. `-`: not measured (see the notes).\n\n",
    );
    s.push_str("| model | H | L | backend | tree | T tree | R 512 | RT 512 | R 2048 | RT 2048 | re-bake D | re-bake cull | peak RSS |\n");
    s.push_str("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for r in rows {
        let p = r.paper;
        let opt = |v: Option<f64>| v.map_or("-".to_string(), fmt_ms);
        let rss = r.peak_rss_mib.values().copied().fold(0.0, f64::max);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} MiB |\n",
            r.model,
            r.high_tris,
            r.low_tris,
            r.backend,
            r.tree,
            if r.tree == "none" {
                "-".into()
            } else {
                cell_text(r.t_tree_ms, p.t_tree_ms)
            },
            cell_text(r.r512_ms, p.r512_ms),
            if r.tree == "none" {
                "-".into()
            } else {
                cell_text(r.rt512_ms, p.rt512_ms)
            },
            cell_text(r.r2048_ms, p.r2048_ms),
            if r.tree == "none" {
                "-".into()
            } else {
                cell_text(r.rt2048_ms, p.rt2048_ms)
            },
            opt(r.rebake_d_ms),
            opt(r.rebake_cull_ms),
            rss
        ));
    }
    s.push_str("\nModels:\n\n");
    for m in models {
        s.push_str(&format!("- {}: {}.\n", m.name, m.note));
    }
    s.push_str("\nTargets (CPU rows with a tree): tree build at least 100 times faster than the paper's, every RT cell below the paper's, every R cell at least 10 times faster.\n\n");
    for r in rows.iter().filter(|r| r.backend == "cpu") {
        let p = r.paper;
        let mut checks = Vec::new();
        if let Some(t) = r.t_tree_ms {
            checks.push(("T tree >= 100x", p.t_tree_ms / t >= 100.0, p.t_tree_ms / t));
        }
        if r.tree != "none" {
            for (name, v, pv) in [
                ("RT 512 below", r.rt512_ms, p.rt512_ms),
                ("RT 2048 below", r.rt2048_ms, p.rt2048_ms),
            ] {
                if let Some(v) = v {
                    checks.push((name, v < pv, pv / v));
                }
            }
        } else {
            for (name, v, pv) in [
                ("R 512 >= 10x", r.r512_ms, p.r512_ms),
                ("R 2048 >= 10x", r.r2048_ms, p.r2048_ms),
            ] {
                if let Some(v) = v {
                    checks.push((name, pv / v >= 10.0, pv / v));
                }
            }
        }
        let text: Vec<String> = checks
            .iter()
            .map(|(n, ok, x)| format!("{n}: {} ({x:.1}x)", if *ok { "met" } else { "MISSED" }))
            .collect();
        s.push_str(&format!(
            "- {} {} {}: {}\n",
            r.model,
            r.backend,
            r.tree,
            text.join(", ")
        ));
    }
    s
}

/// One measured series of a scaling run: `(x, ms)` points.
#[derive(Clone, Debug, Serialize)]
pub struct Series {
    /// What it measures.
    pub label: String,
    /// `(x, median ms)`.
    pub points: Vec<(f64, f64)>,
    /// The least-squares slope of `log ms` against `log x`.
    pub slope: f64,
}

fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return f64::NAN;
    }
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for &(x, y) in points {
        let (x, y) = (x.ln(), y.ln());
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
    }
    (n * sxy - sx * sy) / (n * sxx - sx * sx)
}

fn series(label: &str, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        slope: slope(&points),
        points,
    }
}

/// Bake time against map size (`sizes`) on `pair`, with the octree and
/// without a tree (brute force only up to `max_brute` texels a side).
pub fn scaling_by_size(
    pair: &Arc<Pair>,
    sizes: &[u32],
    max_brute: u32,
    repeats: usize,
    log: &dyn Fn(&str),
) -> Vec<Series> {
    let d = pair.default_max_dist();
    let tree = Baker::new(Arc::clone(pair), TreeKind::Octree);
    let none = Baker::new(Arc::clone(pair), TreeKind::None);
    let mut with = Vec::new();
    let mut without = Vec::new();
    for &size in sizes {
        let bake = |b: &Baker| {
            first_bake(b, Backend::Cpu, size, d).expect("valid parameters");
        };
        let (ms, _) = cell(repeats, || bake(&tree));
        log(&format!("size {size}: octree {ms:.1} ms"));
        with.push((size as f64, ms));
        if size <= max_brute {
            let (ms, _) = cell(repeats, || bake(&none));
            log(&format!("size {size}: no tree {ms:.1} ms"));
            without.push((size as f64, ms));
        }
    }
    vec![series("octree", with), series("no tree", without)]
}

/// Bake time at `size` against the Sphere family's high triangle count,
/// `2^k` for `k` in `ks` (the low mesh stays 16384), with the octree (tree
/// build and bake) and without a tree up to `2^max_brute_k`.
pub fn scaling_by_high(
    ks: &[u32],
    size: u32,
    max_brute_k: u32,
    repeats: usize,
    log: &dyn Fn(&str),
) -> Result<Vec<Series>> {
    let mut with = Vec::new();
    let mut build = Vec::new();
    let mut without = Vec::new();
    for &k in ks {
        // 2 cols rows = 2^k with cols = 2 rows (even k) or cols = rows.
        let (cols, rows) = if k % 2 == 0 {
            (1u32 << (k / 2), 1u32 << (k / 2 - 1))
        } else {
            (1u32 << (k / 2), 1u32 << (k / 2))
        };
        let (h, l) = samples::sphere_pair_sized(cols, rows);
        let pair = Arc::new(Pair::new(&h, &l)?);
        let n = h.triangles.len() as f64;
        let d = pair.default_max_dist();
        let (t, _) = cell(repeats, || {
            std::hint::black_box(Tree::build(&pair.high, TreeKind::Octree));
        });
        build.push((n, t));
        let tree = Baker::new(Arc::clone(&pair), TreeKind::Octree);
        let none = Baker::new(Arc::clone(&pair), TreeKind::None);
        let bake = |b: &Baker| {
            first_bake(b, Backend::Cpu, size, d).expect("valid parameters");
        };
        let (ms, _) = cell(repeats, || bake(&tree));
        log(&format!(
            "2^{k} high: tree {t:.1} ms, octree bake {ms:.1} ms"
        ));
        with.push((n, ms));
        if k <= max_brute_k {
            let (ms, _) = cell(repeats, || bake(&none));
            log(&format!("2^{k} high: no tree {ms:.1} ms"));
            without.push((n, ms));
        }
    }
    Ok(vec![
        series("octree bake", with),
        series("octree build", build),
        series("no tree", without),
    ])
}

/// Draws `series` as a log-log plot into an SVG file and a PNG file. The
/// PNG has text only where a TrueType font is found on the system (DejaVu
/// Sans, the usual Linux paths).
///
/// # Errors
/// [`crate::Error::Output`] when a file cannot be drawn or written.
pub fn plot(series: &[Series], title: &str, x_label: &str, svg: &Path, png: &Path) -> Result<()> {
    use plotters::prelude::*;
    let fail = |path: &Path, e: &dyn std::fmt::Display| crate::Error::Output {
        path: path.into(),
        message: e.to_string(),
    };
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.clone()).collect();
    if all.is_empty() {
        return Ok(());
    }
    let (x0, x1) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    let (y0, y1) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let colours = [RED, BLUE, GREEN, MAGENTA];
    let font = font_available();
    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        series: &[Series],
        title: &str,
        x_label: &str,
        ranges: (f64, f64, f64, f64),
        colours: &[RGBColor],
        text: bool,
    ) -> std::result::Result<(), String> {
        let e = |e: &dyn std::fmt::Display| e.to_string();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let (x0, x1, y0, y1) = ranges;
        let mut b = ChartBuilder::on(&root);
        b.margin(16);
        if text {
            b.caption(title, ("sans-serif", 22))
                .x_label_area_size(40)
                .y_label_area_size(60);
        } else {
            b.x_label_area_size(8).y_label_area_size(8);
        }
        let mut chart = b
            .build_cartesian_2d(
                (x0 / 1.5..x1 * 1.5).log_scale(),
                (y0 / 1.5..y1 * 1.5).log_scale(),
            )
            .map_err(|x| e(&x))?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc(x_label).y_desc("bake time (ms)");
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|x| e(&x))?;
        for (s, &c) in series.iter().zip(colours) {
            let line = chart
                .draw_series(LineSeries::new(s.points.clone(), c.stroke_width(2)))
                .map_err(|x| e(&x))?;
            if text {
                line.label(format!("{} (slope {:.2})", s.label, s.slope))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(|x| e(&x))?;
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
        Ok(())
    }
    let ranges = (x0, x1, y0, y1);
    let mut svg_text = String::new();
    draw(
        SVGBackend::with_string(&mut svg_text, (800, 560)).into_drawing_area(),
        series,
        title,
        x_label,
        ranges,
        &colours,
        true,
    )
    .map_err(|e| fail(svg, &e))?;
    crate::output::write_atomic(svg, svg_text.as_bytes())?;
    let (w, h) = (800u32, 560u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    draw(
        BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
        series,
        title,
        x_label,
        ranges,
        &colours,
        font,
    )
    .map_err(|e| fail(png, &e))?;
    let bytes = crate::output::encode_png_rgb(w, h, &rgb).map_err(|e| fail(png, &e))?;
    crate::output::write_atomic(png, &bytes)
}

/// Registers a system TrueType font for the bitmap plots, once; whether
/// one was found.
fn font_available() -> bool {
    use std::sync::OnceLock;
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        for path in [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        ] {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font(
                    "sans-serif",
                    plotters::style::FontStyle::Normal,
                    bytes,
                )
                .is_ok()
                {
                    return true;
                }
            }
        }
        false
    })
}

/// The slope between the last two points of a series.
fn last_slope(s: &Series) -> f64 {
    match s.points.len() {
        n if n >= 2 => slope(&s.points[n - 2..]),
        _ => f64::NAN,
    }
}

/// What the slopes of a scaling run say, in words.
#[must_use]
pub fn scaling_text(by_size: &[Series], by_high: &[Series]) -> String {
    let get = |v: &[Series], l: &str| -> (f64, f64) {
        v.iter()
            .find(|s| s.label == l)
            .map_or((f64::NAN, f64::NAN), |s| (s.slope, last_slope(s)))
    };
    let (st, st_last) = get(by_size, "octree");
    let (sn, _) = get(by_size, "no tree");
    let (ht, ht_last) = get(by_high, "octree bake");
    let (hb, _) = get(by_high, "octree build");
    let (hn, _) = get(by_high, "no tree");
    format!(
        "Slopes are least-squares fits of log time against log size over all points, and \
         between the last two.\n\n\
         - Against the map side, the bake with the octree has slope {st:.2} overall and \
         {st_last:.2} over the last doubling. The texel work (owner map, scan, first touches of the \
         result) grows with the texel count, the side squared (slope 2); the per-triangle work \
         (culling, projecting the candidates) does not grow with the side. Small maps are \
         dominated by the second, large ones by the first: the slope rises towards 2. Without a \
         tree the slope is {sn:.2}: projecting every pair costs the same at every size, and the \
         texel work is small beside it.\n\
         - Against the high triangle count (map side fixed), the octree bake has slope {ht:.2} \
         overall and {ht_last:.2} over the last doubling: the candidates each low triangle gets \
         grow with the high mesh's density, but at small counts the fixed texel work dominates. \
         The tree build has slope {hb:.2} (a Morton sort and a linear build: n log n). Without a \
         tree the slope is {hn:.2}: the cost is the pairs, linear in the high count for a fixed \
         low mesh - the paper's R column, which the tree turns into work proportional to the \
         candidates.\n"
    )
}

/// `YYYY-MM-DD` (UTC) of a time since the epoch.
fn civil_date(secs: u64) -> String {
    // Howard Hinnant's days-to-civil.
    let z = (secs / 86400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// Today's date, UTC.
#[must_use]
pub fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    civil_date(secs)
}

/// The CPU's model name, the core count and the memory, as Linux reports
/// them: the machine line of every generated report.
#[must_use]
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mem = crate::proc_kib("/proc/meminfo", "MemTotal:").map_or("? GiB".into(), |kb| {
        format!("{:.0} GiB", kb as f64 / 1048576.0)
    });
    format!("{cores} cores of an `{cpu}`, {mem}")
}

/// The commit the running binary was built from (`DISPBAKE_COMMIT` at
/// build time, else `git rev-parse` in the working folder), for the
/// reports' provenance lines.
#[must_use]
pub fn commit() -> String {
    if let Some(c) = option_env!("DISPBAKE_COMMIT") {
        return c.into();
    }
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// How a table run was asked for, for its header.
#[derive(Clone, Debug)]
pub struct RunHeader {
    /// The command line.
    pub command: String,
    /// The GPU adapter, or why there is none.
    pub gpu: String,
    /// Timed runs per cell.
    pub repeats: usize,
    /// Whether it is the quick smoke run.
    pub quick: bool,
}

impl RunHeader {
    /// The header lines of `table1.md`.
    #[must_use]
    pub fn markdown(&self) -> String {
        format!(
            "- Machine: {}\n- GPU adapter: {}\n- Date: {}\n- Command: `{}`{}\n- Commit: {}\n- Cells: median of {} runs after a warm-up; a cell whose warm-up takes over 10 s is that one run. GPU bakes without the tree are left out above {} pairs (the Sphere's 4.3 billion take minutes on a software rasterizer){}.\n",
            machine(),
            self.gpu,
            today(),
            self.command,
            if self.quick { " (quick: a smoke test, not figures to quote)" } else { "" },
            commit(),
            self.repeats,
            GPU_BRUTE_FORCE_PAIRS,
            if self.quick { " and, in the quick mode, everywhere" } else { "" },
        )
    }

    /// `table1.md` and `table1.json` of `rows`.
    ///
    /// # Errors
    /// When the JSON cannot be made.
    pub fn files(&self, rows: &[Row], models: &[Model]) -> Result<crate::OutputSet> {
        let md = markdown(rows, models, &self.markdown());
        let json = serde_json::json!({
            "machine": machine(),
            "gpu": self.gpu,
            "date": today(),
            "command": self.command,
            "commit": commit(),
            "quick": self.quick,
            "rows": rows,
        });
        let mut set = crate::OutputSet::new();
        set.add("table1.md", md.into_bytes());
        set.add(
            "table1.json",
            crate::json_bytes("table1.json".as_ref(), &json)?,
        );
        Ok(set)
    }
}

/// The scaling runs (`dispbake table --scaling`): bake time against map
/// side on the bunny and against the Sphere family's high count, written
/// as `scaling.md`, `scaling.json` and the plots into `out`. Returns the
/// slopes in words.
///
/// # Errors
/// When a pair cannot be built or a file cannot be written.
pub fn scaling(
    out: &Path,
    models: &[Model],
    quick: bool,
    command: &str,
    log: &dyn Fn(&str),
) -> Result<String> {
    let repeats = if quick { 1 } else { 3 };
    let (sizes, max_brute, ks, max_brute_k): (&[u32], u32, &[u32], u32) = if quick {
        (&[256, 512, 1024], 1024, &[14, 15, 16], 15)
    } else {
        (
            &[256, 512, 1024, 2048, 4096, 8192],
            8192,
            &[14, 15, 16, 17, 18, 19, 20, 21, 22],
            18,
        )
    };
    let bunny = models
        .iter()
        .find(|m| m.name == "Bunny")
        .map(|m| &m.pair)
        .expect("the table's models include the bunny");
    let by_size = scaling_by_size(bunny, sizes, max_brute, repeats, log);
    let size = 1024;
    let by_high = scaling_by_high(ks, size, max_brute_k, repeats, log)?;
    plot(
        &by_size,
        "Bunny (138902 / 1698): bake time against map side",
        "map side (texels)",
        &out.join("scaling-size.svg"),
        &out.join("scaling-size.png"),
    )?;
    plot(
        &by_high,
        &format!("Sphere family at {size}x{size}: time against high triangles"),
        "high triangles",
        &out.join("scaling-high.svg"),
        &out.join("scaling-high.png"),
    )?;
    let text = scaling_text(&by_size, &by_high);
    let mut md = format!(
        "# How the cost grows\n\n- Machine: {}\n- Command: `{command}`\n- Commit: {}\n- Each point: median of {repeats} runs after a warm-up (points over 10 s: one run). Brute force (no tree) up to {max_brute} texels a side and 2^{max_brute_k} high triangles; beyond, minutes per point.\n\n![by map side](scaling-size.png)\n\n![by high triangles](scaling-high.png)\n\n{text}\n",
        machine(),
        commit(),
    );
    for (name, series) in [("map side", &by_size), ("high triangles", &by_high)] {
        md.push_str(&format!(
            "\n## Against {name}\n\n| series | points (x: ms) | slope |\n| --- | --- | --- |\n"
        ));
        for s in series.iter() {
            let pts: Vec<String> = s
                .points
                .iter()
                .map(|(x, y)| format!("{x}: {y:.1}"))
                .collect();
            md.push_str(&format!(
                "| {} | {} | {:.2} |\n",
                s.label,
                pts.join(", "),
                s.slope
            ));
        }
    }
    let json = serde_json::json!({ "by_size": by_size, "by_high": by_high });
    let mut set = crate::OutputSet::new();
    set.add("scaling.md", md.into_bytes());
    set.add(
        "scaling.json",
        crate::json_bytes(&out.join("scaling.json"), &json)?,
    );
    set.write(out)?;
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_of_a_power_law_is_its_exponent() {
        let pts: Vec<(f64, f64)> = [256.0, 512.0, 1024.0, 4096.0]
            .iter()
            .map(|&x: &f64| (x, 3.0 * x.powf(1.7)))
            .collect();
        assert!((slope(&pts) - 1.7).abs() < 1e-12);
        assert!(slope(&pts[..1]).is_nan());
    }

    #[test]
    fn the_markdown_names_every_cell_with_the_papers_figure_and_the_ratio() {
        let paper = PaperRow {
            t_tree_ms: 1000.0,
            r512_ms: 2000.0,
            rt512_ms: 20.0,
            r2048_ms: 3000.0,
            rt2048_ms: 30.0,
        };
        let row = Row {
            model: "M".into(),
            high_tris: 10,
            low_tris: 2,
            backend: "cpu".into(),
            tree: "octree".into(),
            t_tree_ms: Some(5.0),
            r512_ms: Some(400.0),
            rt512_ms: Some(10.0),
            r2048_ms: None,
            rt2048_ms: Some(60.0),
            rebake_d_ms: Some(7.0),
            rebake_cull_ms: None,
            peak_rss_mib: [("rt512".to_string(), 12.0)].into_iter().collect(),
            paper,
        };
        let md = markdown(&[row], &[], "- Machine: test\n");
        assert!(md.contains("| M | 10 | 2 | cpu | octree | 5.00 (1000, 200.0x) | 400 (2000, 5.0x) | 10.0 (20.0, 2.0x) | - (3000) | 60.0 (30.0, 0.5x) | 7.00 | - | 12 MiB |"), "{md}");
        assert!(md.contains("T tree >= 100x: met (200.0x)"));
        assert!(md.contains("RT 2048 below: MISSED (0.5x)"));
    }
}
