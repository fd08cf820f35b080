//! Arbitrary low meshes (degenerate, overlapping, out-of-range, huge or
//! collinear UVs) over a fixed high mesh: the bake with the tree equals the
//! bake without it, and the owner map keeps its invariants.
#![no_main]

use dispbake::{BakeParams, Baker, Mesh, Pair, TreeKind, NONE};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let size = 1 + (data[0] as u32 % 48);
    let d = 0.02 + data[1] as f64 / 255.0;
    let cull = data[2] & 1 == 1;
    // Each low vertex takes 5 f32s from the input: x, y, z, u, v.
    let floats: Vec<f32> = data[3..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .map(|f| if f.is_finite() { f } else { 0.5 })
        .collect();
    let verts: Vec<&[f32]> = floats.chunks_exact(5).collect();
    if verts.len() < 3 {
        return;
    }
    let n = verts.len() / 3 * 3;
    let low = Mesh {
        source: "fuzz low".into(),
        positions: verts[..n].iter().map(|v| [v[0], v[1], v[2]]).collect(),
        uvs: Some(verts[..n].iter().map(|v| [v[3], v[4]]).collect()),
        triangles: (0..n as u32 / 3)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
    };
    let (high, _) = dispbake::samples::random_pair(data[2] as u64, 2, 64);
    let Ok(pair) = Pair::new(&high, &low) else {
        return;
    };
    let baker = Baker::new(pair, TreeKind::Octree);
    let mut p = BakeParams::new(size, size, d);
    p.cull_backfaces = cull;
    let tree = baker.bake(&p).unwrap();
    p.use_tree = false;
    let brute = baker.bake(&p).unwrap();
    assert_eq!(tree.map.winner, brute.map.winner);
    assert!(tree
        .map
        .depth
        .iter()
        .zip(&brute.map.depth)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    let c = tree.counts;
    assert_eq!(c.hit + c.miss, c.owned);
    for t in 0..tree.map.owner.len() {
        let o = tree.map.owner[t];
        assert!(o == NONE || (o as usize) < n / 3);
        if o == NONE {
            assert_eq!(tree.map.winner[t], NONE);
        }
    }
});
