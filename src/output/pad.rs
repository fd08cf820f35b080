//! Padding (SPEC 8): rings of empty texels around the owned ones, each the
//! mean of its filled neighbours, found 64 texels a word in bit masks, in
//! bands of rows in parallel.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::limits::NONE;
use crate::map::TexelMap;
use crate::projection::displacement;
use crate::quality::DisplacementImage;

impl TexelMap {
    /// The displacement image with `passes` rings of padding: each pass
    /// gives every empty (unowned) texel next to a filled one the mean of
    /// its filled 8-neighbours. Owned texels are never changed; misses keep
    /// 0 and are not spread.
    ///
    /// Each pass finds its frontier in bit masks, 64 texels a word (see
    /// `Scratch::pad`). The map is padded in bands of rows, in parallel:
    /// each band pads a copy of itself and of `passes` rows on either side
    /// (a pass reaches one row further, so what the copy lacks beyond its
    /// edge reaches no row of the band), read from the map and small enough
    /// to stay in cache (about 3 MB at 2048), in buffers each thread reuses.
    #[must_use]
    pub fn padded(&self, passes: u32) -> Vec<f32> {
        let n = self.winner.len();
        if passes == 0 || self.width == 0 || self.height == 0 {
            return self.displacement_f32();
        }
        // Not cleared first: every row is written once, by its band.
        let mut out: Vec<f32> = Vec::with_capacity(n);
        self.pad_bands(
            passes,
            Some(&self.winner),
            &mut out.spare_capacity_mut()[..n],
        );
        // SAFETY: the bands cover every row, each written whole.
        unsafe { out.set_len(n) };
        out
    }

    /// [`TexelMap::padded_image`] made in the memory of the map's winners,
    /// which padding does not read here: a texel is filled where its depth
    /// is a number, as it is exactly where it has a winner in a map that a
    /// backend made. One image's worth of fresh memory less (16 MiB at
    /// 2048), for a caller done with the map.
    #[must_use]
    pub fn into_padded(mut self, passes: u32) -> DisplacementImage {
        let winner = std::mem::take(&mut self.winner);
        debug_assert!(winner
            .iter()
            .zip(&self.depth)
            .all(|(&h, z)| (h == NONE) == z.is_nan()));
        let mut winner = std::mem::ManuallyDrop::new(winner);
        let (ptr, len, cap) = (winner.as_mut_ptr(), winner.len(), winner.capacity());
        // SAFETY: the allocation of a `Vec<u32>`, handed over whole: `f32`
        // has `u32`'s size and alignment, and every bit pattern is an `f32`.
        let mut out = unsafe { Vec::from_raw_parts(ptr.cast::<f32>(), len, cap) };
        // Zero passes too go through the bands (the copy into them is the
        // unpadded image); an empty map has no band.
        if !out.is_empty() {
            // SAFETY: `MaybeUninit<f32>` has the layout of `f32`; what the
            // bands write over is initialized already.
            let view =
                unsafe { &mut *(out.as_mut_slice() as *mut [f32] as *mut [MaybeUninit<f32>]) };
            self.pad_bands(passes, None, view);
        }
        DisplacementImage {
            width: self.width,
            height: self.height,
            data: out,
        }
    }

    /// The padded image into `out` (the map's size), in bands in parallel;
    /// a texel is filled where `winner` has one, else (without it) where
    /// its depth is a number.
    fn pad_bands(&self, passes: u32, winner: Option<&[u32]>, out: &mut [MaybeUninit<f32>]) {
        let (w, h) = (self.width as usize, self.height as usize);
        let halo = (passes as usize).min(h);
        let band = (4 * halo).max(PAD_BAND_ROWS);
        out.par_chunks_mut(band * w).enumerate().for_each_init(
            Scratch::default,
            |scratch, (b, out)| {
                let (y0, y1) = (b * band, (b * band + band).min(h));
                let (l0, l1) = (y0.saturating_sub(halo), (y1 + halo).min(h));
                self.band_into(scratch, l0..l1, winner);
                scratch.pad(passes);
                let stride = w + 2;
                for (k, row) in out.chunks_mut(w).enumerate() {
                    let at = (y0 - l0 + k + 1) * stride + 1;
                    for (o, &v) in row.iter_mut().zip(&scratch.vals[at..at + w]) {
                        o.write(v);
                    }
                }
            },
        );
    }

