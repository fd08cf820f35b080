//! Wavefront OBJ through `tobj` (triangulated, one index per vertex).
//!
//! `tobj` reports what went wrong but not where, and accepts `nan` and `inf`
//! as numbers; a line scan before it names the line of a malformed or
//! non-finite vertex, and of a face with fewer than three corners (what a
//! file cut in the middle of a line usually ends with).
//!
//! Before either, the text is normalized to what the format allows and
//! exporters write: a UTF-8 byte-order mark (some Windows tools) is
//! dropped, a carriage return alone breaks a line (classic Mac OS), a
//! line ending in a backslash continues on the next (the OBJ
//! specification's line continuation), and a comment after the numbers of
//! a `v`, `vt`, `vn` or `f` line (`v 1 2 3 # rim`, as hand-edited files
//! and some tools write) is dropped, where `#` can be nothing else; errors
//! still name the line in the file.

use std::path::Path;

use super::Mesh;
use crate::error::{Error, Result};

pub(super) fn parse(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        Error::invalid(path, format!("line {line}: not UTF-8 text"))
    })?;
    // A plain file needs no normalizing (the fast path refuses the lines
    // that would be rewritten), so the whole text is not scanned first.
    let plain = text.strip_prefix('\u{feff}').unwrap_or(text);
    // Whether the file may have texture coordinates: the plain path knows;
    // after the careful one, `face_without_uvs` looks. Both read `lines`.
    let (mut mesh, has_uvs, lines) = match super::obj_plain::parse(plain) {
        Some((mesh, has_uvs)) => (mesh, has_uvs, plain.into()),
        None => {
            let lines = with_line_breaks(plain);
            let mesh = {
                let (text, first_line) = normalize(&lines);
                careful(path, &text, first_line.as_deref())?
            };
            (mesh, true, lines)
        }
    };
    mesh.source = path.into();
    // Not for a mesh without any (a high mesh's whole text is not scanned).
    if mesh.uvs.is_none() && has_uvs {
        mesh.uvs_missing = face_without_uvs(&lines);
    }
    Ok(mesh)
}

/// Where a file with texture coordinates has a face without them: its
/// line, and how many faces lack them. `None` when there are no `vt`
/// lines (a mesh without UVs, not one with a gap).
fn face_without_uvs(text: &str) -> Option<String> {
    let keyword = |line: &str| line.split_whitespace().next() == Some("vt");
    if !text.lines().any(keyword) {
        return None;
    }
    let (mut first, mut lacking, mut faces) = (None, 0usize, 0usize);
    for (n, line) in text.lines().enumerate() {
        let mut words = uncommented(line).split_whitespace();
        if words.next() != Some("f") {
            continue;
        }
        faces += 1;
        // `v/vt`, `v/vt/vn`; without: `v` and `v//vn`. A continued
        // line's backslash is no corner.
        let mut corners = words
            .map(|c| c.trim_end_matches('\\'))
            .filter(|c| !c.is_empty());
        if corners.any(|c| c.split('/').nth(1).is_none_or(str::is_empty)) {
            lacking += 1;
            first.get_or_insert((n + 1, line.trim().to_owned()));
        }
    }
    let (n, line) = first?;
    Some(format!(
        "line {n}: a face without texture coordinates ('{line}'; {lacking} of {faces} faces lack them)"
    ))
}

/// The careful path: a line scan that names the line of what is wrong,
/// then `tobj`.
pub(super) fn careful(path: &Path, text: &str, first_line: Option<&[usize]>) -> Result<Mesh> {
    scan_lines(path, text, first_line)?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _materials) = tobj::load_obj_buf(&mut text.as_bytes(), &options, |_| {
        Ok((Vec::new(), Default::default()))
    })
    .map_err(|e| Error::invalid(path, format!("malformed OBJ: {e}")))?;

    let mut mesh = Mesh {
        source: path.into(),
        uvs: Some(Vec::new()),
        ..Mesh::default()
    };
    for model in &models {
        let m = &model.mesh;
        let base = mesh.positions.len() as u32;
        let n = m.positions.len() / 3;
        mesh.positions
            .extend(m.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        if m.texcoords.len() / 2 == n && n > 0 {
            if let Some(uvs) = &mut mesh.uvs {
                uvs.extend(m.texcoords.chunks_exact(2).map(|t| [t[0], t[1]]));
            }
        } else if !m.indices.is_empty() {
            mesh.uvs = None;
        }
        mesh.triangles.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [base + t[0], base + t[1], base + t[2]]),
        );
    }
    if mesh
        .uvs
        .as_ref()
        .is_some_and(|u| u.len() != mesh.positions.len())
    {
        mesh.uvs = None;
    }
    Ok(mesh)
}

