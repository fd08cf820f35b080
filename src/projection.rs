//! The projection of one low triangle, the paper's `M_p^i` (SPEC 3).
//!
//! Every point decomposes as `P = P0 + a E1 + b E2 + c N`; the projection
//! sends it to `S0 + a (S1 - S0) + b (S2 - S0)` on screen with height `c`
//! along the face normal. Because `N` is orthogonal to `E1` and `E2`, the
//! coefficients are dot products with three fixed vectors, so the whole map
//! is one affine 3x4 matrix per low triangle: [`LowProjection::project`].
//! Every backend applies it in the same order of operations, in `f64`.

use glam::{DVec2, DVec3};

use crate::input::{area_vector, LowTri};
use crate::raster::{snap2, Fixed, Rect, Setup};

/// Why a low triangle takes no part in a bake.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skip {
    /// Zero area in 3D.
    Degenerate3d,
    /// Zero area on screen after snapping.
    DegenerateUv,
    /// A UV vertex too far outside the map to rasterize exactly.
    OutOfRange,
}

/// The projection of one low triangle onto its image in the texture.
#[derive(Clone, Copy, Debug)]
pub struct LowProjection {
    /// First corner, the origin of the decomposition.
    pub p0: DVec3,
    /// Row of the matrix giving the screen `x` of `P - P0`.
    pub rx: DVec3,
    /// Row giving the screen `y` of `P - P0`.
    pub ry: DVec3,
    /// Unit face normal, oriented by the winding (SPEC 3).
    pub n: DVec3,
    /// The corners in world space.
    pub corners: [DVec3; 3],
    /// Screen positions of the corners, in texels, before snapping.
    pub s: [DVec2; 3],
    /// Screen positions after snapping (1/256 texel); the GPU backend
    /// draws the owner pass from them.
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) snapped: [Fixed; 3],
    /// The snapped triangle, set up for the rasterizer.
    pub(crate) setup: Setup,
}

/// The screen position of a UV (SPEC 2): `(u W, (1 - v) H)`.
#[inline]
#[must_use]
pub fn uv_to_screen(uv: [f32; 2], width: u32, height: u32) -> DVec2 {
    DVec2::new(
        uv[0] as f64 * width as f64,
        (1.0 - uv[1] as f64) * height as f64,
    )
}

/// Depth of height `c` in `[-D, D]` (SPEC 3): `0` at `c = D`, `1` at `c = -D`.
#[inline]
#[must_use]
pub fn depth(c: f64, max_dist: f64) -> f64 {
    (max_dist - c) / (2.0 * max_dist)
}

/// The signed displacement of depth `z` (SPEC 5): `D - 2 D z`.
#[inline]
#[must_use]
pub fn displacement(z: f64, max_dist: f64) -> f64 {
    max_dist - 2.0 * max_dist * z
}

#[inline]
fn to_d(p: [f32; 3]) -> DVec3 {
    DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

impl LowProjection {
    /// Builds the projection of `tri` into a `width x height` map.
    ///
    /// # Errors
    /// The [`Skip`] reason when the triangle cannot take part.
    pub fn new(tri: &LowTri, width: u32, height: u32) -> Result<LowProjection, Skip> {
        let cross = area_vector(&tri.p);
        if cross == DVec3::ZERO {
            return Err(Skip::Degenerate3d);
        }
        let len = cross.length();
        let n = cross / len;
        let p = tri.p.map(to_d);
        let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
        // a = d . (E2 x N) / |E1 x E2|, b = d . (N x E1) / |E1 x E2|.
        let alpha = e2.cross(n) / len;
        let beta = n.cross(e1) / len;
        let s = tri.uv.map(|t| uv_to_screen(t, width, height));
        let (d1, d2) = (s[1] - s[0], s[2] - s[0]);
        let rx = alpha * d1.x + beta * d2.x;
        let ry = alpha * d1.y + beta * d2.y;
        let snapped = [
            snap2(s[0].to_array()),
            snap2(s[1].to_array()),
            snap2(s[2].to_array()),
        ];
        let [Some(a), Some(b), Some(c)] = snapped else {
            return Err(Skip::OutOfRange);
        };
        let snapped = [a, b, c];
        let setup = Setup::new(snapped).ok_or(Skip::DegenerateUv)?;
        Ok(LowProjection {
            p0: p[0],
            rx,
            ry,
            n,
            corners: p,
            s,
            snapped,
            setup,
        })
    }

    /// Projects a point: its screen position in texels and its height `c`
    /// along `N`. The order of operations is part of the contract (the GPU's
    /// exact mode repeats it): `d = P - P0`, then each row's dot product
    /// summed `x`, `y`, `z` from left to right, then the screen origin added.
    #[inline(always)]
    #[must_use]
    pub fn project(&self, p: [f32; 3]) -> (f64, f64, f64) {
        let d = to_d(p) - self.p0;
        let dot = |r: DVec3| r.x * d.x + r.y * d.y + r.z * d.z;
        (
            self.s[0].x + dot(self.rx),
            self.s[0].y + dot(self.ry),
            dot(self.n),
        )
    }

    /// The texels whose centres may be covered by the snapped triangle.
    #[must_use]
    pub fn texel_rect(&self, width: u32, height: u32) -> Option<Rect> {
        self.setup.texel_bounds(&Rect::full(width, height))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_map_onto_their_uvs_and_normal_onto_height() {
        let tri = LowTri {
            p: [[0.0, 0.0, 0.0], [2.0, 0.0, 0.5], [0.0, 1.0, 1.0]],
            uv: [[0.1, 0.2], [0.9, 0.3], [0.4, 0.8]],
        };
        let lp = LowProjection::new(&tri, 64, 32).unwrap();
        for k in 0..3 {
            let (x, y, c) = lp.project(tri.p[k]);
            let s = uv_to_screen(tri.uv[k], 64, 32);
            assert!(
                (x - s.x).abs() < 1e-12 && (y - s.y).abs() < 1e-12,
                "corner {k}"
            );
            assert!(c.abs() < 1e-12);
        }
        let lifted = (lp.p0 + 0.25 * lp.n).as_vec3().to_array();
        let (x, y, c) = lp.project(lifted);
        assert!((x - lp.s[0].x).abs() < 1e-6 && (y - lp.s[0].y).abs() < 1e-6);
        assert!((c - 0.25).abs() < 1e-6);
    }

    #[test]
    fn degenerate_triangles_are_skipped() {
        let flat = LowTri {
            p: [[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            uv: [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
        };
        assert_eq!(
            LowProjection::new(&flat, 8, 8).err(),
            Some(Skip::Degenerate3d)
        );
        let line = LowTri {
            p: [[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            uv: [[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]],
        };
        assert_eq!(
            LowProjection::new(&line, 8, 8).err(),
            Some(Skip::DegenerateUv)
        );
        let far = LowTri {
            uv: [[0.0, 0.0], [1e30, 0.0], [0.0, 1.0]],
            ..line
        };
        assert_eq!(LowProjection::new(&far, 8, 8).err(), Some(Skip::OutOfRange));
    }
}
