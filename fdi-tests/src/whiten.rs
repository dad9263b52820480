//! Pre-whitening and adaptive scale of the residual, as wrappers around any residual test.
//!
//! The residual tests' nominal thresholds assume white residuals of constant variance (see
//! [`crate::diagnostics`]). On closed-loop data with coloured measurement noise the RLS innovation
//! is far from white (lag-1 autocorrelations of 0.7–0.9 on real recordings, issue 16) and its
//! variance drifts. Two wrappers, in the style of [`Persistent`](crate::Persistent), change the
//! residual stream a test sees without the test knowing:
//!
//! * [`Whitened`]: an AR(p) model of the residual is fitted on the reference window, and the inner
//!   test sees the one-step prediction error (the AR innovation)
//!   w(k) = (e(k) − μ̂) − Σ_{i=1}^{p} a_i (e(k−i) − μ̂).
//!   **Fit**: Yule–Walker (biased autocovariance, so the Toeplitz matrix is positive semi-definite)
//!   solved by the Levinson–Durbin recursion, which gives every order 0..P in one pass; the order
//!   minimises BIC(p) = n ln σ̂²_p + p ln n (Schwarz 1978) over p ≤ P = min(`max_order`, ⌊n/10⌋).
//!   **Near-singular autocovariance**: the recursion runs at most P steps (no iteration to
//!   convergence) and stops at the first order whose reflection coefficient is not finite or has
//!   |κ| ≥ 1 − 1e-12, or whose prediction-error variance falls below 1e-14 γ̂(0); only the lower
//!   orders are candidates then ([`ArFit::limited_at`] says where it stopped). A constant or
//!   non-finite reference is a typed error of [`fit_ar`]; inside the wrapper (which cannot return an
//!   error) it falls back to order 0, so the inner test sees e − μ̂ and handles the degenerate
//!   reference itself.
//! * [`Scaled`]: r(k) = (e(k) − μ̂)/σ̂(k) with the exponentially weighted variance
//!   σ̂²(k+1) = (1 − β) σ̂²(k) + β (e(k) − μ̂)², β = 1 − 2^{−1/H} for a half-life of H samples
//!   (the weight of a sample halves every H samples), started at the reference variance
//!   σ̂²(k₀) = s²_ref. σ̂(k) uses data up to k − 1 only. It is meant for the **mean** tests (χ², Student,
//!   CUSUM, GLR, Page–Hinkley): a slowly drifting noise variance no longer looks like a fault. A
//!   variance test (Fisher, variance CUSUM) must not be scaled — the scale would track exactly the
//!   variance change it is there to detect — and the application refuses it.
//!
//! ## Timing
//!
//! Both wrappers read the reference window `Reference::Window { start, len }` that the inner test
//! uses (the same `len` valid samples from `start`). While it fills, the wrapper reports
//! `Warmup` (`Invalid` for a missing sample) and keeps the samples (and, for the whitening, the
//! `P` samples before `start`, so the first reference samples have their lags). At the last
//! reference sample it fits, then **replays** the transformed reference samples, with their own
//! sample indices, into the inner test, whose reference is thereby complete at the same sample as
//! without the wrapper; monitoring starts at the same sample too. A replayed sample whose lags are
//! not all available (a run whose reference starts before sample P, a missing sample among the
//! lags) is passed on as missing, so the inner reference extends by that many samples. Composition:
//! `Whitened<Scaled<R>>` whitens first and scales the whitened residual.
//!
//! ## Behaviour under H0
//!
//! On white Gaussian residuals BIC picks order 0 in all but a few per cent of references (then the
//! whitening is e − μ̂, which changes no window test); when it picks p > 0 the p fitted coefficients
//! are O(1/√n) and the size change is O(p/n). The EWMA scale leaves the window tests' size unchanged
//! right after the reference (σ̂ = s_ref there) and, later, changes it by the difference between
//! F(n, N_ref − 1) and F(n, ν) with ν ≈ (2 − β)/β ≈ 2.9 H equivalent samples: negligible for
//! H ≳ N_ref/3. `tests/whiten_size.rs` checks both with Clopper–Pearson intervals.
//!
//! ```
//! use fdi_tests::whiten::{fit_ar, Whitened, WhitenConfig};
//! use fdi_tests::{ChiSquare, ChiSquareConfig, Reference};
//! use fdi_traits::testing::{rng, standard_normal};
//! use fdi_traits::{Observation, ResidualTest};
//! // AR(1), ρ = 0.8
//! let mut r = rng(3);
//! let mut x = 0.0;
//! let e: Vec<f64> = (0..3000).map(|_| { x = 0.8 * x + standard_normal(&mut r); x }).collect();
//! let fit = fit_ar(&e[..2000], 10).unwrap();
//! assert_eq!(fit.order, 1);
//! assert!((fit.coefficients[0] - 0.8).abs() < 0.05);
//! let reference = Reference::Window { start: 10, len: 1000 };
//! let chi2 = ChiSquare::<f64>::new(ChiSquareConfig { window: 50, reference, ..Default::default() })
//!     .unwrap();
//! let mut t = Whitened::new(chi2, WhitenConfig { max_order: 10, reference }).unwrap();
//! for (k, &v) in e.iter().enumerate() {
//!     t.update(&Observation::of_residual(k as u64, v));
//! }
//! assert_eq!(t.fit().unwrap().order, 1);
//! ```

