//! Time integration: Heun's method (Euler predictor, trapezoidal corrector), second order in
//! `dt`, suited to the velocity-dependent forces of CD and RD.
//!
//! * **Inertial** (CD or RD): `m dv/dt = f`, `dr/dt = v`; rigid-body rotation with the
//!   world-frame angular velocity, `I_w domega/dt = tau - omega x (I_w omega)`,
//!   `I_w = R I_body R^T`, and `dq/dt = (1/2) [0, omega] q`. The predictor uses the masses
//!   (ERRATA item 5). Quaternions are renormalised after every update.
//! * **Overdamped RD** (`m -> 0`): the velocities follow from force balance with the reservoir,
//!   `v = gamma_dot y e_x + f_el / k_d`, `omega = K^-1 (gamma_dot (0, S_yz, -S_yy) + tau_el / k_d)`
//!   (see [`crate::force::reservoir_drag`]), and Heun's method integrates `r` and `q`.
//!
//! Positions are wrapped through the Lees-Edwards boundary only for force evaluations; the
//! trapezoidal average always uses unwrapped predictor velocities, so a crossing particle keeps
//! second-order accuracy.

use crate::force::Dissipation;
use crate::math::{Mat3, Real, Vec3};
use crate::orientation::Quat;
use crate::species::Species;

/// Equations of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dynamics {
    /// Newton's equations with masses and inertia tensors.
    Inertial,
    /// The massless limit of RD (first order in time).
    Overdamped,
}

impl Dynamics {
    /// Every variant.
    pub fn all() -> [Dynamics; 2] {
        [Dynamics::Inertial, Dynamics::Overdamped]
    }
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

/// Linear and angular acceleration of an inertial particle.
#[inline]
pub fn accelerations(
    sp: &Species,
    q: Quat,
    omega: &Vec3,
    force: &Vec3,
    torque: &Vec3,
) -> (Vec3, Vec3) {
    let rot = q.to_matrix();
    let iw = rot * Mat3::from_diagonal(&sp.inertia) * rot.transpose();
    let iw_inv = rot * Mat3::from_diagonal(&sp.inertia.map(|x| 1.0 / x)) * rot.transpose();
    let alpha = iw_inv * (torque - omega.cross(&(iw * omega)));
    (force / sp.mass, alpha)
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
