//! The pairs both benches time: the built-in Sphere, and the bunny split in
//! two to the paper's 138902 triangles, from `tests/data` (or
//! `DISPBAKE_MESHES`).

use std::path::PathBuf;

use dispbake::{samples, Mesh, Pair};

/// `(name, pair)`, the Sphere first.
pub fn pairs() -> Vec<(&'static str, Pair)> {
    let (h, l) = samples::sphere_pair();
    let mut out = vec![("sphere", Pair::new(&h, &l).unwrap())];
    let dir = std::env::var_os("DISPBAKE_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    let high = Mesh::load(&dir.join("stanford-bunny.obj")).unwrap();
    let low = Mesh::load(&dir.join("bunny_low.obj")).unwrap();
    out.push(("bunny", Pair::new(&high.split_in_two(), &low).unwrap()));
    out
}
