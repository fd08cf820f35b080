// gpu-exact: the three depth passes. Follows exact_common.wgsl; the vertex
// stage is pair_vertex.wgsl, the owner pass owner.wgsl.

@group(1) @binding(0) var<storage, read> owner: array<u32>;
@group(1) @binding(1) var<storage, read_write> key_hi: array<atomic<u32>>;
@group(1) @binding(2) var<storage, read_write> key_lo: array<atomic<u32>>;
@group(1) @binding(3) var<storage, read_write> win: array<atomic<u32>>;

// The depth at the texel centre: the edge functions (exact in f64 for
// coordinates inside the guard band), then cpu.rs's one division.
fn depth_at(p: u32, pos: vec4<f32>) -> f64 {
    let px = f64(u32(pos.x)) * 256.0lf + 128.0lf;
    let py = f64(u32(pos.y)) * 256.0lf + 128.0lf;
    let r = recs[p];
    let x0 = f64(r.v[0]);
    let y0 = f64(r.v[1]);
    let x1 = f64(r.v[2]);
    let y1 = f64(r.v[3]);
    let x2 = f64(r.v[4]);
    let y2 = f64(r.v[5]);
    let e0 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1);
    let e1 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2);
    let e2 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0);
    return (e0 * r.z[0] + e1 * r.z[1] + e2 * r.z[2]) / r.area;
}

// The texel and the depth bits of a fragment that takes part, or SKIP.
fn candidate(in: VOut) -> vec3<u32> {
    let t = texel(in.pos);
    if owner[t] != recs[in.item].low {
        return vec3<u32>(SKIP, 0u, 0u);
    }
    let z = depth_at(in.item, in.pos);
    if !(z >= 0.0lf && z <= 1.0lf) {
        return vec3<u32>(SKIP, 0u, 0u);
    }
    let bits = bitcast<u64>(z);
    return vec3<u32>(t, u32(bits >> 32u), u32(bits & 0xfffffffflu));
}

@fragment
fn fs_hi(in: VOut) {
    let c = candidate(in);
    if c.x != SKIP {
        atomicMin(&key_hi[c.x], c.y);
    }
}

@fragment
fn fs_lo(in: VOut) {
    let c = candidate(in);
    if c.x != SKIP && atomicLoad(&key_hi[c.x]) == c.y {
        atomicMin(&key_lo[c.x], c.z);
    }
}

@fragment
fn fs_win(in: VOut) {
    let c = candidate(in);
    if c.x != SKIP && atomicLoad(&key_hi[c.x]) == c.y && atomicLoad(&key_lo[c.x]) == c.z {
        atomicMin(&win[c.x], recs[in.item].h);
    }
}
