//! Procedural mesh pairs: the paper's Sphere pair (the built-in sample) and
//! small random pairs for tests, fuzzing and benchmarks.

use std::f64::consts::PI;
use std::path::PathBuf;

use crate::input::Mesh;

/// A latitude-longitude sphere of `cols x rows` quads, two triangles each
/// (so `2 cols rows` triangles, those touching a pole of zero area), with
/// radius `radius(theta, phi)` and UVs `u = phi / 2 pi`, `v = 1 - theta / pi`.
/// The meridians stand at `phase` of a column past `phi = 2 pi i / cols`.
#[must_use]
pub fn lat_long_sphere(cols: u32, rows: u32, phase: f64, radius: impl Fn(f64, f64) -> f64) -> Mesh {
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for j in 0..=rows {
        let theta = PI * j as f64 / rows as f64;
        for i in 0..=cols {
            // The seam column repeats the first one exactly.
            let phi = 2.0 * PI * ((i % cols) as f64 + phase) / cols as f64;
            let r = radius(theta, phi);
            // Poles exactly on the axis, so pole triangles have zero area.
            let (st, ct) = match j {
                0 => (0.0, 1.0),
                j if j == rows => (0.0, -1.0),
                _ => theta.sin_cos(),
            };
            let (sp, cp) = phi.sin_cos();
            positions.push([(r * st * cp) as f32, (r * ct) as f32, (-r * st * sp) as f32]);
            let u = (i as f64 + phase) / cols as f64;
            uvs.push([u as f32, 1.0 - j as f32 / rows as f32]);
        }
    }
    let at = |i: u32, j: u32| j * (cols + 1) + i;
    let mut triangles = Vec::with_capacity(2 * (cols * rows) as usize);
    for j in 0..rows {
        for i in 0..cols {
            // Counter-clockwise seen from outside.
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    Mesh {
        source: PathBuf::from(format!("<sphere {cols}x{rows}>")),
        positions,
        uvs: Some(uvs),
        triangles,
        uvs_missing: None,
    }
}

/// The relief of the Sphere sample's high mesh: radius 1 plus bumps of up to
/// 0.03.
#[must_use]
pub fn sphere_relief(theta: f64, phi: f64) -> f64 {
    let bumps = 0.02 * (7.0 * theta).sin() * (6.0 * phi).cos()
        + 0.01 * (23.0 * theta).cos() * (17.0 * phi).sin();
    // Fading to nothing at the poles keeps the pole vertices on the axis.
    1.0 + bumps * theta.sin()
}

/// The paper's Sphere pair: 512x256x2 = 262144 high triangles with a
/// procedural relief, 128x64x2 = 16384 low triangles with UVs.
#[must_use]
pub fn sphere_pair() -> (Mesh, Mesh) {
    sphere_pair_sized(512, 256)
}

/// A Sphere pair whose high mesh has `cols x rows x 2` triangles (the low
/// mesh stays 128x64x2); for the scaling runs.
///
/// The high meridians are turned by 0.37 of a column against the low ones:
/// aligned, a map of `cols / 2` texels puts every texel centre on a high
/// edge (up to the flat facets' distortion), where which side wins is a
/// matter of rounding and the backends' tie rules, not of the map.
#[must_use]
pub fn sphere_pair_sized(cols: u32, rows: u32) -> (Mesh, Mesh) {
    let mut high = lat_long_sphere(cols, rows, 0.37, sphere_relief);
    high.source = PathBuf::from(format!("<sample sphere high {}>", 2 * cols * rows));
    let mut low = lat_long_sphere(128, 64, 0.0, |_, _| 1.0);
    low.source = PathBuf::from("<sample sphere low 16384>");
    (high, low)
}

/// A small deterministic generator (SplitMix64), so that samples do not
/// depend on an outside crate's stream.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    #[must_use]
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A uniform number in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A jittered heightfield of `2 n^2` triangles over about `[-0.3, 1.3]^2`,
/// at heights `offset + 0.05 sin(b x) cos(c y)` with `b` and `c` drawn from
/// `rng`: a surface without self-intersections whose triangles meet only at
/// shared edges (what the portable GPU and ray bounds assume).
#[must_use]
pub fn heightfield(rng: &mut Rng, n: u32, offset: f64) -> Mesh {
    let (b, c) = (rng.range(3.0, 12.0), rng.range(3.0, 12.0));
    let mut m = Mesh {
        source: PathBuf::from("heightfield"),
        ..Mesh::default()
    };
    let step = 1.6 / n as f64;
    for j in 0..=n {
        for i in 0..=n {
            let x = -0.3 + step * (i as f64 + rng.range(-0.2, 0.2));
            let y = -0.3 + step * (j as f64 + rng.range(-0.2, 0.2));
            let z = offset + 0.05 * (b * x).sin() * (c * y).cos();
            m.positions.push([x as f32, y as f32, z as f32]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let (p, q, r, s) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            m.triangles.extend([[p, q, r], [p, r, s]]);
        }
    }
    m
}

/// A random pair on the unit square: a low mesh of `n x n` quads over
/// `[0,1]^2` at `z = 0` with UVs equal to `x, y` (optionally jittered), and a
/// high mesh of `m` random triangles floating within `+-0.2` of it, some of
/// them reaching far outside the square.
#[must_use]
pub fn random_pair(seed: u64, n: u32, m: usize) -> (Mesh, Mesh) {
    let mut rng = Rng::new(seed);
    let mut low = Mesh {
        source: PathBuf::from(format!("<random low {seed}>")),
        uvs: Some(Vec::new()),
        ..Mesh::default()
    };
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
            low.positions.push([x, y, 0.0]);
            low.uvs.as_mut().unwrap().push([x, y]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            low.triangles
                .push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            low.triangles
                .push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let mut high = Mesh {
        source: PathBuf::from(format!("<random high {seed}>")),
        ..Mesh::default()
    };
    for _ in 0..m {
        let (cx, cy, cz) = (
            rng.range(-0.1, 1.1),
            rng.range(-0.1, 1.1),
            rng.range(-0.2, 0.2),
        );
        let size = if rng.range(0.0, 1.0) < 0.05 { 5.0 } else { 0.1 };
        let base = high.positions.len() as u32;
        for _ in 0..3 {
            high.positions.push([
                (cx + rng.range(-size, size)) as f32,
                (cy + rng.range(-size, size)) as f32,
                (cz + rng.range(-0.05, 0.05)) as f32,
            ]);
        }
        high.triangles.push([base, base + 1, base + 2]);
    }
    (high, low)
}

/// The twelve corners of an icosahedron on the unit sphere and its twenty
/// faces, counter-clockwise seen from outside.
fn icosahedron() -> (Vec<glam::DVec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let corners: Vec<glam::DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| glam::DVec3::new(x, y, z).normalize())
    .collect();
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    (corners, faces)
}

/// An analytic pair for the quality measures: the unit sphere as an
/// icosphere (the icosahedron's faces subdivided `level` times and pushed
/// onto the sphere: `20 * 4^level` triangles), baked onto the icosahedron
/// itself, each face its own equilateral chart in a 5x4 atlas of cells
/// with a margin of [`ICOSAHEDRON_MARGIN`] of the map.
#[must_use]
pub fn icosahedron_pair(level: u32) -> (Mesh, Mesh) {
    let (corners, faces) = icosahedron();
    let mut low = Mesh {
        source: PathBuf::from("<icosahedron 20>"),
        positions: Vec::new(),
        uvs: Some(Vec::new()),
        triangles: Vec::new(),
        uvs_missing: None,
    };
    let m = ICOSAHEDRON_MARGIN;
    let side = 0.2 - 2.0 * m;
    for (f, tri) in faces.iter().enumerate() {
        let (x0, y0) = ((f % 5) as f64 * 0.2 + m, (f / 5) as f64 * 0.25 + m);
        let uv = [
            [x0, y0],
            [x0 + side, y0],
            [x0 + side / 2.0, y0 + side * 3f64.sqrt() / 2.0],
        ];
        let base = low.positions.len() as u32;
        for k in 0..3 {
            low.positions
                .push(corners[tri[k] as usize].as_vec3().to_array());
            if let Some(u) = low.uvs.as_mut() {
                u.push([uv[k][0] as f32, uv[k][1] as f32]);
            }
        }
        low.triangles.push([base, base + 1, base + 2]);
    }
    // The icosphere: each face's barycentric grid, shared vertices welded
    // by their integer grid coordinates.
    let n = 1u32 << level;
    let mut index = std::collections::HashMap::new();
    let mut high = Mesh {
        source: PathBuf::from(format!("<icosphere {}>", 20 * n * n)),
        positions: Vec::new(),
        uvs: None,
        triangles: Vec::new(),
        uvs_missing: None,
    };
    for tri in &faces {
        let [a, b, c] = tri.map(|k| corners[k as usize]);
        let mut vertex = |i: u32, j: u32| -> u32 {
            // Barycentric weights in units of 1/n; the key names the point
            // independently of the face it is reached from.
            let w = [(tri[0], n - i - j), (tri[1], i), (tri[2], j)];
            let mut key: Vec<(u32, u32)> = w.iter().copied().filter(|e| e.1 > 0).collect();
            key.sort_unstable();
            *index.entry(key).or_insert_with(|| {
                let p = (a * (n - i - j) as f64 + b * i as f64 + c * j as f64).normalize();
                high.positions.push(p.as_vec3().to_array());
                high.positions.len() as u32 - 1
            })
        };
        for i in 0..n {
            for j in 0..n - i {
                let (p, q, r) = (vertex(i, j), vertex(i + 1, j), vertex(i, j + 1));
                high.triangles.push([p, q, r]);
                if i + j + 1 < n {
                    let s = vertex(i + 1, j + 1);
                    high.triangles.push([q, s, r]);
                }
            }
        }
    }
    (high, low)
}

/// The margin around each chart of [`icosahedron_pair`], as a fraction of
/// the map: wide enough for 16 texels of padding at 2048.
pub const ICOSAHEDRON_MARGIN: f64 = 0.01;

/// One part of the generated sword: a tube around an axis, closed by two
/// fans. `radius(v, theta)` gives the extents along `e1` and `e2` at
/// `v in [0, 1]` along the axis.
struct Tube {
    origin: glam::DVec3,
    axis: glam::DVec3,
    length: f64,
    e1: glam::DVec3,
    e2: glam::DVec3,
    radius: fn(f64, f64, bool) -> (f64, f64),
}

impl Tube {
    fn point(&self, v: f64, theta: f64, relief: bool) -> glam::DVec3 {
        let (r1, r2) = (self.radius)(v, theta, relief);
        self.origin
            + self.axis * (v * self.length)
            + self.e1 * (r1 * theta.cos())
            + self.e2 * (r2 * theta.sin())
    }

    /// Appends `2 s (rings + 1)` triangles: `s x rings` quads and two fans
    /// of `s`. UVs (when `rect` is given) lay the side out on `rect` and
    /// each fan as a polygon in its own square.
    fn append(
        &self,
        mesh: &mut Mesh,
        s: u32,
        rings: u32,
        relief: bool,
        rect: Option<[[f64; 2]; 4]>,
    ) {
        let base = mesh.positions.len() as u32;
        let theta = |i: u32| 2.0 * PI * i as f64 / s as f64;
        // Side: (s + 1) x (rings + 1) vertices, the seam column repeated.
        for j in 0..=rings {
            for i in 0..=s {
                let v = j as f64 / rings as f64;
                mesh.positions
                    .push(self.point(v, theta(i % s), relief).as_vec3().to_array());
                if let (Some(uvs), Some(r)) = (mesh.uvs.as_mut(), rect) {
                    let [lo, hi] = [r[0], r[1]];
                    let u = lo[0] + (hi[0] - lo[0]) * i as f64 / s as f64;
                    let w = lo[1] + (hi[1] - lo[1]) * v;
                    uvs.push([u as f32, w as f32]);
                }
            }
        }
        let at = |i: u32, j: u32| base + j * (s + 1) + i;
        for j in 0..rings {
            for i in 0..s {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                mesh.triangles.extend([[a, b, c], [a, c, d]]);
            }
        }
        // Fans: centre then ring, at v = 0 facing -axis and at v = 1 facing
        // +axis.
        for (end, square) in [(0u32, 2usize), (1, 3)] {
            let v = end as f64;
            let centre = mesh.positions.len() as u32;
            let c = self.origin + self.axis * (v * self.length);
            mesh.positions.push(c.as_vec3().to_array());
            // A polygon of radius 0.05 centred in a square 0.12 wide.
            let uv_of = |t: f64, k: f64| -> [f32; 2] {
                let lo = rect.map_or([0.0; 2], |r| r[square]);
                [
                    (lo[0] + 0.06 + 0.05 * k * t.cos()) as f32,
                    (lo[1] + 0.06 + 0.05 * k * t.sin()) as f32,
                ]
            };
            if let Some(uvs) = mesh.uvs.as_mut() {
                uvs.push(uv_of(0.0, 0.0));
            }
            let first = mesh.positions.len() as u32;
            for i in 0..s {
                mesh.positions
                    .push(self.point(v, theta(i), relief).as_vec3().to_array());
                if let Some(uvs) = mesh.uvs.as_mut() {
                    uvs.push(uv_of(theta(i), 1.0));
                }
            }
            for i in 0..s {
                let (p, q) = (first + i, first + (i + 1) % s);
                mesh.triangles.push(if end == 0 {
                    [centre, q, p]
                } else {
                    [centre, p, q]
                });
            }
        }
    }
}

fn blade(v: f64, theta: f64, relief: bool) -> (f64, f64) {
    // Thickness along e1, width along e2, both closing to the tip.
    let taper = (1.0 - v).max(0.0).powf(0.35);
    let (mut t, w) = (0.011 * taper, 0.045 * taper);
    if relief {
        // A fuller down the flats, a ripple of engraving, edge bevels.
        let fuller = if (0.05..0.75).contains(&v) {
            0.3 * (-(theta.sin() / 0.3).powi(2)).exp()
        } else {
            0.0
        };
        t *= 1.0 - fuller;
        t += 0.0012 * taper * (90.0 * PI * v).sin() * (6.0 * theta).cos();
        return (t, w * (1.0 - 0.04 * theta.cos().powi(8)));
    }
    (t, w)
}

fn guard(v: f64, theta: f64, relief: bool) -> (f64, f64) {
    let u = 2.0 * v - 1.0;
    let flare = 1.0 + 0.6 * u.powi(4);
    let (mut a, b) = (0.018 * flare, 0.024 * flare);
    if relief {
        a += 0.0015 * (30.0 * PI * v).sin() * (4.0 * theta).cos();
    }
    (a, b)
}

fn grip(v: f64, theta: f64, relief: bool) -> (f64, f64) {
    // A pommel swelling at the far end.
    let pommel = if v > 0.82 {
        let x = (v - 0.82) / 0.18;
        0.02 * (PI * x).sin()
    } else {
        0.0
    };
    let mut r = 0.017 + pommel;
    if relief && v < 0.8 {
        // Wire wrapped around the grip.
        r += 0.0014 * (70.0 * PI * v + 2.0 * theta).sin();
    }
    (r, r)
}

/// A generated sword standing in for the paper's (which is not public):
/// blade, guard and grip with a pommel, as tubes closed by fans, with a
/// fuller, engraving, bevels and a wire-wrapped grip as relief. The high
/// mesh has exactly 282624 triangles (the paper's count), the low one 438
/// with UVs (each part's side on its own rectangle of the atlas, each fan
/// in its own square). The tip's fans and ring have zero area.
#[must_use]
pub fn sword_pair() -> (Mesh, Mesh) {
    use glam::DVec3;
    let parts = [
        Tube {
            origin: DVec3::new(0.0, 0.04, 0.0),
            axis: DVec3::Y,
            length: 0.96,
            e1: DVec3::Z,
            e2: DVec3::X,
            radius: blade,
        },
        Tube {
            origin: DVec3::new(-0.16, 0.02, 0.0),
            axis: DVec3::X,
            length: 0.32,
            e1: DVec3::Y,
            e2: DVec3::Z,
            radius: guard,
        },
        Tube {
            origin: DVec3::new(0.0, 0.0, 0.0),
            axis: DVec3::NEG_Y,
            length: 0.26,
            e1: DVec3::X,
            e2: DVec3::Z,
            radius: grip,
        },
    ];
    // (sides around, ring intervals) per part: high and low.
    let high_res = [(64, 1535), (64, 383), (64, 287)];
    let low_res = [(4, 35), (4, 9), (5, 6)];
    // Atlas: side rectangles, then two fan squares per part.
    let atlas: [[[f64; 2]; 4]; 3] = [
        [[0.02, 0.02], [0.46, 0.98], [0.52, 0.70], [0.52, 0.85]],
        [[0.52, 0.02], [0.98, 0.30], [0.64, 0.70], [0.64, 0.85]],
        [[0.52, 0.34], [0.98, 0.62], [0.76, 0.70], [0.76, 0.85]],
    ];
    let mut high = Mesh {
        source: PathBuf::from("<sample sword high 282624>"),
        positions: Vec::new(),
        uvs: None,
        triangles: Vec::new(),
        uvs_missing: None,
    };
    let mut low = Mesh {
        source: PathBuf::from("<sample sword low 438>"),
        positions: Vec::new(),
        uvs: Some(Vec::new()),
        triangles: Vec::new(),
        uvs_missing: None,
    };
    for (k, part) in parts.iter().enumerate() {
        part.append(&mut high, high_res[k].0, high_res[k].1, true, None);
        part.append(&mut low, low_res[k].0, low_res[k].1, false, Some(atlas[k]));
    }
    (high, low)
}

/// A random pair built to be hard: a jittered low grid over the unit square
/// with extra low triangles that overlap it, are slivers or have zero area,
/// reach outside `[0,1]` or far beyond; and high triangles of three kinds:
/// anywhere near the square, with corners exactly on low edges (at random
/// heights), and with corners far away.
#[must_use]
pub fn adversarial_pair(seed: u64, n_high: usize) -> (Mesh, Mesh) {
    let mut rng = Rng::new(seed);
    let low = adversarial_low(&mut rng);
    let high = soup_high(&mut rng, &low, n_high);
    (high, low)
}

/// The low mesh of [`adversarial_pair`].
#[must_use]
pub fn adversarial_low(rng: &mut Rng) -> Mesh {
    let n = 1 + (rng.next_u64() % 4) as u32;
    let mut low = Mesh {
        source: PathBuf::from("adversarial low"),
        uvs: Some(Vec::new()),
        ..Mesh::default()
    };
    let (su, sv) = (rng.range(0.6, 1.3), rng.range(0.6, 1.3));
    let (ou, ov) = (rng.range(-0.2, 0.2), rng.range(-0.2, 0.2));
    for j in 0..=n {
        for i in 0..=n {
            let x = i as f64 / n as f64 + rng.range(-0.1, 0.1) / n as f64;
            let y = j as f64 / n as f64 + rng.range(-0.1, 0.1) / n as f64;
            let z = rng.range(-0.05, 0.05);
            low.positions.push([x as f32, y as f32, z as f32]);
            low.uvs
                .as_mut()
                .unwrap()
                .push([(x * su + ou) as f32, (y * sv + ov) as f32]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            low.triangles.extend([[a, b, c], [a, c, d]]);
        }
    }
    let extra = rng.next_u64() % 6;
    for _ in 0..extra {
        let base = low.positions.len() as u32;
        let kind = rng.next_u64() % 5;
        for k in 0..3 {
            let p = [
                rng.range(0.0, 1.0),
                rng.range(0.0, 1.0),
                rng.range(-0.1, 0.1),
            ];
            let uv = match kind {
                // Overlapping the grid.
                0 => [rng.range(0.0, 1.0), rng.range(0.0, 1.0)],
                // A sliver: nearly collinear UVs.
                1 => {
                    let t = rng.range(0.0, 1.0);
                    [t, 0.5 + 1e-4 * t + if k == 2 { 1e-6 } else { 0.0 }]
                }
                // Outside [0, 1].
                2 => [rng.range(-2.0, 3.0), rng.range(-2.0, 3.0)],
                // Far outside, with one corner in.
                3 if k == 0 => [0.5, 0.5],
                3 => [rng.range(-1e7, 1e7), rng.range(-1e7, 1e7)],
                // Zero area in UV.
                _ => [0.25, 0.25],
            };
            low.positions.push([p[0] as f32, p[1] as f32, p[2] as f32]);
            low.uvs.as_mut().unwrap().push([uv[0] as f32, uv[1] as f32]);
        }
        low.triangles.push([base, base + 1, base + 2]);
    }
    low
}

/// A soup of `n_high` triangles near, on the edges of, and far from `low`.
#[must_use]
pub fn soup_high(rng: &mut Rng, low: &Mesh, n_high: usize) -> Mesh {
    let mut high = Mesh {
        source: PathBuf::from("adversarial high"),
        ..Mesh::default()
    };
    for _ in 0..n_high {
        let base = high.positions.len() as u32;
        let kind = rng.next_u64() % 4;
        let (cx, cy, cz) = (
            rng.range(-0.2, 1.2),
            rng.range(-0.2, 1.2),
            rng.range(-0.3, 0.3),
        );
        for _ in 0..3 {
            let p = match kind {
                // On a low edge, at a random height.
                0 | 1 => {
                    let t = &low.triangles[(rng.next_u64() % low.triangles.len() as u64) as usize];
                    let e = (rng.next_u64() % 3) as usize;
                    let (a, b) = (
                        low.positions[t[e] as usize],
                        low.positions[t[(e + 1) % 3] as usize],
                    );
                    let s = if kind == 0 {
                        rng.range(0.0, 1.0)
                    } else {
                        (rng.next_u64() % 3) as f64 / 2.0
                    };
                    let h = rng.range(-0.2, 0.2);
                    [0, 1, 2].map(|k| {
                        a[k] as f64 + s * (b[k] as f64 - a[k] as f64) + if k == 2 { h } else { 0.0 }
                    })
                }
                // Far away.
                2 if rng.next_u64() % 2 == 0 => {
                    let r = 10f64.powf(rng.range(2.0, 9.0));
                    [rng.range(-r, r), rng.range(-r, r), rng.range(-0.3, 0.3)]
                }
                _ => [
                    cx + rng.range(-0.2, 0.2),
                    cy + rng.range(-0.2, 0.2),
                    cz + rng.range(-0.1, 0.1),
                ],
            };
            high.positions.push(p.map(|v| v as f32));
        }
        high.triangles.push([base, base + 1, base + 2]);
    }
    high
}

/// The low mesh of [`adversarial_pair`] under a jittered heightfield of
/// `2 n^2` triangles: a surface without self-intersections, whose
/// triangles meet only at shared edges (what the portable bounds assume).
#[must_use]
pub fn heightfield_pair(seed: u64, n: u32) -> (Mesh, Mesh) {
    let mut rng = Rng::new(seed);
    let low = adversarial_low(&mut rng);
    let offset = rng.range(-0.1, 0.1);
    let high = heightfield(&mut rng, n, offset);
    (high, low)
}
