//! `verify`: the reference's verdict on maps from files, the project's own
//! (which must pass their profiles) and mutated copies (which must fail).

mod common;

use common::*;
use dispbake::{Backend, BakeParams, Baker, Encoding, MapFile, Profile, TreeKind, VerifyOptions};

fn bunny_baker() -> Baker {
    Baker::new(bunny_pair(), TreeKind::Octree)
}

fn options(baker: &Baker, profile: Profile) -> VerifyOptions {
    VerifyOptions::new(profile, baker.pair().default_max_dist())
}

/// `baker.verify_with_progress`'s verdict, and the progress lines it told.
fn logged(
    baker: &Baker,
    file: &MapFile,
    opts: &VerifyOptions,
) -> (dispbake::Result<dispbake::Verdict>, Vec<String>) {
    let lines = std::cell::RefCell::new(Vec::new());
    let v = baker.verify_with_progress(file, opts, &|line| {
        lines.borrow_mut().push(line.to_string())
    });
    (v, lines.into_inner())
}

/// The outputs of a bake with `backend` at `size`, as the command line
/// writes them.
fn written(baker: &Baker, backend: Backend, size: u32, dir: &std::path::Path) {
    let p = BakeParams::new(size, size, baker.pair().default_max_dist());
    write_outputs(&baker.bake_with(backend, &p).unwrap().map, dir);
}

/// The bunny's baker, its CPU map at 128 written (EXR, PNG) into a fresh
/// folder `name`, and the EXR read back.
fn bunny_map_128(name: &str) -> (Baker, std::path::PathBuf, MapFile) {
    let baker = bunny_baker();
    let dir = temp_dir(name);
    written(&baker, Backend::Cpu, 128, &dir);
    let exr = MapFile::read(&dir.join("displacement.exr"), None, None).unwrap();
    (baker, dir, exr)
}

#[test]
fn the_projects_own_maps_pass_their_profiles() {
    let baker = bunny_baker();
    let dir = temp_dir("verify-own");
    written(&baker, Backend::Cpu, 256, &dir);
    let exr = MapFile::read(&dir.join("displacement.exr"), None, None).unwrap();
    let v = baker
        .verify(&exr, &options(&baker, Profile::Exact))
        .unwrap();
    assert!(v.within_bounds, "{:?}", v.failures);
    assert_eq!(v.agree, 1.0);
    assert!(
        v.compared > 20_000 && v.islands.len() > 10,
        "{} {}",
        v.compared,
        v.islands.len()
    );
    // The PNG is quantized to 16 bits: within the rasterizer's bounds.
    let png = MapFile::read(&dir.join("displacement.png"), None, None).unwrap();
    let v = baker
        .verify(&png, &options(&baker, Profile::Rasterizer))
        .unwrap();
    assert!(v.within_bounds, "{:?}", v.failures);
    assert_eq!(v.reading.encoding, Encoding::Normalized);
    let v = baker
        .verify(&png, &options(&baker, Profile::Exact))
        .unwrap();
    assert!(!v.within_bounds, "a 16-bit PNG is not the f32 bits");
}

#[test]
fn a_mutated_map_fails_and_says_where() {
    let baker = bunny_baker();
    let dir = temp_dir("verify-mutated");
    written(&baker, Backend::Cpu, 256, &dir);
    let good = MapFile::read(&dir.join("displacement.exr"), None, None).unwrap();
    let d = baker.pair().default_max_dist();
    // One texel's last bit: the exact profile fails, the ray one does not.
    let v = baker
        .verify(&good, &options(&baker, Profile::Exact))
        .unwrap();
    let t = v
        .reference
        .iter()
        .position(|r| !r.is_nan() && *r != 0.0)
        .unwrap();
    let mut one = good.clone();
    one.values[t] = f32::from_bits(one.values[t].to_bits() ^ 1);
    let v = baker
        .verify(&one, &options(&baker, Profile::Exact))
        .unwrap();
    assert!(!v.within_bounds);
    assert_eq!(
        (v.worst.len(), v.worst[0].x as usize, v.worst[0].y as usize),
        (1, t % 256, t / 256)
    );
    assert!(
        baker
            .verify(&one, &options(&baker, Profile::Ray))
            .unwrap()
            .within_bounds
    );
    // One island shifted by 0.01 D: the overall share holds, the island fails.
    let v = baker.verify(&good, &options(&baker, Profile::Ray)).unwrap();
    let big = v
        .islands
        .iter()
        .filter(|i| (64..300).contains(&i.texels))
        .max_by_key(|i| i.texels)
        .unwrap();
    let owner = big.low_triangle;
    let setup = baker.low_setup(256, 256);
    let island_texels = island(&setup.owner, 256, big.first);
    assert!(
        island_texels.len() >= 64 && island_texels.len() < v.compared as usize / 50,
        "{}",
        island_texels.len()
    );
    let mut shifted = good.clone();
    for &t in &island_texels {
        shifted.values[t] += (0.01 * d) as f32;
    }
    let v = baker
        .verify(&shifted, &options(&baker, Profile::Ray))
        .unwrap();
    assert!(v.agree >= 0.98, "{}", v.agree);
    assert!(!v.within_bounds, "{:?}", v.failures);
    assert_eq!(v.failed_islands, 1, "{:?}", v.failures);
    assert!(
        v.failures.iter().any(|f| f.contains("UV islands")),
        "{:?}",
        v.failures
    );
    let _ = owner;
}

/// The texels of the UV island (4-connected owned texels) of texel
/// `first` of a square map `w` texels wide.
fn island(owner: &[u32], w: usize, (x0, y0): (u32, u32)) -> Vec<usize> {
    let mut seen = vec![false; w * w];
    let mut stack = vec![y0 as usize * w + x0 as usize];
    let mut out = Vec::new();
    while let Some(t) = stack.pop() {
        if seen[t] || owner[t] == dispbake::NONE {
            continue;
        }
        seen[t] = true;
        out.push(t);
        let (x, y) = (t % w, t / w);
        let near = [
            (x > 0).then(|| t - 1),
            (x + 1 < w).then(|| t + 1),
            (y > 0).then(|| t - w),
            (y + 1 < w).then(|| t + w),
        ];
        stack.extend(near.into_iter().flatten());
    }
    out
}

