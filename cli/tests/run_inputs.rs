//! Contracts of a run's inputs and of `relax`:
//! * at least 25 bad inputs each give exit code 2, a one-line message naming the parameter, no
//!   panic and no files;
//! * the default file of `config --print-default` parses to the defaults;
//! * corrupt checkpoints and truncated outputs are detected (exit 2); an existing run
//!   directory is never overwritten without `--force`;
//! * `relax` fits a relaxation time; `auto` picks a compiled backend; the protocol is a key of
//!   `run.toml`.

mod common;

use common::{SMALL, bin, read, refused, scratch};
use spherojam_cli::config::RunConfig;
use spherojam_cli::config::parse_config;
use spherojam_io::checkpoint;

#[test]
fn printed_default_config_parses_to_the_defaults() {
    let o = bin().args(["config", "--print-default"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let cfg = parse_config(&text, "default").unwrap();
    let expected = RunConfig { strain: Some(0.2), ..RunConfig::default() };
    assert_eq!(cfg, expected);
    assert!(
        text.lines().filter(|l| l.contains('=')).all(|l| l.contains('#')),
        "every key is commented"
    );
}

#[test]
fn existing_runs_and_corrupt_files_are_refused() {
    let root = scratch("refuse");
    let a = root.join("a");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&a).status().unwrap().success());
    let ts = read(&a.join("timeseries.csv"));
    let o = bin().arg("shear").args(SMALL).arg("--out").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(ts, read(&a.join("timeseries.csv")), "refused run changed the directory");
    // Corrupt checkpoint: flip a byte.
    let ck = a.join("checkpoint.bin");
    let mut bytes = read(&ck);
    let k = bytes.len() / 2;
    bytes[k] ^= 0x40;
    std::fs::write(&ck, &bytes).unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("checksum"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Truncated checkpoint.
    std::fs::write(&ck, &bytes[..bytes.len() / 3]).unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt or truncated"));
    // Truncated time series below the checkpoint's length.
    let b = root.join("b");
    assert!(
        bin()
            .arg("shear")
            .args(SMALL)
            .args(["--checkpoint-every", "0.1"])
            .arg("--out")
            .arg(&b)
            .status()
            .unwrap()
            .success()
    );
    let mut ckb = checkpoint::load(&b).unwrap();
    ckb.finished = false;
    checkpoint::save(&b, &ckb).unwrap();
    std::fs::write(b.join("timeseries.csv"), b"time [t0]\n").unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&b).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("truncated"));
    // An edited run.toml no longer matches its checkpoint.
    let c = root.join("c");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&c).status().unwrap().success());
    let t = String::from_utf8(read(&c.join("run.toml"))).unwrap().replace("seed = 1", "seed = 2");
    std::fs::write(c.join("run.toml"), t).unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&c).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not match"));
    // A checkpoint with a valid checksum whose state does not fit run.toml (one particle
    // fewer) is refused before any output file is touched.
    let mut ckb = checkpoint::load(&b).unwrap();
    let st = &mut ckb.snap.state;
    for v in [&mut st.pos, &mut st.vel, &mut st.omega] {
        v.pop();
    }
    st.quat.pop();
    st.species.pop();
    checkpoint::save(&b, &ckb).unwrap();
    std::fs::write(b.join("timeseries.csv"), b"kept").unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&b).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("does not fit its run.toml") && !err.contains("panicked"), "{err}");
    assert_eq!(read(&b.join("timeseries.csv")), b"kept");
    // A finished run whose summary is missing rewrites it from timeseries.csv, which must be
    // a spherojam time series (a foreign CSV used to panic on a missing column).
    let d = root.join("d");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&d).status().unwrap().success());
    std::fs::remove_file(d.join("summary.json")).unwrap();
    std::fs::write(d.join("timeseries.csv"), b"a,b\n1,2\n").unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&d).arg("--quiet").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a spherojam time series"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn relax_fits_a_relaxation_time() {
    let root = scratch("relax");
    let d = root.join("r");
    let st = bin()
        .arg("relax")
        .args([
            "--n",
            "64",
            "--phi",
            "0.55",
            "--shear-rate",
            "1e-2",
            "--strain",
            "0.2",
            "--relax-time-max",
            "1500",
        ])
        .args(["--sample-every", "20", "--quiet", "--fit-p-max", "1e-3", "--fit-p-min", "1e-7"])
        .arg("--out")
        .arg(&d)
        .status()
        .unwrap();
    assert!(st.success());
    let sum: serde_json::Value = serde_json::from_slice(&read(&d.join("summary.json"))).unwrap();
    let r = &sum["relaxation"];
    let tau = r["tau"]["mean"].as_f64().unwrap();
    let err = r["tau"]["error"].as_f64().unwrap();
    assert!(tau > 0.0 && err > 0.0 && err < tau, "tau = {tau} +- {err}");
    assert!(r["points"].as_u64().unwrap() >= 10);
    assert!(r["tau_diss"]["mean"].as_f64().unwrap() > 0.0);
    // The fit saw more than a decade of p inside its window (4 decades wide), and a decay
    // (at phi = 0.55 a gas-like one, so R^2 is only asked to be that of a falling line).
    let (decades, r2) = (r["decades"].as_f64().unwrap(), r["r_squared"].as_f64().unwrap());
    assert!(decades > 1.0 && decades <= 4.0 + 1e-9, "decades {decades}");
    assert!(r2 > 0.5 && r2 <= 1.0, "R^2 {r2}");
    // The relaxation rows have zero shear rate and the pressure fell by orders of magnitude.
    let ts = String::from_utf8(read(&d.join("timeseries.csv"))).unwrap();
    let rows: Vec<Vec<f64>> =
        ts.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let last = rows.last().unwrap();
    assert_eq!(last[2], 0.0);
    let first_relax = rows.iter().find(|r| r[2] == 0.0).unwrap();
    assert!(last[3] < 1e-2 * first_relax[3], "p went from {} to {}", first_relax[3], last[3]);
}

