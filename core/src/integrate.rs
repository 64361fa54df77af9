//! Time integration.
//!
//! * **Inertial** (CD or RD): `m dv/dt = f`, `dr/dt = v`; rigid-body rotation with the
//!   world-frame angular momentum `L = I_w omega`, `dL/dt = tau`, `I_w = R I_body R^T`.
//!   Velocity Verlet with **one force evaluation per step**:
//!   1. half kick `v += (dt/2) f/m`, `L += (dt/2) tau`;
//!   2. drift `r += dt v` and free rotation of the body for `dt` with [`free_rotation`]
//!      (the symmetric splitting of Dullweber, Leimkuhler and McLachlan, J. Chem. Phys. 107,
//!      5840 (1997): exact rotations about the body axes, `L` conserved to round-off, |q| = 1);
//!   3. forces at the new positions and orientations, with the velocities *predicted* by the
//!      old forces, `v + (dt/2) f/m` and the same for `L` (contact dissipation and reservoir
//!      drag depend on velocities; the prediction is accurate to `O(dt^2)`, which keeps the
//!      scheme second order; with `k_d = 0` it is exactly Stoermer-Verlet, symplectic);
//!   4. second half kick with the new forces.
//!
//!   The forces of the state after a step are those of step 3 and are reused by the next
//!   step, so a sample's dissipative stress is that of the predicted velocities (the
//!   convention of LAMMPS and HOOMD-blue for velocity-dependent pair forces); it differs from
//!   the stress at the final velocities by `O(dt^2)`. The predictor uses the masses (physics.md
//!   correction 5).
//! * **Overdamped RD** (`m -> 0`): the velocities follow from force balance with the reservoir,
//!   `v = gamma_dot y e_x + f_el / k_d`, `omega = K^-1 (gamma_dot (0, S_yz, -S_yy) + tau_el / k_d)`
//!   (see [`crate::force::reservoir_drag`]), and Heun's method (Euler predictor, trapezoidal
//!   corrector, two force evaluations per step) integrates `r` and `q`. Positions are wrapped
//!   through the Lees-Edwards boundary only for force evaluations; the trapezoidal average
//!   always uses unwrapped predictor velocities, so a crossing particle keeps second-order
//!   accuracy.

use crate::contact::lane::{Lane, MAX_LANES, Mat3L, Vec3L};
use crate::force::Dissipation;
use crate::math::{Mat3, Real, Vec3};
use crate::orientation::Quat;
use crate::species::Species;

/// The lane type of the integrator's rotational loops (each lane gets the bits of `f64`).
#[cfg(feature = "simd")]
pub type IntegratorLane = wide::f64x4;
/// The lane type of the integrator's rotational loops (each lane gets the bits of `f64`).
#[cfg(not(feature = "simd"))]
pub type IntegratorLane = Real;

/// Equations of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dynamics {
    /// Newton's equations with masses and inertia tensors.
    Inertial,
    /// The massless limit of RD (first order in time).
    Overdamped,
}

impl Dynamics {
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Dynamics::Inertial => "inertial",
            Dynamics::Overdamped => "overdamped",
        }
    }
    /// Whether this dynamics can run with the given dissipation.
    pub fn supports(self, d: Dissipation) -> bool {
        !(self == Dynamics::Overdamped && d == Dissipation::Contact)
    }
}

impl core::str::FromStr for Dynamics {
    type Err = &'static str;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "inertial" => Ok(Dynamics::Inertial),
            "overdamped" => Ok(Dynamics::Overdamped),
            _ => Err("dynamics must be `inertial` or `overdamped`"),
        }
    }
}

/// Default time step for the default units (`k_e = 1`, `k_d = 0.5`, small mass 1): shown
/// stable and accurate by the engine tests.
pub const DEFAULT_DT: Real = 0.05;

