//! The GPU backend on wgpu (SPEC 9): the same map as the CPU reference, on
//! the hardware rasterizer.
//!
//! Two modes. [`GpuMode::Exact`] (`gpu-exact`) projects and recomputes every
//! depth in 64-bit shader floats, in the CPU's order of operations, and is
//! bit for bit with the CPU; it needs `SHADER_F64` and `SHADER_INT64`.
//! [`GpuMode::Portable`] (`gpu`) does the same work on any adapter with
//! 32-bit floats for depths and 32-bit integers for the projection, so that
//! corners snap where the CPU's do; it stays within the portable bounds of
//! SPEC 9.
//!
//! Per texel the winner is resolved with 32-bit atomics in fragment
//! shaders, in passes over the same draw: the smallest depth's bits (high
//! word, then low word in the exact mode), then the smallest high index
//! among fragments of that depth. Positions reach the rasterizer already
//! snapped to 1/256 texel, so it rounds nothing; the viewport is the largest
//! the adapter allows, centred on the map, so nothing near the map is
//! clipped. A pair reaching beyond the viewport would be clipped: the
//! set-up pass lists it, and the CPU reference bakes it and
//! merges it in (in practice only UV slivers and vertices far outside the
//! map do that). The pairs come from the culling tree, or from every low
//! and high triangle in batches.

use std::sync::OnceLock;
use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::cpu::{bake_pair, keep_min};
use crate::cull::{Bvh, Octree, Prism, Tree};
use crate::error::{Error, Result};
use crate::input::HighMesh;
use crate::map::TexelMap;
use crate::owner::{LowSetup, NONE};

/// The WGSL modules of the GPU backend, composed from `shaders/`:
/// `(name, source, needs 64-bit floats)`.
#[must_use]
pub fn shaders() -> Vec<(&'static str, String, bool)> {
    let exact = include_str!("../../shaders/exact_common.wgsl");
    let portable = include_str!("../../shaders/portable_common.wgsl");
    // WGSL has no include: the shared parts are appended.
    let index = include_str!("../../shaders/pair_index.wgsl");
    let vertex = include_str!("../../shaders/pair_vertex.wgsl");
    let owner = include_str!("../../shaders/owner.wgsl");
    vec![
        (
            "exact_setup",
            format!(
                "{exact}\n{}\n{index}",
                include_str!("../../shaders/exact_setup.wgsl")
            ),
            true,
        ),
        (
            "exact_raster",
            format!(
                "{exact}\n{}\n{vertex}\n{owner}",
                include_str!("../../shaders/exact_raster.wgsl")
            ),
            true,
        ),
        (
            "portable_setup",
            format!(
                "{portable}\n{}\n{index}",
                include_str!("../../shaders/portable_setup.wgsl")
            ),
            false,
        ),
        (
            "portable_raster",
            format!(
                "{portable}\n{}\n{vertex}\n{owner}",
                include_str!("../../shaders/portable_raster.wgsl")
            ),
            false,
        ),
    ]
}

/// Which arithmetic the GPU bake uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuMode {
    /// 32-bit floats, any adapter; within SPEC 9's portable bounds.
    Portable,
    /// 64-bit floats; bit for bit with the CPU.
    Exact,
}

/// What to install when there is no adapter.
pub const NO_ADAPTER_HELP: &str = "no GPU adapter found (Vulkan, Metal or DX12). \
On Linux without a GPU, install Mesa's software Vulkan driver: \
apt-get install mesa-vulkan-drivers libvulkan1";

/// A device and queue for the GPU backend, with the pipelines built on it.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter it came from.
    pub info: wgpu::AdapterInfo,
    exact: OnceLock<Pipelines>,
    portable: OnceLock<Pipelines>,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Gpu({} on {:?})", self.info.name, self.info.backend)
    }
}

impl Gpu {
    /// Acquires the default adapter (any backend but GL, whose `R32Float`
    /// and storage support the bake cannot rely on) and a device with every
    /// feature the exact mode and the timings can use.
    ///
    /// # Errors
    /// [`Error::Gpu`] saying what to install when there is no adapter.
    pub fn acquire() -> Result<Gpu> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends &= wgpu::Backends::PRIMARY;
        if desc.backends.is_empty() {
            desc.backends = wgpu::Backends::PRIMARY;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("{NO_ADAPTER_HELP} ({e})")))?;
        let wanted = wgpu::Features::SHADER_F64
            | wgpu::Features::SHADER_INT64
            | wgpu::Features::TIMESTAMP_QUERY;
        let features = adapter.features() & wanted;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("dispbake"),
            required_features: features,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| {
            Error::Gpu(format!(
                "cannot open a device on {}: {e}",
                adapter.get_info().name
            ))
        })?;
        Ok(Gpu::from_device(device, queue, adapter.get_info()))
    }

    /// Wraps a device the caller already has. The exact mode needs it to
    /// have `SHADER_F64` and `SHADER_INT64`; GPU time needs `TIMESTAMP_QUERY`.
    #[must_use]
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Gpu {
        Gpu {
            device,
            queue,
            info,
            exact: OnceLock::new(),
            portable: OnceLock::new(),
        }
    }

    /// Whether the exact mode can run on this device.
    #[must_use]
    pub fn supports_exact(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::SHADER_F64 | wgpu::Features::SHADER_INT64)
    }

    /// A one-line description: adapter, backend, driver.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {} {})",
            self.info.name, self.info.backend, self.info.driver, self.info.driver_info
        )
    }

    fn pipelines(&self, mode: GpuMode) -> &Pipelines {
        match mode {
            GpuMode::Exact => self
                .exact
                .get_or_init(|| Pipelines::new(&self.device, mode)),
            GpuMode::Portable => self
                .portable
                .get_or_init(|| Pipelines::new(&self.device, mode)),
        }
    }
}

