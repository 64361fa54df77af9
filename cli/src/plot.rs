//! Plots: a small layer over `plotters` that draws line and point series (with optional
//! vertical error bars, linear or logarithmic axes and a legend) to PNG or SVG, and the
//! `spherojam plot RUN_DIR --y p,z` command that plots columns of a run's `timeseries.csv`.
//!
//! Text is rendered with DejaVu Sans embedded in the binary (`assets/DejaVuSans.ttf`), so no
//! system fonts, fontconfig or freetype are needed. PNG files are encoded with the `png` crate
//! from plotters' RGB buffer.
//!
//! Logarithmic axes are drawn as linear axes over `log10` of the data with tick labels
//! `10ⁿ`, `2×10ⁿ`, ...: that gives readable ticks for any span, including less than a decade.

use crate::error::CliError;
use plotters::coord::Shift;
use plotters::prelude::*;
use spherojam_io::table::{LastLine, TIMESERIES, TimeSeries};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Default image size in pixels (width, height).
pub const DEFAULT_SIZE: (u32, u32) = (1000, 700);

/// The font family name under which the embedded font is registered.
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// One data set of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points `(x, y)`; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Half-lengths of vertical error bars, one per point (`y - e` to `y + e`); a non-finite
    /// entry draws no bar.
    pub errors: Option<Vec<f64>>,
    /// How the points are drawn.
    pub style: SeriesStyle,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesStyle {
    /// Markers only.
    Points,
    /// A line through the points in their order.
    Line,
    /// Both.
    PointsAndLine,
}

/// A complete plot.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotSpec {
    /// Title above the plot (none when empty).
    pub title: String,
    /// Label of the x axis, with its unit, e.g. `time [t0]`.
    pub x_label: String,
    /// Label of the y axis, with its unit.
    pub y_label: String,
    /// Logarithmic x axis (points with `x <= 0` are dropped).
    pub log_x: bool,
    /// Logarithmic y axis (points with `y <= 0` are dropped; error bars reaching below zero
    /// are cut at the bottom of the plot).
    pub log_y: bool,
    /// The data, drawn in order, one palette colour each.
    pub series: Vec<Series>,
}

/// Output format, chosen by the file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `.png`
    Png,
    /// `.svg`
    Svg,
}

/// The format of a plot file from its extension (`.png` or `.svg`, any case).
pub fn format_of(path: &Path) -> Result<Format, CliError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(Format::Png),
        Some("svg") => Ok(Format::Svg),
        other => Err(CliError::Input(format!(
            "{}: cannot tell the plot format from {}: name the file .png or .svg",
            path.display(),
            match other {
                Some(e) => format!("the extension `.{e}`"),
                None => "a name without extension".into(),
            }
        ))),
    }
}

/// Renders `spec` to `path` at [`DEFAULT_SIZE`]; PNG or SVG by the extension of `path`.
pub fn render(spec: &PlotSpec, path: &Path) -> Result<(), CliError> {
    render_with_size(spec, path, DEFAULT_SIZE)
}

/// Renders `spec` to `path` at `size` pixels (each side 200 to 8000).
pub fn render_with_size(spec: &PlotSpec, path: &Path, size: (u32, u32)) -> Result<(), CliError> {
    let format = format_of(path)?;
    if !(200..=8000).contains(&size.0) || !(200..=8000).contains(&size.1) {
        return Err(CliError::Input(format!(
            "plot size {}x{} px is out of range: each side must be 200 to 8000",
            size.0, size.1
        )));
    }
    let prepared = prepare(spec)?;
    let werr = |msg: String| CliError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(msg),
    };
    let bytes = match format {
        Format::Png => {
            ensure_font()?;
            let (w, h) = size;
            let mut buf = vec![0u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
                draw(&root, spec, &prepared).map_err(werr)?;
                root.present().map_err(|e| werr(e.to_string()))?;
            }
            encode_png(&buf, size).map_err(|e| werr(e.to_string()))?
        }
        Format::Svg => {
            ensure_font()?;
            let mut text = String::new();
            {
                let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
                draw(&root, spec, &prepared).map_err(werr)?;
                root.present().map_err(|e| werr(e.to_string()))?;
            }
            text.into_bytes()
        }
    };
    std::fs::write(path, bytes)
        .map_err(|source| CliError::Write { path: path.to_path_buf(), source })
}

