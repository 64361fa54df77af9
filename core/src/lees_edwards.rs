//! Lees-Edwards periodic boundaries for simple shear in 3D: flow along x, gradient along y,
//! vorticity along z, affine velocity field `u(r) = gamma_dot y e_x` with `y` in `[0, L_y)`.
//!
//! The periodic image above the box (`y + L_y`) is displaced by `+offset` along x and moves
//! with `+gamma_dot L_y e_x`, where `offset = strain L_y (mod L_x)`. The total strain is kept
//! unbounded (a run may reach strain 1000); the offset is reduced modulo `L_x` from it, so it
//! stays accurate to round-off of the strain itself.

use crate::contact::lane::{Lane, Vec3L};
use crate::math::{Real, Vec3, floor, round_nearest};

/// Why a box is unusable.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum BoxError {
    /// A box length is not finite and positive.
    #[error("box length L_{axis} must be finite and > 0, got {value}")]
    BadLength {
        /// `x`, `y` or `z`.
        axis: char,
        /// The length given.
        value: Real,
    },
    /// The box is too small: two particles could touch through two images at once.
    #[error(
        "box length L_{axis} = {length:.4} is too small for particles of bounding radius {bound:.4}: it must exceed {needed:.4} (use more particles or a lower packing fraction)"
    )]
    TooSmall {
        /// The offending axis.
        axis: char,
        /// Its length.
        length: Real,
        /// Largest bounding radius.
        bound: Real,
        /// Smallest admissible length.
        needed: Real,
    },
    /// The shear rate is not finite.
    #[error("shear rate must be finite, got {0}")]
    BadShearRate(Real),
}

/// A sheared periodic box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeesEdwards {
    /// Box lengths `(L_x, L_y, L_z)` (fixed at construction).
    lengths: Vec3,
    /// `1 / L` per axis: the minimum image multiplies instead of dividing (three divisions per
    /// listed pair; about 2 % of a step).
    inv_lengths: Vec3,
    /// Shear rate `gamma_dot` (may be 0), in inverse time units.
    pub shear_rate: Real,
    strain: Real,
    offset: Real,
}

