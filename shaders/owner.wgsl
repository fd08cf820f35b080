// The owner pass and the owner fragments from the CPU, shared by
// exact_raster.wgsl and portable_raster.wgsl, after pair_vertex.wgsl
// (`VOut`, `clip_position`, `texel`, `NOWHERE`).
//
// Low triangles at their CPU-snapped positions; one the owner pass must not
// draw (not taking part, or reaching outside the viewport, whose owner
// fragments the CPU rasterizes) has three equal corners and covers nothing.
@group(0) @binding(7) var<storage, read> low_fixed: array<vec2<i32>>;
@group(1) @binding(4) var<storage, read_write> owner_rw: array<atomic<u32>>;
@group(1) @binding(5) var<storage, read_write> cover: array<atomic<u32>>;

@vertex
fn vs_owner(@builtin(vertex_index) vi: u32) -> VOut {
    var out: VOut;
    out.item = vi / 3u;
    let v = low_fixed[vi];
    out.pos = clip_position(v.x, v.y);
    return out;
}

@fragment
fn fs_owner(in: VOut) {
    let t = texel(in.pos);
    atomicMin(&owner_rw[t], in.item);
    atomicAdd(&cover[t], 1u);
}

// Owner fragments of low triangles reaching outside the viewport, rasterized
// on the CPU: pairs (texel, low index).
@group(1) @binding(6) var<storage, read> extra: array<vec2<u32>>;

@compute @workgroup_size(64)
fn apply_owner(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * 65535u * 64u;
    if i >= arrayLength(&extra) {
        return;
    }
    let f = extra[i];
    if f.x == SKIP {
        return;
    }
    atomicMin(&owner_rw[f.x], f.y);
    atomicAdd(&cover[f.x], 1u);
}
