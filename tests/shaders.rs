//! Every shader parses and validates with naga on the CPU, with the
//! capabilities its mode asks of the adapter.

use dispbake::backend::gpu::shaders;

fn check(name: &str, source: &str, caps: naga::valid::Capabilities) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps)
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
}

#[test]
fn every_shader_parses_and_validates() {
    use naga::valid::Capabilities as C;
    let list = shaders();
    assert!(list.len() >= 3);
    for (name, source, exact) in list {
        let caps = if exact {
            C::FLOAT64 | C::SHADER_INT64
        } else {
            C::empty()
        };
        check(name, &source, caps);
    }
}

#[test]
fn the_exact_shaders_need_64_bit_floats() {
    for (name, source, exact) in shaders() {
        if exact {
            let module = naga::front::wgsl::parse_str(&source).unwrap();
            let r = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module);
            assert!(r.is_err(), "{name} validated without FLOAT64");
        }
    }
}
