//! Contracts of plotting (`spherojam_cli::plot` and `spherojam plot`):
//! * a synthetic plot with log axes, error bars and NaN / non-positive points renders to a PNG
//!   of the requested size (decoded back) and to an SVG holding the axis and legend labels;
//! * empty, all-NaN and all-non-positive-on-a-log-axis data, mismatched error bars and an
//!   unknown file extension are `CliError::Input`, never a panic;
//! * `spherojam plot` on a tiny run writes the default PNG (and an SVG with `-o`); an unknown
//!   column, a bad extension and a missing run directory exit with code 2 and one line.

use spherojam_cli::error::CliError;
use spherojam_cli::plot::{PlotSpec, Series, SeriesStyle, render};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spherojam"));
    c.stdin(Stdio::null());
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("spherojam-plot-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Decodes a PNG: (width, height, RGB(A) bytes, bytes per pixel).
fn decode_png(path: &Path) -> (u32, u32, Vec<u8>, usize) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.len() > 1000, "{} is only {} bytes", path.display(), bytes.len());
    assert_eq!(bytes[..8], PNG_SIGNATURE, "{} is not a PNG", path.display());
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let bpp = info.color_type.samples();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf, bpp)
}

/// Pixels within a small distance of `rgb`.
fn count_colour(buf: &[u8], bpp: usize, rgb: [u8; 3]) -> usize {
    buf.chunks(bpp)
        .filter(|p| (0..3).all(|k| (i32::from(p[k]) - i32::from(rgb[k])).abs() <= 12))
        .count()
}

/// A power law `eta = 3 gamma_dot^-0.5` with 10 % error bars over four decades, a second series
/// with NaN, infinite and non-positive points (dropped on the log axes) and a plain line.
fn synthetic() -> PlotSpec {
    let rates: Vec<f64> = (0..17).map(|k| 10f64.powf(-6.0 + 0.25 * f64::from(k))).collect();
    let law: Vec<(f64, f64)> = rates.iter().map(|&g| (g, 3.0 * g.powf(-0.5))).collect();
    let errors = law.iter().map(|p| 0.1 * p.1).collect();
    let mut noisy: Vec<(f64, f64)> = rates.iter().map(|&g| (g, 8.0 * g.powf(-0.4))).collect();
    noisy[2].1 = f64::NAN;
    noisy[4].0 = f64::INFINITY;
    noisy[6].1 = -1.0;
    noisy[8].1 = 0.0;
    noisy.push((0.0, 1.0));
    noisy.push((-1e-3, 1.0));
    let fit: Vec<(f64, f64)> = [1e-6f64, 1e-2].iter().map(|&g| (g, 3.0 * g.powf(-0.5))).collect();
    PlotSpec {
        title: "Synthetic flow curve".into(),
        x_label: "shear rate [1/t0]".into(),
        y_label: "viscosity eta_p [k_e t0/d^3]".into(),
        log_x: true,
        log_y: true,
        series: vec![
            Series {
                label: "power law with errors".into(),
                points: law,
                errors: Some(errors),
                style: SeriesStyle::Points,
            },
            Series {
                label: "noisy points".into(),
                points: noisy,
                errors: None,
                style: SeriesStyle::PointsAndLine,
            },
            Series {
                label: "fit slope -1/2".into(),
                points: fit,
                errors: None,
                style: SeriesStyle::Line,
            },
        ],
    }
}

#[test]
fn synthetic_plot_renders_to_png_and_svg() {
    let dir = scratch("synthetic");
    let spec = synthetic();
    let png = dir.join("flow.png");
    render(&spec, &png).unwrap();
    let (w, h, buf, bpp) = decode_png(&png);
    assert_eq!((w, h), (1000, 700));
    // The first two palette colours (blue, orange) are drawn.
    assert!(count_colour(&buf, bpp, [31, 119, 180]) > 200, "no blue points");
    assert!(count_colour(&buf, bpp, [255, 127, 14]) > 200, "no orange line");
    // Text is drawn (dark pixels away from the axes are mostly glyphs and markers).
    assert!(count_colour(&buf, bpp, [0, 0, 0]) > 500, "no black text or axes");

    let svg_path = dir.join("flow.svg");
    render(&spec, &svg_path).unwrap();
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"), "{}", &svg[..80.min(svg.len())]);
    assert!(svg.contains("width=\"1000\"") && svg.contains("height=\"700\""));
    for text in [
        "Synthetic flow curve",
        "shear rate [1/t0]",
        "viscosity eta_p [k_e t0/d^3]",
        "power law with errors",
        "noisy points",
        "fit slope -1/2",
        "10⁻⁶",
        "10⁻²",
    ] {
        assert!(svg.contains(text), "the SVG lacks the text `{text}`");
    }
    // The upper case extension works too.
    render(&spec, &dir.join("FLOW.PNG")).unwrap();
    assert_eq!(decode_png(&dir.join("FLOW.PNG")).0, 1000);
}

