//! The 16-bit grey PNG of a bake (SPEC 8), encoded in parallel by bands of
//! rows: byte for byte the file `image`'s `PngEncoder` writes with
//! `CompressionType::Fast` and `FilterType::Paeth`, which filters and
//! codes on one thread.
//!
//! That encoder hands each filtered row to `fdeflate`, whose coder is one
//! Huffman block with a fixed table (literals, and runs of zeros as matches
//! at distance 1) and whose runs end with the data handed to it, so each
//! row's bits depend on that row alone. Here bands of rows are filtered
//! and coded in parallel, each into a bit string of its own, and the
//! strings are joined; the Adler-32 of the whole is combined from the
//! bands'. The table and the coding loop are `fdeflate`'s (0.3, MIT or
//! Apache-2.0), which no crate exposes; `encodes_as_the_crates_do` holds
//! them to the crate's output.

use rayon::prelude::*;

/// Rows coded by one task.
const BAND_ROWS: usize = 64;

/// `fdeflate`'s code lengths for the 286 literal/length symbols.
const LENGTHS: [u8; 286] = [
    2, 3, 4, 5, 5, 6, 6, 7, 7, 7, 8, 8, 8, 8, 8, 9, 9, 9, 9, 9, 9, 9, 10, 10, 10, 10, 10, 10, 10,
    10, 10, 11, 11, 11, 11, 11, 11, 11, 11, 11, 11, 11, 11, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 11, 11, 11, 11, 11, 11, 11,
    11, 11, 11, 10, 11, 10, 10, 10, 10, 10, 10, 10, 10, 10, 9, 9, 9, 9, 9, 8, 9, 8, 8, 8, 8, 8, 7,
    7, 7, 6, 6, 6, 5, 4, 3, 12, 12, 12, 9, 9, 11, 10, 11, 11, 10, 11, 11, 11, 11, 11, 11, 12, 11,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 9,
];

/// The canonical codes of [`LENGTHS`], bit-reversed as deflate writes them.
const CODES: [u16; 286] = canonical_codes();

/// The zlib header and the block header holding [`LENGTHS`]: 53 bytes and
/// the 5 low bits of the last.
const HEADER: [u8; 54] = [
    120, 1, 237, 192, 3, 160, 36, 89, 150, 198, 241, 255, 119, 238, 141, 200, 204, 167, 114, 75,
    99, 174, 109, 219, 182, 109, 219, 182, 109, 219, 182, 109, 105, 140, 158, 150, 74, 175, 158,
    50, 51, 34, 238, 249, 118, 183, 106, 122, 166, 135, 59, 107, 213, 15,
];

/// The first length of each deflate length symbol from 257 (RFC 1951,
/// 3.2.5), and their extra bits.
const LENGTH_BASE: [u16; 29] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131,
    163, 195, 227, 258,
];
const LENGTH_EXTRA: [u8; 29] = [
    0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
];

const fn canonical_codes() -> [u16; 286] {
    let mut codes = [0u16; 286];
    let mut code = 0u32;
    let mut len = 1;
    while len <= 16 {
        let mut i = 0;
        while i < LENGTHS.len() {
            if LENGTHS[i] == len {
                codes[i] = (code as u16).reverse_bits() >> (16 - len);
                code += 1;
            }
            i += 1;
        }
        code <<= 1;
        len += 1;
    }
    assert!(code == 2 << 16, "the lengths are a complete code");
    codes
}

/// A string of bits, least significant first, as deflate packs them.
/// Whole bytes go out as soon as they are made: after each write at most
/// 7 bits wait in `buffer`, so that a write of up to 56 bits fits in it
/// with no test for overflow, and the bytes are stored eight at a time
/// past the end of `bytes` (into room reserved for them) whatever their
/// count.
#[derive(Default)]
struct Bits {
    bytes: Vec<u8>,
    buffer: u64,
    nbits: u32,
}

/// The most bits one [`Bits::write`] takes.
const WRITE_BITS: u32 = 56;

impl Bits {
    /// Appends the low `nbits` bits of `bits` (the others 0).
    #[inline(always)]
    fn write(&mut self, bits: u64, nbits: u32) {
        debug_assert!(nbits <= WRITE_BITS && bits >> nbits == 0);
        self.buffer |= bits << self.nbits;
        self.nbits += nbits;
        let len = self.bytes.len();
        self.bytes.reserve(8);
        // SAFETY: the 8 bytes from `len` are reserved just above; the
        // first `nbits / 8` of them are whole bytes of the string.
        unsafe {
            let end = self.bytes.as_mut_ptr().add(len);
            end.cast::<u64>().write_unaligned(self.buffer.to_le());
            self.bytes.set_len(len + (self.nbits / 8) as usize);
        }
        // At most 63 bits were held: the shift is below 64.
        self.buffer >>= self.nbits & !7;
        self.nbits &= 7;
    }