use alloc::format;
use alloc::vec::Vec;

use fdi_traits::{Decision, FdiError, Innovation, Observation, Real, ResidualTest};

use crate::common::Reference;

/// Largest `max_order` accepted.
pub const MAX_AR_ORDER: usize = 64;

/// An AR model of the residual fitted by Yule–Walker / Levinson–Durbin with the order by BIC.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ArFit {
    /// The order chosen, p.
    pub order: usize,
    /// a_1..a_p: e(k) − μ = Σ a_i (e(k−i) − μ) + w(k).
    pub coefficients: Vec<f64>,
    /// μ̂, the sample mean of the fitted samples.
    pub mean: f64,
    /// γ̂(0), the (biased) variance of the fitted samples.
    pub variance: f64,
    /// σ̂²_p, the one-step prediction-error variance of the chosen order.
    pub innovation_variance: f64,
    /// BIC(p) for p = 0, 1, …, the largest order reached.
    pub bic: Vec<f64>,
    /// Samples fitted.
    pub samples: usize,
    /// The largest order allowed, P = min(max_order, ⌊n/10⌋).
    pub max_order: usize,
    /// The order at which the recursion stopped on a near-singular autocovariance (orders ≥ this
    /// were not candidates), if it did.
    pub limited_at: Option<usize>,
}

impl ArFit {
    /// Order 0 about `mean` (no whitening): the fallback of the wrapper.
    pub fn identity(mean: f64) -> Self {
        ArFit {
            order: 0,
            coefficients: Vec::new(),
            mean,
            variance: f64::NAN,
            innovation_variance: f64::NAN,
            bic: Vec::new(),
            samples: 0,
            max_order: 0,
            limited_at: None,
        }
    }

    /// The AR innovation at the last sample of `window` (oldest first, ≥ p + 1 values):
    /// w = (x_last − μ) − Σ a_i (x_{last−i} − μ); NaN if a value it needs is NaN or missing.
    pub fn innovation(&self, window: &[f64]) -> f64 {
        let p = self.order;
        if window.len() < p + 1 {
            return f64::NAN;
        }
        let last = window.len() - 1;
        let mut w = window[last] - self.mean;
        for (i, a) in self.coefficients.iter().enumerate() {
            w -= a * (window[last - 1 - i] - self.mean);
        }
        w
    }

    /// The whitened series of `x` (NaN for missing samples): element k is the innovation at x_k,
    /// NaN for the first p samples and wherever a lag is NaN.
    pub fn whiten(&self, x: &[f64]) -> Vec<f64> {
        (0..x.len()).map(|k| self.innovation(&x[..=k])).collect()
    }
}

