//! The run driver of `spherojam shear` and `spherojam relax`: one directory per run with
//! `run.toml`, `timeseries.csv`, `snapshots.xyz`, `summary.json` and checkpoints; resumable
//! with `--resume DIR` to byte-identical outputs.
//!
//! Order of work at each step boundary (so that a resumed run repeats exactly what the
//! uninterrupted one did): checkpoint if due (with the output lengths at that moment), start
//! the relaxation if this is its first step, sample, snapshot, check the stop conditions,
//! step.

use crate::config::{CheckpointEvery, Protocol, Resolved, RunArgs, RunConfig, parse_config};
use crate::error::CliError;
use crate::summary::summarize;
use spherojam_core::NeighborList;
use spherojam_core::Simulation;
use spherojam_core::sheared_mixture;
use spherojam_core::{SerialBackend, System};
use spherojam_io::checkpoint::{self, Checkpoint};
use spherojam_io::per_particle::CONTACTS;
use spherojam_io::summary::SUMMARY;
use spherojam_io::table::{LastLine, TIMESERIES, TimeSeries};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

mod backend;
mod meta;
mod outputs;

pub use backend::choose_backend;
use meta::run_toml;
pub use meta::{instruction_set, run_protocol};
use outputs::{Outputs, Progress, werr};

/// Most steps run in one batch ([`Simulation::steps`]): between batches the loop checks the
/// wall-clock checkpoint interval, so this bounds how late a checkpoint can be (about 0.3 s
/// at N = 16384 on two threads, 2 ms at N = 64).
const MAX_BATCH: u64 = 100;

/// The run's configuration, the file `--config` and `--resume` read.
pub const RUN_TOML: &str = "run.toml";
/// The snapshots (extended XYZ).
pub const SNAPSHOTS: &str = "snapshots.xyz";
/// Every file spherojam writes into a run directory (what `--force` may replace).
const OURS: [&str; 8] = [
    RUN_TOML,
    TIMESERIES,
    SNAPSHOTS,
    SUMMARY,
    checkpoint::LATEST,
    checkpoint::PREVIOUS,
    spherojam_io::gsd::FILE,
    CONTACTS,
];

/// `spherojam shear` / `spherojam relax`.
pub fn run(protocol: Protocol, args: &RunArgs) -> Result<(), CliError> {
    let (res, dir, resume) = match &args.resume {
        Some(dir) => {
            let path = dir.join(RUN_TOML);
            let text = std::fs::read_to_string(&path)
                .map_err(|source| CliError::read(path.clone(), source))?;
            let other = if protocol == Protocol::Shear { Protocol::Relax } else { Protocol::Shear };
            let cfg: RunConfig = parse_config(&text, &path.display().to_string())?;
            if run_protocol(&text, &cfg) == Some(other) {
                return Err(CliError::Input(format!(
                    "{} is a {} run: resume it with `spherojam {} --resume {}`",
                    dir.display(),
                    other.name(),
                    other.name(),
                    dir.display()
                )));
            }
            // Run directories of earlier versions have no protocol key.
            let cfg = RunConfig { protocol: Some(protocol.name().into()), ..cfg };
            let mut res = cfg.validate(protocol)?;
            res.out = dir.clone();
            let ck = load_matching(&res, dir)?;
            if args.strain.is_some() || args.transient.is_some() {
                let res = extended(&res, args, dir)?;
                return execute(&res, dir, Some(ck), args.quiet, 0, true);
            }
            (res, dir.clone(), Some(ck))
        }
        None => {
            let res = args.resolve()?.validate(protocol)?;
            let dir = res.out.clone();
            check_init(&res)?;
            prepare_dir(&dir, args.force)?;
            (res, dir, None)
        }
    };
    execute(&res, &dir, resume, args.quiet, 0, false)
}

