//! OpenEXR's RLE compression of one block, byte for byte what the `exr`
//! crate writes, in fewer passes: the crate copies a block four times
//! (clone, byte split, predictor, runs), the displacement map's default
//! encoding spent most of its time there (bunny at 2048: RLE 67 ms of one
//! core, uncompressed 5). The test `exr_blocks_compressed_in_parallel_are_
//! the_crates_own_file` in `encode.rs` and the ones below hold it to the
//! crate's bytes.

/// Runs shorter than this are written as literals.
const MIN_RUN: usize = 3;
/// The longest literal; a run is at most one longer.
const MAX_RUN: usize = 127;

/// The bytes of a block as OpenEXR stores them under RLE: `raw` (the
/// samples, little-endian) split into its even and odd bytes, each byte
/// replaced by its difference from the one before plus 128, then
/// run-length coded. `None` where that is not smaller than `raw` (the
/// file then holds `raw` itself).
pub(crate) fn compress(raw: &[u8]) -> Option<Vec<u8>> {
    let n = raw.len();
    if n == 0 {
        return None;
    }
    let half = n.div_ceil(2);
    let mut split = vec![0u8; n];
    let (even, odd) = split.split_at_mut(half);
    for (k, pair) in raw.chunks_exact(2).enumerate() {
        even[k] = pair[0];
        odd[k] = pair[1];
    }
    if n % 2 == 1 {
        even[half - 1] = raw[n - 1];
    }
    let mut previous = split[0];
    for b in &mut split[1..] {
        let v = *b;
        *b = v.wrapping_sub(previous).wrapping_add(128);
        previous = v;
    }
    let out = runs(&split);
    (out.len() < n).then_some(out)
}

/// The run-length tokens of `d`: a run of 3 to 128 equal bytes as its
/// length less one and the byte, anything else as up to 127 literals
/// after their count, negated.
fn runs(d: &[u8]) -> Vec<u8> {
    let n = d.len();
    let mut out = Vec::with_capacity(n + n / MAX_RUN + 2);
    let mut start = 0;
    while start < n {
        let b = d[start];
        let limit = (start + MAX_RUN + 1).min(n);
        let run = run_length(d, start, limit);
        if run >= MIN_RUN {
            out.push((run - 1) as u8);
            out.push(b);
            start += run;
            continue;
        }
        // Literals up to where a run of three begins, at most MAX_RUN of
        // them.
        let end = run_start(d, start + 1, (start + MAX_RUN).min(n));
        out.push((start as i64 - end as i64) as u8);
        out.extend_from_slice(&d[start..end]);
        start = end;
    }
    out
}

/// How many bytes from `start` on, up to `limit`, equal `d[start]`:
/// sixteen at a time, as [`run_start`] looks.
fn run_length(d: &[u8], start: usize, limit: usize) -> usize {
    let b = d[start];
    let mut k = start;
    while k + 16 <= limit {
        let w: &[u8; 16] = d[k..k + 16].try_into().unwrap();
        let differ = !equal_to(w, b) & 0xffff;
        if differ != 0 {
            return k - start + differ.trailing_zeros() as usize;
        }
        k += 16;
    }
    k - start + d[k..limit].iter().take_while(|&&c| c == b).count()
}

/// The first `k` in `from..stop` where three equal bytes begin, or `stop`;
/// one within the last two bytes of `d` does not count. Sixteen places at
/// a time, as a mask with no branch within (vector compares): in a float
/// map's bytes runs are rare.
fn run_start(d: &[u8], from: usize, stop: usize) -> usize {
    let last = stop.min(d.len().saturating_sub(2));
    let mut k = from;
    while k + 16 <= last {
        let w: &[u8; 18] = d[k..k + 18].try_into().unwrap();
        let mask = threes(w);
        if mask != 0 {
            return k + mask.trailing_zeros() as usize;
        }
        k += 16;
    }
    (k..last)
        .find(|&k| d[k] == d[k + 1] && d[k + 1] == d[k + 2])
        .unwrap_or(stop)
}

/// Bit `j` set where `w[j] == b`.
#[inline(always)]
fn equal_to(w: &[u8; 16], b: u8) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of every x86-64; the load reads `w`'s 16
        // bytes, unaligned.
        unsafe {
            let v = _mm_loadu_si128(w.as_ptr().cast());
            _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8(b as i8))) as u32
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let mut mask = 0u32;
        for (j, &c) in w.iter().enumerate() {
            mask |= u32::from(c == b) << j;
        }
        mask
    }
}

