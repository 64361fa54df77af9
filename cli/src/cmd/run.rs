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
use indicatif::{ProgressBar, ProgressStyle};
use spherojam_backends::BackendKind;
use spherojam_core::NeighborList;
use spherojam_core::Sample;
use spherojam_core::Simulation;
use spherojam_core::sheared_mixture;
use spherojam_core::{SerialBackend, System};
use spherojam_io::checkpoint::{self, Checkpoint};
use spherojam_io::gsd::Trajectory;
use spherojam_io::per_particle::{CONTACTS, CONTACTS_HEADER, PerParticle};
use spherojam_io::summary::SUMMARY;
use spherojam_io::table::{LastLine, TIMESERIES, TimeSeries};
use spherojam_io::xyz;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Files of a run directory.
pub const RUN_TOML: &str = "run.toml";
/// Time series.
/// Snapshots.
pub const SNAPSHOTS: &str = "snapshots.xyz";
/// Summary.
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

/// The instruction set the binary was compiled for.
pub fn instruction_set() -> &'static str {
    if cfg!(target_feature = "avx512f") {
        "avx512f"
    } else if cfg!(target_feature = "avx2") {
        "avx2"
    } else if cfg!(target_feature = "sse4.2") {
        "sse4.2"
    } else if cfg!(target_arch = "x86_64") {
        "x86-64 baseline (sse2)"
    } else if cfg!(target_arch = "aarch64") {
        "aarch64 neon"
    } else {
        "portable"
    }
}

fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86400, secs % 86400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

/// The protocol of a run.toml that spherojam wrote: its `protocol` key, or for files written
/// before the key existed the first line (`# spherojam shear run: ...`, see [`run_toml`]);
/// `None` for any other file.
pub fn run_protocol(text: &str, cfg: &RunConfig) -> Option<Protocol> {
    let named =
        |name: &str| [Protocol::Shear, Protocol::Relax].into_iter().find(|p| p.name() == name);
    if !text.starts_with("# spherojam ") {
        return None;
    }
    match &cfg.protocol {
        Some(p) => named(p),
        None => [Protocol::Shear, Protocol::Relax]
            .into_iter()
            .find(|p| text.starts_with(&format!("# spherojam {} run", p.name()))),
    }
}

fn run_toml(res: &Resolved, backend: &str) -> String {
    let body = toml::to_string(&res.config).expect("config serialises");
    format!(
        "# spherojam {} run: rerun with `spherojam {} --config run.toml --out NEW_DIR`\n# program = \"spherojam {}\"\n# backend = \"{backend}\"\n# instruction_set = \"{}\"\n# started = \"{}\"\n{body}",
        res.protocol.name(),
        res.protocol.name(),
        env!("CARGO_PKG_VERSION"),
        instruction_set(),
        utc_now()
    )
}

fn werr(path: &Path) -> impl Fn(std::io::Error) -> CliError + use<> {
    let path = path.to_path_buf();
    move |source| CliError::write(path.clone(), source)
}

fn open_append(path: &Path, len: u64) -> Result<BufWriter<File>, CliError> {
    let f = OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|source| CliError::read(path.to_path_buf(), source))?;
    let have = f.metadata().map_err(werr(path))?.len();
    if have < len {
        return Err(CliError::Input(format!(
            "{} is shorter ({have} bytes) than at the last checkpoint ({len} bytes): the output was truncated; rerun with --force",
            path.display()
        )));
    }
    f.set_len(len).map_err(werr(path))?;
    let mut f = f;
    std::io::Seek::seek(&mut f, std::io::SeekFrom::End(0)).map_err(werr(path))?;
    Ok(BufWriter::new(f))
}

/// Progress reporting: a bar on a terminal, plain lines otherwise, nothing with `--quiet`.
struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    total: u64,
    started: Instant,
    last_line: Instant,
    start_step: u64,
}