/// A conservative upper bound for a stable time step of the integrators, for a particle held by
/// up to 12 contacts of the stiffest pair (`k = k_e / (2 b_min)^2`, `b_min` the smallest
/// semi-axis): oscillation frequencies times `dt` at most 1 (translation `sqrt(2 z k / m)`,
/// rotation about body axis `k` `sqrt(z k rho_k^2 / I_k)` with `rho_k` the largest distance of
/// the surface from that axis) and damping rates times `dt` at most 2 (`z k_d / m`, and for
/// CD `z k_d rho_k^2 / I_k`); for overdamped RD the relaxation rate `z k / k_d` times `dt` at
/// most 2.
pub fn max_stable_dt(
    table: &crate::species::SpeciesTable,
    model: &crate::force::Model,
    dynamics: Dynamics,
) -> Real {
    let z = 12.0;
    let b_min =
        table.species.iter().map(|s| s.shape.inner_radius()).fold(Real::INFINITY, Real::min);
    let k = model.k_e / (4.0 * b_min * b_min);
    // `rate` is 1/dt_max: the largest of frequency and half the damping rate.
    let mut rate: Real = 0.0;
    if dynamics == Dynamics::Overdamped {
        return 2.0 * model.k_d / (z * k);
    }
    for s in &table.species {
        let ax = [s.shape.a, s.shape.b, s.shape.c];
        rate = rate.max(crate::math::sqrt(2.0 * z * k / s.mass));
        rate = rate.max(0.5 * z * model.k_d / s.mass);
        for axis in 0..3 {
            let rho = ax[(axis + 1) % 3].max(ax[(axis + 2) % 3]);
            let lever = rho * rho / s.inertia[axis];
            rate = rate.max(crate::math::sqrt(z * k * lever));
            if model.dissipation == Dissipation::Contact {
                rate = rate.max(0.5 * z * model.k_d * lever);
            }
        }
    }
    1.0 / rate
}

/// The per-species constants of a velocity-Verlet step, computed once per step instead of per
/// particle (a division is the slowest arithmetic operation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    /// `h / m` for the half step `h = dt/2`.
    pub h_over_m: Real,
    /// Principal moments `I_k`.
    pub inertia: Vec3,
    /// `1 / I_k`.
    pub rate: Vec3,
}

impl Rigid {
    /// The constants of `sp` for the half step `h`.
    pub fn new(sp: &Species, h: Real) -> Self {
        let i = sp.inertia;
        Rigid {
            h_over_m: h / sp.mass,
            inertia: i,
            rate: Vec3::new(1.0 / i.x, 1.0 / i.y, 1.0 / i.z),
        }
    }
}

/// A quaternion per lane (lane `i` is particle `i` of a group), for [`free_rotation`].
#[derive(Clone, Copy, Debug)]
pub struct QuatL<L> {
    /// Scalar parts.
    pub w: L,
    /// Vector parts, x.
    pub x: L,
    /// Vector parts, y.
    pub y: L,
    /// Vector parts, z.
    pub z: L,
}

impl<L: Lane> QuatL<L> {
    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> Quat) -> Self {
        let mut q = [Quat::IDENTITY; MAX_LANES];
        q.iter_mut().take(L::LANES).enumerate().for_each(|(i, q)| *q = f(i));
        QuatL {
            w: L::from_fn(|i| q[i].w),
            x: L::from_fn(|i| q[i].x),
            y: L::from_fn(|i| q[i].y),
            z: L::from_fn(|i| q[i].z),
        }
    }
    /// Lane `i`.
    #[inline(always)]
    pub fn extract(&self, i: usize) -> Quat {
        Quat {
            w: self.w.extract(i),
            x: self.x.extract(i),
            y: self.y.extract(i),
            z: self.z.extract(i),
        }
    }
    /// [`Quat::to_matrix`] in every lane (the same operations).
    #[inline(always)]
    pub fn to_matrix(self) -> Mat3L<L> {
        let QuatL { w, x, y, z } = self;
        let (one, two) = (L::splat(1.0), L::splat(2.0));
        Mat3L {
            rows: [
                [one - two * (y * y + z * z), two * (x * y - w * z), two * (x * z + w * y)],
                [two * (x * y + w * z), one - two * (x * x + z * z), two * (y * z - w * x)],
                [two * (x * z - w * y), two * (y * z + w * x), one - two * (x * x + y * y)],
            ],
        }
    }
    /// [`Quat::normalized`] in every lane.
    #[inline(always)]
    pub fn normalized(self) -> Self {
        let n = L::splat(1.0)
            / (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        QuatL { w: self.w * n, x: self.x * n, y: self.y * n, z: self.z * n }
    }
}

