//! Contracts of `spherojam shear` / `spherojam relax` run directories:
//! * a run killed with SIGKILL at random moments, several times, and resumed each time gives
//!   `timeseries.csv`, `snapshots.xyz`, `trajectory.gsd`, `summary.json` and the final checkpoint identical byte
//!   for byte to those of the same run uninterrupted (and `run.toml` identical but for its
//!   start time);
//! * at least 25 bad inputs each give exit code 2, a one-line message naming the parameter, no
//!   panic and no files;
//! * the written `run.toml` reruns identically; the default file of `config --print-default`
//!   parses to the defaults;
//! * the last extended-XYZ frame parses back to exactly the final state of the checkpoint, and
//!   ASE and OVITO (`tests/readers/check_xyz.py`) read from it the run's cell, positions,
//!   masses, velocities, angular velocities, orientations and species, as do the `gsd` package
//!   and OVITO from `trajectory.gsd` (`tests/readers/check_gsd.py`, HOOMD's schema);
//! * corrupt checkpoints and truncated outputs are detected (exit 2); an existing run
//!   directory is never overwritten without `--force`;
//! * `relax` fits a relaxation time;
//! * `--resume DIR --strain X` extends a finished shear run to X with `timeseries.csv`,
//!   `snapshots.xyz`, `trajectory.gsd` and `summary.json` identical byte for byte to a run that went to X
//!   directly (also when the first run ended off the sampling schedule), and refuses a smaller
//!   strain or a relax run;
//! * `--init` starts from the final state of a run bit for bit (box, strain, particles), from
//!   a foreign extended XYZ file with its columns in any order and without velocities (then
//!   on the affine flow), and refuses files that do not fit (exit 2, one line, no files).

use spherojam_cli::config::{RunConfig, parse_config};
use spherojam_io::checkpoint;
use spherojam_io::xyz;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spherojam"));
    c.stdin(Stdio::null());
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spherojam-run-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The frames of a run's `snapshots.xyz`.
fn frames(dir: &Path) -> Vec<xyz::Frame> {
    xyz::parse(&String::from_utf8(read(&dir.join("snapshots.xyz"))).unwrap()).unwrap()
}

/// The last frame of a run's `snapshots.xyz` (its final state).
fn last_frame(dir: &Path) -> xyz::Frame {
    frames(dir).pop().unwrap()
}

/// Starts a run of zero steps (its final frame is its start) from `init` in `out`.
fn start_from(init: &Path, out: &Path, extra: &[&str]) {
    let st = bin()
        .args(["shear", "--steps", "0", "--shear-rate", "1e-2", "--quiet"])
        .args(extra)
        .arg("--init")
        .arg(init)
        .arg("--out")
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success(), "a start from {}", init.display());
}

