//! Contracts of `spherojam collapse | mapping | relaxation | plot-table` on tables in the
//! format of `spherojam collect`: synthetic tables built from known parameters plus 1 %
//! Gaussian noise are fitted back within three reported errors, JSON and plots are written, and
//! bad or insufficient data is a one-line error with exit code 2 (never a silent fit).

use spherojam_cli::cmd::collect::header;
use spherojam_core::rng::{Xoshiro256pp, uniform};
use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_spherojam"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spherojam-fit-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn gauss(rng: &mut Xoshiro256pp) -> f64 {
    let (u, v) = (uniform(rng).max(1e-300), uniform(rng));
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// A table row with the given overrides; other numbers 1 (errors 0.01).
fn row(protocol: &str, set: &[(&str, f64)]) -> String {
    header()
        .split(',')
        .map(|c| match c {
            "dir" => "synthetic".to_string(),
            "protocol" => protocol.to_string(),
            "dissipation" => "cd".into(),
            "dynamics" => "inertial".into(),
            c => set
                .iter()
                .find(|(k, _)| *k == c)
                .map(|(_, v)| format!("{v:e}"))
                .unwrap_or_else(|| if c.ends_with("_err") { "0.01".into() } else { "1".into() }),
        })
        .collect::<Vec<_>>()
        .join(",")
}

const PHI_J: f64 = 0.645;
const Q: f64 = 0.28;
const H: f64 = -0.17;
const A: [f64; 4] = [1.0, 8.0, 2.0, -3.0];

