//! `spherojam sweep SPEC.toml`: a grid of runs, locally (`--jobs`) or as a SLURM job array
//! (`--emit-slurm`, `--task K`), one run directory per point and a `manifest.csv`.
//!
//! Spec file:
//! ```toml
//! protocol = "shear"          # or "relax"
//! dir = "phi-scan"            # sweep directory, relative to the spec file [<stem>.sweep]
//! [grid]                      # each a list, a single value, {start, stop, num} or
//! phi = [0.60, 0.62, 0.64]    # {log_start, log_stop, num} (inclusive ends)
//! shear_rate = { log_start = 1e-5, log_stop = 1e-3, num = 3 }
//! alpha = [1.3]
//! n = [64]
//! seed = [1, 2]
//! [run]                       # any key of a run configuration, for every point
//! strain = 2.0
//! [slurm]                     # optional, for --emit-slurm
//! cpus_per_task = 1           # also each task's --threads [1]
//! time = "02:00:00"           # --time, --mem, --partition, --account when given
//! mem = "2G"
//! partition = "short"
//! account = "myproject"
//! extra = ["--qos=normal"]    # further `#SBATCH` lines, verbatim
//! ```
//! Points are the Cartesian product in the order alpha, n, phi, shear_rate, seed (the last
//! varies fastest); point `k` lives in `DIR/pKKKK_...`. Rerunning skips finished points and
//! resumes interrupted ones from their checkpoints; SLURM tasks share nothing but the sweep
//! directory and write only their own run directories (the manifest is written by local
//! sweeps and by `spherojam sweep SPEC --status`).
//!
//! Any number of sweep processes and SLURM tasks may work on one spec at once: a point is
//! claimed before anything of it is written, by an exclusive advisory lock (`flock`) on
//! `DIR/.claims/pKKKK.lock` held while it runs. The operating system drops the lock when its
//! process ends, however it ends, so the claim of a killed process is free again at once.

use crate::cmd::run::{run_point, run_state};
use crate::config::{Protocol, Resolved, RunConfig, parse_config};
use crate::error::CliError;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

/// Arguments of `spherojam sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Sweep specification (TOML).
    pub spec: PathBuf,
    /// Runs at once (local mode) [one per core; each run whose `threads` is 0 gets
    /// cores / jobs threads].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only point K (0-based; `slurm` reads SLURM_ARRAY_TASK_ID).
    #[arg(long, value_name = "K")]
    pub task: Option<String>,
    /// Print a SLURM job-array script for this sweep and exit (creates its log directory,
    /// DIR/slurm-logs).
    #[arg(long = "emit-slurm")]
    pub emit_slurm: bool,
    /// Threads of each run whose `threads` is 0 [cores / jobs; a SLURM task:
    /// SLURM_CPUS_PER_TASK].
    #[arg(long, value_name = "T")]
    pub threads: Option<usize>,
    /// Only write the manifest (states of all points) and exit.
    #[arg(long)]
    pub status: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    protocol: Option<String>,
    dir: Option<String>,
    jobs: Option<usize>,
    grid: toml::Table,
    run: Option<toml::Table>,
    slurm: Option<Slurm>,
}

/// The `[slurm]` table of a spec: resources of each task of the job array.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Slurm {
    /// CPUs per task (`--cpus-per-task`, and the `--threads` of its run) [1].
    pub cpus_per_task: Option<u32>,
    /// Wall-clock limit (`--time`, e.g. "02:00:00").
    pub time: Option<String>,
    /// Memory (`--mem`, e.g. "2G").
    pub mem: Option<String>,
    /// Partition (`--partition`).
    pub partition: Option<String>,
    /// Account (`--account`).
    pub account: Option<String>,
    /// Further `#SBATCH` lines, verbatim (e.g. "--qos=normal").
    #[serde(default)]
    pub extra: Vec<String>,
}

/// One point of the grid.
#[derive(Clone, Debug)]
pub struct Point {
    /// Index in the grid.
    pub index: usize,
    /// Run directory.
    pub dir: PathBuf,
    /// Validated run.
    pub res: Resolved,
}

