//! Judging a map made by another baker against the CPU reference (SPEC 9,
//! the `verify` row): read the map and its conventions, bake the reference
//! at the map's size, compare texel by texel and UV island by UV island
//! against a profile's bounds, and say which other reading of the file
//! would agree far better (the usual first mistake is a convention).

use std::path::Path;

use serde::Serialize;

use crate::bake::{BakeParams, Baker};
use crate::error::{Error, Result};
use crate::limits::{MAX_SIZE, NONE};
use crate::map::TexelMap;

/// Which bounds a map is judged by (SPEC 9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// The same `f32` bits as the CPU reference (`cpu`, `gpu-exact`).
    Exact,
    /// SPEC 9's portable GPU row: within `1e-4 D` on 99.9% of the compared
    /// texels, and on 99.9% of every island's.
    Rasterizer,
    /// A ray-casting baker: within `1e-3 D` on 99% of the compared texels,
    /// and on 90% of every island of 64 texels or more (sample positions a
    /// fraction of a texel apart differ more at silhouettes and creases).
    Ray,
}

impl Profile {
    /// `(tolerance as a fraction of D, least share overall, least share
    /// per island)`.
    #[must_use]
    pub fn bounds(self) -> (f64, f64, f64) {
        match self {
            Profile::Exact => (0.0, 1.0, 1.0),
            Profile::Rasterizer => (1e-4, 0.999, 0.999),
            Profile::Ray => (1e-3, 0.99, 0.9),
        }
    }
}

/// Islands smaller than this are judged only in the overall share.
pub const ISLAND_TEXELS: u64 = 64;

/// How the file's values encode the displacement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// World units.
    Raw,
    /// `[0, 1]` maps to `[-D, D]` (the `displacement.png` convention).
    Normalized,
}

/// A map as read from a file: one value per texel, row 0 first as stored,
/// and where the file says it has a value.
#[derive(Clone, Debug)]
pub struct MapFile {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// The stored values (PNG: scaled to `[0, 1]`).
    pub values: Vec<f32>,
    /// Where the map has a value, when the file says (an EXR mask channel).
    pub mask: Option<Vec<bool>>,
    /// How the file stores the values read, which bounds how closely it
    /// can hold a displacement.
    pub samples: Samples,
}

/// How a map file stores its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Samples {
    /// 32-bit floats.
    F32,
    /// 16-bit floats: about three decimal digits.
    F16,
    /// 32-bit unsigned integers, as they are.
    U32,
    /// Integers of 8 or 16 bits, read as fractions of their largest value.
    Fraction(u8),
}

impl Samples {
    /// In words, for messages.
    fn describe(self) -> String {
        match self {
            Samples::F32 => "32-bit float".into(),
            Samples::F16 => "16-bit float".into(),
            Samples::U32 => "32-bit integer".into(),
            Samples::Fraction(bits) => format!("{bits}-bit"),
        }
    }

    /// The largest error, in world units, with which the file's values
    /// can hold a displacement of at most `d` read as `reading`: half a
    /// step between neighbouring values.
    fn rounding(self, reading: Reading, d: f64) -> f64 {
        // World units per unit of the stored value, and the largest
        // stored value: 1 for a fraction of a range, `d` for world units.
        let (scale, largest) = match (reading.range, reading.encoding) {
            (Some([lo, hi]), _) => ((hi - lo).abs(), 1.0),
            (None, Encoding::Raw) => (1.0, d),
            (None, Encoding::Normalized) => (2.0 * d, 1.0),
        };
        match self {
            Samples::F32 | Samples::U32 => 0.0,
            // Half of f16's spacing of 2^-10 of the value's binade.
            Samples::F16 => scale * largest * 2f64.powi(-11),
            Samples::Fraction(bits) => 0.5 * scale / (2f64.powi(i32::from(bits)) - 1.0),
        }
    }
}

impl MapFile {
    /// Whether the values are integer fractions (a PNG, or a TIFF of
    /// integers), which are normalized by default; floats are world units.
    #[must_use]
    pub fn holds_fractions(&self) -> bool {
        matches!(self.samples, Samples::Fraction(_))
    }

    /// Reads an EXR, a PNG or a TIFF: the channel `channel`, else `Y`,
    /// else `R`, else the only one; `mask` a channel non-zero where the
    /// map has a value. An EXR's channels are its own; a PNG's and a
    /// TIFF's are `Y` (grey) or `R`, `G`, `B` (colour), and `A` where it
    /// has alpha. Integer samples (a PNG's 8 or 16 bits, a TIFF's 8, 16 or
    /// 32) are read as fractions of their largest value (a palette is read
    /// as the colours it stands for), a TIFF's floats as they are. Which
    /// format a file is, its first bytes say, not its name. An EXR whose
    /// data window is not its display window (a cropped file) is read as
    /// the display window, with no value outside the data window.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read, [`Error::Unsupported`]
    /// for a file that is neither format, [`Error::InvalidInput`] for a
    /// malformed one, a missing channel, or a size outside SPEC 1.
    pub fn read(path: &Path, channel: Option<&str>, mask: Option<&str>) -> Result<MapFile> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.into(),
            source,
        })?;
        MapFile::from_bytes(path, &bytes, channel, mask)
    }

    /// [`MapFile::read`] on a file's contents; `path` names it in errors.
    ///
    /// # Errors
    /// As [`MapFile::read`]'s, but for reading the file.
    pub fn from_bytes(
        path: &Path,
        bytes: &[u8],
        channel: Option<&str>,
        mask: Option<&str>,
    ) -> Result<MapFile> {
        let memory = crate::available_memory();
        MapFile::from_bytes_within(path, bytes, (channel, mask), memory)
    }

    /// [`MapFile::from_bytes`], refusing a file whose decoding would take
    /// more than `memory` bytes (`(channel, mask)` as there).
    pub(crate) fn from_bytes_within(
        path: &Path,
        bytes: &[u8],
        (channel, mask): (Option<&str>, Option<&str>),
        memory: u64,
    ) -> Result<MapFile> {
        // Each reader checks the sizes before it decodes.
        match sniff(path, bytes)? {
            Format::Png => read_png(path, bytes, (channel, mask), memory),
            Format::Exr => read_exr(path, bytes, (channel, mask), memory),
            Format::Tiff => read_tiff(path, bytes, (channel, mask), memory),
        }
    }
}

/// A file whose decoding needs more than `memory` bytes: refused before
/// anything is allocated.
fn too_large(path: &Path, need: u64, memory: u64) -> Error {
    let mib = |b: u64| b.div_ceil(1 << 20);
    Error::invalid(
        path,
        format!(
            "reading it needs {} MiB, more than the {} MiB of memory available",
            mib(need),
            mib(memory)
        ),
    )
}

/// The formats a map is read from.
enum Format {
    Png,
    Exr,
    Tiff,
}

/// A map file's format, from its first bytes rather than its name.
fn sniff(path: &Path, bytes: &[u8]) -> Result<Format> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        Ok(Format::Png)
    } else if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
        Ok(Format::Exr)
    } else if [&b"II*\0"[..], b"MM\0*", b"II+\0", b"MM\0+"]
        .iter()
        .any(|magic| bytes.starts_with(magic))
    {
        Ok(Format::Tiff)
    } else {
        Err(Error::Unsupported {
            path: path.into(),
            message: "neither an OpenEXR, a PNG nor a TIFF file (the maps verify reads)".into(),
        })
    }
}

/// A map's size must lie within SPEC 1's.
fn check_size(path: &Path, width: usize, height: usize) -> Result<()> {
    for (what, v) in [("width", width), ("height", height)] {
        if !(1..=MAX_SIZE as usize).contains(&v) {
            return Err(Error::invalid(
                path,
                format!("map {what} {v} is outside 1..={MAX_SIZE}"),
            ));
        }
    }
    Ok(())
}

/// Which of a file's channels, by `names`, hold the displacement and the
/// mask: `channel`, else `Y`, else `R`, else one layer's `Y` or `R`
/// (`ViewLayer.Combined.R`), else the only one; the mask by its name. A
/// name given is also found as the one layer's that has it (`Y` for
/// `height.Y`).
/// `file` names the file in the errors ("the PNG").
fn pick_channels(
    path: &Path,
    file: &str,
    names: &[&str],
    (channel, mask): (Option<&str>, Option<&str>),
) -> Result<(usize, Option<usize>)> {
    let find = |name: &str| names.iter().position(|&n| n == name);
    // A layer's channel (`ViewLayer.Combined.R` in a multilayer EXR), where
    // one layer alone has it.
    let in_a_layer = |name: &str| {
        let mut hits = (0..names.len()).filter(|&k| {
            names[k]
                .strip_suffix(name)
                .is_some_and(|layer| layer.ends_with('.'))
        });
        hits.next().filter(|_| hits.next().is_none())
    };
    let listed = names.join(", ");
    let chosen = match channel {
        Some(n) => find(n).or_else(|| in_a_layer(n)),
        None => find("Y")
            .or_else(|| find("R"))
            .or_else(|| in_a_layer("Y"))
            .or_else(|| in_a_layer("R"))
            .or_else(|| (names.len() == 1).then_some(0)),
    }
    .ok_or_else(|| {
        let wanted = channel.unwrap_or("Y or R");
        Error::invalid(path, format!("no channel {wanted} ({file} has {listed})"))
    })?;
    let mask = match mask {
        Some(n) => Some(find(n).or_else(|| in_a_layer(n)).ok_or_else(|| {
            Error::invalid(path, format!("no mask channel {n} ({file} has {listed})"))
        })?),
        None => None,
    };
    Ok((chosen, mask))
}

