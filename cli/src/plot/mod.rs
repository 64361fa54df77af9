//! Plots: a small layer over `plotters` that draws line and point series (with optional
//! vertical error bars, linear or logarithmic axes and a legend) to PNG or SVG: the figure
//! types and files here, the ticks of linear and logarithmic axes in `ticks`, the layout,
//! legend and drawing in `draw`. The commands that plot are in `crate::cmd`.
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
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

mod draw;
mod ticks;

use draw::{draw, prepare};

/// Default image size in pixels (width, height).
pub const DEFAULT_SIZE: (u32, u32) = (1000, 700);

/// The font family name under which the embedded font is registered.
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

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
    let werr = |msg: String| CliError::write(path, std::io::Error::other(msg));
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
    std::fs::write(path, bytes).map_err(|source| CliError::write(path.to_path_buf(), source))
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

/// Groups `(x, y, err)` by a key into series labelled `label(key)`.
pub fn grouped(
    keys: &[f64],
    pts: &[(f64, f64, f64)],
    label: impl Fn(f64) -> String,
    style: SeriesStyle,
) -> Vec<Series> {
    let mut groups: BTreeMap<u64, Vec<(f64, f64, f64)>> = BTreeMap::new();
    for (k, p) in keys.iter().zip(pts) {
        groups.entry(k.to_bits()).or_default().push(*p);
    }
    let mut out: Vec<(f64, Series)> = groups
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            let key = f64::from_bits(k);
            (
                key,
                Series {
                    label: label(key),
                    points: v.iter().map(|p| (p.0, p.1)).collect(),
                    errors: Some(v.iter().map(|p| p.2).collect()),
                    style,
                },
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.into_iter().map(|x| x.1).collect()
}
