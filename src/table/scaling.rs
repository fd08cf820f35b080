//! How the cost grows: bake time against map side and against the high
//! triangle count, with least-squares slopes (`dispbake table --scaling`).

use std::path::Path;
use std::sync::Arc;

use serde::Serialize;

use super::{cell, commit, first_bake, machine, plot, Model};
use crate::cull::{Tree, TreeKind};
use crate::error::Result;
use crate::{samples, Backend, Baker, Pair};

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
}
