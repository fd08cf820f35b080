//! The shader modules, composed from `shaders/`, and the pipelines of each
//! mode: a compute set-up pass, the owner pass (and its CPU-fragment
//! compute pass), and the depth passes.

use crate::backend::GpuMode;

/// One WGSL module of the GPU backend.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shader {
    /// The exact mode's set-up pass (projection and compaction).
    ExactSetup,
    /// The exact mode's owner and depth passes.
    ExactRaster,
    /// The portable mode's set-up pass.
    PortableSetup,
    /// The portable mode's owner and depth passes.
    PortableRaster,
}

impl Shader {
    /// Every module.
    pub const ALL: [Shader; 4] = [
        Shader::ExactSetup,
        Shader::ExactRaster,
        Shader::PortableSetup,
        Shader::PortableRaster,
    ];

    /// The set-up and raster modules of a mode.
    #[must_use]
    pub fn of(mode: GpuMode) -> (Shader, Shader) {
        match mode {
            GpuMode::Exact => (Shader::ExactSetup, Shader::ExactRaster),
            GpuMode::Portable => (Shader::PortableSetup, Shader::PortableRaster),
        }
    }

    /// Its name, as labels and messages use it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Shader::ExactSetup => "exact_setup",
            Shader::ExactRaster => "exact_raster",
            Shader::PortableSetup => "portable_setup",
            Shader::PortableRaster => "portable_raster",
        }
    }

    /// Whether it needs 64-bit shader floats and integers.
    #[must_use]
    pub fn needs_f64(self) -> bool {
        matches!(self, Shader::ExactSetup | Shader::ExactRaster)
    }

    /// The WGSL source. WGSL has no include: the shared parts are appended
    /// to each module.
    #[must_use]
    pub fn source(self) -> String {
        let exact = include_str!("../../../shaders/exact_common.wgsl");
        let portable = include_str!("../../../shaders/portable_common.wgsl");
        let index = include_str!("../../../shaders/pair_index.wgsl");
        let vertex = include_str!("../../../shaders/pair_vertex.wgsl");
        let owner = include_str!("../../../shaders/owner.wgsl");
        match self {
            Shader::ExactSetup => format!(
                "{exact}\n{}\n{index}",
                include_str!("../../../shaders/exact_setup.wgsl")
            ),
            Shader::ExactRaster => format!(
                "{exact}\n{}\n{vertex}\n{owner}",
                include_str!("../../../shaders/exact_raster.wgsl")
            ),
            Shader::PortableSetup => format!(
                "{portable}\n{}\n{index}",
                include_str!("../../../shaders/portable_setup.wgsl")
            ),
            Shader::PortableRaster => format!(
                "{portable}\n{}\n{vertex}\n{owner}",
                include_str!("../../../shaders/portable_raster.wgsl")
            ),
        }
    }
}

/// The bind group layouts and pipelines of one mode.
pub(crate) struct Pipelines {
    pub(crate) layout0: wgpu::BindGroupLayout,
    pub(crate) bake1: wgpu::BindGroupLayout,
    pub(crate) owner1: wgpu::BindGroupLayout,
    pub(crate) setup_layout: wgpu::BindGroupLayout,
    pub(crate) setup: wgpu::ComputePipeline,
    pub(crate) owner: wgpu::RenderPipeline,
    pub(crate) apply_owner: wgpu::ComputePipeline,
    /// The depth passes, in order.
    pub(crate) passes: Vec<wgpu::RenderPipeline>,
}

fn storage(binding: u32, vis: wgpu::ShaderStages, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, vis, wgpu::BufferBindingType::Storage { read_only })
}

fn uniform(binding: u32, vis: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, vis, wgpu::BufferBindingType::Uniform)
}

fn buffer_entry(
    binding: u32,
    vis: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: vis,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The four bind group layouts of a mode: `(group 0 of the raster
/// passes, group 1 of the depth passes, group 1 of the owner passes, the
/// set-up pass's)`. Both modes bind the same buffers but the depth keys:
/// two words of `f64` bits in the exact mode, one of `f32` bits in the
/// portable.
fn bind_group_layouts(device: &wgpu::Device, mode: GpuMode) -> [wgpu::BindGroupLayout; 4] {
    use wgpu::ShaderStages as S;
    let raster = S::VERTEX | S::FRAGMENT;
    let bgl = |entries: &[wgpu::BindGroupLayoutEntry]| {
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(Shader::of(mode).1.name()),
            entries,
        })
    };
    let keys: &[u32] = match mode {
        GpuMode::Exact => &[1, 2, 3],
        GpuMode::Portable => &[1, 2],
    };
    let bake1: Vec<_> = std::iter::once(storage(0, S::FRAGMENT, true))
        .chain(keys.iter().map(|&b| storage(b, S::FRAGMENT, false)))
        .collect();
    let setup: Vec<_> = std::iter::once(uniform(0, S::COMPUTE))
        .chain((1..=4).map(|b| storage(b, S::COMPUTE, true)))
        .chain((5..=7).map(|b| storage(b, S::COMPUTE, false)))
        .collect();
    [
        bgl(&[
            uniform(0, raster),
            storage(1, raster, true),
            storage(5, raster, true),
            storage(7, raster, true),
        ]),
        bgl(&bake1),
        bgl(&[
            storage(4, S::FRAGMENT | S::COMPUTE, false),
            storage(5, S::FRAGMENT | S::COMPUTE, false),
            storage(6, S::COMPUTE, true),
        ]),
        bgl(&setup),
    ]
}

fn compute(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// A render pipeline drawing triangles into the unused `R8Unorm` target:
/// the fragments only write storage buffers.
fn render(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    vs: &str,
    fs: &str,
    layout: &wgpu::PipelineLayout,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(fs),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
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
            module,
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
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device, mode: GpuMode) -> Pipelines {
        let (setup_shader, raster_shader) = Shader::of(mode);
        let module = |s: Shader| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(s.name()),
                source: wgpu::ShaderSource::Wgsl(s.source().into()),
            })
        };
        let [layout0, bake1, owner1, setup_bgl] = bind_group_layouts(device, mode);
        let layout = |groups: &[&wgpu::BindGroupLayout]| {
            let groups: Vec<_> = groups.iter().map(|g| Some(*g)).collect();
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &groups,
                immediate_size: 0,
            })
        };
        let setup_module = module(setup_shader);
        let setup = compute(
            device,
            setup_shader.name(),
            &layout(&[&setup_bgl]),
            &setup_module,
            "setup",
        );
        let raster_module = module(raster_shader);
        let bake_layout = layout(&[&layout0, &bake1]);
        let owner_layout = layout(&[&layout0, &owner1]);
        let owner = render(
            device,
            &raster_module,
            "vs_owner",
            "fs_owner",
            &owner_layout,
        );
        let fragments: &[&str] = match mode {
            GpuMode::Exact => &["fs_hi", "fs_lo", "fs_win"],
            GpuMode::Portable => &["fs_key", "fs_win"],
        };
        let passes = fragments
            .iter()
            .map(|f| render(device, &raster_module, "vs_pairs", f, &bake_layout))
            .collect();
        let apply_owner = compute(
            device,
            "apply owner",
            &owner_layout,
            &raster_module,
            "apply_owner",
        );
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
