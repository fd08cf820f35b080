//! The `dispbake` command line: parse, call the library, print.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use dispbake::backend::gpu::{Gpu, GpuMode, GpuPairs};
use dispbake::map::{self, write_atomic};
use dispbake::report::{GpuReport, Report, SkipReport, Timings};
use dispbake::{backend, compare as cmp};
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
    /// Bake with two or more backends and measure how far they differ,
    /// against the bounds of SPEC 9. Exits with status 2 when a pair is out
    /// of bounds. Without --high and --low, compares on the Sphere sample.
    Compare(CompareArgs),
    /// Rebuild a detailed mesh from a low mesh and its displacement map:
    /// each low triangle tessellated to texel density, each vertex moved
    /// along the face normal by the bilinearly sampled map. With --high,
    /// also measure it against the detailed mesh (SPEC 10).
    Reconstruct(ReconstructArgs),
    /// Reproduce the paper's Table 1 (SPEC 11) on this machine: tree build
    /// and bakes with and without the tree at 512 and 2048, for the Sphere,
    /// the Sword (a generated stand-in) and the bunny, on the CPU with the
    /// octree, the BVH and no tree, and on the GPU; writes table1.md and
    /// table1.json.
    Table(TableArgs),
}

#[derive(Args)]
struct TableArgs {
    /// Output folder.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Where the bunny's files are [default: $DISPBAKE_MESHES, else
    /// ../shared/meshes].
    #[arg(long)]
    meshes: Option<PathBuf>,
    /// Timed runs per cell, after a warm-up (cells slower than 10 s are
    /// one run).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// A smoke test: one timed run per cell, no GPU bakes without the tree.
    #[arg(long)]
    quick: bool,
    /// Leave out the GPU rows.
    #[arg(long)]
    no_gpu: bool,
    /// Also measure how the cost grows: bake time against map size (256 to
    /// 8192, on the bunny) and against the Sphere family's high triangle
    /// count (2^14 to 2^22), with and without the tree, as log-log plots
    /// (scaling-*.png, .svg) and scaling.md.
    #[arg(long)]
    scaling: bool,
    /// With --scaling, only the scaling runs.
    #[arg(long, requires = "scaling")]
    only_scaling: bool,
}

#[derive(Args)]
struct ReconstructArgs {
    /// The simplified mesh the map was baked onto, with UVs.
    #[arg(long)]
    low: PathBuf,
    /// The displacement map (OpenEXR, world units, as `bake` writes it).
    #[arg(long)]
    map: PathBuf,
    /// The reconstructed mesh to write (Wavefront OBJ).
    #[arg(long)]
    out: PathBuf,
    /// The detailed mesh: print the RMS and largest distance between it and
    /// the reconstruction, both ways, as fractions of its bounding-box
    /// diagonal.
    #[arg(long)]
    high: Option<PathBuf>,
    /// Where to write those figures as JSON [default: next to --out, with
    /// the extension .quality.json].
    #[arg(long, requires = "high")]
    json: Option<PathBuf>,
}

#[derive(Args)]
struct CompareArgs {
    /// The detailed mesh.
    #[arg(long, requires = "low")]
    high: Option<PathBuf>,
    /// The simplified mesh, with UVs.
    #[arg(long, requires = "high")]
    low: Option<PathBuf>,
    /// Map size in texels.
    #[arg(long, default_value_t = 256)]
    size: u32,
    /// D [default: 2% of the high mesh's bounding-box diagonal].
    #[arg(long = "max-dist", value_name = "D", allow_negative_numbers = true)]
    max_dist: Option<f64>,
    /// Ignore high triangles facing away from the low triangle.
    #[arg(long)]
    cull_backfaces: bool,
    /// Backends, comma-separated: cpu, cpu-notree, gpu, gpu-exact,
    /// gpu-notree, gpu-exact-notree, ray (the ray-cast oracle).
    #[arg(long, value_delimiter = ',', default_value = "cpu,gpu")]
    backends: Vec<BackendName>,
    /// Output folder for compare.json and the difference pictures.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

/// A backend as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum BackendName {
    Cpu,
    CpuNotree,
    Gpu,
    GpuExact,
    GpuNotree,
    GpuExactNotree,
    Ray,
}