/// Runs `cmd`, which must be refused: exit code 2 and one line naming `needle`.
fn refused(cmd: &mut Command, needle: &str) {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
    assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

/// `run.toml` without the lines that say when, and with which backend (`auto` times them),
/// the run started: both legitimately differ between two executions of the same run.
fn without_start_time(p: &Path) -> String {
    String::from_utf8(read(p))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("# started") && !l.starts_with("# backend"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// About 18000 steps of 128 particles (1-2 s): long enough to be killed several times.
const KILLABLE: [&str; 18] = [
    "--n",
    "128",
    "--phi",
    "0.62",
    "--shear-rate",
    "5e-3",
    "--strain",
    "4.5",
    "--sample-every",
    "7",
    "--snapshot-every",
    "900",
    "--checkpoint-every",
    "0.07",
    "--quiet",
    "--transient=0.2",
    "--gsd",
    "--per-particle",
];

#[test]
fn killed_and_resumed_runs_are_byte_identical() {
    let root = scratch("kill");
    let reference = root.join("reference");
    let st = bin().arg("shear").args(KILLABLE).arg("--out").arg(&reference).status().unwrap();
    assert!(st.success());
    let victim = root.join("victim");
    // Deterministic "random" kill delays.
    let mut s = 0x2545F4914F6CDD1Du64;
    let mut kills = 0;
    let mut finished = false;
    for attempt in 0..40 {
        let mut cmd = bin();
        if attempt == 0 {
            cmd.arg("shear").args(KILLABLE).arg("--out").arg(&victim);
        } else {
            cmd.arg("shear").arg("--resume").arg(&victim).arg("--quiet");
        }
        let mut child = cmd.spawn().unwrap();
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        // Growing with the attempt, so that a loaded machine (where a short run may not reach
        // its next checkpoint between kills) still finishes within the attempts.
        let delay = Duration::from_millis(30 + s % 250 + 20 * attempt);
        std::thread::sleep(delay);
        match child.try_wait().unwrap() {
            Some(status) => {
                assert!(status.success(), "attempt {attempt} failed: {status:?}");
                finished = true;
                break;
            }
            None => {
                child.kill().unwrap(); // SIGKILL on Unix
                child.wait().unwrap();
                kills += 1;
            }
        }
    }
    assert!(finished, "the run never finished");
    println!("{kills} kills before the run finished");
    assert!(kills >= 3, "only {kills} kills landed: the run is too short for this test");
    for f in ["timeseries.csv", "snapshots.xyz", "summary.json", "trajectory.gsd", "contacts.csv"] {
        let (a, b) = (read(&reference.join(f)), read(&victim.join(f)));
        assert!(a == b, "{f} differs after {kills} kills ({} vs {} bytes)", a.len(), b.len());
    }
    // The final checkpoints hold the same state bit for bit (their configurations differ only
    // in the output directory).
    let (ca, mut cb) = (checkpoint::load(&reference).unwrap(), checkpoint::load(&victim).unwrap());
    assert!(ca.finished && cb.finished);
    cb.config_toml = ca.config_toml.clone();
    assert!(
        checkpoint::encode(&ca) == checkpoint::encode(&cb),
        "final states differ after {kills} kills"
    );
    assert_eq!(ca.snap.state.hash(), cb.snap.state.hash());
    assert_eq!((ca.timeseries_len, ca.snapshots_len), (cb.timeseries_len, cb.snapshots_len));
    assert_eq!(
        without_start_time(&reference.join("run.toml"))
            .replace(&reference.display().to_string(), "X"),
        without_start_time(&victim.join("run.toml")).replace(&victim.display().to_string(), "X")
    );
    // Resuming a finished run does nothing and changes nothing.
    let before = read(&victim.join("timeseries.csv"));
    let st = bin().arg("shear").arg("--resume").arg(&victim).arg("--quiet").status().unwrap();
    assert!(st.success());
    assert_eq!(before, read(&victim.join("timeseries.csv")));
}

const SMALL: [&str; 11] = [
    "--n",
    "64",
    "--phi",
    "0.6",
    "--shear-rate",
    "1e-2",
    "--strain",
    "0.25",
    "--sample-every",
    "10",
    "--quiet",
];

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

/// The `Strain` key of a frame.
fn keys_strain(f: &xyz::Frame) -> f64 {
    f.keys.iter().find(|(k, _)| k == "Strain").unwrap().1.parse().unwrap()
}
#[test]
fn extended_run_equals_the_direct_run_byte_for_byte() {
    let root = scratch("extend");
    let args = |strain: &'static str| {
        vec![
            "--n",
            "64",
            "--phi",
            "0.6",
            "--shear-rate",
            "1e-2",
            "--strain",
            strain,
            // 500 steps to 0.25: not a multiple of 30 (a closing row off the schedule).
            "--sample-every",
            "30",
            "--snapshot-every",
            "200",
            "--gsd",
            "--per-particle",
            "--quiet",
        ]
    };
    let (direct, ext) = (root.join("direct"), root.join("ext"));
    let run = |a: Vec<&str>, out: &Path| {
        assert!(bin().arg("shear").args(a).arg("--out").arg(out).status().unwrap().success())
    };
    run(args("0.5"), &direct);
    run(args("0.25"), &ext);
    let o =
        bin().args(["shear", "--quiet", "--strain", "0.5", "--resume"]).arg(&ext).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["timeseries.csv", "snapshots.xyz", "summary.json", "trajectory.gsd", "contacts.csv"] {
        assert!(read(&direct.join(f)) == read(&ext.join(f)), "{f} differs from the direct run");
    }
    let toml = |p: &Path| {
        without_start_time(p)
            .lines()
            .filter(|l| !l.starts_with("out ="))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(toml(&direct.join("run.toml")), toml(&ext.join("run.toml")));
    // A strain that does not extend, and a relax run.
    let o =
        bin().args(["shear", "--quiet", "--strain", "0.4", "--resume"]).arg(&ext).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not extend"));
    assert!(
        read(&direct.join("summary.json")) == read(&ext.join("summary.json")),
        "a refusal changed the run"
    );
    let relax = root.join("relax");
    assert!(
        bin()
            .args([
                "relax",
                "--n",
                "64",
                "--phi",
                "0.6",
                "--shear-rate",
                "1e-2",
                "--strain",
                "0.05",
                "--relax-time-max",
                "5",
                "--quiet",
                "--out"
            ])
            .arg(&relax)
            .status()
            .unwrap()
            .success()
    );
    refused(
        bin().args(["relax", "--quiet", "--strain", "0.5", "--resume"]).arg(&relax),
        "only shear runs are extended",
    );
}

#[test]
fn init_starts_from_a_state_and_refuses_files_that_do_not_fit() {
    let root = scratch("init");
    let a = root.join("a");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&a).status().unwrap().success());
    // Zero steps from A: the final frame is the start, which must be A's final state.
    let b = root.join("b");
    start_from(&a, &b, &[]);
    let (fa, fb) = (&last_frame(&a), &last_frame(&b));
    assert_eq!(fa.state, fb.state, "the start is not A's final state");
    assert_eq!(fa.lattice, fb.lattice, "the box or its offset differs");
    let toml = String::from_utf8(read(&b.join("run.toml"))).unwrap();
    assert!(toml.contains(&format!("init = \"{}\"", a.display())), "{toml}");
    assert!(toml.contains("n = 64\n"), "{toml}");
    // A foreign file: columns in another order, no velocities, no shapes.
    let frame = &fa;
    let mut text = format!(
        "{}\nProperties=pos:R:3:species:S:1:Orientation:R:4 Lattice=\"{} {} {} {} {} {} {} {} {}\" pbc=\"T T T\"\n",
        frame.state.len(),
        frame.lattice[0],
        frame.lattice[1],
        frame.lattice[2],
        frame.lattice[3],
        frame.lattice[4],
        frame.lattice[5],
        frame.lattice[6],
        frame.lattice[7],
        frame.lattice[8],
    );
    for i in 0..frame.state.len() {
        let (p, q) = (frame.state.pos[i], frame.state.quat[i]);
        text += &format!(
            "{:e} {:e} {:e} {} {:e} {:e} {:e} {:e}\n",
            p.x,
            p.y,
            p.z,
            xyz::species_name(frame.state.species[i]),
            q.x,
            q.y,
            q.z,
            q.w
        );
    }
    let foreign = root.join("foreign.xyz");
    std::fs::write(&foreign, &text).unwrap();
    let c = root.join("c");
    start_from(&foreign, &c, &[]);
    let fc = &last_frame(&c);
    assert_eq!(fc.state.pos, frame.state.pos);
    for (v, p) in fc.state.vel.iter().zip(&fc.state.pos) {
        assert_eq!((v.x, v.y, v.z), (1e-2 * p.y, 0.0, 0.0), "not on the affine flow");
    }
    // A GSD trajectory (single precision): the start is the parent's final state to 1e-6.
    let g = root.join("g");
    assert!(
        bin()
            .arg("shear")
            .args(SMALL)
            .arg("--gsd")
            .arg("--out")
            .arg(&g)
            .status()
            .unwrap()
            .success()
    );
    let d = root.join("d");
    start_from(&g.join("trajectory.gsd"), &d, &[]);
    let (fg, fd) = (&last_frame(&g), &last_frame(&d));
    assert_eq!(fg.state.species, fd.state.species);
    for i in 0..fg.state.len() {
        assert!((fg.state.pos[i] - fd.state.pos[i]).norm() < 1e-5, "position {i}");
        assert!((fg.state.vel[i] - fd.state.vel[i]).norm() < 1e-6, "velocity {i}");
        assert_eq!(fg.state.omega[i], fd.state.omega[i], "angular velocity {i} (double)");
    }
    assert_eq!(keys_strain(fg), keys_strain(fd), "strain (double in the log)");
    // Files that do not fit.
    let lines: Vec<&str> = text.lines().collect();
    let edit = |k: usize, f: &dyn Fn(&str) -> String| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l[k] = f(&l[k]);
        l.join("\n") + "\n"
    };
    let overlap = {
        let first = lines[2].split_whitespace().take(3).collect::<Vec<_>>().join(" ");
        edit(3, &|l: &str| {
            let rest: Vec<&str> = l.split_whitespace().skip(3).collect();
            format!("{first} {}", rest.join(" "))
        })
    };
    let cases: Vec<(String, &str)> = vec![
        (text.replace("pos:R:3:", "where:R:3:"), "no column pos:R:3"),
        (edit(2, &|l: &str| format!("-1{}", &l[l.find(' ').unwrap()..])), "outside the cell"),
        (text.replace(" small ", " huge "), "species huge is not small, big or typeK"),
        (
            edit(4, &|l: &str| l.replace(" big ", " type7 ").replace(" small ", " type7 ")),
            "this run has 2 species",
        ),
        (text.replacen("64\n", "65\n", 1), "truncated frame"),
        (overlap, "overlap too deeply"),
        ("garbage\n".into(), "expected a particle count"),
    ];
    for (k, (content, needle)) in cases.iter().enumerate() {
        let f = root.join(format!("bad{k}.xyz"));
        std::fs::write(&f, content).unwrap();
        let out = root.join(format!("bad{k}.out"));
        refused(bin().args(["shear", "--quiet", "--init"]).arg(&f).arg("--out").arg(&out), needle);
        assert!(!out.exists(), "{needle}: wrote {}", out.display());
    }
    // A checkpoint: the state bit for bit, with its run's box and strain.
    let k = root.join("k");
    start_from(&a.join("checkpoint.bin"), &k, &[]);
    let fk = &last_frame(&k);
    assert_eq!(fk.state, fa.state, "the checkpoint's state");
    assert_eq!(fk.lattice, fa.lattice, "the checkpoint's box and offset");
    assert_eq!(keys_strain(fk), keys_strain(fa));
    // Compressed to phi = 0.62 on the way in: the box scaled by (0.6 / 0.62)^(1/3).
    let e = root.join("e62");
    let st = bin()
        .args([
            "shear",
            "--steps",
            "0",
            "--shear-rate",
            "1e-2",
            "--quiet",
            "--init-phi",
            "0.62",
            "--init",
        ])
        .arg(&a)
        .arg("--out")
        .arg(&e)
        .status()
        .unwrap();
    assert!(st.success());
    let toml = String::from_utf8(read(&e.join("run.toml"))).unwrap();
    let phi: f64 = toml.lines().find_map(|l| l.strip_prefix("phi = ")).unwrap().parse().unwrap();
    assert!((phi - 0.62).abs() < 1e-12, "phi {phi}");
    let scale = (0.6f64 / 0.62).cbrt();
    assert!((last_frame(&e).lattice[0] / fa.lattice[0] - scale).abs() < 1e-12);
    for (args, needle) in [
        (vec!["--init-phi", "1.2", "--init", a.to_str().unwrap()], "init_phi must be in (0, 1)"),
        (vec!["--init-phi", "0.6"], "init_phi needs init"),
    ] {
        refused(bin().arg("shear").args(&args).arg("--out").arg(root.join("x")), needle);
    }
    // A truncated GSD file, and a binary file that is neither format.
    let gsd = read(&g.join("trajectory.gsd"));
    for (k, (bytes, needle)) in
        [(&gsd[..300], "truncated GSD"), (&[0xffu8, 0xfe, 0, 1][..], "neither UTF-8")]
            .iter()
            .enumerate()
    {
        let f = root.join(format!("bin{k}"));
        std::fs::write(&f, bytes).unwrap();
        refused(
            bin().args(["shear", "--quiet", "--init"]).arg(&f).arg("--out").arg(root.join("bin")),
            needle,
        );
    }
    // A shape that is not the run's, and a run directory that has not finished.
    refused(
        bin()
            .args(["shear", "--quiet", "--alpha", "1.5", "--init"])
            .arg(&a)
            .arg("--out")
            .arg(root.join("shape")),
        "has semi-axes",
    );
    std::fs::create_dir_all(root.join("empty")).unwrap();
    refused(
        bin()
            .args(["shear", "--quiet", "--init"])
            .arg(root.join("empty"))
            .arg("--out")
            .arg(root.join("e")),
        "is not a finished run",
    );
}