/// Torque-free rotation of a rigid body for a time `h`: `q` (body to world) and the
/// body-frame angular momentum `l` (principal moments `inertia`) after the symmetric
/// splitting `x(h/2) y(h/2) z(h) y(h/2) x(h/2)` of the kinetic energy into the rotations
/// about each body axis `k` at the rate `l_k / I_k` (Dullweber, Leimkuhler and McLachlan
/// 1997). Each sub-rotation is exact, so the world-frame angular momentum `R l` is conserved
/// to round-off; its angle is taken by the Cayley map, `tan(theta/2) = h l_k / (2 I_k)`,
/// which is `theta = h l_k / I_k` to third order and keeps the quaternion and `l` rotating
/// by exactly the same angle. Second order, time-reversible, symplectic. `rate` is `1/I_k`
/// ([`Rigid::rate`]). Lane by lane: each lane gets the bits of `L = f64`.
#[inline(always)]
pub fn free_rotation<L: Lane>(
    q: QuatL<L>,
    l: Vec3L<L>,
    rate: &Vec3L<L>,
    h: Real,
) -> (QuatL<L>, Vec3L<L>) {
    let mut l = [l.x, l.y, l.z];
    let rate = [rate.x, rate.y, rate.z];
    let mut q = [q.w, q.x, q.y, q.z];
    // Written out, not a loop: with constant axes `l` and `q` stay in registers (a loop kept
    // them on the stack behind computed indices, about a third of the integrator's time).
    sub_rotation(&mut q, &mut l, &rate, 0, 0.5, h);
    sub_rotation(&mut q, &mut l, &rate, 1, 0.5, h);
    sub_rotation(&mut q, &mut l, &rate, 2, 1.0, h);
    sub_rotation(&mut q, &mut l, &rate, 1, 0.5, h);
    sub_rotation(&mut q, &mut l, &rate, 0, 0.5, h);
    let [w, x, y, z] = q;
    (QuatL { w, x, y, z }.normalized(), Vec3L::new(l[0], l[1], l[2]))
}

/// One sub-rotation of [`free_rotation`]: the body about its axis `k` for a time `f h`.
#[inline(always)]
fn sub_rotation<L: Lane>(
    q: &mut [L; 4],
    l: &mut [L; 3],
    rate: &[L; 3],
    k: usize,
    f: Real,
    h: Real,
) {
    let (one, two) = (L::splat(1.0), L::splat(2.0));
    // Body rotation by theta about e_k: q <- q [cos(theta/2), sin(theta/2) e_k], and the
    // body components of the fixed world vector L rotate by -theta.
    let t = L::splat(0.5 * f * h) * l[k] * rate[k];
    let (a, b) = ((k + 1) % 3, (k + 2) % 3);
    let d = one / (one + t * t);
    let (c, s) = ((one - t * t) * d, two * t * d);
    let (la, lb) = (l[a], l[b]);
    l[a] = c * la + s * lb;
    l[b] = c * lb - s * la;
    // q <- q (1 + t e_k) = q + t (q e_k): the Cayley quaternion unnormalised, whose norm
    // sqrt(1 + t^2) only scales q; one normalisation after the five restores |q| = 1.
    let [w, x, y, z] = *q;
    let qe = match k {
        0 => [-x, w, z, -y],
        1 => [-y, -z, w, x],
        _ => [-z, y, -x, w],
    };
    *q = core::array::from_fn(|m| q[m] + t * qe[m]);
}

/// What the first rotational half of a step gives per lane ([`RigidL::kick_rotate`]): the
/// new orientation, the body-frame angular momentum and the predicted angular velocity.
pub type Rotated<L> = (QuatL<L>, Vec3L<L>, Vec3L<L>);

/// The rotational constants of [`Rigid`] for a lane of particles.
#[derive(Clone, Copy, Debug)]
pub struct RigidL<L> {
    /// Principal moments `I_k`.
    pub inertia: Vec3L<L>,
    /// `1 / I_k`.
    pub rate: Vec3L<L>,
}

