//! The table of run parameters, the one place each is declared: the macro `run_parameters` makes
//! from each row the field of [`RunConfig`] (a TOML key of `run.toml`, with its default and
//! serde rule), the flag of `shear` and `relax` in [`RunArgs`] (where the row has one: the key
//! with dashes) and the entry of [`PARAMS`] (section, unit, valid range, doc). From these come
//! the help of the flags ([`document`]), the range checks and their messages ([`check_table`],
//! [`range_err`]), the conflicts of `--resume`, and `spherojam config --print-default`
//! ([`default_toml`]).

use crate::error::CliError;
use serde::{Deserialize, Serialize};
pub use spherojam_core::limits::{self, MAX_PARTICLES, Range};
use spherojam_core::{DEFAULT_DT, DEFAULT_SKIN};
use std::path::PathBuf;

/// How `config --print-default` shows a key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shown {
    /// `key = default`.
    Default,
    /// `key = example`, active although the key has no default in [`RunConfig`].
    Active(&'static str),
    /// `# key = example`: an optional key, shown commented out.
    Example(&'static str),
}

/// One run parameter.
#[derive(Clone, Copy, Debug)]
pub struct Param {
    /// TOML key (and, with dashes, the flag).
    pub key: &'static str,
    /// Section of the printed default configuration.
    pub section: &'static str,
    /// Unit (empty: dimensionless or not a number).
    pub unit: &'static str,
    /// Valid values.
    pub range: Range,
    /// What it is, in a line.
    pub doc: &'static str,
    /// The default in words where `RunConfig::default()` leaves the key unset.
    pub unset: &'static str,
    /// Whether `shear` and `relax` have a flag for it.
    pub flag: bool,
    /// How the printed default configuration shows it.
    pub shown: Shown,
}

impl Param {
    const fn unset(self, unset: &'static str, shown: Shown) -> Self {
        Param { unset, shown, ..self }
    }
}

/// The most steps one run may take (about 30 years at 1e6 steps/s; beyond it a strain, time
/// or `dt` is surely a typo).
pub const MAX_STEPS: f64 = 1e15;

const RUN: &str = "run";
const SYSTEM: &str = "system";
const MODEL: &str = "model";
const DRIVE: &str = "drive and integration";
const OUTPUT: &str = "outputs";
const EXEC: &str = "execution";
const RELAX: &str = "relax only";
/// The sections of the printed default configuration, in order.
const SECTIONS: [&str; 7] = [RUN, SYSTEM, MODEL, DRIVE, OUTPUT, EXEC, RELAX];

/// Whether a row of [`run_parameters!`] has a flag.
macro_rules! has_flag {
    () => {
        false
    };
    ($t:ty) => {
        true
    };
}

/// Declares the run parameters, one row each, in the order of `run.toml`:
/// `key: Type = default, [serde attributes of the RunConfig field], flag [FlagType; clap
/// attributes] (or `flag []`: a TOML key only), section, unit, range, "doc", [more of the
/// Param builder]`.
macro_rules! run_parameters {
    ($(
        $key:ident : $ty:ty = $default:expr, [$(#[$cattr:meta])*],
        flag [$($fty:ty ; $($aattr:meta),*)?],
        $section:expr, $unit:expr, $range:expr, $doc:literal, [$($more:tt)*];
    )*) => {
        /// The complete configuration of a run (as written to `run.toml`); each field's doc is
        /// its row of [`PARAMS`] (units, ranges and defaults there).
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct RunConfig {
            $( #[doc = $doc] $(#[$cattr])* pub $key: $ty, )*
        }

        impl Default for RunConfig {
            fn default() -> Self {
                RunConfig { $( $key: $default, )* }
            }
        }

        /// Flags shared by `shear` and `relax` (each overrides the TOML file), the keys with
        /// dashes; their help and the conflicts of `--resume` come from [`PARAMS`]
        /// ([`document`]). Serialised, the flags given are a TOML table over the file.
        #[derive(Debug, Default, clap::Args, Serialize)]
        #[allow(missing_docs)]
        pub struct RunArgs {
            /// TOML file with any of the parameters below (keys with underscores).
            #[arg(long)]
            #[serde(skip)]
            pub config: Option<PathBuf>,
            /// Continue the run in DIR from its last checkpoint, with the configuration of
            /// DIR/run.toml (only --quiet may be given besides, and --strain X, with
            /// --transient, to extend a shear run to the larger strain X, as if it had been
            /// run there directly).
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
            $( $(
                #[arg(long $(, $aattr)*)]
                #[serde(skip_serializing_if = "Given::absent")]
                pub $key: $fty,
            )? )*
        }

        /// Every key of [`RunConfig`], in its order.
        pub const PARAMS: &[Param] = &[
            $( Param {
                key: stringify!($key),
                section: $section,
                unit: $unit,
                range: $range,
                doc: $doc,
                unset: "",
                flag: has_flag!($($fty)?),
                shown: Shown::Default,
            } $($more)*, )*
        ];
    };
}

/// Whether a flag was left out (the flags given serialise to the keys that override the file).
trait Given {
    fn absent(&self) -> bool;
}

impl<T> Given for Option<T> {
    fn absent(&self) -> bool {
        self.is_none()
    }
}

impl Given for bool {
    fn absent(&self) -> bool {
        !*self
    }
}

fn is_volume(s: &str) -> bool {
    s == "volume"
}

run_parameters! {
    protocol: Option<String> = None, [#[serde(skip_serializing_if = "Option::is_none")]], flag [],
        RUN, "", Range::Choice(&["shear", "relax"]),
        "the command this configuration is for (every run.toml has it)",
        [.unset("either", Shown::Example("\"shear\""))];
    n: usize = 1024, [], flag [Option<usize>;],
        SYSTEM, "", limits::PARTICLES,
        "number of particles (50:50 small/big by default)", [];
    phi: f64 = 0.65, [], flag [Option<f64>;],
        SYSTEM, "", limits::PHI, "packing fraction sum V_i / V", [];
    phi_convention: String = "volume".into(), [#[serde(skip_serializing_if = "is_volume")]],
        flag [Option<String>;],
        SYSTEM, "", Range::Choice(&["volume", "seed"]),
        "how phi is read: volume (the true sum V_i / V) or seed (the seed report's: oblates true phi / alpha)",
        [.unset("volume", Shown::Example("\"seed\""))];
    alpha: f64 = 1.3, [], flag [Option<f64>;],
        SYSTEM, "", limits::ALPHA,
        "aspect ratio a/b of both species (> 1 prolate, < 1 oblate)", [];
    axes: String = "volume".into(), [#[serde(skip_serializing_if = "is_volume")]],
        flag [Option<String>;],
        SYSTEM, "", Range::Choice(&["volume", "long"]),
        "semi-axes from alpha: volume (the volume of the sphere of radius R) or long (the long semi-axis is R, small mass 1)",
        [.unset("volume", Shown::Example("\"long\""))];
    size_ratio: f64 = 1.4, [], flag [Option<f64>;],
        SYSTEM, "", limits::SIZE_RATIO, "nominal radius big/small; small R = 0.5", [];
    big_fraction: f64 = 0.5, [], flag [Option<f64>;],
        SYSTEM, "", limits::BIG_FRACTION, "fraction of big particles", [];
    density: Option<f64> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [Option<f64>;],
        SYSTEM, "m/d^3", limits::DENSITY, "mass per volume",
        [.unset("small mass 1", Shown::Example("1.909859"))];
    small_axes: Option<[f64; 3]> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [],
        SYSTEM, "d", Range::Form("three semi-axes > 0"),
        "explicit semi-axes [a, b, c] (body x, y, z) of the small species; overrides alpha",
        [.unset("from alpha", Shown::Example("[0.6, 0.45, 0.45]"))];
    big_axes: Option<[f64; 3]> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [],
        SYSTEM, "d", Range::Form("three semi-axes > 0"),
        "explicit semi-axes of the big species (give both or neither)",
        [.unset("from alpha", Shown::Example("[0.84, 0.63, 0.63]"))];
    ke: f64 = 1.0, [], flag [Option<f64>;],
        MODEL, "k_e", limits::K_E, "elastic constant k_e", [];
    kd: f64 = 0.5, [], flag [Option<f64>;],
        MODEL, "m/t0", limits::K_D, "dissipation constant k_d", [];
    dissipation: String = "cd".into(), [], flag [Option<String>;],
        MODEL, "", Range::Choice(&["cd", "rd"]),
        "cd (contact, with rotation) or rd (reservoir)", [];
    dynamics: String = "inertial".into(), [], flag [Option<String>;],
        MODEL, "", Range::Choice(&["inertial", "overdamped"]),
        "inertial or overdamped (rd only)", [];
    shear_rate: f64 = 1e-4, [], flag [Option<f64>;],
        DRIVE, "1/t0", Range::NonNegative, "shear rate gamma_dot (> 0 for relax)", [];
    strain: Option<f64> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [Option<f64>;],
        DRIVE, "", Range::NonNegative, "strain to shear to (or give steps instead, not both)",
        [.unset("0.2", Shown::Active("0.2"))];
    steps: Option<u64> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [Option<u64>;],
        DRIVE, "", Range::Int(0, MAX_STEPS as u64), "steps to shear for, instead of strain",
        [.unset("none", Shown::Example("4000"))];
    dt: f64 = DEFAULT_DT, [], flag [Option<f64>;],
        DRIVE, "t0", limits::DT,
        "time step, below the stability bound for k_e, k_d and the masses", [];
    transient: Option<f64> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [Option<f64>;],
        OUTPUT, "", Range::NonNegative,
        "strain skipped at the start of summary.json, below the sheared strain",
        [.unset("a fifth of the sheared strain", Shown::Example("0.04"))];
    sample_every: u64 = 100, [], flag [Option<u64>;],
        OUTPUT, "steps", Range::Int(1, u64::MAX), "steps between rows of timeseries.csv", [];
    snapshot_every: u64 = 0, [], flag [Option<u64>;],
        OUTPUT, "steps", Range::Int(0, u64::MAX),
        "steps between frames of snapshots.xyz (0: final state only)", [];
    gsd: bool = false, [#[serde(skip_serializing_if = "std::ops::Not::not")]], flag [bool;],
        OUTPUT, "", Range::Choice(&["true", "false"]),
        "also write the frames as trajectory.gsd (HOOMD-blue's schema: HOOMD, gsd, freud, OVITO)",
        [.unset("false", Shown::Example("true"))];
    per_particle: bool = false, [#[serde(skip_serializing_if = "std::ops::Not::not")]],
        flag [bool;],
        OUTPUT, "", Range::Choice(&["true", "false"]),
        "at snapshot times also write per-particle forces, torques, virials and contacts.csv",
        [.unset("false", Shown::Example("true"))];
    checkpoint_every: String = "10m".into(), [], flag [Option<String>;],
        OUTPUT, "", Range::Form("a strain > 0 (e.g. 0.05) or a wall-clock time (90s, 10m, 2h)"),
        "checkpoint interval", [];
    seed: u64 = 1, [], flag [Option<u64>;],
        DRIVE, "", Range::Form("an integer >= 0"), "seed of the random initial configuration", [];
    init: Option<String> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [Option<PathBuf>; value_name = "FILE"],
        DRIVE, "", Range::Form("a file or a finished run directory"),
        "start from this state: extended XYZ (spherojam, OVITO, ASE), GSD, checkpoint or run directory; n, phi, box and strain come from it",
        [.unset("a random state", Shown::Example("\"start.xyz\""))];
    init_phi: Option<f64> = None, [#[serde(skip_serializing_if = "Option::is_none")]],
        flag [Option<f64>; value_name = "PHI"],
        DRIVE, "", Range::Open(0.0, 1.0),
        "with init: compress or expand the state affinely to this packing fraction first",
        [.unset("none", Shown::Example("0.64"))];
    backend: String = "auto".into(), [], flag [Option<String>;],
        EXEC, "", Range::Form("serial, rayon, simd, rayon-simd or auto"),
        "force backend (auto times each on this run's state and keeps the fastest)", [];
    threads: usize = 0, [], flag [Option<usize>;],
        EXEC, "", Range::Int(0, 4096), "threads, 0 for all cores", [];
    skin: f64 = DEFAULT_SKIN, [], flag [],
        DRIVE, "d", Range::OpenClosed(0.0, 2.0), "neighbour-list skin", [];
    out: String = "spherojam-run".into(), [], flag [Option<PathBuf>;],
        OUTPUT, "", Range::Form("a directory path"),
        "run directory (never overwritten without --force)", [];
    relax_p_stop: f64 = 1e-9, [], flag [Option<f64>;],
        RELAX, "k_e/d^3", Range::Positive, "stop when p falls below this", [];
    relax_time_max: f64 = 1e5, [], flag [Option<f64>;],
        RELAX, "t0", Range::Positive, "or after this much time without drive", [];
    fit_p_min: f64 = 1e-8, [], flag [Option<f64>;],
        RELAX, "k_e/d^3", Range::Positive,
        "lower end of the fit window of ln p(t), below fit_p_max", [];
    fit_p_max: f64 = 1e-4, [], flag [Option<f64>;],
        RELAX, "k_e/d^3", Range::Positive, "upper end of the fit window of ln p(t)", [];
}

/// The parameter of TOML key `key`.
pub fn param(key: &str) -> &'static Param {
    PARAMS.iter().find(|p| p.key == key).unwrap_or_else(|| panic!("no run parameter `{key}`"))
}

/// The one-line error for `key` outside `range` (the flag named where there is one).
pub fn range_err(key: &str, range: &str, value: impl std::fmt::Display) -> CliError {
    let flag = PARAMS.iter().any(|p| p.key == key && p.flag);
    if flag {
        CliError::Input(format!(
            "{key} must be {range}, got {value} (flag --{}, TOML key {key})",
            key.replace('_', "-")
        ))
    } else {
        CliError::Input(format!("{key} must be {range}, got {value} (TOML key {key})"))
    }
}

/// Checks a number against the range of its key.
pub fn check(key: &str, v: f64) -> Result<(), CliError> {
    let r = param(key).range;
    if r.contains(v) { Ok(()) } else { Err(range_err(key, &r.to_string(), v)) }
}

/// Checks every key of `config` that is set against its row of [`PARAMS`] (numbers against
/// their ranges, words against their choices), in the table's order, skipping the keys of
/// section `skip`; ranges that depend on other keys are checked where they are used.
pub fn check_table(config: &RunConfig, skip: &str) -> Result<(), CliError> {
    let keys = toml::Table::try_from(config).map_err(|e| CliError::Input(format!("{e}")))?;
    for p in PARAMS.iter().filter(|p| p.section != skip) {
        match (p.range, keys.get(p.key)) {
            (Range::Choice(_), Some(toml::Value::String(v))) => check_choice(p.key, v)?,
            (Range::Choice(_) | Range::Form(_), _) | (_, None) => {}
            (_, Some(toml::Value::Integer(v))) => check(p.key, *v as f64)?,
            (_, Some(toml::Value::Float(v))) => check(p.key, *v)?,
            (_, Some(v)) => return Err(range_err(p.key, &p.range.to_string(), v)),
        }
    }
    Ok(())
}

/// The section of the keys that only `relax` reads.
pub const RELAX_ONLY: &str = RELAX;

/// Checks a word against the choices of its key.
pub fn check_choice(key: &str, v: &str) -> Result<(), CliError> {
    match param(key).range {
        Range::Choice(words) if !words.contains(&v) => {
            Err(range_err(key, &param(key).range.to_string(), v))
        }
        _ => Ok(()),
    }
}

/// The defaults of `RunConfig::default()` as TOML values, by key.
fn defaults() -> toml::Table {
    toml::Table::try_from(RunConfig::default()).expect("the defaults serialise")
}

fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// The help line of a flag: doc, range, unit and default.
pub fn help(p: &Param) -> String {
    let d = defaults();
    let default = d.get(p.key).map(show).unwrap_or_else(|| p.unset.to_string());
    let unit = if p.unit.is_empty() { String::new() } else { format!(", in {}", p.unit) };
    let range = match p.range {
        Range::Choice(_) if p.key == "gsd" || p.key == "per_particle" => String::new(),
        r => format!(" ({r}{unit})"),
    };
    format!("{}{range} [{default}]", p.doc)
}

/// Keys whose flags may be given with `--resume` (extending a run to a larger strain).
const WITH_RESUME: [&str; 2] = ["strain", "transient"];

/// `cmd` with the help of every run-parameter flag of its `shear` and `relax` subcommands
/// taken from [`PARAMS`], and `--resume` conflicting with all of them but `WITH_RESUME`.
pub fn document(cmd: clap::Command) -> clap::Command {
    let runs = |sub: clap::Command| {
        let mut sub = sub;
        for p in PARAMS.iter().filter(|p| p.flag) {
            sub = sub.mut_arg(p.key, |a| a.help(help(p)));
        }
        let conflicts: Vec<&str> = ["config", "force"]
            .into_iter()
            .chain(PARAMS.iter().filter(|p| p.flag && !WITH_RESUME.contains(&p.key)).map(|p| p.key))
            .collect();
        sub.mut_arg("resume", |a| a.conflicts_with_all(conflicts))
    };
    cmd.mut_subcommand("shear", runs).mut_subcommand("relax", runs)
}

/// A fully commented default configuration file, every key with its doc, range and unit.
pub fn default_toml() -> String {
    let d = defaults();
    let mut out = String::from(
        "# spherojam run configuration (spherojam shear --config FILE, spherojam relax --config FILE).\n\
         # Every key is optional; flags override the file. Units: lengths in small-particle diameters d,\n\
         # masses in small-particle masses m, energies in k_e, time in t0 = sqrt(m d^2 / k_e).\n",
    );
    let mut section = "";
    for p in SECTIONS.iter().flat_map(|&s| PARAMS.iter().filter(move |p| p.section == s)) {
        if p.section != section {
            section = p.section;
            out += &format!("\n# --- {section} ---\n");
        }
        let unit = if p.unit.is_empty() { String::new() } else { format!(", in {}", p.unit) };
        let note = format!("# {}; {}{unit}", p.doc, p.range);
        let line = match (p.shown, d.get(p.key)) {
            (Shown::Default, Some(v)) => format!("{} = {v}", p.key),
            (Shown::Active(x), _) => format!("{} = {x}", p.key),
            (Shown::Example(x), _) => format!("# {} = {x}", p.key),
            (Shown::Default, None) => unreachable!("key `{}` has no default", p.key),
        };
        let note = match p.shown {
            Shown::Example(_) => format!("{note} [{}]", p.unset),
            _ => note,
        };
        out += &format!("{line:<24} {note}\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DEFAULT_STRAIN;
    use clap::{CommandFactory, Parser};

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        run: Sub,
    }
    #[derive(clap::Subcommand)]
    enum Sub {
        Shear(crate::config::RunArgs),
        Relax(crate::config::RunArgs),
    }

    /// The table holds every key of the configuration, once, and no other; every key that
    /// `RunConfig::default()` leaves unset has its default in words; the flags are exactly the
    /// table's flag keys, each documented from the table.
    #[test]
    fn the_table_matches_the_configuration_and_the_flags() {
        let full = RunConfig {
            protocol: Some("shear".into()),
            phi_convention: "seed".into(),
            axes: "long".into(),
            density: Some(1.0),
            small_axes: Some([1.0; 3]),
            big_axes: Some([1.0; 3]),
            strain: Some(1.0),
            steps: Some(1),
            transient: Some(0.1),
            gsd: true,
            per_particle: true,
            init: Some("x".into()),
            init_phi: Some(0.5),
            ..RunConfig::default()
        };
        let mut keys: Vec<String> = toml::Table::try_from(full).unwrap().keys().cloned().collect();
        let mut table: Vec<String> = PARAMS.iter().map(|p| p.key.to_string()).collect();
        keys.sort();
        table.sort();
        assert_eq!(keys, table);
        let d = defaults();
        for p in PARAMS {
            assert!(d.contains_key(p.key) || !p.unset.is_empty(), "{}: no default", p.key);
            assert!(!p.doc.is_empty(), "{}: no doc", p.key);
        }
        let cmd = document(Cli::command());
        let shear = cmd.find_subcommand("shear").unwrap();
        let mut flags: Vec<String> = shear
            .get_arguments()
            .map(|a| a.get_id().to_string())
            .filter(|id| !["config", "resume", "force", "quiet"].contains(&id.as_str()))
            .collect();
        let mut table_flags: Vec<String> =
            PARAMS.iter().filter(|p| p.flag).map(|p| p.key.to_string()).collect();
        flags.sort();
        table_flags.sort();
        assert_eq!(flags, table_flags);
        // The strain's default in words is the one `resolve` applies.
        assert_eq!(DEFAULT_STRAIN.to_string(), param("strain").unset);
        let phi = shear.get_arguments().find(|a| a.get_id() == "phi").unwrap();
        assert_eq!(
            phi.get_help().unwrap().to_string(),
            "packing fraction sum V_i / V (in (0, 1)) [0.65]"
        );
    }

    /// Ranges accept their ends as documented and refuse what lies outside, NaN included.
    #[test]
    fn ranges_hold_their_ends() {
        assert!(Range::Open(0.0, 1.0).contains(0.5) && !Range::Open(0.0, 1.0).contains(1.0));
        assert!(
            Range::Closed(0.1, 10.0).contains(10.0) && !Range::Closed(0.1, 10.0).contains(f64::NAN)
        );
        assert!(
            Range::OpenClosed(0.0, 2.0).contains(2.0) && !Range::OpenClosed(0.0, 2.0).contains(0.0)
        );
        assert!(!Range::Positive.contains(0.0) && !Range::Positive.contains(f64::INFINITY));
        assert!(Range::NonNegative.contains(0.0) && !Range::NonNegative.contains(-1e-300));
        assert!(Range::Int(1, 3).contains(3.0) && !Range::Int(1, 3).contains(1.5));
        assert_eq!(Range::Choice(&["cd", "rd"]).to_string(), "`cd` or `rd`");
        let e = check("phi", 1.2).unwrap_err().to_string();
        assert_eq!(e, "phi must be in (0, 1), got 1.2 (flag --phi, TOML key phi)");
        let e = check("skin", 3.0).unwrap_err().to_string();
        assert_eq!(e, "skin must be in (0, 2], got 3 (TOML key skin)");
    }
}
