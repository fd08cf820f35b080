//! The fast path of the OBJ reader: files of plain `v`, `vt`, `vn` and `f`
//! lines (with comments, `o`, `g`, `s`, `usemtl` and `mtllib`), read in
//! parallel by blocks of lines, to the very mesh `tobj` makes of them.
//!
//! Anything else, and anything wrong, returns `None`, and the careful path
//! (`obj.rs`: normalizing, a line scan that names what is wrong, then
//! `tobj`) reads the file instead, so also a continued line, a carriage
//! return alone or a `vt` with its `u` alone (which normalizing rewrites);
//! so this path never decides an error. What it reproduces of `tobj` (4.0,
//! triangulated, single index): a new model at each `o` or
//! `g` after faces; in each model one vertex per distinct (position, UV,
//! normal) index triple, numbered by first use; polygons as fans from
//! their first corner; UVs kept where every corner of a model has one.
//! `tests/obj_plain.rs` reads files both ways and compares.

use rayon::prelude::*;

use super::Mesh;

/// Blocks of about this many bytes are read in parallel.
const BLOCK_BYTES: usize = 1 << 18;

/// An index of a face corner as written, in 8 bytes (a block holds three
/// per corner, so its size is the reader's memory): missing; 1-based,
/// stored 0-based as `0..2^32`; or negative (counted back from the last
/// defined) already resolved against the block's own count, stored as
/// that 0-based position (negative where it reaches into earlier blocks)
/// minus [`LOCAL`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Index(i64);

const LOCAL: i64 = 1 << 40;

impl Index {
    const MISSING: Index = Index(i64::MIN);

    fn absolute(i: u32) -> Index {
        Index(i as i64)
    }

    /// `None` beyond any count a file can reach (the careful path then
    /// names the line).
    fn local(i: i64) -> Option<Index> {
        (i.abs() < LOCAL / 2).then_some(Index(i - LOCAL))
    }

    /// The 0-based index given what the blocks before defined.
    fn resolve(self, before: i64) -> Option<u32> {
        match self.0 {
            i64::MIN => Some(u32::MAX),
            i if i >= 0 => Some(i as u32),
            i => u32::try_from(before + i + LOCAL).ok(),
        }
    }
}

/// What one block of lines holds.
#[derive(Default)]
struct Block {
    positions: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
    normals: usize,
    /// Triangles, as (position, UV, normal) indices per corner.
    corners: Vec<[Index; 3]>,
    /// Where a new model starts: offsets into `corners`.
    models: Vec<usize>,
    /// Per kind (position, UV, normal), the most that a 1-based index
    /// reaches beyond the block's own count at its line: every index must
    /// refer to an element defined above it, so this must stay below the
    /// count of the blocks before.
    ahead: [i64; 3],
}

/// The mesh of a plain OBJ text and whether it has texture coordinates
/// (`vt` lines), or `None` where the careful path must read it.
pub(super) fn parse(text: &str) -> Option<(Mesh, bool)> {
    let blocks: Vec<Block> = split_blocks(text)
        .par_iter()
        .map(|b| read_block(b))
        .collect::<Option<_>>()?;
    let has_uvs = blocks.iter().any(|b| !b.uvs.is_empty());
    Some((assemble(blocks)?, has_uvs))
}

