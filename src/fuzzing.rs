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
use crate::compare::{compare_where, Bounds};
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
    /// A map reader returned a map.
    Map {
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
    },
    /// Too short to make a case.
    TooShort,
    /// A bake ran and every check that applied held.
    Baked {
        /// Texels hit.
        hit: u64,
        /// The checks that ran (and passed), by name.
        ran: Vec<&'static str>,
        /// The checks that did not run, with the scope rule that left them
        /// out.
        skipped: Vec<(&'static str, String)>,
    },
}

/// What a check function records while it runs: which checks ran, and
/// which a scope rule left out and why.
#[derive(Debug, Default)]
struct Record {
    ran: Vec<&'static str>,
    skipped: Vec<(&'static str, String)>,
}

impl Record {
    fn ran(&mut self, check: &'static str) {
        self.ran.push(check);
    }

    fn skip(&mut self, check: &'static str, why: impl Into<String>) {
        self.skipped.push((check, why.into()));
    }

    fn outcome(self, hit: u64) -> Outcome {
        Outcome::Baked {
            hit,
            ran: self.ran,
            skipped: self.skipped,
        }
    }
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

/// Arbitrary bytes as a map file for `verify` (an EXR, a PNG or a TIFF, as
/// their first bytes say) after one byte choosing the channel and mask asked
/// for: a map whose values and mask cover its texels, or an error, never a
/// panic.
///
/// # Panics
/// When a map read has fewer or more values or mask flags than texels.
#[must_use]
pub fn read_map(data: &[u8]) -> Outcome {
    let Some((&pick, file)) = data.split_first() else {
        return Outcome::TooShort;
    };
    const CHANNELS: [Option<&str>; 4] = [None, Some("R"), Some("Y"), Some("A")];
    let channel = CHANNELS[usize::from(pick & 3)];
    let mask = CHANNELS[usize::from(pick >> 2 & 3)];
    // A budget of its own: a few bytes can ask for gigabytes, and the
    // fuzzer's limit (2 GiB in CI's smoke) is not the machine's.
    let path = std::path::Path::new("fuzz-map");
    match crate::MapFile::from_bytes_within(path, file, (channel, mask), 256 << 20) {
        Ok(m) => {
            let texels = m.width as usize * m.height as usize;
            assert_eq!(
                m.values.len(),
                texels,
                "values of a {}x{} map",
                m.width,
                m.height
            );
            if let Some(mask) = &m.mask {
                assert_eq!(mask.len(), texels, "mask of a {}x{} map", m.width, m.height);
            }
            Outcome::Map {
                width: m.width,
                height: m.height,
            }
        }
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
        // Arbitrary layouts own nothing often; the checks still hold.
        p.allow_empty = true;
        p
    }
}

/// Whether an input is read "on the map" ([`case`]): every length but a
/// whole number of floats after the three option bytes.
fn on_map(data: &[u8]) -> bool {
    (data.len() - 3) % 4 != 0
}

fn case(data: &[u8], max_size: u32) -> Option<Case> {
    if data.len() < 4 {
        return None;
    }
    let on_map = on_map(data);
    let floats: Vec<f32> = data[3..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let low = if on_map {
        covering_low(&floats)
    } else {
        let raw: Vec<f32> = floats
            .iter()
            .map(|f| if f.is_finite() { *f } else { 0.5 })
            .collect();
        free_triangles(&raw)
    };
    if low.triangles.is_empty() {
        return None;
    }
    // On the map, sizes from a quarter of the largest up, where the share
    // checks' texel counts can be reached.
    let size = if on_map {
        let least = max_size / 4;
        least + 1 + data[0] as u32 % (max_size - least)
    } else {
        1 + data[0] as u32 % max_size
    };
    Some(Case {
        size,
        max_dist: 0.02 + data[1] as f64 / 255.0,
        cull: data[2] & 1 == 1,
        seed: data[2],
        low: Mesh {
            source: "fuzz low".into(),
            ..low
        },
    })
}

/// Low triangles of five numbers per vertex (x, y, z, u, v), three
/// vertices each; numbers short of a whole triangle are left out.
fn free_triangles(floats: &[f32]) -> Mesh {
    let verts: Vec<&[f32]> = floats.chunks_exact(5).collect();
    let n = verts.len() / 3 * 3;
    Mesh {
        positions: verts[..n].iter().map(|v| [v[0], v[1], v[2]]).collect(),
        uvs: Some(verts[..n].iter().map(|v| [v[3], v[4]]).collect()),
        triangles: (0..n as u32 / 3)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
        ..Mesh::default()
    }
}

/// A layout read on the map: each number's bits as a share of a bounded
/// range. The first `5 x 9` numbers jitter the corners of a 2 x 2 grid of
/// quads that covers the map over the heightfield (positions by up to
/// 0.15, heights within +-0.1, UVs by up to 0.15); the rest are free
/// triangles (positions in `[-0.2, 1.2]`, heights within +-0.1, UVs in
/// `[-0.1, 1.1]`), listed first so that they own where they lie. So every
/// such input is a layout in scope whose texels the share checks can
/// count, from a real file's tidy grid to overlapping, folded triangles.
fn covering_low(floats: &[f32]) -> Mesh {
    let share = |f: &f32| (f.to_bits() >> 8) as f32 / (1u32 << 24) as f32;
    let (grid, free) = floats.split_at(floats.len().min(45));
    let bounded: Vec<f32> = free
        .iter()
        .enumerate()
        .map(|(k, f)| match k % 5 {
            0 | 1 => -0.2 + 1.4 * share(f),
            2 => -0.1 + 0.2 * share(f),
            _ => -0.1 + 1.2 * share(f),
        })
        .collect();
    let mut mesh = free_triangles(&bounded);
    let first = mesh.positions.len() as u32;
    let jitter = |k: usize, reach: f32| grid.get(k).map_or(0.0, |f| reach * (2.0 * share(f) - 1.0));
    let uvs = mesh.uvs.get_or_insert_with(Vec::new);
    for j in 0..3 {
        for i in 0..3 {
            let k = 5 * (3 * j + i);
            let (x, y) = (i as f32 * 0.5, j as f32 * 0.5);
            mesh.positions.push([
                x + jitter(k, 0.15),
                y + jitter(k + 1, 0.15),
                jitter(k + 2, 0.1),
            ]);
            uvs.push([x + jitter(k + 3, 0.15), y + jitter(k + 4, 0.15)]);
        }
    }
    let at = |i: u32, j: u32| first + 3 * j + i;
    for j in 0..2 {
        for i in 0..2 {
            let (p, q, r, s) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            mesh.triangles.extend([[p, q, r], [p, r, s]]);
        }
    }
    mesh
}

fn same_bits(a: &crate::TexelMap, b: &crate::TexelMap, what: &str) {
    same_bits_where(a, b, what, &|_| true);
}

/// [`same_bits`] on the texels whose owner `keep` accepts.
fn same_bits_where(
    a: &crate::TexelMap,
    b: &crate::TexelMap,
    what: &str,
    keep: &dyn Fn(u32) -> bool,
) {
    for t in 0..a.owner.len() {
        if a.owner[t] != NONE && !keep(a.owner[t]) {
            continue;
        }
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
    let mut record = Record::default();
    same_bits(&tree.map, &brute.map, "octree vs no tree");
    record.ran("octree=none");
    same_bits(&tree.map, &by_bvh.map, "octree vs BVH");
    record.ran("octree=bvh");
    // The owner map's invariants, counted independently of `counts()`.
    let (mut owned, mut missed) = (0u64, 0u64);
    for t in 0..tree.map.owner.len() {
        let o = tree.map.owner[t];
        assert!(o == NONE || (o as usize) < n_low, "owner {o} out of range");
        if o == NONE {
            assert_eq!(tree.map.winner[t], NONE, "a winner in an empty texel");
        } else {
            owned += 1;
            missed += (tree.map.winner[t] == NONE) as u64;
        }
    }
    let counts = tree.counts;
    assert_eq!((counts.owned, counts.miss), (owned, missed), "the counts");
    assert_eq!(brute.counts, counts, "the counts without the tree");
    assert_eq!(by_bvh.counts, counts, "the counts with the BVH");
    record.ran("owners");
    record.outcome(counts.hit)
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

/// The scope rules of the raster-against-reference checks, per low
/// triangle: `None` where the triangle is in scope, else why not. A
/// triangle out of scope leaves its own texels out of a check; the rest
/// stays in it.
struct Scope {
    /// The CPU's `f64` projection is accurate to far below a snap unit: the
    /// screen positions do not cancel from magnitudes beyond 1e11 texels.
    /// Where they do (a corner at 4e11 beside others at 1e-14, UVs at
    /// -2.5e10: found by fuzzing), the CPU's answer and the oracle's
    /// barycentric point are off by more than the bounds allow, and only
    /// the exact GPU mode can follow the CPU's rounding. Nor do its heights
    /// round by more than [`HEIGHT_ROUNDING`] of `D` ([`height_rounding`]).
    /// The portable and the ray bounds need it.
    projection: Vec<Option<String>>,
    /// The corners lie within 1e9 times the high mesh's coordinates: beyond,
    /// the oracle's ray origins round by more than the surface's size, and
    /// the per-ray walk's `f32` ray loses hits (a corner at -1.7e38). The
    /// ray checks need it; the GPU does not cast rays.
    origins: Vec<Option<String>>,
    /// The high mesh's edges lie at least [`SQUEEZE_TEXELS`] texels apart
    /// on the low triangle's map in its narrowest direction (its least
    /// scale, texels per world unit, times the high mesh's median edge).
    /// Where they do not (a fuzz find: a low triangle whose UV image is a
    /// needle 0.03 texels wide under a world triangle a tenth of a unit
    /// wide), every high edge runs almost along the line of texel centres
    /// it covers, within the snapping's reach of a large share of them, so
    /// the snapping alone flips the winner of more texels than SPEC 9's
    /// 99.5% leaves room for. Nor does the map stretch one direction more
    /// than [`STRETCH`] times the other. The ray shares need it; the
    /// allowance and the GPU's checks do not.
    squeeze: Vec<Option<String>>,
}

/// The least spacing of the high mesh's edges, in texels, on a low
/// triangle's map for the CPU/ray winner share to mean the rasterizer and
/// not the snapping (the `squeeze` scope rule): a centre within a snap unit
/// of an edge may change winner, so edges two texels apart leave about
/// one texel in 500 exposed, the share's margin.
pub const SQUEEZE_TEXELS: f64 = 2.0;

/// The most a low triangle's map may stretch one direction over another
/// for the CPU/ray winner share to mean the rasterizer (the `squeeze`
/// scope rule): stretched `r` times, every high edge runs within about
/// `1 / r` of the stretched direction, so where that is a row of texel
/// centres an edge within the snapping's reach (1/512 texel) of the row
/// stays within it for about `r / 512` texels, and the snapping alone
/// flips their winner. At 1000, two texels; the fuzz find it was made for,
/// stretched 2e6 times along the rows, flipped 111 texels of one row
/// (97.97% where SPEC 9 asks 99.5%).
pub const STRETCH: f64 = 1e3;

/// The median edge length of the high mesh, in world units.
fn median_edge(pair: &Pair) -> f64 {
    let mut lengths: Vec<f64> = pair
        .high
        .tris
        .iter()
        .flat_map(|t| {
            (0..3).map(move |k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let d = |j: usize| (a[j] - b[j]) as f64;
                (d(0) * d(0) + d(1) * d(1) + d(2) * d(2)).sqrt()
            })
        })
        .collect();
    lengths.sort_by(f64::total_cmp);
    lengths.get(lengths.len() / 2).copied().unwrap_or(0.0)
}

/// The largest rounding of the CPU's heights a low triangle's
/// `projection` scope rule allows, as a share of `D`: under a third of
/// the `1e-4 D` that the portable and the ray bounds allow, and the bound
/// `height_rounding` gives is about four times the rounding measured on
/// the needle it was made for.
pub const HEIGHT_ROUNDING: f64 = 3e-5;

/// How far `f64` rounding may move the CPU's height `c = N . (P - P0)` of
/// a point within `reach` of `P0` (SPEC 3): the normal's direction, from
/// the cross product of `E1` and `E2`, is off by about the machine epsilon
/// over the sine of the angle between them, and the height multiplies that
/// by the distance from `P0`. A needle whose sharp corner is `P0`, 3e6
/// world units from its short edge, rounds its heights by 1e-3 (a fuzz
/// find: 0.4% of `D` where the oracle, accurate there, was within 1e-10).
fn height_rounding(lp: &crate::LowProjection, reach: f64) -> f64 {
    let (e1, e2) = (lp.corners[1] - lp.corners[0], lp.corners[2] - lp.corners[0]);
    let sine = e1.cross(e2).length() / (e1.length() * e2.length());
    f64::EPSILON * reach / sine
}

/// The least and the largest scale of a low triangle's map (texels per
/// world unit in its narrowest and its widest direction): the singular
/// values of the rows `rx`, `ry`.
fn scales(lp: &crate::LowProjection) -> (f64, f64) {
    let (a, b, c) = (lp.rx.dot(lp.rx), lp.rx.dot(lp.ry), lp.ry.dot(lp.ry));
    let mean = 0.5 * (a + c);
    let spread = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    ((mean - spread).max(0.0).sqrt(), (mean + spread).sqrt())
}

impl Scope {
    fn new(pair: &Pair, setup: &LowSetup, max_dist: f64) -> Scope {
        let bound = pair.high.coordinate_bound();
        let edge = median_edge(pair);
        let (mut projection, mut origins, mut squeeze) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..pair.low.len() {
            let Some(lp) = setup.projection(i) else {
                projection.push(None);
                origins.push(None);
                squeeze.push(None);
                continue;
            };
            let (least, most) = scales(lp);
            squeeze.push(if least * edge < SQUEEZE_TEXELS {
                Some(format!("low triangle {i}: {least:.2} texels per world unit across, the high edges (median {edge:.2e}) under {SQUEEZE_TEXELS} texels apart"))
            } else if most.is_nan() || most > STRETCH * least {
                Some(format!("low triangle {i}: one direction stretched {:.1e} times the other, beyond {STRETCH:.0e}", most / least))
            } else {
                None
            });
            let reach = bound + lp.p0.abs().max_element();
            let magnitude =
                lp.s.iter()
                    .map(|s| s.abs().max_element())
                    .fold(0.0, f64::max)
                    + (lp.rx.abs() + lp.ry.abs()).max_element() * reach;
            let corners = lp
                .corners
                .iter()
                .fold(0f64, |m, c| m.max(c.abs().max_element()));
            // 1e11: the portable mode's depths at 6.3e11 broke its 99.9%
            // (a fuzz find, kept as a regression). A layout at 2.4e11 that
            // had broken the CPU/ray allowance was the oracle's barycentric
            // coordinates, taken from a far corner then; it passes now.
            let heights = height_rounding(lp, reach);
            projection.push(if magnitude >= 1e11 {
                Some(format!("low triangle {i}: screen positions from magnitudes of {magnitude:.1e} texels, beyond 1e11"))
            } else if heights.is_nan() || heights >= HEIGHT_ROUNDING * max_dist {
                Some(format!("low triangle {i}: heights rounded by up to {heights:.1e}, beyond {HEIGHT_ROUNDING:.0e} D"))
            } else {
                None
            });
            origins.push((corners >= 1e9 * bound.max(1e-30)).then(|| {
                format!("low triangle {i}: a corner at {corners:.1e}, beyond 1e9 times the high mesh's {bound:.1e}")
            }));
        }
        Scope {
            projection,
            origins,
            squeeze,
        }
    }

    /// The first reason one of `rules` gives for leaving a triangle out.
    fn first_reason<'a>(rules: &[&'a [Option<String>]]) -> Option<&'a String> {
        rules.iter().flat_map(|r| r.iter().flatten()).next()
    }

