//! Fixed-point scalars for the detector chain (feature `fixed`, `no_std`-ready).
//!
//! [`Fix<FRAC>`] is a signed 64-bit two's-complement word with `FRAC` fractional bits (binary point
//! after bit `FRAC`), implementing [`Real`] and therefore nalgebra's `RealField`: the SVF, the model
//! structures, the RLS family and everything else generic over `T: Real` run on it unchanged — the
//! same code path as `f32`/`f64`, bit-true to the arithmetic below. [`Q15`] = `Fix<15>` and
//! [`Q31`] = `Fix<31>` are the named instances (`estimator.scalar = "q15" | "q31"`).
//!
//! # Arithmetic (exact, saturating, counted)
//!
//! | op | rule |
//! |---|---|
//! | `a + b`, `a − b` | exact; outside the range → saturate to ±[`Fix::MAX`], one overflow counted |
//! | `a · b` | exact 128-bit product, **rounded to nearest, ties to even**, then saturated/counted |
//! | `a / b` | exact 128-bit quotient of `a·2^FRAC` by `b`, rounded to nearest (ties away from zero); `b = 0` saturates (0/0 gives 0), counted |
//! | `−a` | exact (the range is symmetric) |
//! | `sqrt` | exact integer square root of `a·2^FRAC`, rounded to nearest; `sqrt(a < 0)` is NaN |
//! | [`Real::lit`], `from_f64` | the ADC/constant cast: round to nearest (ties away), saturate/count; non-finite → NaN |
//! | [`Real::to_f64`] | exact while \|bits\| < 2⁵³, else rounded to nearest |
//! | transcendental (`exp`, `ln`, `sin`, `powf`, …) | a round trip through f64 (libm), then `lit` |
//!
//! The range is the symmetric [−(2⁶³ − 1), 2⁶³ − 1]·2^−FRAC; the one bit pattern below it,
//! `i64::MIN`, is reserved as **NaN**: [`Real::lit`] of a NaN or infinity gives it, `is_finite` is
//! false only for it and [`Real::to_f64`] gives `f64::NAN`, so the workspace's NaN policy (a
//! non-finite sample holds the filters and the estimator refuses it by name) works unchanged.
//! Arithmetic never produces NaN from numbers (saturation stops at ±MAX) and never panics;
//! arithmetic *on* NaN is not meaningful (the guards refuse NaN before any arithmetic uses it).
//!
//! Why round-to-nearest products: the `fixed` crate's (and a plain `>>`'s) multiply truncates toward
//! −∞, a bias of −½ LSB per product that a δ integrator x ← x + T·(…) sums without decay; the test
//! `truncation_biases_a_delta_integrator_rounding_does_not` shows it. Why ties to even: products by a
//! power-of-two coefficient hit exact ties on every odd input, and ties-up would bias those too.
//!
//! # Overflow counters
//!
//! Fixed-point `is_finite` is true for every number, so the NaN guards of the chain cannot see an
//! overflow; instead every saturation increments a counter, read with [`overflows`]. With `std` the
//! counter is **per thread** (a `thread_local`), so a run — which executes on one thread from the
//! construction of its detector to its last sample, also under rayon's Monte Carlo workers — reads
//! its own count as the difference of [`overflows`] before and after. Without `std` it is one global
//! atomic counter (a microcontroller runs one detector).
//!
//! # Why an own newtype (and not simba's `FixedI64` or the `fixed` crate)
//!
//! simba's `partial_fixed_point_support` wraps the `fixed` crate: its `Mul` truncates toward −∞, its
//! overflow wraps in release builds and panics in debug builds (no saturation, no count), several
//! `ComplexField` methods are `unimplemented!()` (a panic), and `is_finite` cannot express the NaN of a
//! missing sample. Each of those contradicts a rule of this workspace, and wrapping `fixed` again
//! would leave only its storage type. So `Fix` is ~400 lines over `i64`/`i128`, with every operation
//! tested bit for bit against `i128` and by-hand values.
//!
//! # Where the binary point sits (guard bits)
//!
//! One `FRAC` for every quantity of the chain (that is what "the same generic code path" means: φ,
//! θ̂, P and the filter states share `T`). The chain therefore runs in **scaled coordinates** (the
//! structures' `scaling` option, fdi-delta): samples are divided by their typical magnitude before
//! the cast, the filters run in ρ = δ/σ (σ = η, or a power of two near η) so that every filter state
//! has the magnitude of the signal, and θ̃, P̃ are then O(1)…O(p0). With [`Q31`] the 64-bit word holds
//! 31 fractional bits (the Q31 data word of the ADC, 2⁻³¹ ≈ 4.7e-10 of full scale) and 32 integer
//! bits of headroom (±4.29e9) for accumulators, P̃ and the products g·gᵀ of the covariance update.
//! The fractional guard bits of the issue — ⌈log₂(1/ηT)⌉ for the states, ⌈log₂(1/λT)⌉ for θ̂ and P —
//! are bits *below* the data LSB: feed the chain data quantised to a coarser word (an ADC of
//! `31 − g` bits) and `g` guard bits remain; docs/numerics.md ("Fixed point") gives the numbers.
//!
//! ```
//! use fdi_traits::fixed::{Q31, overflows};
//! use fdi_traits::Real;
//! let a = Q31::lit(1.5);
//! let b = Q31::lit(-0.25);
//! assert_eq!((a * b).to_f64(), -0.375);          // exact
//! assert_eq!(Q31::from_bits(3) * Q31::lit(0.5), Q31::from_bits(2)); // 1.5 LSB → 2 (ties to even)
//! let before = overflows();
//! let big = Q31::lit(4e9) + Q31::lit(4e9);       // beyond ±2³² − 2⁻³¹: saturates
//! assert_eq!(big, Q31::MAX);
//! assert_eq!(overflows() - before, 1);
//! assert!(Q31::lit(f64::NAN).is_nan() && Q31::lit(f64::NAN).to_f64().is_nan());
//! ```