/// A map that lacks texels inside UV islands fails, though every value it
/// has agrees: an island gone, every other island gone, two texels in a
/// hundred gone. Texels lacking on the islands' edges only, where a
/// rasterizer's convention decides coverage (Blender leaves out those on
/// some edges), do not fail it.
#[test]
fn a_map_lacking_texels_inside_islands_fails_though_the_rest_agrees() {
    let (baker, _, good) = bunny_map_128("verify-lacking");
    let setup = baker.low_setup(128, 128);
    let owner = &setup.owner;
    let v = baker.verify(&good, &options(&baker, Profile::Ray)).unwrap();
    assert!(
        v.within_bounds && v.coverage.inside > 2000,
        "{:?}",
        v.coverage
    );
    let mut islands: Vec<Vec<usize>> = v
        .islands
        .iter()
        .map(|i| island(owner, 128, i.first))
        .collect();
    islands.sort_by_key(|i| std::cmp::Reverse(i.len()));
    let without = |gone: &dyn Fn(usize) -> bool| {
        let mut m = good.clone();
        m.mask = Some((0..m.values.len()).map(|t| !gone(t)).collect());
        baker.verify(&m, &options(&baker, Profile::Ray)).unwrap()
    };
    let failed = |v: &dispbake::Verdict, what: &str| {
        assert!(!v.within_bounds, "{what}: {:?}", v.coverage);
        assert_eq!(v.agree, 1.0, "{what}: what the map has agrees");
        v.failures.join("; ")
    };
    // An island of a few percent of the map.
    let first = islands.iter().find(|i| i.len() < 300).unwrap();
    assert!(first.len() >= 64, "{}", first.len());
    let said = failed(&without(&|t| first.contains(&t)), "an island gone");
    assert!(
        said.contains("1 UV islands with a value on fewer than 90.0%"),
        "{said}"
    );
    // The same island as NaN in a map without a mask, under each profile.
    let mut nan = good.clone();
    for &t in first {
        nan.values[t] = f32::NAN;
    }
    for profile in [Profile::Ray, Profile::Rasterizer] {
        let v = baker.verify(&nan, &options(&baker, profile)).unwrap();
        let said = failed(&v, "an island of NaN");
        assert!(
            said.contains("1 UV islands with a value on fewer than"),
            "{said}"
        );
    }
    // Every other island of 64 texels or more.
    let gone: Vec<usize> = islands.iter().step_by(2).flatten().copied().collect();
    let said = failed(&without(&|t| gone.contains(&t)), "half the islands gone");
    assert!(said.contains("the map has no value on"), "{said}");
    // Two texels in a hundred, scattered.
    let said = failed(&without(&|t| t % 50 == 7), "scattered texels gone");
    assert!(said.contains("the map has no value on 2."), "{said}");
    assert!(
        !said.contains("another way"),
        "a note on values for a map whose values agree: {said}"
    );
    // The islands' edges: every owned texel with an unowned 4-neighbour.
    let edge = |t: usize| {
        let (x, y) = (t % 128, t / 128);
        owner[t] != dispbake::NONE
            && (x == 0
                || y == 0
                || x == 127
                || y == 127
                || [t - 1, t + 1, t - 128, t + 128]
                    .iter()
                    .any(|&u| owner[u] == dispbake::NONE))
    };
    let v = without(&edge);
    assert!(v.within_bounds, "{:?}", v.failures);
    assert!(v.coverage.only_reference > 1000, "{:?}", v.coverage);
    assert_eq!(v.coverage.inside_missing, 0);
}

#[test]
fn conventions_read_the_other_way_are_named_in_the_hint() {
    let (baker, _, good) = bunny_map_128("verify-conventions");
    let (w, h) = (good.width as usize, good.height as usize);
    let mut flipped = good.clone();
    for y in 0..h {
        flipped.values[y * w..(y + 1) * w]
            .copy_from_slice(&good.values[(h - 1 - y) * w..(h - y) * w]);
    }
    let v = baker
        .verify(&flipped, &options(&baker, Profile::Ray))
        .unwrap();
    assert!(!v.within_bounds);
    let hint = v.hint.expect("a hint");
    assert!(
        hint.contains("with --flip-v") && hint.contains("100.0% agree"),
        "{hint}"
    );
    let mut o = options(&baker, Profile::Ray);
    o.flip_v = true;
    assert!(baker.verify(&flipped, &o).unwrap().within_bounds);
    // Negated.
    let mut negated = good.clone();
    negated.values.iter_mut().for_each(|v| *v = -*v);
    let v = baker
        .verify(&negated, &options(&baker, Profile::Ray))
        .unwrap();
    assert!(v.hint.expect("a hint").contains("with --negate"));
    // A raw map read as normalized.
    let mut o = options(&baker, Profile::Ray);
    o.encoding = Some(Encoding::Normalized);
    let v = baker.verify(&good, &o).unwrap();
    assert!(v.hint.expect("a hint").contains("with --encoding raw"));
    // A good map gets no hint.
    assert!(baker
        .verify(&good, &options(&baker, Profile::Ray))
        .unwrap()
        .hint
        .is_none());
}

#[test]
fn a_map_with_nothing_where_the_reference_hits_fails() {
    let baker = bunny_baker();
    let dir = temp_dir("verify-nothing");
    written(&baker, Backend::Cpu, 64, &dir);
    let mut masked = MapFile::read(&dir.join("displacement.exr"), None, None).unwrap();
    masked.mask = Some(vec![false; masked.values.len()]);
    let v = baker
        .verify(&masked, &options(&baker, Profile::Ray))
        .unwrap();
    assert!(!v.within_bounds);
    assert_eq!(v.compared, 0);
    assert!(v.coverage.only_reference > 1000);
}

#[test]
fn the_hard_cases_judge_their_reference_maps_and_catch_a_wrong_one() {
    let dir = temp_dir("verify-cases");
    let cases = dispbake::cases(5, 7);
    assert_eq!(cases.len(), 5);
    let kinds: std::collections::BTreeSet<&str> = cases.iter().map(|c| c.what.as_str()).collect();
    assert_eq!(kinds.len(), 5, "every kind once");
    dispbake::write_cases(&dir, &cases).unwrap();
    let entries = dispbake::read_cases(&dir).unwrap();
    assert_eq!(entries.len(), 5);
    let maps = temp_dir("verify-cases-maps");
    for c in &entries {
        std::fs::copy(
            dir.join(&c.name).join("reference.exr"),
            maps.join(format!("{}.exr", c.name)),
        )
        .unwrap();
    }
    let opts = VerifyOptions::new(Profile::Exact, 1.0);
    let all = dispbake::verify_cases(&dir, &maps, &opts, None, None).unwrap();
    for (c, v) in &all {
        let v = v.as_ref().unwrap();
        assert!(v.within_bounds, "{}: {:?}", c.name, v.failures);
        assert!(v.compared > 0, "{}", c.name);
    }
    // The 16-bit PNG of one case is not the f32 bits; a missing map is an error.
    std::fs::remove_file(maps.join("case-001.exr")).unwrap();
    std::fs::copy(
        dir.join("case-001/reference.png"),
        maps.join("case-001.png"),
    )
    .unwrap();
    std::fs::remove_file(maps.join("case-002.exr")).unwrap();
    let all = dispbake::verify_cases(&dir, &maps, &opts, None, None).unwrap();
    assert!(!all[1].1.as_ref().unwrap().within_bounds);
    assert!(all[2].1.is_err());
    assert!(all[0].1.as_ref().unwrap().within_bounds);
}

/// Blender's bake of the bunny at 256 (`tests/data/README.md` says how it
/// was made): a ray-casting baker no one here wrote.
fn blender_map() -> MapFile {
    MapFile::read(
        &meshes_dir().join("blender-bunny-256.exr"),
        Some("R"),
        Some("A"),
    )
    .unwrap()
}

#[test]
fn a_bake_along_smooth_normals_fails_and_is_named_so() {
    let baker = bunny_baker();
    let path = meshes_dir().join("blender-bunny-256-smooth.exr");
    let smooth = MapFile::read(&path, Some("R"), Some("A")).unwrap();
    let v = baker
        .verify(&smooth, &options(&baker, Profile::Ray))
        .unwrap();
    assert!(!v.within_bounds && v.hint.is_none());
    assert!(v.agree < 0.9, "{}", v.agree);
    let said = v.failures.join("; ");
    assert!(said.contains("interpolated (smooth) normals"), "{said}");
    // Not said of a map that is out by more than ten times the tolerance
    // (the flat bake moved by 0.05 D), nor under the exact profile.
    let mut moved = blender_map();
    let d = baker.pair().default_max_dist();
    moved
        .values
        .iter_mut()
        .for_each(|v| *v += (0.05 * d) as f32);
    for (file, profile) in [(&moved, Profile::Ray), (&blender_map(), Profile::Exact)] {
        let v = baker.verify(file, &options(&baker, profile)).unwrap();
        assert!(!v.within_bounds);
        assert!(
            !v.failures.join("; ").contains("smooth"),
            "{:?}",
            v.failures
        );
    }
}

