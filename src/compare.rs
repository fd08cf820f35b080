//! How far two bakes differ, against the bounds of SPEC 9.
//!
//! [`compare`] counts what SPEC 9 bounds (owner, winner, hit/miss and
//! displacement agreement), checks the locality rules of the portable
//! bounds (an owner difference must sit within 1/256 texel of a low UV
//! edge, a winner difference within 1/256 texel of an edge the two winners
//! share), and returns a [`Comparison`] that says whether the pair is within
//! [`Bounds`], with a picture of where the two differ.
//!
//! # The rasterizer against the oracle
//!
//! SPEC 9 asks the CPU rasterizer and the ray-cast oracle to agree on the
//! winner on 99.5% of the texels hit by both, with displacements within
//! `1e-4 D` where winners agree. They compute different things at one scale:
//! the rasterizer snaps every projected corner to 1/256 texel (SPEC 6) and
//! keeps the corner depths, the oracle intersects the exact triangles. Two
//! kinds of texel differ (`reports/ray-vs-cpu-bunny-1024*.png`, yellow and
//! orange):
//!
//! - **Edges of high triangles** (yellow, scattered dots): a texel centre
//!   within 1/512 texel of an edge two high triangles share is covered by one
//!   of them after snapping and hit on the other by the ray. The depth there
//!   is the same surface, so only the winner differs. On the bunny this is
//!   0.09% of the texels at 1024, 0.42% at 256 (triangles near a texel in
//!   size); on the Sphere 0.11% at 256. Where texel centres sit exactly on
//!   high edges (the Sphere's high meridians were aligned with the texel
//!   columns of a 256 map: 3% of the texels), the snapping and the tie rules
//!   decide every such texel; the sample's high mesh is therefore turned by
//!   0.37 of a column, so that the sample measures the maps, not the tie rule.
//! - **Grazing surfaces** (orange, along curves): the snapped triangle keeps
//!   the corner depths but moves the corners, so its depth plane moves by the
//!   depth gradient times the snap. `compare::snap_allowance` derives the
//!   bound at a texel, `2 D (|a_x| + |a_y|) / 512` with `a` the exact depth
//!   plane's screen gradient (each corner moves at most 1/512 texel per axis;
//!   at a covered centre the weights are in `[0, 1]`). It is unbounded on a
//!   surface seen edge-on, where rasterized depth is ill-conditioned. On the
//!   bunny 0.27% of the texels at 1024 (7.6% at 256) are beyond `1e-4 D`;
//!   every one is within `1e-4 D` plus its allowance, which is the bound the
//!   comparator applies to the CPU/ray pair (and reports the literal share
//!   beside it). A depth that is wrong for any other reason breaks it: the
//!   comparator's tests move one texel's depth by the allowance and fail.
//!
//! `reports/ray-oracle.md` has the figures at 256, 1024 and 2048.
//!
//! **Where the bounds stop meaning anything.** Both the portable and the
//! ray bounds compare with the CPU's `f64` projection, which is only as good
//! as its rounding. A low triangle whose screen positions cancel from
//! magnitudes beyond about 1e12 texels (a UV corner at 1e11 beside others near
//! 0, a position at 4e11 beside others at 1e-14: fuzzing found both) has
//! screen positions off by more than a snap unit in `f64` itself; a needle
//! whose sharp first corner lies far from its short edge has heights off
//! likewise (the normal's rounding times the distance). There only the exact
//! GPU mode can follow the CPU (bit for bit, and it does); the fuzz checks
//! apply the portable and ray bounds only to well-conditioned layouts (the
//! `projection` scope rule in `fuzzing`),
//! and the snapping allowance carries a few ulps of the projection's
//! magnitudes so that the milder cases stay covered. Such triangles are
//! corrupt data in practice; the tree stays conservative for them (the
//! culling planes' rounding margins scale with the terms that cancel).

use glam::DVec2;

use crate::backend::{Backend, GpuMode};
use crate::input::Pair;
use crate::limits::NONE;
use crate::map::TexelMap;
use crate::projection::LowProjection;
use crate::setup::LowSetup;

