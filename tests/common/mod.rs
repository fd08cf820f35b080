//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use dispbake::{Mesh, Pair, TexelMap};

/// A mesh from positions, UVs and triangles.
pub fn mesh(
    name: &str,
    positions: Vec<[f32; 3]>,
    uvs: Option<Vec<[f32; 2]>>,
    triangles: Vec<[u32; 3]>,
) -> Mesh {
    Mesh {
        source: PathBuf::from(name),
        positions,
        uvs,
        triangles,
        uvs_missing: None,
    }
}

/// The unit square at `z = 0`, UVs equal to `(x, y)`, two triangles facing +z.
pub fn unit_square_low() -> Mesh {
    mesh(
        "low",
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// A square of side `4` centred on the unit square at height `z(x, y)`,
/// two triangles facing +z (or -z when `flip`).
pub fn big_plane(z: impl Fn(f32, f32) -> f32, flip: bool) -> Mesh {
    let c = [[-1.5f32, -1.5], [2.5, -1.5], [2.5, 2.5], [-1.5, 2.5]];
    let positions = c.iter().map(|&[x, y]| [x, y, z(x, y)]).collect();
    let tris = if flip {
        vec![[0, 2, 1], [0, 3, 2]]
    } else {
        vec![[0, 1, 2], [0, 2, 3]]
    };
    mesh("high", positions, None, tris)
}

/// Concatenates meshes (without UVs).
pub fn concat(parts: &[Mesh]) -> Mesh {
    let mut out = mesh("high", Vec::new(), None, Vec::new());
    for p in parts {
        let base = out.positions.len() as u32;
        out.positions.extend(&p.positions);
        out.triangles
            .extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    out
}

/// Asserts two maps are the same bits, NaN depths included.
pub fn assert_same_bits(a: &TexelMap, b: &TexelMap, what: &str) {
    assert_eq!((a.width, a.height), (b.width, b.height), "{what}: size");
    assert_eq!(a.max_dist.to_bits(), b.max_dist.to_bits(), "{what}: D");
    if let Some(t) = (0..a.owner.len()).find(|&t| a.owner[t] != b.owner[t]) {
        panic!(
            "{what}: owner differs at texel {t}: {} vs {}",
            a.owner[t], b.owner[t]
        );
    }
    if let Some(t) = (0..a.winner.len()).find(|&t| a.winner[t] != b.winner[t]) {
        panic!(
            "{what}: winner differs at texel {t}: {} vs {}",
            a.winner[t], b.winner[t]
        );
    }
    if let Some(t) = (0..a.depth.len()).find(|&t| a.depth[t].to_bits() != b.depth[t].to_bits()) {
        panic!(
            "{what}: depth differs at texel {t}: {} vs {}",
            a.depth[t], b.depth[t]
        );
    }
}

/// The folder of the real meshes the tests read: the repository's
/// `tests/data` (or `$DISPBAKE_MESHES`). A missing mesh is a failure.
pub fn meshes_dir() -> PathBuf {
    let dir = std::env::var_os("DISPBAKE_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    assert!(
        dir.join("stanford-bunny.obj").exists(),
        "no test meshes at {} (the repository keeps them in tests/data)",
        dir.display()
    );
    dir
}

/// A fresh, empty temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dispbake-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[allow(unused_imports)]
pub use dispbake::samples::{adversarial_low, adversarial_pair, heightfield_pair, soup_high};

/// The parameters of a square bake of side `size`.
pub fn params(size: u32, d: f64, cull: bool) -> dispbake::BakeParams {
    let mut p = dispbake::BakeParams::new(size, size, d);
    p.cull_backfaces = cull;
    // The random layouts the property tests draw may own nothing: what
    // they check holds all the same (the empty bake's own error is tested
    // in tests/cli.rs).
    p.allow_empty = true;
    p
}

/// Bakes `baker`'s pair with `backend`, panicking on an error.
pub fn bake_with(
    baker: &dispbake::Baker,
    backend: dispbake::Backend,
    size: u32,
    d: f64,
    cull: bool,
) -> dispbake::Bake {
    baker
        .bake_with(backend, &params(size, d, cull))
        .unwrap_or_else(|e| panic!("{} bake: {e}", backend.label()))
}

/// The saved inputs of a fuzz target, by name.
pub fn inputs(target: &str) -> Vec<(String, Vec<u8>)> {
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
        .filter(|(n, _)| !n.starts_with('.') && n != "checks")
        .collect();
    v.sort();
    v
}

/// What a regression input exists for, from its target's manifest
/// (`fuzz/regressions/<target>/checks`): `file: check check !check(words)`
/// names the checks that must run and pass, and the checks a scope rule
/// must leave out, with words of the stated reason.
fn manifest(target: &str) -> std::collections::BTreeMap<String, Vec<String>> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/regressions")
        .join(target)
        .join("checks");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Default::default();
    };
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (file, checks) = l
                .split_once(':')
                .unwrap_or_else(|| panic!("{}: {l}", path.display()));
            let mut out = Vec::new();
            let mut rest = checks.trim();
            while !rest.is_empty() {
                let end = if rest.starts_with('!') {
                    rest.find(')').map_or(rest.len(), |i| i + 1)
                } else {
                    rest.find(' ').unwrap_or(rest.len())
                };
                out.push(rest[..end].to_string());
                rest = rest[end..].trim_start();
            }
            (file.trim().to_string(), out)
        })
        .collect()
}