/// Blender's bake with a distance of 0.0004, less than `D`: read without
/// its mask, its misses are zeros, put down to that distance (the one
/// named), not to another projection; read with the mask, they are
/// missing coverage, and no zero is compared.
#[test]
fn a_bake_with_a_smaller_distance_is_named_so() {
    let baker = bunny_baker();
    let path = meshes_dir().join("blender-bunny-256-near.exr");
    let opts = options(&baker, Profile::Ray);
    let near = MapFile::read(&path, Some("R"), None).unwrap();
    let v = baker.verify(&near, &opts).unwrap();
    assert!(!v.within_bounds && v.hint.is_none());
    let said = v.failures.join("; ");
    assert!(
        said.contains("its baker looked for surfaces only that far")
            && said.contains("--max-dist 0.0004?"),
        "{said}"
    );
    assert!(!said.contains("measured another way"), "{said}");
    let masked = MapFile::read(&path, Some("R"), Some("A")).unwrap();
    let v = baker.verify(&masked, &opts).unwrap();
    assert!(!v.within_bounds);
    assert!(
        !v.failures.join("; ").contains("for a miss"),
        "{:?}",
        v.failures
    );
}

/// Maps sampled on texel grids other than SPEC 1's centres, each made
/// here by baking the pair with its low UVs moved (the reference's centres
/// then meet the surface where that grid samples), by moving a good map's
/// texels, or by averaging a bake at twice the size: out of bounds, and
/// the grid named. A map wrong in other
/// ways, and Blender's, get no such note.
#[test]
fn a_map_sampled_on_another_texel_grid_is_named() {
    let (baker, _, good) = bunny_map_128("verify-grid");
    let n = good.width as f32;
    let moved = |f: &dyn Fn([f32; 2]) -> [f32; 2]| -> MapFile {
        let mut pair = baker.pair().clone();
        for t in &mut pair.low {
            t.uv = t.uv.map(f);
        }
        let p = BakeParams::new(128, 128, baker.pair().default_max_dist());
        let map = Baker::new(pair, TreeKind::Octree).bake(&p).unwrap().map;
        MapFile {
            values: map.displacement_f32(),
            ..good.clone()
        }
    };
    let mut column = good.clone();
    for row in column.values.chunks_mut(128) {
        row.rotate_right(1);
    }
    // Antialiased: the mean of the hits of 2 x 2 samples a texel, from
    // the bake at 256.
    let fine = baker
        .bake(&BakeParams::new(256, 256, baker.pair().default_max_dist()))
        .unwrap()
        .map;
    let mut averaged = good.clone();
    for (t, v) in averaged.values.iter_mut().enumerate() {
        let (x, y) = (t % 128, t / 128);
        let hits: Vec<f64> = [(0, 0), (1, 0), (0, 1), (1, 1)]
            .iter()
            .filter_map(|(i, j)| fine.displacement((2 * y + j) * 256 + 2 * x + i))
            .collect();
        *v = (hits.iter().sum::<f64>() / hits.len() as f64) as f32;
    }
    let named = |file: &MapFile| {
        let (v, lines) = logged(&baker, file, &options(&baker, Profile::Ray));
        let v = v.unwrap();
        assert!(!v.within_bounds && v.hint.is_none(), "{:?}", v.failures);
        // The reference's bake, the one with back faces culled, then the
        // grids' bakes, each said first.
        assert!(
            lines.len() == 3
                && lines[0].starts_with("baking the CPU reference at 128x128")
                && lines[1].contains("baking the reference with --cull-backfaces")
                && lines[2].contains("baking the reference on other texel grids"),
            "{lines:?}"
        );
        v.failures
            .into_iter()
            .find(|f| f.contains("than at SPEC 1's texel centres"))
    };
    // Within --max-memory: 800 kB hold the reference and the verdict at
    // 128 x 128 (about 45 bytes a texel), not the grids' bakes beside
    // them; 100 kB not even the reference.
    let corners = moved(&|[u, v]| [u + 0.5 / n, v - 0.5 / n]);
    let tight = |bytes: u64| VerifyOptions {
        max_memory: Some(bytes),
        ..options(&baker, Profile::Ray)
    };
    let (v, lines) = logged(&baker, &corners, &tight(800_000));
    let v = v.unwrap();
    assert!(!v.within_bounds, "{:?}", v.failures);
    assert!(
        !v.failures.join("; ").contains("texel centres"),
        "{:?}",
        v.failures
    );
    assert_eq!(lines.len(), 1, "{lines:?}");
    let err = baker
        .verify(&corners, &tight(100_000))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("a 128x128 map needs") && err.contains("the verdict's images"),
        "{err}"
    );
    // The good map: within bounds after the reference's bake alone.
    let (v, lines) = logged(&baker, &good, &options(&baker, Profile::Ray));
    assert!(v.unwrap().within_bounds && lines.len() == 1, "{lines:?}");
    for (file, at, off) in [
        (
            moved(&|[u, v]| [u + 0.5 / n, v - 0.5 / n]),
            "sampled at u = x / W, v = 1 - y / H than",
            "half a texel off",
        ),
        (
            moved(&|[u, v]| [u, v + 0.5 / n]),
            "sampled at u = (x + 0.5) / W, v = 1 - (y + 1) / H than",
            "half a texel off",
        ),
        (
            moved(&|[u, v]| [(u * (n - 1.0) + 0.5) / n, (v * (n - 1.0) + 0.5) / n]),
            "sampled at u = x / (W - 1), v = 1 - y / (H - 1) than",
            "a grid of W - 1 steps",
        ),
        (
            column,
            "sampled at u = (x - 0.5) / W, v = 1 - (y + 0.5) / H than",
            "a whole texel off",
        ),
        (
            averaged,
            "sampled 2 x 2 times a texel and averaged (u = (x + (i + 0.5) / 2) / W",
            "antialiasing",
        ),
    ] {
        let said = named(&file).expect(at);
        assert!(said.contains(at) && said.contains(off), "{said}");
        assert!(said.contains(": 100.0% within 0.001 D"), "{said}");
    }
    // Noise, and a bake along smooth normals: not put down to a grid.
    let mut noisy = good.clone();
    let d = baker.pair().default_max_dist();
    for (k, v) in noisy.values.iter_mut().enumerate() {
        *v += (0.01 * d * ((k * 7919 % 101) as f64 / 50.0 - 1.0)) as f32;
    }
    assert_eq!(named(&noisy), None);
    let smooth = MapFile::read(
        &meshes_dir().join("blender-bunny-256-smooth.exr"),
        Some("R"),
        Some("A"),
    )
    .unwrap();
    let bunny = bunny_baker();
    let v = bunny
        .verify(&smooth, &options(&bunny, Profile::Ray))
        .unwrap();
    assert!(
        !v.failures.join("; ").contains("texel centres"),
        "{:?}",
        v.failures
    );
}

