//! The Rust twins of every struct and record the shaders read or write,
//! `#[repr(C)]` and `Pod`, so that buffers are filled and read as these
//! types and sized by `size_of`. The test below reads the shaders' own
//! layouts through naga and checks each twin's size and field offsets
//! against them.

use bytemuck::{Pod, Zeroable};

/// `Params` of `shaders/exact_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct ExactParams {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) cull: u32,
    pub(crate) all_pairs: u32,
    pub(crate) n_high: u32,
    pub(crate) first_pair: u32,
    pub(crate) n_pairs: u32,
    pub(crate) guard: u32,
    pub(crate) max_dist: f64,
    pub(crate) view_x0: f32,
    pub(crate) view_y0: f32,
    pub(crate) view_size: f32,
    pub(crate) n_low: u32,
    pub(crate) _pad0: u32,
    pub(crate) _pad1: u32,
}

/// `Params` of `shaders/portable_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct PortableParams {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) cull: u32,
    pub(crate) all_pairs: u32,
    pub(crate) n_high: u32,
    pub(crate) first_pair: u32,
    pub(crate) n_pairs: u32,
    pub(crate) n_low: u32,
    pub(crate) max_dist: f32,
    pub(crate) view_x0: f32,
    pub(crate) view_y0: f32,
    pub(crate) view_size: f32,
    pub(crate) fixed_exp: i32,
    pub(crate) guard: u32,
    pub(crate) _pad0: u32,
    pub(crate) _pad1: u32,
}

/// `LowRec` of `shaders/exact_common.wgsl`: one low triangle's projection.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct ExactLow {
    pub(crate) p0: [f64; 3],
    pub(crate) rx: [f64; 3],
    pub(crate) ry: [f64; 3],
    pub(crate) n: [f64; 3],
    pub(crate) s0: [f64; 2],
    pub(crate) valid: f64,
    pub(crate) _pad: f64,
}

/// One low triangle of `shaders/portable_common.wgsl`, which reads it as
/// `u32` words at the `LOW_*` offsets (see `FixedGrid::low_record` for
/// what each field holds).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct PortableLow {
    pub(crate) origin: [[u32; 2]; 3],
    pub(crate) n: [f32; 3],
    pub(crate) rows: [[i32; 3]; 2],
    pub(crate) shift: [u32; 2],
    pub(crate) s0: [[u32; 3]; 2],
    pub(crate) valid: u32,
    pub(crate) nrow: [i32; 3],
    pub(crate) nshift: u32,
    pub(crate) c0: [u32; 3],
    pub(crate) rows_lo: [[i32; 3]; 2],
}

/// `PairRec` of `shaders/exact_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct ExactPairRec {
    pub(crate) v: [i32; 6],
    pub(crate) h: u32,
    pub(crate) low: u32,
    pub(crate) z: [f64; 3],
    pub(crate) area: f64,
}

/// `PairRec` of `shaders/portable_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct PortablePairRec {
    pub(crate) v: [i32; 6],
    pub(crate) h: u32,
    pub(crate) low: u32,
    pub(crate) z: [f32; 3],
    pub(crate) _pad: u32,
}

/// One `(low, high)` pair of `pairs` (`shaders/pair_index.wgsl`), and one
/// of the fallback list the set-up passes append.
pub(crate) type PairIndex = [u32; 2];

/// One `(texel, low)` owner fragment of `extra` (`shaders/owner.wgsl`).
pub(crate) type OwnerFragment = [u32; 2];

/// A CPU-snapped low corner of `low_fixed` (`shaders/owner.wgsl`).
pub(crate) type FixedCorner = [i32; 2];

/// The indirect draw the set-up passes count into (`draw` in the set-up
/// shaders; wgpu's `DrawIndirectArgs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct DrawIndirect {
    pub(crate) vertex_count: u32,
    pub(crate) instance_count: u32,
    pub(crate) first_vertex: u32,
    pub(crate) first_instance: u32,
}

/// Bytes of `n` values of `T`.
pub(crate) const fn bytes_of<T>(n: u64) -> u64 {
    n * std::mem::size_of::<T>() as u64
}

#[cfg(test)]
mod tests {
    use std::mem::{offset_of, size_of};

    use super::*;
    use crate::backend::gpu::Shader;

    fn module(shader: Shader) -> naga::Module {
        naga::front::wgsl::parse_str(&shader.source()).unwrap()
    }

