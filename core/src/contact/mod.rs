//! The Perram-Wertheim (PW) contact kernel for two ellipsoids with harmonic overlap energy.
//!
//! For bodies A and B with centres `r_A`, `r_B` and inverse belonging matrices `B_A^-1`,
//! `B_B^-1` (world frame), let `r = r_B - r_A`, `G(l) = (1-l) B_A^-1 + l B_B^-1` and
//! `F(l) = l (1-l) r^T G(l)^-1 r`. `F` is concave on `[0, 1]`; its maximiser is `lambda` and
//! `mu = sqrt(F(lambda))` is the factor by which both bodies must be scaled about their centres
//! to touch (spheres: `mu = |r| / (R_A + R_B)`).
//!
//! * contact point of the scaled bodies `r_C = r_A + (1-lambda) B_A^-1 G^-1 r`;
//! * energy `V = (k_e/2)(1 - mu)^2` for `mu < 1`, else 0 (seed eq. 1.25);
//! * force on A (seed eq. A.8, the exact `-dV/dr_A`):
//!   `f_A = -k_e (1-mu) lambda (1-lambda) G^-1 r / mu`, `f_B = -f_A`;
//! * torques about each centre `tau_A = (r_C - r_A) x f_A`, `tau_B = (r_C - r_B) x f_B`: the
//!   lever goes to the *scaled* contact point, which makes them the exact `-dV/dtheta`.
//!
//! `lambda` is found by a safeguarded, bracketed Newton iteration on `F'` (module `solve`),
//! which terminates in a bounded number of steps for any finite input. Two paths compute
//! `F'`: `spheroid` from the four invariants `r.r, r.u_A, r.u_B, u_A.u_B` (no 3x3 inverse per
//! iteration), and `general` with 3x3 matrices for triaxial ellipsoids. Both are plain
//! functions over plain data, usable from any backend and from `no_std` code.
//!
//! The spheroid path, the iteration and the assembly of the contact are written once, generic
//! over a `Lane`, in [`crate::backend::kernel`]: the scalar functions here are its `f64`
//! instantiation, and the SIMD backends run the same code on `f64x4` (feature `simd`).

mod common;
mod general;
pub(crate) mod kernel;
pub(crate) mod lane;
mod solve;
mod spheroid;

use crate::math::{Real, Vec3};
use crate::orientation::Quat;
use crate::shape::Ellipsoid;
use lane::Vec3L;

pub use common::{ContactOptions, PwSolution};
pub use general::EllipsoidFrame;
pub use spheroid::SpheroidFrame;

/// Geometry, energy, forces and torques of one pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Perram-Wertheim rescaling factor (`< 1`: overlap).
    pub mu: Real,
    /// Maximiser of `F` in `[0, 1]` (A and B swapped: `1 - lambda`).
    pub lambda: Real,
    /// `r_C - r_A`: lever from A's centre to the contact point of the scaled bodies.
    pub lever_a: Vec3,
    /// `r_C - r_B`.
    pub lever_b: Vec3,
    /// Overlap energy `(k_e/2)(1-mu)^2`, in units of `k_e` (0 if `mu >= 1`).
    pub energy: Real,
    /// Elastic force on A (0 if `mu >= 1`).
    pub f_a: Vec3,
    /// Elastic torque on A about its centre.
    pub tau_a: Vec3,
    /// Elastic force on B, `-f_a`.
    pub f_b: Vec3,
    /// Elastic torque on B about its centre.
    pub tau_b: Vec3,
    /// Iterations of the `lambda` solve.
    pub iterations: u32,
}

impl Contact {
    /// Whether the pair overlaps (`mu < 1`).
    pub fn overlapping(&self) -> bool {
        self.mu < 1.0
    }

    /// The contact point `r_C` for A's centre at `r_a`.
    pub fn contact_point(&self, r_a: &Vec3) -> Vec3 {
        r_a + self.lever_a
    }