fn read_png(
    path: &Path,
    bytes: &[u8],
    (channel, mask): (Option<&str>, Option<&str>),
    memory: u64,
) -> Result<MapFile> {
    use image::DynamicImage as D;
    use image::ImageDecoder;
    let reader =
        || image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
    let unreadable = |e| Error::invalid(path, format!("not a readable PNG: {e}"));
    let decoder = reader().into_decoder().map_err(unreadable)?;
    let (w, h) = decoder.dimensions();
    check_size(path, w as usize, h as usize)?;
    let need = decoder.total_bytes() + 4 * u64::from(w) * u64::from(h);
    if need > memory {
        return Err(too_large(path, need, memory));
    }
    // Not the decoder's own limit (512 MiB, which would refuse a
    // 16384-texel map in colour): the memory there is.
    let mut limits = image::Limits::no_limits();
    limits.max_alloc = Some(memory);
    let mut reader = reader();
    reader.limits(limits);
    let img = reader.decode().map_err(unreadable)?;
    let color = img.color();
    let names: &[&str] = match (color.has_color(), color.has_alpha()) {
        (false, false) => &["Y"],
        (false, true) => &["Y", "A"],
        (true, false) => &["R", "G", "B"],
        (true, true) => &["R", "G", "B", "A"],
    };
    let (chosen, mask_at) = pick_channels(path, "the PNG", names, (channel, mask))?;
    let n = names.len();
    let bits = if color.bytes_per_pixel() / color.channel_count() == 2 {
        16
    } else {
        8
    };
    let read = |k: usize| match &img {
        D::ImageLuma8(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 255.0)),
        D::ImageLumaA8(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 255.0)),
        D::ImageRgb8(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 255.0)),
        D::ImageRgba8(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 255.0)),
        D::ImageLuma16(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 65535.0)),
        D::ImageLumaA16(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 65535.0)),
        D::ImageRgb16(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 65535.0)),
        D::ImageRgba16(b) => Some(channel_values(b.as_raw(), n, k, |s| f32::from(s) / 65535.0)),
        _ => None,
    };
    let unsupported =
        || Error::invalid(path, format!("a {color:?} PNG, not 8 or 16 bits a channel"));
    let values = read(chosen).ok_or_else(unsupported)?;
    let mask = match mask_at {
        Some(k) => Some(
            read(k)
                .ok_or_else(unsupported)?
                .iter()
                .map(|&v| v != 0.0)
                .collect(),
        ),
        None => None,
    };
    Ok(MapFile {
        width: w,
        height: h,
        values,
        mask,
        samples: Samples::Fraction(bits),
    })
}

/// A TIFF's first image: grey, grey and alpha, RGB or RGBA, of 8-, 16- or
/// 32-bit integers (fractions of their largest value, as a PNG's) or of
/// 16-, 32- or 64-bit floats (as they are, as an EXR's), as xNormal,
/// Substance and Marmoset write height maps; the samples interleaved or
/// (planar) each channel a plane of its own.
fn read_tiff(
    path: &Path,
    bytes: &[u8],
    (channel, mask): (Option<&str>, Option<&str>),
    memory: u64,
) -> Result<MapFile> {
    use tiff::decoder::{Decoder, DecodingResult as R, Limits};
    use tiff::ColorType as C;
    let unreadable = |e: tiff::TiffError| Error::invalid(path, format!("not a readable TIFF: {e}"));
    let mut decoder = Decoder::new(std::io::Cursor::new(bytes)).map_err(unreadable)?;
    let (w, h) = decoder.dimensions().map_err(unreadable)?;
    check_size(path, w as usize, h as usize)?;
    let color = decoder.colortype().map_err(unreadable)?;
    let (names, bits): (&[&str], u8) = match color {
        C::Gray(b) => (&["Y"], b),
        C::GrayA(b) => (&["Y", "A"], b),
        C::RGB(b) => (&["R", "G", "B"], b),
        C::RGBA(b) => (&["R", "G", "B", "A"], b),
        other => {
            return Err(Error::invalid(
                path,
                format!("a {other:?} TIFF: grey, grey and alpha, RGB or RGBA are read"),
            ))
        }
    };
    let texels = u64::from(w) * u64::from(h);
    // The decoded samples (at most 8 bytes each), and the channels' f32
    // copies.
    let need = texels * (names.len() as u64 * u64::from(bits).div_ceil(8) + 8);
    if need > memory {
        return Err(too_large(path, need, memory));
    }
    let mut limits = Limits::default();
    limits.decoding_buffer_size = usize::try_from(memory).unwrap_or(usize::MAX);
    let (chosen, mask_at) = pick_channels(path, "the TIFF", names, (channel, mask))?;
    let mut image = R::U8(Vec::new());
    let layout = decoder
        .with_limits(limits)
        .read_image_to_buffer(&mut image)
        .map_err(unreadable)?;
    // Every plane of a planar TIFF (a channel each, one after another), or
    // the one plane of interleaved samples.
    let planar = layout.planes > 1;
    if image.as_buffer(0).as_bytes().len() < layout.complete_len {
        return Err(too_large(path, layout.complete_len as u64, memory));
    }
    let n = names.len();
    let stored = match &image {
        R::U8(_) => Samples::Fraction(8),
        R::U16(_) => Samples::Fraction(16),
        R::U32(_) => Samples::Fraction(32),
        R::F16(_) => Samples::F16,
        R::F32(_) | R::F64(_) => Samples::F32,
        _ => {
            return Err(Error::invalid(
                path,
                format!(
                    "a TIFF of signed or 64-bit integers ({color:?}): unsigned integers of 8, 16 or 32 bits, or floats, are read"
                ),
            ))
        }
    };
    let channel = |k: usize| (n, k, planar);
    let read = |k: usize| match &image {
        R::U8(v) => tiff_channel(v, channel(k), |s| f32::from(s) / 255.0),
        R::U16(v) => tiff_channel(v, channel(k), |s| f32::from(s) / 65535.0),
        R::U32(v) => tiff_channel(v, channel(k), |s| {
            (f64::from(s) / f64::from(u32::MAX)) as f32
        }),
        R::F16(v) => tiff_channel(v, channel(k), |s| s.to_f32()),
        R::F32(v) => tiff_channel(v, channel(k), |s| s),
        R::F64(v) => tiff_channel(v, channel(k), |s| s as f32),
        // Refused above.
        _ => Vec::new(),
    };
    let values = read(chosen);
    if values.len() as u64 != texels {
        return Err(Error::invalid(
            path,
            format!("{} samples for {w} x {h} texels", values.len()),
        ));
    }
    let mask = mask_at.map(|k| read(k).iter().map(|&v| v != 0.0).collect());
    Ok(MapFile {
        width: w,
        height: h,
        values,
        mask,
        samples: stored,
    })
}

/// Channel `k` of a TIFF's `n`: plane `k` of `n` of equal length where
/// `planar` (PlanarConfiguration 2), else as [`channel_values`].
fn tiff_channel<S: Copy>(
    raw: &[S],
    (n, k, planar): (usize, usize, bool),
    f: impl Fn(S) -> f32,
) -> Vec<f32> {
    if planar {
        let plane = raw.len() / n;
        channel_values(&raw[k * plane..(k + 1) * plane], 1, 0, f)
    } else {
        channel_values(raw, n, k, f)
    }
}

/// Channel `k` of pixels of `n` samples each, converted by `f`.
fn channel_values<S: Copy>(raw: &[S], n: usize, k: usize, f: impl Fn(S) -> f32) -> Vec<f32> {
    raw.chunks_exact(n).map(|p| f(p[k])).collect()
}