/// The text cut after newlines into blocks of about [`BLOCK_BYTES`].
fn split_blocks(text: &str) -> Vec<&str> {
    let mut blocks = Vec::new();
    let mut rest = text;
    while rest.len() > BLOCK_BYTES {
        let cut = rest.as_bytes()[BLOCK_BYTES..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(rest.len(), |k| BLOCK_BYTES + k + 1);
        let (head, tail) = rest.split_at(cut);
        blocks.push(head);
        rest = tail;
    }
    blocks.push(rest);
    blocks
}

fn read_block(text: &str) -> Option<Block> {
    // Words are cut at ASCII white space, which for ASCII text is what
    // `str::split_whitespace` (and `tobj`) cut at.
    if !text.is_ascii() || lone_cr(text) {
        return None;
    }
    // Room for what a block of a scanned mesh holds (three corners in a
    // face line of about 24 bytes or more, a position line as long), so
    // that it is seldom copied as it grows; a denser one grows as usual.
    let mut b = Block {
        ahead: [i64::MIN; 3],
        corners: Vec::with_capacity(text.len() / 8),
        positions: Vec::with_capacity(text.len() / 24),
        ..Block::default()
    };
    for line in text.lines() {
        // A continued line is joined by the careful path's normalizing.
        if line.ends_with('\\') {
            return None;
        }
        let mut words = Words(line);
        match words.next() {
            Some("v") => {
                let p = floats::<3>(&mut words)?;
                // A colour after the position (`v x y z r g b`, as scanners
                // and sculpting tools write) is read past, unused; a `w`
                // (which `tobj` divides by) goes the careful way.
                let colour = match Words(words.0).next() {
                    None => [0.0; 3],
                    Some(_) => floats::<3>(&mut words)?,
                };
                if words.next().is_some() || p.iter().chain(&colour).any(|x| !x.is_finite()) {
                    return None;
                }
                b.positions.push(p);
            }
            Some("vt") => {
                let t = floats::<2>(&mut words)?;
                let w = match words.next() {
                    Some(w) => w.parse::<f32>().ok()?,
                    None => 0.0,
                };
                if words.next().is_some()
                    || !(t[0].is_finite() && t[1].is_finite() && w.is_finite())
                {
                    return None;
                }
                b.uvs.push(t);
            }
            Some("vn") => {
                floats::<3>(&mut words)?;
                b.normals += 1;
            }
            Some("f") => face(&mut b, words)?,
            Some("o" | "g") if b.models.last() != Some(&b.corners.len()) => {
                b.models.push(b.corners.len());
            }
            Some("usemtl") if words.next().is_none() => return None,
            Some("l") => return None,
            _ => {}
        }
    }
    Some(b)
}

/// Whether `text` has a carriage return without a newline after it (a
/// line break of classic Mac OS, which the careful path reads as one).
pub(super) fn lone_cr(text: &str) -> bool {
    let bytes = text.as_bytes();
    text.match_indices('\r')
        .any(|(i, _)| bytes.get(i + 1) != Some(&b'\n'))
}

/// The words of an ASCII line.
struct Words<'a>(&'a str);

impl<'a> Iterator for Words<'a> {
    type Item = &'a str;

    #[inline]
    fn next(&mut self) -> Option<&'a str> {
        // What `char::is_whitespace` is within ASCII: tab to carriage
        // return, and space.
        let space = |c: u8| c == b' ' || (b'\t'..=b'\r').contains(&c);
        let bytes = self.0.as_bytes();
        let start = bytes.iter().position(|&c| !space(c))?;
        let end = bytes[start..]
            .iter()
            .position(|&c| space(c))
            .map_or(bytes.len(), |k| start + k);
        let word = &self.0[start..end];
        self.0 = &self.0[end..];
        Some(word)
    }
}

/// What `str::parse::<i64>` makes of ASCII digits with an optional sign
/// (`None` also for `i64::MIN`, which no index reaches).
#[inline]
fn integer(text: &[u8]) -> Option<i64> {
    let (negative, digits) = match text.first()? {
        b'-' => (true, &text[1..]),
        b'+' => (false, &text[1..]),
        _ => (false, text),
    };
    if digits.is_empty() {
        return None;
    }
    let mut v: i64 = 0;
    for &d in digits {
        let d = d.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(d as i64)?;
    }
    Some(if negative { -v } else { v })
}

fn floats<const N: usize>(words: &mut Words) -> Option<[f32; N]> {
    let mut out = [0f32; N];
    for v in &mut out {
        *v = words.next()?.parse().ok()?;
    }
    Some(out)
}

/// A face's corners, as triangles fanned from the first.
fn face(b: &mut Block, words: Words) -> Option<()> {
    let counts = [b.positions.len(), b.uvs.len(), b.normals];
    let (mut first, mut prev, mut n) = (None, None, 0);
    for word in words {
        let c = corner(word, counts, &mut b.ahead)?;
        if let (Some(a), Some(p), 2..) = (first, prev, n) {
            b.corners.extend([a, p, c]);
        }
        first = first.or(Some(c));
        prev = Some(c);
        n += 1;
    }
    (n >= 3).then_some(())
}

