//! Contract: the contact kernel reproduces every case of `tests/data/public_cases.json`
//! within the tolerances of `tests/data/check_cases.py` (mu 1e-9 relative, lambda 1e-8
//! absolute, r_C 1e-8 relative to the lever, V/f/tau 1e-7 relative), on both the spheroid
//! fast path and the general path.

use spherojam_core::Vec3;
use spherojam_core::contact::{
    Body, Contact, ContactOptions, EllipsoidFrame, SpheroidFrame, contact, contact_ellipsoids,
    contact_spheroids,
};
use spherojam_tests::{RefCase, public_cases};

fn check(case: &RefCase, c: &Contact, path: &str) -> Vec<String> {
    let e = &case.expected;
    let mut bad = Vec::new();
    let mut test = |what: &str, err: f64, tol: f64| {
        if err.is_nan() || err > tol {
            bad.push(format!("{} ({path}): {what} error {err:.3e} > tol {tol:.3e}", case.id));
        }
    };
    test("mu", (c.mu - e.mu).abs(), 1e-9 * e.mu);
    test("lambda", (c.lambda - e.lambda).abs(), 1e-8);
    let lever = (e.r_c - case.a.r).norm();
    test("r_C", (c.contact_point(&case.a.r) - e.r_c).norm(), 1e-8 * lever);
    test("V", (c.energy - e.v).abs(), (1e-7 * e.v.abs()).max(1e-15));
    let vt = |x: &Vec3, y: &Vec3| (x - y).norm();
    test("f_A", vt(&c.f_a, &e.f_a), (1e-7 * e.f_a.norm()).max(1e-14));
    test("f_B", vt(&c.f_b, &e.f_b), (1e-7 * e.f_b.norm()).max(1e-14));
    let la = (e.r_c - case.a.r).norm();
    let lb = (e.r_c - case.b.r).norm();
    test("tau_A", vt(&c.tau_a, &e.tau_a), (1e-7 * e.f_a.norm() * la).max(1e-14));
    test("tau_B", vt(&c.tau_b, &e.tau_b), (1e-7 * e.f_b.norm() * lb).max(1e-14));
    test("overlap flag", if c.overlapping() == e.overlap { 0.0 } else { 1.0 }, 0.0);
    bad
}

#[test]
fn listed_axis_is_r_q_e_x() {
    for case in public_cases() {
        for b in [&case.a, &case.b] {
            let d = (b.q.normalized().axis_x() - b.u).norm();
            assert!(d < 1e-12, "{}: |R(q) e_x - u| = {d:.3e}", case.id);
        }
    }
}

#[test]
fn every_public_case_passes_on_both_paths() {
    let cases = public_cases();
    assert_eq!(cases.len(), 43);
    let mut bad = Vec::new();
    for case in &cases {
        let (a, b) = (&case.a, &case.b);
        let r = b.r - a.r;
        let opts = ContactOptions::default();
        let fast = contact_spheroids(
            &r,
            &SpheroidFrame::new(&a.shape, a.q.axis_x()),
            &SpheroidFrame::new(&b.shape, b.q.axis_x()),
            case.k_e,
            opts,
        )
        .unwrap();
        bad.extend(check(case, &fast, "spheroid"));
        let general = contact_ellipsoids(
            &r,
            &EllipsoidFrame::new(&a.shape, &a.q.to_matrix()),
            &EllipsoidFrame::new(&b.shape, &b.q.to_matrix()),
            case.k_e,
            opts,
        )
        .unwrap();
        bad.extend(check(case, &general, "general"));
        let entry = contact(
            &Body { pos: a.r, quat: a.q, shape: a.shape },
            &Body { pos: b.r, quat: b.q, shape: b.shape },
            case.k_e,
            opts,
        )
        .unwrap();
        assert_eq!(entry, fast, "{}: the generic entry must take the spheroid path", case.id);
    }
    assert!(bad.is_empty(), "{} failures:\n{}", bad.len(), bad.join("\n"));
}

