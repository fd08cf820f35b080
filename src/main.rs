//! The `dispbake` command line: parse, call the library, print.
#![warn(clippy::too_many_lines)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::Parser;
use dispbake::{
    table, Backend, BackendSummary, BakeParams, Baker, Bounds, CompareReport, Error, OutputSet,
    Pair, PairReport, Report, RunInfo, TreeKind, PICTURE_LEGEND,
};

mod cli;

/// Large buffers on huge pages (see [`dispbake::HugePageAlloc`]).
#[global_allocator]
static ALLOC: dispbake::HugePageAlloc = dispbake::HugePageAlloc;

use cli::args::*;

fn main() -> ExitCode {
    keep_freed_memory();
    let command = Cli::parse().command;
    // Only `bake` can bake an empty map on purpose; it, `compare` and
    // `verify` can bake another UDIM tile.
    let can_bake_empty = matches!(command, Command::Bake(_));
    let takes_tile = matches!(
        command,
        Command::Bake(_) | Command::Compare(_) | Command::Verify(_)
    );
    let result = match command {
        Command::Bake(args) => bake(&args).map(|()| true),
        Command::Compare(args) => compare(&args),
        Command::Reconstruct(args) => reconstruct(&args).map(|()| true),
        Command::Table(args) => table(&args).map(|()| true),
        Command::Verify(args) => verify(&args),
        Command::Cases(args) => cases(&args).map(|()| true),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
        Err(e) => {
            // The error is the last line, whole (scripts read it so).
            let elsewhere = matches!(e, Error::EmptyBake { outside_map, .. } if outside_map > 0);
            let hint = match e {
                Error::EmptyBake { .. } if can_bake_empty && elsewhere => {
                    "; --tile N bakes another UDIM tile, --allow-empty the empty map on purpose"
                }
                Error::EmptyBake { .. } if can_bake_empty => {
                    "; --allow-empty bakes the empty map on purpose"
                }
                Error::EmptyBake { .. } if takes_tile && elsewhere => {
                    "; --tile N bakes another UDIM tile"
                }
                _ => "",
            };
            eprintln!("error: {e}{hint}");
            ExitCode::FAILURE
        }
    }
}

/// Lets the C allocator keep the memory a stage frees for the next stage
/// (blocks up to 32 MiB from its heap, none trimmed back), rather than
/// hand it back to the system and fault fresh, zeroed pages in again: on
/// the benchmark machine each fresh 4 KiB page costs microseconds, and
/// reading the bunny pair allocates and frees tens of megabytes
/// (`reports/bench-e2e.md`: load and tree 42 -> 32 ms). One heap for all
/// threads (the worker threads' own arenas would fault their own pages),
/// grown 64 MiB at a time, which [`dispbake::HugePageAlloc`] backs with
/// huge pages as it grows: the bunny's load 22.6 -> 18.0 ms and the whole
/// process 132 -> 125 ms (medians of 60 interleaved runs). Only how memory
/// is recycled changes; the peak stays the same.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets glibc's tuning parameters, here before any
    // thread is started.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

fn bake(args: &BakeArgs) -> Result<(), Error> {
    let mut params = bake_params(args)?;
    dispbake::prepare_folder(&args.out)?;

    let start = Instant::now();
    let (pair, high, low, max_dist, source) = cli::load_pair(&args.pair)?;
    let load_ms = ms(start);
    params.max_dist = max_dist;
    eprintln!(
        "high: {high} ({} triangles, {} of zero area), low: {low} ({} triangles)",
        pair.high.input_triangles,
        pair.high.skipped_degenerate,
        pair.low.len()
    );
    eprintln!(
        "D = {max_dist} ({source}), map {}x{}",
        params.width, params.height
    );
    let kind = match (args.no_tree, args.tree) {
        (true, _) => TreeKind::None,
        (false, TreeName::Bvh) => TreeKind::Bvh,
        (false, TreeName::Octree) => TreeKind::Octree,
    };
    let bar = cli::progress_bar(pair.low.len() as u64);
    let baker = Baker::new(pair, kind);
    let backend = match args.backend {
        BakeBackend::Cpu => Backend::Cpu,
        BakeBackend::Gpu => Backend::GPU,
        BakeBackend::GpuExact => Backend::GPU_EXACT,
    };
    let mut baked = baker.bake_with_progress(backend, &params, &|n| bar.set_position(n))?;
    bar.finish_and_clear();
    for w in &baked.warnings {
        eprintln!("warning: {w}");
    }
    let run = RunInfo {
        high,
        low,
        max_dist_source: source,
        tile: args.pair.tile,
        padding: args.padding,
        load_ms,
        // The output's timings, quality and files: `write_bake`'s.
        ..RunInfo::default()
    };
    let report = write_bake(args, &baker, &mut baked, &params, run)?;
    let c = baked.counts;
    println!(
        "{}x{}: {} owned texels, {} hit ({:.2}%), {} miss, {} overlap; tree {:.1} ms, bake {:.1} ms -> {}",
        params.width,
        params.height,
        c.owned,
        c.hit,
        100.0 * c.hit as f64 / c.owned.max(1) as f64,
        c.miss,
        c.overlap,
        report.timings_ms.tree,
        report.timings_ms.bake,
        args.out.display()
    );
    Ok(())
}