/// `phi_convention = "seed"`: an oblate's phi is the seed's, the true packing fraction alpha
/// times it (the box of phi 0.72 at alpha 0.8 is that of a true 0.576); prolates unchanged;
/// a convention that does not exist is refused.
#[test]
fn the_seed_phi_convention_scales_oblate_packing_fractions() {
    let root = scratch("phiconv");
    let lattice = |name: &str, args: &[&str]| {
        let out = root.join(name);
        let st = bin()
            .args(["shear", "--n", "64", "--steps", "0", "--quiet"])
            .args(args)
            .arg("--out")
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success(), "{args:?}");
        frames(&out)[0].lattice
    };
    let seed = lattice("seed", &["--alpha", "0.8", "--phi", "0.72", "--phi-convention", "seed"]);
    let true_phi = lattice("true", &["--alpha", "0.8", "--phi", "0.576"]);
    assert!((seed[0] / true_phi[0] - 1.0).abs() < 1e-12, "{seed:?} vs {true_phi:?}");
    let p1 = lattice("p1", &["--alpha", "1.3", "--phi", "0.6", "--phi-convention", "seed"]);
    let p2 = lattice("p2", &["--alpha", "1.3", "--phi", "0.6"]);
    assert_eq!(p1, p2);
    refused(
        bin().args(["shear", "--phi-convention", "long"]).arg("--out").arg(root.join("bad")),
        "phi_convention must be `volume` or `seed`",
    );
    // axes = long: the long semi-axis is R and the small mass 1, as with these explicit axes.
    let toml = root.join("explicit.toml");
    std::fs::write(&toml, "small_axes = [0.5, 0.38461538461538464, 0.38461538461538464]\nbig_axes = [0.7, 0.5384615384615385, 0.5384615384615385]\ndensity = 3.227662245903638\n").unwrap();
    let long = lattice("long", &["--alpha", "1.3", "--axes", "long"]);
    let explicit = lattice("explicit", &["--config", toml.to_str().unwrap()]);
    assert!((long[0] / explicit[0] - 1.0).abs() < 1e-12, "{long:?} vs {explicit:?}");
    let (fl, fe) = (&last_frame(&root.join("long")), &last_frame(&root.join("explicit")));
    for (a, b) in fl.shapes.iter().zip(&fe.shapes) {
        assert!((a - b).norm() < 1e-15, "{a:?} vs {b:?}");
    }
    let text = String::from_utf8(read(&root.join("long/snapshots.xyz"))).unwrap();
    let small = text.lines().nth(2).unwrap().split_whitespace().nth(18).unwrap();
    assert!((small.parse::<f64>().unwrap() - 1.0).abs() < 1e-12, "small mass {small}");
    refused(
        bin().args(["shear", "--axes", "short"]).arg("--out").arg(root.join("bad")),
        "axes must be `volume` or `long`",
    );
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

