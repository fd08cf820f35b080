//! The pairs both benches time: the built-in Sphere, and the bunny split in
//! two to the paper's 138902 triangles. The bunny needs `../shared/meshes`
//! (or `DISPBAKE_MESHES`), and is left out, saying so, when it is absent.

use std::path::PathBuf;

use dispbake::{samples, Mesh, Pair};

/// `(name, pair)`, the Sphere first.
pub fn pairs() -> Vec<(&'static str, Pair)> {
    let (h, l) = samples::sphere_pair();
    let mut out = vec![("sphere", Pair::new(&h, &l).unwrap())];
    let dir = std::env::var_os("DISPBAKE_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    match Mesh::load(&dir.join("stanford-bunny.obj")) {
        Ok(high) => {
            let low = Mesh::load(&dir.join("bunny_low.obj")).unwrap();
            out.push(("bunny", Pair::new(&high.split_in_two(), &low).unwrap()));
        }
        Err(e) => eprintln!("bunny left out: {e}"),
    }
    out
}
