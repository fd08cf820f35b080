//! Mesh input: OBJ, glTF 2.0 and PLY readers, the validation they share, and
//! the validated [`Pair`] that the rest of the pipeline consumes.
//!
//! Every reader produces a [`Mesh`] (positions, optional per-vertex UVs,
//! triangles). [`Mesh::validate`] then rejects non-finite numbers, indices out
//! of range and empty meshes with an error naming the file and the element;
//! [`Pair::new`] drops zero-area triangles and counts them (SPEC 1).

mod gltf;
mod obj;
mod obj_plain;
mod ply;

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A triangle mesh as read from a file: positions, optional UVs aligned with
/// the positions, and triangles as vertex indices.
///
/// UVs follow the OBJ convention (`v` up, image row 0 at `v = 1`); readers
/// of formats with `v` down (glTF) convert on import.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Where the mesh came from, for error messages.
    pub source: PathBuf,
    /// Vertex positions in world units.
    pub positions: Vec<[f32; 3]>,
    /// One UV per vertex, if the file has them.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Where `uvs` is `None`: the first face or part without them, where
    /// the reader can name one (`line 9: ...` of an OBJ with `vt` lines,
    /// `mesh 0 primitive 1 ...`), so that the error for a low mesh can say
    /// where.
    pub uvs_missing: Option<String>,
}

/// The largest file the readers accept (4 GiB): a bound on memory for
/// hostile inputs, far above any real scan.
pub const MAX_FILE_BYTES: u64 = 4 << 30;