/// Fits an AR model to `x` (finite, ≥ 10 samples, not constant) with order ≤ `max_order`
/// (≤ [`MAX_AR_ORDER`]) by BIC; see the module docs.
pub fn fit_ar(x: &[f64], max_order: usize) -> Result<ArFit, FdiError> {
    if max_order > MAX_AR_ORDER {
        return Err(FdiError::invalid(
            "max_order",
            format!("must be ≤ {MAX_AR_ORDER}, got {max_order}"),
        ));
    }
    let n = x.len();
    if n < 10 {
        return Err(FdiError::invalid(
            "residuals",
            format!("an AR fit needs at least 10 samples, got {n}"),
        ));
    }
    if let Some(step) = x.iter().position(|v| !v.is_finite()) {
        return Err(FdiError::NonFinite {
            what: "residual",
            step: step as u64,
        });
    }
    let nf = n as f64;
    let mean = x.iter().sum::<f64>() / nf;
    let big_p = max_order.min(n / 10);
    let gamma: Vec<f64> = (0..=big_p)
        .map(|k| {
            x[k..]
                .iter()
                .zip(x)
                .map(|(a, b)| (a - mean) * (b - mean))
                .sum::<f64>()
                / nf
        })
        .collect();
    let g0 = gamma[0];
    if g0.is_nan() || g0 <= 0.0 {
        return Err(FdiError::invalid(
            "residuals",
            "the reference residuals are constant: no AR model can be fitted",
        ));
    }
    let ln_n = nf.ln();
    let mut bic = Vec::with_capacity(big_p + 1);
    bic.push(nf * g0.ln());
    let mut best = (0usize, Vec::new(), g0);
    let mut a: Vec<f64> = Vec::with_capacity(big_p);
    let mut s2 = g0;
    let mut limited_at = None;
    for p in 1..=big_p {
        let acc: f64 = (1..p).map(|i| a[i - 1] * gamma[p - i]).sum();
        let kappa = (gamma[p] - acc) / s2;
        let next_s2 = s2 * (1.0 - kappa * kappa);
        if !kappa.is_finite()
            || kappa.abs() >= 1.0 - 1e-12
            || next_s2.is_nan()
            || next_s2 <= 1e-14 * g0
        {
            limited_at = Some(p);
            break;
        }
        let prev = a.clone();
        for i in 1..p {
            a[i - 1] = prev[i - 1] - kappa * prev[p - i - 1];
        }
        a.push(kappa);
        s2 = next_s2;
        let b = nf * s2.ln() + p as f64 * ln_n;
        bic.push(b);
        if b < bic[best.0] {
            best = (p, a.clone(), s2);
        }
    }
    Ok(ArFit {
        order: best.0,
        coefficients: best.1,
        mean,
        variance: g0,
        innovation_variance: best.2,
        bic,
        samples: n,
        max_order: big_p,
        limited_at,
    })
}

/// Configuration of [`Whitened`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WhitenConfig {
    /// Largest AR order considered (≤ [`MAX_AR_ORDER`]); 0 disables the whitening (order 0: e − μ̂).
    pub max_order: usize,
    /// The inner test's reference window (must be `Reference::Window`).
    pub reference: Reference,
}

impl Default for WhitenConfig {
    /// Order ≤ 10, the default reference.
    fn default() -> Self {
        WhitenConfig {
            max_order: 10,
            reference: Reference::default(),
        }
    }
}

fn window_of(reference: &Reference, what: &str) -> Result<(u64, usize), FdiError> {
    match *reference {
        Reference::Window { start, len } if len >= 10 => Ok((start, len)),
        Reference::Window { len, .. } => Err(FdiError::invalid(
            "reference.len",
            format!("{what} fits on the reference window, which needs ≥ 10 samples, got {len}"),
        )),
        Reference::Known { .. } => Err(FdiError::invalid(
            "reference",
            format!(
                "{what} needs an estimated reference window (Reference::Window), not a known one"
            ),
        )),
    }
}

/// Collects the reference samples of a wrapper: `pre` samples before `start` (lags), then `len`
/// valid samples from `start`.
#[derive(Clone, Debug)]
struct Collector<T> {
    start: u64,
    len: usize,
    pre: usize,
    buf: Vec<Innovation<T>>,
    valid: usize,
    done: bool,
}

impl<T: Real> Collector<T> {
    fn new(start: u64, len: usize, pre: usize) -> Self {
        Collector {
            start,
            len,
            pre,
            buf: Vec::with_capacity(pre + 2 * len + 16),
            valid: 0,
            done: false,
        }
    }

    /// Keeps `inn`; true when the reference is complete with it.
    fn push(&mut self, inn: Innovation<T>) -> bool {
        if inn.k < self.start {
            if self.pre == 0 {
                return false;
            }
            if self.buf.len() == self.pre {
                self.buf.remove(0);
            }
            self.buf.push(inn);
            return false;
        }
        self.buf.push(inn);
        if inn.is_valid() {
            self.valid += 1;
        }
        self.done = self.valid >= self.len;
        self.done
    }

    /// The valid reference values (k ≥ start) as f64.
    fn reference_values(&self) -> Vec<f64> {
        self.buf
            .iter()
            .filter(|i| i.k >= self.start && i.is_valid())
            .map(|i| i.error.to_f64())
            .collect()
    }

