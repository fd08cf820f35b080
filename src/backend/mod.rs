//! The backends: each takes the pair, the parameters and the shared low
//! set-up (projections and owner map) and returns a [`crate::TexelMap`].

pub mod cpu;
pub mod gpu;
pub mod ray;