fn read_exr(
    path: &Path,
    bytes: &[u8],
    (channel, mask): (Option<&str>, Option<&str>),
    memory: u64,
) -> Result<MapFile> {
    use exr::prelude::{read, FlatSamples, ReadChannels, ReadLayers};
    check_exr_header(path, bytes, memory)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| crate::Error::invalid(path, format!("not a readable OpenEXR image: {e}")))?;
    let (names, at) = exr_channel_names(&image.layer_data);
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let (chosen, mask_at) = pick_channels(path, "the file", &names, (channel, mask))?;
    let (part, k) = at[chosen];
    let mask_at = match mask_at {
        Some(m) if at[m].0 != part => {
            return Err(Error::invalid(
                path,
                format!(
                "the mask channel {} lies in another part than {} (their data windows may differ)",
                names[m], names[chosen]
            ),
            ))
        }
        m => m.map(|m| at[m].1),
    };
    let layer = &image.layer_data[part];
    let list = &layer.channel_data.list;
    let chosen = &list[k];
    let samples = match &chosen.sample_data {
        FlatSamples::F32(_) => Samples::F32,
        FlatSamples::F16(_) => Samples::F16,
        FlatSamples::U32(_) => Samples::U32,
    };
    let floats = |c: &exr::prelude::AnyChannel<FlatSamples>| -> Vec<f32> {
        match &c.sample_data {
            FlatSamples::F32(v) => v.clone(),
            FlatSamples::F16(v) => v.iter().map(|h| h.to_f32()).collect(),
            FlatSamples::U32(v) => v.iter().map(|&u| u as f32).collect(),
        }
    };
    let mask = mask_at.map(|k| floats(&list[k]).iter().map(|&v| v != 0.0).collect());
    let display = image.attributes.display_window;
    let data = (layer.attributes.layer_position, layer.size);
    if data == (display.position, display.size) {
        return Ok(MapFile {
            width: layer.size.0 as u32,
            height: layer.size.1 as u32,
            values: floats(chosen),
            mask,
            samples,
        });
    }
    // A data window other than the display window (a cropped file): the
    // map is the display window (its size checked with the header),
    // without values outside the data.
    let (width, height) = (display.size.0, display.size.1);
    let mut values = vec![0.0; width * height];
    let mut has = vec![false; width * height];
    let read = floats(chosen);
    let offset = [
        i64::from(data.0 .0) - i64::from(display.position.0),
        i64::from(data.0 .1) - i64::from(display.position.1),
    ];
    for (k, &v) in read.iter().enumerate() {
        let (x, y) = (
            offset[0] + (k % data.1 .0) as i64,
            offset[1] + (k / data.1 .0) as i64,
        );
        if (0..width as i64).contains(&x) && (0..height as i64).contains(&y) {
            let t = y as usize * width + x as usize;
            values[t] = v;
            has[t] = mask.as_ref().is_none_or(|m| m[k]);
        }
    }
    Ok(MapFile {
        width: width as u32,
        height: height as u32,
        values,
        mask: Some(has),
        samples,
    })
}

/// The channels of an EXR's parts, each named as its part has it, after
/// the part's name (`height.Y`) where the file has several parts; and
/// where each lies (part, channel).
fn exr_channel_names(
    parts: &[exr::prelude::Layer<exr::prelude::AnyChannels<exr::prelude::FlatSamples>>],
) -> (Vec<String>, Vec<(usize, usize)>) {
    let mut names = Vec::new();
    let mut at = Vec::new();
    for (p, part) in parts.iter().enumerate() {
        for (c, channel) in part.channel_data.list.iter().enumerate() {
            let name = channel.name.to_string();
            names.push(match &part.attributes.layer_name {
                Some(part_name) if parts.len() > 1 => format!("{part_name}.{name}"),
                _ => name,
            });
            at.push((p, c));
        }
    }
    (names, at)
}

/// An EXR's headers before its samples are read: every part's data and
/// display windows within SPEC 1's sizes, and its samples, with the
/// `f32` copies made of them, within `memory` (the decoder allocates what
/// the header says before it reads a sample).
fn check_exr_header(path: &Path, bytes: &[u8], memory: u64) -> Result<()> {
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
        .map_err(|e| Error::invalid(path, format!("not a readable OpenEXR image: {e}")))?;
    let mut need = 0u64;
    for h in &meta.headers {
        let display = h.shared_attributes.display_window.size;
        for (w, h) in [(h.layer_size.0, h.layer_size.1), (display.0, display.1)] {
            check_size(path, w, h)?;
        }
        let texels = (h.layer_size.0 * h.layer_size.1) as u64;
        let mut texel_bytes = 0u64;
        for c in &h.channels.list {
            let per = c.sampling.0.max(1) * c.sampling.1.max(1);
            need += texels / per as u64 * (c.sample_type.bytes_per_sample() as u64 + 4);
            texel_bytes += c.sample_type.bytes_per_sample() as u64;
        }
        need += 5 * (display.0 * display.1) as u64;
        // A tile is decoded whole, however far beyond the image it reaches
        // (a fuzz find: tiles 16 million texels wide took a gigabyte for
        // an image of 5 by 6), a few at a time; smaller levels add at most
        // a third (mipmaps) or three times (ripmaps) the image.
        if let exr::meta::BlockDescription::Tiles(t) = &h.blocks {
            let tile = (t.tile_size.0 as u64).saturating_mul(t.tile_size.1 as u64);
            need = need.saturating_add(tile.saturating_mul(texel_bytes).saturating_mul(4));
            need = need.saturating_add(match t.level_mode {
                exr::meta::attribute::LevelMode::Singular => 0,
                exr::meta::attribute::LevelMode::MipMap => texels * texel_bytes / 2,
                exr::meta::attribute::LevelMode::RipMap => 3 * texels * texel_bytes,
            });
        }
    }
    if need > memory {
        return Err(too_large(path, need, memory));
    }
    Ok(())
}

/// How to read and judge a map.
#[derive(Clone, Debug)]
pub struct VerifyOptions {
    /// The bounds.
    pub profile: Profile,
    /// Overrides the profile's tolerance (a fraction of `D`).
    pub tolerance: Option<f64>,
    /// Overrides the profile's least overall share.
    pub min_agree: Option<f64>,
    /// The `D` the map was baked with.
    pub max_dist: f64,
    /// How the values encode the displacement (`None`: PNG normalized, EXR
    /// raw).
    pub encoding: Option<Encoding>,
    /// The world-unit displacements the file's values 0 and 1 stand for
    /// (a baker's own normalization); overrides `encoding`.
    pub range: Option<[f64; 2]>,
    /// The file's first row is `v = 0`.
    pub flip_v: bool,
    /// The map's positive direction is inward.
    pub negate: bool,
    /// The map was baked ignoring back faces.
    pub cull_backfaces: bool,
}

impl VerifyOptions {
    /// `profile`'s bounds for a map baked with `max_dist`, read as its file
    /// says (PNG normalized, EXR raw; first row at `v = 1`; positive
    /// outward), every face seen: the options a caller changes from.
    #[must_use]
    pub fn new(profile: Profile, max_dist: f64) -> VerifyOptions {
        VerifyOptions {
            profile,
            tolerance: None,
            min_agree: None,
            max_dist,
            encoding: None,
            range: None,
            flip_v: false,
            negate: false,
            cull_backfaces: false,
        }
    }
}

/// One reading of the file: its conventions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Reading {
    /// The value encoding.
    pub encoding: Encoding,
    /// The displacements values 0 and 1 stand for, where given: a value
    /// `v` is `lo + v (hi - lo)`, whatever the encoding.
    pub range: Option<[f64; 2]>,
    /// Rows read bottom first.
    pub flip_v: bool,
    /// Sign flipped.
    pub negate: bool,
}

impl Reading {
    /// How the file was read, in words, with the options that read it so.
    #[must_use]
    pub fn describe(&self) -> String {
        let mut parts = vec![match (self.range, self.encoding) {
            (Some([lo, hi]), _) => format!("values 0 and 1 as {lo} and {hi} (--range)"),
            (None, Encoding::Raw) => "world units (--encoding raw)".into(),
            (None, Encoding::Normalized) => "[0, 1] as [-D, D] (--encoding normalized)".into(),
        }];
        if self.flip_v {
            parts.push("the first row at v = 0 (--flip-v)".into());
        }
        if self.negate {
            parts.push("negated (--negate)".into());
        }
        parts.join(", ")
    }
}

/// A texel that differs much.
#[derive(Clone, Debug, Serialize)]
pub struct Worst {
    /// Column.
    pub x: u32,
    /// Row (0 at the top, `v = 1`).
    pub y: u32,
    /// The reference's displacement.
    pub reference: f64,
    /// The map's, as read.
    pub map: f64,
    /// `|map - reference| / D`.
    pub diff: f64,
    /// The owning low triangle.
    pub low_triangle: u32,
    /// The reference's winning high triangle.
    pub high_triangle: u32,
}

/// One UV island: a connected set of owned texels.
#[derive(Clone, Debug, Serialize)]
pub struct Island {
    /// Its index, by first texel in row order.
    pub index: usize,
    /// A low triangle in it.
    pub low_triangle: u32,
    /// Its first texel, `(x, y)`.
    pub first: (u32, u32),
    /// Owned texels.
    pub texels: u64,
    /// Texels compared.
    pub compared: u64,
    /// Of those, within the tolerance.
    pub agree: u64,
    /// Texels inside the island (their four neighbours owned) where the
    /// reference hits.
    pub inside: u64,
    /// Of those, the texels where the map has no value.
    pub inside_missing: u64,
    /// Whether the island meets the per-island share, of its compared
    /// texels within the tolerance and of its inside texels with a value
    /// (islands below [`ISLAND_TEXELS`] always do).
    pub within_bounds: bool,
}

/// Texels by who has a value.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Coverage {
    /// The reference hits, the map has a value.
    pub both: u64,
    /// The reference hits, the map's mask says it has none.
    pub only_reference: u64,
    /// The map's mask says it has a value, the reference misses.
    pub only_map: u64,
    /// The reference misses and the file has no mask to say: not judged.
    pub reference_misses_unjudged: u64,
    /// Not owned by any low triangle (padding lives there): not judged.
    pub unowned: u64,
    /// Texels the reference hits inside UV islands (their four
    /// neighbours owned), where whether a texel is covered does not
    /// hang on a rasterizer's convention at an edge.
    pub inside: u64,
    /// Of those, the texels where the map has no value: judged under
    /// every profile, so that a map lacking islands cannot pass on the
    /// texels it has.
    pub inside_missing: u64,
}

