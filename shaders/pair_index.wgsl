// Which (low, high) pair a set-up invocation projects, shared by
// exact_setup.wgsl and portable_setup.wgsl (after their *_common.wgsl):
// every high triangle against the low triangles from first_pair on, or the
// culling tree's list.

@group(0) @binding(4) var<storage, read> pairs: array<vec2<u32>>;

fn pair_at(p: u32) -> vec2<u32> {
    if params.all_pairs != 0u {
        return vec2<u32>(params.first_pair + p / params.n_high, p % params.n_high);
    }
    return pairs[p];
}
