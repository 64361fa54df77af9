//! Contract of `spherojam contact`: it writes one `computed` object per case in the checker's
//! format, and a malformed file or value is a one-line error naming the case and the field,
//! with exit code 2, no panic and no output file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spherojam"))
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("spherojam-contact-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const GOOD: &str = r#"{"suite": "mine", "cases": [{"id": "c1", "k_e": 1.0,
  "A": {"R": 0.5, "alpha": 1.0, "r": [0, 0, 0], "q": [1, 0, 0, 0]},
  "B": {"a": 0.5, "b": 0.5, "r": [0.9, 0, 0], "q": [1, 0, 0, 0]}}]}"#;

#[test]
fn writes_the_checker_format() {
    let dir = scratch("good");
    let cases = dir.join("cases.json");
    std::fs::write(&cases, GOOD).unwrap();
    let out = dir.join("out.json");
    let st = bin().arg("contact").arg(&cases).arg("-o").arg(&out).status().unwrap();
    assert!(st.success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["suite"], "mine");
    let c = &v["cases"][0];
    assert_eq!(c["id"], "c1");
    let mu = c["computed"]["mu"].as_f64().unwrap();
    assert!((mu - 0.9).abs() < 1e-15, "two unit-diameter spheres 0.9 apart: mu = {mu}");
    let fa = c["computed"]["f_A"][0].as_f64().unwrap();
    assert!((fa + 0.1).abs() < 1e-15, "f_A = -k_e/d (1 - r/d) = -0.1, got {fa}");
}

fn expect_error(name: &str, content: &str, needle: &str) {
    let dir = scratch(name);
    let cases = dir.join("cases.json");
    std::fs::write(&cases, content).unwrap();
    let out = dir.join("out.json");
    let o = bin().arg("contact").arg(&cases).arg("-o").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: exit code; stderr: {err}");
    assert!(err.contains(needle), "{name}: stderr {err:?} lacks {needle:?}");
    assert_eq!(err.trim_end().lines().count(), 1, "{name}: not one line: {err}");
    assert!(!err.contains("panicked"), "{name}: panic");
    assert!(!Path::new(&out).exists(), "{name}: output written despite the error");
}

#[test]
fn bad_input_is_a_one_line_error_with_exit_code_2() {
    expect_error("json", "{not json", "not valid JSON");
    expect_error("nocases", "{}", "missing array `cases`");
    expect_error("k_e", &GOOD.replace("\"k_e\": 1.0", "\"k_e\": \"x\""), "case c1: field `k_e`");
    expect_error(
        "k_e_neg",
        &GOOD.replace("\"k_e\": 1.0", "\"k_e\": -1"),
        "case c1: field `k_e` must be > 0",
    );
    expect_error("r", &GOOD.replace("[0.9, 0, 0]", "[0.9, 0]"), "case c1, body B: field `r`");
    expect_error(
        "q",
        &GOOD.replace("\"q\": [1, 0, 0, 0]}}", "\"q\": [2, 0, 0, 0]}}"),
        "case c1, body B: field `q`",
    );
    expect_error(
        "alpha",
        &GOOD.replace("\"alpha\": 1.0", "\"alpha\": 0"),
        "case c1, body A: alpha must be > 0",
    );
    expect_error("missing_b", &GOOD.replace("\"B\"", "\"C\""), "case c1: missing field `B`");
    expect_error(
        "same_centre",
        &GOOD.replace("[0.9, 0, 0]", "[0, 0, 0]"),
        "centres of A and B coincide",
    );
    expect_error(
        "overflow",
        &GOOD.replace("\"R\": 0.5", "\"R\": 1e300").replace("[0.9, 0, 0]", "[1e300, 0, 0]"),
        "case c1: the contact overflows f64",
    );
    let dir = scratch("missing");
    let o = bin().arg("contact").arg(dir.join("nope.json")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read"));
}
