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
}

impl Real for f32 {
    const NAME: &'static str = "f32";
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
