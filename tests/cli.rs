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
}

/// Every row of the README's table of bad input: the message, exit status
/// 1, the earlier outputs intact, and no partial or temporary file left.
#[test]
fn every_row_of_the_bad_input_table() {
    let dir = temp_dir("cli-bad-input");
    let w = |name: &str, bytes: &[u8]| {
        std::fs::write(dir.join(name), bytes).unwrap();
        dir.join(name).to_str().unwrap().to_string()
    };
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
    let out = dir.join("out");
    let o = out.to_str().unwrap().to_string();
    let rows: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        (
            "unreadable file",
            vec!["--high", &unreadable, "--low", &low],
            vec!["folder.obj"],
        ),
        (
            "missing file",
            vec!["--high", "absent.obj", "--low", &low],
            vec!["absent.obj"],
        ),
        (
            "truncated file",
            vec!["--high", &truncated, "--low", &low],
            vec!["truncated.ply", "truncated"],
        ),
        (
            "wrong format",
            vec!["--high", &wrong, "--low", &low],
            vec!["wrong.obj"],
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