    /// Why no owned texel is left in a check, for its record.
    fn nothing_left(rules: &[&[Option<String>]]) -> String {
        match Scope::first_reason(rules) {
            Some(w) => format!("no owned texel in scope ({w})"),
            None => "no owned texel".into(),
        }
    }
}

/// Hit texels in scope from which a share bound means something: at 1000,
/// the portable 99.9% allows one difference.
pub const PORTABLE_SHARE_TEXELS: u64 = 1000;

/// Hit texels in scope from which the ray shares mean something.
pub const RAY_SHARE_TEXELS: u64 = 4000;

/// The least share of a GPU bake that the GPU itself must have computed
/// (owner texels and pairs, the rest from the CPU fallback) for a check to
/// count as a check of the GPU.
pub const GPU_SHARE: f64 = 0.5;

/// How much of a GPU bake the GPU computed: `(owner texels, pairs)` as
/// shares.
#[cfg(feature = "gpu")]
fn gpu_shares(bake: &crate::Bake) -> (f64, f64) {
    let t = bake.gpu.as_ref().expect("a GPU bake").timings_ms;
    let owned = bake.counts.owned.max(1) as f64;
    let owner = 1.0 - (t.fallback_owner_texels as f64 / owned).min(1.0);
    let pairs = 1.0 - (t.fallback_pairs as f64 / t.pairs.max(1) as f64).min(1.0);
    (owner, pairs)
}

/// Whether the environment says on purpose that the adapter has no 64-bit
/// shader floats, so that the exact check may not run.
#[cfg(feature = "gpu")]
fn no_f64_allowed() -> bool {
    std::env::var("DISPBAKE_ALLOW_NO_F64").is_ok_and(|v| v == "1")
}

/// Arbitrary low meshes over a heightfield, baked on the CPU and on the GPU.
/// The checks: `exact`, bit for bit in the exact mode; `exact-owners`, the
/// same where the GPU's own owner pass made most of the owner map;
/// `portable-locality`, every owner and winner difference of the portable
/// mode on an edge; `portable-depths`, the displacement share at any size
/// (below 1000 texels, every displacement); `portable-shares`, every share
/// of the portable bounds where at least [`PORTABLE_SHARE_TEXELS`] texels in
/// scope are hit. The portable checks leave out the low triangles whose
/// projection is out of scope (the README's fuzzing section). A check
/// counts as run only where the GPU itself computed at least
/// [`GPU_SHARE`] of what it checks (the pairs; the owner texels for
/// `exact-owners`), not the CPU fallback.
///
/// # Panics
/// When a bound breaks, when the GPU fails, or when the adapter lacks the
/// exact mode and `DISPBAKE_ALLOW_NO_F64=1` does not say so on purpose.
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
    let mut record = Record::default();
    // Credit a check to the GPU where it computed most of what it checks.
    let by_gpu = |record: &mut Record, check: &'static str, share: f64, what: &str| {
        if share >= GPU_SHARE {
            record.ran(check);
        } else {
            let why = format!(
                "the GPU computed {:.0}% of the {what}; the rest came from the CPU fallback",
                100.0 * share
            );
            record.skip(check, why);
        }
    };
    if gpu.supports_exact() {
        let g = baker
            .bake_with(Backend::GPU_EXACT, &p)
            .expect("the exact GPU bake runs");
        same_bits(&cpu, &g.map, "CPU vs GPU exact");
        let (owners, pairs) = gpu_shares(&g);
        by_gpu(&mut record, "exact", pairs, "pairs");
        by_gpu(&mut record, "exact-owners", owners, "owner texels");
    } else {
        assert!(
            no_f64_allowed(),
            "the exact check cannot run: {} has no 64-bit shader floats (set DISPBAKE_ALLOW_NO_F64=1 to accept that)",
            gpu.describe()
        );
        record.skip("exact", "no 64-bit shader floats (DISPBAKE_ALLOW_NO_F64=1)");
    }
    let g = baker
        .bake_with(Backend::GPU, &p)
        .expect("the portable GPU bake runs");
    let (_, pairs) = gpu_shares(&g);
    let (pair, setup) = (baker.pair(), baker.low_setup(c.size, c.size));
    let scope = Scope::new(pair, &setup, p.max_dist);
    let rules: [&[Option<String>]; 1] = [&scope.projection];
    let keep = |o: u32| scope.projection[o as usize].is_none();
    let cmp = compare_where(&cpu, &g.map, pair, &setup, Bounds::PORTABLE, &keep);
    if cmp.owned == 0 {
        record.skip("portable-locality", Scope::nothing_left(&rules));
    } else {
        let far = (cmp.owner_far, cmp.winner_far);
        assert_eq!(far, (0, 0), "CPU vs GPU portable: {:?}", cmp.failures);
        by_gpu(&mut record, "portable-locality", pairs, "pairs");
    }
    // The displacement share at any size: below 1000 texels, 99.9% means
    // every one.
    if cmp.winner_agree == 0 {
        record.skip("portable-depths", Scope::nothing_left(&rules));
    } else {
        let share = cmp.disp_within as f64 / cmp.winner_agree as f64;
        assert!(
            share >= Bounds::PORTABLE.disp_share,
            "CPU vs GPU portable: {:?}",
            cmp.failures
        );
        by_gpu(&mut record, "portable-depths", pairs, "pairs");
    }
    if cmp.hit_both >= PORTABLE_SHARE_TEXELS {
        assert!(cmp.within_bounds, "CPU vs GPU portable: {:?}", cmp.failures);
        by_gpu(&mut record, "portable-shares", pairs, "pairs");
    } else {
        let why = format!(
            "{} texels hit in scope, fewer than {PORTABLE_SHARE_TEXELS}",
            cmp.hit_both
        );
        record.skip("portable-shares", why);
    }
    record.outcome(cmp.hit_both)
}