/// A tree query handing out the `HighMesh` index of each candidate.
type PrismQuery<'q> = dyn Fn(&Prism, &mut dyn FnMut(u32)) + Sync + 'q;

/// Where the pairs come from.
#[derive(Clone, Copy, Debug)]
pub enum GpuPairs<'a> {
    /// The culling tree's candidates, one list for all low triangles.
    Tree(&'a Octree),
    /// The BVH's candidates (the same pairs in another order).
    Bvh(&'a Bvh),
    /// Every low triangle against every high one, in batches.
    All,
}

impl<'a> From<&'a Tree> for GpuPairs<'a> {
    fn from(tree: &'a Tree) -> GpuPairs<'a> {
        match tree {
            Tree::Octree(t) => GpuPairs::Tree(t),
            Tree::Bvh(t) => GpuPairs::Bvh(t),
        }
    }
}

/// Time spent in each stage of a GPU bake.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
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
    /// Pairs reaching beyond the viewport, baked on the CPU.
    pub fallback_pairs: u64,
}

/// A finished GPU bake.
#[derive(Clone, Debug)]
pub struct GpuBake {
    /// The map.
    pub map: TexelMap,
    /// Texels covered by more than one low triangle.
    pub overlap: u64,
    /// Stage timings.
    pub timings: GpuTimings,
}

const LOW_STRIDE: usize = 16;
const PORTABLE_LOW_STRIDE: usize = 37;
/// Bytes of one `PairRec` in each mode's shaders.
const fn rec_bytes(mode: GpuMode) -> u64 {
    match mode {
        GpuMode::Exact => 64,
        GpuMode::Portable => 48,
    }
}
const WORKGROUP: u32 = 64;

/// Twin of `Params` in `shaders/exact_common.wgsl`: keep them in step.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ExactParams {
    width: u32,
    height: u32,
    cull: u32,
    all_pairs: u32,
    n_high: u32,
    first_pair: u32,
    n_pairs: u32,
    guard: u32,
    max_dist: f64,
    view_x0: f32,
    view_y0: f32,
    view_size: f32,
    n_low: u32,
    _pad: [u32; 2],
}

/// Twin of `Params` in `shaders/portable_common.wgsl`: keep them in step.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct PortableParams {
    width: u32,
    height: u32,
    cull: u32,
    all_pairs: u32,
    n_high: u32,
    first_pair: u32,
    n_pairs: u32,
    n_low: u32,
    max_dist: f32,
    view_x0: f32,
    view_y0: f32,
    view_size: f32,
    fixed_exp: i32,
    guard: u32,
    _pad: [u32; 2],
}

/// The integer projection of the portable mode (shaders/portable_setup.wgsl):
/// world positions as 64-bit integers times `2^-exp`, so that differences
/// are exact, with `|position| < 2^61`. The shader projects `P - origin`,
/// with the origin at the centre of the high mesh's box: the rows' rounding
/// then scales with the high mesh's extent, not with how far a low
/// triangle's `P0` lies from it.
struct FixedGrid {
    exp: i32,
    /// The high mesh's box centre, on the grid.
    origin: DVec3,
}

impl FixedGrid {
    fn new(high: &HighMesh, setup: &LowSetup) -> FixedGrid {
        let (lo, hi) = high.bounds;
        let mut big = lo
            .iter()
            .chain(&hi)
            .fold(0f64, |m, &c| m.max((c as f64).abs()));
        for lp in setup.projections.iter().flatten() {
            big = big.max(lp.p0.abs().max_element());
        }
        // |c| < 2^(e + 1) <= 2^61 after scaling by 2^(60 - e).
        let exp = if big > 0.0 { 60 - exponent(big) } else { 0 };
        let centre = (DVec3::from(lo.map(f64::from)) + DVec3::from(hi.map(f64::from))) * 0.5;
        let on_grid = |c: f64| (c * pow2(exp)).round_ties_even() * pow2(-exp);
        FixedGrid {
            exp,
            origin: DVec3::new(on_grid(centre.x), on_grid(centre.y), on_grid(centre.z)),
        }
    }

    /// A coordinate as two's complement limbs, low first.
    fn limbs(&self, c: f64) -> [u32; 2] {
        let q = (c * pow2(self.exp)).round_ties_even() as i64;
        [q as u32, (q >> 32) as u32]
    }

