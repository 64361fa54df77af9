//! Helpers of the CLI suites (`run_*.rs`, `bench_cli.rs`): the binary, scratch directories, the
//! readers of a run's files and the small runs they share.
#![allow(dead_code)]

use spherojam_io::xyz;
use std::path::Path;
use std::path::PathBuf;
use std::process::Command;
use std::process::Stdio;

pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spherojam"));
    c.stdin(Stdio::null());
    c
}

pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spherojam-run-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The frames of a run's `snapshots.xyz`.
pub fn frames(dir: &Path) -> Vec<xyz::Frame> {
    xyz::parse(&String::from_utf8(read(&dir.join("snapshots.xyz"))).unwrap()).unwrap()
}

/// The last frame of a run's `snapshots.xyz` (its final state).
pub fn last_frame(dir: &Path) -> xyz::Frame {
    frames(dir).pop().unwrap()
}

/// Starts a run of zero steps (its final frame is its start) from `init` in `out`.
pub fn start_from(init: &Path, out: &Path, extra: &[&str]) {
    let st = bin()
        .args(["shear", "--steps", "0", "--shear-rate", "1e-2", "--quiet"])
        .args(extra)
        .arg("--init")
        .arg(init)
        .arg("--out")
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success(), "a start from {}", init.display());
}

/// Runs `cmd`, which must be refused: exit code 2 and one line naming `needle`.
pub fn refused(cmd: &mut Command, needle: &str) {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
    assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

/// `run.toml` without the lines that say when, and with which backend (`auto` times them),
/// the run started: both legitimately differ between two executions of the same run.
pub fn without_start_time(p: &Path) -> String {
    String::from_utf8(read(p))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("# started") && !l.starts_with("# backend"))
        .collect::<Vec<_>>()
        .join("\n")
}

pub const SMALL: [&str; 11] = [
    "--n",
    "64",
    "--phi",
    "0.6",
    "--shear-rate",
    "1e-2",
    "--strain",
    "0.25",
    "--sample-every",
    "10",
    "--quiet",
];

/// The `Strain` key of a frame.
pub fn keys_strain(f: &xyz::Frame) -> f64 {
    f.keys.iter().find(|(k, _)| k == "Strain").unwrap().1.parse().unwrap()
}
