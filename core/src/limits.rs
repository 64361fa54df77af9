//! The valid ranges of the engine's parameters, the one place each is written: the engine
//! refuses values outside them with typed errors, and the command line's parameter table
//! takes its ranges from here.

use crate::math::Real;

/// The values a parameter may take.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// Finite and in `(lo, hi)`.
    Open(Real, Real),
    /// In `[lo, hi]`.
    Closed(Real, Real),
    /// Finite and in `(lo, hi]`.
    OpenClosed(Real, Real),
    /// Finite and `> 0`.
    Positive,
    /// Finite and `>= 0`.
    NonNegative,
    /// Finite and `>= x`.
    AtLeast(Real),
    /// An integer in `[lo, hi]`.
    Int(u64, u64),
    /// One of these words.
    Choice(&'static [&'static str]),
    /// A form described in words and checked where it is parsed.
    Form(&'static str),
}

impl Range {
    /// Whether the number `v` is in range (always true for `Choice` and `Form`).
    pub fn contains(self, v: Real) -> bool {
        match self {
            Range::Open(lo, hi) => v.is_finite() && v > lo && v < hi,
            Range::Closed(lo, hi) => v >= lo && v <= hi,
            Range::OpenClosed(lo, hi) => v.is_finite() && v > lo && v <= hi,
            Range::Positive => v.is_finite() && v > 0.0,
            Range::NonNegative => v.is_finite() && v >= 0.0,
            Range::AtLeast(x) => v.is_finite() && v >= x,
            Range::Int(lo, hi) => v >= lo as Real && v <= hi as Real && v == crate::math::floor(v),
            Range::Choice(_) | Range::Form(_) => true,
        }
    }

    /// `Ok` if `v` is in range, else the [`OutOfRange`] error of parameter `what`.
    pub fn check(self, what: &'static str, v: Real) -> Result<(), OutOfRange> {
        if self.contains(v) { Ok(()) } else { Err(OutOfRange { what, range: self, value: v }) }
    }
}

/// A parameter outside its range.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{what} must be {range}, got {value}")]
pub struct OutOfRange {
    /// The parameter's name.
    pub what: &'static str,
    /// Its range.
    pub range: Range,
    /// The value given.
    pub value: Real,
}

impl core::fmt::Display for Range {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Range::Open(lo, hi) => write!(f, "in ({lo}, {hi})"),
            Range::Closed(lo, hi) => write!(f, "in [{lo}, {hi}]"),
            Range::OpenClosed(lo, hi) => write!(f, "in ({lo}, {hi}]"),
            Range::Positive => write!(f, "finite and > 0"),
            Range::NonNegative => write!(f, "finite and >= 0"),
            Range::AtLeast(x) => write!(f, "finite and >= {x}"),
            Range::Int(lo, u64::MAX) => write!(f, "an integer >= {lo}"),
            Range::Int(lo, hi) => write!(f, "in [{lo}, {hi}]"),
            Range::Choice(words) => match words {
                [a, b] => write!(f, "`{a}` or `{b}`"),
                _ => {
                    f.write_str("one of ")?;
                    for (k, w) in words.iter().enumerate() {
                        write!(f, "{}`{w}`", if k > 0 { ", " } else { "" })?;
                    }
                    Ok(())
                }
            },
            Range::Form(text) => f.write_str(text),
        }
    }
}

/// The most particles (pair lists index particles with 31 bits; a particle takes about 1 kB).
pub const MAX_PARTICLES: usize = 1 << 30;

/// Particles of a mixture.
pub const PARTICLES: Range = Range::Int(2, MAX_PARTICLES as u64);
/// Packing fraction.
pub const PHI: Range = Range::Open(0.0, 1.0);
/// Aspect ratio of a spheroid.
pub const ALPHA: Range = Range::Closed(0.1, 10.0);
/// Nominal radius big/small.
pub const SIZE_RATIO: Range = Range::AtLeast(1.0);
/// Fraction of big particles.
pub const BIG_FRACTION: Range = Range::Closed(0.0, 1.0);
/// Mass density.
pub const DENSITY: Range = Range::Positive;
/// Time step (besides the stability bound of [`crate::max_stable_dt`]).
pub const DT: Range = Range::Positive;
/// Elastic constant.
pub const K_E: Range = Range::Positive;
/// Dissipation constant.
pub const K_D: Range = Range::NonNegative;
