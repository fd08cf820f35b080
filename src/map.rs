//! The result of a bake (SPEC 8): per texel the owner, the winner and the
//! depth, with its counts and its fingerprint.

use std::sync::Arc;

use rayon::prelude::*;

use crate::limits::NONE;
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
        // In parallel, by blocks: two passes over tens of megabytes at 2048.
        let count = |v: &[u32]| -> u64 {
            v.par_chunks(1 << 16)
                .map(|c| c.iter().filter(|&&x| x != NONE).count() as u64)
                .sum()
        };
        let (owned, hit) = rayon::join(|| count(&self.owner), || count(&self.winner));
        TexelCounts {
            total: self.owner.len() as u64,
            owned,
            hit,
            miss: owned - hit,
            overlap: 0,
        }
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
