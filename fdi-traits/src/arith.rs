//! The arithmetic-only scalar of the per-sample kernels: one value ([`Real`]) or `W` values in
//! lock-step ([`Lanes`]), one code path (issue 13).
//!
//! A kernel written over [`Arith`] uses only `+ − × ÷`, negation and [`Arith::sqrt_ieee`] — the
//! correctly rounded IEEE operations — plus lane masks for its branches ([`Arith::finite_mask`],
//! [`Arith::select`]). Every [`Real`] is an [`Arith`] of width 1 (a blanket impl), so the scalar
//! engine calls exactly the code the lane engine calls; [`Lanes<T, W>`] applies each operation to
//! each of its `W` lanes independently, in the same order, so lane `i` of a lock-step computation is
//! bit for bit the scalar computation on lane `i`'s inputs. No fused multiply-add appears: Rust never
//! contracts `a * b + c` into an FMA (LLVM's `contract` flag is not set), neither in the scalar path
//! nor in the lanes, whatever the target features enabled at compile time or at run time.
//!
//! ```
//! use fdi_traits::arith::{Arith, Lanes};
//! // one kernel, written once
//! fn axpy<S: Arith>(a: S, x: S, y: S) -> S { a * x + y }
//! let l = axpy(Lanes([1.0_f64, 2.0, 3.0, 4.0]), Lanes::splat(0.5), Lanes([0.1; 4]));
//! for i in 0..4 {
//!     // lane i equals the scalar computation on lane i's inputs, to the bit
//!     assert_eq!(l.lane(i).to_bits(), axpy([1.0, 2.0, 3.0, 4.0][i], 0.5, 0.1_f64).to_bits());
//! }
//! assert_eq!(Lanes([1.0_f64, f64::NAN, 2.0, f64::INFINITY]).finite_mask(), 0b0101);
//! ```

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use crate::Real;

/// A bit mask over lanes: bit `i` is lane `i` (lane widths ≤ 64).
pub type Mask = u64;

/// The arithmetic-only scalar of a per-sample kernel: [`Real`] (width 1) or [`Lanes`] (module docs).
///
/// Method names avoid those of nalgebra's `RealField` (`sqrt`, `is_finite`, …), which every
/// [`Real`] also has, so that generic code with both traits in scope stays unambiguous.
pub trait Arith:
    Copy
    + Send
    + Sync
    + Debug
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// The scalar of one lane.
    type Elem: Real;
    /// Number of lanes (1 for a [`Real`]).
    const WIDTH: usize;
    /// Every lane set to `x`.
    fn splat(x: Self::Elem) -> Self;
    /// Lane `i` (`i < WIDTH`).
    fn lane(self, i: usize) -> Self::Elem;
    /// Sets lane `i` (`i < WIDTH`).
    fn set_lane(&mut self, i: usize, x: Self::Elem);
    /// The correctly rounded square root of every lane (the scalar's own `sqrt`).
    fn sqrt_ieee(self) -> Self;
    /// Bit `i` set iff lane `i` is finite.
    fn finite_mask(self) -> Mask;
    /// Bit `i` set iff lane `i` is `>` the same lane of `other` (false for NaN, like `>`).
    fn gt_mask(self, other: Self) -> Mask;
    /// Bit `i` set iff lane `i` is `>=` the same lane of `other` (false for NaN).
    fn ge_mask(self, other: Self) -> Mask;
    /// Lane `i` of `a` where bit `i` of `mask` is set, else lane `i` of `b`.
    fn select(mask: Mask, a: Self, b: Self) -> Self;
    /// Every lane set to the literal `x` rounded to the lane scalar ([`Real::lit`]).
    #[inline(always)]
    fn splat_lit(x: f64) -> Self {
        Self::splat(<Self::Elem as Real>::lit(x))
    }
    /// The mask with every lane set.
    #[inline(always)]
    fn all() -> Mask {
        if Self::WIDTH >= 64 {
            Mask::MAX
        } else {
            (1 << Self::WIDTH) - 1
        }
    }
    /// True iff every lane is finite.
    #[inline(always)]
    fn all_finite(self) -> bool {
        self.finite_mask() == Self::all()
    }
}

