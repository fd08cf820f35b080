//! Buffers and bind groups of one bake: the low and high records in each
//! mode's layout, the per-texel keys, the pair batches and the parameter
//! block.

use std::mem::size_of;

use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::layout::{
    bytes_of, DrawIndirect, ExactLow, ExactPairRec, ExactParams, FixedCorner, OwnerFragment,
    PairIndex, PortableLow, PortablePairRec, PortableParams,
};
use super::portable::FixedGrid;
use super::{fallback, Gpu, Viewport};
use crate::backend::{GpuMode, Job};
use crate::error::{Error, Result};
use crate::limits::NONE;

/// Threads of one workgroup in the compute passes.
pub(crate) const WORKGROUP: u32 = 64;

/// The most pairs beyond the viewport the set-up passes hand to the CPU.
pub(crate) const FALLBACK_CAP: u64 = 1 << 16;

/// Everything one bake put on the device, and how it is batched.
pub(crate) struct Upload {
    pub(crate) mode: GpuMode,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) n_low: usize,
    pub(crate) view: Viewport,
    /// The tree's pairs, or `None` for every low against every high.
    pub(crate) pair_list: Option<Vec<PairIndex>>,
    /// `(first, count)`: a pair offset, or the first low triangle without
    /// a list.
    pub(crate) batches: Vec<(u32, u32)>,
    /// Owner fragments of low triangles beyond the viewport, from the CPU.
    pub(crate) extra_owner: Vec<OwnerFragment>,
    pub(crate) bufs: Buffers,
    pub(crate) groups: Groups,
    /// The colour target the passes need but never write.
    pub(crate) target: wgpu::TextureView,
    params_of: ParamsBlock,
}

/// The buffers of one bake.
pub(crate) struct Buffers {
    pub(crate) params: wgpu::Buffer,
    pub(crate) low: wgpu::Buffer,
    pub(crate) high: wgpu::Buffer,
    pub(crate) ids: wgpu::Buffer,
    pub(crate) fixed: wgpu::Buffer,
    pub(crate) extra: wgpu::Buffer,
    pub(crate) pairs: wgpu::Buffer,
    pub(crate) recs: wgpu::Buffer,
    pub(crate) indirect: wgpu::Buffer,
    pub(crate) owner: wgpu::Buffer,
    pub(crate) cover: wgpu::Buffer,
    pub(crate) key_hi: wgpu::Buffer,
    pub(crate) key_lo: wgpu::Buffer,
    pub(crate) winner: wgpu::Buffer,
    pub(crate) fallback: wgpu::Buffer,
}

/// The bind groups of the passes.
pub(crate) struct Groups {
    pub(crate) group0: wgpu::BindGroup,
    pub(crate) bake: wgpu::BindGroup,
    pub(crate) owner: wgpu::BindGroup,
    pub(crate) setup: wgpu::BindGroup,
}

/// What the parameter block holds besides the batch.
struct ParamsBlock {
    mode: GpuMode,
    width: u32,
    height: u32,
    cull: u32,
    n_high: u32,
    n_low: u32,
    max_dist: f64,
    view: Viewport,
    fixed_exp: i32,
}

impl ParamsBlock {
    fn bytes(&self, first_pair: u32, n_pairs: u32, all: bool) -> Vec<u8> {
        let v = &self.view;
        match self.mode {
            GpuMode::Exact => bytemuck::bytes_of(&ExactParams {
                width: self.width,
                height: self.height,
                cull: self.cull,
                all_pairs: all as u32,
                n_high: self.n_high,
                first_pair,
                n_pairs,
                guard: v.guard as u32,
                max_dist: self.max_dist,
                view_x0: v.x0,
                view_y0: v.y0,
                view_size: v.size as f32,
                n_low: self.n_low,
                _pad0: 0,
                _pad1: 0,
            })
            .to_vec(),
            GpuMode::Portable => bytemuck::bytes_of(&PortableParams {
                width: self.width,
                height: self.height,
                cull: self.cull,
                all_pairs: all as u32,
                n_high: self.n_high,
                first_pair,
                n_pairs,
                n_low: self.n_low,
                max_dist: self.max_dist as f32,
                view_x0: v.x0,
                view_y0: v.y0,
                view_size: v.size as f32,
                fixed_exp: self.fixed_exp,
                guard: v.guard as u32,
                _pad0: 0,
                _pad1: 0,
            })
            .to_vec(),
        }
    }
}

/// A storage buffer holding `contents` (16 zero bytes when empty: wgpu
/// binds nothing smaller).
fn storage_buf(gpu: &Gpu, label: &str, contents: &[u8]) -> wgpu::Buffer {
    gpu.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: if contents.is_empty() {
                &[0; 16]
            } else {
                contents
            },
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        })
}