#[test]
fn printed_default_config_parses_to_the_defaults() {
    let o = bin().args(["config", "--print-default"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let cfg = parse_config(&text, "default").unwrap();
    let expected = RunConfig { strain: Some(0.2), ..RunConfig::default() };
    assert_eq!(cfg, expected);
    assert!(
        text.lines().filter(|l| l.contains('=')).all(|l| l.contains('#')),
        "every key is commented"
    );
}

#[test]
fn existing_runs_and_corrupt_files_are_refused() {
    let root = scratch("refuse");
    let a = root.join("a");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&a).status().unwrap().success());
    let ts = read(&a.join("timeseries.csv"));
    let o = bin().arg("shear").args(SMALL).arg("--out").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(ts, read(&a.join("timeseries.csv")), "refused run changed the directory");
    // Corrupt checkpoint: flip a byte.
    let ck = a.join("checkpoint.bin");
    let mut bytes = read(&ck);
    let k = bytes.len() / 2;
    bytes[k] ^= 0x40;
    std::fs::write(&ck, &bytes).unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("checksum"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Truncated checkpoint.
    std::fs::write(&ck, &bytes[..bytes.len() / 3]).unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt or truncated"));
    // Truncated time series below the checkpoint's length.
    let b = root.join("b");
    assert!(
        bin()
            .arg("shear")
            .args(SMALL)
            .args(["--checkpoint-every", "0.1"])
            .arg("--out")
            .arg(&b)
            .status()
            .unwrap()
            .success()
    );
    let mut ckb = checkpoint::load(&b).unwrap();
    ckb.finished = false;
    checkpoint::save(&b, &ckb).unwrap();
    std::fs::write(b.join("timeseries.csv"), b"time [t0]\n").unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&b).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("truncated"));
    // An edited run.toml no longer matches its checkpoint.
    let c = root.join("c");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&c).status().unwrap().success());
    let t = String::from_utf8(read(&c.join("run.toml"))).unwrap().replace("seed = 1", "seed = 2");
    std::fs::write(c.join("run.toml"), t).unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&c).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not match"));
    // A checkpoint with a valid checksum whose state does not fit run.toml (one particle
    // fewer) is refused before any output file is touched.
    let mut ckb = checkpoint::load(&b).unwrap();
    let st = &mut ckb.snap.state;
    for v in [&mut st.pos, &mut st.vel, &mut st.omega] {
        v.pop();
    }
    st.quat.pop();
    st.species.pop();
    checkpoint::save(&b, &ckb).unwrap();
    std::fs::write(b.join("timeseries.csv"), b"kept").unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&b).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("does not fit its run.toml") && !err.contains("panicked"), "{err}");
    assert_eq!(read(&b.join("timeseries.csv")), b"kept");
    // A finished run whose summary is missing rewrites it from timeseries.csv, which must be
    // a spherojam time series (a foreign CSV used to panic on a missing column).
    let d = root.join("d");
    assert!(bin().arg("shear").args(SMALL).arg("--out").arg(&d).status().unwrap().success());
    std::fs::remove_file(d.join("summary.json")).unwrap();
    std::fs::write(d.join("timeseries.csv"), b"a,b\n1,2\n").unwrap();
    let o = bin().arg("shear").arg("--resume").arg(&d).arg("--quiet").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a spherojam time series"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn relax_fits_a_relaxation_time() {
    let root = scratch("relax");
    let d = root.join("r");
    let st = bin()
        .arg("relax")
        .args([
            "--n",
            "64",
            "--phi",
            "0.55",
            "--shear-rate",
            "1e-2",
            "--strain",
            "0.2",
            "--relax-time-max",
            "1500",
        ])
        .args(["--sample-every", "20", "--quiet", "--fit-p-max", "1e-3", "--fit-p-min", "1e-7"])
        .arg("--out")
        .arg(&d)
        .status()
        .unwrap();
    assert!(st.success());
    let sum: serde_json::Value = serde_json::from_slice(&read(&d.join("summary.json"))).unwrap();
    let r = &sum["relaxation"];
    let tau = r["tau"]["mean"].as_f64().unwrap();
    let err = r["tau"]["error"].as_f64().unwrap();
    assert!(tau > 0.0 && err > 0.0 && err < tau, "tau = {tau} +- {err}");
    assert!(r["points"].as_u64().unwrap() >= 10);
    assert!(r["tau_diss"]["mean"].as_f64().unwrap() > 0.0);
    // The fit saw more than a decade of p inside its window (4 decades wide), and a decay
    // (at phi = 0.55 a gas-like one, so R^2 is only asked to be that of a falling line).
    let (decades, r2) = (r["decades"].as_f64().unwrap(), r["r_squared"].as_f64().unwrap());
    assert!(decades > 1.0 && decades <= 4.0 + 1e-9, "decades {decades}");
    assert!(r2 > 0.5 && r2 <= 1.0, "R^2 {r2}");
    // The relaxation rows have zero shear rate and the pressure fell by orders of magnitude.
    let ts = String::from_utf8(read(&d.join("timeseries.csv"))).unwrap();
    let rows: Vec<Vec<f64>> =
        ts.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let last = rows.last().unwrap();
    assert_eq!(last[2], 0.0);
    let first_relax = rows.iter().find(|r| r[2] == 0.0).unwrap();
    assert!(last[3] < 1e-2 * first_relax[3], "p went from {} to {}", first_relax[3], last[3]);
}

