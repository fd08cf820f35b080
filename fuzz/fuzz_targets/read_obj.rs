//! Arbitrary bytes as a .obj file: a mesh or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    dispbake::fuzzing::tally(&dispbake::fuzzing::read("obj", data));
});