fn empty_buf(gpu: &Gpu, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

/// The low records of a mode, and the CPU-snapped corners the owner pass
/// draws (three equal corners for a triangle it must not draw).
fn low_records(
    mode: GpuMode,
    job: &Job<'_>,
    grid: &FixedGrid,
    drawn: &[bool],
) -> (Vec<u8>, Vec<FixedCorner>) {
    let projections = &job.setup.projections;
    let mut fixed = vec![[0i32; 2]; projections.len() * 3];
    for (i, lp) in projections.iter().enumerate() {
        if let (Ok(lp), true) = (lp, drawn[i]) {
            for (j, v) in lp.snapped.iter().enumerate() {
                fixed[3 * i + j] = [v[0] as i32, v[1] as i32];
            }
        }
    }
    let bytes = match mode {
        GpuMode::Exact => {
            let recs: Vec<ExactLow> = projections
                .iter()
                .map(|p| match p {
                    Ok(lp) => ExactLow {
                        p0: lp.p0.to_array(),
                        rx: lp.rx.to_array(),
                        ry: lp.ry.to_array(),
                        n: lp.n.to_array(),
                        s0: lp.s[0].to_array(),
                        valid: 1.0,
                        _pad: 0.0,
                    },
                    Err(_) => ExactLow::default(),
                })
                .collect();
            bytemuck::cast_slice(&recs).to_vec()
        }
        GpuMode::Portable => {
            let recs: Vec<PortableLow> = projections
                .iter()
                .map(|p| {
                    p.as_ref()
                        .map_or(PortableLow::default(), |lp| grid.low_record(lp))
                })
                .collect();
            bytemuck::cast_slice(&recs).to_vec()
        }
    };
    (bytes, fixed)
}

/// The high triangles' corners: `f32` in the exact mode, on the fixed grid
/// in the portable one.
fn high_records(mode: GpuMode, job: &Job<'_>, grid: &FixedGrid) -> Vec<u8> {
    match mode {
        GpuMode::Exact => {
            let flat: Vec<f32> = job.high.tris.iter().flatten().flatten().copied().collect();
            bytemuck::cast_slice(&flat).to_vec()
        }
        GpuMode::Portable => {
            let flat: Vec<[u32; 2]> = job
                .high
                .tris
                .par_iter()
                .flat_map_iter(|t| t.iter().flat_map(|&p| grid.corner_limbs(p)))
                .collect();
            bytemuck::cast_slice(&flat).to_vec()
        }
    }
}

/// Batches of as many pairs as one binding holds.
fn batches(
    gpu: &Gpu,
    mode: GpuMode,
    list: Option<&[PairIndex]>,
    n_low: usize,
    n_high: usize,
) -> Result<Vec<(u32, u32)>> {
    let limits = gpu.device.limits();
    let max_binding = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size.min(u32::MAX as u64));
    let rec = match mode {
        GpuMode::Exact => size_of::<ExactPairRec>(),
        GpuMode::Portable => size_of::<PortablePairRec>(),
    } as u64;
    let cap = (max_binding / rec)
        .min(1 << 22)
        .min(WORKGROUP as u64 * limits.max_compute_workgroups_per_dimension as u64)
        .min(limits.max_storage_buffer_binding_size / size_of::<PairIndex>() as u64)
        as usize;
    let mut out = Vec::new();
    match list {
        Some(list) => {
            let mut at = 0;
            while at < list.len() {
                let n = (list.len() - at).min(cap);
                out.push((at as u32, n as u32));
                at += n;
            }
        }
        None => {
            if n_high > cap {
                return Err(Error::Gpu(format!(
                    "{n_high} high triangles are more than one batch of {cap} pairs holds; bake with the tree"
                )));
            }
            let lows_per = (cap / n_high.max(1)).max(1);
            let mut l = 0;
            while l < n_low {
                let n = (n_low - l).min(lows_per);
                out.push((l as u32, (n * n_high) as u32));
                l += n;
            }
        }
    }
    Ok(out)
}

impl Upload {
    pub(crate) fn new(
        gpu: &Gpu,
        mode: GpuMode,
        job: &Job<'_>,
        view_size: u32,
        pair_list: Option<Vec<PairIndex>>,
    ) -> Result<Upload> {
        let setup = job.setup;
        let (width, height) = (setup.width, setup.height);
        let (n_low, n_high) = (setup.projections.len(), job.high.tris.len());
        let view = Viewport::new(view_size, width, height);
        let grid = FixedGrid::new(job.high);
        let (extra_owner, drawn) = fallback::owner_fragments(setup, view.guard);
        let batches = batches(gpu, mode, pair_list.as_deref(), n_low, n_high)?;
        let batch_pairs = batches.iter().map(|b| b.1).max().unwrap_or(1).max(1) as u64;
        let bufs = Buffers::new(gpu, mode, job, &grid, &drawn, &extra_owner, batch_pairs);
        let groups = Groups::new(gpu, mode, &bufs);
        Ok(Upload {
            mode,
            width,
            height,
            n_low,
            view,
            pair_list,
            batches,
            extra_owner,
            bufs,
            groups,
            target: target_view(gpu, width, height),
            params_of: ParamsBlock {
                mode,
                width,
                height,
                cull: job.cull_backfaces as u32,
                n_high: n_high as u32,
                n_low: n_low as u32,
                max_dist: job.max_dist,
                view,
                fixed_exp: grid.exp,
            },
        })
    }