impl LeesEdwards {
    /// A box with the given lengths and shear rate at strain 0.
    pub fn new(lengths: Vec3, shear_rate: Real) -> Result<Self, BoxError> {
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            let v = lengths[k];
            if !(v.is_finite() && v > 0.0) {
                return Err(BoxError::BadLength { axis, value: v });
            }
        }
        if !shear_rate.is_finite() {
            return Err(BoxError::BadShearRate(shear_rate));
        }
        let inv_lengths = Vec3::new(1.0 / lengths.x, 1.0 / lengths.y, 1.0 / lengths.z);
        Ok(LeesEdwards { lengths, inv_lengths, shear_rate, strain: 0.0, offset: 0.0 })
    }

    /// Box lengths `(L_x, L_y, L_z)`.
    #[inline]
    pub fn lengths(&self) -> Vec3 {
        self.lengths
    }

    /// Checks that pairs within `cutoff` of each other have a unique minimum image:
    /// every length must exceed `2 cutoff`.
    pub fn check_cutoff(&self, cutoff: Real, bound: Real) -> Result<(), BoxError> {
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            if self.lengths[k] <= 2.0 * cutoff {
                return Err(BoxError::TooSmall {
                    axis,
                    length: self.lengths[k],
                    bound,
                    needed: 2.0 * cutoff,
                });
            }
        }
        Ok(())
    }

    /// Volume `L_x L_y L_z`.
    pub fn volume(&self) -> Real {
        self.lengths.x * self.lengths.y * self.lengths.z
    }

    /// Total strain since the start (unbounded).
    pub fn strain(&self) -> Real {
        self.strain
    }

    /// Sets the total strain and recomputes the image offset from it.
    pub fn set_strain(&mut self, strain: Real) {
        self.strain = strain;
        let period = self.lengths.x / self.lengths.y;
        let reduced = strain - period * floor(strain / period);
        self.offset = (reduced * self.lengths.y).clamp(0.0, self.lengths.x);
    }

    /// x-displacement of the image above the box, in `[0, L_x]`.
    pub fn offset(&self) -> Real {
        self.offset
    }

    /// Affine flow velocity at height `y`: `gamma_dot y e_x`.
    pub fn flow_velocity(&self, y: Real) -> Vec3 {
        Vec3::new(self.shear_rate * y, 0.0, 0.0)
    }

    /// Minimum image of a separation `d = r_j - r_i`; returns the image vector and the
    /// number `k` of box heights added along y (`-1, 0, 1`, or more for a far pair): the image
    /// of `j` moves with velocity `v_j + k gamma_dot L_y e_x`.
    #[inline]
    pub fn minimum_image(&self, d: &Vec3) -> (Vec3, i32) {
        let (l, inv) = (&self.lengths, &self.inv_lengths);
        let mut d = *d;
        // `d / L` rounded to the nearest integer: multiplying by `1/L` can differ from the
        // quotient only within an ulp of a half-integer, where both images are half a box
        // away, far beyond any cutoff (`check_cutoff`).
        let k = -round_nearest(d.y * inv.y);
        d.y += k * l.y;
        d.x += k * self.offset;
        d.x -= l.x * round_nearest(d.x * inv.x);
        d.z -= l.z * round_nearest(d.z * inv.z);
        (d, k as i32)
    }

    /// [`LeesEdwards::minimum_image`] per lane, with the same operations (so lane `i` has the
    /// bits of the scalar result for `d` of lane `i`); `k` as a lane number.
    #[inline(always)]
    pub fn minimum_image_lanes<L: Lane>(&self, d: &Vec3L<L>) -> (Vec3L<L>, L) {
        let (l, inv) = (&self.lengths, &self.inv_lengths);
        let round = |x: L| {
            let magic = L::splat(6_755_399_441_055_744.0);
            L::select(x.abs().lt(L::splat(2_251_799_813_685_248.0)), (x + magic) - magic, x)
        };
        let mut d = *d;
        let k = -round(d.y * L::splat(inv.y));
        d.y = d.y + k * L::splat(l.y);
        d.x = d.x + k * L::splat(self.offset);
        d.x = d.x - L::splat(l.x) * round(d.x * L::splat(inv.x));
        d.z = d.z - L::splat(l.z) * round(d.z * L::splat(inv.z));
        (d, k)
    }

    /// Velocity of the image of `j` in the minimum-image convention: `v_j + k gamma_dot L_y e_x`.
    #[inline]
    pub fn image_velocity(&self, v: &Vec3, k: i32) -> Vec3 {
        Vec3::new(v.x + k as Real * self.shear_rate * self.lengths.y, v.y, v.z)
    }

    /// Wraps a position into the box, applying the Lees-Edwards shift and velocity jump of a
    /// particle that crosses the y boundary. Returns `k`, the number of box heights removed
    /// from `y` (the velocity before wrapping is `v + k gamma_dot L_y e_x`).
    #[inline]
    pub fn wrap(&self, r: &mut Vec3, v: &mut Vec3) -> i32 {
        let l = &self.lengths;
        // Almost every particle stays inside in a step: no divisions for those.
        if (0.0..l.x).contains(&r.x) && (0.0..l.y).contains(&r.y) && (0.0..l.z).contains(&r.z) {
            return 0;
        }
        let mut k = floor(r.y / l.y);
        if k != 0.0 {
            r.y -= k * l.y;
            // Round-off can leave y == L_y.
            if r.y >= l.y {
                r.y -= l.y;
                k += 1.0;
            }
            r.x -= k * self.offset;
            v.x -= k * self.shear_rate * l.y;
        }
        r.x -= l.x * floor(r.x / l.x);
        r.z -= l.z * floor(r.z / l.z);
        if r.x >= l.x {
            r.x -= l.x;
        }
        if r.z >= l.z {
            r.z -= l.z;
        }
        k as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_follows_the_strain_modulo_the_box() {
        let mut b = LeesEdwards::new(Vec3::new(4.0, 5.0, 6.0), 1e-4).unwrap();
        b.set_strain(0.3);
        assert!((b.offset() - 1.5).abs() < 1e-15);
        b.set_strain(1000.3);
        // 1000.3 * 5 = 5001.5 = 1250 * 4 + 1.5
        assert!((b.offset() - 1.5).abs() < 1e-10, "offset {}", b.offset());
    }

    #[test]
    fn minimum_image_across_the_sheared_boundary() {
        let mut b = LeesEdwards::new(Vec3::new(10.0, 10.0, 10.0), 0.1).unwrap();
        b.set_strain(0.25);
        // j just above the top boundary seen from i just below... j at y = 0.5, i at y = 9.5.
        let (d, k) = b.minimum_image(&Vec3::new(0.0, 0.5 - 9.5, 0.0));
        assert_eq!(k, 1);
        assert!((d - Vec3::new(2.5, 1.0, 0.0)).norm() < 1e-14, "{d:?}");
        let v = b.image_velocity(&Vec3::zeros(), k);
        assert!((v.x - 1.0).abs() < 1e-15);
    }

    /// Contract of [`LeesEdwards::minimum_image_lanes`]: each lane has the bits of the scalar
    /// [`LeesEdwards::minimum_image`] (separations within and across the sheared boundary, a
    /// far pair, NaN).
    #[test]
    fn minimum_image_lanes_are_the_scalar_bits() {
        let mut b = LeesEdwards::new(Vec3::new(7.3, 9.1, 8.7), 1e-3).unwrap();
        b.set_strain(12.345);
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as Real / (1u64 << 53) as Real - 0.5) * 30.0
        };
        let mut ds: alloc::vec::Vec<Vec3> =
            (0..200).map(|_| Vec3::new(next(), next(), next())).collect();
        ds.push(Vec3::new(Real::NAN, 1.0, 2.0));
        ds.push(Vec3::new(3.65, 4.55, -4.35));
        for d in ds {
            let (want, k) = b.minimum_image(&d);
            let (got, kl) = b.minimum_image_lanes::<Real>(&Vec3L::from_vec3(&d));
            let same = |x: Real, y: Real| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
            assert!(same(got.x, want.x) && same(got.y, want.y) && same(got.z, want.z), "{d:?}");
            assert!(kl.is_nan() || kl as i32 == k, "{d:?}: k {kl} vs {k}");
        }
    }

    #[test]
    fn wrapping_shifts_position_and_velocity() {
        let mut b = LeesEdwards::new(Vec3::new(10.0, 10.0, 10.0), 0.1).unwrap();
        b.set_strain(0.25);
        let mut r = Vec3::new(1.0, 10.2, -0.5);
        let mut v = Vec3::new(1.0, 0.1, 0.0);
        assert_eq!(b.wrap(&mut r, &mut v), 1);
        assert!((r - Vec3::new(8.5, 0.2, 9.5)).norm() < 1e-14, "{r:?}");
        assert!((v.x - 0.0).abs() < 1e-15);
    }

    #[test]
    fn too_small_boxes_are_rejected() {
        let b = LeesEdwards::new(Vec3::new(3.0, 3.0, 3.0), 0.0).unwrap();
        assert!(matches!(b.check_cutoff(1.6, 0.7), Err(BoxError::TooSmall { axis: 'x', .. })));
        assert!(b.check_cutoff(1.4, 0.7).is_ok());
        assert!(matches!(
            LeesEdwards::new(Vec3::new(3.0, 0.0, 3.0), 0.0),
            Err(BoxError::BadLength { axis: 'y', .. })
        ));
    }
}