/// The verdict on a map (`verify.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    /// Within the profile's bounds, overall and on every island.
    pub within_bounds: bool,
    /// The map's width in texels: the reference's, at the map's size.
    pub width: u32,
    /// The map's height in texels.
    pub height: u32,
    /// Share of the compared texels within the tolerance.
    pub agree: f64,
    /// Texels compared.
    pub compared: u64,
    /// The tolerance, a fraction of `D`.
    pub tolerance: f64,
    /// The least overall share.
    pub min_agree: f64,
    /// The least share per island of [`ISLAND_TEXELS`] or more.
    pub min_island_agree: f64,
    /// The profile.
    pub profile: Profile,
    /// `D`.
    pub max_dist: f64,
    /// How the file was read.
    pub reading: Reading,
    /// Who has a value where.
    pub coverage: Coverage,
    /// The 99.9th percentile of `|d| / D` over the compared texels.
    pub p999: f64,
    /// The largest `|d| / D`.
    pub max: f64,
    /// The texels that differ most (20 at most).
    pub worst: Vec<Worst>,
    /// Islands, those holding most of the disagreement first.
    pub islands: Vec<Island>,
    /// Islands that fail their share.
    pub failed_islands: usize,
    /// Another reading that agrees far better, if one does, naming the
    /// options: the usual first mistake is a convention.
    pub hint: Option<String>,
    /// What fails, in words.
    pub failures: Vec<String>,
    /// Per texel, as RGB: grey within, magenta beyond, blue only the
    /// reference, cyan only the map, black not judged.
    #[serde(skip)]
    pub picture: Vec<u8>,
    /// The map as read, in world units (NaN where it has no value).
    #[serde(skip)]
    pub read: Vec<f32>,
    /// The reference's displacements (NaN where it misses).
    #[serde(skip)]
    pub reference: Vec<f32>,
}

impl Verdict {
    /// The names of the files [`Verdict::files`] makes.
    pub const FILES: [&'static str; 3] = ["verify.json", "diff.png", "report.html"];

    /// The files of a verdict as one set: `verify.json`, `diff.png` and
    /// `report.html` ([`Verdict::FILES`]).
    ///
    /// # Errors
    /// When one cannot be encoded.
    pub fn files(&self, dir: &Path, title: &str) -> Result<crate::OutputSet> {
        let [json, diff, page] = Self::FILES;
        let mut files = crate::OutputSet::new();
        files.add(json, crate::json_bytes(&dir.join(json), self)?);
        files.encode(
            dir,
            diff,
            crate::encode_png_rgb(self.width, self.height, &self.picture),
        )?;
        files.add(page, crate::verify_page(self, title).into_bytes());
        Ok(files)
    }

    /// One line for a person: the share, the differences, the islands and
    /// the verdict.
    #[must_use]
    pub fn summary(&self, name: &str) -> String {
        let verdict = if self.within_bounds {
            "within bounds".to_string()
        } else {
            format!("OUT OF BOUNDS ({})", self.failures.join("; "))
        };
        format!(
            "{name}: {:.3}% of {} compared texels within {} D ({:?} profile), p99.9 {:.3e} D, max {:.3e} D, {} of {} islands out: {verdict}",
            100.0 * self.agree,
            self.compared,
            self.tolerance,
            self.profile,
            self.p999,
            self.max,
            self.failed_islands,
            self.islands.len(),
        )
    }
}

/// The file's values as displacements under `reading`, row 0 at the top.
fn displacements(file: &MapFile, reading: Reading, d: f64) -> Vec<f32> {
    let (w, h) = (file.width as usize, file.height as usize);
    let mut out = vec![f32::NAN; w * h];
    for y in 0..h {
        let src = if reading.flip_v { h - 1 - y } else { y };
        for x in 0..w {
            let t = src * w + x;
            if file.mask.as_ref().is_some_and(|m| !m[t]) {
                continue;
            }
            let v = file.values[t] as f64;
            let mut disp = match (reading.range, reading.encoding) {
                (Some([lo, hi]), _) => lo + v * (hi - lo),
                (None, Encoding::Raw) => v,
                (None, Encoding::Normalized) => (2.0 * v - 1.0) * d,
            };
            if reading.negate {
                disp = -disp;
            }
            out[y * w + x] = disp as f32;
        }
    }
    out
}

/// The share of texels where the reference hits and the map has a value
/// that agree within `tol` (a fraction of `D`).
fn share(reference: &TexelMap, read: &[f32], tol: f64) -> f64 {
    share_by(|t| reference.displacement(t), read, reference.max_dist, tol)
}

/// [`share`] against the reference's displacement `at(t)` of each texel.
fn share_by(at: impl Fn(usize) -> Option<f64>, read: &[f32], d: f64, tol: f64) -> f64 {
    let (mut n, mut ok) = (0u64, 0u64);
    for (t, &m) in read.iter().enumerate() {
        if let (Some(r), false) = (at(t), m.is_nan()) {
            n += 1;
            ok += u64::from(within(r, m, d, tol));
        }
    }
    if n == 0 {
        0.0
    } else {
        ok as f64 / n as f64
    }
}

/// Whether the map's value agrees with the reference: the same `f32` bits
/// at tolerance 0 (the exact profile), else within `tol D`.
fn within(reference: f64, map: f32, d: f64, tol: f64) -> bool {
    if tol == 0.0 {
        (reference as f32).to_bits() == map.to_bits() || (reference == 0.0 && map == 0.0)
    } else {
        (reference - map as f64).abs() <= tol * d
    }
}

/// The UV islands of a map: connected (4-neighbour) sets of owned texels;
/// per texel its island, `usize::MAX` where unowned.
fn islands(owner: &[u32], w: usize, h: usize) -> (Vec<usize>, Vec<usize>) {
    let mut island = vec![usize::MAX; w * h];
    let mut firsts = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if owner[start] == NONE || island[start] != usize::MAX {
            continue;
        }
        let id = firsts.len();
        firsts.push(start);
        island[start] = id;
        stack.push(start);
        while let Some(t) = stack.pop() {
            let (x, y) = (t % w, t / w);
            let near = [
                (x > 0).then(|| t - 1),
                (x + 1 < w).then(|| t + 1),
                (y > 0).then(|| t - w),
                (y + 1 < h).then(|| t + w),
            ];
            for u in near.into_iter().flatten() {
                if owner[u] != NONE && island[u] == usize::MAX {
                    island[u] = id;
                    stack.push(u);
                }
            }
        }
    }
    (island, firsts)
}

impl Baker {
    /// Judges `file` against the CPU reference at its size (SPEC 9, the
    /// `verify` row).
    ///
    /// # Errors
    /// [`Error::InvalidParams`] for a range that is not two different
    /// finite numbers; as [`Baker::bake`], for the reference.
    pub fn verify(&self, file: &MapFile, opts: &VerifyOptions) -> Result<Verdict> {
        if let Some([lo, hi]) = opts.range {
            if !(lo.is_finite() && hi.is_finite() && lo != hi) {
                return Err(Error::InvalidParams(format!(
                    "range {lo} {hi}: the displacements of values 0 and 1 must be two different finite numbers"
                )));
            }
        }
        let mut params = BakeParams::new(file.width, file.height, opts.max_dist);
        params.cull_backfaces = opts.cull_backfaces;
        let reference = self.bake(&params)?.map;
        let (tol0, agree0, island_agree) = opts.profile.bounds();
        let tol = opts.tolerance.unwrap_or(tol0);
        let min_agree = opts.min_agree.unwrap_or(agree0);
        let reading = Reading {
            encoding: opts.encoding.unwrap_or(if file.holds_fractions() {
                Encoding::Normalized
            } else {
                Encoding::Raw
            }),
            range: opts.range,
            flip_v: opts.flip_v,
            negate: opts.negate,
        };
        let read = displacements(file, reading, opts.max_dist);
        let bounds = JudgeBounds {
            tol,
            min_agree,
            island_agree,
            profile: opts.profile,
        };
        let mut v = judge(&reference, file, read, reading, bounds);
        let rounding = file.samples.rounding(reading, opts.max_dist);
        if !v.within_bounds && rounding > tol * opts.max_dist {
            v.failures.push(format!(
                "the file's {} samples, read so, hold a displacement only to within {:.2e} D, more than the tolerance of {tol} D: --tolerance {:.1e} allows for that rounding",
                file.samples.describe(),
                rounding / opts.max_dist,
                // Rounded to two digits, still above the rounding.
                (rounding / opts.max_dist * 1.1).max(tol)
            ));
        }
        v.hint = hint(&reference, file, (reading, &v.read), tol, v.agree);
        if let Some(h) = &v.hint {
            v.failures.push(h.clone());
        } else if v.values_out() && opts.profile != Profile::Exact {
            // (The exact profile asks for bits, not for a convention.)
            let grid = self.another_grid(&params, &reference, &v.read, tol);
            v.failures
                .extend(grid.or_else(|| another_projection(&reference, &v.read, tol)));
        }
        if !v.within_bounds {
            let overlapped = self.low_setup(file.width, file.height).overlapped();
            v.failures
                .extend(where_uvs_overlap(&reference, &overlapped, &v.read, tol));
        }
        Ok(v)
    }
}