/// Bit `j` set where `w[j]`, `w[j + 1]` and `w[j + 2]` are equal.
#[inline(always)]
fn threes(w: &[u8; 18]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of every x86-64; the loads read 16 bytes
        // each from offsets 0, 1 and 2 of `w`'s 18.
        unsafe {
            let x = _mm_loadu_si128(w.as_ptr().cast());
            let y = _mm_loadu_si128(w.as_ptr().add(1).cast());
            let z = _mm_loadu_si128(w.as_ptr().add(2).cast());
            let both = _mm_and_si128(_mm_cmpeq_epi8(x, y), _mm_cmpeq_epi8(y, z));
            _mm_movemask_epi8(both) as u32
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let mut mask = 0u32;
        for j in 0..16 {
            mask |= u32::from((w[j] == w[j + 1]) & (w[j + 1] == w[j + 2])) << j;
        }
        mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crate's token packing, as written there (exr 1.74,
    /// `compression::rle::pack_rle_tokens`), for comparison.
    fn crate_runs(data_le: &[u8]) -> Vec<u8> {
        let mut compressed_le = Vec::with_capacity(data_le.len());
        let mut run_start = 0;
        let mut run_end = 1;
        while run_start < data_le.len() {
            while run_end < data_le.len()
                && data_le[run_start] == data_le[run_end]
                && ((run_end - run_start) as i32) - 1 < (MAX_RUN as i32)
            {
                run_end += 1;
            }
            if run_end - run_start >= MIN_RUN {
                compressed_le.push((((run_end - run_start) as i32) - 1) as u8);
                compressed_le.push(data_le[run_start]);
                run_start = run_end;
            } else {
                while run_end < data_le.len()
                    && (run_end + 1 >= data_le.len()
                        || data_le[run_end] != data_le[run_end + 1]
                        || run_end + 2 >= data_le.len()
                        || data_le[run_end + 1] != data_le[run_end + 2])
                    && run_end - run_start < MAX_RUN
                {
                    run_end += 1;
                }
                compressed_le.push(((run_start as i32) - (run_end as i32)) as u8);
                compressed_le.extend_from_slice(&data_le[run_start..run_end]);
                run_start = run_end;
                run_end += 1;
            }
        }
        compressed_le
    }

    /// The vector masks are the byte-by-byte comparisons.
    #[test]
    fn masks_are_the_bytewise_comparisons() {
        let mut rng = crate::samples::Rng::new(3);
        for _ in 0..20_000 {
            let alphabet = 1 + rng.next_u64() % 4;
            let w: [u8; 18] = std::array::from_fn(|_| (rng.next_u64() % alphabet) as u8 * 85);
            let (head, b) = (<&[u8; 16]>::try_from(&w[..16]).unwrap(), w[0]);
            let equal: u32 = (0..16).map(|j| u32::from(w[j] == b) << j).sum();
            let threes: u32 = (0..16)
                .map(|j| u32::from(w[j] == w[j + 1] && w[j + 1] == w[j + 2]) << j)
                .sum();
            assert_eq!(equal_to(head, b), equal, "{w:?}");
            assert_eq!(super::threes(&w), threes, "{w:?}");
        }
    }

    #[test]
    fn runs_are_the_crates_tokens() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for case in 0..4000 {
            let n = (next() % 700) as usize;
            // Runs of every length around the limits, literals between.
            let mut d = Vec::with_capacity(n);
            while d.len() < n {
                let len = match next() % 4 {
                    0 => (next() % 4) as usize,
                    1 => 126 + (next() % 4) as usize,
                    2 => 250 + (next() % 10) as usize,
                    _ => (next() % 40) as usize,
                };
                let v = (next() % if case % 2 == 0 { 3 } else { 256 }) as u8;
                d.extend(std::iter::repeat_n(v, len.min(n - d.len())));
            }
            assert_eq!(runs(&d), crate_runs(&d), "{d:?}");
        }
        for d in [
            &[][..],
            &[1],
            &[1, 1],
            &[1, 1, 1],
            &[1, 2, 2],
            &[1, 2, 2, 2],
        ] {
            assert_eq!(runs(d), crate_runs(d), "{d:?}");
        }
    }

    #[test]
    fn a_block_that_does_not_shrink_is_stored_raw() {
        let mut x = 0x9e37_79b9u32;
        let noise: Vec<u8> = (0..64)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as u8
            })
            .collect();
        assert!(compress(&noise).is_none());
        let flat = vec![0u8; 64];
        assert!(compress(&flat).is_some_and(|c| c.len() < 64));
        assert!(compress(&[]).is_none());
    }
}
