// The depth passes' vertex stage, shared by exact_raster.wgsl and
// portable_raster.wgsl (after their *_common.wgsl, which define `Params`
// with the viewport, `PairRec` with `v` and `h`, and `SKIP`): each record
// is one triangle at its snapped corners.

@group(0) @binding(5) var<storage, read> recs: array<PairRec>;

struct VOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) @interpolate(flat) item: u32,
}

// A snapped position (1/256 texel) in clip space, exactly: every step is a
// power-of-two scale or an exact sum in f32 within the viewport.
fn clip_position(x: i32, y: i32) -> vec4<f32> {
    let sx = f32(x) / 256.0 - params.view_x0;
    let sy = f32(y) / 256.0 - params.view_y0;
    return vec4<f32>(sx * (2.0 / params.view_size) - 1.0, 1.0 - sy * (2.0 / params.view_size), 0.5, 1.0);
}

const NOWHERE: vec4<f32> = vec4<f32>(-2.0, -2.0, 0.5, 1.0);

@vertex
fn vs_pairs(@builtin(vertex_index) vi: u32) -> VOut {
    let p = vi / 3u;
    let j = vi % 3u;
    var out: VOut;
    out.item = p;
    if recs[p].h == SKIP {
        out.pos = NOWHERE;
    } else {
        out.pos = clip_position(recs[p].v[2u * j], recs[p].v[2u * j + 1u]);
    }
    return out;
}

fn texel(pos: vec4<f32>) -> u32 {
    return u32(pos.y) * params.width + u32(pos.x);
}
