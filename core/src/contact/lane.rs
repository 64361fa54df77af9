//! The lane abstraction of the pair kernel: one trait, [`Lane`], for "a number, or several
//! numbers processed in lockstep", so that the kernel is written once and runs as plain `f64`
//! (one pair) or as a SIMD vector (several pairs at once).
//!
//! Rules of the lanes (those of the `wide` crate, which supplies the vector types):
//! * arithmetic is lane by lane and IEEE-754 exact-rounded, with no fused multiply-add (the
//!   kernel never calls one, and Rust never contracts `a * b + c`), so a lane computes the very
//!   bits that the same operations on `f64` compute;
//! * comparisons give a [`LaneMask`]; control flow on data is a [`Lane::select`], never a
//!   branch, and a mask never panics;
//! * the instruction set is fixed when the crate is compiled (`-C target-feature`,
//!   `-C target-cpu`), not at run time.
//!
//! `f64` is a lane type of width 1 with `bool` masks. With feature `simd`, `wide::f64x4` and
//! `wide::f64x8` are lane types too. The impls live here, in core, rather than on a newtype in
//! the backends crate: `Lane` is a core trait, so the orphan rule allows implementing it for
//! `wide`'s types directly, the kernel's SIMD instantiation stays next to the physics it
//! instantiates, and `wide` (with default features off) is `no_std` and brings only `bytemuck`
//! and `safe_arch`, neither of which turns on a `std` feature. Without `std`, `wide` takes
//! `sqrt` from the vector unit (SSE2 on x86-64, NEON on aarch64); only on targets without any
//! vector unit does it fall back to a software square root that may differ from `f64::sqrt`
//! in the last bit, and feature `std` (which enables `wide/std`) removes that case.

use crate::math::{Mat3, Real, Vec3, sqrt};
use core::fmt::Debug;
use core::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// The SIMD lane types (feature `simd`), re-exported so that users need no `wide` of their own.
#[cfg(feature = "simd")]
pub use wide::{f64x4, f64x8};

/// The most lanes of any [`Lane`] type (for callers' fixed-size scratch arrays).
pub const MAX_LANES: usize = 8;

/// A boolean per lane: the result of a lane comparison.
pub trait LaneMask:
    Copy + Debug + BitAnd<Output = Self> + BitOr<Output = Self> + Not<Output = Self>
{
    /// The same value in every lane.
    fn from_bool(b: bool) -> Self;
    /// Whether any lane is set.
    fn any(self) -> bool;
    /// Whether every lane is set.
    fn all(self) -> bool;
    /// Lane `i` (`i < LANES`). (Named apart from [`Lane::extract`]: for `wide` types the mask
    /// type is the vector type.)
    fn test(self, i: usize) -> bool;
}

/// A number per lane, with the arithmetic, comparisons and selection the kernel needs.
pub trait Lane:
    Copy
    + Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// The mask type of comparisons.
    type Mask: LaneMask;
    /// Number of lanes (`<=` [`MAX_LANES`]).
    const LANES: usize;
    /// Human-readable name (`f64`, `f64x4`, ...).
    const NAME: &'static str;

    /// `x` in every lane.
    fn splat(x: Real) -> Self;
    /// Lane `i` is `f(i)`.
    fn from_fn(f: impl FnMut(usize) -> Real) -> Self;
    /// Lane `i` (`i < LANES`).
    fn extract(self, i: usize) -> Real;
    /// Writes the lanes to `out[..LANES]` (one store, where [`Lane::extract`] of every lane
    /// would be one shuffle each). Panics if `out` is shorter.
    fn write(self, out: &mut [Real]);
    /// Lanes `in[..LANES]` (one load). Panics if `input` is shorter.
    fn read(input: &[Real]) -> Self;
    /// Correctly rounded square root.
    fn sqrt(self) -> Self;
    /// Absolute value (clears the sign bit).
    fn abs(self) -> Self;
    /// Larger of the two; a NaN lane gives the other operand (as `f64::max`). The sign of a
    /// zero result from `max(-0, +0)` is unspecified (the kernel never depends on it).
    fn max(self, other: Self) -> Self;
    /// `self == other` (false for NaN).
    fn eq(self, other: Self) -> Self::Mask;
    /// `self != other` (true for NaN, as `f64`'s `!=`).
    fn ne(self, other: Self) -> Self::Mask;
    /// `self < other` (false for NaN).
    fn lt(self, other: Self) -> Self::Mask;
    /// `self <= other` (false for NaN).
    fn le(self, other: Self) -> Self::Mask;
    /// `self > other` (false for NaN).
    fn gt(self, other: Self) -> Self::Mask;
    /// `self >= other` (false for NaN).
    fn ge(self, other: Self) -> Self::Mask;
    /// Whether a lane is NaN.
    fn is_nan(self) -> Self::Mask;
    /// `if_true` where `mask` is set, `if_false` elsewhere.
    fn select(mask: Self::Mask, if_true: Self, if_false: Self) -> Self;
}

