//! The readers: OBJ, glTF (.glb and .gltf), PLY (ASCII and binary) give the
//! same mesh for the same content; bad input gets an error that names the
//! file and the element at fault.

mod common;

use std::path::Path;

use common::*;
use dispbake::{Error, Mesh, Pair};

const QUAD_OBJ: &str = "\
# a quad in two triangles
v 0 0 0
v 1 0 0
v 1 1 0.5
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 2/2 3/3 4/4
";

fn obj(text: &str) -> Result<Mesh, Error> {
    Mesh::from_bytes(Path::new("test.obj"), "obj", text.as_bytes())
}

fn message(r: Result<Mesh, Error>) -> String {
    match r {
        Ok(m) => panic!("expected an error, got {} triangles", m.triangles.len()),
        Err(e) => e.to_string(),
    }
}

fn quad() -> Mesh {
    obj(QUAD_OBJ).unwrap()
}

/// A binary glTF of `mesh` under a node with `translation`.
fn glb(mesh: &Mesh, translation: [f32; 3]) -> Vec<u8> {
    let uvs = mesh.uvs.as_ref().unwrap();
    let mut bin = Vec::new();
    for p in &mesh.positions {
        p.iter().for_each(|c| bin.extend(c.to_le_bytes()));
    }
    let pos_len = bin.len();
    for t in uvs {
        // glTF's v points down.
        bin.extend(t[0].to_le_bytes());
        bin.extend((1.0 - t[1]).to_le_bytes());
    }
    let uv_len = bin.len() - pos_len;
    for t in &mesh.triangles {
        t.iter().for_each(|i| bin.extend(i.to_le_bytes()));
    }
    let idx_len = bin.len() - pos_len - uv_len;
    let (lo, hi) = mesh.bounds();
    let n = mesh.positions.len();
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"mesh":0,"translation":[{},{},{}]}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"TEXCOORD_0":1}},"indices":2}}]}}],
"buffers":[{{"byteLength":{}}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{uv_len}}},{{"buffer":0,"byteOffset":{},"byteLength":{idx_len}}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}},
{{"bufferView":1,"componentType":5126,"count":{n},"type":"VEC2"}},
{{"bufferView":2,"componentType":5125,"count":{},"type":"SCALAR"}}]}}"#,
        translation[0],
        translation[1],
        translation[2],
        bin.len(),
        pos_len + uv_len,
        lo[0],
        lo[1],
        lo[2],
        hi[0],
        hi[1],
        hi[2],
        mesh.triangles.len() * 3
    );
    pack_glb(&json, bin)
}

/// A binary glTF of a JSON chunk and a binary chunk, each padded to four
/// bytes.
fn pack_glb(json: &str, mut bin: Vec<u8>) -> Vec<u8> {
    let mut json = json.as_bytes().to_vec();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let mut out = Vec::new();
    out.extend(0x4654_6c67u32.to_le_bytes());
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + 8 + json.len() + 8 + bin.len()) as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(0x4e4f_534au32.to_le_bytes());
    out.extend(&json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(0x004e_4942u32.to_le_bytes());
    out.extend(&bin);
    out
}