    fn reset(&mut self) {
        self.buf.clear();
        self.valid = 0;
        self.done = false;
    }
}

fn decision_of_missing(obs: &Observation<'_, impl Real>) -> Decision {
    if obs.innovation.is_valid() {
        Decision::Warmup
    } else {
        Decision::Invalid
    }
}

/// Feeds the inner test the residual `w` in place of the observation's error.
fn feed<T: Real, R: ResidualTest<T>>(inner: &mut R, obs: &Observation<'_, T>, w: f64) -> Decision {
    let mut o = *obs;
    o.innovation.error = T::lit(w);
    inner.update(&o)
}

/// Wraps a residual test: it sees the AR innovation of the residual, the AR model fitted on its
/// reference window (see the module docs for the fit and the timing). The name is the inner
/// test's.
#[derive(Clone, Debug)]
pub struct Whitened<T, R> {
    inner: R,
    cfg: WhitenConfig,
    col: Collector<T>,
    fit: Option<ArFit>,
    /// The last p raw residuals (oldest first), NaN for missing ones.
    hist: Vec<f64>,
}

impl<T: Real, R: ResidualTest<T>> Whitened<T, R> {
    /// Wraps `inner`; `cfg.reference` must be the inner test's reference window.
    pub fn new(inner: R, cfg: WhitenConfig) -> Result<Self, FdiError> {
        if cfg.max_order > MAX_AR_ORDER {
            return Err(FdiError::invalid(
                "max_order",
                format!("must be ≤ {MAX_AR_ORDER}, got {}", cfg.max_order),
            ));
        }
        let (start, len) = window_of(&cfg.reference, "whitening")?;
        Ok(Whitened {
            inner,
            cfg,
            col: Collector::new(start, len, cfg.max_order),
            fit: None,
            hist: Vec::with_capacity(cfg.max_order + 1),
        })
    }

    /// The AR model, once the reference is complete.
    pub fn fit(&self) -> Option<&ArFit> {
        self.fit.as_ref()
    }

    /// The wrapped test.
    pub fn inner(&self) -> &R {
        &self.inner
    }

    fn finish_reference(&mut self) -> Decision {
        let values = self.col.reference_values();
        let fit = fit_ar(&values, self.cfg.max_order).unwrap_or_else(|_| {
            let m = if values.is_empty() {
                0.0
            } else {
                values.iter().sum::<f64>() / values.len() as f64
            };
            ArFit::identity(if m.is_finite() { m } else { 0.0 })
        });
        let raw: Vec<f64> = self.col.buf.iter().map(|i| i.error.to_f64()).collect();
        let mut last = Decision::Warmup;
        for (j, inn) in self.col.buf.iter().enumerate() {
            if inn.k < self.col.start {
                continue;
            }
            let w = fit.innovation(&raw[..=j]);
            let o = Observation::of_innovation(Innovation {
                error: T::lit(w),
                ..*inn
            });
            last = self.inner.update(&o);
        }
        let p = fit.order;
        self.hist.clear();
        self.hist
            .extend_from_slice(&raw[raw.len().saturating_sub(p)..]);
        self.fit = Some(fit);
        last
    }
}

impl<T: Real, R: ResidualTest<T>> ResidualTest<T> for Whitened<T, R> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let Some(fit) = &self.fit else {
            if self.col.push(obs.innovation) {
                return self.finish_reference();
            }
            return decision_of_missing(obs);
        };
        let e = obs.innovation.error.to_f64();
        let p = fit.order;
        // w = (e − μ) − Σ a_i (e(k−i) − μ), lags from hist (oldest first)
        let mut w = e - fit.mean;
        for (i, a) in fit.coefficients.iter().enumerate() {
            w -= a * (self.hist[p - 1 - i] - fit.mean);
        }
        if p > 0 {
            self.hist.remove(0);
            self.hist.push(e);
        }
        let w = if e.is_finite() { w } else { f64::NAN };
        feed(&mut self.inner, obs, w)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.col.reset();
        self.fit = None;
        self.hist.clear();
    }

    fn needs_covariance(&self) -> bool {
        self.inner.needs_covariance()
    }
}

/// Configuration of [`Scaled`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleConfig {
    /// Half-life H of the EWMA variance, in samples (> 0): β = 1 − 2^{−1/H}.
    pub half_life: f64,
    /// The inner test's reference window (must be `Reference::Window`).
    pub reference: Reference,
}

