//! The command line's arguments: what each subcommand and option means
//! (`--help` shows these comments).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use dispbake::Backend;

/// Bakes displacement maps from a detailed mesh onto a simplified mesh with
/// UVs, by projecting the detailed mesh along each low triangle's normal
/// (Tisevich and Ignatenko, 2005).
#[derive(Parser)]
#[command(version, about, long_about = None)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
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
    /// Judge a map made by another baker (or by this one) against the CPU
    /// reference at the map's size, texel by texel and UV island by UV
    /// island, with the bounds of a profile (SPEC 9); writes verify.json,
    /// diff.png and report.html. Exits with status 0 within bounds, 2
    /// beyond them, 1 for an error.
    Verify(VerifyArgs),
    /// Write the hard cases for another baker: the degenerate and
    /// adversarial UV layouts the project fuzzes with, as OBJ pairs with
    /// their reference maps (EXR, PNG16) and cases.json. Bake them with
    /// your baker, then `dispbake verify --cases DIR --maps YOUR_MAPS`.
    Cases(CasesArgs),
    /// Reproduce the paper's Table 1 (SPEC 11) on this machine: tree build
    /// and bakes with and without the tree at 512 and 2048, for the Sphere,
    /// the Sword (a generated stand-in) and the bunny, on the CPU with the
    /// octree, the BVH and no tree, and on the GPU; writes table1.md and
    /// table1.json.
    Table(TableArgs),
}

/// The meshes and the map's `D`, shared by `bake` and `compare`.
#[derive(Args)]
pub(crate) struct PairArgs {
    /// The detailed mesh (.obj, .gltf, .glb, .ply).
    #[arg(long, requires = "low")]
    pub(crate) high: Option<PathBuf>,
    /// The simplified mesh, with UVs (.obj, .gltf, .glb, .ply).
    #[arg(long, requires = "high")]
    pub(crate) low: Option<PathBuf>,
    /// D: the largest displacement looked for, in world units [default: 2%
    /// of the high mesh's bounding-box diagonal].
    #[arg(long = "max-dist", value_name = "D", allow_negative_numbers = true)]
    pub(crate) max_dist: Option<f64>,
    /// Ignore high triangles facing away from the low triangle.
    #[arg(long)]
    pub(crate) cull_backfaces: bool,
    /// The UDIM tile to bake, 1001 to 1100: tile 1001 + u + 10 v is the UV
    /// square from (u, v) to (u + 1, v + 1); the low triangles of other
    /// tiles fall outside the map.
    #[arg(long, default_value_t = 1001)]
    pub(crate) tile: u32,
}

#[derive(Args)]
pub(crate) struct BakeArgs {
    #[command(flatten)]
    pub(crate) pair: PairArgs,
    /// Map size in texels (width and height).
    #[arg(long, default_value_t = 1024)]
    pub(crate) size: u32,
    /// Map width, overriding --size.
    #[arg(long)]
    pub(crate) width: Option<u32>,
    /// Map height, overriding --size.
    #[arg(long)]
    pub(crate) height: Option<u32>,
    /// The culling tree; the map is the same bit for bit.
    #[arg(long, value_enum, default_value_t = TreeName::Octree, conflicts_with = "no_tree")]
    pub(crate) tree: TreeName,
    /// Bake brute force over every high triangle, without the culling tree
    /// (same result, much slower).
    #[arg(long)]
    pub(crate) no_tree: bool,
    /// Rings of texels to fill around the islands (0 turns padding off).
    #[arg(long, default_value_t = 16)]
    pub(crate) padding: u32,
    /// Worker threads [default: one per core].
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Refuse maps whose texels need more memory than this many GiB
    /// [default: the memory the system has available].
    #[arg(long, value_name = "GIB")]
    pub(crate) max_memory: Option<f64>,
    /// Which backend bakes.
    #[arg(long, value_enum, default_value_t = BakeBackend::Cpu)]
    pub(crate) backend: BakeBackend,
    /// Also write owner.exr, winner.exr (u32, 4294967295 for none) and
    /// hit.png (black: empty, grey: miss, white: hit).
    #[arg(long)]
    pub(crate) maps: bool,
    /// Also measure the map (SPEC 10): reconstruct the high mesh from the
    /// low mesh and the padded map and report the distances both ways, and
    /// the coverage loss, with a picture of it (coverage.png).
    #[arg(long)]
    pub(crate) quality: bool,
    /// How displacement.exr is compressed (all lossless): rle (fast, and
    /// small on maps that are mostly empty texels and padding), zip
    /// (somewhat smaller, several times slower), piz (smaller on noisy
    /// maps, slower) or none (fastest, largest).
    #[arg(long, value_enum, default_value_t = ExrCompressionName::Rle)]
    pub(crate) exr_compression: ExrCompressionName,
    /// Bake even when no low triangle owns a texel of the map (a tile with
    /// nothing on it, in a script over tiles); otherwise that is an error.
    #[arg(long)]
    pub(crate) allow_empty: bool,
    /// Output folder; created if missing.
    #[arg(long, default_value = "out")]
    pub(crate) out: PathBuf,
}

