//! The encoders of a bake's images: the 16-bit PNG and OpenEXR (run
//! lengths by default), each in parallel by blocks of rows, with the bytes
//! of the `png` and `exr` crates' own files.

use rayon::prelude::*;

/// The 16-bit PNG value of a displacement (SPEC 8):
/// `round((d + D) / (2 D) * 65535)`, clamped to the range.
#[must_use]
#[inline(always)]
pub fn png16_value(d: f32, max_dist: f64) -> u16 {
    let x = (d as f64 + max_dist) / (2.0 * max_dist) * 65535.0;
    // `x.round()` (half away from zero) and the clamp without the library
    // call or branches, so that a row's values convert in vectors: `max`
    // takes a NaN x to 0, and between 0 and 65535 the truncation and the
    // fraction it leaves are exact.
    #[allow(clippy::manual_clamp)] // `clamp` would keep a NaN
    let x = x.max(0.0).min(65535.0);
    // SAFETY: `x` is a number in `0..=65535` (a NaN became 0 above), so
    // the truncation is exact; unchecked (and to `i32`, not `u32`) it is
    // one vector instruction for four values, where the checked cast
    // converts one at a time.
    let t = unsafe { x.to_int_unchecked::<i32>() };
    (t + i32::from(x - f64::from(t) >= 0.5)) as u16
}

/// A row of displacements as 16-bit PNG samples, big-endian
/// ([`png16_value`] each, in 256-bit vectors where the processor has them).
pub(super) fn png16_row(values: &[f32], max_dist: f64, out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2.
        return unsafe { png16_row_avx2(values, max_dist, out) };
    }
    png16_row_with(values, max_dist, out);
}

/// [`png16_row`] in 256-bit vectors: the same operations on each value.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn png16_row_avx2(values: &[f32], max_dist: f64, out: &mut [u8]) {
    png16_row_with(values, max_dist, out);
}

#[inline(always)]
fn png16_row_with(values: &[f32], max_dist: f64, out: &mut [u8]) {
    for (o, &d) in out.chunks_exact_mut(2).zip(values) {
        o.copy_from_slice(&png16_value(d, max_dist).to_be_bytes());
    }
}

/// How the displacement EXR is compressed. All are lossless and in the
/// base OpenEXR specification, so every reader takes them.
///
/// The default is RLE: on the bunny at 2048 (16 rings of padding) it
/// writes 9.9 MB in about 13 ms on two cores (criterion `exr_rle_2048`),
/// where the uncompressed 16.8 MB take 3 ms and ZIP's 9.1 MB 165 ms: a
/// map is mostly empty texels and padding, which run lengths catch. Noisy
/// maps without empty space compress better with ZIP or PIZ.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ExrCompression {
    /// None: the largest file, the fastest to write and read.
    None,
    /// ZIP over blocks of 16 scanlines, compressed in parallel by block.
    Zip,
    /// PIZ (wavelet): smaller than ZIP on noisy float data, slower.
    Piz,
    /// Run lengths: fast, good on maps that are mostly empty.
    #[default]
    Rle,
}

impl ExrCompression {
    fn encoding(self) -> exr::prelude::Encoding {
        use exr::prelude::*;
        let compression = match self {
            ExrCompression::None => Compression::Uncompressed,
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Piz => Compression::PIZ,
            ExrCompression::Rle => Compression::RLE,
        };
        Encoding {
            compression,
            blocks: Blocks::ScanLines,
            line_order: LineOrder::Increasing,
        }
    }
}

/// Encodes a single-channel `f32` image as OpenEXR (channel `Y`) with the
/// default compression.
///
/// # Errors
/// When the encoder fails.
pub fn encode_exr(width: u32, height: u32, data: &[f32]) -> Result<Vec<u8>, String> {
    encode_exr_with(width, height, data, ExrCompression::default())
}

/// Encodes a single-channel `f32` image as OpenEXR (channel `Y`) with the
/// given compression.
///
/// # Errors
/// When the encoder fails.
pub fn encode_exr_with(
    width: u32,
    height: u32,
    data: &[f32],
    compression: ExrCompression,
) -> Result<Vec<u8>, String> {
    encode_exr_channel(width, height, "displacement", data, compression.encoding())
}

/// Encodes a single-channel `u32` image as OpenEXR (channel `Y`); used for
/// the owner and winner maps, with `u32::MAX` for none.
///
/// # Errors
/// When the encoder fails.
pub fn encode_exr_u32(
    width: u32,
    height: u32,
    name: &str,
    data: &[u32],
) -> Result<Vec<u8>, String> {
    encode_exr_channel(
        width,
        height,
        name,
        data,
        exr::prelude::Encoding::SMALL_LOSSLESS,
    )
}