impl BackendName {
    fn label(self) -> &'static str {
        match self {
            BackendName::Cpu => "cpu",
            BackendName::CpuNotree => "cpu-notree",
            BackendName::Gpu => "gpu",
            BackendName::GpuExact => "gpu-exact",
            BackendName::GpuNotree => "gpu-notree",
            BackendName::GpuExactNotree => "gpu-exact-notree",
            BackendName::Ray => "ray",
        }
    }

    /// The GPU mode, if a GPU backend.
    fn gpu_mode(self) -> Option<GpuMode> {
        match self {
            BackendName::Gpu | BackendName::GpuNotree => Some(GpuMode::Portable),
            BackendName::GpuExact | BackendName::GpuExactNotree => Some(GpuMode::Exact),
            _ => None,
        }
    }

    fn uses_tree(self) -> bool {
        matches!(
            self,
            BackendName::Cpu | BackendName::Gpu | BackendName::GpuExact
        )
    }

    /// Backends of one family compute the same bits.
    fn exact_family(self) -> bool {
        self.gpu_mode() != Some(GpuMode::Portable)
    }

    /// The bounds of SPEC 9 between two backends.
    fn bounds(self, other: BackendName) -> cmp::Bounds {
        if self == BackendName::Ray || other == BackendName::Ray {
            if self == other {
                cmp::Bounds::EXACT
            } else {
                cmp::Bounds::RAY
            }
        } else if self.exact_family() == other.exact_family() {
            cmp::Bounds::EXACT
        } else {
            cmp::Bounds::PORTABLE
        }
    }
}

/// What one backend produced.
struct Baked {
    map: dispbake::TexelMap,
    counts: dispbake::TexelCounts,
    low_skips: dispbake::LowSkips,
    bake_ms: f64,
    setup_ms: f64,
    gpu: Option<GpuReport>,
}