/// Arbitrary low meshes over a heightfield, rasterized and ray-cast. The
/// checks: `binned=per-ray`, the oracle's two ways of finding candidates
/// give the same bits (where the ray origins are in scope, by the scope rules);
/// `ray-allowance`, every displacement where winners agree is within
/// `1e-4 D` plus the snapping allowance, and `ray-shares`, the CPU/ray
/// bounds' shares where at least [`RAY_SHARE_TEXELS`] texels are hit (both
/// where the projection and the origins are in scope).
///
/// # Panics
/// When a bound breaks.
#[must_use]
pub fn ray_vs_cpu(data: &[u8]) -> Outcome {
    let case = match RayCase::new(data) {
        Ok(case) => case,
        Err(outcome) => return outcome,
    };
    let RayCase {
        ref baker,
        ref params,
        ref setup,
        ref scope,
        ref cpu,
        ref ray,
    } = case;
    let pair = baker.pair();
    let mut record = Record::default();
    let origins = |o: u32| scope.origins[o as usize].is_none();
    let owned = |keep: &dyn Fn(u32) -> bool| cpu.owner.iter().any(|&o| o != NONE && keep(o));
    if owned(&origins) {
        let per_ray = baker
            .bake_with(Backend::Ray(RayWalk::PerRay), params)
            .expect("valid parameters")
            .map;
        same_bits_where(ray, &per_ray, "ray oracle binned vs per ray", &origins);
        record.ran("binned=per-ray");
    } else {
        record.skip("binned=per-ray", Scope::nothing_left(&[&scope.origins]));
    }
    let both = |o: u32| origins(o) && scope.projection[o as usize].is_none();
    let cmp = case.compare(&both);
    let rules: [&[Option<String>]; 2] = [&scope.projection, &scope.origins];
    if cmp.owned == 0 {
        record.skip("ray-allowance", Scope::nothing_left(&rules));
    } else {
        if cmp.disp_within != cmp.winner_agree {
            panic!(
                "displacements beyond the allowance ({:?}): {:?}",
                first_beyond(cpu, ray, pair, setup),
                cmp.failures
            );
        }
        record.ran("ray-allowance");
    }
    let spread = |o: u32| both(o) && scope.squeeze[o as usize].is_none();
    let cmp = case.compare(&spread);
    if cmp.hit_both >= RAY_SHARE_TEXELS {
        assert!(cmp.within_bounds, "CPU vs ray: {:?}", cmp.failures);
        record.ran("ray-shares");
    } else {
        let rules: [&[Option<String>]; 3] = [&scope.projection, &scope.origins, &scope.squeeze];
        let mut why = format!(
            "{} texels hit in scope, fewer than {RAY_SHARE_TEXELS}",
            cmp.hit_both
        );
        if let Some(w) = Scope::first_reason(&rules) {
            why += &format!("; left out: {w}");
        }
        record.skip("ray-shares", why);
    }
    record.outcome(cmp.hit_both)
}

