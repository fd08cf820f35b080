//! The command line: the outputs it writes, and what bad input gets.

mod common;

use std::path::Path;
use std::process::Command;

use common::*;

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn bake_writes_the_maps_and_the_report() {
    let dir = temp_dir("cli-bake");
    std::fs::write(dir.join("low.obj"), LOW_OBJ).unwrap();
    std::fs::write(dir.join("high.obj"), HIGH_OBJ).unwrap();
    let out = dir.join("out");
    let (code, stdout, stderr) = run(&[
        "bake",
        "--high",
        dir.join("high.obj").to_str().unwrap(),
        "--low",
        dir.join("low.obj").to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "16",
        "--max-dist",
        "0.5",
        "--maps",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("512 hit"), "{stdout}");
    assert_eq!(
        files_in(&out),
        [
            "displacement.exr",
            "displacement.png",
            "hit.png",
            "owner.exr",
            "report.json",
            "winner.exr"
        ]
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["max_dist"], 0.5);
    assert_eq!(
        (r["width"].as_u64(), r["height"].as_u64()),
        (Some(32), Some(16))
    );
    for k in ["owned", "hit", "miss", "overlap"] {
        assert!(r["texels"][k].is_u64(), "texels.{k}");
    }
    assert_eq!(r["texels"]["hit"], 512);
    assert_eq!(r["skipped_low_triangles"]["total"], 0);
    assert_eq!(r["skipped_high_triangles"], 0);
    for k in ["load", "tree", "bake"] {
        assert!(
            r["timings_ms"][k].as_f64().unwrap() >= 0.0,
            "timings_ms.{k}"
        );
    }
    // The EXR holds the displacement in world units.
    let exr = exr::prelude::read_first_flat_layer_from_file(out.join("displacement.exr")).unwrap();
    let ch = &exr.layer_data.channel_data.list[0];
    let values: Vec<f32> = ch.sample_data.values_as_f32().collect();
    assert_eq!(values.len(), 512);
    assert!(values.iter().all(|&v| v == 0.1), "EXR values");
    let png = image::open(out.join("displacement.png"))
        .unwrap()
        .into_luma16();
    let want = ((0.1f64 + 0.5) / 1.0 * 65535.0).round() as u16;
    assert!(png.pixels().all(|p| p.0[0] == want), "PNG values");
}

#[test]
fn bake_without_meshes_bakes_the_sphere_sample() {
    let dir = temp_dir("cli-sample");
    let (code, stdout, stderr) = run(&["bake", "--size", "64", "--out", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("262144 triangles") && stderr.contains("16384 triangles"),
        "{stderr}"
    );
    assert!(stderr.contains("D = "), "D is printed: {stderr}");
    assert!(stdout.contains("hit"), "{stdout}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert!(r["texels"]["hit"].as_u64().unwrap() > 3000);
    assert_eq!(
        files_in(&dir),
        ["displacement.exr", "displacement.png", "report.json"]
    );
}

#[test]
fn bad_parameters_are_refused_before_any_work() {
    let dir = temp_dir("cli-params");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    for (args, want) in [
        (vec!["--size", "0"], "width 0 is outside"),
        (vec!["--width", "20000"], "width 20000 is outside"),
        (vec!["--max-dist", "0"], "must be a positive"),
        (vec!["--max-dist", "-1"], "must be a positive"),
        (vec!["--threads", "0"], "thread count"),
    ] {
        let mut a = vec!["bake", "--out", o];
        a.extend(args);
        let (code, _, stderr) = run(&a);
        assert_ne!(code, 0, "{a:?}");
        assert!(stderr.contains(want), "{a:?}: {stderr}");
        assert!(!out.exists(), "nothing written for {a:?}");
    }
    let (code, _, stderr) = run(&["bake", "--high", "x.obj"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("--low"), "{stderr}");
}

#[test]
fn bad_meshes_fail_and_keep_existing_outputs() {
    let dir = temp_dir("cli-meshes");
    std::fs::write(dir.join("high.obj"), HIGH_OBJ).unwrap();
    std::fs::write(dir.join("nouv.obj"), HIGH_OBJ).unwrap();
    std::fs::write(dir.join("nan.obj"), LOW_OBJ.replace("v 1 1 0", "v 1 nan 0")).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("displacement.exr"), "an earlier bake").unwrap();
    for (low, want) in [
        ("nouv.obj", "no UVs"),
        ("nan.obj", "line 3: non-finite vertex position"),
        ("absent.obj", "absent.obj"),
    ] {
        let low_path = dir.join(low);
        let (code, _, stderr) = run(&[
            "bake",
            "--high",
            dir.join("high.obj").to_str().unwrap(),
            "--low",
            low_path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 1, "{low}");
        assert!(
            stderr.contains(want) && stderr.contains(low),
            "{low}: {stderr}"
        );
        assert_eq!(
            std::fs::read_to_string(out.join("displacement.exr")).unwrap(),
            "an earlier bake"
        );
        assert_eq!(files_in(&out), ["displacement.exr"], "no partial files");
    }
}

#[test]
fn an_unwritable_output_folder_is_an_error() {
    let dir = temp_dir("cli-unwritable");
    std::fs::write(dir.join("file"), "not a folder").unwrap();
    let (code, _, stderr) = run(&[
        "bake",
        "--size",
        "8",
        "--out",
        dir.join("file/out").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("cannot write") && stderr.contains("file/out"),
        "{stderr}"
    );
    // `--out` naming the file itself: said so, and the file left as it was.
    let file = dir.join("file");
    let (code, _, stderr) = run(&["bake", "--size", "8", "--out", file.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(stderr.contains("it is a file, not a folder"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a folder");
}

#[test]
fn compare_needs_two_backends() {
    let (code, _, stderr) = run(&[
        "compare",
        "--backends",
        "cpu",
        "--out",
        "/tmp/dispbake-never",
    ]);
    assert_eq!(code, 1);
    assert!(stderr.contains("at least two"), "{stderr}");
    let (code, _, stderr) = run(&["compare", "--backends", "cpu,warp"]);
    assert_eq!(code, 2, "clap refuses unknown backends");
    assert!(stderr.contains("warp"), "{stderr}");
}

#[test]
fn no_adapter_says_what_to_install() {
    let dir = temp_dir("cli-no-adapter");
    let out = Command::new(env!("CARGO_BIN_EXE_dispbake"))
        .args([
            "bake",
            "--size",
            "8",
            "--backend",
            "gpu",
            "--out",
            dir.to_str().unwrap(),
        ])
        .env("VK_ICD_FILENAMES", "/nonexistent.json")
        .env("VK_DRIVER_FILES", "/nonexistent.json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("no GPU adapter") && stderr.contains("mesa-vulkan-drivers"),
        "{stderr}"
    );
    assert!(!dir.join("report.json").exists());
}

#[test]
fn bake_with_quality_then_reconstruct() {
    let dir = temp_dir("cli-quality");
    std::fs::write(dir.join("low.obj"), LOW_OBJ).unwrap();
    std::fs::write(dir.join("high.obj"), HIGH_OBJ).unwrap();
    let out = dir.join("out");
    let (high, low) = (dir.join("high.obj"), dir.join("low.obj"));
    let (code, _, stderr) = run(&[
        "bake",
        "--high",
        high.to_str().unwrap(),
        "--low",
        low.to_str().unwrap(),
        "--size",
        "32",
        "--max-dist",
        "0.5",
        "--quality",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(out.join("coverage.png").exists());
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let q = &report["quality"];
    // The high plane lies 0.1 above the low square: every texel reads 0.1,
    // and the reconstruction is the plane over the square.
    assert!(
        q["reconstruction"]["to_high"]["max"].as_f64().unwrap() < 1e-6,
        "{q}"
    );
    // The high square is 9 times the low one: 8/9 of it is lost.
    let lost = q["coverage"]["lost_fraction"].as_f64().unwrap();
    assert!((lost - 8.0 / 9.0).abs() < 1e-9, "{lost}");

    let mesh = dir.join("recon").join("mesh.obj");
    let (code, stdout, stderr) = run(&[
        "reconstruct",
        "--low",
        low.to_str().unwrap(),
        "--map",
        out.join("displacement.exr").to_str().unwrap(),
        "--high",
        high.to_str().unwrap(),
        "--out",
        mesh.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("reconstruction to high: RMS"), "{stdout}");
    let recon = dispbake::Mesh::load(&mesh).unwrap();
    assert!(
        recon.triangles.len() >= 2 * 32 * 32,
        "{}",
        recon.triangles.len()
    );
    assert!(recon.positions.iter().all(|p| (p[2] - 0.1).abs() < 1e-6));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(mesh.with_extension("quality.json")).unwrap())
            .unwrap();
    assert!(json["to_high"]["rms"].as_f64().unwrap() < 1e-6);

    // A map that is not an EXR: an error naming it, no mesh written.
    let bad = dir.join("bad.exr");
    std::fs::write(&bad, b"not an image").unwrap();
    let other = dir.join("other.obj");
    let (code, _, stderr) = run(&[
        "reconstruct",
        "--low",
        low.to_str().unwrap(),
        "--map",
        bad.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("bad.exr") && stderr.contains("OpenEXR"),
        "{stderr}"
    );
    assert!(!other.exists());
    // The PNG holds fractions of [-D, D], not world units: refused.
    let (code, _, stderr) = run(&[
        "reconstruct",
        "--low",
        low.to_str().unwrap(),
        "--map",
        out.join("displacement.png").to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(stderr.contains("integer samples (a PNG"), "{stderr}");
    assert!(!other.exists());
}

fn stderr_of(args: &[&str]) -> String {
    run(args).2
}

/// Writes a file into `dir` and gives its path as text.
fn writer(dir: &Path) -> impl Fn(&str, &[u8]) -> String + '_ {
    move |name, bytes| {
        std::fs::write(dir.join(name), bytes).unwrap();
        dir.join(name).to_str().unwrap().to_string()
    }
}

/// [`LOW_OBJ`]'s square with its UVs moved onto the unit square from
/// `(u, v)`.
fn square_at(u: u32, v: u32) -> String {
    let (u1, v1) = (u + 1, v + 1);
    LOW_OBJ.replace(
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1",
        &format!("vt {u} {v}\nvt {u1} {v}\nvt {u1} {v1}\nvt {u} {v1}"),
    )
}

/// An 8 x 8 grey 16-bit PNG of zeros.
fn zero_png() -> Vec<u8> {
    let mut png = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageLuma16(image::ImageBuffer::from_pixel(8, 8, image::Luma([0u16])))
        .write_to(&mut png, image::ImageFormat::Png)
        .unwrap();
    png.into_inner()
}

/// Where no low triangle owns a texel, `verify` and `compare` fail with the
/// reasons, as `bake` does, but do not point at `bake`'s `--allow-empty`,
/// which they lack; where the triangles lie on another tile, all three
/// point at `--tile N`, which they take.
#[test]
fn only_bake_suggests_baking_an_empty_map() {
    let dir = temp_dir("cli-empty");
    let w = writer(&dir);
    let high = w("high.obj", HIGH_OBJ.as_bytes());
    let elsewhere = w("elsewhere.obj", square_at(2, 0).as_bytes());
    let map = w("map.png", &zero_png());
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let pair = ["--high", &high, "--low", &elsewhere, "--out", out];
    for (command, more, hint) in [
        ("bake", &["--size", "8"][..], true),
        ("verify", &["--map", &map], false),
        ("compare", &["--size", "8", "--backends", "cpu,ray"], false),
    ] {
        let (code, _, err) = run(&[&[command][..], &pair, more].concat());
        assert_eq!(code, 1, "{command}: {err}");
        assert!(
            err.contains("nothing to bake") && err.contains("2 outside the map's UV square"),
            "{command}: {err}"
        );
        assert_eq!(err.contains("--allow-empty"), hint, "{command}: {err}");
        // Each of the three takes another tile.
        assert!(
            err.contains("; --tile N bakes another UDIM tile"),
            "{command}: {err}"
        );
    }
    // A square too small to cover a texel centre of a 2 x 2 map is on the
    // map: no other tile is suggested.
    let tiny = LOW_OBJ.replace(
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1",
        "vt 0.1 0.1\nvt 0.2 0.1\nvt 0.2 0.2\nvt 0.1 0.2",
    );
    let tiny = w("tiny.obj", tiny.as_bytes());
    let (code, _, err) = run(&[
        "bake", "--high", &high, "--low", &tiny, "--size", "2", "--out", out,
    ]);
    assert!(
        code == 1 && err.contains("covering no texel centre"),
        "{err}"
    );
    assert!(
        err.contains("--allow-empty") && !err.contains("--tile"),
        "{err}"
    );
}

/// `verify` and `compare` refuse, before baking, a size whose maps need
/// more memory than `--max-memory` gives them (an 8 x 8 map needs a few
/// kB: the reference's texels and the verdict's images, or a map a
/// backend), and run where it is enough.
#[test]
fn verify_and_compare_refuse_maps_beyond_max_memory() {
    let dir = temp_dir("cli-max-memory");
    let w = writer(&dir);
    let (high, low) = (
        w("high.obj", HIGH_OBJ.as_bytes()),
        w("low.obj", LOW_OBJ.as_bytes()),
    );
    let map = w("map.png", &zero_png());
    let out = dir.join("out");
    let pair = [
        "--high",
        &high,
        "--low",
        &low,
        "--out",
        out.to_str().unwrap(),
    ];
    for (command, more, what) in [
        ("verify", &["--map", &map][..], "and the verdict's images"),
        (
            "compare",
            &["--size", "8", "--backends", "cpu,ray"],
            "and 1 more maps",
        ),
    ] {
        let args = [&[command][..], &pair, more].concat();
        let (code, _, err) = run(&[&args[..], &["--max-memory", "0.000001"]].concat());
        assert_eq!(code, 1, "{command}: {err}");
        assert!(
            err.contains("a 8x8 map needs")
                && err.contains(what)
                && err.contains("more than the 1.0 KiB available"),
            "{command}: {err}"
        );
        assert!(!err.contains("baking"), "{command} baked: {err}");
        let (code, _, err) = run(&[&args[..], &["--max-memory", "1"]].concat());
        assert!(code == 0 || code == 2, "{command}: {err}");
    }
}

/// `--tile 1012` bakes the low square moved one tile right and one up as
/// the square itself (the same EXR bytes), records the tile, and
/// `verify --tile` judges that map against the same tile; a number that is
/// no UDIM tile is refused before anything is written.
#[test]
fn a_udim_tile_is_baked_and_verified_as_its_uv_square() {
    let dir = temp_dir("cli-tile");
    let w = writer(&dir);
    let high = w("high.obj", HIGH_OBJ.as_bytes());
    let low = w("low.obj", LOW_OBJ.as_bytes());
    let moved = w("moved.obj", square_at(1, 1).as_bytes());
    let out = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let bake = |low: &str, more: &[&str], to: &str| {
        let args = [
            &["bake", "--high", &high, "--low", low, "--size", "32"][..],
            &["--max-dist", "0.5", "--out", to],
            more,
        ];
        run(&args.concat())
    };
    let (code, _, err) = bake(&low, &[], &out("square"));
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = bake(&moved, &["--tile", "1012"], &out("tile"));
    assert_eq!(code, 0, "{err}");
    let exr = |d: &str| std::fs::read(dir.join(d).join("displacement.exr")).unwrap();
    assert_eq!(exr("square"), exr("tile"));
    let report = std::fs::read_to_string(dir.join("tile").join("report.json")).unwrap();
    assert!(report.contains("\"tile\": 1012"), "{report}");
    assert!(report.contains("\"hit\": 1024"), "{report}");
    // As tile 1001 the moved square owns nothing.
    let (code, _, err) = bake(&moved, &[], &out("none"));
    assert!(code == 1 && err.contains("nothing to bake"), "{err}");
    let map = dir.join("tile").join("displacement.exr");
    let verify = |tile: &str| {
        let args = [
            "verify",
            "--high",
            &high,
            "--low",
            &moved,
            "--map",
            map.to_str().unwrap(),
        ];
        let more = ["--max-dist", "0.5", "--tile", tile, "--out", &out("v")];
        run(&[&args[..], &more].concat())
    };
    let (code, text, err) = verify("1012");
    assert_eq!(code, 0, "{text}{err}");
    let compare = ["compare", "--high", &high, "--low", &moved, "--size", "32"];
    let more = [
        "--max-dist",
        "0.5",
        "--tile",
        "1012",
        "--backends",
        "cpu,ray",
    ];
    let (code, text, err) = run(&[&compare[..], &more, &["--out", &out("c")]].concat());
    assert!(
        code == 0 && err.contains("1024 hit of 1024 owned"),
        "{text}{err}"
    );
    // Rebuilt from the tile's map as the square from its own, the square on
    // tile 1001 of a mesh over both tiles left out.
    let rebuilt = |low: &str, map: &str, more: &[&str], obj: &str| {
        let exr = dir.join(map).join("displacement.exr");
        let args = ["reconstruct", "--low", low, "--map", exr.to_str().unwrap()];
        let (code, _, err) = run(&[&args[..], &["--out", &out(obj)], more].concat());
        assert_eq!(code, 0, "{err}");
        std::fs::read(dir.join(obj)).unwrap()
    };
    let square = rebuilt(&low, "square", &[], "square.obj");
    assert_eq!(
        square,
        rebuilt(&moved, "tile", &["--tile", "1012"], "tile.obj")
    );
    let both = w(
        "both.obj",
        format!("{LOW_OBJ}vt 1 1\nvt 2 1\nvt 2 2\nvt 1 2\nf 1/5 2/6 3/7\nf 1/5 3/7 4/8\n")
            .as_bytes(),
    );
    assert_eq!(
        square,
        rebuilt(&both, "tile", &["--tile", "1012"], "both.obj")
    );
    assert_ne!(square, rebuilt(&both, "tile", &[], "all.obj"));
    let (code, _, err) = bake(&moved, &["--tile", "1012", "--quality"], &out("bad"));
    assert!(
        code == 1 && err.contains("--quality is measured on tile 1001 only"),
        "{err}"
    );
    for tile in ["1000", "1101"] {
        let (code, _, err) = bake(&moved, &["--tile", tile], &out("bad"));
        assert!(
            code == 1 && err.contains(&format!("UDIM tile {tile}:")),
            "{err}"
        );
        assert!(
            !dir.join("bad").exists(),
            "written before the tile was checked"
        );
        let (code, _, err) = verify(tile);
        assert!(
            code == 1 && err.contains(&format!("UDIM tile {tile}:")),
            "{err}"
        );
    }
}

/// A map named for one UDIM tile (`NAME.1012.exr`) and judged as another
/// is told so: beside the empty bake's error where the tile judged owns
/// nothing, and as a failure line where it owns other texels (two squares
/// over two heights, one a tile); judged as its own tile, nothing is said.
/// `reconstruct` says so of a map read as another tile.
#[test]
fn a_map_named_for_another_tile_is_told_so() {
    let dir = temp_dir("cli-tile-name");
    let w = writer(&dir);
    let high = w(
        "high.obj",
        b"v -1 -1 0.1\nv 2 -1 0.1\nv 2 2 0.1\nv -1 2 0.1\nv 4 -1 0.3\nv 7 -1 0.3\nv 7 2 0.3\nv 4 2 0.3\nf 1 2 3\nf 1 3 4\nf 5 6 7\nf 5 7 8\n",
    );
    let moved = w("moved.obj", square_at(1, 1).as_bytes());
    let far = "v 5 0 0\nv 6 0 0\nv 6 1 0\nv 5 1 0\nvt 1 1\nvt 2 1\nvt 2 2\nvt 1 2\nf 5/5 6/6 7/7\nf 5/5 7/7 8/8\n";
    let both = w("both.obj", format!("{LOW_OBJ}{far}").as_bytes());
    let out = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let args = ["bake", "--high", &high, "--low", &both, "--size", "32"];
    let more = ["--max-dist", "0.5", "--tile", "1012", "--out", &out("tile")];
    let (code, _, err) = run(&[&args[..], &more].concat());
    assert_eq!(code, 0, "{err}");
    let map = dir.join("disp.1012.exr");
    std::fs::rename(dir.join("tile").join("displacement.exr"), &map).unwrap();
    let verify = |low: &str, tile: &[&str]| {
        let args = ["verify", "--high", &high, "--low", low];
        let more = ["--map", map.to_str().unwrap(), "--max-dist", "0.5"];
        run(&[&args[..], &more, tile, &["--out", &out("v")]].concat())
    };
    let said =
        "the map's file name says UDIM tile 1012, and it was judged as tile 1001: --tile 1012?";
    let (code, _, err) = verify(&moved, &[]);
    assert!(
        code == 1 && err.contains(&format!("hint: {said}\n")),
        "{err}"
    );
    let (code, text, err) = verify(&both, &[]);
    assert!(code == 2 && text.contains(said), "{text}{err}");
    let json = std::fs::read_to_string(dir.join("v").join("verify.json")).unwrap();
    assert!(json.contains(said), "{json}");
    let (code, text, err) = verify(&both, &["--tile", "1012"]);
    assert!(code == 0 && !err.contains("file name"), "{text}{err}");
    // `reconstruct` reads the name too.
    let rebuilt = |tile: &[&str]| {
        let args = [
            "reconstruct",
            "--low",
            &moved,
            "--map",
            map.to_str().unwrap(),
        ];
        run(&[&args[..], tile, &["--out", &out("r.obj")]].concat())
    };
    let (code, _, err) = rebuilt(&[]);
    let read_as =
        "hint: the map's file name says UDIM tile 1012, and it is read as tile 1001: --tile 1012?";
    assert!(code == 0 && err.contains(read_as), "{err}");
    let (code, _, err) = rebuilt(&["--tile", "1012"]);
    assert!(code == 0 && !err.contains("file name"), "{err}");
}

/// Every row of the README's table of bad input: the message, exit status
/// 1, the earlier outputs intact, and no partial or temporary file left.
#[test]
fn every_row_of_the_bad_input_table() {
    let dir = temp_dir("cli-bad-input");
    let w = writer(&dir);
    let low = w("low.obj", LOW_OBJ.as_bytes());
    let high = w("high.obj", HIGH_OBJ.as_bytes());
    let truncated = w("truncated.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\x00\x00");
    let wrong = w("wrong.obj", b"\x89PNG\r\n\x1a\n not a mesh");
    let unknown = w("mesh.xyz", b"v 0 0 0\n");
    let nouv = w("nouv.obj", HIGH_OBJ.as_bytes());
    let nan = w(
        "nan.obj",
        LOW_OBJ.replace("v 1 1 0", "v 1 inf 0").as_bytes(),
    );
    let empty = w("empty.obj", b"# nothing\n");
    let flat = w("flat.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
    let unreadable = dir.join("folder.obj");
    std::fs::create_dir_all(&unreadable).unwrap();
    let unreadable = unreadable.to_str().unwrap().to_string();
    let blocked = w("blocked", b"a file where a folder should be");
    let cut_obj = w("cut.obj", b"v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/1 2");
    let cut_ply = w("cut.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n");
    let glb =
        std::fs::read(meshes_dir().join("../../fuzz/regressions/read_gltf/mesh-triangle.glb"))
            .unwrap();
    let cut_glb = w("cut.glb", &glb[..glb.len() * 2 / 3]);
    let nan_uv = w(
        "nanuv.obj",
        LOW_OBJ.replace("vt 1 1", "vt nan 1").as_bytes(),
    );
    let inf_uv = w(
        "infuv.obj",
        LOW_OBJ.replace("vt 1 1", "vt 1 -inf").as_bytes(),
    );
    let zero = w(
        "zero.obj",
        LOW_OBJ.replace("f 1/1 3/3 4/4", "f 1/1 3/3 0/4").as_bytes(),
    );
    let before = w(
        "before.obj",
        LOW_OBJ
            .replace("f 1/1 3/3 4/4", "f -1/-1 -3/-3 -9/-4")
            .as_bytes(),
    );
    let elsewhere = w("elsewhere.obj", square_at(2, 0).as_bytes());
    let gap = w(
        "gap.obj",
        LOW_OBJ.replace("f 1/1 3/3 4/4", "f 1 3 4").as_bytes(),
    );
    let five = w(
        "five.obj",
        HIGH_OBJ.replace("v 2 2 0.1", "v 2 2 0.1 1 1").as_bytes(),
    );
    let draco = w(
        "draco.gltf",
        br#"{"asset":{"version":"2.0"},"extensionsUsed":["KHR_draco_mesh_compression"],"extensionsRequired":["KHR_draco_mesh_compression"]}"#,
    );
    let out = dir.join("out");
    let o = out.to_str().unwrap().to_string();
    let rows: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        (
            "a glTF requiring an extension not read",
            vec!["--high", &draco, "--low", &low],
            vec![
                "draco.gltf",
                "requires the glTF extension KHR_draco_mesh_compression",
            ],
        ),
        (
            "low mesh with UVs on some faces",
            vec!["--high", &high, "--low", &gap],
            vec!["gap.obj", "no UVs", "line 10", "1 of 2 faces"],
        ),
        (
            "OBJ vertex of five numbers",
            vec!["--high", &five, "--low", &low],
            vec!["five.obj", "line 3", "malformed vertex position"],
        ),
        (
            "a folder given as a mesh",
            vec!["--high", &unreadable, "--low", &low],
            vec!["folder.obj", "is a folder, not a mesh file"],
        ),
        (
            "missing file",
            vec!["--high", "absent.obj", "--low", &low],
            vec!["absent.obj", "No such file"],
        ),
        (
            "truncated file (binary PLY)",
            vec!["--high", &truncated, "--low", &low],
            vec!["truncated.ply", "vertex 1 of 3", "(truncated file?)"],
        ),
        (
            "truncated file (ASCII PLY)",
            vec!["--high", &cut_ply, "--low", &low],
            vec!["cut.ply", "vertex 3 of 3", "(truncated file?)"],
        ),
        (
            "truncated file (OBJ)",
            vec!["--high", &cut_obj, "--low", &low],
            vec![
                "cut.obj",
                "line 5",
                "fewer than three vertices (truncated file?)",
            ],
        ),
        (
            "truncated file (GLB)",
            vec!["--high", &cut_glb, "--low", &low],
            vec!["cut.glb", "truncated"],
        ),
        (
            "wrong format",
            vec!["--high", &wrong, "--low", &low],
            vec!["wrong.obj", "line 1: not UTF-8 text"],
        ),
        (
            "a bad parameter with a bad mesh: the parameter first",
            vec!["--size", "0", "--high", "absent.obj", "--low", &low],
            vec!["width 0 is outside"],
        ),
        (
            "NaN UV",
            vec!["--high", &high, "--low", &nan_uv],
            vec!["nanuv.obj", "line 7", "non-finite texture coordinate"],
        ),
        (
            "infinite UV",
            vec!["--high", &high, "--low", &inf_uv],
            vec!["infuv.obj", "line 7", "non-finite texture coordinate"],
        ),
        (
            "OBJ index 0",
            vec!["--high", &high, "--low", &zero],
            vec![
                "zero.obj",
                "line 10",
                "0, which is not an index: OBJ indices start at 1",
            ],
        ),
        (
            "OBJ negative index before the first",
            vec!["--high", &high, "--low", &before],
            vec![
                "before.obj",
                "line 10",
                "vertex -9, counting back past the first",
            ],
        ),
        (
            "no low triangle on the map",
            vec!["--high", &high, "--low", &elsewhere],
            vec![
                "elsewhere.obj",
                "nothing to bake",
                "2 outside the map's UV square",
                "--allow-empty",
            ],
        ),
        (
            "D not finite",
            vec!["--max-dist", "inf"],
            vec!["D = inf must be a positive finite number"],
        ),
        (
            "D not a number",
            vec!["--max-dist", "NaN"],
            vec!["D = NaN must be a positive finite number"],
        ),
        (
            "unknown extension",
            vec!["--high", &unknown, "--low", &low],
            vec!["mesh.xyz", "format"],
        ),
        (
            "missing UVs",
            vec!["--high", &high, "--low", &nouv],
            vec!["nouv.obj", "no UVs"],
        ),
        (
            "non-finite numbers",
            vec!["--high", &high, "--low", &nan],
            vec!["nan.obj", "line 3", "non-finite"],
        ),
        (
            "empty mesh",
            vec!["--high", &empty, "--low", &low],
            vec!["empty.obj", "no triangles"],
        ),
        (
            "only degenerate triangles",
            vec!["--high", &flat, "--low", &low],
            vec!["flat.obj", "zero area"],
        ),
        (
            "map size 0",
            vec!["--size", "0"],
            vec!["width 0 is outside 1..=16384"],
        ),
        (
            "map size too large",
            vec!["--size", "16385"],
            vec!["16385 is outside"],
        ),
        (
            "too large for memory",
            vec!["--size", "4096", "--max-memory", "0.1"],
            vec![
                "4096x4096 map needs 416.0 MiB",
                "more than the 102.4 MiB available",
            ],
        ),
        (
            "D = 0",
            vec!["--max-dist", "0"],
            vec!["D = 0 must be a positive"],
        ),
        (
            "D < 0",
            vec!["--max-dist", "-0.5"],
            vec!["D = -0.5 must be a positive"],
        ),
    ];
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("displacement.exr"), "an earlier bake").unwrap();
    for (what, args, want) in &rows {
        let mut a = vec!["bake", "--out", &o];
        a.extend(args.iter().copied());
        let (code, _, stderr) = run(&a);
        assert_eq!(code, 1, "{what}: {stderr}");
        for w in want {
            assert!(stderr.contains(w), "{what}: wanted {w:?} in {stderr}");
        }
        assert_eq!(
            std::fs::read_to_string(out.join("displacement.exr")).unwrap(),
            "an earlier bake",
            "{what}: the earlier output was touched"
        );
        assert_eq!(
            files_in(&out),
            ["displacement.exr"],
            "{what}: partial files"
        );
    }
    assert!(!stderr_of(&[
        "bake",
        "--out",
        &o,
        "--size",
        "0",
        "--high",
        "absent.obj",
        "--low",
        &low
    ])
    .contains("absent"));
    // --out naming a file, not a folder.
    let (code, _, stderr) = run(&["bake", "--size", "16", "--out", &blocked]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("cannot write") && stderr.contains("blocked"),
        "{stderr}"
    );
    // An output folder that cannot be written: nothing baked, nothing left.
    let bad_out = format!("{blocked}/out");
    let (code, _, stderr) = run(&["bake", "--size", "16", "--out", &bad_out]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("cannot write") && stderr.contains("blocked/out"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&blocked).unwrap(),
        b"a file where a folder should be"
    );
}

#[test]
fn the_outputs_are_one_set() {
    let dir = temp_dir("cli-one-set");
    std::fs::write(dir.join("low.obj"), LOW_OBJ).unwrap();
    std::fs::write(dir.join("high.obj"), HIGH_OBJ).unwrap();
    let out = dir.join("out");
    let (h, l, o) = (
        dir.join("high.obj").to_str().unwrap().to_string(),
        dir.join("low.obj").to_str().unwrap().to_string(),
        out.to_str().unwrap().to_string(),
    );
    let bake = |d: &str| {
        let args = [
            "bake",
            "--high",
            &h,
            "--low",
            &l,
            "--size",
            "32",
            "--maps",
            "--max-dist",
            d,
            "--out",
            &o,
        ];
        run(&args)
    };
    let (code, _, stderr) = bake("0.3");
    assert_eq!(code, 0, "{stderr}");
    let names = files_in(&out);
    assert_eq!(names.len(), 6, "{names:?}");
    let before: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(out.join(n)).unwrap())
        .collect();
    for (k, name) in names.iter().enumerate() {
        // This output cannot be replaced: a folder stands at its name.
        std::fs::remove_file(out.join(name)).unwrap();
        std::fs::create_dir(out.join(name)).unwrap();
        let (code, _, stderr) = bake("0.4");
        assert_eq!(code, 1, "{name}: {stderr}");
        assert!(
            stderr.contains(name.as_str()) && stderr.contains("folder"),
            "{name}: {stderr}"
        );
        assert_eq!(files_in(&out), names, "{name}: files added or removed");
        for (j, other) in names.iter().enumerate() {
            if j != k {
                let now = std::fs::read(out.join(other)).unwrap();
                assert!(now == before[j], "{name}: {other} was replaced");
            }
        }
        std::fs::remove_dir(out.join(name)).unwrap();
        std::fs::write(out.join(name), &before[k]).unwrap();
    }
    // With nothing in the way, the whole set is replaced.
    let (code, _, stderr) = bake("0.4");
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(files_in(&out), names);
    let report = std::fs::read(out.join("report.json")).unwrap();
    assert!(report != before[names.iter().position(|n| n == "report.json").unwrap()]);
}

#[test]
fn an_obj_with_a_byte_order_mark_and_continued_lines_reads() {
    let dir = temp_dir("cli-obj-forms");
    let low = format!(
        "\u{feff}{}",
        LOW_OBJ.replace("f 1/1 2/2 3/3", "f 1/1 \\\n2/2 \\\n3/3")
    );
    std::fs::write(dir.join("low.obj"), low).unwrap();
    let m = dispbake::Mesh::load(&dir.join("low.obj")).unwrap();
    assert_eq!(m.positions.len(), 4, "the first vertex is kept");
    assert_eq!(m.triangles.len(), 2);
    // Errors after a continuation still name the file's line.
    let bad = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 \\\n2 \\\n3\nv 1 nan 0\n";
    std::fs::write(dir.join("bad.obj"), bad).unwrap();
    let e = dispbake::Mesh::load(&dir.join("bad.obj"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 7"), "{e}");
}

#[test]
fn bake_cli_regressions_keep_their_promises() {
    let Some(bin) = option_env!("CARGO_BIN_EXE_dispbake") else {
        panic!("no dispbake binary in this build (cargo feature `cli`)");
    };
    let work = temp_dir("cli-fuzz-replay");
    let n = replay("bake_cli", |d| {
        dispbake::fuzzing::bake_cli(Path::new(bin), &work, d)
    });
    assert!(n >= 5, "{n} inputs");
}

#[test]
fn compare_writes_its_report_page() {
    let (code, stdout, stderr, out) = compare_squares("cli-compare-page", 32, "cpu,cpu-notree,ray");
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(page.matches("<h2>").count(), 3, "a section a pair");
    assert!(page.contains("data:image/png;base64,"), "pictures embedded");
    assert!(page.contains("cpu against ray") && page.contains("within bounds"));
}

#[test]
fn table_adds_the_users_pair() {
    let dir = temp_dir("cli-table-pair");
    std::fs::write(dir.join("low.obj"), LOW_OBJ).unwrap();
    std::fs::write(dir.join("mine.obj"), HIGH_OBJ).unwrap();
    let out = dir.join("out");
    let (code, stdout, stderr) = run(&[
        "table",
        "--high",
        dir.join("mine.obj").to_str().unwrap(),
        "--low",
        dir.join("low.obj").to_str().unwrap(),
        "--pair-only",
        "--quick",
        "--no-gpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    for tree in ["octree", "bvh", "none"] {
        assert!(
            md.contains(&format!("| mine | 2 | 2 | cpu | {tree} |")),
            "{tree}: {md}"
        );
    }
    assert!(!md.contains("| Sphere |") && !md.contains("NaN"), "{md}");
}

/// `verify --cases` writes each case's `verify.json`, `diff.png` and
/// `report.html` in a folder of its own and every verdict in
/// `verify-cases.json`; a wrong map and a missing one fail the run and
/// are marked so there.
#[test]
fn verify_cases_writes_each_cases_files_and_a_summary() {
    let dir = temp_dir("cli-verify-cases");
    let (cases, maps, out) = (dir.join("cases"), dir.join("maps"), dir.join("out"));
    let run = |args: &[&Path]| {
        let o = Command::new(env!("CARGO_BIN_EXE_dispbake"))
            .args(args)
            .output()
            .unwrap();
        let text = format!(
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (o.status.code(), text)
    };
    let p = Path::new;
    let (code, text) = run(&[p("cases"), p("--out"), &cases, p("--count"), p("3")]);
    assert_eq!(code, Some(0), "{text}");
    std::fs::create_dir_all(&maps).unwrap();
    let names = ["case-000", "case-001", "case-002"];
    for n in names {
        std::fs::copy(
            cases.join(n).join("reference.exr"),
            maps.join(format!("{n}.exr")),
        )
        .unwrap();
    }
    let verify = [
        p("verify"),
        p("--cases"),
        &cases,
        p("--maps"),
        &maps,
        p("--profile"),
        p("exact"),
        p("--out"),
        &out,
    ];
    let summary = || -> Vec<serde_json::Value> {
        let bytes = std::fs::read(out.join("verify-cases.json")).unwrap();
        serde_json::from_slice(&bytes).unwrap()
    };
    let (code, text) = run(&verify);
    assert_eq!(code, Some(0), "{text}");
    let all = summary();
    assert_eq!(all.len(), 3);
    for (n, v) in names.iter().zip(&all) {
        assert_eq!(v["name"], *n);
        assert_eq!(v["within_bounds"], true, "{v}");
        assert_eq!(
            files_in(&out.join(n)),
            ["diff.png", "report.html", "verify.json"]
        );
        let bytes = std::fs::read(out.join(n).join("verify.json")).unwrap();
        let verdict: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(verdict["within_bounds"], true);
        assert!(verdict["width"].as_u64().unwrap() > 0);
    }
    // The 16-bit PNG is not the f32 bits; a map left out is an error.
    std::fs::remove_file(maps.join("case-001.exr")).unwrap();
    std::fs::copy(
        cases.join("case-001/reference.png"),
        maps.join("case-001.png"),
    )
    .unwrap();
    std::fs::remove_file(maps.join("case-002.exr")).unwrap();
    let (code, text) = run(&verify);
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("1 of 3 cases within bounds"), "{text}");
    let all = summary();
    assert_eq!(all[0]["within_bounds"], true);
    assert_eq!(all[1]["within_bounds"], false);
    assert!(out.join("case-001/diff.png").exists());
    assert_eq!(all[2]["within_bounds"], false);
    assert!(
        all[2]["error"].as_str().unwrap().contains("case-002"),
        "{}",
        all[2]
    );
    // Its verdict of the run before is gone, not left to be read as this one's.
    assert!(files_in(&out.join("case-002")).is_empty());
}

/// `verify --srgb` reads Blender's map saved through its sRGB display
/// transform: without it the verdict is out of bounds (exit 2) and names
/// the option, with it within bounds (exit 0).
#[test]
fn verify_decodes_srgb_when_asked() {
    let dir = temp_dir("cli-srgb");
    let data = meshes_dir();
    let path = |f: &str| data.join(f).to_str().unwrap().to_string();
    let (high, low, map) = (
        path("stanford-bunny.obj"),
        path("bunny_low.obj"),
        path("blender-bunny-256-srgb.png"),
    );
    let out = dir.join("v").to_str().unwrap().to_string();
    let args = ["verify", "--high", &high, "--low", &low, "--map", &map];
    let more = ["--channel", "R", "--mask-channel", "A", "--out", &out];
    let (code, text, err) = run(&[&args[..], &more].concat());
    assert_eq!(code, 2, "{text}{err}");
    assert!(
        format!("{text}{err}").contains("read with --srgb, 99.8% agree"),
        "{text}{err}"
    );
    let (code, text, err) = run(&[&args[..], &more, &["--srgb"]].concat());
    assert_eq!(code, 0, "{text}{err}");
    assert!(text.contains("within bounds"), "{text}");
}