/// (arguments, expected fragment of the one-line message).
const BAD: &[(&[&str], &str)] = &[
    (&["--n", "1"], "n must be in [2, 1073741824]"),
    (&["--n", "100000000000"], "n must be in [2, 1073741824]"),
    (&["--strain", "1e300"], "strain must be at most 1e15 steps"),
    (
        &["--steps", "10000000000000000"],
        "steps must be in [0, 1000000000000000], got 10000000000000000 (flag --steps",
    ),
    (&["--n", "abc"], "invalid value 'abc'"),
    (&["--phi", "0"], "phi must be in (0, 1)"),
    (&["--phi", "1.2"], "phi must be in (0, 1)"),
    (&["--phi", "nan"], "phi must be in (0, 1)"),
    (&["--alpha", "0"], "alpha must be in [0.1, 10]"),
    (&["--alpha", "20"], "alpha must be in [0.1, 10]"),
    (&["--size-ratio", "0.5"], "size_ratio must be finite and >= 1"),
    (&["--big-fraction", "1.5"], "big_fraction must be in [0, 1]"),
    (&["--ke", "0"], "ke must be finite and > 0"),
    (&["--kd=-1"], "kd must be finite and >= 0"),
    (&["--dissipation", "foo"], "dissipation must be `cd` or `rd`"),
    (&["--dynamics", "foo"], "dynamics must be `inertial` or `overdamped`"),
    (&["--dynamics", "overdamped"], "overdamped needs dissipation = rd"),
    (&["--shear-rate=-1"], "shear_rate must be finite and >= 0"),
    (&["--strain=-1"], "strain must be finite and >= 0"),
    (&["--strain", "1", "--steps", "10"], "either strain or steps"),
    (&["--dt", "0"], "dt must be finite and > 0"),
    (&["--dt", "0.5"], "is unstable"),
    (&["--transient", "5"], "transient must be in [0, 0.2)"),
    (&["--sample-every", "0"], "sample_every must be an integer >= 1"),
    (&["--checkpoint-every", "soon"], "checkpoint_every must be"),
    (&["--checkpoint-every=-3m"], "checkpoint_every must be"),
    (&["--backend", "gpu"], "backend must be one of"),
    (&["--threads", "100000"], "threads must be in [0, 4096]"),
    (&["--n", "8", "--alpha", "3"], "too small"),
    (&["--seed=-4"], "--seed"),
    (&["--bogus"], "unexpected argument"),
    (&["--config", "/nonexistent/run.toml"], "cannot read /nonexistent/run.toml"),
    (&["--resume", "/nonexistent/run"], "cannot read /nonexistent/run/run.toml"),
    (&["--resume", "/nonexistent/run", "--dt", "0.01"], "cannot be used with"),
];