    #[inline(always)]
    fn literal(&mut self, b: u8) {
        self.write(u64::from(CODES[b as usize]), u32::from(LENGTHS[b as usize]));
    }

    /// The bytes `data` as literals, four codes (at most 48 bits) a write.
    #[inline(always)]
    fn literals(&mut self, data: &[u8]) {
        for four in data.chunks(4) {
            let (mut bits, mut n) = (0u64, 0u32);
            for &b in four {
                bits |= u64::from(CODES[b as usize]) << n;
                n += u32::from(LENGTHS[b as usize]);
            }
            self.write(bits, n);
        }
    }

    /// Another string's bits after these.
    fn append(&mut self, other: &Bits) {
        if self.nbits == 0 {
            self.bytes.extend_from_slice(&other.bytes);
        } else {
            let mut words = other.bytes.chunks_exact(4);
            for w in &mut words {
                self.write(u64::from(u32::from_le_bytes(w.try_into().unwrap())), 32);
            }
            for &b in words.remainder() {
                self.write(u64::from(b), 8);
            }
        }
        if other.nbits > 0 {
            self.write(other.buffer, other.nbits);
        }
    }

    /// A run of `run` zeros after a zero: matches at distance 1 (the
    /// distance's code is one 0 bit), or zero literals when short.
    #[inline(always)]
    fn run(&mut self, mut run: u32) {
        self.literal(0);
        run -= 1;
        while run >= 258 {
            self.write(u64::from(CODES[285]), u32::from(LENGTHS[285]) + 1);
            run -= 258;
        }
        if run > 4 {
            let k = LENGTH_BASE.partition_point(|&b| u32::from(b) <= run) - 1;
            let symbol = 257 + k;
            self.write(u64::from(CODES[symbol]), u32::from(LENGTHS[symbol]));
            let extra = u64::from(run - u32::from(LENGTH_BASE[k]));
            self.write(extra, u32::from(LENGTH_EXTRA[k]) + 1);
        } else {
            debug_assert_eq!(CODES[0], 0);
            self.write(0, run * u32::from(LENGTHS[0]));
        }
    }

    /// `data` coded as `fdeflate`'s `write_data` codes it.
    #[inline(always)]
    fn data(&mut self, data: &[u8]) {
        let mut run = 0;
        let mut chunks = data.chunks_exact(8);
        for chunk in &mut chunks {
            let word = u64::from_le_bytes(chunk.try_into().unwrap());
            if word == 0 {
                run += 8;
                continue;
            } else if run > 0 {
                let run_extra = word.trailing_zeros() / 8;
                self.run(run + run_extra);
                run = 0;
                if run_extra > 0 {
                    run = word.leading_zeros() / 8;
                    self.literals(&chunk[run_extra as usize..8 - run as usize]);
                    continue;
                }
            }
            let run_start = word.leading_zeros() / 8;
            if run_start > 0 {
                self.literals(&chunk[..8 - run_start as usize]);
                run = run_start;
                continue;
            }
            self.literals(chunk);
        }
        if run > 0 {
            self.run(run);
        }
        self.literals(chunks.remainder());
    }

    /// Pads the last byte with zeros and returns the bytes.
    fn into_bytes(mut self) -> Vec<u8> {
        if self.nbits > 0 {
            self.bytes.push(self.buffer as u8);
        }
        self.bytes
    }
}

/// PNG's Paeth filter of `row` (2 bytes a pixel) over `prior` into `out`.
#[inline(always)]
fn paeth(row: &[u8], prior: &[u8], out: &mut [u8]) {
    const BPP: usize = 2;
    let n = row.len().min(BPP);
    for i in 0..n {
        out[i] = row[i].wrapping_sub(paeth_predictor(0, prior[i], 0));
    }
    if row.len() <= BPP {
        return;
    }
    // The bytes a pixel to the left: no dependence from one byte to the
    // next, so the rest converts in vectors.
    let left = row.iter().zip(&prior[..row.len()]);
    let here = row[BPP..].iter().zip(&prior[BPP..row.len()]);
    for (o, ((&x, &b), (&a, &c))) in out[BPP..].iter_mut().zip(here.zip(left)) {
        *o = x.wrapping_sub(paeth_predictor(a, b, c));
    }
}

/// The Paeth predictor of a byte from the bytes left `a`, above `b` and
/// above left `c`.
#[inline(always)]
fn paeth_predictor(a: u8, b: u8, c: u8) -> u8 {
    let p = i16::from(a) + i16::from(b) - i16::from(c);
    let (pa, pb, pc) = (
        (p - i16::from(a)).abs(),
        (p - i16::from(b)).abs(),
        (p - i16::from(c)).abs(),
    );
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}