/// The bake's parameters from the command line (`D` stands in until the
/// meshes give it), checked before anything is loaded: their values, and
/// the memory the map takes against `--max-memory` or what is available.
fn bake_params(args: &BakeArgs) -> Result<BakeParams, Error> {
    let (width, height) = (
        args.width.unwrap_or(args.size),
        args.height.unwrap_or(args.size),
    );
    let mut params = BakeParams::new(width, height, args.pair.max_dist.unwrap_or(1.0));
    params.threads = args.threads;
    params.cull_backfaces = args.pair.cull_backfaces;
    params.use_tree = !args.no_tree;
    params.allow_empty = args.allow_empty;
    params.validate()?;
    dispbake::udim_corner(args.pair.tile)?;
    if args.quality && args.pair.tile != 1001 {
        // SPEC 10 moves every low triangle by the one map's values.
        return Err(Error::InvalidParams(format!(
            "--quality is measured on tile 1001 only, not {}: SPEC 10 moves every low triangle by one map's values, and a mesh over several tiles has a map a tile",
            args.pair.tile
        )));
    }
    let limit = args
        .max_memory
        .map_or_else(dispbake::available_memory, gib_bytes);
    params.check_memory(limit)?;
    Ok(params)
}

/// A bake's outputs as one set in `--out`: the padded map, its encodings,
/// the quality figures where asked, and `report.json`, whose `run` gets
/// the output's timings and files here. Returns the report.
fn write_bake(
    args: &BakeArgs,
    baker: &Baker,
    baked: &mut dispbake::Bake,
    params: &BakeParams,
    mut run: RunInfo,
) -> Result<Report, Error> {
    let start = Instant::now();
    let map = baked.take_map();
    // Past padding only `--maps` and `--quality` read the map: without
    // them the image is padded in the memory of its winners, and its
    // depths and the baker's owner map (12 bytes a texel) are freed
    // before the encoders allocate (`reports/bench-e2e.md`).
    let (image, map) = if args.maps || args.quality {
        (map.padded_image(args.padding), Some(map))
    } else {
        baker.forget_setup();
        (map.into_padded(args.padding), None)
    };
    run.padding_ms = ms(start);
    let encode = Instant::now();
    let mut files = OutputSet::in_folder(&args.out);
    dispbake::bake_outputs(
        &image,
        params.max_dist,
        map.as_ref().filter(|_| args.maps),
        args.exr_compression.into(),
        &args.out,
        &mut files,
    )?;
    run.encode_ms = ms(encode);
    if let Some(map) = map.as_ref().filter(|_| args.quality) {
        let (q, picture) = dispbake::QualityReport::measure(baker.pair(), map, &image.data)?;
        files.encode(&args.out, "coverage.png", picture)?;
        eprintln!("{}", q.summary());
        run.quality = Some(q);
    }
    run.outputs = files.names();
    run.outputs.push("report.json".into());
    run.output_ms = ms(start);
    let report = Report::new(run, baker, baked, params);
    let path = args.out.join("report.json");
    files.add("report.json", dispbake::json_bytes(&path, &report)?);
    files.write(&args.out)?;
    Ok(report)
}

