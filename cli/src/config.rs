//! Run configuration: every parameter of `spherojam shear` and `spherojam relax`, from the
//! built-in defaults, a TOML file (`--config`) and flags (which override the file), validated
//! in full before anything runs or is written. TOML keys are the flag names with underscores.

use crate::error::CliError;
use serde::{Deserialize, Serialize};
use spherojam_core::Ellipsoid;
use spherojam_core::force::{Dissipation, Model};
use spherojam_core::integrate::{DEFAULT_DT, Dynamics, max_stable_dt};
use spherojam_core::neighbor::DEFAULT_SKIN;
use spherojam_core::setup::Mixture;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Which protocol a run follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Protocol {
    /// Steady shear to a strain (or for a number of steps).
    Shear,
    /// Shear to a strain, then stop the drive and follow the decay.
    Relax,
}

impl Protocol {
    /// Name as a subcommand.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Shear => "shear",
            Protocol::Relax => "relax",
        }
    }
}

/// The complete configuration of a run (as written to `run.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Number of particles.
    pub n: usize,
    /// Packing fraction `sum V_i / V` (under `phi_convention = "seed"`, the seed's value).
    pub phi: f64,
    /// How `phi` is read: `volume` (the true `sum V_i / V`) or `seed` (the seed report's
    /// packing fraction, which for oblates is the true one divided by alpha:
    /// validation/conventions/README.md; prolates and spheres unchanged).
    #[serde(skip_serializing_if = "is_volume")]
    pub phi_convention: String,
    /// Aspect ratio `a/b` of both species.
    pub alpha: f64,
    /// Semi-axes from alpha and the nominal radius R: `volume` (`a = R alpha^(2/3)`,
    /// `b = c = R alpha^(-1/3)`, the volume of the sphere of radius R) or `long` (the long
    /// semi-axis is R; the density then makes the small particle's mass 1).
    #[serde(skip_serializing_if = "is_volume")]
    pub axes: String,
    /// Size ratio big/small.
    pub size_ratio: f64,
    /// Fraction of big particles.
    pub big_fraction: f64,
    /// Mass density (default: small mass 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    /// Explicit semi-axes `[a, b, c]` of the small species (overrides alpha).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub small_axes: Option<[f64; 3]>,
    /// Explicit semi-axes of the big species.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub big_axes: Option<[f64; 3]>,
    /// Elastic constant.
    pub ke: f64,
    /// Dissipation constant.
    pub kd: f64,
    /// `cd` or `rd`.
    pub dissipation: String,
    /// `inertial` or `overdamped`.
    pub dynamics: String,
    /// Shear rate.
    pub shear_rate: f64,
    /// Strain to shear to (exclusive with `steps`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub strain: Option<f64>,
    /// Steps to shear for (exclusive with `strain`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// Time step.
    pub dt: f64,
    /// Strain skipped at the start of the summaries (default: a fifth of the sheared strain).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transient: Option<f64>,
    /// Steps between samples.
    pub sample_every: u64,
    /// Steps between snapshots (0: only the final state).
    pub snapshot_every: u64,
    /// Also write the snapshots as a GSD trajectory (`trajectory.gsd`, HOOMD schema).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub gsd: bool,
    /// Also write per-particle forces, torques and virials and the contact list at snapshot
    /// times (`spherojam_io::per_particle`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub per_particle: bool,
    /// Checkpoint interval: a strain (`0.05`) or a wall-clock time (`90s`, `10m`, `2h`).
    pub checkpoint_every: String,
    /// Seed of the initial configuration.
    pub seed: u64,
    /// Start from this state instead of a random one: an extended XYZ file or a finished run
    /// directory (`crate::init`); n, phi, the box and the strain come from it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init: Option<String>,
    /// Compress or expand the `init` state affinely to this packing fraction before the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init_phi: Option<f64>,
    /// Force backend.
    pub backend: String,
    /// Threads (0: all cores).
    pub threads: usize,
    /// Neighbour-list skin.
    pub skin: f64,
    /// Output directory.
    pub out: String,
    /// Relax: stop when the pressure falls below this.
    pub relax_p_stop: f64,
    /// Relax: stop after this much time without the drive.
    pub relax_time_max: f64,
    /// Relax: lower end of the fit window of `ln p(t)`.
    pub fit_p_min: f64,
    /// Relax: upper end of the fit window.
    pub fit_p_max: f64,
}

