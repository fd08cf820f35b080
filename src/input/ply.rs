//! PLY, ASCII and binary (both byte orders), read by hand.
//!
//! The reader takes `x y z` (and `u v`, `s t` or `texture_u texture_v`) from
//! the `vertex` element and the first list property of the `face` element,
//! fan-triangulating polygons; every other element and property is skipped
//! by its declared type. Counts in the header are never trusted for
//! allocation: memory grows with the bytes actually present.

use std::path::Path;

use super::Mesh;
use crate::error::{Error, Result};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

#[derive(Clone, Copy, Debug)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    ty: Scalar,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

/// Reads values of one element after another, in whichever encoding.
struct Body<'a> {
    format: Format,
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl Body<'_> {
    fn next(&mut self, ty: Scalar) -> Option<f64> {
        match self.format {
            Format::Ascii => {
                let b = self.bytes;
                while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
                    if b[self.pos] == b'\n' {
                        self.line += 1;
                    }
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                let word = std::str::from_utf8(&b[start..self.pos]).ok()?;
                if word.is_empty() {
                    return None;
                }
                let v: f64 = word.parse().ok()?;
                // Integers in ASCII must be integers.
                match ty {
                    Scalar::F32 | Scalar::F64 => Some(v),
                    _ if v.fract() == 0.0 => Some(v),
                    _ => None,
                }
            }
            Format::Little | Format::Big => {
                let n = ty.size();
                let raw = self.bytes.get(self.pos..self.pos + n)?;
                self.pos += n;
                let mut a = [0u8; 8];
                a[..n].copy_from_slice(raw);
                if self.format == Format::Big {
                    a[..n].reverse();
                }
                Some(match ty {
                    Scalar::I8 => a[0] as i8 as f64,
                    Scalar::U8 => a[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(a),
                })
            }
        }
    }
}

pub(super) fn parse(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let bad = |m: String| Error::invalid(path, m);
    let (format, elements, body_start, header_lines) = parse_header(path, bytes)?;
    let mut body = Body {
        format,
        bytes: &bytes[body_start..],
        pos: 0,
        line: header_lines + 1,
    };
    let mut mesh = Mesh {
        source: path.into(),
        ..Mesh::default()
    };
    let mut uvs = Vec::new();
    let mut has_uv = false;
    let mut seen_vertex = false;
    // UVs per face corner (a face's `texcoord` list, as MeshLab writes
    // them): each corner becomes a vertex of its own.
    let mut wedges: Option<Wedges> = None;
    for el in &elements {
        // The index of each property this reader wants.
        let find = |names: &[&str]| {
            el.props
                .iter()
                .position(|p| names.contains(&p.name.as_str()))
        };
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let (xi, yi, zi) = (find(&["x"]), find(&["y"]), find(&["z"]));
        let ui = find(&["u", "s", "texture_u", "texture_s"]);
        let vi = find(&["v", "t", "texture_v", "texture_t"]);
        let list = |names: &[&str]| {
            el.props
                .iter()
                .position(|p| p.list.is_some() && names.contains(&p.name.as_str()))
        };
        let fi = list(&["vertex_indices", "vertex_index"]);
        let ti = list(&["texcoord", "texcoords"]).filter(|_| is_face);
        if ti.is_some() {
            wedges = Some(Default::default());
        }
        if is_vertex {
            if xi.is_none() || yi.is_none() || zi.is_none() {
                return Err(bad(
                    "element 'vertex' lacks one of the properties x, y, z".into()
                ));
            }
            has_uv = ui.is_some() && vi.is_some();
            seen_vertex = true;
        }
        if is_face && fi.is_none() {
            return Err(bad(
                "element 'face' has no list property 'vertex_indices'".into()
            ));
        }
        if el.props.is_empty() {
            // Nothing to read however many it claims (a fuzzed header
            // claimed 3.7e14: looping over them would never end).
            if is_vertex || is_face {
                return Err(bad(format!("element '{}' has no properties", el.name)));
            }
            continue;
        }
        let mut values = vec![0.0f64; el.props.len()];
        let (mut face, mut corner_uvs) = (Vec::new(), Vec::new());
        for item in 0..el.count {
            let keep = if is_face { [fi, ti] } else { [None, None] };
            let lists = [&mut face, &mut corner_uvs];
            read_item(&mut body, el, item, keep, &mut values, lists, &bad)?;
            if is_vertex {
                let (x, y, z) = (
                    values[xi.unwrap()],
                    values[yi.unwrap()],
                    values[zi.unwrap()],
                );
                let p = [x as f32, y as f32, z as f32];
                if !p.iter().all(|c| c.is_finite()) {
                    return Err(bad(format!(
                        "vertex {}: non-finite position ({x}, {y}, {z})",
                        item + 1
                    )));
                }
                mesh.positions.push(p);
                if let (Some(ui), Some(vi)) = (ui, vi) {
                    let t = [values[ui] as f32, values[vi] as f32];
                    if !t.iter().all(|c| c.is_finite()) {
                        return Err(bad(format!("vertex {}: non-finite UV", item + 1)));
                    }
                    uvs.push(t);
                }
            } else if is_face {
                if !seen_vertex {
                    return Err(bad("element 'face' comes before element 'vertex'".into()));
                }
                let corners = Corners {
                    item,
                    face: &face,
                    uvs: &corner_uvs,
                };
                add_face(&mut mesh, wedges.as_mut(), corners, &bad)?;
            }
        }
    }
    if let Some(w) = wedges {
        (mesh.positions, mesh.uvs) = (w.positions, Some(w.uvs));
    } else if has_uv {
        mesh.uvs = Some(uvs);
    }
    Ok(mesh)
}

