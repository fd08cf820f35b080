//! The ray-cast oracle (SPEC 5, ray form): for every owned texel, a ray from
//! `p + D N` along `-N` for `2 D`, where `p` is the point of the owning low
//! triangle under the texel centre; the first hit at `t` gives `d = D - t`.
//!
//! It shares nothing with the rasterizer but the mesh input and the owner
//! map: no projection matrix, no snapping, no edge functions. Each ray is
//! intersected in `f64` with its candidates (Möller–Trumbore on the input
//! corners), and the smallest `(t, h)` wins.
//!
//! Two ways to find the candidates, with the same answer:
//! [`RayOracle::bake_traversal`] walks an `obvhs` BVH per ray (the plain
//! reference); [`RayOracle::bake`] works per low triangle, whose rays are
//! all parallel: the BVH gives the high triangles whose boxes meet the
//! triangle's prism, each is projected along the rays onto the texel grid,
//! and each texel's ray is tested against the triangles whose projected
//! boxes hold its centre. A ray can only hit a triangle whose projection
//! holds its origin, so both see every hit; the test
//! `binned_oracle_equals_the_traversal` checks it.

use std::time::Duration;

use glam::{DVec3, Vec3A};
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use rayon::prelude::*;

use crate::input::{area_vector, HighMesh};
use crate::map::TexelMap;
use crate::owner::{LowSetup, NONE};
use crate::projection::depth;