fn is_volume(s: &String) -> bool {
    s == "volume"
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            n: 1024,
            phi: 0.65,
            phi_convention: "volume".into(),
            alpha: 1.3,
            axes: "volume".into(),
            size_ratio: 1.4,
            big_fraction: 0.5,
            density: None,
            small_axes: None,
            big_axes: None,
            ke: 1.0,
            kd: 0.5,
            dissipation: "cd".into(),
            dynamics: "inertial".into(),
            shear_rate: 1e-4,
            strain: None,
            steps: None,
            dt: DEFAULT_DT,
            transient: None,
            sample_every: 100,
            snapshot_every: 0,
            gsd: false,
            per_particle: false,
            checkpoint_every: "10m".into(),
            seed: 1,
            init: None,
            init_phi: None,
            backend: "auto".into(),
            threads: 0,
            skin: DEFAULT_SKIN,
            out: "spherojam-run".into(),
            relax_p_stop: 1e-9,
            relax_time_max: 1e5,
            fit_p_min: 1e-8,
            fit_p_max: 1e-4,
        }
    }
}

/// Default strain when neither `strain` nor `steps` is given.
pub const DEFAULT_STRAIN: f64 = 0.2;

/// Flags shared by `shear` and `relax` (each overrides the TOML file).
#[derive(Debug, Default, clap::Args)]
pub struct RunArgs {
    /// TOML file with any of the parameters below (keys with underscores).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue the run in DIR from its last checkpoint, with the configuration of
    /// DIR/run.toml (only --quiet may be given besides, and --strain X, with --transient, to
    /// extend a shear run to the larger strain X, as if it had been run there directly).
    #[arg(long, value_name = "DIR", conflicts_with_all = [
        "config", "force", "n", "phi", "phi_convention", "alpha", "axes", "size_ratio", "big_fraction", "ke", "kd",
        "dissipation", "dynamics", "shear_rate", "steps", "dt",
        "sample_every", "snapshot_every", "gsd", "per_particle", "checkpoint_every", "seed", "init", "init_phi", "backend", "threads", "out",
        "relax_p_stop", "relax_time_max", "fit_p_min", "fit_p_max",
    ])]
    pub resume: Option<PathBuf>,
    /// Replace an existing run directory.
    #[arg(long)]
    pub force: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Number of particles [1024].
    #[arg(long)]
    pub n: Option<usize>,
    /// Packing fraction phi = sum V_i / V, in (0, 1) [0.65].
    #[arg(long)]
    pub phi: Option<f64>,
    /// How phi is read: volume (the true sum V_i / V) or seed (the seed report's, for oblates
    /// the true one over alpha) [volume].
    #[arg(long = "phi-convention")]
    pub phi_convention: Option<String>,
    /// Aspect ratio a/b, in [0.1, 10] [1.3].
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Semi-axes from alpha: volume (the volume of the sphere of the nominal radius) or long
    /// (the long semi-axis is the nominal radius, small mass 1) [volume].
    #[arg(long)]
    pub axes: Option<String>,
    /// Size ratio big/small [1.4].
    #[arg(long = "size-ratio")]
    pub size_ratio: Option<f64>,
    /// Fraction of big particles [0.5].
    #[arg(long = "big-fraction")]
    pub big_fraction: Option<f64>,
    /// Elastic constant k_e [1].
    #[arg(long)]
    pub ke: Option<f64>,
    /// Dissipation constant k_d [0.5].
    #[arg(long)]
    pub kd: Option<f64>,
    /// cd (contact) or rd (reservoir) [cd].
    #[arg(long)]
    pub dissipation: Option<String>,
    /// inertial or overdamped (rd only) [inertial].
    #[arg(long)]
    pub dynamics: Option<String>,
    /// Shear rate gamma_dot [1e-4].
    #[arg(long = "shear-rate")]
    pub shear_rate: Option<f64>,
    /// Strain to shear to [0.2].
    #[arg(long)]
    pub strain: Option<f64>,
    /// Steps to shear for (instead of --strain).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Time step [0.05].
    #[arg(long)]
    pub dt: Option<f64>,
    /// Strain skipped at the start of the summaries [a fifth of the sheared strain].
    #[arg(long)]
    pub transient: Option<f64>,
    /// Steps between samples [100].
    #[arg(long = "sample-every")]
    pub sample_every: Option<u64>,
    /// Steps between snapshots, 0 for the final state only [0].
    #[arg(long = "snapshot-every")]
    pub snapshot_every: Option<u64>,
    /// Also write the snapshots as a GSD trajectory, trajectory.gsd (HOOMD-blue's schema:
    /// HOOMD, gsd, freud, OVITO).
    #[arg(long)]
    pub gsd: bool,
    /// At snapshot times also write each particle's force, torque and virial (snapshot
    /// columns, GSD log chunks) and the contact list (contacts.csv, GSD).
    #[arg(long = "per-particle")]
    pub per_particle: bool,
    /// Checkpoint interval: strain (0.05) or wall-clock (90s, 10m, 2h) [10m].
    #[arg(long = "checkpoint-every")]
    pub checkpoint_every: Option<String>,
    /// Seed [1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Start from FILE instead of a random state: the last frame of an extended XYZ file
    /// (spherojam, OVITO, ASE) or the final state of a finished run directory; n, phi, the box
    /// and the strain come from it, and --strain is sheared on from there.
    #[arg(long, value_name = "FILE")]
    pub init: Option<PathBuf>,
    /// With --init: compress or expand the state affinely to this packing fraction first.
    #[arg(long = "init-phi", value_name = "PHI")]
    pub init_phi: Option<f64>,
    /// Force backend: serial, rayon, simd, rayon-simd or auto (times each on the run's state) [auto].
    #[arg(long)]
    pub backend: Option<String>,
    /// Threads, 0 for all cores [0].
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output directory [spherojam-run].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// relax: stop when p falls below this [1e-9].
    #[arg(long = "relax-p-stop")]
    pub relax_p_stop: Option<f64>,
    /// relax: stop after this time without drive [1e5].
    #[arg(long = "relax-time-max")]
    pub relax_time_max: Option<f64>,
    /// relax: lower end of the ln p fit window [1e-8].
    #[arg(long = "fit-p-min")]
    pub fit_p_min: Option<f64>,
    /// relax: upper end of the ln p fit window [1e-4].
    #[arg(long = "fit-p-max")]
    pub fit_p_max: Option<f64>,
}