impl Verdict {
    /// Whether the values the map has are out of bounds, overall or on an
    /// island, whatever the texels it lacks: what the notes on how the
    /// values came about explain.
    fn values_out(&self) -> bool {
        let short = |i: &Island| i.values_short(self.min_island_agree);
        self.compared > 0 && (self.agree < self.min_agree || self.islands.iter().any(short))
    }
}

impl Island {
    /// Judged (of [`ISLAND_TEXELS`] or more), and fewer than `share` of
    /// its compared texels within the tolerance.
    fn values_short(&self, share: f64) -> bool {
        self.texels >= ISLAND_TEXELS
            && self.compared > 0
            && (self.agree as f64 / self.compared as f64) < share
    }

    /// Judged, and a value on fewer than `share` of the texels inside it
    /// that the reference hits.
    fn coverage_short(&self, share: f64) -> bool {
        self.texels >= ISLAND_TEXELS && 1.0 - lacking(self.inside_missing, self.inside) < share
    }
}

/// The share of `inside` texels the map lacks (`missing` of them); 0 where
/// there are none.
fn lacking(missing: u64, inside: u64) -> f64 {
    missing as f64 / inside.max(1) as f64
}

/// Where most of the compared texels beyond the tolerance lie where low
/// triangles overlap in UV: SPEC 4's owner (the lowest index) against
/// another baker's choice (often the last drawn), which is a convention
/// the file cannot show. Says how many, and the share that agrees
/// without them; the verdict stands.
fn where_uvs_overlap(
    reference: &TexelMap,
    overlapped: &[bool],
    read: &[f32],
    tol: f64,
) -> Option<String> {
    let d = reference.max_dist;
    let (mut beyond, mut beyond_there, mut there, mut compared, mut agree) = (0u64, 0, 0, 0, 0);
    for (t, (&m, &o)) in read.iter().zip(overlapped).enumerate() {
        // The texels `share` and the verdict compare.
        let (Some(r), false) = (reference.displacement(t), m.is_nan()) else {
            continue;
        };
        let ok = within(r, m, d, tol);
        there += u64::from(o);
        beyond += u64::from(!ok);
        beyond_there += u64::from(!ok && o);
        compared += u64::from(!o);
        agree += u64::from(!o && ok);
    }
    (beyond_there > 0 && 2 * beyond_there >= beyond).then(|| {
        format!(
            "{beyond_there} of the {beyond} compared texels beyond the tolerance lie where two or more low triangles cover the texel's centre (overlapping UVs; {there} such texels compared): SPEC 4 gives each to the lowest-indexed of them, and a baker that gives it to another differs there; without them, {:.3}% of the other {compared} agree",
            100.0 * agree as f64 / compared.max(1) as f64
        )
    })
}

/// A texel grid a baker may sample on instead of SPEC 1's centres: texel
/// `(x, y)` sampled at `u = (x + cu) / W` and `v = 1 - (y + cv) / H`, or,
/// where `ends`, at `u = x / (W - 1)` and `v = 1 - y / (H - 1)` (the first
/// and last texels' samples on the map's edges); where `sub` is more than
/// 1, the mean of `sub x sub` samples spread evenly over the texel around
/// that point (antialiasing by supersampling).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Grid {
    cu: f64,
    cv: f64,
    ends: bool,
    sub: u32,
}

impl Grid {
    /// SPEC 1's grid.
    const CENTRES: Grid = Grid {
        cu: 0.5,
        cv: 0.5,
        ends: false,
        sub: 1,
    };

    /// The grids tried: a half or a whole texel off each way (those whole
    /// texels off both ways by moving the reference's texels, the others
    /// by baking it again), the grid with samples on the edges, and 2 x 2
    /// and 4 x 4 samples a texel.
    fn others() -> Vec<Grid> {
        let mut grids = Vec::new();
        for step in [0.5, 1.0] {
            for du in [-step, 0.0, step] {
                for dv in [-step, 0.0, step] {
                    if (du, dv) != (0.0, 0.0) {
                        grids.push(Grid {
                            cu: 0.5 + du,
                            cv: 0.5 + dv,
                            ..Grid::CENTRES
                        });
                    }
                }
            }
        }
        grids.push(Grid {
            ends: true,
            ..Grid::CENTRES
        });
        for sub in [2, 4] {
            grids.push(Grid {
                sub,
                ..Grid::CENTRES
            });
        }
        grids
    }

    /// Whole texels off both ways: the reference's texel `(x - dx, y -
    /// dy)` is this grid's `(x, y)`.
    fn whole(self) -> Option<[i64; 2]> {
        let (du, dv) = (self.cu - 0.5, self.cv - 0.5);
        (!self.ends && self.sub == 1 && du.fract() == 0.0 && dv.fract() == 0.0)
            .then(|| [-du as i64, -dv as i64])
    }

    /// Where texel `(x, y)` is sampled, as a formula.
    fn describe(self) -> String {
        if self.ends {
            return "u = x / (W - 1), v = 1 - y / (H - 1)".into();
        }
        if self.sub > 1 {
            let k = self.sub;
            return format!(
                "u = (x + (i + 0.5) / {k}) / W, v = 1 - (y + (j + 0.5) / {k}) / H for i, j < {k}"
            );
        }
        let term = |c: f64, x: &str, n: &str| match c {
            0.0 => format!("{x} / {n}"),
            c if c < 0.0 => format!("({x} - {}) / {n}", -c),
            c => format!("({x} + {c}) / {n}"),
        };
        format!(
            "u = {}, v = 1 - {}",
            term(self.cu, "x", "W"),
            term(self.cv, "y", "H")
        )
    }

    /// What the grid says of the map's baker.
    fn cause(self) -> &'static str {
        match (self.ends, self.sub, self.whole()) {
            (true, _, _) => "its baker puts the first and last texels' samples on the map's edges (a grid of W - 1 steps), not at the texels' centres",
            (_, 2.., _) => "its baker averages several samples a texel (antialiasing): bake with one sample a texel, at its centre, to judge it",
            (_, _, Some(_)) => "its texels lie a whole texel off: rows or columns moved where the file was made or written (a flip off by one?)",
            _ => "its baker samples half a texel off the texels' centres (a convention of texel corners)",
        }
    }

    /// The move of a low UV that makes the reference's texel centres
    /// sample this grid's points: `uv` such that the centre at `c` meets
    /// the surface where the grid samples.
    fn moved(self, [w, h]: [f64; 2]) -> impl Fn([f32; 2]) -> [f32; 2] {
        let axis = move |n: f64, c: f64| -> (f64, f64) {
            if self.ends {
                // Centre (x + 0.5) / n to x / (n - 1).
                ((n - 1.0) / n, 0.5 / n)
            } else {
                (1.0, (0.5 - c) / n)
            }
        };
        let (au, bu) = axis(w, self.cu);
        let (av, mut bv) = axis(h, self.cv);
        if !self.ends {
            // v runs up, rows down: a sample further down is at a lower v.
            bv = -bv;
        }
        move |[u, v]: [f32; 2]| {
            [
                (au * f64::from(u) + bu) as f32,
                (av * f64::from(v) + bv) as f32,
            ]
        }
    }
}

impl Baker {
    /// Where a map out of bounds agrees far better with the reference
    /// sampled on another texel grid than SPEC 1's centres ([`Grid`]): a
    /// baker or a writer off by half a texel or a whole one, or averaging
    /// samples. Each grid but the whole-texel shifts bakes the reference
    /// again (at the map's size, or `sub` times it), where memory allows;
    /// only for a map out of bounds.
    fn another_grid(
        &self,
        params: &BakeParams,
        reference: &TexelMap,
        read: &[f32],
        tol: f64,
    ) -> Option<String> {
        let tol = tol.max(1e-3);
        let d = reference.max_dist;
        let base = share(reference, read, tol);
        let size = [f64::from(params.width), f64::from(params.height)];
        // Nine bakes of the map's size and more: up to 4096 x 4096 (a few
        // seconds at that size here).
        if size[0] * size[1] > SUPERSAMPLED_TEXELS as f64 {
            return None;
        }
        let memory = crate::available_memory() / 2;
        let (best, grid) = Grid::others()
            .into_iter()
            .filter_map(|g| {
                if let Some(by) = g.whole() {
                    return Some((shifted_share(reference, read, by, tol), g));
                }
                let mut p = params.clone();
                (p.width, p.height) = (params.width * g.sub, params.height * g.sub);
                // Supersampled up to 4096 x 4096 samples (2 x 2 of a 2048
                // map, 4 x 4 of a 1024 one): a second at most here.
                if g.sub > 1 && u64::from(p.width) * u64::from(p.height) > SUPERSAMPLED_TEXELS {
                    return None;
                }
                p.check_memory(memory).ok()?;
                let map = self.bake_moved(&p, g.moved(size));
                let s = if g.sub == 1 {
                    share(&map, read, tol)
                } else {
                    let mean = box_mean(&map, g.sub);
                    share_by(|t| (!mean[t].is_nan()).then_some(mean[t]), read, d, tol)
                };
                Some((s, g))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))?;
        // Far better: at least half, and a quarter of the texels out at
        // the centres out at most, a hundredth more in.
        if best < 0.5 || 4.0 * (1.0 - best) > 1.0 - base || best < base + 0.01 {
            return None;
        }
        let how = match grid.sub {
            1 => format!("at {}", grid.describe()),
            k => format!("{k} x {k} times a texel and averaged ({})", grid.describe()),
        };
        Some(format!(
            "the map agrees far better with the reference sampled {how} than at SPEC 1's texel centres, {}: {:.1}% within {tol} D against {:.1}%; {}",
            Grid::CENTRES.describe(),
            100.0 * best,
            100.0 * base,
            grid.cause()
        ))
    }
}