    /// The parameter block of one batch (of every pair when `all`).
    pub(crate) fn params_bytes(&self, first_pair: u32, n_pairs: u32, all: bool) -> Vec<u8> {
        self.params_of.bytes(first_pair, n_pairs, all)
    }
}

impl Buffers {
    fn new(
        gpu: &Gpu,
        mode: GpuMode,
        job: &Job<'_>,
        grid: &FixedGrid,
        drawn: &[bool],
        extra_owner: &[OwnerFragment],
        batch_pairs: u64,
    ) -> Buffers {
        let (low, fixed) = low_records(mode, job, grid, drawn);
        let rec_bytes = match mode {
            GpuMode::Exact => bytes_of::<ExactPairRec>(batch_pairs),
            GpuMode::Portable => bytes_of::<PortablePairRec>(batch_pairs),
        };
        let texels = job.setup.width as usize * job.setup.height as usize;
        let texel_buf = |label: &str, init: u32| {
            storage_buf(gpu, label, bytemuck::cast_slice(&vec![init; texels]))
        };
        // The shader reads past the end of an empty list, so it gets one
        // fragment that matches no texel.
        let extra: &[OwnerFragment] = if extra_owner.is_empty() {
            &[[u32::MAX, 0]]
        } else {
            extra_owner
        };
        use wgpu::BufferUsages as U;
        Buffers {
            params: empty_buf(
                gpu,
                "params",
                size_of::<ExactParams>().max(size_of::<PortableParams>()) as u64,
                U::UNIFORM | U::COPY_DST,
            ),
            low: storage_buf(gpu, "low", &low),
            high: storage_buf(gpu, "high", &high_records(mode, job, grid)),
            ids: storage_buf(gpu, "high ids", bytemuck::cast_slice(&job.high.ids)),
            fixed: storage_buf(gpu, "low fixed", bytemuck::cast_slice(&fixed)),
            extra: storage_buf(gpu, "extra owner", bytemuck::cast_slice(extra)),
            pairs: empty_buf(
                gpu,
                "pairs",
                bytes_of::<PairIndex>(batch_pairs),
                U::STORAGE | U::COPY_DST,
            ),
            recs: empty_buf(gpu, "pair records", rec_bytes, U::STORAGE),
            indirect: empty_buf(
                gpu,
                "indirect draw",
                bytes_of::<DrawIndirect>(1),
                U::STORAGE | U::INDIRECT | U::COPY_DST,
            ),
            owner: texel_buf("owner", NONE),
            cover: texel_buf("cover", 0),
            key_hi: texel_buf("key hi", u32::MAX),
            key_lo: texel_buf("key lo", u32::MAX),
            winner: texel_buf("winner", NONE),
            fallback: storage_buf(
                gpu,
                "fallback",
                bytemuck::cast_slice(&vec![0u32; 1 + 2 * FALLBACK_CAP as usize]),
            ),
        }
    }
}

impl Groups {
    fn new(gpu: &Gpu, mode: GpuMode, b: &Buffers) -> Groups {
        let pipes = gpu.pipelines(mode);
        let bg = |layout: &wgpu::BindGroupLayout, entries: &[wgpu::BindGroupEntry]| {
            gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: None,
                layout,
                entries,
            })
        };
        let keys: Vec<&wgpu::Buffer> = match mode {
            GpuMode::Exact => vec![&b.owner, &b.key_hi, &b.key_lo, &b.winner],
            GpuMode::Portable => vec![&b.owner, &b.key_hi, &b.winner],
        };
        let bake: Vec<_> = keys
            .iter()
            .enumerate()
            .map(|(k, buf)| entry(k as u32, buf))
            .collect();
        Groups {
            group0: bg(
                &pipes.layout0,
                &[
                    entry(0, &b.params),
                    entry(1, &b.low),
                    entry(5, &b.recs),
                    entry(7, &b.fixed),
                ],
            ),
            bake: bg(&pipes.bake1, &bake),
            owner: bg(
                &pipes.owner1,
                &[entry(4, &b.owner), entry(5, &b.cover), entry(6, &b.extra)],
            ),
            setup: bg(
                &pipes.setup_layout,
                &[
                    entry(0, &b.params),
                    entry(1, &b.low),
                    entry(2, &b.high),
                    entry(3, &b.ids),
                    entry(4, &b.pairs),
                    entry(5, &b.recs),
                    entry(6, &b.fallback),
                    entry(7, &b.indirect),
                ],
            ),
        }
    }
}

/// The colour target the passes need but never write.
fn target_view(gpu: &Gpu, width: u32, height: u32) -> wgpu::TextureView {
    gpu.device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("unused target"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}