fn ensure_font() -> Result<(), CliError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(CliError::Input("the embedded plot font could not be loaded".into()))
    }
}

fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(out)
}

/// Fixed palette (Tableau 10), cycled.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A series in plot coordinates (`log10` applied on log axes), non-finite and dropped points
/// removed.
struct PreparedSeries {
    points: Vec<(f64, f64)>,
    /// `(x, y_low, y_high)` in plot coordinates; `y_low` may be `-inf` (cut at the bottom).
    bars: Vec<(f64, f64, f64)>,
}

struct Prepared {
    series: Vec<PreparedSeries>,
    x: Axis,
    y: Axis,
}

/// One axis: range and ticks in plot coordinates.
struct Axis {
    lo: f64,
    hi: f64,
    /// Labelled ticks.
    ticks: Vec<(f64, String)>,
    /// Minor grid lines.
    minor: Vec<f64>,
}

fn to_plot(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() {
        None
    } else if log {
        (v > 0.0).then(|| v.log10())
    } else {
        Some(v)
    }
}

fn prepare(spec: &PlotSpec) -> Result<Prepared, CliError> {
    if spec.series.is_empty() {
        return Err(CliError::Input("nothing to plot: the plot has no series".into()));
    }
    let mut series = Vec::with_capacity(spec.series.len());
    for s in &spec.series {
        if let Some(e) = s.errors.as_ref().filter(|e| e.len() != s.points.len()) {
            return Err(CliError::Input(format!(
                "series `{}` has {} points but {} error bars",
                s.label,
                s.points.len(),
                e.len()
            )));
        }
        let finite = s.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).count();
        if finite == 0 {
            return Err(CliError::Input(format!(
                "series `{}` has no finite points to plot ({} points given)",
                s.label,
                s.points.len()
            )));
        }
        let mut points = Vec::with_capacity(finite);
        let mut bars = Vec::new();
        for (k, &(x, y)) in s.points.iter().enumerate() {
            let (Some(px), Some(py)) = (to_plot(x, spec.log_x), to_plot(y, spec.log_y)) else {
                continue;
            };
            points.push((px, py));
            let Some(e) = s.errors.as_ref().map(|e| e[k].abs()) else { continue };
            if !e.is_finite() || e == 0.0 {
                continue;
            }
            let hi = to_plot(y + e, spec.log_y);
            let lo = if spec.log_y {
                to_plot(y - e, true).or(Some(f64::NEG_INFINITY))
            } else {
                to_plot(y - e, false)
            };
            if let (Some(lo), Some(hi)) = (lo, hi) {
                bars.push((px, lo, hi));
            }
        }
        if points.is_empty() {
            let axes = match (spec.log_x, spec.log_y) {
                (true, true) => "x or y",
                (true, false) => "x",
                _ => "y",
            };
            return Err(CliError::Input(format!(
                "series `{}` has no points with positive {axes} for the logarithmic axis ({finite} finite points, all <= 0): plot it on a linear axis",
                s.label
            )));
        }
        series.push(PreparedSeries { points, bars });
    }
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (xlo, xhi) = extent(xs);
    let ys = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1).chain(s.bars.iter().flat_map(|b| [b.1, b.2])));
    let (ylo, yhi) = extent(ys.filter(|v| v.is_finite()));
    let x = axis(xlo, xhi, spec.log_x);
    let y = axis(ylo, yhi, spec.log_y);
    // Bars cut by the log axis end at its bottom.
    for s in &mut series {
        for b in &mut s.bars {
            b.1 = b.1.max(y.lo);
        }
    }
    Ok(Prepared { series, x, y })
}

fn extent(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// Padded range and ticks for data in `[lo, hi]` (plot coordinates).
fn axis(lo: f64, hi: f64, log: bool) -> Axis {
    let span = hi - lo;
    let (lo, hi) = if span > 0.0 && span.is_finite() {
        (lo - 0.05 * span, hi + 0.05 * span)
    } else if log {
        (lo - 0.5, hi + 0.5)
    } else {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - d, hi + d)
    };
    let (ticks, minor) = if log { log_ticks(lo, hi) } else { linear_ticks(lo, hi) };
    Axis { lo, hi, ticks, minor }
}

