//! glTF 2.0 (`.gltf` with its buffers, and `.glb`) through the `gltf` crate.
//!
//! Meshes are placed by the default scene's node transforms, so that a high
//! and a low mesh exported from one scene line up. Triangles under a
//! mirroring transform are re-wound to stay counter-clockwise. glTF puts the
//! UV origin at the image's top-left; it is flipped to the OBJ convention
//! (`v` up) on import.

use std::path::Path;

use super::Mesh;
use crate::error::{Error, Result};

/// Refuses what the `gltf` crate's validation would index out of bounds
/// on (it panics, 1.4.1: a primitive's `POSITION` naming a missing
/// accessor; found by fuzzing).
fn precheck(path: &Path, bytes: &[u8]) -> Result<()> {
    // The GLB header's length (bytes 8..12) says how long the file is: a
    // shorter file was cut, which the gltf crate reports only as "could
    // not completely read the object".
    if bytes.starts_with(b"glTF") {
        let declared = bytes
            .get(8..12)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        match declared {
            Some(n) if n > bytes.len() => {
                return Err(Error::invalid(
                    path,
                    format!(
                        "the GLB header declares {n} bytes, but the file has {} (truncated file?)",
                        bytes.len()
                    ),
                ))
            }
            None => {
                return Err(Error::invalid(
                    path,
                    format!(
                        "a GLB header needs 12 bytes, the file has {} (truncated file?)",
                        bytes.len()
                    ),
                ))
            }
            _ => {}
        }
    }
    let json = if bytes.starts_with(b"glTF") {
        match gltf::Glb::from_slice(bytes) {
            Ok(glb) => glb.json.into_owned(),
            Err(e) => return Err(bad(path, e)),
        }
    } else {
        bytes.to_vec()
    };
    // Read as leniently as the gltf crate does (typed, unknown fields
    // skipped without checking their UTF-8, trailing bytes ignored: both
    // found by fuzzing); what this cannot read, it refuses by itself.
    #[derive(serde::Deserialize)]
    struct Doc {
        #[serde(default)]
        accessors: Vec<serde::de::IgnoredAny>,
        #[serde(default)]
        meshes: Vec<DocMesh>,
    }
    #[derive(serde::Deserialize)]
    struct DocMesh {
        #[serde(default)]
        primitives: Vec<DocPrimitive>,
    }
    #[derive(serde::Deserialize)]
    struct DocPrimitive {
        #[serde(default)]
        attributes: DocAttributes,
    }
    #[derive(serde::Deserialize, Default)]
    struct DocAttributes {
        #[serde(rename = "POSITION", default)]
        position: Option<serde_json::Value>,
    }
    let Some(Ok(doc)) = serde_json::Deserializer::from_slice(&json)
        .into_iter::<Doc>()
        .next()
    else {
        return Ok(());
    };
    let accessors = doc.accessors.len() as u64;
    for (m, mesh) in doc.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(a) = prim.attributes.position.as_ref().and_then(|v| v.as_u64()) {
                if a >= accessors {
                    return Err(bad(
                        path,
                        format!(
                            "mesh {m} primitive {p}: POSITION names accessor {a}, but there are {accessors}"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Extensions read here that the `gltf` crate's validation refuses when a
/// file requires them: KHR_mesh_quantization only widens the types a
/// mesh's attributes may have (see [`vectors`]); KHR_texture_transform
/// places quantized UVs (see [`uv_transform`]).
const READ_HERE: &[&str] = &["KHR_mesh_quantization", "KHR_texture_transform"];

/// The document, validated as the `gltf` crate validates it but for the
/// extensions of [`READ_HERE`], and the GLB's binary chunk.
fn open(path: &Path, bytes: &[u8]) -> Result<gltf::Gltf> {
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| bad(path, e))?;
    let mut json = document.into_json();
    json.extensions_required
        .retain(|e| !READ_HERE.contains(&e.as_str()));
    // Not malformed, as the crate's validation would call it: unread.
    let enabled = gltf::json::extensions::ENABLED_EXTENSIONS;
    if let Some(e) = json
        .extensions_required
        .iter()
        .find(|e| !enabled.contains(&e.as_str()))
    {
        return Err(Error::Unsupported {
            path: path.into(),
            message: format!(
                "the file requires the glTF extension {e}, which is not read here (of the extensions a file may require, {} are)",
                READ_HERE.join(" and ")
            ),
        });
    }
    let document = gltf::Document::from_json(json).map_err(|e| bad(path, e))?;
    Ok(gltf::Gltf { document, blob })
}

pub(super) fn parse(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    precheck(path, bytes)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let gltf = open(path, bytes)?;
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
        .map_err(|e| bad(path, e))?;
    collect(path, &gltf.document, &buffers)
}

pub(super) fn parse_slice(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    precheck(path, bytes)?;
    let gltf = open(path, bytes)?;
    let mut buffers = Vec::new();
    for b in gltf.document.buffers() {
        match b.source() {
            gltf::buffer::Source::Bin => {
                let blob = gltf.blob.clone().ok_or_else(|| {
                    Error::invalid(
                        path,
                        format!("buffer {} refers to a missing GLB chunk", b.index()),
                    )
                })?;
                buffers.push(gltf::buffer::Data(blob));
            }
            gltf::buffer::Source::Uri(_) => {
                return Err(Error::Unsupported {
                    path: path.into(),
                    message: format!("buffer {} is external; read the file from disk", b.index()),
                })
            }
        }
    }
    for (b, data) in gltf.document.buffers().zip(&buffers) {
        if data.0.len() < b.length() {
            return Err(Error::invalid(
                path,
                format!(
                    "buffer {} holds {} bytes, fewer than the {} declared",
                    b.index(),
                    data.0.len(),
                    b.length()
                ),
            ));
        }
    }
    collect(path, &gltf.document, &buffers)
}

fn bad(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::invalid(path, format!("malformed glTF: {e}"))
}

fn collect(path: &Path, doc: &gltf::Document, buffers: &[gltf::buffer::Data]) -> Result<Mesh> {
    let mut mesh = Mesh {
        source: path.into(),
        uvs: Some(Vec::new()),
        ..Mesh::default()
    };
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    let mut stack: Vec<(gltf::Node, glam::Mat4, usize)> = match &scene {
        Some(s) => s.nodes().map(|n| (n, glam::Mat4::IDENTITY, 0)).collect(),
        None => Vec::new(),
    };
    // Without a scene, take every mesh as it is.
    if scene.is_none() {
        for m in doc.meshes() {
            add_mesh(path, &mut mesh, &m, glam::Mat4::IDENTITY, buffers)?;
        }
    }
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > 64 {
            return Err(Error::invalid(
                path,
                format!("node {} is nested more than 64 deep", node.index()),
            ));
        }
        let world = parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(m) = node.mesh() {
            add_mesh(path, &mut mesh, &m, world, buffers)?;
        }
        stack.extend(node.children().map(|c| (c, world, depth + 1)));
    }
    Ok(mesh)
}

fn add_mesh(
    path: &Path,
    out: &mut Mesh,
    mesh: &gltf::Mesh,
    world: glam::Mat4,
    buffers: &[gltf::buffer::Data],
) -> Result<()> {
    let mirrored = world.determinant() < 0.0;
    for prim in mesh.primitives() {
        let at = || format!("mesh {} primitive {}", mesh.index(), prim.index());
        use gltf::mesh::Mode;
        if matches!(
            prim.mode(),
            Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
        ) {
            // Not surfaces: nothing to bake from or onto (glTF allows them
            // beside the triangles of a mesh).
            continue;
        }
        check_accessors(path, &prim, &at())?;
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| d.0.as_slice()));
        let mut positions: Vec<[f32; 3]> = prim
            .get(&gltf::mesh::Semantic::Positions)
            .and_then(|a| vectors::<3>(&a, buffers))
            .ok_or_else(|| {
                Error::invalid(
                    path,
                    format!("{}: no POSITION attribute or unreadable buffer", at()),
                )
            })?;
        for p in &mut positions {
            *p = world.transform_point3(glam::Vec3::from(*p)).to_array();
        }
        let n = positions.len();
        let base = out.positions.len();
        let uv = prim.get(&gltf::mesh::Semantic::TexCoords(0));
        match uv.as_ref().and_then(|a| vectors::<2>(a, buffers)) {
            Some(t) => {
                // Integer UVs (quantized) are placed by their material's
                // texture transform, as its textures are sampled.
                let quantized = uv.is_some_and(|a| a.data_type() != gltf::accessor::DataType::F32);
                let m = if quantized {
                    uv_transform(path, &prim, &at())?
                } else {
                    None
                };
                let place = |uv: [f32; 2]| match m {
                    Some(m) => m.transform_point2(glam::Vec2::from(uv)).to_array(),
                    None => uv,
                };
                if let Some(uvs) = &mut out.uvs {
                    uvs.extend(t.into_iter().map(place).map(|[u, v]| [u, 1.0 - v]));
                }
            }
            None => {
                out.uvs = None;
                out.uvs_missing
                    .get_or_insert_with(|| format!("{} has no TEXCOORD_0", at()));
            }
        }
        if out.uvs.as_ref().is_some_and(|u| u.len() != base + n) {
            return Err(Error::invalid(
                path,
                format!("{}: TEXCOORD_0 and POSITION differ in count", at()),
            ));
        }
        let indices: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..n as u32).collect(),
        };
        let indices = triangle_list(prim.mode(), indices);
        if indices.len() % 3 != 0 {
            return Err(Error::invalid(
                path,
                format!("{}: {} indices, not a multiple of 3", at(), indices.len()),
            ));
        }
        if let Some(&i) = indices.iter().find(|&&i| i as usize >= n) {
            return Err(Error::invalid(
                path,
                format!("{}: index {i} out of range ({n} vertices)", at()),
            ));
        }
        out.positions.extend(positions);
        let base = base as u32;
        out.triangles.extend(indices.chunks_exact(3).map(|t| {
            if mirrored {
                [base + t[0], base + t[2], base + t[1]]
            } else {
                [base + t[0], base + t[1], base + t[2]]
            }
        }));
    }
    Ok(())
}

