//! The ray-cast oracle (SPEC 5, ray form): for every owned texel, a ray from
//! `p + D N` along `-N` for `2 D`, where `p` is the point of the owning low
//! triangle under the texel centre; the first hit at `t` gives `d = D - t`.
//!
//! It shares nothing with the rasterizer but the mesh input and the owner
//! map: no projection matrix, no snapping, no edge functions. Each ray is
//! intersected in `f64` with its candidates (a watertight test, in a frame
//! shared by the low triangle's rays, which are all parallel), and the
//! smallest `(t, h)` wins.
//!
//! Two ways to find the candidates, with the same answer:
//! [`RayOracle::bake_traversal`] walks an `obvhs` BVH per ray (the plain
//! reference); [`RayOracle::bake_binned`] works per low triangle, whose rays are
//! all parallel: the BVH gives the high triangles whose boxes meet the
//! triangle's prism, each is projected along the rays onto the texel grid,
//! and each texel's ray is tested against the triangles whose projected
//! boxes hold its centre. A ray can only hit a triangle whose projection
//! holds its origin, so both see every hit; the test
//! `binned_oracle_equals_the_traversal` checks it.

use std::time::Duration;

use glam::DVec3;
use obvhs::ray::{Ray, RayHit};
use rayon::prelude::*;

use super::RayWalk;
use crate::input::{area_vector, HighMesh};
use crate::limits::NONE;
use crate::map::TexelMap;
use crate::projection::depth;
use crate::setup::LowSetup;

/// A BVH over the high triangles, built once per mesh.
pub(crate) struct RayOracle {
    bvh: obvhs::bvh2::Bvh2,
}

impl std::fmt::Debug for RayOracle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RayOracle({} nodes)", self.bvh.nodes.len())
    }
}