/// [`quad`] as gltfpack stores a mesh (KHR_mesh_quantization): positions
/// as unnormalized 16-bit integers of twice their value under a node that
/// scales by 1/2, UVs as unnormalized bytes (glTF's `v` down) that the
/// material's `textures` place: each a slot (`normalTexture`) and the JSON
/// of its KHR_texture_transform, or "" for none.
fn quantized_quad(textures: &[(&str, &str)]) -> Vec<u8> {
    let m = quad();
    let mut bin = Vec::new();
    for p in &m.positions {
        // Attributes are aligned to four bytes: six bytes and two of padding.
        p.iter()
            .for_each(|c| bin.extend(((c * 2.0) as u16).to_le_bytes()));
        bin.extend([0, 0]);
    }
    for t in m.uvs.as_ref().unwrap() {
        bin.extend([t[0] as u8, (1.0 - t[1]) as u8, 0, 0]);
    }
    for t in &m.triangles {
        t.iter().for_each(|&i| bin.extend((i as u16).to_le_bytes()));
    }
    // Each texture in its place: the base colour and metallic-roughness
    // within pbrMetallicRoughness, the others on the material.
    let entry = |(slot, t): &(&str, &str)| match t.is_empty() {
        true => format!(r#""{slot}":{{"index":0}}"#),
        false => format!(r#""{slot}":{{"index":0,"extensions":{{"KHR_texture_transform":{t}}}}}"#),
    };
    let in_pbr = |(slot, _): &&(&str, &str)| [BASE, ROUGH].contains(slot);
    let pbr: Vec<String> = textures.iter().filter(in_pbr).map(entry).collect();
    let own: Vec<String> = textures.iter().filter(|t| !in_pbr(t)).map(entry).collect();
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"extensionsUsed":["KHR_mesh_quantization","KHR_texture_transform"],
"extensionsRequired":["KHR_mesh_quantization"],"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"mesh":0,"scale":[0.5,0.5,0.5]}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"TEXCOORD_0":1}},"indices":2,"material":0}}]}}],
"materials":[{{"pbrMetallicRoughness":{{{}}}{}}}],
"textures":[{{"source":0}}],"images":[{{"uri":"unread.png"}}],
"buffers":[{{"byteLength":{}}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":32,"byteStride":8}},{{"buffer":0,"byteOffset":32,"byteLength":16,"byteStride":4}},{{"buffer":0,"byteOffset":48,"byteLength":12}}],
"accessors":[{{"bufferView":0,"componentType":5123,"count":4,"type":"VEC3","min":[0,0,0],"max":[2,2,1]}},
{{"bufferView":1,"componentType":5121,"count":4,"type":"VEC2"}},
{{"bufferView":2,"componentType":5123,"count":6,"type":"SCALAR"}}]}}"#,
        pbr.join(","),
        own.iter().map(|t| format!(",{t}")).collect::<String>(),
        bin.len()
    );
    pack_glb(&json, bin)
}

/// A binary glTF with its JSON chunk rewritten by `edit`.
fn glb_json(glb: &[u8], edit: impl Fn(&str) -> String) -> Vec<u8> {
    let word = |at: usize| u32::from_le_bytes(glb[at..at + 4].try_into().unwrap()) as usize;
    let json_len = word(12);
    let json = std::str::from_utf8(&glb[20..20 + json_len]).unwrap();
    let mut json = edit(json).into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let bin = &glb[20 + json_len..];
    let mut out = Vec::new();
    out.extend(&glb[..8]);
    out.extend(((12 + 8 + json.len() + bin.len()) as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(0x4e4f_534au32.to_le_bytes());
    out.extend(&json);
    out.extend(bin);
    out
}

fn ply_ascii(mesh: &Mesh) -> String {
    let uvs = mesh.uvs.as_ref().unwrap();
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment test\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty float s\nproperty float t\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for (p, t) in mesh.positions.iter().zip(uvs) {
        s += &format!("{} {} {} 7 {} {}\n", p[0], p[1], p[2], t[0], t[1]);
    }
    for t in &mesh.triangles {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    s
}

fn ply_binary(mesh: &Mesh, big: bool) -> Vec<u8> {
    let uvs = mesh.uvs.as_ref().unwrap();
    let order = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut out = format!(
        "ply\nformat {order} 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty float u\nproperty float v\nelement face {}\nproperty list uchar uint vertex_index\nelement extra 1\nproperty short q\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )
    .into_bytes();
    let f64b = |v: f64| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let f32b = |v: f32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let u32b = |v: u32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    for (p, t) in mesh.positions.iter().zip(uvs) {
        p.iter().for_each(|&c| out.extend(f64b(c as f64)));
        t.iter().for_each(|&c| out.extend(f32b(c)));
    }
    for t in &mesh.triangles {
        out.push(3);
        t.iter().for_each(|&i| out.extend(u32b(i)));
    }
    out.extend([0, 1]);
    out
}

fn same(a: &Mesh, b: &Mesh, offset: [f32; 3]) {
    assert_eq!(a.triangles, b.triangles);
    assert_eq!(a.positions.len(), b.positions.len());
    for (p, q) in a.positions.iter().zip(&b.positions) {
        for k in 0..3 {
            assert!((p[k] + offset[k] - q[k]).abs() < 1e-6, "{p:?} vs {q:?}");
        }
    }
    assert_eq!(a.uvs, b.uvs);
}

#[test]
fn obj_is_triangulated_with_uvs() {
    let m = quad();
    assert_eq!(m.triangles.len(), 2);
    assert_eq!(m.uvs.as_ref().unwrap().len(), m.positions.len());
}

#[test]
fn glb_gives_the_same_mesh_placed_by_its_node() {
    let m = quad();
    let bytes = glb(&m, [0.0; 3]);
    same(
        &m,
        &Mesh::from_bytes(Path::new("t.glb"), "glb", &bytes).unwrap(),
        [0.0; 3],
    );
    let moved = glb(&m, [1.0, 2.0, 3.0]);
    same(
        &m,
        &Mesh::from_bytes(Path::new("t.glb"), "glb", &moved).unwrap(),
        [1.0, 2.0, 3.0],
    );
    // From disk, by extension.
    let dir = temp_dir("glb");
    std::fs::write(dir.join("q.glb"), &bytes).unwrap();
    same(&m, &Mesh::load(&dir.join("q.glb")).unwrap(), [0.0; 3]);
}

const BASE: &str = "baseColorTexture";
const ROUGH: &str = "metallicRoughnessTexture";

#[test]
fn quantized_gltf_reads_as_its_float_twin_placed_by_its_texture_transform() {
    let read = |bytes: &[u8]| Mesh::from_bytes(Path::new("q.glb"), "glb", bytes);
    // Offset and scale, the same on both textures: every UV at 1/4 + 1/2
    // of the quad's.
    let t = r#"{"offset":[0.25,0.25],"scale":[0.5,0.5]}"#;
    let mut twin = quad();
    for uv in twin.uvs.as_mut().unwrap() {
        *uv = uv.map(|c| 0.25 + 0.5 * c);
    }
    same(
        &twin,
        &read(&quantized_quad(&[(BASE, t), (ROUGH, t)])).unwrap(),
        [0.0; 3],
    );
    // Without a transform, the integers as they are.
    same(
        &quad(),
        &read(&quantized_quad(&[(BASE, "")])).unwrap(),
        [0.0; 3],
    );
    // A rotation turns counter-clockwise: (1, 0) to (0, 1) in glTF's UVs,
    // so the quad's (1, 1) (glTF (1, 0)) lands at ours (0, 0).
    let turned = read(&quantized_quad(&[(
        BASE,
        r#"{"rotation":1.5707963267948966}"#,
    )]))
    .unwrap();
    let uv = turned.uvs.unwrap()[2];
    assert!(uv[0].abs() < 1e-6 && uv[1].abs() < 1e-6, "{uv:?}");
    // Float UVs are taken as stored, as bakers take them: a texture
    // transform on them tiles or moves the textures, not the layout.
    let float = glb_json(&glb(&quad(), [0.0; 3]), |json| {
        json.replacen(r#""indices":2"#, r#""indices":2,"material":0"#, 1)
            .replacen(
                r#""scene":0,"#,
                &format!(
                    r#""scene":0,"materials":[{{"pbrMetallicRoughness":{{"baseColorTexture":{{"index":0,"extensions":{{"KHR_texture_transform":{t}}}}}}}}}],"textures":[{{"source":0}}],"images":[{{"uri":"unread.png"}}],"#
                ),
                1,
            )
    });
    same(&quad(), &read(&float).unwrap(), [0.0; 3]);
    // Normalized signed positions are fractions of 32767.
    let normalized = glb_json(&quantized_quad(&[(BASE, "")]), |json| {
        json.replacen(
            r#""componentType":5123,"count":4,"type":"VEC3""#,
            r#""componentType":5122,"normalized":true,"count":4,"type":"VEC3""#,
            1,
        )
    });
    let mesh = read(&normalized).unwrap();
    for (p, q) in quad().positions.iter().zip(&mesh.positions) {
        for k in 0..3 {
            assert!((p[k] / 32767.0 - q[k]).abs() < 1e-9, "{p:?} vs {q:?}");
        }
    }
    // An extension required and not read is named as such.
    let compressed = glb_json(&quantized_quad(&[(BASE, "")]), |json| {
        json.replacen(
            r#""extensionsRequired":["KHR_mesh_quantization"]"#,
            r#""extensionsRequired":["KHR_mesh_quantization","EXT_meshopt_compression"]"#,
            1,
        )
    });
    let e = message(read(&compressed));
    assert!(
        e.contains("requires the glTF extension EXT_meshopt_compression"),
        "{e}"
    );
    // A normal map's transform places them as a base colour's does; an
    // occlusion map without one disagrees.
    let normal = read(&quantized_quad(&[("normalTexture", t)])).unwrap();
    same(&twin, &normal, [0.0; 3]);
    let e = message(read(&quantized_quad(&[
        ("normalTexture", t),
        ("occlusionTexture", ""),
    ])));
    assert!(e.contains("transform it differently"), "{e}");
    // The transform may be required; a malformed one is named.
    let required = glb_json(&quantized_quad(&[(BASE, t)]), |json| {
        json.replacen(
            r#""extensionsRequired":["KHR_mesh_quantization"]"#,
            r#""extensionsRequired":["KHR_mesh_quantization","KHR_texture_transform"]"#,
            1,
        )
    });
    same(&twin, &read(&required).unwrap(), [0.0; 3]);
    let e = message(read(&quantized_quad(&[(BASE, r#"{"scale":"big"}"#)])));
    assert!(
        e.contains("KHR_texture_transform") && e.contains("material 0"),
        "{e}"
    );
    // Textures that place the UVs differently leave no one answer.
    let e = message(read(&quantized_quad(&[(BASE, t), (ROUGH, "")])));
    assert!(e.contains("transform it differently"), "{e}");
}

#[test]
fn ply_ascii_and_binary_give_the_same_mesh() {
    let m = quad();
    let p = Path::new("t.ply");
    same(
        &m,
        &Mesh::from_bytes(p, "ply", ply_ascii(&m).as_bytes()).unwrap(),
        [0.0; 3],
    );
    same(
        &m,
        &Mesh::from_bytes(p, "ply", &ply_binary(&m, false)).unwrap(),
        [0.0; 3],
    );
    same(
        &m,
        &Mesh::from_bytes(p, "ply", &ply_binary(&m, true)).unwrap(),
        [0.0; 3],
    );
}

#[test]
fn ply_uvs_per_face_corner_give_the_same_low_triangles() {
    // As MeshLab writes a mesh with per-wedge texture coordinates: a
    // `texcoord` list on each face, two values a corner.
    let m = quad();
    let uvs = m.uvs.as_ref().unwrap();
    let header = |format: &str, faces: usize| {
        format!(
            "ply\nformat {format} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {faces}\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\nproperty int flags\nend_header\n",
            m.positions.len()
        )
    };
    // The quad as one face of four corners.
    let mut ascii = header("ascii", 1);
    for p in &m.positions {
        ascii += &format!("{} {} {}\n", p[0], p[1], p[2]);
    }
    ascii += "4 0 1 2 3 8";
    for t in uvs {
        ascii += &format!(" {} {}", t[0], t[1]);
    }
    ascii += " 0\n";
    let read = Mesh::from_bytes(Path::new("t.ply"), "ply", ascii.as_bytes()).unwrap();
    assert_eq!(read.low_triangles().unwrap(), m.low_triangles().unwrap());
    // Binary, as its two triangles.
    let mut bin = header("binary_little_endian", m.triangles.len()).into_bytes();
    for p in &m.positions {
        p.iter().for_each(|c| bin.extend(c.to_le_bytes()));
    }
    for t in &m.triangles {
        bin.push(3);
        t.iter().for_each(|&i| bin.extend((i as i32).to_le_bytes()));
        bin.push(6);
        for &i in t {
            uvs[i as usize]
                .iter()
                .for_each(|c| bin.extend(c.to_le_bytes()));
        }
        bin.extend(7i32.to_le_bytes());
    }
    let read = Mesh::from_bytes(Path::new("t.ply"), "ply", &bin).unwrap();
    assert_eq!(read.low_triangles().unwrap(), m.low_triangles().unwrap());
    // A list of the wrong length, and a NaN, name the face.
    let short = ascii.replace("4 0 1 2 3 8", "4 0 1 2 3 6");
    let e = message(Mesh::from_bytes(
        Path::new("t.ply"),
        "ply",
        short.as_bytes(),
    ));
    assert!(
        e.contains("face 1") && e.contains("6 texcoord values for 4"),
        "{e}"
    );
    let nan = ascii.replacen(" 1 0 ", " nan 0 ", 1);
    assert_ne!(nan, ascii);
    let e = message(Mesh::from_bytes(Path::new("t.ply"), "ply", nan.as_bytes()));
    assert!(
        e.contains("face 1") && e.contains("non-finite texcoord"),
        "{e}"
    );
}

#[test]
fn missing_uvs_are_an_error_that_says_so() {
    let no_uv = obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert!(no_uv.uvs.is_none());
    let e = Pair::new(&quad(), &no_uv).unwrap_err().to_string();
    assert!(e.contains("test.obj") && e.contains("no UVs"), "{e}");
    // The high mesh needs none.
    Pair::new(&no_uv, &quad()).unwrap();
}

#[test]
fn a_low_mesh_with_uvs_on_some_faces_says_where_they_are_missing() {
    let gap = QUAD_OBJ.replace("f 1/1 2/2 3/3 4/4\n", "f 1/1 2/2 3/3\nf 1 3 4\n");
    let low = obj(&gap).unwrap();
    assert!(low.uvs.is_none());
    let e = Pair::new(&quad(), &low).unwrap_err().to_string();
    assert!(
        e.contains("test.obj") && e.contains("line 11") && e.contains("1 of 2 faces"),
        "{e}"
    );
    // The careful path (a continued line) names the file's line too.
    let continued = gap.replace("f 1/1 2/2 3/3\n", "f 1/1 2/2 \\\n 3/3\n");
    let e = Pair::new(&quad(), &obj(&continued).unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 12") && e.contains("1 of 2 faces"), "{e}");
    // glTF: a primitive without TEXCOORD_0 beside one with them.
    let two = r#"{"attributes":{"POSITION":0,"TEXCOORD_0":1},"indices":2},{"attributes":{"POSITION":0},"indices":2}"#;
    let bytes = glb_json(&glb(&quad(), [0.0; 3]), |json| {
        json.replace(
            r#"{"attributes":{"POSITION":0,"TEXCOORD_0":1},"indices":2}"#,
            two,
        )
    });
    let low = Mesh::from_bytes(Path::new("t.glb"), "glb", &bytes).unwrap();
    let e = Pair::new(&quad(), &low).unwrap_err().to_string();
    assert!(e.contains("mesh 0 primitive 1 has no TEXCOORD_0"), "{e}");
    // Without any UVs the message has no place to name; a high mesh
    // needs none.
    let none = obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = Pair::new(&quad(), &none).unwrap_err().to_string();
    assert!(e.contains("no UVs") && !e.contains("line"), "{e}");
    Pair::new(&low, &quad()).unwrap();
}

#[test]
fn vertex_colours_are_read_past_on_every_vertex_or_some() {
    let colour = |text: &str, lines: usize| {
        let mut seen = 0;
        let mut out = String::new();
        for line in text.lines() {
            out += line;
            if line.starts_with("v ") && seen < lines {
                out += " 0.5 0.25 1";
                seen += 1;
            }
            out += "\n";
        }
        out
    };
    for lines in [1, 4] {
        same(&obj(&colour(QUAD_OBJ, lines)).unwrap(), &quad(), [0.0; 3]);
        // The careful path (a continued line), where tobj alone refuses
        // colours on some vertices.
        let continued = colour(QUAD_OBJ, lines).replace("f 1/1 2/2 ", "f 1/1 2/2 \\\n");
        same(&obj(&continued).unwrap(), &quad(), [0.0; 3]);
    }
    let e = message(obj(&QUAD_OBJ.replace("v 1 0 0\n", "v 1 0 0 1 2\n")));
    assert!(
        e.contains("line 3") && e.contains("malformed vertex position"),
        "{e}"
    );
    let e = message(obj(&QUAD_OBJ.replace("v 1 0 0\n", "v 1 0 0 0\n")));
    assert!(e.contains("line 3") && e.contains("w = 0"), "{e}");
}

#[test]
fn non_finite_numbers_name_the_line_or_vertex() {
    let e = message(obj("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"));
    assert!(
        e.contains("test.obj") && e.contains("line 2") && e.contains("non-finite"),
        "{e}"
    );
    let e = message(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 inf\nf 1 2 3\n"));
    assert!(
        e.contains("line 4") && e.contains("non-finite texture coordinate"),
        "{e}"
    );
    let m = quad();
    let text = ply_ascii(&m).replace("1 1 0.5 7", "1 inf 0.5 7");
    let e = message(Mesh::from_bytes(Path::new("t.ply"), "ply", text.as_bytes()));
    assert!(
        e.contains("t.ply") && e.contains("vertex 3") && e.contains("non-finite"),
        "{e}"
    );
    let mut bad = m.clone();
    bad.positions[1][2] = f32::NAN;
    let e = message(Mesh::from_bytes(
        Path::new("t.glb"),
        "glb",
        &glb(&bad, [0.0; 3]),
    ));
    assert!(e.contains("t.glb"), "{e}");
}

#[test]
fn empty_meshes_are_refused() {
    let e = message(obj("# nothing here\n"));
    assert!(e.contains("test.obj") && e.contains("no triangles"), "{e}");
    let e = message(obj("v 0 0 0\nv 1 0 0\n"));
    assert!(e.contains("no triangles"), "{e}");
    let e = message(Mesh::from_bytes(Path::new("t.ply"), "ply", b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n"));
    assert!(e.contains("no triangles"), "{e}");
}

#[test]
fn only_degenerate_high_triangles_are_refused() {
    let flat = obj("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n").unwrap();
    let e = Pair::new(&flat, &quad()).unwrap_err().to_string();
    assert!(
        e.contains("all 2 triangles") && e.contains("zero area"),
        "{e}"
    );
    // Some degenerate among good ones: skipped and counted.
    let mixed = obj("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n").unwrap();
    let pair = Pair::new(&mixed, &quad()).unwrap();
    assert_eq!((pair.high.skipped_degenerate, pair.high.tris.len()), (1, 1));
    assert_eq!(pair.high.ids, vec![1]);
}

#[test]
fn truncated_files_are_errors() {
    let e = message(obj(&QUAD_OBJ.replace("f 1/1 2/2 3/3 4/4\n", "f 1/1 2/2")));
    assert!(
        e.contains("line 10") && e.contains("fewer than three"),
        "{e}"
    );
    let e = message(obj("v 0 0 0\nv 1 0\n"));
    assert!(
        e.contains("line 2") && e.contains("incomplete vertex position"),
        "{e}"
    );
    let m = quad();
    let bin = ply_binary(&m, false);
    for cut in [bin.len() - 3, bin.len() - 20, 200] {
        let e = message(Mesh::from_bytes(Path::new("t.ply"), "ply", &bin[..cut]));
        assert!(
            e.contains("t.ply") && e.contains("truncated"),
            "cut at {cut}: {e}"
        );
    }
    let text = ply_ascii(&m);
    let e = message(Mesh::from_bytes(
        Path::new("t.ply"),
        "ply",
        &text.as_bytes()[..text.len() - 4],
    ));
    assert!(e.contains("face 2 of 2") && e.contains("truncated"), "{e}");
    let g = glb(&m, [0.0; 3]);
    for cut in [g.len() - 8, 30, 5] {
        let e = message(Mesh::from_bytes(Path::new("t.glb"), "glb", &g[..cut]));
        assert!(e.contains("t.glb"), "cut at {cut}: {e}");
    }
}

#[test]
fn bad_indices_name_the_line_or_face() {
    let e = message(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"));
    assert!(e.contains("line 4") && e.contains("vertex 9"), "{e}");
    let e = message(obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n"));
    assert!(
        e.contains("line 5") && e.contains("texture coordinate 2"),
        "{e}"
    );
    let text = ply_ascii(&quad()).replace("3 0 2 3", "3 0 2 17");
    let e = message(Mesh::from_bytes(Path::new("t.ply"), "ply", text.as_bytes()));
    assert!(e.contains("face 2") && e.contains("17"), "{e}");
}

#[test]
fn wrong_format_and_missing_files_say_what() {
    let dir = temp_dir("formats");
    let e = Mesh::load(&dir.join("mesh.stl")).unwrap_err().to_string();
    assert!(
        e.contains("mesh.stl") && e.contains("unknown mesh format"),
        "{e}"
    );
    let e = Mesh::load(&dir.join("absent.obj")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("absent.obj"),
        "{e}"
    );
    std::fs::write(dir.join("png.ply"), b"\x89PNG\r\n\x1a\n").unwrap();
    let e = Mesh::load(&dir.join("png.ply")).unwrap_err().to_string();
    assert!(e.contains("not a PLY file"), "{e}");
    std::fs::write(dir.join("bin.obj"), [0xffu8, 0xfe, 0, 1]).unwrap();
    let e = Mesh::load(&dir.join("bin.obj")).unwrap_err().to_string();
    assert!(e.contains("not UTF-8"), "{e}");
}

#[test]
fn the_generated_sword_has_the_papers_counts_and_faces_outwards() {
    let (high, low) = dispbake::samples::sword_pair();
    assert_eq!(high.triangles.len(), 282624);
    assert_eq!(low.triangles.len(), 438);
    high.validate().unwrap();
    low.validate().unwrap();
    // Outward: every non-degenerate triangle's normal points away from its
    // part's axis (the three parts' axes pass through x = z = 0 or y = 0.02,
    // z = 0).
    for m in [&high, &low] {
        let mut inward = 0;
        for t in 0..m.triangles.len() {
            let c = m.corners(t);
            let n = dispbake::area_vector(&c);
            if n.length() == 0.0 {
                continue;
            }
            let centre = c
                .iter()
                .map(|p| glam::Vec3::from(*p).as_dvec3())
                .sum::<glam::DVec3>()
                / 3.0;
            // The guard spans x in [-0.16, 0.16] around y = 0.02.
            let in_guard = centre.y.abs() < 0.06 && centre.x.abs() > 0.03;
            let axis_point = if in_guard {
                glam::DVec3::new(centre.x, 0.02, 0.0)
            } else {
                glam::DVec3::new(0.0, centre.y, 0.0)
            };
            if n.dot(centre - axis_point) < 0.0 {
                inward += 1;
            }
        }
        assert!(
            inward * 100 < m.triangles.len(),
            "{}: {inward} inward",
            m.source.display()
        );
    }
}

#[test]
fn obj_texture_coordinates_may_have_one_or_three_components() {
    // The OBJ specification: `vt u [v] [w]`, v and w default to 0.
    let dir = std::env::temp_dir().join(format!("dispbake-vt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25\nvt 0.5 0.5 0\nvt 1 1\nf 1/1 2/2 3/3\n";
    std::fs::write(dir.join("vt.obj"), text).unwrap();
    let m = Mesh::load(&dir.join("vt.obj")).unwrap();
    assert_eq!(m.uvs.unwrap(), vec![[0.25, 0.0], [0.5, 0.5], [1.0, 1.0]]);
}

#[test]
fn gltf_strips_and_fans_read_as_the_specification_says() {
    // glTF 2.0, 3.7.2.1: a strip's triangle k is (k, k+1, k+2), its odd
    // ones wound the other way; a fan's is (k, k+1, 0).
    let m = quad();
    let as_mode = |mode: u32| {
        // The GLB's JSON chunk with the primitive's mode set, re-padded and
        // with the lengths it changes rewritten.
        let bytes = glb(&m, [0.0; 3]);
        let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let json = String::from_utf8(bytes[20..20 + len].to_vec()).unwrap();
        let mut json = json.replacen(
            "\"indices\":2",
            &format!("\"indices\":2,\"mode\":{mode}"),
            1,
        );
        while json.len() % 4 != 0 {
            json.push(' ');
        }
        let mut out = bytes[..12].to_vec();
        out.extend((json.len() as u32).to_le_bytes());
        out.extend(&bytes[16..20]);
        out.extend(json.as_bytes());
        out.extend(&bytes[20 + len..]);
        let total = out.len() as u32;
        out[8..12].copy_from_slice(&total.to_le_bytes());
        Mesh::from_bytes(Path::new("t.glb"), "glb", &out)
    };
    let flat: Vec<u32> = m.triangles.iter().flatten().copied().collect();
    assert_eq!(flat, [0, 1, 2, 0, 2, 3]);
    let strip = as_mode(5).unwrap();
    assert_eq!(
        strip.triangles,
        [[0, 1, 2], [2, 1, 0], [2, 0, 2], [2, 0, 3]]
    );
    let fan = as_mode(6).unwrap();
    assert_eq!(fan.triangles, [[1, 2, 0], [2, 0, 0], [0, 2, 0], [2, 3, 0]]);
    // Lines are no surface: skipped, and a mesh of lines alone has nothing.
    let e = message(as_mode(1));
    assert!(e.contains("no triangles"), "{e}");
}

/// The meshes of a pair are read side by side; where both fail, the high
/// mesh's error is the one given, as when they were read in turn.
#[test]
fn a_pair_that_fails_twice_names_the_high_mesh() {
    let dir = std::env::temp_dir().join(format!("dispbake-pair-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (high, low) = (dir.join("high.obj"), dir.join("low.obj"));
    std::fs::write(&high, "v 0 0 0\nf 1 2 3\n").unwrap();
    std::fs::write(&low, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    for _ in 0..20 {
        let e = Pair::load(&high, &dir.join("missing.obj"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("high.obj"), "{e}");
        let e = Pair::load(&dir.join("missing.obj"), &low)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.obj"), "{e}");
    }
    // The low mesh's own error where the high mesh reads.
    let e = Pair::load(Path::new("tests/data/stanford-bunny.obj"), &low).unwrap_err();
    assert!(e.to_string().contains("no UVs"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
