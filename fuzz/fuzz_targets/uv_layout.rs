//! Arbitrary low meshes (degenerate, overlapping, out-of-range, huge or
//! collinear UVs) over a small high mesh: the bakes with the octree, the BVH
//! and no tree are the same bits, and the owner map keeps its invariants.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    dispbake::fuzzing::tally(&dispbake::fuzzing::uv_layout(data));
});