/// The samples the EXR encoders take, as the bytes a block holds them in.
trait ExrSample: exr::prelude::IntoSample + Copy + Sync {
    fn ne_bytes(self) -> [u8; 4];
    fn le_bytes(self) -> [u8; 4];
}

impl ExrSample for f32 {
    fn ne_bytes(self) -> [u8; 4] {
        self.to_ne_bytes()
    }
    fn le_bytes(self) -> [u8; 4] {
        self.to_le_bytes()
    }
}

impl ExrSample for u32 {
    fn ne_bytes(self) -> [u8; 4] {
        self.to_ne_bytes()
    }
    fn le_bytes(self) -> [u8; 4] {
        self.to_le_bytes()
    }
}

/// Raw bytes of blocks compressed at once by [`encode_exr_channel`]:
/// enough to share among the threads, little to hold.
const EXR_GROUP_BYTES: usize = 1 << 20;

/// One channel `Y` of samples in a layer called `name`. The headers are
/// the ones the `exr` crate's own image writer makes (the file is the same
/// bytes, `exr_blocks_compressed_in_parallel_are_the_crates_own_file`);
/// the blocks are cut straight from `data` and compressed in parallel on
/// the program's pool, in groups, then written in order; RLE by
/// [`super::exr_rle`], the others by the crate.
fn encode_exr_channel<T: ExrSample>(
    width: u32,
    height: u32,
    name: &str,
    data: &[T],
    encoding: exr::prelude::Encoding,
) -> Result<Vec<u8>, String> {
    use exr::block::writer::ChunksWriter;
    use exr::block::UncompressedBlock;
    use exr::prelude::*;
    let rle = encoding.compression == Compression::RLE;
    let (w, h) = (width as usize, height as usize);
    if data.len() != w * h {
        return Err("buffer size does not match the image".into());
    }
    let channels = SpecificChannels::build()
        .with_channel("Y")
        .with_pixel_fn(|p: Vec2<usize>| (data[p.y() * w + p.x()],));
    let layer = Layer::new((w, h), LayerAttributes::named(name), encoding, channels);
    let headers = Image::from_layer(layer).write().infer_meta_data();
    let mut bytes = std::io::Cursor::new(output_buffer(4 * w * h));
    exr::block::write(&mut bytes, headers, true, |meta, writer| {
        let blocks: Vec<_> = meta.enumerate_ordered_header_block_indices().collect();
        let block_bytes = 4 * w * blocks.first().map_or(1, |b| b.1.pixel_size.height());
        let group = (EXR_GROUP_BYTES / block_bytes.max(1)).max(2);
        for part in blocks.chunks(group) {
            let chunks: Vec<_> = part
                .par_iter()
                .map(|&(_, index)| {
                    // A scanline block spans the whole width.
                    let y = index.pixel_position.y();
                    let rows = &data[y * w..(y + index.pixel_size.height()) * w];
                    if rle {
                        return rle_chunk(index, rows, &meta.headers);
                    }
                    let data = rows.iter().flat_map(|v| v.ne_bytes()).collect();
                    UncompressedBlock { index, data }.compress_to_chunk(&meta.headers)
                })
                .collect();
            for (&(at, _), chunk) in part.iter().zip(chunks) {
                writer.write_chunk(at, chunk?)?;
            }
        }
        Ok(())
    })
    .map_err(|e| e.to_string())?;
    Ok(bytes.into_inner())
}

/// A scanline block under RLE, as the exr crate's `compress_to_chunk`
/// makes it, by [`super::exr_rle`]: the runs where they are smaller than
/// the samples, else the samples (little-endian).
fn rle_chunk<T: ExrSample>(
    index: exr::block::BlockIndex,
    rows: &[T],
    headers: &[exr::meta::header::Header],
) -> exr::error::Result<exr::block::chunk::Chunk> {
    use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
    let raw: Vec<u8> = rows.iter().flat_map(|v| v.le_bytes()).collect();
    let y = i32::try_from(index.pixel_position.y())
        .map_err(|_| exr::error::Error::Invalid("image too tall".into()))?;
    Ok(Chunk {
        layer_index: index.layer,
        compressed_block: CompressedBlock::ScanLine(CompressedScanLineBlock {
            y_coordinate: y + headers[index.layer].own_attributes.layer_position.y(),
            compressed_pixels_le: super::exr_rle::compress(&raw).unwrap_or(raw),
        }),
    })
}