fn d3(p: [f32; 3]) -> DVec3 {
    DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// The watertight test's frame for rays along one direction: the axis the
/// rays run closest to becomes `z`, and the other two are sheared so that
/// the rays run along it, at unit speed.
#[derive(Clone, Copy, Debug)]
struct Shear {
    k: [usize; 3],
    s: DVec3,
}

impl Shear {
    fn new(dir: DVec3) -> Shear {
        let kz = dir.abs().max_position();
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Shear {
            k: [kx, ky, kz],
            s: DVec3::new(dir[kx] / dir[kz], dir[ky] / dir[kz], 1.0 / dir[kz]),
        }
    }

    /// A position (relative to the frame's reference point) in the frame:
    /// a ray's `(x, y)` are where it pierces, `z` is the distance along it.
    #[inline]
    fn apply(&self, q: DVec3) -> DVec3 {
        let [kx, ky, kz] = self.k;
        DVec3::new(
            q[kx] - self.s.x * q[kz],
            q[ky] - self.s.y * q[kz],
            self.s.z * q[kz],
        )
    }
}

/// The watertight ray/triangle test in a [`Shear`] frame: the distance
/// from `o` to the triangle with corners `t` along the frame's `z`, if the
/// ray meets it (edges included).
///
/// Watertight (Woop, Benthin and Wald, "Watertight Ray/Triangle
/// Intersection", 2013): the corners, moved to the ray's origin and sheared
/// so that the ray runs along an axis, give three edge functions as 2D
/// cross products. Unlike Möller-Trumbore, whose barycentric coordinates
/// come from products with the corners' magnitudes, it does not report hits
/// on a huge triangle far from the ray (the sliver UV layouts the tests use
/// reach 1e7).
#[inline]
fn hit(o: DVec3, t: &[DVec3; 3]) -> Option<f64> {
    let [a, b, c] = [t[0] - o, t[1] - o, t[2] - o];
    let u = c.x * b.y - c.y * b.x;
    let v = a.x * c.y - a.y * c.x;
    let w = b.x * a.y - b.y * a.x;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    Some((u * a.z + v * b.z + w * c.z) / det)
}

/// The corner of a screen triangle opposite its longest edge (the first
/// such where two are equally long).
fn longest_edge_opposite(s: &[glam::DVec2; 3]) -> usize {
    let opposite = |k: usize| s[(k + 1) % 3].distance_squared(s[(k + 2) % 3]);
    (0..3).fold(0, |best, k| {
        if opposite(k) > opposite(best) {
            k
        } else {
            best
        }
    })
}

/// The rays of one low triangle, all along `-N`: the shared frame, and the
/// origin of the ray through texel `(x, y)` (`p + D N` of SPEC 5) as an
/// affine function of `(x, y)`, in the frame and in the world. Both ways of
/// finding candidates cast exactly these rays.
struct LowRays {
    shear: Shear,
    /// The corner `Pk` opposite the longest screen edge.
    corner: DVec3,
    /// The frame's reference point: `Pk + D N`.
    reference: DVec3,
    /// Origins in the frame: at texel `(0, 0)`, and per texel in `x`, `y`.
    frame: [DVec3; 3],
    /// Origins in the world, likewise.
    world: [DVec3; 3],
}

impl LowRays {
    fn new(lp: &crate::projection::LowProjection, max_dist: f64) -> LowRays {
        let shear = Shear::new(-lp.n);
        // Barycentric coordinates of a screen position, and the point of the
        // triangle there, relative to the corner `k` opposite the longest
        // screen edge: affine in the position, so a texel centre's is the
        // one at (0.5, 0.5) plus its steps. That corner has the largest
        // angle, so its two edges are far from parallel and the coordinates
        // do not cancel; from a corner of a needle's sharp tip 1e8 texels
        // away they would be a quarter of a texel off (a fuzz find).
        let s = lp.s;
        let k = longest_edge_opposite(&s);
        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
        let (d1, d2) = (s[k1] - s[k], s[k2] - s[k]);
        let area = d1.perp_dot(d2);
        let (e1, e2) = (
            lp.corners[k1] - lp.corners[k],
            lp.corners[k2] - lp.corners[k],
        );
        let linear = |c: glam::DVec2| (c.perp_dot(d2) / area) * e1 + (d1.perp_dot(c) / area) * e2;
        let centre = linear(glam::DVec2::splat(0.5) - s[k]);
        let (dx, dy) = (linear(glam::DVec2::X), linear(glam::DVec2::Y));
        let reference = lp.corners[k] + max_dist * lp.n;
        LowRays {
            shear,
            corner: lp.corners[k],
            reference,
            frame: [shear.apply(centre), shear.apply(dx), shear.apply(dy)],
            world: [reference + centre, dx, dy],
        }
    }

    /// The origin of the ray through texel `(x, y)`, in the frame.
    #[inline]
    fn origin(&self, x: usize, y: usize) -> DVec3 {
        self.frame[0] + x as f64 * self.frame[1] + y as f64 * self.frame[2]
    }

    /// The same origin in the world (for the BVH's boxes).
    fn world_origin(&self, x: usize, y: usize) -> DVec3 {
        self.world[0] + x as f64 * self.world[1] + y as f64 * self.world[2]
    }

    /// A high triangle's corners in the frame.
    #[inline]
    fn corners(&self, t: &[[f32; 3]; 3]) -> [DVec3; 3] {
        t.map(|p| self.shear.apply(d3(p) - self.reference))
    }
}

/// Where one low triangle's rays can hit, in their frame: inside the
/// triangle's shadow along the rays (its three edges as 2D lines, widened
/// by a 128th of a texel: an owned texel centre can lie up to 1/512 texel
/// outside the unsnapped triangle), at heights `N . (P - Pk)` from the
/// rays' corner within the rays' own reach. What lies wholly outside cannot
/// be hit by any of them.
struct Footprint {
    /// Inward normal and offset of each edge: inside when `m . p >= o`.
    edges: [(glam::DVec2, f64); 3],
    n: DVec3,
    /// The rays' corner `Pk`, the origin of the heights.
    corner: DVec3,
    /// The heights the rays reach, `[-D, D]` about their origins' own
    /// heights: those are `N . (p - Pk)` for points `p` of the triangle,
    /// zero but for the rounding of `N`, which a needle's far corner
    /// multiplies by its distance (9e8 units: heights of 100).
    heights: (f64, f64),
    /// Absolute slack for the height test.
    height_pad: f64,
    /// From frame `(x, y)` to texel coordinates (centres at integers).
    to_texel: (glam::DVec2, glam::DMat2),
    /// How far, in texels, rounding may move a point's texel coordinates
    /// from a ray's origin: per unit of the point's frame magnitude ...
    slack_per_frame_unit: f64,
    /// ... per texel of its texel coordinates' magnitude ...
    slack_per_texel: f64,
    /// ... and for the rounding of the origins themselves.
    slack_origins: f64,
}

impl Footprint {
    fn new(
        lp: &crate::projection::LowProjection,
        rays: &LowRays,
        max_dist: f64,
        rect: &crate::raster::Rect,
    ) -> Footprint {
        let xy = |v: DVec3| glam::DVec2::new(v.x, v.y);
        let c = lp.corners.map(|p| xy(rays.shear.apply(p - rays.reference)));
        let area = (c[1] - c[0]).perp_dot(c[2] - c[0]);
        let per_texel = xy(rays.frame[1]).abs() + xy(rays.frame[2]).abs();
        // The magnitudes the origins are computed from (a needle of a low
        // triangle under a wide UV triangle moves 1e-21 per texel, far
        // below the rounding of its origins).
        let reach = xy(rays.frame[0]).abs().max_element()
            + rect.x1 as f64 * xy(rays.frame[1]).abs().max_element()
            + rect.y1 as f64 * xy(rays.frame[2]).abs().max_element();
        let scale = c
            .iter()
            .fold(0f64, |m, v| m.max(v.abs().max_element()))
            .max(reach);
        // A triangle whose shadow rounds to no area bounds nothing.
        let usable = area.is_finite() && area != 0.0;
        let edges = [0, 1, 2].map(|i| {
            if !usable {
                return (glam::DVec2::ZERO, f64::NEG_INFINITY);
            }
            let (a, b) = (c[i], c[(i + 1) % 3]);
            // Perpendicular to a -> b, towards the third corner.
            let m = (b - a).perp() * area.signum();
            let pad = m.abs().dot(per_texel) / 128.0 + 1e-9 * m.abs().max_element() * scale;
            (m, m.dot(a) - pad)
        });
        // The origins' heights above the corner, at the rect's corners
        // (affine in the texel), and how far the origins lie from it.
        let (mut lo, mut hi, mut far) = (f64::INFINITY, f64::NEG_INFINITY, 0f64);
        for (x, y) in [
            (rect.x0, rect.y0),
            (rect.x1, rect.y0),
            (rect.x0, rect.y1),
            (rect.x1, rect.y1),
        ] {
            let o = rays.world_origin(x as usize, y as usize) - rays.corner;
            let h = lp.n.dot(o) - max_dist;
            (lo, hi, far) = (lo.min(h), hi.max(h), far.max(o.abs().max_element()));
        }
        let step = glam::DMat2::from_cols(xy(rays.frame[1]), xy(rays.frame[2]));
        let inverse = step.inverse();
        // Row sums of the inverse: texels per frame unit, at most.
        let per_unit = inverse
            .row(0)
            .abs()
            .element_sum()
            .max(inverse.row(1).abs().element_sum());
        // The inverse's own relative rounding grows with its determinant's
        // cancellation.
        let (a, b) = (step.x_axis, step.y_axis);
        let cond = (a.x * b.y).abs() + (a.y * b.x).abs();
        let cond = cond / (a.x * b.y - a.y * b.x).abs();
        Footprint {
            edges,
            n: lp.n,
            corner: rays.corner,
            heights: if lo.is_finite() && hi.is_finite() {
                (lo - max_dist, hi + max_dist)
            } else {
                (f64::NEG_INFINITY, f64::INFINITY)
            },
            height_pad: 1e-9 * (rays.corner.abs().max_element() + far + max_dist),
            to_texel: (xy(rays.frame[0]), inverse),
            slack_per_frame_unit: 1e-14 * per_unit,
            slack_per_texel: 1e-12 + 1e-15 * cond,
            slack_origins: 1e-14 * per_unit * reach,
        }
    }

    /// Whether heights from `lo` to `hi` may meet the rays' heights, with
    /// the slack (and, conservatively, where they are not numbers).
    fn within_heights(&self, lo: f64, hi: f64) -> bool {
        let (bottom, top) = self.heights;
        !(lo - self.height_pad > top || hi + self.height_pad < bottom)
    }

    /// Whether a world box (centre, half extents) may hold a hit.
    fn may_hold(&self, rays: &LowRays, centre: DVec3, half: DVec3) -> bool {
        let h = self.n.dot(centre - self.corner);
        let reach = self.n.abs().dot(half);
        if !self.within_heights(h - reach, h + reach) {
            return false;
        }
        let [kx, ky, kz] = rays.shear.k;
        let c = rays.shear.apply(centre - rays.reference);
        let e = glam::DVec2::new(
            half[kx] + rays.shear.s.x.abs() * half[kz],
            half[ky] + rays.shear.s.y.abs() * half[kz],
        );
        let c = glam::DVec2::new(c.x, c.y);
        self.edges
            .iter()
            .all(|(m, o)| m.dot(c) + m.abs().dot(e) >= *o)
    }

    /// Whether a triangle with these frame corners (and world corners) may
    /// be hit.
    fn may_hit(&self, frame: &[DVec3; 3], world: &[[f32; 3]; 3]) -> bool {
        let hs = world.map(|p| self.n.dot(d3(p) - self.corner));
        let (lo, hi) = (hs[0].min(hs[1]).min(hs[2]), hs[0].max(hs[1]).max(hs[2]));
        if !self.within_heights(lo, hi) {
            return false;
        }
        self.edges.iter().all(|(m, o)| {
            frame
                .iter()
                .any(|p| m.dot(glam::DVec2::new(p.x, p.y)) >= *o)
        })
    }

    /// Texel coordinates of a frame position: where the ray through it
    /// starts, centres at integers.
    fn texel(&self, p: &DVec3) -> glam::DVec2 {
        self.to_texel.1 * (glam::DVec2::new(p.x, p.y) - self.to_texel.0)
    }

    /// How far rounding may have moved texel coordinates `t` of frame
    /// corners `p`, and the rays' origins, from each other, in texels.
    fn rounding(&self, p: &[DVec3; 3], t: &[glam::DVec2; 3]) -> f64 {
        let frame = p.iter().fold(self.to_texel.0.abs().max_element(), |m, q| {
            m.max(q.x.abs()).max(q.y.abs())
        });
        let texels = t.iter().fold(0f64, |m, q| m.max(q.abs().max_element()));
        1e-7 + self.slack_per_frame_unit * frame
            + self.slack_per_texel * texels
            + self.slack_origins
    }
}

/// The smaller of two hits `(t, h)`: the nearer, ties to the lower high
/// index (SPEC 5).
#[inline]
fn nearer(best: Option<(f64, u32)>, t: f64, h: u32) -> Option<(f64, u32)> {
    match best {
        Some((bt, bh)) if bt < t || (bt == t && bh < h) => best,
        _ => Some((t, h)),
    }
}

impl RayOracle {
    /// Builds the BVH.
    #[must_use]
    pub(crate) fn build(high: &HighMesh) -> RayOracle {
        let tris = high.obvhs_triangles();
        let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(
            &tris,
            obvhs::BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        RayOracle { bvh }
    }

    /// Every high triangle in a BVH leaf whose box [`Footprint::may_hold`]
    /// a hit of these rays (a tighter query than the prism's box: a
    /// slanted prism's box holds ten times its candidates).
    fn traverse(&self, rays: &LowRays, foot: &Footprint, mut each: impl FnMut(u32)) {
        let nodes = &self.bvh.nodes;
        let may_hold = |i: u32| {
            let b = nodes[i as usize].aabb();
            let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
            foot.may_hold(rays, 0.5 * (lo + hi), 0.5 * (hi - lo))
        };
        if nodes.is_empty() || !may_hold(0) {
            return;
        }
        let mut stack = Vec::with_capacity(64);
        stack.push(0u32);
        while let Some(i) = stack.pop() {
            let node = &nodes[i as usize];
            if node.is_leaf() {
                for j in node.first_index..node.first_index + node.prim_count {
                    each(self.bvh.primitive_indices[j as usize]);
                }
            } else {
                for c in [node.first_index, node.first_index + 1] {
                    if may_hold(c) {
                        stack.push(c);
                    }
                }
            }
        }
    }

    /// Casts one ray per owned texel, walking the BVH per ray (the
    /// reference for [`RayOracle::bake_binned`]). Returns the map and the number
    /// of rays cast.
    #[must_use]
    pub(crate) fn bake_traversal(
        &self,
        high: &HighMesh,
        setup: &LowSetup,
        max_dist: f64,
        cull_backfaces: bool,
    ) -> (TexelMap, u64) {
        let (w, h) = (setup.width as usize, setup.height as usize);
        let owner = &setup.owner;
        let lows = low_rays(setup, max_dist);
        let mut winner = vec![NONE; w * h];
        let mut depths = vec![f64::NAN; w * h];
        let rays: u64 = winner
            .par_chunks_mut(w)
            .zip(depths.par_chunks_mut(w))
            .enumerate()
            .map(|(y, (winner, depths))| {
                let mut rays = 0;
                for x in 0..w {
                    let o = owner[y * w + x];
                    let Some(Some((lp, r))) = (o != NONE).then(|| lows[o as usize].as_ref()) else {
                        continue;
                    };
                    rays += 1;
                    let origin = r.origin(x, y);
                    let ray = Ray::new(
                        r.world_origin(x, y).as_vec3a(),
                        (-lp.n).as_vec3a(),
                        0.0,
                        (2.0 * max_dist * (1.0 + 1e-5)) as f32 + 1e-6,
                    );
                    let mut best = None;
                    let mut found = RayHit::none();
                    self.bvh.ray_traverse(ray, &mut found, |_, id| {
                        let k = self.bvh.primitive_indices[id] as usize;
                        let t = &high.tris[k];
                        if cull_backfaces && area_vector(t).dot(lp.n) <= 0.0 {
                            return f32::INFINITY;
                        }
                        match hit(origin, &r.corners(t)) {
                            Some(d) if (0.0..=2.0 * max_dist).contains(&d) => {
                                best = nearer(best, d, high.ids[k]);
                                // Keep searching as far as this hit, ties included.
                                (d as f32).next_up()
                            }
                            _ => f32::INFINITY,
                        }
                    });
                    if let Some((t, hid)) = best {
                        winner[x] = hid;
                        // As a depth: c = D - t, z = (D - c) / 2D.
                        depths[x] = depth(max_dist - t, max_dist);
                    }
                }
                rays
            })
            .sum();
        (texel_map(setup, max_dist, winner, depths), rays)
    }
}

/// Each low triangle's rays, where it takes part.
fn low_rays(
    setup: &LowSetup,
    max_dist: f64,
) -> Vec<Option<(&crate::projection::LowProjection, LowRays)>> {
    setup
        .projections
        .par_iter()
        .map(|p| p.as_ref().ok().map(|lp| (lp, LowRays::new(lp, max_dist))))
        .collect()
}

/// The oracle's map over the shared owner map.
fn texel_map(setup: &LowSetup, max_dist: f64, winner: Vec<u32>, depth: Vec<f64>) -> TexelMap {
    TexelMap {
        width: setup.width,
        height: setup.height,
        max_dist,
        owner: std::sync::Arc::clone(&setup.owner),
        winner,
        depth,
    }
}

impl RayOracle {
    /// Casts one ray per owned texel, finding candidates the `walk` way.
    /// Returns the map and the number of rays cast.
    #[must_use]
    pub(crate) fn bake(
        &self,
        walk: RayWalk,
        high: &HighMesh,
        setup: &LowSetup,
        max_dist: f64,
        cull_backfaces: bool,
    ) -> (TexelMap, u64) {
        match walk {
            RayWalk::Auto => self.bake_auto(high, setup, max_dist, cull_backfaces),
            RayWalk::Binned => self.bake_binned(high, setup, max_dist, cull_backfaces),
            RayWalk::PerRay => self.bake_traversal(high, setup, max_dist, cull_backfaces),
        }
    }

    /// Binned per low triangle where they own 32 texels or more on
    /// average, by BVH traversal otherwise (see the module's notes).
    fn bake_auto(
        &self,
        high: &HighMesh,
        setup: &LowSetup,
        max_dist: f64,
        cull_backfaces: bool,
    ) -> (TexelMap, u64) {
        let owner = &setup.owner;
        // Binning pays off when each low triangle owns many texels; with a
        // few each (the Sphere at 256: 4), walking the BVH per ray is
        // faster. Both give the same bits.
        let owned = owner.iter().filter(|&&o| o != NONE).count();
        let lows = setup.projections.iter().filter(|p| p.is_ok()).count();
        if owned < 32 * lows {
            self.bake_traversal(high, setup, max_dist, cull_backfaces)
        } else {
            self.bake_binned(high, setup, max_dist, cull_backfaces)
        }
    }

    /// Casts one ray per owned texel, low triangle by low triangle, the
    /// candidates binned by texel (see the module's notes).
    #[must_use]
    pub(crate) fn bake_binned(
        &self,
        high: &HighMesh,
        setup: &LowSetup,
        max_dist: f64,
        cull_backfaces: bool,
    ) -> (TexelMap, u64) {
        let (w, h) = (setup.width as usize, setup.height as usize);
        let per_low: Vec<(Vec<Hit>, u64)> = (0..setup.projections.len())
            .into_par_iter()
            .map(|i| {
                let (Ok(lp), Some(rect)) = (&setup.projections[i], setup.rects[i]) else {
                    return (Vec::new(), 0);
                };
                let low = BinnedLow::new(setup, i as u32, lp, rect, max_dist);
                let (cands, entries) = self.candidates(high, &low, cull_backfaces);
                low.cast(high, &cands, &entries)
            })
            .collect();
        let mut winner = vec![NONE; w * h];
        let mut depths = vec![f64::NAN; w * h];
        let mut rays = 0;
        for (hits, r) in per_low {
            rays += r;
            for (t, hid, z) in hits {
                winner[t] = hid;
                depths[t] = z;
            }
        }
        (texel_map(setup, max_dist, winner, depths), rays)
    }

    /// The high triangles whose texel boxes hold one of `low`'s owned texel
    /// centres, in its rays' frame, and `(texel, candidate)` for each such
    /// centre (the texel local to `low`'s rectangle).
    fn candidates(
        &self,
        high: &HighMesh,
        low: &BinnedLow<'_>,
        cull_backfaces: bool,
    ) -> (Vec<Candidate>, Vec<(u32, u32)>) {
        let mut cands: Vec<Candidate> = Vec::new();
        let mut entries: Vec<(u32, u32)> = Vec::new();
        self.traverse(&low.rays, &low.foot, |k| {
            let t = &high.tris[k as usize];
            if cull_backfaces && area_vector(t).dot(low.lp.n) <= 0.0 {
                return;
            }
            let corners = low.rays.corners(t);
            if !low.foot.may_hit(&corners, t) {
                return;
            }
            let Some(([x0, x1], [y0, y1])) = low.texel_box(&corners) else {
                return;
            };
            let slot = cands.len() as u32;
            let before = entries.len();
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if low.owner[y * low.width + x] == low.i {
                        entries.push((low.local(x, y) as u32, slot));
                    }
                }
            }
            if entries.len() > before {
                cands.push((k, corners));
            }
        });
        (cands, entries)
    }
}

