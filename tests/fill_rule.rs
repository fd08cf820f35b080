//! The fill rule (SPEC 4 and 6): a triangulation that tiles the UV square
//! covers every texel exactly once, edges and vertices through texel centres
//! included, whatever the windings.

mod common;

use common::{big_plane, mesh, unit_square_low};
use dispbake::samples::Rng;
use dispbake::{LowSetup, Pair, NONE};
use proptest::prelude::*;

/// A jittered `n x n` grid over the unit square, each quad split along a
/// random diagonal, each triangle wound either way. Vertices sit on a grid of
/// `1 / (2 size)` (texel centres and corners) when `on_centres`; the jitter
/// (0.15 of a cell) keeps every quad convex.
fn tiling(seed: u64, n: u32, size: u32, on_centres: bool) -> dispbake::Mesh {
    let mut rng = Rng::new(seed);
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let mut u = i as f64 / n as f64;
            let mut v = j as f64 / n as f64;
            if i > 0 && i < n {
                u += rng.range(-0.15, 0.15) / n as f64;
            }
            if j > 0 && j < n {
                v += rng.range(-0.15, 0.15) / n as f64;
            }
            if on_centres {
                let q = 2.0 * size as f64;
                u = (u * q).round() / q;
                v = (v * q).round() / q;
            }
            positions.push([u as f32, v as f32, 0.0]);
            uvs.push([u as f32, v as f32]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            let pair = if rng.next_u64() & 1 == 0 {
                [[a, b, c], [a, c, d]]
            } else {
                [[a, b, d], [b, c, d]]
            };
            for t in pair {
                triangles.push(if rng.next_u64() & 1 == 0 {
                    t
                } else {
                    [t[0], t[2], t[1]]
                });
            }
        }
    }
    mesh("tiling", positions, Some(uvs), triangles)
}

fn check_tiles(seed: u64, n: u32, size: u32, on_centres: bool) {
    // Rounding to half texels must not move vertices across each other.
    let n = if on_centres {
        n.min(size / 2).max(1)
    } else {
        n
    };
    let low = tiling(seed, n, size, on_centres);
    let pair = Pair::new(&low, &low).unwrap();
    let setup = LowSetup::new(&pair.low, size, size);
    assert_eq!(setup.skips().unusable(), 0);
    if let Some(t) = setup.owner.iter().position(|&o| o == NONE) {
        panic!(
            "texel ({}, {}) owned by no triangle",
            t as u32 % size,
            t as u32 / size
        );
    }
    assert_eq!(setup.overlap, 0, "texels covered twice");
}

#[test]
fn fixed_tilings_cover_every_texel_once() {
    for (seed, n, size) in [(1, 4, 16), (2, 7, 64), (3, 16, 64), (4, 3, 5), (5, 32, 128)] {
        check_tiles(seed, n, size, false);
        check_tiles(seed, n, size, true);
    }
}

#[test]
fn a_grid_through_texel_centres_has_no_doubles() {
    // Every vertex on a texel centre, every edge through a row of centres.
    let size = 16;
    let n = 7;
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            // Two texels apart, on texel centres: diagonals pass through
            // centres too.
            let (u, v) = ((2 * i) as f32 + 0.5, (2 * j) as f32 + 0.5);
            let (u, v) = (u / size as f32, v / size as f32);
            positions.push([u, v, 0.0]);
            uvs.push([u, v]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            triangles.extend([[a, b, c], [a, c, d]]);
        }
    }
    let low = mesh("grid", positions, Some(uvs), triangles);
    let pair = Pair::new(&low, &low).unwrap();
    let setup = LowSetup::new(&pair.low, size, size);
    assert_eq!(setup.overlap, 0);
    // The grid spans the centres of columns 0..=14 and rows 1..=15 (y down).
    // Its left and top edges are in, its right and bottom edges out.
    for y in 0..size {
        for x in 0..size {
            let owned = setup.owner[(y * size + x) as usize] != NONE;
            assert_eq!(owned, x < 14 && (1..15).contains(&y), "texel ({x}, {y})");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_tilings_cover_every_texel_once(seed in any::<u64>(), n in 1u32..24, size in 1u32..96, on_centres in any::<bool>()) {
        check_tiles(seed, n, size, on_centres);
    }
}

/// Cases the property test once shrank a failure to (saved explicitly, so
/// that a change of the strategy cannot lose them).
#[test]
fn saved_property_cases_still_hold() {
    check_tiles(422035899320295429, 9, 1, true);
}

#[test]
fn the_lowest_index_owns_a_texel_several_cover() {
    // SPEC 4 with a known answer: the square's first triangle listed twice,
    // then a triangle over the whole square. Every texel of the first
    // triangle belongs to index 0, the rest of the square to index 2, and
    // index 1 owns nothing.
    let low = unit_square_low();
    let first = low.triangles[0];
    let mut twice = low.clone();
    twice.triangles = vec![first, first];
    let big = [[-1.0f32, -1.0, 0.0], [3.0, -1.0, 0.0], [-1.0, 3.0, 0.0]];
    let base = twice.positions.len() as u32;
    twice.positions.extend(big);
    twice
        .uvs
        .as_mut()
        .unwrap()
        .extend(big.map(|p| [p[0], p[1]]));
    twice.triangles.push([base, base + 1, base + 2]);
    let alone = dispbake::LowSetup::new(
        &Pair::new(&big_plane(|_, _| 0.0, false), &{
            let mut m = low.clone();
            m.triangles = vec![first];
            m
        })
        .unwrap()
        .low,
        32,
        32,
    );
    let pair = Pair::new(&big_plane(|_, _| 0.0, false), &twice).unwrap();
    let setup = dispbake::LowSetup::new(&pair.low, 32, 32);
    let count = |s: &dispbake::LowSetup, i: u32| s.owner.iter().filter(|&&o| o == i).count();
    assert!(count(&alone, 0) > 400);
    assert_eq!(count(&setup, 0), count(&alone, 0));
    assert_eq!(count(&setup, 1), 0);
    assert_eq!(count(&setup, 2), 32 * 32 - count(&alone, 0));
    // Every texel of the first triangle is covered three times.
    assert_eq!(setup.overlap, count(&alone, 0) as u64);
}
