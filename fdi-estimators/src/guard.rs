//! The regression guard shared by [`Rls`](crate::Rls) and [`UdRls`](crate::UdRls): the input
//! checks, the positive-definiteness policy loop and its counters, defined once.
//!
//! An estimator implements [`Guarded`] (its dimension, counters, policy, one update attempt that
//! commits only on success, and how to restore P(0)); [`guarded_update`] is then its whole
//! [`Estimator::update`](fdi_traits::Estimator::update):
//!
//! 1. [`check_regression`]: φ of the wrong length → [`FdiError::DimensionMismatch`] (not counted);
//!    φ not finite → [`FdiError::NonFinite`] `"regressor"`, else y not finite →
//!    [`FdiError::NonFinite`] `"output"` (both counted in `rejected_non_finite`). No innovation is
//!    computed for a refused sample and θ̂, P are not touched.
//! 2. The attempt; a [`Failure::Pd`] counts a `pd_losses`, and under [`PdPolicy::Repair`] restores
//!    P(0) (`pd_repairs`) and retries once; otherwise (or if the retry fails too)
//!    [`FdiError::NotPositiveDefinite`] naming [`Guarded::COVARIANCE`], the step and the offending
//!    value. Any other failure is returned unchanged.

use fdi_traits::{FdiError, GuardCounters, Innovation, ParamAlloc, Real, Regression};
use nalgebra::{DefaultAllocator, Dim};

use crate::config::PdPolicy;
use crate::linalg;
use crate::modifier::Activity;

/// Why one update attempt was refused.
pub(crate) enum Failure {
    /// Positive definiteness lost; carries the offending value (pivot, diagonal or φᵀPφ).
    Pd(f64),
    /// Any other error, returned to the caller unchanged.
    Other(FdiError),
}

/// An estimator whose update is driven by [`guarded_update`].
pub(crate) trait Guarded<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// The `what` of [`FdiError::NotPositiveDefinite`] (what lost definiteness).
    const COVARIANCE: &'static str;

    /// The parameter dimension.
    fn dimension(&self) -> usize;

    /// The PD policy of the configuration.
    fn pd_policy(&self) -> PdPolicy;

    /// The guard counters.
    fn counters_mut(&mut self) -> &mut GuardCounters;

    /// One update attempt from the current state, committed only on success (then counted with
    /// [`count_commit`]).
    fn attempt(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, Failure>;

    /// Restores the covariance to P(0) (the repair of [`PdPolicy::Repair`]).
    fn restore_p0(&mut self);
}

/// Checks a regression before any arithmetic: dimension, then φ, then y (first failure wins).
#[inline(always)]
pub(crate) fn check_regression<T: Real, Np: Dim>(
    reg: &Regression<T, Np>,
    n: usize,
    counters: &mut GuardCounters,
) -> Result<(), FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    if reg.phi.len() != n {
        return Err(FdiError::DimensionMismatch {
            what: "regressor phi",
            expected: n,
            found: reg.phi.len(),
        });
    }
    if !linalg::all_finite(reg.phi.as_slice()) {
        counters.rejected_non_finite += 1;
        return Err(FdiError::NonFinite {
            what: "regressor",
            step: reg.k,
        });
    }
    if !reg.y.is_finite() {
        counters.rejected_non_finite += 1;
        return Err(FdiError::NonFinite {
            what: "output",
            step: reg.k,
        });
    }
    Ok(())
}

/// The whole guarded update: input checks, then the attempt under the PD policy.
#[inline(always)]
pub(crate) fn guarded_update<T: Real, Np: Dim, E: Guarded<T, Np>>(
    est: &mut E,
    reg: &Regression<T, Np>,
) -> Result<Innovation<T>, FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let n = est.dimension();
    check_regression(reg, n, est.counters_mut())?;
    // One call site for `attempt`, so it is inlined (and optimised) once.
    let mut repaired = false;
    loop {
        match est.attempt(reg) {
            Ok(innov) => return Ok(innov),
            Err(Failure::Other(e)) => return Err(e),
            Err(Failure::Pd(v)) => {
                est.counters_mut().pd_losses += 1;
                if est.pd_policy() == PdPolicy::Repair && !repaired {
                    est.restore_p0();
                    est.counters_mut().pd_repairs += 1;
                    repaired = true;
                    continue;
                }
                return Err(FdiError::NotPositiveDefinite {
                    what: E::COVARIANCE,
                    step: reg.k,
                    min_diag: v,
                });
            }
        }
    }
}

/// The counters of a committed update: one more `updates`, plus the modifier's activity.
#[inline(always)]
pub(crate) fn count_commit(c: &mut GuardCounters, a: Activity) {
    c.updates += 1;
    c.covariance_resets += a.resets;
    c.bound_activations += a.bound_activations;
}

/// The certificate φᵀPφ ≥ 0 (and finite) of a positive semidefinite P; NaN and +inf fail too.
#[inline(always)]
pub(crate) fn quadratic_form<T: Real>(s: T) -> Result<(), Failure> {
    if fdi_traits::arith::nonnegative_finite_mask(s) == 0 {
        return Err(Failure::Pd(s.to_f64()));
    }
    Ok(())
}

/// The refusal of a θ̂ candidate with a non-finite element: [`FdiError::Diverged`] with the first
/// non-finite value.
#[cold]
pub(crate) fn theta_diverged<T: Real>(candidate: &[T], step: u64) -> Failure {
    let worst = candidate
        .iter()
        .find(|x| !x.is_finite())
        .map_or(f64::NAN, |x| x.to_f64());
    Failure::Other(FdiError::Diverged {
        what: "theta",
        step,
        value: worst,
    })
}