/// Reads and parses a TOML configuration file.
pub fn read_config_file(path: &Path) -> Result<RunConfig, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| CliError::Read { path: path.to_path_buf(), source })?;
    parse_config(&text, &path.display().to_string())
}

/// Parses TOML text; `origin` names it in errors.
pub fn parse_config(text: &str, origin: &str) -> Result<RunConfig, CliError> {
    toml::from_str(text).map_err(|e| {
        let msg = e.message().replace('\n', " ");
        let loc = e.span().map(|s| {
            let line = text[..s.start.min(text.len())].lines().count().max(1);
            format!(" (line {line})")
        });
        CliError::Input(format!("{origin}{}: {msg}", loc.unwrap_or_default()))
    })
}

impl RunArgs {
    /// Defaults, then the file, then the flags.
    pub fn resolve(&self) -> Result<RunConfig, CliError> {
        let mut c = match &self.config {
            Some(p) => read_config_file(p)?,
            None => RunConfig::default(),
        };
        macro_rules! set {
            ($($f:ident),*) => { $( if let Some(v) = self.$f.clone() { c.$f = v; } )* };
        }
        set!(
            n,
            phi,
            phi_convention,
            alpha,
            axes,
            size_ratio,
            big_fraction,
            ke,
            kd,
            dissipation,
            dynamics,
            shear_rate,
            dt,
            sample_every,
            snapshot_every,
            checkpoint_every,
            seed,
            backend,
            threads,
            relax_p_stop,
            relax_time_max,
            fit_p_min,
            fit_p_max
        );
        if let Some(t) = self.transient {
            c.transient = Some(t);
        }
        if let Some(s) = self.strain {
            c.strain = Some(s);
            if self.steps.is_none() {
                c.steps = None;
            }
        }
        if let Some(s) = self.steps {
            c.steps = Some(s);
            if self.strain.is_none() {
                c.strain = None;
            }
        }
        if let Some(o) = &self.out {
            c.out = o.display().to_string();
        }
        if self.gsd {
            c.gsd = true;
        }
        if let Some(p) = self.init_phi {
            c.init_phi = Some(p);
        }
        if self.per_particle {
            c.per_particle = true;
        }
        if let Some(i) = &self.init {
            c.init = Some(std::path::absolute(i).unwrap_or(i.clone()).display().to_string());
        }
        if c.strain.is_none() && c.steps.is_none() {
            c.strain = Some(DEFAULT_STRAIN);
        }
        Ok(c)
    }
}

