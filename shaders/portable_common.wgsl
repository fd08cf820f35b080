// The portable GPU bake (`gpu`): 32-bit floats and integers, any adapter.
// The same steps as exact_*.wgsl and src/backend/cpu.rs, with one difference
// the bounds of SPEC 9 allow for: depths are f32, interpolated in f32 from
// the snapped corners.
//
// The snapped positions are what must not differ: on a surface steep against
// D, a corner snapped one unit (1/256 texel) away from the CPU's moves depths
// by more than the portable bound. f32 arithmetic lands within rounding of a
// half unit often enough to matter, and error-free float transforms are
// simplified away by shader compilers. So the projection runs in integers,
// which no compiler may reassociate: positions are 64-bit fixed point on a
// grid of 2^-E world units (differences are exact), each matrix row is
// 31-bit fixed point, and the products are summed in 96 bits, as
// little-endian u32 limbs (ARCHITECTURE.md, "The portable projection").
//
// Passes, in one submission per batch:
//   owner:  low triangles, CPU-snapped, atomicMin of the low index per texel
//           (owner.wgsl, shared with the exact mode)
//   setup:  per (low, high) pair: project, depth, reject, back-face, snap,
//           orient (a compute pass writing one PairRec per surviving pair)
//   key/win: the pairs drawn twice; each fragment interpolates its depth and
//           takes part in an atomicMin of the depth's bits (non-negative f32
//           sort as their bits), then of the high index among equal depths.

// Twin: PortableParams in src/backend/gpu/layout.rs.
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
    // E: world positions are integers times 2^-E.
    fixed_exp: i32,
    // Largest |snapped coordinate| (1/256 texel) inside the viewport.
    guard: u32,
    _pad0: u32,
    _pad1: u32,
}

// One projected pair, oriented to a positive area (twin: PortablePairRec in
// src/backend/gpu/layout.rs).
struct PairRec {
    v: array<i32, 6>,
    h: u32,
    low: u32,
    z: array<f32, 3>,
    _pad: u32,
}

const SKIP: u32 = 0xffffffffu;

// Per low triangle, in u32 words: the origin (the high mesh's box centre,
// the same for all) in fixed point (3 x 2 limbs), N (3 f32), the rows times
// 256 times 2^F_x and 2^F_y (6 i32), the shifts E + F - 32 of each row (2),
// the screen position of the origin times 256 times 2^32 (2 x 3 limbs), 1
// when it takes part in the bake, N times 2^F_n (3 i32) with its shift
// E + F_n - 32, N . (origin - P0) times 2^32 (3 limbs), for the height
// c = N . (P - P0), and the rows' remainders times 2^(F + 31) (6 i32).
// Twin: PortableLow in src/backend/gpu/layout.rs (a test checks these
// offsets against its fields).
const LOW_STRIDE: u32 = 37u;
const LOW_NROW: u32 = 24u;
const LOW_NSHIFT: u32 = 27u;
const LOW_N: u32 = 6u;
const LOW_ROWS: u32 = 9u;
const LOW_SHIFT: u32 = 15u;
const LOW_S0: u32 = 17u;
const LOW_VALID: u32 = 23u;
const LOW_C0: u32 = 28u;
const LOW_ROWS_LO: u32 = 31u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> low: array<u32>;

// Multi-word integers: little-endian u32 limbs, two's complement.

// The full 64-bit product of two u32, from 16-bit halves.
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let lo = (p00 & 0xffffu) | (mid << 16u);
    let hi = a1 * b1 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(lo, hi);
}

fn sub64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let borrow = select(0u, 1u, a.x < b.x);
    return vec2<u32>(a.x - b.x, a.y - b.y - borrow);
}

fn add96(a: vec3<u32>, b: vec3<u32>) -> vec3<u32> {
    let x = a.x + b.x;
    let c0 = select(0u, 1u, x < a.x);
    let y0 = a.y + b.y;
    let c1 = select(0u, 1u, y0 < a.y);
    let y = y0 + c0;
    let c2 = c1 + select(0u, 1u, y < y0);
    return vec3<u32>(x, y, a.z + b.z + c2);
}

fn neg96(a: vec3<u32>) -> vec3<u32> {
    return add96(~a, vec3<u32>(1u, 0u, 0u));
}

// The exact product of two i32.
fn mul_i64(a: i32, b: i32) -> vec2<u32> {
    let p = mul_wide(u32(abs(a)), u32(abs(b)));
    if (a < 0) != (b < 0) {
        return sub64(vec2<u32>(0u, 0u), p);
    }
    return p;
}

// A signed 64-bit integer rounded to f32: the magnitude's limbs are added,
// so that small negative values stay exact.
fn to_f32(x: vec2<u32>) -> f32 {
    let neg = (x.y >> 31u) != 0u;
    var m = x;
    if neg {
        m = sub64(vec2<u32>(0u, 0u), x);
    }
    let v = f32(m.y) * 4294967296.0 + f32(m.x);
    return select(v, -v, neg);
}

// m * d for a 32-bit signed m and a 64-bit signed d, in 96 bits.
fn mul_96(m: i32, d: vec2<u32>) -> vec3<u32> {
    let dneg = (d.y >> 31u) != 0u;
    var ad = d;
    if dneg {
        ad = sub64(vec2<u32>(0u, 0u), d);
    }
    let am = u32(abs(m));
    let lo = mul_wide(am, ad.x);
    let hi = mul_wide(am, ad.y);
    let mid = lo.y + hi.x;
    let p = vec3<u32>(lo.x, mid, hi.y + select(0u, 1u, mid < lo.y));
    if dneg != (m < 0) {
        return neg96(p);
    }
    return p;
}

// 32 bits of hi:lo from bit b on.
fn funnel(lo: u32, hi: u32, b: u32) -> u32 {
    if b == 0u {
        return lo;
    }
    return (lo >> b) | (hi << (32u - b));
}

fn limb(x: vec3<u32>, i: u32) -> u32 {
    if i < 3u {
        return x[i];
    }
    return select(0u, 0xffffffffu, (x.z >> 31u) != 0u);
}

// x >> s (arithmetic), s below 96.
fn shr96(x: vec3<u32>, s: u32) -> vec3<u32> {
    let w = s / 32u;
    let b = s % 32u;
    return vec3<u32>(
        funnel(limb(x, w), limb(x, w + 1u), b),
        funnel(limb(x, w + 1u), limb(x, w + 2u), b),
        funnel(limb(x, w + 2u), limb(x, w + 3u), b),
    );
}