    /// The shader's record of one low triangle (`LOW_STRIDE` words).
    fn low_record(&self, lp: &crate::projection::LowProjection, out: &mut [u32]) {
        for (k, c) in self.origin.to_array().into_iter().enumerate() {
            out[2 * k..2 * k + 2].copy_from_slice(&self.limbs(c));
        }
        for (k, c) in lp.n.to_array().into_iter().enumerate() {
            out[6 + k] = (c as f32).to_bits();
        }
        // The projection at the origin, in f64: S0 + r . (origin - P0).
        let to_origin = self.origin - lp.p0;
        for (row, (r, s0)) in [(lp.rx, lp.s[0].x), (lp.ry, lp.s[0].y)]
            .into_iter()
            .enumerate()
        {
            let s_origin = s0 + r.dot(to_origin);
            // The row in units (1/256 texel) per world unit, as 31-bit
            // integers times 2^-f and the remainder as 31-bit integers
            // times 2^-(f + 31) (the row to 62 bits: a sliver's rows reach
            // millions of units per world unit, and 31 bits of them moved
            // corners by a hundredth of a unit); products carry exp + f
            // fraction bits, shifted down to 32.
            let r = r * 256.0;
            let big = r.abs().max_element();
            let mut f = if big > 0.0 { 30 - exponent(big) } else { 0 };
            // Only for a row beyond 2^(exp - 2) units per world unit, that
            // is never for triangles that f32 positions can tell apart.
            f = f.max(32 - self.exp);
            for (k, c) in r.to_array().into_iter().enumerate() {
                let scaled = c * pow2(f);
                let m = scaled.round_ties_even();
                out[9 + 3 * row + k] = (m.clamp(-(i32::MAX as f64), i32::MAX as f64) as i32) as u32;
                // Exact: |scaled - m| <= 1/2 when m is not clamped.
                let rest = ((scaled - m) * pow2(31)).round_ties_even();
                out[31 + 3 * row + k] =
                    (rest.clamp(-(i32::MAX as f64), i32::MAX as f64) as i32) as u32;
            }
            out[15 + row] = (self.exp + f - 32).clamp(0, 95) as u32;
            out[17 + 3 * row..20 + 3 * row].copy_from_slice(&limbs96(s_origin * 256.0));
        }
        out[23] = 1;
        // N as a third row, for the height c = N . (P - origin) + N .
        // (origin - P0); no screen offset.
        let big = lp.n.abs().max_element();
        let f = (if big > 0.0 { 30 - exponent(big) } else { 0 }).max(32 - self.exp);
        for (k, c) in lp.n.to_array().into_iter().enumerate() {
            let m = (c * pow2(f)).round_ties_even();
            out[24 + k] = (m.clamp(-(i32::MAX as f64), i32::MAX as f64) as i32) as u32;
        }
        out[27] = (self.exp + f - 32).clamp(0, 95) as u32;
        out[28..31].copy_from_slice(&limbs96(lp.n.dot(to_origin)));
    }
}

/// `x` times `2^32`, rounded to even, as 96-bit two's complement limbs
/// (low first), saturated at `2^95`: beyond it a value is far outside any
/// viewport or depth range anyway.
fn limbs96(x: f64) -> [u32; 3] {
    let limit = (1i128 << 95) - 1;
    let s = ((x * pow2(32)).round_ties_even() as i128).clamp(-limit, limit);
    [s as u32, (s >> 32) as u32, (s >> 64) as u32]
}

/// `floor(log2(x))` of a positive finite `x`.
fn exponent(x: f64) -> i32 {
    x.log2().floor() as i32
}

/// `2^e` for any `e` of an `f64` exponent's range.
fn pow2(e: i32) -> f64 {
    2f64.powi(e)
}

struct Pipelines {
    layout0: wgpu::BindGroupLayout,
    bake1: wgpu::BindGroupLayout,
    owner1: wgpu::BindGroupLayout,
    setup_layout: wgpu::BindGroupLayout,
    setup: wgpu::ComputePipeline,
    owner: wgpu::RenderPipeline,
    apply_owner: wgpu::ComputePipeline,
    /// The depth passes, in order.
    passes: Vec<wgpu::RenderPipeline>,
}

fn storage(binding: u32, vis: wgpu::ShaderStages, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: vis,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform(binding: u32, vis: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: vis,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Pipelines {
    fn new(device: &wgpu::Device, mode: GpuMode) -> Pipelines {
        use wgpu::ShaderStages as S;
        let raster = S::VERTEX | S::FRAGMENT;
        let module = |name: &str, src: String| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            })
        };
        let bgl = |label: &str, entries: &[wgpu::BindGroupLayoutEntry]| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries,
            })
        };
        let sources: Vec<String> = shaders().into_iter().map(|(_, s, _)| s).collect();
        let (setup_src, raster_src, name) = match mode {
            GpuMode::Exact => (&sources[0], &sources[1], "exact"),
            GpuMode::Portable => (&sources[2], &sources[3], "portable"),
        };
        // Both modes bind the same buffers but the depth keys: two words
        // of f64 bits in the exact mode, one of f32 bits in the portable.
        let layout0 = bgl(
            name,
            &[
                uniform(0, raster),
                storage(1, raster, true),
                storage(5, raster, true),
                storage(7, raster, true),
            ],
        );
        let keys: &[u32] = match mode {
            GpuMode::Exact => &[1, 2, 3],
            GpuMode::Portable => &[1, 2],
        };
        let bake1_entries: Vec<_> = std::iter::once(storage(0, S::FRAGMENT, true))
            .chain(keys.iter().map(|&b| storage(b, S::FRAGMENT, false)))
            .collect();
        let bake1 = bgl(name, &bake1_entries);
        let owner1 = bgl(
            name,
            &[
                storage(4, S::FRAGMENT | S::COMPUTE, false),
                storage(5, S::FRAGMENT | S::COMPUTE, false),
                storage(6, S::COMPUTE, true),
            ],
        );
        let setup_bgl = bgl(
            name,
            &[
                uniform(0, S::COMPUTE),
                storage(1, S::COMPUTE, true),
                storage(2, S::COMPUTE, true),
                storage(3, S::COMPUTE, true),
                storage(4, S::COMPUTE, true),
                storage(5, S::COMPUTE, false),
                storage(6, S::COMPUTE, false),
                storage(7, S::COMPUTE, false),
            ],
        );
        let setup_module = module(name, setup_src.clone());
        let setup_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(name),
            bind_group_layouts: &[Some(&setup_bgl)],
            immediate_size: 0,
        });
        let setup = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(name),
            layout: Some(&setup_layout),
            module: &setup_module,
            entry_point: Some("setup"),
            compilation_options: Default::default(),
            cache: None,
        });
        let raster_module = module(name, raster_src.clone());
        let layout = |second: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &[Some(&layout0), Some(second)],
                immediate_size: 0,
            })
        };
        let bake_layout = layout(&bake1);
        let owner_layout = layout(&owner1);
        let render = |vs: &str, fs: &str, layout: &wgpu::PipelineLayout| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(fs),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module: &raster_module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: None,
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &raster_module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: wgpu::TextureFormat::R8Unorm,
                        blend: None,
                        write_mask: wgpu::ColorWrites::empty(),
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let owner = render("vs_owner", "fs_owner", &owner_layout);
        let fragments: &[&str] = match mode {
            GpuMode::Exact => &["fs_hi", "fs_lo", "fs_win"],
            GpuMode::Portable => &["fs_key", "fs_win"],
        };
        let passes = fragments
            .iter()
            .map(|f| render("vs_pairs", f, &bake_layout))
            .collect();
        let apply_owner = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("apply owner"),
            layout: Some(&owner_layout),
            module: &raster_module,
            entry_point: Some("apply_owner"),
            compilation_options: Default::default(),
            cache: None,
        });
        Pipelines {
            layout0,
            bake1,
            owner1,
            setup_layout: setup_bgl,
            setup,
            owner,
            apply_owner,
            passes,
        }
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// The largest power of two no larger than `n`.
fn floor_pow2(n: u32) -> u32 {
    1 << (31 - n.max(1).leading_zeros())
}

