// gpu (portable): the depth passes. Follows portable_common.wgsl; the
// vertex stage is pair_vertex.wgsl, the owner pass owner.wgsl.

@group(1) @binding(0) var<storage, read> owner: array<u32>;
@group(1) @binding(1) var<storage, read_write> key: array<atomic<u32>>;
@group(1) @binding(2) var<storage, read_write> win: array<atomic<u32>>;

// a * b - c * d exactly (64 bits), rounded to f32.
fn cross_f32(a: i32, b: i32, c: i32, d: i32) -> f32 {
    return to_f32(sub64(mul_i64(a, b), mul_i64(c, d)));
}

// The depth at the texel centre from the snapped corners, as cpu.rs
// computes it: the edge functions exactly in integers (a high triangle can
// project thousands of texels across, seen edge-on, where f32 products
// would lose its barycentric weights), then each rounded once to f32.
// Offsets stay below 2^23 units inside the viewport, their products below
// 2^47.
fn depth_at(r: PairRec, pos: vec4<f32>) -> f32 {
    let px = i32(u32(pos.x)) * 256 + 128 - r.v[0];
    let py = i32(u32(pos.y)) * 256 + 128 - r.v[1];
    let x1 = r.v[2] - r.v[0];
    let y1 = r.v[3] - r.v[1];
    let x2 = r.v[4] - r.v[0];
    let y2 = r.v[5] - r.v[1];
    let e0 = cross_f32(x2 - x1, py - y1, y2 - y1, px - x1);
    let e1 = cross_f32(y2, px - x2, x2, py - y2);
    let e2 = cross_f32(x1, py, y1, px);
    let area = cross_f32(x1, y2, y1, x2);
    return (e0 * r.z[0] + e1 * r.z[1] + e2 * r.z[2]) / area;
}

// The texel and the depth bits of a fragment that takes part, or SKIP.
fn candidate(in: VOut) -> vec2<u32> {
    let t = texel(in.pos);
    let r = recs[in.item];
    if owner[t] != r.low {
        return vec2<u32>(SKIP, 0u);
    }
    let z = depth_at(r, in.pos);
    if !(z >= 0.0 && z <= 1.0) {
        return vec2<u32>(SKIP, 0u);
    }
    return vec2<u32>(t, bitcast<u32>(z));
}

@fragment
fn fs_key(in: VOut) {
    let c = candidate(in);
    if c.x != SKIP {
        atomicMin(&key[c.x], c.y);
    }
}

@fragment
fn fs_win(in: VOut) {
    let c = candidate(in);
    if c.x != SKIP && atomicLoad(&key[c.x]) == c.y {
        atomicMin(&win[c.x], recs[in.item].h);
    }
}