impl<L: Lane> RigidL<L> {
    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> Rigid) -> Self {
        RigidL { inertia: Vec3L::from_fn(|i| f(i).inertia), rate: Vec3L::from_fn(|i| f(i).rate) }
    }

    /// World-frame angular velocity `R I_body^-1 (l + h R^T tau)` after a half kick of the
    /// body-frame angular momentum `l` by the world-frame torque `tau`, at rotation matrix `rot`.
    #[inline(always)]
    pub fn kicked_angular_velocity(
        &self,
        rot: &Mat3L<L>,
        l: &Vec3L<L>,
        torque: &Vec3L<L>,
        h: Real,
    ) -> Vec3L<L> {
        self.angular_velocity(rot, l, &rot.tr_mul_vec(torque).scale(L::splat(h)))
    }

    /// `R I_body^-1 (l + tq)`: the angular velocity after a half kick `tq = h R^T tau`.
    #[inline(always)]
    fn angular_velocity(&self, rot: &Mat3L<L>, l: &Vec3L<L>, tq: &Vec3L<L>) -> Vec3L<L> {
        rot.mul_vec(&(*l + *tq).component_mul(&self.rate))
    }

    /// The rotational part of the first half of a velocity-Verlet step: the half kick
    /// `L_body = I R^T omega + h R^T tau`, the free rotation for `dt`, and the angular velocity
    /// predicted with the old torque. Returns the new orientation, the body-frame momentum and
    /// the predicted angular velocity.
    #[inline(always)]
    pub fn kick_rotate(
        &self,
        q: QuatL<L>,
        omega: &Vec3L<L>,
        torque: &Vec3L<L>,
        h: Real,
        dt: Real,
    ) -> Rotated<L> {
        let rot = q.to_matrix();
        let tq = rot.tr_mul_vec(torque).scale(L::splat(h));
        self.rotate_from(q, &rot, omega, &tq, torque, h, dt)
    }

    /// A step's second rotational half kick ([`RigidL::kicked_angular_velocity`] of the
    /// body-frame momentum `spin`) and the next step's [`RigidL::kick_rotate`], which share the
    /// orientation `q` and the torque: one rotation matrix and one body-frame torque for both,
    /// the bits of the two calls. Returns the angular velocity after the kick, then what
    /// `kick_rotate` returns.
    #[inline(always)]
    pub fn spin_kick_rotate(
        &self,
        q: QuatL<L>,
        spin: &Vec3L<L>,
        torque: &Vec3L<L>,
        h: Real,
        dt: Real,
    ) -> (Vec3L<L>, Rotated<L>) {
        let rot = q.to_matrix();
        let tq = rot.tr_mul_vec(torque).scale(L::splat(h));
        let omega = self.angular_velocity(&rot, spin, &tq);
        (omega, self.rotate_from(q, &rot, &omega, &tq, torque, h, dt))
    }

    /// [`RigidL::kick_rotate`] from `rot = R(q)` and `tq = h R^T tau`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rotate_from(
        &self,
        q: QuatL<L>,
        rot: &Mat3L<L>,
        omega: &Vec3L<L>,
        tq: &Vec3L<L>,
        torque: &Vec3L<L>,
        h: Real,
        dt: Real,
    ) -> Rotated<L> {
        let l = self.inertia.component_mul(&rot.tr_mul_vec(omega)) + *tq;
        let (q, l) = free_rotation(q, l, &self.rate, dt);
        let pomega = self.kicked_angular_velocity(&q.to_matrix(), &l, torque, h);
        (q, l, pomega)
    }
}

/// Overdamped velocities of a particle at height `y` under elastic force and torque.
#[inline]
pub fn overdamped_velocities(
    sp: &Species,
    q: Quat,
    y: Real,
    shear_rate: Real,
    k_d: Real,
    force: &Vec3,
    torque: &Vec3,
) -> (Vec3, Vec3) {
    let rot = q.to_matrix();
    let s = rot * Mat3::from_diagonal(&sp.second_moment_body()) * rot.transpose();
    let k_inv =
        rot * Mat3::from_diagonal(&(sp.inertia / sp.mass).map(|x| 1.0 / x)) * rot.transpose();
    let v = Vec3::new(shear_rate * y, 0.0, 0.0) + force / k_d;
    let omega = k_inv * (Vec3::new(0.0, s[(1, 2)], -s[(1, 1)]) * shear_rate + torque / k_d);
    (v, omega)
}

