//! Parameter-change test (SPEC 5, beyond the paper): Mahalanobis distance of θ̂(k) from its
//! reference value, using the estimator's P and the residual variance σ̂².

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::{Bounds, Decision, FdiError, Observation, Real, ResidualTest};

use crate::common::{
    NanGuard, NanPolicy, Threshold, check_alpha, check_nan, check_positive, sqrt64,
};
use crate::window::resolve_bounds;

/// Where θ_ref and σ² come from.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamReference {
    /// Known θ_ref (length `n_params`) and residual standard deviation σ.
    Known {
        /// θ_ref.
        theta: Vec<f64>,
        /// σ (> 0).
        sigma: f64,
    },
    /// From the first `len` valid samples with `k ≥ start`: θ_ref is the mean of θ̂ over them, σ̂² the
    /// mean of ε²/scale (the innovation normalised by the estimator's a-priori factor, i.e. the
    /// equation-error variance estimate), P_ref the covariance at the last of them.
    Window {
        /// First sample index.
        start: u64,
        /// Number of valid samples (≥ 2).
        len: usize,
    },
}

impl Default for ParamReference {
    /// SPEC 7: samples 5000..10000.
    fn default() -> Self {
        ParamReference::Window {
            start: 5000,
            len: 5000,
        }
    }
}

/// Configuration of [`ParameterChange`].
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterChangeConfig {
    /// Number of parameters p (length of θ̂; P is p × p). Default 3 (`paper2`).
    pub n_params: usize,
    /// α for the nominal χ²_p(1 − α) threshold (default 0.01).
    pub alpha: f64,
    /// θ_ref and σ².
    pub reference: ParamReference,
    /// c in Cov(θ̂) ≈ c·σ̂²·P (default 1: shift-form RLS with unit normaliser). With forgetting or a
    /// delta-form P the relation is only approximate (research note A4): calibrate.
    pub covariance_scale: f64,
    /// Use P(k) + P_ref instead of P(k) (θ_ref is itself an estimate; default `false`).
    pub add_reference_covariance: bool,
    /// Nominal (χ²_p) or calibrated bounds.
    pub threshold: Threshold,
    /// Invalid samples (non-finite ε, θ̂ or P, missing P, wrong lengths, P not positive definite).
    pub nan: NanPolicy,
}

