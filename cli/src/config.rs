//! Run configuration: every parameter of `spherojam shear` and `spherojam relax`, from the
//! built-in defaults, a TOML file (`--config`) and flags (which override the file), validated
//! in full before anything runs or is written. TOML keys are the flag names with underscores.

use crate::error::CliError;
use crate::params::{MAX_STEPS, check, check_choice, param, range_err};
use serde::{Deserialize, Serialize};
use spherojam_core::DEFAULT_SKIN;
use spherojam_core::Ellipsoid;
use spherojam_core::Mixture;
use spherojam_core::{DEFAULT_DT, Dynamics, max_stable_dt};
use spherojam_core::{Dissipation, Model};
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
    /// `shear` or `relax`: the command the configuration is for (written to every run.toml;
    /// a file without it runs with either command).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub protocol: Option<String>,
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
            protocol: None,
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

/// Flags shared by `shear` and `relax` (each overrides the TOML file). The help of the
/// run-parameter flags and the conflicts of `--resume` come from [`crate::params::PARAMS`]
/// ([`crate::params::document`]); serialised, the flags given are a TOML table over the file.
#[derive(Debug, Default, clap::Args, Serialize)]
#[allow(missing_docs)]
pub struct RunArgs {
    /// TOML file with any of the parameters below (keys with underscores).
    #[arg(long)]
    #[serde(skip)]
    pub config: Option<PathBuf>,
    /// Continue the run in DIR from its last checkpoint, with the configuration of
    /// DIR/run.toml (only --quiet may be given besides, and --strain X, with --transient, to
    /// extend a shear run to the larger strain X, as if it had been run there directly).
    #[arg(long, value_name = "DIR")]
    #[serde(skip)]
    pub resume: Option<PathBuf>,
    /// Replace an existing run directory.
    #[arg(long)]
    #[serde(skip)]
    pub force: bool,
    /// No progress output.
    #[arg(long)]
    #[serde(skip)]
    pub quiet: bool,
    #[arg(long)]
    pub n: Option<usize>,
    #[arg(long)]
    pub phi: Option<f64>,
    #[arg(long = "phi-convention")]
    pub phi_convention: Option<String>,
    #[arg(long)]
    pub alpha: Option<f64>,
    #[arg(long)]
    pub axes: Option<String>,
    #[arg(long = "size-ratio")]
    pub size_ratio: Option<f64>,
    #[arg(long = "big-fraction")]
    pub big_fraction: Option<f64>,
    #[arg(long)]
    pub ke: Option<f64>,
    #[arg(long)]
    pub kd: Option<f64>,
    #[arg(long)]
    pub dissipation: Option<String>,
    #[arg(long)]
    pub dynamics: Option<String>,
    #[arg(long = "shear-rate")]
    pub shear_rate: Option<f64>,
    #[arg(long)]
    pub strain: Option<f64>,
    #[arg(long)]
    pub steps: Option<u64>,
    #[arg(long)]
    pub dt: Option<f64>,
    #[arg(long)]
    pub transient: Option<f64>,
    #[arg(long = "sample-every")]
    pub sample_every: Option<u64>,
    #[arg(long = "snapshot-every")]
    pub snapshot_every: Option<u64>,
    #[arg(long)]
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub gsd: bool,
    #[arg(long = "per-particle")]
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub per_particle: bool,
    #[arg(long = "checkpoint-every")]
    pub checkpoint_every: Option<String>,
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long, value_name = "FILE")]
    pub init: Option<PathBuf>,
    #[arg(long = "init-phi", value_name = "PHI")]
    pub init_phi: Option<f64>,
    #[arg(long)]
    pub backend: Option<String>,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long = "relax-p-stop")]
    pub relax_p_stop: Option<f64>,
    #[arg(long = "relax-time-max")]
    pub relax_time_max: Option<f64>,
    #[arg(long = "fit-p-min")]
    pub fit_p_min: Option<f64>,
    #[arg(long = "fit-p-max")]
    pub fit_p_max: Option<f64>,
}

