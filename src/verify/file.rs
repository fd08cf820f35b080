//! Reading the map to judge: an OpenEXR, PNG or TIFF file, the channel
//! that holds the displacement and the one that says where it has a
//! value, each size checked against the memory there is before decoding.

use std::path::Path;

use serde::Serialize;

use super::{Encoding, Reading};
use crate::error::{Error, Result};
use crate::limits::MAX_SIZE;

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
    pub(super) fn describe(self) -> String {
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
    pub(super) fn rounding(self, reading: Reading, d: f64) -> f64 {
        // World units per unit of the stored value, and the largest
        // stored value: 1 for a fraction of a range, `d` for world units.
        let (scale, largest) = match (reading.range, reading.encoding) {
            (Some([lo, hi]), _) => ((hi - lo).abs(), 1.0),
            (None, Encoding::Raw) => (1.0, d),
            (None, Encoding::Normalized) => (2.0 * d, 1.0),
        };
        // A step between stored values, decoded from sRGB, grows by the
        // curve's slope: at most its steepest.
        let scale = if reading.srgb {
            scale * super::SRGB_STEEPEST
        } else {
            scale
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

#[cfg(test)]
mod tests {
    use super::*;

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
