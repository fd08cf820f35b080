//! How good a map is (SPEC 10): the reconstruction of the high mesh from the
//! low mesh and the map, its distance to the high mesh both ways, and the
//! coverage loss (the share of the high surface that projects onto no low
//! triangle, the paper's section 3).

use std::path::Path;

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::cull::{Tree, TreeKind};
use crate::error::Result;
use crate::input::{area_vector, HighMesh, LowTri, Mesh};

/// A displacement map as read back: world units per texel, row 0 at the
/// top (SPEC 2).
#[derive(Clone, Debug)]
pub struct DisplacementImage {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Row-major displacements.
    pub data: Vec<f32>,
}

impl DisplacementImage {
    /// Reads the displacement channel of an OpenEXR file (`Y`, as the bake
    /// writes it, else `R`, else the only one), as `verify` reads maps.
    ///
    /// # Errors
    /// [`crate::Error::Io`] or [`crate::Error::InvalidInput`] when the file cannot be read,
    /// holds integer fractions (a PNG, an integer TIFF), has no such
    /// channel, or holds a value that is not finite.
    pub fn read_exr(path: &Path) -> Result<DisplacementImage> {
        let map = crate::MapFile::read(path, None, None)?;
        if map.holds_fractions() {
            return Err(crate::Error::invalid(
                path,
                "integer samples (a PNG's or a TIFF's), fractions of [-D, D]: the displacement in world units is the EXR's",
            ));
        }
        if let Some(i) = map.values.iter().position(|v| !v.is_finite()) {
            let w = map.width as usize;
            return Err(crate::Error::invalid(
                path,
                format!("texel ({}, {}) is not a finite number", i % w, i / w),
            ));
        }
        Ok(DisplacementImage {
            width: map.width,
            height: map.height,
            data: map.values,
        })
    }

    /// Bilinear sample at a UV, between texel centres, clamped at the
    /// borders.
    #[must_use]
    pub fn sample(&self, uv: DVec2) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        let x = (uv.x * w - 0.5).clamp(0.0, w - 1.0);
        let y = ((1.0 - uv.y) * h - 0.5).clamp(0.0, h - 1.0);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let x1 = (x0 + 1).min(self.width as usize - 1);
        let y1 = (y0 + 1).min(self.height as usize - 1);
        let at = |x: usize, y: usize| self.data[y * self.width as usize + x] as f64;
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// One low triangle's tessellation: positions, UVs, triangles.
type Patch = (Vec<[f32; 3]>, Vec<[f32; 2]>, Vec<[u32; 3]>);

/// Segments per edge above which a low triangle's tessellation is capped
/// (a UV triangle thousands of texels long, or far outside the map).
pub const MAX_SEGMENTS: u32 = 4096;

/// Tessellates every low triangle to texel density and moves each vertex
/// along the triangle's face normal by the sampled displacement (SPEC 10,
/// the paper's figure 1c).
///
/// Each triangle gets a regular grid of `n` segments per edge, `n` the
/// longest edge in texels rounded up (at most `MAX_SEGMENTS`); triangles
/// are not welded to their neighbours (each moves along its own normal).
/// Zero-area triangles are skipped.
#[must_use]
pub fn reconstruct(low: &[LowTri], map: &DisplacementImage) -> Mesh {
    let size = DVec2::new(map.width as f64, map.height as f64);
    let parts: Vec<Patch> = low
        .par_iter()
        .filter_map(|t| {
            let cross = area_vector(&t.p);
            let len = cross.length();
            if len == 0.0 {
                return None;
            }
            let n = cross / len;
            let p = t.p.map(|q| glam::Vec3::from(q).as_dvec3());
            let uv = t.uv.map(|q| glam::Vec2::from(q).as_dvec2());
            let texels = |a: DVec2, b: DVec2| ((b - a) * size).length();
            let longest = texels(uv[0], uv[1])
                .max(texels(uv[1], uv[2]))
                .max(texels(uv[2], uv[0]));
            let segs = (longest.ceil() as u32).clamp(1, MAX_SEGMENTS);
            let mut positions = Vec::new();
            let mut uvs = Vec::new();
            let s = segs as f64;
            for i in 0..=segs {
                for j in 0..=segs - i {
                    let (a, b) = (i as f64 / s, j as f64 / s);
                    let q = p[0] + a * (p[1] - p[0]) + b * (p[2] - p[0]);
                    let u = uv[0] + a * (uv[1] - uv[0]) + b * (uv[2] - uv[0]);
                    let v = q + map.sample(u) * n;
                    positions.push(v.as_vec3().to_array());
                    uvs.push(u.as_vec2().to_array());
                }
            }
            // Row i holds segs + 1 - i vertices.
            let row = |i: u32| i * (segs + 1) - i * (i.saturating_sub(1)) / 2;
            let mut tris = Vec::new();
            for i in 0..segs {
                for j in 0..segs - i {
                    let (a, b, c) = (row(i) + j, row(i) + j + 1, row(i + 1) + j);
                    tris.push([a, c, b]);
                    if j + 1 < segs - i {
                        tris.push([b, c, row(i + 1) + j + 1]);
                    }
                }
            }
            Some((positions, uvs, tris))
        })
        .collect();
    let mut mesh = Mesh {
        source: "<reconstruction>".into(),
        positions: Vec::new(),
        uvs: Some(Vec::new()),
        triangles: Vec::new(),
        uvs_missing: None,
    };
    for (positions, uvs, tris) in parts {
        let base = mesh.positions.len() as u32;
        mesh.positions.extend(positions);
        if let Some(u) = mesh.uvs.as_mut() {
            u.extend(uvs);
        }
        mesh.triangles
            .extend(tris.into_iter().map(|t| t.map(|k| k + base)));
    }
    mesh
}

/// Closest-point distances from one surface to another, as fractions of
/// the high mesh's bounding-box diagonal.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Distances {
    /// Root mean square over the sample points.
    pub rms: f64,
    /// Largest.
    pub max: f64,
    /// Sample points.
    pub points: usize,
}

