//! `spherojam relaxation`: the fit of tau(phi) to the relaxation times.

use super::{FitArgs, est, fit_err, line, stats_json, write_json};
use crate::error::CliError;
use crate::plot::{PlotSpec, Series, SeriesStyle, render};
use serde_json::json;
use spherojam_analysis::fit::{Param, Point, RelaxationOptions, pool_realisations, relaxation};
use spherojam_io::table::{LastLine, TIMESERIES, Table, TimeSeries};
use std::path::{Path, PathBuf};

/// Arguments of `spherojam relaxation`.
#[derive(Debug, clap::Args)]
pub struct RelaxationArgs {
    #[command(flatten)]
    pub fit: FitArgs,
    /// Hold phi_J fixed at this value (the seed reads it off a plot); fitted otherwise.
    #[arg(long = "phi-j")]
    pub phi_j: Option<f64>,
    /// Fit only the densities whose (mean) tau exceeds this [t0] (the seed's rule: 1e3).
    #[arg(long = "tau-min", default_value_t = 0.0)]
    pub tau_min: f64,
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
    // Several realisations of a state become one point, with the error of their mean.
    let pooled = pool_realisations(&points);
    let states: Vec<Point> = pooled.iter().map(|(p, _)| *p).collect();
    let opts = RelaxationOptions {
        phi_j: a.phi_j.map(Param::Fixed),
        window: a.fit.window()?,
        tau_min: a.tau_min,
        refits: a.fit.refits,
        seed: a.fit.seed,
    };
    let f = relaxation(&states, &opts).map_err(fit_err)?;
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
    let multi = pooled.iter().any(|(_, n)| *n > 1);
    if multi {
        report += "states (realisations pooled: mean tau, error of the mean from their scatter)\n";
        report += "phi        gamma_dot  runs  tau            tau_err        fitted\n";
        for (k, (p, n)) in pooled.iter().enumerate() {
            let used = f.stats.rows.contains(&k);
            report += &format!(
                "{:<10} {:<10} {:<5} {:<14.6e} {:<14.6e} {}\n",
                p.phi,
                p.gamma_dot,
                n,
                p.y,
                p.y_err,
                if used { "yes" } else { "no" }
            );
        }
    }
    print!("{report}");
    write_json(
        &a.fit.json,
        &json!({"A": est(&f.a), "beta": est(&f.beta), "phi_J": est(&f.phi_j), "stats": stats_json(&f.stats),
                "tau_min": a.tau_min, "phi_J_fixed": a.phi_j.is_some(),
                "states": pooled.iter().enumerate().map(|(k, (p, n))| json!({"phi": p.phi, "shear_rate": p.gamma_dot, "realisations": n, "tau": p.y, "tau_err": p.y_err, "fitted": f.stats.rows.contains(&k)})).collect::<Vec<_>>(),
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
                series: if multi {
                    let means = Series {
                        label: "tau, mean of realisations".into(),
                        points: states.iter().map(|p| (f.phi_j.value - p.phi, p.y)).collect(),
                        errors: Some(states.iter().map(|p| p.y_err).collect()),
                        style: SeriesStyle::Points,
                    };
                    vec![taus, means, diss, curve]
                } else {
                    vec![taus, diss, curve]
                },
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