impl LaneMask for bool {
    #[inline(always)]
    fn from_bool(b: bool) -> Self {
        b
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn all(self) -> bool {
        self
    }
    #[inline(always)]
    fn test(self, _i: usize) -> bool {
        self
    }
}

impl Lane for Real {
    type Mask = bool;
    const LANES: usize = 1;
    const NAME: &'static str = "f64";

    #[inline(always)]
    fn splat(x: Real) -> Self {
        x
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> Real) -> Self {
        f(0)
    }
    #[inline(always)]
    fn extract(self, _i: usize) -> Real {
        self
    }
    #[inline(always)]
    fn write(self, out: &mut [Real]) {
        out[0] = self;
    }
    #[inline(always)]
    fn read(input: &[Real]) -> Self {
        input[0]
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Real::abs(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        Real::max(self, other)
    }
    #[inline(always)]
    fn eq(self, other: Self) -> bool {
        self == other
    }
    #[inline(always)]
    fn ne(self, other: Self) -> bool {
        self != other
    }
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn le(self, other: Self) -> bool {
        self <= other
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn ge(self, other: Self) -> bool {
        self >= other
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        Real::is_nan(self)
    }
    #[inline(always)]
    fn select(mask: bool, if_true: Self, if_false: Self) -> Self {
        if mask { if_true } else { if_false }
    }
}

/// `Lane` and `LaneMask` for a `wide` float vector (the mask is the vector type itself, each
/// lane all ones or all zeros).
#[cfg(feature = "simd")]
macro_rules! wide_lane {
    ($t:ident, $n:expr) => {
        impl LaneMask for wide::$t {
            #[inline(always)]
            fn from_bool(b: bool) -> Self {
                wide::$t::splat(if b { Real::from_bits(u64::MAX) } else { 0.0 })
            }
            #[inline(always)]
            fn any(self) -> bool {
                wide::$t::any(self)
            }
            #[inline(always)]
            fn all(self) -> bool {
                wide::$t::all(self)
            }
            #[inline(always)]
            fn test(self, i: usize) -> bool {
                (self.to_bitmask() >> i) & 1 == 1
            }
        }

        impl Lane for wide::$t {
            type Mask = wide::$t;
            const LANES: usize = $n;
            const NAME: &'static str = stringify!($t);

            #[inline(always)]
            fn splat(x: Real) -> Self {
                wide::$t::splat(x)
            }
            #[inline(always)]
            fn from_fn(f: impl FnMut(usize) -> Real) -> Self {
                wide::$t::new(core::array::from_fn(f))
            }
            #[inline(always)]
            fn extract(self, i: usize) -> Real {
                self.as_array()[i]
            }
            #[inline(always)]
            fn write(self, out: &mut [Real]) {
                out[..$n].copy_from_slice(self.as_array());
            }
            #[inline(always)]
            fn read(input: &[Real]) -> Self {
                let lanes: [Real; $n] = input[..$n].try_into().expect("enough lanes");
                wide::$t::new(lanes)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                wide::$t::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                wide::$t::abs(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                wide::$t::max(self, other)
            }
            #[inline(always)]
            fn eq(self, other: Self) -> Self {
                self.simd_eq(other)
            }
            #[inline(always)]
            fn ne(self, other: Self) -> Self {
                self.simd_ne(other)
            }
            #[inline(always)]
            fn lt(self, other: Self) -> Self {
                self.simd_lt(other)
            }
            #[inline(always)]
            fn le(self, other: Self) -> Self {
                self.simd_le(other)
            }
            #[inline(always)]
            fn gt(self, other: Self) -> Self {
                self.simd_gt(other)
            }
            #[inline(always)]
            fn ge(self, other: Self) -> Self {
                self.simd_ge(other)
            }
            #[inline(always)]
            fn is_nan(self) -> Self {
                wide::$t::is_nan(self)
            }
            #[inline(always)]
            fn select(mask: Self, if_true: Self, if_false: Self) -> Self {
                mask.select(if_true, if_false)
            }
        }
    };
}

#[cfg(feature = "simd")]
wide_lane!(f64x4, 4);
#[cfg(feature = "simd")]
wide_lane!(f64x8, 8);

/// A 3-vector of lanes (structure of arrays: lane `i` of `x, y, z` is the vector of pair `i`).
///
/// The operations are those of `nalgebra` on [`Vec3`], in the same order (`dot` is
/// `(x x' + y y') + z z'`, `cross` the textbook formula), so with `L = f64` they give the same
/// bits as the `nalgebra` expressions they replace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vec3L<L> {
    /// x components.
    pub x: L,
    /// y components.
    pub y: L,
    /// z components.
    pub z: L,
}

impl<L: Lane> Vec3L<L> {
    /// From components.
    #[inline(always)]
    pub fn new(x: L, y: L, z: L) -> Self {
        Vec3L { x, y, z }
    }
    /// The zero vector in every lane.
    #[inline(always)]
    pub fn zeros() -> Self {
        let z = L::splat(0.0);
        Vec3L { x: z, y: z, z }
    }
    /// `v` in every lane.
    #[inline(always)]
    pub fn splat(v: &Vec3) -> Self {
        Vec3L { x: L::splat(v.x), y: L::splat(v.y), z: L::splat(v.z) }
    }
    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> Vec3) -> Self {
        Vec3L { x: L::from_fn(|i| f(i).x), y: L::from_fn(|i| f(i).y), z: L::from_fn(|i| f(i).z) }
    }
    /// Lane `i`.
    #[inline(always)]
    pub fn extract(&self, i: usize) -> Vec3 {
        Vec3::new(self.x.extract(i), self.y.extract(i), self.z.extract(i))
    }
    /// `self * s` (each component times `s`).
    #[inline(always)]
    pub fn scale(&self, s: L) -> Self {
        Vec3L { x: self.x * s, y: self.y * s, z: self.z * s }
    }
    /// Dot product `(x x' + y y') + z z'`.
    #[inline(always)]
    pub fn dot(&self, o: &Self) -> L {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// `|self|^2`, as [`Vec3L::dot`] with itself.
    #[inline(always)]
    pub fn norm_squared(&self) -> L {
        self.dot(self)
    }
    /// Cross product.
    #[inline(always)]
    pub fn cross(&self, b: &Self) -> Self {
        Vec3L {
            x: self.y * b.z - self.z * b.y,
            y: self.z * b.x - self.x * b.z,
            z: self.x * b.y - self.y * b.x,
        }
    }
    /// Component-wise product (`nalgebra`'s `component_mul`).
    #[inline(always)]
    pub fn component_mul(&self, o: &Self) -> Self {
        Vec3L { x: self.x * o.x, y: self.y * o.y, z: self.z * o.z }
    }
    /// `if_true` where `mask` is set, `if_false` elsewhere.
    #[inline(always)]
    pub fn select(mask: L::Mask, if_true: &Self, if_false: &Self) -> Self {
        Vec3L {
            x: L::select(mask, if_true.x, if_false.x),
            y: L::select(mask, if_true.y, if_false.y),
            z: L::select(mask, if_true.z, if_false.z),
        }
    }
    /// Outer product `self b^T` (element `(r, c)` is `self_r b_c`, one rounding, as
    /// `nalgebra`'s `a * b.transpose()`).
    #[inline(always)]
    pub fn outer(&self, b: &Self) -> Mat3L<L> {
        Mat3L {
            rows: [
                [self.x * b.x, self.x * b.y, self.x * b.z],
                [self.y * b.x, self.y * b.y, self.y * b.z],
                [self.z * b.x, self.z * b.y, self.z * b.z],
            ],
        }
    }
}

impl Vec3L<Real> {
    /// The `f64` lane form of a [`Vec3`].
    #[inline(always)]
    pub fn from_vec3(v: &Vec3) -> Self {
        Vec3L { x: v.x, y: v.y, z: v.z }
    }
    /// Back to a [`Vec3`].
    #[inline(always)]
    pub fn to_vec3(&self) -> Vec3 {
        Vec3::new(self.x, self.y, self.z)
    }
}

impl<L: Lane> Add for Vec3L<L> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Vec3L { x: self.x + o.x, y: self.y + o.y, z: self.z + o.z }
    }
}

impl<L: Lane> Sub for Vec3L<L> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Vec3L { x: self.x - o.x, y: self.y - o.y, z: self.z - o.z }
    }
}

