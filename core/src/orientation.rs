//! Unit quaternions `q = [w, x, y, z]` (scalar first) mapping body to world:
//! `x_world = R(q) x_body + r`.

use crate::math::{Mat3, Real, Vec3, sin_cos, sqrt};

/// A rotation quaternion, scalar first. Kept unit by [`Quat::normalized`] after every update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat {
    /// Scalar part.
    pub w: Real,
    /// Vector part, x.
    pub x: Real,
    /// Vector part, y.
    pub y: Real,
    /// Vector part, z.
    pub z: Real,
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat { w: 1.0, x: 0.0, y: 0.0, z: 0.0 };

    /// From `[w, x, y, z]` (not normalised).
    pub const fn from_array(q: [Real; 4]) -> Self {
        Quat { w: q[0], x: q[1], y: q[2], z: q[3] }
    }

    /// As `[w, x, y, z]`.
    pub const fn to_array(self) -> [Real; 4] {
        [self.w, self.x, self.y, self.z]
    }

    /// Rotation by `angle` (radians) about the unit vector `axis`.
    pub fn from_axis_angle(axis: &Vec3, angle: Real) -> Self {
        let (s, c) = sin_cos(0.5 * angle);
        Quat { w: c, x: s * axis.x, y: s * axis.y, z: s * axis.z }
    }

    /// Squared norm.
    pub fn norm_squared(self) -> Real {
        self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z
    }

    /// This quaternion scaled to unit norm.
    pub fn normalized(self) -> Self {
        let n = 1.0 / sqrt(self.norm_squared());
        Quat { w: self.w * n, x: self.x * n, y: self.y * n, z: self.z * n }
    }

    /// Rotation matrix `R(q)` (body to world) of a unit quaternion.
    pub fn to_matrix(self) -> Mat3 {
        let Quat { w, x, y, z } = self;
        Mat3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        )
    }

    /// Body x-axis in the world frame, `R(q) e_x`: the symmetry axis of a spheroid.
    pub fn axis_x(self) -> Vec3 {
        let Quat { w, x, y, z } = self;
        Vec3::new(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y))
    }

    /// Rotate a body-frame vector into the world frame.
    pub fn rotate(self, v: &Vec3) -> Vec3 {
        self.to_matrix() * v
    }

    /// Time derivative `dq/dt = (1/2) [0, omega] * q` for the world-frame angular velocity
    /// `omega`.
    pub fn derivative(self, omega: &Vec3) -> Quat {
        let o = Quat { w: 0.0, x: 0.5 * omega.x, y: 0.5 * omega.y, z: 0.5 * omega.z };
        o * self
    }

    /// `self + h * d`, component-wise (an Euler step; normalise afterwards).
    pub fn add_scaled(self, d: Quat, h: Real) -> Quat {
        Quat { w: self.w + h * d.w, x: self.x + h * d.x, y: self.y + h * d.y, z: self.z + h * d.z }
    }
}

impl core::ops::Mul for Quat {
    type Output = Quat;
    /// Hamilton product `self * rhs` (apply `rhs` first, then `self`).
    fn mul(self, b: Quat) -> Quat {
        let a = self;
        Quat {
            w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrix_is_orthonormal_and_axis_is_first_column() {
        let q = Quat::from_array([0.3, -0.5, 0.7, 0.2]).normalized();
        let m = q.to_matrix();
        let err = (m * m.transpose() - Mat3::identity()).norm();
        assert!(err < 1e-14, "R R^T - I = {err}");
        assert!((m.column(0) - q.axis_x()).norm() < 1e-15);
        assert!((m.determinant() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn product_composes_rotations() {
        let a = Quat::from_axis_angle(&Vec3::z(), 0.4);
        let b = Quat::from_axis_angle(&Vec3::x(), -1.1);
        let v = Vec3::new(0.2, -0.3, 0.9);
        let lhs = (a * b).rotate(&v);
        let rhs = a.rotate(&b.rotate(&v));
        assert!((lhs - rhs).norm() < 1e-15);
        // A quarter turn about z takes e_x to e_y.
        let q = Quat::from_axis_angle(&Vec3::z(), core::f64::consts::FRAC_PI_2);
        assert!((q.axis_x() - Vec3::y()).norm() < 1e-15);
    }
}
