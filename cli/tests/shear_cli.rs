//! Contract of `spherojam shear`: a CSV time series with a header of names and units and one
//! row per sample; the same seed gives the same bytes; bad values are a one-line error with
//! exit code 2 that writes nothing and never overwrites an existing file.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spherojam"))
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("spherojam-shear-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const SMALL: [&str; 10] = [
    "--n",
    "64",
    "--phi",
    "0.6",
    "--shear-rate",
    "1e-2",
    "--strain",
    "0.05",
    "--sample-every",
    "20",
];

#[test]
fn writes_a_reproducible_csv_with_units() {
    let dir = scratch("csv");
    let out = dir.join("ts.csv");
    let st = bin().arg("shear").args(SMALL).arg("-o").arg(&out).status().unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("time [t0],strain [1],shear_rate [1/t0],p [k_e/d^3],sigma [k_e/d^3]"),
        "{header}"
    );
    let rows: Vec<&str> = lines.collect();
    // 0.05 / (1e-2 * 0.05) = 100 steps, a sample every 20 steps plus the final state.
    assert_eq!(rows.len(), 6, "{text}");
    let cols = header.split(',').count();
    for r in &rows {
        let vals: Vec<f64> = r.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(vals.len(), cols);
        assert!(vals[3] > 0.0, "pressure must be positive under compression: {r}");
    }
    let last: Vec<f64> = rows[5].split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[1] - 0.05).abs() < 1e-12, "final strain {}", last[1]);
    let again = bin().arg("shear").args(SMALL).output().unwrap();
    assert_eq!(String::from_utf8(again.stdout).unwrap(), text, "same seed, same bytes");
}

fn expect_error(args: &[&str], needle: &str) {
    let o = bin().arg("shear").args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(o.stdout.is_empty(), "{args:?} wrote output");
}

#[test]
fn bad_values_exit_2_and_write_nothing() {
    expect_error(&["--phi", "1.5"], "phi must be in (0, 1)");
    expect_error(&["--alpha", "0"], "alpha must be in [0.1, 10]");
    expect_error(&["--n", "1"], "n must be >= 2");
    expect_error(&["--n", "4", "--alpha", "3"], "too small");
    expect_error(&["--dt=-1"], "dt must be > 0");
    expect_error(&["--kd=-0.5"], "k_d must be >= 0");
    expect_error(
        &["--dissipation", "cd", "--dynamics", "overdamped"],
        "overdamped dynamics needs reservoir",
    );
    expect_error(&["--strain=-1"], "--strain must be >= 0");
    expect_error(&["--shear-rate", "nan"], "--shear-rate must be >= 0");
    expect_error(&["--sample-every", "0"], "--sample-every must be >= 1");
}

#[test]
fn never_overwrites_without_force() {
    let dir = scratch("keep");
    let out = dir.join("ts.csv");
    std::fs::write(&out, "precious").unwrap();
    let o = bin().arg("shear").args(SMALL).arg("-o").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "precious");
    let st = bin().arg("shear").args(SMALL).arg("-o").arg(&out).arg("--force").status().unwrap();
    assert!(st.success());
    assert!(std::fs::read_to_string(&out).unwrap().starts_with("time [t0]"));
}
