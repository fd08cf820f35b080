//! A self-test of the adapter: the portable shader's own projection, run
//! as a compute pass, against its CPU port ([`snap_row`]) and against the
//! CPU reference's `f64` projection.

use wgpu::util::DeviceExt;

use super::layout::PortableLow;
use super::portable::{snap_row, FixedGrid};
use super::readback::read_buffers;
use super::{Gpu, Shader};
use crate::error::{Error, Result};
use crate::input::Pair;
use crate::raster::snap;
use crate::setup::LowSetup;

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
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
    let src = format!("{}\n{PROBE}", Shader::PortableSetup.source());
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
    rec: &PortableLow,
    highs: &[[u32; 18]],
) -> Result<Vec<f32>> {
    let device = &gpu.device;
    let buf = |data: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: data,
            usage,
        })
    };
    use wgpu::BufferUsages as U;
    let low = buf(bytemuck::bytes_of(rec), U::STORAGE);
    let high = buf(bytemuck::cast_slice(highs), U::STORAGE);
    let out = buf(&vec![0u8; highs.len() * 8], U::STORAGE | U::COPY_SRC);
    let params = super::layout::PortableParams {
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
    let bytes = read_buffers(gpu, &[&out])?.remove(0);
    Ok(bytemuck::cast_slice(&bytes).to_vec())
}

/// What [`Gpu::check_portable_projection`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProjectionCheck {
    /// Snapped coordinates compared.
    pub coordinates: u64,
    /// Of those, where the CPU's `f64` rounding of a near tie differs from
    /// the exact integer result (allowed: fewer than 1 in 10,000).
    pub near_ties: u64,
}

impl Gpu {
    /// Runs the portable mode's integer projection on this adapter for a
    /// random pair (30 low, 300 high triangles) and checks every snapped
    /// coordinate against its CPU port (equal, always) and the CPU
    /// reference (equal but within `1e-6` units of a tie, on fewer than one
    /// in 10,000).
    ///
    /// # Errors
    /// [`Error::Gpu`] naming the first coordinates that differ.
    pub fn check_portable_projection(&self) -> Result<ProjectionCheck> {
        let (high, low) = crate::samples::random_pair(11, 30, 300);
        let pair = Pair::new(&high, &low)?;
        let setup = LowSetup::new(&pair.low, 256, 256);
        let grid = FixedGrid::new(&pair.high);
        let highs: Vec<[u32; 18]> = pair
            .high
            .tris
            .iter()
            .map(|t| {
                let mut h = [0u32; 18];
                for (c, l) in grid.corner_limbs(t[0]).iter().enumerate() {
                    h[2 * c..2 * c + 2].copy_from_slice(l);
                }
                h
            })
            .collect();
        // The shader computes exactly what the port does; the CPU's f64 may
        // differ from both only within its rounding of a tie.
        let (mut bad, mut near_ties, mut all) = (Vec::new(), 0u64, 0u64);
        let pipe = probe_pipeline(&self.device);
        for lp in setup.projections.iter().flatten() {
            let rec = grid.low_record(lp);
            let got = run_probe(self, &pipe, &rec, &highs)?;
            for (k, t) in pair.high.tris.iter().enumerate() {
                let (x, y, _) = lp.project(t[0]);
                for (row, s) in [x, y].into_iter().enumerate() {
                    all += 1;
                    let cpu = snap(s).unwrap_or(i64::MAX);
                    let shader = got[2 * k + row] as i64;
                    let h = &highs[k];
                    let port = snap_row(&rec, [[h[0], h[1]], [h[2], h[3]], [h[4], h[5]]], row);
                    let tie = ((s * 256.0).fract().abs() - 0.5).abs() < 1e-6;
                    if shader != port || (cpu != shader && !tie) {
                        bad.push((k, row, cpu, shader, port));
                    }
                    near_ties += (cpu != shader) as u64;
                }
            }
        }
        if !bad.is_empty() {
            bad.truncate(8);
            return Err(Error::Gpu(format!(
                "the portable projection differs on {}: (corner, row, cpu, shader, port): {bad:?}",
                self.describe()
            )));
        }
        if near_ties * 10_000 >= all {
            return Err(Error::Gpu(format!(
                "{near_ties} of {all} snapped coordinates differ from the CPU at ties"
            )));
        }
        Ok(ProjectionCheck {
            coordinates: all,
            near_ties,
        })
    }
}