impl<T: Real> Arith for T {
    type Elem = T;
    const WIDTH: usize = 1;
    #[inline(always)]
    fn splat(x: T) -> T {
        x
    }
    #[inline(always)]
    fn lane(self, _i: usize) -> T {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _i: usize, x: T) {
        *self = x;
    }
    #[inline(always)]
    fn sqrt_ieee(self) -> T {
        nalgebra::ComplexField::sqrt(self)
    }
    #[inline(always)]
    fn finite_mask(self) -> Mask {
        Mask::from(nalgebra::ComplexField::is_finite(&self))
    }
    #[inline(always)]
    fn gt_mask(self, other: T) -> Mask {
        Mask::from(self > other)
    }
    #[inline(always)]
    fn ge_mask(self, other: T) -> Mask {
        Mask::from(self >= other)
    }
    #[inline(always)]
    fn select(mask: Mask, a: T, b: T) -> T {
        if mask & 1 != 0 { a } else { b }
    }
}

/// Bit `i` set iff lane `i` of every value of `xs` is finite (every lane for an empty slice): the
/// guards' test of a whole vector or matrix.
///
/// For IEEE floats ([`Real::IEEE`]) it is one pass of arithmetic instead of a test per value:
/// `x − x` is `+0` for a finite `x` and NaN for ±∞ and NaN, a sum of `+0` is `+0` and a NaN stays
/// NaN, so lane `i` of `z = Σ (x − x)` is `+0` exactly when lane `i` of every value is finite.
/// For lanes, the lanes of `z` summing to `+0` gives the common all-finite case with one
/// comparison; otherwise `z ≥ 0` lane by lane gives the mask. The per-value test it replaces is a
/// few integer instructions and a branch per value and lane (measured on the default Monte Carlo
/// study: −5.9 % instructions in the scalar engine, −2.5 % in the lanes engine, docs/numerics.md).
/// The fixed-point scalar tests each value with [`Arith::finite_mask`].
///
/// ```
/// use fdi_traits::arith::{finite_mask_of, Lanes};
/// assert_eq!(finite_mask_of(&[1.0_f64, -0.0, f64::MAX]), 1);
/// assert_eq!(finite_mask_of(&[1.0_f64, f64::NEG_INFINITY]), 0);
/// let v = [Lanes([1.0_f32, 2.0, f32::NAN, 4.0]), Lanes([f32::INFINITY, 0.0, 1.0, -4.0])];
/// assert_eq!(finite_mask_of(&v), 0b1010);
/// assert_eq!(finite_mask_of::<f64>(&[]), 1);
/// ```
#[inline(always)]
#[expect(
    clippy::eq_op,
    reason = "x − x is the finiteness probe, not a mistake for zero"
)]
pub fn finite_mask_of<S: Arith>(xs: &[S]) -> Mask {
    if <S::Elem as Real>::IEEE {
        let zero = S::splat_lit(0.0);
        // Four sums, so that a long slice is not one chain of dependent additions.
        let mut z = [zero; 4];
        let mut quads = xs.chunks_exact(4);
        for q in &mut quads {
            for (zi, &x) in z.iter_mut().zip(q) {
                *zi += x - x;
            }
        }
        for (zi, &x) in z.iter_mut().zip(quads.remainder()) {
            *zi += x - x;
        }
        let z = (z[0] + z[1]) + (z[2] + z[3]);
        if S::WIDTH == 1 {
            return z.ge_mask(zero);
        }
        // Lanes: every lane finite (the common case) when the lanes of z sum to +0.
        let mut t = z.lane(0);
        for i in 1..S::WIDTH {
            t += z.lane(i);
        }
        if t == <S::Elem as Real>::lit(0.0) {
            S::all()
        } else {
            z.ge_mask(zero)
        }
    } else {
        let mut ok = S::all();
        for &x in xs {
            ok &= x.finite_mask();
        }
        ok
    }
}

/// Bit `i` set iff lane `i` of `s` is finite and `≥ 0` (NaN, ±∞ and negative values fail): the
/// certificate `φᵀPφ ≥ 0` of a positive semidefinite P. For IEEE floats the finiteness is the
/// `s − s = +0` test of [`finite_mask_of`].
///
/// ```
/// use fdi_traits::arith::nonnegative_finite_mask;
/// assert_eq!(nonnegative_finite_mask(0.0_f64), 1);
/// assert_eq!(nonnegative_finite_mask(-0.0_f64), 1);
/// assert_eq!(nonnegative_finite_mask(f64::INFINITY), 0);
/// assert_eq!(nonnegative_finite_mask(-1e-300_f64), 0);
/// ```
#[inline(always)]
pub fn nonnegative_finite_mask<S: Arith>(s: S) -> Mask {
    let zero = S::splat_lit(0.0);
    s.ge_mask(zero) & finite_mask_of(core::slice::from_ref(&s))
}