/// The bounds one pair of backends must meet.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Bounds {
    /// Everything bit for bit.
    pub exact: bool,
    /// Least share of owned texels whose owner agrees.
    pub owner_agree: f64,
    /// Least share of texels hit by both whose winner agrees.
    pub winner_agree: f64,
    /// Least share of owned texels whose hit/miss agrees.
    pub hit_agree: f64,
    /// Largest displacement difference, as a fraction of `D` ...
    pub disp_tol: f64,
    /// ... on at least this share of the texels where winners agree.
    pub disp_share: f64,
    /// Owner and winner differences must lie this close (texels) to an
    /// edge; infinite where their places are not bounded.
    pub edge_dist: f64,
    /// Whether one side is exact geometry (the ray-cast oracle): then each
    /// texel's tolerance also carries what SPEC 6's snapping can move the
    /// rasterizer's depth there, [`snap_allowance`].
    pub snap_allowance: bool,
}

impl Bounds {
    /// Bit for bit: CPU with and without the tree, CPU and GPU exact mode.
    pub const EXACT: Bounds = Bounds {
        exact: true,
        owner_agree: 1.0,
        winner_agree: 1.0,
        hit_agree: 1.0,
        disp_tol: 0.0,
        disp_share: 1.0,
        edge_dist: 0.0,
        snap_allowance: false,
    };
    /// The rasterizer against the ray-cast oracle: hit/miss on 99% of the
    /// owned texels, winners on 99.5% of the texels hit by both,
    /// displacements within `1e-4 D` plus the snapping allowance wherever
    /// they agree.
    pub const RAY: Bounds = Bounds {
        exact: false,
        owner_agree: 1.0,
        winner_agree: 0.995,
        hit_agree: 0.99,
        disp_tol: 1e-4,
        disp_share: 1.0,
        edge_dist: f64::INFINITY,
        snap_allowance: true,
    };
    /// CPU against the GPU's portable mode.
    pub const PORTABLE: Bounds = Bounds {
        exact: false,
        owner_agree: 0.9999,
        winner_agree: 0.999,
        hit_agree: 0.999,
        disp_tol: 1e-4,
        disp_share: 0.999,
        edge_dist: 1.0 / 256.0,
        snap_allowance: false,
    };

    /// The bounds of SPEC 9 between the maps of two backends: bit for bit
    /// within the exact family (the CPU and the exact GPU mode, with or
    /// without the tree) and between two walks of the oracle, the portable
    /// bounds between the families, the oracle's against the oracle.
    #[must_use]
    pub fn between(a: Backend, b: Backend) -> Bounds {
        let exact_family = |x: Backend| x != Backend::Gpu(GpuMode::Portable);
        match (a, b) {
            (Backend::Ray(_), Backend::Ray(_)) => Bounds::EXACT,
            (Backend::Ray(_), _) | (_, Backend::Ray(_)) => Bounds::RAY,
            _ if exact_family(a) == exact_family(b) => Bounds::EXACT,
            _ => Bounds::PORTABLE,
        }
    }
}

/// The figures of one comparison. `#[must_use]`: look at
/// [`Comparison::within_bounds`].
#[must_use]
#[derive(Clone, Debug, serde::Serialize)]
pub struct Comparison {
    /// The bounds applied.
    pub bounds: Bounds,
    /// Texels of the map.
    pub texels: u64,
    /// Texels owned in either map.
    pub owned: u64,
    /// Of those, owner equal.
    pub owner_agree: u64,
    /// Owner differences farther than `edge_dist` from every edge of both owners.
    pub owner_far: u64,
    /// Texels hit in both maps.
    pub hit_both: u64,
    /// Of those, winner equal.
    pub winner_agree: u64,
    /// Winner differences not at an edge the two winners share.
    pub winner_far: u64,
    /// Owned texels whose hit/miss agrees.
    pub hit_agree: u64,
    /// Of the texels where winners agree, those within `disp_tol * D` (plus
    /// the snapping allowance where the bounds carry it).
    pub disp_within: u64,
    /// Of those, the texels within `disp_tol * D` alone.
    pub disp_within_plain: u64,
    /// Largest `|d_a - d_b|` where winners agree, world units.
    pub max_diff: f64,
    /// Its 99.9th percentile.
    pub p999_diff: f64,
    /// Texels whose depth bits differ where winners agree.
    pub depth_bits_differ: u64,
    /// Whether every bound holds.
    pub within_bounds: bool,
    /// The bounds broken, in words.
    pub failures: Vec<String>,
    /// Row-major RGB picture: grey where the maps agree, red an owner
    /// difference, yellow a winner difference, blue hit against miss,
    /// magenta a displacement beyond the tolerance, orange one beyond
    /// `disp_tol` but within the snapping allowance.
    #[serde(skip)]
    pub picture: Vec<u8>,
}