use core::cmp::Ordering;
use core::fmt;
use core::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

use crate::real::Real;

/// A signed fixed-point number: an `i64` word with `FRAC` fractional bits (module docs).
///
/// `FRAC` must lie in 1..=62 (checked at compile time when the type is used).
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[repr(transparent)]
pub struct Fix<const FRAC: u32>(i64);

/// 15 fractional bits in a 64-bit word (Q15 data, 48 integer bits of headroom).
pub type Q15 = Fix<15>;
/// 31 fractional bits in a 64-bit word (Q31 data, 32 integer bits of headroom).
pub type Q31 = Fix<31>;

const NAN_BITS: i64 = i64::MIN;
const MAX_BITS: i64 = i64::MAX;

// ------------------------------------------------------------------------------------------------
// Overflow counter
// ------------------------------------------------------------------------------------------------

#[cfg(feature = "std")]
std::thread_local! {
    static OVERFLOWS: core::cell::Cell<u64> = const { core::cell::Cell::new(0) };
}

#[cfg(not(feature = "std"))]
static OVERFLOWS: core::sync::atomic::AtomicU64 = core::sync::atomic::AtomicU64::new(0);

/// Saturations so far: on this thread (with `std`) or in the program (without `std`). Never reset;
/// take differences (module docs).
pub fn overflows() -> u64 {
    #[cfg(feature = "std")]
    {
        OVERFLOWS.with(|c| c.get())
    }
    #[cfg(not(feature = "std"))]
    {
        OVERFLOWS.load(core::sync::atomic::Ordering::Relaxed)
    }
}

#[cold]
#[inline(never)]
fn count_overflow() {
    #[cfg(feature = "std")]
    OVERFLOWS.with(|c| c.set(c.get().wrapping_add(1)));
    #[cfg(not(feature = "std"))]
    OVERFLOWS.fetch_add(1, core::sync::atomic::Ordering::Relaxed);
}

/// Saturates an exact wide result into the symmetric range, counting an overflow.
#[inline(always)]
fn saturate(v: i128) -> i64 {
    if v > MAX_BITS as i128 {
        count_overflow();
        MAX_BITS
    } else if v < -(MAX_BITS as i128) {
        count_overflow();
        -MAX_BITS
    } else {
        v as i64
    }
}

/// Rounds `v / 2^s` to nearest, ties to even (s ≥ 1), exactly.
#[inline(always)]
fn shr_round_even(v: i128, s: u32) -> i128 {
    let q = v >> s; // floor
    let r = v - (q << s); // 0 ≤ r < 2^s
    let half = 1i128 << (s - 1);
    if r > half || (r == half && (q & 1) == 1) {
        q + 1
    } else {
        q
    }
}

/// Rounds `x` (finite) to the nearest integer, ties away from zero, exactly (no libm needed).
#[inline]
fn round_f64(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= 4_503_599_627_370_496.0 {
        return x; // |x| ≥ 2^52: already an integer (or non-finite)
    }
    let t = x as i64 as f64; // truncation toward zero, exact here
    let f = x - t; // exact
    if f >= 0.5 {
        t + 1.0
    } else if f <= -0.5 {
        t - 1.0
    } else {
        t
    }
}

const NAMES: [&str; 63] = [
    "q0", "q1", "q2", "q3", "q4", "q5", "q6", "q7", "q8", "q9", "q10", "q11", "q12", "q13", "q14",
    "q15", "q16", "q17", "q18", "q19", "q20", "q21", "q22", "q23", "q24", "q25", "q26", "q27",
    "q28", "q29", "q30", "q31", "q32", "q33", "q34", "q35", "q36", "q37", "q38", "q39", "q40",
    "q41", "q42", "q43", "q44", "q45", "q46", "q47", "q48", "q49", "q50", "q51", "q52", "q53",
    "q54", "q55", "q56", "q57", "q58", "q59", "q60", "q61", "q62",
];

impl<const FRAC: u32> Fix<FRAC> {
    const CHECK: () = assert!(FRAC >= 1 && FRAC <= 62, "Fix<FRAC> needs 1 <= FRAC <= 62");
    /// 2^FRAC as f64 (exact).
    const SCALE: f64 = {
        let () = Self::CHECK;
        (1u64 << FRAC) as f64
    };
    /// The largest number, (2⁶³ − 1)·2^−FRAC.
    pub const MAX: Self = Fix(MAX_BITS);
    /// The most negative number, −MAX (the range is symmetric).
    pub const MIN: Self = Fix(-MAX_BITS);
    /// The NaN of fixed point (`i64::MIN`, never produced by arithmetic on numbers).
    pub const NAN: Self = Fix(NAN_BITS);
    /// One LSB, 2^−FRAC.
    pub const LSB: Self = Fix(1);
    /// The fractional bits.
    pub const FRAC_BITS: u32 = FRAC;

