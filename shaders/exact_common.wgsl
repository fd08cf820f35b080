// The GPU bake in 64-bit floats (`gpu-exact`): bit for bit with the CPU
// reference of src/backend/cpu.rs and src/raster.rs. Read beside them: the
// same names, the same steps in the same order.
//
// Passes, in one submission per batch:
//   owner:  low triangles, CPU-snapped, atomicMin of the low index per texel
//   setup:  per (low, high) pair: project, depth, reject, back-face, snap,
//           orient (a compute pass writing one PairRec per pair)
//   hi/lo/win: the pairs drawn three times; each fragment recomputes its
//           depth exactly and takes part in an atomicMin of the high word of
//           the depth's bits, then of the low word among equal high words,
//           then of the high index among equal depths: the smallest (z, h).
// The hardware rasterizer decides coverage (8 sub-pixel bits, top-left
// rule); every position it sees is already snapped, so it rounds nothing.

// Twin: ExactParams in src/backend/gpu/layout.rs.
struct Params {
    width: u32,
    height: u32,
    cull: u32,
    all_pairs: u32,
    n_high: u32,
    first_pair: u32,
    n_pairs: u32,
    // Largest |snapped coordinate| (1/256 texel) inside the viewport.
    guard: u32,
    max_dist: f64,
    view_x0: f32,
    view_y0: f32,
    view_size: f32,
    n_low: u32,
    _pad0: u32,
    _pad1: u32,
}

// One projected pair; h == SKIP when it covers nothing (twin: ExactPairRec
// in src/backend/gpu/layout.rs).
struct PairRec {
    v: array<i32, 6>,
    h: u32,
    low: u32,
    z: array<f64, 3>,
    area: f64,
}

const SKIP: u32 = 0xffffffffu;
// Mirrors cpu.rs: all corners beyond the far plane by this much.
const FAR_REJECT: f64 = 1.000000001lf;

@group(0) @binding(0) var<uniform> params: Params;
// Per low triangle (twin: ExactLow in src/backend/gpu/layout.rs): the
// projection's P0, rows and N, the screen position S0 of P0, and 1 when it
// takes part in the bake.
struct LowRec {
    p0: array<f64, 3>,
    rx: array<f64, 3>,
    ry: array<f64, 3>,
    n: array<f64, 3>,
    s0: array<f64, 2>,
    valid: f64,
    _pad: f64,
}

@group(0) @binding(1) var<storage, read> low: array<LowRec>;