impl Comparison {
    /// One line for a person: every agreement count against its total, the
    /// differences as fractions of `D`, and the verdict.
    #[must_use]
    pub fn summary(&self, a: &str, b: &str, max_dist: f64) -> String {
        let plain = if self.bounds.snap_allowance {
            format!(
                ", {}/{} within {} D alone",
                self.disp_within_plain, self.winner_agree, self.bounds.disp_tol
            )
        } else {
            String::new()
        };
        let verdict = if self.within_bounds {
            "within bounds".to_string()
        } else {
            format!("OUT OF BOUNDS ({})", self.failures.join("; "))
        };
        format!(
            "{a} vs {b}: owner {}/{}, winner {}/{}, hit/miss {}/{}, |d| max {:.3e} D, p99.9 {:.3e} D{plain}: {verdict}",
            self.owner_agree,
            self.owned,
            self.winner_agree,
            self.hit_both,
            self.hit_agree,
            self.owned,
            self.max_diff / max_dist,
            self.p999_diff / max_dist,
        )
    }
}

/// Distance from `p` to the segment `a b`.
fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + t * ab - p).length()
}

fn near_low_edge(p: DVec2, lp: &LowProjection, dist: f64) -> bool {
    (0..3).any(|k| seg_dist(p, lp.s[k], lp.s[(k + 1) % 3]) <= dist)
}

/// Compares `a` with `b` (baked from `pair` at the size of `setup`).
pub fn compare(
    a: &TexelMap,
    b: &TexelMap,
    pair: &Pair,
    setup: &LowSetup,
    bounds: Bounds,
) -> Comparison {
    compare_where(a, b, pair, setup, bounds, &|_| true)
}

/// Compares `a` with `b` on the texels whose owners (in either map) `keep`
/// accepts: a scope rule that leaves some low triangles out of a check
/// (where the reference itself is not accurate enough for the bounds)
/// while the rest stays in it. The texels left out are not counted, and
/// are black in the picture.
pub fn compare_where(
    a: &TexelMap,
    b: &TexelMap,
    pair: &Pair,
    setup: &LowSetup,
    bounds: Bounds,
    keep: &dyn Fn(u32) -> bool,
) -> Comparison {
    assert_eq!(
        (a.width, a.height),
        (b.width, b.height),
        "maps of different sizes"
    );
    let n = a.owner.len();
    let mut c = Comparison {
        bounds,
        texels: n as u64,
        owned: 0,
        owner_agree: 0,
        owner_far: 0,
        hit_both: 0,
        winner_agree: 0,
        winner_far: 0,
        hit_agree: 0,
        disp_within: 0,
        disp_within_plain: 0,
        max_diff: 0.0,
        p999_diff: 0.0,
        depth_bits_differ: 0,
        within_bounds: true,
        failures: Vec::new(),
        picture: vec![0; 3 * n],
    };
    let maps = Maps { a, b, pair, setup };
    let mut diffs = Vec::new();
    for t in 0..n {
        let (oa, ob) = (a.owner[t], b.owner[t]);
        if (oa != NONE && !keep(oa)) || (ob != NONE && !keep(ob)) {
            continue;
        }
        let colour = maps.texel(&mut c, t, &mut diffs);
        c.picture[3 * t..3 * t + 3].copy_from_slice(&colour);
    }
    diffs.sort_by(f64::total_cmp);
    c.max_diff = diffs.last().copied().unwrap_or(0.0);
    c.p999_diff = diffs
        .get(((diffs.len() as f64 * 0.999).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    c.judge();
    c
}

/// The two maps under comparison, with what their texels refer to.
struct Maps<'a> {
    a: &'a TexelMap,
    b: &'a TexelMap,
    pair: &'a Pair,
    setup: &'a LowSetup,
}

const AGREE: [u8; 3] = [96, 96, 96];

impl Maps<'_> {
    fn lookup(&self, h: u32) -> Option<[[f32; 3]; 3]> {
        let high = &self.pair.high;
        high.ids.binary_search(&h).ok().map(|k| high.tris[k])
    }

    /// Counts texel `t` into `c`; its colour in the picture.
    fn texel(&self, c: &mut Comparison, t: usize, diffs: &mut Vec<f64>) -> [u8; 3] {
        let (a, b, bounds) = (self.a, self.b, c.bounds);
        let w = a.width as usize;
        let centre = DVec2::new((t % w) as f64 + 0.5, (t / w) as f64 + 0.5);
        let (oa, ob) = (a.owner[t], b.owner[t]);
        let (wa, wb) = (a.winner[t], b.winner[t]);
        let mut colour = [0u8; 3];
        if oa != NONE || ob != NONE {
            c.owned += 1;
            colour = AGREE;
            if oa == ob {
                c.owner_agree += 1;
            } else {
                colour = [255, 0, 0];
                let near = [oa, ob].iter().any(|&o| {
                    o != NONE
                        && self.setup.projections[o as usize]
                            .as_ref()
                            .is_ok_and(|lp| near_low_edge(centre, lp, bounds.edge_dist))
                });
                c.owner_far += (!near) as u64;
            }
            if (wa == NONE) == (wb == NONE) {
                c.hit_agree += 1;
            } else if colour[0] != 255 {
                colour = [0, 96, 255];
            }
        }
        if wa == NONE || wb == NONE {
            return colour;
        }
        c.hit_both += 1;
        if wa != wb {
            if colour == AGREE {
                colour = [255, 220, 0];
            }
            let (ha, hb) = (self.lookup(wa), self.lookup(wb));
            let shared = shared_edge_near(ha, hb, oa, self.setup, centre, bounds.edge_dist);
            c.winner_far += (!shared) as u64;
            return colour;
        }
        c.winner_agree += 1;
        let d = a.max_dist;
        let diff = (a.displacement(t).unwrap_or(0.0) - b.displacement(t).unwrap_or(0.0)).abs();
        c.depth_bits_differ += (a.depth[t].to_bits() != b.depth[t].to_bits()) as u64;
        let tol = bounds.disp_tol * d;
        let allowance = if bounds.snap_allowance && diff > tol {
            self.lookup(wa)
                .map_or(0.0, |h| snap_allowance(&h, oa, self.setup, d))
        } else {
            0.0
        };
        c.disp_within_plain += (diff <= tol) as u64;
        if diff <= tol + allowance {
            c.disp_within += 1;
            if diff > tol && colour == AGREE {
                colour = [255, 150, 0];
            }
        } else if colour == AGREE {
            colour = [255, 0, 255];
        }
        diffs.push(diff);
        colour
    }
}