    /// [`TexelMap::padded`] as an image of the map's size.
    #[must_use]
    pub fn padded_image(&self, passes: u32) -> DisplacementImage {
        DisplacementImage {
            width: self.width,
            height: self.height,
            data: self.padded(passes),
        }
    }

    /// Rows `rows` of the unpadded displacement image into `scratch`, with
    /// a border of one unfilled, never empty texel all round, so that every
    /// texel of the copy has its eight neighbours; and which of its texels
    /// are filled (hit) and empty (unowned).
    fn band_into(
        &self,
        scratch: &mut Scratch,
        rows: std::ops::Range<usize>,
        winner: Option<&[u32]>,
    ) {
        let w = self.width as usize;
        let stride = w + 2;
        let words = stride / 64 + 2;
        let n = stride * (rows.len() + 2);
        scratch.stride = stride;
        scratch.words = words;
        // Every value and flag of the copy is written below, the border
        // included, so what the buffers held from the last band is left to
        // be overwritten; the masks are cleared (about 240 kB at 2048).
        scratch.vals.resize(n, 0.0);
        // Room to read any texel's three neighbours of a row as a `u32`.
        scratch.hit.resize(n + 4, 0);
        for edge in [0..stride, n - stride..n] {
            scratch.vals[edge.clone()].fill(0.0);
            scratch.hit[edge].fill(0);
        }
        let masks = words * (rows.len() + 2);
        for mask in [&mut scratch.filled, &mut scratch.empty, &mut scratch.fresh] {
            mask.clear();
            mask.resize(masks, 0);
        }
        // A row's empty flags, a byte a column of the copy, in 64-byte
        // words; the columns outside the map stay 0.
        let mut empty = vec![0u8; 64 * words];
        let max_dist = self.max_dist;
        for (k, y) in rows.enumerate() {
            let at = (k + 1) * stride;
            let span = y * w..(y + 1) * w;
            let vals = &mut scratch.vals[at..at + stride];
            let hit = &mut scratch.hit[at..at + stride];
            (vals[0], vals[w + 1], hit[0], hit[w + 1]) = (0.0, 0.0, 0, 0);
            band_row(
                Row {
                    winner: winner.map(|winner| &winner[span.clone()]),
                    owner: &self.owner[span.clone()],
                    depth: &self.depth[span],
                    max_dist,
                },
                &mut vals[1..=w],
                &mut hit[1..=w],
                &mut empty[1..=w],
            );
            let row = (k + 1) * words..(k + 2) * words;
            pack_bits(
                &scratch.hit[at..at + stride],
                &mut scratch.filled[row.clone()],
            );
            pack_bits(&empty, &mut scratch.empty[row]);
        }
    }
}

/// One row of a map, as [`TexelMap::band_into`] reads it.
#[derive(Clone, Copy)]
struct Row<'a> {
    /// Where it is not given, a texel is filled where its depth is a number.
    winner: Option<&'a [u32]>,
    owner: &'a [u32],
    depth: &'a [f64],
    max_dist: f64,
}

/// A row's values (0 where not filled) and its filled and empty flags.
fn band_row(row: Row<'_>, vals: &mut [f32], hit: &mut [u8], empty: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2.
        return unsafe { band_row_avx2(row, vals, hit, empty) };
    }
    band_row_with(row, vals, hit, empty);
}

/// [`band_row`] in 256-bit vectors: the same operations on each texel, so
/// the same bits (no contraction into fused multiply-adds).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn band_row_avx2(row: Row<'_>, vals: &mut [f32], hit: &mut [u8], empty: &mut [u8]) {
    band_row_with(row, vals, hit, empty);
}