    /// The number with the raw word `bits` (value bits·2^−FRAC); `i64::MIN` is NaN.
    #[inline(always)]
    pub const fn from_bits(bits: i64) -> Self {
        Fix(bits)
    }

    /// The raw word.
    #[inline(always)]
    pub const fn to_bits(self) -> i64 {
        self.0
    }

    /// The checked cast from f64: `x` rounded to nearest (ties away from zero), or `None` if `x` is
    /// not finite or lies outside the range. Counts nothing.
    pub fn checked_from_f64(x: f64) -> Option<Self> {
        if !x.is_finite() {
            return None;
        }
        let r = round_f64(x * Self::SCALE); // the scaling by 2^FRAC is exact
        // 2^63 is the first f64 beyond i64::MAX; the range is symmetric.
        if r.abs() >= 9_223_372_036_854_775_808.0 {
            None
        } else {
            Some(Fix(r as i64))
        }
    }

    /// The saturating cast from f64 ([`Real::lit`]): rounded to nearest, saturated to ±MAX with one
    /// overflow counted when out of range; NaN and ±∞ give [`Fix::NAN`] (a missing sample).
    #[inline]
    pub fn saturating_from_f64(x: f64) -> Self {
        if !x.is_finite() {
            return Self::NAN;
        }
        match Self::checked_from_f64(x) {
            Some(v) => v,
            None => {
                count_overflow();
                if x > 0.0 { Self::MAX } else { Self::MIN }
            }
        }
    }

    /// The value as f64 (NaN for [`Fix::NAN`]).
    #[inline]
    pub fn to_f64(self) -> f64 {
        if self.0 == NAN_BITS {
            f64::NAN
        } else {
            self.0 as f64 / Self::SCALE
        }
    }

    /// True for [`Fix::NAN`].
    #[inline(always)]
    pub fn is_nan(self) -> bool {
        self.0 == NAN_BITS
    }

    /// The truncating product (floor of the exact product, as the `fixed` crate's `Mul` and a plain
    /// arithmetic shift do), saturated and counted: only for showing its bias; the `*` operator
    /// rounds to nearest.
    #[inline]
    pub fn mul_floor(self, rhs: Self) -> Self {
        Fix(saturate((self.0 as i128 * rhs.0 as i128) >> FRAC))
    }

    #[inline(always)]
    fn via_f64(self, f: impl FnOnce(f64) -> f64) -> Self {
        Self::saturating_from_f64(f(self.to_f64()))
    }
}

impl<const FRAC: u32> fmt::Debug for Fix<FRAC> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}({})", NAMES[FRAC as usize], self.to_f64())
    }
}

impl<const FRAC: u32> fmt::Display for Fix<FRAC> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.to_f64(), f)
    }
}

// ------------------------------------------------------------------------------------------------
// Arithmetic
// ------------------------------------------------------------------------------------------------

impl<const FRAC: u32> Add for Fix<FRAC> {
    type Output = Self;
    #[inline(always)]
    fn add(self, rhs: Self) -> Self {
        Fix(saturate(self.0 as i128 + rhs.0 as i128))
    }
}

impl<const FRAC: u32> Sub for Fix<FRAC> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, rhs: Self) -> Self {
        Fix(saturate(self.0 as i128 - rhs.0 as i128))
    }
}

impl<const FRAC: u32> Mul for Fix<FRAC> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, rhs: Self) -> Self {
        Fix(saturate(shr_round_even(
            self.0 as i128 * rhs.0 as i128,
            FRAC,
        )))
    }
}

impl<const FRAC: u32> Div for Fix<FRAC> {
    type Output = Self;
    #[inline]
    fn div(self, rhs: Self) -> Self {
        if rhs.0 == 0 {
            if self.0 == 0 {
                count_overflow();
                return Fix(0);
            }
            count_overflow();
            return if self.0 > 0 { Self::MAX } else { Self::MIN };
        }
        let n = (self.0 as i128) << FRAC;
        let d = rhs.0 as i128;
        let q = n / d; // toward zero
        let r = n % d;
        let q = if 2 * r.abs() >= d.abs() {
            if (n < 0) == (d < 0) { q + 1 } else { q - 1 }
        } else {
            q
        };
        Fix(saturate(q))
    }
}

impl<const FRAC: u32> Rem for Fix<FRAC> {
    type Output = Self;
    #[inline]
    fn rem(self, rhs: Self) -> Self {
        if rhs.0 == 0 {
            count_overflow();
            return Fix(0);
        }
        Fix((self.0 as i128 % rhs.0 as i128) as i64)
    }
}

impl<const FRAC: u32> Neg for Fix<FRAC> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Fix(self.0.wrapping_neg()) // exact on the symmetric range; NaN stays NaN
    }
}

