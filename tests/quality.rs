//! The quality measures of SPEC 10: reconstruction against analytic pairs,
//! and the coverage loss where it is known exactly.

mod common;

use common::*;
use dispbake::samples::{icosahedron_pair, ICOSAHEDRON_MARGIN};
use dispbake::HighMesh;
use dispbake::{coverage, quality, reconstruct, DisplacementImage};
use dispbake::{BakeParams, Baker, Pair, TreeKind};
use glam::DVec3;

#[test]
fn the_icosahedron_pair_is_well_formed() {
    let (high, low) = icosahedron_pair(3);
    assert_eq!(low.triangles.len(), 20);
    assert_eq!(high.triangles.len(), 20 * 64);
    // Welded: V - E + F = 2 with E = 3F / 2.
    assert_eq!(high.positions.len(), 2 + high.triangles.len() / 2);
    for m in [&high, &low] {
        for t in 0..m.triangles.len() {
            let c = m.corners(t);
            let n = dispbake::area_vector(&c);
            let centre: DVec3 = c.iter().map(|p| glam::Vec3::from(*p).as_dvec3()).sum();
            assert!(
                n.dot(centre) > 0.0,
                "{}: face {t} faces inwards",
                m.source.display()
            );
        }
    }
}

#[test]
fn a_map_of_zeros_reconstructs_the_low_mesh() {
    let (_, low) = icosahedron_pair(0);
    let pair = Pair::new(&low, &low).unwrap();
    let map = DisplacementImage {
        width: 128,
        height: 128,
        data: vec![0.0; 128 * 128],
    };
    let recon = reconstruct(&pair.low, &map);
    assert!(recon.triangles.len() > 20 * 100);
    let q = quality(&recon, &HighMesh::new(&low).unwrap()).unwrap();
    // Only f32 rounding of the tessellation's vertices.
    assert!(q.max < 1e-7, "{q:?}");
}

#[test]
fn a_constant_map_moves_every_vertex_along_its_normal() {
    let (_, low) = icosahedron_pair(0);
    let pair = Pair::new(&low, &low).unwrap();
    let map = DisplacementImage {
        width: 64,
        height: 64,
        data: vec![0.125; 64 * 64],
    };
    let recon = reconstruct(&pair.low, &map);
    // The inradius of the unit icosahedron, plus the displacement.
    let inradius = 0.794_654_472_291_766;
    for p in &recon.positions {
        let v = glam::Vec3::from(*p).as_dvec3();
        // Every point of a face lies at least the inradius out; moved out
        // by 1/8 along the face normal, at least inradius + 1/8.
        assert!(v.length() >= inradius + 0.125 - 1e-6, "{v}");
    }
}