/// The distance between the reconstruction and the high mesh (SPEC 10).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Quality {
    /// The high mesh's bounding-box diagonal, world units.
    pub diagonal: f64,
    /// From every reconstructed vertex to the high mesh.
    pub to_high: Distances,
    /// From every high vertex to the reconstruction.
    pub to_reconstruction: Distances,
    /// Both directions together: RMS over all points, and the larger max.
    pub rms: f64,
    /// The larger of the two maxima.
    pub max: f64,
}

/// The nearest point of the tree's triangles to `p`: its squared distance
/// and the index `k` of its triangle in the `HighMesh` arrays; `None` for
/// an empty tree. Best first, pruning nodes whose boxes lie farther than
/// the best so far.
fn closest(tree: &Tree, p: DVec3) -> Option<(f64, u32)> {
    if tree.nodes.is_empty() {
        return None;
    }
    let box_dist2 = |n: &crate::cull::Node| -> f64 {
        let d = ((p - DVec3::from(n.centre)).abs() - DVec3::from(n.half)).max(DVec3::ZERO);
        d.length_squared()
    };
    let mut best = (f64::INFINITY, u32::MAX);
    let mut stack = vec![(0.0, 0u32)];
    let mut children = Vec::with_capacity(8);
    while let Some((d2, n)) = stack.pop() {
        if d2 >= best.0 {
            continue;
        }
        let node = &tree.nodes[n as usize];
        if node.is_leaf() {
            for t in node.run() {
                let e = (closest_on_triangle(p, &tree.tris[t]) - p).length_squared();
                if e < best.0 {
                    best = (e, tree.index[t]);
                }
            }
        } else {
            children.clear();
            children.extend(
                node.children()
                    .map(|c| (box_dist2(&tree.nodes[c as usize]), c)),
            );
            // The nearest child is popped first.
            children.sort_by(|a, b| b.0.total_cmp(&a.0));
            stack.extend_from_slice(&children);
        }
    }
    Some(best)
}

/// The point of triangle `t` nearest to `p` (Ericson, "Real-Time Collision
/// Detection", 5.1.5), in `f64`.
#[must_use]
fn closest_on_triangle(p: DVec3, t: &[[f32; 3]; 3]) -> DVec3 {
    let [a, b, c] = t.map(|v| glam::Vec3::from(v).as_dvec3());
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Distances from `points` to the surface in `tree`, in world units: the
/// sum of squares and the largest.
fn one_way(points: &[[f32; 3]], tree: &Tree) -> (f64, f64) {
    points
        .par_iter()
        .map(|p| {
            let d2 =
                closest(tree, glam::Vec3::from(*p).as_dvec3()).map_or(f64::INFINITY, |(d2, _)| d2);
            (d2, d2.sqrt())
        })
        .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1.max(b.1)))
}