/// A parsed sweep.
#[derive(Debug)]
pub struct Sweep {
    /// Protocol of every point.
    pub protocol: Protocol,
    /// Sweep directory.
    pub dir: PathBuf,
    /// Points in grid order.
    pub points: Vec<Point>,
    /// Default number of simultaneous runs.
    pub jobs: usize,
    /// SLURM resources of the spec's `[slurm]` table.
    pub slurm: Slurm,
}

const AXES: [&str; 5] = ["alpha", "n", "phi", "shear_rate", "seed"];

/// The most values of one grid axis, and of points in one sweep (split larger scans into
/// several specs).
const MAX_AXIS_POINTS: i64 = 100_000;
const MAX_POINTS: usize = 100_000;

fn axis_values(key: &str, v: &toml::Value, origin: &str) -> Result<Vec<f64>, CliError> {
    let bad = |why: &str| CliError::Input(format!("{origin}: grid.{key}: {why}"));
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    match v {
        toml::Value::Array(a) => {
            let vals: Option<Vec<f64>> = a.iter().map(num).collect();
            let vals = vals.ok_or_else(|| bad("every entry must be a number"))?;
            if vals.is_empty() {
                return Err(bad("the list is empty"));
            }
            Ok(vals)
        }
        toml::Value::Table(t) => {
            const KEYS: [&str; 5] = ["start", "stop", "num", "log_start", "log_stop"];
            if let Some(k) = t.keys().find(|k| !KEYS.contains(&k.as_str())) {
                return Err(bad(&format!(
                    "unknown range key `{k}` (allowed: {})",
                    KEYS.join(", ")
                )));
            }
            let get = |k: &str| t.get(k).and_then(num);
            let n = t
                .get("num")
                .and_then(|x| x.as_integer())
                .ok_or_else(|| bad("a range needs `num` (an integer >= 1)"))?;
            if !(1..=MAX_AXIS_POINTS).contains(&n) {
                return Err(bad(&format!("`num` must be in [1, {MAX_AXIS_POINTS}]")));
            }
            let n = n as usize;
            // Interior values rounded to 12 significant digits, ends exact: 1e-3..1e-2 in
            // three steps gives 0.001, 0.00316227766017, 0.01.
            let round12 = |x: f64| format!("{x:.11e}").parse::<f64>().unwrap_or(x);
            let spaced = |a: f64, b: f64, f: &dyn Fn(f64) -> f64| -> Vec<f64> {
                (0..n)
                    .map(|i| match i {
                        0 => a,
                        _ if i == n - 1 => b,
                        _ => round12(f(i as f64 / (n - 1) as f64)),
                    })
                    .collect()
            };
            if let (Some(a), Some(b)) = (get("start"), get("stop")) {
                Ok(spaced(a, b, &|t| a + (b - a) * t))
            } else if let (Some(a), Some(b)) = (get("log_start"), get("log_stop")) {
                if a <= 0.0 || b <= 0.0 {
                    return Err(bad("log_start and log_stop must be > 0"));
                }
                Ok(spaced(a, b, &|t| a * (b / a).powf(t)))
            } else {
                Err(bad("a range is {start, stop, num} or {log_start, log_stop, num}"))
            }
        }
        other => {
            num(other).map(|x| vec![x]).ok_or_else(|| bad("must be a number, a list or a range"))
        }
    }
}

fn fmt_num(x: f64) -> String {
    let s = format!("{x}");
    if s.len() <= 8 { s } else { format!("{x:.3e}") }
}

