//! Run configuration: every parameter of `spherojam shear` and `spherojam relax`, from the
//! built-in defaults, a TOML file (`--config`) and flags (which override the file), validated
//! in full before anything runs or is written. TOML keys are the flag names with underscores.

use crate::error::CliError;
use crate::params::{MAX_STEPS, RELAX_ONLY, check_table, param, range_err};
pub use crate::params::{RunArgs, RunConfig};
use spherojam_core::Ellipsoid;
use spherojam_core::Mixture;
use spherojam_core::{Dissipation, Model};
use spherojam_core::{Dynamics, max_stable_dt};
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

/// Default strain when neither `strain` nor `steps` is given.
pub const DEFAULT_STRAIN: f64 = 0.2;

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
        // Every range of the table; those that depend on other keys follow.
        let relax_only = if protocol == Protocol::Relax { "" } else { RELAX_ONLY };
        check_table(c, relax_only)?;
        if let Some(p) = &c.protocol
            && p != protocol.name()
        {
            return Err(CliError::Input(format!(
                "the configuration is for a {p} run (key protocol): run it with `spherojam {p}`, or remove the key"
            )));
        }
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
        let checkpoint = self.checkpoint_every()?;
        if c.backend != "auto" {
            c.backend.parse::<spherojam_backends::BackendKind>().map_err(|e| {
                CliError::Input(format!(
                    "backend must be one of the compiled backends or auto: {e} (flag --backend, TOML key backend)"
                ))
            })?;
        }
        if c.out.trim().is_empty() {
            return Err(range_err("out", "a directory path", "\"\""));
        }
        if protocol == Protocol::Relax {
            self.check_relax()?;
        }
        let mut mixture = self.mixture()?;
        let model = Model { k_e: c.ke, k_d: c.kd, dissipation };
        let (table, mut boxx, _) = mixture.build(c.shear_rate)?;
        let mut c = c.clone();
        let init = match &c.init {
            Some(path) => {
                let mut init = crate::init::read(Path::new(path))?;
                let mut phi = init.check(&table)?;
                if let Some(target) = c.init_phi {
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
        boxx.check_cutoff(cutoff, table.max_bounding_radius())?;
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
            // In range: checked against the table.
            (None, Some(n)) => n,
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
        if c.relax_time_max / c.dt > MAX_STEPS {
            return Err(range_err(
                "relax_time_max",
                &format!("at most {MAX_STEPS:e} steps of dt = {}", c.dt),
                format!("{:e}", c.relax_time_max),
            ));
        }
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