/// (arguments, expected fragment of the one-line message).
const BAD: &[(&[&str], &str)] = &[
    (&["--n", "1"], "n must be in [2, 1073741824]"),
    (&["--n", "100000000000"], "n must be in [2, 1073741824]"),
    (&["--strain", "1e300"], "strain must be at most 1e15 steps"),
    (&["--steps", "10000000000000000"], "steps must be at most 1e15"),
    (&["--n", "abc"], "invalid value 'abc'"),
    (&["--phi", "0"], "phi must be in (0, 1)"),
    (&["--phi", "1.2"], "phi must be in (0, 1)"),
    (&["--phi", "nan"], "phi must be in (0, 1)"),
    (&["--alpha", "0"], "alpha must be in [0.1, 10]"),
    (&["--alpha", "20"], "alpha must be in [0.1, 10]"),
    (&["--size-ratio", "0.5"], "size_ratio must be finite and >= 1"),
    (&["--big-fraction", "1.5"], "big_fraction must be in [0, 1]"),
    (&["--ke", "0"], "ke must be finite and > 0"),
    (&["--kd=-1"], "kd must be finite and >= 0"),
    (&["--dissipation", "foo"], "dissipation must be `cd` or `rd`"),
    (&["--dynamics", "foo"], "dynamics must be `inertial` or `overdamped`"),
    (&["--dynamics", "overdamped"], "overdamped needs dissipation = rd"),
    (&["--shear-rate=-1"], "shear_rate must be finite and >= 0"),
    (&["--strain=-1"], "strain must be finite and >= 0"),
    (&["--strain", "1", "--steps", "10"], "either strain or steps"),
    (&["--dt", "0"], "dt must be finite and > 0"),
    (&["--dt", "0.5"], "is unstable"),
    (&["--transient", "5"], "transient must be in [0, 0.2)"),
    (&["--sample-every", "0"], "sample_every must be an integer >= 1"),
    (&["--checkpoint-every", "soon"], "checkpoint_every must be"),
    (&["--checkpoint-every=-3m"], "checkpoint_every must be"),
    (&["--backend", "gpu"], "backend must be one of"),
    (&["--threads", "100000"], "threads must be in [0, 4096]"),
    (&["--n", "8", "--alpha", "3"], "too small"),
    (&["--seed=-4"], "--seed"),
    (&["--bogus"], "unexpected argument"),
    (&["--config", "/nonexistent/run.toml"], "cannot read /nonexistent/run.toml"),
    (&["--resume", "/nonexistent/run"], "cannot read /nonexistent/run/run.toml"),
    (&["--resume", "/nonexistent/run", "--dt", "0.01"], "cannot be used with"),
];