fn collapse_table(dir: &std::path::Path) -> PathBuf {
    let mut rng = Xoshiro256pp::new(3);
    let mut text = header() + "\n";
    for k in 0..17 {
        let phi = 0.60 + 0.005 * k as f64;
        for g in [1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3] {
            let x = (phi - PHI_J) * f64::powf(g, H);
            let p = g.powf(Q)
                * A.iter().enumerate().map(|(i, a)| a * x.powi(i as i32)).sum::<f64>().exp();
            let pn = p * (1.0 + 0.01 * gauss(&mut rng));
            let eta = pn / g;
            text += &row(
                "shear",
                &[
                    ("phi", phi),
                    ("shear_rate", g),
                    ("alpha", 1.3),
                    ("p", pn),
                    ("p_err", 0.01 * p),
                    ("eta_p", eta),
                    ("eta_p_err", 0.01 * eta),
                    ("energy", (p * p).max(1e-30)),
                ],
            );
            text += "\n";
        }
    }
    let path = dir.join("table.csv");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn collapse_recovers_known_parameters_and_writes_json_and_plot() {
    let dir = scratch("collapse");
    let table = collapse_table(&dir);
    let (json, png) = (dir.join("fit.json"), dir.join("collapse.png"));
    let o = bin()
        .arg("collapse")
        .arg(&table)
        .args(["--order", "3", "--refits", "100"])
        .arg("--json")
        .arg(&json)
        .arg("--plot")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = String::from_utf8(o.stdout).unwrap();
    assert!(
        report.contains("phi_J") && report.contains("beta") && report.contains("chi2/dof"),
        "{report}"
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for (k, truth) in [("phi_J", PHI_J), ("q", Q), ("h", H), ("beta", (Q - 1.0) / H)] {
        let (val, err) = (v[k]["value"].as_f64().unwrap(), v[k]["error"].as_f64().unwrap());
        assert!((val - truth).abs() <= 3.0 * err, "{k}: {val} +- {err} vs {truth}");
        assert!(err > 0.0);
    }
    let chi = v["stats"]["chi2_per_dof"].as_f64().unwrap();
    assert!((0.6..1.6).contains(&chi), "chi2/dof {chi}");
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"), "not a PNG");
    // The plots of the table against phi.
    for kind in ["rheology", "contacts", "orientation"] {
        let out = dir.join(format!("{kind}.svg"));
        let o = bin()
            .arg("plot-table")
            .arg(&table)
            .args(["--kind", kind])
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{kind}: {}", String::from_utf8_lossy(&o.stderr));
        let svg = std::fs::read_to_string(&out).unwrap();
        assert!(svg.contains("phi"), "{kind}: no axis label");
    }
}

#[test]
fn relaxation_fit_recovers_a_power_law() {
    let dir = scratch("relax");
    let mut rng = Xoshiro256pp::new(5);
    let mut text = header() + "\n";
    for k in 0..20 {
        let phi = 0.58 + 0.003 * k as f64;
        let tau = 0.8 * (PHI_J - phi).powf(-2.6);
        let t = tau * (1.0 + 0.01 * gauss(&mut rng));
        text += &row(
            "relax",
            &[
                ("phi", phi),
                ("shear_rate", 2e-5),
                ("tau", t),
                ("tau_err", 0.01 * tau),
                ("tau_diss", 0.9 * tau),
                ("tau_diss_err", 0.02 * tau),
            ],
        );
        text += "\n";
    }
    let table = dir.join("table.csv");
    std::fs::write(&table, text).unwrap();
    let json = dir.join("tau.json");
    let o = bin()
        .arg("relaxation")
        .arg(&table)
        .arg("--json")
        .arg(&json)
        .arg("--plot")
        .arg(dir.join("tau.png"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for (k, truth) in [("phi_J", PHI_J), ("beta", 2.6), ("A", 0.8)] {
        let (val, err) = (v[k]["value"].as_f64().unwrap(), v[k]["error"].as_f64().unwrap());
        assert!((val - truth).abs() <= 3.0 * err, "{k}: {val} +- {err} vs {truth}");
    }
    assert!(dir.join("tau.png").exists());
}

/// The seed's relaxation protocol on the command line: three realisations per density pool
/// into one state each (mean tau, error of the mean from their 10 % scatter, not the runs'
/// own 0.1 % errors), `--tau-min` fits only the states above it, and `--phi-j` holds phi_J
/// (error 0) while beta is fitted back within three errors.
#[test]
fn relaxation_pools_realisations_and_follows_the_seed_rules() {
    let dir = scratch("relax-pool");
    let mut rng = Xoshiro256pp::new(11);
    let mut text = header() + "\n";
    let phis: Vec<f64> = (0..8).map(|k| 0.60 + 0.01 * k as f64).collect();
    let truth = |phi: f64| 0.8 * (0.705 - phi).powf(-4.0);
    for &phi in &phis {
        for _ in 0..3 {
            let t = truth(phi) * (1.0 + 0.1 * gauss(&mut rng));
            let set = [("phi", phi), ("shear_rate", 2e-5), ("tau", t), ("tau_err", 1e-3 * t)];
            text += &(row("relax", &set) + "\n");
        }
    }
    let table = dir.join("table.csv");
    std::fs::write(&table, text).unwrap();
    let fit = |extra: &[&str]| {
        let json = dir.join("tau.json");
        let o = bin().arg("relaxation").arg(&table).arg("--json").arg(&json).args(extra).output();
        let o = o.unwrap();
        assert!(o.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&std::fs::read(&json).unwrap()).unwrap()
    };
    let tau_min = truth(0.625);
    let v = fit(&["--phi-j", "0.705", "--tau-min", &tau_min.to_string()]);
    let states = v["states"].as_array().unwrap();
    assert_eq!(states.len(), phis.len());
    for s in states {
        assert_eq!(s["realisations"], 3);
        let (t, e) = (s["tau"].as_f64().unwrap(), s["tau_err"].as_f64().unwrap());
        // The error of a mean of three with 10 % scatter: well above the runs' 0.1 %.
        assert!(e > 0.01 * t && e < 0.25 * t, "tau {t} +- {e}");
        assert_eq!(s["fitted"].as_bool().unwrap(), t > tau_min);
    }
    let fitted = states.iter().filter(|s| s["fitted"].as_bool().unwrap()).count();
    assert_eq!(v["stats"]["points"].as_u64().unwrap() as usize, fitted);
    assert!(fitted >= 4 && fitted < phis.len());
    assert_eq!(v["stats"]["dof"].as_u64().unwrap() as usize, fitted - 2);
    assert_eq!(
        (v["phi_J"]["value"].as_f64(), v["phi_J"]["error"].as_f64()),
        (Some(0.705), Some(0.0))
    );
    let (b, be) = (v["beta"]["value"].as_f64().unwrap(), v["beta"]["error"].as_f64().unwrap());
    assert!((b - 4.0).abs() <= 3.0 * be, "beta {b} +- {be}");
    // Without the rules every state is fitted and phi_J is free.
    let all = fit(&[]);
    assert_eq!(all["stats"]["points"].as_u64().unwrap() as usize, phis.len());
    assert!(all["phi_J"]["error"].as_f64().unwrap() > 0.0);
}

/// `mapping` fits `eta_p = A (phi_J - phi + c E^w)^(-beta)` back from a synthetic table with
/// points above phi_J; a start (`--c`, `--w-start`) that leaves a row outside the model's
/// domain is a one-line error with exit code 2, the seed's figure values start it inside.
#[test]
fn mapping_recovers_known_parameters_from_the_given_start() {
    let dir = scratch("mapping");
    let mut rng = Xoshiro256pp::new(9);
    let (phi_j, c, w, beta, a) = (0.71, 1.9, 0.48, 4.0, 2e-6);
    let mut text = header() + "\n";
    for k in 0..7 {
        let phi = 0.66 + 0.01 * k as f64;
        for g in [1e-5, 3e-5, 1e-4, 3e-4, 1e-3] {
            let e = f64::powf(g, 0.7) / 10.0;
            let eta = a * (phi_j - phi + c * e.powf(w)).powf(-beta);
            let noisy = eta * (1.0 + 0.01 * gauss(&mut rng));
            let set = [
                ("phi", phi),
                ("shear_rate", g),
                ("alpha", 1.3),
                ("energy", e),
                ("eta_p", noisy),
                ("eta_p_err", 0.01 * eta),
            ];
            text += &(row("shear", &set) + "\n");
        }
    }
    let table = dir.join("table.csv");
    std::fs::write(&table, text).unwrap();
    let fit = |start: &[&str]| {
        let json = dir.join("mapping.json");
        let _ = std::fs::remove_file(&json);
        let o = bin()
            .arg("mapping")
            .arg(&table)
            .args(["--phi-j", "0.71", "--beta", "4", "--refits", "100", "--json"])
            .arg(&json)
            .args(start)
            .output()
            .unwrap();
        (o, json)
    };
    // The default start (c = 1, w = 0.5) puts the rows at phi = 0.72 outside the domain.
    let (o, json) = fit(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("outside the model's domain") && err.lines().count() == 1, "{err}");
    assert!(!json.exists());
    let (o, json) = fit(&["--c", "1.9", "--w-start", "0.48"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for (k, truth) in [("phi_J", phi_j), ("c", c), ("w", w), ("beta", beta)] {
        let (val, err) = (v[k]["value"].as_f64().unwrap(), v[k]["error"].as_f64().unwrap());
        assert!((val - truth).abs() <= 3.0 * err && err > 0.0, "{k}: {val} +- {err} vs {truth}");
    }
}

#[test]
fn bad_tables_are_one_line_errors() {
    let dir = scratch("bad");
    let table = collapse_table(&dir);
    let text = std::fs::read_to_string(&table).unwrap();
    // A non-positive pressure in a log fit.
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let cols: Vec<&str> = lines[0].split(',').collect();
    let pcol = cols.iter().position(|c| *c == "p").unwrap();
    let mut f: Vec<String> = lines[3].split(',').map(String::from).collect();
    f[pcol] = "-1e-3".into();
    lines[3] = f.join(",");
    let neg = dir.join("neg.csv");
    std::fs::write(&neg, lines.join("\n")).unwrap();
    let few = dir.join("few.csv");
    std::fs::write(&few, text.lines().take(4).collect::<Vec<_>>().join("\n")).unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["collapse".into(), neg.display().to_string()], "fit failed"),
        (vec!["collapse".into(), few.display().to_string()], "fit failed"),
        (
            vec!["collapse".into(), table.display().to_string(), "--quantity".into(), "z".into()],
            "--quantity must be p or sigma",
        ),
        (vec!["relaxation".into(), table.display().to_string()], "no relax runs"),
        (vec!["collapse".into(), "/nonexistent.csv".into()], "cannot read"),
        (
            vec!["plot-table".into(), table.display().to_string(), "--kind".into(), "pie".into()],
            "--kind must be",
        ),
        (
            vec![
                "collapse".into(),
                table.display().to_string(),
                "--phi-min".into(),
                "0.7".into(),
                "--phi-max".into(),
                "0.6".into(),
            ],
            "must not exceed",
        ),
        (
            vec![
                "collapse".into(),
                table.display().to_string(),
                "--order".into(),
                "18446744073709551615".into(),
            ],
            "--order must be in [0, 12]",
        ),
        (
            vec![
                "collapse".into(),
                table.display().to_string(),
                "--refits".into(),
                "18446744073709551615".into(),
            ],
            "--refits must be in [2, 1000000]",
        ),
        (
            vec!["collapse".into(), table.display().to_string(), "--alpha".into(), "2.5".into()],
            "no rows with alpha = 2.5",
        ),
    ];
    for (args, needle) in cases {
        let o = bin().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
    // A plot path the fit cannot write is refused before the JSON is (over)written.
    let keep = dir.join("keep.json");
    std::fs::write(&keep, "precious").unwrap();
    let o = bin()
        .args(["collapse", &table.display().to_string(), "--json"])
        .arg(&keep)
        .args(["--plot", "out.pdf"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "precious");
}
