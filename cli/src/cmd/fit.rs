//! `spherojam collapse | mapping | relaxation TABLE.csv`: the fits of `spherojam_analysis::fit`
//! on a table from `spherojam collect`, with a report on standard output, optional JSON, and
//! plots.
//!
//! Conventions (the seed's, section 1.3.1.2): `X = (phi - phi_J) gamma_dot^h` with `h < 0`,
//! `beta = (q - 1)/h`, mapping exponent `w = -h/(2q)` on the energy.

use crate::error::CliError;
use crate::plot::{PlotSpec, Series, SeriesStyle, grouped, render};
use serde_json::json;
use spherojam_analysis::fit::{
    CollapseFit, CollapseOptions, Estimate, FitStats, MappingOptions, MappingPoint, Param, Point,
    RelaxationOptions, Window, collapse, mapping, relaxation,
};
use spherojam_io::table::{LastLine, TIMESERIES, Table, TimeSeries};
use std::path::{Path, PathBuf};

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

/// Arguments of `spherojam collapse`.
#[derive(Debug, clap::Args)]
pub struct CollapseArgs {
    #[command(flatten)]
    pub fit: FitArgs,
    /// Quantity to collapse: p or sigma.
    #[arg(long, default_value = "p")]
    pub quantity: String,
    /// Order n of the polynomial in X.
    #[arg(long, default_value_t = 5)]
    pub order: usize,
    /// Keep only points with |X| <= this.
    #[arg(long = "x-max")]
    pub x_max: Option<f64>,
    /// Initial phi_J.
    #[arg(long = "phi-j", default_value_t = 0.64)]
    pub phi_j: f64,
    /// Initial q.
    #[arg(long, default_value_t = 0.3)]
    pub q: f64,
    /// Initial h (< 0 in the seed's convention).
    #[arg(long, default_value_t = -0.2, allow_negative_numbers = true)]
    pub h: f64,
}

/// Runs `spherojam collapse`.
pub fn run_collapse(a: &CollapseArgs) -> Result<(), CliError> {
    if a.quantity != "p" && a.quantity != "sigma" {
        return Err(CliError::Input(format!("--quantity must be p or sigma, got {}", a.quantity)));
    }
    if a.order > 12 {
        return Err(CliError::Input(format!("--order must be in [0, 12], got {}", a.order)));
    }
    let t = Table::read(&a.fit.table, LastLine::Strict)?;
    let rows = a.fit.rows(&t)?;
    let (phi, g, y, ye) = (
        t.num("phi")?,
        t.num("shear_rate")?,
        t.num(&a.quantity)?,
        t.num(&format!("{}_err", a.quantity))?,
    );
    let points: Vec<Point> = rows
        .iter()
        .map(|&r| Point { phi: phi[r], gamma_dot: g[r], y: y[r], y_err: ye[r] })
        .collect();
    let opts = CollapseOptions {
        order: a.order,
        window: a.fit.window()?,
        x_max: a.x_max,
        phi_j: a.phi_j,
        q: a.q,
        h: a.h,
        refits: a.fit.refits,
        seed: a.fit.seed,
    };
    let f = collapse(&points, &opts).map_err(fit_err)?;
    let mut report = format!(
        "collapse of {q}: {q} = gamma_dot^q exp(sum a_i X^i), X = (phi - phi_J) gamma_dot^h (seed convention, h < 0)\n",
        q = a.quantity
    );
    report += &line("phi_J", &f.phi_j);
    report += &line("q", &f.q);
    report += &line("h", &f.h);
    report += &line("beta", &f.beta);
    for (i, ai) in f.a.iter().enumerate() {
        report += &line(&format!("a_{i}"), ai);
    }
    report += &format!(
        "chi2/dof   = {:.3} ({} dof), {} points, {} refits ({} failed), w = -h/(2q) = {:.4}\n",
        f.stats.chi2_per_dof,
        f.stats.dof,
        f.stats.points,
        f.stats.refits,
        f.stats.failed_refits,
        f.mapping_exponent()
    );
    print!("{report}");
    write_json(
        &a.fit.json,
        &json!({"quantity": a.quantity, "phi_J": est(&f.phi_j), "q": est(&f.q), "h": est(&f.h), "beta": est(&f.beta),
                "a": f.a.iter().map(est).collect::<Vec<_>>(), "w": f.mapping_exponent(), "stats": stats_json(&f.stats),
                "convention": "X = (phi - phi_J) gamma_dot^h, h < 0, beta = (q - 1)/h"}),
    )?;
    if let Some(p) = &a.fit.plot {
        render(&collapse_plot(&a.quantity, &points, &f), p)?;
    }
    Ok(())
}