/// The sphere baked onto the icosahedron at 2048, reconstructed, measured.
///
/// The bound on the RMS distance from the reconstruction's vertices to the
/// icosphere, derived for this pair (unit sphere, `D = 0.25`):
///
/// - A vertex `V = p + d N`, `d` the bilinear sample at `p`, is within
///   `|d - h(p)|` of the mesh, `h(p)` the mesh's height over `p` along `N`.
/// - Where its four texels are owned by its face, each holds `h` at its
///   centre up to the rasterizer's snapping, `(|h_x| + |h_y|) s / 512`
///   (`s` the texel in world units, the slope at most `tan 37.38 deg`, the
///   angle between the face normal and the sphere's at a corner), so at
///   most `1.08 s / 512`.
/// - Bilinear interpolation of the sphere's height misses by at most
///   `|h''| (s^2 + s^2) / 8`, `|h''| <= 1 / 0.7947^3 = 1.99` (the smallest
///   height over a face is at its corners, where the sphere is 0.7947 out).
/// - The icosphere differs from the sphere by at most its sagitta along the
///   sphere's normal, `1 - cos(a / 2)` for its longest edge's angle `a`,
///   divided by `cos 37.38 deg` along `N`; it enters twice.
/// - Where a texel of the four lies outside the face (a band along the UV
///   edges), its padded value is a mean of values within two texels, so
///   the sample is within `|grad h| 2 sqrt(2) s` of `h(p)`.
///
/// With `phi` the share of such vertices, counted here,
/// `RMS^2 <= (1 - phi) e_in^2 + phi e_edge^2`.
#[test]
fn the_sphere_baked_onto_the_icosahedron_reconstructs_within_the_derived_bound() {
    let level = 6;
    let (high, low) = icosahedron_pair(level);
    let pair = Pair::new(&high, &low).unwrap();
    let size = 2048;
    let d = 0.25;
    let baker = Baker::new(pair, TreeKind::Octree);
    let bake = baker.bake(&BakeParams::new(size, size, d)).unwrap();
    assert_eq!(bake.counts.miss, 0, "the sphere is everywhere within D");
    let map = DisplacementImage {
        width: size,
        height: size,
        data: bake.map.padded(16),
    };
    let pair = baker.pair();
    let recon = reconstruct(&pair.low, &map);
    let q = quality(&recon, &pair.high).unwrap();

    let face_edge = 4.0 / (10.0 + 2.0 * 5f64.sqrt()).sqrt(); // of the unit icosahedron
    let chart = (0.2 - 2.0 * ICOSAHEDRON_MARGIN) * size as f64; // texels
    let s = face_edge / chart;
    let slope = 37.38f64.to_radians().tan();
    let cos_n = 37.38f64.to_radians().cos();
    // The icosphere's longest edge spans at most the icosahedron edge's
    // angle over 2^level.
    let edge_angle = (1.0f64 / 5f64.sqrt()).acos() / (1u32 << level) as f64;
    let sagitta = (1.0 - (edge_angle / 2.0).cos()) / cos_n;
    let e_in = 1.08 * s / 512.0 + 1.99 * 2.0 * s * s / 8.0 + 2.0 * sagitta;
    let e_edge = slope * 2.0 * 2f64.sqrt() * s + 1.08 * s / 512.0 + 2.0 * sagitta;
    // Vertices whose bilinear footprint reaches a texel centre outside the
    // face's UV triangle.
    let uvs = recon.uvs.as_ref().unwrap();
    let inside = |u: f64, v: f64| {
        pair.low.iter().any(|t| {
            let a = t.uv.map(|q| glam::DVec2::new(q[0] as f64, q[1] as f64));
            let p = glam::DVec2::new(u, v);
            (0..3).all(|k| (a[(k + 1) % 3] - a[k]).perp_dot(p - a[k]) >= 0.0)
        })
    };
    let n = size as f64;
    let edge = uvs
        .iter()
        .filter(|uv| {
            let x = (uv[0] as f64 * n - 0.5).floor();
            let y = ((1.0 - uv[1] as f64) * n - 0.5).floor();
            [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                .iter()
                .any(|(dx, dy)| !inside((x + dx + 0.5) / n, 1.0 - (y + dy + 0.5) / n))
        })
        .count();
    let phi = edge as f64 / uvs.len() as f64;
    let bound = ((1.0 - phi) * e_in * e_in + phi * e_edge * e_edge).sqrt() / q.diagonal;
    eprintln!(
        "reconstruction to the icosphere: RMS {:.3e} (bound {bound:.3e}, edge share {phi:.4}), max {:.3e}; back: RMS {:.3e}, max {:.3e}",
        q.to_high.rms, q.to_high.max, q.to_reconstruction.rms, q.to_reconstruction.max
    );
    assert!(phi < 0.05, "edge share {phi}");
    assert!(
        q.to_high.rms <= bound,
        "RMS {} above {bound}",
        q.to_high.rms
    );
    // The bound means something: the interior term alone is far below the
    // displacement itself (up to 0.2 of the radius).
    assert!(e_in < 1e-3);
}

#[test]
fn coverage_loss_of_a_plane_wider_than_its_low_square() {
    // Low: the unit square at z = 0. High: the strip [-1, 2] x [0, 1] just
    // above it, cut at x = 0 and x = 1: two thirds of it project onto
    // nothing.
    let low = unit_square_low();
    let xs = [-1.0f32, 0.0, 1.0, 2.0];
    let mut positions = Vec::new();
    for &x in &xs {
        positions.push([x, 0.0, 0.01]);
        positions.push([x, 1.0, 0.01]);
    }
    let mut triangles = Vec::new();
    for i in 0..3u32 {
        let (a, b, c, d) = (2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1);
        triangles.extend([[a, b, c], [a, c, d]]);
    }
    let high = mesh("strip", positions, None, triangles);
    let pair = Pair::new(&high, &low).unwrap();
    let c = coverage(&pair.high, &pair.low, 0.1, 64);
    assert!((c.lost_fraction - 2.0 / 3.0).abs() < 1e-12, "{c:?}");
    assert!((c.total_area - 3.0).abs() < 1e-6);
    assert_eq!(c.picture.len(), 3 * 64 * 64 * 3);
    // Beyond D everything is lost; with D large enough, the middle third is
    // kept.
    assert_eq!(coverage(&pair.high, &pair.low, 0.005, 8).lost_fraction, 1.0);
    let same = Pair::new(&low, &low).unwrap();
    assert_eq!(coverage(&same.high, &same.low, 0.1, 8).lost_fraction, 0.0);
}

#[test]
fn coverage_loss_of_the_sphere_over_the_icosahedron() {
    // Orthographic along each face normal, the sphere's caps over the
    // icosahedron's edges and corners project outside every face.
    let (high, low) = icosahedron_pair(4);
    let pair = Pair::new(&high, &low).unwrap();
    let c = coverage(&pair.high, &pair.low, 0.25, 32);
    // Each face covers the spherical region above it, bounded by the
    // planes through its edges perpendicular to it; those regions leave
    // slivers of the sphere over each edge uncovered.
    assert!(c.lost_fraction > 0.01 && c.lost_fraction < 0.5, "{c:?}");
    // Shrinking D below the largest displacement (0.2053) loses more.
    let tight = coverage(&pair.high, &pair.low, 0.1, 8);
    assert!(tight.lost_fraction > c.lost_fraction);
}