/// Reads and parses a TOML configuration file.
pub fn read_config_file(path: &Path) -> Result<RunConfig, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| CliError::read(path.to_path_buf(), source))?;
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
    /// Defaults, then the file, then the flags: the flags given, serialised, are laid over
    /// the file's keys. `strain` and `steps` exclude each other, so a flag for one drops the
    /// other of the file; `init` is made absolute.
    pub fn resolve(&self) -> Result<RunConfig, CliError> {
        let file = match &self.config {
            Some(p) => read_config_file(p)?,
            None => RunConfig::default(),
        };
        let bad = |e: toml::ser::Error| CliError::Input(format!("flags: {e}"));
        let mut keys = toml::Table::try_from(&file).map_err(bad)?;
        let flags = toml::Table::try_from(self).map_err(bad)?;
        if flags.contains_key("strain") && !flags.contains_key("steps") {
            keys.remove("steps");
        }
        if flags.contains_key("steps") && !flags.contains_key("strain") {
            keys.remove("strain");
        }
        keys.extend(flags);
        if let Some(i) = &self.init {
            let abs = std::path::absolute(i).unwrap_or(i.clone()).display().to_string();
            keys.insert("init".into(), toml::Value::String(abs));
        }
        let mut c: RunConfig = keys.try_into().map_err(|e: toml::de::Error| {
            CliError::Input(format!("flags: {}", e.message().replace('\n', " ")))
        })?;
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
        if let Some(p) = &c.protocol {
            check_choice("protocol", p)?;
            if p != protocol.name() {
                return Err(CliError::Input(format!(
                    "the configuration is for a {p} run (key protocol): run it with `spherojam {p}`, or remove the key"
                )));
            }
        }
        check("n", c.n as f64)?;
        check("phi", c.phi)?;
        check("alpha", c.alpha)?;
        check("size_ratio", c.size_ratio)?;
        check("big_fraction", c.big_fraction)?;
        if let Some(d) = c.density {
            check("density", d)?;
        }
        check("ke", c.ke)?;
        check("kd", c.kd)?;
        check_choice("dissipation", &c.dissipation)?;
        check_choice("dynamics", &c.dynamics)?;
        let dissipation: Dissipation = c.dissipation.parse().expect("checked choice");
        let dynamics: Dynamics = c.dynamics.parse().expect("checked choice");
        if !dynamics.supports(dissipation) {
            return Err(CliError::Input(
                "dynamics = overdamped needs dissipation = rd (CD has no massless limit here)"
                    .into(),
            ));
        }
        if dynamics == Dynamics::Overdamped && c.kd <= 0.0 {
            return Err(range_err("kd", "> 0 for overdamped dynamics", c.kd));
        }
        check("shear_rate", c.shear_rate)?;
        check("dt", c.dt)?;
        let shear_steps = self.shear_steps()?;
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
        check("sample_every", c.sample_every as f64)?;
        let checkpoint = self.checkpoint_every()?;
        if c.backend != "auto" {
            c.backend.parse::<spherojam_backends::BackendKind>().map_err(|e| {
                CliError::Input(format!(
                    "backend must be one of the compiled backends or auto: {e} (flag --backend, TOML key backend)"
                ))
            })?;
        }
        check("threads", c.threads as f64)?;
        check("skin", c.skin)?;
        if c.out.trim().is_empty() {
            return Err(range_err("out", "a directory path", "\"\""));
        }
        if protocol == Protocol::Relax {
            self.check_relax()?;
        }
        let mut mixture = self.mixture()?;
        let model = Model { k_e: c.ke, k_d: c.kd, dissipation };
        let (table, mut boxx, _) =
            mixture.build(c.shear_rate).map_err(|e| CliError::Input(e.to_string()))?;
        let mut c = c.clone();
        let init = match &c.init {
            Some(path) => {
                let mut init = crate::init::read(Path::new(path))?;
                let mut phi = init.check(&table)?;
                if let Some(target) = c.init_phi {
                    check("init_phi", target)?;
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
            config: RunConfig {
                protocol: Some(protocol.name().into()),
                transient: Some(transient),
                ..c
            },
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

    /// Steps of the sheared part, from `strain` (at `shear_rate` and `dt`) or `steps`.
    fn shear_steps(&self) -> Result<u64, CliError> {
        let c = self;
        Ok(match (c.strain, c.steps) {
            (Some(_), Some(_)) => {
                return Err(CliError::Input("give either strain or steps, not both".into()));
            }
            (strain, None) => {
                // Neither given (a sweep spec or a run.toml may leave both out): the default
                // strain, as on the command line.
                let s = strain.unwrap_or(DEFAULT_STRAIN);
                check("strain", s)?;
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
        })
    }

    /// The checkpoint interval: a wall-clock time, or a strain converted to steps.
    fn checkpoint_every(&self) -> Result<CheckpointEvery, CliError> {
        let c = self;
        Ok(if let Some(d) = parse_duration(&c.checkpoint_every) {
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
                        &param("checkpoint_every").range.to_string(),
                        &c.checkpoint_every,
                    ));
                }
            }
        })
    }

    /// The keys that only `relax` reads.
    fn check_relax(&self) -> Result<(), CliError> {
        let c = self;
        check("relax_p_stop", c.relax_p_stop)?;
        check("relax_time_max", c.relax_time_max)?;
        if c.relax_time_max / c.dt > MAX_STEPS {
            return Err(range_err(
                "relax_time_max",
                &format!("at most {MAX_STEPS:e} steps of dt = {}", c.dt),
                format!("{:e}", c.relax_time_max),
            ));
        }
        check("fit_p_min", c.fit_p_min)?;
        check("fit_p_max", c.fit_p_max)?;
        if c.fit_p_min >= c.fit_p_max {
            return Err(CliError::Input(format!(
                "fit_p_min ({}) must be below fit_p_max ({})",
                c.fit_p_min, c.fit_p_max
            )));
        }
        Ok(())
    }

    /// The mixture: the true packing fraction (under `phi_convention`) and the shapes (from
    /// alpha under `axes`, or given explicitly), the density.
    fn mixture(&self) -> Result<Mixture, CliError> {
        let c = self;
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
                return Err(range_err(
                    "phi_convention",
                    &param("phi_convention").range.to_string(),
                    other,
                ));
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
                return Err(range_err("axes", &param("axes").range.to_string(), other));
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
        Ok(mixture)
    }
}
