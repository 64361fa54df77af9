//! Building a system: the bidisperse mixture and a seeded random initial configuration.
//!
//! Default mixture (seed section 1.4.5): `N` particles, 50:50 small and big, size ratio 1.4,
//! small nominal radius `R = 0.5`, the same aspect ratio `alpha` for both, masses at equal
//! density with the small mass 1 (big: `1.4^3`), and a cubic box whose volume gives the packing
//! fraction `phi = sum_i V_i / V`.

use crate::lees_edwards::{BoxError, LeesEdwards};
use crate::limits::{self, OutOfRange};
use crate::math::{Real, Vec3, cbrt, floor};
use crate::rng::{Xoshiro256pp, uniform, unit_quaternion};
use crate::shape::{Ellipsoid, ShapeError};
use crate::species::{Species, SpeciesTable};
use crate::state::State;
use alloc::vec::Vec;

/// Why a mixture could not be built.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum SetupError {
    /// A shape parameter is invalid.
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// The box is invalid or too small.
    #[error(transparent)]
    Box(#[from] BoxError),
    /// A mixture parameter is out of range.
    #[error(transparent)]
    OutOfRange(#[from] OutOfRange),
}

/// Specification of a bidisperse mixture. All lengths in small-particle diameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mixture {
    /// Number of particles, `>= 2`.
    pub n: usize,
    /// Packing fraction `phi = sum V_i / V`, in `(0, 1)`. Default 0.65.
    pub phi: Real,
    /// Aspect ratio `a/b` of both species (`> 1` prolate). Default 1.3; range `[0.1, 10]`.
    pub alpha: Real,
    /// Nominal radius of the small species. Default 0.5.
    pub small_radius: Real,
    /// Size ratio big/small of the nominal radii. Default 1.4.
    pub size_ratio: Real,
    /// Fraction of big particles, in `[0, 1]`. Default 0.5.
    pub big_fraction: Real,
    /// Mass density (mass per volume); default makes the small mass 1.
    pub density: Real,
    /// Box aspect `(L_x, L_y, L_z)` up to scale. Default cubic `(1, 1, 1)`.
    pub box_aspect: Vec3,
    /// Explicit (small, big) shapes, overriding `small_radius`, `size_ratio` and `alpha`.
    pub shapes: Option<(Ellipsoid, Ellipsoid)>,
}

impl Mixture {
    /// The default mixture with `n` particles, packing fraction `phi` and aspect ratio `alpha`.
    pub fn new(n: usize, phi: Real, alpha: Real) -> Self {
        let small_radius = 0.5;
        Mixture {
            n,
            phi,
            alpha,
            small_radius,
            size_ratio: 1.4,
            big_fraction: 0.5,
            density: 1.0
                / (4.0 / 3.0 * crate::math::PI * small_radius * small_radius * small_radius),
            box_aspect: Vec3::new(1.0, 1.0, 1.0),
            shapes: None,
        }
    }

    /// Number of big particles: `round(n * big_fraction)`, placed at odd indices first.
    pub fn n_big(&self) -> usize {
        crate::math::round(self.n as Real * self.big_fraction) as usize
    }

    /// Species table (0 small, 1 big) and the box for shear rate `shear_rate`.
    pub fn build(
        &self,
        shear_rate: Real,
    ) -> Result<(SpeciesTable, LeesEdwards, Vec<u16>), SetupError> {
        limits::PARTICLES.check("n", self.n as Real)?;
        limits::PHI.check("phi", self.phi)?;
        limits::ALPHA.check("alpha", self.alpha)?;
        limits::SIZE_RATIO.check("size_ratio", self.size_ratio)?;
        limits::BIG_FRACTION.check("big_fraction", self.big_fraction)?;
        limits::DENSITY.check("density", self.density)?;
        let (small, big) = match self.shapes {
            Some(pair) => pair,
            None => (
                Ellipsoid::spheroid(self.small_radius, self.alpha)?,
                Ellipsoid::spheroid(self.small_radius * self.size_ratio, self.alpha)?,
            ),
        };
        let table = SpeciesTable {
            species: alloc::vec![
                Species::new(small, small.mass(self.density)),
                Species::new(big, big.mass(self.density)),
            ],
        };
        let n_big = self.n_big();
        // Interleave so that any prefix is close to the mixture's composition.
        let mut species = Vec::with_capacity(self.n);
        let mut placed_big = 0;
        for i in 0..self.n {
            let want = ((i + 1) as Real * n_big as Real / self.n as Real) as usize;
            if placed_big < want {
                species.push(1);
                placed_big += 1;
            } else {
                species.push(0);
            }
        }
        let vol: Real = species.iter().map(|&s| table.species[s as usize].shape.volume()).sum();
        let a = self.box_aspect;
        limits::Range::Positive.check("box_aspect", a.min())?;
        let scale = cbrt(vol / self.phi / (a.x * a.y * a.z));
        let boxx = LeesEdwards::new(a * scale, shear_rate)?;
        let bound = table.max_bounding_radius();
        boxx.check_cutoff(2.0 * bound, bound)?;
        Ok((table, boxx, species))
    }
}