#[inline(always)]
fn band_row_with(row: Row<'_>, vals: &mut [f32], hit: &mut [u8], empty: &mut [u8]) {
    let n = vals.len();
    let (owner, depth) = (&row.owner[..n], &row.depth[..n]);
    let (hit, empty) = (&mut hit[..n], &mut empty[..n]);
    // Masks, not branches: hits and misses interleave.
    let mut texel = |x: usize, filled: bool| {
        let d = displacement(depth[x], row.max_dist) as f32;
        vals[x] = f32::from_bits(d.to_bits() & u32::from(filled).wrapping_neg());
        hit[x] = u8::from(filled);
        empty[x] = u8::from(!filled & (owner[x] == NONE));
    };
    match row.winner {
        Some(winner) => {
            for (x, &h) in winner[..n].iter().enumerate() {
                texel(x, h != NONE);
            }
        }
        None => {
            for (x, &z) in depth.iter().enumerate() {
                texel(x, !z.is_nan());
            }
        }
    }
}

/// Bytes of 0 or 1 into bits, the first byte the lowest bit; a last
/// partial word is packed as if 0 followed.
fn pack_bits(bytes: &[u8], words: &mut [u64]) {
    let whole = bytes.len() / 64;
    for (word, chunk) in words.iter_mut().zip(bytes.chunks_exact(64)) {
        *word = pack_64(chunk.try_into().unwrap());
    }
    let rest = &bytes[64 * whole..];
    if !rest.is_empty() {
        let mut last = [0u8; 64];
        last[..rest.len()].copy_from_slice(rest);
        words[whole] = pack_64(&last);
    }
}

/// 64 bytes of 0 or 1 as the bits of a word.
#[inline]
fn pack_64(bytes: &[u8; 64]) -> u64 {
    let mut bits = 0u64;
    for (k, eight) in bytes.chunks_exact(8).enumerate() {
        let v = u64::from_le_bytes(eight.try_into().unwrap());
        // Byte i's low bit lands at bit 56 + i; the other products fall
        // below bit 56 without carries, or beyond bit 63.
        bits |= (v.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * k);
    }
    bits
}

/// A band of [`TexelMap::padded`] and its masks, kept by a thread from one
/// band to the next. Column `j` of a row of the copy is bit `j % 64` of
/// word `j / 64` of the row's `words` in each mask.
#[derive(Default)]
struct Scratch {
    stride: usize,
    words: usize,
    /// The values, 0 where not filled.
    vals: Vec<f32>,
    /// 1 where filled before the pass under way, else 0: a byte a texel.
    hit: Vec<u8>,
    /// The same as bits.
    filled: Vec<u64>,
    /// Neither owned nor filled yet: what padding may fill.
    empty: Vec<u64>,
    /// The frontier of the pass under way, as bits
    fresh: Vec<u64>,
    /// and as texels.
    frontier: Vec<u32>,
    /// The frontier's means.
    means: Vec<f32>,
}

/// Rows of a band of [`TexelMap::padded`], at least: with 16 passes a
/// band and its copied neighbours are 288 rows, about 3 MB at 2048.
const PAD_BAND_ROWS: usize = 256;

/// Rows of a pass of [`Scratch::pad`] whose means are made, then written,
/// together: 16 rows of a 2048 map's values are 128 kB.
const PAD_BLOCK_ROWS: usize = 16;

/// A block of rows of a pass, and its texels' place in the frontier.
struct Block {
    rows: std::ops::Range<usize>,
    texels: std::ops::Range<usize>,
}

