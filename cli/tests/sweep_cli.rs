//! Contracts of `spherojam sweep` and `spherojam collect`:
//! * a sweep of tiny runs, run twice, does nothing the second time (same manifest, same files);
//! * a sweep killed mid-way and rerun completes with the same table as an uninterrupted one;
//! * the emitted SLURM script runs each point when `SLURM_ARRAY_TASK_ID` is set by hand, and
//!   gives the same table; on a real cluster (`tests/slurm/start-cluster.sh`), submitted with
//!   `sbatch` from a path with a space, `'`, `$` and `%`, it runs every point, writes its logs
//!   where it says, and gives the same table;
//! * concurrent sweeps and SLURM tasks on one spec run distinct points, none fails, a killed
//!   one's claim is taken over, and the table is that of a single sweep;
//! * a sweep with `[run] init` runs a shear-rate ladder from one state (n and phi from it;
//!   a grid over them refused);
//! * bad specs are one-line errors with exit code 2 that write nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spherojam"));
    c.stdin(Stdio::null());
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("spherojam-sweep-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const SPEC: &str = r#"
protocol = "shear"
dir = "s.sweep"
[grid]
phi = [0.58, 0.62]
shear_rate = { log_start = 2e-3, log_stop = 8e-3, num = 3 }
n = [64]
[run]
steps = 400
transient = 0.0
sample_every = 5
checkpoint_every = "0.1"
"#;

fn write_spec(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("s.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The collected table with run directories reduced to their names.
fn table(sweep: &Path) -> String {
    let o = bin().arg("collect").arg(sweep).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let prefix = format!("{}/", sweep.display());
    String::from_utf8(o.stdout).unwrap().replace(&prefix, "")
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn second_run_does_nothing_and_slurm_tasks_match() {
    // A path the script must quote for the shell.
    let root = scratch("twice").join("it's $HOME `x` 100%");
    std::fs::create_dir_all(&root).unwrap();
    let spec = write_spec(&root, SPEC);
    assert!(
        bin().arg("sweep").arg(&spec).args(["--jobs", "2", "--quiet"]).status().unwrap().success()
    );
    let sweep = root.join("s.sweep");
    let manifest = std::fs::read_to_string(sweep.join("manifest.csv")).unwrap();
    assert_eq!(manifest.lines().count(), 7, "{manifest}");
    assert!(manifest.lines().skip(1).all(|l| l.contains(",done,")), "{manifest}");
    assert!(manifest.contains("0.004,"), "interior log point rounded: {manifest}");
    let before = snapshot(&sweep);
    let o = bin().arg("sweep").arg(&spec).output().unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("6 done, 0 to run"));
    assert!(before == snapshot(&sweep), "a second run changed files");
    let local = table(&sweep);
    assert_eq!(local.lines().count(), 7);

    // The SLURM script, each task by hand.
    let o = bin().arg("sweep").arg(&spec).arg("--emit-slurm").output().unwrap();
    let script = String::from_utf8(o.stdout).unwrap();
    assert!(script.contains("#SBATCH --array=0-5"), "{script}");
    assert!(script.contains("--threads \"${SLURM_CPUS_PER_TASK:-1}\""), "{script}");
    assert!(root.join("s.sweep/slurm-logs").is_dir(), "log directory not created");
    std::fs::remove_dir_all(&sweep).unwrap();
    let sh = root.join("job.sh");
    std::fs::write(&sh, &script).unwrap();
    for k in 0..6 {
        let st = Command::new("bash")
            .arg(&sh)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .status()
            .unwrap();
        assert!(st.success(), "task {k}");
        assert!(!sweep.join("manifest.csv").exists(), "tasks must not write the shared manifest");
    }
    assert_eq!(table(&sweep), local, "SLURM tasks give the same table");
    let st = Command::new("bash")
        .arg(&sh)
        .env("SLURM_ARRAY_TASK_ID", "6")
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert_eq!(st.code(), Some(2), "task out of range");
}

#[test]
fn killed_sweep_reruns_to_the_same_table() {
    let root = scratch("kill");
    let long = SPEC.replace("steps = 400", "steps = 3000");
    let spec = write_spec(&root, &long);
    let reference_root = scratch("kill-ref");
    let ref_spec = write_spec(&reference_root, &long);
    let start = Instant::now();
    assert!(bin().arg("sweep").arg(&ref_spec).arg("--quiet").status().unwrap().success());
    let whole = start.elapsed();
    let reference = table(&reference_root.join("s.sweep"));
    let mut kills = 0;
    // Kill times as fractions of the uninterrupted sweep's wall time (any machine's speed).
    for fraction in [0.05, 0.15, 0.1, 0.25, 0.12, 0.3] {
        let mut child =
            bin().arg("sweep").arg(&spec).args(["--jobs", "2", "--quiet"]).spawn().unwrap();
        std::thread::sleep(whole.mul_f64(fraction));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            child.wait().unwrap();
            kills += 1;
        } else {
            break;
        }
    }
    assert!(kills >= 2, "only {kills} kills landed");
    assert!(bin().arg("sweep").arg(&spec).arg("--quiet").status().unwrap().success());
    assert_eq!(table(&root.join("s.sweep")), reference);
}

/// The points each process reported as done (`point K done` lines of its stderr).
fn done_points(stderr: &[u8]) -> Vec<usize> {
    String::from_utf8_lossy(stderr)
        .lines()
        .filter_map(|l| l.split("] point ").nth(1))
        .filter_map(|r| r.strip_suffix(" done"))
        .map(|k| k.trim().parse().unwrap())
        .collect()
}

#[test]
fn concurrent_sweeps_run_distinct_points_and_survive_a_kill() {
    let long = SPEC.replace("steps = 400", "steps = 2500");
    let reference_root = scratch("conc-ref");
    let ref_spec = write_spec(&reference_root, &long);
    let start = Instant::now();
    assert!(bin().arg("sweep").arg(&ref_spec).arg("--quiet").status().unwrap().success());
    let whole = start.elapsed();
    let reference = table(&reference_root.join("s.sweep"));
    let root = scratch("conc");
    let spec = write_spec(&root, &long);
    let sweep = |extra: &[&str]| {
        bin()
            .arg("sweep")
            .arg(&spec)
            .args(["--jobs", "1", "--threads", "1"])
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // Three local sweeps and a SLURM-style task at once; the first is killed mid-way.
    let mut victim = sweep(&[]);
    let others = [sweep(&[]), sweep(&[]), sweep(&["--task", "3"])];
    // A fifth of the uninterrupted sweep's wall time: four sweeps share the cores now.
    std::thread::sleep(whole.mul_f64(0.2));
    let killed = victim.try_wait().unwrap().is_none();
    victim.kill().unwrap();
    victim.wait().unwrap();
    // A fourth, started after the kill, takes over whatever the victim held.
    let late = sweep(&[]);
    let mut done = Vec::new();
    for child in others.into_iter().chain([late]) {
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "a concurrent sweep failed: {err}");
        assert!(!err.contains("FAILED") && !err.contains("corrupt"), "{err}");
        done.extend(done_points(&o.stderr));
    }
    assert!(killed, "the victim finished before the kill: make the runs longer");
    let mut unique = done.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), done.len(), "a point was run twice to the end: {done:?}");
    let o = bin().arg("sweep").arg(&spec).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("6 done, 0 to run"));
    assert_eq!(table(&root.join("s.sweep")), reference);
}

