//! Recursive extended least squares (RELS) with an ARMAX-type noise model: the regression
//! y(k) = φ(k)ᵀθ + v(k) with a moving-average equation error v(k) = e(k) + c1 e(k−1) + … + c_nc e(k−nc),
//! e white. The regressor is extended with the past a-posteriori residuals ê, which stand in for
//! the unknown e:
//!
//! ```text
//! φₑ(k) = [φ(k); ê(k−1); …; ê(k−nc)],   θₑ = [θ; c1; …; c_nc]
//! ε(k)  = y(k) − φₑ(k)ᵀθ̂ₑ(k−1)           (reported a-priori residual)
//! (θ̂ₑ, P) ← the RLS update with φₑ (kernel of crate::iv with ζ = φₑ: SPEC 4.1 delta form with
//!            forgetting rate λ, or SPEC 4.2 shift form)
//! ê(k)  = y(k) − φₑ(k)ᵀθ̂ₑ(k)              (a-posteriori residual, pushed into the history)
//! ```
//! (Ljung, *System Identification*, 2nd ed., §11.4 "pseudolinear regressions"; MATLAB's
//! `recursiveARMAX`.) The structure's φ is unchanged; the noise part lives in the estimator, so it
//! needs nothing beyond (φ, y). θ̂ and the covariance reported are the structure's block (first n
//! entries); P(0) of the noise block is `pc0`·I. No per-sample allocation (buffers sized in `new`).
//!
//! Consistency requires that the equation error *is* such a moving average; with a state-variable
//! filter structure and coloured measurement noise it is only approximately one (docs/numerics.md
//! measures what that leaves).

use alloc::borrow::Cow;
use alloc::format;
use alloc::vec;
use alloc::vec::Vec;
use core::marker::PhantomData;

use fdi_traits::{
    Estimator, FdiError, GuardCounters, Innovation, PMat, PVec, ParamAlloc, Real, Regression,
};
use nalgebra::{DefaultAllocator, Dim};

use crate::form::RlsForm;
use crate::iv::{Kernel, KernelSettings};

/// Largest noise-model order accepted.
pub const MAX_NOISE_ORDER: usize = 32;

/// Configuration of [`Els`] (delta-form numbers).
#[derive(Clone, Debug, PartialEq)]
pub struct ElsConfig {
    /// Sampling period T, s.
    pub dt: f64,
    /// Γ > 0 of the delta form.
    pub gamma: f64,
    /// Forgetting rate λ, s⁻¹ (0 ≤ λT < 1).
    pub lambda: f64,
    /// P(0) of the structure's parameters, column-major n × n, delta form.
    pub p0: Vec<f64>,
    /// Noise-model order nc (1 … [`MAX_NOISE_ORDER`]).
    pub order: usize,
    /// P(0) of the noise coefficients: pc0·I (delta form; > 0).
    pub pc0: f64,
}

/// Recursive extended least squares (module docs).
#[derive(Clone, Debug)]
pub struct Els<T: Real, Np: Dim, F: RlsForm>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    kernel: Kernel<T>,
    n: usize,
    theta: PVec<T, Np>,
    cov: PMat<T, Np>,
    /// φₑ buffer: φ then the residual history ê(k−1), …, ê(k−nc).
    phi: Vec<T>,
    hist: Vec<T>,
    counters: GuardCounters,
    _form: PhantomData<F>,
}

impl<T: Real, Np: Dim, F: RlsForm> Els<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Validates `cfg` (errors name the field) for parameter dimension `np`.
    pub fn new(cfg: &ElsConfig, np: Np) -> Result<Self, FdiError> {
        let n = np.value();
        if cfg.p0.len() != n * n {
            return Err(FdiError::DimensionMismatch {
                what: "ELS P(0)",
                expected: n * n,
                found: cfg.p0.len(),
            });
        }
        if !(1..=MAX_NOISE_ORDER).contains(&cfg.order) {
            return Err(FdiError::invalid(
                "order",
                format!(
                    "the noise-model order must be 1 … {MAX_NOISE_ORDER}, got {}",
                    cfg.order
                ),
            ));
        }
        if !(cfg.pc0.is_finite() && cfg.pc0 > 0.0) {
            return Err(FdiError::invalid(
                "pc0",
                format!("must be finite and > 0, got {}", cfg.pc0),
            ));
        }
        let m = n + cfg.order;
        let mut p0 = vec![0.0; m * m];
        for j in 0..n {
            for i in 0..n {
                p0[j * m + i] = cfg.p0[j * n + i];
            }
        }
        for i in n..m {
            p0[i * m + i] = cfg.pc0;
        }
        let kernel = Kernel::new::<F>(
            KernelSettings {
                dt: cfg.dt,
                gamma: cfg.gamma,
                lambda: cfg.lambda,
            },
            &p0,
        )?;
        let mut els = Els {
            kernel,
            n,
            theta: PVec::<T, Np>::zeros_generic(np, nalgebra::U1),
            cov: PMat::<T, Np>::zeros_generic(np, np),
            phi: vec![T::zero(); m],
            hist: vec![T::zero(); cfg.order],
            counters: GuardCounters::default(),
            _form: PhantomData,
        };
        els.publish();
        Ok(els)
    }

    /// The noise-model coefficients ĉ1 … ĉ_nc.
    pub fn noise_coefficients(&self) -> &[T] {
        &self.kernel.theta[self.n..]
    }

    fn publish(&mut self) {
        for (o, t) in self.theta.iter_mut().zip(&self.kernel.theta) {
            *o = *t;
        }
        self.kernel.sym_block(self.n, self.cov.as_mut_slice());
    }
}

impl<T: Real, Np: Dim, F: RlsForm> Estimator for Els<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
    PVec<T, Np>: Send,
{
    type T = T;
    type Np = Np;

    fn update(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, FdiError> {
        let n = self.n;
        for (o, x) in self.phi[..n].iter_mut().zip(reg.phi.iter()) {
            *o = *x;
        }
        self.phi[n..].copy_from_slice(&self.hist);
        let (eps, den) = {
            let (phi, kernel) = (&self.phi, &mut self.kernel);
            match kernel.update(reg.k, phi, phi, reg.y) {
                Ok(x) => x,
                Err(e) => {
                    if matches!(e, FdiError::NonFinite { .. }) {
                        self.counters.rejected_non_finite += 1;
                    }
                    return Err(e);
                }
            }
        };
        let mut post = reg.y;
        for (t, x) in self.kernel.theta.iter().zip(&self.phi) {
            post -= *t * *x;
        }
        // Shift the history: ê(k) becomes the newest entry.
        self.hist.rotate_right(1);
        self.hist[0] = post;
        self.counters.updates += 1;
        self.publish();
        Ok(Innovation {
            k: reg.k,
            error: eps,
            scale: den,
        })
    }

    fn theta(&self) -> &PVec<T, Np> {
        &self.theta
    }

    fn covariance(&self) -> Cow<'_, PMat<T, Np>> {
        Cow::Borrowed(&self.cov)
    }

    fn reset(&mut self) {
        self.kernel.reset();
        self.hist.iter_mut().for_each(|x| *x = T::zero());
        self.counters = GuardCounters::default();
        self.publish();
    }

    fn counters(&self) -> GuardCounters {
        self.counters
    }
}
