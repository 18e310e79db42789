//! `regrasp bench pipeline` end to end on the shipped config: generated scenes replayed
//! through stereo, perception and planner under a launcher; the report must hold measured
//! plans with every stage's components stamped, and the bare loop beside them.

use regrasp_tests::{regrasp_bin, shm_files};
use std::path::Path;
use std::process::Command;

#[test]
fn the_pipeline_bench_measures_plans_through_the_whole_process_set() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let shm_before = shm_files();
    let out = Command::new(regrasp_bin())
        .current_dir(&root)
        .args([
            "bench", "pipeline", "--frames", "4", "--warmup", "1", "--json",
        ])
        .arg("--sample")
        .arg(dir.path().join("scenes.mcap"))
        .args(["--config", "config/pipeline.toml", "--prefix"])
        .arg(format!("t_benchpipe_{}", std::process::id()))
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench pipeline failed:\n{stderr}");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}):\n{}", String::from_utf8_lossy(&out.stdout)));
    let measured = &r["frame_in_to_plan_out"];
    assert!(measured["count"].as_u64().unwrap() >= 1, "{r}");
    assert!(measured["p50_ms"].as_f64().unwrap() > 0.0, "{r}");
    let counted: u64 = r["statuses"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(counted, measured["count"].as_u64().unwrap(), "{r}");
    // each stage stamped its components on the way to the plan
    for c in ["acquisition", "denoising", "classification", "optimization"] {
        let row = r["components"]
            .as_array()
            .unwrap()
            .iter()
            .find(|row| row["name"] == c)
            .unwrap_or_else(|| panic!("no {c} row: {r}"));
        assert!(row["time"]["count"].as_u64().unwrap() >= 1, "{c}: {r}");
        assert!(row["paper_ms"].as_f64().unwrap() > 0.0, "{c}: {r}");
    }
    assert!(
        r["bare_loop_lateness"]["count"].as_u64().unwrap() > 0,
        "{r}"
    );
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