#[test]
fn bad_inputs_exit_2_with_one_line_and_write_nothing() {
    assert!(BAD.len() >= 25);
    let root = scratch("bad");
    for (k, (args, needle)) in BAD.iter().enumerate() {
        let out = root.join(format!("out{k}"));
        let mut cmd = bin();
        cmd.arg("shear").args(*args);
        if !args.contains(&"--resume") {
            // (--resume takes its output directory, like everything else, from run.toml.)
            cmd.arg("--out").arg(&out);
        }
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: exit code, stderr {err}");
        assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked");
        assert!(!out.exists(), "{args:?} created {}", out.display());
    }
    // TOML files: unknown keys, wrong types, syntax errors, relax-only checks.
    let cases: &[(&str, &str, &str)] = &[
        ("unknown.toml", "n = 64\nphii = 0.6\n", "unknown field `phii`"),
        ("type.toml", "n = \"many\"\n", "invalid type"),
        ("syntax.toml", "n = = 3\n", "syntax.toml (line 1)"),
    ];
    for (name, text, needle) in cases {
        let f = root.join(name);
        std::fs::write(&f, text).unwrap();
        let out = root.join(format!("{name}.out"));
        let o = bin().arg("shear").arg("--config").arg(&f).arg("--out").arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err:?} lacks {needle:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
        assert!(!out.exists());
    }
    let out = root.join("relax.out");
    let o = bin()
        .args(["relax", "--fit-p-min", "1e-3", "--fit-p-max", "1e-4"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("fit_p_min (0.001) must be below fit_p_max")
    );
    assert!(!out.exists());
    // A relaxation time that no run could reach (the step count used to wrap around).
    let o =
        bin().args(["relax", "--relax-time-max", "1e300"]).arg("--out").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("relax_time_max must be at most 1e15 steps")
    );
    assert!(!out.exists());
    // TOML-only keys are named as such, not as flags that do not exist.
    let f = root.join("skin.toml");
    std::fs::write(&f, "skin = 0.0\n").unwrap();
    let o = bin().arg("shear").arg("--config").arg(&f).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("skin must be in (0, 2], got 0 (TOML key skin)"), "{err}");
    assert!(!out.exists());
    // An output directory that cannot be created is bad input too.
    let blocker = root.join("a-file");
    std::fs::write(&blocker, "not a directory\n").unwrap();
    let o =
        bin().args(["shear", "--n", "64"]).arg("--out").arg(blocker.join("run")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot create run directory") && err.contains("--out"), "{err}");
    assert_eq!(std::fs::read_to_string(&blocker).unwrap(), "not a directory\n");
    // A missing positional argument is named.
    let o = bin().arg("contact").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("<CASES>") && err.trim_end().lines().count() == 1, "{err}");
}