/// How often checkpoints are written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CheckpointEvery {
    /// Every this many steps.
    Steps(u64),
    /// Every this much wall-clock time.
    Wall(Duration),
}

/// A validated configuration, in the engine's types.
#[derive(Clone, Debug)]
pub struct Resolved {
    /// The configuration itself (written to run.toml).
    pub config: RunConfig,
    /// Protocol.
    pub protocol: Protocol,
    /// Mixture.
    pub mixture: Mixture,
    /// Model.
    pub model: Model,
    /// Dynamics.
    pub dynamics: Dynamics,
    /// Steps of the sheared part.
    pub shear_steps: u64,
    /// Checkpoint interval.
    pub checkpoint: CheckpointEvery,
    /// Output directory.
    pub out: PathBuf,
    /// The starting state of `init`, read and checked.
    pub init: Option<std::sync::Arc<crate::init::InitState>>,
}

/// Keys that are TOML keys only (no flag).
const TOML_ONLY: [&str; 4] = ["density", "skin", "small_axes", "big_axes"];

/// The most steps one run may take (about 30 years at 1e6 steps/s; beyond it a strain, time
/// or `dt` is surely a typo).
pub const MAX_STEPS: f64 = 1e15;

/// The most particles (pair lists index particles with 31 bits; a particle takes about 1 kB).
pub const MAX_PARTICLES: usize = 1 << 30;

fn range_err(key: &str, range: &str, value: impl std::fmt::Display) -> CliError {
    if TOML_ONLY.contains(&key) {
        return CliError::Input(format!("{key} must be {range}, got {value} (TOML key {key})"));
    }
    CliError::Input(format!(
        "{key} must be {range}, got {value} (flag --{}, TOML key {key})",
        key.replace('_', "-")
    ))
}

fn parse_duration(s: &str) -> Option<Duration> {
    let (num, unit) = s.split_at(s.find(|c: char| c.is_ascii_alphabetic())?);
    let v: f64 = num.trim().parse().ok()?;
    let secs = match unit {
        "s" => v,
        "m" | "min" => 60.0 * v,
        "h" => 3600.0 * v,
        _ => return None,
    };
    (secs.is_finite() && secs > 0.0).then(|| Duration::from_secs_f64(secs))
}