/// `W` values of `T` in lock-step: every operation acts on each lane independently (module docs).
///
/// A plain array, so LLVM vectorises the lane loops with whatever vector width the enclosing
/// function is compiled for (SSE2 on any x86-64, NEON on aarch64, AVX2/AVX-512 inside a function
/// compiled for them at run time); the results do not depend on that width.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
pub struct Lanes<T, const W: usize>(pub [T; W]);

impl<T: Real, const W: usize> Lanes<T, W> {
    /// Every lane set to `x`.
    #[inline(always)]
    pub fn splat(x: T) -> Self {
        Lanes([x; W])
    }

    /// Lane `i`.
    #[inline(always)]
    pub fn lane(self, i: usize) -> T {
        self.0[i]
    }

    /// Bit `i` set iff lane `i` is finite.
    #[inline(always)]
    pub fn finite_mask(self) -> Mask {
        <Self as Arith>::finite_mask(self)
    }
}

macro_rules! lane_binop {
    ($tr:ident, $f:ident, $tra:ident, $fa:ident, $opa:tt) => {
        impl<T: Real, const W: usize> $tr for Lanes<T, W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                let mut out = self.0;
                for (o, r) in out.iter_mut().zip(rhs.0) {
                    *o $opa r;
                }
                Lanes(out)
            }
        }
        impl<T: Real, const W: usize> $tra for Lanes<T, W> {
            #[inline(always)]
            fn $fa(&mut self, rhs: Self) {
                for (o, r) in self.0.iter_mut().zip(rhs.0) {
                    *o $opa r;
                }
            }
        }
    };
}

lane_binop!(Add, add, AddAssign, add_assign, +=);
lane_binop!(Sub, sub, SubAssign, sub_assign, -=);
lane_binop!(Mul, mul, MulAssign, mul_assign, *=);
lane_binop!(Div, div, DivAssign, div_assign, /=);

impl<T: Real, const W: usize> Neg for Lanes<T, W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut out = self.0;
        for o in out.iter_mut() {
            *o = -*o;
        }
        Lanes(out)
    }
}