/// Width (length units) of the slabs along z and y by which [`random_state`] orders its
/// particles: about two diameters, so a particle's contact partners lie in its own and the
/// neighbouring slabs.
pub const ORDER_SLAB: Real = 2.0;

/// A seeded random configuration: uniform positions and orientations (overlaps allowed: the
/// particles are soft), velocities on the affine flow `gamma_dot y e_x`, angular velocities
/// `-gamma_dot/2 e_z` (the vorticity of the flow). Same seed, same state, on every platform.
///
/// The particles (each with its species, drawn position and orientation) are numbered in
/// space: by slab of width `ORDER_SLAB` along z, then along y, then by x. Neighbours are then
/// near each other in memory, so the pair loops of large systems stay in cache; shear keeps
/// the order of the slabs (it moves particles along x), so the locality lasts. Which particle
/// gets which index is a labelling and changes no physics.
pub fn random_state(species: Vec<u16>, boxx: &LeesEdwards, seed: u64) -> State {
    let mut rng = Xoshiro256pp::new(seed);
    let n = species.len();
    let l = boxx.lengths();
    let mut drawn = Vec::with_capacity(n);
    for &s in &species {
        let p =
            Vec3::new(uniform(&mut rng) * l.x, uniform(&mut rng) * l.y, uniform(&mut rng) * l.z);
        drawn.push((p, unit_quaternion(&mut rng), s));
    }
    let slab = |x: Real| floor(x / ORDER_SLAB) as i64;
    drawn.sort_by(|(a, _, _), (b, _, _)| {
        (slab(a.z), slab(a.y)).cmp(&(slab(b.z), slab(b.y))).then(a.x.total_cmp(&b.x))
    });
    let pos: Vec<Vec3> = drawn.iter().map(|d| d.0).collect();
    let quat = drawn.iter().map(|d| d.1).collect();
    let species = drawn.iter().map(|d| d.2).collect();
    let vel = pos.iter().map(|p| boxx.flow_velocity(p.y)).collect();
    let omega = (0..n).map(|_| Vec3::new(0.0, 0.0, -0.5 * boxx.shear_rate)).collect();
    State { pos, vel, quat, omega, species }
}

/// The system and a seeded random state for a mixture under shear at `shear_rate`.
pub fn sheared_mixture(
    mix: &Mixture,
    model: crate::force::Model,
    shear_rate: Real,
    seed: u64,
) -> Result<(crate::force::System, State), SetupError> {
    let (species, boxx, kinds) = mix.build(shear_rate)?;
    let state = random_state(kinds, &boxx, seed);
    Ok((crate::force::System { species, boxx, model }, state))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixture_has_the_requested_packing_fraction_and_masses() {
        let m = Mixture::new(64, 0.65, 1.3);
        let (table, boxx, species) = m.build(1e-4).unwrap();
        assert_eq!(species.iter().filter(|&&s| s == 1).count(), 32);
        let vol: Real = species.iter().map(|&s| table.species[s as usize].shape.volume()).sum();
        assert!((vol / boxx.volume() - 0.65).abs() < 1e-14);
        assert!((table.species[0].mass - 1.0).abs() < 1e-14);
        assert!((table.species[1].mass - 1.4f64.powi(3)).abs() < 1e-13);
        assert!((boxx.lengths().x - boxx.lengths().z).abs() < 1e-14);
    }

    #[test]
    fn bad_mixtures_are_typed_errors() {
        assert!(matches!(
            Mixture::new(64, 1.2, 1.3).build(0.0),
            Err(SetupError::OutOfRange(OutOfRange { what: "phi", .. }))
        ));
        assert!(matches!(
            Mixture::new(1, 0.5, 1.3).build(0.0),
            Err(SetupError::OutOfRange(OutOfRange { what: "n", .. }))
        ));
        assert!(matches!(
            Mixture::new(4, 0.6, 3.0).build(0.0),
            Err(SetupError::Box(BoxError::TooSmall { .. }))
        ));
    }

    #[test]
    fn random_state_is_reproducible_and_affine() {
        let (_, boxx, species) = Mixture::new(32, 0.6, 0.8).build(0.01).unwrap();
        let a = random_state(species.clone(), &boxx, 5);
        let b = random_state(species.clone(), &boxx, 5);
        assert_eq!(a, b);
        assert_ne!(a.hash(), random_state(species.clone(), &boxx, 6).hash());
        for i in 0..a.len() {
            assert_eq!(a.vel[i].x, 0.01 * a.pos[i].y);
            assert_eq!(a.omega[i].z, -0.005);
        }
        // Numbered in space (z slabs, then y slabs, then x), the species only relabelled.
        let key = |i: usize| {
            let p = a.pos[i];
            ((p.z / ORDER_SLAB).floor(), (p.y / ORDER_SLAB).floor(), p.x)
        };
        for i in 1..a.len() {
            assert!(key(i - 1) <= key(i), "particles {} and {i} out of order", i - 1);
        }
        let big = |s: &[u16]| s.iter().filter(|&&k| k == 1).count();
        assert_eq!(big(&a.species), big(&species));
        assert_eq!(a.len(), species.len());
    }
}