/// A BVH over the high triangles, built once per mesh.
pub struct RayOracle {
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

/// The distance along `dir` from `o` to triangle `t`, in `f64`, if the ray
/// meets it (edges included).
///
/// Watertight (Woop, Benthin and Wald, "Watertight Ray/Triangle
/// Intersection", 2013): the corners are moved to the ray's origin and
/// sheared so that the ray runs along an axis, and the three edge functions
/// are 2D cross products of the moved corners. Unlike Möller-Trumbore, whose
/// barycentric coordinates come from products with the corners' magnitudes,
/// it does not report hits on a huge triangle far from the ray (the sliver
/// UV layouts the tests use reach 1e7).
pub fn intersect(o: DVec3, dir: DVec3, t: &[[f32; 3]; 3]) -> Option<f64> {
    let kz = dir.abs().max_position();
    let mut kx = (kz + 1) % 3;
    let mut ky = (kx + 1) % 3;
    if dir[kz] < 0.0 {
        std::mem::swap(&mut kx, &mut ky);
    }
    let (sx, sy, sz) = (dir[kx] / dir[kz], dir[ky] / dir[kz], 1.0 / dir[kz]);
    let [a, b, c] = t.map(|p| d3(p) - o);
    let shear = |p: DVec3| (p[kx] - sx * p[kz], p[ky] - sy * p[kz]);
    let ((ax, ay), (bx, by), (cx, cy)) = (shear(a), shear(b), shear(c));
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let tt = u * (sz * a[kz]) + v * (sz * b[kz]) + w * (sz * c[kz]);
    Some(tt / det)
}

impl RayOracle {
    /// Builds the BVH.
    #[must_use]
    pub fn build(high: &HighMesh) -> RayOracle {
        let tris: Vec<Triangle> = high
            .tris
            .iter()
            .map(|t| Triangle {
                v0: Vec3A::from(t[0]),
                v1: Vec3A::from(t[1]),
                v2: Vec3A::from(t[2]),
            })
            .collect();
        let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(
            &tris,
            obvhs::BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        RayOracle { bvh }
    }

    /// Casts one ray per owned texel, walking the BVH per ray (the
    /// reference for [`RayOracle::bake`]). Returns the map and the number
    /// of rays cast.
    #[must_use]
    pub fn bake_traversal(
        &self,
        high: &HighMesh,
        setup: &LowSetup,
        max_dist: f64,
        cull_backfaces: bool,
    ) -> (TexelMap, u64) {
        let (w, h) = (setup.width as usize, setup.height as usize);
        let owner = &setup.owner;
        let rows: Vec<(Vec<u32>, Vec<f64>, u64)> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut winner = vec![NONE; w];
                let mut depths = vec![f64::NAN; w];
                let mut rays = 0;
                for x in 0..w {
                    let o = owner[y * w + x];
                    if o == NONE {
                        continue;
                    }
                    let Ok(lp) = &setup.projections[o as usize] else {
                        continue;
                    };
                    let c = glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let origin = point_under(lp, c) + max_dist * lp.n;
                    let dir = -lp.n;
                    rays += 1;
                    let ray = Ray::new(
                        origin.as_vec3a(),
                        dir.as_vec3a(),
                        0.0,
                        (2.0 * max_dist * (1.0 + 1e-5)) as f32 + 1e-6,
                    );
                    let mut best: Option<(f64, u32)> = None;
                    let mut hit = RayHit::none();
                    self.bvh.ray_traverse(ray, &mut hit, |_, id| {
                        let k = self.bvh.primitive_indices[id] as usize;
                        let t = &high.tris[k];
                        if cull_backfaces && area_vector(t).dot(lp.n) <= 0.0 {
                            return f32::INFINITY;
                        }
                        match intersect(origin, dir, t) {
                            Some(d) if (0.0..=2.0 * max_dist).contains(&d) => {
                                let hid = high.ids[k];
                                if best.is_none_or(|(bd, bh)| d < bd || (d == bd && hid < bh)) {
                                    best = Some((d, hid));
                                }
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
                (winner, depths, rays)
            })
            .collect();
        let mut winner = Vec::with_capacity(w * h);
        let mut depths = Vec::with_capacity(w * h);
        let mut rays = 0;
        for (wr, dr, r) in rows {
            winner.extend(wr);
            depths.extend(dr);
            rays += r;
        }
        (
            TexelMap {
                width: setup.width,
                height: setup.height,
                max_dist,
                owner: std::sync::Arc::clone(&setup.owner),
                winner,
                depth: depths,
            },
            rays,
        )
    }
}

/// The point of low triangle `lp` under a screen position, by barycentric
/// coordinates in the unsnapped `S0 S1 S2`.
fn point_under(lp: &crate::projection::LowProjection, c: glam::DVec2) -> DVec3 {
    let s = lp.s;
    let area = (s[1] - s[0]).perp_dot(s[2] - s[0]);
    let b1 = (c - s[0]).perp_dot(s[2] - s[0]) / area;
    let b2 = (s[1] - s[0]).perp_dot(c - s[0]) / area;
    let tri = lp.corners;
    tri[0] + b1 * (tri[1] - tri[0]) + b2 * (tri[2] - tri[0])
}

impl RayOracle {
    /// Casts one ray per owned texel: binned per low triangle where they
    /// own 32 texels or more on average, by BVH traversal otherwise (see
    /// the module's notes). Returns the map and the number of rays cast.
    #[must_use]
    pub fn bake(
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
    pub fn bake_binned(
        &self,
        high: &HighMesh,
        setup: &LowSetup,
        max_dist: f64,
        cull_backfaces: bool,
    ) -> (TexelMap, u64) {
        let (w, h) = (setup.width as usize, setup.height as usize);
        let owner = &setup.owner;
        // Per low triangle: its hits as (texel, winner, depth).
        type Hits = Vec<(usize, u32, f64)>;
        let per_low: Vec<(Hits, u64)> = (0..setup.projections.len())
            .into_par_iter()
            .map(|i| {
                let (Ok(lp), Some(rect)) = (&setup.projections[i], setup.rects[i]) else {
                    return (Vec::new(), 0);
                };
                let i = i as u32;
                let (rw, rh) = ((rect.x1 - rect.x0) as usize, (rect.y1 - rect.y0) as usize);
                // The prism the rays sweep: the triangle moved +-D along N.
                let mut lo = DVec3::INFINITY;
                let mut hi = DVec3::NEG_INFINITY;
                for p in lp.corners {
                    for q in [p + max_dist * lp.n, p - max_dist * lp.n] {
                        lo = lo.min(q);
                        hi = hi.max(q);
                    }
                }
                let pad = 1e-6 * (lo.abs().max(hi.abs()).max_element() + max_dist);
                let query = obvhs::aabb::Aabb::new((lo - pad).as_vec3a(), (hi + pad).as_vec3a());
                // Screen position of a point along the rays: its barycentric
                // coordinates in the triangle's plane, applied to S0 S1 S2.
                let (e1, e2) = (lp.corners[1] - lp.corners[0], lp.corners[2] - lp.corners[0]);
                let (g11, g12, g22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
                let det = g11 * g22 - g12 * g12;
                let (d1, d2) = (lp.s[1] - lp.s[0], lp.s[2] - lp.s[0]);
                let screen = |x: DVec3| -> glam::DVec2 {
                    let d = x - lp.corners[0];
                    let (r1, r2) = (e1.dot(d), e2.dot(d));
                    let a = (g22 * r1 - g12 * r2) / det;
                    let b = (g11 * r2 - g12 * r1) / det;
                    lp.s[0] + a * d1 + b * d2
                };
                // Candidates binned by the texels their projections cover.
                let mut counts = vec![0u32; rw * rh + 1];
                let mut spans: Vec<(u32, [usize; 4])> = Vec::new();
                self.bvh.aabb_traverse(query, |b, node| {
                    let n = &b.nodes[node as usize];
                    for j in n.first_index..n.first_index + n.prim_count {
                        let k = b.primitive_indices[j as usize];
                        let t = &high.tris[k as usize];
                        if cull_backfaces && area_vector(t).dot(lp.n) <= 0.0 {
                            continue;
                        }
                        let q = t.map(|p| screen(d3(p)));
                        let (mut mn, mut mx) = (q[0], q[0]);
                        for p in &q[1..] {
                            mn = mn.min(*p);
                            mx = mx.max(*p);
                        }
                        let eps = 1e-7 + 1e-12 * mn.abs().max(mx.abs()).max_element();
                        // Texel centres x + 0.5 within [mn - eps, mx + eps].
                        let first =
                            |v: f64, lo: u32| ((v - eps - 0.5).ceil().max(lo as f64)) as i64;
                        let last =
                            |v: f64, hi: u32| ((v + eps - 0.5).floor().min(hi as f64 - 1.0)) as i64;
                        let (x0, x1) = (first(mn.x, rect.x0), last(mx.x, rect.x1));
                        let (y0, y1) = (first(mn.y, rect.y0), last(mx.y, rect.y1));
                        if !(mn.is_finite() && mx.is_finite()) || x0 > x1 || y0 > y1 {
                            continue;
                        }
                        let span = [x0 as usize, x1 as usize, y0 as usize, y1 as usize];
                        for y in span[2]..=span[3] {
                            for x in span[0]..=span[1] {
                                if owner[y * w + x] == i {
                                    let l = (y - rect.y0 as usize) * rw + (x - rect.x0 as usize);
                                    counts[l + 1] += 1;
                                }
                            }
                        }
                        spans.push((k, span));
                    }
                    true
                });
                for l in 0..rw * rh {
                    counts[l + 1] += counts[l];
                }
                let mut fill = counts.clone();
                let mut bins = vec![0u32; counts[rw * rh] as usize];
                for (k, span) in &spans {
                    for y in span[2]..=span[3] {
                        for x in span[0]..=span[1] {
                            if owner[y * w + x] == i {
                                let l = (y - rect.y0 as usize) * rw + (x - rect.x0 as usize);
                                bins[fill[l] as usize] = *k;
                                fill[l] += 1;
                            }
                        }
                    }
                }
                let dir = -lp.n;
                let mut hits = Vec::new();
                let mut rays = 0;
                for y in rect.y0 as usize..rect.y1 as usize {
                    for x in rect.x0 as usize..rect.x1 as usize {
                        if owner[y * w + x] != i {
                            continue;
                        }
                        rays += 1;
                        let origin =
                            point_under(lp, glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5))
                                + max_dist * lp.n;
                        let l = (y - rect.y0 as usize) * rw + (x - rect.x0 as usize);
                        let mut best: Option<(f64, u32)> = None;
                        for &k in &bins[counts[l] as usize..counts[l + 1] as usize] {
                            if let Some(d) = intersect(origin, dir, &high.tris[k as usize]) {
                                if (0.0..=2.0 * max_dist).contains(&d) {
                                    let hid = high.ids[k as usize];
                                    if best.is_none_or(|(bd, bh)| d < bd || (d == bd && hid < bh)) {
                                        best = Some((d, hid));
                                    }
                                }
                            }
                        }
                        if let Some((t, hid)) = best {
                            hits.push((y * w + x, hid, depth(max_dist - t, max_dist)));
                        }
                    }
                }
                (hits, rays)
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
        (
            TexelMap {
                width: setup.width,
                height: setup.height,
                max_dist,
                owner: std::sync::Arc::clone(&setup.owner),
                winner,
                depth: depths,
            },
            rays,
        )
    }
}
