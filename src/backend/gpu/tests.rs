//! The portable shader's own projection against its CPU port and the CPU
//! reference, on the adapter.

use wgpu::util::DeviceExt;

use super::layout::PortableLow;
use super::portable::{snap_row, FixedGrid};
use super::readback::read_buffers;
use super::{Gpu, Shader};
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
        let rec = grid.low_record(lp);
        let got = run_probe(&gpu, &pipe, &rec, &highs);
        for (k, t) in pair.high.tris.iter().enumerate() {
            let (x, y, _) = lp.project(t[0]);
            for (row, s) in [x, y].into_iter().enumerate() {
                all += 1;
                let (cpu, shader) = (snap(s).unwrap(), got[2 * k + row] as i64);
                let h = &highs[k];
                let emulated = snap_row(&rec, [[h[0], h[1]], [h[2], h[3]], [h[4], h[5]]], row);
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
