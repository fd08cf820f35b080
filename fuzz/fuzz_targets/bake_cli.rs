//! The command line's whole bake on fuzzed files and options: exit status 0
//! or 1, a message on failure, the earlier output set intact after a
//! failure, complete after a success, and no temporary file left. Runs the
//! binary at `$DISPBAKE_BIN` (default `../target/release/dispbake`: build
//! it first with `cargo build --release`).
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

fn paths() -> &'static (PathBuf, PathBuf) {
    static PATHS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    PATHS.get_or_init(|| {
        let bin = std::env::var_os("DISPBAKE_BIN")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("../target/release/dispbake"));
        assert!(
            bin.exists(),
            "no dispbake binary at {} (cargo build --release)",
            bin.display()
        );
        let work = std::env::temp_dir().join("dispbake-fuzz-cli");
        std::fs::create_dir_all(&work).unwrap();
        (bin, work)
    })
}

fuzz_target!(|data: &[u8]| {
    let (bin, work) = paths();
    dispbake::fuzzing::tally(&dispbake::fuzzing::bake_cli(bin, work, data));
});