impl Sweep {
    /// Reads and validates a spec and every point of it (nothing is run or written).
    pub fn load(spec_path: &Path) -> Result<Sweep, CliError> {
        let origin = spec_path.display().to_string();
        let text = std::fs::read_to_string(spec_path)
            .map_err(|source| CliError::Read { path: spec_path.to_path_buf(), source })?;
        let spec: Spec = toml::from_str(&text).map_err(|e| {
            CliError::Input(format!("{origin}: {}", e.message().replace('\n', " ")))
        })?;
        let protocol = match spec.protocol.as_deref().unwrap_or("shear") {
            "shear" => Protocol::Shear,
            "relax" => Protocol::Relax,
            p => {
                return Err(CliError::Input(format!(
                    "{origin}: protocol must be `shear` or `relax`, got {p}"
                )));
            }
        };
        let base_dir = spec_path.parent().map(Path::to_path_buf).unwrap_or_default();
        let stem = spec_path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        let dir = base_dir.join(spec.dir.clone().unwrap_or(format!("{stem}.sweep")));
        let base_text = spec
            .run
            .as_ref()
            .map(|t| toml::to_string(t).expect("table serialises"))
            .unwrap_or_default();
        let mut base: RunConfig = parse_config(&base_text, &format!("{origin} [run]"))?;
        // A relative `init` is relative to the spec, like `dir`.
        if let Some(i) = &base.init {
            let p = base_dir.join(i);
            base.init = Some(std::path::absolute(&p).unwrap_or(p).display().to_string());
        }
        for k in spec.grid.keys() {
            if !AXES.contains(&k.as_str()) {
                return Err(CliError::Input(format!(
                    "{origin}: unknown grid key `{k}` (allowed: {})",
                    AXES.join(", ")
                )));
            }
        }
        let axis = |k: &str, default: f64| -> Result<Vec<f64>, CliError> {
            match spec.grid.get(k) {
                Some(v) => axis_values(k, v, &origin),
                None => Ok(vec![default]),
            }
        };
        let alphas = axis("alpha", base.alpha)?;
        let (mut ns, mut phis) = (axis("n", base.n as f64)?, axis("phi", base.phi)?);
        if base.init.is_some() {
            // The particle count and packing fraction come from the starting state.
            if spec.grid.contains_key("n") || spec.grid.contains_key("phi") {
                return Err(CliError::Input(format!(
                    "{origin}: with [run] init, n and phi come from the state: remove grid.n and grid.phi (set init_phi to compress it)"
                )));
            }
            let from = base
                .validate(protocol)
                .map_err(|e| CliError::Input(format!("{origin} [run]: {e}")))?;
            (ns, phis) = (vec![from.config.n as f64], vec![from.config.phi]);
        }
        let rates = axis("shear_rate", base.shear_rate)?;
        let seeds = axis("seed", base.seed as f64)?;
        for (k, vals, max) in
            [("n", &ns, crate::params::MAX_PARTICLES as f64), ("seed", &seeds, 2f64.powi(53))]
        {
            if vals.iter().any(|x| x.fract() != 0.0 || *x < 0.0 || *x > max) {
                return Err(CliError::Input(format!(
                    "{origin}: grid.{k} must hold integers in [0, {max}]"
                )));
            }
        }
        let total = [alphas.len(), ns.len(), phis.len(), rates.len(), seeds.len()]
            .iter()
            .try_fold(1usize, |acc, &k| acc.checked_mul(k))
            .unwrap_or(usize::MAX);
        if total > MAX_POINTS {
            return Err(CliError::Input(format!(
                "{origin}: the grid has {total} points, more than {MAX_POINTS}: split it into several specs"
            )));
        }
        let slurm = spec.slurm.unwrap_or_default();
        let values = [&slurm.time, &slurm.mem, &slurm.partition, &slurm.account];
        for v in values.into_iter().flatten().chain(&slurm.extra) {
            if v.trim().is_empty() || v.contains(['\n', '\r']) {
                return Err(CliError::Input(format!(
                    "{origin}: slurm: {v:?} must be a non-empty single line"
                )));
            }
        }
        if slurm.cpus_per_task == Some(0) {
            return Err(CliError::Input(format!("{origin}: slurm.cpus_per_task must be >= 1")));
        }
        let mut points = Vec::new();
        for &alpha in &alphas {
            for &n in &ns {
                for &phi in &phis {
                    for &rate in &rates {
                        for &seed in &seeds {
                            let index = points.len();
                            let name = format!(
                                "p{index:04}_n{}_a{}_phi{}_g{}_s{}",
                                n as u64,
                                fmt_num(alpha),
                                fmt_num(phi),
                                fmt_num(rate),
                                seed as u64
                            );
                            let pdir = dir.join(&name);
                            let cfg = RunConfig {
                                alpha,
                                n: n as usize,
                                phi,
                                shear_rate: rate,
                                seed: seed as u64,
                                out: pdir.display().to_string(),
                                ..base.clone()
                            };
                            let res = cfg.validate(protocol).map_err(|e| {
                                CliError::Input(format!("{origin}: point {index} ({name}): {e}"))
                            })?;
                            points.push(Point { index, dir: pdir, res });
                        }
                    }
                }
            }
        }
        // One run per core by default: one-thread runs side by side do more work per second
        // than one multi-threaded run at a time (README, "Sweeps").
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Ok(Sweep { protocol, dir, points, jobs: spec.jobs.unwrap_or(cores).max(1), slurm })
    }