/// Bakes on the GPU.
///
/// # Errors
/// [`Error::Gpu`] when the device lacks what `mode` needs, when the map does
/// not fit the device's limits, or when the device fails.
#[allow(clippy::too_many_arguments)]
pub fn bake(
    gpu: &Gpu,
    mode: GpuMode,
    high: &HighMesh,
    setup: &LowSetup,
    pairs: GpuPairs<'_>,
    max_dist: f64,
    cull_backfaces: bool,
) -> Result<GpuBake> {
    if mode == GpuMode::Exact && !gpu.supports_exact() {
        return Err(Error::Gpu(format!(
            "the exact mode needs 64-bit shader floats and integers (SHADER_F64, SHADER_INT64), which {} lacks; use the portable mode",
            gpu.describe()
        )));
    }
    let device = &gpu.device;
    let limits = device.limits();
    let (width, height) = (setup.width, setup.height);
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
    let pipes = gpu.pipelines(mode);
    let mut timings = GpuTimings::default();

    // Pairs from the tree, on the CPU, ordered by low then by tree order.
    let start = Instant::now();
    let n_low = setup.projections.len();
    let n_high = high.tris.len();
    let scale = high.coordinate_bound();
    let list = |query: &PrismQuery| -> Vec<[u32; 2]> {
        let lists: Vec<Vec<[u32; 2]>> = (0..n_low)
            .into_par_iter()
            .map(|i| {
                let mut v = Vec::new();
                if let (Ok(lp), Some(_)) = (&setup.projections[i], setup.rects[i]) {
                    query(&Prism::new(lp, max_dist, scale), &mut |k| {
                        v.push([i as u32, k]);
                    });
                }
                v
            })
            .collect();
        lists.concat()
    };
    let pair_list: Option<Vec<[u32; 2]>> = match pairs {
        GpuPairs::All => None,
        GpuPairs::Tree(tree) => Some(list(&|prism, f| tree.query(prism, |_, k| f(k)))),
        GpuPairs::Bvh(tree) => Some(list(&|prism, f| tree.query(prism, |_, k| f(k)))),
    };
    timings.culling_ms = ms(start);

    // Upload.
    let start = Instant::now();
    let half_view = (view / 2) as f32;
    let view_x0 = width as f32 / 2.0 - half_view;
    let view_y0 = height as f32 / 2.0 - half_view;
    // Inside the viewport, with a texel to spare: |snapped| <= guard.
    let guard_texels = view / 2 - width.max(height).div_ceil(2) - 1;
    let guard = guard_texels as i64 * 256;
    let mut extra_owner: Vec<[u32; 2]> = Vec::new();
    // Whether the owner pass draws low triangle i; one reaching beyond the
    // viewport would be clipped, so the CPU rasterizes its owner fragments.
    let drawn_by_gpu =
        |lp: &crate::projection::LowProjection, i: usize, extra: &mut Vec<[u32; 2]>| {
            let inside = lp.snapped.iter().flatten().all(|c| c.abs() <= guard);
            if !inside {
                if let Some(r) = setup.rects[i] {
                    lp.setup
                        .scan(&r, |x, y, _| extra.push([y * width + x, i as u32]));
                }
            }
            inside
        };
    let storage_buf = |label: &str, contents: &[u8]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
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
    };
    let fixed = FixedGrid::new(high, setup);
    // The owner pass draws each low triangle at its CPU-snapped corners;
    // one it must not draw gets three equal corners.
    let mut low_fixed = vec![[0i32; 2]; n_low * 3];
    for (i, p) in setup.projections.iter().enumerate() {
        if let Ok(lp) = p {
            if drawn_by_gpu(lp, i, &mut extra_owner) {
                for (j, v) in lp.snapped.iter().enumerate() {
                    low_fixed[3 * i + j] = [v[0] as i32, v[1] as i32];
                }
            }
        }
    }
    let low_buf = match mode {
        GpuMode::Exact => {
            let mut data = vec![0f64; n_low * LOW_STRIDE];
            for (i, p) in setup.projections.iter().enumerate() {
                if let Ok(lp) = p {
                    data[i * LOW_STRIDE..i * LOW_STRIDE + 15].copy_from_slice(&[
                        lp.p0.x, lp.p0.y, lp.p0.z, lp.rx.x, lp.rx.y, lp.rx.z, lp.ry.x, lp.ry.y,
                        lp.ry.z, lp.n.x, lp.n.y, lp.n.z, lp.s[0].x, lp.s[0].y, 1.0,
                    ]);
                }
            }
            storage_buf("low", bytemuck::cast_slice(&data))
        }
        GpuMode::Portable => {
            let mut data = vec![0u32; n_low * PORTABLE_LOW_STRIDE];
            for (i, p) in setup.projections.iter().enumerate() {
                if let Ok(lp) = p {
                    let d = &mut data[i * PORTABLE_LOW_STRIDE..(i + 1) * PORTABLE_LOW_STRIDE];
                    fixed.low_record(lp, d);
                }
            }
            storage_buf("low", bytemuck::cast_slice(&data))
        }
    };
    let high_buf = match mode {
        GpuMode::Exact => {
            let flat: Vec<f32> = high.tris.iter().flatten().flatten().copied().collect();
            storage_buf("high", bytemuck::cast_slice(&flat))
        }
        GpuMode::Portable => {
            let flat: Vec<[u32; 2]> = high
                .tris
                .par_iter()
                .flat_map_iter(|t| t.iter().flatten().map(|&c| fixed.limbs(c as f64)))
                .collect();
            storage_buf("high", bytemuck::cast_slice(&flat))
        }
    };
    let ids_buf = storage_buf("high ids", bytemuck::cast_slice(&high.ids));
    let fixed_buf = storage_buf("low fixed", bytemuck::cast_slice(&low_fixed));
    let texel_buf = |label: &str, init: u32| {
        storage_buf(label, bytemuck::cast_slice(&vec![init; texels as usize]))
    };
    let owner_buf = texel_buf("owner", NONE);
    let cover_buf = texel_buf("cover", 0);
    let key_hi = texel_buf("key hi", u32::MAX);
    let key_lo = texel_buf("key lo", u32::MAX);
    let win_buf = texel_buf("winner", NONE);
    let extra_buf = storage_buf(
        "extra owner",
        bytemuck::cast_slice(if extra_owner.is_empty() {
            &[[u32::MAX, 0u32]][..]
        } else {
            &extra_owner
        }),
    );

    // Batches: as many pairs as the bindings hold.
    let max_binding = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size.min(u32::MAX as u64));
    let cap = (max_binding / rec_bytes(mode))
        .min(1 << 22)
        .min(WORKGROUP as u64 * limits.max_compute_workgroups_per_dimension as u64)
        as usize;
    let cap = cap.min((limits.max_storage_buffer_binding_size / 8) as usize);
    let mut batches: Vec<(u32, u32)> = Vec::new(); // (first, count): pair offset, or first low in All
    match &pair_list {
        Some(list) => {
            let mut at = 0;
            while at < list.len() {
                let n = (list.len() - at).min(cap);
                batches.push((at as u32, n as u32));
                at += n;
            }
        }
        None => {
            let lows_per = (cap / n_high.max(1)).max(1);
            if n_high > cap {
                return Err(Error::Gpu(format!(
                    "{n_high} high triangles are more than one batch of {cap} pairs holds; bake with the tree"
                )));
            }
            let mut l = 0;
            while l < n_low {
                let n = (n_low - l).min(lows_per);
                batches.push((l as u32, (n * n_high) as u32));
                l += n;
            }
        }
    }
    let batch_pairs = batches.iter().map(|b| b.1).max().unwrap_or(1).max(1) as u64;
    timings.pairs = batches.iter().map(|b| b.1 as u64).sum();
    timings.batches = batches.len() as u32;
    let pairs_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("pairs"),
        size: batch_pairs * 8,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let recs_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("pair records"),
        size: batch_pairs * rec_bytes(mode),
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    const FALLBACK_CAP: u64 = 1 << 16;
    let fallback_buf = storage_buf(
        "fallback",
        bytemuck::cast_slice(&vec![0u32; (1 + 2 * FALLBACK_CAP) as usize]),
    );
    let indirect_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("indirect draw"),
        size: 16,
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::INDIRECT
            | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let params_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("params"),
        size: 64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let target = device.create_texture(&wgpu::TextureDescriptor {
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
    });
    let target_view = target.create_view(&Default::default());
    let bg = |layout: &wgpu::BindGroupLayout, entries: &[wgpu::BindGroupEntry]| {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout,
            entries,
        })
    };
    let group0 = bg(
        &pipes.layout0,
        &[
            entry(0, &params_buf),
            entry(1, &low_buf),
            entry(5, &recs_buf),
            entry(7, &fixed_buf),
        ],
    );
    let bake_group = match mode {
        GpuMode::Exact => bg(
            &pipes.bake1,
            &[
                entry(0, &owner_buf),
                entry(1, &key_hi),
                entry(2, &key_lo),
                entry(3, &win_buf),
            ],
        ),
        GpuMode::Portable => bg(
            &pipes.bake1,
            &[entry(0, &owner_buf), entry(1, &key_hi), entry(2, &win_buf)],
        ),
    };
    let owner_group = bg(
        &pipes.owner1,
        &[
            entry(4, &owner_buf),
            entry(5, &cover_buf),
            entry(6, &extra_buf),
        ],
    );
    let setup_group = bg(
        &pipes.setup_layout,
        &[
            entry(0, &params_buf),
            entry(1, &low_buf),
            entry(2, &high_buf),
            entry(3, &ids_buf),
            entry(4, &pairs_buf),
            entry(5, &recs_buf),
            entry(6, &fallback_buf),
            entry(7, &indirect_buf),
        ],
    );
    let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
    let query_set = timestamps.then(|| {
        device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        })
    });
    let params_bytes = |first: u32, n_pairs: u32, all: bool| -> Vec<u8> {
        match mode {
            GpuMode::Exact => bytemuck::bytes_of(&ExactParams {
                width,
                height,
                cull: cull_backfaces as u32,
                all_pairs: all as u32,
                n_high: n_high as u32,
                first_pair: first,
                n_pairs,
                guard: guard as u32,
                max_dist,
                view_x0,
                view_y0,
                view_size: view as f32,
                n_low: n_low as u32,
                _pad: [0; 2],
            })
            .to_vec(),
            GpuMode::Portable => bytemuck::bytes_of(&PortableParams {
                width,
                height,
                cull: cull_backfaces as u32,
                all_pairs: all as u32,
                n_high: n_high as u32,
                first_pair: first,
                n_pairs,
                n_low: n_low as u32,
                max_dist: max_dist as f32,
                view_x0,
                view_y0,
                view_size: view as f32,
                fixed_exp: fixed.exp,
                guard: guard as u32,
                _pad: [0; 2],
            })
            .to_vec(),
        }
    };
    timings.upload_ms = ms(start);

    let start = Instant::now();
    let view_rect = [view_x0, view_y0, view as f32];
    // The owner pass.
    gpu.queue
        .write_buffer(&params_buf, 0, &params_bytes(0, 0, false));
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = begin_pass(
            &mut enc,
            &target_view,
            "owner",
            query_set.as_ref().map(|q| wgpu::RenderPassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: Some(0),
                end_of_pass_write_index: None,
            }),
            view_rect,
            width,
            height,
        );
        pass.set_pipeline(&pipes.owner);
        pass.set_bind_group(0, &group0, &[]);
        pass.set_bind_group(1, &owner_group, &[]);
        pass.draw(0..(n_low * 3) as u32, 0..1);
    }
    if !extra_owner.is_empty() {
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipes.apply_owner);
            pass.set_bind_group(0, &group0, &[]);
            pass.set_bind_group(1, &owner_group, &[]);
            let groups = (extra_owner.len() as u32).div_ceil(WORKGROUP);
            // Rows of 65535 workgroups, as the shaders index them.
            let max = 65535;
            pass.dispatch_workgroups(groups.min(max), groups.div_ceil(max), 1);
        }
    }
    gpu.queue.submit([enc.finish()]);
    for (b, &(first, count)) in batches.iter().enumerate() {
        let all = pair_list.is_none();
        if let Some(list) = &pair_list {
            gpu.queue.write_buffer(
                &pairs_buf,
                0,
                bytemuck::cast_slice(&list[first as usize..(first + count) as usize]),
            );
        }
        gpu.queue
            .write_buffer(&params_buf, 0, &params_bytes(first, count, all));
        gpu.queue
            .write_buffer(&indirect_buf, 0, bytemuck::cast_slice(&[0u32, 1, 0, 0]));
        let mut enc = device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipes.setup);
            pass.set_bind_group(0, &setup_group, &[]);
            pass.dispatch_workgroups(count.div_ceil(WORKGROUP), 1, 1);
        }
        let last_batch = b + 1 == batches.len();
        for (k, pipe) in pipes.passes.iter().enumerate() {
            let last = last_batch && k + 1 == pipes.passes.len();
            let ts = query_set
                .as_ref()
                .filter(|_| last)
                .map(|q| wgpu::RenderPassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: None,
                    end_of_pass_write_index: Some(1),
                });
            let mut pass = begin_pass(
                &mut enc,
                &target_view,
                "depth",
                ts,
                view_rect,
                width,
                height,
            );
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, &group0, &[]);
            pass.set_bind_group(1, &bake_group, &[]);
            pass.draw_indirect(&indirect_buf, 0);
        }
        gpu.queue.submit([enc.finish()]);
    }
    if batches.is_empty() && timestamps {
        // Close the measurement with an empty pass.
        let mut enc = device.create_command_encoder(&Default::default());
        drop(begin_pass(
            &mut enc,
            &target_view,
            "end",
            query_set.as_ref().map(|q| wgpu::RenderPassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: None,
                end_of_pass_write_index: Some(1),
            }),
            view_rect,
            width,
            height,
        ));
        gpu.queue.submit([enc.finish()]);
    }
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::Gpu(format!("device lost: {e}")))?;
    timings.gpu_ms = ms(start);

    // Read back.
    let start = Instant::now();
    let mut reads: Vec<&wgpu::Buffer> = vec![
        &owner_buf,
        &cover_buf,
        &key_hi,
        &key_lo,
        &win_buf,
        &fallback_buf,
    ];
    let ts_buf = query_set.as_ref().map(|q| {
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let mut enc = device.create_command_encoder(&Default::default());
        enc.resolve_query_set(q, 0..2, &resolve, 0);
        gpu.queue.submit([enc.finish()]);
        resolve
    });
    if let Some(t) = &ts_buf {
        reads.push(t);
    }
    let data = read_buffers(gpu, &reads)?;
    let words = |k: usize| -> &[u32] { bytemuck::cast_slice(&data[k]) };
    if ts_buf.is_some() {
        let t: &[u64] = bytemuck::cast_slice(&data[data.len() - 1]);
        if t[1] > t[0] {
            timings.gpu_ms = (t[1] - t[0]) as f64 * gpu.queue.get_timestamp_period() as f64 * 1e-6;
            timings.gpu_timestamps = true;
        }
    }
    let owner: Vec<u32> = words(0)[..texels as usize].to_vec();
    let overlap = words(1)[..texels as usize]
        .iter()
        .filter(|&&c| c > 1)
        .count() as u64;
    let (hi, lo, win) = (words(2), words(3), words(4));
    let mut winner: Vec<u32> = win[..texels as usize].to_vec();
    let mut depth: Vec<f64> = (0..texels as usize)
        .into_par_iter()
        .map(|t| match (winner[t] != NONE, mode) {
            (false, _) => f64::NAN,
            (true, GpuMode::Exact) => f64::from_bits(((hi[t] as u64) << 32) | lo[t] as u64),
            (true, GpuMode::Portable) => f32::from_bits(hi[t]) as f64,
        })
        .collect();
    {
        let fb = words(5);
        let count = fb[0] as u64;
        if count > FALLBACK_CAP {
            return Err(Error::Gpu(format!(
                "{count} pairs reach beyond the viewport, more than the {FALLBACK_CAP} the GPU path hands to the CPU"
            )));
        }
        timings.fallback_pairs = count;
        for e in fb[1..1 + 2 * count as usize].chunks_exact(2) {
            let (i, k) = (e[0] as usize, e[1] as usize);
            if let (Ok(lp), Some(rect)) = (&setup.projections[i], setup.rects[i]) {
                let h = high.ids[k];
                bake_pair(
                    lp,
                    i as u32,
                    &rect,
                    &high.tris[k],
                    max_dist,
                    cull_backfaces,
                    width,
                    &owner,
                    |t, z| {
                        keep_min(&mut depth[t], &mut winner[t], z, h);
                    },
                );
            }
        }
    }
    timings.readback_ms = ms(start);
    Ok(GpuBake {
        map: TexelMap {
            width,
            height,
            max_dist,
            owner: std::sync::Arc::new(owner),
            winner,
            depth,
        },
        overlap,
        timings,
    })
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