/// An EXR compression as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum ExrCompressionName {
    /// ZIP, 16 scanlines a block.
    Zip,
    /// None.
    None,
    /// PIZ wavelet.
    Piz,
    /// Run lengths.
    Rle,
}

impl From<ExrCompressionName> for dispbake::ExrCompression {
    fn from(n: ExrCompressionName) -> Self {
        match n {
            ExrCompressionName::Zip => dispbake::ExrCompression::Zip,
            ExrCompressionName::None => dispbake::ExrCompression::None,
            ExrCompressionName::Piz => dispbake::ExrCompression::Piz,
            ExrCompressionName::Rle => dispbake::ExrCompression::Rle,
        }
    }
}

/// A culling tree as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum TreeName {
    /// The paper's octree.
    Octree,
    /// A bounding volume hierarchy.
    Bvh,
}

/// A backend `bake` can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum BakeBackend {
    /// The CPU reference.
    Cpu,
    /// The GPU with 32-bit shader floats, any adapter.
    Gpu,
    /// The GPU with 64-bit shader floats, bit for bit with cpu.
    GpuExact,
}

#[derive(Args)]
pub(crate) struct CompareArgs {
    #[command(flatten)]
    pub(crate) pair: PairArgs,
    /// Map size in texels.
    #[arg(long, default_value_t = 256)]
    pub(crate) size: u32,
    /// Backends, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "cpu,gpu")]
    pub(crate) backends: Vec<BackendName>,
    /// Refuse a size whose maps (one a backend) need more memory than this
    /// many GiB [default: the memory the system has available].
    #[arg(long, value_name = "GIB")]
    pub(crate) max_memory: Option<f64>,
    /// Output folder for compare.json and the difference pictures.
    #[arg(long, default_value = "out")]
    pub(crate) out: PathBuf,
}

/// A backend as `compare` names it: the library's backend, and whether it
/// uses the culling tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum BackendName {
    Cpu,
    CpuNotree,
    Gpu,
    GpuExact,
    GpuNotree,
    GpuExactNotree,
    /// The ray-cast oracle.
    Ray,
}

impl BackendName {
    pub(crate) fn backend(self) -> (Backend, bool) {
        match self {
            BackendName::Cpu => (Backend::Cpu, true),
            BackendName::CpuNotree => (Backend::Cpu, false),
            BackendName::Gpu => (Backend::GPU, true),
            BackendName::GpuNotree => (Backend::GPU, false),
            BackendName::GpuExact => (Backend::GPU_EXACT, true),
            BackendName::GpuExactNotree => (Backend::GPU_EXACT, false),
            BackendName::Ray => (Backend::RAY, true),
        }
    }

    pub(crate) fn label(self) -> String {
        let (b, tree) = self.backend();
        let notree = if tree || !b.uses_tree() {
            ""
        } else {
            "-notree"
        };
        format!("{}{notree}", b.label())
    }
}

#[derive(Args)]
pub(crate) struct ReconstructArgs {
    /// The simplified mesh the map was baked onto, with UVs.
    #[arg(long)]
    pub(crate) low: PathBuf,
    /// The displacement map (OpenEXR, world units, as `bake` writes it).
    #[arg(long)]
    pub(crate) map: PathBuf,
    /// The reconstructed mesh to write (Wavefront OBJ).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// The detailed mesh: print the RMS and largest distance between it and
    /// the reconstruction, both ways, as fractions of its bounding-box
    /// diagonal.
    #[arg(long)]
    pub(crate) high: Option<PathBuf>,
    /// Where to write those figures as JSON [default: next to --out, with
    /// the extension .quality.json].
    #[arg(long, requires = "high")]
    pub(crate) json: Option<PathBuf>,
    /// The map is of UDIM tile N (as bake's --tile): the low UVs are moved
    /// as bake moves them, and only the low triangles on that tile are
    /// rebuilt [default: every low triangle, against the one map].
    #[arg(long, value_name = "N")]
    pub(crate) tile: Option<u32>,
}