macro_rules! assign_ops {
    ($($Tr:ident $m:ident $op:tt;)*) => {$(
        impl<const FRAC: u32> $Tr for Fix<FRAC> {
            #[inline(always)]
            fn $m(&mut self, rhs: Self) {
                *self = *self $op rhs;
            }
        }
    )*};
}
assign_ops! {
    AddAssign add_assign +;
    SubAssign sub_assign -;
    MulAssign mul_assign *;
    DivAssign div_assign /;
    RemAssign rem_assign %;
}

// ------------------------------------------------------------------------------------------------
// num-traits, approx, simba
// ------------------------------------------------------------------------------------------------

impl<const FRAC: u32> num_traits::Zero for Fix<FRAC> {
    #[inline(always)]
    fn zero() -> Self {
        Fix(0)
    }
    #[inline(always)]
    fn is_zero(&self) -> bool {
        self.0 == 0
    }
}

impl<const FRAC: u32> num_traits::One for Fix<FRAC> {
    #[inline(always)]
    fn one() -> Self {
        let () = Self::CHECK;
        Fix(1i64 << FRAC)
    }
}

impl<const FRAC: u32> num_traits::Num for Fix<FRAC> {
    type FromStrRadixErr = core::num::ParseFloatError;
    /// Decimal only (through f64): any other radix parses as an invalid float.
    fn from_str_radix(s: &str, radix: u32) -> Result<Self, Self::FromStrRadixErr> {
        let s = if radix == 10 { s } else { "" };
        s.parse::<f64>().map(Self::saturating_from_f64)
    }
}

impl<const FRAC: u32> num_traits::Signed for Fix<FRAC> {
    #[inline]
    fn abs(&self) -> Self {
        Fix(self.0.wrapping_abs())
    }
    fn abs_sub(&self, other: &Self) -> Self {
        if *self <= *other {
            Fix(0)
        } else {
            *self - *other
        }
    }
    fn signum(&self) -> Self {
        match self.0.cmp(&0) {
            Ordering::Greater => num_traits::One::one(),
            Ordering::Less => -<Self as num_traits::One>::one(),
            Ordering::Equal => Fix(0),
        }
    }
    fn is_positive(&self) -> bool {
        self.0 > 0
    }
    fn is_negative(&self) -> bool {
        self.0 < 0 && self.0 != NAN_BITS
    }
}

impl<const FRAC: u32> num_traits::Bounded for Fix<FRAC> {
    fn min_value() -> Self {
        Self::MIN
    }
    fn max_value() -> Self {
        Self::MAX
    }
}

impl<const FRAC: u32> num_traits::FromPrimitive for Fix<FRAC> {
    fn from_i64(n: i64) -> Option<Self> {
        let v = (n as i128) << FRAC;
        (v.abs() <= MAX_BITS as i128).then_some(Fix(v as i64))
    }
    fn from_u64(n: u64) -> Option<Self> {
        let v = (n as i128) << FRAC;
        (v <= MAX_BITS as i128).then_some(Fix(v as i64))
    }
    fn from_f64(n: f64) -> Option<Self> {
        Self::checked_from_f64(n)
    }
    fn from_f32(n: f32) -> Option<Self> {
        Self::checked_from_f64(n as f64)
    }
}

impl<const FRAC: u32> approx::AbsDiffEq for Fix<FRAC> {
    type Epsilon = Self;
    fn default_epsilon() -> Self {
        Fix(1)
    }
    fn abs_diff_eq(&self, other: &Self, epsilon: Self) -> bool {
        (self.0 as i128 - other.0 as i128).abs() <= epsilon.0 as i128
    }
}

impl<const FRAC: u32> approx::RelativeEq for Fix<FRAC> {
    fn default_max_relative() -> Self {
        Fix(1)
    }
    fn relative_eq(&self, other: &Self, epsilon: Self, max_relative: Self) -> bool {
        let d = (self.to_f64() - other.to_f64()).abs();
        d <= epsilon.to_f64()
            || d <= self.to_f64().abs().max(other.to_f64().abs()) * max_relative.to_f64()
    }
}

impl<const FRAC: u32> approx::UlpsEq for Fix<FRAC> {
    fn default_max_ulps() -> u32 {
        4
    }
    fn ulps_eq(&self, other: &Self, epsilon: Self, max_ulps: u32) -> bool {
        approx::AbsDiffEq::abs_diff_eq(self, other, epsilon)
            || (self.0 as i128 - other.0 as i128).abs() <= max_ulps as i128
    }
}

impl<const FRAC: u32> simba::simd::PrimitiveSimdValue for Fix<FRAC> {}

// simba declares the two `*_unchecked` methods `unsafe fn`; their bodies here do nothing unsafe
// (fdi-traits/Cargo.toml explains why this crate's `unsafe_code` lint is `deny`, not `forbid`).
#[allow(unsafe_code)]
impl<const FRAC: u32> simba::simd::SimdValue for Fix<FRAC> {
    const LANES: usize = 1;
    type Element = Self;
    type SimdBool = bool;
    #[inline(always)]
    fn splat(val: Self) -> Self {
        val
    }
    #[inline(always)]
    fn extract(&self, _: usize) -> Self {
        *self
    }
    #[inline(always)]
    unsafe fn extract_unchecked(&self, _: usize) -> Self {
        *self
    }
    #[inline(always)]
    fn replace(&mut self, _: usize, val: Self) {
        *self = val
    }
    #[inline(always)]
    unsafe fn replace_unchecked(&mut self, _: usize, val: Self) {
        *self = val
    }
    #[inline(always)]
    fn select(self, cond: bool, other: Self) -> Self {
        if cond { self } else { other }
    }
}