/// The Adler-32 of two strings joined, from each one's and the second's
/// length (as zlib's `adler32_combine`).
fn adler_join(first: u32, second: u32, len: usize) -> u32 {
    const MOD: u64 = 65521;
    let rem = len as u64 % MOD;
    let (a1, b1) = (u64::from(first & 0xffff), u64::from(first >> 16));
    let (a2, b2) = (u64::from(second & 0xffff), u64::from(second >> 16));
    let a = (a1 + a2 + MOD - 1) % MOD;
    let b = (b1 + b2 + rem * a1 + MOD - rem) % MOD;
    ((b << 16) | a) as u32
}

/// `out` and after it the zlib stream of the Paeth-filtered rows of a
/// `width` x `height` grey image whose row `y` of big-endian 16-bit
/// samples `row_at(y, out)` writes, as `fdeflate` writes it; `None` where
/// that would be larger than storing the rows, where the crate's encoder
/// stores them instead.
fn zlib_rows<F>(width: usize, height: usize, row_at: &F, out: Vec<u8>) -> Option<Vec<u8>>
where
    F: Fn(usize, &mut [u8]) + Sync,
{
    let row = 2 * width;
    let bands: Vec<(Bits, u32)> = (0..height.div_ceil(BAND_ROWS))
        .into_par_iter()
        .map(|k| band(k, width, height, row_at))
        .collect();
    let start = out.len();
    let mut stream = Bits {
        bytes: out,
        ..Bits::default()
    };
    stream
        .bytes
        .reserve(bands.iter().map(|(b, _)| b.bytes.len() + 8).sum::<usize>() + 64);
    stream.bytes.extend_from_slice(&HEADER[..53]);
    stream.write(u64::from(HEADER[53]), 5);
    let mut adler = 1u32;
    for (k, (bits, band_adler)) in bands.iter().enumerate() {
        stream.append(bits);
        let rows = BAND_ROWS.min(height - k * BAND_ROWS);
        adler = adler_join(adler, *band_adler, rows * (row + 1));
    }
    stream.write(u64::from(CODES[256]), u32::from(LENGTHS[256]));
    let mut bytes = stream.into_bytes();
    bytes.extend_from_slice(&adler.to_be_bytes());
    let raw = (row + 1) * height;
    let stored = raw.saturating_sub(1) / 65535 * (65535 + 5) + (raw % 65535 + 5) + 6;
    (bytes.len() - start <= stored).then_some(bytes)
}

/// Band `k` of [`zlib_rows`]: its rows filtered and coded, and their
/// Adler-32.
fn band<F>(k: usize, width: usize, height: usize, row_at: &F) -> (Bits, u32)
where
    F: Fn(usize, &mut [u8]) + Sync,
{
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("bmi2") {
        // SAFETY: the processor has AVX2 and BMI2.
        return unsafe { band_bmi2(k, width, height, row_at) };
    }
    band_with(k, width, height, row_at)
}

/// [`band`] compiled for AVX2 and BMI2 (shifts by a register without
/// flags, three-operand instructions): the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi2")]
unsafe fn band_bmi2<F>(k: usize, width: usize, height: usize, row_at: &F) -> (Bits, u32)
where
    F: Fn(usize, &mut [u8]) + Sync,
{
    band_with(k, width, height, row_at)
}

#[inline(always)]
fn band_with<F>(k: usize, width: usize, height: usize, row_at: &F) -> (Bits, u32)
where
    F: Fn(usize, &mut [u8]) + Sync,
{
    let row = 2 * width;
    let mut bits = Bits::default();
    bits.bytes.reserve(BAND_ROWS * row / 2);
    let mut adler = simd_adler32::Adler32::new();
    let mut filtered = vec![0u8; row + 1];
    filtered[0] = 4;
    // The row above the band's first (zeros above the image's).
    let (mut prior, mut line) = (vec![0u8; row], vec![0u8; row]);
    if k > 0 {
        row_at(k * BAND_ROWS - 1, &mut prior);
    }
    for y in k * BAND_ROWS..((k + 1) * BAND_ROWS).min(height) {
        row_at(y, &mut line);
        paeth(&line, &prior, &mut filtered[1..]);
        adler.write(&filtered);
        bits.data(&filtered);
        std::mem::swap(&mut prior, &mut line);
    }
    (bits, adler.finish())
}

/// A PNG chunk: length, type, data and CRC.
fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    let start = open_chunk(out, kind);
    out.extend_from_slice(data);
    close_chunk(out, start);
}

