//! Contracts of the contact kernel beyond the reference cases, each against something
//! independent of the kernel:
//! * sphere limit: `mu = |r|/(R_A+R_B)`, `lambda = R_A/(R_A+R_B)`, Durian's force (seed eq. 1.20);
//! * forces and torques are central finite differences of `V` (relative 1e-6), for spheroids
//!   on the fast path and for triaxial ellipsoids on the general path;
//! * `f_A + f_B = 0` and `tau_A + tau_B + r_A x f_A + r_B x f_B = 0` (round-off);
//! * swapping A and B maps `lambda` to `1 - lambda` and leaves `mu` unchanged;
//! * invariance under a global rotation and translation;
//! * on random geometries (alpha in [0.1, 10], mu from 0.2 to 1.3): finite outputs, fewer than
//!   `MAX_ITERATIONS` evaluations, `F(lambda) >= F(l)` on a grid (with `F` computed here by a
//!   plain 3x3 inverse), `mu` homogeneous of degree 1 in the separation, and the spheroid path
//!   equal to the general path: `mu` within `max(1e-13, 1e-14 ratio^2)` relative, `lambda`
//!   within 1e-12, the lever within `max(1e-12, 6e-14 ratio^2)` and forces and torques within
//!   that over `1 - mu`
//!   (`ratio` the largest over the smallest semi-axis: the paths invert `G` differently, and
//!   the force carries the factor `1 - mu`).

use proptest::prelude::*;
use spherojam_core::backend::kernel::MAX_ITERATIONS;
use spherojam_core::contact::{
    Body, Contact, ContactOptions, EllipsoidFrame, SpheroidFrame, contact, contact_ellipsoids,
    contact_spheroids,
};
use spherojam_core::{Ellipsoid, Mat3, Quat, Vec3};

const OPTS: ContactOptions = ContactOptions { guess: None, reject_separated: false };

#[derive(Clone, Copy, Debug)]
struct Pair {
    ra: Vec3,
    qa: Quat,
    sa: Ellipsoid,
    rb: Vec3,
    qb: Quat,
    sb: Ellipsoid,
}

impl Pair {
    fn eval(&self) -> Contact {
        contact(
            &Body { pos: self.ra, quat: self.qa, shape: self.sa },
            &Body { pos: self.rb, quat: self.qb, shape: self.sb },
            1.0,
            OPTS,
        )
        .unwrap()
    }
    fn general(&self) -> Contact {
        let a = EllipsoidFrame::new(&self.sa, &self.qa.to_matrix());
        let b = EllipsoidFrame::new(&self.sb, &self.qb.to_matrix());
        contact_ellipsoids(&(self.rb - self.ra), &a, &b, 1.0, OPTS).unwrap()
    }
    fn spheroid(&self) -> Contact {
        let a = SpheroidFrame::new(&self.sa, self.qa.axis_x());
        let b = SpheroidFrame::new(&self.sb, self.qb.axis_x());
        contact_spheroids(&(self.rb - self.ra), &a, &b, 1.0, OPTS).unwrap()
    }
    fn swapped(&self) -> Pair {
        Pair { ra: self.rb, qa: self.qb, sa: self.sb, rb: self.ra, qb: self.qa, sb: self.sa }
    }
    /// `F(l)` by a plain matrix inverse, independent of the kernel.
    fn pw_f(&self, l: f64) -> f64 {
        let ba = self.sa.belonging_inverse(&self.qa.to_matrix());
        let bb = self.sb.belonging_inverse(&self.qb.to_matrix());
        let g: Mat3 = ba * (1.0 - l) + bb * l;
        let r = self.rb - self.ra;
        l * (1.0 - l) * r.dot(&(g.try_inverse().unwrap() * r))
    }
    /// The same pair with the separation scaled so that `mu` is `target`.
    fn with_mu(mut self, target: f64) -> Pair {
        let mu = self.eval().mu;
        self.rb = self.ra + (self.rb - self.ra) * (target / mu);
        self
    }
}

fn unit_quat(v: [f64; 4]) -> Quat {
    let q = Quat::from_array(v);
    if q.norm_squared() < 1e-4 { Quat::IDENTITY } else { q.normalized() }
}

fn rel(a: &Vec3, b: &Vec3) -> f64 {
    (a - b).norm() / a.norm().max(b.norm()).max(1e-300)
}

