// The portable GPU bake (`gpu`): 32-bit floats, any adapter. The same steps
// as exact_*.wgsl and src/backend/cpu.rs, with two differences the bounds of
// SPEC 9 allow for: the arithmetic is f32, and the depth is the hardware's
// linear interpolation of the corner depths (positions are emitted already
// snapped, which SPEC 9 measured to matter).
//
// Passes: owner (atomicMin of the low index), key (atomicMin of the depth's
// bits: non-negative f32 sort as their bits), win (atomicMin of the high
// index among fragments of the smallest depth).

struct Params {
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
}

const LOW_STRIDE: u32 = 16u;
const NOWHERE: vec4<f32> = vec4<f32>(-2.0, -2.0, 0.5, 1.0);

@group(0) @binding(0) var<uniform> params: Params;
// Per low triangle: p0 (3), rx (3), ry (3), n (3), s0 (2), valid, pad.
@group(0) @binding(1) var<storage, read> low: array<f32>;
@group(0) @binding(2) var<storage, read> high: array<f32>;
@group(0) @binding(3) var<storage, read> high_ids: array<u32>;
@group(0) @binding(4) var<storage, read> pairs: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> low_uv: array<vec2<f32>>;

@group(1) @binding(0) var<storage, read> owner: array<u32>;
@group(1) @binding(1) var<storage, read_write> key: array<atomic<u32>>;
@group(1) @binding(2) var<storage, read_write> win: array<atomic<u32>>;
@group(1) @binding(3) var<storage, read_write> owner_rw: array<atomic<u32>>;
@group(1) @binding(4) var<storage, read_write> cover: array<atomic<u32>>;

struct VOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) z: f32,
    @location(1) @interpolate(flat) low: u32,
    @location(2) @interpolate(flat) h: u32,
}

fn corner(k: u32, j: u32) -> vec3<f32> {
    let t = k * 9u + j * 3u;
    return vec3<f32>(high[t], high[t + 1u], high[t + 2u]);
}

// A screen position (texels), snapped to 1/256 texel, in clip space.
fn clip_position(s: vec2<f32>) -> vec4<f32> {
    let q = round(s * 256.0) / 256.0 - vec2<f32>(params.view_x0, params.view_y0);
    return vec4<f32>(q.x * (2.0 / params.view_size) - 1.0, 1.0 - q.y * (2.0 / params.view_size), 0.5, 1.0);
}

@vertex
fn vs_pairs(@builtin(vertex_index) vi: u32) -> VOut {
    let p = vi / 3u;
    let j = vi % 3u;
    var l: u32;
    var k: u32;
    if params.all_pairs != 0u {
        // Every high triangle against the low triangles from first_pair on.
        l = params.first_pair + p / params.n_high;
        k = p % params.n_high;
    } else {
        let pr = pairs[p];
        l = pr.x;
        k = pr.y;
    }
    var out: VOut;
    out.low = l;
    out.h = high_ids[k];
    out.z = 0.0;
    out.pos = NOWHERE;
    let b = l * LOW_STRIDE;
    if low[b + 14u] == 0.0 {
        return out;
    }
    let n = vec3<f32>(low[b + 9u], low[b + 10u], low[b + 11u]);
    if params.cull != 0u {
        let a = corner(k, 0u);
        if dot(cross(corner(k, 1u) - a, corner(k, 2u) - a), n) <= 0.0 {
            return out;
        }
    }
    let d = corner(k, j) - vec3<f32>(low[b], low[b + 1u], low[b + 2u]);
    let s = vec2<f32>(
        low[b + 12u] + dot(vec3<f32>(low[b + 3u], low[b + 4u], low[b + 5u]), d),
        low[b + 13u] + dot(vec3<f32>(low[b + 6u], low[b + 7u], low[b + 8u]), d),
    );
    let c = dot(n, d);
    out.z = (params.max_dist - c) / (2.0 * params.max_dist);
    out.pos = clip_position(s);
    return out;
}

fn texel(pos: vec4<f32>) -> u32 {
    return u32(pos.y) * params.width + u32(pos.x);
}

fn takes_part(in: VOut) -> bool {
    return owner[texel(in.pos)] == in.low && in.z >= 0.0 && in.z <= 1.0;
}

@fragment
fn fs_key(in: VOut) {
    if takes_part(in) {
        atomicMin(&key[texel(in.pos)], bitcast<u32>(in.z));
    }
}

@fragment
fn fs_win(in: VOut) {
    let t = texel(in.pos);
    if takes_part(in) && atomicLoad(&key[t]) == bitcast<u32>(in.z) {
        atomicMin(&win[t], in.h);
    }
}

@vertex
fn vs_owner(@builtin(vertex_index) vi: u32) -> VOut {
    var out: VOut;
    let l = vi / 3u;
    out.low = l;
    out.h = 0u;
    out.z = 0.0;
    out.pos = NOWHERE;
    if low[l * LOW_STRIDE + 14u] != 0.0 {
        let uv = low_uv[vi];
        let size = vec2<f32>(f32(params.width), f32(params.height));
        out.pos = clip_position(vec2<f32>(uv.x, 1.0 - uv.y) * size);
    }
    return out;
}

@fragment
fn fs_owner(in: VOut) {
    let t = texel(in.pos);
    atomicMin(&owner_rw[t], in.low);
    atomicAdd(&cover[t], 1u);
}