/// `--backend auto` times the compiled backends on the run's own state, says which it chose
/// and why, and records a backend that exists.
#[test]
fn auto_backend_picks_a_compiled_backend() {
    let root = scratch("auto");
    let d = root.join("a");
    let o = bin()
        .arg("shear")
        .args(["--n", "64", "--phi", "0.6", "--shear-rate", "1e-2", "--strain", "0.02"])
        .args(["--backend", "auto"])
        .arg("--out")
        .arg(&d)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err
        .lines()
        .find(|l| l.contains("backend auto chose"))
        .unwrap_or_else(|| panic!("no choice reported: {err}"));
    let listing = String::from_utf8(bin().arg("backends").output().unwrap().stdout).unwrap();
    let compiled: Vec<String> = listing
        .lines()
        .next()
        .unwrap()
        .trim_start_matches("backends compiled in: ")
        .split(", ")
        .map(String::from)
        .collect();
    let chosen = line.split("chose ").nth(1).unwrap().split_whitespace().next().unwrap();
    assert!(compiled.iter().any(|c| c == chosen), "{chosen} not in {compiled:?}");
    for c in &compiled {
        assert!(line.contains(&format!("{c} ")), "timing of {c} missing: {line}");
    }
    let toml = String::from_utf8(read(&d.join("run.toml"))).unwrap();
    assert!(toml.contains(&format!("# backend = \"{chosen}\"")), "{toml}");
}

