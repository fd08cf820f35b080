//! Every input that ever crashed or failed a fuzz target, kept under
//! `fuzz/regressions/<target>/`, replayed through the target's own check
//! (`dispbake::fuzzing`), with the outcome each must give.
//!
//! A file's expected outcome is in its name: `refused-...` (an error),
//! `mesh-...` (a mesh), `baked-...` (a bake within every bound). A new
//! crash goes in with the name of what it must give once fixed.

mod common;

use common::replay as check;
use dispbake::fuzzing::{self, Outcome};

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
fn map_reader_regressions_give_their_outcome() {
    assert!(check("read_map", fuzzing::read_map) > 0);
    // A file that is neither format is refused, saying so.
    match fuzzing::read_map(b"\0not a map") {
        Outcome::Refused(m) => assert!(m.contains("neither an OpenEXR, a PNG nor a TIFF"), "{m}"),
        o => panic!("{o:?}"),
    }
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
fn the_checks_themselves_fail_on_broken_input_handling() {
    // The reader check reports a refusal with the reader's message.
    match fuzzing::read("obj", b"f 1 2 3\n") {
        Outcome::Refused(m) => assert!(m.contains("line 1"), "{m}"),
        o => panic!("{o:?}"),
    }
    assert_eq!(fuzzing::uv_layout(b"ab"), Outcome::TooShort);
}

#[test]
fn a_regression_whose_check_did_not_run_fails_its_replay() {
    // The oracle's checks disabled: every manifest that names one fails.
    let disabled = |d: &[u8]| match fuzzing::ray_vs_cpu(d) {
        Outcome::Baked { hit, skipped, .. } => Outcome::Baked {
            hit,
            ran: Vec::new(),
            skipped,
        },
        o => o,
    };
    let r = std::panic::catch_unwind(|| check("ray_vs_cpu", disabled));
    assert!(r.is_err(), "the replay passed without its checks");
    // And a check reported as run where the manifest says a scope rule
    // must leave it out, for its reason.
    let scoped = |d: &[u8]| match fuzzing::ray_vs_cpu(d) {
        Outcome::Baked { hit, ran, .. } => Outcome::Baked {
            hit,
            ran,
            skipped: Vec::new(),
        },
        o => o,
    };
    let r = std::panic::catch_unwind(|| check("ray_vs_cpu", scoped));
    assert!(r.is_err(), "the replay ignored the scope rule's reason");
}