/// A texel's hit: the texel, the winner's id and the depth.
type Hit = (usize, u32, f64);

/// A candidate high triangle: its index and its corners in the rays'
/// frame.
type Candidate = (u32, [DVec3; 3]);

/// One low triangle as [`RayOracle::bake_binned`] casts it: its rays, its
/// footprint and its texel rectangle over the owner map.
struct BinnedLow<'a> {
    i: u32,
    lp: &'a crate::projection::LowProjection,
    rays: LowRays,
    foot: Footprint,
    rect: crate::raster::Rect,
    owner: &'a [u32],
    width: usize,
    max_dist: f64,
}

impl<'a> BinnedLow<'a> {
    fn new(
        setup: &'a LowSetup,
        i: u32,
        lp: &'a crate::projection::LowProjection,
        rect: crate::raster::Rect,
        max_dist: f64,
    ) -> BinnedLow<'a> {
        let rays = LowRays::new(lp, max_dist);
        let foot = Footprint::new(lp, &rays, max_dist, &rect);
        BinnedLow {
            i,
            lp,
            rays,
            foot,
            rect,
            owner: &setup.owner,
            width: setup.width as usize,
            max_dist,
        }
    }

    /// The rectangle's width and height in texels.
    fn size(&self) -> (usize, usize) {
        let r = &self.rect;
        ((r.x1 - r.x0) as usize, (r.y1 - r.y0) as usize)
    }

    /// Texel `(x, y)`'s index within the rectangle.
    fn local(&self, x: usize, y: usize) -> usize {
        (y - self.rect.y0 as usize) * self.size().0 + (x - self.rect.x0 as usize)
    }

    /// The texels of the rectangle whose centres a high triangle with
    /// `corners` (in the rays' frame) may cover, as inclusive column and
    /// row ranges: its projected box widened by the rounding; the whole
    /// rectangle where the rays' frame is too thin to tell texels apart
    /// (a needle of a low triangle). `None` where it holds none.
    fn texel_box(&self, corners: &[DVec3; 3]) -> Option<([usize; 2], [usize; 2])> {
        let (foot, rect) = (&self.foot, &self.rect);
        let q = corners.map(|p| foot.texel(&p));
        let (mut mn, mut mx) = (q[0], q[0]);
        for p in &q[1..] {
            mn = mn.min(*p);
            mx = mx.max(*p);
        }
        let (lo, hi) = (
            glam::DVec2::new(rect.x0 as f64, rect.y0 as f64),
            glam::DVec2::new(rect.x1 as f64 - 1.0, rect.y1 as f64 - 1.0),
        );
        let eps = foot.rounding(corners, &q);
        let (first, last) = if (mn - eps).is_finite() && (mx + eps).is_finite() {
            ((mn - eps).max(lo), (mx + eps).min(hi))
        } else {
            (lo, hi)
        };
        if first.x > last.x || first.y > last.y {
            return None;
        }
        // Within the rect, so non-negative: casts round down.
        let ceil = |v: f64| {
            let i = v as usize;
            i + ((i as f64) < v) as usize
        };
        Some((
            [ceil(first.x), last.x as usize],
            [ceil(first.y), last.y as usize],
        ))
    }

    /// Each owned texel's ray against the candidates binned at its texel
    /// (`entries`, as [`RayOracle::candidates`] gives them): the hits and
    /// the number of rays cast.
    fn cast(
        &self,
        high: &HighMesh,
        cands: &[Candidate],
        entries: &[(u32, u32)],
    ) -> (Vec<Hit>, u64) {
        let (rw, rh) = self.size();
        let (start, bins) = bins_by_texel(entries, rw * rh);
        let (w, max_dist) = (self.width, self.max_dist);
        let mut hits = Vec::new();
        let mut cast = 0;
        for y in self.rect.y0 as usize..self.rect.y1 as usize {
            for x in self.rect.x0 as usize..self.rect.x1 as usize {
                if self.owner[y * w + x] != self.i {
                    continue;
                }
                cast += 1;
                let origin = self.rays.origin(x, y);
                let l = self.local(x, y);
                let mut best = None;
                for &slot in &bins[start[l] as usize..start[l + 1] as usize] {
                    let (k, corners) = &cands[slot as usize];
                    if let Some(d) = hit(origin, corners) {
                        if (0.0..=2.0 * max_dist).contains(&d) {
                            best = nearer(best, d, high.ids[*k as usize]);
                        }
                    }
                }
                if let Some((t, hid)) = best {
                    hits.push((y * w + x, hid, depth(max_dist - t, max_dist)));
                }
            }
        }
        (hits, cast)
    }
}

/// `(texel, slot)` entries binned by texel, a counting sort over `texels`
/// texels: texel `l`'s slots are `bins[start[l]..start[l + 1]]` (the order
/// within a bin does not matter: `nearer` is a total order).
fn bins_by_texel(entries: &[(u32, u32)], texels: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; texels + 1];
    for &(l, _) in entries {
        start[l as usize + 1] += 1;
    }
    for l in 0..texels {
        start[l + 1] += start[l];
    }
    let mut fill = start.clone();
    let mut bins = vec![0u32; entries.len()];
    for &(l, slot) in entries {
        bins[fill[l as usize] as usize] = slot;
        fill[l as usize] += 1;
    }
    (start, bins)
}