impl Progress {
    fn new(quiet: bool, total: u64, start_step: u64) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = (!quiet && tty).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template("{bar:30} {pos}/{len} steps {msg} ETA {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.set_position(start_step);
            b
        });
        Progress {
            bar,
            plain: !quiet && !tty,
            total,
            started: Instant::now(),
            last_line: Instant::now(),
            start_step,
        }
    }

    fn update(&mut self, step: u64, strain: f64, p: f64) {
        let rate = (step - self.start_step) as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        if let Some(b) = &self.bar {
            b.set_position(step.min(self.total));
            b.set_message(format!("strain {strain:.4} | {rate:.0} steps/s | p {p:.3e}"));
        } else if self.plain && self.last_line.elapsed().as_secs_f64() >= 30.0 {
            self.last_line = Instant::now();
            let eta = self.total.saturating_sub(step) as f64 / rate.max(1e-9);
            eprintln!(
                "spherojam: step {step}/{} strain {strain:.4} {rate:.0} steps/s p {p:.3e} ETA {eta:.0} s",
                self.total
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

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

/// The output files of a run directory, open for appending: the time series, the snapshots and,
/// on request, the GSD trajectory and the contact table.
struct Outputs {
    dir: PathBuf,
    ts: BufWriter<File>,
    sn: BufWriter<File>,
    traj: Option<Trajectory>,
    contacts: Option<BufWriter<File>>,
    per_particle: bool,
}

impl Outputs {
    /// Creates the files of a new run (with their headers).
    fn create(dir: &Path, c: &RunConfig) -> Result<Outputs, CliError> {
        let create = |name: &str| {
            let path = dir.join(name);
            File::create(&path).map(BufWriter::new).map_err(werr(&path))
        };
        let mut ts = create(TIMESERIES)?;
        TimeSeries::write_header(&mut ts).map_err(werr(&dir.join(TIMESERIES)))?;
        let traj = match c.gsd {
            true => Some(Trajectory::create(&dir.join(spherojam_io::gsd::FILE), c.per_particle)?),
            false => None,
        };
        let contacts = match c.per_particle {
            true => {
                let mut f = create(CONTACTS)?;
                writeln!(f, "{CONTACTS_HEADER}").map_err(werr(&dir.join(CONTACTS)))?;
                Some(f)
            }
            false => None,
        };
        let sn = create(SNAPSHOTS)?;
        Ok(Outputs { dir: dir.into(), ts, sn, traj, contacts, per_particle: c.per_particle })
    }

    /// Opens the files of a run resumed from `ck`, cut to the lengths it recorded; `sim`
    /// (at the checkpoint's system) checks the GSD trajectory's frames.
    fn resume(
        dir: &Path,
        c: &RunConfig,
        ck: &Checkpoint,
        sim: &Simulation,
    ) -> Result<Outputs, CliError> {
        let ts = open_append(&dir.join(TIMESERIES), ck.timeseries_len)?;
        let sn = open_append(&dir.join(SNAPSHOTS), ck.snapshots_len)?;
        let traj = match c.gsd {
            true => Some(Trajectory::resume(
                &dir.join(spherojam_io::gsd::FILE),
                ck.trajectory_len,
                &sim.sys,
                &sim.state,
                c.per_particle,
            )?),
            false => None,
        };
        let contacts = match c.per_particle {
            true => Some(open_append(&dir.join(CONTACTS), ck.contacts_len)?),
            false => None,
        };
        Ok(Outputs { dir: dir.into(), ts, sn, traj, contacts, per_particle: c.per_particle })
    }

    fn err(&self, name: &str) -> impl Fn(std::io::Error) -> CliError + use<> {
        werr(&self.dir.join(name))
    }

    /// Flushes every file; with `sync`, also to disk.
    fn flush(&mut self, sync: bool) -> Result<(), CliError> {
        let (e_ts, e_sn, e_ct) = (self.err(TIMESERIES), self.err(SNAPSHOTS), self.err(CONTACTS));
        self.ts.flush().map_err(&e_ts)?;
        self.sn.flush().map_err(&e_sn)?;
        if sync {
            self.ts.get_ref().sync_data().map_err(&e_ts)?;
            self.sn.get_ref().sync_data().map_err(&e_sn)?;
        }
        if let Some(t) = &self.traj
            && sync
        {
            t.sync()?;
        }
        if let Some(f) = &mut self.contacts {
            f.flush().map_err(&e_ct)?;
            if sync {
                f.get_ref().sync_data().map_err(&e_ct)?;
            }
        }
        Ok(())
    }

    /// Byte lengths of (time series, snapshots, trajectory frames, contacts) as written so far
    /// (call after [`Outputs::flush`]).
    fn lengths(&self) -> Result<(u64, u64, u64, u64), CliError> {
        let len = |f: &BufWriter<File>, name: &str| {
            f.get_ref().metadata().map(|m| m.len()).map_err(self.err(name))
        };
        let contacts = match &self.contacts {
            Some(f) => len(f, CONTACTS)?,
            None => 0,
        };
        let traj = self.traj.as_ref().map_or(0, Trajectory::data_end);
        Ok((len(&self.ts, TIMESERIES)?, len(&self.sn, SNAPSHOTS)?, traj, contacts))
    }

    /// A checkpoint of `sim` with the given file lengths.
    fn checkpoint(
        config_toml: &str,
        (ts, sn, traj, contacts): (u64, u64, u64, u64),
        finished: bool,
        sim: &Simulation,
    ) -> Checkpoint {
        Checkpoint {
            config_toml: config_toml.into(),
            timeseries_len: ts,
            snapshots_len: sn,
            trajectory_len: traj,
            contacts_len: contacts,
            finished,
            snap: sim.snapshot(),
        }
    }

    /// Writes one sample row.
    fn sample(&mut self, s: &Sample) -> Result<(), CliError> {
        TimeSeries::write_row(&mut self.ts, s).map_err(self.err(TIMESERIES))
    }

    /// Writes the present state as a snapshot frame (and GSD frame and contact rows).
    fn snapshot(&mut self, sim: &mut Simulation) -> Result<(), CliError> {
        let extra = self.per_particle.then(|| PerParticle::of(sim));
        let (step, time) = (sim.step, sim.time);
        let frame = xyz::frame(&sim.sys, &sim.state, time, step, extra.as_ref());
        self.sn.write_all(frame.as_bytes()).map_err(self.err(SNAPSHOTS))?;
        if let Some(t) = &mut self.traj {
            t.append(&sim.sys, &sim.state, step, time, extra.as_ref())?;
        }
        if let (Some(f), Some(e)) = (&mut self.contacts, &extra) {
            let e_ct = werr(&self.dir.join(CONTACTS));
            f.write_all(e.contact_rows(step).as_bytes()).map_err(e_ct)?;
        }
        Ok(())
    }
}

/// The simulation of a run at its start: the random state of its seed, or its `init` state.
fn simulation(res: &Resolved) -> Result<Simulation, CliError> {
    let c = &res.config;
    let (sys, state) = match &res.init {
        Some(init) => {
            let (species, _, _) =
                res.mixture.build(c.shear_rate).map_err(|e| CliError::Input(e.to_string()))?;
            let boxx = init.boxx(c.shear_rate)?;
            let state = init.start(&boxx);
            (System { species, boxx, model: res.model }, state)
        }
        None => sheared_mixture(&res.mixture, res.model, c.shear_rate, c.seed)
            .map_err(|e| CliError::Input(e.to_string()))?,
    };
    Simulation::new(
        sys,
        state,
        NeighborList::new(c.skin),
        Box::new(SerialBackend::new()),
        c.dt,
        res.dynamics,
    )
    .map_err(|e| CliError::Input(e.to_string()))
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
    let fail = |e: spherojam_core::SimError| {
        CliError::Input(format!("{e}; the last good checkpoint is in {}", dir.display()))
    };
    loop {
        let step = sim.step;
        let due = match res.checkpoint {
            CheckpointEvery::Steps(k) => step % k == 0,
            CheckpointEvery::Wall(d) => last_ck_time.elapsed() >= d,
        };
        if (due || first) && !(first && step == last_ck_step && step != 0) {
            out.flush(true)?;
            let ck = Outputs::checkpoint(&config_toml, out.lengths()?, false, &sim);
            checkpoint::save(dir, &ck)?;
            last_ck_step = step;
            last_ck_time = Instant::now();
        }
        first = false;
        if relax && step == shear_steps && sim.sys.boxx.shear_rate != 0.0 {
            sim.stop_shear();
        }
        let mut stop = step >= max_steps;
        if stop && step % c.sample_every != 0 {
            out.ts.flush().map_err(out.err(TIMESERIES))?;
            ts_base = out.lengths()?.0;
        }
        if step % c.sample_every == 0 || stop {
            let s = sim.sample();
            out.sample(&s)?;
            progress.update(step, s.strain, s.p());
            if relax && step > shear_steps && (s.p() < c.relax_p_stop || !s.p().is_finite()) {
                stop = true;
            }
        }
        if c.snapshot_every > 0 && step % c.snapshot_every == 0 {
            out.snapshot(&mut sim)?;
        }
        if stop {
            break;
        }
        sim.step().map_err(fail)?;
    }
    // The final state as the last frame (unless it was just written); the lengths without the
    // closing row and frame that a longer run would not have written here (an extension cuts
    // them off).
    out.flush(false)?;
    let (_, sn_base, traj_base, ct_base) = out.lengths()?;
    if c.snapshot_every == 0 || sim.step % c.snapshot_every != 0 {
        out.snapshot(&mut sim)?;
    }
    out.flush(false)?;
    if let Some(t) = &out.traj {
        t.sync()?;
    }
    progress.finish();
    let ts_len = out.lengths()?.0;
    let lengths = (if ts_base > 0 { ts_base } else { ts_len }, sn_base, traj_base, ct_base);
    let ck = Outputs::checkpoint(&config_toml, lengths, true, &sim);
    checkpoint::save(dir, &ck)?;
    write_summary(res, dir)?;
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

/// Installs the configured backend; `auto` times force evaluations of the run's own state
/// with each compiled backend (the median of three to seven, after three to warm up) and
/// keeps the fastest. Backends are bit-identical, so the
/// choice changes speed only, never results.
pub fn choose_backend(
    sim: &mut Simulation,
    name: &str,
    threads: usize,
    quiet: bool,
) -> &'static str {
    let kind = if name == "auto" {
        let mut best: Option<(BackendKind, f64)> = None;
        let mut report = Vec::new();
        for kind in BackendKind::all() {
            sim.set_backend(kind.make(threads));
            // Three evaluations wake the pool's threads and fill the buffers; then the median
            // of three to seven, timed one by one (seven unless that takes over 30 ms), so that
            // one preempted or cold evaluation does not decide.
            // Timed where the steps run (on the pool's thread for the rayon backends).
            let mut times = sim.on_entry(|sim| {
                let mut times = Vec::new();
                let start = Instant::now();
                for k in 0.. {
                    let timed = times.len();
                    if timed >= 7 || (timed >= 3 && start.elapsed().as_secs_f64() > 0.03) {
                        break;
                    }
                    let t = Instant::now();
                    sim.invalidate_forces();
                    let _ = sim.forces();
                    if k >= 3 {
                        times.push(t.elapsed().as_secs_f64());
                    }
                }
                times
            });
            times.sort_by(f64::total_cmp);
            let per = times[times.len() / 2];
            report.push(format!("{} {:.3} ms", kind.name(), 1e3 * per));
            if best.is_none_or(|(_, b)| per < b) {
                best = Some((kind, per));
            }
        }
        let kind = best.map(|b| b.0).unwrap_or(BackendKind::Serial);
        if !quiet {
            eprintln!(
                "spherojam: backend auto chose {} (per force evaluation: {})",
                kind.name(),
                report.join(", ")
            );
        }
        kind
    } else {
        name.parse().unwrap_or(BackendKind::Serial)
    };
    sim.set_backend(kind.make(threads));
    kind.name()
}

fn write_summary(res: &Resolved, dir: &Path) -> Result<(), CliError> {
    let c = &res.config;
    let table = TimeSeries::read(&dir.join(TIMESERIES), LastLine::Strict)?;
    let fit = (res.protocol == Protocol::Relax).then_some((c.fit_p_min, c.fit_p_max));
    let summary = summarize(&table, res.protocol.name(), c.transient.unwrap_or(0.0), fit);
    Ok(checkpoint::write_atomic(dir, SUMMARY, summary.to_text().as_bytes())?)
}
