//! Layout, legend and drawing of a [`PlotSpec`] with plotters.

use super::ticks::*;
use super::*;

/// Fixed palette (Tableau 10), cycled.
pub(super) const PALETTE: [RGBColor; 10] = [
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
pub(super) struct PreparedSeries {
    pub(super) points: Vec<(f64, f64)>,
    /// `(x, y_low, y_high)` in plot coordinates; `y_low` may be `-inf` (cut at the bottom).
    pub(super) bars: Vec<(f64, f64, f64)>,
}

pub(super) struct Prepared {
    pub(super) series: Vec<PreparedSeries>,
    pub(super) x: Axis,
    pub(super) y: Axis,
}

pub(super) fn prepare(spec: &PlotSpec) -> Result<Prepared, CliError> {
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

/// Where the legend covers the least data: the corners first, then the middles of the edges.
/// `plot` is the plotting area and `legend` the legend box, both in pixels.
pub(super) fn legend_position(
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

/// Legend: inner margin and width of the glyph column, in pixels.
pub(super) const LEGEND_MARGIN: i32 = 10;
pub(super) const LEGEND_GLYPH: i32 = 36;
/// Font size of tick labels.
pub(super) const TICK_FONT: u32 = 18;

pub(super) fn draw<DB: DrawingBackend>(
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