#[derive(Args)]
pub(crate) struct CasesArgs {
    /// Output folder.
    #[arg(long, default_value = "cases")]
    pub(crate) out: PathBuf,
    /// How many cases.
    #[arg(long, default_value_t = 20)]
    pub(crate) count: usize,
    /// The seed they are drawn from.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
}

#[derive(Args)]
pub(crate) struct VerifyArgs {
    /// The detailed mesh the map was baked from.
    #[arg(long, required_unless_present = "cases")]
    pub(crate) high: Option<PathBuf>,
    /// The simplified mesh it was baked onto, with UVs.
    #[arg(long, required_unless_present = "cases")]
    pub(crate) low: Option<PathBuf>,
    /// The map to judge: EXR (any float channel), PNG (grey or colour,
    /// with or without alpha, 8 or 16 bits) or TIFF (grey or colour, with
    /// or without alpha, 8-, 16- or 32-bit integers or 16-, 32- or 64-bit
    /// floats).
    #[arg(long, required_unless_present = "cases")]
    pub(crate) map: Option<PathBuf>,
    /// The UDIM tile the map is of, 1001 to 1100 (1001 + u + 10 v: the UV
    /// square from (u, v) to (u + 1, v + 1)); with --map.
    #[arg(long, default_value_t = 1001, conflicts_with = "cases")]
    pub(crate) tile: u32,
    /// Judge every case of a folder `dispbake cases` wrote, with the maps
    /// in --maps (NAME.exr, NAME.png, NAME.tif or NAME/displacement.exr);
    /// each case's files go to OUT/NAME/, every verdict to
    /// OUT/verify-cases.json.
    #[arg(long, requires = "maps", conflicts_with_all = ["high", "low", "map"])]
    pub(crate) cases: Option<PathBuf>,
    /// The folder of your maps of the cases.
    #[arg(long)]
    pub(crate) maps: Option<PathBuf>,
    /// The channel holding the displacement: an EXR's own names; a PNG's
    /// Y (grey) or R, G, B, and A [default: Y, else R, else a layer's Y
    /// or R where one layer alone has it (ViewLayer.Combined.R), else the
    /// only channel].
    #[arg(long)]
    pub(crate) channel: Option<String>,
    /// A channel that is non-zero where the map has a value (a PNG's
    /// alpha: A); without it, texels where the reference misses are
    /// counted, not judged.
    #[arg(long)]
    pub(crate) mask_channel: Option<String>,
    /// raw: world units (the EXR default); normalized: [0, 1] maps to
    /// [-D, D] (the PNG default).
    #[arg(long, value_enum)]
    pub(crate) encoding: Option<EncodingName>,
    /// The displacements, in world units, that the file's values 0 and 1
    /// stand for, where its baker normalized to a range of its own (a PNG
    /// from 0 to 1, an EXR's values as they are): overrides --encoding.
    #[arg(long, num_args = 2, value_names = ["LO", "HI"], allow_negative_numbers = true)]
    pub(crate) range: Option<Vec<f64>>,
    /// The D the map was baked with [default: 2% of the high mesh's
    /// bounding-box diagonal, as bake's].
    #[arg(long = "max-dist", value_name = "D", allow_negative_numbers = true)]
    pub(crate) max_dist: Option<f64>,
    /// The file's first row is v = 0 (bottom row first).
    #[arg(long)]
    pub(crate) flip_v: bool,
    /// The map's positive direction is inward.
    #[arg(long)]
    pub(crate) negate: bool,
    /// The file's values went out through the sRGB transfer function, as
    /// those of a map saved as a colour image (colour management left
    /// on) do: decode them to linear first.
    #[arg(long)]
    pub(crate) srgb: bool,
    /// The map was baked ignoring back faces.
    #[arg(long)]
    pub(crate) cull_backfaces: bool,
    /// exact: the CPU reference's f32 bits; rasterizer: SPEC 9's portable
    /// GPU bounds; ray: a ray-casting baker (1e-3 D on 99% of the texels,
    /// 90% of every island of 64 texels or more). Under each, the map must
    /// have a value on as large a share of the texels inside the islands
    /// (off their edges) that the reference hits.
    #[arg(long, value_enum, default_value_t = ProfileName::Ray)]
    pub(crate) profile: ProfileName,
    /// Override the profile's tolerance, a fraction of D.
    #[arg(long)]
    pub(crate) tolerance: Option<f64>,
    /// Override the profile's least share of texels within it.
    #[arg(long)]
    pub(crate) min_agree: Option<f64>,
    /// Refuse a map whose reference bake and verdict need more memory
    /// than this many GiB [default: the memory the system has available].
    #[arg(long, value_name = "GIB")]
    pub(crate) max_memory: Option<f64>,
    /// Output folder for verify.json, diff.png and report.html.
    #[arg(long, default_value = "out")]
    pub(crate) out: PathBuf,
}