/// The rejection options never change a result for an overlapping pair, and reject every
/// separated one.
#[test]
fn rejection_is_exact() {
    for case in public_cases() {
        let (a, b) = (&case.a, &case.b);
        let opts = ContactOptions { guess: None, reject_separated: true };
        let got = contact(
            &Body { pos: a.r, quat: a.q, shape: a.shape },
            &Body { pos: b.r, quat: b.q, shape: b.shape },
            case.k_e,
            opts,
        );
        match (case.expected.overlap, got) {
            (true, Some(c)) => assert!((c.mu - case.expected.mu).abs() < 1e-12, "{}", case.id),
            (false, None) => {}
            (o, g) => panic!("{}: overlap {o}, rejection gave {g:?}", case.id),
        }
    }
}

/// Beyond the checker: a correct float64 kernel sits at round-off, `mu` within 1e-14
/// relative, `lambda` within 1e-14, and forces within `1e-14 / (1 - mu)` relative (the factor
/// `1 - mu` loses digits near tangency).
#[test]
fn kernel_is_at_float64_accuracy() {
    for case in public_cases() {
        let (a, b) = (&case.a, &case.b);
        let c = contact(
            &Body { pos: a.r, quat: a.q, shape: a.shape },
            &Body { pos: b.r, quat: b.q, shape: b.shape },
            case.k_e,
            ContactOptions::default(),
        )
        .unwrap();
        let e = &case.expected;
        assert!((c.mu - e.mu).abs() <= 1e-14 * e.mu, "{}: mu {} vs {}", case.id, c.mu, e.mu);
        assert!(
            (c.lambda - e.lambda).abs() <= 1e-14,
            "{}: lambda {} vs {}",
            case.id,
            c.lambda,
            e.lambda
        );
        if e.overlap {
            let tol = 1e-14 / (1.0 - e.mu) + 1e-14;
            let err = (c.f_a - e.f_a).norm() / e.f_a.norm();
            assert!(err <= tol, "{}: f_A relative error {err:.3e} > {tol:.3e}", case.id);
        }
    }
}

/// Contract of the certified first step (`kernel::certify`): from a warm start `delta` away
/// from the reference `lambda`, a solve that stops after its one evaluation has `lambda` within
/// `CERTIFIED_TOLERANCE` (plus the float64 floor of 1e-15) of the 50-digit value; a start the
/// bound does not certify falls back to the bracketed iteration and ends at round-off too.
/// Starts up to 1e-5 away (a warm pair moves 1e-6..1e-5 per step) must be certified in at least
/// 40 of the 43 cases (all are, today), starts 1e-3 or more away in at most 3 (one is, a pair
/// whose `g` is nearly quadratic): the bound must both hold and bite.
#[test]
fn certified_warm_step_is_within_its_bound_or_falls_back() {
    use spherojam_core::backend::kernel::{self, CERTIFIED_TOLERANCE};
    use spherojam_core::backend::lane::Vec3L;
    let cases = public_cases();
    for delta in [1e-7, -1e-6, 1e-5, -1e-4, 1e-3, 0.1] {
        let mut certified = 0;
        for case in &cases {
            let (a, b) = (&case.a, &case.b);
            let fa = SpheroidFrame::new(&a.shape, a.q.axis_x()).lanes();
            let fb = SpheroidFrame::new(&b.shape, b.q.axis_x()).lanes();
            let want = case.expected.lambda;
            let guess = (want + delta).clamp(1e-6, 1.0 - 1e-6);
            let r = Vec3L::from_vec3(&(b.r - a.r));
            let c = kernel::contact_spheroids::<f64>(&r, &fa, &fb, case.k_e, guess, false)
                .unwrap_or_else(|_| panic!("{}: rejected without reject_separated", case.id));
            let err = (c.lambda - want).abs();
            if c.iterations == 1.0 {
                certified += 1;
                let tol = CERTIFIED_TOLERANCE + 1e-15;
                assert!(err <= tol, "{} delta {delta}: certified lambda off by {err:.3e}", case.id);
            } else {
                assert!(
                    err <= 1e-14,
                    "{} delta {delta}: fallback lambda off by {err:.3e}",
                    case.id
                );
            }
        }
        if delta.abs() <= 1e-5 {
            assert!(certified >= 40, "delta {delta}: only {certified} of 43 certified");
        }
        if delta.abs() >= 1e-3 {
            assert!(certified <= 3, "delta {delta}: {certified} of 43 far starts certified");
        }
    }
}