/// The configuration of the shear run `res` extended to `--strain X`: what a run given X
/// from the start would have had (its transient a fifth of X if it was a fifth of the old
/// strain, unless `--transient` says otherwise).
fn extended(res: &Resolved, args: &RunArgs, dir: &Path) -> Result<Resolved, CliError> {
    let d = dir.display();
    let old = &res.config;
    if res.protocol != Protocol::Shear {
        return Err(CliError::Input(format!(
            "{d} is a relax run: only shear runs are extended (branch a new run with --init {d})"
        )));
    }
    let (Some(x), Some(s)) = (args.strain, old.strain) else {
        return Err(CliError::Input(format!(
            "extend {d} with --strain X larger than its strain (runs given a number of steps are not extended)"
        )));
    };
    if x.partial_cmp(&s) != Some(std::cmp::Ordering::Greater) {
        return Err(CliError::Input(format!(
            "--strain {x} does not extend {d}: give a strain larger than its {s}"
        )));
    }
    let total = |r: &Resolved| r.shear_steps as f64 * r.config.shear_rate * r.config.dt;
    let was_default = old.transient == Some(0.2 * total(res));
    let transient = match args.transient {
        Some(t) => Some(t),
        None if was_default => None,
        None => old.transient,
    };
    let cfg = RunConfig { strain: Some(x), transient, ..old.clone() };
    let mut new = cfg.validate(Protocol::Shear)?;
    new.out = dir.to_path_buf();
    Ok(new)
}

/// The newest checkpoint of `dir`, checked against the configuration.
fn load_matching(res: &Resolved, dir: &Path) -> Result<Checkpoint, CliError> {
    let ck = checkpoint::load(dir)?;
    let mut old =
        parse_config(&ck.config_toml, &dir.join(checkpoint::LATEST).display().to_string())?;
    // Checkpoints written before run.toml had a protocol key.
    if old.protocol.is_none() {
        old.protocol.clone_from(&res.config.protocol);
    }
    if old != res.config {
        return Err(CliError::Input(format!(
            "{} does not match the configuration in its checkpoint: was run.toml edited? Restore it or rerun with --force",
            dir.join(RUN_TOML).display()
        )));
    }
    Ok(ck)
}

/// Runs one point of a sweep in `res.out`: resumes it from its checkpoint if it has one, else
/// starts it afresh (replacing partial files of a run killed before its first checkpoint).
/// `share`: the threads this run may use when its configuration says `threads = 0` (all
/// cores), so that runs side by side do not oversubscribe the machine (0: all cores).
pub fn run_point(res: &Resolved, quiet: bool, share: usize) -> Result<(), CliError> {
    let dir = &res.out;
    let has_ck = dir.join(checkpoint::LATEST).exists() || dir.join(checkpoint::PREVIOUS).exists();
    if has_ck && dir.join(RUN_TOML).exists() {
        let ck = load_matching(res, dir)?;
        execute(res, dir, Some(ck), quiet, share, false)
    } else {
        check_init(res)?;
        prepare_dir(dir, true)?;
        execute(res, dir, None, quiet, share, false)
    }
}

/// The state of a run directory, for manifests.
pub fn run_state(dir: &Path) -> &'static str {
    if dir.join(SUMMARY).exists() {
        "done"
    } else if dir.join(checkpoint::LATEST).exists() || dir.join(checkpoint::PREVIOUS).exists() {
        "interrupted"
    } else {
        "pending"
    }
}

fn prepare_dir(dir: &Path, force: bool) -> Result<(), CliError> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(CliError::Input(format!(
                "{} exists and is not a directory",
                dir.display()
            )));
        }
        let used = OURS.iter().any(|f| dir.join(f).exists());
        if used && !force {
            return Err(CliError::Input(format!(
                "run directory {} already holds a run: pass --force to replace it, --resume {} to continue it, or --out another directory",
                dir.display(),
                dir.display()
            )));
        }
        for f in OURS {
            let p = dir.join(f);
            if p.exists() {
                std::fs::remove_file(&p).map_err(werr(&p))?;
            }
        }
    }
    // A directory that cannot be made is a bad `--out` (exit 2), not a failed write.
    std::fs::create_dir_all(dir).map_err(|e| {
        CliError::Input(format!(
            "cannot create run directory {}: {e} (pass --out a directory you can write)",
            dir.display()
        ))
    })
}

