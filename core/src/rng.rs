//! A small, portable, seeded random number generator (xoshiro256++, seeded through
//! SplitMix64) and the samplers the engine needs. Same seed, same numbers, on every platform:
//! only integer arithmetic and exactly rounded float operations are used.

use crate::math::{Real, Vec3, sin_cos, sqrt};
use crate::orientation::Quat;
use core::convert::Infallible;
use rand_core::{Rng, SeedableRng, TryRng};

/// xoshiro256++ (Blackman and Vigna), 256 bits of state, period `2^256 - 1`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Xoshiro256pp {
    s: [u64; 4],
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Xoshiro256pp {
    /// A generator from a 64-bit seed (any value, 0 included).
    pub fn new(seed: u64) -> Self {
        let mut st = seed;
        Xoshiro256pp { s: [0; 4].map(|_| splitmix64(&mut st)) }
    }

    /// The raw state, for checkpoints.
    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    /// A generator resumed from [`Xoshiro256pp::state`]. An all-zero state is replaced by
    /// the state of seed 0.
    pub fn from_state(s: [u64; 4]) -> Self {
        if s == [0; 4] { Self::new(0) } else { Xoshiro256pp { s } }
    }

    #[inline]
    fn step(&mut self) -> u64 {
        let s = &mut self.s;
        let out = (s[0].wrapping_add(s[3])).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }
}

impl TryRng for Xoshiro256pp {
    type Error = Infallible;
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok((self.step() >> 32) as u32)
    }
    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        Ok(self.step())
    }
    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        rand_core::utils::fill_bytes_via_next_word(dst, || Ok::<u64, Infallible>(self.step()))
    }
}

impl SeedableRng for Xoshiro256pp {
    type Seed = [u8; 32];
    fn from_seed(seed: [u8; 32]) -> Self {
        let mut s = [0u64; 4];
        for (i, w) in s.iter_mut().enumerate() {
            let mut b = [0u8; 8];
            b.copy_from_slice(&seed[8 * i..8 * i + 8]);
            *w = u64::from_le_bytes(b);
        }
        Self::from_state(s)
    }
}

/// Uniform in `[0, 1)` with 53 random bits.
pub fn uniform<R: Rng + ?Sized>(rng: &mut R) -> Real {
    (rng.next_u64() >> 11) as Real * (1.0 / (1u64 << 53) as Real)
}

/// Uniform in `[lo, hi)`.
pub fn uniform_in<R: Rng + ?Sized>(rng: &mut R, lo: Real, hi: Real) -> Real {
    lo + (hi - lo) * uniform(rng)
}

/// A uniformly distributed unit vector (Marsaglia's method, no transcendental functions
/// but one square root).
pub fn unit_vector<R: Rng + ?Sized>(rng: &mut R) -> Vec3 {
    loop {
        let (x, y) = (uniform_in(rng, -1.0, 1.0), uniform_in(rng, -1.0, 1.0));
        let s = x * x + y * y;
        if s < 1.0 {
            let f = 2.0 * sqrt(1.0 - s);
            return Vec3::new(x * f, y * f, 1.0 - 2.0 * s);
        }
    }
}

/// A rotation uniformly distributed over SO(3) (Shoemake's subgroup algorithm).
pub fn unit_quaternion<R: Rng + ?Sized>(rng: &mut R) -> Quat {
    let u1 = uniform(rng);
    let (s1, c1) = sin_cos(2.0 * crate::math::PI * uniform(rng));
    let (s2, c2) = sin_cos(2.0 * crate::math::PI * uniform(rng));
    let (a, b) = (sqrt(1.0 - u1), sqrt(u1));
    Quat { w: b * c2, x: a * s1, y: a * c1, z: b * s2 }.normalized()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_known_first_value() {
        let mut a = Xoshiro256pp::new(42);
        let mut b = Xoshiro256pp::new(42);
        let xs: [u64; 4] = core::array::from_fn(|_| a.next_u64());
        let ys: [u64; 4] = core::array::from_fn(|_| b.next_u64());
        assert_eq!(xs, ys);
        assert_ne!(Xoshiro256pp::new(43).next_u64(), xs[0]);
        // Pinned so that a change of algorithm (which would change every seeded run) fails.
        assert_eq!(Xoshiro256pp::new(0).next_u64(), 0x53175d61490b23df);
    }

    #[test]
    fn samplers_have_the_right_moments() {
        let mut rng = Xoshiro256pp::new(7);
        let n = 20000;
        let mut mean = 0.0;
        let mut zz = 0.0;
        for _ in 0..n {
            mean += uniform(&mut rng);
            let u = unit_quaternion(&mut rng).axis_x();
            assert!((u.norm() - 1.0).abs() < 1e-14);
            zz += u.z * u.z;
            let v = unit_vector(&mut rng);
            assert!((v.norm() - 1.0).abs() < 1e-14);
        }
        assert!((mean / n as Real - 0.5).abs() < 0.01);
        // <u_z^2> = 1/3 for isotropic axes.
        assert!((zz / n as Real - 1.0 / 3.0).abs() < 0.01);
    }
}
