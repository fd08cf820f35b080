//! The ray-cast oracle (SPEC 5, ray form): for every owned texel, a ray from
//! `p + D N` along `-N` for `2 D`, where `p` is the point of the owning low
//! triangle under the texel centre; the first hit at `t` gives `d = D - t`.
//!
//! It shares nothing with the rasterizer but the mesh input and the owner
//! map: no projection matrix, no snapping, no edge functions. An `obvhs`
//! BVH over the high mesh finds the candidates; each is intersected in `f64`
//! (Möller–Trumbore on the input corners), and the smallest `(t, h)` wins.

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
fn intersect(o: DVec3, dir: DVec3, t: &[[f32; 3]; 3]) -> Option<f64> {
    let (a, b, c) = (d3(t[0]), d3(t[1]), d3(t[2]));
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(q) * inv)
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

    /// Casts one ray per owned texel. Returns the map and the number of
    /// rays cast.
    #[must_use]
    pub fn bake(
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
                    // Barycentric coordinates of the centre in S0 S1 S2.
                    let c = glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let s = lp.s;
                    let area = (s[1] - s[0]).perp_dot(s[2] - s[0]);
                    let b1 = (c - s[0]).perp_dot(s[2] - s[0]) / area;
                    let b2 = (s[1] - s[0]).perp_dot(c - s[0]) / area;
                    let tri = lp.corners;
                    let p = tri[0] + b1 * (tri[1] - tri[0]) + b2 * (tri[2] - tri[0]);
                    let origin = p + max_dist * lp.n;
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