/// An accessor's vectors of `N` as `f32`: floats as they are; integers
/// (KHR_mesh_quantization's positions and UVs, core glTF's UVs) as their
/// values, or where normalized as fractions (glTF 2.0, 3.11: `c / 255`,
/// `max(c / 127, -1)`, and so on, each a product with the reciprocal as
/// the `gltf` crate's readers make it). `None` where its buffer is
/// missing.
fn vectors<const N: usize>(
    a: &gltf::Accessor,
    buffers: &[gltf::buffer::Data],
) -> Option<Vec<[f32; N]>>
where
    [f32; N]: gltf::accessor::Item,
    [i8; N]: gltf::accessor::Item,
    [u8; N]: gltf::accessor::Item,
    [i16; N]: gltf::accessor::Item,
    [u16; N]: gltf::accessor::Item,
{
    use gltf::accessor::{DataType as T, Item, Iter};
    fn read<S: Item + Copy + Into<f32>, const N: usize>(
        a: &gltf::Accessor,
        buffers: &[gltf::buffer::Data],
        unit: Option<f32>,
    ) -> Option<Vec<[f32; N]>>
    where
        [S; N]: Item,
    {
        let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| d.0.as_slice());
        let iter = Iter::<[S; N]>::new(a.clone(), get)?;
        Some(match (unit, a.normalized()) {
            (Some(unit), true) => iter
                .map(|v| v.map(|c| (c.into() * unit.recip()).max(-1.0)))
                .collect(),
            _ => iter.map(|v| v.map(Into::into)).collect(),
        })
    }
    match a.data_type() {
        T::F32 => read::<f32, N>(a, buffers, None),
        T::I8 => read::<i8, N>(a, buffers, Some(127.0)),
        T::U8 => read::<u8, N>(a, buffers, Some(255.0)),
        T::I16 => read::<i16, N>(a, buffers, Some(32767.0)),
        T::U16 => read::<u16, N>(a, buffers, Some(65535.0)),
        // Refused by `check_accessors`.
        T::U32 => None,
    }
}