/// Measures the reconstruction against the high mesh both ways, with the
/// vertices of each as sample points.
///
/// # Errors
/// [`crate::Error::InvalidInput`] when the reconstruction has no triangle of
/// non-zero area.
pub fn quality(recon: &Mesh, high: &HighMesh) -> Result<Quality> {
    let recon_high = HighMesh::new(recon)?;
    let high_tree = Tree::build(high, TreeKind::Bvh).expect("a BVH");
    let recon_tree = Tree::build(&recon_high, TreeKind::Bvh).expect("a BVH");
    let diagonal = high.diagonal();
    let high_points: Vec<[f32; 3]> = high.tris.iter().flatten().copied().collect();
    let (sa, ma) = one_way(&recon.positions, &high_tree);
    let (sb, mb) = one_way(&high_points, &recon_tree);
    let (na, nb) = (recon.positions.len(), high_points.len());
    let rel = |x: f64| if diagonal > 0.0 { x / diagonal } else { x };
    Ok(Quality {
        diagonal,
        to_high: Distances {
            rms: rel((sa / na.max(1) as f64).sqrt()),
            max: rel(ma),
            points: na,
        },
        to_reconstruction: Distances {
            rms: rel((sb / nb.max(1) as f64).sqrt()),
            max: rel(mb),
            points: nb,
        },
        rms: rel(((sa + sb) / (na + nb).max(1) as f64).sqrt()),
        max: rel(ma.max(mb)),
    })
}

/// The mesh as Wavefront OBJ text (positions, UVs when present, faces).
#[must_use]
pub fn to_obj(mesh: &Mesh) -> Vec<u8> {
    use std::fmt::Write;
    let mut s = String::with_capacity(mesh.positions.len() * 60);
    let _ = writeln!(s, "# {}", mesh.source.display());
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    if let Some(uvs) = &mesh.uvs {
        for t in uvs {
            let _ = writeln!(s, "vt {} {}", t[0], t[1]);
        }
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|k| k + 1);
        if mesh.uvs.is_some() {
            let _ = writeln!(s, "f {a}/{a} {b}/{b} {c}/{c}");
        } else {
            let _ = writeln!(s, "f {a} {b} {c}");
        }
    }
    s.into_bytes()
}

/// The coverage loss (the paper's section 3, figures 4 and 5): the share of
/// the high surface that projects onto no low triangle within `[-D, D]`,
/// so that no texel can ever show it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Coverage {
    /// Lost area over the high mesh's area.
    pub lost_fraction: f64,
    /// Lost area, world units squared.
    pub lost_area: f64,
    /// The high mesh's area.
    pub total_area: f64,
    /// Sample points (nine per high triangle, at the centroids of its
    /// 3x3 subdivision, each standing for a ninth of its area).
    pub samples: usize,
    /// Side of each of the picture's three views, in pixels.
    #[serde(skip)]
    pub view: u32,
    /// Row-major RGB: the high mesh seen along `-z`, `-x` and `-y` side by
    /// side, grey where covered, red where lost.
    #[serde(skip)]
    pub picture: Vec<u8>,
}

/// Whether `x` projects along low triangle `t`'s normal into `t` with
/// height in `[-D, D]`.
fn in_prism(x: DVec3, t: &LowTri, max_dist: f64) -> bool {
    let p = t.p.map(|q| glam::Vec3::from(q).as_dvec3());
    let cross = (p[1] - p[0]).cross(p[2] - p[0]);
    let len2 = cross.length_squared();
    if len2 == 0.0 {
        return false;
    }
    let n = cross / len2.sqrt();
    if n.dot(x - p[0]).abs() > max_dist {
        return false;
    }
    // Signed areas of the sub-triangles against the face's orientation.
    (0..3).all(|k| {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        (b - a).cross(x - a).dot(cross) >= 0.0
    })
}