/// An empty buffer for a file of about `raw` bytes of samples: room for
/// them uncompressed and for what an encoder adds, so that the file is
/// written once in place rather than copied each time a growing buffer
/// moves (the room is only reserved; pages nobody writes cost nothing).
fn output_buffer(raw: usize) -> Vec<u8> {
    Vec::with_capacity(raw + raw / 64 + (64 << 10))
}

/// Encodes a 16-bit greyscale PNG.
///
/// # Errors
/// When the encoder fails.
pub fn encode_png16(width: u32, height: u32, data: &[u16]) -> Result<Vec<u8>, String> {
    if data.len() != width as usize * height as usize {
        return Err("buffer size does not match the image".into());
    }
    let row = (width as usize).max(1);
    encode_png16_rows(width, height, |y, out| {
        for (o, v) in out.chunks_exact_mut(2).zip(&data[y * row..(y + 1) * row]) {
            o.copy_from_slice(&v.to_be_bytes());
        }
    })
}

/// A 16-bit greyscale PNG whose row `y` of big-endian samples
/// `row_at(y, out)` writes: in parallel by bands of rows (`png16.rs`), the
/// same file as the crate's encoder, which is left the cases that one does
/// not cover.
pub(super) fn encode_png16_rows<F>(width: u32, height: u32, row_at: F) -> Result<Vec<u8>, String>
where
    F: Fn(usize, &mut [u8]) + Sync,
{
    if let Some(bytes) = super::png16::encode(width, height, &row_at) {
        return Ok(bytes);
    }
    let row = 2 * width as usize;
    let mut native = vec![0u8; row * height as usize];
    for (y, out) in native.chunks_exact_mut(row.max(1)).enumerate() {
        row_at(y, out);
        for pair in out.chunks_exact_mut(2) {
            let v = u16::from_be_bytes([pair[0], pair[1]]);
            pair.copy_from_slice(&v.to_ne_bytes());
        }
    }
    encode_png16_samples(width, height, &native)
}

/// The crate's encoder on samples as native-endian bytes (what it takes;
/// it writes them big-endian): the cases `png16.rs` leaves to it.
pub(crate) fn encode_png16_samples(
    width: u32,
    height: u32,
    samples: &[u8],
) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    if samples.len() != 2 * width as usize * height as usize {
        return Err("buffer size does not match the image".into());
    }
    let mut bytes = output_buffer(samples.len());
    // Fast deflate: the samples are the same, the file somewhat larger,
    // the encoding several times faster than the default level. Paeth on
    // every row: on the bunny's map at 2048 it writes a file no larger
    // than the adaptive choice per row (which mostly picks it) in two
    // thirds of the time (20 against 33 ms).
    image::codecs::png::PngEncoder::new_with_quality(
        &mut bytes,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Paeth,
    )
    .write_image(samples, width, height, image::ExtendedColorType::L16)
    .map_err(|e| e.to_string())?;
    Ok(bytes)
}