/// The simulation of a run at its start: the random state of its seed, or its `init` state.
fn simulation(res: &Resolved) -> Result<Simulation, CliError> {
    let c = &res.config;
    let (sys, state) = match &res.init {
        Some(init) => {
            let (species, _, _) = res.mixture.build(c.shear_rate)?;
            let boxx = init.boxx(c.shear_rate)?;
            let state = init.start(&boxx);
            (System { species, boxx, model: res.model }, state)
        }
        None => sheared_mixture(&res.mixture, res.model, c.shear_rate, c.seed)?,
    };
    Simulation::new(
        sys,
        state,
        NeighborList::new(c.skin),
        Box::new(SerialBackend::new()),
        c.dt,
        res.dynamics,
    )
    .map_err(CliError::from)
}

/// Refuses an `init` state with a pair beyond the overlap guard (before anything is written).
fn check_init(res: &Resolved) -> Result<(), CliError> {
    let Some(init) = &res.init else { return Ok(()) };
    let mut sim = simulation(res)?;
    let (_, t) = sim.forces();
    if t.max_overlap > 1.0 - spherojam_core::MIN_MU {
        let (i, j) = t.deepest_pair;
        return Err(CliError::Input(format!(
            "init: {}: particles {i} and {j} overlap too deeply (mu = {:.3e}) for soft spheroids of this run's sizes: check alpha and size_ratio",
            init.source.display(),
            1.0 - t.max_overlap
        )));
    }
    Ok(())
}

/// Runs (or continues) the run `res` in `dir`. `extend`: `resume` is the final checkpoint of
/// a shear run that `res` takes to a larger strain; its closing row and frame (which a longer
/// run does not write) are cut off and it goes on.
fn execute(
    res: &Resolved,
    dir: &Path,
    resume: Option<Checkpoint>,
    quiet: bool,
    share: usize,
    extend: bool,
) -> Result<(), CliError> {
    let c = &res.config;
    // Threads change the speed only, never the results, so they are not part of run.toml's
    // configuration when shared out by a sweep.
    let threads = if c.threads == 0 { share } else { c.threads };
    let mut sim = simulation(res)?;
    let backend = choose_backend(&mut sim, &c.backend, threads, quiet);
    let config_toml = toml::to_string(&res.config).expect("config serialises");
    let mut out = match resume {
        Some(mut ck) => {
            ck.check_fits(sim.state.len(), sim.sys.species.species.len(), dir)?;
            if extend {
                // In an order that a kill at any point leaves resumable: without the summary
                // the old run is "interrupted" (its finished checkpoint rewrites the summary);
                // then the new configuration in the checkpoint, then in run.toml.
                let summary = dir.join(SUMMARY);
                if summary.exists() {
                    std::fs::remove_file(&summary).map_err(werr(&summary))?;
                }
                ck.finished = false;
                ck.config_toml = config_toml.clone();
                checkpoint::save(dir, &ck)?;
                std::fs::write(dir.join(RUN_TOML), run_toml(res, backend))
                    .map_err(werr(&dir.join(RUN_TOML)))?;
            }
            if ck.finished {
                // Killed after the last checkpoint: only the summary may be missing.
                if !dir.join(SUMMARY).exists() {
                    write_summary(res, dir)?;
                }
                if !quiet {
                    eprintln!("spherojam: run in {} is complete", dir.display());
                }
                return Ok(());
            }
            let out = Outputs::resume(dir, c, &ck, &sim)?;
            sim.restore(ck.snap);
            out
        }
        None => {
            std::fs::write(dir.join(RUN_TOML), run_toml(res, backend))
                .map_err(werr(&dir.join(RUN_TOML)))?;
            Outputs::create(dir, c)?
        }
    };
    drive(res, dir, &mut sim, &mut out, &config_toml, quiet)?;
    if !quiet {
        eprintln!(
            "spherojam: {} run finished at step {} (strain {:.4}); results in {}",
            res.protocol.name(),
            sim.step,
            sim.sys.boxx.strain(),
            dir.display()
        );
    }
    Ok(())
}