/// Within bounds on the same texels as `exr`'s verdict, with the same
/// share within a thousandth.
fn assert_judged_as(v: &dispbake::Verdict, exr: &dispbake::Verdict) {
    assert!(v.within_bounds, "{:?}", v.failures);
    assert_eq!(v.compared, exr.compared);
    assert!(
        (v.agree - exr.agree).abs() < 1e-3,
        "{} vs {}",
        v.agree,
        exr.agree
    );
}

#[test]
fn blenders_16_bit_tiff_is_judged_as_its_exr() {
    let baker = bunny_baker();
    let exr = baker
        .verify(&blender_map(), &options(&baker, Profile::Ray))
        .unwrap();
    let path = meshes_dir().join("blender-bunny-256.tif");
    let tiff = MapFile::read(&path, None, Some("A")).unwrap();
    assert!(tiff.holds_fractions() && (tiff.width, tiff.height) == (256, 256));
    let v = baker.verify(&tiff, &options(&baker, Profile::Ray)).unwrap();
    assert_judged_as(&v, &exr);
    // Its fractions read as world units: out of bounds, and hinted.
    let mut o = options(&baker, Profile::Ray);
    o.encoding = Some(Encoding::Raw);
    let v = baker.verify(&tiff, &o).unwrap();
    assert!(!v.within_bounds);
    assert!(v.hint.expect("a hint").contains("normalized"));
}

/// Blender's bake saved as a 16-bit PNG through its sRGB display transform
/// (the map saved as colour, a common mistake): out of bounds as read,
/// with a hint to decode it, and within bounds so decoded, on the same
/// texels as the EXR's verdict; the EXR decoded so is out of bounds.
#[test]
fn blenders_srgb_png_is_named_and_read_decoded() {
    let baker = bunny_baker();
    let exr = baker
        .verify(&blender_map(), &options(&baker, Profile::Ray))
        .unwrap();
    let path = meshes_dir().join("blender-bunny-256-srgb.png");
    let png = MapFile::read(&path, Some("R"), Some("A")).unwrap();
    let v = baker.verify(&png, &options(&baker, Profile::Ray)).unwrap();
    assert!(!v.within_bounds && v.agree < 0.01, "{}", v.agree);
    let hint = v.hint.expect("a hint");
    assert!(
        hint.starts_with("the map reads better another way: read with --srgb, 99.8% agree"),
        "{hint}"
    );
    let mut o = options(&baker, Profile::Ray);
    o.srgb = true;
    assert_judged_as(&baker.verify(&png, &o).unwrap(), &exr);
    let tiff = MapFile::read(&meshes_dir().join("blender-bunny-256.tif"), None, Some("A")).unwrap();
    let v = baker.verify(&tiff, &o).unwrap();
    assert!(!v.within_bounds);
    assert!(v.hint.expect("a hint").contains("without --srgb"));
}

#[test]
fn blenders_bake_passes_the_ray_profile_and_mistakes_with_it_fail() {
    let baker = bunny_baker();
    let blender = blender_map();
    assert_eq!((blender.width, blender.height), (256, 256));
    let v = baker
        .verify(&blender, &options(&baker, Profile::Ray))
        .unwrap();
    eprintln!(
        "blender: {:.3}% of {} within 1e-3 D, p99.9 {:.3e} D, max {:.3e} D, coverage {:?}",
        100.0 * v.agree,
        v.compared,
        v.p999,
        v.max,
        v.coverage
    );
    assert!(v.within_bounds, "{:?}", v.failures);
    assert!(v.compared > 20_000 && v.agree > 0.995, "{}", v.agree);
    assert!(v.hint.is_none());
    // Read flipped: out of bounds, and the hint says how to read it.
    let mut o = options(&baker, Profile::Ray);
    o.flip_v = true;
    let v = baker.verify(&blender, &o).unwrap();
    assert!(!v.within_bounds);
    assert!(v.hint.expect("a hint").contains("without --flip-v"));
    // One island's values shifted by 0.01 D: that island fails.
    let v = baker
        .verify(&blender, &options(&baker, Profile::Ray))
        .unwrap();
    let island = v
        .islands
        .iter()
        .filter(|i| (64..400).contains(&i.texels))
        .max_by_key(|i| i.texels)
        .unwrap();
    let (x0, y0) = island.first;
    let owner = baker.low_setup(256, 256).owner.clone();
    let mut shifted = blender.clone();
    let d = baker.pair().default_max_dist();
    let mut stack = vec![y0 as usize * 256 + x0 as usize];
    let mut seen = vec![false; 256 * 256];
    while let Some(t) = stack.pop() {
        if seen[t] || owner[t] == dispbake::NONE {
            continue;
        }
        seen[t] = true;
        shifted.values[t] += (0.01 * d) as f32;
        let (x, y) = (t % 256, t / 256);
        stack.extend(
            [
                (x > 0, t.wrapping_sub(1)),
                (x < 255, t + 1),
                (y > 0, t.wrapping_sub(256)),
                (y < 255, t + 256),
            ]
            .into_iter()
            .filter_map(|(ok, u)| ok.then_some(u)),
        );
    }
    let v = baker
        .verify(&shifted, &options(&baker, Profile::Ray))
        .unwrap();
    assert!(!v.within_bounds);
    assert!(
        v.agree > 0.98,
        "the overall share alone would pass: {}",
        v.agree
    );
    assert_eq!(v.failed_islands, 1, "{:?}", v.failures);
}

/// A grey map as another baker may write it: its 16-bit samples `grey`
/// in a PNG of `channels` (`"RGBA"`, `"LA"` ...) at `bits` a channel, each
/// channel's sample made by `sample(channel, texel, grey)`.
fn colour_png(
    path: &std::path::Path,
    (w, h): (u32, u32),
    grey: &[u16],
    kind: (image::ColorType, usize),
    sample: impl Fn(usize, usize, u16) -> u16,
) {
    let (color, n) = kind;
    let samples: Vec<u16> = (0..grey.len() * n)
        .map(|i| sample(i % n, i / n, grey[i / n]))
        .collect();
    let img = match color {
        image::ColorType::Rgba16 => {
            image::DynamicImage::ImageRgba16(image::ImageBuffer::from_raw(w, h, samples).unwrap())
        }
        image::ColorType::Rgb8 => image::DynamicImage::ImageRgb8(
            image::ImageBuffer::from_raw(w, h, samples.iter().map(|&v| v as u8).collect()).unwrap(),
        ),
        image::ColorType::La8 => image::DynamicImage::ImageLumaA8(
            image::ImageBuffer::from_raw(w, h, samples.iter().map(|&v| v as u8).collect()).unwrap(),
        ),
        other => panic!("{other:?}"),
    };
    img.save(path).unwrap();
}