/// Checks each `v`, `vt` and `f` line for what `tobj` lets through or
/// reports without a place.
fn scan_lines(path: &Path, text: &str, first_line: Option<&[usize]>) -> Result<()> {
    let (mut nv, mut nvt) = (0i64, 0i64);
    for (k, line) in text.lines().enumerate() {
        // The line of the file this (possibly joined) line starts on.
        let n = first_line.map_or(k + 1, |f| f[k]);
        let mut words = line.split_whitespace();
        // The numbers a line must have, and may have.
        let (want, most, what) = match words.next() {
            Some("v") => {
                nv += 1;
                // `v x y z [w]`, or `v x y z r g b` (a colour, unused,
                // which normalizing drops).
                let values: Vec<&str> = words.clone().collect();
                let fail =
                    |why: &str| Error::invalid(path, format!("line {n}: {why}: '{}'", line.trim()));
                if values.len() == 5 || values.len() > 6 {
                    return Err(fail(
                        "malformed vertex position (x y z, x y z w, or x y z r g b)",
                    ));
                }
                if values.len() == 4 && values[3].parse::<f32>() == Ok(0.0) {
                    return Err(fail(
                        "vertex position with w = 0 (x, y and z are divided by w)",
                    ));
                }
                (3, 6, "vertex position")
            }
            Some("vt") => {
                nvt += 1;
                // `vt u [v] [w]`: v and w are optional.
                (1, 3, "texture coordinate")
            }
            Some("f") => {
                let corners: Vec<&str> = words.collect();
                let fail = |why: String| {
                    Error::invalid(path, format!("line {n}: {why}: '{}'", line.trim()))
                };
                if corners.len() < 3 {
                    return Err(fail(
                        "face with fewer than three vertices (truncated file?)".into(),
                    ));
                }
                for c in corners {
                    let mut parts = c.split('/');
                    for (k, count) in [(0, nv), (1, nvt)] {
                        let Some(p) = parts.next() else { break };
                        if p.is_empty() && k > 0 {
                            continue;
                        }
                        let i: i64 = p
                            .parse()
                            .map_err(|_| fail(format!("malformed face corner '{c}'")))?;
                        let what = if k == 0 {
                            "vertex"
                        } else {
                            "texture coordinate"
                        };
                        if i == 0 {
                            return Err(fail(format!(
                                "face refers to {what} 0, which is not an index: OBJ indices start at 1 (and -1 is the last one defined)"
                            )));
                        }
                        if i > count {
                            return Err(fail(format!(
                                "face refers to {what} {i}, but only {count} are defined above it"
                            )));
                        }
                        if i < -count {
                            return Err(fail(format!(
                                "face refers to {what} {i}, counting back past the first: only {count} are defined above it"
                            )));
                        }
                    }
                }
                continue;
            }
            _ => continue,
        };
        let values: Vec<&str> = words.take(most).collect();
        let bad =
            |why: &str| Error::invalid(path, format!("line {n}: {why} {what}: '{}'", line.trim()));
        if values.len() < want {
            return Err(bad("incomplete"));
        }
        for v in values {
            match v.parse::<f32>() {
                Ok(x) if x.is_finite() => {}
                Ok(_) => return Err(bad("non-finite")),
                Err(_) => return Err(bad("malformed")),
            }
        }
    }
    Ok(())
}

/// Whether `line` is a texture coordinate with its `u` alone, which the
/// specification allows (`vt u [v] [w]`) and `tobj` refuses.
fn lone_u(line: &str) -> bool {
    let mut words = line.split_whitespace();
    words.next() == Some("vt") && words.next().is_some() && words.next().is_none()
}

/// Whether `line` is a vertex with a colour (`v x y z r g b`, which
/// `tobj` refuses where some vertices have one and others not): the
/// length of its `v x y z`, which is all that is used.
fn coloured(line: &str) -> Option<usize> {
    let mut words = line.split_whitespace();
    if words.next() != Some("v") || words.clone().count() != 6 {
        return None;
    }
    let z = words.nth(2)?;
    Some(z.as_ptr() as usize - line.as_ptr() as usize + z.len())
}

/// The text with each carriage return alone (the line break of classic
/// Mac OS files, which `str::lines` and `tobj` would read as a space, so
/// that a `vn` line or a comment would take the lines after it with it)
/// made a newline.
fn with_line_breaks(text: &str) -> std::borrow::Cow<'_, str> {
    if super::obj_plain::lone_cr(text) {
        text.replace("\r\n", "\n").replace('\r', "\n").into()
    } else {
        text.into()
    }
}

/// A `v`, `vt`, `vn` or `f` line without a comment after its numbers
/// (from its first `#` on); any other line as it is (a name after `o`,
/// `g` or `usemtl` may hold a `#`).
fn uncommented(line: &str) -> &str {
    let Some(at) = line.find('#') else {
        return line;
    };
    match line.split_whitespace().next() {
        Some("v" | "vt" | "vn" | "f") => &line[..at],
        _ => line,
    }
}

/// The text (without its byte-order mark, which `parse` drops) with
/// continued lines joined, comments after the numbers of a line dropped
/// (`uncommented`), `vt u` completed to `vt u 0` and vertex colours
/// dropped, and for each of its lines the number of the file's line it
/// starts on (`None`: each line is the file's own).
fn normalize(text: &str) -> (std::borrow::Cow<'_, str>, Option<Vec<usize>>) {
    let rewrite = text.lines().any(|l| {
        l.ends_with('\\') || uncommented(l).len() != l.len() || lone_u(l) || coloured(l).is_some()
    });
    if !rewrite {
        return (text.into(), None);
    }
    let (mut out, mut first) = (String::with_capacity(text.len()), Vec::new());
    let mut open = false;
    for (n, line) in text.lines().enumerate() {
        if !open {
            first.push(n + 1);
        }
        match line.strip_suffix('\\') {
            Some(head) => {
                out.push_str(head);
                out.push(' ');
                open = true;
            }
            None => {
                out.push_str(line);
                open = false;
                // Only a whole line: a continued one is judged once joined.
                let start = out.rfind('\n').map_or(0, |i| i + 1);
                let kept = uncommented(&out[start..]).len();
                out.truncate(start + kept);
                if lone_u(&out[start..]) {
                    out.push_str(" 0");
                }
                if let Some(position) = coloured(&out[start..]) {
                    out.truncate(start + position);
                }
                out.push('\n');
            }
        }
    }
    if open {
        out.push('\n');
    }
    (out.into(), Some(first))
}