/// A deterministic set of pairs with overlaps between mu = 0.75 and 0.99.
fn fixed_pairs(triaxial: bool) -> Vec<Pair> {
    let mut out = Vec::new();
    let mut s = 0x9E3779B97F4A7C15u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for i in 0..24 {
        let shape = |n: &mut dyn FnMut() -> f64, r: f64| {
            if triaxial {
                Ellipsoid::from_semi_axes(
                    r * (1.0 + 0.5 * n()),
                    r * (1.0 + 0.4 * n()),
                    r * (1.0 + 0.3 * n()),
                )
                .unwrap()
            } else {
                Ellipsoid::spheroid(r, (1.2 * n()).exp()).unwrap()
            }
        };
        let sa = shape(&mut next, 0.5);
        let sb = shape(&mut next, if i % 2 == 0 { 0.5 } else { 0.7 });
        let qa = unit_quat([next(), next(), next(), next()]);
        let qb = unit_quat([next(), next(), next(), next()]);
        let ra = Vec3::new(next(), next(), next()) * 3.0;
        let dir = Vec3::new(next(), next(), next()).normalize();
        let p = Pair { ra, qa, sa, rb: ra + dir, qb, sb };
        out.push(p.with_mu(0.75 + 0.24 * (i as f64 / 23.0)));
    }
    out
}

#[test]
fn sphere_limit_is_exact() {
    let sa = Ellipsoid::sphere(0.5).unwrap();
    let sb = Ellipsoid::sphere(0.7).unwrap();
    let ra = Vec3::new(0.1, -0.2, 0.3);
    let rb = ra + Vec3::new(0.6, 0.5, -0.4);
    let p = Pair {
        ra,
        qa: unit_quat([0.1, 0.7, -0.2, 0.4]),
        sa,
        rb,
        qb: unit_quat([0.9, 0.1, 0.3, -0.2]),
        sb,
    };
    let c = p.eval();
    let d = 1.2;
    let r = rb - ra;
    let dist = r.norm();
    assert!((c.mu - dist / d).abs() < 1e-15, "mu {} vs {}", c.mu, dist / d);
    assert!((c.lambda - 0.5 / 1.2).abs() < 1e-14, "lambda {}", c.lambda);
    let f = -r / dist * (1.0 / d) * (1.0 - dist / d);
    assert!(rel(&c.f_a, &f) < 1e-14, "f_A {:?} vs Durian {:?}", c.f_a, f);
    assert!(c.tau_a.norm() < 1e-16 && c.tau_b.norm() < 1e-16);
    assert!((c.energy - 0.5 * (1.0 - dist / d).powi(2)).abs() < 1e-16);
    assert!(((ra + c.lever_a) - (ra + r * (0.5 / d))).norm() < 1e-15, "r_C on the line of centres");
}

fn energy(p: &Pair) -> f64 {
    p.eval().energy
}

/// Central differences of V against f_A, f_B (translations) and tau_A, tau_B (rotations of each
/// body about its centre, about each world axis).
fn check_finite_differences(p: &Pair, what: &str) {
    let c = p.eval();
    let h = 1e-6;
    let scale_f = c.f_a.norm();
    let scale_t = c.tau_a.norm().max(c.tau_b.norm()).max(1e-3 * scale_f);
    for k in 0..3 {
        let mut e = Vec3::zeros();
        e[k] = h;
        let (mut plus, mut minus) = (*p, *p);
        plus.ra += e;
        minus.ra -= e;
        let fd = -(energy(&plus) - energy(&minus)) / (2.0 * h);
        assert!(
            (fd - c.f_a[k]).abs() < 1e-6 * scale_f,
            "{what}: f_A[{k}] {} vs -dV/dx {fd}",
            c.f_a[k]
        );
        let (mut plus, mut minus) = (*p, *p);
        plus.rb += e;
        minus.rb -= e;
        let fd = -(energy(&plus) - energy(&minus)) / (2.0 * h);
        assert!((fd - c.f_b[k]).abs() < 1e-6 * scale_f, "{what}: f_B[{k}] {} vs {fd}", c.f_b[k]);
        let axis = Vec3::ith(k, 1.0);
        let rot = |q: Quat, angle: f64| Quat::from_axis_angle(&axis, angle) * q;
        let (mut plus, mut minus) = (*p, *p);
        plus.qa = rot(p.qa, h);
        minus.qa = rot(p.qa, -h);
        let fd = -(energy(&plus) - energy(&minus)) / (2.0 * h);
        assert!(
            (fd - c.tau_a[k]).abs() < 1e-6 * scale_t,
            "{what}: tau_A[{k}] {} vs -dV/dtheta {fd}",
            c.tau_a[k]
        );
        let (mut plus, mut minus) = (*p, *p);
        plus.qb = rot(p.qb, h);
        minus.qb = rot(p.qb, -h);
        let fd = -(energy(&plus) - energy(&minus)) / (2.0 * h);
        assert!(
            (fd - c.tau_b[k]).abs() < 1e-6 * scale_t,
            "{what}: tau_B[{k}] {} vs {fd}",
            c.tau_b[k]
        );
    }
}