impl<const FRAC: u32> simba::scalar::Field for Fix<FRAC> {}

impl<const FRAC: u32> simba::scalar::SubsetOf<Fix<FRAC>> for Fix<FRAC> {
    fn to_superset(&self) -> Self {
        *self
    }
    fn from_superset_unchecked(element: &Self) -> Self {
        *element
    }
    fn is_in_subset(_: &Self) -> bool {
        true
    }
}

impl<const FRAC: u32> simba::scalar::SubsetOf<Fix<FRAC>> for f64 {
    fn to_superset(&self) -> Fix<FRAC> {
        Fix::saturating_from_f64(*self)
    }
    fn from_superset_unchecked(element: &Fix<FRAC>) -> f64 {
        element.to_f64()
    }
    fn is_in_subset(_: &Fix<FRAC>) -> bool {
        true
    }
}

impl<const FRAC: u32> simba::scalar::SubsetOf<Fix<FRAC>> for f32 {
    fn to_superset(&self) -> Fix<FRAC> {
        Fix::saturating_from_f64(*self as f64)
    }
    fn from_superset_unchecked(element: &Fix<FRAC>) -> f32 {
        element.to_f64() as f32
    }
    fn is_in_subset(_: &Fix<FRAC>) -> bool {
        true
    }
}

impl<const FRAC: u32> simba::scalar::ComplexField for Fix<FRAC> {
    type RealField = Self;

