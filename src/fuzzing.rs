//! The checks the fuzz targets run (`fuzz/`), kept in the library so that
//! `cargo test` replays every saved input through the very same code
//! (`tests/fuzz_regressions.rs`). Each check turns arbitrary bytes into a
//! case, runs it, and returns what happened; a broken invariant panics, as
//! libFuzzer needs.

#[cfg(feature = "gpu")]
use std::sync::Arc;

#[cfg(feature = "gpu")]
use crate::backend::gpu::Gpu;
use crate::backend::{Backend, RayWalk};
use crate::compare::{compare, Bounds};
use crate::{samples, BakeParams, Baker, LowSetup, Mesh, Pair, TreeKind, NONE};

/// What one input led to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// A reader returned a mesh.
    Mesh {
        /// Its vertices.
        vertices: usize,
        /// Its triangles.
        triangles: usize,
    },
    /// A reader, or the pair's validation, refused the input; the message.
    Refused(String),
    /// Too short to make a case.
    TooShort,
    /// A bake ran and every invariant held; texels hit.
    Baked {
        /// Texels hit.
        hit: u64,
    },
}

/// Arbitrary bytes as a mesh file of `format` (`obj`, `ply`, `gltf`,
/// `glb`): a mesh or an error, never a panic.
#[must_use]
pub fn read(format: &str, data: &[u8]) -> Outcome {
    let name = format!("fuzz.{format}");
    match Mesh::from_bytes(std::path::Path::new(&name), format, data) {
        Ok(m) => Outcome::Mesh {
            vertices: m.positions.len(),
            triangles: m.triangles.len(),
        },
        Err(e) => Outcome::Refused(e.to_string()),
    }
}

/// The case a byte string describes: map size, `D`, back-face culling, a
/// seed, and low triangles of five `f32` each per vertex (x, y, z, u, v;
/// non-finite values replaced by 0.5).
struct Case {
    size: u32,
    max_dist: f64,
    cull: bool,
    seed: u8,
    low: Mesh,
}

impl Case {
    fn params(&self) -> BakeParams {
        let mut p = BakeParams::new(self.size, self.size, self.max_dist);
        p.cull_backfaces = self.cull;
        p
    }
}

