//! Ellipsoid shapes: semi-axes `(a, b, c)` along body `(x, y, z)`.
//!
//! A spheroid is `(a, b, b)`: its symmetry axis is the body x-axis. From a nominal radius `R`
//! and aspect ratio `alpha = a / b` the constructor is volume preserving,
//! `a = R alpha^(2/3)`, `b = R alpha^(-1/3)`, so that the volume is `(4 pi / 3) R^3` for every
//! `alpha`. Lengths are in units of the small-particle diameter.

use crate::math::{Mat3, PI, Real, Vec3, cbrt};

/// Why a shape could not be built.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A parameter was NaN or infinite.
    #[error("{what} must be finite, got {value}")]
    NonFinite {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: Real,
    },
    /// A parameter was zero or negative.
    #[error("{what} must be > 0, got {value}")]
    NonPositive {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: Real,
    },
}

fn check_positive(what: &'static str, value: Real) -> Result<Real, ShapeError> {
    if !value.is_finite() {
        Err(ShapeError::NonFinite { what, value })
    } else if value <= 0.0 {
        Err(ShapeError::NonPositive { what, value })
    } else {
        Ok(value)
    }
}

/// A solid ellipsoid with semi-axes `a, b, c` along body `x, y, z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoid {
    /// Semi-axis along body x (the symmetry axis of a spheroid).
    pub a: Real,
    /// Semi-axis along body y.
    pub b: Real,
    /// Semi-axis along body z.
    pub c: Real,
}

impl Ellipsoid {
    /// A general ellipsoid from its semi-axes; each must be finite and `> 0`.
    pub fn from_semi_axes(a: Real, b: Real, c: Real) -> Result<Self, ShapeError> {
        Ok(Ellipsoid {
            a: check_positive("a", a)?,
            b: check_positive("b", b)?,
            c: check_positive("c", c)?,
        })
    }

    /// A spheroid of nominal radius `radius` (the radius of the sphere of equal volume) and
    /// aspect ratio `alpha = a / b`: `a = R alpha^(2/3)`, `b = c = R alpha^(-1/3)`.
    pub fn spheroid(radius: Real, alpha: Real) -> Result<Self, ShapeError> {
        let r = check_positive("R", radius)?;
        let alpha = check_positive("alpha", alpha)?;
        let k = cbrt(alpha);
        let b = r / k;
        Ok(Ellipsoid { a: r * k * k, b, c: b })
    }

    /// A sphere of radius `radius`.
    pub fn sphere(radius: Real) -> Result<Self, ShapeError> {
        Self::spheroid(radius, 1.0)
    }

    /// Whether `b == c` exactly, so the spheroid fast path of the contact kernel applies.
    pub fn is_spheroid(&self) -> bool {
        self.b == self.c
    }

    /// Aspect ratio `a / b` (meaningful for spheroids).
    pub fn aspect_ratio(&self) -> Real {
        self.a / self.b
    }

    /// Volume `(4 pi / 3) a b c`.
    pub fn volume(&self) -> Real {
        4.0 / 3.0 * PI * self.a * self.b * self.c
    }

    /// Nominal radius: the radius of the sphere of equal volume, `(a b c)^(1/3)`.
    pub fn nominal_radius(&self) -> Real {
        cbrt(self.a * self.b * self.c)
    }

    /// Largest semi-axis: no point of the body is farther from its centre.
    pub fn bounding_radius(&self) -> Real {
        self.a.max(self.b).max(self.c)
    }

    /// Smallest semi-axis: the ball of this radius about the centre lies inside the body.
    pub fn inner_radius(&self) -> Real {
        self.a.min(self.b).min(self.c)
    }

    /// Mass at uniform `density` (mass per volume).
    pub fn mass(&self, density: Real) -> Real {
        density * self.volume()
    }

    /// Principal moments of inertia of the solid ellipsoid of mass `mass` in the body frame:
    /// `I_x = m (b^2 + c^2) / 5`, and cyclic.
    pub fn inertia(&self, mass: Real) -> Vec3 {
        let (a2, b2, c2) = (self.a * self.a, self.b * self.b, self.c * self.c);
        Vec3::new(b2 + c2, a2 + c2, a2 + b2) * (mass / 5.0)
    }

    /// Squared semi-axes `(a^2, b^2, c^2)`.
    pub fn semi_axes_squared(&self) -> Vec3 {
        Vec3::new(self.a * self.a, self.b * self.b, self.c * self.c)
    }

    /// Inverse belonging matrix in the world frame, `B^-1 = R diag(a^2, b^2, c^2) R^T`, for the
    /// body-to-world rotation `rot`.
    pub fn belonging_inverse(&self, rot: &Mat3) -> Mat3 {
        rot * Mat3::from_diagonal(&self.semi_axes_squared()) * rot.transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spheroid_is_volume_preserving_and_oriented_along_x() {
        for alpha in [0.1, 0.5, 1.0, 1.3, 10.0] {
            let s = Ellipsoid::spheroid(0.7, alpha).unwrap();
            let v = 4.0 / 3.0 * PI * 0.7f64.powi(3);
            assert!((s.volume() - v).abs() < 1e-14 * v, "alpha {alpha}");
            assert!((s.aspect_ratio() - alpha).abs() < 1e-14 * alpha);
            assert!(s.is_spheroid());
            assert!((s.nominal_radius() - 0.7).abs() < 1e-14);
        }
        let p = Ellipsoid::spheroid(0.5, 2.0).unwrap();
        assert_eq!(p.bounding_radius(), p.a);
        assert_eq!(p.inner_radius(), p.b);
    }

    #[test]
    fn inertia_of_a_sphere_is_two_fifths_m_r2() {
        let s = Ellipsoid::sphere(0.5).unwrap();
        let i = s.inertia(2.0);
        for k in 0..3 {
            assert!((i[k] - 0.4 * 2.0 * 0.25).abs() < 1e-15);
        }
        let e = Ellipsoid::from_semi_axes(1.0, 2.0, 3.0).unwrap();
        assert_eq!(e.inertia(5.0), Vec3::new(13.0, 10.0, 5.0));
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        assert_eq!(
            Ellipsoid::spheroid(0.5, 0.0),
            Err(ShapeError::NonPositive { what: "alpha", value: 0.0 })
        );
        assert!(matches!(
            Ellipsoid::spheroid(Real::NAN, 1.0),
            Err(ShapeError::NonFinite { what: "R", .. })
        ));
        assert!(matches!(
            Ellipsoid::from_semi_axes(1.0, -1.0, 1.0),
            Err(ShapeError::NonPositive { what: "b", .. })
        ));
        assert!(matches!(
            Ellipsoid::from_semi_axes(1.0, 1.0, Real::INFINITY),
            Err(ShapeError::NonFinite { what: "c", .. })
        ));
    }
}
