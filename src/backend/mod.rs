//! The backends: each takes the pair, the parameters and the shared low
//! set-up (projections and owner map) and returns a [`crate::TexelMap`]. They are
//! reached through one door, [`crate::Baker::bake_with`], with a
//! [`Backend`] naming which.

pub(crate) mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
pub(crate) mod ray;

use serde::Serialize;

use crate::cull::Tree;
use crate::input::HighMesh;
use crate::setup::LowSetup;

/// Which arithmetic the GPU bake uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GpuMode {
    /// 32-bit floats, any adapter; within SPEC 9's portable bounds.
    Portable,
    /// 64-bit floats; bit for bit with the CPU.
    Exact,
}

/// How the ray-cast oracle finds each ray's candidates; every way gives
/// the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RayWalk {
    /// Binned per low triangle where they own 32 texels or more on
    /// average, per ray otherwise (the faster of the two).
    Auto,
    /// Per low triangle, its candidates binned by texel.
    Binned,
    /// A BVH walk per ray: the plain reference.
    PerRay,
}

/// A way to compute the map (SPEC 9 says how far each may differ).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Backend {
    /// The CPU reference rasterizer.
    Cpu,
    /// The GPU rasterizer on wgpu, in either arithmetic.
    Gpu(GpuMode),
    /// The ray-cast oracle: shares only the input and the owner map with
    /// the rasterizers.
    Ray(RayWalk),
}

impl Backend {
    /// The portable GPU mode.
    pub const GPU: Backend = Backend::Gpu(GpuMode::Portable);
    /// The exact GPU mode.
    pub const GPU_EXACT: Backend = Backend::Gpu(GpuMode::Exact);
    /// The ray-cast oracle, the faster walk.
    pub const RAY: Backend = Backend::Ray(RayWalk::Auto);

    /// The name the command line and the reports use.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu(GpuMode::Portable) => "gpu",
            Backend::Gpu(GpuMode::Exact) => "gpu-exact",
            Backend::Ray(RayWalk::Auto) => "ray",
            Backend::Ray(RayWalk::Binned) => "ray-binned",
            Backend::Ray(RayWalk::PerRay) => "ray-per-ray",
        }
    }

    /// Whether the culling tree changes how this backend finds candidates
    /// (the oracle keeps a BVH of its own).
    #[must_use]
    pub fn uses_tree(self) -> bool {
        !matches!(self, Backend::Ray(_))
    }
}

/// Time spent in each stage of a GPU bake.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct GpuTimings {
    /// Building the pair lists from the tree (CPU).
    pub culling_ms: f64,
    /// Creating and filling buffers.
    pub upload_ms: f64,
    /// GPU time from the first pass to the last, by timestamp queries when
    /// the adapter has them, else the wall time of submission to completion.
    pub gpu_ms: f64,
    /// Whether `gpu_ms` comes from timestamp queries.
    pub gpu_timestamps: bool,
    /// Copying the results back and assembling the map.
    pub readback_ms: f64,
    /// Pairs drawn.
    pub pairs: u64,
    /// Batches (submissions).
    pub batches: u32,
    /// Pairs reaching beyond the viewport, baked on the CPU and merged.
    pub fallback_pairs: u64,
    /// Owner texels of low triangles beyond the viewport, rasterized on the
    /// CPU and merged.
    pub fallback_owner_texels: u64,
}

/// What a GPU bake reports beside its map.
#[derive(Clone, Debug, Serialize)]
pub struct GpuReport {
    /// Adapter, backend and driver.
    pub adapter: String,
    /// `gpu` or `gpu-exact`.
    pub mode: String,
    /// Upload, culling, GPU time and readback, separately, and how much
    /// of the map the CPU computed.
    pub timings_ms: GpuTimings,
}

/// What a ray-cast bake reports beside its map.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct RayReport {
    /// Building the oracle's BVH (0 when the baker had it already).
    pub bvh_ms: f64,
    /// Rays cast: one per owned texel.
    pub rays: u64,
    /// Casting them.
    pub cast_ms: f64,
}

/// What every backend is handed for one bake.
pub(crate) struct Job<'a> {
    pub(crate) high: &'a HighMesh,
    pub(crate) setup: &'a LowSetup,
    /// The culling tree, `None` for brute force.
    pub(crate) tree: Option<&'a Tree>,
    pub(crate) max_dist: f64,
    pub(crate) cull_backfaces: bool,
    /// Called with the number of low triangles done (CPU only).
    pub(crate) progress: &'a (dyn Fn(u64) + Sync),
}

/// Calls `f(corners, h)` for every candidate high triangle of the prism:
/// the tree's, or every high triangle without one. `h` is its input index
/// (`HighMesh::ids`, the winner's number).
#[inline]
pub(crate) fn candidates(
    job: &Job<'_>,
    lp: &crate::projection::LowProjection,
    mut f: impl FnMut(&[[f32; 3]; 3], u32),
) {
    match job.tree {
        Some(tree) => {
            let prism = crate::cull::Prism::new(lp, job.max_dist, job.high.coordinate_bound());
            tree.query_ids(&prism, f);
        }
        None => {
            for (tri, &h) in job.high.tris.iter().zip(&job.high.ids) {
                f(tri, h);
            }
        }
    }
}