fn compare(args: &CompareArgs) -> Result<bool, Error> {
    let mut names = args.backends.clone();
    names.dedup();
    if names.len() < 2 {
        return Err(Error::InvalidParams(
            "compare needs at least two different backends".into(),
        ));
    }
    let mut params = BakeParams::new(args.size, args.size, args.pair.max_dist.unwrap_or(1.0));
    params.cull_backfaces = args.pair.cull_backfaces;
    params.validate()?;
    dispbake::udim_corner(args.pair.tile)?;
    // Every backend's map is held till the end: a winner and a depth (12
    // bytes a texel) each beside the first's (the owner map is shared).
    let others = (names.len() as u64 - 1) * 12 * u64::from(args.size).pow(2);
    let limit = args
        .max_memory
        .map_or_else(dispbake::available_memory, gib_bytes);
    params.check_memory_beside(
        others,
        &format!(" and {} more maps, one a backend", names.len() - 1),
        limit,
    )?;
    dispbake::prepare_folder(&args.out)?;
    let (pair, high, low, max_dist, _) = cli::load_pair(&args.pair)?;
    params.max_dist = max_dist;
    eprintln!(
        "high: {high}, low: {low}, D = {max_dist}, map {0}x{0}",
        args.size
    );
    let baker = Baker::new(pair, TreeKind::Octree);
    let mut baked = Vec::new();
    for &name in &names {
        let (backend, use_tree) = name.backend();
        let p = BakeParams {
            use_tree,
            ..params.clone()
        };
        let b = baker.bake_with(backend, &p)?;
        let c = b.counts;
        eprintln!(
            "{:>17}: {} hit of {} owned, {:.1} ms",
            name.label(),
            c.hit,
            c.owned,
            b.timings.total_ms()
        );
        if let Some(r) = b.ray {
            let rate = r.rays as f64 / r.cast_ms.max(1e-9) / 1e3;
            eprintln!(
                "ray: BVH {:.1} ms, {} rays in {:.1} ms ({rate:.1} million rays/s)",
                r.bvh_ms, r.rays, r.cast_ms
            );
        }
        baked.push((name.label(), b));
    }
    let setup = baker.low_setup(args.size, args.size);
    let mut files = OutputSet::new();
    let mut pairs = Vec::new();
    for (i, (na, a)) in baked.iter().enumerate() {
        for (nb, b) in &baked[i + 1..] {
            let bounds = Bounds::between(a.backend, b.backend);
            let c = dispbake::compare(&a.map, &b.map, baker.pair(), &setup, bounds);
            println!("{}", c.summary(na, nb, max_dist));
            let picture = format!("diff-{na}-{nb}.png");
            files.encode(
                &args.out,
                &picture,
                dispbake::encode_png_rgb(args.size, args.size, &c.picture),
            )?;
            pairs.push(PairReport {
                a: na.clone(),
                b: nb.clone(),
                comparison: c,
                picture,
            });
        }
    }
    let within_bounds = pairs.iter().all(|p| p.comparison.within_bounds);
    let report = CompareReport {
        generator: format!("dispbake {}", env!("CARGO_PKG_VERSION")),
        high,
        low,
        max_dist,
        width: args.size,
        height: args.size,
        cull_backfaces: params.cull_backfaces,
        backends: baked
            .iter()
            .map(|(n, b)| BackendSummary::new(n, b))
            .collect(),
        pairs,
        within_bounds,
        legend: PICTURE_LEGEND.into(),
    };
    files.add(
        "compare.json",
        dispbake::json_bytes(&args.out.join("compare.json"), &report)?,
    );
    let maps: Vec<(&str, &dispbake::TexelMap)> =
        baked.iter().map(|(n, b)| (n.as_str(), &b.map)).collect();
    files.add(
        "report.html",
        dispbake::compare_page(&report, &maps).into_bytes(),
    );
    files.write(&args.out)?;
    Ok(within_bounds)
}

