//! The command line's own parts (the binary only; the library has none of
//! this).

pub(crate) mod args;
