//! Arbitrary bytes as a map for `verify` (OpenEXR or PNG), after a byte
//! choosing the channel and mask: a map or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    dispbake::fuzzing::tally(&dispbake::fuzzing::read_map(data));
});
