//! `spherojam plot RUN_DIR --y p,z`: columns of a run's `timeseries.csv` against strain or
//! time.

use crate::error::CliError;
use crate::plot::{PlotSpec, Series, SeriesStyle, format_of, render};
use spherojam_io::table::{LastLine, TIMESERIES, TimeSeries};
use std::path::PathBuf;

/// The x axis of `spherojam plot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum XAxis {
    /// Simulation time.
    Time,
    /// Accumulated shear strain.
    Strain,
}

impl XAxis {
    fn column(self) -> &'static str {
        match self {
            XAxis::Time => "time",
            XAxis::Strain => "strain",
        }
    }
}

/// Arguments of `spherojam plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// Run directory (reads its timeseries.csv).
    pub run_dir: PathBuf,
    /// Columns of timeseries.csv to plot, comma separated (e.g. p,z or sigma,p_el).
    #[arg(long, value_delimiter = ',', required = true, num_args = 1)]
    pub y: Vec<String>,
    /// The x axis.
    #[arg(long, value_enum, default_value_t = XAxis::Strain)]
    pub x: XAxis,
    /// Logarithmic x axis (rows with x <= 0 are left out).
    #[arg(long = "log-x")]
    pub log_x: bool,
    /// Logarithmic y axis (values <= 0 are left out).
    #[arg(long = "log-y")]
    pub log_y: bool,
    /// Output file, .png or .svg (default: RUN_DIR/plot-COLUMNS.png).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

fn axis_label(name: &str, unit: &str) -> String {
    if unit.is_empty() || unit == "1" { name.to_string() } else { format!("{name} [{unit}]") }
}

/// `spherojam plot RUN_DIR --y p,z [--x time|strain] [--log-x] [--log-y] [-o FILE]`.
pub fn run(args: &PlotArgs) -> Result<(), CliError> {
    let names: Vec<String> = args.y.iter().map(|n| n.trim().to_string()).collect();
    if names.is_empty() || names.iter().any(String::is_empty) {
        return Err(CliError::Input(
            "plot: --y needs column names separated by commas, e.g. --y p,z".into(),
        ));
    }
    let out = match &args.output {
        Some(o) => o.clone(),
        None => args.run_dir.join(format!("plot-{}.png", names.join("-"))),
    };
    format_of(&out)?;
    let csv = args.run_dir.join(TIMESERIES);
    // A malformed last line (a run still writing) is left out.
    let table = TimeSeries::read(&csv, LastLine::MayBePartial)?;
    let find = |name: &str| {
        table.names.iter().position(|n| n == name).ok_or_else(|| {
            CliError::Input(format!(
                "{}: no column `{name}`; available: {}",
                csv.display(),
                table.names.join(", ")
            ))
        })
    };
    let xc = find(args.x.column())?;
    let mut series = Vec::with_capacity(names.len());
    let mut units = Vec::with_capacity(names.len());
    for name in &names {
        let c = find(name)?;
        let points: Vec<(f64, f64)> = table.rows.iter().map(|r| (r[xc], r[c])).collect();
        let style = if points.len() > 60 { SeriesStyle::Line } else { SeriesStyle::PointsAndLine };
        series.push(Series {
            label: axis_label(name, &table.units[c]),
            points,
            errors: None,
            style,
        });
        units.push(table.units[c].as_str());
    }
    // One unit for all: on the axis once, the legend holds the bare names.
    let y_label = if names.len() > 1 && units.iter().all(|u| *u == units[0]) {
        for (s, n) in series.iter_mut().zip(&names) {
            s.label.clone_from(n);
        }
        axis_label(&names.join(", "), units[0])
    } else {
        series.iter().map(|s| s.label.as_str()).collect::<Vec<_>>().join(", ")
    };
    let run_name = args
        .run_dir
        .canonicalize()
        .ok()
        .and_then(|d| d.file_name().map(|f| f.to_string_lossy().into_owned()))
        .unwrap_or_else(|| args.run_dir.display().to_string());
    let spec = PlotSpec {
        title: format!("{run_name}: {}", names.join(", ")),
        x_label: axis_label(&table.names[xc], &table.units[xc]),
        y_label,
        log_x: args.log_x,
        log_y: args.log_y,
        series,
    };
    render(&spec, &out)?;
    eprintln!("spherojam: plot written to {}", out.display());
    Ok(())
}
