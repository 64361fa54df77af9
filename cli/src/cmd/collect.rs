//! `spherojam collect SWEEP_DIR... -o table.csv`: one row per run directory with its
//! parameters and every summary mean and error, for pandas and for the fits.

use crate::cmd::run::{RUN_TOML, run_protocol};
use crate::config::{RunConfig, parse_config};
use crate::error::CliError;
use spherojam_io::summary::{SUMMARY, Summary};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `spherojam collect`.
#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    /// Sweep directories or run directories.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output table (default: standard output).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

/// Steady-state quantities of `summary.json`, in table order.
pub const QUANTITIES: [&str; 15] = [
    "p",
    "sigma",
    "energy",
    "z",
    "z_nr",
    "o_flow",
    "o_gradient",
    "o_vorticity",
    "S2",
    "eta_p",
    "B_p",
    "friction",
    "p_el_over_p",
    "p2_contacts",
    "rotation_rate",
];

/// Header of the table.
pub fn header() -> String {
    let mut h =
        String::from("dir,protocol,n,phi,alpha,shear_rate,seed,ke,kd,dissipation,dynamics,dt");
    for q in QUANTITIES.iter() {
        let _ = write!(h, ",{q},{q}_err");
    }
    h.push_str(",samples,tau,tau_err,tau_diss,tau_diss_err");
    h
}

fn run_dirs(root: &Path) -> Result<Vec<PathBuf>, CliError> {
    if root.join(RUN_TOML).exists() {
        return Ok(vec![root.to_path_buf()]);
    }
    // A sweep directory: exactly the points of its manifest (stale run directories of an
    // earlier spec are left out).
    let manifest = root.join("manifest.csv");
    if manifest.exists() {
        let text = std::fs::read_to_string(&manifest)
            .map_err(|source| CliError::read(manifest.clone(), source))?;
        return Ok(text
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(1))
            .map(|d| root.join(d))
            .collect());
    }
    let rd =
        std::fs::read_dir(root).map_err(|source| CliError::read(root.to_path_buf(), source))?;
    let mut out: Vec<PathBuf> =
        rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.join(RUN_TOML).exists()).collect();
    out.sort();
    Ok(out)
}

/// A number of the table: `{:e}`, or `NaN` where the summary has none (or a non-finite one).
fn num(v: Option<f64>) -> String {
    match v.filter(|x| x.is_finite()) {
        Some(x) => format!("{x:e}"),
        None => "NaN".into(),
    }
}

/// One row for a finished run directory (`None` if it has no summary yet).
pub fn row(dir: &Path) -> Result<Option<String>, CliError> {
    let sp = dir.join(SUMMARY);
    if !sp.exists() {
        return Ok(None);
    }
    let tp = dir.join(RUN_TOML);
    let text = std::fs::read_to_string(&tp).map_err(|source| CliError::read(tp.clone(), source))?;
    let c: RunConfig = parse_config(&text, &tp.display().to_string())?;
    let protocol = run_protocol(&text, &c)
        .ok_or_else(|| {
            CliError::Input(format!(
                "{}: not written by spherojam (no `# spherojam shear|relax run` header); remove the directory from {} or restore its run.toml",
                tp.display(),
                dir.parent().unwrap_or(dir).display()
            ))
        })?
        .name();
    let name = dir.display().to_string();
    if name.contains([',', '"', '\n', '\r']) {
        return Err(CliError::Input(format!(
            "run directory {name:?} has a comma, quote or line break in its name, which the CSV table cannot hold: rename it"
        )));
    }
    let s = Summary::read(&sp)?;
    let mut r = format!(
        "{name},{protocol},{},{},{},{},{},{},{},{},{},{}",
        c.n, c.phi, c.alpha, c.shear_rate, c.seed, c.ke, c.kd, c.dissipation, c.dynamics, c.dt
    );
    for q in QUANTITIES.iter() {
        let e = s.steady_state.get(q);
        let _ = write!(r, ",{},{}", num(e.map(|e| e.mean)), num(e.map(|e| e.error)));
    }
    let rel = s.relaxation.as_ref();
    let tau = rel.and_then(|r| r.tau);
    let diss = rel.and_then(|r| r.tau_diss);
    let _ = write!(
        r,
        ",{},{},{},{},{}",
        s.samples,
        num(tau.map(|t| t.mean)),
        num(tau.map(|t| t.error)),
        num(diss.map(|t| t.mean)),
        num(diss.map(|t| t.error))
    );
    Ok(Some(r))
}

/// Runs the command.
pub fn run(args: &CollectArgs) -> Result<(), CliError> {
    let mut out = header() + "\n";
    let mut rows = 0;
    for d in &args.dirs {
        for rd in run_dirs(d)? {
            if let Some(r) = row(&rd)? {
                out.push_str(&r);
                out.push('\n');
                rows += 1;
            }
        }
    }
    if rows == 0 {
        return Err(CliError::Input(
            "no finished runs (with summary.json) in the given directories".into(),
        ));
    }
    match &args.output {
        Some(p) => std::fs::write(p, out).map_err(|source| CliError::write(p.clone(), source)),
        None => {
            print!("{out}");
            Ok(())
        }
    }
}
