//! Contracts of a run directory's files:
//! * the written `run.toml` reruns identically;
//! * the last extended-XYZ frame parses back to exactly the final state of the checkpoint, and
//!   ASE and OVITO (`tests/readers/check_xyz.py`) read from it the run's cell, positions,
//!   masses, velocities, angular velocities, orientations and species, as do the `gsd` package
//!   and OVITO from `trajectory.gsd` (`tests/readers/check_gsd.py`, HOOMD's schema).

mod common;

use common::{SMALL, bin, frames, keys_strain, read, scratch};
use spherojam_io::checkpoint;
use spherojam_io::xyz;
use std::path::Path;
use std::process::Command;

/// The final frame as ASE and OVITO read it from `snapshots.xyz`, and as the `gsd` package
/// and OVITO read it from `trajectory.gsd`, against the final checkpoint (module doc).
/// Skipped, saying so, where Python or numpy is missing; the readers that are not installed
/// are skipped by the script, which says so, unless `SPHEROJAM_REQUIRE_READERS=1` (CI).
#[test]
fn snapshots_read_right_in_ase_ovito_and_gsd() {
    let has_numpy = Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        assert!(
            std::env::var("SPHEROJAM_REQUIRE_READERS").as_deref() != Ok("1"),
            "SPHEROJAM_REQUIRE_READERS=1 but python3 with numpy is missing"
        );
        eprintln!("SKIPPED snapshots_read_right_in_ase_ovito_and_gsd: no python3 with numpy");
        return;
    }
    let a = scratch("readers").join("a");
    assert!(
        bin()
            .arg("shear")
            .args(SMALL)
            .args(["--gsd", "--per-particle"])
            .arg("--out")
            .arg(&a)
            .status()
            .unwrap()
            .success()
    );
    let ck = checkpoint::load(&a).unwrap();
    let st = &ck.snap.state;
    let all = frames(&a);
    let last = all.last().unwrap();
    let l = &last.lattice;
    // The run's nematic order of the final state: column s2 of the last row.
    let ts = String::from_utf8(read(&a.join("timeseries.csv"))).unwrap();
    let col = ts.lines().next().unwrap().split(',').position(|c| c == "s2 [1]").unwrap();
    let s2: f64 = ts.lines().last().unwrap().split(',').nth(col).unwrap().parse().unwrap();
    // A round trip through the gsd package: a HOOMD frame it writes starts a run.
    let has_gsd = Command::new("python3")
        .args(["-c", "import gsd.hoomd"])
        .output()
        .is_ok_and(|o| o.status.success());
    if has_gsd {
        let copy = a.with_file_name("hoomd.gsd");
        let py = "import sys, gsd.hoomd\nwith gsd.hoomd.open(sys.argv[1]) as t:\n    f = t[len(t) - 1]\nf.log = {}\nwith gsd.hoomd.open(sys.argv[2], 'w') as o:\n    o.append(f)\n";
        let o = Command::new("python3")
            .args(["-c", py])
            .arg(a.join("trajectory.gsd"))
            .arg(&copy)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let h = a.with_file_name("from-hoomd");
        let st = bin()
            .args(["shear", "--steps", "0", "--shear-rate", "1e-2", "--quiet", "--init"])
            .arg(&copy)
            .arg("--out")
            .arg(&h)
            .status()
            .unwrap();
        assert!(st.success(), "a GSD file written by the gsd package does not start a run");
        let fh = frames(&h);
        let fh = fh.last().unwrap();
        for i in 0..fh.state.len() {
            assert!((fh.state.pos[i] - last.state.pos[i]).norm() < 1e-5, "position {i}");
        }
    } else {
        assert!(
            std::env::var("SPHEROJAM_REQUIRE_READERS").as_deref() != Ok("1"),
            "SPHEROJAM_REQUIRE_READERS=1 but the gsd package is missing"
        );
        eprintln!("SKIPPED the gsd round trip: no gsd package");
    }
    // Output on request changes no result.
    let plain = a.with_file_name("plain");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&plain).status().unwrap().success());
    for f in ["timeseries.csv", "summary.json"] {
        assert!(read(&a.join(f)) == read(&plain.join(f)), "{f}: --gsd --per-particle changed it");
    }
    // The final forces (the checkpoint's) and the contact rows of the final step.
    let forces = &ck.snap.forces.as_ref().unwrap().0;
    let table = String::from_utf8(read(&a.join("contacts.csv"))).unwrap();
    let step = format!("{},", ck.snap.step);
    let contacts = table.lines().filter(|r| r.starts_with(&step)).count();
    assert!(contacts > 0, "no contact rows for the final step");
    assert_eq!(contacts, ck.snap.forces.as_ref().unwrap().1.n_contacts);
    let v3 = |v: &[spherojam_core::Vec3]| -> Vec<[f64; 3]> {
        v.iter().map(|x| [x.x, x.y, x.z]).collect()
    };
    // Default units: the small particle has mass 1, a big one 1.4^3 (equal density).
    let mass: Vec<f64> =
        st.species.iter().map(|&s| if s == 0 { 1.0 } else { 1.4f64.powi(3) }).collect();
    let expected = serde_json::json!({
        "cell": [[l[0], l[1], l[2]], [l[3], l[4], l[5]], [l[6], l[7], l[8]]],
        "species": st.species.iter().map(|&s| xyz::species_name(s)).collect::<Vec<_>>(),
        "pos": v3(&st.pos),
        "vel": v3(&st.vel),
        "omega": v3(&st.omega),
        "quat": st.quat.iter().map(|q| [q.x, q.y, q.z, q.w]).collect::<Vec<_>>(),
        "shape": v3(&last.shapes),
        "mass": mass,
        "lengths": [l[0], l[4], l[8]],
        "offset": l[3],
        "step": ck.snap.step,
        "strain": keys_strain(last),
        "force": v3(&forces.force),
        "torque": v3(&forces.torque),
        "contacts": contacts,
        "s2": s2,
    });
    let ex = a.join("expected.json");
    std::fs::write(&ex, serde_json::to_vec(&expected).unwrap()).unwrap();
    let readers = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/readers");
    for (script, file) in [("check_xyz.py", "snapshots.xyz"), ("check_gsd.py", "trajectory.gsd")] {
        let o = Command::new("python3")
            .arg(readers.join(script))
            .arg(a.join(file))
            .arg(&ex)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        eprintln!("{file}: {out}");
        assert!(o.status.success(), "{file}: {out}{}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn run_toml_reruns_identically_and_xyz_parses_back() {
    let root = scratch("roundtrip");
    let a = root.join("a");
    assert!(
        bin()
            .arg("shear")
            .args(SMALL)
            .args(["--snapshot-every", "100"])
            .arg("--out")
            .arg(&a)
            .status()
            .unwrap()
            .success()
    );
    let b = root.join("b");
    let st = bin()
        .arg("shear")
        .arg("--config")
        .arg(a.join("run.toml"))
        .arg("--out")
        .arg(&b)
        .arg("--quiet")
        .status()
        .unwrap();
    assert!(st.success());
    for f in ["timeseries.csv", "snapshots.xyz", "summary.json"] {
        assert!(read(&a.join(f)) == read(&b.join(f)), "{f} differs on rerun from run.toml");
    }
    // 500 steps / 10 + 1 rows plus the header.
    let ts = String::from_utf8(read(&a.join("timeseries.csv"))).unwrap();
    assert_eq!(ts.lines().count(), 52);
    assert!(ts.starts_with("time [t0],strain [1],shear_rate [1/t0],p [k_e/d^3],sigma [k_e/d^3]"));
    // The last frame is the final state, bit for bit.
    let all = frames(&a);
    assert_eq!(all.len(), 6, "frames at steps 0, 100, ..., 500");
    let last = all.last().unwrap();
    let ck = checkpoint::load(&a).unwrap();
    assert!(ck.finished);
    let st = &ck.snap.state;
    assert_eq!(last.state.species, st.species);
    assert_eq!(last.state.pos, st.pos);
    assert_eq!(last.state.vel, st.vel);
    assert_eq!(last.state.omega, st.omega);
    assert_eq!(last.state.quat, st.quat);
    let keys: std::collections::HashMap<_, _> = last.keys.iter().cloned().collect();
    assert_eq!(keys["Step"], "500");
    assert!((keys["Strain"].parse::<f64>().unwrap() - 0.25).abs() < 1e-12);
    let offset: f64 = keys["LE_offset"].parse().unwrap();
    assert_eq!(last.lattice[3], offset, "a2 of the lattice carries the Lees-Edwards offset");
    // Summary has the documented quantities with errors.
    let sum: serde_json::Value = serde_json::from_slice(&read(&a.join("summary.json"))).unwrap();
    for k in [
        "p",
        "sigma",
        "energy",
        "z",
        "o_flow",
        "o_gradient",
        "o_vorticity",
        "S2",
        "eta_p",
        "B_p",
        "friction",
        "p_el_over_p",
    ] {
        let e = &sum["steady_state"][k];
        assert!(e["mean"].is_number() && e["error"].is_number(), "summary lacks {k}: {e}");
    }
    let o: f64 = ["o_flow", "o_gradient", "o_vorticity"]
        .iter()
        .map(|k| sum["steady_state"][k]["mean"].as_f64().unwrap())
        .sum();
    assert!((o - 1.0).abs() < 1e-12, "sum of O_k = {o}");
}
