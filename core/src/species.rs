//! Species: shape, mass and body-frame inertia of each kind of particle.
//!
//! Default units (used throughout spherojam): the small particle has nominal diameter 1
//! (`R = 0.5`) and mass 1; other species have equal density, so a big particle of size ratio
//! 1.4 has mass `1.4^3`. Elastic constant `k_e = 1` sets the energy unit, so time is in units
//! of `sqrt(m_small d_small^2 / k_e)`.

use crate::math::{Mat3, Real, Vec3};
use crate::shape::Ellipsoid;
use alloc::vec::Vec;

/// One kind of particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Species {
    /// Shape (semi-axes along body x, y, z).
    pub shape: Ellipsoid,
    /// Mass (small particle: 1).
    pub mass: Real,
    /// Principal moments of inertia in the body frame.
    pub inertia: Vec3,
}

impl Species {
    /// A solid ellipsoid of uniform density with the given mass.
    pub fn new(shape: Ellipsoid, mass: Real) -> Self {
        Species { shape, mass, inertia: shape.inertia(mass) }
    }

    /// Second moment of the shape per unit volume in the body frame,
    /// `S = (1/V) int rho rho^T dV = diag(a^2, b^2, c^2) / 5`.
    pub fn second_moment_body(&self) -> Vec3 {
        self.shape.semi_axes_squared() / 5.0
    }

    /// `K = I / m = (1/V) int (|rho|^2 1 - rho rho^T) dV` in the world frame for rotation
    /// `rot` (the inertia per unit mass; also the rotational drag tensor per unit `k_d` of RD).
    pub fn gyration_world(&self, rot: &Mat3) -> Mat3 {
        rot * Mat3::from_diagonal(&(self.inertia / self.mass)) * rot.transpose()
    }
}

/// The species of a system, indexed by the per-particle species index.
#[derive(Clone, Debug, PartialEq)]
pub struct SpeciesTable {
    /// The species.
    pub species: Vec<Species>,
}

impl SpeciesTable {
    /// Whether every species is a spheroid (so the spheroid fast path applies to all pairs).
    pub fn all_spheroids(&self) -> bool {
        self.species.iter().all(|s| s.shape.is_spheroid())
    }

    /// Largest bounding radius over all species.
    pub fn max_bounding_radius(&self) -> Real {
        self.species.iter().map(|s| s.shape.bounding_radius()).fold(0.0, Real::max)
    }
}