/// A [`ray_vs_cpu`] input baked on the CPU and by the oracle (binned), with
/// its scope rules: what the check and the tests of its rules start from.
struct RayCase {
    baker: Baker,
    params: BakeParams,
    setup: std::sync::Arc<LowSetup>,
    scope: Scope,
    cpu: crate::TexelMap,
    ray: crate::TexelMap,
}

impl RayCase {
    /// The input's case, baked; the outcome where it makes none.
    fn new(data: &[u8]) -> Result<RayCase, Outcome> {
        let (c, baker) = surface_case(data, 160, TreeKind::Bvh)?;
        let params = c.params();
        let cpu = baker.bake(&params).expect("valid parameters").map;
        let ray = baker
            .bake_with(Backend::Ray(RayWalk::Binned), &params)
            .expect("valid parameters")
            .map;
        let setup = baker.low_setup(c.size, c.size);
        let scope = Scope::new(baker.pair(), &setup, params.max_dist);
        Ok(RayCase {
            baker,
            params,
            setup,
            scope,
            cpu,
            ray,
        })
    }

    /// The CPU/ray comparison on the texels whose owner `keep` accepts.
    fn compare(&self, keep: &dyn Fn(u32) -> bool) -> crate::Comparison {
        let pair = self.baker.pair();
        compare_where(&self.cpu, &self.ray, pair, &self.setup, Bounds::RAY, keep)
    }