/// run.toml names its protocol as a key: a relax run's file given to `shear` is refused with
/// the command to use, a file without the key runs with either command, and a run directory
/// written before the key existed (protocol only in the first comment line) still collects
/// with its protocol.
#[test]
fn the_protocol_is_a_key_of_run_toml() {
    let root = scratch("protocol");
    let relax = root.join("relax");
    let st = bin()
        .args(["relax", "--n", "64", "--phi", "0.66", "--shear-rate", "1e-2", "--strain", "0.05"])
        .args(["--relax-time-max", "20", "--quiet", "--out"])
        .arg(&relax)
        .status()
        .unwrap();
    assert!(st.success());
    let text = String::from_utf8(read(&relax.join("run.toml"))).unwrap();
    assert!(text.lines().any(|l| l == "protocol = \"relax\""), "{text}");
    refused(
        bin()
            .args(["shear", "--quiet", "--config"])
            .arg(relax.join("run.toml"))
            .arg("--out")
            .arg(root.join("x")),
        "the configuration is for a relax run (key protocol): run it with `spherojam relax`",
    );
    // Without the key (an earlier version's run.toml), the first line names the protocol.
    let old: String = text
        .lines()
        .filter(|l| !l.starts_with("protocol ="))
        .map(|l| l.to_string() + "\n")
        .collect();
    std::fs::write(relax.join("run.toml"), &old).unwrap();
    let o = bin().arg("collect").arg(&relax).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    assert_eq!(table.lines().nth(1).unwrap().split(',').nth(1), Some("relax"));
    // ... and resumes from a checkpoint whose configuration has no key either.
    let mut ck = checkpoint::load(&relax).unwrap();
    ck.config_toml = ck
        .config_toml
        .lines()
        .filter(|l| !l.starts_with("protocol ="))
        .map(|l| l.to_string() + "\n")
        .collect();
    ck.finished = false;
    std::fs::remove_file(relax.join("summary.json")).unwrap();
    checkpoint::save(&relax, &ck).unwrap();
    let o = bin().args(["relax", "--quiet", "--resume"]).arg(&relax).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(relax.join("summary.json").exists());
    // A file without the key and without the header runs with either command.
    let plain = root.join("plain.toml");
    std::fs::write(
        &plain,
        old.lines().filter(|l| !l.starts_with('#')).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let st = bin()
        .args(["shear", "--quiet", "--strain", "0.05", "--config"])
        .arg(&plain)
        .arg("--out")
        .arg(root.join("y"))
        .status()
        .unwrap();
    assert!(st.success());
    let _ = std::fs::remove_dir_all(&root);
}
