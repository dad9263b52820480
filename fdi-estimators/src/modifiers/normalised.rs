//! Normalised RLS: Γ = γ + μ·φᵀφ.

use alloc::format;

use fdi_traits::{FdiError, PVec, ParamAlloc, Real};
use nalgebra::{DefaultAllocator, Dim};

use crate::modifier::{CovarianceModifier, Setup};

/// Normalised RLS: the normaliser becomes `Γe = Γ + μ·φᵀφ` (SPEC 4.3), with Γ the configured
/// [`gamma`](crate::RlsConfig::gamma). The gain `c·Pφ/(Γe + c·φᵀPφ)` then stays bounded for large
/// regressors (outliers, start-up transients), at the price of slower convergence when φ is large.
///
/// μ ≥ 0 and finite (μ = 0 is plain RLS). Composable with any forgetting: `Chain(Normalised::new(1.0),
/// ExpForgetting::rate(5.0))`.
///
/// Source: Goodwin & Sin, *Adaptive Filtering, Prediction and Control* (1984), normalised
/// least-squares algorithms; Ioannou & Sun, *Robust Adaptive Control* (1996), normalised
/// least squares with m² = 1 + φᵀφ.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalised<T> {
    mu: f64,
    mu_t: T,
}

impl<T: Real> Normalised<T> {
    /// Normalisation weight μ ≥ 0.
    pub fn new(mu: f64) -> Self {
        Normalised {
            mu,
            mu_t: T::lit(mu),
        }
    }

    /// The weight μ.
    pub fn mu(&self) -> f64 {
        self.mu
    }
}

impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for Normalised<T>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    const MODIFIES: bool = false;

    fn bind(&mut self, _setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        if !(self.mu >= 0.0 && self.mu.is_finite()) {
            return Err(FdiError::invalid(
                "mu",
                format!(
                    "the normalisation weight must be finite and >= 0, got {}",
                    self.mu
                ),
            ));
        }
        self.mu_t = T::lit(self.mu);
        Ok(())
    }

    #[inline(always)]
    fn normaliser(&self, gamma: T, phi: &PVec<T, Np>) -> T {
        let mut pp = T::zero();
        for &x in phi.as_slice() {
            pp += x * x;
        }
        gamma + self.mu_t * pp
    }
}