impl RunConfig {
    /// Validates every value and converts to the engine's types. Nothing is run or written.
    pub fn validate(&self, protocol: Protocol) -> Result<Resolved, CliError> {
        let c = self;
        let finite_pos = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(range_err(key, "finite and > 0", v)) }
        };
        if !(2..=MAX_PARTICLES).contains(&c.n) {
            return Err(range_err("n", &format!("in [2, {MAX_PARTICLES}]"), c.n));
        }
        if !(c.phi > 0.0 && c.phi < 1.0) {
            return Err(range_err("phi", "in (0, 1)", c.phi));
        }
        if !(0.1..=10.0).contains(&c.alpha) {
            return Err(range_err("alpha", "in [0.1, 10]", c.alpha));
        }
        if !(c.size_ratio >= 1.0 && c.size_ratio <= 10.0) {
            return Err(range_err("size_ratio", "in [1, 10]", c.size_ratio));
        }
        if !(0.0..=1.0).contains(&c.big_fraction) {
            return Err(range_err("big_fraction", "in [0, 1]", c.big_fraction));
        }
        if let Some(d) = c.density {
            finite_pos("density", d)?;
        }
        finite_pos("ke", c.ke)?;
        if !(c.kd.is_finite() && c.kd >= 0.0) {
            return Err(range_err("kd", "finite and >= 0", c.kd));
        }
        let dissipation: Dissipation = c
            .dissipation
            .parse()
            .map_err(|_| range_err("dissipation", "`cd` or `rd`", &c.dissipation))?;
        let dynamics: Dynamics = c
            .dynamics
            .parse()
            .map_err(|_| range_err("dynamics", "`inertial` or `overdamped`", &c.dynamics))?;
        if !dynamics.supports(dissipation) {
            return Err(CliError::Input(
                "dynamics = overdamped needs dissipation = rd (CD has no massless limit here)"
                    .into(),
            ));
        }
        if dynamics == Dynamics::Overdamped && c.kd <= 0.0 {
            return Err(range_err("kd", "> 0 for overdamped dynamics", c.kd));
        }
        if !(c.shear_rate.is_finite() && c.shear_rate >= 0.0) {
            return Err(range_err("shear_rate", "finite and >= 0", c.shear_rate));
        }
        finite_pos("dt", c.dt)?;
        let shear_steps = match (c.strain, c.steps) {
            (Some(_), Some(_)) => {
                return Err(CliError::Input("give either strain or steps, not both".into()));
            }
            (strain, None) => {
                // Neither given (a sweep spec or a run.toml may leave both out): the default
                // strain, as on the command line.
                let s = strain.unwrap_or(DEFAULT_STRAIN);
                if !(s.is_finite() && s >= 0.0) {
                    return Err(range_err("strain", "finite and >= 0", s));
                }
                if s > 0.0 && c.shear_rate == 0.0 {
                    return Err(CliError::Input(
                        "strain > 0 needs shear_rate > 0 (or give steps instead)".into(),
                    ));
                }
                let steps = if s > 0.0 { (s / (c.shear_rate * c.dt)).round() } else { 0.0 };
                if steps > MAX_STEPS {
                    return Err(range_err(
                        "strain",
                        &format!(
                            "at most {MAX_STEPS:e} steps of dt at shear_rate ({steps:e} asked)"
                        ),
                        format!("{s:e}"),
                    ));
                }
                steps as u64
            }
            (None, Some(n)) => {
                if n as f64 > MAX_STEPS {
                    return Err(range_err("steps", &format!("at most {MAX_STEPS:e}"), n));
                }
                n
            }
        };
        if protocol == Protocol::Relax && c.shear_rate == 0.0 {
            return Err(range_err(
                "shear_rate",
                "> 0 for relax (the decay starts from a sheared state)",
                c.shear_rate,
            ));
        }
        let total_strain = shear_steps as f64 * c.shear_rate * c.dt;
        let transient = c.transient.unwrap_or(0.2 * total_strain);
        if !(transient.is_finite() && transient >= 0.0)
            || (total_strain > 0.0 && transient >= total_strain)
        {
            return Err(range_err(
                "transient",
                &format!("in [0, {total_strain}) (the sheared strain)"),
                transient,
            ));
        }
        if c.sample_every == 0 {
            return Err(range_err("sample_every", ">= 1", 0));
        }
        let checkpoint = if let Some(d) = parse_duration(&c.checkpoint_every) {
            CheckpointEvery::Wall(d)
        } else {
            match c.checkpoint_every.parse::<f64>() {
                Ok(s) if s.is_finite() && s > 0.0 => {
                    let per = if c.shear_rate > 0.0 { s / (c.shear_rate * c.dt) } else { s / c.dt };
                    CheckpointEvery::Steps((per.round() as u64).max(1))
                }
                _ => {
                    return Err(range_err(
                        "checkpoint_every",
                        "a strain > 0 (e.g. 0.05) or a wall-clock time (90s, 10m, 2h)",
                        &c.checkpoint_every,
                    ));
                }
            }
        };
        if c.backend != "auto" {
            c.backend.parse::<spherojam_backends::BackendKind>().map_err(|e| {
                CliError::Input(format!(
                    "backend must be one of the compiled backends or auto: {e} (flag --backend, TOML key backend)"
                ))
            })?;
        }
        if c.threads > 4096 {
            return Err(range_err("threads", "in [0, 4096]", c.threads));
        }
        if !(c.skin.is_finite() && c.skin > 0.0 && c.skin <= 2.0) {
            return Err(range_err("skin", "in (0, 2]", c.skin));
        }
        if c.out.trim().is_empty() {
            return Err(range_err("out", "a directory path", "\"\""));
        }
        if protocol == Protocol::Relax {
            finite_pos("relax_p_stop", c.relax_p_stop)?;
            finite_pos("relax_time_max", c.relax_time_max)?;
            if c.relax_time_max / c.dt > MAX_STEPS {
                return Err(range_err(
                    "relax_time_max",
                    &format!("at most {MAX_STEPS:e} steps of dt = {}", c.dt),
                    format!("{:e}", c.relax_time_max),
                ));
            }
            finite_pos("fit_p_min", c.fit_p_min)?;
            finite_pos("fit_p_max", c.fit_p_max)?;
            if c.fit_p_min >= c.fit_p_max {
                return Err(CliError::Input(format!(
                    "fit_p_min ({}) must be below fit_p_max ({})",
                    c.fit_p_min, c.fit_p_max
                )));
            }
        }
        // The true packing fraction the box is built for.
        let phi_true = match c.phi_convention.as_str() {
            "volume" => c.phi,
            "seed" if c.small_axes.is_some() || c.init.is_some() => {
                return Err(CliError::Input(
                    "phi_convention = seed reads phi for shapes given by alpha: drop small_axes/big_axes and init, or use phi_convention = volume".into(),
                ));
            }
            "seed" if c.alpha < 1.0 => c.alpha * c.phi,
            "seed" => c.phi,
            other => {
                return Err(CliError::Input(format!(
                    "phi_convention must be volume or seed, got {other} (flag --phi-convention, TOML key phi_convention)"
                )));
            }
        };
        let mut mixture = Mixture::new(c.n, phi_true, c.alpha);
        mixture.size_ratio = c.size_ratio;
        mixture.big_fraction = c.big_fraction;
        if let Some(d) = c.density {
            mixture.density = d;
        }
        let shape = |key: &str, a: [f64; 3]| {
            Ellipsoid::from_semi_axes(a[0], a[1], a[2])
                .map_err(|e| CliError::Input(format!("{key}: {e}")))
        };
        match c.axes.as_str() {
            "volume" => {}
            "long" if c.small_axes.is_some() || c.big_axes.is_some() => {
                return Err(CliError::Input(
                    "axes = long derives the semi-axes from alpha: drop small_axes and big_axes"
                        .into(),
                ));
            }
            "long" => {
                // The long semi-axis is R: prolate a = R, b = c = R / alpha; oblate b = c = R,
                // a = alpha R.
                let long = |r: f64| {
                    let (a, b) = if c.alpha >= 1.0 { (r, r / c.alpha) } else { (c.alpha * r, r) };
                    Ellipsoid::from_semi_axes(a, b, b)
                        .map_err(|e| CliError::Input(format!("axes: {e}")))
                };
                let small = long(mixture.small_radius)?;
                let big = long(mixture.small_radius * c.size_ratio)?;
                if c.density.is_none() {
                    mixture.density = 1.0 / small.volume();
                }
                mixture.shapes = Some((small, big));
            }
            other => {
                return Err(CliError::Input(format!(
                    "axes must be volume or long, got {other} (flag --axes, TOML key axes)"
                )));
            }
        }
        match (c.small_axes, c.big_axes) {
            (None, None) => {}
            (Some(s), Some(b)) => {
                mixture.shapes = Some((shape("small_axes", s)?, shape("big_axes", b)?))
            }
            _ => {
                return Err(CliError::Input(
                    "give both small_axes and big_axes, or neither".into(),
                ));
            }
        }
        let model = Model { k_e: c.ke, k_d: c.kd, dissipation };
        let (table, mut boxx, _) =
            mixture.build(c.shear_rate).map_err(|e| CliError::Input(e.to_string()))?;
        let mut c = c.clone();
        let init = match &c.init {
            Some(path) => {
                let mut init = crate::init::read(Path::new(path))?;
                let mut phi = init.check(&table)?;
                if let Some(target) = c.init_phi {
                    if !(target > 0.0 && target < 1.0) {
                        return Err(range_err("init_phi", "in (0, 1)", target));
                    }
                    init.rescale(phi, target, c.shear_rate);
                    phi = init.check(&table)?;
                }
                (c.n, c.phi, mixture.n, mixture.phi) =
                    (init.state.len(), phi, init.state.len(), phi);
                boxx = init.boxx(c.shear_rate)?;
                Some(std::sync::Arc::new(init))
            }
            None if c.init_phi.is_some() => {
                return Err(CliError::Input("init_phi needs init (a state to compress)".into()));
            }
            None => None,
        };
        let cutoff = 2.0 * table.max_bounding_radius() + c.skin;
        boxx.check_cutoff(cutoff, table.max_bounding_radius())
            .map_err(|e| CliError::Input(e.to_string()))?;
        let dt_max = max_stable_dt(&table, &model, dynamics);
        if c.dt > dt_max {
            return Err(CliError::Input(format!(
                "dt = {} is unstable for k_e = {}, k_d = {} and the masses: use dt <= {dt_max:.4e}",
                c.dt, c.ke, c.kd
            )));
        }
        let out = PathBuf::from(&c.out);
        Ok(Resolved {
            config: RunConfig { transient: Some(transient), ..c },
            protocol,
            mixture,
            model,
            dynamics,
            shear_steps,
            checkpoint,
            out,
            init,
        })
    }
}