/// The KHR_texture_transform by which a primitive's material samples
/// TEXCOORD_0 (offset, rotation and scale, `T * R * S` as the extension
/// defines them), which quantized UVs need to be placed as their textures
/// are: gltfpack stores a UV's place in its range as an integer and the
/// range as this transform. `None` where no texture of the material
/// reading TEXCOORD_0 has one; an error where its textures differ.
fn uv_transform(path: &Path, prim: &gltf::Primitive, at: &str) -> Result<Option<glam::Mat3>> {
    const KEY: &str = "KHR_texture_transform";
    let material = prim.material();
    let pbr = material.pbr_metallic_roughness();
    let info = |i: gltf::texture::Info| (i.tex_coord(), i.extension_value(KEY).cloned());
    // Each texture's set and transform (its JSON): the extension on every
    // kind of texture reference, read alike.
    let textures = [
        pbr.base_color_texture().map(info),
        pbr.metallic_roughness_texture().map(info),
        material.emissive_texture().map(info),
        material
            .normal_texture()
            .map(|t| (t.tex_coord(), t.extension_value(KEY).cloned())),
        material
            .occlusion_texture()
            .map(|t| (t.tex_coord(), t.extension_value(KEY).cloned())),
    ];
    let which = || {
        material
            .index()
            .map_or("(default)".to_string(), |i| i.to_string())
    };
    let mut found: Option<Option<glam::Mat3>> = None;
    for (set, json) in textures.into_iter().flatten() {
        let t = match json.map(serde_json::from_value::<TextureTransform>) {
            Some(Ok(t)) => Some(t),
            Some(Err(e)) => {
                return Err(bad(path, format!("material {}: {KEY}: {e}", which())));
            }
            None => None,
        };
        if t.as_ref().and_then(|t| t.tex_coord).unwrap_or(set) != 0 {
            continue;
        }
        let m = t.map(|t| {
            glam::Mat3::from_scale_angle_translation(t.scale.into(), t.rotation, t.offset.into())
        });
        match found {
            Some(seen) if seen != m => {
                return Err(Error::invalid(
                    path,
                    format!(
                        "{at}: TEXCOORD_0 is quantized, and the textures of material {} transform it differently ({KEY}), so where its UVs lie is not one answer",
                        which()
                    ),
                ))
            }
            _ => found = Some(m),
        }
    }
    Ok(found.flatten())
}