fn case(data: &[u8], max_size: u32) -> Option<Case> {
    if data.len() < 4 {
        return None;
    }
    let floats: Vec<f32> = data[3..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .map(|f| if f.is_finite() { f } else { 0.5 })
        .collect();
    let verts: Vec<&[f32]> = floats.chunks_exact(5).collect();
    let n = verts.len() / 3 * 3;
    if n == 0 {
        return None;
    }
    Some(Case {
        size: 1 + (data[0] as u32 % max_size),
        max_dist: 0.02 + data[1] as f64 / 255.0,
        cull: data[2] & 1 == 1,
        seed: data[2],
        low: Mesh {
            source: "fuzz low".into(),
            positions: verts[..n].iter().map(|v| [v[0], v[1], v[2]]).collect(),
            uvs: Some(verts[..n].iter().map(|v| [v[3], v[4]]).collect()),
            triangles: (0..n as u32 / 3)
                .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
                .collect(),
        },
    })
}

fn same_bits(a: &crate::TexelMap, b: &crate::TexelMap, what: &str) {
    for t in 0..a.owner.len() {
        assert!(
            a.owner[t] == b.owner[t]
                && a.winner[t] == b.winner[t]
                && a.depth[t].to_bits() == b.depth[t].to_bits(),
            "{what}: texel {t} differs: owner {} vs {}, winner {} vs {}, depth {} vs {}",
            a.owner[t],
            b.owner[t],
            a.winner[t],
            b.winner[t],
            a.depth[t],
            b.depth[t]
        );
    }
}

/// Arbitrary low meshes (degenerate, overlapping, out-of-range, huge or
/// collinear UVs) over a small random high mesh: the bakes with the octree,
/// with the BVH and without a tree are the same bits, and the owner map
/// keeps its invariants.
///
/// # Panics
/// When an invariant breaks.
#[must_use]
pub fn uv_layout(data: &[u8]) -> Outcome {
    let Some(c) = case(data, 48) else {
        return Outcome::TooShort;
    };
    let (high, _) = samples::random_pair(c.seed as u64, 2, 64);
    let pair = match Pair::new(&high, &c.low) {
        Ok(p) => p,
        Err(e) => return Outcome::Refused(e.to_string()),
    };
    let n_low = pair.low.len();
    let bvh = Baker::new(pair.clone(), TreeKind::Bvh);
    let baker = Baker::new(pair, TreeKind::Octree);
    let mut p = c.params();
    let tree = baker.bake(&p).expect("valid parameters");
    let by_bvh = bvh.bake(&p).expect("valid parameters");
    p.use_tree = false;
    let brute = baker.bake(&p).expect("valid parameters");
    same_bits(&tree.map, &brute.map, "octree vs no tree");
    same_bits(&tree.map, &by_bvh.map, "octree vs BVH");
    let counts = tree.counts;
    assert_eq!(counts.hit + counts.miss, counts.owned);
    for t in 0..tree.map.owner.len() {
        let o = tree.map.owner[t];
        assert!(o == NONE || (o as usize) < n_low, "owner {o} out of range");
        if o == NONE {
            assert_eq!(tree.map.winner[t], NONE, "a winner in an empty texel");
        }
    }
    Outcome::Baked { hit: counts.hit }
}

/// The high surface the raster-against-raster and raster-against-ray
/// checks bake: a jittered heightfield (triangles meet only at edges, as
/// the portable and ray bounds assume).
fn surface(seed: u8) -> Mesh {
    samples::heightfield(&mut samples::Rng::new(seed as u64), 12, 0.0)
}

/// The case of `data` over the heightfield, and its baker with `kind`;
/// the outcome instead where there is no case or no valid pair.
fn surface_case(data: &[u8], max_size: u32, kind: TreeKind) -> Result<(Case, Baker), Outcome> {
    let c = case(data, max_size).ok_or(Outcome::TooShort)?;
    let pair = Pair::new(&surface(c.seed), &c.low).map_err(|e| Outcome::Refused(e.to_string()))?;
    Ok((c, Baker::new(pair, kind)))
}

/// Whether every low triangle's `f64` projection is accurate to far below a
/// snap unit: its screen positions do not cancel from magnitudes beyond
/// 1e12 texels. Where they do (a corner at 4e11 beside others at 1e-14,
/// UVs at -2.5e10: found by fuzzing), the CPU's answer, and the oracle's
/// barycentric point, are off by more than the bounds allow, and only the
/// exact GPU mode can follow the CPU's rounding. Nor do its corners lie
/// beyond 1e9 times the high mesh's coordinates, where the oracle's ray
/// origins round by more than the surface's size.
fn well_conditioned(pair: &Pair, setup: &LowSetup) -> bool {
    let bound = pair.high.coordinate_bound();
    setup.projections.iter().flatten().all(|lp| {
        let reach = bound + lp.p0.abs().max_element();
        let magnitude =
            lp.s.iter()
                .map(|s| s.abs().max_element())
                .fold(0.0, f64::max)
                + (lp.rx.abs() + lp.ry.abs()).max_element() * reach;
        // The oracle's ray origins are points of the low triangle: their
        // rounding follows its corners' magnitudes (a corner at -1.7e38).
        let corners = lp
            .corners
            .iter()
            .fold(0f64, |m, c| m.max(c.abs().max_element()));
        magnitude < 1e12 && corners < 1e9 * bound.max(1e-30)
    })
}

/// Arbitrary low meshes over a heightfield, baked on the CPU and on the GPU:
/// bit for bit in the exact mode (where the adapter has it), and within the
/// portable bounds of SPEC 9 in the portable mode when the map has enough
/// hit texels for its shares to mean something (1000), the CPU's own
/// projection is accurate to far below a snap unit (screen magnitudes
/// below 1e12 texels).
///
/// # Panics
/// When a bound breaks, or the GPU fails.
#[cfg(feature = "gpu")]
#[must_use]
pub fn gpu_vs_cpu(gpu: &Arc<Gpu>, data: &[u8]) -> Outcome {
    let (c, baker) = match surface_case(data, 96, TreeKind::Octree) {
        Ok(v) => v,
        Err(outcome) => return outcome,
    };
    baker.use_gpu(Arc::clone(gpu));
    let p = c.params();
    let cpu = baker.bake(&p).expect("valid parameters").map;
    if gpu.supports_exact() {
        let g = baker
            .bake_with(Backend::GPU_EXACT, &p)
            .expect("the exact GPU bake runs");
        same_bits(&cpu, &g.map, "CPU vs GPU exact");
    }
    let g = baker
        .bake_with(Backend::GPU, &p)
        .expect("the portable GPU bake runs");
    let (pair, setup) = (baker.pair(), baker.low_setup(c.size, c.size));
    let cmp = compare(&cpu, &g.map, pair, &setup, Bounds::PORTABLE);
    // The portable bounds compare with the CPU's f64 projection, which is
    // only as good as its rounding (see `well_conditioned`).
    let well_conditioned = well_conditioned(pair, &setup);
    if cmp.hit_both >= 1000 && well_conditioned {
        assert!(cmp.within_bounds, "CPU vs GPU portable: {:?}", cmp.failures);
    }
    Outcome::Baked { hit: cmp.hit_both }
}

/// Arbitrary low meshes over a heightfield, rasterized and ray-cast: the
/// owners agree; where every low triangle is well conditioned, the
/// oracle's two ways of finding candidates give the same bits, every
/// displacement where winners agree is within `1e-4 D` plus the snapping
/// allowance, and the winners agree on 99.5% of the texels hit by both when
/// there are enough of them (4000) for the share to mean something.
///
/// # Panics
/// When a bound breaks.
#[must_use]
pub fn ray_vs_cpu(data: &[u8]) -> Outcome {
    let (c, baker) = match surface_case(data, 160, TreeKind::Bvh) {
        Ok(v) => v,
        Err(outcome) => return outcome,
    };
    let p = c.params();
    let cpu = baker.bake(&p).expect("valid parameters").map;
    let bake = |walk| {
        baker
            .bake_with(Backend::Ray(walk), &p)
            .expect("valid parameters")
            .map
    };
    let ray = bake(RayWalk::Binned);
    let (pair, setup) = (baker.pair(), baker.low_setup(c.size, c.size));
    let cmp = compare(&cpu, &ray, pair, &setup, Bounds::RAY);
    assert_eq!(cmp.owner_agree, cmp.owned, "the owner map is shared");
    if !well_conditioned(pair, &setup) {
        return Outcome::Baked { hit: cmp.hit_both };
    }
    // The traversal walks obvhs's f32 boxes with an f32 ray, which lose
    // hits where the projection is ill conditioned (a low corner at -1.7e38).
    let walked = bake(RayWalk::PerRay);
    same_bits(&ray, &walked, "ray oracle binned vs traversal");
    if cmp.disp_within != cmp.winner_agree {
        // Name the first texel beyond, with its figures.
        let d = c.max_dist;
        let worst = (0..cpu.winner.len()).find_map(|t| {
            let (a, b) = (cpu.displacement(t)?, ray.displacement(t)?);
            if cpu.winner[t] != ray.winner[t] {
                return None;
            }
            let k = pair.high.ids.binary_search(&cpu.winner[t]).ok()?;
            let allow = crate::compare::snap_allowance(&pair.high.tris[k], cpu.owner[t], &setup, d);
            ((a - b).abs() > 1e-4 * d + allow)
                .then(|| format!("texel {t}: cpu {a}, ray {b}, allowance {allow}"))
        });
        panic!(
            "displacements beyond the allowance ({worst:?}): {:?}",
            cmp.failures
        );
    }
    if cmp.hit_both >= 4000 {
        assert!(cmp.within_bounds, "CPU vs ray: {:?}", cmp.failures);
    }
    Outcome::Baked { hit: cmp.hit_both }
}
