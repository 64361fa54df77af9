//! `spherojam mapping`: the soft-to-hard mapping.

use super::{FitArgs, est, fit_err, line, stats_json, write_json};
use crate::error::CliError;
use crate::plot::{PlotSpec, Series, SeriesStyle, grouped, render};
use serde_json::json;
use spherojam_analysis::fit::{MappingOptions, MappingPoint, Param, mapping};
use spherojam_io::table::{LastLine, Table};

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
