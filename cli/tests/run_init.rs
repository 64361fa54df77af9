//! Contracts of starting a run from a file and of the packing-fraction convention:
//! * `--init` starts from the final state of a run bit for bit (box, strain, particles), from
//!   a foreign extended XYZ file with its columns in any order and without velocities (then
//!   on the affine flow), and refuses files that do not fit (exit 2, one line, no files);
//! * `--phi-convention seed` scales oblate packing fractions as the seed does.

mod common;

use common::{SMALL, bin, frames, keys_strain, last_frame, read, refused, scratch, start_from};
use spherojam_io::xyz;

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