/// A mesh's vertices made one per face corner, for UVs given per corner.
#[derive(Default)]
struct Wedges {
    positions: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
}

/// One face as read: its item number, vertex indices and corner UVs.
struct Corners<'a> {
    item: u64,
    face: &'a [f64],
    uvs: &'a [f64],
}

/// Adds a face's triangles (a fan from its first corner) to `mesh`, or,
/// with UVs per corner, to `wedges`, a vertex for each corner.
fn add_face(
    mesh: &mut Mesh,
    wedges: Option<&mut Wedges>,
    corners: Corners<'_>,
    bad: &dyn Fn(String) -> Error,
) -> Result<()> {
    let Corners { item, face, uvs } = corners;
    if face.len() < 3 {
        return Err(bad(format!(
            "face {}: {} vertices, at least 3 needed",
            item + 1,
            face.len()
        )));
    }
    let n = mesh.positions.len() as f64;
    if let Some(&i) = face.iter().find(|&&i| !(0.0..n).contains(&i)) {
        return Err(bad(format!(
            "face {}: vertex index {i} out of range ({} vertices)",
            item + 1,
            mesh.positions.len()
        )));
    }
    let Some(w) = wedges else {
        for j in 1..face.len() - 1 {
            mesh.triangles
                .push([face[0] as u32, face[j] as u32, face[j + 1] as u32]);
        }
        return Ok(());
    };
    if uvs.len() != 2 * face.len() {
        return Err(bad(format!(
            "face {}: {} texcoord values for {} vertices (two a vertex)",
            item + 1,
            uvs.len(),
            face.len()
        )));
    }
    let uv = |c: usize| [uvs[2 * c] as f32, uvs[2 * c + 1] as f32];
    if (0..face.len()).any(|c| !uv(c).iter().all(|t| t.is_finite())) {
        return Err(bad(format!("face {}: non-finite texcoord", item + 1)));
    }
    for j in 1..face.len() - 1 {
        let at = w.positions.len() as u32;
        for c in [0, j, j + 1] {
            w.positions.push(mesh.positions[face[c] as usize]);
            w.uvs.push(uv(c));
        }
        mesh.triangles.push([at, at + 1, at + 2]);
    }
    Ok(())
}