/// A render pass over the map with the viewport centred on it.
fn begin_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    target: &wgpu::TextureView,
    label: &str,
    ts: Option<wgpu::RenderPassTimestampWrites<'_>>,
    view: [f32; 3],
    width: u32,
    height: u32,
) -> wgpu::RenderPass<'e> {
    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: target,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                store: wgpu::StoreOp::Discard,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: ts,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_viewport(view[0], view[1], view[2], view[2], 0.0, 1.0);
    pass.set_scissor_rect(0, 0, width, height);
    pass
}

/// Copies buffers to mappable ones and reads them.
fn read_buffers(gpu: &Gpu, bufs: &[&wgpu::Buffer]) -> Result<Vec<Vec<u8>>> {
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
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::Gpu(format!("device lost: {e}")))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{Mesh, Pair};
    use crate::raster::snap;

    /// The shader's integer projection, in `i128`.
    fn snap_like_the_shader(rec: &[u32], high: [u32; 6], row: usize) -> i64 {
        let word = |i: usize| rec[i];
        let fixed = |lo: u32, hi: u32| ((hi as u64) << 32 | lo as u64) as i64 as i128;
        let mut acc: i128 = 0;
        let mut rest: i128 = 0;
        for c in 0..3 {
            let d = fixed(high[2 * c], high[2 * c + 1]) - fixed(word(2 * c), word(2 * c + 1));
            acc += word(9 + 3 * row + c) as i32 as i128 * d;
            rest += word(31 + 3 * row + c) as i32 as i128 * d;
        }
        acc += rest >> 31;
        let s0 = (word(17 + 3 * row) as i128)
            | (word(18 + 3 * row) as i128) << 32
            | ((word(19 + 3 * row) as i32 as i128) << 64);
        let v = (acc >> word(15 + row)) + s0;
        let (int, frac) = (v >> 32, v & 0xffff_ffff);
        let up = frac > 1 << 31 || (frac == 1 << 31 && int & 1 == 1);
        (int + up as i128) as i64
    }

    #[test]
    fn the_portable_integer_projection_snaps_as_the_cpu() {
        let (high, low) = crate::samples::random_pair(7, 40, 200);
        let pair = Pair::new(&high, &low).unwrap();
        let setup = LowSetup::new(&pair.low, 64, 64);
        let grid = FixedGrid::new(&pair.high, &setup);
        let (mut same, mut all) = (0, 0);
        for lp in setup.projections.iter().flatten() {
            let mut rec = [0u32; PORTABLE_LOW_STRIDE];
            grid.low_record(lp, &mut rec);
            for t in &pair.high.tris {
                for p in t {
                    let mut h = [0u32; 6];
                    for c in 0..3 {
                        h[2 * c..2 * c + 2].copy_from_slice(&grid.limbs(p[c] as f64));
                    }
                    let (x, y, _) = lp.project(*p);
                    for (row, s) in [x, y].into_iter().enumerate() {
                        all += 1;
                        same += (snap(s).unwrap() == snap_like_the_shader(&rec, h, row)) as u32;
                    }
                }
            }
        }
        assert_eq!(same, all);
    }

    /// Low triangles with a corner a thousand units from the high mesh and
    /// UVs hundreds of maps wide (fuzz finds): the rows' rounding times
    /// `P - P0` was a sixtieth of a snap unit and moved 0.5% of the
    /// corners; projected from the high mesh's centre it stays far below.
    /// Slivers whose narrow side spans hundreds of maps have rows of
    /// millions of units per world unit, beyond what 31 bits hold.
    #[test]
    fn a_low_triangle_far_from_the_high_mesh_snaps_as_the_cpu() {
        let (high, _) = crate::samples::random_pair(3, 20, 400);
        let mut rng = crate::samples::Rng::new(5);
        let mut low = Mesh {
            source: "far corners".into(),
            positions: Vec::new(),
            uvs: Some(Vec::new()),
            triangles: Vec::new(),
        };
        for t in 0..20u32 {
            let far = rng.range(300.0, 3000.0) as f32;
            let (x, y) = (rng.range(0.0, 1.0) as f32, rng.range(0.0, 1.0) as f32);
            low.positions
                .extend([[far, far, far], [x, y, 0.0], [x + 0.5, y, 0.0]]);
            let uv = low.uvs.as_mut().unwrap();
            // Half of them slivers whose narrow side spans hundreds of maps.
            let side = if t % 2 == 0 { 0.5 } else { far / 2.0 };
            uv.extend([[far, far], [0.0, side], [0.0, 0.0]]);
            low.triangles.push([3 * t, 3 * t + 1, 3 * t + 2]);
        }
        let pair = Pair::new(&high, &low).unwrap();
        let setup = LowSetup::new(&pair.low, 91, 91);
        let grid = FixedGrid::new(&pair.high, &setup);
        let (mut bad, mut all) = (0, 0);
        for lp in setup.projections.iter().flatten() {
            let mut rec = [0u32; PORTABLE_LOW_STRIDE];
            grid.low_record(lp, &mut rec);
            for p in pair.high.tris.iter().flatten() {
                let mut h = [0u32; 6];
                for c in 0..3 {
                    h[2 * c..2 * c + 2].copy_from_slice(&grid.limbs(p[c] as f64));
                }
                let (x, y, _) = lp.project(*p);
                for (row, s) in [x, y].into_iter().enumerate() {
                    all += 1;
                    let tie = ((s * 256.0).fract().abs() - 0.5).abs() < 1e-6;
                    bad += (snap(s).unwrap() != snap_like_the_shader(&rec, h, row) && !tie) as u32;
                }
            }
        }
        assert!(all > 40_000, "{all} corners");
        assert_eq!(bad, 0, "{bad} of {all} corners snap elsewhere");
    }

    /// The shader's own projection, run as a compute pass: for every high
    /// corner `k`, both snapped coordinates against low record 0.
    const PROBE: &str = "
