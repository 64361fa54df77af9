//! `summary.json`: steady-state means with block-averaged standard errors (seed eq. 1.15,
//! block size chosen from the data), computed from `timeseries.csv` itself so that a resumed
//! run and an uninterrupted one give the same bytes. For `relax`, also the relaxation time from
//! a fit of `ln p` against time (with the decades of `p` it spans and its `R^2`, to judge how
//! exponential the decay was) and `tau_diss = 2 E / (sigma gamma_dot)` from the sheared part.

use spherojam_analysis::{BlockEstimate, block_average, line_fit};
use spherojam_core::Mat3;
use spherojam_core::largest_eigen;
use spherojam_io::summary::{Estimate, Nematic, Quantity, Relaxation, SteadyState, Summary};
use spherojam_io::table::TimeSeries;

fn est(e: &BlockEstimate) -> Estimate {
    Estimate { block_size: e.block_size, blocks: e.blocks, error: e.error, mean: e.mean }
}

fn ratio(a: &[f64], b: &[f64]) -> BlockEstimate {
    let ma = a.iter().sum::<f64>() / a.len() as f64;
    let mb = b.iter().sum::<f64>() / b.len() as f64;
    let r = ma / mb;
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - r * y).collect();
    let e = block_average(&d);
    BlockEstimate { mean: r, error: e.error / mb.abs(), block_size: e.block_size, blocks: e.blocks }
}

/// Computes the summary. `transient`: strain skipped from the first row's (a run started from a
/// sheared state begins at its strain); relax fit window `(p_min, p_max)`.
pub fn summarize(
    table: &TimeSeries,
    protocol: &str,
    transient: f64,
    fit: Option<(f64, f64)>,
) -> Summary {
    let rate_col = table.column("shear_rate", &(0..table.len()).collect::<Vec<_>>());
    let strain_col = table.column("strain", &(0..table.len()).collect::<Vec<_>>());
    let s0 = strain_col.first().copied().unwrap_or(0.0);
    let steady: Vec<usize> = (0..table.len())
        .filter(|&r| rate_col[r] > 0.0 && strain_col[r] - s0 >= transient)
        .collect();
    let mut q = SteadyState::default();
    let gamma = steady.first().map(|&r| rate_col[r]).unwrap_or(0.0);
    if steady.len() >= 4 {
        let p = table.column("p", &steady);
        let sigma = table.column("sigma", &steady);
        for name in [
            "p",
            "sigma",
            "energy",
            "z",
            "z_nr",
            "o_flow",
            "o_gradient",
            "o_vorticity",
            "p2_contacts",
            "rotation_rate",
        ] {
            q.set(name, est(&block_average(&table.column(name, &steady))));
        }
        let eta: Vec<f64> = p.iter().map(|x| x / gamma).collect();
        let bag: Vec<f64> = p.iter().map(|x| x / (gamma * gamma)).collect();
        q.eta_p = Some(est(&block_average(&eta)));
        q.B_p = Some(est(&block_average(&bag)));
        // The macroscopic friction coefficient sigma/p (not the Perram-Wertheim mu of a pair).
        q.friction = Some(est(&ratio(&sigma, &p)));
        q.p_el_over_p = Some(est(&ratio(&table.column("p_el", &steady), &p)));
        // S2 from the time-averaged order tensor (docs/physics.md), error from its projection.
        let comp = |n: &str| table.column(n, &steady);
        let (xx, yy, zz, xy, xz, yz) =
            (comp("q_xx"), comp("q_yy"), comp("q_zz"), comp("q_xy"), comp("q_xz"), comp("q_yz"));
        let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let qm = Mat3::new(m(&xx), m(&xy), m(&xz), m(&xy), m(&yy), m(&yz), m(&xz), m(&yz), m(&zz));
        let (s2, dir) = largest_eigen(&qm);
        let proj: Vec<f64> = (0..steady.len())
            .map(|k| {
                let qk = Mat3::new(xx[k], xy[k], xz[k], xy[k], yy[k], yz[k], xz[k], yz[k], zz[k]);
                dir.dot(&(qk * dir))
            })
            .collect();
        let e = block_average(&proj);
        q.S2 = Some(Nematic {
            block_size: e.block_size,
            blocks: e.blocks,
            director: [dir.x, dir.y, dir.z],
            error: e.error,
            mean: s2,
        });
    }
    let mut relaxation = None;
    if let Some((pmin, pmax)) = fit {
        let relax: Vec<usize> = (0..table.len()).filter(|&r| rate_col[r] == 0.0).collect();
        let t = table.column("time", &relax);
        let p = table.column("p", &relax);
        let t0 = t.first().copied().unwrap_or(0.0);
        let (x, y): (Vec<f64>, Vec<f64>) = t
            .iter()
            .zip(&p)
            .filter(|&(_, &p)| p > pmin && p < pmax)
            .map(|(t, p)| (t - t0, p.ln()))
            .unzip();
        let mut r = Relaxation {
            decades: None,
            fit_window: [pmin, pmax],
            note: None,
            points: x.len(),
            r_squared: None,
            tau: None,
            tau_diss: None,
        };
        match line_fit(&x, &y) {
            Some(f) if f.slope < 0.0 => {
                r.tau = Some(Quantity {
                    error: f.slope_error / (f.slope * f.slope),
                    mean: -1.0 / f.slope,
                });
                // How much of an exponential the fit saw: decades of p, and the line's R^2.
                let (lo, hi) = y
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                r.decades = Some((hi - lo) / std::f64::consts::LN_10);
                r.r_squared = Some(f.r_squared);
            }
            Some(_) => r.note = Some("ln p does not decrease in the fit window".into()),
            None => {
                r.note = Some(
                    "fewer than 3 samples in the fit window: widen it or sample more often".into(),
                )
            }
        }
        let finite = |v: Option<Estimate>| v.filter(|v| v.mean.is_finite() && v.error.is_finite());
        if let (Some(e), Some(s)) = (finite(q.energy), finite(q.sigma)) {
            let (e, de, s, ds) = (e.mean, e.error, s.mean, s.error);
            let td = 2.0 * e / (s * gamma);
            let err = td * ((de / e).powi(2) + (ds / s).powi(2)).sqrt();
            r.tau_diss = Some(Quantity { error: err, mean: td });
        }
        relaxation = Some(r);
    }
    Summary {
        protocol: protocol.into(),
        relaxation,
        samples: steady.len(),
        shear_rate: gamma,
        steady_state: q,
        transient_strain: transient,
    }
}