impl Comparison {
    /// Checks the counts against the bounds, filling `failures` and
    /// `within_bounds`.
    fn judge(&mut self) {
        let bounds = self.bounds;
        // A share whose denominator is zero is not a pass (SPEC 9): there
        // was nothing to compare; it counts as 0 and its check fails.
        let share = |num: u64, den: u64| {
            if den == 0 {
                0.0
            } else {
                num as f64 / den as f64
            }
        };
        let owner_share = share(self.owner_agree, self.owned);
        let winner_share = share(self.winner_agree, self.hit_both);
        let hit_share = share(self.hit_agree, self.owned);
        let disp_share = share(self.disp_within, self.winner_agree);
        let allowance = if bounds.snap_allowance {
            " and the snapping allowance"
        } else {
            ""
        };
        let nothing = |den: u64, what: &str| {
            if den == 0 {
                format!(" (nothing to compare: no texel {what})")
            } else {
                String::new()
            }
        };
        let mut checks = vec![
            (
                owner_share >= bounds.owner_agree,
                format!(
                    "owner agrees on {:.4}% of owned texels",
                    100.0 * owner_share
                ),
            ),
            (
                winner_share >= bounds.winner_agree,
                format!(
                    "winner agrees on {:.4}% of texels hit by both",
                    100.0 * winner_share
                ),
            ),
            (
                hit_share >= bounds.hit_agree,
                format!(
                    "hit/miss agrees on {:.4}% of owned texels",
                    100.0 * hit_share
                ),
            ),
            (
                disp_share >= bounds.disp_share,
                format!(
                    "{:.4}% of displacements within {} D{allowance}{}",
                    100.0 * disp_share,
                    bounds.disp_tol,
                    nothing(self.winner_agree, "where the winners agree")
                ),
            ),
        ];
        if bounds.exact {
            checks.push((
                self.depth_bits_differ == 0,
                format!("{} depths differ in their bits", self.depth_bits_differ),
            ));
        } else if bounds.edge_dist.is_finite() {
            checks.push((
                self.owner_far == 0,
                format!(
                    "{} owner differences away from low UV edges",
                    self.owner_far
                ),
            ));
            checks.push((
                self.winner_far == 0,
                format!(
                    "{} winner differences away from shared edges",
                    self.winner_far
                ),
            ));
        }
        self.failures = checks
            .into_iter()
            .filter(|(ok, _)| !ok)
            .map(|(_, what)| what)
            .collect();
        self.within_bounds = self.failures.is_empty();
    }
}