@group(0) @binding(9) var<storage, read_write> probe_out: array<f32>;
@compute @workgroup_size(1)
fn probe(@builtin(global_invocation_id) gid: vec3<u32>) {
    var d: array<vec2<u32>, 3>;
    for (var c = 0u; c < 3u; c++) {
        d[c] = sub64(fixed_corner(gid.x, 0u, c), vec2<u32>(low[2u * c], low[2u * c + 1u]));
    }
    probe_out[2u * gid.x] = f32(snap_row(0u, 0u, d));
    probe_out[2u * gid.x + 1u] = f32(snap_row(0u, 1u, d));
}
";

    fn probe_pipeline(device: &wgpu::Device) -> wgpu::ComputePipeline {
        let src = format!("{}\n{PROBE}", shaders()[2].1);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("probe"),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: None,
            layout: None,
            module: &module,
            entry_point: Some("probe"),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    fn run_probe(
        gpu: &Gpu,
        pipe: &wgpu::ComputePipeline,
        rec: &[u32],
        highs: &[[u32; 18]],
    ) -> Vec<f32> {
        let device = &gpu.device;
        let buf = |data: &[u8], usage| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: data,
                usage,
            })
        };
        use wgpu::BufferUsages as U;
        let low = buf(bytemuck::cast_slice(rec), U::STORAGE);
        let high = buf(bytemuck::cast_slice(highs), U::STORAGE);
        let out = buf(&vec![0u8; highs.len() * 8], U::STORAGE | U::COPY_SRC);
        let params = PortableParams {
            guard: i32::MAX as u32,
            ..bytemuck::Zeroable::zeroed()
        };
        let params = buf(bytemuck::bytes_of(&params), U::UNIFORM);
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipe.get_bind_group_layout(0),
            entries: &[
                entry(0, &params),
                entry(1, &low),
                entry(2, &high),
                entry(9, &out),
            ],
        });
        let mut enc = device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(highs.len() as u32, 1, 1);
        }
        gpu.queue.submit([enc.finish()]);
        let bytes = read_buffers(gpu, &[&out]).unwrap().remove(0);
        bytemuck::cast_slice(&bytes).to_vec()
    }

    #[test]
    fn the_portable_shader_snaps_as_the_cpu() {
        let gpu = match Gpu::acquire() {
            Ok(g) => g,
            Err(e) if std::env::var_os("DISPBAKE_NO_GPU").is_some() => {
                eprintln!("SKIPPED: no GPU and DISPBAKE_NO_GPU is set ({e})");
                return;
            }
            Err(e) => panic!("{e}"),
        };
        let (high, low) = crate::samples::random_pair(11, 30, 300);
        let pair = Pair::new(&high, &low).unwrap();
        let setup = LowSetup::new(&pair.low, 256, 256);
        let grid = FixedGrid::new(&pair.high, &setup);
        let highs: Vec<[u32; 18]> = pair
            .high
            .tris
            .iter()
            .map(|t| {
                let mut h = [0u32; 18];
                for c in 0..3 {
                    h[2 * c..2 * c + 2].copy_from_slice(&grid.limbs(t[0][c] as f64));
                }
                h
            })
            .collect();
        // The shader computes exactly what the emulation does; the CPU's
        // f64 may differ from both only within its rounding of a tie.
        let (mut bad, mut near_ties, mut all) = (Vec::new(), 0, 0);
        let pipe = probe_pipeline(&gpu.device);
        for lp in setup.projections.iter().flatten() {
            let mut rec = vec![0u32; PORTABLE_LOW_STRIDE];
            grid.low_record(lp, &mut rec);
            let got = run_probe(&gpu, &pipe, &rec, &highs);
            for (k, t) in pair.high.tris.iter().enumerate() {
                let (x, y, _) = lp.project(t[0]);
                for (row, s) in [x, y].into_iter().enumerate() {
                    all += 1;
                    let (cpu, shader) = (snap(s).unwrap(), got[2 * k + row] as i64);
                    let emulated =
                        snap_like_the_shader(&rec, highs[k][..6].try_into().unwrap(), row);
                    let tie = ((s * 256.0).fract().abs() - 0.5).abs() < 1e-6;
                    if shader != emulated || (cpu != shader && !tie) {
                        bad.push((k, row, cpu, shader, emulated));
                    }
                    near_ties += (cpu != shader) as u32;
                }
            }
        }
        assert!(
            bad.is_empty(),
            "(corner, row, cpu, shader, emulated): {bad:?}"
        );
        assert!(
            near_ties * 10_000 < all,
            "{near_ties} of {all} differ at ties"
        );
    }
}