/// The emitted script on a real SLURM cluster (module doc). Skipped, saying so, where no
/// cluster answers `sinfo`; with `SPHEROJAM_REQUIRE_SLURM=1` (CI, which starts one) that fails.
#[test]
fn slurm_job_array_runs_on_a_real_cluster() {
    let up = Command::new("sinfo").arg("-h").output().is_ok_and(|o| o.status.success());
    if !up {
        assert!(
            std::env::var("SPHEROJAM_REQUIRE_SLURM").as_deref() != Ok("1"),
            "SPHEROJAM_REQUIRE_SLURM=1 but no SLURM cluster answers `sinfo`"
        );
        eprintln!(
            "SKIPPED slurm_job_array_runs_on_a_real_cluster: no SLURM cluster answers `sinfo` \
             (tests/slurm/start-cluster.sh starts one, as root, after apt-get install slurm-wlm munge)"
        );
        return;
    }
    let text = format!(
        "{SPEC}[slurm]\ncpus_per_task = 1\ntime = \"00:10:00\"\nmem = \"300M\"\nextra = [\"--comment=spherojam-test\"]\n"
    );
    let reference_root = scratch("slurm-ref");
    let ref_spec = write_spec(&reference_root, &text);
    assert!(bin().arg("sweep").arg(&ref_spec).arg("--quiet").status().unwrap().success());
    let reference = table(&reference_root.join("s.sweep"));
    let root = scratch("slurm").join("it's $HOME 100% here");
    std::fs::create_dir_all(&root).unwrap();
    let spec = write_spec(&root, &text);
    let o = bin().arg("sweep").arg(&spec).arg("--emit-slurm").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let logs = root.join("s.sweep/slurm-logs");
    assert!(logs.is_dir(), "the log directory must exist before sbatch opens the logs");
    let script = root.join("job.sh");
    std::fs::write(&script, &o.stdout).unwrap();
    let o = Command::new("sbatch").arg("--wait").arg(&script).current_dir("/").output().unwrap();
    assert!(o.status.success(), "sbatch: {}", String::from_utf8_lossy(&o.stderr));
    let job: String =
        String::from_utf8_lossy(&o.stdout).chars().filter(char::is_ascii_digit).collect();
    for k in 0..6 {
        let log = logs.join(format!("slurm-{job}_{k}.out"));
        assert!(log.exists(), "no log {}", log.display());
    }
    assert_eq!(table(&root.join("s.sweep")), reference, "the job array's table");
}