    /// [`RayCase::new`] for a test's input, known to bake.
    #[cfg(test)]
    fn baked(data: &[u8]) -> RayCase {
        RayCase::new(data).expect("the input bakes")
    }
}

/// The first texel whose displacement is beyond `1e-4 D` plus the snapping
/// allowance, with its figures.
fn first_beyond(
    cpu: &crate::TexelMap,
    ray: &crate::TexelMap,
    pair: &Pair,
    setup: &LowSetup,
) -> Option<String> {
    let d = cpu.max_dist;
    (0..cpu.winner.len()).find_map(|t| {
        let (a, b) = (cpu.displacement(t)?, ray.displacement(t)?);
        if cpu.winner[t] != ray.winner[t] {
            return None;
        }
        let k = pair.high.ids.binary_search(&cpu.winner[t]).ok()?;
        let allow = crate::compare::snap_allowance(&pair.high.tris[k], cpu.owner[t], setup, d);
        ((a - b).abs() > 1e-4 * d + allow)
            .then(|| format!("texel {t}: cpu {a}, ray {b}, allowance {allow}"))
    })
}

/// Counts, over a fuzzing run, how often each outcome came and how often
/// each check ran, and prints the figures as one `tally:` line from time
/// to time (at powers of two and every 10,000 runs), so that a campaign's
/// log says in what share of its inputs each check was active.
pub fn tally(outcome: &Outcome) {
    use std::collections::BTreeMap;
    use std::sync::Mutex;
    static COUNTS: Mutex<BTreeMap<String, u64>> = Mutex::new(BTreeMap::new());
    let mut counts = COUNTS.lock().unwrap_or_else(|e| e.into_inner());
    let mut add = |k: &str| *counts.entry(k.to_string()).or_default() += 1;
    add("runs");
    match outcome {
        Outcome::Mesh { .. } => add("mesh"),
        Outcome::Map { .. } => add("map"),
        Outcome::Refused(_) => add("refused"),
        Outcome::TooShort => add("short"),
        Outcome::Baked { ran, .. } => {
            add("baked");
            for c in ran {
                add(c);
            }
        }
    }
    let runs = counts["runs"];
    if runs.is_power_of_two() || runs % 10_000 == 0 {
        let line: Vec<String> = counts
            .iter()
            .filter(|(k, _)| *k != "runs")
            .map(|(k, v)| format!("{k} {v} ({:.1}%)", 100.0 * *v as f64 / runs as f64))
            .collect();
        eprintln!("tally: {runs} runs: {}", line.join(", "));
    }
}