/// Begins a chunk of type `kind` (its length's place, then its type);
/// where it starts, for [`close_chunk`] once its data is written.
fn open_chunk(out: &mut Vec<u8>, kind: &[u8; 4]) -> usize {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(kind);
    start
}

/// Ends the chunk begun at `start` (its length's place, its type, and its
/// data written after them): its length, and its CRC after it.
fn close_chunk(out: &mut Vec<u8>, start: usize) {
    let len = (out.len() - start - 8) as u32;
    out[start..start + 4].copy_from_slice(&len.to_be_bytes());
    let crc = crc32fast::hash(&out[start + 4..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// The PNG of a `width` x `height` grey image whose row `y` of big-endian
/// 16-bit samples `row_at(y, out)` writes (each row once, or twice where
/// a band starts below it); `None` where the crate's encoder would store
/// the rows uncompressed (data that fdeflate's table does not fit), or the
/// image is empty or beyond one IDAT chunk.
pub(crate) fn encode<F>(width: u32, height: u32, row_at: F) -> Option<Vec<u8>>
where
    F: Fn(usize, &mut [u8]) + Sync,
{
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 {
        return None;
    }
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    chunk(&mut out, b"IHDR", &ihdr);
    // The zlib stream is coded in place, as the IDAT chunk's data.
    let start = open_chunk(&mut out, b"IDAT");
    let mut out = zlib_rows(w, h, &row_at, out)?;
    if out.len() - start - 8 > (u32::MAX >> 1) as usize {
        return None;
    }
    close_chunk(&mut out, start);
    chunk(&mut out, b"IEND", &[]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crate's file for the same samples, with the settings the
    /// program gives it.
    fn crates_png(width: u32, height: u32, samples_be: &[u8]) -> Vec<u8> {
        let native: Vec<u8> = samples_be
            .chunks_exact(2)
            .flat_map(|b| u16::from_be_bytes([b[0], b[1]]).to_ne_bytes())
            .collect();
        crate::output::encode_png16_samples(width, height, &native).unwrap()
    }

    /// Smooth fields with flat stretches (long zero runs after the filter,
    /// across words and rows), noise, a noisy gradient (the Paeth filter's
    /// ties), and sizes around the band's rows.
    #[test]
    fn encodes_as_the_crates_do() {
        let mut rng = crate::samples::Rng::new(0x2545_f491_4f6c_dd1d);
        let mut coded = 0;
        for (w, h) in [(1, 1), (3, 2), (7, 65), (64, 64), (130, 129), (257, 200)] {
            for kind in 0..5 {
                let samples: Vec<u8> = (0..w * h)
                    .flat_map(|i| {
                        let (x, y) = (i % w, i / w);
                        let v = match kind {
                            0 => 0,
                            1 => ((x * 37 + y * 11) % 65536) as u16,
                            2 if (x / 9 + y / 5) % 3 == 0 => 40000,
                            2 => (x * y % 700) as u16,
                            3 => rng.next_u64() as u16 >> (rng.next_u64() % 16),
                            // A gradient with a little noise: small
                            // residuals, and the filter's ties.
                            _ => ((x * 37 + y * 11) % 60000 + rng.next_u64() as usize % 7) as u16,
                        };
                        v.to_be_bytes()
                    })
                    .collect();
                let expected = crates_png(w as u32, h as u32, &samples);
                let row_at = |y: usize, out: &mut [u8]| {
                    out.copy_from_slice(&samples[2 * w * y..2 * w * (y + 1)])
                };
                match encode(w as u32, h as u32, row_at) {
                    Some(ours) => {
                        assert!(ours == expected, "{w}x{h}, kind {kind}");
                        coded += 1;
                    }
                    // The crate stored the rows too: its block is not
                    // fdeflate's (third byte of the zlib data, after the
                    // signature, IHDR and IDAT's length and type).
                    None => assert!(expected[41 + 2] <= 1, "{w}x{h}, kind {kind}"),
                }
            }
        }
        assert!(coded >= 16, "only {coded} images were coded");
    }

    #[test]
    fn adler_of_joined_strings_is_the_whole_strings() {
        let data: Vec<u8> = (0..100_000u32).map(|i| (i * 7919 % 251) as u8).collect();
        let whole = |d: &[u8]| {
            let mut a = simd_adler32::Adler32::new();
            a.write(d);
            a.finish()
        };
        for cut in [0, 1, 5552, 65521, 70_000, 100_000] {
            let (x, y) = data.split_at(cut);
            assert_eq!(
                adler_join(whole(x), whole(y), y.len()),
                whole(&data),
                "cut {cut}"
            );
        }
    }
}
