// gpu (portable), pass 2: the projection of each (low, high) pair, in
// integers, compacted to the pairs that can cover a texel. Follows
// portable_common.wgsl (pairs from pair_index.wgsl); read beside bake_pair
// in src/backend/cpu.rs.

// Per high triangle: three corners of three 64-bit fixed-point coordinates.
const HIGH_STRIDE: u32 = 18u;
// The guard test's answer for a coordinate the viewport would clip.
const BEYOND: i32 = -2147483647 - 1;

@group(0) @binding(2) var<storage, read> high: array<u32>;
@group(0) @binding(3) var<storage, read> high_ids: array<u32>;
@group(0) @binding(5) var<storage, read_write> recs: array<PairRec>;
// [0]: count; then (low, high) of each pair reaching outside the viewport.
@group(0) @binding(6) var<storage, read_write> fallback: array<atomic<u32>>;
// The indirect draw of the depth passes: vertex count (3 per record), 1, 0, 0.
@group(0) @binding(7) var<storage, read_write> draw: array<atomic<u32>, 4>;

fn fixed_corner(k: u32, j: u32, i: u32) -> vec2<u32> {
    let t = k * HIGH_STRIDE + j * 6u + i * 2u;
    return vec2<u32>(high[t], high[t + 1u]);
}

// A 64-bit fixed-point difference in world units, rounded to f32.
fn to_world(d: vec2<u32>) -> f32 {
    return ldexp(to_f32(d), -params.fixed_exp);
}

// One screen coordinate of a corner snapped to 1/256 texel (ties to even),
// from d = P - origin in fixed point: S(origin) + row . d, the CPU's
// S0 + row . (P - P0) before rounding. BEYOND outside the guard band.
fn snap_row(b: u32, row: u32, d: array<vec2<u32>, 3>) -> i32 {
    let r = b + LOW_ROWS + 3u * row;
    var acc = mul_96(bitcast<i32>(low[r]), d[0]);
    acc = add96(acc, mul_96(bitcast<i32>(low[r + 1u]), d[1]));
    acc = add96(acc, mul_96(bitcast<i32>(low[r + 2u]), d[2]));
    // The rows' remainders, 31 bits further down.
    let q = b + LOW_ROWS_LO + 3u * row;
    var rest = mul_96(bitcast<i32>(low[q]), d[0]);
    rest = add96(rest, mul_96(bitcast<i32>(low[q + 1u]), d[1]));
    rest = add96(rest, mul_96(bitcast<i32>(low[q + 2u]), d[2]));
    acc = add96(acc, shr96(rest, 31u));
    let s0 = b + LOW_S0 + 3u * row;
    let v = add96(
        shr96(acc, min(low[b + LOW_SHIFT + row], 95u)),
        vec3<u32>(low[s0], low[s0 + 1u], low[s0 + 2u]),
    );
    // v is in 2^-32 snap units: limb 0 is the fraction.
    let odd = (v.y & 1u) != 0u;
    let up = v.x > 0x80000000u || (v.x == 0x80000000u && odd);
    let w = add96(v, vec3<u32>(0u, select(0u, 1u, up), 0u));
    let int_part = bitcast<i32>(w.y);
    let g = i32(params.guard);
    if w.z != select(0u, 0xffffffffu, int_part < 0) || int_part > g || int_part < -g {
        return BEYOND;
    }
    return int_part;
}

// The height c = N . d + N . (origin - P0) in world units, rounded to f32
// only at the end: both terms can be far larger than c (a low triangle far
// from the high mesh), and an f32 sum would lose c in its rounding.
fn height(b: u32, d: array<vec2<u32>, 3>) -> f32 {
    let r = b + LOW_NROW;
    var acc = mul_96(bitcast<i32>(low[r]), d[0]);
    acc = add96(acc, mul_96(bitcast<i32>(low[r + 1u]), d[1]));
    acc = add96(acc, mul_96(bitcast<i32>(low[r + 2u]), d[2]));
    // acc >> shift: world units times 2^32.
    let c0 = b + LOW_C0;
    let v = add96(
        shr96(acc, min(low[b + LOW_NSHIFT], 95u)),
        vec3<u32>(low[c0], low[c0 + 1u], low[c0 + 2u]),
    );
    let neg = (v.z >> 31u) != 0u;
    var m = v;
    if neg {
        m = neg96(v);
    }
    let x = (f32(m.z) * 4294967296.0 + f32(m.y)) * 4294967296.0 + f32(m.x);
    return ldexp(select(x, -x, neg), -32);
}

// a * b - c * d, exactly, for |a|, |b|, |c|, |d| below 2^31: its sign.
fn det_sign(a: i32, b: i32, c: i32, d: i32) -> i32 {
    let x = sub64(mul_i64(a, b), mul_i64(c, d));
    if x.x == 0u && x.y == 0u {
        return 0;
    }
    return select(1, -1, (x.y >> 31u) != 0u);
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
    let b = l * LOW_STRIDE;
    if low[b + LOW_VALID] == 0u {
        return;
    }
    let n = vec3<f32>(
        bitcast<f32>(low[b + LOW_N]),
        bitcast<f32>(low[b + LOW_N + 1u]),
        bitcast<f32>(low[b + LOW_N + 2u]),
    );
    var s: array<i32, 6>;
    var z: array<f32, 3>;
    var world: array<vec3<f32>, 3>;
    var beyond = false;
    for (var i = 0u; i < 3u; i++) {
        var d: array<vec2<u32>, 3>;
        for (var c = 0u; c < 3u; c++) {
            d[c] = sub64(fixed_corner(k, i, c), vec2<u32>(low[b + 2u * c], low[b + 2u * c + 1u]));
        }
        s[2u * i] = snap_row(b, 0u, d);
        s[2u * i + 1u] = snap_row(b, 1u, d);
        beyond = beyond || s[2u * i] == BEYOND || s[2u * i + 1u] == BEYOND;
        world[i] = vec3<f32>(to_world(d[0]), to_world(d[1]), to_world(d[2]));
        z[i] = (params.max_dist - height(b, d)) / (2.0 * params.max_dist);
    }
    if (z[0] < 0.0 && z[1] < 0.0 && z[2] < 0.0) || (z[0] > 1.0 && z[1] > 1.0 && z[2] > 1.0) {
        return;
    }
    if params.cull != 0u && dot(cross(world[1] - world[0], world[2] - world[0]), n) <= 0.0 {
        return;
    }
    if beyond {
        // The viewport would clip it: the CPU bakes this pair.
        let at = 1u + 2u * atomicAdd(&fallback[0], 1u);
        if at + 1u < arrayLength(&fallback) {
            atomicStore(&fallback[at], l);
            atomicStore(&fallback[at + 1u], k);
        }
        return;
    }
    // raster::Setup::new: the sign of twice the area, exactly.
    let sign = det_sign(s[2] - s[0], s[5] - s[1], s[3] - s[1], s[4] - s[0]);
    if sign == 0 {
        return;
    }
    var rec: PairRec;
    if sign > 0 {
        rec.v = s;
        rec.z = z;
    } else {
        rec.v = array<i32, 6>(s[0], s[1], s[4], s[5], s[2], s[3]);
        rec.z = array<f32, 3>(z[0], z[2], z[1]);
    }
    rec.h = high_ids[k];
    rec.low = l;
    // Survivors only are drawn: each takes the next record and adds its
    // three vertices to the indirect draw.
    let slot = atomicAdd(&draw[0], 3u) / 3u;
    recs[slot] = rec;
}
