//! Contract of `spherojam bench --json`: one row per (N, backend) with a positive rate, and
//! the machine's state probed before and after the tables (positive, finite rates of the
//! division chain and of the lane multiply-adds); a bad value is a one-line error with exit
//! code 2 and no output file.

mod common;
use common::{bin, scratch};

#[test]
fn json_holds_the_rows_and_the_machine_probes() {
    let dir = scratch("bench-json");
    let out = dir.join("bench.json");
    let st = bin()
        .args(["bench", "--n", "64", "--backend", "serial", "--threads", "1"])
        .args(["--seconds", "0.05", "--fresh", "--cache"])
        .arg(&dir)
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(stdout.contains("machine before: divisions"), "{stdout}");
    assert!(stdout.contains("machine after:  divisions"), "{stdout}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["backend"], "serial");
    assert!(rows[0]["particle_steps_per_s"].as_f64().unwrap() > 0.0);
    for when in ["before", "after"] {
        for key in ["divisions_per_s", "lane_flops_per_s"] {
            let x = v["machine"][when][key].as_f64().unwrap_or(f64::NAN);
            assert!(x.is_finite() && x > 1e6, "machine.{when}.{key} = {x}");
        }
    }
}

#[test]
fn bad_seconds_is_a_one_line_error_and_writes_nothing() {
    let dir = scratch("bench-bad");
    let out = dir.join("bench.json");
    let st =
        bin().args(["bench", "--n", "64", "--seconds=0", "--json"]).arg(&out).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--seconds"), "{err}");
    assert!(!out.exists());
}
