//! The one scalar trait of the framework.

use core::fmt::Debug;

/// Scalar type of a detector: `f32`, `f64`, or the fixed-point `fixed::Fix<FRAC>` (`Q15`, `Q31`;
/// feature `fixed`).
///
/// It is nalgebra's [`RealField`](nalgebra::RealField) plus a handful of conversions. There is
/// deliberately no `num_traits::Float` beside it: both traits define `sqrt`, `abs`, `max`, … and the
/// calls would become ambiguous.
///
/// Literals and configuration values enter generic code through [`Real::lit`]; reports, errors and
/// statrs quantiles leave it through [`Real::to_f64`].
///
/// ```
/// use fdi_traits::Real;
/// fn half<T: Real>(x: T) -> T { x * T::lit(0.5) }
/// assert_eq!(half(3.0_f32), 1.5);
/// assert_eq!(<f64 as Real>::NAME, "f64");
/// assert!(<f32 as Real>::eps() > <f64 as Real>::eps() as f32);
/// ```
pub trait Real: nalgebra::RealField + Copy + Send + Sync + Debug + 'static {
    /// `"f32"` or `"f64"`: used in bench ids, CSV headers and reports.
    const NAME: &'static str;
    /// Converts an `f64` literal or configuration value (rounding to nearest).
    fn lit(x: f64) -> Self;
    /// Converts to `f64` (exact for `f32` and `f64`).
    fn to_f64(self) -> f64;
    /// Unit roundoff scale: the machine epsilon (distance from 1 to the next larger number).
    fn eps() -> Self;
    /// Whether the type is an IEEE 754 binary float (`f32`, `f64`): then `x − x` is `+0` for
    /// every finite `x` and NaN for ±∞ and NaN, which the guards' bulk finiteness test
    /// ([`finite_mask_of`](crate::arith::finite_mask_of)) relies on. `false` for the fixed-point
    /// scalar, whose NaN is a sentinel that subtraction does not propagate. Required, so that a
    /// new scalar has to say which it is.
    const IEEE: bool;
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    const IEEE: bool = true;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn eps() -> Self {
        f32::EPSILON
    }
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    const IEEE: bool = true;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn eps() -> Self {
        f64::EPSILON
    }
}

/// Writes the first `min(dst.len(), src.len())` values of `src` into `dst` as f64 values — the
/// per-sample copy of short vectors (φ, θ̂, model parameters) into the f64 views observers read.
///
/// Lengths up to 8 take a copy of fixed length: a loop over slices of run-time length is turned
/// into a call of libc's `memcpy` when `T` is f64, and for 3 or 4 values the call costs more than
/// the copy (measured on the default Monte Carlo study: three such calls per run-sample were ≈ 9 %
/// of the lock-step engine's time, docs/numerics.md). Longer vectors take the plain loop.
///
/// ```
/// let mut out = [0.0; 3];
/// fdi_traits::real::copy_to_f64(&mut out, &[1.5_f32, -2.0, 0.25, 9.0]);
/// assert_eq!(out, [1.5, -2.0, 0.25]);
/// let mut long = [0.0; 10];
/// fdi_traits::real::copy_to_f64(&mut long[..9], &[3.0_f64; 12]);
/// assert_eq!(long, [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 0.0]);
/// ```
#[inline(always)]
pub fn copy_to_f64<T: Real>(dst: &mut [f64], src: &[T]) {
    #[inline(always)]
    fn fixed<T: Real, const N: usize>(dst: &mut [f64], src: &[T]) {
        if let (Some(d), Some(s)) = (dst.get_mut(..N), src.get(..N)) {
            for i in 0..N {
                d[i] = s[i].to_f64();
            }
        }
    }
    match dst.len().min(src.len()) {
        0 => {}
        1 => fixed::<T, 1>(dst, src),
        2 => fixed::<T, 2>(dst, src),
        3 => fixed::<T, 3>(dst, src),
        4 => fixed::<T, 4>(dst, src),
        5 => fixed::<T, 5>(dst, src),
        6 => fixed::<T, 6>(dst, src),
        7 => fixed::<T, 7>(dst, src),
        8 => fixed::<T, 8>(dst, src),
        _ => {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = s.to_f64();
            }
        }
    }
}