/// Reads item `item` of `el`: its scalars into `values`, and the list
/// properties `keep` (a face's indices and its corners' UVs) into `lists`.
fn read_item(
    body: &mut Body<'_>,
    el: &Element,
    item: u64,
    keep: [Option<usize>; 2],
    values: &mut [f64],
    lists: [&mut Vec<f64>; 2],
    bad: &dyn Fn(String) -> Error,
) -> Result<()> {
    let ascii = body.format == Format::Ascii;
    let eof = |what: &str, line: usize| {
        let at = if ascii {
            format!("line {line}: ")
        } else {
            String::new()
        };
        bad(format!(
            "{at}{} {} of {}: {what} (truncated file?)",
            el.name,
            item + 1,
            el.count
        ))
    };
    for (k, p) in el.props.iter().enumerate() {
        match p.list {
            None => {
                let v = body.next(p.ty);
                values[k] =
                    v.ok_or_else(|| eof(&format!("missing or malformed '{}'", p.name), body.line))?;
            }
            Some(count_ty) => {
                let n = body.next(count_ty);
                let n = n.ok_or_else(|| {
                    eof(&format!("missing list length of '{}'", p.name), body.line)
                })?;
                if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                    return Err(bad(format!(
                        "{} {}: list '{}' has invalid length {n}",
                        el.name,
                        item + 1,
                        p.name
                    )));
                }
                let mut kept = keep
                    .iter()
                    .position(|&i| i == Some(k))
                    .map(|i| &mut *lists[i]);
                if let Some(list) = &mut kept {
                    list.clear();
                }
                for _ in 0..n as usize {
                    let v = body.next(p.ty);
                    let v =
                        v.ok_or_else(|| eof(&format!("list '{}' ends early", p.name), body.line))?;
                    if let Some(list) = &mut kept {
                        list.push(v);
                    }
                }
            }
        }
    }
    Ok(())
}

type Header = (Format, Vec<Element>, usize, usize);

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    let bad = |line: usize, m: &str| Error::invalid(path, format!("line {line}: {m}"));
    if !(bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")) {
        return Err(bad(1, "not a PLY file (the first line must be 'ply')"));
    }
    let mut pos = 0;
    let mut lines = 0;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(end) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(bad(
                lines + 1,
                "the header has no 'end_header' (truncated file?)",
            ));
        };
        let raw = &bytes[pos..pos + end];
        pos += end + 1;
        lines += 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| bad(lines, "header line is not text"))?
            .trim_end_matches('\r');
        let words: Vec<&str> = line.split_whitespace().collect();
        if lines == 1 {
            if line.trim() != "ply" {
                return Err(bad(1, "not a PLY file (the first line must be 'ply')"));
            }
            continue;
        }
        match words.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, "1.0"] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Little,
                    "binary_big_endian" => Format::Big,
                    _ => return Err(bad(lines, &format!("unknown PLY format '{f}'"))),
                })
            }
            ["element", name, count] => {
                let count = count
                    .parse()
                    .map_err(|_| bad(lines, &format!("element count '{count}' is not a number")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", ct, ty, name] => {
                let (Some(ct), Some(ty)) = (Scalar::parse(ct), Scalar::parse(ty)) else {
                    return Err(bad(lines, &format!("unknown type in '{line}'")));
                };
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad(lines, "property before any element"))?;
                el.props.push(Property {
                    name: name.to_string(),
                    list: Some(ct),
                    ty,
                });
            }
            ["property", ty, name] => {
                let ty =
                    Scalar::parse(ty).ok_or_else(|| bad(lines, &format!("unknown type '{ty}'")))?;
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad(lines, "property before any element"))?;
                el.props.push(Property {
                    name: name.to_string(),
                    list: None,
                    ty,
                });
            }
            ["end_header"] => break,
            _ => return Err(bad(lines, &format!("unexpected header line '{line}'"))),
        }
    }
    let format = format.ok_or_else(|| bad(lines, "the header has no 'format' line"))?;
    Ok((format, elements, pos, lines))
}
