//! Every input that ever crashed or failed a fuzz target, kept under
//! `fuzz/regressions/<target>/`, replayed through the target's own check
//! (`dispbake::fuzzing`), with the outcome each must give.
//!
//! A file's expected outcome is in its name: `refused-...` (an error),
//! `mesh-...` (a mesh), `baked-...` (a bake within every bound). A new
//! crash goes in with the name of what it must give once fixed.

mod common;

use std::path::PathBuf;

use dispbake::fuzzing::{self, Outcome};

fn inputs(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/regressions")
        .join(target);
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            (name, std::fs::read(e.path()).unwrap())
        })
        .filter(|(n, _)| !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

fn check(target: &str, run: impl Fn(&[u8]) -> Outcome) -> usize {
    let all = inputs(target);
    for (name, data) in &all {
        let got = run(data);
        let want = name.split('-').next().unwrap_or("");
        let ok = matches!(
            (&got, want),
            (Outcome::Refused(_), "refused")
                | (Outcome::Mesh { .. }, "mesh")
                | (Outcome::Baked { .. }, "baked")
                | (Outcome::TooShort, "short")
        );
        assert!(ok, "{target}/{name}: expected {want}, got {got:?}");
    }
    all.len()
}

#[test]
fn reader_regressions_give_their_outcome() {
    let n = check("read_obj", |d| fuzzing::read("obj", d))
        + check("read_ply", |d| fuzzing::read("ply", d))
        + check("read_gltf", |d| {
            fuzzing::read(
                if d.first() == Some(&b'{') {
                    "gltf"
                } else {
                    "glb"
                },
                d,
            )
        });
    assert!(n > 0, "no reader regressions kept");
}

#[test]
fn uv_layout_regressions_bake_within_every_bound() {
    check("uv_layout", fuzzing::uv_layout);
}

#[test]
fn ray_regressions_stay_within_the_ray_bounds() {
    check("ray_vs_cpu", fuzzing::ray_vs_cpu);
}

#[test]
fn gpu_regressions_stay_within_the_gpu_bounds() {
    let gpu = match dispbake::Gpu::acquire() {
        Ok(g) => std::sync::Arc::new(g),
        Err(e) if std::env::var_os("DISPBAKE_NO_GPU").is_some() => {
            eprintln!("SKIPPED: no GPU and DISPBAKE_NO_GPU is set ({e})");
            return;
        }
        Err(e) => panic!("{e} (set DISPBAKE_NO_GPU=1 to skip the GPU tests on purpose)"),
    };
    check("gpu_vs_cpu", |d| fuzzing::gpu_vs_cpu(&gpu, d));
}

#[test]
fn the_checks_themselves_fail_on_broken_input_handling() {
    // The reader check reports a refusal with the reader's message.
    match fuzzing::read("obj", b"f 1 2 3\n") {
        Outcome::Refused(m) => assert!(m.contains("line 1"), "{m}"),
        o => panic!("{o:?}"),
    }
    assert_eq!(fuzzing::uv_layout(b"ab"), Outcome::TooShort);
}