    /// `(size, [(member, offset)])` of the shader's struct `name`.
    fn layout(m: &naga::Module, name: &str) -> (usize, Vec<(String, usize)>) {
        let ty = m
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"))
            .1;
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        let fields = members
            .iter()
            .map(|f| (f.name.clone().unwrap_or_default(), f.offset as usize))
            .collect();
        (*span as usize, fields)
    }

    fn check(shader: Shader, name: &str, size: usize, offsets: &[(&str, usize)]) {
        let (span, fields) = layout(&module(shader), name);
        assert_eq!(span, size, "{name} of {}: size", shader.name());
        let want: Vec<(String, usize)> = offsets.iter().map(|&(n, o)| (n.into(), o)).collect();
        assert_eq!(fields, want, "{name} of {}: fields", shader.name());
    }

    macro_rules! offsets {
        ($t:ty: $($f:ident),*) => {
            &[$((stringify!($f), offset_of!($t, $f))),*]
        };
    }

    #[test]
    fn the_exact_twins_match_the_shaders() {
        for shader in [Shader::ExactSetup, Shader::ExactRaster] {
            check(
                shader,
                "Params",
                size_of::<ExactParams>(),
                offsets!(ExactParams:
                width, height, cull, all_pairs, n_high, first_pair, n_pairs, guard,
                max_dist, view_x0, view_y0, view_size, n_low, _pad0, _pad1),
            );
            check(
                shader,
                "PairRec",
                size_of::<ExactPairRec>(),
                offsets!(ExactPairRec:
                v, h, low, z, area),
            );
            check(
                shader,
                "LowRec",
                size_of::<ExactLow>(),
                offsets!(ExactLow:
                p0, rx, ry, n, s0, valid, _pad),
            );
        }
    }

    #[test]
    fn the_portable_twins_match_the_shaders() {
        for shader in [Shader::PortableSetup, Shader::PortableRaster] {
            check(
                shader,
                "Params",
                size_of::<PortableParams>(),
                offsets!(PortableParams:
                width, height, cull, all_pairs, n_high, first_pair, n_pairs, n_low,
                max_dist, view_x0, view_y0, view_size, fixed_exp, guard, _pad0, _pad1),
            );
            check(
                shader,
                "PairRec",
                size_of::<PortablePairRec>(),
                offsets!(PortablePairRec:
                v, h, low, z, _pad),
            );
        }
    }

    /// The portable low record is read as words at named offsets.
    #[test]
    fn the_portable_low_record_matches_the_shaders_offsets() {
        let m = module(Shader::PortableSetup);
        let constant = |name: &str| -> usize {
            let c = m
                .constants
                .iter()
                .find(|(_, c)| c.name.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("no constant {name}"))
                .1;
            match m.global_expressions[c.init] {
                naga::Expression::Literal(naga::Literal::U32(v)) => v as usize,
                ref e => panic!("{name} is {e:?}"),
            }
        };
        let word = |offset: usize| offset / 4;
        assert_eq!(constant("LOW_STRIDE"), word(size_of::<PortableLow>()));
        for (name, offset) in [
            ("LOW_N", offset_of!(PortableLow, n)),
            ("LOW_ROWS", offset_of!(PortableLow, rows)),
            ("LOW_SHIFT", offset_of!(PortableLow, shift)),
            ("LOW_S0", offset_of!(PortableLow, s0)),
            ("LOW_VALID", offset_of!(PortableLow, valid)),
            ("LOW_NROW", offset_of!(PortableLow, nrow)),
            ("LOW_NSHIFT", offset_of!(PortableLow, nshift)),
            ("LOW_C0", offset_of!(PortableLow, c0)),
            ("LOW_ROWS_LO", offset_of!(PortableLow, rows_lo)),
        ] {
            assert_eq!(constant(name), word(offset), "{name}");
        }
        assert_eq!(offset_of!(PortableLow, origin), 0);
    }

    #[test]
    fn the_layout_check_catches_a_moved_field() {
        let (_, fields) = layout(&module(Shader::ExactSetup), "PairRec");
        let wrong: Vec<(String, usize)> = offsets!(ExactPairRec: v, h, low, area, z)
            .iter()
            .map(|&(n, o)| (n.into(), o))
            .collect();
        assert_ne!(fields, wrong);
    }
}