impl Scratch {
    /// `passes` rings of padding on the band. A pass's frontier, the empty
    /// texels with a filled 8-neighbour, is the filled mask spread by one
    /// texel each way and kept where empty, 64 texels a word; each of its
    /// texels takes the mean of its neighbours filled before the pass, in
    /// a fixed order (rows above first, left to right), so the values do
    /// not depend on the order texels are visited in. A block of rows'
    /// means are written, and its masks moved on, once no texel left in
    /// the pass reads them (see `Scratch::pad_with`).
    fn pad(&mut self, passes: u32) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: the processor counts bits in one instruction.
            return unsafe { self.pad_popcnt(passes) };
        }
        self.pad_with(passes);
    }

    /// [`Scratch::pad`] with the bit count in one instruction (the
    /// baseline x86-64 has none, and counts in a dozen): the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "popcnt")]
    unsafe fn pad_popcnt(&mut self, passes: u32) {
        self.pad_with(passes);
    }

    #[inline(always)]
    fn pad_with(&mut self, passes: u32) {
        let rows = self.vals.len() / self.stride;
        // Rows of the copy that can hold a frontier: those beside a row
        // that changed in the last pass (at first, every row).
        let (mut lo, mut hi) = (1, rows - 1);
        for _ in 0..passes {
            self.frontier.clear();
            self.means.clear();
            let (mut first, mut last) = (usize::MAX, 0);
            // A block's means are written once the next block's are made:
            // those read the block's last row as it was before the pass.
            // So each block is written while its rows are still in cache.
            let mut waiting: Option<Block> = None;
            for y0 in (lo..hi).step_by(PAD_BLOCK_ROWS) {
                let (rows, start) = (y0..(y0 + PAD_BLOCK_ROWS).min(hi), self.frontier.len());
                for y in rows.clone() {
                    if self.frontier_row(y) {
                        first = first.min(y);
                        last = y;
                    }
                }
                let block = Block {
                    rows,
                    texels: start..self.frontier.len(),
                };
                self.block_means(block.texels.start);
                if let Some(done) = waiting.replace(block) {
                    self.write_block(&done);
                }
            }
            if let Some(done) = waiting {
                self.write_block(&done);
            }
            if self.frontier.is_empty() {
                break;
            }
            (lo, hi) = (first.max(2) - 1, (last + 2).min(rows - 1));
        }
    }

    /// The means of the frontier's texels from `start` on.
    #[inline(always)]
    fn block_means(&mut self, start: usize) {
        self.means.resize(self.frontier.len(), 0.0);
        let texels = Texels {
            vals: &self.vals,
            hit: &self.hit,
            stride: self.stride,
        };
        // SAFETY: a frontier texel is empty, and the border of the copy
        // never is.
        unsafe { texels.means(&self.frontier[start..], &mut self.means[start..]) };
    }

    /// A block's means into the values, its texels filled, its frontier
    /// into the masks.
    #[inline(always)]
    fn write_block(&mut self, block: &Block) {
        let texels = block.texels.clone();
        for (&t, &v) in self.frontier[texels.clone()]
            .iter()
            .zip(&self.means[texels])
        {
            self.vals[t as usize] = v;
            self.hit[t as usize] = 1;
        }
        let words = block.rows.start * self.words..block.rows.end * self.words;
        for ((f, e), new) in self.filled[words.clone()]
            .iter_mut()
            .zip(&mut self.empty[words.clone()])
            .zip(&self.fresh[words])
        {
            *f |= *new;
            *e &= !*new;
        }
    }

    /// Row `y`'s frontier into `fresh` and onto `frontier`; whether it has
    /// any.
    #[inline(always)]
    fn frontier_row(&mut self, y: usize) -> bool {
        let (stride, words) = (self.stride, self.words);
        let row = |r: usize| r * words..(r + 1) * words;
        let filled = &self.filled;
        let (up, mid, down) = (&filled[row(y - 1)], &filled[row(y)], &filled[row(y + 1)]);
        let empty = &self.empty[row(y)];
        let fresh = &mut self.fresh[row(y)];
        let spread = |i: usize| up[i] | mid[i] | down[i];
        // A row's texels, and four slots beyond them: the texels of a word
        // are written four at a time whether there are so many or not
        // (most words of a frontier hold a few; eight at a time was
        // slower).
        self.frontier.reserve(64 * words + 4);
        let start = self.frontier.len();
        let slots = &mut self.frontier.spare_capacity_mut()[..64 * words + 4];
        let mut len = 0;
        let (mut before, mut here) = (0u64, spread(0));
        for i in 0..words {
            let after = if i + 1 < words { spread(i + 1) } else { 0 };
            let near = here | here << 1 | here >> 1 | before >> 63 | after << 63;
            let mut bits = near & empty[i];
            fresh[i] = bits;
            let (count, base) = (bits.count_ones() as usize, (y * stride + 64 * i) as u32);
            let mut k = 0;
            while k < count {
                for slot in &mut slots[len + k..len + k + 4] {
                    slot.write(base + bits.trailing_zeros());
                    bits &= bits.wrapping_sub(1);
                }
                k += 4;
            }
            len += count;
            (before, here) = (here, after);
        }
        // SAFETY: the first `len` slots were written above.
        unsafe { self.frontier.set_len(start + len) };
        len != 0
    }
}

