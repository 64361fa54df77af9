//! Axis ranges and ticks: linear steps of 1, 2 or 5 times a power of ten, and logarithmic
//! axes over log10 of the data with labels `10ⁿ`, `2×10ⁿ`, ...

/// One axis: range and ticks in plot coordinates.
pub(super) struct Axis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    /// Labelled ticks.
    pub(super) ticks: Vec<(f64, String)>,
    /// Minor grid lines.
    pub(super) minor: Vec<f64>,
}

pub(super) fn to_plot(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() {
        None
    } else if log {
        (v > 0.0).then(|| v.log10())
    } else {
        Some(v)
    }
}

pub(super) fn extent(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// Padded range and ticks for data in `[lo, hi]` (plot coordinates).
pub(super) fn axis(lo: f64, hi: f64, log: bool) -> Axis {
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
pub(super) fn nice_step(span: f64, target: f64) -> (f64, f64) {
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
pub(super) fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let (a, b) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
    (a..=b).map(|k| k as f64 * step).collect()
}

pub(super) fn linear_ticks(lo: f64, hi: f64) -> (Vec<(f64, String)>, Vec<f64>) {
    let (step, m) = nice_step(hi - lo, 6.0);
    let values = multiples(lo, hi, step);
    let minor = multiples(lo, hi, step / if m == 2.0 { 4.0 } else { 5.0 });
    let big = values.iter().fold(0f64, |a, v| a.max(v.abs()));
    let ticks = values.iter().map(|&v| (v, linear_label(v, step, big))).collect();
    (ticks, minor)
}

/// Label of the tick `v` on a linear axis with tick spacing `step` and largest |tick| `big`.
pub(super) fn linear_label(v: f64, step: f64, big: f64) -> String {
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

pub(super) fn superscript(e: i32) -> String {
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
pub(super) fn log_ticks(lo: f64, hi: f64) -> (Vec<(f64, String)>, Vec<f64>) {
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
pub(super) fn log_label(m: f64, d: i32, mixed: bool) -> String {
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

/// A linear coordinate over `[lo, hi]` with our own ticks (plot coordinates).
#[derive(Debug, Clone)]
pub(super) struct TickAxis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
}

impl TickAxis {
    pub(super) fn of(a: &Axis) -> TickAxis {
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

pub(super) fn nearest_label(ticks: &[(f64, String)], v: f64) -> String {
    ticks
        .iter()
        .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
        .map(|t| t.1.clone())
        .unwrap_or_default()
}
