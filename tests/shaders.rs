//! Every shader parses and validates with naga on the CPU, with the
//! capabilities its mode asks of the adapter.

use dispbake::Shader;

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
    for shader in Shader::ALL {
        let (name, source) = (shader.name(), shader.source());
        let caps = if shader.needs_f64() {
            C::FLOAT64 | C::SHADER_INT64
        } else {
            C::empty()
        };
        check(name, &source, caps);
    }
}

#[test]
fn the_exact_shaders_need_64_bit_floats() {
    for shader in Shader::ALL {
        let (name, source) = (shader.name(), shader.source());
        if shader.needs_f64() {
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