/// A "nice" step (1, 2 or 5 times a power of ten) giving about `target` intervals.
fn nice_step(span: f64, target: f64) -> (f64, f64) {
    let raw = span / target;
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let m = if norm < 1.5 {
        1.0
    } else if norm < 3.0 {
        2.0
    } else if norm < 7.0 {
        5.0
    } else {
        10.0
    };
    (m * mag, m)
}

/// Multiples of `step` in `[lo, hi]`.
fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let (a, b) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
    (a..=b).map(|k| k as f64 * step).collect()
}

fn linear_ticks(lo: f64, hi: f64) -> (Vec<(f64, String)>, Vec<f64>) {
    let (step, m) = nice_step(hi - lo, 6.0);
    let values = multiples(lo, hi, step);
    let minor = multiples(lo, hi, step / if m == 2.0 { 4.0 } else { 5.0 });
    let big = values.iter().fold(0f64, |a, v| a.max(v.abs()));
    let ticks = values.iter().map(|&v| (v, linear_label(v, step, big))).collect();
    (ticks, minor)
}

/// Label of the tick `v` on a linear axis with tick spacing `step` and largest |tick| `big`.
fn linear_label(v: f64, step: f64, big: f64) -> String {
    if v.abs() < step * 1e-6 {
        return "0".into();
    }
    let step_exp = step.log10().floor() as i32;
    if !(1e-3..1e5).contains(&big) {
        let e = big.log10().floor() as i32;
        let decimals = (e - step_exp).max(0) as usize;
        let mant = v / 10f64.powi(e);
        format!("{mant:.decimals$}×10{}", superscript(e))
    } else {
        let decimals = (-step_exp).max(0) as usize;
        format!("{v:.decimals$}")
    }
}

fn superscript(e: i32) -> String {
    e.to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect()
}

/// Ticks of a log axis over `[lo, hi]` in `log10` units.
fn log_ticks(lo: f64, hi: f64) -> (Vec<(f64, String)>, Vec<f64>) {
    let span = hi - lo;
    if span < 1.0 {
        // Less than a decade: linear ticks in the data, with a step that suits the lower half
        // (where the log axis spreads values most), thinned where they crowd at the top.
        let (vlo, vmid, vhi) = (10f64.powf(lo), 10f64.powf(lo + span / 2.0), 10f64.powf(hi));
        let (step, _) = nice_step(vmid - vlo, 3.0);
        let candidates: Vec<f64> =
            multiples(vlo, vhi, step).into_iter().filter(|&v| v > 0.0).collect();
        let big = candidates.iter().fold(0f64, |a, v| a.max(v.abs()));
        let mut ticks: Vec<(f64, String)> = Vec::new();
        for &v in &candidates {
            let at = v.log10();
            if ticks.last().is_none_or(|t| at - t.0 >= span / 8.0) {
                ticks.push((at, linear_label(v, step, big)));
            }
        }
        let minor = candidates.into_iter().map(f64::log10).collect();
        return (ticks, minor);
    }
    let (d0, d1) = (lo.floor() as i32, hi.ceil() as i32);
    let in_range = |v: f64| v >= lo - 1e-12 && v <= hi + 1e-12;
    // Fewer than three decade ticks: label 2 and 5 times the decades too.
    let decades = (d0..=d1).filter(|&d| in_range(f64::from(d))).count();
    let mantissas: &[f64] = if decades < 3 { &[1.0, 2.0, 5.0] } else { &[1.0] };
    let every = ((span / 8.0).ceil() as i32).max(1);
    let mut ticks = Vec::new();
    let mut minor = Vec::new();
    for d in d0..=d1 {
        for &m in mantissas {
            let v = m.log10() + f64::from(d);
            if in_range(v) && (m != 1.0 || d.rem_euclid(every) == 0) {
                ticks.push((v, log_label(m, d, mantissas.len() > 1)));
            }
        }
        if span <= 6.0 {
            for m in 2..=9 {
                let v = f64::from(m).log10() + f64::from(d);
                if in_range(v) {
                    minor.push(v);
                }
            }
        } else if every > 1 && in_range(f64::from(d)) {
            minor.push(f64::from(d));
        }
    }
    (ticks, minor)
}