/// The texels of a band's copy, as a pass of [`Scratch::pad`] reads them.
#[derive(Clone, Copy)]
struct Texels<'a> {
    vals: &'a [f32],
    hit: &'a [u8],
    stride: usize,
}

impl Texels<'_> {
    /// Each texel of `frontier`'s mean of its filled neighbours into
    /// `means`: their sum in [`neighbours`]' order, in `f64`, over their
    /// count, rounded to `f32`.
    ///
    /// # Safety
    /// Each texel of `frontier` is off the copy's border, and `hit` has
    /// four bytes beyond the copy's texels.
    unsafe fn means(self, frontier: &[u32], means: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2; the texels are the caller's.
            return unsafe { self.means_avx2(frontier, means) };
        }
        // SAFETY: the caller's promise.
        unsafe { self.means_plain(frontier, means) };
    }

    /// [`Texels::means`] one texel at a time.
    ///
    /// # Safety
    /// As for [`Texels::means`].
    #[inline(always)]
    unsafe fn means_plain(self, frontier: &[u32], means: &mut [f32]) {
        for (mean, &t) in means.iter_mut().zip(frontier) {
            // SAFETY: the caller's promise.
            let (sum, n) = unsafe { (self.sum(t as usize), self.count(t as usize)) };
            *mean = (sum / f64::from(n)) as f32;
        }
    }

    /// [`Texels::means`] four texels at a time, a lane each in 256-bit
    /// vectors of `f64`: each lane adds, divides and rounds as
    /// [`Texels::means_plain`] does, in the same order, so the same bits.
    ///
    /// # Safety
    /// As for [`Texels::means`], and the processor has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,popcnt")]
    unsafe fn means_avx2(self, frontier: &[u32], means: &mut [f32]) {
        use std::arch::x86_64::*;
        let whole = frontier.len() / 4 * 4;
        for (out, four) in means.chunks_exact_mut(4).zip(frontier.chunks_exact(4)) {
            let four: [u32; 4] = four.try_into().unwrap();
            let t = four.map(|t| neighbours(t as usize, self.stride));
            // SAFETY: the neighbours of texels off the border are in the
            // copy (the caller's promise).
            let at = |i: usize, k: usize| unsafe { *self.vals.get_unchecked(t[i][k]) };
            let mut sum = _mm256_setzero_pd();
            for k in 0..8 {
                let v = _mm_set_ps(at(3, k), at(2, k), at(1, k), at(0, k));
                sum = _mm256_add_pd(sum, _mm256_cvtps_pd(v));
            }
            // SAFETY: as above.
            let n = four.map(|t| unsafe { self.count(t as usize) } as i32);
            let n = _mm256_cvtepi32_pd(_mm_set_epi32(n[3], n[2], n[1], n[0]));
            let mean = _mm256_cvtpd_ps(_mm256_div_pd(sum, n));
            // SAFETY: `out` holds four values.
            unsafe { _mm_storeu_ps(out.as_mut_ptr(), mean) };
        }
        // SAFETY: the caller's promise.
        unsafe { self.means_plain(&frontier[whole..], &mut means[whole..]) };
    }

    /// How many of texel `t`'s eight neighbours are filled, from the bytes
    /// of 0 or 1 `hit`, three of a row at a time.
    ///
    /// # Safety
    /// As for [`Texels::means`].
    #[inline(always)]
    unsafe fn count(self, t: usize) -> u32 {
        let (hit, stride) = (self.hit, self.stride);
        debug_assert!(t > stride && t + stride + 3 < hit.len());
        // SAFETY: the four bytes from `at` lie within `hit` (see above).
        let three = |at: usize| unsafe { hit.as_ptr().add(at).cast::<u32>().read_unaligned() };
        (u32::from_le(three(t - stride - 1)) & 0x01_01_01).count_ones()
            + (u32::from_le(three(t - 1)) & 0x01_00_01).count_ones()
            + (u32::from_le(three(t + stride - 1)) & 0x01_01_01).count_ones()
    }

    /// The sum of texel `t`'s eight neighbours' values, in [`neighbours`]'
    /// order. The unfilled hold +0.0, and adding +0.0 changes no sum that
    /// starts at +0.0 (such a sum is never -0.0), so this is the sum of
    /// the filled neighbours alone, bit for bit.
    ///
    /// # Safety
    /// As for [`Texels::means`].
    #[inline(always)]
    unsafe fn sum(self, t: usize) -> f64 {
        debug_assert!(t > self.stride && t + self.stride + 1 < self.vals.len());
        let mut sum = 0.0f64;
        for k in neighbours(t, self.stride) {
            // SAFETY: the neighbours of a texel off the border are in the
            // copy.
            sum += f64::from(unsafe { *self.vals.get_unchecked(k) });
        }
        sum
    }
}