impl<L: Lane> Neg for Vec3L<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Vec3L { x: -self.x, y: -self.y, z: -self.z }
    }
}

/// A 3x3 matrix of lanes, row major.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mat3L<L> {
    /// `rows[r][c]` is element `(r, c)`.
    pub rows: [[L; 3]; 3],
}

impl<L: Lane> Mat3L<L> {
    /// The zero matrix in every lane.
    #[inline(always)]
    pub fn zeros() -> Self {
        Mat3L { rows: [[L::splat(0.0); 3]; 3] }
    }
    /// `M v`, each row `(m_r0 v_x + m_r1 v_y) + m_r2 v_z` (the order of `nalgebra`'s `M * v`).
    #[inline(always)]
    pub fn mul_vec(&self, v: &Vec3L<L>) -> Vec3L<L> {
        let r = |k: usize| self.rows[k][0] * v.x + self.rows[k][1] * v.y + self.rows[k][2] * v.z;
        Vec3L { x: r(0), y: r(1), z: r(2) }
    }
    /// `M^T v`, each column dotted with `v` (the order of `nalgebra`'s `M.tr_mul(v)`).
    #[inline(always)]
    pub fn tr_mul_vec(&self, v: &Vec3L<L>) -> Vec3L<L> {
        let m = &self.rows;
        let c = |k: usize| m[0][k] * v.x + m[1][k] * v.y + m[2][k] * v.z;
        Vec3L { x: c(0), y: c(1), z: c(2) }
    }
    /// Lane `i`.
    #[inline(always)]
    pub fn extract(&self, i: usize) -> Mat3 {
        let m = &self.rows;
        Mat3::new(
            m[0][0].extract(i),
            m[0][1].extract(i),
            m[0][2].extract(i),
            m[1][0].extract(i),
            m[1][1].extract(i),
            m[1][2].extract(i),
            m[2][0].extract(i),
            m[2][1].extract(i),
            m[2][2].extract(i),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VALUES: [Real; 10] =
        [1.0, -2.0, Real::NAN, 0.0, -0.0, Real::INFINITY, 3.5, 1e-300, -7.25, 1.0];

    fn same(a: Real, b: Real) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Every lane operation against the `f64` operation it stands for, lane by lane, on
    /// values with NaN, infinities and signed zeros: the masked iteration relies on NaN
    /// comparisons being false except `!=`, and on `max` ignoring a NaN operand.
    fn check<L: Lane>() {
        for s in 0..VALUES.len() {
            for t in 0..VALUES.len() {
                let x = |k: usize| VALUES[(k + s) % VALUES.len()];
                let y = |k: usize| VALUES[(3 * k + t) % VALUES.len()];
                let (a, b) = (L::from_fn(x), L::from_fn(y));
                let m = a.lt(b);
                let sel = L::select(m, a, b);
                let mut buf = [0.0; MAX_LANES + 1];
                a.write(&mut buf[1..]);
                assert!((0..L::LANES).all(|k| same(buf[1 + k], x(k))), "write");
                let back = L::read(&buf[1..]);
                assert!((0..L::LANES).all(|k| same(back.extract(k), x(k))), "read");
                for k in 0..L::LANES {
                    let (xv, yv) = (x(k), y(k));
                    let what = || alloc::format!("{} lane {k}: {xv} vs {yv}", L::NAME);
                    assert!(same(a.extract(k), xv), "{}", what());
                    assert!(same((a + b).extract(k), xv + yv), "+ {}", what());
                    assert!(same((a - b).extract(k), xv - yv), "- {}", what());
                    assert!(same((a * b).extract(k), xv * yv), "* {}", what());
                    assert!(same((a / b).extract(k), xv / yv), "/ {}", what());
                    assert!(same((-a).extract(k), -xv), "neg {}", what());
                    assert!(same(a.sqrt().extract(k), sqrt(xv)), "sqrt {}", what());
                    assert!(same(a.abs().extract(k), xv.abs()), "abs {}", what());
                    if !(xv == 0.0 && yv == 0.0) {
                        assert!(same(a.max(b).extract(k), xv.max(yv)), "max {}", what());
                    }
                    assert_eq!(a.eq(b).test(k), xv == yv, "== {}", what());
                    assert_eq!(a.ne(b).test(k), xv != yv, "!= {}", what());
                    assert_eq!(m.test(k), xv < yv, "< {}", what());
                    assert_eq!(a.le(b).test(k), xv <= yv, "<= {}", what());
                    assert_eq!(a.gt(b).test(k), xv > yv, "> {}", what());
                    assert_eq!(a.ge(b).test(k), xv >= yv, ">= {}", what());
                    assert_eq!(a.is_nan().test(k), xv.is_nan(), "is_nan {}", what());
                    let want = if xv < yv { xv } else { yv };
                    assert!(same(sel.extract(k), want), "select {}", what());
                    let (p, q) = (a.lt(b), a.is_nan());
                    assert_eq!((p & q).test(k), (xv < yv) & xv.is_nan(), "& {}", what());
                    assert_eq!((p | q).test(k), (xv < yv) | xv.is_nan(), "| {}", what());
                    assert_eq!((!p).test(k), xv >= yv || xv.is_nan() || yv.is_nan());
                }
                let m = a.lt(b);
                let lanes = (0..L::LANES).map(|k| m.test(k));
                assert_eq!(m.any(), lanes.clone().any(|v| v), "any");
                assert_eq!(m.all(), lanes.clone().all(|v| v), "all");
            }
        }
        for b in [false, true] {
            let m = <L::Mask as LaneMask>::from_bool(b);
            assert!((0..L::LANES).all(|k| m.test(k) == b), "mask splat {b}");
        }
    }

    #[test]
    fn contact_lane_f64_is_f64() {
        check::<Real>();
    }

    #[cfg(feature = "simd")]
    #[test]
    fn contact_lane_f64x4_is_f64_lane_by_lane() {
        check::<f64x4>();
    }

    #[cfg(feature = "simd")]
    #[test]
    fn contact_lane_f64x8_is_f64_lane_by_lane() {
        check::<f64x8>();
    }

    /// The vector operations give the bits of the `nalgebra` expressions they replace.
    #[test]
    fn contact_lane_vectors_match_nalgebra() {
        let mut s = 0x2545F4914F6CDD1Du64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as Real / (1u64 << 53) as Real - 0.5) * 8.0
        };
        for _ in 0..1000 {
            let a = Vec3::new(next(), next(), next());
            let b = Vec3::new(next(), next(), next());
            let k = next();
            let (la, lb) = (Vec3L::from_vec3(&a), Vec3L::from_vec3(&b));
            assert_eq!(la.dot(&lb).to_bits(), a.dot(&b).to_bits());
            assert_eq!(la.norm_squared().to_bits(), a.norm_squared().to_bits());
            let bits = |v: Vec3| v.map(Real::to_bits);
            assert_eq!(bits(la.cross(&lb).to_vec3()), bits(a.cross(&b)));
            assert_eq!(bits(la.scale(k).to_vec3()), bits(a * k));
            assert_eq!(bits((la + lb).to_vec3()), bits(a + b));
            assert_eq!(bits((la - lb).to_vec3()), bits(a - b));
            assert_eq!(bits((-la).to_vec3()), bits(-a));
            let outer = la.outer(&lb).extract(0);
            assert_eq!(outer.map(Real::to_bits), (a * b.transpose()).map(Real::to_bits));
        }
    }
}