impl ScaleConfig {
    /// β = 1 − 2^{−1/H}.
    pub fn beta(&self) -> f64 {
        -(-core::f64::consts::LN_2 / self.half_life).exp_m1()
    }
}

/// The adaptive scale as a plain recursion (module docs): started from the reference values, each
/// [`EwmaScale::next`] returns r(k) = (e(k) − μ̂)/σ̂(k) and then updates σ̂². The one
/// implementation, used by [`Scaled`] and by whoever must reproduce the residual a scaled test
/// sees (the application's residual diagnostics).
///
/// ```
/// use fdi_tests::whiten::EwmaScale;
/// // reference (1, 3): μ̂ = 2, s² = 2; half-life 1 sample: β = 1/2
/// let mut s = EwmaScale::from_reference(&[1.0, 3.0], 0.5);
/// assert_eq!(s.next(4.0), 2.0 / 2f64.sqrt());   // (4 − 2)/√2, then σ̂² = (2 + 4)/2 = 3
/// assert_eq!(s.mean_sigma(), (2.0, 3f64.sqrt()));
/// assert!(s.next(f64::NAN).is_nan());           // a missing sample: no update
/// assert_eq!(s.mean_sigma(), (2.0, 3f64.sqrt()));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EwmaScale {
    mean: f64,
    var: f64,
    beta: f64,
}

impl EwmaScale {
    /// Starts at the reference's mean μ̂ and sample variance s² (divisor n − 1) of the finite
    /// `values`; a constant, too short or non-finite reference starts at σ̂ = 1 (e − μ̂ passes
    /// unscaled, and the inner test sees the degenerate reference itself). `beta` = β of
    /// [`ScaleConfig::beta`].
    pub fn from_reference(values: &[f64], beta: f64) -> Self {
        let n = values.len() as f64;
        let m = values.iter().sum::<f64>() / n;
        let v = values.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
        let (mean, var) = if v > 0.0 && v.is_finite() {
            (m, v)
        } else {
            (if m.is_finite() { m } else { 0.0 }, 1.0)
        };
        EwmaScale { mean, var, beta }
    }

    /// r(k) = (e − μ̂)/σ̂(k), then σ̂²(k+1) = (1 − β) σ̂²(k) + β (e − μ̂)²; a non-finite `e` gives NaN
    /// and leaves σ̂ unchanged.
    #[inline]
    pub fn next(&mut self, e: f64) -> f64 {
        if !e.is_finite() {
            return f64::NAN;
        }
        let d = e - self.mean;
        let r = d / self.var.sqrt();
        self.var = (1.0 - self.beta) * self.var + self.beta * d * d;
        r
    }

    /// (μ̂, σ̂(k)).
    pub fn mean_sigma(&self) -> (f64, f64) {
        (self.mean, self.var.sqrt())
    }
}

/// Wraps a (mean) residual test: it sees r(k) = (e(k) − μ̂)/σ̂(k) with σ̂² an EWMA of the squared
/// centred residual (module docs, [`EwmaScale`]). The name is the inner test's.
#[derive(Clone, Debug)]
pub struct Scaled<T, R> {
    inner: R,
    cfg: ScaleConfig,
    beta: f64,
    col: Collector<T>,
    /// The scale once the reference is complete.
    state: Option<EwmaScale>,
}

impl<T: Real, R: ResidualTest<T>> Scaled<T, R> {
    /// Wraps `inner`; `cfg.reference` must be the inner test's reference window.
    pub fn new(inner: R, cfg: ScaleConfig) -> Result<Self, FdiError> {
        if !(cfg.half_life.is_finite() && cfg.half_life > 0.0) {
            return Err(FdiError::invalid(
                "half_life",
                format!(
                    "must be a finite number of samples > 0, got {}",
                    cfg.half_life
                ),
            ));
        }
        let (start, len) = window_of(&cfg.reference, "the adaptive scale")?;
        Ok(Scaled {
            inner,
            cfg,
            beta: cfg.beta(),
            col: Collector::new(start, len, 0),
            state: None,
        })
    }

    /// The wrapped test.
    pub fn inner(&self) -> &R {
        &self.inner
    }

    /// The current (μ̂, σ̂(k)) once the reference is complete.
    pub fn scale(&self) -> Option<(f64, f64)> {
        self.state.map(|s| s.mean_sigma())
    }