    fn from_real(re: Self) -> Self {
        re
    }
    fn real(self) -> Self {
        self
    }
    fn imaginary(self) -> Self {
        Fix(0)
    }
    fn modulus(self) -> Self {
        num_traits::Signed::abs(&self)
    }
    fn modulus_squared(self) -> Self {
        self * self
    }
    fn argument(self) -> Self {
        if self.0 >= 0 {
            Fix(0)
        } else {
            Self::lit(core::f64::consts::PI)
        }
    }
    fn norm1(self) -> Self {
        num_traits::Signed::abs(&self)
    }
    fn scale(self, factor: Self) -> Self {
        self * factor
    }
    fn unscale(self, factor: Self) -> Self {
        self / factor
    }
    fn floor(self) -> Self {
        Fix(saturate(((self.0 as i128) >> FRAC) << FRAC))
    }
    fn ceil(self) -> Self {
        Fix(saturate(-((-(self.0 as i128) >> FRAC) << FRAC)))
    }
    fn round(self) -> Self {
        // ties away from zero, as f64::round
        let a = (self.0 as i128).abs();
        let r = ((a + (1i128 << (FRAC - 1))) >> FRAC) << FRAC;
        Fix(saturate(if self.0 < 0 { -r } else { r }))
    }
    fn trunc(self) -> Self {
        let a = ((self.0 as i128).abs() >> FRAC) << FRAC;
        Fix(saturate(if self.0 < 0 { -a } else { a }))
    }
    fn fract(self) -> Self {
        self - self.trunc()
    }
    fn mul_add(self, a: Self, b: Self) -> Self {
        self * a + b
    }
    fn abs(self) -> Self {
        num_traits::Signed::abs(&self)
    }
    fn hypot(self, other: Self) -> Self {
        self.via_f64(|x| libm::hypot(x, other.to_f64()))
    }
    fn recip(self) -> Self {
        <Self as num_traits::One>::one() / self
    }
    fn conjugate(self) -> Self {
        self
    }
    fn sin(self) -> Self {
        self.via_f64(libm::sin)
    }
    fn cos(self) -> Self {
        self.via_f64(libm::cos)
    }
    fn sin_cos(self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
    fn tan(self) -> Self {
        self.via_f64(libm::tan)
    }
    fn asin(self) -> Self {
        self.via_f64(libm::asin)
    }
    fn acos(self) -> Self {
        self.via_f64(libm::acos)
    }
    fn atan(self) -> Self {
        self.via_f64(libm::atan)
    }
    fn sinh(self) -> Self {
        self.via_f64(libm::sinh)
    }
    fn cosh(self) -> Self {
        self.via_f64(libm::cosh)
    }
    fn tanh(self) -> Self {
        self.via_f64(libm::tanh)
    }
    fn asinh(self) -> Self {
        self.via_f64(libm::asinh)
    }
    fn acosh(self) -> Self {
        self.via_f64(libm::acosh)
    }
    fn atanh(self) -> Self {
        self.via_f64(libm::atanh)
    }
    fn log(self, base: Self) -> Self {
        self.via_f64(|x| libm::log(x) / libm::log(base.to_f64()))
    }
    fn log2(self) -> Self {
        self.via_f64(libm::log2)
    }
    fn log10(self) -> Self {
        self.via_f64(libm::log10)
    }
    fn ln(self) -> Self {
        self.via_f64(libm::log)
    }
    fn ln_1p(self) -> Self {
        self.via_f64(libm::log1p)
    }
    /// Exact: the integer square root of bits·2^FRAC, rounded to nearest; negative → NaN.
    fn sqrt(self) -> Self {
        if self.0 < 0 {
            return Self::NAN;
        }
        let n = (self.0 as u128) << FRAC;
        let r = n.isqrt();
        // round to nearest: (r + ½)² = r² + r + ¼, so round up iff n − r² > r
        let r = if n - r * r > r { r + 1 } else { r };
        Fix(r as i64) // ≤ 2^62.5 < 2^63: in range
    }
    fn exp(self) -> Self {
        self.via_f64(libm::exp)
    }
    fn exp2(self) -> Self {
        self.via_f64(libm::exp2)
    }
    fn exp_m1(self) -> Self {
        self.via_f64(libm::expm1)
    }
    fn powi(self, n: i32) -> Self {
        self.via_f64(|x| libm::pow(x, n as f64))
    }
    fn powf(self, n: Self) -> Self {
        self.via_f64(|x| libm::pow(x, n.to_f64()))
    }
    fn powc(self, n: Self) -> Self {
        self.powf(n)
    }
    fn cbrt(self) -> Self {
        self.via_f64(libm::cbrt)
    }
    #[inline(always)]
    fn is_finite(&self) -> bool {
        self.0 != NAN_BITS
    }
    fn try_sqrt(self) -> Option<Self> {
        (self.0 >= 0).then(|| self.sqrt())
    }
}

impl<const FRAC: u32> simba::scalar::RealField for Fix<FRAC> {
    fn is_sign_positive(&self) -> bool {
        self.0 >= 0
    }
    fn is_sign_negative(&self) -> bool {
        self.0 < 0
    }
    fn copysign(self, sign: Self) -> Self {
        let a = num_traits::Signed::abs(&self);
        if sign.0 >= 0 { a } else { -a }
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        Ord::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        Ord::min(self, other)
    }
    fn clamp(self, min: Self, max: Self) -> Self {
        if self < min {
            min
        } else if self > max {
            max
        } else {
            self
        }
    }
    fn atan2(self, other: Self) -> Self {
        self.via_f64(|y| libm::atan2(y, other.to_f64()))
    }
    fn min_value() -> Option<Self> {
        Some(Self::MIN)
    }
    fn max_value() -> Option<Self> {
        Some(Self::MAX)
    }
    fn pi() -> Self {
        Self::lit(core::f64::consts::PI)
    }
    fn two_pi() -> Self {
        Self::lit(core::f64::consts::TAU)
    }
    fn frac_pi_2() -> Self {
        Self::lit(core::f64::consts::FRAC_PI_2)
    }
    fn frac_pi_3() -> Self {
        Self::lit(core::f64::consts::FRAC_PI_3)
    }
    fn frac_pi_4() -> Self {
        Self::lit(core::f64::consts::FRAC_PI_4)
    }
    fn frac_pi_6() -> Self {
        Self::lit(core::f64::consts::FRAC_PI_6)
    }
    fn frac_pi_8() -> Self {
        Self::lit(core::f64::consts::FRAC_PI_8)
    }
    fn frac_1_pi() -> Self {
        Self::lit(core::f64::consts::FRAC_1_PI)
    }
    fn frac_2_pi() -> Self {
        Self::lit(core::f64::consts::FRAC_2_PI)
    }
    fn frac_2_sqrt_pi() -> Self {
        Self::lit(core::f64::consts::FRAC_2_SQRT_PI)
    }
    fn e() -> Self {
        Self::lit(core::f64::consts::E)
    }
    fn log2_e() -> Self {
        Self::lit(core::f64::consts::LOG2_E)
    }
    fn log10_e() -> Self {
        Self::lit(core::f64::consts::LOG10_E)
    }
    fn ln_2() -> Self {
        Self::lit(core::f64::consts::LN_2)
    }
    fn ln_10() -> Self {
        Self::lit(core::f64::consts::LN_10)
    }
}

impl<const FRAC: u32> Real for Fix<FRAC> {
    const NAME: &'static str = NAMES[FRAC as usize];
    /// The NaN sentinel does not propagate through `−`.
    const IEEE: bool = false;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        Self::saturating_from_f64(x)
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        Fix::to_f64(self)
    }
    /// One LSB (the distance from 1 to the next number).
    #[inline(always)]
    fn eps() -> Self {
        Fix(1)
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use num_traits::Zero;
    use simba::scalar::{ComplexField, RealField};

    type F8 = Fix<8>;

    fn ov<R>(f: impl FnOnce() -> R) -> (R, u64) {
        let b = overflows();
        let r = f();
        (r, overflows() - b)
    }

    #[test]
    fn names_and_constants() {
        assert_eq!(<Q15 as Real>::NAME, "q15");
        assert_eq!(<Q31 as Real>::NAME, "q31");
        assert_eq!(<Q31 as num_traits::One>::one().to_bits(), 1 << 31);
        assert_eq!(Q31::eps().to_f64(), 2f64.powi(-31));
        assert_eq!(Q31::MAX.to_bits(), i64::MAX);
        assert_eq!(Q31::MIN.to_bits(), -i64::MAX);
        assert!((Q31::pi().to_f64() - core::f64::consts::PI).abs() <= 2f64.powi(-32));
    }

    #[test]
    fn lit_rounds_to_nearest_and_saturates_with_a_count() {
        // 0.1 in Q8: 25.6 LSB → 26
        assert_eq!(F8::lit(0.1).to_bits(), 26);
        assert_eq!(F8::lit(-0.1).to_bits(), -26);
        // ties away from zero: 2.5 LSB → 3, −2.5 LSB → −3
        assert_eq!(F8::lit(2.5 / 256.0).to_bits(), 3);
        assert_eq!(F8::lit(-2.5 / 256.0).to_bits(), -3);
        // range of Q31: ±(2^63 − 1)/2^31 ≈ ±4.29e9
        let (v, n) = ov(|| Q31::lit(5e9));
        assert_eq!((v, n), (Q31::MAX, 1));
        let (v, n) = ov(|| Q31::lit(-5e9));
        assert_eq!((v, n), (Q31::MIN, 1));
        let (v, n) = ov(|| Q31::lit(4e9));
        assert_eq!((v.to_f64(), n), (4e9, 0));
        assert_eq!(Q31::checked_from_f64(5e9), None);
        assert_eq!(Q31::checked_from_f64(f64::INFINITY), None);
        assert_eq!(Q31::checked_from_f64(0.75), Some(Q31::from_bits(3 << 29)));
        let (v, n) = ov(|| Q31::lit(f64::NAN));
        assert!(v.is_nan() && !v.is_finite() && v.to_f64().is_nan() && n == 0);
        assert!(!Q31::lit(f64::NEG_INFINITY).is_finite());
        assert!(Q31::MAX.is_finite() && Q31::MIN.is_finite());
    }

    /// Reference product in i128, rounded to nearest with ties to even, by hand.
    fn ref_mul(a: i64, b: i64, frac: u32) -> i128 {
        let p = a as i128 * b as i128;
        let d = 1i128 << frac;
        let q = p.div_euclid(d);
        let r = p.rem_euclid(d);
        if 2 * r > d || (2 * r == d && q % 2 != 0) {
            q + 1
        } else {
            q
        }
    }

    #[test]
    fn products_are_exact_round_to_nearest_even() {
        // by hand in Q8: 3 LSB × 0.5 = 1.5 LSB → 2 (tie, to even); 5 LSB × 0.5 = 2.5 → 2;
        // −3 LSB × 0.5 = −1.5 → −2; 7 LSB × 0.25 = 1.75 → 2; 1 LSB × 0.25 = 0.25 → 0
        let half = F8::lit(0.5);
        let quarter = F8::lit(0.25);
        assert_eq!((F8::from_bits(3) * half).to_bits(), 2);
        assert_eq!((F8::from_bits(5) * half).to_bits(), 2);
        assert_eq!((F8::from_bits(-3) * half).to_bits(), -2);
        assert_eq!((F8::from_bits(7) * quarter).to_bits(), 2);
        assert_eq!((F8::from_bits(1) * quarter).to_bits(), 0);
        // the floor product (for comparison): −3 LSB × 0.5 = −1.5 → −2, 3 × 0.5 → 1
        assert_eq!(F8::from_bits(3).mul_floor(half).to_bits(), 1);
        assert_eq!(F8::from_bits(-1).mul_floor(quarter).to_bits(), -1);
        // against i128 over a deterministic spread of words, Q31
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let a = (x as i64) >> (x % 40);
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let b = (x as i64) >> (20 + x % 40);
            let want = ref_mul(a, b, 31);
            let (got, n) = ov(|| Q31::from_bits(a) * Q31::from_bits(b));
            if want.abs() <= i64::MAX as i128 {
                assert_eq!((got.to_bits() as i128, n), (want, 0), "{a} * {b}");
            } else {
                assert_eq!(n, 1);
                assert_eq!(got, if want > 0 { Q31::MAX } else { Q31::MIN });
            }
        }
    }

