//! Arbitrary bytes as a .ply file: a mesh or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = dispbake::Mesh::from_bytes(std::path::Path::new("fuzz.ply"), "ply", data);
});