    /// Builds the contact from a converged solve; `lever_a = (1-lambda) B_A^-1 y`
    /// ([`kernel::assemble`] on `f64`).
    pub fn from_solution(r: &Vec3, sol: &PwSolution, lever_a: Vec3, k_e: Real) -> Contact {
        let r = Vec3L::from_vec3(r);
        let y = Vec3L::from_vec3(&sol.y);
        let c = kernel::assemble(
            &r,
            sol.lambda,
            &y,
            Vec3L::from_vec3(&lever_a),
            k_e,
            sol.iterations as Real,
            false,
        );
        Contact::from_lanes(&c)
    }

    /// The `f64` lane form (not rejected).
    #[inline(always)]
    pub fn lanes(&self) -> kernel::ContactL<Real> {
        kernel::ContactL {
            mu: self.mu,
            lambda: self.lambda,
            lever_a: Vec3L::from_vec3(&self.lever_a),
            lever_b: Vec3L::from_vec3(&self.lever_b),
            energy: self.energy,
            f_a: Vec3L::from_vec3(&self.f_a),
            tau_a: Vec3L::from_vec3(&self.tau_a),
            f_b: Vec3L::from_vec3(&self.f_b),
            tau_b: Vec3L::from_vec3(&self.tau_b),
            iterations: self.iterations as Real,
            rejected: false,
        }
    }

    /// From the `f64` lane form.
    #[inline(always)]
    pub fn from_lanes(c: &kernel::ContactL<Real>) -> Contact {
        Contact {
            mu: c.mu,
            lambda: c.lambda,
            lever_a: c.lever_a.to_vec3(),
            lever_b: c.lever_b.to_vec3(),
            energy: c.energy,
            f_a: c.f_a.to_vec3(),
            tau_a: c.tau_a.to_vec3(),
            f_b: c.f_b.to_vec3(),
            tau_b: c.tau_b.to_vec3(),
            iterations: c.iterations as u32,
        }
    }
}

/// Contact of two spheroids (fast path); `r = r_B - r_A` (for instance a minimum image).
/// `None` only with `reject_separated` for a pair that does not overlap. This is
/// [`kernel::contact_spheroids`] on `f64` (which also says what `lambda` a rejected pair
/// keeps).
pub fn contact_spheroids(
    r: &Vec3,
    a: &SpheroidFrame,
    b: &SpheroidFrame,
    k_e: Real,
    opts: ContactOptions,
) -> Option<Contact> {
    let c = kernel::contact_spheroids(
        &Vec3L::from_vec3(r),
        &a.lanes(),
        &b.lanes(),
        k_e,
        spheroid::lane_guess(&opts),
        opts.reject_separated,
    )
    .ok()?;
    Some(Contact::from_lanes(&c))
}

/// Contact of two general ellipsoids; `r = r_B - r_A`.
/// `None` only with `reject_separated` for a pair that does not overlap.
pub fn contact_ellipsoids(
    r: &Vec3,
    a: &EllipsoidFrame,
    b: &EllipsoidFrame,
    k_e: Real,
    opts: ContactOptions,
) -> Option<Contact> {
    let sol = general::solve(r, a, b, opts)?;
    let lever_a = a.binv * sol.y * (1.0 - sol.lambda);
    Some(Contact::from_solution(r, &sol, lever_a, k_e))
}

/// A body in the world frame: centre, orientation (body to world) and shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Centre.
    pub pos: Vec3,
    /// Orientation, body to world.
    pub quat: Quat,
    /// Semi-axes along the body axes.
    pub shape: Ellipsoid,
}

/// Contact of two bodies. Takes the spheroid fast path when both shapes are spheroids
/// (`b == c`), the general path otherwise.
pub fn contact(a: &Body, b: &Body, k_e: Real, opts: ContactOptions) -> Option<Contact> {
    let r = b.pos - a.pos;
    if a.shape.is_spheroid() && b.shape.is_spheroid() {
        let fa = SpheroidFrame::new(&a.shape, a.quat.axis_x());
        let fb = SpheroidFrame::new(&b.shape, b.quat.axis_x());
        contact_spheroids(&r, &fa, &fb, k_e, opts)
    } else {
        let fa = EllipsoidFrame::new(&a.shape, &a.quat.to_matrix());
        let fb = EllipsoidFrame::new(&b.shape, &b.quat.to_matrix());
        contact_ellipsoids(&r, &fa, &fb, k_e, opts)
    }
}
