//! The output files of a run directory, opened for a new run or reopened at a checkpoint's
//! lengths for a resumed one, and the progress report.

use super::SNAPSHOTS;
use crate::config::RunConfig;
use crate::error::CliError;
use indicatif::{ProgressBar, ProgressStyle};
use spherojam_core::Sample;
use spherojam_core::Simulation;
use spherojam_io::checkpoint::Checkpoint;
use spherojam_io::gsd::Trajectory;
use spherojam_io::per_particle::{CONTACTS, CONTACTS_HEADER, PerParticle};
use spherojam_io::table::{TIMESERIES, TimeSeries};
use spherojam_io::xyz;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The error of writing `path`.
pub(super) fn werr(path: &Path) -> impl Fn(std::io::Error) -> CliError + use<> {
    let path = path.to_path_buf();
    move |source| CliError::write(path.clone(), source)
}

/// `path` cut back to the `len` bytes it had at the last checkpoint, open for appending (an
/// error if it is shorter: the output was truncated).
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
pub(super) struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    total: u64,
    started: Instant,
    last_line: Instant,
    start_step: u64,
}

impl Progress {
    pub(super) fn new(quiet: bool, total: u64, start_step: u64) -> Self {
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

    pub(super) fn update(&mut self, step: u64, strain: f64, p: f64) {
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

    pub(super) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// The output files of a run directory, open for appending: the time series, the snapshots and,
/// on request, the GSD trajectory and the contact table.
pub(super) struct Outputs {
    pub(super) dir: PathBuf,
    pub(super) ts: BufWriter<File>,
    pub(super) sn: BufWriter<File>,
    pub(super) traj: Option<Trajectory>,
    pub(super) contacts: Option<BufWriter<File>>,
    pub(super) per_particle: bool,
}

impl Outputs {
    /// Creates the files of a new run (with their headers).
    pub(super) fn create(dir: &Path, c: &RunConfig) -> Result<Outputs, CliError> {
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
    pub(super) fn resume(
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

    pub(super) fn err(&self, name: &str) -> impl Fn(std::io::Error) -> CliError + use<> {
        werr(&self.dir.join(name))
    }

    /// Flushes every file; with `sync`, also to disk.
    pub(super) fn flush(&mut self, sync: bool) -> Result<(), CliError> {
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
    pub(super) fn lengths(&self) -> Result<(u64, u64, u64, u64), CliError> {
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
    pub(super) fn checkpoint(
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
    pub(super) fn sample(&mut self, s: &Sample) -> Result<(), CliError> {
        TimeSeries::write_row(&mut self.ts, s).map_err(self.err(TIMESERIES))
    }

    /// Writes the present state as a snapshot frame (and GSD frame and contact rows).
    pub(super) fn snapshot(&mut self, sim: &mut Simulation) -> Result<(), CliError> {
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