#[test]
fn colour_pngs_are_read_by_channel_and_their_alpha_masks() {
    let baker = bunny_baker();
    let dir = temp_dir("verify-colour-png");
    written(&baker, Backend::Cpu, 128, &dir);
    let png = dir.join("displacement.png");
    let grey: Vec<u16> = image::open(&png).unwrap().into_luma16().into_raw();
    let own = MapFile::read(&png, None, None).unwrap();
    let size = (own.width, own.height);
    let judge = |file: &MapFile| {
        baker
            .verify(file, &options(&baker, Profile::Rasterizer))
            .unwrap()
    };
    assert!(judge(&own).within_bounds);

    // R and G the map, B its mirror image in [0, 1], A opaque: R is read
    // by default and G when asked; B is another map, and reads as the map
    // negated.
    let rgba = dir.join("rgba16.png");
    let kind = (image::ColorType::Rgba16, 4);
    colour_png(&rgba, size, &grey, kind, |c, _, g| match c {
        0 | 1 => g,
        2 => 65535 - g,
        _ => 65535,
    });
    for channel in [None, Some("R"), Some("G")] {
        let file = MapFile::read(&rgba, channel, None).unwrap();
        assert_eq!(file.values, own.values, "{channel:?}");
        let v = judge(&file);
        assert!(
            v.within_bounds && v.agree == 1.0,
            "{channel:?}: {:?}",
            v.failures
        );
    }
    let blue = judge(&MapFile::read(&rgba, Some("B"), None).unwrap());
    assert!(!blue.within_bounds);
    assert!(blue.hint.expect("a hint").contains("with --negate"));
    let err = MapFile::read(&rgba, Some("Y"), None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no channel Y (the PNG has R, G, B, A)"),
        "{err}"
    );

    // An alpha channel masks where it is 0: half the texels here, whose
    // colour is then nonsense that is not judged.
    let la = dir.join("la8.png");
    let kind = (image::ColorType::La8, 2);
    colour_png(&la, size, &grey, kind, |c, t, g| match (c, t % 2) {
        (0, 0) => g >> 8,
        (0, _) => 255 - (g >> 8),
        (_, k) => 255 * (1 - k as u16),
    });
    let masked = MapFile::read(&la, None, Some("A")).unwrap();
    let mask = masked.mask.as_ref().unwrap();
    assert!(mask.iter().enumerate().all(|(t, &m)| m == (t % 2 == 0)));
    for (t, (&v, &g)) in masked.values.iter().zip(&grey).enumerate() {
        let want = if t % 2 == 0 { g >> 8 } else { 255 - (g >> 8) };
        assert_eq!(v, f32::from(want) / 255.0, "texel {t}");
    }
    let err = MapFile::read(&png, None, Some("A"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no mask channel A (the PNG has Y)"), "{err}");

    // 8 bits a channel: each value a fraction of 255 (too coarse a step,
    // 2D / 255, for any profile's bounds, so checked by value).
    let rgb8 = dir.join("rgb8.png");
    colour_png(
        &rgb8,
        size,
        &grey,
        (image::ColorType::Rgb8, 3),
        |_, _, g| g >> 8,
    );
    let file = MapFile::read(&rgb8, Some("B"), None).unwrap();
    let want: Vec<f32> = grey.iter().map(|&g| f32::from(g >> 8) / 255.0).collect();
    assert_eq!(file.values, want);
}

#[test]
fn a_multi_part_exrs_channels_are_named_after_their_parts() {
    use exr::prelude::*;
    let (baker, dir, exr) = bunny_map_128("verify-multipart");
    let (w, h) = (exr.width as usize, exr.height as usize);
    let junk: Vec<f32> = exr.values.iter().map(|v| v * 0.5 + 0.25).collect();
    let part = |name: &str, channels: Vec<(&str, Vec<f32>)>| {
        let list = channels
            .into_iter()
            .map(|(c, v)| AnyChannel::new(c, FlatSamples::F32(v)))
            .collect();
        Layer::new(
            (w, h),
            LayerAttributes::named(name),
            Encoding::FAST_LOSSLESS,
            AnyChannels::sort(list),
        )
    };
    let beauty = part("beauty", vec![("R", junk.clone()), ("A", vec![1.0; w * h])]);
    let height = part("height", vec![("Y", exr.values.clone())]);
    let path = dir.join("parts.exr");
    let parts: SmallVec<[_; 2]> = [beauty, height].into_iter().collect();
    Image::from_layers(
        ImageAttributes::new(IntegerBounds::from_dimensions((w, h))),
        parts,
    )
    .write()
    .to_file(&path)
    .unwrap();

    // The displacement in the second part is found, by default, by its
    // full name or by the channel's own; the first part's channel is
    // another map.
    for channel in [None, Some("height.Y"), Some("Y")] {
        let read = MapFile::read(&path, channel, None).unwrap();
        assert!(read.values == exr.values, "{channel:?}");
    }
    let opts = options(&baker, Profile::Exact);
    let read = MapFile::read(&path, None, None).unwrap();
    assert!(baker.verify(&read, &opts).unwrap().within_bounds);
    let other = MapFile::read(&path, Some("beauty.R"), Some("beauty.A")).unwrap();
    assert!(other.values == junk && !baker.verify(&other, &opts).unwrap().within_bounds);
    // A mask from another part is refused; a missing channel lists all.
    let e = MapFile::read(&path, None, Some("A"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("another part"), "{e}");
    let e = MapFile::read(&path, Some("Z"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("beauty.A, beauty.R, height.Y"), "{e}");
}

/// `values` (`w` wide) cut to the data window `x0..x1` by `y0..y1` and
/// written at `at` in an EXR whose display window is `0..w` by `0..h`.
fn cropped_exr(
    path: &std::path::Path,
    values: &[f32],
    (w, h): (usize, usize),
    crop: [usize; 4],
    at: (i32, i32),
) {
    use exr::prelude::*;
    let [x0, x1, y0, y1] = crop;
    let channels = SpecificChannels::build()
        .with_channel("Y")
        .with_pixel_fn(|p: Vec2<usize>| (values[(y0 + p.y()) * w + x0 + p.x()],));
    let mut attributes = LayerAttributes::named("displacement");
    attributes.layer_position = Vec2(at.0, at.1);
    let layer = Layer::new(
        (x1 - x0, y1 - y0),
        attributes,
        Encoding::FAST_LOSSLESS,
        channels,
    );
    let display = IntegerBounds::new((0, 0), (w, h));
    Image::new(ImageAttributes::new(display), layer)
        .write()
        .to_file(path)
        .unwrap();
}

#[test]
fn maps_are_told_apart_by_content_and_cropped_exrs_are_placed() {
    let (baker, dir, exr) = bunny_map_128("verify-formats");
    let png = MapFile::read(&dir.join("displacement.png"), None, None).unwrap();

    // A PNG named .exr is a PNG; a file that is neither is refused.
    let misnamed = dir.join("misnamed.exr");
    std::fs::copy(dir.join("displacement.png"), &misnamed).unwrap();
    let read = MapFile::read(&misnamed, None, None).unwrap();
    assert!(
        read.holds_fractions() && read.values == png.values,
        "not read as the PNG"
    );
    let text = dir.join("text.png");
    std::fs::write(&text, "v 0 0 0\n").unwrap();
    let err = MapFile::read(&text, None, None).unwrap_err().to_string();
    assert!(
        err.contains("neither an OpenEXR, a PNG nor a TIFF"),
        "{err}"
    );

    // A multilayer EXR's channel (Blender's `ViewLayer.Combined.R`) is
    // found without naming it.
    let layered = dir.join("layered.exr");
    {
        use exr::prelude::*;
        let (w, h) = (exr.width as usize, exr.height as usize);
        let channels = SpecificChannels::build()
            .with_channel("ViewLayer.Combined.R")
            .with_channel("ViewLayer.Combined.A")
            .with_pixel_fn(|p: Vec2<usize>| (exr.values[p.y() * w + p.x()], 1.0f32));
        Image::from_layer(Layer::new(
            (w, h),
            LayerAttributes::default(),
            Encoding::FAST_LOSSLESS,
            channels,
        ))
        .write()
        .to_file(&layered)
        .unwrap();
    }
    let read = MapFile::read(&layered, None, None).unwrap();
    assert_eq!(read.values, exr.values);

    // Cropped, the map is the same map with no values outside the crop:
    // every texel compared agrees.
    let (w, h) = (exr.width as usize, exr.height as usize);
    let crop = [w / 8, w - w / 4, h / 16, h - h / 8];
    let at = (crop[0] as i32, crop[2] as i32);
    let cropped = dir.join("cropped.exr");
    cropped_exr(&cropped, &exr.values, (w, h), crop, at);
    let read = MapFile::read(&cropped, None, None).unwrap();
    assert_eq!((read.width, read.height), (exr.width, exr.height));
    let inside =
        |t: usize| (crop[0]..crop[1]).contains(&(t % w)) && (crop[2]..crop[3]).contains(&(t / w));
    let mask = read.mask.as_ref().unwrap();
    assert!((0..w * h).all(|t| mask[t] == inside(t)));
    let placed = |t: usize| read.values[t] == if inside(t) { exr.values[t] } else { 0.0 };
    assert!((0..w * h).all(placed));
    let v = baker
        .verify(&read, &options(&baker, Profile::Exact))
        .unwrap();
    assert_eq!(v.agree, 1.0);
    assert!(
        v.compared > 2000 && v.coverage.only_reference > 1000,
        "{} {:?}",
        v.compared,
        v.coverage
    );

    // The same data one texel off its place is a different map.
    let shifted = dir.join("shifted.exr");
    cropped_exr(&shifted, &exr.values, (w, h), crop, (at.0 + 1, at.1));
    let v = baker
        .verify(
            &MapFile::read(&shifted, None, None).unwrap(),
            &options(&baker, Profile::Exact),
        )
        .unwrap();
    assert!(!v.within_bounds);
}

#[test]
fn a_map_normalized_to_a_range_of_its_own_is_hinted_and_read_with_it() {
    let (baker, dir, exr) = bunny_map_128("verify-range");
    let d = baker.pair().default_max_dist();
    // As a baker that normalizes to the range it found: 0 at `lo`, 1 at
    // `hi`, in 16 bits.
    let (lo, hi) = (-0.6 * d, 0.35 * d);
    let grey: Vec<u16> = exr
        .values
        .iter()
        .map(|&v| {
            ((f64::from(v) - lo) / (hi - lo) * 65535.0)
                .round()
                .clamp(0.0, 65535.0) as u16
        })
        .collect();
    let png = dir.join("own-range.png");
    image::DynamicImage::ImageLuma16(image::ImageBuffer::from_raw(128, 128, grey).unwrap())
        .save(&png)
        .unwrap();
    let file = MapFile::read(&png, None, None).unwrap();
    let v = baker.verify(&file, &options(&baker, Profile::Ray)).unwrap();
    assert!(!v.within_bounds);
    let hint = v.hint.expect("a hint");
    let words: Vec<&str> = hint.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "--range").expect(&hint);
    let fitted: Vec<f64> = words[at + 1..at + 3]
        .iter()
        .map(|w| w.trim_end_matches(',').parse().unwrap())
        .collect();
    assert!(
        (fitted[0] - lo).abs() < 1e-4 * d && (fitted[1] - hi).abs() < 1e-4 * d,
        "{hint}"
    );
    // Read with the range, through the command line: within the ray
    // profile's bounds; with a wrong one, or none, not.
    let verdict = |range: &[String]| {
        let mut args = vec![
            "verify".to_string(),
            "--high".into(),
            meshes_dir()
                .join("stanford-bunny.obj")
                .display()
                .to_string(),
            "--low".into(),
            meshes_dir().join("bunny_low.obj").display().to_string(),
            "--map".into(),
            png.display().to_string(),
            "--out".into(),
            dir.join("v").display().to_string(),
        ];
        args.extend_from_slice(range);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        run(&args)
    };
    let range = |lo: f64, hi: f64| vec!["--range".to_string(), lo.to_string(), hi.to_string()];
    let (code, stdout, stderr) = verdict(&range(lo, hi));
    assert_eq!(code, 0, "{stdout}{stderr}");
    let (code, _, _) = verdict(&range(lo, 1.2 * hi));
    assert_eq!(code, 2);
    let (code, _, _) = verdict(&[]);
    assert_eq!(code, 2);
    let (code, _, stderr) = verdict(&range(lo, lo));
    assert_eq!(code, 1);
    assert!(stderr.contains("two different finite numbers"), "{stderr}");
    // The project's own PNG judged with half its D: the fitted range is
    // +-D, which the hint names as the D to bake with.
    let own = MapFile::read(&dir.join("displacement.png"), None, None).unwrap();
    let mut o = options(&baker, Profile::Ray);
    o.max_dist = 0.5 * d;
    let hint = baker.verify(&own, &o).unwrap().hint.expect("a hint");
    let at = hint.find("--max-dist ").expect(&hint) + "--max-dist ".len();
    let named: f64 = hint[at..].trim_end_matches('?').parse().unwrap();
    assert!((named - d).abs() < 1e-4 * d, "{hint}");
}

#[test]
fn coarse_samples_are_named_with_the_tolerance_that_allows_for_them() {
    let (baker, dir, exr) = bunny_map_128("verify-coarse");
    let d = baker.pair().default_max_dist();
    // The map in 8 bits, rounded as the PNG's formula does in 16.
    let grey: Vec<u8> = exr
        .values
        .iter()
        .map(|&v| ((f64::from(v) + d) / (2.0 * d) * 255.0).round() as u8)
        .collect();
    let png = dir.join("grey8.png");
    image::DynamicImage::ImageLuma8(image::ImageBuffer::from_raw(128, 128, grey).unwrap())
        .save(&png)
        .unwrap();
    let file = MapFile::read(&png, None, None).unwrap();
    assert_eq!(file.samples, dispbake::Samples::Fraction(8));
    let v = baker.verify(&file, &options(&baker, Profile::Ray)).unwrap();
    assert!(!v.within_bounds);
    let note = v
        .failures
        .iter()
        .find(|f| f.contains("8-bit samples"))
        .unwrap_or_else(|| panic!("{:?}", v.failures));
    // Half of 2D / 255 is 3.92e-3 D.
    assert!(note.contains("within 3.92e-3 D"), "{note}");
    let at = note.find("--tolerance ").unwrap() + "--tolerance ".len();
    let tolerance: f64 = note[at..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let mut o = options(&baker, Profile::Ray);
    o.tolerance = Some(tolerance);
    let v = baker.verify(&file, &o).unwrap();
    assert!(v.within_bounds, "{:?}", v.failures);
    // The project's own 16-bit PNG and 32-bit EXR need no such note.
    assert_eq!(exr.samples, dispbake::Samples::F32);
    let own = MapFile::read(&dir.join("displacement.png"), None, None).unwrap();
    assert_eq!(own.samples, dispbake::Samples::Fraction(16));
    let v = baker
        .verify(&own, &options(&baker, Profile::Exact))
        .unwrap();
    assert!(!v.within_bounds && v.failures.iter().any(|f| f.contains("16-bit samples")));
    let v = baker
        .verify(&own, &options(&baker, Profile::Rasterizer))
        .unwrap();
    assert!(v.within_bounds);
}

/// `values` as a TIFF of colour type `C`, each pixel's samples from
/// `pixel(value)`, compressed with `compression`.
fn tiff_file<C: tiff::encoder::colortype::ColorType>(
    path: &std::path::Path,
    (w, h): (u32, u32),
    values: &[f32],
    compression: tiff::encoder::Compression,
    pixel: impl Fn(f32) -> Vec<C::Inner>,
) where
    [C::Inner]: tiff::encoder::TiffValue,
{
    let data: Vec<C::Inner> = values.iter().flat_map(|&v| pixel(v)).collect();
    let file = std::fs::File::create(path).unwrap();
    tiff::encoder::TiffEncoder::new(file)
        .unwrap()
        .with_compression(compression)
        .write_image::<C>(w, h, &data)
        .unwrap();
}

/// An uncompressed little-endian RGB TIFF of 16-bit samples stored planar
/// (PlanarConfiguration 2: each channel a strip of its own, one after
/// another), which the `tiff` crate does not write.
fn planar_rgb16_tiff(path: &std::path::Path, (w, h): (u32, u32), planes: [&[u16]; 3]) {
    let plane_bytes = 2 * w * h;
    // The header, then the IFD of 10 entries, then its arrays, then data.
    let (ifd, arrays) = (8u32, 8 + 2 + 10 * 12 + 4);
    let (bits_at, offsets_at, counts_at) = (arrays, arrays + 6, arrays + 18);
    let data_at = arrays + 30;
    let mut f: Vec<u8> = b"II".to_vec();
    f.extend(42u16.to_le_bytes());
    f.extend(ifd.to_le_bytes());
    f.extend(10u16.to_le_bytes());
    let (short, long) = (3u16, 4u16);
    let entries: [(u16, u16, u32, u32); 10] = [
        (256, long, 1, w),
        (257, long, 1, h),
        (258, short, 3, bits_at),
        (259, short, 1, 1),
        (262, short, 1, 2),
        (273, long, 3, offsets_at),
        (277, short, 1, 3),
        (278, long, 1, h),
        (279, long, 3, counts_at),
        (284, short, 1, 2),
    ];
    for (tag, kind, count, value) in entries {
        f.extend(tag.to_le_bytes());
        f.extend(kind.to_le_bytes());
        f.extend(count.to_le_bytes());
        f.extend(value.to_le_bytes());
    }
    f.extend(0u32.to_le_bytes());
    assert_eq!(f.len() as u32, bits_at);
    f.extend([16u16; 3].iter().flat_map(|b| b.to_le_bytes()));
    f.extend((0..3).flat_map(|k| (data_at + k * plane_bytes).to_le_bytes()));
    f.extend([plane_bytes; 3].iter().flat_map(|c| c.to_le_bytes()));
    assert_eq!(f.len() as u32, data_at);
    for plane in planes {
        assert_eq!(plane.len() as u32, w * h);
        f.extend(plane.iter().flat_map(|s| s.to_le_bytes()));
    }
    std::fs::write(path, f).unwrap();
}

#[test]
fn planar_tiffs_are_read_a_plane_a_channel() {
    use tiff::encoder::{colortype, Compression};
    let (baker, dir, exr) = bunny_map_128("verify-planar-tiff");
    let d = baker.pair().default_max_dist();
    let size = (exr.width, exr.height);
    let fraction = |v: f32| ((f64::from(v) + d) / (2.0 * d) * 65535.0).round() as u16;
    let r: Vec<u16> = exr.values.iter().map(|&v| fraction(v)).collect();
    let g: Vec<u16> = r.iter().map(|&s| s / 2).collect();
    let b: Vec<u16> = r.iter().map(|&s| 65535 - s).collect();
    // The same samples interleaved, as the crate writes them.
    let chunky = dir.join("chunky.tif");
    tiff_file::<colortype::RGB16>(&chunky, size, &exr.values, Compression::Uncompressed, |v| {
        let s = fraction(v);
        vec![s, s / 2, 65535 - s]
    });
    let planar = dir.join("planar.tif");
    planar_rgb16_tiff(&planar, size, [&r, &g, &b]);
    for channel in ["R", "G", "B"] {
        let one = MapFile::read(&planar, Some(channel), None).unwrap();
        let other = MapFile::read(&chunky, Some(channel), None).unwrap();
        assert_eq!((one.width, one.height), size);
        assert!(one.values == other.values, "channel {channel}");
    }
    let read = MapFile::read(&planar, None, None).unwrap();
    let opts = options(&baker, Profile::Ray);
    assert!(baker.verify(&read, &opts).unwrap().within_bounds);
    let mirror = MapFile::read(&planar, Some("B"), None).unwrap();
    assert!(!baker.verify(&mirror, &opts).unwrap().within_bounds);
}

#[test]
fn tiffs_are_read_as_floats_in_world_units_or_integer_fractions() {
    use tiff::encoder::{colortype, Compression};
    let (baker, dir, exr) = bunny_map_128("verify-tiff");
    let d = baker.pair().default_max_dist();
    let size = (exr.width, exr.height);
    let judge = |file: &MapFile, profile| baker.verify(file, &options(&baker, profile)).unwrap();

    // 32-bit float grey, as an EXR: world units, the reference's bits.
    let float = dir.join("float.tif");
    tiff_file::<colortype::Gray32Float>(&float, size, &exr.values, Compression::Lzw, |v| vec![v]);
    let read = MapFile::read(&float, None, None).unwrap();
    assert!(!read.holds_fractions() && read.values == exr.values);
    assert!(judge(&read, Profile::Exact).within_bounds);
    // The same floats halved are another map.
    let half: Vec<f32> = exr.values.iter().map(|v| v / 2.0).collect();
    tiff_file::<colortype::Gray32Float>(&float, size, &half, Compression::Uncompressed, |v| {
        vec![v]
    });
    let read = MapFile::read(&float, None, None).unwrap();
    assert!(!judge(&read, Profile::Ray).within_bounds);

    // RGBA of 16-bit fractions of [-D, D] (normalized by default), the
    // alpha a mask; the ray profile's tolerance holds them.
    let rgba = dir.join("rgba16.tif");
    let fraction = |v: f32| ((f64::from(v) + d) / (2.0 * d) * 65535.0).round() as u16;
    tiff_file::<colortype::RGBA16>(&rgba, size, &exr.values, Compression::Uncompressed, |v| {
        let g = fraction(v);
        vec![g, g, 65535 - g, 65535]
    });
    let read = MapFile::read(&rgba, None, Some("A")).unwrap();
    assert!(read.holds_fractions() && read.mask.as_ref().unwrap().iter().all(|&m| m));
    assert!(judge(&read, Profile::Ray).within_bounds);
    let mirror = MapFile::read(&rgba, Some("B"), None).unwrap();
    assert!(!judge(&mirror, Profile::Ray).within_bounds);

    // Signed integers, and a file that only starts as a TIFF, are refused.
    let signed = dir.join("signed.tif");
    tiff_file::<colortype::GrayI16>(
        &signed,
        size,
        &exr.values,
        Compression::Uncompressed,
        |_| vec![0],
    );
    let e = MapFile::read(&signed, None, None).unwrap_err().to_string();
    assert!(e.contains("signed"), "{e}");
    let cut = dir.join("cut.tif");
    std::fs::write(&cut, &std::fs::read(&rgba).unwrap()[..600]).unwrap();
    let e = MapFile::read(&cut, None, None).unwrap_err().to_string();
    assert!(e.contains("cut.tif") && e.contains("TIFF"), "{e}");
}

/// How a property case's map is made from the reference: a convention
/// other bakers use, rows flipped and sign negated or not.
#[derive(Clone, Copy, Debug)]
enum Made {
    /// World units, as `f32`.
    Raw,
    /// `[0, 1]` for `[-D, D]`, 16-bit fractions.
    Normalized,
    /// The same, through the sRGB transfer function.
    Srgb,
    /// Fractions of a range of the baker's own.
    Range([f64; 2]),
}

/// The sRGB transfer function (IEC 61966-2-1's encoding).
fn srgb_encode(v: f64) -> f64 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// The map `made` from `reference`, rows flipped where `flip`, the sign
/// negated where `negate`; NaN (no value) where the reference misses.
fn made_map(reference: &dispbake::TexelMap, made: Made, flip: bool, negate: bool) -> MapFile {
    let (w, h) = (reference.width as usize, reference.height as usize);
    let d = reference.max_dist;
    let mut values = vec![f32::NAN; w * h];
    for y in 0..h {
        for x in 0..w {
            let Some(mut disp) = reference.displacement(y * w + x) else {
                continue;
            };
            if negate {
                disp = -disp;
            }
            let fraction = |f: f64| (f.clamp(0.0, 1.0) * 65535.0).round() / 65535.0;
            let v = match made {
                Made::Raw => disp,
                Made::Normalized => fraction((disp + d) / (2.0 * d)),
                Made::Srgb => fraction(srgb_encode((disp + d) / (2.0 * d))),
                Made::Range([lo, hi]) => fraction((disp - lo) / (hi - lo)),
            };
            let row = if flip { h - 1 - y } else { y };
            values[row * w + x] = v as f32;
        }
    }
    MapFile {
        width: reference.width,
        height: reference.height,
        values,
        mask: None,
        samples: match made {
            Made::Raw => dispbake::Samples::F32,
            _ => dispbake::Samples::Fraction(16),
        },
    }
}

/// The options that read `file` in `reading`.
fn reading_options(d: f64, reading: &dispbake::Reading) -> VerifyOptions {
    VerifyOptions {
        encoding: Some(reading.encoding),
        range: reading.range,
        flip_v: reading.flip_v,
        negate: reading.negate,
        srgb: reading.srgb,
        ..VerifyOptions::new(Profile::Ray, d)
    }
}

/// One property case: the map made by a convention, judged as its file
/// says. Read as made, it passes; a hint's words match the verdict of the
/// reading it names, and a range it names is the one made; a map that
/// agrees on less than four texels in five as read gets a hint, and the
/// reading it names passes.
fn hinted_reading_case(seed: u64, size: u32, made: Made, flip: bool, negate: bool) {
    let (high, low) = dispbake::samples::heightfield_pair(seed, 10);
    let baker = Baker::new(dispbake::Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let d = 0.2;
    let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
    if reference.counts().hit < 64 {
        return;
    }
    let file = made_map(&reference, made, flip, negate);
    let truth = dispbake::Reading {
        encoding: match made {
            Made::Raw => Encoding::Raw,
            _ => Encoding::Normalized,
        },
        range: match made {
            Made::Range(r) => Some(r),
            _ => None,
        },
        flip_v: flip,
        negate,
        srgb: matches!(made, Made::Srgb),
    };
    let right = baker.verify(&file, &reading_options(d, &truth)).unwrap();
    assert!(
        right.within_bounds,
        "{made:?} as made: {:?}",
        right.failures
    );
    let v = baker
        .verify(&file, &VerifyOptions::new(Profile::Ray, d))
        .unwrap();
    match (&v.hint, &v.hint_reading) {
        (Some(text), Some(r)) => {
            let named = baker.verify(&file, &reading_options(d, r)).unwrap();
            let said = format!(", {:.1}% agree (against", 100.0 * named.agree);
            assert!(text.contains(&said), "{text} against {}", named.agree);
            if v.agree < 0.8 {
                assert!(named.within_bounds, "{text}: {:?}", named.failures);
            }
            // A range named is the one made, in round numbers (negated,
            // where the sign went into it).
            if let (Made::Range([lo, hi]), Some(range)) = (made, r.range) {
                assert!(range == [lo, hi] || range == [-lo, -hi], "{text}");
            }
        }
        (None, None) => assert!(
            v.within_bounds || v.agree >= 0.8,
            "{made:?} flip {flip} negate {negate}: no hint at {}: {:?}",
            v.agree,
            v.failures
        ),
        _ => panic!("a hint without its reading, or the reverse"),
    }
}

/// One property case: the pair baked with a distance that leaves out the
/// farthest `1 - quantile` of the reference's surfaces, its misses written
/// as 0, where every texel it hits has the reference's winner. Judged at
/// `D`, a verdict out of bounds names the smaller distance, and judged at
/// the distance it names, the map passes.
fn smaller_distance_case(seed: u64, size: u32, quantile: f64) {
    let (high, low) = dispbake::samples::heightfield_pair(seed, 10);
    let baker = Baker::new(dispbake::Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let d = 0.2;
    let reference = baker.bake(&BakeParams::new(size, size, d)).unwrap().map;
    let mut far: Vec<f64> = (0..reference.winner.len())
        .filter_map(|t| reference.displacement(t).map(f64::abs))
        .collect();
    if far.len() < 64 {
        return;
    }
    far.sort_by(f64::total_cmp);
    let near = far[((far.len() - 1) as f64 * quantile) as usize];
    if near <= 0.0 {
        return;
    }
    let baked = baker.bake(&BakeParams::new(size, size, near)).unwrap().map;
    let values = (0..baked.winner.len())
        .map(|t| match (baked.displacement(t), reference.owner[t]) {
            (Some(v), _) => v as f32,
            (None, dispbake::NONE) => f32::NAN,
            (None, _) => 0.0,
        })
        .collect();
    // Only where the distance leaves surfaces out: where a projection
    // meets the surface more than once, a smaller one can find another.
    let same = (0..baked.winner.len())
        .all(|t| baked.winner[t] == dispbake::NONE || baked.winner[t] == reference.winner[t]);
    if !same {
        return;
    }
    let file = MapFile {
        width: size,
        height: size,
        values,
        mask: None,
        samples: dispbake::Samples::F32,
    };
    let raw = |d: f64| VerifyOptions {
        encoding: Some(Encoding::Raw),
        ..VerifyOptions::new(Profile::Ray, d)
    };
    let v = baker.verify(&file, &raw(d)).unwrap();
    if v.within_bounds {
        return;
    }
    let said = v.failures.join("; ");
    assert!(
        said.contains("its baker looked for surfaces only that far"),
        "near {near}: {said}"
    );
    let (_, named) = said.split_once("--max-dist ").unwrap();
    let named: f64 = named.split_once('?').unwrap().0.parse().unwrap();
    let at = baker.verify(&file, &raw(named)).unwrap();
    assert!(
        at.within_bounds,
        "near {near}, named {named}: {:?}",
        at.failures
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
    #[test]
    fn a_smaller_distance_is_named_and_judges_the_map(
        seed in proptest::prelude::any::<u64>(),
        size in 24u32..64,
        quantile in 0.3f64..0.97,
    ) {
        smaller_distance_case(seed, size, quantile);
    }

    #[test]
    fn a_hint_names_a_reading_that_agrees_as_it_says(
        seed in proptest::prelude::any::<u64>(),
        size in 24u32..64,
        kind in 0usize..5,
        flip in proptest::prelude::any::<bool>(),
        negate in proptest::prelude::any::<bool>(),
    ) {
        let made = match kind {
            0 => Made::Raw,
            1 => Made::Normalized,
            2 => Made::Srgb,
            3 => Made::Range([-0.25, 0.45]),
            _ => Made::Range([0.3, -0.3]),
        };
        hinted_reading_case(seed, size, made, flip, negate);
    }
}
