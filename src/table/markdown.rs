//! The table for a person to read (`table1.md`, `table1.json`), and the
//! provenance lines every generated report carries.

use super::{Model, Row, GPU_BRUTE_FORCE_PAIRS};
use crate::error::Result;

/// `ours (paper, ratio)` for one cell; the ratio says how many times faster
/// this machine is.
fn cell_text(ours: Option<f64>, paper: f64) -> String {
    match (ours, paper.is_nan()) {
        // A pair of the user's: no figure of the paper's to set beside.
        (Some(v), true) => fmt_ms(v),
        (None, true) => "-".into(),
        (Some(v), false) => format!("{} ({}, {:.1}x)", fmt_ms(v), fmt_ms(paper), paper / v),
        (None, false) => format!("- ({})", fmt_ms(paper)),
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
         tree; bakes include the low set-up a first bake at a size needs, and CPU bakes write \
         into the map buffers of the bake before (`Baker::recycle`, as a session re-baking a \
         pair does). The re-bake columns keep the set-up and the tree at 2048 and change `D` \
         (halved) or turn back-face culling on. Peak RSS: the process's largest peak resident \
         set over the row's bake cells, the loaded meshes and trees included. `-`: not measured (see the notes).\n\n",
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
    for r in rows
        .iter()
        .filter(|r| r.backend == "cpu" && !r.paper.t_tree_ms.is_nan())
    {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::PaperRow;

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
