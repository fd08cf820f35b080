//! The hard cases, for other bakers (`dispbake cases`): the degenerate and
//! adversarial layouts the project fuzzes with, as OBJ pairs with their
//! reference maps and a manifest, so that a user can bake them with their
//! own baker and judge each result with `dispbake verify --cases`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::bake::{BakeParams, Baker};
use crate::cull::TreeKind;
use crate::error::Result;
use crate::input::{Mesh, Pair};
use crate::output::{encode_exr, encode_png16, json_bytes, png16_value, OutputSet};
use crate::samples::{self, Rng};

/// One case: what it stresses, its size and `D`, and its meshes.
#[derive(Clone, Debug)]
pub struct Case {
    /// Its name, also its folder's.
    pub name: String,
    /// What it stresses, in words.
    pub what: String,
    /// The high mesh.
    pub high: Mesh,
    /// The low mesh, with UVs.
    pub low: Mesh,
    /// Map side in texels.
    pub size: u32,
    /// `D`.
    pub max_dist: f64,
}

/// A case as `cases.json` lists it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CaseEntry {
    /// Its name and folder.
    pub name: String,
    /// What it stresses.
    pub what: String,
    /// Map side in texels.
    pub size: u32,
    /// `D`.
    pub max_dist: f64,
}

const KINDS: [&str; 5] = [
    "overlapping, sliver, zero-area, out-of-range and far UVs over a soup of triangles on and near the low edges, some with corners up to 1e9 units away (where a baker in 32-bit floats cannot be within 1e-3 D; the verdict says so)",
    "the same layouts over a jittered heightfield (a surface)",
    "a UV island mirrored in u beside its original, over a heightfield",
    "two layers of surface under the layout, both within D (the nearer must win)",
    "low vertices on texel centres: edges through centres, the top-left rule decides",
];

fn kind_case(kind: usize, rng: &mut Rng) -> (Mesh, Mesh, u32, f64) {
    match kind {
        0 => {
            let (h, l) = samples::adversarial_pair(rng.next_u64(), 200);
            (h, l, 64, 0.3)
        }
        1 => {
            let (h, l) = samples::heightfield_pair(rng.next_u64(), 12);
            (h, l, 96, 0.2)
        }
        2 => {
            // The left half of the square keeps u = x; the right half is
            // mirrored (u = 1.5 - x), an island wound the other way.
            let high = samples::heightfield(rng, 10, 0.0);
            let low = Mesh {
                source: "mirrored low".into(),
                positions: vec![
                    [0.0, 0.0, 0.0],
                    [0.5, 0.0, 0.0],
                    [0.5, 1.0, 0.0],
                    [0.0, 1.0, 0.0],
                    [1.0, 0.0, 0.0],
                    [1.0, 1.0, 0.0],
                    [0.5, 0.0, 0.0],
                    [0.5, 1.0, 0.0],
                ],
                uvs: Some(vec![
                    [0.0, 0.0],
                    [0.5, 0.0],
                    [0.5, 1.0],
                    [0.0, 1.0],
                    [0.5, 0.0],
                    [0.5, 1.0],
                    [1.0, 0.0],
                    [1.0, 1.0],
                ]),
                triangles: vec![[0, 1, 2], [0, 2, 3], [6, 4, 5], [6, 5, 7]],
                uvs_missing: None,
            };
            (high, low, 64, 0.2)
        }
        3 => {
            let mut layers = samples::heightfield(rng, 8, -0.03);
            let upper = samples::heightfield(rng, 8, 0.04);
            let base = layers.positions.len() as u32;
            layers.positions.extend(&upper.positions);
            layers
                .triangles
                .extend(upper.triangles.iter().map(|t| t.map(|i| i + base)));
            let (_, low) = samples::heightfield_pair(rng.next_u64(), 2);
            (layers, low, 64, 0.3)
        }
        _ => {
            let size = 32;
            let n = 4;
            let mut low = Mesh {
                source: "texel-centre low".into(),
                uvs: Some(Vec::new()),
                ..Mesh::default()
            };
            for j in 0..=n {
                for i in 0..=n {
                    let c = |k: u32| ((k * (size - 1) / n) as f32 + 0.5) / size as f32;
                    low.positions.push([c(i), c(j), 0.0]);
                    low.uvs.as_mut().expect("set above").push([c(i), c(j)]);
                }
            }
            let at = |i: u32, j: u32| j * (n + 1) + i;
            for j in 0..n {
                for i in 0..n {
                    low.triangles.extend([
                        [at(i, j), at(i + 1, j), at(i + 1, j + 1)],
                        [at(i, j), at(i + 1, j + 1), at(i, j + 1)],
                    ]);
                }
            }
            (samples::heightfield(rng, 6, 0.0), low, size, 0.2)
        }
    }
}

/// `count` cases from `seed`, cycling through the kinds; a case whose
/// layout owns no texel is drawn again.
#[must_use]
pub fn cases(count: usize, seed: u64) -> Vec<Case> {
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    while out.len() < count {
        let kind = out.len() % KINDS.len();
        let (high, low, size, max_dist) = kind_case(kind, &mut rng);
        let Ok(pair) = Pair::new(&high, &low) else {
            continue;
        };
        let setup = crate::setup::LowSetup::new(&pair.low, size, size);
        if setup.owned_texels() == 0 {
            continue;
        }
        out.push(Case {
            name: format!("case-{:03}", out.len()),
            what: KINDS[kind].into(),
            high,
            low,
            size,
            max_dist,
        });
    }
    out
}