fn reconstruct(args: &ReconstructArgs) -> Result<(), Error> {
    if let Some(tile) = args.tile {
        dispbake::udim_corner(tile)?;
    }
    let mut low = dispbake::Mesh::load(&args.low)?.low_triangles()?;
    if let Some(tile) = args.tile {
        dispbake::move_to_tile(&mut low, tile)?;
        // The tile's triangles: those whose UVs' box overlaps its square
        // (one that only touches it covers none of its texels).
        low.retain(|t| {
            let on =
                |k: usize| t.uv.iter().any(|uv| uv[k] > 0.0) && t.uv.iter().any(|uv| uv[k] < 1.0);
            on(0) && on(1)
        });
    }
    let image = dispbake::DisplacementImage::read_exr(&args.map)?;
    if let Some(n) = dispbake::udim_in_name(&args.map).filter(|&n| Some(n) != args.tile) {
        let tile = args.tile.unwrap_or(1001);
        eprintln!("hint: the map's file name says UDIM tile {n}, and it is read as tile {tile}: --tile {n}?");
    }
    let start = Instant::now();
    let recon = dispbake::reconstruct(&low, &image);
    eprintln!(
        "reconstruction: {} vertices, {} triangles from {}x{} texels in {:.0} ms",
        recon.positions.len(),
        recon.triangles.len(),
        image.width,
        image.height,
        ms(start)
    );
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        dispbake::prepare_folder(parent)?;
    }
    dispbake::write_atomic(&args.out, &dispbake::to_obj(&recon))?;
    if let Some(high) = &args.high {
        let high = dispbake::HighMesh::new(&dispbake::Mesh::load(high)?)?;
        let q = dispbake::quality(&recon, &high)?;
        println!(
            "reconstruction to high: RMS {:.4e}, max {:.4e}; high to reconstruction: RMS {:.4e}, max {:.4e} (fractions of the diagonal {:.6})",
            q.to_high.rms, q.to_high.max, q.to_reconstruction.rms, q.to_reconstruction.max, q.diagonal
        );
        let path = args
            .json
            .clone()
            .unwrap_or_else(|| args.out.with_extension("quality.json"));
        dispbake::write_atomic(&path, &dispbake::json_bytes(&path, &q)?)?;
    }
    println!("-> {}", args.out.display());
    Ok(())
}