impl Default for ParameterChangeConfig {
    fn default() -> Self {
        ParameterChangeConfig {
            n_params: 3,
            alpha: 0.01,
            reference: ParamReference::default(),
            covariance_scale: 1.0,
            add_reference_covariance: false,
            threshold: Threshold::Nominal,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Parameter-change test: d²(k) = (θ̂(k) − θ_ref)ᵀ [c σ̂² P(k)]⁻¹ (θ̂(k) − θ_ref), H0: d² ~ χ²(p);
/// alarm when d² > χ²_p(1 − α). Reads `Observation::theta` and `Observation::covariance`
/// (column-major p × p), so [`ResidualTest::needs_covariance`] is `true`.
///
/// The p × p Cholesky factorisation runs in f64 in a buffer preallocated at construction (the
/// inputs are the detector's T values converted exactly); O(p³) per sample, p is small.
///
/// ```
/// use fdi_tests::{ParamReference, ParameterChange, ParameterChangeConfig};
/// use fdi_traits::{Innovation, Observation, ResidualTest};
/// let mut t = ParameterChange::<f64>::new(ParameterChangeConfig {
///     n_params: 2,
///     reference: ParamReference::Known { theta: vec![1.0, 2.0], sigma: 0.5 },
///     ..Default::default()
/// }).unwrap();
/// let p = [4.0, 0.0, 0.0, 1.0];            // diag(4, 1), column-major
/// let obs = Observation { innovation: Innovation::residual(0, 0.1), theta: &[2.0, 2.5],
///                         covariance: Some(&p) };
/// // D = (1, 0.5), C = 0.25·P = diag(1, 0.25): d² = 1 + 1 = 2
/// assert!((t.update(&obs).statistic().unwrap() - 2.0).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct ParameterChange<T: Real> {
    cfg: ParameterChangeConfig,
    bounds: Bounds,
    nan: NanGuard,
    p: usize,
    /// θ_ref (or its running sum during the reference), length p.
    theta_ref: Vec<f64>,
    /// P_ref, p × p column-major.
    p_ref: Vec<f64>,
    /// Cholesky workspace, p × p.
    work: Vec<f64>,
    /// Difference / solve workspace, length p.
    diff: Vec<f64>,
    sigma2: f64,
    /// Reference samples accumulated so far; `None` once the reference is complete.
    filling: Option<usize>,
    sum_e2: f64,
    _t: core::marker::PhantomData<fn() -> T>,
}

impl<T: Real> ParameterChange<T> {
    /// Validates `cfg`, computes the threshold and preallocates the workspaces.
    pub fn new(cfg: ParameterChangeConfig) -> Result<Self, FdiError> {
        let p = cfg.n_params;
        if p == 0 {
            return Err(FdiError::invalid("n_params", "need at least one parameter"));
        }
        check_alpha(cfg.alpha)?;
        check_positive("covariance_scale", cfg.covariance_scale)?;
        check_nan(&cfg.nan)?;
        match &cfg.reference {
            ParamReference::Known { theta, sigma } => {
                if theta.len() != p {
                    return Err(FdiError::DimensionMismatch {
                        what: "reference.theta",
                        expected: p,
                        found: theta.len(),
                    });
                }
                if theta.iter().any(|v| !v.is_finite()) {
                    return Err(FdiError::invalid(
                        "reference.theta",
                        "reference parameters must be finite",
                    ));
                }
                check_positive("reference.sigma", *sigma)?;
            }
            ParamReference::Window { len, .. } => {
                if *len < 2 {
                    return Err(FdiError::invalid(
                        "reference.len",
                        format!("reference window needs >= 2 samples, got {len}"),
                    ));
                }
            }
        }
        let bounds = resolve_bounds(&cfg.threshold, || {
            #[cfg(feature = "std")]
            {
                Ok(Bounds::upper(crate::quantiles::chi_squared_upper(
                    p as f64, cfg.alpha,
                )?))
            }
            #[cfg(not(feature = "std"))]
            Err(crate::common::nominal_unavailable())
        })?;
        let mut t = ParameterChange {
            bounds,
            nan: NanGuard::new(cfg.nan),
            p,
            theta_ref: vec![0.0; p],
            p_ref: vec![0.0; p * p],
            work: vec![0.0; p * p],
            diff: vec![0.0; p],
            sigma2: 0.0,
            filling: None,
            sum_e2: 0.0,
            cfg,
            _t: core::marker::PhantomData,
        };
        t.reset();
        Ok(t)
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &ParameterChangeConfig {
        &self.cfg
    }

    /// θ_ref and σ̂², once the reference is complete.
    pub fn reference(&self) -> Option<(&[f64], f64)> {
        self.filling
            .is_none()
            .then_some((&self.theta_ref[..], self.sigma2))
    }

    /// d² for the current observation, or `None` if C is not positive definite.
    fn distance(&mut self, theta: &[T], cov: &[T]) -> Option<f64> {
        let p = self.p;
        let s = self.cfg.covariance_scale * self.sigma2;
        let add = self.cfg.add_reference_covariance;
        // C = s·(sym(P) [+ P_ref]), lower triangle into `work`, then Cholesky in place.
        for j in 0..p {
            for i in j..p {
                let mut c = 0.5 * (cov[i + j * p].to_f64() + cov[j + i * p].to_f64());
                if add {
                    c += self.p_ref[i + j * p];
                }
                self.work[i + j * p] = s * c;
            }
        }
        for j in 0..p {
            let mut d = self.work[j + j * p];
            for k in 0..j {
                let l = self.work[j + k * p];
                d -= l * l;
            }
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let d = sqrt64(d);
            self.work[j + j * p] = d;
            for i in j + 1..p {
                let mut v = self.work[i + j * p];
                for k in 0..j {
                    v -= self.work[i + k * p] * self.work[j + k * p];
                }
                self.work[i + j * p] = v / d;
            }
        }
        // Forward substitution L y = θ̂ − θ_ref; d² = yᵀy.
        let mut d2 = 0.0;
        for i in 0..p {
            let mut v = theta[i].to_f64() - self.theta_ref[i];
            for k in 0..i {
                v -= self.work[i + k * p] * self.diff[k];
            }
            let y = v / self.work[i + i * p];
            self.diff[i] = y;
            d2 += y * y;
        }
        d2.is_finite().then_some(d2)
    }
}

impl<T: Real> ResidualTest<T> for ParameterChange<T> {
    fn name(&self) -> &str {
        "param_change"
    }

    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let p = self.p;
        let inn = &obs.innovation;
        let cov = match obs.covariance {
            Some(c) if c.len() == p * p => c,
            _ => return self.nan.invalid(),
        };
        if obs.theta.len() != p
            || !inn.error.is_finite()
            || obs.theta.iter().any(|v| !v.is_finite())
            || cov.iter().any(|v| !v.is_finite())
        {
            return self.nan.invalid();
        }
        if let Some(n) = self.filling {
            let ParamReference::Window { start, len } = self.cfg.reference else {
                return Decision::Warmup;
            };
            if inn.k < start {
                self.nan.valid();
                return Decision::Warmup;
            }
            let scale = inn.scale.to_f64();
            if !(scale.is_finite() && scale > 0.0) {
                return self.nan.invalid();
            }
            self.nan.valid();
            let e = inn.error.to_f64();
            self.sum_e2 += e * e / scale;
            for (r, t) in self.theta_ref.iter_mut().zip(obs.theta.iter()) {
                *r += t.to_f64();
            }
            let n = n + 1;
            if n < len {
                self.filling = Some(n);
                return Decision::Warmup;
            }
            let inv = 1.0 / n as f64;
            for r in self.theta_ref.iter_mut() {
                *r *= inv;
            }
            self.sigma2 = self.sum_e2 * inv;
            for (d, c) in self.p_ref.iter_mut().zip(cov.iter()) {
                *d = c.to_f64();
            }
            self.filling = None;
            return Decision::Warmup;
        }
        match self.distance(obs.theta, cov) {
            Some(d2) => {
                self.nan.valid();
                Decision::classify(d2, self.bounds)
            }
            None => self.nan.invalid(),
        }
    }

    fn reset(&mut self) {
        self.nan = NanGuard::new(self.cfg.nan);
        self.sum_e2 = 0.0;
        self.p_ref.iter_mut().for_each(|v| *v = 0.0);
        match &self.cfg.reference {
            ParamReference::Known { theta, sigma } => {
                self.theta_ref.copy_from_slice(theta);
                self.sigma2 = sigma * sigma;
                self.filling = None;
            }
            ParamReference::Window { .. } => {
                self.theta_ref.iter_mut().for_each(|v| *v = 0.0);
                self.sigma2 = 0.0;
                self.filling = Some(0);
            }
        }
    }

    fn needs_covariance(&self) -> bool {
        true
    }
}