/// One corner `v`, `v/vt`, `v//vn` or `v/vt/vn`.
fn corner(word: &str, counts: [usize; 3], ahead: &mut [i64; 3]) -> Option<[Index; 3]> {
    let mut out = [Index::MISSING; 3];
    for (k, part) in word.as_bytes().split(|&c| c == b'/').enumerate() {
        if part.is_empty() {
            continue;
        }
        let slot = out.get_mut(k)?;
        let i = integer(part)?;
        *slot = match i {
            0 => return None,
            i if i > 0 => {
                ahead[k] = ahead[k].max(i - counts[k] as i64);
                Index::absolute(u32::try_from(i - 1).ok()?)
            }
            i => Index::local(counts[k] as i64 + i)?,
        };
    }
    (out[0] != Index::MISSING).then_some(out)
}

/// The blocks as one mesh, as `tobj` numbers it.
fn assemble(blocks: Vec<Block>) -> Option<Mesh> {
    // Elements defined before each block, and the faces' indices resolved
    // against them.
    let mut before = [0i64; 3];
    let total = |f: fn(&Block) -> usize| blocks.iter().map(f).sum::<usize>();
    let mut corners: Vec<[u32; 3]> = Vec::with_capacity(total(|b| b.corners.len()));
    let mut models = Vec::new();
    let mut positions = Vec::with_capacity(total(|b| b.positions.len()));
    let mut uvs = Vec::with_capacity(total(|b| b.uvs.len()));
    for b in blocks {
        if (0..3).any(|k| b.ahead[k] > before[k]) {
            return None;
        }
        let start = corners.len();
        models.extend(b.models.iter().map(|m| start + m));
        for c in &b.corners {
            let mut out = [u32::MAX; 3];
            for (k, i) in c.iter().enumerate() {
                out[k] = i.resolve(before[k])?;
            }
            corners.push(out);
        }
        before[0] += b.positions.len() as i64;
        before[1] += b.uvs.len() as i64;
        before[2] += b.normals as i64;
        positions.extend(b.positions);
        uvs.extend(b.uvs);
    }
    // `tobj` ignores normal indices where there are no normals; the
    // careful path reads such files.
    let no_normals = before[2] == 0 && corners.iter().any(|c| c[2] != u32::MAX);
    if corners.is_empty() || no_normals {
        return None;
    }
    models.retain(|&m| m > 0 && m < corners.len());
    models.dedup();
    Some(number_vertices(&positions, &uvs, &corners, &models))
}