/// Label of `m 10^d` on a log axis; `mixed` when 2 and 5 times the decades are labelled too
/// (then small decades read as decimals like their neighbours).
fn log_label(m: f64, d: i32, mixed: bool) -> String {
    if m == 1.0 && !(mixed && (-3..=3).contains(&d)) {
        format!("10{}", superscript(d))
    } else if (-3..=3).contains(&d) {
        let v = m * 10f64.powi(d);
        let decimals = (-d).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{m}×10{}", superscript(d))
    }
}

/// Where the legend covers the least data: the corners first, then the middles of the edges.
/// `plot` is the plotting area and `legend` the legend box, both in pixels.
fn legend_position(
    spec: &PlotSpec,
    p: &Prepared,
    plot: (u32, u32),
    legend: (i32, i32),
) -> SeriesLabelPosition {
    use SeriesLabelPosition::*;
    let (w, h) = (f64::from(plot.0), f64::from(plot.1));
    let to_px = |(x, y): (f64, f64)| {
        ((x - p.x.lo) / (p.x.hi - p.x.lo) * w, (1.0 - (y - p.y.lo) / (p.y.hi - p.y.lo)) * h)
    };
    // Samples of what is drawn: markers, points every few pixels along lines, bar ends.
    let mut samples = Vec::new();
    for (s, ps) in spec.series.iter().zip(&p.series) {
        let px: Vec<(f64, f64)> = ps.points.iter().map(|&q| to_px(q)).collect();
        samples.extend_from_slice(&px);
        if s.style != SeriesStyle::Points {
            for seg in px.windows(2) {
                let ((x0, y0), (x1, y1)) = (seg[0], seg[1]);
                let n = ((x1 - x0).hypot(y1 - y0) / 4.0).ceil().min(1000.0) as usize;
                for k in 1..n {
                    let t = k as f64 / n as f64;
                    samples.push((x0 + t * (x1 - x0), y0 + t * (y1 - y0)));
                }
            }
        }
        for &(x, lo, hi) in &ps.bars {
            let ((bx, y0), (_, y1)) = (to_px((x, lo)), to_px((x, hi)));
            let n = ((y0 - y1).abs() / 4.0).ceil().min(1000.0) as usize;
            samples.extend((0..=n).map(|k| (bx, y1 + (y0 - y1) * k as f64 / n.max(1) as f64)));
        }
    }
    let (lw, lh) = (f64::from(legend.0) + 10.0, f64::from(legend.1) + 10.0);
    let candidates = [
        (UpperRight, (w - lw, 0.0)),
        (UpperLeft, (0.0, 0.0)),
        (LowerRight, (w - lw, h - lh)),
        (LowerLeft, (0.0, h - lh)),
        (MiddleRight, (w - lw, (h - lh) / 2.0)),
        (MiddleLeft, (0.0, (h - lh) / 2.0)),
        (UpperMiddle, ((w - lw) / 2.0, 0.0)),
        (LowerMiddle, ((w - lw) / 2.0, h - lh)),
    ];
    let covered = |(x0, y0): (f64, f64)| {
        samples.iter().filter(|&&(x, y)| x >= x0 && x <= x0 + lw && y >= y0 && y <= y0 + lh).count()
    };
    candidates
        .into_iter()
        .map(|(pos, corner)| (covered(corner), pos))
        .min_by_key(|c| c.0)
        .map_or(UpperRight, |c| c.1)
}

/// A linear coordinate over `[lo, hi]` with our own ticks (plot coordinates).
#[derive(Debug, Clone)]
struct TickAxis {
    lo: f64,
    hi: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl TickAxis {
    fn of(a: &Axis) -> TickAxis {
        TickAxis {
            lo: a.lo,
            hi: a.hi,
            bold: a.ticks.iter().map(|t| t.0).collect(),
            light: a.minor.clone(),
        }
    }
}

impl plotters::coord::ranged1d::Ranged for TickAxis {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value - self.lo) / (self.hi - self.lo);
        let px = f64::from(limit.0) + t * (f64::from(limit.1) - f64::from(limit.0));
        px.round() as i32 // saturating: far-off values land off the plot
    }

    fn key_points<H: plotters::coord::ranged1d::KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() { self.light.clone() } else { self.bold.clone() }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

fn nearest_label(ticks: &[(f64, String)], v: f64) -> String {
    ticks
        .iter()
        .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
        .map(|t| t.1.clone())
        .unwrap_or_default()
}

