//! Sequential tests beyond the paper (SPEC 5): two-sided CUSUM for a mean shift and a CUSUM for a
//! variance increase. O(1) per sample, no buffers.

use alloc::format;

use fdi_traits::{Bounds, Decision, FdiError, Observation, Real, ResidualTest};

use crate::common::{
    Mode, NanPolicy, Next, Reference, ResidualFront, ResidualInput, Threshold, check_nan,
    check_reference, check_threshold,
};

/// Validates a sequential threshold `h` and resolves the bounds (nominal = `(-∞, h]`).
pub(crate) fn sequential_bounds(h: f64, threshold: &Threshold) -> Result<Bounds, FdiError> {
    if !(h.is_finite() && h > 0.0) {
        return Err(FdiError::invalid(
            "h",
            format!("decision threshold must be finite and > 0, got {h}"),
        ));
    }
    Ok(check_threshold(threshold)?.unwrap_or(Bounds::upper(h)))
}

/// Configuration of [`Cusum`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CusumConfig {
    /// Drift (reference value) ν in units of σ0, ≥ 0 (default 0.5: tuned to a shift of 1 σ0).
    pub drift: f64,
    /// Decision threshold h > 0 in units of σ0 (default 5). Used when `threshold` is nominal.
    pub h: f64,
    /// Two-sided (default: g⁺ and g⁻) or upper (g⁺ only).
    pub mode: Mode,
    /// μ0, σ0 (known, or from the reference window).
    pub reference: Reference,
    /// Nominal (h) or calibrated bounds.
    pub threshold: Threshold,
    /// Restart g⁺ = g⁻ = 0 after an alarm (default `true`, Page's scheme: alarm times form a
    /// renewal process and the per-sample alarm rate is 1/ARL0).
    pub restart: bool,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for CusumConfig {
    fn default() -> Self {
        CusumConfig {
            drift: 0.5,
            h: 5.0,
            mode: Mode::TwoSided,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            restart: true,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Two-sided CUSUM for a mean shift on r = (ε − μ0)/σ0 (SPEC 5):
/// g⁺(k) = max(0, g⁺(k−1) + r(k) − ν), g⁻(k) = max(0, g⁻(k−1) − r(k) − ν), statistic max(g⁺, g⁻),
/// alarm when it exceeds h. Reference values (SPEC 8): one-sided, ν = 0.5: ARL0 ≈ 335 at h = 4,
/// 931 at h = 5; ARL1 ≈ 8.38 for a shift of 1 at h = 4.
///
/// ```
/// use fdi_tests::{Cusum, CusumConfig, Mode, Reference};
/// use fdi_traits::{Observation, ResidualTest};
/// let mut t = Cusum::<f64>::new(CusumConfig {
///     h: 2.0, mode: Mode::Upper, reference: Reference::Known { mean: 0.0, sigma: 1.0 },
///     ..Default::default()
/// }).unwrap();
/// // r = 1.5 each sample: g⁺ = 1, 2, 3 → alarm at the third sample (3 > 2), then restart
/// let d: Vec<bool> = (0..4).map(|k| t.update(&Observation::of_residual(k, 1.5)).is_alarm()).collect();
/// assert_eq!(d, [false, false, true, false]);
/// ```
#[derive(Clone, Debug)]
pub struct Cusum<T: Real> {
    cfg: CusumConfig,
    front: ResidualFront<T>,
    bounds: Bounds,
    nu: T,
    gp: T,
    gm: T,
}

impl<T: Real> Cusum<T> {
    /// Validates `cfg`.
    pub fn new(cfg: CusumConfig) -> Result<Self, FdiError> {
        if !(cfg.drift.is_finite() && cfg.drift >= 0.0) {
            return Err(FdiError::invalid(
                "drift",
                format!("CUSUM drift must be finite and >= 0, got {}", cfg.drift),
            ));
        }
        let bounds = sequential_bounds(cfg.h, &cfg.threshold)?;
        check_reference(&cfg.reference, 2)?;
        check_nan(&cfg.nan)?;
        Ok(Cusum {
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan),
            bounds,
            nu: T::lit(cfg.drift),
            gp: T::zero(),
            gm: T::zero(),
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// Current (g⁺, g⁻).
    pub fn sums(&self) -> (f64, f64) {
        (self.gp.to_f64(), self.gm.to_f64())
    }

    /// The configuration.
    pub fn config(&self) -> &CusumConfig {
        &self.cfg
    }
}

impl<T: Real> ResidualTest<T> for Cusum<T> {
    fn name(&self) -> &str {
        "cusum"
    }

    #[inline]
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let r = match self.front.next(obs) {
            Next::Residual { r, .. } => r,
            Next::Return(d) => return d,
        };
        let zero = T::zero();
        self.gp = (self.gp + r - self.nu).max(zero);
        let g = if self.cfg.mode == Mode::TwoSided {
            self.gm = (self.gm - r - self.nu).max(zero);
            self.gp.max(self.gm)
        } else {
            self.gp
        };
        let d = Decision::classify(g.to_f64(), self.bounds);
        if self.cfg.restart && d.is_alarm() {
            self.gp = zero;
            self.gm = zero;
        }
        d
    }

    fn reset(&mut self) {
        self.front.reset();
        self.gp = T::zero();
        self.gm = T::zero();
    }
}

/// Configuration of [`CusumVariance`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CusumVarianceConfig {
    /// Variance ratio κ = σ1²/σ0² > 1 the test is tuned to (default 2).
    pub ratio: f64,
    /// Decision threshold h > 0 on the log-likelihood ratio (default 5; Lorden's bound gives
    /// ARL0 ≥ eʰ ≈ 148).
    pub h: f64,
    /// μ0, σ0.
    pub reference: Reference,
    /// Nominal (h) or calibrated bounds.
    pub threshold: Threshold,
    /// Restart g = 0 after an alarm (default `true`).
    pub restart: bool,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for CusumVarianceConfig {
    fn default() -> Self {
        CusumVarianceConfig {
            ratio: 2.0,
            h: 5.0,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            restart: true,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// CUSUM for a variance increase σ0² → κσ0² (Basseville & Nikiforov 1993, §2.2): with
/// r = (ε − μ0)/σ0 the log-likelihood-ratio increment of N(0, κ) against N(0, 1) is
/// s(k) = ½(1 − 1/κ) r² − ½ ln κ (negative mean under H0, positive under H1);
/// g(k) = max(0, g(k−1) + s(k)), alarm when g > h.
///
/// ```
/// use fdi_tests::{CusumVariance, CusumVarianceConfig, Reference};
/// use fdi_traits::{Observation, ResidualTest};
/// let mut t = CusumVariance::<f64>::new(CusumVarianceConfig {
///     reference: Reference::Known { mean: 0.0, sigma: 1.0 }, ..Default::default()
/// }).unwrap();
/// // κ = 2, r = 2: s = ½·½·4 − ½ ln 2 = 1 − 0.3466
/// let d = t.update(&Observation::of_residual(0, 2.0));
/// assert!((d.statistic().unwrap() - (1.0 - 0.5 * 2f64.ln())).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct CusumVariance<T: Real> {
    cfg: CusumVarianceConfig,
    front: ResidualFront<T>,
    bounds: Bounds,
    a: T,
    b: T,
    g: T,
}

impl<T: Real> CusumVariance<T> {
    /// Validates `cfg`.
    pub fn new(cfg: CusumVarianceConfig) -> Result<Self, FdiError> {
        if !(cfg.ratio.is_finite() && cfg.ratio > 1.0) {
            return Err(FdiError::invalid(
                "ratio",
                format!(
                    "variance ratio κ must be finite and > 1 (an increase), got {}",
                    cfg.ratio
                ),
            ));
        }
        let bounds = sequential_bounds(cfg.h, &cfg.threshold)?;
        check_reference(&cfg.reference, 2)?;
        check_nan(&cfg.nan)?;
        let k = cfg.ratio;
        Ok(CusumVariance {
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan),
            bounds,
            a: T::lit(0.5 * (1.0 - 1.0 / k)),
            b: T::lit(0.5 * libm::log(k)),
            g: T::zero(),
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &CusumVarianceConfig {
        &self.cfg
    }
}

impl<T: Real> ResidualTest<T> for CusumVariance<T> {
    fn name(&self) -> &str {
        "cusum_var"
    }

    #[inline]
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let r = match self.front.next(obs) {
            Next::Residual { r, .. } => r,
            Next::Return(d) => return d,
        };
        self.g = (self.g + self.a * r * r - self.b).max(T::zero());
        let d = Decision::classify(self.g.to_f64(), self.bounds);
        if self.cfg.restart && d.is_alarm() {
            self.g = T::zero();
        }
        d
    }

    fn reset(&mut self) {
        self.front.reset();
        self.g = T::zero();
    }
}
