//! Contracts of resuming and extending `spherojam shear` / `spherojam relax` runs:
//! * a run killed with SIGKILL at random moments, several times, and resumed each time gives
//!   `timeseries.csv`, `snapshots.xyz`, `trajectory.gsd`, `summary.json` and the final checkpoint identical byte
//!   for byte to those of the same run uninterrupted (and `run.toml` identical but for its
//!   start time);
//! * `--resume DIR --strain X` extends a finished shear run to X with `timeseries.csv`,
//!   `snapshots.xyz`, `trajectory.gsd` and `summary.json` identical byte for byte to a run that went to X
//!   directly (also when the first run ended off the sampling schedule), and refuses a smaller
//!   strain or a relax run.

mod common;

use common::{bin, read, refused, scratch, without_start_time};
use spherojam_io::checkpoint;
use std::path::Path;
use std::time::Duration;

/// About 18000 steps of 128 particles (1-2 s): long enough to be killed several times.
const KILLABLE: [&str; 18] = [
    "--n",
    "128",
    "--phi",
    "0.62",
    "--shear-rate",
    "5e-3",
    "--strain",
    "4.5",
    "--sample-every",
    "7",
    "--snapshot-every",
    "900",
    "--checkpoint-every",
    "0.07",
    "--quiet",
    "--transient=0.2",
    "--gsd",
    "--per-particle",
];

#[test]
fn killed_and_resumed_runs_are_byte_identical() {
    let root = scratch("kill");
    let reference = root.join("reference");
    let st = bin().arg("shear").args(KILLABLE).arg("--out").arg(&reference).status().unwrap();
    assert!(st.success());
    let victim = root.join("victim");
    // Deterministic "random" kill delays.
    let mut s = 0x2545F4914F6CDD1Du64;
    let mut kills = 0;
    let mut finished = false;
    for attempt in 0..40 {
        let mut cmd = bin();
        if attempt == 0 {
            cmd.arg("shear").args(KILLABLE).arg("--out").arg(&victim);
        } else {
            cmd.arg("shear").arg("--resume").arg(&victim).arg("--quiet");
        }
        let mut child = cmd.spawn().unwrap();
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        // Growing with the attempt, so that a loaded machine (where a short run may not reach
        // its next checkpoint between kills) still finishes within the attempts.
        let delay = Duration::from_millis(30 + s % 250 + 20 * attempt);
        std::thread::sleep(delay);
        match child.try_wait().unwrap() {
            Some(status) => {
                assert!(status.success(), "attempt {attempt} failed: {status:?}");
                finished = true;
                break;
            }
            None => {
                child.kill().unwrap(); // SIGKILL on Unix
                child.wait().unwrap();
                kills += 1;
            }
        }
    }
    assert!(finished, "the run never finished");
    println!("{kills} kills before the run finished");
    assert!(kills >= 3, "only {kills} kills landed: the run is too short for this test");
    for f in ["timeseries.csv", "snapshots.xyz", "summary.json", "trajectory.gsd", "contacts.csv"] {
        let (a, b) = (read(&reference.join(f)), read(&victim.join(f)));
        assert!(a == b, "{f} differs after {kills} kills ({} vs {} bytes)", a.len(), b.len());
    }
    // The final checkpoints hold the same state bit for bit (their configurations differ only
    // in the output directory).
    let (ca, mut cb) = (checkpoint::load(&reference).unwrap(), checkpoint::load(&victim).unwrap());
    assert!(ca.finished && cb.finished);
    cb.config_toml = ca.config_toml.clone();
    assert!(
        checkpoint::encode(&ca) == checkpoint::encode(&cb),
        "final states differ after {kills} kills"
    );
    assert_eq!(ca.snap.state.hash(), cb.snap.state.hash());
    assert_eq!((ca.timeseries_len, ca.snapshots_len), (cb.timeseries_len, cb.snapshots_len));
    assert_eq!(
        without_start_time(&reference.join("run.toml"))
            .replace(&reference.display().to_string(), "X"),
        without_start_time(&victim.join("run.toml")).replace(&victim.display().to_string(), "X")
    );
    // Resuming a finished run does nothing and changes nothing.
    let before = read(&victim.join("timeseries.csv"));
    let st = bin().arg("shear").arg("--resume").arg(&victim).arg("--quiet").status().unwrap();
    assert!(st.success());
    assert_eq!(before, read(&victim.join("timeseries.csv")));
}

#[test]
fn extended_run_equals_the_direct_run_byte_for_byte() {
    let root = scratch("extend");
    let args = |strain: &'static str| {
        vec![
            "--n",
            "64",
            "--phi",
            "0.6",
            "--shear-rate",
            "1e-2",
            "--strain",
            strain,
            // 500 steps to 0.25: not a multiple of 30 (a closing row off the schedule).
            "--sample-every",
            "30",
            "--snapshot-every",
            "200",
            "--gsd",
            "--per-particle",
            "--quiet",
        ]
    };
    let (direct, ext) = (root.join("direct"), root.join("ext"));
    let run = |a: Vec<&str>, out: &Path| {
        assert!(bin().arg("shear").args(a).arg("--out").arg(out).status().unwrap().success())
    };
    run(args("0.5"), &direct);
    run(args("0.25"), &ext);
    let o =
        bin().args(["shear", "--quiet", "--strain", "0.5", "--resume"]).arg(&ext).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["timeseries.csv", "snapshots.xyz", "summary.json", "trajectory.gsd", "contacts.csv"] {
        assert!(read(&direct.join(f)) == read(&ext.join(f)), "{f} differs from the direct run");
    }
    let toml = |p: &Path| {
        without_start_time(p)
            .lines()
            .filter(|l| !l.starts_with("out ="))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(toml(&direct.join("run.toml")), toml(&ext.join("run.toml")));
    // A strain that does not extend, and a relax run.
    let o =
        bin().args(["shear", "--quiet", "--strain", "0.4", "--resume"]).arg(&ext).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not extend"));
    assert!(
        read(&direct.join("summary.json")) == read(&ext.join("summary.json")),
        "a refusal changed the run"
    );
    let relax = root.join("relax");
    assert!(
        bin()
            .args([
                "relax",
                "--n",
                "64",
                "--phi",
                "0.6",
                "--shear-rate",
                "1e-2",
                "--strain",
                "0.05",
                "--relax-time-max",
                "5",
                "--quiet",
                "--out"
            ])
            .arg(&relax)
            .status()
            .unwrap()
            .success()
    );
    refused(
        bin().args(["relax", "--quiet", "--strain", "0.5", "--resume"]).arg(&relax),
        "only shear runs are extended",
    );
}