impl Mesh {
    /// Reads a mesh, choosing the reader by the file's extension (`.obj`,
    /// `.gltf`, `.glb`, `.ply`), and validates it.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read, [`Error::Unsupported`] for
    /// an unknown extension, [`Error::InvalidInput`] for malformed content.
    pub fn load(path: &Path) -> Result<Mesh> {
        if path.is_dir() {
            return Err(Error::invalid(
                path,
                "is a folder, not a mesh file (.obj, .gltf, .glb or .ply)",
            ));
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        let reader = match ext.as_str() {
            "obj" => obj::parse,
            "gltf" | "glb" => gltf::parse,
            "ply" => ply::parse,
            _ => {
                return Err(Error::Unsupported {
                    path: path.into(),
                    message: format!(
                        "unknown mesh format '.{ext}' (expected .obj, .gltf, .glb or .ply)"
                    ),
                })
            }
        };
        let bytes = read_bounded(path)?;
        let mesh = reader(path, &bytes)?;
        mesh.validate()?;
        Ok(mesh)
    }

    /// Parses a mesh from bytes already in memory, `format` being one of
    /// `obj`, `gltf`, `glb`, `ply`; `name` is used in error messages. A
    /// `.gltf` with external buffers cannot be read this way.
    ///
    /// # Errors
    /// As [`Mesh::load`].
    pub fn from_bytes(name: &Path, format: &str, bytes: &[u8]) -> Result<Mesh> {
        let mesh = match format {
            "obj" => obj::parse(name, bytes)?,
            "gltf" | "glb" => gltf::parse_slice(name, bytes)?,
            "ply" => ply::parse(name, bytes)?,
            _ => {
                return Err(Error::Unsupported {
                    path: name.into(),
                    message: format!("unknown mesh format '{format}'"),
                })
            }
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Checks what every format must satisfy: finite positions and UVs,
    /// indices in range, at least one triangle.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming the first vertex or face at fault.
    pub fn validate(&self) -> Result<()> {
        let path = &self.source;
        if let Some((i, p)) = self
            .positions
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            return Err(Error::invalid(
                path,
                format!(
                    "vertex {} has a non-finite position ({}, {}, {})",
                    i + 1,
                    p[0],
                    p[1],
                    p[2]
                ),
            ));
        }
        if let Some(uvs) = &self.uvs {
            if uvs.len() != self.positions.len() {
                return Err(Error::invalid(
                    path,
                    format!("{} UVs for {} vertices", uvs.len(), self.positions.len()),
                ));
            }
            if let Some((i, t)) = uvs
                .iter()
                .enumerate()
                .find(|(_, t)| !t.iter().all(|c| c.is_finite()))
            {
                return Err(Error::invalid(
                    path,
                    format!("vertex {} has a non-finite UV ({}, {})", i + 1, t[0], t[1]),
                ));
            }
        }
        let n = self.positions.len();
        if let Some((f, t)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::invalid(
                path,
                format!(
                    "face {} refers to vertex {} but the mesh has {} vertices",
                    f + 1,
                    t.iter().max().map_or(0, |&i| i as u64 + 1),
                    n
                ),
            ));
        }
        if self.triangles.is_empty() {
            return Err(Error::invalid(path, "the mesh has no triangles"));
        }
        Ok(())
    }

    /// The corners of triangle `t`.
    #[must_use]
    pub fn corners(&self, t: usize) -> [[f32; 3]; 3] {
        self.triangles[t].map(|i| self.positions[i as usize])
    }

    /// Splits every triangle in two at the midpoint of its longest edge: the
    /// paper's bunny has twice the triangles of the public scan. The surface
    /// is unchanged.
    #[must_use]
    pub fn split_in_two(&self) -> Mesh {
        let mut out = Mesh {
            source: self.source.clone(),
            positions: self.positions.clone(),
            uvs: self.uvs.clone(),
            triangles: Vec::with_capacity(self.triangles.len() * 2),
            uvs_missing: None,
        };
        for t in &self.triangles {
            let p = t.map(|i| glam::Vec3::from(self.positions[i as usize]));
            let len = [
                (p[1] - p[0]).length_squared(),
                (p[2] - p[1]).length_squared(),
                (p[0] - p[2]).length_squared(),
            ];
            let k = (0..3).fold(0, |best, k| if len[k] > len[best] { k } else { best });
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let m = out.positions.len() as u32;
            let pa = self.positions[a as usize];
            let pb = self.positions[b as usize];
            out.positions.push([0, 1, 2].map(|j| 0.5 * (pa[j] + pb[j])));
            if let Some(uvs) = &mut out.uvs {
                let (ua, ub) = (uvs[a as usize], uvs[b as usize]);
                uvs.push([0.5 * (ua[0] + ub[0]), 0.5 * (ua[1] + ub[1])]);
            }
            out.triangles.push([a, m, c]);
            out.triangles.push([m, b, c]);
        }
        out
    }

    /// The axis-aligned bounding box of the positions used by triangles.
    #[must_use]
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for t in &self.triangles {
            for &i in t {
                let p = self.positions[i as usize];
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        (lo, hi)
    }
}

fn read_bounded(path: &Path) -> Result<Vec<u8>> {
    let io = |source| Error::Io {
        path: path.into(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(Error::invalid(
            path,
            format!(
                "file is {} bytes, more than the {} accepted",
                meta.len(),
                MAX_FILE_BYTES
            ),
        ));
    }
    std::fs::read(path).map_err(io)
}

/// Twice the area vector of a triangle, in double precision. Exactly zero
/// when the triangle has zero area: differences and products of `f32`
/// values are exact in `f64`.
#[must_use]
pub fn area_vector(p: &[[f32; 3]; 3]) -> glam::DVec3 {
    let v = p.map(|q| glam::DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64));
    (v[1] - v[0]).cross(v[2] - v[0])
}

/// The high mesh, ready for baking: its non-degenerate triangles as corner
/// triples, each with its index in the input file.
#[derive(Clone, Debug)]
pub struct HighMesh {
    /// Corners of every kept triangle, in input order.
    pub tris: Vec<[[f32; 3]; 3]>,
    /// Index in the input mesh of each kept triangle (the `h` of SPEC 5).
    pub ids: Vec<u32>,
    /// Triangles in the input, kept or not.
    pub input_triangles: usize,
    /// Zero-area triangles dropped.
    pub skipped_degenerate: usize,
    /// Bounding box of the kept triangles.
    pub bounds: ([f32; 3], [f32; 3]),
}

impl HighMesh {
    /// The kept triangles as `obvhs` primitives, in the same order (what
    /// both BVH builds take: the culling tree's and the ray oracle's).
    #[must_use]
    pub fn obvhs_triangles(&self) -> Vec<obvhs::triangle::Triangle> {
        self.tris
            .iter()
            .map(|t| obvhs::triangle::Triangle {
                v0: glam::Vec3A::from(t[0]),
                v1: glam::Vec3A::from(t[1]),
                v2: glam::Vec3A::from(t[2]),
            })
            .collect()
    }

    /// Keeps the triangles of `high` with non-zero area, with their input
    /// indices.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when every triangle has zero area.
    pub fn new(high: &Mesh) -> Result<HighMesh> {
        high.validate()?;
        let mut tris = Vec::with_capacity(high.triangles.len());
        let mut ids = Vec::with_capacity(high.triangles.len());
        for t in 0..high.triangles.len() {
            let c = high.corners(t);
            if area_vector(&c) != glam::DVec3::ZERO {
                tris.push(c);
                ids.push(t as u32);
            }
        }
        if tris.is_empty() {
            return Err(Error::invalid(
                &high.source,
                format!(
                    "all {} triangles of the high mesh have zero area",
                    high.triangles.len()
                ),
            ));
        }
        let skipped = high.triangles.len() - tris.len();
        Ok(HighMesh {
            bounds: corner_bounds(&tris),
            tris,
            ids,
            input_triangles: high.triangles.len(),
            skipped_degenerate: skipped,
        })
    }

    /// The triangles `keep` (indices into `tris`, ascending) alone, with
    /// their input indices: a mesh to bake for where they reach.
    #[must_use]
    pub fn part(&self, keep: &[usize]) -> HighMesh {
        let tris: Vec<[[f32; 3]; 3]> = keep.iter().map(|&k| self.tris[k]).collect();
        HighMesh {
            bounds: corner_bounds(&tris),
            tris,
            ids: keep.iter().map(|&k| self.ids[k]).collect(),
            input_triangles: self.input_triangles,
            skipped_degenerate: self.skipped_degenerate,
        }
    }

    /// The largest magnitude of any coordinate: what the culling planes'
    /// rounding margins scale with.
    #[must_use]
    pub fn coordinate_bound(&self) -> f64 {
        let (lo, hi) = self.bounds;
        (0..3)
            .map(|k| lo[k].abs().max(hi[k].abs()) as f64)
            .fold(0.0, f64::max)
    }

    /// Length of the bounding-box diagonal.
    #[must_use]
    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bounds;
        (0..3)
            .map(|k| (hi[k] as f64 - lo[k] as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

impl Mesh {
    /// The mesh as low triangles, validated, in input order.
    ///
    /// # Errors
    /// As [`Mesh::validate`], and [`Error::InvalidInput`] when it has no UVs.
    pub fn low_triangles(&self) -> Result<Vec<LowTri>> {
        self.validate()?;
        let Some(uvs) = &self.uvs else {
            let message = match &self.uvs_missing {
                Some(at) => format!(
                    "the low mesh has no UVs (texture coordinates) on every face: {at}; the bake needs them on all"
                ),
                None => "the low mesh has no UVs (texture coordinates); the bake needs them".into(),
            };
            return Err(Error::invalid(&self.source, message));
        };
        Ok(self
            .triangles
            .iter()
            .map(|t| LowTri {
                p: t.map(|i| self.positions[i as usize]),
                uv: t.map(|i| uvs[i as usize]),
            })
            .collect())
    }
}

/// The bounding box of triangles' corners.
fn corner_bounds(tris: &[[[f32; 3]; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for c in tris.iter().flatten() {
        for k in 0..3 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    (lo, hi)
}

/// One low-poly triangle: corners and their UVs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowTri {
    /// Corner positions.
    pub p: [[f32; 3]; 3],
    /// Corner UVs.
    pub uv: [[f32; 2]; 3],
}

/// A validated pair: the high mesh to sample and the low mesh with UVs to
/// bake onto. Low triangles keep their input index (the owner of SPEC 4).
#[derive(Clone, Debug)]
pub struct Pair {
    /// The detailed mesh.
    pub high: HighMesh,
    /// Every low triangle in input order, degenerate ones included (they are
    /// skipped per bake, because screen-space degeneracy depends on the size).
    pub low: Vec<LowTri>,
    /// Where the low mesh came from.
    pub low_source: PathBuf,
}

impl Pair {
    /// Validates a pair of meshes.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the low mesh has no UVs, or when the high
    /// mesh has only zero-area triangles.
    pub fn new(high: &Mesh, low: &Mesh) -> Result<Pair> {
        high.validate()?;
        let low_tris = low.low_triangles()?;
        if high.triangles.len() >= (crate::limits::NONE - 1) as usize {
            return Err(Error::invalid(
                &high.source,
                "too many triangles for 32-bit indices",
            ));
        }
        if low.triangles.len() > crate::limits::MAX_LOW_TRIANGLES {
            return Err(Error::invalid(
                &low.source,
                format!(
                    "{} triangles, more than the {} a low mesh may have",
                    low.triangles.len(),
                    crate::limits::MAX_LOW_TRIANGLES
                ),
            ));
        }
        let high_mesh = HighMesh::new(high)?;
        Ok(Pair {
            high: high_mesh,
            low: low_tris,
            low_source: low.source.clone(),
        })
    }

    /// Reads both meshes (side by side) and validates the pair.
    ///
    /// # Errors
    /// As [`Mesh::load`] (the high mesh's error first, where both fail) and
    /// [`Pair::new`].
    pub fn load(high: &Path, low: &Path) -> Result<Pair> {
        let (high, low) = rayon::join(|| Mesh::load(high), || Mesh::load(low));
        Pair::new(&high?, &low?)
    }

    /// The pair with the low UVs of UDIM tile `tile` moved onto the map's
    /// UV square (`u - a`, `v - b` for tile `1001 + a + 10 b`), so that a
    /// bake makes that tile's map; the other tiles' triangles fall outside
    /// it (SPEC 1). The move is exact for every UV within the tile (a
    /// difference of two floats within a factor of two of each other), so
    /// tile 1002 of a mesh bakes the same bits as the same mesh one tile
    /// to the left.
    ///
    /// # Errors
    /// As [`udim_corner`].
    pub fn on_tile(mut self, tile: u32) -> Result<Pair> {
        move_to_tile(&mut self.low, tile)?;
        Ok(self)
    }

    /// The default `D` (SPEC 1): 2% of the high mesh's bounding-box diagonal.
    #[must_use]
    pub fn default_max_dist(&self) -> f64 {
        DEFAULT_MAX_DIST_FRACTION * self.high.diagonal()
    }
}

/// UDIM tiles: tile `1001 + a + 10 b` is the UV square `[a, a + 1] x
/// [b, b + 1]`, for `a` and `b` from 0 to 9.
pub const UDIM_TILES: std::ops::RangeInclusive<u32> = 1001..=1100;

/// UDIM tile `tile`'s lower corner `[a, b]` in UV.
///
/// # Errors
/// [`Error::InvalidParams`] for a number outside [`UDIM_TILES`].
pub fn udim_corner(tile: u32) -> Result<[u32; 2]> {
    if !UDIM_TILES.contains(&tile) {
        return Err(Error::InvalidParams(format!(
            "UDIM tile {tile}: tiles are numbered 1001 to 1100 (1001 + u + 10 v for the UV square from (u, v), u and v from 0 to 9)"
        )));
    }
    Ok([(tile - 1001) % 10, (tile - 1001) / 10])
}

/// The UDIM tile a map's file name gives, in the `NAME.1002.EXT` form that
/// painting and baking tools write a tile's image as (`<UDIM>` or `$udim`
/// in their export patterns): the last dot-separated part before the
/// extension, four digits within [`UDIM_TILES`]. `None` for any other
/// name (`disp_1002.exr` too: sizes such as `_1024` are written so).
#[must_use]
pub fn udim_in_name(path: &std::path::Path) -> Option<u32> {
    let stem = path.file_stem()?.to_str()?;
    let (_, last) = stem.rsplit_once('.')?;
    let tile = (last.len() == 4 && last.bytes().all(|b| b.is_ascii_digit()))
        .then(|| last.parse().ok())??;
    UDIM_TILES.contains(&tile).then_some(tile)
}

/// Moves low triangles' UVs from UDIM tile `tile` onto the map's UV square,
/// as [`Pair::on_tile`] does.
///
/// # Errors
/// As [`udim_corner`].
pub fn move_to_tile(low: &mut [LowTri], tile: u32) -> Result<()> {
    let [a, b] = udim_corner(tile)?.map(|c| c as f32);
    if [a, b] != [0.0, 0.0] {
        for t in low {
            for uv in &mut t.uv {
                *uv = [uv[0] - a, uv[1] - b];
            }
        }
    }
    Ok(())
}

/// The default `D` as a fraction of the high mesh's bounding-box diagonal.
pub const DEFAULT_MAX_DIST_FRACTION: f64 = 0.02;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tile_is_read_from_a_name_as_tools_write_it() {
        let tile = |name: &str| udim_in_name(std::path::Path::new(name));
        assert_eq!(tile("out/disp.1002.exr"), Some(1002));
        assert_eq!(tile("a.b.1100.png"), Some(1100));
        assert_eq!(tile("disp.1001.tif"), Some(1001));
        for other in [
            "disp_1002.exr",
            "disp.1000.exr",
            "disp.1101.exr",
            "disp.10020.exr",
            "disp.102.exr",
            "1002.exr",
            "disp.exr",
            "disp.1002",
            "disp.+102.exr",
        ] {
            assert_eq!(tile(other), None, "{other}");
        }
    }
}