/// The most texels of a map that [`Baker::another_grid`] looks at, and
/// the most samples a supersampled grid of it bakes.
const SUPERSAMPLED_TEXELS: u64 = 4096 * 4096;

/// Per texel of a map `k` times smaller each way than `fine`, the mean of
/// the displacements of its `k x k` texels of `fine` that hit, in row
/// order; NaN where none does.
fn box_mean(fine: &TexelMap, k: u32) -> Vec<f64> {
    let (fw, k) = (fine.width as usize, k as usize);
    let (w, h) = (fw / k, fine.height as usize / k);
    let mut out = vec![f64::NAN; w * h];
    for (t, o) in out.iter_mut().enumerate() {
        let (x, y) = (t % w, t / w);
        let (mut sum, mut n) = (0.0, 0u32);
        for j in 0..k {
            for i in 0..k {
                if let Some(v) = fine.displacement((y * k + j) * fw + x * k + i) {
                    (sum, n) = (sum + v, n + 1);
                }
            }
        }
        if n > 0 {
            *o = sum / f64::from(n);
        }
    }
    out
}

/// [`share`] with the reference's texel `(x - dx, y - dy)` as the map's
/// `(x, y)`.
fn shifted_share(reference: &TexelMap, read: &[f32], [dx, dy]: [i64; 2], tol: f64) -> f64 {
    let (w, h) = (i64::from(reference.width), i64::from(reference.height));
    let at = |t: usize| {
        let (x, y) = (t as i64 % w - dx, t as i64 / w - dy);
        let inside = (0..w).contains(&x) && (0..h).contains(&y);
        inside
            .then(|| reference.displacement((y * w + x) as usize))
            .flatten()
    };
    share_by(at, read, reference.max_dist, tol)
}

/// Where a map out of bounds under every reading still agrees with the
/// reference to ten times the tolerance (at least `1e-2 D`) on nine texels
/// in ten: the same surface, measured another way, and what that usually
/// is. Blender's bake of the bunny along smooth normals agreed on 72% of
/// the texels within `1e-3 D` and on 98% within `1e-2 D`.
fn another_projection(reference: &TexelMap, read: &[f32], tol: f64) -> Option<String> {
    let loose = (10.0 * tol).max(1e-2);
    let near = share(reference, read, loose);
    (near >= 0.9).then(|| {
        format!(
            "{:.1}% of the compared texels agree within {loose} D, though not within {tol} D: the same surface, measured another way; the usual cause is a baker casting along the low mesh's interpolated (smooth) normals or a cage, where SPEC 5 projects along each low triangle's flat face normal: bake with face normals (flat shading); else the baker's precision (--tolerance)",
            100.0 * near
        )
    })
}

/// Another reading of the file that agrees far better than `reading`.
/// `read` is the map as `reading` gives it (already computed).
fn hint(
    reference: &TexelMap,
    file: &MapFile,
    (reading, read): (Reading, &[f32]),
    tol: f64,
    agree: f64,
) -> Option<String> {
    // Conventions are judged at the ray profile's tolerance at least: the
    // question is which reading the map was meant in, not its precision.
    let tol = tol.max(1e-3);
    let d = reference.max_dist;
    let base = share(reference, read, tol);
    // No reading can then agree by the fifth more asked below (a share is
    // at most 1): the readings are not made. Most maps judged are so.
    if base + 0.2 > 1.0 {
        return None;
    }
    let mut best: Option<(f64, Reading)> = None;
    for encoding in [Encoding::Raw, Encoding::Normalized] {
        for flip_v in [false, true] {
            for negate in [false, true] {
                let r = Reading {
                    encoding,
                    range: None,
                    flip_v,
                    negate,
                };
                if r == reading {
                    continue;
                }
                let s = share(reference, &displacements(file, r, d), tol);
                if best.is_none_or(|(b, _)| s > b) {
                    best = Some((s, r));
                }
            }
        }
    }
    for flip_v in [false, true] {
        let Some(range) = fitted_range(reference, file, flip_v, tol) else {
            continue;
        };
        let r = Reading {
            encoding: reading.encoding,
            range: Some(range),
            flip_v,
            negate: false,
        };
        let s = share(reference, &displacements(file, r, d), tol);
        // Only where the conventions above fall short: a fit always
        // agrees a little better than the reading it approximates.
        if best.is_none_or(|(b, _)| s > b + 0.01) {
            best = Some((s, r));
        }
    }
    let (s, r) = best?;
    if s < base + 0.2 || s < 0.5 {
        return None;
    }
    let flag = |on: bool, option: &str| {
        if on {
            format!("with {option}")
        } else {
            format!("without {option}")
        }
    };
    let mut opts = Vec::new();
    if r.flip_v != reading.flip_v {
        opts.push(flag(r.flip_v, "--flip-v"));
    }
    if r.negate != reading.negate {
        opts.push(flag(r.negate, "--negate"));
    }
    match (r.range, reading.range) {
        (Some([lo, hi]), _) => opts.push(format!("with --range {lo} {hi}")),
        (None, given) => {
            if given.is_some() {
                opts.push("without --range".into());
            }
            if r.encoding != reading.encoding || given.is_some() {
                opts.push(match r.encoding {
                    Encoding::Raw => "with --encoding raw".into(),
                    Encoding::Normalized => "with --encoding normalized".into(),
                });
            }
        }
    }
    let mut text = format!(
        "the map reads better another way: read {}, {:.1}% agree (against {:.1}% as read)",
        opts.join(" "),
        100.0 * s,
        100.0 * agree.max(base)
    );
    // A range symmetric about 0 is the normalized encoding of another D.
    if let Some([lo, hi]) = r
        .range
        .filter(|[lo, hi]| (lo + hi).abs() <= 1e-3 * (hi - lo).abs())
    {
        let other = six_digits(0.5 * (hi - lo).abs());
        text.push_str(&format!(
            "; a range of -{other} to {other} is the normalized encoding with D = {other}: was the map baked with --max-dist {other}?"
        ));
    }
    Some(text)
}

/// The range `[lo, hi]` (to six significant digits) that best maps the
/// file's values onto the reference's displacements, rows flipped where
/// `flip_v`: a least-squares line, fitted twice more on the texels within
/// `20 tol D` of the last (silhouettes and creases pull a plain fit off).
/// `None` where fewer than 16 texels or a single value are there.
fn fitted_range(reference: &TexelMap, file: &MapFile, flip_v: bool, tol: f64) -> Option<[f64; 2]> {
    let raw = Reading {
        encoding: Encoding::Raw,
        range: None,
        flip_v,
        negate: false,
    };
    let values = displacements(file, raw, reference.max_dist);
    // Each texel with a value in both, as (value, reference); not kept in
    // a list, which at 16384 texels a side would take gigabytes.
    let pairs = || {
        values
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_nan())
            .filter_map(|(t, &v)| Some((f64::from(v), reference.displacement(t)?)))
    };
    // About the means, so that values far from 0 with a small spread
    // (a normalized map near 0.5) keep their digits.
    let fit = |keep: &dyn Fn(f64, f64) -> bool| {
        let (mut n, mut sv, mut sr) = (0.0, 0.0, 0.0);
        for (v, r) in pairs().filter(|&(v, r)| keep(v, r)) {
            (n, sv, sr) = (n + 1.0, sv + v, sr + r);
        }
        let (mv, mr) = (sv / n, sr / n);
        let (mut vv, mut vr) = (0.0, 0.0);
        for (v, r) in pairs().filter(|&(v, r)| keep(v, r)) {
            (vv, vr) = (vv + (v - mv) * (v - mv), vr + (v - mv) * (r - mr));
        }
        (n >= 16.0 && vv > 0.0).then(|| {
            let a = vr / vv;
            (a, mr - a * mv)
        })
    };
    let near = 20.0 * tol * reference.max_dist;
    let mut line = fit(&|_, _| true)?;
    for _ in 0..2 {
        let (a, b) = line;
        line = fit(&|v, r| (a * v + b - r).abs() <= near).unwrap_or(line);
    }
    let (a, b) = line;
    let (lo, hi) = (b, a + b);
    // Both ends to one decimal step: six digits of the larger, and never
    // coarser than a tenth of the tolerance (which moves a displacement
    // by a twentieth of it at most), so that an end the fit puts at 1e-15
    // of the other reads 0, and the rounding costs no texel.
    let step = (1e-6 * lo.abs().max(hi.abs())).min(0.1 * tol * reference.max_dist);
    let (lo, hi) = (to_step(lo, step), to_step(hi, step));
    (lo.is_finite() && hi.is_finite() && lo != hi).then_some([lo, hi])
}