#[test]
fn forces_and_torques_are_minus_gradients_of_the_energy_spheroids() {
    for (i, p) in fixed_pairs(false).iter().enumerate() {
        assert!(p.sa.is_spheroid());
        check_finite_differences(p, &format!("spheroid pair {i}"));
    }
}

#[test]
fn forces_and_torques_are_minus_gradients_of_the_energy_triaxial() {
    for (i, p) in fixed_pairs(true).iter().enumerate() {
        assert!(!p.sa.is_spheroid());
        check_finite_differences(p, &format!("triaxial pair {i}"));
    }
}

#[test]
fn newton_third_law_and_angular_momentum_balance() {
    for p in fixed_pairs(false).into_iter().chain(fixed_pairs(true)) {
        let c = p.eval();
        let scale = c.f_a.norm() * (p.ra.norm() + p.rb.norm() + 1.0);
        assert_eq!(c.f_a + c.f_b, Vec3::zeros());
        let l = c.tau_a + c.tau_b + p.ra.cross(&c.f_a) + p.rb.cross(&c.f_b);
        assert!(l.norm() < 1e-14 * scale, "angular momentum balance off by {:.3e}", l.norm());
    }
}

#[test]
fn swap_maps_lambda_to_one_minus_lambda() {
    for p in fixed_pairs(false).into_iter().chain(fixed_pairs(true)) {
        let (c, s) = (p.eval(), p.swapped().eval());
        assert!((c.mu - s.mu).abs() < 1e-14 * c.mu, "mu {} vs {}", c.mu, s.mu);
        assert!(
            (c.lambda - (1.0 - s.lambda)).abs() < 1e-12,
            "lambda {} vs 1 - {}",
            c.lambda,
            s.lambda
        );
        assert!(rel(&c.f_a, &s.f_b) < 1e-10 && rel(&c.tau_a, &s.tau_b) < 1e-10);
        let rc = p.ra + c.lever_a;
        let rc_s = p.rb + s.lever_a;
        assert!((rc - rc_s).norm() < 1e-12, "contact point moved under swap");
    }
}

#[test]
fn invariant_under_global_rotation_and_translation() {
    let g = unit_quat([0.3, -0.8, 0.2, 0.5]);
    let m = g.to_matrix();
    let shift = Vec3::new(12.5, -7.25, 3.0);
    for p in fixed_pairs(false).into_iter().chain(fixed_pairs(true)) {
        let c = p.eval();
        let t =
            Pair { ra: m * p.ra + shift, qa: g * p.qa, rb: m * p.rb + shift, qb: g * p.qb, ..p };
        let ct = t.eval();
        assert!((c.mu - ct.mu).abs() < 1e-13 * c.mu);
        assert!((c.lambda - ct.lambda).abs() < 1e-11);
        assert!(rel(&(m * c.f_a), &ct.f_a) < 1e-10, "force not covariant");
        assert!(rel(&(m * c.tau_a), &ct.tau_a) < 1e-9, "torque not covariant");
        assert!(rel(&(m * c.lever_a), &ct.lever_a) < 1e-10, "contact point not covariant");
    }
}

#[test]
fn warm_start_gives_the_same_contact() {
    for p in fixed_pairs(false) {
        let cold = p.spheroid();
        let a = SpheroidFrame::new(&p.sa, p.qa.axis_x());
        let b = SpheroidFrame::new(&p.sb, p.qb.axis_x());
        let warm = contact_spheroids(
            &(p.rb - p.ra),
            &a,
            &b,
            1.0,
            ContactOptions { guess: Some(cold.lambda), reject_separated: true },
        )
        .unwrap();
        assert!((warm.lambda - cold.lambda).abs() < 1e-13);
        assert!(warm.iterations <= 2, "warm start at the root took {} iterations", warm.iterations);
        assert!(rel(&warm.f_a, &cold.f_a) < 1e-12);
    }
}

fn spheroid_strategy() -> impl Strategy<Value = Ellipsoid> {
    // alpha log-uniform in [0.1, 10].
    (prop_oneof![Just(0.5), Just(0.7)], -core::f64::consts::LN_10..core::f64::consts::LN_10)
        .prop_map(|(r, ln_alpha)| Ellipsoid::spheroid(r, ln_alpha.exp()).unwrap())
}