fn collapse_plot(q: &str, points: &[Point], f: &CollapseFit) -> PlotSpec {
    let used: Vec<usize> = f.stats.rows.clone();
    let pts: Vec<(f64, f64, f64)> = used
        .iter()
        .map(|&i| {
            let p = &points[i];
            let s = p.gamma_dot.powf(-f.q.value);
            ((p.phi - f.phi_j.value) * p.gamma_dot.powf(f.h.value), p.y * s, p.y_err * s)
        })
        .collect();
    let keys: Vec<f64> = used.iter().map(|&i| points[i].gamma_dot).collect();
    let mut series = grouped(&keys, &pts, |g| format!("gamma_dot = {g:.2e}"), SeriesStyle::Points);
    let (lo, hi) =
        pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.0), h.max(p.0)));
    let curve: Vec<(f64, f64)> = (0..=200)
        .map(|k| {
            let x = lo + (hi - lo) * k as f64 / 200.0;
            (x, f.a.iter().enumerate().map(|(i, a)| a.value * x.powi(i as i32)).sum::<f64>().exp())
        })
        .collect();
    series.push(Series {
        label: "fit".into(),
        points: curve,
        errors: None,
        style: SeriesStyle::Line,
    });
    PlotSpec {
        title: format!(
            "Scaling collapse of {q}: phi_J = {:.4}, beta = {:.2}",
            f.phi_j.value, f.beta.value
        ),
        x_label: "X = (phi - phi_J) gamma_dot^h".into(),
        y_label: format!("{q} gamma_dot^-q [k_e/d^3]"),
        log_x: false,
        log_y: true,
        series,
    }
}

/// Arguments of `spherojam mapping`.
#[derive(Debug, clap::Args)]
pub struct MappingArgs {
    #[command(flatten)]
    pub fit: FitArgs,
    /// Hold the energy exponent w fixed at this value (e.g. -h/(2q) from a collapse); free
    /// otherwise.
    #[arg(long)]
    pub w: Option<f64>,
    /// Initial w when it is free (every row must have phi_J - phi + c E^w > 0 at the start).
    #[arg(long = "w-start", default_value_t = 0.5, conflicts_with = "w")]
    pub w_start: f64,
    /// Initial c (the seed's figure: 1.9).
    #[arg(long, default_value_t = 1.0)]
    pub c: f64,
    /// Initial phi_J.
    #[arg(long = "phi-j", default_value_t = 0.64)]
    pub phi_j: f64,
    /// Initial beta.
    #[arg(long, default_value_t = 2.5)]
    pub beta: f64,
}

