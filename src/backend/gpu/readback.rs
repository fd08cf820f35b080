//! Reading the results back and assembling the map: owners, overlap,
//! winners and depths from the keys, the GPU time from the timestamps, and
//! the CPU's bake of the pairs the set-up pass handed back.

use rayon::prelude::*;

use super::fallback;
use super::layout::PairIndex;
use super::upload::{Upload, FALLBACK_CAP};
use super::Gpu;
use crate::backend::{GpuMode, GpuTimings, Job};
use crate::error::{Error, Result};
use crate::limits::NONE;
use crate::map::TexelMap;

/// Copies buffers to mappable ones and reads them.
pub(crate) fn read_buffers(gpu: &Gpu, bufs: &[&wgpu::Buffer]) -> Result<Vec<Vec<u8>>> {
    let device = &gpu.device;
    let mut enc = device.create_command_encoder(&Default::default());
    let staging: Vec<wgpu::Buffer> = bufs
        .iter()
        .map(|b| {
            let s = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: b.size(),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            enc.copy_buffer_to_buffer(b, 0, &s, 0, b.size());
            s
        })
        .collect();
    gpu.queue.submit([enc.finish()]);
    for s in &staging {
        s.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    }
    gpu.wait()?;
    staging
        .iter()
        .map(|s| {
            let v = s
                .slice(..)
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("cannot read back: {e}")))?
                .to_vec();
            s.unmap();
            Ok(v)
        })
        .collect()
}

/// A buffer to resolve the two timestamps into.
fn resolve_timestamps(gpu: &Gpu, q: &wgpu::QuerySet) -> wgpu::Buffer {
    let resolve = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("timestamps"),
        size: 2 * std::mem::size_of::<u64>() as u64,
        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    enc.resolve_query_set(q, 0..2, &resolve, 0);
    gpu.queue.submit([enc.finish()]);
    resolve
}

/// Reads every result back and assembles the map, the CPU's fallback pairs
/// merged in; also the texels the owner pass covered more than once.
pub(crate) fn finish(
    gpu: &Gpu,
    up: &Upload,
    job: &Job<'_>,
    query_set: Option<&wgpu::QuerySet>,
    timings: &mut GpuTimings,
) -> Result<(TexelMap, u64)> {
    let b = &up.bufs;
    let ts_buf = query_set.map(|q| resolve_timestamps(gpu, q));
    let mut reads = vec![
        &b.owner,
        &b.cover,
        &b.key_hi,
        &b.key_lo,
        &b.winner,
        &b.fallback,
    ];
    reads.extend(ts_buf.as_ref());
    let data = read_buffers(gpu, &reads)?;
    let words = |k: usize| -> &[u32] { bytemuck::cast_slice(&data[k]) };
    if ts_buf.is_some() {
        let t: &[u64] = bytemuck::cast_slice(&data[data.len() - 1]);
        if t[1] > t[0] {
            timings.gpu_ms = (t[1] - t[0]) as f64 * gpu.queue.get_timestamp_period() as f64 * 1e-6;
            timings.gpu_timestamps = true;
        }
    }
    let texels = up.width as usize * up.height as usize;
    let owner: Vec<u32> = words(0)[..texels].to_vec();
    let overlap = words(1)[..texels].iter().filter(|&&c| c > 1).count() as u64;
    let (hi, lo) = (words(2), words(3));
    let mut winner: Vec<u32> = words(4)[..texels].to_vec();
    let mut depth: Vec<f64> = (0..texels)
        .into_par_iter()
        .map(|t| match (winner[t] != NONE, up.mode) {
            (false, _) => f64::NAN,
            (true, GpuMode::Exact) => f64::from_bits(((hi[t] as u64) << 32) | lo[t] as u64),
            (true, GpuMode::Portable) => f32::from_bits(hi[t]) as f64,
        })
        .collect();
    let fb = words(5);
    let count = fb[0] as u64;
    if count > FALLBACK_CAP {
        return Err(Error::Gpu(format!(
            "{count} pairs reach beyond the viewport, more than the {FALLBACK_CAP} the GPU path hands to the CPU"
        )));
    }
    timings.fallback_pairs = count;
    let pairs: &[PairIndex] = bytemuck::cast_slice(&fb[1..1 + 2 * count as usize]);
    fallback::bake_pairs(job, pairs, &owner, &mut depth, &mut winner);
    let map = TexelMap {
        width: up.width,
        height: up.height,
        max_dist: job.max_dist,
        owner: std::sync::Arc::new(owner),
        winner,
        depth,
    };
    Ok((map, overlap))
}
