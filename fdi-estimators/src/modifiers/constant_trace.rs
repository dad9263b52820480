//! Constant-trace covariance modification.

use alloc::format;

use fdi_traits::{FdiError, PMat, ParamAlloc, Real};
use nalgebra::{DefaultAllocator, Dim};

use crate::linalg;
use crate::modifier::{Activity, CovarianceModifier, ModifyCtx, Setup};

/// Constant trace: after every update `P ← c1·P/tr(P) + c2·I`, so tr(P) = c1 + n·c2 for ever. The
/// estimator stays alert (P cannot shrink to zero) and cannot wind up (P cannot grow).
///
/// `trace` = c1 > 0 and `floor` = c2 ≥ 0, both finite. The floor bounds the condition number of P by
/// about c1/c2 + 1 (Goodwin & Sin recommend c1/c2 ≤ 10⁴).
///
/// Source: Goodwin & Sin, *Adaptive Filtering, Prediction and Control* (1984), the constant-trace
/// algorithm.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstantTrace<T> {
    trace: f64,
    floor: f64,
    c1: T,
    c2: T,
}

impl<T: Real> ConstantTrace<T> {
    /// tr(P) held at `trace` + n·`floor`.
    pub fn new(trace: f64, floor: f64) -> Self {
        ConstantTrace {
            trace,
            floor,
            c1: T::lit(trace),
            c2: T::lit(floor),
        }
    }

    /// The trace c1 that P is rescaled to.
    pub fn trace(&self) -> f64 {
        self.trace
    }

    /// The floor c2 added to the diagonal.
    pub fn floor(&self) -> f64 {
        self.floor
    }
}

impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for ConstantTrace<T>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    fn bind(&mut self, _setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        if !(self.trace > 0.0 && self.trace.is_finite() && T::lit(self.trace) > T::zero()) {
            return Err(FdiError::invalid(
                "trace",
                format!("must be finite and > 0, got {}", self.trace),
            ));
        }
        if !(self.floor >= 0.0 && self.floor.is_finite()) {
            return Err(FdiError::invalid(
                "floor",
                format!("must be finite and >= 0, got {}", self.floor),
            ));
        }
        self.c1 = T::lit(self.trace);
        self.c2 = T::lit(self.floor);
        Ok(())
    }

    fn modify(
        &mut self,
        p: &mut PMat<T, Np>,
        ctx: &ModifyCtx<'_, T, Np>,
    ) -> Result<Activity, FdiError> {
        let n = p.nrows();
        let ps = p.as_mut_slice();
        let tr = linalg::trace(ps, n);
        if !(tr > T::zero() && tr.is_finite()) {
            return Err(FdiError::NotPositiveDefinite {
                what: "covariance",
                step: ctx.k,
                min_diag: linalg::min_diag(ps, n).to_f64(),
            });
        }
        let s = self.c1 / tr;
        for x in ps.iter_mut() {
            *x *= s;
        }
        for i in 0..n {
            ps[i * n + i] += self.c2;
        }
        Ok(Activity::NONE)
    }
}