/// The run loop from `sim`'s step to the end of the protocol: checkpoints, samples, snapshots
/// and the stop of the drive at their steps, the steps between them in batches; then the final
/// frame, the finished checkpoint and the summary.
fn drive(
    res: &Resolved,
    dir: &Path,
    sim: &mut Simulation,
    out: &mut Outputs,
    config_toml: &str,
    quiet: bool,
) -> Result<(), CliError> {
    let c = &res.config;
    let relax = res.protocol == Protocol::Relax;
    let shear_steps = res.shear_steps;
    let max_steps =
        if relax { shear_steps + (c.relax_time_max / c.dt).ceil() as u64 } else { shear_steps };
    // Observables are read at multiples of sample_every and at the last step only.
    sim.set_sampling(c.sample_every, max_steps);
    let mut progress = Progress::new(quiet, max_steps, sim.step);
    let mut last_ck_step = sim.step;
    let mut last_ck_time = Instant::now();
    let mut first = true;
    // Length of timeseries.csv before a closing row off the sampling schedule (0: none).
    let mut ts_base = 0;
    let fail = |source| CliError::Stopped { source, dir: dir.to_path_buf() };
    loop {
        let step = sim.step;
        let due = match res.checkpoint {
            CheckpointEvery::Steps(k) => step.is_multiple_of(k),
            CheckpointEvery::Wall(d) => last_ck_time.elapsed() >= d,
        };
        if (due || first) && !(first && step == last_ck_step && step != 0) {
            out.flush(true)?;
            let ck = Outputs::checkpoint(config_toml, out.lengths()?, false, sim);
            checkpoint::save(dir, &ck)?;
            last_ck_step = step;
            last_ck_time = Instant::now();
        }
        first = false;
        if relax && step == shear_steps && sim.sys.boxx.shear_rate != 0.0 {
            sim.stop_shear();
        }
        let mut stop = step >= max_steps;
        if stop && !step.is_multiple_of(c.sample_every) {
            out.ts.flush().map_err(out.err(TIMESERIES))?;
            ts_base = out.lengths()?.0;
        }
        if step.is_multiple_of(c.sample_every) || stop {
            let s = sim.sample();
            out.sample(&s)?;
            progress.update(step, s.strain, s.p());
            if relax && step > shear_steps && (s.p() < c.relax_p_stop || !s.p().is_finite()) {
                stop = true;
            }
        }
        if c.snapshot_every > 0 && step.is_multiple_of(c.snapshot_every) {
            out.snapshot(sim)?;
        }
        if stop {
            break;
        }
        // The steps up to the next one this loop acts on, in one batch.
        let until = |every: u64| if every > 0 { step + every - step % every } else { u64::MAX };
        let mut next = until(c.sample_every).min(until(c.snapshot_every)).min(max_steps);
        if let CheckpointEvery::Steps(k) = res.checkpoint {
            next = next.min(until(k));
        }
        if relax && step < shear_steps {
            next = next.min(shear_steps);
        }
        sim.steps(next.min(step + MAX_BATCH) - step).map_err(fail)?;
    }
    // The final state as the last frame (unless it was just written); the lengths without the
    // closing row and frame that a longer run would not have written here (an extension cuts
    // them off).
    out.flush(false)?;
    let (_, sn_base, traj_base, ct_base) = out.lengths()?;
    if c.snapshot_every == 0 || !sim.step.is_multiple_of(c.snapshot_every) {
        out.snapshot(sim)?;
    }
    out.flush(false)?;
    if let Some(t) = &out.traj {
        t.sync()?;
    }
    progress.finish();
    let ts_len = out.lengths()?.0;
    let lengths = (if ts_base > 0 { ts_base } else { ts_len }, sn_base, traj_base, ct_base);
    let ck = Outputs::checkpoint(config_toml, lengths, true, sim);
    checkpoint::save(dir, &ck)?;
    write_summary(res, dir)
}

fn write_summary(res: &Resolved, dir: &Path) -> Result<(), CliError> {
    let c = &res.config;
    let table = TimeSeries::read(&dir.join(TIMESERIES), LastLine::Strict)?;
    let fit = (res.protocol == Protocol::Relax).then_some((c.fit_p_min, c.fit_p_max));
    let summary = summarize(&table, res.protocol.name(), c.transient.unwrap_or(0.0), fit);
    Ok(checkpoint::write_atomic(dir, SUMMARY, summary.to_text().as_bytes())?)
}