#[test]
fn a_sweep_runs_a_shear_rate_ladder_from_one_state() {
    let root = scratch("ladder");
    let parent = root.join("steady");
    let st = bin()
        .args(["shear", "--n", "64", "--phi", "0.61", "--shear-rate", "1e-2", "--strain", "0.2"])
        .args(["--quiet", "--out"])
        .arg(&parent)
        .status()
        .unwrap();
    assert!(st.success());
    let spec = write_spec(
        &root,
        "[grid]\nshear_rate = [1e-2, 3e-3, 1e-3]\n[run]\ninit = \"steady\"\nstrain = 0.02\nsample_every = 10\n",
    );
    let o = bin().arg("sweep").arg(&spec).arg("--quiet").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = table(&root.join("s.sweep"));
    assert_eq!(t.lines().count(), 4, "{t}");
    for row in t.lines().skip(1) {
        assert!(row.contains(",shear,64,0.6099999999999999,"), "n and phi from the state: {row}");
    }
    let spec = write_spec(&root, "[grid]\nphi = [0.6, 0.62]\n[run]\ninit = \"steady\"\n");
    let o = bin().arg("sweep").arg(&spec).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("n and phi come from the state"));
}

#[test]
fn bad_specs_are_refused_before_anything_runs() {
    let root = scratch("bad");
    let cases = [
        (SPEC.replace("n = [64]", "m = [64]"), "unknown grid key `m`"),
        (
            SPEC.replace("protocol = \"shear\"", "protocol = \"stir\""),
            "protocol must be `shear` or `relax`",
        ),
        (SPEC.replace("[0.58, 0.62]", "[0.58, 1.2]"), "phi must be in (0, 1)"),
        (SPEC.replace("steps = 400", "stepz = 400"), "unknown field `stepz`"),
        (SPEC.replace("num = 3", "num = 0"), "`num` must be in [1, 100000]"),
        (SPEC.replace("num = 3", "num = 3, step = 2"), "unknown range key `step`"),
        (SPEC.replace("num = 3", "num = 1000000000000"), "`num` must be in [1, 100000]"),
        (
            SPEC.replace("num = 3", "num = 20000")
                .replace("[0.58, 0.62]", "{ start = 0.5, stop = 0.6, num = 10 }"),
            "the grid has 200000 points, more than 100000",
        ),
        (SPEC.replace("n = [64]", "n = [64.5]"), "grid.n must hold integers in [0, 1073741824]"),
        (SPEC.replace("n = [64]", "n = [1e12]"), "grid.n must hold integers in [0, 1073741824]"),
        (format!("{SPEC}[slurm]\ncpus_per_task = 0\n"), "slurm.cpus_per_task must be >= 1"),
        (
            format!("{SPEC}[slurm]\ntime = \"1:00\\n#SBATCH x\"\n"),
            "must be a non-empty single line",
        ),
        (format!("{SPEC}[slurm]\nqueue = \"a\"\n"), "unknown field `queue`"),
    ];
    for (text, needle) in cases {
        let spec = write_spec(&root, &text);
        let o = bin().arg("sweep").arg(&spec).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "{err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(!root.join("s.sweep").exists(), "{needle}: wrote the sweep directory");
    }
}

/// A spec that gives neither `strain` nor `steps` runs to the default strain, as the command
/// line does (it used to hit an `unreachable!`).
#[test]
fn spec_without_strain_or_steps_uses_the_default_strain() {
    let root = scratch("nostrain");
    let spec = write_spec(&root, "[grid]\nn = [32]\nphi = [0.5]\n[run]\nshear_rate = 1e-2\n");
    let o = bin().arg("sweep").arg(&spec).arg("--status").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let manifest = std::fs::read_to_string(root.join("s.sweep/manifest.csv")).unwrap();
    assert!(manifest.contains(",pending,"), "{manifest}");
}

/// `collect` refuses run directories it cannot tabulate faithfully: a run.toml that spherojam
/// did not write (an empty one used to give a row of default parameters), a summary without
/// its steady-state table, and a directory name the CSV cannot hold unquoted.
#[test]
fn collect_refuses_foreign_or_unrepresentable_run_directories() {
    let cases: [(&str, &str, &str, &str); 3] = [
        ("plain", "", r#"{"steady_state": {}}"#, "not written by spherojam"),
        ("summary", "# spherojam shear run\n", "[]", "summary.json: corrupt summary ("),
        ("a,b", "# spherojam shear run\n", r#"{"steady_state": {}}"#, "has a comma"),
    ];
    for (k, (name, toml, summary, needle)) in cases.iter().enumerate() {
        let root = scratch(&format!("collect{k}"));
        let run = root.join(name);
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("run.toml"), toml).unwrap();
        std::fs::write(run.join("summary.json"), summary).unwrap();
        let table = root.join("t.csv");
        let o = bin().arg("collect").arg(&root).arg("-o").arg(&table).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(!table.exists(), "{name}: wrote the table");
    }
}