    /// The configuration.
    pub fn config(&self) -> ScaleConfig {
        self.cfg
    }

    fn finish_reference(&mut self) -> Decision {
        let scale = EwmaScale::from_reference(&self.col.reference_values(), self.beta);
        // The reference samples are replayed scaled by the reference's own (μ̂, s): σ̂ starts
        // moving only with the first monitored sample.
        let (m, s) = scale.mean_sigma();
        let mut last = Decision::Warmup;
        for inn in &self.col.buf {
            let r = (inn.error.to_f64() - m) / s;
            let o = Observation::of_innovation(Innovation {
                error: T::lit(r),
                ..*inn
            });
            last = self.inner.update(&o);
        }
        self.state = Some(scale);
        last
    }
}

impl<T: Real, R: ResidualTest<T>> ResidualTest<T> for Scaled<T, R> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let Some(scale) = self.state.as_mut() else {
            if self.col.push(obs.innovation) {
                return self.finish_reference();
            }
            return decision_of_missing(obs);
        };
        let r = scale.next(obs.innovation.error.to_f64());
        feed(&mut self.inner, obs, r)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.col.reset();
        self.state = None;
    }

    fn needs_covariance(&self) -> bool {
        self.inner.needs_covariance()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ChiSquare, ChiSquareConfig};
    use fdi_traits::testing::{rng, standard_normal};

    fn ar2(n: usize, a1: f64, a2: f64, seed: u64) -> Vec<f64> {
        let mut r = rng(seed);
        let (mut x1, mut x2) = (0.0, 0.0);
        (0..n)
            .map(|_| {
                let x = a1 * x1 + a2 * x2 + standard_normal(&mut r);
                x2 = x1;
                x1 = x;
                x
            })
            .collect()
    }

    #[test]
    fn levinson_matches_hand_solved_yule_walker() {
        // Order-2 Yule–Walker by hand: [γ0 γ1; γ1 γ0] a = [γ1; γ2].
        let x = ar2(4000, 0.5, -0.3, 1);
        let fit = fit_ar(&x, 2).unwrap();
        assert_eq!(fit.order, 2);
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        let g = |k: usize| {
            x[k..]
                .iter()
                .zip(&x)
                .map(|(a, b)| (a - m) * (b - m))
                .sum::<f64>()
                / n
        };
        let (g0, g1, g2) = (g(0), g(1), g(2));
        let det = g0 * g0 - g1 * g1;
        let a1 = (g1 * g0 - g1 * g2) / det;
        let a2 = (g0 * g2 - g1 * g1) / det;
        assert!((fit.coefficients[0] - a1).abs() < 1e-12);
        assert!((fit.coefficients[1] - a2).abs() < 1e-12);
        // σ² = γ0 − a1 γ1 − a2 γ2
        assert!((fit.innovation_variance - (g0 - a1 * g1 - a2 * g2)).abs() < 1e-12 * g0);
        assert!((a1 - 0.5).abs() < 0.05 && (a2 + 0.3).abs() < 0.05);
    }

    #[test]
    fn bic_picks_the_true_order() {
        assert_eq!(fit_ar(&ar2(5000, 0.5, -0.3, 2), 10).unwrap().order, 2);
        assert_eq!(fit_ar(&ar2(5000, 0.0, 0.0, 3), 10).unwrap().order, 0);
    }

    #[test]
    fn near_singular_autocovariance_falls_back() {
        // A pure sinusoid: the autocovariance is singular from order 2 on.
        let x: Vec<f64> = (0..200).map(|k| (0.3 * k as f64).sin()).collect();
        let fit = fit_ar(&x, 10).unwrap();
        assert!(fit.order <= 2, "{fit:?}");
        assert!(fit.coefficients.iter().all(|a| a.is_finite()));
        // constant / too short / non-finite / order too large: typed errors
        assert!(matches!(
            fit_ar(&[2.0; 100], 5),
            Err(FdiError::InvalidConfig {
                field: "residuals",
                ..
            })
        ));
        assert!(fit_ar(&x[..5], 5).is_err());
        let mut y = x.clone();
        y[3] = f64::INFINITY;
        assert!(matches!(
            fit_ar(&y, 5),
            Err(FdiError::NonFinite { step: 3, .. })
        ));
        assert!(matches!(
            fit_ar(&x, 65),
            Err(FdiError::InvalidConfig {
                field: "max_order",
                ..
            })
        ));
    }

    #[test]
    fn innovation_and_whiten_agree() {
        let fit = ArFit {
            order: 2,
            coefficients: alloc::vec![0.5, -0.25],
            mean: 1.0,
            ..ArFit::identity(1.0)
        };
        // w = (4 − 1) − 0.5 (3 − 1) + 0.25 (2 − 1) = 3 − 1 + 0.25
        assert_eq!(fit.innovation(&[2.0, 3.0, 4.0]), 2.25);
        let w = fit.whiten(&[2.0, 3.0, 4.0, f64::NAN, 1.0, 1.0, 1.0]);
        assert!(w[0].is_nan() && w[1].is_nan() && w[3].is_nan() && w[4].is_nan() && w[5].is_nan());
        assert_eq!(w[2], 2.25);
        assert_eq!(w[6], 0.0);
    }

    fn chi2(reference: Reference) -> ChiSquare<f64> {
        ChiSquare::new(ChiSquareConfig {
            window: 20,
            reference,
            ..Default::default()
        })
        .unwrap()
    }

    #[test]
    fn wrappers_keep_the_inner_timing_and_replay_the_reference() {
        let reference = Reference::Window {
            start: 50,
            len: 200,
        };
        let x = ar2(600, 0.7, 0.0, 4);
        let mut plain = chi2(reference);
        let mut w = Whitened::new(
            chi2(reference),
            WhitenConfig {
                max_order: 5,
                reference,
            },
        )
        .unwrap();
        let mut s = Scaled::new(
            chi2(reference),
            ScaleConfig {
                half_life: 100.0,
                reference,
            },
        )
        .unwrap();
        for (k, &e) in x.iter().enumerate() {
            let o = Observation::of_residual(k as u64, e);
            let (a, b, c) = (plain.update(&o), w.update(&o), s.update(&o));
            // all three leave warm-up at the same sample
            assert_eq!(a == Decision::Warmup, b == Decision::Warmup, "k = {k}");
            assert_eq!(a == Decision::Warmup, c == Decision::Warmup, "k = {k}");
        }
        assert_eq!(w.fit().unwrap().order, 1);
        assert_eq!(w.name(), "chi2");
        // reset: the same stream gives the same decisions
        let run = |t: &mut dyn ResidualTest<f64>| -> Vec<Decision> {
            t.reset();
            x.iter()
                .enumerate()
                .map(|(k, &e)| t.update(&Observation::of_residual(k as u64, e)))
                .collect()
        };
        assert_eq!(run(&mut w), run(&mut w));
        assert_eq!(run(&mut s), run(&mut s));
    }

    #[test]
    fn missing_samples_pass_as_invalid() {
        let reference = Reference::Window {
            start: 10,
            len: 100,
        };
        let mut w = Whitened::new(
            chi2(reference),
            WhitenConfig {
                max_order: 3,
                reference,
            },
        )
        .unwrap();
        let x = ar2(400, 0.6, 0.0, 5);
        for (k, &e) in x.iter().enumerate() {
            let e = if k == 300 { f64::NAN } else { e };
            let d = w.update(&Observation::of_residual(k as u64, e));
            if k == 300 {
                assert_eq!(d, Decision::Invalid);
            }
            if k == 301 && w.fit().unwrap().order >= 1 {
                // its lag is missing
                assert_eq!(d, Decision::Invalid);
            }
        }
    }

    #[test]
    fn refuses_bad_config() {
        let known = Reference::Known {
            mean: 0.0,
            sigma: 1.0,
        };
        let r = Reference::Window { start: 0, len: 100 };
        assert!(
            Whitened::new(
                chi2(r),
                WhitenConfig {
                    max_order: 2,
                    reference: known
                }
            )
            .is_err()
        );
        assert!(
            Whitened::new(
                chi2(r),
                WhitenConfig {
                    max_order: 99,
                    reference: r
                }
            )
            .is_err()
        );
        for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Scaled::new(
                    chi2(r),
                    ScaleConfig {
                        half_life: h,
                        reference: r
                    }
                ),
                Err(FdiError::InvalidConfig {
                    field: "half_life",
                    ..
                })
            ));
        }
        let b = ScaleConfig {
            half_life: 10.0,
            reference: r,
        }
        .beta();
        // (1 − β)^10 = 1/2
        assert!(((1.0 - b).powi(10) - 0.5).abs() < 1e-15);
    }
}