/// Replays every saved input of a fuzz target through its check: the
/// outcome its name states (`refused-`, `mesh-`, `baked-`), and for a bake
/// the checks its manifest names ran, and the ones it names as out of
/// scope did not, for the stated reason. Prints which checks ran; returns
/// the number of inputs.
pub fn replay(target: &str, run: impl Fn(&[u8]) -> dispbake::fuzzing::Outcome) -> usize {
    use dispbake::fuzzing::Outcome;
    let all = inputs(target);
    let manifest = manifest(target);
    for (name, data) in &all {
        let got = run(data);
        let want = name.split('-').next().unwrap_or("");
        let ok = matches!(
            (&got, want),
            (Outcome::Refused(_), "refused")
                | (Outcome::Mesh { .. }, "mesh")
                | (Outcome::Map { .. }, "map")
                | (Outcome::Baked { .. }, "baked")
                | (Outcome::TooShort, "short")
        );
        assert!(ok, "{target}/{name}: expected {want}, got {got:?}");
        let Outcome::Baked { ran, skipped, .. } = &got else {
            continue;
        };
        eprintln!("{target}/{name}: ran {ran:?}, left out {skipped:?}");
        let checks = manifest.get(name).unwrap_or_else(|| {
            panic!("{target}/{name}: not in the manifest (fuzz/regressions/{target}/checks)")
        });
        for c in checks {
            if let Some(out) = c.strip_prefix('!') {
                let (check, words) = out.split_once('(').unwrap_or((out, ")"));
                let words = words.trim_end_matches(')');
                let why = skipped.iter().find(|(s, _)| *s == check);
                assert!(
                    why.is_some_and(|(_, w)| w.contains(words)),
                    "{target}/{name}: {check} should be left out ({words}), got ran {ran:?}, left out {skipped:?}"
                );
            } else {
                assert!(
                    ran.contains(&c.as_str()),
                    "{target}/{name}: the check {c} did not run (left out: {skipped:?})"
                );
            }
        }
    }
    all.len()
}

/// The bunny pair (the scan as it is, 69451 / 1698).
pub fn bunny_pair() -> Pair {
    let dir = meshes_dir();
    Pair::load(&dir.join("stanford-bunny.obj"), &dir.join("bunny_low.obj")).unwrap()
}

/// The built-in Sphere pair.
pub fn sphere_pair() -> Pair {
    let (h, l) = dispbake::samples::sphere_pair();
    Pair::new(&h, &l).unwrap()
}

/// Asserts a map's fingerprint (printing it, and only printing it where
/// `DISPBAKE_PRINT_PINS` is set, to re-pin after a change of behaviour).
pub fn check_pin(what: &str, map: &TexelMap, want: u64) {
    let got = map.fingerprint();
    eprintln!("PIN {what} {got:#018x}");
    if std::env::var_os("DISPBAKE_PRINT_PINS").is_none() {
        assert_eq!(
            got, want,
            "{what}: fingerprint {got:#018x}, pinned {want:#018x}"
        );
    }
}

/// Pinned fingerprints. The CPU's map of the bunny (69451 / 1698) at 512 and 2048, the same
/// with the octree, the BVH and no tree, and from the exact GPU mode.
pub const BUNNY_512: u64 = 0x6e38_e365_0753_876d;
pub const BUNNY_2048: u64 = 0x8393_cec8_2eb4_93f2;
/// The exact GPU mode's map of the Sphere at 256 (the CPU's bits).
pub const SPHERE_256: u64 = 0x2846_d5b8_dd74_16e2;

/// Runs the `dispbake` binary: exit status, stdout, stderr.
pub fn run(args: &[&str]) -> (i32, String, String) {
    // Built only with the `cli` feature, which every test calling this has.
    let Some(bin) = option_env!("CARGO_BIN_EXE_dispbake") else {
        panic!("no dispbake binary in this build (cargo feature `cli`)");
    };
    let out = std::process::Command::new(bin)
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A low unit square with UVs, as OBJ.
pub const LOW_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
/// A high square under it at height 0.1, as OBJ.
pub const HIGH_OBJ: &str = "v -1 -1 0.1\nv 2 -1 0.1\nv 2 2 0.1\nv -1 2 0.1\nf 1 2 3\nf 1 3 4\n";

/// Writes a bake's outputs (16 rings of padding, the default EXR
/// compression) into `dir`, as the command line does.
pub fn write_outputs(map: &TexelMap, dir: &std::path::Path) {
    let image = map.padded_image(16);
    let mut set = dispbake::OutputSet::new();
    let compression = dispbake::ExrCompression::default();
    dispbake::bake_outputs(&image, map.max_dist, None, compression, dir, &mut set).unwrap();
    set.write(dir).unwrap();
}

/// Runs `dispbake compare` on the low square over a tilted high square at
/// `size` with D = 0.5: exit status, stdout, stderr and the output folder.
pub fn compare_squares(name: &str, size: u32, backends: &str) -> (i32, String, String, PathBuf) {
    let dir = temp_dir(name);
    std::fs::write(dir.join("low.obj"), LOW_OBJ).unwrap();
    std::fs::write(
        dir.join("high.obj"),
        HIGH_OBJ.replace("v 2 2 0.1", "v 2 2 0.3"),
    )
    .unwrap();
    let out = dir.join("out");
    let size = size.to_string();
    let (code, stdout, stderr) = run(&[
        "compare",
        "--high",
        dir.join("high.obj").to_str().unwrap(),
        "--low",
        dir.join("low.obj").to_str().unwrap(),
        "--size",
        &size,
        "--max-dist",
        "0.5",
        "--backends",
        backends,
        "--out",
        out.to_str().unwrap(),
    ]);
    (code, stdout, stderr, out)
}