/// Measures the coverage loss of `high` over `low` for `D = max_dist`, and
/// draws where it is.
#[must_use]
pub fn coverage(high: &HighMesh, low: &[LowTri], max_dist: f64, view: u32) -> Coverage {
    use obvhs::aabb::Aabb;
    // Each low prism's box: the corners moved by +-D along the normal.
    let boxes: Vec<Aabb> = low
        .iter()
        .map(|t| {
            let p = t.p.map(|q| glam::Vec3::from(q).as_dvec3());
            let cross = (p[1] - p[0]).cross(p[2] - p[0]);
            let n = cross.normalize_or_zero() * max_dist;
            let mut lo = DVec3::INFINITY;
            let mut hi = DVec3::NEG_INFINITY;
            for q in p {
                for r in [q + n, q - n] {
                    lo = lo.min(r);
                    hi = hi.max(r);
                }
            }
            // Outward by an f32 ulp or so, so that the f32 box holds the
            // f64 prism.
            let pad = 1e-6 * (lo.abs().max(hi.abs()).max_element() + max_dist);
            Aabb::new((lo - pad).as_vec3a(), (hi + pad).as_vec3a())
        })
        .collect();
    let bvh = obvhs::bvh2::builder::build_bvh2(
        &boxes,
        obvhs::BvhBuildParams::fast_build(),
        &mut std::time::Duration::default(),
    );
    let samples: Vec<(DVec3, f64, bool)> = high
        .tris
        .par_iter()
        .flat_map_iter(|t| {
            let p = t.map(|q| glam::Vec3::from(q).as_dvec3());
            let area = (p[1] - p[0]).cross(p[2] - p[0]).length() / 2.0;
            // Centroids of the 3x3 subdivision: nine triangles of equal area.
            let at = |a: f64, b: f64| p[0] + a * (p[1] - p[0]) + b * (p[2] - p[0]);
            let mut out = Vec::with_capacity(9);
            for i in 0..3 {
                for j in 0..3 - i {
                    let (a, b) = (i as f64, j as f64);
                    out.push(at((a + 1.0 / 3.0) / 3.0, (b + 1.0 / 3.0) / 3.0));
                    if i + j < 2 {
                        out.push(at((a + 2.0 / 3.0) / 3.0, (b + 2.0 / 3.0) / 3.0));
                    }
                }
            }
            let bvh = &bvh;
            out.into_iter().map(move |x| {
                let mut covered = false;
                bvh.point_traverse(x.as_vec3a(), |b, node| {
                    let n = &b.nodes[node as usize];
                    for i in n.first_index..n.first_index + n.prim_count {
                        let k = b.primitive_indices[i as usize] as usize;
                        if in_prism(x, &low[k], max_dist) {
                            covered = true;
                            return false;
                        }
                    }
                    true
                });
                (x, area / 9.0, covered)
            })
        })
        .collect();
    let total_area: f64 = samples.iter().map(|s| s.1).sum();
    let lost_area: f64 = samples.iter().filter(|s| !s.2).map(|s| s.1).sum();
    Coverage {
        lost_fraction: if total_area > 0.0 {
            lost_area / total_area
        } else {
            0.0
        },
        lost_area,
        total_area,
        samples: samples.len(),
        view,
        picture: coverage_picture(high, &samples, view),
    }
}

/// Three orthographic views of the samples (nearest sample wins a pixel).
fn coverage_picture(high: &HighMesh, samples: &[(DVec3, f64, bool)], view: u32) -> Vec<u8> {
    let (lo, hi) = high.bounds;
    let lo = glam::Vec3::from(lo).as_dvec3();
    let hi = glam::Vec3::from(hi).as_dvec3();
    let ext = (hi - lo).max_element().max(f64::MIN_POSITIVE);
    let v = view as usize;
    let mut rgb = vec![255u8; 3 * v * v * 3];
    let mut depth = vec![f64::NEG_INFINITY; v * v * 3];
    // (right, up, towards the viewer) axes of each view.
    let views = [(0usize, 1usize, 2usize), (2, 1, 0), (0, 2, 1)];
    for (x, _, covered) in samples {
        let q = (*x - lo) / ext;
        for (k, &(r, u, towards)) in views.iter().enumerate() {
            let px = ((q[r] * (v - 1) as f64).round() as usize).min(v - 1);
            let py = (((1.0 - q[u]) * (v - 1) as f64).round() as usize).min(v - 1);
            let z = q[towards];
            let cell = py * 3 * v + k * v + px;
            if z > depth[cell] {
                depth[cell] = z;
                let shade = (96.0 + 128.0 * z) as u8;
                let c = if *covered {
                    [shade, shade, shade]
                } else {
                    [255, 0, 0]
                };
                rgb[3 * cell..3 * cell + 3].copy_from_slice(&c);
            }
        }
    }
    rgb
}