/// Texel `t`'s eight neighbours in the order their values are added: rows
/// above first, left to right.
#[inline(always)]
fn neighbours(t: usize, stride: usize) -> [usize; 8] {
    [
        t - stride - 1,
        t - stride,
        t - stride + 1,
        t - 1,
        t + 1,
        t + stride - 1,
        t + stride,
        t + stride + 1,
    ]
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// The definition, pass by pass over the whole map.
    fn padded_by_definition(m: &TexelMap, passes: u32) -> Vec<f32> {
        let (w, h) = (m.width as usize, m.height as usize);
        let mut img = m.displacement_f32();
        let mut filled: Vec<bool> = m.winner.iter().map(|&x| x != NONE).collect();
        for _ in 0..passes {
            let (prev, prev_filled) = (img.clone(), filled.clone());
            let mut changed = 0;
            for t in 0..w * h {
                let (x, y) = ((t % w) as i64, (t / w) as i64);
                if prev_filled[t] || m.owner[t] != NONE {
                    continue;
                }
                let (mut sum, mut n) = (0.0f64, 0u32);
                for dy in [-1i64, 0, 1] {
                    for dx in [-1i64, 0, 1] {
                        let (nx, ny) = (x + dx, y + dy);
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
                    img[t] = (sum / n as f64) as f32;
                    filled[t] = true;
                    changed += 1;
                }
            }
            if changed == 0 {
                break;
            }
        }
        img
    }

    /// `m.padded(passes)` is the definition's image, bit for bit.
    fn assert_pads_as_defined(m: &TexelMap, passes: u32) {
        let (a, b) = (m.padded(passes), padded_by_definition(m, passes));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (w, h) = (m.width, m.height);
        assert_eq!(bits(&a), bits(&b), "{w}x{h}, {passes} passes");
    }

    #[test]
    fn padding_by_frontier_is_the_definition() {
        let (high, low) = crate::samples::random_pair(9, 12, 300);
        let pair = crate::Pair::new(&high, &low).unwrap();
        let baker = crate::Baker::new(pair, crate::TreeKind::Octree);
        // Several bands (64 rows, or 4 x passes), one band, thin maps, rows
        // of the copy (the map's and two) at and around 64 and 128 texels.
        for (w, h, passes) in [
            (62, 20, 5),
            (63, 90, 7),
            (126, 9, 16),
            (127, 70, 4),
            (64, 48, 16),
            (33, 70, 3),
            (8, 8, 40),
            (1, 5, 2),
            (40, 300, 5),
            (50, 401, 30),
            (7, 130, 1),
        ] {
            let mut p = crate::BakeParams::new(w, h, 0.3);
            p.allow_empty = true;
            let m = baker.bake(&p).unwrap().map;
            assert_pads_as_defined(&m, passes);
        }
    }

    /// A map of scattered rectangles of hits, owned misses and empty
    /// texels, with depths of every magnitude: frontiers of every shape,
    /// across words of the masks and bands.
    pub(crate) fn scattered_map(seed: u64, w: u32, h: u32) -> TexelMap {
        let mut rng = crate::samples::Rng::new(seed);
        let n = (w * h) as usize;
        let (mut owner, mut winner, mut depth) = (vec![NONE; n], vec![NONE; n], vec![f64::NAN; n]);
        for _ in 0..(w * h / 40).max(3) {
            let (x0, y0) = (rng.next_u64() % u64::from(w), rng.next_u64() % u64::from(h));
            let (rw, rh) = (1 + rng.next_u64() % 9, 1 + rng.next_u64() % 5);
            let kind = rng.next_u64() % 4;
            for y in y0..(y0 + rh).min(u64::from(h)) {
                for x in x0..(x0 + rw).min(u64::from(w)) {
                    let t = (y * u64::from(w) + x) as usize;
                    owner[t] = if kind == 0 { NONE } else { 1 };
                    let hit = kind >= 2;
                    winner[t] = if hit { 7 } else { NONE };
                    // Depths near 1/2 give displacements near 0: sums of
                    // magnitudes 52 octaves apart, whose rounding shows
                    // the order they are added in.
                    let scale = 0.5f64.powi((rng.next_u64() % 52) as i32);
                    let z = 0.5 + rng.range(-0.5, 0.5) * scale;
                    depth[t] = if hit { z } else { f64::NAN };
                }
            }
        }
        TexelMap {
            width: w,
            height: h,
            max_dist: 0.37,
            owner: std::sync::Arc::new(owner),
            winner,
            depth,
        }
    }

    /// Each mean adds its neighbours in one order: an empty texel beside
    /// 1, -1 and 2^-53 (lost beside 1, kept beside 0) takes 0 or 2^-53 / 3
    /// by the order they come in. Every three of the eight neighbours, in
    /// every arrangement of those values, each in a block of its own.
    #[test]
    fn padding_adds_neighbours_in_the_fixed_order() {
        let around = [
            (0, 0),
            (1, 0),
            (2, 0),
            (0, 1),
            (2, 1),
            (0, 2),
            (1, 2),
            (2, 2),
        ];
        // The depths of 1, -1 and 2^-53 at D = 1 (displacement 1 - 2z).
        let depths = [0.0, 1.0, 0.5 - 0.5f64.powi(54)];
        let mut blocks = Vec::new();
        for p in 0..8 {
            for q in p + 1..8 {
                for r in q + 1..8 {
                    for order in [
                        [0, 1, 2],
                        [0, 2, 1],
                        [1, 0, 2],
                        [1, 2, 0],
                        [2, 0, 1],
                        [2, 1, 0],
                    ] {
                        blocks.push([(p, order[0]), (q, order[1]), (r, order[2])]);
                    }
                }
            }
        }
        let (w, h) = (4 * 19u32, 4 * blocks.len().div_ceil(19) as u32);
        let n = (w * h) as usize;
        // Owned misses between the blocks: never filled, never spread.
        let (mut owner, mut winner, mut depth) = (vec![1; n], vec![NONE; n], vec![f64::NAN; n]);
        for (b, block) in blocks.iter().enumerate() {
            let (x0, y0) = (4 * (b % 19), 4 * (b / 19));
            owner[(y0 + 1) * w as usize + x0 + 1] = NONE;
            for &(at, value) in block {
                let (dx, dy) = around[at];
                let t = (y0 + dy) * w as usize + x0 + dx;
                (winner[t], depth[t]) = (3, depths[value]);
            }
        }
        let m = TexelMap {
            width: w,
            height: h,
            max_dist: 1.0,
            owner: std::sync::Arc::new(owner),
            winner,
            depth,
        };
        let b = padded_by_definition(&m, 1);
        let tiny = (0.5f64.powi(53) / 3.0) as f32;
        let both = |v: &[f32]| v.contains(&0.0) && v.contains(&tiny);
        let centres: Vec<f32> = (0..blocks.len())
            .map(|k| b[(4 * (k / 19) + 1) * w as usize + 4 * (k % 19) + 1])
            .collect();
        assert!(both(&centres), "the order shows in the definition's means");
        assert_pads_as_defined(&m, 1);
    }

    /// The means made four at a time are those made one at a time, bit
    /// for bit, for frontiers of every length (whole groups of four and
    /// the rest), texels next to each other and apart, with values whose
    /// sums show the order they are added in.
    #[test]
    fn frontier_means_in_vectors_are_the_plain_means() {
        let mut rng = crate::samples::Rng::new(17);
        let (stride, rows) = (37, 12);
        let n = stride * rows;
        // Values whose sums round by the order they are added in: 1 and
        // -1 beside 2^-53, lost beside 1 and kept beside 0.
        let some = [0.0, 1.0, -1.0, 2f32.powi(-53), 3.0 * 2f32.powi(-54), 0.75];
        let vals: Vec<f32> = (0..n)
            .map(|_| some[(rng.next_u64() % 6) as usize])
            .collect();
        let mut hit: Vec<u8> = vals.iter().map(|&v| u8::from(v != 0.0)).collect();
        hit.extend([0; 4]);
        let texels = Texels {
            vals: &vals,
            hit: &hit,
            stride,
        };
        let inner: Vec<u32> = (stride + 1..n - stride - 1)
            .filter(|t| (1..stride - 1).contains(&(t % stride)))
            .map(|t| t as u32)
            .collect();
        for len in 0..=13 {
            for start in [0, 5, 40] {
                let frontier: Vec<u32> = inner[start..start + len]
                    .iter()
                    .enumerate()
                    .map(|(k, &t)| {
                        if k % 3 == 2 {
                            inner[(t as usize * 7) % inner.len()]
                        } else {
                            t
                        }
                    })
                    .collect();
                let (mut got, mut want) = (vec![0f32; len], vec![0f32; len]);
                // SAFETY: the texels are off the border; `hit` has four
                // bytes beyond.
                unsafe {
                    texels.means(&frontier, &mut got);
                    texels.means_plain(&frontier, &mut want);
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "{len} texels from {start}");
            }
        }
    }

    /// Padding in the winners' memory, reading filled texels off the
    /// depths, is the padding of the map, bit for bit (a map's depth is a
    /// number exactly where it has a winner).
    #[test]
    fn padding_a_map_in_its_own_memory_is_its_padding() {
        for seed in 0..12u64 {
            let (w, h) = (1 + (seed * 37 % 70) as u32, 1 + (seed * 53 % 40) as u32);
            let m = scattered_map(200 + seed, w, h);
            for passes in [0, 1, 3, 16] {
                let want = m.padded(passes);
                let got = m.clone().into_padded(passes);
                assert_eq!((got.width, got.height), (w, h));
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got.data), bits(&want), "{w}x{h}, {passes} passes");
            }
        }
    }

    #[test]
    fn padding_of_scattered_maps_is_the_definition() {
        for (seed, (w, h, passes)) in [
            (63, 40, 6),
            (64, 70, 16),
            (126, 33, 3),
            (200, 300, 9),
            (129, 520, 16),
            (1, 50, 4),
        ]
        .into_iter()
        .enumerate()
        {
            assert_pads_as_defined(&scattered_map(seed as u64, w, h), passes);
        }
        // Maps of random sizes and ring counts: passes whose rows end in
        // every place within a block of rows, frontiers of every length.
        let mut rng = crate::samples::Rng::new(41);
        for seed in 0..40 {
            let w = 1 + (rng.next_u64() % 150) as u32;
            let h = 1 + (rng.next_u64() % 90) as u32;
            let passes = 1 + (rng.next_u64() % 20) as u32;
            assert_pads_as_defined(&scattered_map(100 + seed, w, h), passes);
        }
    }
}