/// One vertex per distinct corner triple in each model, numbered by first
/// use (what `tobj` makes with `single_index`); UVs only where every
/// corner of every model with faces has one.
fn number_vertices(
    positions: &[[f32; 3]],
    uvs: &[[f32; 2]],
    corners: &[[u32; 3]],
    models: &[usize],
) -> Mesh {
    let mut mesh = Mesh {
        uvs: (!corners.is_empty() && !uvs.is_empty() && corners.iter().all(|c| c[1] != u32::MAX))
            .then(Vec::new),
        ..Mesh::default()
    };
    // Per position, the triple and vertex of its first use in this model;
    // other triples of the same position go to a map.
    let mut first: Vec<(u32, [u32; 3], u32)> = vec![(u32::MAX, [0; 3], 0); positions.len()];
    let mut others = std::collections::HashMap::new();
    let mut bounds: Vec<usize> = Vec::with_capacity(models.len() + 2);
    bounds.push(0);
    bounds.extend_from_slice(models);
    bounds.push(corners.len());
    for (model, range) in bounds.windows(2).enumerate() {
        let model = model as u32;
        others.clear();
        let mut next = mesh.positions.len() as u32;
        let mut index = Vec::with_capacity(range[1] - range[0]);
        for c in &corners[range[0]..range[1]] {
            let v = c[0] as usize;
            let known = if first[v].0 != model {
                first[v] = (model, *c, next);
                None
            } else if first[v].1 == *c {
                Some(first[v].2)
            } else if let Some(&k) = others.get(c) {
                Some(k)
            } else {
                others.insert(*c, next);
                None
            };
            let vertex = known.unwrap_or_else(|| {
                mesh.positions.push(positions[v]);
                if let Some(u) = &mut mesh.uvs {
                    u.push(uvs[c[1] as usize]);
                }
                next += 1;
                next - 1
            });
            index.push(vertex);
        }
        mesh.triangles
            .extend(index.chunks_exact(3).map(|t| [t[0], t[1], t[2]]));
    }
    mesh
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// The plain path's mesh, which must be there and be `tobj`'s.
    fn same_as_careful(text: &str) {
        let (plain, _) = parse(text).unwrap_or_else(|| panic!("the plain path refused:\n{text}"));
        let careful = super::super::obj::careful(Path::new("t.obj"), text, None).unwrap();
        assert_eq!(plain.positions, careful.positions, "{text}");
        assert_eq!(plain.uvs, careful.uvs, "{text}");
        assert_eq!(plain.triangles, careful.triangles, "{text}");
    }

    #[test]
    fn plain_files_read_as_tobj_reads_them() {
        let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n";
        for text in [
            format!("{quad}f 1/1 2/2 3/3 4/4\n"),
            format!("{quad}f 1 2 3 4\n"),
            format!("# a comment\n{quad}o a\ns 1\nf 1/1 2/2 3/3\ng b\nusemtl m\nf 1/1 3/3 4/4\n"),
            // The same position with two UVs (a seam), and with normals.
            format!("{quad}vn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/4/1 3/3/1 4/4/1\n"),
            format!("{quad}vn 0 0 1\nf 1//1 2//1 3//1 4//1\n"),
            // Relative indices, a pentagon, `vt u v w`, CRLF.
            format!("{quad}v 2 2 0\nvt 0.5 0.5 0\nf -5/-5 -4/-4 -3/-3 -2/-2 -1/-1\r\n"),
            // A group with no faces, a group at the end, groups in a row.
            format!("g x\n{quad}g y\ng z\nf 1 2 3\no w\nf 2 3 4\ng end\n"),
            // Some corners without UVs: no UVs at all.
            format!("{quad}f 1/1 2/2 3/3\nf 1 3 4\n"),
            // Vertex colours, read past.
            quad.lines()
                .map(|l| match l.starts_with("v ") {
                    true => format!("{l} 0.5 0.25 1\n"),
                    false => format!("{l}\n"),
                })
                .collect::<String>()
                + "f 1/1 2/2 3/3 4/4\n",
        ] {
            same_as_careful(&text);
        }
    }

    #[test]
    fn large_files_read_as_tobj_reads_them_across_blocks() {
        // Far beyond one block, with relative indices and groups, so that
        // faces refer back into earlier blocks.
        let (high, _) = crate::samples::sphere_pair_sized(200, 100);
        let mut text = String::from_utf8(crate::quality::to_obj(&high)).unwrap();
        for k in 0..2000 {
            text += &format!("v {k} 1 2\nvt 0.5 {k}\ng part{k}\nf -1/-1 1/1 2/2\n");
        }
        assert!(text.len() > 4 * BLOCK_BYTES, "{}", text.len());
        same_as_careful(&text);
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        for name in std::fs::read_dir(&data).unwrap() {
            let path = name.unwrap().path();
            if path.extension().is_some_and(|e| e == "obj") {
                same_as_careful(&std::fs::read_to_string(&path).unwrap());
            }
        }
    }

    #[test]
    fn anything_else_goes_the_careful_way() {
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        for text in [
            format!("{tri}f 1 2 4\n"),
            format!("{tri}f 1 2\n"),
            format!("{tri}f 0 1 2\n"),
            format!("{tri}f 1 2 -4\n"),
            format!("f 1 2 3\n{tri}"),
            format!("{tri}v 1 nan 0\nf 1 2 3\n"),
            format!("{tri}v 1 1 1 2\nf 1 2 3\n"),
            format!("{tri}v 1 1 1 0.5 0.5\nf 1 2 3\n"),
            format!("{tri}v 1 1 1 0.5 0.5 nan\nf 1 2 3\n"),
            format!("{tri}v 1 1 1 0.5 0.5 0.5 1\nf 1 2 3\n"),
            format!("{tri}vt 1\nf 1/1 2/1 3/1\n"),
            format!("{tri}f 1/1 2/1 3/1\n"),
            format!("{tri}f 1//1 2//1 3//1\n"),
            format!("{tri}f 1/1/1/1 2 3\n"),
            format!("{tri}l 1 2\nf 1 2 3\n"),
            format!("{tri}usemtl\nf 1 2 3\n"),
            format!("{tri}f 1 2 x\n"),
            // Continued lines, which normalizing joins: a comment that
            // swallows the next line, and a face split in two.
            format!("{tri}v 1 1 0\n# four \\\nf 1 2 4\nf 1 2 3\n"),
            format!("{tri}f 1 2 \\\n 3\n"),
            // Not ASCII: white space beyond it is the careful path's.
            format!("{tri}\u{3000}f 1 2 3\n"),
            format!("{tri}f 1 2 3\n# café\n"),
            tri.to_string(),
        ] {
            assert!(parse(&text).is_none(), "{text}");
        }
    }

    #[test]
    fn words_and_integers_are_what_the_standard_library_makes_of_them() {
        let lines = [
            "f 1/2/3  4//5\t6 \x0b7\x0c8\r",
            "  v\t\t1.5e3 -2 +3  ",
            "",
            " \t ",
            "vt 0.5 0.25 0 # note",
        ];
        for line in lines {
            let want: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(Words(line).collect::<Vec<_>>(), want, "{line:?}");
        }
        let words = [
            "0",
            "7",
            "-7",
            "+7",
            "007",
            "-",
            "+",
            "",
            "1a",
            "a1",
            "--1",
            "+-1",
            " 1",
            "9223372036854775807",
            "9223372036854775808",
            "-9223372036854775807",
            "99999999999999999999",
            "1.0",
            "١",
        ];
        for w in words {
            assert_eq!(integer(w.as_bytes()), w.parse::<i64>().ok(), "{w:?}");
        }
        // The one difference, where the careful path reads the file instead.
        assert_eq!(integer(b"-9223372036854775808"), None);
    }

    #[test]
    fn comments_after_the_numbers_of_a_line_are_dropped() {
        let read = |text: &str| super::super::obj::parse(Path::new("t.obj"), text.as_bytes());
        let plain = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
                     vn 0 0 1\no part#1\nusemtl rim#2\nf 1/1 2/2 3/3 4/4\nf 1/1 3/3 4/4\n";
        // One, two and four words of comment (a colour's count of numbers
        // is six words), with and without a space before the `#`.
        let commented = "v 0 0 0 # c\r\nv 1 0 0 # a b\nv 1 1 0 # one two three four\nv 0 1 0#x\n\
                         vt 0 0 # uv\nvt 1 0\nvt 1 1#\nvt 0 1\nvn 0 0 1 # n\no part#1\n\
                         usemtl rim#2\nf 1/1 2/2 3/3 4/4 # quad\nf 1/1 3/3 4/4#tri\n";
        let (a, b) = (read(plain).unwrap(), read(commented).unwrap());
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.uvs, b.uvs);
        assert_eq!(a.triangles, b.triangles);
        assert_eq!(b.triangles.len(), 3);
        // A comment is no corner without texture coordinates; the face
        // that lacks them is found on its own line.
        let gap = format!("{commented}f 1 2 3 # no uv\n");
        let missing = read(&gap).unwrap().uvs_missing.unwrap();
        assert!(missing.starts_with("line 14:"), "{missing}");
        assert!(missing.contains("1 of 3 faces"), "{missing}");
        // A comment after the numbers of a continued line takes the rest
        // of the line with it, as a comment line does.
        let continued = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 # see \\\nf 2 4 3\n";
        assert_eq!(read(continued).unwrap().triangles.len(), 1);
    }

    #[test]
    fn a_carriage_return_alone_breaks_a_line() {
        let read = |text: &str| super::super::obj::parse(Path::new("t.obj"), text.as_bytes());
        let lf = "# made by hand\nv 0 0 0\nv 1 0 0\nvn 0 0 1\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n\
                  f 1/1 2/2 3/3\n";
        let (a, b) = (read(lf).unwrap(), read(&lf.replace('\n', "\r")).unwrap());
        assert_eq!(
            (a.positions, a.uvs, a.triangles),
            (b.positions, b.uvs, b.triangles)
        );
        // Mixed with the other line breaks: a normal or a comment no
        // longer swallows the vertex after it.
        let mixed = "# a\rv 0 0 0\r\nv 1 0 0\nvn 0 0 1\rv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n\
                     f 1/1 2/2 3/3\n";
        assert_eq!(read(mixed).unwrap().positions.len(), 3);
        // Errors count such breaks as lines, as an editor shows them.
        let bad = "v 0 0 0\rv 1 0\rv 1 1 0\r";
        let e = read(bad).unwrap_err().to_string();
        assert!(e.contains("line 2:"), "{e}");
    }

    #[test]
    fn a_comment_continued_over_a_face_is_read_as_the_format_says() {
        // The face on the continued line is part of the comment.
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n# see \\\nf 2 4 3\nf 1 2 3\n";
        let mesh = super::super::obj::parse(Path::new("t.obj"), text.as_bytes()).unwrap();
        assert_eq!(mesh.triangles.len(), 1);
    }
}