/// A fully commented default configuration file.
pub fn default_toml() -> String {
    let d = RunConfig::default();
    format!(
        r#"# spherojam run configuration (spherojam shear --config FILE, spherojam relax --config FILE).
# Every key is optional; flags override the file. Units: lengths in small-particle diameters,
# masses in small-particle masses, energies in k_e, time in t0 = sqrt(m d^2 / k_e).

# --- system ---
n = {n}                 # number of particles, >= 2 (50:50 small/big by default)
phi = {phi}             # packing fraction sum V_i / V, in (0, 1)
# phi_convention = "seed" # read phi as the seed report does (oblates: true phi / alpha) ["volume"]
alpha = {alpha}              # aspect ratio a/b of both species, in [0.1, 10] (>1 prolate, <1 oblate)
size_ratio = {sr}         # nominal radius big/small, in [1, 10]; small R = 0.5
big_fraction = {bf}       # fraction of big particles, in [0, 1]
# density = 1.909859     # mass per volume; default gives the small particle mass 1
# axes = "long"          # semi-axes from alpha: "volume" (sphere volume) or "long" (long semi-axis R, small mass 1) ["volume"]
# small_axes = [0.6, 0.45, 0.45]   # explicit semi-axes [a, b, c] (body x, y, z) of the small species
# big_axes = [0.84, 0.63, 0.63]    # ... and of the big one (give both or neither; overrides alpha)

# --- model ---
ke = {ke}                 # elastic constant k_e, > 0
kd = {kd}                 # dissipation constant k_d, >= 0
dissipation = "{dis}"       # "cd" (contact, with rotation) or "rd" (reservoir)
dynamics = "{dy}"     # "inertial" or "overdamped" (rd only)

# --- drive and integration ---
shear_rate = {sr2:e}       # gamma_dot, >= 0 (> 0 for relax)
strain = {strain}             # strain to shear to (or give steps = N instead, not both)
dt = {dt}                # time step, > 0 and below the stability bound for k_e, k_d and the masses
skin = {skin}               # neighbour-list skin, in (0, 2]
seed = {seed}                 # seed of the random initial configuration

# --- outputs ---
out = "{out}"   # run directory (never overwritten without --force)
# transient = 0.04        # strain skipped at the start of summary.json [a fifth of the sheared strain]
sample_every = {se}       # steps between rows of timeseries.csv
snapshot_every = {sn}       # steps between frames of snapshots.xyz (0: final state only)
# gsd = true             # also write the frames as trajectory.gsd (HOOMD-blue's schema)
# per_particle = true    # and per-particle forces, torques, virials, contacts.csv at snapshots
checkpoint_every = "{ck}"  # a strain ("0.05") or a wall-clock time ("90s", "10m", "2h")

# --- execution ---
backend = "{be}"         # "serial", "rayon", "simd", "rayon-simd" or "auto" (times each on this run's state, keeps the fastest)
threads = {th}              # threads, 0 for all cores

# --- relax only ---
relax_p_stop = {ps:e}      # stop when p falls below this
relax_time_max = {tm:e}    # or after this much time without drive
fit_p_min = {fmin:e}         # fit window of ln p(t): fit_p_min < p < fit_p_max
fit_p_max = {fmax:e}         # upper end of the fit window
"#,
        n = d.n,
        phi = d.phi,
        alpha = d.alpha,
        sr = d.size_ratio,
        bf = d.big_fraction,
        ke = d.ke,
        kd = d.kd,
        dis = d.dissipation,
        dy = d.dynamics,
        sr2 = d.shear_rate,
        strain = DEFAULT_STRAIN,
        dt = d.dt,
        skin = d.skin,
        seed = d.seed,
        out = d.out,
        se = d.sample_every,
        sn = d.snapshot_every,
        ck = d.checkpoint_every,
        be = d.backend,
        th = d.threads,
        ps = d.relax_p_stop,
        tm = d.relax_time_max,
        fmin = d.fit_p_min,
        fmax = d.fit_p_max,
    )
}
