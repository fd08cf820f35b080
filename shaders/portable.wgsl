// The portable GPU bake (`gpu`): 32-bit floats, any adapter. The same steps
// as exact_*.wgsl and src/backend/cpu.rs, with two differences the bounds of
// SPEC 9 allow for: the arithmetic is f32, and the depth at a texel is
// recomputed from the snapped corners in f32. Screen positions in f32 snap
// one unit (1/256 texel) away from the CPU's when they fall within f32
// rounding of a half unit; on surfaces steep against D that moves depths by
// more than the portable bound (see ARCHITECTURE.md). Error-free float
// transforms would fix it, but Mesa's shader compiler simplifies them away.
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

const LOW_STRIDE: u32 = 18u;
const VALID: u32 = 16u;
const NOWHERE: vec4<f32> = vec4<f32>(-2.0, -2.0, 0.5, 1.0);

@group(0) @binding(0) var<uniform> params: Params;
// Per low triangle: p0 (3), n (3), rx and ry times 256 (6), the fraction
// (2) and the integer part (2) of S0 times 256, valid, drawn by the owner
// pass (inside the viewport; the CPU rasterizes the others' owners).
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
    @location(0) @interpolate(flat) low: u32,
    @location(1) @interpolate(flat) h: u32,
    // The snapped corners (1/256 texel) relative to the first, and the
    // first's position; the corner depths.
    @location(2) @interpolate(flat) rel: vec4<f32>,
    @location(3) @interpolate(flat) origin: vec2<f32>,
    @location(4) @interpolate(flat) z: vec3<f32>,
}

fn corner(k: u32, j: u32) -> vec3<f32> {
    let t = k * 9u + j * 3u;
    return vec3<f32>(high[t], high[t + 1u], high[t + 2u]);
}

// A snapped screen position (in 1/256 texel, an integer) in clip space.
fn clip_position(fixed: vec2<f32>) -> vec4<f32> {
    let q = fixed / 256.0 - vec2<f32>(params.view_x0, params.view_y0);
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
    out.pos = NOWHERE;
    let b = l * LOW_STRIDE;
    if low[b + VALID] == 0.0 {
        return out;
    }
    let n = vec3<f32>(low[b + 3u], low[b + 4u], low[b + 5u]);
    if params.cull != 0u {
        let a = corner(k, 0u);
        if dot(cross(corner(k, 1u) - a, corner(k, 2u) - a), n) <= 0.0 {
            return out;
        }
    }
    var v: array<vec2<f32>, 3>;
    var z: array<f32, 3>;
    for (var i = 0u; i < 3u; i++) {
        let d = corner(k, i) - vec3<f32>(low[b], low[b + 1u], low[b + 2u]);
        // Offsets from S0's integer part (1/256 texel) keep f32 precision
        // near S0; the integer part is added after rounding, exactly.
        let t = vec2<f32>(
            low[b + 12u] + dot(vec3<f32>(low[b + 6u], low[b + 7u], low[b + 8u]), d),
            low[b + 13u] + dot(vec3<f32>(low[b + 9u], low[b + 10u], low[b + 11u]), d),
        );
        v[i] = vec2<f32>(low[b + 14u], low[b + 15u]) + round(t);
        let c = dot(n, d);
        z[i] = (params.max_dist - c) / (2.0 * params.max_dist);
    }
    out.origin = v[0];
    out.rel = vec4<f32>(v[1] - v[0], v[2] - v[0]);
    out.z = vec3<f32>(z[0], z[1], z[2]);
    out.pos = clip_position(v[j]);
    return out;
}

fn texel(pos: vec4<f32>) -> u32 {
    return u32(pos.y) * params.width + u32(pos.x);
}

// The depth at the texel centre from the snapped corners, as cpu.rs
// computes it, in f32: coordinates relative to the first corner keep the
// edge functions exact for triangles up to 16 texels across.
fn depth_at(in: VOut) -> f32 {
    let p = (floor(in.pos.xy) * 256.0 + 128.0) - in.origin;
    var a = vec2<f32>(0.0, 0.0);
    var b = in.rel.xy;
    var c = in.rel.zw;
    var z = in.z;
    var area = b.x * c.y - b.y * c.x;
    if area < 0.0 {
        let t = b;
        b = c;
        c = t;
        z = vec3<f32>(z.x, z.z, z.y);
        area = -area;
    }
    let e0 = (c.x - b.x) * (p.y - b.y) - (c.y - b.y) * (p.x - b.x);
    let e1 = (a.x - c.x) * (p.y - c.y) - (a.y - c.y) * (p.x - c.x);
    let e2 = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
    return (e0 * z.x + e1 * z.y + e2 * z.z) / area;
}

fn takes_part(in: VOut, z: f32) -> bool {
    return owner[texel(in.pos)] == in.low && z >= 0.0 && z <= 1.0;
}

@fragment
fn fs_key(in: VOut) {
    let z = depth_at(in);
    if takes_part(in, z) {
        atomicMin(&key[texel(in.pos)], bitcast<u32>(z));
    }
}

@fragment
fn fs_win(in: VOut) {
    let t = texel(in.pos);
    let z = depth_at(in);
    if takes_part(in, z) && atomicLoad(&key[t]) == bitcast<u32>(z) {
        atomicMin(&win[t], in.h);
    }
}

@vertex
fn vs_owner(@builtin(vertex_index) vi: u32) -> VOut {
    var out: VOut;
    let l = vi / 3u;
    out.low = l;
    out.h = 0u;
    out.pos = NOWHERE;
    if low[l * LOW_STRIDE + VALID + 1u] != 0.0 {
        let uv = low_uv[vi];
        let size = vec2<f32>(f32(params.width), f32(params.height));
        out.pos = clip_position(round(vec2<f32>(uv.x, 1.0 - uv.y) * size * 256.0));
    }
    return out;
}

@fragment
fn fs_owner(in: VOut) {
    let t = texel(in.pos);
    atomicMin(&owner_rw[t], in.low);
    atomicAdd(&cover[t], 1u);
}

// Owner fragments of low triangles reaching outside the viewport, rasterized
// on the CPU: pairs (texel, low index).
@group(1) @binding(5) var<storage, read> extra: array<vec2<u32>>;

@compute @workgroup_size(64)
fn apply_owner(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * 65535u * 64u;
    if i >= arrayLength(&extra) {
        return;
    }
    let f = extra[i];
    if f.x == 0xffffffffu {
        return;
    }
    atomicMin(&owner_rw[f.x], f.y);
    atomicAdd(&cover[f.x], 1u);
}
