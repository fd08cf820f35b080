//! The command line on the GPU backends (the binary acquires its own
//! device; these run only where the shared one was found).

use std::sync::Arc;

use dispbake::Gpu;

use crate::common::*;

pub fn compare_writes_figures_and_pictures_and_passes_within_bounds(_: &Arc<Gpu>) {
    let (code, stdout, stderr, out) =
        compare_squares("cli-compare", 64, "cpu,cpu-notree,gpu,gpu-exact");
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert_eq!(stdout.matches("within bounds").count(), 6, "{stdout}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(r["within_bounds"], true);
    assert_eq!(r["pairs"].as_array().unwrap().len(), 6);
    let first = &r["pairs"][0]["comparison"];
    for k in [
        "owner_agree",
        "winner_agree",
        "hit_agree",
        "max_diff",
        "p999_diff",
        "within_bounds",
    ] {
        assert!(!first[k].is_null(), "{k}");
    }
    assert!(out.join("diff-cpu-gpu-exact.png").exists());
    let gpu = r["backends"][2]["gpu"].clone();
    for k in ["upload_ms", "culling_ms", "gpu_ms", "readback_ms"] {
        assert!(gpu["timings_ms"][k].is_number(), "{k}: {gpu}");
    }
}

pub fn bake_on_the_gpu_reports_its_stages(_: &Arc<Gpu>) {
    let dir = temp_dir("cli-gpu");
    let (code, _, stderr) = run(&[
        "bake",
        "--size",
        "64",
        "--backend",
        "gpu-exact",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["backend"], "gpu-exact");
    assert!(r["gpu"]["adapter"].is_string());
    assert!(r["gpu"]["timings_ms"]["gpu_ms"].as_f64().unwrap() >= 0.0);
}