fn table(args: &TableArgs) -> Result<(), Error> {
    dispbake::prepare_folder(&args.out)?;
    let meshes = args
        .meshes
        .clone()
        .or_else(|| std::env::var_os("DISPBAKE_MESHES").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    let gpu = if args.no_gpu {
        None
    } else {
        Some(Arc::new(dispbake::Gpu::acquire().map_err(|e| match e {
            Error::Gpu(m) => Error::Gpu(format!("{m} (or pass --no-gpu)")),
            e => e,
        })?))
    };
    let command = std::iter::once("dispbake".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let log = |line: &str| eprintln!("{line}");
    let mut models = if args.pair_only {
        Vec::new()
    } else {
        table::models(&meshes)?
    };
    if let (Some(h), Some(l)) = (&args.high, &args.low) {
        models.push(table::user_model(h, l)?);
    }
    if args.scaling {
        println!(
            "{}",
            table::scaling(&args.out, &models, args.quick, &command, &log)?
        );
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
        rows.extend(table::measure(m, &opts, &log)?);
    }
    let header = table::RunHeader {
        command,
        gpu: gpu
            .as_ref()
            .map_or("none (--no-gpu)".into(), |g| g.describe()),
        repeats: opts.repeats,
        quick: args.quick,
    };
    header.files(&rows, &models)?.write(&args.out)?;
    println!("{}", table::markdown(&rows, &models, &header.markdown()));
    println!("-> {}", args.out.join("table1.md").display());
    Ok(())
}

fn verify(args: &VerifyArgs) -> Result<bool, Error> {
    if let Some(d) = args.max_dist {
        BakeParams::new(1, 1, d).validate()?;
    }
    dispbake::prepare_folder(&args.out)?;
    let (channel, mask) = (args.channel.as_deref(), args.mask_channel.as_deref());
    if let (Some(cases), Some(maps)) = (&args.cases, &args.maps) {
        let all = dispbake::verify_cases(cases, maps, &args.options(1.0), channel, mask)?;
        return case_verdicts(&args.out, &all);
    }
    let (Some(high), Some(low), Some(map)) = (&args.high, &args.low, &args.map) else {
        return Err(Error::InvalidParams(
            "verify needs --high, --low and --map, or --cases and --maps".into(),
        ));
    };
    dispbake::udim_corner(args.tile)?;
    let file = dispbake::MapFile::read(map, channel, mask)?;
    // A map named for another tile than the one it is judged as.
    let named = dispbake::udim_in_name(map).filter(|&n| n != args.tile);
    let other_tile = named.map(|n| {
        format!(
            "the map's file name says UDIM tile {n}, and it was judged as tile {}: --tile {n}?",
            args.tile
        )
    });
    let pair = Pair::load(high, low)?.on_tile(args.tile)?;
    let opts = args.options(args.max_dist.unwrap_or_else(|| pair.default_max_dist()));
    let verdict = Baker::new(pair, TreeKind::Octree).verify_with_progress(&file, &opts, &|line| {
        eprintln!("{line}");
    });
    let mut v = verdict.inspect_err(|e| {
        if let (Error::EmptyBake { .. }, Some(other)) = (e, &other_tile) {
            eprintln!("hint: {other}");
        }
    })?;
    if let Some(other) = other_tile.filter(|_| !v.within_bounds) {
        eprintln!("hint: {other}");
        v.failures.push(other);
    }
    let title = format!("{} against the CPU reference", map.display());
    v.files(&args.out, &title)?.write(&args.out)?;
    println!("{}", v.summary(&map.display().to_string()));
    if let Some(h) = &v.hint {
        eprintln!("hint: {h}");
    }
    Ok(v.within_bounds)
}

/// One case's line of `verify-cases.json`.
#[derive(serde::Serialize)]
struct CaseVerdict<'a> {
    name: &'a str,
    what: &'a str,
    /// `false` too where the case could not be judged (`error`).
    within_bounds: bool,
    agree: Option<f64>,
    /// Where its `verify.json`, `diff.png` and `report.html` are.
    folder: Option<String>,
    error: Option<String>,
}

/// `verify --cases`' verdicts: each case's files in a folder of its own
/// under `out`, and every verdict in `verify-cases.json`.
fn case_verdicts(
    out: &Path,
    all: &[(dispbake::CaseEntry, Result<dispbake::Verdict, Error>)],
) -> Result<bool, Error> {
    let mut lines = Vec::new();
    for (case, v) in all {
        let dir = out.join(&case.name);
        let (within_bounds, agree, folder, error) = match v {
            Ok(v) => {
                dispbake::prepare_folder(&dir)?;
                let title = format!("{} against the CPU reference: {}", case.name, case.what);
                v.files(&dir, &title)?.write(&dir)?;
                println!("{}", v.summary(&case.name));
                if let Some(h) = &v.hint {
                    eprintln!("hint: {}: {h}", case.name);
                }
                (
                    v.within_bounds,
                    Some(v.agree),
                    Some(case.name.clone()),
                    None,
                )
            }
            Err(e) => {
                println!("{}: error: {e}", case.name);
                // No verdict of an earlier run left beside this one's error.
                for name in dispbake::Verdict::FILES {
                    let _ = std::fs::remove_file(dir.join(name));
                }
                (false, None, None, Some(e.to_string()))
            }
        };
        lines.push(CaseVerdict {
            name: &case.name,
            what: &case.what,
            within_bounds,
            agree,
            folder,
            error,
        });
    }
    let within = lines.iter().filter(|l| l.within_bounds).count();
    let path = out.join("verify-cases.json");
    let mut files = OutputSet::new();
    files.add("verify-cases.json", dispbake::json_bytes(&path, &lines)?);
    files.write(out)?;
    println!(
        "{within} of {} cases within bounds -> {}",
        all.len(),
        path.display()
    );
    Ok(within == all.len())
}

fn cases(args: &CasesArgs) -> Result<(), Error> {
    dispbake::prepare_folder(&args.out)?;
    let cases = dispbake::cases(args.count, args.seed);
    dispbake::write_cases(&args.out, &cases)?;
    println!(
        "{} cases -> {}",
        cases.len(),
        args.out.join("cases.json").display()
    );
    Ok(())
}
