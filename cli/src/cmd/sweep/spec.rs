//! The sweep spec: its grid, run table and `[slurm]` table, expanded into validated points,
//! and the manifest of their states.

use crate::cmd::run::run_state;
use crate::config::{Protocol, Resolved, RunConfig, parse_config};
use crate::error::CliError;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::Slurm;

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
            .map_err(|source| CliError::read(spec_path.to_path_buf(), source))?;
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
            .map_err(|source| CliError::write(self.dir.clone(), source))?;
        Ok(spherojam_io::checkpoint::write_atomic(&self.dir, "manifest.csv", out.as_bytes())?)
    }
}