#[test]
fn bad_inputs_exit_2_with_one_line_and_write_nothing() {
    assert!(BAD.len() >= 25);
    let root = scratch("bad");
    for (k, (args, needle)) in BAD.iter().enumerate() {
        let out = root.join(format!("out{k}"));
        let mut cmd = bin();
        cmd.arg("shear").args(*args);
        if !args.contains(&"--resume") {
            // (--resume takes its output directory, like everything else, from run.toml.)
            cmd.arg("--out").arg(&out);
        }
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: exit code, stderr {err}");
        assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked");
        assert!(!out.exists(), "{args:?} created {}", out.display());
    }
    // TOML files: unknown keys, wrong types, syntax errors, relax-only checks.
    let cases: &[(&str, &str, &str)] = &[
        ("unknown.toml", "n = 64\nphii = 0.6\n", "unknown field `phii`"),
        ("type.toml", "n = \"many\"\n", "invalid type"),
        ("syntax.toml", "n = = 3\n", "syntax.toml (line 1)"),
    ];
    for (name, text, needle) in cases {
        let f = root.join(name);
        std::fs::write(&f, text).unwrap();
        let out = root.join(format!("{name}.out"));
        let o = bin().arg("shear").arg("--config").arg(&f).arg("--out").arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
        assert!(!out.exists());
    }
    let out = root.join("relax.out");
    let o = bin()
        .args(["relax", "--fit-p-min", "1e-3", "--fit-p-max", "1e-4"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("fit_p_min (0.001) must be below fit_p_max")
    );
    assert!(!out.exists());
    // A relaxation time that no run could reach (the step count used to wrap around).
    let o =
        bin().args(["relax", "--relax-time-max", "1e300"]).arg("--out").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("relax_time_max must be at most 1e15 steps")
    );
    assert!(!out.exists());
    // TOML-only keys are named as such, not as flags that do not exist.
    let f = root.join("skin.toml");
    std::fs::write(&f, "skin = 0.0\n").unwrap();
    let o = bin().arg("shear").arg("--config").arg(&f).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("skin must be in (0, 2], got 0 (TOML key skin)"), "{err}");
    assert!(!out.exists());
    // An output directory that cannot be created is bad input too.
    let blocker = root.join("a-file");
    std::fs::write(&blocker, "not a directory\n").unwrap();
    let o =
        bin().args(["shear", "--n", "64"]).arg("--out").arg(blocker.join("run")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot create run directory") && err.contains("--out"), "{err}");
    assert_eq!(std::fs::read_to_string(&blocker).unwrap(), "not a directory\n");
    // A missing positional argument is named.
    let o = bin().arg("contact").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("<CASES>") && err.trim_end().lines().count() == 1, "{err}");
}