/// Writes each case into `dir/<name>/` (`high.obj`, `low.obj`, the
/// reference `reference.exr` and `reference.png`) and `dir/cases.json`.
///
/// # Errors
/// When a file cannot be written.
pub fn write_cases(dir: &Path, cases: &[Case]) -> Result<()> {
    let mut entries = Vec::new();
    for c in cases {
        let folder = dir.join(&c.name);
        crate::output::prepare_folder(&folder)?;
        let baker = Baker::new(Pair::new(&c.high, &c.low)?, TreeKind::Octree);
        let map = baker
            .bake(&BakeParams::new(c.size, c.size, c.max_dist))?
            .map;
        let values = map.displacement_f32();
        let png: Vec<u16> = values.iter().map(|&d| png16_value(d, c.max_dist)).collect();
        let mut set = OutputSet::new();
        set.add("high.obj", crate::quality::to_obj(&c.high));
        set.add("low.obj", crate::quality::to_obj(&c.low));
        set.encode(
            &folder,
            "reference.exr",
            encode_exr(c.size, c.size, &values),
        )?;
        set.encode(&folder, "reference.png", encode_png16(c.size, c.size, &png))?;
        set.write(&folder)?;
        entries.push(CaseEntry {
            name: c.name.clone(),
            what: c.what.clone(),
            size: c.size,
            max_dist: c.max_dist,
        });
    }
    let mut set = OutputSet::new();
    set.add("cases.json", json_bytes(&dir.join("cases.json"), &entries)?);
    set.write(dir)
}

/// The manifest of a folder written by [`write_cases`].
///
/// # Errors
/// When it cannot be read or parsed.
pub fn read_cases(dir: &Path) -> Result<Vec<CaseEntry>> {
    let path = dir.join("cases.json");
    let text = std::fs::read(&path).map_err(|source| crate::Error::Io {
        path: path.clone(),
        source,
    })?;
    let entries: Vec<CaseEntry> = serde_json::from_slice(&text)
        .map_err(|e| crate::Error::invalid(&path, format!("not a cases manifest: {e}")))?;
    let mut seen = std::collections::HashSet::new();
    for (k, e) in entries.iter().enumerate() {
        // A name is a folder beside the manifest and under `verify`'s
        // output: one plain component, once.
        let plain = !e.name.is_empty()
            && e.name != "."
            && e.name != ".."
            && !e.name.contains(['/', '\\', '\0']);
        if !plain {
            return Err(crate::Error::invalid(
                &path,
                format!("case {k}'s name {:?} is not a plain folder name", e.name),
            ));
        }
        if !seen.insert(e.name.as_str()) {
            return Err(crate::Error::invalid(
                &path,
                format!("case {k}'s name {:?} is another case's too", e.name),
            ));
        }
    }
    Ok(entries)
}

/// Judges another baker's map of every case in `cases_dir` (its manifest
/// names them): `maps_dir/<name>.exr`, `<name>.png`, `<name>.tif`,
/// `<name>.tiff`, or `<name>/displacement.exr`, each with its case's `D`
/// and the rest of `opts`. A case whose map is missing or unreadable gets
/// its error.
///
/// # Errors
/// When the manifest cannot be read.
pub fn verify_cases(
    cases_dir: &Path,
    maps_dir: &Path,
    opts: &crate::VerifyOptions,
    channel: Option<&str>,
    mask: Option<&str>,
) -> Result<Vec<(CaseEntry, Result<crate::Verdict>)>> {
    let entries = read_cases(cases_dir)?;
    Ok(entries
        .into_iter()
        .map(|e| {
            let verdict = (|| {
                let folder = cases_dir.join(&e.name);
                let pair = Pair::load(&folder.join("high.obj"), &folder.join("low.obj"))?;
                let candidates = [
                    maps_dir.join(format!("{}.exr", e.name)),
                    maps_dir.join(format!("{}.png", e.name)),
                    maps_dir.join(format!("{}.tif", e.name)),
                    maps_dir.join(format!("{}.tiff", e.name)),
                    maps_dir.join(&e.name).join("displacement.exr"),
                ];
                let path = candidates
                    .iter()
                    .find(|p| p.exists())
                    .unwrap_or(&candidates[0]);
                let file = crate::MapFile::read(path, channel, mask)?;
                let mut o = opts.clone();
                o.max_dist = e.max_dist;
                Baker::new(pair, TreeKind::Octree).verify(&file, &o)
            })();
            (e, verdict)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Names that would reach outside the cases' folder (or verify's), or
    /// name one folder twice, are refused with the case they are in.
    #[test]
    fn manifests_name_each_case_by_a_plain_folder_once() {
        let dir = std::env::temp_dir().join(format!("dispbake-cases-names-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let manifest = |names: &[&str]| {
            let entries: Vec<CaseEntry> = names
                .iter()
                .map(|n| CaseEntry {
                    name: (*n).into(),
                    what: "w".into(),
                    size: 8,
                    max_dist: 0.1,
                })
                .collect();
            std::fs::write(
                dir.join("cases.json"),
                serde_json::to_vec(&entries).unwrap(),
            )
            .unwrap();
            read_cases(&dir)
        };
        assert_eq!(manifest(&["case-000", "case-001"]).unwrap().len(), 2);
        for bad in ["../up", "a/b", "a\\b", "..", ".", ""] {
            let e = manifest(&["case-000", bad]).unwrap_err().to_string();
            assert!(
                e.contains("case 1's name") && e.contains("not a plain folder name"),
                "{e}"
            );
        }
        let e = manifest(&["same", "same"]).unwrap_err().to_string();
        assert!(e.contains("another case's too"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