    /// Writes `manifest.csv` (atomically) with each point's parameters, directory and state.
    pub fn write_manifest(
        &self,
        running: &[usize],
        failed: &[(usize, String)],
    ) -> Result<(), CliError> {
        let mut out = String::from("index,dir,protocol,n,phi,alpha,shear_rate,seed,state,error\n");
        for p in &self.points {
            let c = &p.res.config;
            let err_file = p.dir.join("error.txt");
            let (state, err) = if running.contains(&p.index) {
                ("running", String::new())
            } else if let Some((_, e)) = failed.iter().find(|(i, _)| *i == p.index) {
                ("failed", e.clone())
            } else if run_state(&p.dir) != "done" && err_file.exists() {
                (
                    "failed",
                    std::fs::read_to_string(&err_file).unwrap_or_default().trim().to_string(),
                )
            } else {
                (run_state(&p.dir), String::new())
            };
            let name =
                p.dir.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},\"{}\"",
                p.index,
                name,
                self.protocol.name(),
                c.n,
                c.phi,
                c.alpha,
                c.shear_rate,
                c.seed,
                state,
                err.replace('"', "'")
            );
        }
        std::fs::create_dir_all(&self.dir)
            .map_err(|source| CliError::Write { path: self.dir.clone(), source })?;
        Ok(spherojam_io::checkpoint::write_atomic(&self.dir, "manifest.csv", out.as_bytes())?)
    }
}

/// An exclusive claim on a point (module doc); released when dropped or when the process
/// ends.
struct Claim(#[allow(dead_code)] std::fs::File);

/// Claims point `index` of the sweep in `dir`: `None` when another process holds it.
fn claim(dir: &Path, index: usize) -> Result<Option<Claim>, CliError> {
    let claims = dir.join(".claims");
    std::fs::create_dir_all(&claims)
        .map_err(|source| CliError::Write { path: claims.clone(), source })?;
    let path = claims.join(format!("p{index:04}.lock"));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|source| CliError::Write { path: path.clone(), source })?;
    match file.try_lock() {
        Ok(()) => Ok(Some(Claim(file))),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
        Err(std::fs::TryLockError::Error(source)) => Err(CliError::Write { path, source }),
    }
}

/// What became of a point a process tried to run.
enum Outcome {
    Ran(Result<(), String>),
    /// Another process holds its claim, or finished it meanwhile.
    Elsewhere,
}

/// Claims and runs one point, recording a failure in its directory.
fn run_one(sweep_dir: &Path, p: &Point, share: usize) -> Outcome {
    let _claim = match claim(sweep_dir, p.index) {
        Ok(Some(c)) => c,
        Ok(None) => return Outcome::Elsewhere,
        Err(e) => return Outcome::Ran(Err(e.to_string())),
    };
    // Another process may have finished it between our listing and our claim.
    if run_state(&p.dir) == "done" {
        return Outcome::Elsewhere;
    }
    let err_file = p.dir.join("error.txt");
    let _ = std::fs::remove_file(&err_file);
    Outcome::Ran(match run_point(&p.res, true, share) {
        Ok(()) => Ok(()),
        Err(e) => {
            let msg = e.to_string();
            let _ = std::fs::create_dir_all(&p.dir);
            let _ = std::fs::write(&err_file, format!("{msg}\n"));
            Err(msg)
        }
    })
}

