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

use crate::backend::cpu::{self, Candidates};
use crate::backend::gpu::{self, Gpu, GpuMode, GpuPairs};
use crate::cull::{Bvh, Octree};
use crate::error::Result;
use crate::{samples, LowSetup, Mesh, Pair};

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
    pub pair: Pair,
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
    pub gpu: Option<&'a Gpu>,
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
            pair: sphere,
            note: "built-in latitude-longitude pair (samples::sphere_pair)".into(),
            paper: row(118724.9, 131838.6, 126.3, 170696.3, 139.3),
        },
        Model {
            name: "Sword",
            pair: sword,
            note: "generated stand-in (samples::sword_pair): the paper's model is not public"
                .into(),
            paper: row(3531.8, 4076.8, 24.9, 4738.4, 27.8),
        },
        Model {
            name: "Bunny",
            pair: bunny,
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

/// Measures every row of one model, reporting progress through `log`.
#[allow(clippy::too_many_lines)]
pub fn measure(model: &Model, opts: &Options<'_>, log: &dyn Fn(&str)) -> Result<Vec<Row>> {
    let pair = &model.pair;
    let high = &pair.high;
    let d = pair.default_max_dist();
    let r = opts.repeats;
    let new_row = |backend: &str, tree: &str| Row {
        model: model.name.into(),
        high_tris: high.input_triangles,
        low_tris: pair.low.len(),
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
    };
    let cpu_bake = |size: u32, candidates: Candidates<'_>| {
        let setup = LowSetup::new(&pair.low, size, size);
        std::hint::black_box(cpu::bake(high, &setup, candidates, d, false, &|_| {}));
    };
    let (t_octree, _) = cell(r, || {
        std::hint::black_box(Octree::build(high));
    });
    let octree = Octree::build(high);
    let (t_bvh, _) = cell(r, || {
        std::hint::black_box(Bvh::build(high));
    });
    let bvh = Bvh::build(high);
    log(&format!(
        "{}: octree {t_octree:.1} ms, BVH {t_bvh:.1} ms",
        model.name
    ));

    // The CPU without a tree: one set of R cells for every CPU row.
    let mut none = new_row("cpu", "none");
    for (size, slot, name) in [(512u32, 0, "r512"), (2048, 1, "r2048")] {
        let (ms, mib) = cell(r, || cpu_bake(size, Candidates::All));
        if slot == 0 {
            none.r512_ms = Some(ms);
        } else {
            none.r2048_ms = Some(ms);
        }
        none.peak_rss_mib.insert(name.into(), mib);
        log(&format!("{} cpu {name}: {ms:.1} ms", model.name));
    }
    let mut rows = Vec::new();
    for (tree, t) in [("octree", t_octree), ("bvh", t_bvh)] {
        let mut row = new_row("cpu", tree);
        row.t_tree_ms = Some(t);
        row.r512_ms = none.r512_ms;
        row.r2048_ms = none.r2048_ms;
        for (size, name) in [(512u32, "rt512"), (2048, "rt2048")] {
            let candidates = || match tree {
                "octree" => Candidates::Octree(&octree),
                _ => Candidates::Bvh(&bvh),
            };
            let (ms, mib) = cell(r, || cpu_bake(size, candidates()));
            if size == 512 {
                row.rt512_ms = Some(ms);
            } else {
                row.rt2048_ms = Some(ms);
            }
            row.peak_rss_mib.insert(name.into(), mib);
            log(&format!("{} cpu {tree} {name}: {ms:.2} ms", model.name));
        }
        // Re-bakes: the set-up at 2048 and the tree kept.
        let setup = LowSetup::new(&pair.low, 2048, 2048);
        let candidates = || match tree {
            "octree" => Candidates::Octree(&octree),
            _ => Candidates::Bvh(&bvh),
        };
        row.rebake_d_ms = Some(
            cell(r, || {
                std::hint::black_box(cpu::bake(
                    high,
                    &setup,
                    candidates(),
                    0.5 * d,
                    false,
                    &|_| {},
                ));
            })
            .0,
        );
        row.rebake_cull_ms = Some(
            cell(r, || {
                std::hint::black_box(cpu::bake(high, &setup, candidates(), d, true, &|_| {}));
            })
            .0,
        );
        rows.push(row);
    }
    rows.push(none);

    if let Some(g) = opts.gpu {
        let mut row = new_row("gpu", "octree");
        row.t_tree_ms = Some(t_octree);
        let pairs = high.tris.len() as u64 * pair.low.len() as u64;
        for size in [512u32, 2048] {
            let bake = |p: GpuPairs<'_>| -> Result<()> {
                let setup = LowSetup::new(&pair.low, size, size);
                std::hint::black_box(gpu::bake(g, GpuMode::Portable, high, &setup, p, d, false)?);
                Ok(())
            };
            let mut err = None;
            let (ms, mib) = cell(r, || {
                if let Err(e) = bake(GpuPairs::Tree(&octree)) {
                    err = Some(e);
                }
            });
            if let Some(e) = err {
                return Err(e);
            }
            let name = if size == 512 { "rt512" } else { "rt2048" };
            row.peak_rss_mib.insert(name.into(), mib);
            if size == 512 {
                row.rt512_ms = Some(ms);
            } else {
                row.rt2048_ms = Some(ms);
            }
            log(&format!("{} gpu {name}: {ms:.1} ms", model.name));
            if opts.gpu_brute_force && pairs <= GPU_BRUTE_FORCE_PAIRS {
                let mut err = None;
                let (ms, mib) = cell(r, || {
                    if let Err(e) = bake(GpuPairs::All) {
                        err = Some(e);
                    }
                });
                if let Some(e) = err {
                    return Err(e);
                }
                let name = if size == 512 { "r512" } else { "r2048" };
                row.peak_rss_mib.insert(name.into(), mib);
                if size == 512 {
                    row.r512_ms = Some(ms);
                } else {
                    row.r2048_ms = Some(ms);
                }
                log(&format!("{} gpu {name}: {ms:.1} ms", model.name));
            }
        }
        rows.push(row);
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
    pair: &Pair,
    sizes: &[u32],
    max_brute: u32,
    repeats: usize,
    log: &dyn Fn(&str),
) -> Vec<Series> {
    let d = pair.default_max_dist();
    let tree = Octree::build(&pair.high);
    let mut with = Vec::new();
    let mut without = Vec::new();
    for &size in sizes {
        let bake = |c: Candidates<'_>| {
            let setup = LowSetup::new(&pair.low, size, size);
            std::hint::black_box(cpu::bake(&pair.high, &setup, c, d, false, &|_| {}));
        };
        let (ms, _) = cell(repeats, || bake(Candidates::Octree(&tree)));
        log(&format!("size {size}: octree {ms:.1} ms"));
        with.push((size as f64, ms));
        if size <= max_brute {
            let (ms, _) = cell(repeats, || bake(Candidates::All));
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
        let pair = Pair::new(&h, &l)?;
        let n = h.triangles.len() as f64;
        let d = pair.default_max_dist();
        let (t, _) = cell(repeats, || {
            std::hint::black_box(Octree::build(&pair.high));
        });
        build.push((n, t));
        let tree = Octree::build(&pair.high);
        let bake = |c: Candidates<'_>| {
            let setup = LowSetup::new(&pair.low, size, size);
            std::hint::black_box(cpu::bake(&pair.high, &setup, c, d, false, &|_| {}));
        };
        let (ms, _) = cell(repeats, || bake(Candidates::Octree(&tree)));
        log(&format!(
            "2^{k} high: tree {t:.1} ms, octree bake {ms:.1} ms"
        ));
        with.push((n, ms));
        if k <= max_brute_k {
            let (ms, _) = cell(repeats, || bake(Candidates::All));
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
    crate::map::write_atomic(svg, svg_text.as_bytes())?;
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
    let bytes = crate::map::encode_png_rgb(w, h, &rgb).map_err(|e| fail(png, &e))?;
    crate::map::write_atomic(png, &bytes)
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
