//! Arbitrary bytes as a .glb file (and, when they start with `{`, as
//! .gltf JSON): a mesh or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let format = if data.first() == Some(&b'{') {
        "gltf"
    } else {
        "glb"
    };
    dispbake::fuzzing::tally(&dispbake::fuzzing::read(format, data));
});
