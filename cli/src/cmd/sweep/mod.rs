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

mod slurm;
mod spec;

use slurm::slurm_script;
pub use slurm::{Slurm, shell_quote};
pub use spec::{Point, Sweep};

use crate::cmd::run::{run_point, run_state};
use crate::error::CliError;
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

/// An exclusive claim on a point (module doc); released when dropped or when the process
/// ends.
struct Claim(#[allow(dead_code)] std::fs::File);

/// Claims point `index` of the sweep in `dir`: `None` when another process holds it.
fn claim(dir: &Path, index: usize) -> Result<Option<Claim>, CliError> {
    let claims = dir.join(".claims");
    std::fs::create_dir_all(&claims).map_err(|source| CliError::write(claims.clone(), source))?;
    let path = claims.join(format!("p{index:04}.lock"));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|source| CliError::write(path.clone(), source))?;
    match file.try_lock() {
        Ok(()) => Ok(Some(Claim(file))),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
        Err(std::fs::TryLockError::Error(source)) => Err(CliError::write(path, source)),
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
