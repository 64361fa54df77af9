//! Structure-of-arrays particle state.
//!
//! Positions are wrapped into the Lees-Edwards box `[0, L)`. Velocities are lab-frame
//! velocities (not relative to the affine flow); angular velocities are in the world frame.

use crate::math::{Real, Vec3};
use crate::orientation::Quat;
use alloc::vec::Vec;

/// The dynamical state of `N` particles.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Centres, wrapped into the box.
    pub pos: Vec<Vec3>,
    /// Centre velocities (lab frame).
    pub vel: Vec<Vec3>,
    /// Orientations (unit quaternions, body to world).
    pub quat: Vec<Quat>,
    /// Angular velocities (world frame).
    pub omega: Vec<Vec3>,
    /// Index into the species table.
    pub species: Vec<u16>,
}

/// Positions, orientations, velocities and angular velocities, `((pos, quat), (vel, omega))`:
/// one [`crate::executor::Split`] for the integrators' chunked loops.
pub(crate) type StateParts<'a> =
    ((&'a mut [Vec3], &'a mut [Quat]), (&'a mut [Vec3], &'a mut [Vec3]));

impl State {
    /// The per-particle arrays that the integrators change, as [`StateParts`], and the
    /// species, which they read.
    pub(crate) fn parts_mut(&mut self) -> (StateParts<'_>, &[u16]) {
        (((&mut self.pos, &mut self.quat), (&mut self.vel, &mut self.omega)), &self.species)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// An FNV-1a hash of every bit of the state, for determinism tests and checkpoints.
    pub fn hash(&self) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut eat = |x: Real| {
            for b in x.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        for i in 0..self.len() {
            for v in [self.pos[i], self.vel[i], self.omega[i]] {
                v.iter().for_each(|&x| eat(x));
            }
            self.quat[i].to_array().into_iter().for_each(&mut eat);
            eat(self.species[i] as Real);
        }
        h
    }
}
