//! The limits and sentinels every stage shares, in a leaf module so that the
//! input layer can check them without depending on the stages above it.

/// The value of an empty texel in the owner and winner maps, and of "no
/// triangle" anywhere a triangle index is expected.
pub const NONE: u32 = u32::MAX;

/// The largest side of a map (SPEC 1).
pub const MAX_SIZE: u32 = 16384;

/// The most low triangles a mesh may have: the owner map marks a doubly
/// covered texel with the top bit of its index while a band is scanned.
pub const MAX_LOW_TRIANGLES: usize = (1usize << 31) - 1;

/// Bytes of working memory a bake needs per texel (owner, winner, depth,
/// and the output images).
pub const BYTES_PER_TEXEL: u64 = 4 + 4 + 8 + 4 + 4 + 2;
