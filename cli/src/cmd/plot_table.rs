//! `spherojam plot-table TABLE.csv`: the rheology, contact and orientation curves of a table
//! from `spherojam collect` against phi.

use crate::error::CliError;
use crate::plot::{PlotSpec, Series, SeriesStyle, grouped, render};
use spherojam_io::table::{LastLine, Table};
use std::path::PathBuf;

/// Arguments of `spherojam plot-table`.
#[derive(Debug, clap::Args)]
pub struct PlotTableArgs {
    /// Table from `spherojam collect`.
    pub table: PathBuf,
    /// rheology (eta_p and B_p against phi), contacts (z), or orientation (O_k and S2).
    #[arg(long, default_value = "rheology")]
    pub kind: String,
    /// Output file (.png or .svg) [the table with extension .KIND.png, e.g. t.contacts.png for t.csv].
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Keep only rows with this aspect ratio.
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Orientation plots: the shear rate to show [the lowest in the table].
    #[arg(long = "shear-rate")]
    pub shear_rate: Option<f64>,
}

/// Runs `spherojam plot-table`: one colour per shear rate (or per aspect ratio when the table
/// holds one shear rate).
pub fn run(a: &PlotTableArgs) -> Result<(), CliError> {
    let mut t = Table::read(&a.table, LastLine::Strict)?;
    if let Some(al) = a.alpha {
        t.retain(t.index("alpha")?, |x| x.parse::<f64>().is_ok_and(|x| (x - al).abs() < 1e-9));
        if t.is_empty() {
            return Err(CliError::Input(format!(
                "no rows with alpha = {al} in {}",
                a.table.display()
            )));
        }
    }
    // Orientation plots four quantities: one shear rate (the lowest unless --shear-rate), so
    // that each quantity keeps one colour.
    if a.kind == "orientation" {
        let mut rates: Vec<f64> =
            t.num("shear_rate")?.into_iter().filter(|x| !x.is_nan()).collect();
        rates.sort_by(f64::total_cmp);
        let want = a.shear_rate.or(rates.first().copied()).unwrap_or(0.0);
        t.retain(t.index("shear_rate")?, |x| {
            x.parse::<f64>().is_ok_and(|x| (x - want).abs() <= 1e-12 * want.abs())
        });
        if t.is_empty() {
            return Err(CliError::Input(format!(
                "no rows with shear_rate = {want} in {}",
                a.table.display()
            )));
        }
    }
    let (phi, g, alpha) = (t.num("phi")?, t.num("shear_rate")?, t.num("alpha")?);
    let mut rates = g.clone();
    rates.sort_by(f64::total_cmp);
    rates.dedup();
    let (keys, label): (Vec<f64>, Box<dyn Fn(f64) -> String>) = if rates.len() > 1 {
        (g.clone(), Box::new(|k| format!("gamma_dot = {k:.2e}")))
    } else {
        (alpha.clone(), Box::new(|k| format!("alpha = {k}")))
    };
    let quantity = |q: &str, suffix: &str| -> Result<Vec<Series>, CliError> {
        let (y, e) = (t.num(q)?, t.num(&format!("{q}_err"))?);
        let pts: Vec<(f64, f64, f64)> = (0..phi.len()).map(|r| (phi[r], y[r], e[r])).collect();
        let mut s = grouped(&keys, &pts, &label, SeriesStyle::PointsAndLine);
        for x in &mut s {
            x.label = format!("{suffix}{}", x.label);
        }
        Ok(s)
    };
    let out = a.output.clone().unwrap_or_else(|| a.table.with_extension(format!("{}.png", a.kind)));
    let spec = match a.kind.as_str() {
        "rheology" => {
            // eta_p (Newtonian) and B_p (Bagnold) on one log axis.
            let mut s = quantity("eta_p", "eta_p, ")?;
            s.extend(quantity("B_p", "B_p, ")?);
            PlotSpec {
                title: "Rheology: eta_p = p/gamma_dot and B_p = p/gamma_dot^2".into(),
                x_label: "phi".into(),
                y_label: "eta_p [k_e t0/d^3], B_p [k_e t0^2/d^3]".into(),
                log_x: false,
                log_y: true,
                series: s,
            }
        }
        "contacts" => PlotSpec {
            title: "Contact number".into(),
            x_label: "phi".into(),
            y_label: "z = 2 N_c / N".into(),
            log_x: false,
            log_y: false,
            series: quantity("z", "")?,
        },
        "orientation" => {
            let mut s = quantity("o_flow", "O_flow, ")?;
            s.extend(quantity("o_gradient", "O_gradient, ")?);
            s.extend(quantity("o_vorticity", "O_vorticity, ")?);
            s.extend(quantity("S2", "S2, ")?);
            PlotSpec {
                title: format!(
                    "Orientational order, gamma_dot = {:.2e}",
                    g.first().copied().unwrap_or(0.0)
                ),
                x_label: "phi".into(),
                y_label: "O_k = <(u.e_k)^2>, S2".into(),
                log_x: false,
                log_y: false,
                series: s,
            }
        }
        k => {
            return Err(CliError::Input(format!(
                "--kind must be rheology, contacts or orientation, got {k}"
            )));
        }
    };
    render(&spec, &out)?;
    eprintln!("spherojam: wrote {}", out.display());
    Ok(())
}