    #[test]
    fn sums_saturate_and_count() {
        let (v, n) = ov(|| Q31::MAX + Q31::LSB);
        assert_eq!((v, n), (Q31::MAX, 1));
        let (v, n) = ov(|| Q31::MIN - Q31::LSB);
        assert_eq!((v, n), (Q31::MIN, 1));
        let (v, n) = ov(|| Q31::MAX - Q31::LSB + Q31::LSB);
        assert_eq!((v, n), (Q31::MAX, 0));
        assert_eq!(-Q31::MIN, Q31::MAX);
        let (mut acc, mut n) = (Q31::lit(4e9), 0);
        for _ in 0..3 {
            let (a, k) = ov(|| acc + Q31::lit(1e9));
            acc = a;
            n += k;
        }
        assert_eq!((acc, n), (Q31::MAX, 3));
        let (v, n) = ov(|| Q31::lit(1e5) * Q31::lit(1e5));
        assert_eq!((v, n), (Q31::MAX, 1));
    }

    #[test]
    fn division_rounds_to_nearest_and_guards_zero() {
        // 1/3 in Q8 = 85.33 LSB → 85; 2/3 = 170.67 → 171; −2/3 → −171; 0.5 LSB / 1 → ties away
        let one = F8::lit(1.0);
        assert_eq!((one / F8::lit(3.0)).to_bits(), 85);
        assert_eq!((F8::lit(2.0) / F8::lit(3.0)).to_bits(), 171);
        assert_eq!((F8::lit(-2.0) / F8::lit(3.0)).to_bits(), -171);
        assert_eq!((F8::from_bits(1) / F8::lit(2.0)).to_bits(), 1);
        assert_eq!((F8::from_bits(-1) / F8::lit(2.0)).to_bits(), -1);
        // 1/1e-4: lit(1e-4) = round(214748.3648) = 214748 LSB; 2^62/214748 rounded, in integers
        let d = Q31::lit(1e-4).to_bits();
        assert_eq!(d, 214_748);
        assert_eq!(
            (Q31::lit(1.0) / Q31::lit(1e-4)).to_bits(),
            ((1i64 << 62) + d / 2) / d
        );
        let (v, n) = ov(|| Q31::lit(1.0) / Q31::zero());
        assert_eq!((v, n), (Q31::MAX, 1));
        let (v, n) = ov(|| Q31::lit(-1.0) / Q31::zero());
        assert_eq!((v, n), (Q31::MIN, 1));
        let (v, n) = ov(|| Q31::lit(1e9) / Q31::lit(0.01));
        assert_eq!((v, n), (Q31::MAX, 1));
    }