/// Runs `spherojam mapping`.
pub fn run_mapping(a: &MappingArgs) -> Result<(), CliError> {
    let t = Table::read(&a.fit.table, LastLine::Strict)?;
    let rows = a.fit.rows(&t)?;
    let (phi, g, e, y, ye) = (
        t.num("phi")?,
        t.num("shear_rate")?,
        t.num("energy")?,
        t.num("eta_p")?,
        t.num("eta_p_err")?,
    );
    let points: Vec<MappingPoint> = rows
        .iter()
        .map(|&r| MappingPoint { phi: phi[r], gamma_dot: g[r], e: e[r], y: y[r], y_err: ye[r] })
        .collect();
    let opts = MappingOptions {
        phi_j: Param::Free(a.phi_j),
        c: Param::Free(a.c),
        w: a.w.map_or(Param::Free(a.w_start), Param::Fixed),
        beta: Param::Free(a.beta),
        window: a.fit.window()?,
        refits: a.fit.refits,
        seed: a.fit.seed,
    };
    let f = mapping(&points, &opts).map_err(fit_err)?;
    let mut report = String::from(
        "soft-to-hard mapping (seed eq. 1.18): eta_p = A (phi_J - phi + c E^w)^(-beta)\n",
    );
    for (n, v) in [("A", &f.a), ("c", &f.c), ("w", &f.w), ("beta", &f.beta), ("phi_J", &f.phi_j)] {
        report += &line(n, v);
    }
    report += &format!(
        "chi2/dof   = {:.3} ({} dof), {} points\n",
        f.stats.chi2_per_dof, f.stats.dof, f.stats.points
    );
    print!("{report}");
    write_json(
        &a.fit.json,
        &json!({"A": est(&f.a), "c": est(&f.c), "w": est(&f.w), "beta": est(&f.beta), "phi_J": est(&f.phi_j), "w_fixed": a.w.is_some(), "stats": stats_json(&f.stats)}),
    )?;
    if let Some(p) = &a.fit.plot {
        let used = &f.stats.rows;
        let pts: Vec<(f64, f64, f64)> = used
            .iter()
            .map(|&i| {
                let q = &points[i];
                (f.phi_j.value - q.phi + f.c.value * q.e.powf(f.w.value), q.y, q.y_err)
            })
            .collect();
        let keys: Vec<f64> = used.iter().map(|&i| points[i].gamma_dot).collect();
        let mut series =
            grouped(&keys, &pts, |g| format!("gamma_dot = {g:.2e}"), SeriesStyle::Points);
        let (lo, hi) = pts
            .iter()
            .filter(|p| p.0 > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(l, h), p| (l.min(p.0), h.max(p.0)));
        let curve = (0..=100)
            .map(|k| {
                let x = lo * (hi / lo).powf(k as f64 / 100.0);
                (x, f.a.value * x.powf(-f.beta.value))
            })
            .collect();
        series.push(Series {
            label: "A x^-beta".into(),
            points: curve,
            errors: None,
            style: SeriesStyle::Line,
        });
        render(
            &PlotSpec {
                title: format!(
                    "Soft-to-hard mapping: beta = {:.2}, phi_J = {:.4}",
                    f.beta.value, f.phi_j.value
                ),
                x_label: "phi_J - phi_eff = phi_J - phi + c E^w".into(),
                y_label: "eta_p = p / gamma_dot [k_e t0 / d^3]".into(),
                log_x: true,
                log_y: true,
                series,
            },
            p,
        )?;
    }
    Ok(())
}

/// Arguments of `spherojam relaxation`.
#[derive(Debug, clap::Args)]
pub struct RelaxationArgs {
    #[command(flatten)]
    pub fit: FitArgs,
    /// Hold phi_J fixed at this value; free otherwise.
    #[arg(long = "phi-j")]
    pub phi_j: Option<f64>,
    /// Also plot ln p(t) of every relax run of the table here.
    #[arg(long = "plot-decays")]
    pub plot_decays: Option<PathBuf>,
}