/// `s` as one word for bash: single-quoted, each `'` written as `'\''`.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// `s` as one argument of an `#SBATCH` line, whose parser (not a shell) takes `"..."` as
/// quotes and `\` as an escape: in double quotes, `"` and `\` escaped.
fn sbatch_quote(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', r"\\").replace('"', r#"\""#))
}

/// A path for the text of the script: lossless, or a clear error.
fn utf8_path<'a>(p: &'a Path, what: &str) -> Result<&'a str, CliError> {
    let s = p.to_str().ok_or_else(|| {
        CliError::Input(format!(
            "the {what} path {} is not valid UTF-8: move the sweep to a plainly named directory",
            p.display()
        ))
    })?;
    if s.contains(['\n', '\r']) {
        return Err(CliError::Input(format!(
            "the {what} path {s:?} holds a line break, which no SLURM script can carry: rename it"
        )));
    }
    Ok(s)
}

/// The job-array script of the sweep, and the log directory it writes to (created here, since
/// SLURM opens each task's output file before the script runs).
fn slurm_script(sweep: &Sweep, spec: &Path) -> Result<String, CliError> {
    let exe = std::env::current_exe()
        .map_err(|source| CliError::Read { path: "spherojam executable".into(), source })?;
    let spec = std::fs::canonicalize(spec)
        .map_err(|source| CliError::Read { path: spec.to_path_buf(), source })?;
    let dir = std::path::absolute(&sweep.dir).unwrap_or(sweep.dir.clone());
    let logs = dir.join("slurm-logs");
    let (exe_s, spec_s, logs_s) =
        (utf8_path(&exe, "executable")?, utf8_path(&spec, "spec")?, utf8_path(&logs, "log")?);
    std::fs::create_dir_all(&logs)
        .map_err(|source| CliError::Write { path: logs.clone(), source })?;
    let sl = &sweep.slurm;
    let cpus = sl.cpus_per_task.unwrap_or(1);
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# SLURM job array of a spherojam sweep: {} points, task k runs point k.",
        sweep.points.len()
    );
    let _ = writeln!(s, "#SBATCH --job-name=spherojam-sweep");
    let _ = writeln!(s, "#SBATCH --array=0-{}", sweep.points.len().saturating_sub(1));
    let _ = writeln!(s, "#SBATCH --cpus-per-task={cpus}");
    for (flag, v) in [
        ("time", &sl.time),
        ("mem", &sl.mem),
        ("partition", &sl.partition),
        ("account", &sl.account),
    ] {
        if let Some(v) = v {
            let _ = writeln!(s, "#SBATCH --{flag}={}", sbatch_quote(v.trim()));
        }
    }
    for line in &sl.extra {
        let _ = writeln!(s, "#SBATCH {}", line.trim());
    }
    // `%` starts a filename pattern of SLURM's; `%%` is a literal one.
    let out = format!("{}/slurm-%A_%a.out", logs_s.replace('%', "%%"));
    let _ = writeln!(s, "#SBATCH --output={}", sbatch_quote(&out));
    let _ = writeln!(s, "set -euo pipefail");
    let _ = writeln!(
        s,
        "exec {} sweep {} --task \"${{SLURM_ARRAY_TASK_ID}}\" --threads \"${{SLURM_CPUS_PER_TASK:-{cpus}}}\" --quiet",
        shell_quote(exe_s),
        shell_quote(spec_s)
    );
    Ok(s)
}

