//! `spherojam collapse | mapping | relaxation TABLE.csv`: the fits of `spherojam_analysis::fit`
//! on a table from `spherojam collect`, with a report on standard output, optional JSON, and
//! plots.
//!
//! Conventions (the seed's, section 1.3.1.2): `X = (phi - phi_J) gamma_dot^h` with `h < 0`,
//! `beta = (q - 1)/h`, mapping exponent `w = -h/(2q)` on the energy.
//!
//! One file per command; this module holds the options and output helpers they share.

mod collapse;
mod mapping;
mod relaxation;

pub use collapse::{CollapseArgs, run_collapse};
pub use mapping::{MappingArgs, run_mapping};
pub use relaxation::{RelaxationArgs, run_relaxation};

use crate::error::CliError;
use serde_json::json;
use spherojam_analysis::fit::{Estimate, FitStats, Window};
use spherojam_io::table::Table;
use std::path::PathBuf;

/// Options shared by the fit commands.
#[derive(Debug, clap::Args)]
pub struct FitArgs {
    /// Table from `spherojam collect`.
    pub table: PathBuf,
    /// Keep only rows with this aspect ratio (required when the table mixes several).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Smallest packing fraction used.
    #[arg(long = "phi-min")]
    pub phi_min: Option<f64>,
    /// Largest packing fraction used.
    #[arg(long = "phi-max")]
    pub phi_max: Option<f64>,
    /// Smallest shear rate used.
    #[arg(long = "gamma-min")]
    pub gamma_min: Option<f64>,
    /// Largest shear rate used.
    #[arg(long = "gamma-max")]
    pub gamma_max: Option<f64>,
    /// Resampling refits for the errors (>= 100 recommended).
    #[arg(long, default_value_t = 100)]
    pub refits: usize,
    /// Seed of the resampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the fit as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a plot here (.png or .svg).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

impl FitArgs {
    fn window(&self) -> Result<Window, CliError> {
        let pair = |name: &str,
                    lo: Option<f64>,
                    hi: Option<f64>|
         -> Result<Option<(f64, f64)>, CliError> {
            match (lo, hi) {
                (None, None) => Ok(None),
                (lo, hi) => {
                    let (lo, hi) = (lo.unwrap_or(f64::NEG_INFINITY), hi.unwrap_or(f64::INFINITY));
                    if lo.is_nan() || hi.is_nan() || lo > hi {
                        return Err(CliError::Input(format!(
                            "--{name}-min must not exceed --{name}-max"
                        )));
                    }
                    Ok(Some((lo, hi)))
                }
            }
        };
        if !(2..=1_000_000).contains(&self.refits) {
            return Err(CliError::Input(format!(
                "--refits must be in [2, 1000000], got {}",
                self.refits
            )));
        }
        Ok(Window {
            phi: pair("phi", self.phi_min, self.phi_max)?,
            gamma_dot: pair("gamma", self.gamma_min, self.gamma_max)?,
        })
    }

    /// Rows of the table kept by `--alpha` (and a check that one aspect ratio remains).
    fn rows(&self, t: &Table) -> Result<Vec<usize>, CliError> {
        // A bad plot path is refused before anything (the JSON included) is written.
        if let Some(p) = &self.plot {
            crate::plot::format_of(p)?;
        }
        let alpha = t.num("alpha")?;
        let rows: Vec<usize> = (0..alpha.len())
            .filter(|&r| self.alpha.is_none_or(|a| (alpha[r] - a).abs() < 1e-9))
            .collect();
        let mut kinds: Vec<f64> = rows.iter().map(|&r| alpha[r]).collect();
        kinds.sort_by(f64::total_cmp);
        kinds.dedup();
        if kinds.len() > 1 {
            return Err(CliError::Input(format!(
                "the table mixes aspect ratios {kinds:?}: choose one with --alpha"
            )));
        }
        if rows.is_empty() {
            return Err(CliError::Input(match self.alpha {
                Some(a) => format!("no rows with alpha = {a} in the table"),
                None => "the table has no rows".into(),
            }));
        }
        Ok(rows)
    }
}

fn est(e: &Estimate) -> serde_json::Value {
    json!({"value": e.value, "error": e.error})
}

fn stats_json(s: &FitStats) -> serde_json::Value {
    json!({"chi2": s.chi2, "dof": s.dof, "chi2_per_dof": s.chi2_per_dof, "points": s.points, "refits": s.refits, "failed_refits": s.failed_refits})
}

fn line(name: &str, e: &Estimate) -> String {
    format!("{name:<10} = {:.6} +- {:.6}\n", e.value, e.error)
}

fn fit_err(e: spherojam_analysis::fit::FitError) -> CliError {
    CliError::Input(format!("fit failed: {e}"))
}

fn write_json(path: &Option<PathBuf>, v: &serde_json::Value) -> Result<(), CliError> {
    if let Some(p) = path {
        std::fs::write(p, serde_json::to_string_pretty(v).expect("json") + "\n")
            .map_err(|source| CliError::write(p.clone(), source))?;
    }
    Ok(())
}
