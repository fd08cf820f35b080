//! Outputs (SPEC 8): padding, the PNG encoding, files written whole.

mod common;

use common::*;
use dispbake::{png16_value, write_atomic};
use dispbake::{samples, BakeParams, Baker, Pair, TreeKind, NONE};

#[test]
fn padding_fills_empty_texels_and_never_changes_owned_ones() {
    let (high, low) = samples::random_pair(11, 3, 400);
    // Shrink the low UVs so that the map has an empty border to pad.
    let mut low = low;
    for t in low.uvs.as_mut().unwrap() {
        *t = [0.25 + 0.5 * t[0], 0.25 + 0.5 * t[1]];
    }
    let baker = Baker::new(Pair::new(&high, &low).unwrap(), TreeKind::Octree);
    let b = baker.bake(&BakeParams::new(64, 64, 0.3)).unwrap();
    assert!(b.counts.hit > 0 && b.counts.owned < 64 * 64);
    let plain = b.map.displacement_f32();
    for passes in [0, 1, 4, 16] {
        let padded = b.map.padded(passes);
        let mut filled = 0;
        for t in 0..plain.len() {
            if b.map.owner[t] != NONE {
                assert_eq!(
                    padded[t].to_bits(),
                    plain[t].to_bits(),
                    "owned texel {t} changed"
                );
            } else if padded[t] != 0.0 {
                filled += 1;
            }
        }
        if passes == 0 {
            assert_eq!(padded, plain);
        } else {
            assert!(filled > 0, "{passes} passes filled nothing");
        }
        // A pass reaches one ring further: texels farther than `passes`
        // from any hit stay empty.
        let (x, y) = (0, 0);
        if passes < 16 {
            assert_eq!(
                padded[y * 64 + x],
                0.0,
                "corner filled after {passes} passes"
            );
        }
    }
}

#[test]
fn png_values_span_minus_d_to_d() {
    assert_eq!(png16_value(-2.0, 2.0), 0);
    assert_eq!(png16_value(2.0, 2.0), 65535);
    assert_eq!(png16_value(0.0, 2.0), 32768);
    assert_eq!(png16_value(5.0, 2.0), 65535, "clamped");
    assert_eq!(png16_value(1.0, 2.0), (0.75f64 * 65535.0).round() as u16);
}

#[test]
fn atomic_writes_replace_whole_files_and_leave_no_temporary() {
    let dir = temp_dir("atomic");
    let path = dir.join("a.bin");
    write_atomic(&path, b"first").unwrap();
    write_atomic(&path, b"second").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"second");
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    let e = write_atomic(&dir.join("missing/a.bin"), b"x")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cannot write") && e.contains("missing/a.bin"),
        "{e}"
    );
}

#[test]
fn encoders_round_trip() {
    let data: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 2.0).collect();
    let bytes = dispbake::encode_exr(4, 3, &data).unwrap();
    let img = exr::prelude::read_first_flat_layer_from_file({
        let dir = temp_dir("exr");
        let p = dir.join("d.exr");
        std::fs::write(&p, &bytes).unwrap();
        p
    })
    .unwrap();
    assert_eq!(img.layer_data.size.0, 4);
    let back: Vec<f32> = img.layer_data.channel_data.list[0]
        .sample_data
        .values_as_f32()
        .collect();
    assert_eq!(back, data);
    let png = dispbake::encode_png16(4, 3, &[7u16; 12]).unwrap();
    let back = image::load_from_memory(&png).unwrap().into_luma16();
    assert!(back.pixels().all(|p| p.0[0] == 7));
}
