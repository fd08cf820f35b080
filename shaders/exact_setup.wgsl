// gpu-exact, pass 2: the projection of each (low, high) pair, compacted to
// the pairs that can cover a texel. Follows
// exact_common.wgsl (pairs from pair_index.wgsl); read beside bake_pair in
// src/backend/cpu.rs.

// Per high triangle: its three corners.
@group(0) @binding(2) var<storage, read> high: array<f32>;
@group(0) @binding(3) var<storage, read> high_ids: array<u32>;
@group(0) @binding(5) var<storage, read_write> recs: array<PairRec>;
// The indirect draw of the depth passes: vertex count (3 per record), 1, 0, 0.
@group(0) @binding(7) var<storage, read_write> draw: array<atomic<u32>, 4>;
// [0]: count; then (low, high) of each pair reaching outside the viewport.
@group(0) @binding(6) var<storage, read_write> fallback: array<atomic<u32>>;

fn corner(k: u32, j: u32) -> vec3<f32> {
    let t = k * 9u + j * 3u;
    return vec3<f32>(high[t], high[t + 1u], high[t + 2u]);
}

// LowProjection::project: d = P - P0, each row's dot summed x, y, z.
fn project(l: u32, p: vec3<f32>) -> vec3<f64> {
    let dx = f64(p.x) - low[l].p0[0];
    let dy = f64(p.y) - low[l].p0[1];
    let dz = f64(p.z) - low[l].p0[2];
    let sx = low[l].s0[0] + (low[l].rx[0] * dx + low[l].rx[1] * dy + low[l].rx[2] * dz);
    let sy = low[l].s0[1] + (low[l].ry[0] * dx + low[l].ry[1] * dy + low[l].ry[2] * dz);
    let c = low[l].n[0] * dx + low[l].n[1] * dy + low[l].n[2] * dz;
    return vec3<f64>(sx, sy, c);
}

// projection::depth
fn depth(c: f64) -> f64 {
    return (params.max_dist - c) / (2.0lf * params.max_dist);
}

// raster::round_ties_even: to the nearest integer, ties to even. Built on
// floor, since WGSL's round on f64 breaks ties toward zero on some drivers
// (llvmpipe 22.3: 1.5 -> 1). Exact: a - f loses nothing (Sterbenz for
// a >= 1), and from 2^52 on every value is an integer. NaN stays NaN.
fn round_even(v: f64) -> f64 {
    let a = abs(v);
    let f = floor(a);
    let d = a - f;
    let odd = f - 2.0lf * floor(f * 0.5lf) == 1.0lf;
    var r = f;
    if d > 0.5lf || (d == 0.5lf && odd) {
        r = f + 1.0lf;
    }
    return select(r, -r, v < 0.0lf);
}

fn outside_guard(v: f64) -> bool {
    return !(abs(v) <= f64(params.guard));
}

@compute @workgroup_size(64)
fn setup(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = gid.x;
    if p >= params.n_pairs {
        return;
    }
    let pr = pair_at(p);
    let l = pr.x;
    let k = pr.y;
    if low[l].valid == 0.0lf {
        return;
    }
    let a = corner(k, 0u);
    let b = corner(k, 1u);
    let c = corner(k, 2u);
    let q0 = project(l, a);
    let q1 = project(l, b);
    let q2 = project(l, c);
    var z = array<f64, 3>(depth(q0.z), depth(q1.z), depth(q2.z));
    if (z[0] < 0.0lf && z[1] < 0.0lf && z[2] < 0.0lf)
        || (z[0] > FAR_REJECT && z[1] > FAR_REJECT && z[2] > FAR_REJECT) {
        return;
    }
    if params.cull != 0u {
        // input::area_vector, then its dot with N, as glam computes them.
        let v0 = vec3<f64>(f64(a.x), f64(a.y), f64(a.z));
        let e1 = vec3<f64>(f64(b.x), f64(b.y), f64(b.z)) - v0;
        let e2 = vec3<f64>(f64(c.x), f64(c.y), f64(c.z)) - v0;
        let cx = e1.y * e2.z - e2.y * e1.z;
        let cy = e1.z * e2.x - e2.z * e1.x;
        let cz = e1.x * e2.y - e2.x * e1.y;
        if cx * low[l].n[0] + cy * low[l].n[1] + cz * low[l].n[2] <= 0.0lf {
            return;
        }
    }
    // raster::snap
    let s = array<f64, 6>(
        round_even(q0.x * 256.0lf), round_even(q0.y * 256.0lf),
        round_even(q1.x * 256.0lf), round_even(q1.y * 256.0lf),
        round_even(q2.x * 256.0lf), round_even(q2.y * 256.0lf),
    );
    for (var j = 0u; j < 6u; j++) {
        if outside_guard(s[j]) {
            // The viewport would clip it: the CPU bakes this pair.
            let at = 1u + 2u * atomicAdd(&fallback[0], 1u);
            if at + 1u < arrayLength(&fallback) {
                atomicStore(&fallback[at], l);
                atomicStore(&fallback[at + 1u], k);
            }
            return;
        }
    }
    // raster::Setup::new: twice the signed area, exact in f64 here.
    var v = array<f64, 6>(s[0], s[1], s[2], s[3], s[4], s[5]);
    var area = (v[2] - v[0]) * (v[5] - v[1]) - (v[3] - v[1]) * (v[4] - v[0]);
    if area == 0.0lf {
        return;
    }
    if area < 0.0lf {
        v = array<f64, 6>(s[0], s[1], s[4], s[5], s[2], s[3]);
        z = array<f64, 3>(z[0], z[2], z[1]);
        area = -area;
    }
    // Survivors only are drawn: each takes the next record and adds its
    // three vertices to the indirect draw.
    let slot = atomicAdd(&draw[0], 3u) / 3u;
    var rec: PairRec;
    for (var j = 0u; j < 6u; j++) {
        rec.v[j] = i32(v[j]);
    }
    rec.h = high_ids[k];
    rec.low = l;
    rec.z = z;
    rec.area = area;
    recs[slot] = rec;
}