/// The command line's whole bake (`dispbake bake`, the binary at `bin`) on
/// fuzzed files and options, in a folder of its own under `work`. Where
/// bits 4 and 5 of the first byte are clear, the high and low meshes are
/// the input's bytes (split at the first `0xff`, the formats chosen by the
/// first byte's low bits); otherwise they are OBJ files of a heightfield
/// and a low mesh read on the map from the bytes (as the bake targets read
/// theirs), so that the successful path is walked as often as the failing
/// one. The options come from the second and third bytes, and the output
/// folder holds an earlier set of outputs. The checks: `status`, the exit
/// status is 0 or 1 (never a crash); `message`, a failure says `error:`
/// and why on one line; `set-intact`, after a failure the earlier set is
/// byte for byte as it was; `complete`, after a success the set is whole
/// and new; `no-temp`, no temporary file is left.
///
/// # Panics
/// When one of these promises breaks.
#[must_use]
pub fn bake_cli(bin: &std::path::Path, work: &std::path::Path, data: &[u8]) -> Outcome {
    let [formats, options, sizes, rest @ ..] = data else {
        return Outcome::TooShort;
    };
    let (high, low, ext): (Vec<u8>, Vec<u8>, [&str; 2]) = if formats >> 4 & 3 == 0 {
        let cut = rest.iter().position(|&b| b == 0xff).unwrap_or(rest.len());
        let ext = |k: u8| ["obj", "ply", "gltf", "glb"][(k & 3) as usize];
        let low = rest.get(cut + 1..).unwrap_or(&[]);
        (
            rest[..cut].to_vec(),
            low.to_vec(),
            [ext(*formats), ext(formats >> 2)],
        )
    } else {
        let floats: Vec<f32> = rest
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let high = crate::quality::to_obj(&surface(*sizes));
        let low = crate::quality::to_obj(&covering_low(&floats));
        (high, low, ["obj", "obj"])
    };
    let dir = work.join(format!("case-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).expect("a work folder");
    let (h, l) = (
        dir.join(format!("high.{}", ext[0])),
        dir.join(format!("low.{}", ext[1])),
    );
    std::fs::write(&h, high).expect("write the high mesh");
    std::fs::write(&l, low).expect("write the low mesh");
    let earlier = ["displacement.exr", "displacement.png", "report.json"];
    for name in earlier {
        std::fs::write(out.join(name), format!("earlier {name}")).expect("an earlier set");
    }
    let size = (1 + (sizes & 63) as u32).to_string();
    let dist = ["0.05", "0.5", "0", "-1", "inf", "1e-30", "3", "0.2"][(options & 7) as usize];
    let mut args: Vec<String> = [
        "bake",
        "--high",
        h.to_str().unwrap(),
        "--low",
        l.to_str().unwrap(),
        "--size",
        &size,
        "--max-dist",
        dist,
        "--out",
        out.to_str().unwrap(),
        "--padding",
        "2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for (bit, flag) in [
        (3, "--no-tree"),
        (4, "--maps"),
        (5, "--allow-empty"),
        (6, "--cull-backfaces"),
    ] {
        if options >> bit & 1 == 1 {
            args.push(flag.into());
        }
    }
    if options >> 7 == 1 {
        args.extend(["--tree".into(), "bvh".into()]);
        args.retain(|a| a != "--no-tree");
    }
    let run = std::process::Command::new(bin)
        .args(&args)
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    let mut record = Record::default();
    let code = run.status.code();
    assert!(
        matches!(code, Some(0 | 1)),
        "{args:?}: exit status {code:?}: {stderr}"
    );
    record.ran("status");
    let names = crate::output::folder_names(&out);
    assert!(
        !names.iter().any(|n| n.starts_with('.')),
        "{args:?}: temporary files left: {names:?}"
    );
    record.ran("no-temp");
    if code == Some(1) {
        let last = stderr.lines().last().unwrap_or("");
        assert!(
            last.starts_with("error: ") && last.len() > 10,
            "{args:?}: {stderr}"
        );
        record.ran("message");
        for name in earlier {
            let now = std::fs::read(out.join(name)).unwrap_or_default();
            assert!(
                now == format!("earlier {name}").as_bytes(),
                "{args:?}: {name} was touched: {stderr}"
            );
        }
        record.ran("set-intact");
    } else {
        for name in earlier {
            let now = std::fs::read(out.join(name)).unwrap_or_default();
            assert!(
                now != format!("earlier {name}").as_bytes(),
                "{args:?}: {name} is the earlier one"
            );
        }
        record.ran("complete");
    }
    let _ = std::fs::remove_dir_all(&dir);
    record.outcome(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The triangles a rule leaves out.
    fn left_out(rule: &[Option<String>]) -> Vec<usize> {
        (0..rule.len()).filter(|&i| rule[i].is_some()).collect()
    }

    /// Asserts that a comparison breaks the CPU/ray winner share.
    fn breaks_the_winner_share(cmp: &crate::Comparison) {
        assert!(!cmp.within_bounds, "the winner share holds: {cmp:?}");
        let winner = cmp.failures.iter().any(|f| f.contains("winner"));
        assert!(winner, "{:?}", cmp.failures);
    }

    /// The `squeeze` rule leaves out exactly the needle of its fuzz find,
    /// and without the rule that input breaks the CPU/ray winner share.
    #[test]
    fn the_squeeze_rule_leaves_out_the_needle_it_was_made_for() {
        let r = RayCase::baked(include_bytes!(
            "../fuzz/regressions/ray_vs_cpu/baked-uv-needle-squeezing-the-high-edges-onto-the-texel-centres.bin"
        ));
        assert_eq!(left_out(&r.scope.squeeze), [4], "{:?}", r.scope.squeeze);
        breaks_the_winner_share(&r.compare(&|_| true));
        let rest = r.compare(&|o| o != 4);
        assert!(rest.within_bounds, "{:?}", rest.failures);
    }

    /// The stretch part of the `squeeze` rule leaves out exactly the UV
    /// needle of its fuzz find, stretched 2e6 times along the rows, and
    /// without the rule that input breaks the CPU/ray winner share.
    #[test]
    fn the_stretch_rule_leaves_out_the_needle_it_was_made_for() {
        let r = RayCase::baked(include_bytes!(
            "../fuzz/regressions/ray_vs_cpu/baked-uv-needle-stretched-2e6-times-along-the-rows.bin"
        ));
        assert_eq!(left_out(&r.scope.squeeze), [3], "{:?}", r.scope.squeeze);
        assert!(r.scope.squeeze[3].as_ref().unwrap().contains("stretched"));
        let all = r.compare(&|_| true);
        assert!(all.hit_both >= RAY_SHARE_TEXELS, "{all:?}");
        breaks_the_winner_share(&all);
    }

    /// The layout at 2.4e11 texels that broke the CPU/ray allowance by 1%
    /// (and lowered the `projection` rule from 1e12 to 1e11) keeps it with
    /// every triangle in: it was the oracle's barycentric coordinates, taken
    /// from a far corner then.
    #[test]
    fn the_layout_at_2_4e11_texels_keeps_the_ray_allowance() {
        let r = RayCase::baked(include_bytes!(
            "../fuzz/regressions/ray_vs_cpu/baked-low-triangle-at-2.4e11-texels-broke-the-allowance-by-1pc.bin"
        ));
        let all = r.compare(&|_| true);
        assert!(all.winner_agree > 0, "{all:?}");
        assert_eq!(all.disp_within, all.winner_agree, "{:?}", all.failures);
    }

    /// The fuzz find of a needle whose sharp corner `P0` lies 3e6 world
    /// units from its short edge, the only part on the map.
    const NEEDLE: &[u8] = include_bytes!(
        "../fuzz/regressions/ray_vs_cpu/baked-needle-3e6-from-its-short-edge-cpu-heights-and-oracle-origins.bin"
    );

    /// The ray bake of `c` with low triangle `i`'s corners listed from the
    /// `turns`-th on (the same triangle, winding and normal).
    fn ray_with_corners_rotated(c: &Case, i: usize, turns: usize) -> crate::TexelMap {
        let mut low = c.low.clone();
        low.triangles[i].rotate_left(turns);
        let pair = Pair::new(&surface(c.seed), &low).unwrap();
        Baker::new(pair, TreeKind::Bvh)
            .bake_with(Backend::Ray(RayWalk::Binned), &c.params())
            .unwrap()
            .map
    }

    /// The oracle's rays do not depend on which corner a low triangle lists
    /// first: on the needle, from its sharp corner 1e8 texels away, the
    /// barycentric coordinates of a texel centre cancelled to a quarter of
    /// a texel before they were taken from the corner opposite the longest
    /// edge.
    #[test]
    fn the_oracles_rays_do_not_depend_on_the_first_corner() {
        let c = case(NEEDLE, 160).unwrap();
        let ray = ray_with_corners_rotated(&c, 3, 0);
        let mut hits = 0;
        for turns in [1, 2] {
            let turned = ray_with_corners_rotated(&c, 3, turns);
            for t in 0..ray.owner.len() {
                if ray.owner[t] != 3 || ray.winner[t] == NONE {
                    continue;
                }
                assert_eq!(turned.winner[t], ray.winner[t], "texel {t}");
                let (a, b) = (turned.depth[t], ray.depth[t]);
                assert!((a - b).abs() <= 1e-9, "texel {t}: depth {a} against {b}");
                hits += 1;
            }
        }
        assert!(hits > 0, "the needle's texels are hit");
    }

    /// The height rule leaves out exactly the needle, whose heights the
    /// CPU rounds by 0.4% of `D`, and without the rule the needle breaks
    /// the CPU/ray allowance.
    #[test]
    fn the_heights_rule_leaves_out_the_needle_it_was_made_for() {
        let r = RayCase::baked(NEEDLE);
        let rule = &r.scope.projection;
        assert_eq!(left_out(rule), [3], "{rule:?}");
        assert!(rule[3].as_ref().unwrap().contains("heights"));
        let all = r.compare(&|_| true);
        assert!(
            all.owned > 0 && all.disp_within < all.winner_agree,
            "{all:?}"
        );
        let rest = r.compare(&|o| o != 3);
        assert_eq!(rest.disp_within, rest.winner_agree, "{:?}", rest.failures);
    }

    /// Inputs read on the map cover it: a grid of 8 low triangles after
    /// the free ones, at sizes from a quarter of the largest.
    #[test]
    fn an_input_read_on_the_map_covers_it() {
        let mut data = vec![0u8, 100, 0];
        data.extend(std::iter::repeat_n(0x5a, 4 * (45 + 15) + 1));
        let c = case(&data, 96).unwrap();
        assert_eq!(c.low.triangles.len(), 1 + 8);
        assert!(c.size > 24, "{}", c.size);
        data.pop();
        let raw = case(&data, 96).unwrap();
        assert_eq!(
            raw.low.triangles.len(),
            4,
            "a whole number of floats is raw"
        );
        assert_eq!(raw.size, 1);
    }
}