#[test]
fn linear_plot_with_narrow_ranges_renders() {
    let dir = scratch("linear");
    let points: Vec<(f64, f64)> = (0..50).map(|k| (f64::from(k) * 1e-4, 0.0125)).collect();
    let spec = PlotSpec {
        title: String::new(),
        x_label: "strain".into(),
        y_label: "p [k_e/d^3]".into(),
        log_x: false,
        log_y: true,
        series: vec![Series {
            label: "p".into(),
            errors: Some(vec![0.02; 50]), // reaches below zero: cut at the bottom
            points,
            style: SeriesStyle::Line,
        }],
    };
    render(&spec, &dir.join("flat.png")).unwrap();
    let single = PlotSpec {
        log_y: false,
        series: vec![Series {
            label: "one".into(),
            points: vec![(1.0, 2.0)],
            errors: None,
            style: SeriesStyle::Points,
        }],
        ..spec
    };
    render(&single, &dir.join("single.svg")).unwrap();
}

fn input_error(spec: &PlotSpec, path: &Path) -> String {
    match render(spec, path) {
        Err(CliError::Input(m)) => {
            assert!(!m.contains('\n'), "multi-line message: {m}");
            m
        }
        other => panic!("expected an input error for {}, got {other:?}", path.display()),
    }
}

#[test]
fn bad_data_and_bad_extensions_are_input_errors() {
    let dir = scratch("errors");
    let png = dir.join("x.png");
    let mut spec = synthetic();

    let m = input_error(&spec, &dir.join("x.jpg"));
    assert!(m.contains(".png or .svg") && m.contains(".jpg"), "{m}");
    let m = input_error(&spec, &dir.join("noext"));
    assert!(m.contains(".png or .svg"), "{m}");

    spec.series[1].points = vec![(f64::NAN, 1.0), (1.0, f64::INFINITY)];
    let m = input_error(&spec, &png);
    assert!(m.contains("noisy points") && m.contains("finite"), "{m}");

    spec.series[1].points = vec![];
    let m = input_error(&spec, &png);
    assert!(m.contains("noisy points"), "{m}");

    spec.series[1].points = vec![(1.0, -1.0), (2.0, 0.0)];
    let m = input_error(&spec, &png);
    assert!(m.contains("noisy points") && m.contains("log"), "{m}");

    spec.series[1].points = vec![(1.0, 1.0)];
    spec.series[1].errors = Some(vec![0.1, 0.2]);
    let m = input_error(&spec, &png);
    assert!(m.contains("noisy points") && m.contains("error bars"), "{m}");

    spec.series.clear();
    let m = input_error(&spec, &png);
    assert!(m.contains("no series"), "{m}");
    assert!(!png.exists(), "a failed plot wrote a file");
}

/// A tiny sheared run (64 particles to strain 0.1), in a fresh directory.
fn tiny_run(name: &str) -> PathBuf {
    let dir = scratch(name).join("run");
    let out = bin()
        .args(["shear", "--n", "64", "--phi", "0.6", "--shear-rate", "1e-2", "--strain", "0.1"])
        .args(["--sample-every", "10", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "shear failed: {}", String::from_utf8_lossy(&out.stderr));
    dir
}

fn plot(run: &Path, args: &[&str]) -> Output {
    bin().arg("plot").arg(run).args(args).output().unwrap()
}

#[test]
fn plot_command_writes_png_and_svg() {
    let run = tiny_run("cmd");
    let out = plot(&run, &["--y", "p,z"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (w, h, _, _) = decode_png(&run.join("plot-p-z.png"));
    assert_eq!((w, h), (1000, 700));

    let svg = run.parent().unwrap().join("sigma.svg");
    let out = plot(&run, &["--y", "sigma", "--x", "time", "--log-y", "-o", svg.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("time [t0]") && text.contains("sigma [k_e/d^3]"));
}

fn fails_with_one_line(out: &Output) -> String {
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn plot_command_rejects_bad_input_with_exit_2() {
    let run = tiny_run("bad");
    let err = fails_with_one_line(&plot(&run, &["--y", "p,pressure"]));
    assert!(err.contains("pressure") && err.contains("available") && err.contains("z_nr"), "{err}");

    let err = fails_with_one_line(&plot(&run, &["--y", "p", "-o", "p.pdf"]));
    assert!(err.contains(".png or .svg"), "{err}");

    let err = fails_with_one_line(&plot(&run.join("nowhere"), &["--y", "p"]));
    assert!(err.contains("timeseries.csv"), "{err}");

    fails_with_one_line(&plot(&run, &[]));
    let names: Vec<_> = std::fs::read_dir(&run).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(
        !names.iter().any(|n| n.to_string_lossy().starts_with("plot-")),
        "a failed plot wrote a file: {names:?}"
    );
}