fn quat_strategy() -> impl Strategy<Value = Quat> {
    prop::array::uniform4(-1.0f64..1.0).prop_map(unit_quat)
}

fn pair_strategy() -> impl Strategy<Value = (Pair, f64)> {
    (
        spheroid_strategy(),
        spheroid_strategy(),
        quat_strategy(),
        quat_strategy(),
        prop::array::uniform3(-1.0f64..1.0),
        prop::array::uniform3(-20.0f64..20.0),
        0.2f64..1.3,
    )
        .prop_filter("direction", |t| Vec3::from(t.4).norm() > 1e-3)
        .prop_map(|(sa, sb, qa, qb, dir, ra, mu)| {
            let ra = Vec3::from(ra);
            let p = Pair { ra, qa, sa, rb: ra + Vec3::from(dir).normalize(), qb, sb };
            (p.with_mu(mu), mu)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(600))]

    #[test]
    fn random_geometries_are_finite_bounded_and_maximal((p, target) in pair_strategy()) {
        let c = p.eval();
        prop_assert!(c.iterations < MAX_ITERATIONS, "{} iterations", c.iterations);
        for v in [c.mu, c.lambda, c.energy] {
            prop_assert!(v.is_finite());
        }
        for v in [c.f_a, c.f_b, c.tau_a, c.tau_b, c.lever_a] {
            prop_assert!(v.iter().all(|x| x.is_finite()));
        }
        prop_assert!((0.0..=1.0).contains(&c.lambda));
        prop_assert!((c.mu - target).abs() < 1e-9 * target, "mu {} target {}", c.mu, target);
        let f_max = p.pw_f(c.lambda);
        for i in 0..=64 {
            let l = i as f64 / 64.0;
            prop_assert!(p.pw_f(l) <= f_max * (1.0 + 1e-12), "F({l}) = {} > F(lambda) = {f_max}", p.pw_f(l));
        }
        prop_assert!((c.mu * c.mu - f_max).abs() < 1e-12 * f_max);
    }

    #[test]
    fn mu_is_homogeneous_of_degree_one((p, _) in pair_strategy(), t in 0.1f64..10.0) {
        let c = p.eval();
        let scaled = Pair { rb: p.ra + (p.rb - p.ra) * t, ..p };
        let cs = scaled.eval();
        prop_assert!((cs.mu - t * c.mu).abs() < 1e-12 * t * c.mu, "mu(t r) = {} vs t mu = {}", cs.mu, t * c.mu);
        prop_assert!((cs.lambda - c.lambda).abs() < 1e-10);
    }

    #[test]
    fn spheroid_path_equals_general_path((p, _) in pair_strategy()) {
        let (s, g) = (p.spheroid(), p.general());
        // The two paths invert G differently (Woodbury vs 3x3), so `r.G^-1 r` and the contact
        // point differ by round-off times G's condition number, ~ (largest / smallest
        // semi-axis)^2. Largest seen in 3e5 random pairs: 3.4e-15 ratio^2 in `mu` (needles of
        // aspect ratio ~10 at mu = 0.2), 2.3e-14 ratio^2 in the lever.
        let axes = [p.sa.a, p.sa.b, p.sa.c, p.sb.a, p.sb.b, p.sb.c];
        let ratio = axes.iter().cloned().fold(0.0, f64::max) / axes.iter().cloned().fold(f64::INFINITY, f64::min);
        let tol_mu = (1e-14 * ratio * ratio).max(1e-13);
        prop_assert!((s.mu - g.mu).abs() <= tol_mu * g.mu, "mu {} vs {} (tolerance {tol_mu:e})", s.mu, g.mu);
        prop_assert!((s.lambda - g.lambda).abs() <= 1e-12, "lambda {} vs {}", s.lambda, g.lambda);
        let tol_lever = (6e-14 * ratio * ratio).max(1e-12);
        prop_assert!(rel(&s.lever_a, &g.lever_a) <= tol_lever, "lever {:?} vs {:?} (tolerance {tol_lever:e})", s.lever_a, g.lever_a);
        if g.mu < 1.0 - 1e-3 {
            // The force carries the factor (1 - mu) besides: needles of aspect ratio ~7 reach
            // 1.5e-12 at mu = 0.987.
            let tol = tol_lever / (1.0 - g.mu);
            prop_assert!(rel(&s.f_a, &g.f_a) <= tol, "f_A {:?} vs {:?} (tolerance {tol:e})", s.f_a, g.f_a);
            let lever = s.lever_a.norm() * s.f_a.norm();
            prop_assert!((s.tau_a - g.tau_a).norm() <= tol * lever);
        }
    }
}
