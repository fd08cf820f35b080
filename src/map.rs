//! The result of a bake (SPEC 8): per texel the owner, the winner and the
//! depth; padding; encoding to OpenEXR, 16-bit PNG and JSON; and writing
//! files so that an interrupted run leaves no broken file behind.

use std::io::Write;
use std::path::{Path, PathBuf};

use std::sync::Arc;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::owner::NONE;
use crate::projection::displacement;

/// Per-texel result of a bake, row-major with row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct TexelMap {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// The `D` the map was baked with.
    pub max_dist: f64,
    /// Owning low triangle (SPEC 4), [`NONE`] for an empty texel.
    pub owner: Arc<Vec<u32>>,
    /// Winning high triangle (SPEC 5, input index), [`NONE`] for a miss or
    /// an empty texel.
    pub winner: Vec<u32>,
    /// Depth `z` of the winner in `[0, 1]`, NaN where there is none.
    pub depth: Vec<f64>,
}

/// How the texels of a map divide up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TexelCounts {
    /// Texels of the map.
    pub total: u64,
    /// Texels owned by a low triangle.
    pub owned: u64,
    /// Owned texels with a winner.
    pub hit: u64,
    /// Owned texels without one.
    pub miss: u64,
    /// Texels covered by more than one low triangle.
    pub overlap: u64,
}

impl TexelMap {
    /// The displacement of texel `t` in world units, `None` for a miss or an
    /// empty texel.
    #[must_use]
    pub fn displacement(&self, t: usize) -> Option<f64> {
        (self.winner[t] != NONE).then(|| displacement(self.depth[t], self.max_dist))
    }

    /// Displacements as `f32`; misses and empty texels are 0 (no
    /// displacement).
    #[must_use]
    pub fn displacement_f32(&self) -> Vec<f32> {
        (0..self.winner.len())
            .into_par_iter()
            .map(|t| self.displacement(t).unwrap_or(0.0) as f32)
            .collect()
    }

    /// A 64-bit FNV-1a hash of the map's size, `D`, owners, winners and
    /// depth bits: two maps with the same fingerprint are, for any practical
    /// purpose, the same bits. Tests pin the maps of the sample meshes with
    /// it, so a change that moves a single bit says so.
    #[must_use]
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a::default();
        h.write(&self.width.to_le_bytes());
        h.write(&self.height.to_le_bytes());
        h.write(&self.max_dist.to_bits().to_le_bytes());
        for &o in self.owner.iter() {
            h.write(&o.to_le_bytes());
        }
        for &w in &self.winner {
            h.write(&w.to_le_bytes());
        }
        for &d in &self.depth {
            h.write(&d.to_bits().to_le_bytes());
        }
        h.0
    }

    /// Counts owned, hit and missed texels; `overlap` comes from the owner
    /// map's set-up and is filled in by the caller.
    #[must_use]
    pub fn counts(&self) -> TexelCounts {
        let owned = self.owner.iter().filter(|&&o| o != NONE).count() as u64;
        let hit = self.winner.iter().filter(|&&w| w != NONE).count() as u64;
        TexelCounts {
            total: self.owner.len() as u64,
            owned,
            hit,
            miss: owned - hit,
            overlap: 0,
        }
    }

    /// The displacement image with `passes` rings of padding: each pass
    /// gives every empty (unowned) texel next to a filled one the mean of
    /// its filled 8-neighbours. Owned texels are never changed; misses keep
    /// 0 and are not spread.
    #[must_use]
    pub fn padded(&self, passes: u32) -> Vec<f32> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut img = self.displacement_f32();
        let mut filled: Vec<bool> = self.winner.iter().map(|&x| x != NONE).collect();
        for _ in 0..passes {
            let (prev, prev_filled) = (img.clone(), filled.clone());
            let changed: usize = img
                .par_chunks_mut(w)
                .zip(filled.par_chunks_mut(w))
                .enumerate()
                .map(|(y, (row, frow))| {
                    let mut changed = 0;
                    for x in 0..w {
                        let t = y * w + x;
                        if prev_filled[t] || self.owner[t] != NONE {
                            continue;
                        }
                        let (mut sum, mut n) = (0.0f64, 0u32);
                        for dy in [-1i64, 0, 1] {
                            for dx in [-1i64, 0, 1] {
                                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                                    continue;
                                }
                                let u = ny as usize * w + nx as usize;
                                if prev_filled[u] {
                                    sum += prev[u] as f64;
                                    n += 1;
                                }
                            }
                        }
                        if n > 0 {
                            row[x] = (sum / n as f64) as f32;
                            frow[x] = true;
                            changed += 1;
                        }
                    }
                    changed
                })
                .sum();
            if changed == 0 {
                break;
            }
        }
        img
    }
}

/// The 64-bit FNV-1a hash, for fingerprints of maps and images.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(pub u64);

impl Default for Fnv1a {
    fn default() -> Fnv1a {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Hashes `bytes` into the state.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// The 16-bit PNG value of a displacement (SPEC 8):
/// `round((d + D) / (2 D) * 65535)`, clamped to the range.
#[must_use]
pub fn png16_value(d: f32, max_dist: f64) -> u16 {
    ((d as f64 + max_dist) / (2.0 * max_dist) * 65535.0)
        .round()
        .clamp(0.0, 65535.0) as u16
}

/// Encodes a single-channel `f32` image as OpenEXR (channel `Y`).
///
/// # Errors
/// When the encoder fails.
pub fn encode_exr(width: u32, height: u32, data: &[f32]) -> Result<Vec<u8>, String> {
    use exr::prelude::*;
    let channel = AnyChannel::new("Y", FlatSamples::F32(data.to_vec()));
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::named("displacement"),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(vec![channel])),
    );
    let image = Image::from_layer(layer);
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| e.to_string())?;
    Ok(bytes.into_inner())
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
    use exr::prelude::*;
    let channel = AnyChannel::new("Y", FlatSamples::U32(data.to_vec()));
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::named(name),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(vec![channel])),
    );
    let mut bytes = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| e.to_string())?;
    Ok(bytes.into_inner())
}

/// Encodes a 16-bit greyscale PNG.
///
/// # Errors
/// When the encoder fails.
pub fn encode_png16(width: u32, height: u32, data: &[u16]) -> Result<Vec<u8>, String> {
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(width, height, data.to_vec())
        .ok_or("buffer size does not match the image")?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    Ok(bytes.into_inner())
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

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so that `path` is either the old file or the whole new one.
///
/// # Errors
/// [`Error::Output`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let fail = |e: &dyn std::fmt::Display| Error::Output {
        path: path.into(),
        message: e.to_string(),
    };
    let tmp = temp_name(path);
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(&e));
    }
    Ok(())
}

/// The temporary name [`write_atomic`] uses beside `path`.
#[must_use]
pub fn temp_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}