/// `--backend auto` times the compiled backends on the run's own state, says which it chose
/// and why, and records a backend that exists.
#[test]
fn auto_backend_picks_a_compiled_backend() {
    let root = scratch("auto");
    let d = root.join("a");
    let o = bin()
        .arg("shear")
        .args(["--n", "64", "--phi", "0.6", "--shear-rate", "1e-2", "--strain", "0.02"])
        .args(["--backend", "auto"])
        .arg("--out")
        .arg(&d)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err
        .lines()
        .find(|l| l.contains("backend auto chose"))
        .unwrap_or_else(|| panic!("no choice reported: {err}"));
    let listing = String::from_utf8(bin().arg("backends").output().unwrap().stdout).unwrap();
    let compiled: Vec<String> = listing
        .lines()
        .next()
        .unwrap()
        .trim_start_matches("backends compiled in: ")
        .split(", ")
        .map(String::from)
        .collect();
    let chosen = line.split("chose ").nth(1).unwrap().split_whitespace().next().unwrap();
    assert!(compiled.iter().any(|c| c == chosen), "{chosen} not in {compiled:?}");
    for c in &compiled {
        assert!(line.contains(&format!("{c} ")), "timing of {c} missing: {line}");
    }
    let toml = String::from_utf8(read(&d.join("run.toml"))).unwrap();
    assert!(toml.contains(&format!("# backend = \"{chosen}\"")), "{toml}");
}

/// run.toml names its protocol as a key: a relax run's file given to `shear` is refused with
/// the command to use, a file without the key runs with either command, and a run directory
/// written before the key existed (protocol only in the first comment line) still collects
/// with its protocol.
#[test]
fn the_protocol_is_a_key_of_run_toml() {
    let root = scratch("protocol");
    let relax = root.join("relax");
    let st = bin()
        .args(["relax", "--n", "64", "--phi", "0.66", "--shear-rate", "1e-2", "--strain", "0.05"])
        .args(["--relax-time-max", "20", "--quiet", "--out"])
        .arg(&relax)
        .status()
        .unwrap();
    assert!(st.success());
    let text = String::from_utf8(read(&relax.join("run.toml"))).unwrap();
    assert!(text.lines().any(|l| l == "protocol = \"relax\""), "{text}");
    refused(
        bin()
            .args(["shear", "--quiet", "--config"])
            .arg(relax.join("run.toml"))
            .arg("--out")
            .arg(root.join("x")),
        "the configuration is for a relax run (key protocol): run it with `spherojam relax`",
    );
    // Without the key (an earlier version's run.toml), the first line names the protocol.
    let old: String = text
        .lines()
        .filter(|l| !l.starts_with("protocol ="))
        .map(|l| l.to_string() + "\n")
        .collect();
    std::fs::write(relax.join("run.toml"), &old).unwrap();
    let o = bin().arg("collect").arg(&relax).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    assert_eq!(table.lines().nth(1).unwrap().split(',').nth(1), Some("relax"));
    // ... and resumes from a checkpoint whose configuration has no key either.
    let mut ck = checkpoint::load(&relax).unwrap();
    ck.config_toml = ck
        .config_toml
        .lines()
        .filter(|l| !l.starts_with("protocol ="))
        .map(|l| l.to_string() + "\n")
        .collect();
    ck.finished = false;
    std::fs::remove_file(relax.join("summary.json")).unwrap();
    checkpoint::save(&relax, &ck).unwrap();
    let o = bin().args(["relax", "--quiet", "--resume"]).arg(&relax).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(relax.join("summary.json").exists());
    // A file without the key and without the header runs with either command.
    let plain = root.join("plain.toml");
    std::fs::write(
        &plain,
        old.lines().filter(|l| !l.starts_with('#')).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let st = bin()
        .args(["shear", "--quiet", "--strain", "0.05", "--config"])
        .arg(&plain)
        .arg("--out")
        .arg(root.join("y"))
        .status()
        .unwrap();
    assert!(st.success());
    let _ = std::fs::remove_dir_all(&root);
}
