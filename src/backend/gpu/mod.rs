//! The GPU backend on wgpu (SPEC 9): the same map as the CPU reference, on
//! the hardware rasterizer.
//!
//! Two modes. [`GpuMode::Exact`] (`gpu-exact`) projects and recomputes every
//! depth in 64-bit shader floats, in the CPU's order of operations, and is
//! bit for bit with the CPU; it needs `SHADER_F64` and `SHADER_INT64`.
//! [`GpuMode::Portable`] (`gpu`) does the same work on any adapter with
//! 32-bit floats for depths and 32-bit integers for the projection
//! ([`portable`]), so that corners snap where the CPU's do; it stays within
//! the portable bounds of SPEC 9.
//!
//! Per texel the winner is resolved with 32-bit atomics in fragment
//! shaders, in passes over the same draw: the smallest depth's bits (high
//! word, then low word in the exact mode), then the smallest high index
//! among fragments of that depth. Positions reach the rasterizer already
//! snapped to 1/256 texel, so it rounds nothing; the viewport is the largest
//! the adapter allows, centred on the map, so nothing near the map is
//! clipped. A pair reaching beyond the viewport would be clipped: the
//! set-up pass lists it, and the CPU reference bakes it and merges it in
//! ([`fallback`]; in practice only UV slivers and vertices far outside the
//! map do that, and the report counts them).
//!
//! The stages, one module each, in the order a bake runs them: [`device`],
//! [`pipelines`], pair lists (here), [`upload`] (records laid out as the
//! [`layout`] twins), [`passes`], [`readback`] and [`fallback`].

mod device;
mod fallback;
mod layout;
mod passes;
mod pipelines;
pub(crate) mod portable;
mod probe;
mod readback;
mod upload;

pub use device::Gpu;
pub use pipelines::Shader;
pub use probe::ProjectionCheck;

use std::time::Instant;

use rayon::prelude::*;

use super::{GpuMode, GpuTimings, Job};
use crate::bake::ms;
use crate::cull::Prism;
use crate::error::{Error, Result};
use crate::map::TexelMap;
use layout::PairIndex;

/// A finished GPU bake.
#[derive(Clone, Debug)]
pub(crate) struct GpuBake {
    /// The map.
    pub(crate) map: TexelMap,
    /// Texels the GPU's owner pass covered more than once (the CPU's
    /// set-up counts the same).
    pub(crate) overlap: u64,
    /// Stage timings, and how much the CPU computed.
    pub(crate) timings: GpuTimings,
}

/// Where the map lies in the viewport: the largest power-of-two square the
/// adapter allows, centred on the map.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Viewport {
    pub(crate) size: u32,
    pub(crate) x0: f32,
    pub(crate) y0: f32,
    /// The largest |snapped coordinate| (1/256 texel) inside it, with a
    /// texel to spare.
    pub(crate) guard: i64,
}

impl Viewport {
    fn new(size: u32, width: u32, height: u32) -> Viewport {
        let half = (size / 2) as f32;
        let guard_texels = size / 2 - width.max(height).div_ceil(2) - 1;
        Viewport {
            size,
            x0: width as f32 / 2.0 - half,
            y0: height as f32 / 2.0 - half,
            guard: guard_texels as i64 * 256,
        }
    }
}

/// Bakes on the GPU.
///
/// # Errors
/// [`Error::Gpu`] when the device lacks what `mode` needs, when the map does
/// not fit the device's limits, or when the device fails.
pub(crate) fn bake(gpu: &Gpu, mode: GpuMode, job: &Job<'_>) -> Result<GpuBake> {
    let view = check_device(gpu, mode, job.setup.width, job.setup.height)?;
    let mut timings = GpuTimings::default();
    let start = Instant::now();
    let pairs = job.tree.map(|_| pair_list(job));
    timings.culling_ms = ms(start);

    let start = Instant::now();
    let up = upload::Upload::new(gpu, mode, job, view, pairs)?;
    timings.upload_ms = ms(start);
    timings.pairs = up.batches.iter().map(|b| b.1 as u64).sum();
    timings.batches = up.batches.len() as u32;
    timings.fallback_owner_texels = up.extra_owner.len() as u64;

    let start = Instant::now();
    let query_set = passes::run(gpu, &up)?;
    timings.gpu_ms = ms(start);

    let start = Instant::now();
    let (map, overlap) = readback::finish(gpu, &up, job, query_set.as_ref(), &mut timings)?;
    timings.readback_ms = ms(start);
    Ok(GpuBake {
        map,
        overlap,
        timings,
    })
}

/// Refuses a mode or a map the device cannot bake; the viewport side.
fn check_device(gpu: &Gpu, mode: GpuMode, width: u32, height: u32) -> Result<u32> {
    if mode == GpuMode::Exact && !gpu.supports_exact() {
        return Err(Error::Gpu(format!(
            "the exact mode needs 64-bit shader floats and integers (SHADER_F64, SHADER_INT64), which {} lacks; use the portable mode",
            gpu.describe()
        )));
    }
    let limits = gpu.device.limits();
    let texels = width as u64 * height as u64;
    if texels * 4 > limits.max_storage_buffer_binding_size || texels * 4 > limits.max_buffer_size {
        return Err(Error::Gpu(format!(
            "a {width}x{height} map needs {} MiB per buffer, more than this device allows ({} MiB)",
            (texels * 4) >> 20,
            limits.max_storage_buffer_binding_size >> 20
        )));
    }
    let view = floor_pow2(limits.max_texture_dimension_2d);
    if width > view || height > view {
        return Err(Error::Gpu(format!(
            "a map side above {view} is beyond this device"
        )));
    }
    Ok(view)
}

/// The largest power of two no larger than `n`.
fn floor_pow2(n: u32) -> u32 {
    1 << (31 - n.max(1).leading_zeros())
}

/// The tree's pairs, on the CPU, ordered by low then by tree order.
fn pair_list(job: &Job<'_>) -> Vec<PairIndex> {
    let setup = job.setup;
    let tree = job.tree.expect("pair lists come from a tree");
    let scale = job.high.coordinate_bound();
    let lists: Vec<Vec<PairIndex>> = (0..setup.projections.len())
        .into_par_iter()
        .map(|i| {
            let mut v = Vec::new();
            if let (Ok(lp), Some(_)) = (&setup.projections[i], setup.rects[i]) {
                tree.query(&Prism::new(lp, job.max_dist, scale), |_, k| {
                    v.push([i as u32, k]);
                });
            }
            v
        })
        .collect();
    lists.concat()
}
