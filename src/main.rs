//! The `dispbake` command line: parse, call the library, print.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use dispbake::map::{self, write_atomic};
use dispbake::report::{Report, SkipReport, Timings};
use dispbake::{samples, BakeParams, Baker, Error, Pair, TreeKind, NONE};

/// Bakes displacement maps from a detailed mesh onto a simplified mesh with
/// UVs, by projecting the detailed mesh along each low triangle's normal
/// (Tisevich and Ignatenko, 2005).
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bake a displacement map. Without --high and --low, bakes the built-in
    /// Sphere sample (262144 high, 16384 low triangles).
    Bake(BakeArgs),
}

#[derive(Args)]
struct BakeArgs {
    /// The detailed mesh (.obj, .gltf, .glb, .ply).
    #[arg(long, requires = "low")]
    high: Option<PathBuf>,
    /// The simplified mesh, with UVs (.obj, .gltf, .glb, .ply).
    #[arg(long, requires = "high")]
    low: Option<PathBuf>,
    /// Map size in texels (width and height).
    #[arg(long, default_value_t = 1024)]
    size: u32,
    /// Map width, overriding --size.
    #[arg(long)]
    width: Option<u32>,
    /// Map height, overriding --size.
    #[arg(long)]
    height: Option<u32>,
    /// D: the largest displacement looked for, in world units [default: 2%
    /// of the high mesh's bounding-box diagonal].
    #[arg(long = "max-dist", value_name = "D", allow_negative_numbers = true)]
    max_dist: Option<f64>,
    /// Ignore high triangles facing away from the low triangle.
    #[arg(long)]
    cull_backfaces: bool,
    /// Bake brute force over every high triangle, without the culling tree
    /// (same result, much slower).
    #[arg(long)]
    no_tree: bool,
    /// Rings of texels to fill around the islands (0 turns padding off).
    #[arg(long, default_value_t = 16)]
    padding: u32,
    /// Worker threads [default: one per core].
    #[arg(long)]
    threads: Option<usize>,
    /// Also write owner.exr, winner.exr (u32, 4294967295 for none) and
    /// hit.png (black: empty, grey: miss, white: hit).
    #[arg(long)]
    maps: bool,
    /// Output folder; created if missing.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bake(args) => bake(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

fn load_pair(high: Option<&Path>, low: Option<&Path>) -> Result<(Pair, String, String), Error> {
    match (high, low) {
        (Some(h), Some(l)) => Ok((
            Pair::load(h, l)?,
            h.display().to_string(),
            l.display().to_string(),
        )),
        _ => {
            let (h, l) = samples::sphere_pair();
            let names = (
                h.source.display().to_string(),
                l.source.display().to_string(),
            );
            Ok((Pair::new(&h, &l)?, names.0, names.1))
        }
    }
}

fn bake(args: &BakeArgs) -> Result<(), Error> {
    let width = args.width.unwrap_or(args.size);
    let height = args.height.unwrap_or(args.size);
    // Check what can be checked before loading anything.
    let mut params = BakeParams::new(width, height, args.max_dist.unwrap_or(1.0));
    params.threads = args.threads;
    params.validate()?;
    prepare_out_dir(&args.out)?;

    let start = Instant::now();
    let (pair, high_name, low_name) = load_pair(args.high.as_deref(), args.low.as_deref())?;
    let load_ms = ms(start);
    let (max_dist, source) = match args.max_dist {
        Some(d) => (d, "given".to_string()),
        None => (
            pair.default_max_dist(),
            format!(
                "default: {}% of the high mesh's bounding-box diagonal",
                dispbake::input::DEFAULT_MAX_DIST_FRACTION * 100.0
            ),
        ),
    };
    params.max_dist = max_dist;
    params.cull_backfaces = args.cull_backfaces;
    params.use_tree = !args.no_tree;
    eprintln!(
        "high: {} ({} triangles, {} of zero area), low: {} ({} triangles)",
        high_name,
        pair.high.input_triangles,
        pair.high.skipped_degenerate,
        low_name,
        pair.low.len()
    );
    eprintln!("D = {max_dist} ({source}), map {width}x{height}");

    let kind = if args.no_tree {
        TreeKind::None
    } else {
        TreeKind::Octree
    };
    let low_count = pair.low.len() as u64;
    let baker = Baker::new(pair, kind);
    let bar = indicatif::ProgressBar::new(low_count);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} low triangles {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let baked = baker.bake_with_progress(&params, &|n| bar.set_position(n))?;
    bar.finish_and_clear();

    let start = Instant::now();
    let m = &baked.map;
    let padded = m.padded(args.padding);
    let png: Vec<u16> = padded
        .iter()
        .map(|&d| map::png16_value(d, max_dist))
        .collect();
    let enc = |r: Result<Vec<u8>, String>, name: &str| {
        r.map_err(|message| Error::Output {
            path: args.out.join(name),
            message,
        })
    };
    let mut files = vec![
        (
            "displacement.exr",
            enc(map::encode_exr(width, height, &padded), "displacement.exr")?,
        ),
        (
            "displacement.png",
            enc(map::encode_png16(width, height, &png), "displacement.png")?,
        ),
    ];
    if args.maps {
        files.push((
            "owner.exr",
            enc(
                map::encode_exr_u32(width, height, "owner", &m.owner),
                "owner.exr",
            )?,
        ));
        files.push((
            "winner.exr",
            enc(
                map::encode_exr_u32(width, height, "winner", &m.winner),
                "winner.exr",
            )?,
        ));
        let hit: Vec<u8> = (0..m.owner.len())
            .flat_map(|t| {
                let v = if m.winner[t] != NONE {
                    255
                } else if m.owner[t] != NONE {
                    128
                } else {
                    0
                };
                [v, v, v]
            })
            .collect();
        files.push((
            "hit.png",
            enc(map::encode_png_rgb(width, height, &hit), "hit.png")?,
        ));
    }
    for (name, bytes) in &files {
        write_atomic(&args.out.join(name), bytes)?;
    }
    let output_ms = ms(start);

    let c = baked.counts;
    let report = Report {
        generator: format!("dispbake {}", env!("CARGO_PKG_VERSION")),
        high: high_name,
        low: low_name,
        backend: "cpu".into(),
        max_dist,
        max_dist_source: source,
        width,
        height,
        cull_backfaces: params.cull_backfaces,
        tree: if params.use_tree { "octree" } else { "none" }.into(),
        tree_stats: baker.tree().filter(|_| params.use_tree).map(|t| t.stats()),
        threads: args.threads.unwrap_or_else(rayon::current_num_threads),
        high_triangles: baker.pair().high.input_triangles,
        low_triangles: baker.pair().low.len(),
        texels: c.into(),
        skipped_low_triangles: SkipReport {
            total: baked.low_skips.total(),
            by_reason: baked.low_skips,
        },
        skipped_high_triangles: baker.pair().high.skipped_degenerate,
        padding: args.padding,
        timings_ms: Timings {
            load: load_ms,
            tree: baker.tree_ms(),
            bake: baked.timings.setup_ms + baked.timings.raster_ms,
            setup: baked.timings.setup_ms,
            raster: baked.timings.raster_ms,
            output: output_ms,
        },
        outputs: files
            .iter()
            .map(|(n, _)| n.to_string())
            .chain(["report.json".to_string()])
            .collect(),
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::Output {
        path: args.out.join("report.json"),
        message: e.to_string(),
    })?;
    write_atomic(&args.out.join("report.json"), json.as_bytes())?;
    let pct = |n: u64| 100.0 * n as f64 / c.owned.max(1) as f64;
    println!(
        "{width}x{height}: {} owned texels, {} hit ({:.2}%), {} miss, {} overlap; tree {:.1} ms, bake {:.1} ms -> {}",
        c.owned,
        c.hit,
        pct(c.hit),
        c.miss,
        c.overlap,
        report.timings_ms.tree,
        report.timings_ms.bake,
        args.out.display()
    );
    Ok(())
}

fn prepare_out_dir(dir: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Output {
        path: dir.into(),
        message: e.to_string(),
    })?;
    // Fail before the bake, not after it, when the folder is not writable.
    let probe = map::temp_name(&dir.join("probe"));
    std::fs::write(&probe, b"").map_err(|e| Error::Output {
        path: dir.into(),
        message: format!("folder is not writable: {e}"),
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}