    #[test]
    fn sqrt_is_exact_integer_root() {
        assert_eq!(Q31::lit(4.0).sqrt().to_f64(), 2.0);
        assert_eq!(Q31::lit(2.25).sqrt().to_f64(), 1.5);
        // √2 in Q31: round(√2·2^31) = 3037000499.976 → 3037000500
        assert_eq!(Q31::lit(2.0).sqrt().to_bits(), 3_037_000_500);
        assert!(Q31::lit(-1.0).sqrt().is_nan());
        assert_eq!(Q31::lit(-1.0).try_sqrt(), None);
        // √MAX: n = (2^63 − 1)·2^31, floor root 140737488355327 with n − r² > r → rounds up
        let n = (i64::MAX as u128) << 31;
        let r = n.isqrt();
        assert_eq!(r, 140_737_488_355_327);
        assert!(n - r * r > r);
        assert_eq!(Q31::MAX.sqrt().to_bits(), 140_737_488_355_328);
    }

    #[test]
    fn rounding_functions() {
        let x = F8::lit(-2.5);
        assert_eq!(x.floor().to_f64(), -3.0);
        assert_eq!(x.ceil().to_f64(), -2.0);
        assert_eq!(x.round().to_f64(), -3.0);
        assert_eq!(x.trunc().to_f64(), -2.0);
        assert_eq!(x.fract().to_f64(), -0.5);
        assert_eq!(F8::lit(2.25).round().to_f64(), 2.0);
        assert_eq!(F8::lit(2.75).ceil().to_f64(), 3.0);
        assert_eq!(F8::lit(3.0).ln().to_f64(), F8::lit(3f64.ln()).to_f64());
    }

    #[test]
    fn nalgebra_works_on_it() {
        use nalgebra::{Matrix2, Vector2};
        let a = Matrix2::new(Q31::lit(2.0), Q31::lit(1.0), Q31::lit(1.0), Q31::lit(3.0));
        let v = Vector2::new(Q31::lit(0.5), Q31::lit(-1.0));
        let w = a * v;
        assert_eq!((w[0].to_f64(), w[1].to_f64()), (0.0, -2.5));
        assert_eq!(v.dot(&v).to_f64(), 1.25);
        let c = a.cholesky().unwrap();
        let l = c.l();
        assert!((l[(0, 0)].to_f64() - 2f64.sqrt()).abs() < 1e-9);
    }

    /// Round-to-nearest products leave a δ integrator unbiased; truncation toward −∞ drifts by
    /// about −½ LSB per sample (the issue's reason for rounding).
    #[test]
    fn truncation_biases_a_delta_integrator_rounding_does_not() {
        // x ← x + T·u with T = 1e-4 and u a deterministic ramp of values whose products are not
        // representable: exact sum known in f64 (errors here are ~1e-10, far above f64's).
        let t = Q31::lit(1e-4);
        let (mut xr, mut xf) = (Q31::zero(), Q31::zero());
        let mut exact = 0.0f64;
        let n = 100_000;
        for k in 0..n {
            let u = Q31::lit(((k * 7919) % 1000) as f64 / 1000.0 - 0.4995);
            exact += t.to_f64() * u.to_f64();
            xr += t * u;
            xf += t.mul_floor(u);
        }
        let lsb = Q31::eps().to_f64();
        let err_round = (xr.to_f64() - exact) / lsb;
        let err_floor = (xf.to_f64() - exact) / lsb;
        // floor: each product loses U[0, 1) LSB, mean ½ → about −n/2 LSB
        assert!(err_floor < -0.4 * n as f64, "floor drift {err_floor} LSB");
        // nearest: each error in [−½, ½], mean 0 → a random walk of ~√(n/12) ≈ 91 LSB; bound 10σ
        assert!(
            err_round.abs() < 10.0 * (n as f64 / 12.0).sqrt(),
            "round drift {err_round} LSB"
        );
    }

    #[test]
    fn counters_are_per_thread() {
        let before = overflows();
        std::thread::spawn(|| {
            let _ = Q31::MAX + Q31::MAX;
            assert_eq!(overflows(), 1);
        })
        .join()
        .unwrap();
        assert_eq!(overflows(), before);
    }
}
