//! The whole-pipeline benches end to end on the shipped config (generated scenes replayed
//! through stereo, perception, planner and the simulated arms under a launcher):
//! - `regrasp bench pipeline`: measured plans with every stage's components stamped, and the
//!   bare loop beside them;
//! - `regrasp bench faults`: every process killed with SIGKILL comes back and publishes again,
//!   and plans come out again (how fast is the bench's figure, not asserted here).

use regrasp_tests::{regrasp_bin, shm_files};
use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

/// Each test runs a whole process set and checks /dev/shm afterwards: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// `regrasp <args> --json --sample <tmp> --config config/pipeline.toml --prefix <unique>` from
/// the project root; its JSON report.
fn run_json(args: &[&str], tag: &str) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(regrasp_bin())
        .current_dir(&root)
        .args(args)
        .arg("--json")
        .arg("--sample")
        .arg(dir.path().join("scenes.mcap"))
        .args(["--config", "config/pipeline.toml", "--prefix"])
        .arg(format!("t_{tag}_{}", std::process::id()))
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?} failed:\n{stderr}");
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}):\n{}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn the_pipeline_bench_measures_plans_through_the_whole_process_set() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let r = run_json(
        &["bench", "pipeline", "--frames", "4", "--warmup", "1"],
        "benchpipe",
    );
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

#[test]
fn every_process_killed_with_sigkill_comes_back_and_plans_resume() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let r = run_json(
        &["bench", "faults", "--settle-s", "2", "--timeout-s", "60"],
        "faults",
    );
    let rows = r["rows"].as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["process"].as_str().unwrap())
        .collect();
    for p in ["stereo", "perception", "planner", "arm"] {
        assert!(names.contains(&p), "{p} was not killed: {r}");
    }
    for row in rows {
        assert!(
            row["own_output_ms"].is_number(),
            "did not publish again: {row}"
        );
        assert!(row["plans_ms"].is_number(), "plans did not resume: {row}");
        assert_ne!(row["new_pid"], row["killed_pid"], "not restarted: {row}");
    }
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
