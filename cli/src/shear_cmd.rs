//! `spherojam shear`: a steady-shear run of the serial engine from the built-in defaults,
//! writing a CSV time series of the observables (every number comes from `spherojam-core`).

use crate::error::CliError;
use spherojam_core::force::{Dissipation, Model, SerialBackend};
use spherojam_core::integrate::{DEFAULT_DT, Dynamics};
use spherojam_core::neighbor::{DEFAULT_SKIN, NeighborList};
use spherojam_core::observe::Sample;
use spherojam_core::setup::{Mixture, sheared_mixture};
use spherojam_core::simulation::Simulation;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `spherojam shear`.
#[derive(Debug, clap::Args)]
pub struct ShearArgs {
    /// Number of particles (50:50 small/big, size ratio 1.4).
    #[arg(long, default_value_t = 1024)]
    n: usize,
    /// Packing fraction phi = sum V_i / V, in (0, 1).
    #[arg(long, default_value_t = 0.65)]
    phi: f64,
    /// Aspect ratio alpha = a/b (> 1 prolate, < 1 oblate), in [0.1, 10].
    #[arg(long, default_value_t = 1.3)]
    alpha: f64,
    /// Shear rate gamma_dot (1/t0).
    #[arg(long = "shear-rate", default_value_t = 1e-4)]
    shear_rate: f64,
    /// Total strain to shear to.
    #[arg(long, default_value_t = 0.2)]
    strain: f64,
    /// Time step (t0).
    #[arg(long, default_value_t = DEFAULT_DT)]
    dt: f64,
    /// Elastic constant k_e.
    #[arg(long, default_value_t = 1.0)]
    ke: f64,
    /// Dissipation constant k_d.
    #[arg(long, default_value_t = 0.5)]
    kd: f64,
    /// Dissipation: cd (contact) or rd (reservoir).
    #[arg(long, default_value = "cd")]
    dissipation: Dissipation,
    /// Dynamics: inertial or overdamped (rd only).
    #[arg(long, default_value = "inertial")]
    dynamics: Dynamics,
    /// Seed of the initial configuration.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Steps between samples.
    #[arg(long = "sample-every", default_value_t = 100)]
    sample_every: u64,
    /// Output CSV file (default: standard output). Not overwritten unless --force.
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Overwrite an existing output file.
    #[arg(long)]
    force: bool,
    /// No progress lines on standard error.
    #[arg(long)]
    quiet: bool,
}

fn bad(what: &str, range: &str, value: impl std::fmt::Display) -> CliError {
    CliError::Input(format!("--{what} must be {range}, got {value}"))
}

/// Runs the command.
pub fn run(a: &ShearArgs) -> Result<(), CliError> {
    if !(a.strain.is_finite() && a.strain >= 0.0) {
        return Err(bad("strain", ">= 0", a.strain));
    }
    if a.sample_every == 0 {
        return Err(bad("sample-every", ">= 1", 0));
    }
    if !a.shear_rate.is_finite() || a.shear_rate < 0.0 {
        return Err(bad("shear-rate", ">= 0", a.shear_rate));
    }
    let model = Model { k_e: a.ke, k_d: a.kd, dissipation: a.dissipation };
    let mix = Mixture::new(a.n, a.phi, a.alpha);
    let (sys, state) = sheared_mixture(&mix, model, a.shear_rate, a.seed)
        .map_err(|e| CliError::Input(e.to_string()))?;
    let mut sim = Simulation::new(
        sys,
        state,
        NeighborList::new(DEFAULT_SKIN),
        Box::new(SerialBackend::new()),
        a.dt,
        a.dynamics,
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    let steps =
        if a.shear_rate > 0.0 { (a.strain / (a.shear_rate * a.dt)).round() as u64 } else { 0 };
    let mut sink: Box<dyn Write> = match &a.out {
        Some(path) => {
            if path.exists() && !a.force {
                return Err(CliError::Input(format!(
                    "{} exists; pass --force to overwrite it",
                    path.display()
                )));
            }
            let f = std::fs::File::create(path)
                .map_err(|source| CliError::Write { path: path.clone(), source })?;
            Box::new(std::io::BufWriter::new(f))
        }
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let header: Vec<String> = Sample::COLUMNS.iter().map(|(n, u)| format!("{n} [{u}]")).collect();
    let write_err = |source| CliError::Write {
        path: a.out.clone().unwrap_or_else(|| "<stdout>".into()),
        source,
    };
    writeln!(sink, "{}", header.join(",")).map_err(write_err)?;
    let mut io_error = None;
    let mut write_row = |s: &Sample, sink: &mut Box<dyn Write>| {
        let row: Vec<String> = s.values().iter().map(|v| format!("{v:.10e}")).collect();
        if let Err(e) = writeln!(sink, "{}", row.join(",")) {
            io_error.get_or_insert(e);
        }
    };
    sim.run(steps, a.sample_every, |s| write_row(s, &mut sink))
        .map_err(|e| CliError::Input(e.to_string()))?;
    let last = sim.sample();
    write_row(&last, &mut sink);
    if let Some(e) = io_error {
        return Err(write_err(e));
    }
    sink.flush().map_err(write_err)
}
