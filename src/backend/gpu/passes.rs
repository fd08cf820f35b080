//! The passes of one bake, in submission order: the owner pass (with the
//! CPU's owner fragments applied by a compute pass), then per batch the
//! set-up pass and the depth passes over its indirect draw.

use super::layout::DrawIndirect;
use super::upload::{Upload, WORKGROUP};
use super::Gpu;
use crate::error::Result;

/// A render pass over the map with the viewport centred on it.
fn begin_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    up: &Upload,
    label: &str,
    ts: Option<wgpu::RenderPassTimestampWrites<'_>>,
) -> wgpu::RenderPass<'e> {
    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: &up.target,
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
    let v = &up.view;
    let size = v.size as f32;
    pass.set_viewport(v.x0, v.y0, size, size, 0.0, 1.0);
    pass.set_scissor_rect(0, 0, up.width, up.height);
    pass
}

/// Timestamp writes at the start (`index` 0) or the end (1) of a pass.
fn stamp(q: Option<&wgpu::QuerySet>, index: u32) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
    q.map(|query_set| wgpu::RenderPassTimestampWrites {
        query_set,
        beginning_of_pass_write_index: (index == 0).then_some(0),
        end_of_pass_write_index: (index == 1).then_some(1),
    })
}

/// Runs every pass and waits for them; returns the timestamp queries when
/// the device has them.
pub(crate) fn run(gpu: &Gpu, up: &Upload) -> Result<Option<wgpu::QuerySet>> {
    let device = &gpu.device;
    let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
    let query_set = timestamps.then(|| {
        device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        })
    });
    owner_pass(gpu, up, query_set.as_ref());
    for (b, &(first, count)) in up.batches.iter().enumerate() {
        let last = b + 1 == up.batches.len();
        batch(gpu, up, first, count, query_set.as_ref().filter(|_| last));
    }
    if up.batches.is_empty() && timestamps {
        // Close the measurement with an empty pass.
        let mut enc = device.create_command_encoder(&Default::default());
        drop(begin_pass(
            &mut enc,
            up,
            "end",
            stamp(query_set.as_ref(), 1),
        ));
        gpu.queue.submit([enc.finish()]);
    }
    gpu.wait()?;
    Ok(query_set)
}

/// The owner pass, and the CPU's owner fragments.
fn owner_pass(gpu: &Gpu, up: &Upload, q: Option<&wgpu::QuerySet>) {
    let pipes = gpu.pipelines(up.mode);
    gpu.queue
        .write_buffer(&up.bufs.params, 0, &up.params_bytes(0, 0, false));
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = begin_pass(&mut enc, up, "owner", stamp(q, 0));
        pass.set_pipeline(&pipes.owner);
        pass.set_bind_group(0, &up.groups.group0, &[]);
        pass.set_bind_group(1, &up.groups.owner, &[]);
        pass.draw(0..(up.n_low * 3) as u32, 0..1);
    }
    if !up.extra_owner.is_empty() {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipes.apply_owner);
        pass.set_bind_group(0, &up.groups.group0, &[]);
        pass.set_bind_group(1, &up.groups.owner, &[]);
        let groups = (up.extra_owner.len() as u32).div_ceil(WORKGROUP);
        // Rows of 65535 workgroups, as the shaders index them.
        let max = 65535;
        pass.dispatch_workgroups(groups.min(max), groups.div_ceil(max), 1);
    }
    gpu.queue.submit([enc.finish()]);
}

/// One batch: its pairs, the set-up pass, and the depth passes.
fn batch(gpu: &Gpu, up: &Upload, first: u32, count: u32, q: Option<&wgpu::QuerySet>) {
    let pipes = gpu.pipelines(up.mode);
    if let Some(list) = &up.pair_list {
        let pairs = &list[first as usize..(first + count) as usize];
        gpu.queue
            .write_buffer(&up.bufs.pairs, 0, bytemuck::cast_slice(pairs));
    }
    gpu.queue.write_buffer(
        &up.bufs.params,
        0,
        &up.params_bytes(first, count, up.pair_list.is_none()),
    );
    let draw = DrawIndirect {
        vertex_count: 0,
        instance_count: 1,
        first_vertex: 0,
        first_instance: 0,
    };
    gpu.queue
        .write_buffer(&up.bufs.indirect, 0, bytemuck::bytes_of(&draw));
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipes.setup);
        pass.set_bind_group(0, &up.groups.setup, &[]);
        pass.dispatch_workgroups(count.div_ceil(WORKGROUP), 1, 1);
    }
    for (k, pipe) in pipes.passes.iter().enumerate() {
        let last = k + 1 == pipes.passes.len();
        let mut pass = begin_pass(&mut enc, up, "depth", stamp(q.filter(|_| last), 1));
        pass.set_pipeline(pipe);
        pass.set_bind_group(0, &up.groups.group0, &[]);
        pass.set_bind_group(1, &up.groups.bake, &[]);
        pass.draw_indirect(&up.bufs.indirect, 0);
    }
    gpu.queue.submit([enc.finish()]);
}