/// `x` rounded to a multiple of the power of ten at or below `step`, as a
/// hint prints it (`0`, never `-0`).
fn to_step(x: f64, step: f64) -> f64 {
    if !(step > 0.0 && step.is_finite() && x.is_finite()) {
        return x;
    }
    let digits = -step.log10().floor() as i32;
    // Divided by a power of ten rather than multiplied by its inverse,
    // which is not exact: `0.3`, not `0.30000000000000004`.
    let r = if digits >= 0 {
        let scale = 10f64.powi(digits);
        (x * scale).round() / scale
    } else {
        let scale = 10f64.powi(-digits);
        (x / scale).round() * scale
    };
    r + 0.0
}

/// `x` to six significant digits, as a hint prints it.
fn six_digits(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(5 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// The bounds a verdict applies.
#[derive(Clone, Copy, Debug)]
struct JudgeBounds {
    tol: f64,
    min_agree: f64,
    island_agree: f64,
    profile: Profile,
}

/// What the texel pass counts.
struct Counts {
    islands: Vec<Island>,
    coverage: Coverage,
    picture: Vec<u8>,
    diffs: Vec<f64>,
    worst: Vec<Worst>,
}

/// Each island's verdict, and what the islands that fail say: too few
/// of their compared texels within the tolerance, or a value on too few
/// of the texels inside them.
fn island_failures(islands: &mut [Island], island_agree: f64) -> Vec<String> {
    let mut failures = Vec::new();
    let (short, bare): (Vec<bool>, Vec<bool>) = islands
        .iter()
        .map(|i| (i.values_short(island_agree), i.coverage_short(island_agree)))
        .unzip();
    for (isl, (&short, &bare)) in islands.iter_mut().zip(short.iter().zip(&bare)) {
        isl.within_bounds = !short && !bare;
    }
    let first = |of: &[bool]| {
        of.iter()
            .position(|&f| f)
            .map(|k| (of.iter().filter(|&&f| f).count(), &islands[k]))
    };
    if let Some((n, first)) = first(&short) {
        failures.push(format!(
            "{n} UV islands below {:.1}% within the tolerance (the first: island {} at texel {:?}, low triangle {}, {} of {} texels)",
            100.0 * island_agree,
            first.index,
            first.first,
            first.low_triangle,
            first.agree,
            first.compared
        ));
    }
    if let Some((n, first)) = first(&bare) {
        failures.push(format!(
            "{n} UV islands with a value on fewer than {:.1}% of the texels inside them that the reference hits (the first: island {} at texel {:?}, low triangle {}, {} of {} without)",
            100.0 * island_agree,
            first.index,
            first.first,
            first.low_triangle,
            first.inside_missing,
            first.inside
        ));
    }
    failures
}

/// Compares the map as read with the reference.
fn judge(
    reference: &TexelMap,
    file: &MapFile,
    read: Vec<f32>,
    reading: Reading,
    b: JudgeBounds,
) -> Verdict {
    let JudgeBounds {
        tol,
        min_agree,
        island_agree,
        profile,
    } = b;
    let d = reference.max_dist;
    let Counts {
        mut islands,
        coverage: cov,
        picture,
        mut diffs,
        mut worst,
    } = count(reference, file, &read, tol);
    worst.sort_by(|a, b| b.diff.total_cmp(&a.diff));
    worst.truncate(20);
    let agreeing: u64 = islands.iter().map(|i| i.agree).sum();
    let compared = cov.both;
    let agree = if compared == 0 {
        0.0
    } else {
        agreeing as f64 / compared as f64
    };
    let mut failures = Vec::new();
    if compared == 0 {
        failures.push("nothing to compare: the map has no value where the reference hits".into());
    } else if agree < min_agree {
        failures.push(format!(
            "{:.3}% of the compared texels within {tol} D, fewer than {:.1}%",
            100.0 * agree,
            100.0 * min_agree
        ));
    }
    failures.extend(island_failures(&mut islands, island_agree));
    let failed_islands = islands.iter().filter(|i| !i.within_bounds).count();
    let lacks = lacking(cov.inside_missing, cov.inside);
    if 1.0 - lacks < min_agree {
        failures.push(format!(
            "the map has no value on {:.3}% of the texels inside UV islands that the reference hits ({} of {}), more than {:.1}%: skipped triangles or islands?",
            100.0 * lacks,
            cov.inside_missing,
            cov.inside,
            100.0 * (1.0 - min_agree)
        ));
    }
    if cov.only_reference + cov.only_map > 0 && profile != Profile::Ray {
        let n = cov.both + cov.only_reference + cov.only_map;
        let hit_share = cov.both as f64 / n as f64;
        if hit_share < min_agree {
            failures.push(format!(
                "the map and the reference have values on {:.3}% of the same texels",
                100.0 * hit_share
            ));
        }
    }
    // Islands holding most of the disagreement first.
    islands.sort_by_key(|i| std::cmp::Reverse(i.compared - i.agree + i.inside_missing));
    // The largest, and the 99.9th percentile as the sorted list's
    // element, found without sorting a million differences.
    let max = diffs.iter().copied().max_by(f64::total_cmp).unwrap_or(0.0);
    let p999 = match ((diffs.len() as f64 * 0.999).ceil() as usize).checked_sub(1) {
        Some(k) if k < diffs.len() => *diffs.select_nth_unstable_by(k, f64::total_cmp).1,
        _ => 0.0,
    };
    Verdict {
        within_bounds: failures.is_empty(),
        width: reference.width,
        height: reference.height,
        agree,
        compared,
        tolerance: tol,
        min_agree,
        min_island_agree: island_agree,
        profile,
        max_dist: d,
        reading,
        coverage: cov,
        p999,
        max,
        worst,
        islands,
        failed_islands,
        hint: None,
        failures,
        picture,
        read,
        reference: (0..reference.winner.len())
            .map(|t| reference.displacement(t).map_or(f32::NAN, |d| d as f32))
            .collect(),
    }
}

/// Whether owned texel `t`'s four neighbours are owned too: a texel whose
/// coverage no rasterizer's convention at an edge decides.
fn inside(owner: &[u32], t: usize, w: usize, h: usize) -> bool {
    let (x, y) = (t % w, t / w);
    x > 0
        && x + 1 < w
        && y > 0
        && y + 1 < h
        && [t - 1, t + 1, t - w, t + w]
            .iter()
            .all(|&u| owner[u] != NONE)
}

/// One pass over the texels: islands, coverage, the picture, the
/// differences and the texels beyond the tolerance.
fn count(reference: &TexelMap, file: &MapFile, read: &[f32], tol: f64) -> Counts {
    let (w, h) = (reference.width as usize, reference.height as usize);
    let d = reference.max_dist;
    let (island_of, firsts) = islands(&reference.owner, w, h);
    let mut islands: Vec<Island> = firsts
        .iter()
        .enumerate()
        .map(|(index, &t)| Island {
            index,
            low_triangle: reference.owner[t],
            first: ((t % w) as u32, (t / w) as u32),
            texels: 0,
            compared: 0,
            agree: 0,
            inside: 0,
            inside_missing: 0,
            within_bounds: true,
        })
        .collect();
    let mut cov = Coverage::default();
    let mut picture = vec![0u8; 3 * w * h];
    let mut diffs = Vec::new();
    let mut worst: Vec<Worst> = Vec::new();
    for t in 0..w * h {
        let colour: [u8; 3];
        let m = read[t];
        if reference.owner[t] == NONE {
            cov.unowned += 1;
            colour = [0, 0, 0];
        } else {
            let isl = &mut islands[island_of[t]];
            isl.texels += 1;
            let hit = reference.displacement(t);
            if hit.is_some() && inside(&reference.owner, t, w, h) {
                let missing = u64::from(m.is_nan());
                (isl.inside, isl.inside_missing) = (isl.inside + 1, isl.inside_missing + missing);
                (cov.inside, cov.inside_missing) = (cov.inside + 1, cov.inside_missing + missing);
            }
            match (hit, m.is_nan()) {
                (Some(r), false) => {
                    cov.both += 1;
                    isl.compared += 1;
                    let diff = (r - m as f64).abs() / d;
                    diffs.push(diff);
                    let ok = within(r, m, d, tol);
                    isl.agree += ok as u64;
                    colour = if ok { [96, 96, 96] } else { [255, 0, 255] };
                    if !ok {
                        worst.push(Worst {
                            x: (t % w) as u32,
                            y: (t / w) as u32,
                            reference: r,
                            map: m as f64,
                            diff,
                            low_triangle: reference.owner[t],
                            high_triangle: reference.winner[t],
                        });
                    }
                }
                (Some(_), true) => {
                    cov.only_reference += 1;
                    colour = [0, 96, 255];
                }
                (None, false) if file.mask.is_some() => {
                    cov.only_map += 1;
                    colour = [0, 255, 255];
                }
                (None, _) => {
                    cov.reference_misses_unjudged += 1;
                    colour = [40, 40, 40];
                }
            }
        }
        picture[3 * t..3 * t + 3].copy_from_slice(&colour);
    }
    Counts {
        islands,
        coverage: cov,
        picture,
        diffs,
        worst,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small heightfield pair's baker.
    fn heightfield_baker() -> Baker {
        let (high, low) = crate::samples::heightfield_pair(3, 12);
        Baker::new(
            crate::Pair::new(&high, &low).unwrap(),
            crate::TreeKind::Octree,
        )
    }

    /// The ray profile for a map of world units baked with `d`.
    fn ray_options(d: f64) -> VerifyOptions {
        VerifyOptions {
            encoding: Some(Encoding::Raw),
            ..VerifyOptions::new(Profile::Ray, d)
        }
    }

    /// A square map of `f32` values, without a mask.
    fn square_map(size: u32, values: Vec<f32>) -> MapFile {
        MapFile {
            width: size,
            height: size,
            values,
            mask: None,
            samples: Samples::F32,
        }
    }

    #[test]
    fn a_reading_is_described_by_its_options() {
        let mut r = Reading {
            encoding: Encoding::Raw,
            range: None,
            flip_v: false,
            negate: false,
        };
        assert_eq!(r.describe(), "world units (--encoding raw)");
        (r.encoding, r.flip_v, r.negate) = (Encoding::Normalized, true, true);
        assert_eq!(
            r.describe(),
            "[0, 1] as [-D, D] (--encoding normalized), the first row at v = 0 (--flip-v), negated (--negate)"
        );
        r.range = Some([-0.5, 2.0]);
        assert!(r
            .describe()
            .starts_with("values 0 and 1 as -0.5 and 2 (--range)"));
    }

    /// The reference, except where low triangles overlap in UV: there
    /// another value, as a baker that gives those texels to another
    /// triangle has. Out of bounds, and the overlaps named, with the
    /// share that agrees without them; the same change elsewhere is not
    /// put down to them.
    #[test]
    fn disagreement_where_uvs_overlap_is_named() {
        let baker = heightfield_baker();
        let (size, d) = (96, 0.2);
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let setup = baker.low_setup(size, size);
        let overlapped = setup.overlapped();
        // The owner map counts them its own way.
        assert_eq!(
            overlapped.iter().filter(|&&o| o).count() as u64,
            setup.overlap
        );
        let exact: Vec<f32> = (0..reference.winner.len())
            .map(|t| reference.displacement(t).map_or(f32::NAN, |v| v as f32))
            .collect();
        let hits = |o: bool| -> Vec<usize> {
            (0..exact.len())
                .filter(|&t| !exact[t].is_nan() && overlapped[t] == o)
                .collect()
        };
        let there = hits(true);
        assert!(there.len() > 100, "{}", there.len());
        let map_with = |texels: &[usize]| {
            let mut values = exact.clone();
            for &t in texels {
                values[t] += (0.5 * d) as f32;
            }
            square_map(size, values)
        };
        let opts = ray_options(d);
        let v = baker.verify(&map_with(&there), &opts).unwrap();
        assert!(!v.within_bounds);
        let said = v
            .failures
            .iter()
            .find(|f| f.contains("overlapping UVs"))
            .unwrap_or_else(|| panic!("{:?}", v.failures));
        assert!(
            said.starts_with(&format!("{n} of the {n} compared", n = there.len()))
                && said.contains("without them, 100.000%"),
            "{said}"
        );
        let elsewhere = &hits(false)[..there.len()];
        let v = baker.verify(&map_with(elsewhere), &opts).unwrap();
        assert!(!v.within_bounds);
        assert!(
            !v.failures.iter().any(|f| f.contains("overlapping UVs")),
            "{:?}",
            v.failures
        );
    }

    /// A raw map at half scale fits the range 0 to 2 (in world units), and
    /// the hint prints those ends as such, not the fit's `-1.7e-15`.
    #[test]
    fn a_fitted_range_is_printed_in_round_numbers() {
        let baker = heightfield_baker();
        let (size, d) = (96, 0.2);
        let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
        let values = (0..reference.winner.len())
            .map(|t| {
                reference
                    .displacement(t)
                    .map_or(f32::NAN, |v| 0.5 * v as f32)
            })
            .collect();
        let file = square_map(size, values);
        let opts = ray_options(d);
        let v = baker.verify(&file, &opts).unwrap();
        assert!(!v.within_bounds);
        let hint = v.hint.expect("a hint");
        assert!(
            hint.contains("read with --range 0 2, 100.0% agree"),
            "{hint}"
        );
        assert_eq!(to_step(-1.7e-15, 1e-6).to_bits(), 0.0f64.to_bits());
        assert_eq!(to_step(0.1 + 0.2, 1e-6).to_string(), "0.3");
        assert_eq!(to_step(1_234_567.0, 20.0), 1_234_570.0);
        assert_eq!(to_step(-0.000_050_049_34, 2e-6), -0.000_05);
    }

    #[test]
    fn the_default_channel_is_y_or_r_or_one_layers_own() {
        let pick = |names: &[&str]| {
            pick_channels(Path::new("m.exr"), "the file", names, (None, None)).map(|c| c.0)
        };
        let blender = [
            "ViewLayer.Combined.A",
            "ViewLayer.Combined.B",
            "ViewLayer.Combined.G",
        ];
        let with_r = [&blender[..], &["ViewLayer.Combined.R"]].concat();
        assert_eq!(pick(&with_r).unwrap(), 3);
        assert_eq!(pick(&["L.R", "Y"]).unwrap(), 1);
        assert_eq!(pick(&["L.Y", "L.R"]).unwrap(), 0);
        assert_eq!(pick(&["height"]).unwrap(), 0);
        // Two layers with an R, or an R that is not a layer's: no guess.
        for names in [&["A.R", "B.R"][..], &["XR", "G"], &blender] {
            let e = pick(names).unwrap_err().to_string();
            assert!(
                e.contains("no channel Y or R") && e.contains(names[0]),
                "{e}"
            );
        }
    }

    /// An 8 by 8 EXR of one `f32` channel `Y`, its windows then rewritten
    /// to `0..=x1` by `0..=y1` (the samples stay those of 8 by 8).
    fn exr_claiming(x1: i32, y1: i32) -> Vec<u8> {
        let bytes = crate::output::encode_exr(8, 8, &[0.5; 64]).unwrap();
        let mut out = bytes.clone();
        for name in [&b"dataWindow\0box2i\0"[..], &b"displayWindow\0box2i\0"[..]] {
            let at = bytes.windows(name.len()).position(|w| w == name).unwrap() + name.len();
            // The attribute's size (16), then x0, y0, x1, y1.
            out[at + 12..at + 16].copy_from_slice(&x1.to_le_bytes());
            out[at + 16..at + 20].copy_from_slice(&y1.to_le_bytes());
        }
        out
    }

    fn read(bytes: &[u8], memory: u64) -> Result<MapFile> {
        MapFile::from_bytes_within(Path::new("m"), bytes, (None, None), memory)
    }

    #[test]
    fn files_asking_for_more_than_there_is_are_refused_before_decoding() {
        let small = read(&exr_claiming(7, 7), 1 << 20).unwrap();
        assert_eq!((small.width, small.height), (8, 8));
        // 16384 by 16384 of f32: a gigabyte and more, from a file of 8x8.
        let err = read(&exr_claiming(16383, 16383), 256 << 20).unwrap_err();
        assert!(err.to_string().contains("more than the 256 MiB"), "{err}");
        let err = read(&exr_claiming(16384, 7), u64::MAX).unwrap_err();
        assert!(err.to_string().contains("width 16385 is outside"), "{err}");

        // Tiles far wider than the image: each is decoded whole.
        let mut tiled = std::io::Cursor::new(Vec::new());
        {
            use exr::prelude::*;
            let ch = SpecificChannels::build()
                .with_channel("Y")
                .with_pixel_fn(|_: Vec2<usize>| (0.5f32,));
            let mut encoding = Encoding::UNCOMPRESSED;
            encoding.blocks = Blocks::Tiles(Vec2(8, 8));
            let layer = Layer::new((8, 8), LayerAttributes::named("d"), encoding, ch);
            Image::from_layer(layer)
                .write()
                .to_buffered(&mut tiled)
                .unwrap();
        }
        let mut tiled = tiled.into_inner();
        assert!(read(&tiled, 1 << 20).is_ok());
        let name = b"tiles\0tiledesc\0";
        let at = tiled.windows(name.len()).position(|w| w == name).unwrap() + name.len();
        // The attribute's size (9), then the tile's width.
        tiled[at + 4..at + 8].copy_from_slice(&(1u32 << 24).to_le_bytes());
        let err = read(&tiled, 256 << 20).unwrap_err();
        assert!(err.to_string().contains("more than the 256 MiB"), "{err}");

        let mut png = std::io::Cursor::new(Vec::new());
        image::DynamicImage::ImageRgba16(image::ImageBuffer::new(64, 64))
            .write_to(&mut png, image::ImageFormat::Png)
            .unwrap();
        let png = png.into_inner();
        assert!(read(&png, 1 << 20).is_ok());
        // 64 x 64 x (8 + 4) bytes.
        let err = read(&png, 40_000).unwrap_err();
        assert!(err.to_string().contains("needs 1 MiB"), "{err}");
    }
}