/// How far SPEC 6's snapping can move the rasterizer's displacement at a
/// texel covered by high triangle `tri` projected onto low triangle `owner`
/// (world units).
///
/// The snapped triangle keeps the corner depths `z_i` and moves each corner
/// by `delta_i`, at most 1/512 texel along each axis. With `a` the screen
/// gradient of the exact triangle's depth plane, the exact plane has depth
/// `z_i + a . delta_i` at the snapped corner `i`, so at a covered centre
/// (barycentric weights in `[0, 1]`, summing to 1) the two planes differ by
/// at most `max_i |a . delta_i| <= (|a_x| + |a_y|) / 512`; as a displacement,
/// times `2 D`. A term for the `f64` rounding of the projection itself is
/// added to the 1/512 (negligible but for screen positions that cancel from
/// huge magnitudes).
///
/// The gradient grows without bound on a surface seen edge-on, so the
/// allowance is capped by what the two depths can differ by at all: the
/// rasterizer's sample lies in the snapped triangle and the oracle's hit in
/// the exact one, so each depth is a convex combination of the same three
/// corner depths, and both were accepted within `[0, 1]`. The cap is
/// therefore `2 D (min(z_max, 1) - max(z_min, 0))`: the triangle's own
/// displacement range within the map's, never more than `2 D`, and 0 for a
/// triangle parallel to the low one (its depth is the same everywhere).
#[must_use]
pub fn snap_allowance(tri: &[[f32; 3]; 3], owner: u32, setup: &LowSetup, max_dist: f64) -> f64 {
    let Some(Ok(lp)) = setup.projections.get(owner as usize) else {
        return 0.0;
    };
    let q = tri.map(|p| {
        let (x, y, c) = lp.project(p);
        glam::DVec3::new(x, y, crate::projection::depth(c, max_dist))
    });
    let (z_min, z_max) = (
        q.map(|p| p.z).into_iter().fold(f64::INFINITY, f64::min),
        q.map(|p| p.z).into_iter().fold(f64::NEG_INFINITY, f64::max),
    );
    let cap = 2.0 * max_dist * (z_max.min(1.0) - z_min.max(0.0)).max(0.0);
    let (e1, e2) = (q[1] - q[0], q[2] - q[0]);
    let n = e1.cross(e2);
    if n.z == 0.0 {
        return cap;
    }
    // The plane z = z0 + a . (s - s0): a = -(n_x, n_y) / n_z.
    let gradient = (n.x.abs() + n.y.abs()) / n.z.abs();
    // Beyond the snap, the f64 projection rounds in proportion to the
    // magnitudes it sums (a UV corner at 1e11 beside others near 0 makes
    // it cancel to a few texels: found by fuzzing), and so does the
    // oracle's barycentric point; a few ulps of that magnitude per axis.
    let reach = tri
        .iter()
        .map(|p| (glam::Vec3::from(*p).as_dvec3() - lp.p0).abs())
        .fold(glam::DVec3::ZERO, glam::DVec3::max);
    let magnitude =
        lp.s.iter()
            .map(|s| s.abs().max_element())
            .fold(0.0, f64::max)
            + (lp.rx.abs() + lp.ry.abs()).dot(reach);
    (2.0 * max_dist * gradient * (1.0 / 512.0 + 4e-15 * magnitude)).min(cap)
}

/// Whether the two winners share an edge whose projection onto the low
/// triangle `owner` passes within `dist` of `centre`.
fn shared_edge_near(
    a: Option<[[f32; 3]; 3]>,
    b: Option<[[f32; 3]; 3]>,
    owner: u32,
    setup: &LowSetup,
    centre: DVec2,
    dist: f64,
) -> bool {
    let (Some(a), Some(b)) = (a, b) else {
        return false;
    };
    let Some(Ok(lp)) = setup.projections.get(owner as usize) else {
        return false;
    };
    let common: Vec<[f32; 3]> = a.iter().filter(|p| b.contains(p)).copied().collect();
    if common.len() < 2 {
        return false;
    }
    let s = |p: [f32; 3]| {
        let (x, y, _) = lp.project(p);
        DVec2::new(x, y)
    };
    (0..common.len()).any(|i| {
        (i + 1..common.len()).any(|j| seg_dist(centre, s(common[i]), s(common[j])) <= dist)
    })
}