/// Runs the command.
pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    let sweep = Sweep::load(&args.spec)?;
    if args.emit_slurm {
        print!("{}", slurm_script(&sweep, &args.spec)?);
        return Ok(());
    }
    if args.status {
        return sweep.write_manifest(&[], &[]);
    }
    let task = match (&args.task, std::env::var("SLURM_ARRAY_TASK_ID")) {
        (Some(t), env) => {
            let t = if t == "slurm" {
                env.map_err(|_| {
                    CliError::Input("--task slurm needs SLURM_ARRAY_TASK_ID to be set".into())
                })?
            } else {
                t.clone()
            };
            Some(t)
        }
        (None, Ok(env)) => {
            if !args.quiet {
                eprintln!("spherojam sweep: SLURM_ARRAY_TASK_ID = {env}: running that point only");
            }
            Some(env)
        }
        (None, Err(_)) => None,
    };
    if let Some(t) = task {
        let k: usize = t
            .trim()
            .parse()
            .map_err(|_| CliError::Input(format!("--task must be a point index, got {t}")))?;
        let p = sweep.points.get(k).ok_or_else(|| {
            CliError::Input(format!(
                "--task {k} is out of range: the sweep has {} points (0..{})",
                sweep.points.len(),
                sweep.points.len().saturating_sub(1)
            ))
        })?;
        if run_state(&p.dir) == "done" {
            return Ok(());
        }
        // A SLURM task uses the CPUs allocated to it (all cores elsewhere).
        let share = args
            .threads
            .or_else(|| {
                std::env::var("SLURM_CPUS_PER_TASK").ok().and_then(|s| s.trim().parse().ok())
            })
            .unwrap_or(0);
        return match run_one(&sweep.dir, p, share) {
            Outcome::Ran(r) => r.map_err(|e| CliError::Failed(format!("point {k}: {e}"))),
            Outcome::Elsewhere => {
                if !args.quiet {
                    eprintln!("spherojam sweep: point {k} is run by another process: skipped");
                }
                Ok(())
            }
        };
    }
    let jobs = args.jobs.unwrap_or(sweep.jobs).max(1);
    // Each of the `jobs` runs at once gets its share of the cores (runs with an explicit
    // `threads` keep it).
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let share = args.threads.unwrap_or((cores / jobs).max(1));
    let todo: Vec<usize> =
        sweep.points.iter().filter(|p| run_state(&p.dir) != "done").map(|p| p.index).collect();
    if !args.quiet {
        eprintln!(
            "spherojam sweep: {} points, {} done, {} to run with {jobs} at once, in {}",
            sweep.points.len(),
            sweep.points.len() - todo.len(),
            todo.len(),
            sweep.dir.display()
        );
    }
    sweep.write_manifest(&[], &[])?;
    if todo.is_empty() {
        return Ok(());
    }
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<(usize, bool, Option<Result<(), String>>)>();
    let mut failed: Vec<(usize, String)> = Vec::new();
    let mut elsewhere: Vec<usize> = Vec::new();
    std::thread::scope(|s| {
        for _ in 0..jobs.min(todo.len()) {
            let tx = tx.clone();
            let (next, todo, sweep) = (&next, &todo, &sweep);
            s.spawn(move || {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&idx) = todo.get(k) else { break };
                    let _ = tx.send((idx, true, None));
                    let r = match run_one(&sweep.dir, &sweep.points[idx], share) {
                        Outcome::Ran(r) => Some(r),
                        Outcome::Elsewhere => None,
                    };
                    let _ = tx.send((idx, false, r));
                }
            });
        }
        drop(tx);
        let mut running: Vec<usize> = Vec::new();
        let mut finished = 0;
        for (idx, started, r) in rx {
            if started {
                running.push(idx);
            } else {
                running.retain(|&i| i != idx);
                finished += 1;
                let what = match &r {
                    Some(Ok(())) => "done".to_string(),
                    Some(Err(e)) => {
                        failed.push((idx, e.clone()));
                        format!("FAILED: {e}")
                    }
                    None => {
                        elsewhere.push(idx);
                        "skipped (run by another process)".to_string()
                    }
                };
                if !args.quiet {
                    eprintln!("spherojam sweep: [{finished}/{}] point {idx} {what}", todo.len());
                }
            }
            let _ = sweep.write_manifest(&running, &failed);
        }
    });
    sweep.write_manifest(&[], &failed)?;
    if !elsewhere.is_empty() && !args.quiet {
        eprintln!(
            "spherojam sweep: {} points left to the processes running them: {elsewhere:?}",
            elsewhere.len()
        );
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(CliError::Failed(format!(
            "{} of {} points failed (see manifest.csv in {}): first, point {}: {}",
            failed.len(),
            todo.len(),
            sweep.dir.display(),
            failed[0].0,
            failed[0].1
        )))
    }
}