impl<T: Real, const W: usize> Arith for Lanes<T, W> {
    type Elem = T;
    const WIDTH: usize = W;
    #[inline(always)]
    fn splat(x: T) -> Self {
        Lanes([x; W])
    }
    #[inline(always)]
    fn lane(self, i: usize) -> T {
        self.0[i]
    }
    #[inline(always)]
    fn set_lane(&mut self, i: usize, x: T) {
        self.0[i] = x;
    }
    #[inline(always)]
    fn sqrt_ieee(self) -> Self {
        let mut out = self.0;
        for o in out.iter_mut() {
            *o = nalgebra::ComplexField::sqrt(*o);
        }
        Lanes(out)
    }
    #[inline(always)]
    fn finite_mask(self) -> Mask {
        let mut m = 0;
        for (i, x) in self.0.iter().enumerate() {
            m |= Mask::from(nalgebra::ComplexField::is_finite(x)) << i;
        }
        m
    }
    #[inline(always)]
    fn gt_mask(self, other: Self) -> Mask {
        let mut m = 0;
        for (i, (a, b)) in self.0.iter().zip(other.0.iter()).enumerate() {
            m |= Mask::from(a > b) << i;
        }
        m
    }
    #[inline(always)]
    fn ge_mask(self, other: Self) -> Mask {
        let mut m = 0;
        for (i, (a, b)) in self.0.iter().zip(other.0.iter()).enumerate() {
            m |= Mask::from(a >= b) << i;
        }
        m
    }
    #[inline(always)]
    fn select(mask: Mask, a: Self, b: Self) -> Self {
        let mut out = b.0;
        for (i, (o, x)) in out.iter_mut().zip(a.0).enumerate() {
            if mask >> i & 1 != 0 {
                *o = x;
            }
        }
        Lanes(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kernel<S: Arith>(a: S, b: S, c: S) -> S {
        let mut x = a * b + c;
        x -= a / c;
        x *= -b;
        x /= S::splat(S::Elem::lit(3.0));
        (x * x).sqrt_ieee() + S::select(a.gt_mask(b), a, b)
    }

    #[test]
    fn lanes_equal_the_scalar_lane_by_lane() {
        let a = [0.1, -2.5, 1e300, 7.0, f64::NAN, 3.0, -0.0, 1e-310];
        let b = [0.3, 4.0, 1e10, -7.0, 1.0, f64::INFINITY, 2.0, 5.0];
        let c = [1.7, 1e-5, -3.0, 0.25, 2.0, 1.0, -1.0, 1e-300];
        let l = kernel(Lanes(a), Lanes(b), Lanes(c));
        for i in 0..8 {
            let s = kernel(a[i], b[i], c[i]);
            assert_eq!(l.0[i].to_bits(), s.to_bits(), "lane {i}");
        }
        let l32 = kernel(
            Lanes([0.1_f32, 2.0, 3.0, 4.0]),
            Lanes::splat(0.7),
            Lanes::splat(1.3),
        );
        assert_eq!(
            l32.0[0].to_bits(),
            kernel(0.1_f32, 0.7, 1.3).to_bits(),
            "f32 lanes"
        );
    }

    #[test]
    fn masks() {
        let x = Lanes([1.0, f64::NAN, -1.0, f64::NEG_INFINITY]);
        assert_eq!(x.finite_mask(), 0b0101);
        assert!(!x.all_finite());
        assert_eq!(<Lanes<f64, 4> as Arith>::all(), 0b1111);
        assert_eq!(x.ge_mask(Lanes::splat(-1.0)), 0b0101);
        assert_eq!(x.gt_mask(Lanes::splat(-1.0)), 0b0001);
        let s = Lanes::select(0b0110, Lanes::splat(9.0), Lanes([0.0; 4]));
        assert_eq!(s.0, [0.0, 9.0, 9.0, 0.0]);
        assert_eq!(2.0_f64.finite_mask(), 1);
        assert_eq!(<f64 as Arith>::select(0, 1.0, 2.0), 2.0);
        assert_eq!(<f32 as Arith>::WIDTH, 1);
    }

    /// The bulk tests against the per-value definition (`is_finite` of each value, and `≥ 0`), over
    /// every slice length up to 11 (the four sums and their remainder) with each special value at
    /// each position, for f64, f32, lanes and — where the feature is on — the fixed-point scalar.
    #[test]
    fn bulk_finiteness_is_the_per_value_test() {
        fn check<T: Real>(specials: &[T], fine: &[T]) {
            let finite = |x: &T| nalgebra::ComplexField::is_finite(x);
            for len in 0..=11 {
                for pos in 0..len.max(1) {
                    for &sp in specials.iter().chain(fine) {
                        let xs: alloc::vec::Vec<T> = (0..len)
                            .map(|i| if i == pos { sp } else { fine[i % fine.len()] })
                            .collect();
                        let want = Mask::from(xs.iter().all(finite));
                        assert_eq!(finite_mask_of(&xs), want, "{} {xs:?}", T::NAME);
                        // Lanes: the lanes set in `pick` hold `xs`, the others the same slice
                        // without the special value, so every mixed mask occurs.
                        for pick in 0..16_u32 {
                            let lanes: alloc::vec::Vec<Lanes<T, 4>> = (0..len)
                                .map(|i| {
                                    Lanes(core::array::from_fn(|l| {
                                        if pick >> l & 1 == 1 {
                                            xs[i]
                                        } else {
                                            fine[i % fine.len()]
                                        }
                                    }))
                                })
                                .collect();
                            let want_l = (0..4).fold(0, |m, l| {
                                let lane_ok = lanes.iter().all(|v| finite(&v.0[l]));
                                m | Mask::from(lane_ok) << l
                            });
                            assert_eq!(finite_mask_of(&lanes), want_l, "lanes {lanes:?}");
                        }
                    }
                }
            }
            for &x in specials.iter().chain(fine) {
                let want = Mask::from(finite(&x) && x >= T::zero());
                assert_eq!(nonnegative_finite_mask(x), want, "{} {x:?}", T::NAME);
            }
        }
        check(
            &[f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY],
            &[
                0.0,
                -0.0,
                1.0,
                -2.5,
                f64::MAX,
                f64::MIN,
                5e-324,
                -5e-324,
                1e-308,
                f64::EPSILON,
            ],
        );
        check(
            &[f32::NAN, f32::INFINITY, f32::NEG_INFINITY],
            &[0.0, -0.0, 1.0, f32::MAX, f32::MIN, 1e-45, -1e-45, 3.0],
        );
        #[cfg(feature = "fixed")]
        {
            use crate::fixed::{Q15, Q31};
            // The sentinel NaN, which `−` does not propagate (why `IEEE` is false for it).
            let nan = Q31::lit(f64::NAN);
            assert!(!nalgebra::ComplexField::is_finite(&nan));
            assert!(nalgebra::ComplexField::is_finite(&(nan - nan)));
            let q = |x: f64| Q31::lit(x);
            check(&[nan], &[q(0.0), q(0.5), q(-1.0), q(0.999), q(-0.25)]);
            let q = |x: f64| Q15::lit(x);
            check(&[Q15::lit(f64::NAN)], &[q(0.0), q(0.5), q(-1.0), q(0.25)]);
        }
    }
}