/// A verification profile as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum ProfileName {
    /// The CPU reference's bits.
    Exact,
    /// A rasterizer with 32-bit floats.
    Rasterizer,
    /// A ray-casting baker.
    Ray,
}

/// `--max-memory`'s GiB as bytes (a negative or NaN amount as none).
pub(crate) fn gib_bytes(gib: f64) -> u64 {
    (gib * (1u64 << 30) as f64) as u64
}

impl VerifyArgs {
    /// The library's options, with `D`.
    pub(crate) fn options(&self, max_dist: f64) -> dispbake::VerifyOptions {
        dispbake::VerifyOptions {
            profile: self.profile.into(),
            tolerance: self.tolerance,
            min_agree: self.min_agree,
            max_dist,
            encoding: self.encoding.map(Into::into),
            range: self.range.as_deref().map(|r| [r[0], r[1]]),
            flip_v: self.flip_v,
            negate: self.negate,
            srgb: self.srgb,
            cull_backfaces: self.cull_backfaces,
            max_memory: self.max_memory.map(gib_bytes),
        }
    }
}

impl From<ProfileName> for dispbake::Profile {
    fn from(p: ProfileName) -> Self {
        match p {
            ProfileName::Exact => dispbake::Profile::Exact,
            ProfileName::Rasterizer => dispbake::Profile::Rasterizer,
            ProfileName::Ray => dispbake::Profile::Ray,
        }
    }
}

impl From<EncodingName> for dispbake::Encoding {
    fn from(e: EncodingName) -> Self {
        match e {
            EncodingName::Raw => dispbake::Encoding::Raw,
            EncodingName::Normalized => dispbake::Encoding::Normalized,
        }
    }
}

/// A value encoding as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum EncodingName {
    /// World units.
    Raw,
    /// [0, 1] is [-D, D].
    Normalized,
}

#[derive(Args)]
pub(crate) struct TableArgs {
    /// Output folder.
    #[arg(long, default_value = "reports")]
    pub(crate) out: PathBuf,
    /// Where the bunny's files are [default: $DISPBAKE_MESHES, else the
    /// repository's tests/data].
    #[arg(long)]
    pub(crate) meshes: Option<PathBuf>,
    /// Timed runs per cell, after a warm-up (cells slower than 10 s are
    /// one run).
    #[arg(long, default_value_t = 5)]
    pub(crate) repeats: usize,
    /// A smoke test: one timed run per cell, no GPU bakes without the tree.
    #[arg(long)]
    pub(crate) quick: bool,
    /// Leave out the GPU rows.
    #[arg(long)]
    pub(crate) no_gpu: bool,
    /// Also measure how the cost grows: bake time against map size (256 to
    /// 8192, on the bunny) and against the Sphere family's high triangle
    /// count (2^14 to 2^22), with and without the tree, as log-log plots
    /// (scaling-*.png, .svg) and scaling.md.
    #[arg(long)]
    pub(crate) scaling: bool,
    /// With --scaling, only the scaling runs.
    #[arg(long, requires = "scaling")]
    pub(crate) only_scaling: bool,
    /// A pair of your own to add as rows (tree build, R and RT at 512 and
    /// 2048, both trees): what the culling tree buys on your meshes.
    #[arg(long, requires = "low")]
    pub(crate) high: Option<PathBuf>,
    /// The low mesh of your pair.
    #[arg(long, requires = "high")]
    pub(crate) low: Option<PathBuf>,
    /// With --high and --low, only your pair (not the paper's three).
    #[arg(long, requires = "high")]
    pub(crate) pair_only: bool,
}
