//! Scalar and vector aliases and the few transcendental functions the crate needs.
//!
//! Every other module imports its numeric types from here, so the precision is set in one
//! place. With feature `std` the functions come from the standard library; otherwise from
//! `libm` (identical results on every platform).

/// The floating-point type of the whole engine.
pub type Real = f64;
/// A 3-vector in the world (or body) frame.
pub type Vec3 = nalgebra::Vector3<Real>;
/// A 3x3 matrix.
pub type Mat3 = nalgebra::Matrix3<Real>;

/// Square root.
#[inline(always)]
pub fn sqrt(x: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrt(x)
    }
}

/// `x` raised to the real power `y`.
#[inline]
pub fn powf(x: Real, y: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.powf(y)
    }
    #[cfg(not(feature = "std"))]
    {
        libm::pow(x, y)
    }
}

/// Cube root.
#[inline]
pub fn cbrt(x: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.cbrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::cbrt(x)
    }
}

/// Sine and cosine of `x`.
#[inline]
pub fn sin_cos(x: Real) -> (Real, Real) {
    #[cfg(feature = "std")]
    {
        x.sin_cos()
    }
    #[cfg(not(feature = "std"))]
    {
        (libm::sin(x), libm::cos(x))
    }
}

/// Natural logarithm.
#[inline]
pub fn ln(x: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.ln()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::log(x)
    }
}

/// Exponential.
#[inline]
pub fn exp(x: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.exp()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::exp(x)
    }
}

/// Round to the nearest integer, halfway cases away from zero.
#[inline]
pub fn round(x: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.round()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::round(x)
    }
}

/// Nearest integer, ties to even, for `|x| < 2^51` (larger values are returned unchanged, as
/// they are integers already). Inline arithmetic: `round` is a library call on the x86-64
/// baseline (no SSE4.1), and the minimum image takes three per pair.
#[inline(always)]
pub fn round_nearest(x: Real) -> Real {
    const MAGIC: Real = 6_755_399_441_055_744.0; // 1.5 * 2^52
    if x.abs() < 2_251_799_813_685_248.0 { (x + MAGIC) - MAGIC } else { x }
}

/// Largest integer not above `x`.
#[inline]
pub fn floor(x: Real) -> Real {
    #[cfg(feature = "std")]
    {
        x.floor()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::floor(x)
    }
}

/// Archimedes' constant.
pub const PI: Real = core::f64::consts::PI;