/// Encodes an 8-bit RGB PNG.
///
/// # Errors
/// When the encoder fails.
pub fn encode_png_rgb(width: u32, height: u32, data: &[u8]) -> Result<Vec<u8>, String> {
    let img = image::RgbImage::from_raw(width, height, data.to_vec())
        .ok_or("buffer size does not match the image")?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    Ok(bytes.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::NONE;

    /// The one channel an EXR of ours holds, read back.
    fn read_back(bytes: &[u8]) -> exr::prelude::FlatSamples {
        use exr::prelude::{read, ReadChannels, ReadLayers};
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_buffered(std::io::Cursor::new(bytes))
            .unwrap();
        let list = &image.layer_data.channel_data.list;
        assert_eq!(list.len(), 1);
        assert_eq!(list[0].name.to_string(), "Y");
        list[0].sample_data.clone()
    }

    #[test]
    fn exr_encoders_write_their_samples_in_row_order() {
        use exr::prelude::FlatSamples;
        let (w, h) = (37u32, 5u32);
        let owners: Vec<u32> = (0..w * h)
            .map(|t| if t % 7 == 0 { NONE } else { t * 3 })
            .collect();
        let bytes = encode_exr_u32(w, h, "owner", &owners).unwrap();
        assert!(matches!(read_back(&bytes), FlatSamples::U32(v) if v == owners));
        let depths: Vec<f32> = (0..w * h).map(|t| t as f32 * -0.25 + 1e-3).collect();
        for c in [
            ExrCompression::Rle,
            ExrCompression::None,
            ExrCompression::Zip,
            ExrCompression::Piz,
        ] {
            let bytes = encode_exr_with(w, h, &depths, c).unwrap();
            let FlatSamples::F32(v) = read_back(&bytes) else {
                panic!("not f32")
            };
            assert_eq!(
                v.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                depths.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "{c:?}"
            );
        }
        assert!(
            encode_exr_u32(w, h + 1, "owner", &owners).is_err(),
            "a short buffer"
        );
    }

    /// Every PNG16 reads back as its samples: those `png16.rs` codes and
    /// those it leaves to the crate (a tiny image, noise).
    #[test]
    fn png16_files_read_back_as_their_samples() {
        let mut rng = crate::samples::Rng::new(7);
        for (w, h, noise) in [(1u32, 1u32, false), (70, 130, false), (70, 130, true)] {
            let data: Vec<u16> = (0..w * h)
                .map(|i| {
                    if noise {
                        rng.next_u64() as u16
                    } else {
                        (i * 41 % 65536) as u16
                    }
                })
                .collect();
            let png = encode_png16(w, h, &data).unwrap();
            let back = image::load_from_memory(&png).unwrap().into_luma16();
            assert_eq!(back.dimensions(), (w, h));
            assert!(back.as_raw() == &data, "{w}x{h}, noise {noise}");
        }
        assert!(encode_png16(3, 3, &[0; 8]).is_err());
    }

    #[test]
    fn png16_values_round_as_the_formula_does() {
        let formula = |d: f32, m: f64| {
            ((d as f64 + m) / (2.0 * m) * 65535.0)
                .round()
                .clamp(0.0, 65535.0) as u16
        };
        let mut values = vec![f32::NAN, f32::INFINITY, -f32::INFINITY, 0.0, -0.0];
        let mut x = 0.377f64;
        for _ in 0..200_000 {
            x = (x * 991.0 + 0.13).fract();
            values.push(((x - 0.5) * 2.2) as f32);
        }
        for m in [1.0, 0.01, 3.7e-3, 1e6] {
            let scaled: Vec<f32> = values.iter().map(|&d| d * m as f32).collect();
            // A row, in vectors where the processor has them, and the plain.
            let mut row = vec![0u8; 2 * scaled.len()];
            png16_row(&scaled, m, &mut row);
            for (&d, o) in scaled.iter().zip(row.chunks_exact(2)) {
                assert_eq!(png16_value(d, m), formula(d, m), "{d} {m}");
                assert_eq!(
                    u16::from_be_bytes([o[0], o[1]]),
                    formula(d, m),
                    "row: {d} {m}"
                );
            }
            // Exactly half way, and the largest value just below it.
            for k in [0u32, 1, 2, 32767, 65534] {
                let half = (k as f64 + 0.5) / 65535.0 * 2.0 * m - m;
                for d in [
                    half as f32,
                    (half as f32).next_down(),
                    (half as f32).next_up(),
                ] {
                    assert_eq!(png16_value(d, m), formula(d, m), "{d} {m}");
                }
            }
        }
    }

    #[test]
    fn exr_blocks_compressed_in_parallel_are_the_crates_own_file() {
        use exr::prelude::*;
        let (w, h) = (300usize, 70usize);
        // Rows of runs and noise, and rows of noise alone (which RLE does
        // not shrink: the file holds them raw).
        let depths: Vec<f32> = (0..w * h)
            .map(|t| match (t / w) % 3 {
                0 => (t as f32 * 12.9898).sin() * 43758.547,
                _ if t % 11 < 4 => 0.0,
                _ => (t as f32).sin(),
            })
            .collect();
        for c in [
            ExrCompression::Rle,
            ExrCompression::None,
            ExrCompression::Zip,
            ExrCompression::Piz,
        ] {
            let channels = SpecificChannels::build()
                .with_channel("Y")
                .with_pixel_fn(|p: Vec2<usize>| (depths[p.y() * w + p.x()],));
            let layer = Layer::new(
                (w, h),
                LayerAttributes::named("displacement"),
                c.encoding(),
                channels,
            );
            let mut want = std::io::Cursor::new(Vec::new());
            Image::from_layer(layer)
                .write()
                .non_parallel()
                .to_buffered(&mut want)
                .unwrap();
            let got = encode_exr_with(w as u32, h as u32, &depths, c).unwrap();
            assert!(got == want.into_inner(), "{c:?}");
        }
    }
}