/// Runs one backend on a baker.
fn run_backend(
    name: BackendName,
    baker: &Baker,
    params: &BakeParams,
    gpu: &mut Option<Gpu>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Baked, Error> {
    if name == BackendName::Ray {
        params.validate()?;
        let start = Instant::now();
        let setup = baker.low_setup(params.width, params.height);
        let setup_ms = ms(start);
        let start = Instant::now();
        let oracle = backend::ray::RayOracle::build(&baker.pair().high);
        let bvh_ms = ms(start);
        let start = Instant::now();
        let (map, rays) = oracle.bake(
            &baker.pair().high,
            &setup,
            params.max_dist,
            params.cull_backfaces,
        );
        let cast_ms = ms(start);
        eprintln!(
            "ray: BVH {bvh_ms:.1} ms, {rays} rays in {cast_ms:.1} ms ({:.1} million rays/s)",
            rays as f64 / cast_ms.max(1e-9) / 1e3
        );
        let mut counts = map.counts();
        counts.overlap = setup.overlap;
        return Ok(Baked {
            map,
            counts,
            low_skips: setup.skips(),
            bake_ms: setup_ms + cast_ms,
            setup_ms,
            gpu: None,
        });
    }
    let Some(mode) = name.gpu_mode() else {
        let mut p = params.clone();
        p.use_tree = name.uses_tree();
        let b = baker.bake_with_progress(&p, progress)?;
        return Ok(Baked {
            map: b.map,
            counts: b.counts,
            low_skips: b.low_skips,
            bake_ms: b.timings.setup_ms + b.timings.raster_ms,
            setup_ms: b.timings.setup_ms,
            gpu: None,
        });
    };
    params.validate()?;
    if gpu.is_none() {
        *gpu = Some(Gpu::acquire()?);
    }
    let device = gpu.as_ref().expect("acquired above");
    let start = Instant::now();
    let setup = baker.low_setup(params.width, params.height);
    let setup_ms = ms(start);
    let pairs = match (baker.tree(), name.uses_tree()) {
        (Some(t), true) => GpuPairs::from(t),
        _ => GpuPairs::All,
    };
    let start = Instant::now();
    let g = backend::gpu::bake(
        device,
        mode,
        &baker.pair().high,
        &setup,
        pairs,
        params.max_dist,
        params.cull_backfaces,
    )?;
    let bake_ms = ms(start) + setup_ms;
    let mut counts = g.map.counts();
    counts.overlap = g.overlap;
    Ok(Baked {
        map: g.map,
        counts,
        low_skips: setup.skips(),
        bake_ms,
        setup_ms,
        gpu: Some(GpuReport {
            adapter: device.describe(),
            mode: name.label().to_string(),
            timings_ms: g.timings,
        }),
    })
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
    /// The culling tree: octree (the paper's) or bvh; the map is the same
    /// bit for bit.
    #[arg(long, default_value = "octree", value_parser = ["octree", "bvh"], conflicts_with = "no_tree")]
    tree: String,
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
    /// Refuse maps whose texels need more memory than this many GiB
    /// [default: the memory the system has available].
    #[arg(long, value_name = "GIB")]
    max_memory: Option<f64>,
    /// cpu (the reference), gpu (32-bit floats, any adapter) or gpu-exact
    /// (64-bit shader floats, bit for bit with cpu).
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "gpu", "gpu-exact"])]
    backend: String,
    /// Also write owner.exr, winner.exr (u32, 4294967295 for none) and
    /// hit.png (black: empty, grey: miss, white: hit).
    #[arg(long)]
    maps: bool,
    /// Also measure the map (SPEC 10): reconstruct the high mesh from the
    /// low mesh and the padded map and report the distances both ways, and
    /// the coverage loss, with a picture of it (coverage.png).
    #[arg(long)]
    quality: bool,
    /// Output folder; created if missing.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bake(args) => bake(&args).map(|()| true),
        Command::Compare(args) => compare(&args),
        Command::Reconstruct(args) => reconstruct(&args).map(|()| true),
        Command::Table(args) => table(&args).map(|()| true),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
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
    let limit = args
        .max_memory
        .map_or_else(dispbake::available_memory, |gib| {
            (gib * (1u64 << 30) as f64) as u64
        });
    params.check_memory(limit)?;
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

    let kind = match (args.no_tree, args.tree.as_str()) {
        (true, _) => TreeKind::None,
        (false, "bvh") => TreeKind::Bvh,
        _ => TreeKind::Octree,
    };
    let low_count = pair.low.len() as u64;
    let baker = Baker::new(pair, kind);
    let bar = indicatif::ProgressBar::new(low_count);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} low triangles {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let name = match (args.backend.as_str(), args.no_tree) {
        ("gpu", false) => BackendName::Gpu,
        ("gpu", true) => BackendName::GpuNotree,
        ("gpu-exact", false) => BackendName::GpuExact,
        ("gpu-exact", true) => BackendName::GpuExactNotree,
        (_, false) => BackendName::Cpu,
        (_, true) => BackendName::CpuNotree,
    };
    let mut gpu = None;
    let baked = run_backend(name, &baker, &params, &mut gpu, &|n| bar.set_position(n))?;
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
    let quality = if args.quality {
        let start = Instant::now();
        let pair = baker.pair();
        let image = dispbake::quality::DisplacementImage {
            width,
            height,
            data: padded.clone(),
        };
        let recon = dispbake::quality::reconstruct(&pair.low, &image);
        let reconstruction = dispbake::quality::quality(&recon, &pair.high)?;
        let coverage = dispbake::quality::coverage(&pair.high, &pair.low, max_dist, 512);
        let (v, picture) = (coverage.view, coverage.picture.clone());
        files.push((
            "coverage.png",
            enc(map::encode_png_rgb(3 * v, v, &picture), "coverage.png")?,
        ));
        eprintln!(
            "quality: reconstruction RMS {:.3e}, max {:.3e} of the diagonal; coverage loss {:.4}% of the high surface",
            reconstruction.rms,
            reconstruction.max,
            100.0 * coverage.lost_fraction
        );
        Some(dispbake::report::QualityReport {
            reconstruction,
            coverage,
            ms: ms(start),
        })
    } else {
        None
    };
    for (name, bytes) in &files {
        write_atomic(&args.out.join(name), bytes)?;
    }
    let output_ms = ms(start);

    let c = baked.counts;
    let report = Report {
        generator: format!("dispbake {}", env!("CARGO_PKG_VERSION")),
        high: high_name,
        low: low_name,
        backend: name.label().into(),
        max_dist,
        max_dist_source: source,
        width,
        height,
        cull_backfaces: params.cull_backfaces,
        tree: if params.use_tree {
            args.tree.clone()
        } else {
            "none".into()
        },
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
            bake: baked.bake_ms,
            setup: baked.setup_ms,
            raster: baked.bake_ms - baked.setup_ms,
            output: output_ms,
        },
        gpu: baked.gpu,
        quality,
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

fn reconstruct(args: &ReconstructArgs) -> Result<(), Error> {
    use dispbake::quality;
    let low = dispbake::Mesh::load(&args.low)?;
    low.validate()?;
    let Some(uvs) = &low.uvs else {
        return Err(Error::InvalidInput {
            path: args.low.clone(),
            message: "the low mesh has no UVs (texture coordinates)".into(),
        });
    };
    let tris: Vec<dispbake::input::LowTri> = low
        .triangles
        .iter()
        .map(|t| dispbake::input::LowTri {
            p: t.map(|i| low.positions[i as usize]),
            uv: t.map(|i| uvs[i as usize]),
        })
        .collect();
    let image = quality::DisplacementImage::read_exr(&args.map)?;
    let start = Instant::now();
    let recon = quality::reconstruct(&tris, &image);
    eprintln!(
        "reconstruction: {} vertices, {} triangles from {}x{} texels in {:.0} ms",
        recon.positions.len(),
        recon.triangles.len(),
        image.width,
        image.height,
        ms(start)
    );
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        prepare_out_dir(parent)?;
    }
    write_atomic(&args.out, &quality::to_obj(&recon))?;
    if let Some(high) = &args.high {
        let high = dispbake::input::HighMesh::new(&dispbake::Mesh::load(high)?)?;
        let q = quality::quality(&recon, &high)?;
        println!(
            "reconstruction to high: RMS {:.4e}, max {:.4e}; high to reconstruction: RMS {:.4e}, max {:.4e} (fractions of the diagonal {:.6})",
            q.to_high.rms, q.to_high.max, q.to_reconstruction.rms, q.to_reconstruction.max, q.diagonal
        );
        let json_path = args
            .json
            .clone()
            .unwrap_or_else(|| args.out.with_extension("quality.json"));
        let json = serde_json::to_string_pretty(&q).map_err(|e| Error::Output {
            path: json_path.clone(),
            message: e.to_string(),
        })?;
        write_atomic(&json_path, json.as_bytes())?;
    }
    println!("-> {}", args.out.display());
    Ok(())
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

/// The CPU's model name and the memory, as Linux reports them.
fn machine() -> String {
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
    let mem = dispbake::proc_kib("/proc/meminfo", "MemTotal:").map_or("? GiB".into(), |kb| {
        format!("{:.0} GiB", kb as f64 / 1048576.0)
    });
    format!("{cores} cores of an `{cpu}`, {mem}")
}

fn table(args: &TableArgs) -> Result<(), Error> {
    use dispbake::table;
    prepare_out_dir(&args.out)?;
    let meshes = args
        .meshes
        .clone()
        .or_else(|| std::env::var_os("DISPBAKE_MESHES").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("../shared/meshes"));
    let gpu = if args.no_gpu {
        None
    } else {
        Some(Gpu::acquire().map_err(|e| match e {
            Error::Gpu(m) => Error::Gpu(format!("{m} (or pass --no-gpu)")),
            e => e,
        })?)
    };
    let models = table::models(&meshes)?;
    if args.scaling {
        scaling(args, &models)?;
        if args.only_scaling {
            return Ok(());
        }
    }
    let opts = table::Options {
        repeats: if args.quick { 1 } else { args.repeats },
        gpu: gpu.as_ref(),
        gpu_brute_force: !args.quick,
    };
    let mut rows = Vec::new();
    for m in &models {
        rows.extend(table::measure(m, &opts, &|line| eprintln!("{line}"))?);
    }
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let command = std::iter::once("dispbake".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let gpu_name = gpu
        .as_ref()
        .map_or("none (--no-gpu)".to_string(), |g| g.describe());
    let header = format!(
        "- Machine: {}
- GPU adapter: {gpu_name}
- Date: {}
- Command: `{command}`{}
- Cells: median of {} runs after a warm-up; a cell whose warm-up takes over 10 s is that one run. GPU bakes without the tree are left out above {} pairs (the Sphere's 4.3 billion take minutes on a software rasterizer){}.
",
        machine(),
        civil_date(secs),
        if args.quick { " (quick: a smoke test, not figures to quote)" } else { "" },
        opts.repeats,
        table::GPU_BRUTE_FORCE_PAIRS,
        if args.quick { " and, in the quick mode, everywhere" } else { "" },
    );
    let md = table::markdown(&rows, &models, &header);
    let json = serde_json::json!({
        "machine": machine(),
        "gpu": gpu_name,
        "date": civil_date(secs),
        "command": command,
        "quick": args.quick,
        "rows": rows,
    });
    write_atomic(&args.out.join("table1.md"), md.as_bytes())?;
    let json = serde_json::to_string_pretty(&json).map_err(|e| Error::Output {
        path: args.out.join("table1.json"),
        message: e.to_string(),
    })?;
    write_atomic(&args.out.join("table1.json"), json.as_bytes())?;
    println!("{md}");
    println!("-> {}", args.out.join("table1.md").display());
    Ok(())
}

fn scaling(args: &TableArgs, models: &[dispbake::table::Model]) -> Result<(), Error> {
    use dispbake::table;
    let log = |line: &str| eprintln!("{line}");
    let repeats = if args.quick { 1 } else { 3 };
    let (sizes, max_brute, ks, max_brute_k): (&[u32], u32, &[u32], u32) = if args.quick {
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
    let by_size = table::scaling_by_size(bunny, sizes, max_brute, repeats, &log);
    let size = 1024;
    let by_high = table::scaling_by_high(ks, size, max_brute_k, repeats, &log)?;
    table::plot(
        &by_size,
        "Bunny (138902 / 1698): bake time against map side",
        "map side (texels)",
        &args.out.join("scaling-size.svg"),
        &args.out.join("scaling-size.png"),
    )?;
    table::plot(
        &by_high,
        &format!("Sphere family at {size}x{size}: time against high triangles"),
        "high triangles",
        &args.out.join("scaling-high.svg"),
        &args.out.join("scaling-high.png"),
    )?;
    let text = table::scaling_text(&by_size, &by_high);
    let mut md = format!(
        "# How the cost grows\n\n- Machine: {}\n- Command: `dispbake {}`\n- Each point: median of {repeats} runs after a warm-up (points over 10 s: one run). Brute force (no tree) up to {max_brute} texels a side and 2^{max_brute_k} high triangles; beyond, minutes per point.\n\n![by map side](scaling-size.png)\n\n![by high triangles](scaling-high.png)\n\n{text}\n",
        machine(),
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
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
    write_atomic(&args.out.join("scaling.md"), md.as_bytes())?;
    let json = serde_json::json!({ "by_size": by_size, "by_high": by_high });
    write_atomic(
        &args.out.join("scaling.json"),
        serde_json::to_string_pretty(&json)
            .map_err(|e| Error::Output {
                path: args.out.join("scaling.json"),
                message: e.to_string(),
            })?
            .as_bytes(),
    )?;
    println!("{text}");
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

fn compare(args: &CompareArgs) -> Result<bool, Error> {
    let mut names = args.backends.clone();
    names.dedup();
    if names.len() < 2 {
        return Err(Error::InvalidParams(
            "compare needs at least two different backends".into(),
        ));
    }
    let mut params = BakeParams::new(args.size, args.size, args.max_dist.unwrap_or(1.0));
    params.validate()?;
    prepare_out_dir(&args.out)?;
    let (pair, high_name, low_name) = load_pair(args.high.as_deref(), args.low.as_deref())?;
    params.max_dist = args.max_dist.unwrap_or_else(|| pair.default_max_dist());
    params.cull_backfaces = args.cull_backfaces;
    eprintln!(
        "high: {high_name}, low: {low_name}, D = {}, map {}x{}",
        params.max_dist, args.size, args.size
    );
    let baker = Baker::new(pair, TreeKind::Octree);
    let mut gpu = None;
    let mut baked = Vec::new();
    for &name in &names {
        let b = run_backend(name, &baker, &params, &mut gpu, &|_| {})?;
        eprintln!(
            "{:>17}: {} hit of {} owned, {:.1} ms",
            name.label(),
            b.counts.hit,
            b.counts.owned,
            b.bake_ms
        );
        baked.push((name, b));
    }
    let setup = baker.low_setup(args.size, args.size);
    let mut all_within = true;
    let mut pairs_json = Vec::new();
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    for i in 0..baked.len() {
        for j in i + 1..baked.len() {
            let (na, a) = (&baked[i].0, &baked[i].1);
            let (nb, b) = (&baked[j].0, &baked[j].1);
            let bounds = na.bounds(*nb);
            let c = cmp::compare(&a.map, &b.map, baker.pair(), &setup, bounds);
            all_within &= c.within_bounds;
            let plain = if bounds.snap_allowance {
                format!(
                    ", {}/{} within {} D alone",
                    c.disp_within_plain, c.winner_agree, bounds.disp_tol
                )
            } else {
                String::new()
            };
            println!(
                "{} vs {}: owner {}/{}, winner {}/{}, hit/miss {}/{}, |d| max {:.3e} D, p99.9 {:.3e} D{plain}: {}",
                na.label(),
                nb.label(),
                c.owner_agree,
                c.owned,
                c.winner_agree,
                c.hit_both,
                c.hit_agree,
                c.owned,
                c.max_diff / params.max_dist,
                c.p999_diff / params.max_dist,
                if c.within_bounds {
                    "within bounds".to_string()
                } else {
                    format!("OUT OF BOUNDS ({})", c.failures.join("; "))
                }
            );
            let picture = format!("diff-{}-{}.png", na.label(), nb.label());
            let png = map::encode_png_rgb(args.size, args.size, &c.picture).map_err(|message| {
                Error::Output {
                    path: args.out.join(&picture),
                    message,
                }
            })?;
            files.push((picture.clone(), png));
            pairs_json.push(serde_json::json!({
                "a": na.label(),
                "b": nb.label(),
                "comparison": c,
                "picture": picture,
            }));
        }
    }
    let backends: Vec<_> = baked
        .iter()
        .map(|(n, b)| {
            serde_json::json!({
                "backend": n.label(),
                "texels": dispbake::report::TexelReport::from(b.counts),
                "bake_ms": b.bake_ms,
                "gpu": b.gpu,
            })
        })
        .collect();
    let json = serde_json::json!({
        "generator": format!("dispbake {}", env!("CARGO_PKG_VERSION")),
        "high": high_name,
        "low": low_name,
        "max_dist": params.max_dist,
        "width": args.size,
        "height": args.size,
        "cull_backfaces": params.cull_backfaces,
        "backends": backends,
        "pairs": pairs_json,
        "within_bounds": all_within,
        "legend": "grey: agree; red: owner differs; yellow: winner differs; blue: hit vs miss; magenta: displacement beyond the tolerance; orange: beyond 1e-4 D but within the snapping allowance (CPU vs ray)",
    });
    for (name, bytes) in &files {
        write_atomic(&args.out.join(name), bytes)?;
    }
    let text = serde_json::to_string_pretty(&json).map_err(|e| Error::Output {
        path: args.out.join("compare.json"),
        message: e.to_string(),
    })?;
    write_atomic(&args.out.join("compare.json"), text.as_bytes())?;
    Ok(all_within)
}