/// Runs `spherojam relaxation`.
pub fn run_relaxation(a: &RelaxationArgs) -> Result<(), CliError> {
    if let Some(p) = &a.plot_decays {
        crate::plot::format_of(p)?;
    }
    let t = Table::read(&a.fit.table, LastLine::Strict)?;
    let rows = a.fit.rows(&t)?;
    let proto = t.text("protocol")?;
    let rows: Vec<usize> = rows.into_iter().filter(|&r| proto[r] == "relax").collect();
    if rows.is_empty() {
        return Err(CliError::Input(
            "the table has no relax runs (from `spherojam relax` sweeps)".into(),
        ));
    }
    let (phi, g, tau, te, td, tde) = (
        t.num("phi")?,
        t.num("shear_rate")?,
        t.num("tau")?,
        t.num("tau_err")?,
        t.num("tau_diss")?,
        t.num("tau_diss_err")?,
    );
    let points: Vec<Point> = rows
        .iter()
        .map(|&r| Point { phi: phi[r], gamma_dot: g[r], y: tau[r], y_err: te[r] })
        .collect();
    let opts = RelaxationOptions {
        phi_j: a.phi_j,
        window: a.fit.window()?,
        refits: a.fit.refits,
        seed: a.fit.seed,
    };
    let f = relaxation(&points, &opts).map_err(fit_err)?;
    let mut report = String::from("relaxation time: tau = A (phi_J - phi)^(-beta)\n");
    for (n, v) in [("A", &f.a), ("beta", &f.beta), ("phi_J", &f.phi_j)] {
        report += &line(n, v);
    }
    report += &format!(
        "chi2/dof   = {:.3} ({} dof), {} points\n",
        f.stats.chi2_per_dof, f.stats.dof, f.stats.points
    );
    report += "phi        tau            tau_diss       tau/tau_diss\n";
    for &r in &rows {
        report +=
            &format!("{:<10} {:<14.6e} {:<14.6e} {:.3}\n", phi[r], tau[r], td[r], tau[r] / td[r]);
    }
    print!("{report}");
    write_json(
        &a.fit.json,
        &json!({"A": est(&f.a), "beta": est(&f.beta), "phi_J": est(&f.phi_j), "stats": stats_json(&f.stats),
                "runs": rows.iter().map(|&r| json!({"phi": phi[r], "tau": tau[r], "tau_err": te[r], "tau_diss": td[r], "tau_diss_err": tde[r]})).collect::<Vec<_>>()}),
    )?;
    if let Some(p) = &a.fit.plot {
        let x = |r: usize| f.phi_j.value - phi[r];
        let taus = Series {
            label: "tau (fit of ln p)".into(),
            points: rows.iter().map(|&r| (x(r), tau[r])).collect(),
            errors: Some(rows.iter().map(|&r| te[r]).collect()),
            style: SeriesStyle::Points,
        };
        let diss = Series {
            label: "tau_diss = 2E/(sigma gamma_dot)".into(),
            points: rows.iter().map(|&r| (x(r), td[r])).collect(),
            errors: Some(rows.iter().map(|&r| tde[r]).collect()),
            style: SeriesStyle::Points,
        };
        let (lo, hi) = rows
            .iter()
            .map(|&r| x(r))
            .filter(|v| *v > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
        let curve = Series {
            label: format!("A (phi_J - phi)^-beta, beta = {:.2}", f.beta.value),
            points: (0..=100)
                .map(|k| {
                    let v = lo * (hi / lo).powf(k as f64 / 100.0);
                    (v, f.a.value * v.powf(-f.beta.value))
                })
                .collect(),
            errors: None,
            style: SeriesStyle::Line,
        };
        render(
            &PlotSpec {
                title: format!("Relaxation time, phi_J = {:.4}", f.phi_j.value),
                x_label: "phi_J - phi".into(),
                y_label: "tau [t0]".into(),
                log_x: true,
                log_y: true,
                series: vec![taus, diss, curve],
            },
            p,
        )?;
    }
    if let Some(p) = &a.plot_decays {
        let dirs = t.text("dir")?;
        let mut series = Vec::new();
        for &r in &rows {
            let ts = TimeSeries::read(&Path::new(dirs[r]).join(TIMESERIES), LastLine::Strict)?;
            let all: Vec<usize> = (0..ts.len()).collect();
            let (time, rate, pr) =
                (ts.column("time", &all), ts.column("shear_rate", &all), ts.column("p", &all));
            let t0 = rate.iter().position(|&g| g == 0.0).map(|k| time[k]).unwrap_or(0.0);
            let pts: Vec<(f64, f64)> =
                (0..all.len()).filter(|&k| rate[k] == 0.0).map(|k| (time[k] - t0, pr[k])).collect();
            series.push(Series {
                label: format!("phi = {}", phi[r]),
                points: pts,
                errors: None,
                style: SeriesStyle::Line,
            });
        }
        render(
            &PlotSpec {
                title: "Pressure decay after the shear stops".into(),
                x_label: "t - t_stop [t0]".into(),
                y_label: "p [k_e/d^3]".into(),
                log_x: false,
                log_y: true,
                series,
            },
            p,
        )?;
    }
    Ok(())
}
