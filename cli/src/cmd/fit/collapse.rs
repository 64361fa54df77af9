//! `spherojam collapse`: the pressure (or stress) scaling collapse.

use super::{FitArgs, est, fit_err, line, stats_json, write_json};
use crate::error::CliError;
use crate::plot::{PlotSpec, Series, SeriesStyle, grouped, render};
use serde_json::json;
use spherojam_analysis::fit::{CollapseFit, CollapseOptions, Point, collapse};
use spherojam_io::table::{LastLine, Table};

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