/// KHR_texture_transform's properties, with the extension's defaults.
#[derive(serde::Deserialize)]
struct TextureTransform {
    #[serde(default)]
    offset: [f32; 2],
    #[serde(default)]
    rotation: f32,
    #[serde(default = "unit_scale")]
    scale: [f32; 2],
    #[serde(rename = "texCoord")]
    tex_coord: Option<u32>,
}

fn unit_scale() -> [f32; 2] {
    [1.0, 1.0]
}

/// The triangles of a primitive as a list, from the modes glTF 2.0 allows
/// (3.7.2.1): strips alternate their winding so that every triangle keeps
/// the first one's, fans turn about their first vertex.
fn triangle_list(mode: gltf::mesh::Mode, i: Vec<u32>) -> Vec<u32> {
    use gltf::mesh::Mode;
    match mode {
        Mode::TriangleStrip => (0..i.len().saturating_sub(2))
            .flat_map(|k| {
                if k % 2 == 0 {
                    [i[k], i[k + 1], i[k + 2]]
                } else {
                    [i[k + 1], i[k], i[k + 2]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..i.len().saturating_sub(1))
            .flat_map(|k| [i[k], i[k + 1], i[0]])
            .collect(),
        _ => i,
    }
}

/// Where an accessor's elements (or its sparse indices or values) are
/// strided closer than their size, which glTF forbids (3.6.2.4) and the
/// `gltf` crate's readers panic on (1.4.1; found by fuzzing): what is
/// wrong.
fn short_stride(a: &gltf::Accessor) -> Option<String> {
    let short = |view: Option<gltf::buffer::View>, size: usize, what: &str| {
        let stride = view.and_then(|v| v.stride())?;
        (stride < size).then(|| {
            format!("its {what} are {size} bytes, strided {stride} bytes apart (overlapping)")
        })
    };
    let sparse = a.sparse();
    short(a.view(), a.size(), "elements")
        .or_else(|| {
            let indices = sparse.as_ref()?.indices();
            short(
                Some(indices.view()),
                indices.index_type().size(),
                "sparse indices",
            )
        })
        .or_else(|| {
            short(
                Some(sparse.as_ref()?.values().view()),
                a.size(),
                "sparse values",
            )
        })
}

/// Refuses accessors of types the `gltf` crate's readers do not handle (they
/// panic, 1.4.1: float indices, found by fuzzing) and attributes of 32-bit
/// integers, which neither glTF nor KHR_mesh_quantization allows.
fn check_accessors(path: &Path, prim: &gltf::Primitive, at: &str) -> Result<()> {
    use gltf::accessor::{DataType as T, Dimensions as D};
    use gltf::mesh::Semantic;
    let refuse = |what: &str, a: &gltf::Accessor| {
        Err(Error::invalid(
            path,
            format!(
                "{at}: {what} accessor {} is {:?} {:?}",
                a.index(),
                a.data_type(),
                a.dimensions()
            ),
        ))
    };
    for a in [
        prim.get(&Semantic::Positions),
        prim.get(&Semantic::TexCoords(0)),
        prim.indices(),
    ]
    .into_iter()
    .flatten()
    {
        if let Some(short) = short_stride(&a) {
            return Err(Error::invalid(
                path,
                format!("{at}: accessor {}: {short}", a.index()),
            ));
        }
    }
    // Floats, or the integers of KHR_mesh_quantization.
    let read = |a: &gltf::Accessor| !matches!(a.data_type(), T::U32);
    if let Some(a) = prim.get(&Semantic::Positions) {
        if !read(&a) || a.dimensions() != D::Vec3 {
            return refuse("the POSITION", &a);
        }
    }
    if let Some(a) = prim.get(&Semantic::TexCoords(0)) {
        if !read(&a) || a.dimensions() != D::Vec2 {
            return refuse("the TEXCOORD_0", &a);
        }
    }
    if let Some(a) = prim.indices() {
        if !matches!(a.data_type(), T::U8 | T::U16 | T::U32) || a.dimensions() != D::Scalar {
            return refuse("the index", &a);
        }
    }
    Ok(())
}