/// `q + h dq/dt(omega)`, renormalised.
#[inline]
pub fn advance_quat(q: Quat, omega: &Vec3, h: Real) -> Quat {
    q.add_scaled(q.derivative(omega), h).normalized()
}

/// Trapezoidal quaternion update `q + (h/2)(dq/dt(q, omega) + dq/dt(q*, omega*))`, renormalised.
#[inline]
pub fn trapezoid_quat(q: Quat, omega: &Vec3, q_pred: Quat, omega_pred: &Vec3, h: Real) -> Quat {
    let d0 = q.derivative(omega);
    let d1 = q_pred.derivative(omega_pred);
    q.add_scaled(d0, 0.5 * h).add_scaled(d1, 0.5 * h).normalized()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::force::Model;
    use crate::rng::{Xoshiro256pp, uniform_in, unit_quaternion, unit_vector};
    use crate::setup::Mixture;
    use alloc::vec::Vec;

    /// One particle's [`free_rotation`].
    fn free_rotation_one(q: Quat, l: Vec3, rate: &Vec3, h: Real) -> (Quat, Vec3) {
        let q = QuatL::<Real> { w: q.w, x: q.x, y: q.y, z: q.z };
        let (q, l) = free_rotation(q, Vec3L::from_vec3(&l), &Vec3L::from_vec3(rate), h);
        (q.extract(0), l.to_vec3())
    }

    /// The lane forms of the rotational half kicks give, in every lane of `f64` and (feature
    /// `simd`) `f64x4`, the bits of the `nalgebra` expressions they replace:
    /// `L = I R^T omega + h R^T tau`, and `omega = R ((L + h R^T tau) / I)` at the new
    /// orientation, on random orientations, momenta, torques and triaxial bodies.
    #[test]
    fn lane_half_kicks_are_bit_identical_to_the_matrix_expressions() {
        let mut rng = Xoshiro256pp::new(11);
        let (h, dt) = (0.025, 0.05);
        let reference = |c: &Rigid, q: Quat, omega: &Vec3, torque: &Vec3| {
            let rot = q.to_matrix();
            let l = c.inertia.component_mul(&rot.tr_mul(omega)) + rot.tr_mul(torque) * h;
            let (q, l) = free_rotation_one(q, l, &c.rate, dt);
            let rot = q.to_matrix();
            (q, l, rot * (l + rot.tr_mul(torque) * h).component_mul(&c.rate))
        };
        fn check<L: Lane>(
            cases: &[(Rigid, Quat, Vec3, Vec3)],
            expected: &[(Quat, Vec3, Vec3)],
            h: Real,
            dt: Real,
        ) {
            for (group, want) in cases.chunks_exact(L::LANES).zip(expected.chunks_exact(L::LANES)) {
                let c = RigidL::<L>::from_fn(|m| group[m].0);
                let omega = Vec3L::from_fn(|m| group[m].2);
                let torque = Vec3L::from_fn(|m| group[m].3);
                let (q, l, w) =
                    c.kick_rotate(QuatL::from_fn(|m| group[m].1), &omega, &torque, h, dt);
                for (m, want) in want.iter().enumerate() {
                    let bits = |v: &Vec3| v.map(Real::to_bits);
                    let qb = |q: Quat| [q.w, q.x, q.y, q.z].map(Real::to_bits);
                    assert_eq!(qb(q.extract(m)), qb(want.0), "{} orientation", L::NAME);
                    assert_eq!(bits(&l.extract(m)), bits(&want.1), "{} momentum", L::NAME);
                    assert_eq!(bits(&w.extract(m)), bits(&want.2), "{} velocity", L::NAME);
                }
            }
        }
        let cases: Vec<_> = (0..256)
            .map(|_| {
                let inertia = Vec3::from_fn(|_, _| uniform_in(&mut rng, 0.05, 2.0));
                let c = Rigid { h_over_m: 0.0, inertia, rate: inertia.map(|x| 1.0 / x) };
                let q = unit_quaternion(&mut rng);
                let omega = unit_vector(&mut rng) * uniform_in(&mut rng, 0.0, 0.3);
                (c, q, omega, unit_vector(&mut rng) * uniform_in(&mut rng, 0.0, 0.1))
            })
            .collect();
        let expected: Vec<_> = cases.iter().map(|(c, q, w, t)| reference(c, *q, w, t)).collect();
        check::<Real>(&cases, &expected, h, dt);
        #[cfg(feature = "simd")]
        check::<wide::f64x4>(&cases, &expected, h, dt);
    }

    /// `free_rotation` of a triaxial body: world-frame angular momentum conserved to
    /// round-off, |q| = 1, kinetic energy `sum l_k^2 / 2 I_k` conserved to `O(h^2)`, and the
    /// orientation second order: the error against a 64x finer run falls by a factor in
    /// `[3.5, 4.5]` when `h` halves.
    #[test]
    fn free_rotation_conserves_momentum_and_is_second_order() {
        let inertia = Vec3::new(0.3, 0.5, 0.9);
        let q0 = Quat::from_axis_angle(&Vec3::new(0.3, -0.8, 0.5).normalize(), 0.7);
        let l0 = Vec3::new(0.4, -0.7, 0.6);
        let lw0 = q0.to_matrix() * l0;
        let energy = |l: &Vec3| (0..3).map(|k| 0.5 * l[k] * l[k] / inertia[k]).sum::<Real>();
        let e0 = energy(&l0);
        let run = |h: Real, steps: usize| {
            let (mut q, mut l) = (q0, l0);
            let (mut dl, mut de): (Real, Real) = (0.0, 0.0);
            for _ in 0..steps {
                (q, l) = free_rotation_one(q, l, &inertia.map(|x| 1.0 / x), h);
                dl = dl.max((q.to_matrix() * l - lw0).norm());
                de = de.max((energy(&l) / e0 - 1.0).abs());
                assert!((q.norm_squared() - 1.0).abs() < 1e-14);
            }
            (q, dl, de)
        };
        let t = 4.0;
        let (q_ref, _, _) = run(0.01 / 64.0, 400 * 64);
        let err = |q: Quat| (q.to_matrix() - q_ref.to_matrix()).norm();
        let (q1, dl1, de1) = run(0.01, (t / 0.01) as usize);
        let (q2, _, de2) = run(0.005, (t / 0.005) as usize);
        assert!(dl1 < 1e-14, "world angular momentum drift {dl1:e}");
        assert!(de1 < 1e-3 && de2 < de1, "energy error {de1:e}, {de2:e}");
        let ratio = err(q1) / err(q2);
        assert!((3.5..=4.5).contains(&ratio), "orientation error ratio {ratio}");
    }

    /// The default time step passes the bound (the dynamics tests show it is stable), and the
    /// bound scales as it must with the stiffness.
    #[test]
    fn default_dt_is_within_the_stability_bound() {
        for alpha in [0.5, 0.8, 1.0, 1.3, 2.0] {
            let (table, _, _) = Mixture::new(1024, 0.65, alpha).build(0.0).unwrap();
            let m = Model::default();
            let dt = max_stable_dt(&table, &m, Dynamics::Inertial);
            assert!(DEFAULT_DT <= dt, "alpha {alpha}: default dt {DEFAULT_DT} above bound {dt}");
            let stiff = Model { k_e: 100.0, ..m };
            assert!(max_stable_dt(&table, &stiff, Dynamics::Inertial) < 0.2 * dt);
            let rd = Model { dissipation: Dissipation::Reservoir, ..m };
            let od = max_stable_dt(&table, &rd, Dynamics::Overdamped);
            // Overdamped RD is stiffer for strongly aspherical shapes (dt 0.05 is stable from
            // alpha 0.8 to 1.3 in the dynamics tests).
            if (0.8..=1.3).contains(&alpha) {
                assert!(DEFAULT_DT <= od, "alpha {alpha}: overdamped bound {od}");
            }
        }
    }
}