/// Legend: inner margin and width of the glyph column, in pixels.
const LEGEND_MARGIN: i32 = 10;
const LEGEND_GLYPH: i32 = 36;
/// Font size of tick labels.
const TICK_FONT: u32 = 18;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    spec: &PlotSpec,
    p: &Prepared,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("drawing the plot failed: {e}");
    root.fill(&WHITE).map_err(e)?;
    let (xr, yr) = (TickAxis::of(&p.x), TickAxis::of(&p.y));
    // Room left of the y axis: the widest tick label, the tick, gaps and the axis label.
    let tick_font = TextStyle::from((FONT, TICK_FONT).into_font());
    let mut widest = 0;
    for (_, label) in &p.y.ticks {
        widest = widest.max(root.estimate_text_size(label, &tick_font).map_err(e)?.0);
    }
    let mut builder = ChartBuilder::on(root);
    builder.margin(24).margin_right(36).x_label_area_size(64).y_label_area_size(widest + 46);
    if !spec.title.is_empty() {
        builder.caption(&spec.title, (FONT, 26));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr).map_err(e)?;
    let xfmt = |v: &f64| nearest_label(&p.x.ticks, *v);
    let yfmt = |v: &f64| nearest_label(&p.y.ticks, *v);
    chart
        .configure_mesh()
        .x_desc(spec.x_label.as_str())
        .y_desc(spec.y_label.as_str())
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style(tick_font.clone())
        .axis_desc_style((FONT, 21))
        .bold_line_style(BLACK.mix(0.15))
        .light_line_style(BLACK.mix(0.05))
        .axis_style(BLACK.stroke_width(1))
        .draw()
        .map_err(e)?;
    for (k, (s, ps)) in spec.series.iter().zip(&p.series).enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        if !ps.bars.is_empty() {
            let st = color.stroke_width(1);
            chart
                .draw_series(
                    ps.bars.iter().map(|&(x, lo, hi)| PathElement::new(vec![(x, lo), (x, hi)], st)),
                )
                .map_err(e)?;
            let caps = ps.bars.iter().flat_map(|&(x, lo, hi)| {
                let cut = lo <= p.y.lo;
                let low = (!cut).then_some((x, lo));
                low.into_iter().chain([(x, hi)])
            });
            chart
                .draw_series(
                    caps.map(|c| EmptyElement::at(c) + PathElement::new(vec![(-5, 0), (5, 0)], st)),
                )
                .map_err(e)?;
        }
        let line = color.stroke_width(2);
        let dot = color.filled();
        let label = s.label.clone();
        match s.style {
            SeriesStyle::Line => {
                chart
                    .draw_series(LineSeries::new(ps.points.iter().copied(), line))
                    .map_err(e)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], line));
            }
            SeriesStyle::Points => {
                chart
                    .draw_series(ps.points.iter().map(|&q| Circle::new(q, 4, dot)))
                    .map_err(e)?
                    .label(label)
                    .legend(move |(x, y)| Circle::new((x + 12, y), 4, dot));
            }
            SeriesStyle::PointsAndLine => {
                chart.draw_series(LineSeries::new(ps.points.iter().copied(), line)).map_err(e)?;
                chart
                    .draw_series(ps.points.iter().map(|&q| Circle::new(q, 4, dot)))
                    .map_err(e)?
                    .label(label)
                    .legend(move |(x, y)| {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (24, 0)], line)
                            + Circle::new((12, 0), 4, dot)
                    });
            }
        }
    }
    let legend_font = TextStyle::from((FONT, 18).into_font());
    let (mut text_w, mut text_h) = (0i32, 0i32);
    for s in &spec.series {
        let (tw, th) = root.estimate_text_size(&s.label, &legend_font).map_err(e)?;
        text_w = text_w.max(tw as i32);
        text_h += th as i32;
    }
    let legend = (text_w + LEGEND_GLYPH + 2 * LEGEND_MARGIN, text_h + 2 * LEGEND_MARGIN);
    let position = legend_position(spec, p, chart.plotting_area().dim_in_pixel(), legend);
    chart
        .configure_series_labels()
        .position(position)
        .margin(LEGEND_MARGIN as u32)
        .legend_area_size(LEGEND_GLYPH as u32)
        .label_font(legend_font.clone())
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(e)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// `spherojam plot`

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
    /// Output file, .png or .svg (default: RUN_DIR/plot-<columns>.png).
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
