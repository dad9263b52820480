//! What the measurement path adds to the white Gaussian noise of σ: coloured (ARMA) noise, an ADC
//! (quantisation and saturation) and a slowly varying noise variance — a realistic sensor for
//! testing the estimators and residual tests on data that breaks their assumptions (issue 16).
//!
//! # The measured value, per sample k (t = k·dt)
//! ```text
//! y(k) = ADC( sensor_faults( truth(k) + σ·s(t)·n(k) ) )
//! ```
//! * **n(k)**, unit variance: white N(0, 1) without [`NoiseModel::ar`] / [`NoiseModel::ma`];
//!   otherwise the stationary ARMA process
//!   `ν(k) = a1 ν(k−1) + … + ap ν(k−p) + e(k) + m1 e(k−1) + … + mq e(k−q)`, e(k) ~ N(0, 1),
//!   divided by its stationary standard deviation, so **σ is the stationary standard deviation of
//!   the coloured noise** (not the innovation's): changing `ar` at fixed σ keeps the noise power.
//!   The AR polynomial must be stationary (roots of z^p − a1 z^{p−1} − … − ap inside the unit circle)
//!   and the MA polynomial invertible (roots of z^q + m1 z^{q−1} + … + mq inside); both are checked
//!   by the Schur–Cohn step-down recursion (finite, exact up to rounding) and refused naming the key.
//!   The filter starts in its stationary distribution (no transient): at the first sample after
//!   construction or `reset`, r = max(p, q) extra N(0, 1) values are drawn for its initial state.
//! * **s(t)**, the variance drift ([`VarianceDrift`]): σ²(t) = σ²·(1 + amount·w(t)), with
//!   w(t) = sin(2π t/period) (`Sine`) or w(t) = clamp(2t/period − 1, −1, 1) (`Linear`: a ramp from
//!   −1 at t = 0 to +1 at t = period, held after). `amount` ∈ [0, 1): amount = 0.3 is a ±30 %
//!   variance drift. Without a drift s ≡ 1.
//! * the sensor faults of the plant's schedule (measurement.rs);
//! * **ADC** ([`Adc`]): 2^bits levels `lo + i·q`, i = 0 … 2^bits − 1, q = (hi − lo)/2^bits (the
//!   LSB); the value is rounded to the nearest level (`f64::round` of (y − lo)/q: ties away from lo)
//!   and saturates at lo and hi − q. With a range symmetric about 0, 0 is a level (mid-tread, as a
//!   two's-complement converter). |ADC(y) − y| ≤ q/2 inside [lo − q/2, hi − q/2]. NaN (a dropout)
//!   passes through.
//!
//! # Random numbers
//! One N(0, 1) draw per sample whenever σ > 0 (white or the ARMA innovation), in the same order as
//! the white path, plus the r initial-state draws of an ARMA filter at its first sample; nothing is
//! drawn when σ = 0. With none of the options set the measured value is bit for bit
//! `truth + σ·n(k)`, as before they existed.
//!
//! ```
//! use fdi_plants::noise::{Adc, ArmaNoise, NoiseModel};
//! // AR(1), ρ = 0.8: the stationary variance of ν is 1/(1 − ρ²).
//! let m = NoiseModel { ar: vec![0.8], ..Default::default() };
//! let arma = ArmaNoise::new(&m.ar, &m.ma).unwrap();
//! assert!((arma.stationary_variance() - 1.0 / (1.0 - 0.64)).abs() < 1e-12);
//! // A 2-bit ADC on [−1, 1): levels −1, −0.5, 0, 0.5.
//! let adc = Adc { bits: 2, range: [-1.0, 1.0] };
//! assert_eq!(adc.quantise(0.3), 0.5);
//! assert_eq!(adc.quantise(7.0), 0.5);
//! // A non-stationary AR polynomial is refused naming its key.
//! let e = NoiseModel { ar: vec![1.0], ..Default::default() }.validate().unwrap_err();
//! assert!(e.to_string().contains("`ar`"));
//! ```

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::FdiError;
use nalgebra::DMatrix;

/// Largest AR or MA order accepted (the stationary covariance is an r² × r² solve at construction).
pub const MAX_ORDER: usize = 8;
/// Largest ADC resolution accepted, bits (levels stay exact integers in f64).
pub const MAX_ADC_BITS: u32 = 32;

/// The measurement options beyond σ (module docs). `Default`: none (white Gaussian noise).
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct NoiseModel {
    /// AR coefficients a1 … ap of the coloured noise (empty: no AR part).
    pub ar: Vec<f64>,
    /// MA coefficients m1 … mq of the coloured noise (empty: no MA part).
    pub ma: Vec<f64>,
    /// Quantisation and saturation of the measured value (None: none).
    pub adc: Option<Adc>,
    /// Slow variation of the noise variance over the run (None: constant σ).
    pub variance_drift: Option<VarianceDrift>,
}

/// An ideal ADC: 2^bits levels over `range` (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Adc {
    /// Resolution, 1 … [`MAX_ADC_BITS`].
    pub bits: u32,
    /// Input range [lo, hi), lo < hi, finite (output units).
    pub range: [f64; 2],
}

/// Shape of a [`VarianceDrift`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum DriftShape {
    /// w(t) = sin(2π t/period).
    Sine,
    /// w(t) = clamp(2t/period − 1, −1, 1).
    Linear,
}

/// σ²(t) = σ²·(1 + amount·w(t)) (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct VarianceDrift {
    /// Shape of w(t).
    pub shape: DriftShape,
    /// Relative variance change, in [0, 1).
    pub amount: f64,
    /// Period of the sine, or duration of the ramp, s (> 0).
    pub period: f64,
}

impl VarianceDrift {
    /// The standard-deviation factor s(t) = √(1 + amount·w(t)).
    #[inline]
    pub fn scale(&self, t: f64) -> f64 {
        let w = match self.shape {
            DriftShape::Sine => (core::f64::consts::TAU * t / self.period).sin(),
            DriftShape::Linear => (2.0 * t / self.period - 1.0).clamp(-1.0, 1.0),
        };
        (1.0 + self.amount * w).sqrt()
    }
}

impl Adc {
    /// The LSB q = (hi − lo)/2^bits.
    pub fn lsb(&self) -> f64 {
        (self.range[1] - self.range[0]) / (self.bits as f64).exp2()
    }

    /// Quantises `y` (NaN passes through; module docs).
    #[inline]
    pub fn quantise(&self, y: f64) -> f64 {
        if y.is_nan() {
            return y;
        }
        let lo = self.range[0];
        let q = self.lsb();
        let top = (self.bits as f64).exp2() - 1.0;
        let code = ((y - lo) / q).round().clamp(0.0, top);
        lo + code * q
    }
}

impl NoiseModel {
    /// True when no option is set (white noise, no ADC, no drift).
    pub fn is_white(&self) -> bool {
        self.ar.is_empty()
            && self.ma.is_empty()
            && self.adc.is_none()
            && self.variance_drift.is_none()
    }

    /// Checks every option; errors name the key (`ar`, `ma`, `adc_bits`, `adc_range`,
    /// `variance_drift.amount`, `variance_drift.period`).
    pub fn validate(&self) -> Result<(), FdiError> {
        ArmaNoise::new(&self.ar, &self.ma)?;
        if let Some(adc) = &self.adc {
            if !(1..=MAX_ADC_BITS).contains(&adc.bits) {
                return Err(FdiError::invalid(
                    "adc_bits",
                    format!("must be 1 … {MAX_ADC_BITS}, got {}", adc.bits),
                ));
            }
            let [lo, hi] = adc.range;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(FdiError::invalid(
                    "adc_range",
                    format!("must be [lo, hi] with finite lo < hi, got [{lo}, {hi}]"),
                ));
            }
        }
        if let Some(d) = &self.variance_drift {
            if !(d.amount.is_finite() && (0.0..1.0).contains(&d.amount)) {
                return Err(FdiError::invalid(
                    "variance_drift.amount",
                    format!(
                        "the relative variance change must lie in [0, 1) (0.3: ±30 %), got {}",
                        d.amount
                    ),
                ));
            }
            if !(d.period.is_finite() && d.period > 0.0) {
                return Err(FdiError::invalid(
                    "variance_drift.period",
                    format!("must be a finite number of seconds > 0, got {}", d.period),
                ));
            }
        }
        Ok(())
    }
}

/// Schur–Cohn step-down: are all roots of z^n + c1 z^{n−1} + … + cn strictly inside the unit
/// circle? Finite (n steps), no root finding.
fn schur_stable(c: &[f64]) -> bool {
    let mut c: Vec<f64> = c.to_vec();
    while let Some(&k) = c.last() {
        if k.is_nan() || k.abs() >= 1.0 {
            return false;
        }
        let n = c.len();
        let d = 1.0 - k * k;
        let next: Vec<f64> = (0..n - 1).map(|i| (c[i] - k * c[n - 2 - i]) / d).collect();
        c = next;
    }
    true
}

/// The unit-variance stationary ARMA generator (module docs): observer-form state s ∈ R^r,
/// ν(k) = s1(k) + e(k), s(k+1) = A s(k) + g e(k) with A's first column a, ones on the
/// superdiagonal, g = a + m; the output is ν/√γ0 with γ0 the stationary variance of ν.
#[derive(Clone, Debug)]
pub struct ArmaNoise {
    a: Vec<f64>,
    g: Vec<f64>,
    /// Lower-triangular factor of the stationary state covariance (row-major r × r).
    chol: Vec<f64>,
    gamma0: f64,
    inv_std: f64,
    s: Vec<f64>,
    tmp: Vec<f64>,
    started: bool,
}

impl ArmaNoise {
    /// Checks the polynomials (errors name `ar` / `ma`) and solves for the stationary covariance.
    pub fn new(ar: &[f64], ma: &[f64]) -> Result<ArmaNoise, FdiError> {
        for (key, c) in [("ar", ar), ("ma", ma)] {
            if c.len() > MAX_ORDER {
                return Err(FdiError::invalid(
                    key,
                    format!("order {} is above the cap {MAX_ORDER}", c.len()),
                ));
            }
            if let Some(x) = c.iter().find(|x| !x.is_finite()) {
                return Err(FdiError::invalid(
                    key,
                    format!("coefficients must be finite, got {x}"),
                ));
            }
        }
        let neg: Vec<f64> = ar.iter().map(|a| -a).collect();
        if !schur_stable(&neg) {
            return Err(FdiError::invalid(
                "ar",
                format!(
                    "{ar:?} is not stationary: the roots of z^p − a1 z^(p−1) − … − ap must lie strictly inside the unit circle (AR(1): |a1| < 1)"
                ),
            ));
        }
        if !schur_stable(ma) {
            return Err(FdiError::invalid(
                "ma",
                format!(
                    "{ma:?} is not invertible: the roots of z^q + m1 z^(q−1) + … + mq must lie strictly inside the unit circle (MA(1): |m1| < 1)"
                ),
            ));
        }
        let r = ar.len().max(ma.len());
        let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        let a: Vec<f64> = (0..r).map(|i| at(ar, i)).collect();
        let g: Vec<f64> = (0..r).map(|i| at(ar, i) + at(ma, i)).collect();
        // P = A P Aᵀ + g gᵀ, solved as (I − A⊗A) vec P = vec(g gᵀ) (r ≤ 8: at most 64 unknowns).
        let amat = DMatrix::from_fn(r, r, |i, j| {
            if j == 0 {
                a[i]
            } else if j == i + 1 {
                1.0
            } else {
                0.0
            }
        });
        let mut p = DMatrix::zeros(r, r);
        if r > 0 {
            let kron = amat.kronecker(&amat);
            let lhs = DMatrix::identity(r * r, r * r) - kron;
            let rhs = DMatrix::from_fn(r * r, 1, |idx, _| g[idx % r] * g[idx / r]);
            let sol = lhs.lu().solve(&rhs).ok_or_else(|| {
                FdiError::numerical(
                    "ARMA stationary covariance",
                    "the Lyapunov equation is singular (a root on the unit circle)",
                )
            })?;
            for i in 0..r {
                for j in 0..r {
                    p[(i, j)] = 0.5 * (sol[i + r * j] + sol[j + r * i]);
                }
            }
        }
        let gamma0 = if r > 0 { p[(0, 0)] + 1.0 } else { 1.0 };
        if !(gamma0.is_finite() && gamma0 >= 1.0 - 1e-9) {
            return Err(FdiError::numerical(
                "ARMA stationary variance",
                format!("got {gamma0} for ar = {ar:?}, ma = {ma:?}"),
            ));
        }
        // Positive semi-definite Cholesky (a pole-zero cancellation leaves P singular).
        let mut chol: Vec<f64> = vec![0.0; r * r];
        let tol = 1e-13 * (1.0 + (0..r).map(|i| p[(i, i)]).fold(0.0, f64::max));
        for j in 0..r {
            let d = p[(j, j)]
                - (0..j)
                    .map(|l| chol[j * r + l] * chol[j * r + l])
                    .sum::<f64>();
            if d > tol {
                let ljj = d.sqrt();
                chol[j * r + j] = ljj;
                for i in j + 1..r {
                    let s = p[(i, j)]
                        - (0..j)
                            .map(|l| chol[i * r + l] * chol[j * r + l])
                            .sum::<f64>();
                    chol[i * r + j] = s / ljj;
                }
            }
        }
        Ok(ArmaNoise {
            a,
            g,
            chol,
            gamma0,
            inv_std: 1.0 / gamma0.sqrt(),
            s: vec![0.0; r],
            tmp: vec![0.0; r],
            started: false,
        })
    }

    /// Stationary variance γ0 of ν for unit innovations.
    pub fn stationary_variance(&self) -> f64 {
        self.gamma0
    }

    /// State dimension r = max(p, q) (the number of initial-state draws).
    pub fn order(&self) -> usize {
        self.s.len()
    }

    /// The next unit-variance value, given the innovation e(k) ~ N(0, 1); `draw` supplies the r
    /// initial-state values at the first call after construction or [`ArmaNoise::reset`].
    #[inline]
    pub fn next(&mut self, e: f64, draw: &mut dyn FnMut() -> f64) -> f64 {
        let r = self.s.len();
        if r == 0 {
            return e;
        }
        if !self.started {
            self.started = true;
            for z in self.tmp.iter_mut() {
                *z = draw();
            }
            for i in 0..r {
                self.s[i] = (0..=i).map(|l| self.chol[i * r + l] * self.tmp[l]).sum();
            }
        }
        let s0 = self.s[0];
        let nu = s0 + e;
        // Increasing i: s[i + 1] is read before it is overwritten.
        for i in 0..r {
            let next = if i + 1 < r { self.s[i + 1] } else { 0.0 };
            self.s[i] = self.a[i] * s0 + next + self.g[i] * e;
        }
        nu * self.inv_std
    }

    /// Back to the start: the next call draws a new stationary initial state.
    pub fn reset(&mut self) {
        self.started = false;
        self.s.iter_mut().for_each(|x| *x = 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn schur_cohn_matches_known_roots() {
        assert!(schur_stable(&[]));
        assert!(schur_stable(&[-0.8]));
        assert!(!schur_stable(&[-1.0]));
        // z² − 0.5z − 0.3: roots 0.852, −0.352.
        assert!(schur_stable(&[-0.5, -0.3]));
        // z² − 1.5z + 0.5 = (z − 1)(z − 0.5): on the circle.
        assert!(!schur_stable(&[-1.5, 0.5]));
        // z² + 0.1z − 1.2: a root at −1.146.
        assert!(!schur_stable(&[0.1, -1.2]));
    }

    #[test]
    fn each_validation_branch_names_its_key() {
        let key = |m: NoiseModel| match m.validate() {
            Err(FdiError::InvalidConfig { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        let ar = |v: Vec<f64>| NoiseModel {
            ar: v,
            ..Default::default()
        };
        assert_eq!(key(ar(vec![1.2])), "ar");
        assert_eq!(key(ar(vec![0.5; 9])), "ar");
        assert_eq!(key(ar(vec![f64::NAN])), "ar");
        assert_eq!(
            key(NoiseModel {
                ma: vec![0.2, 1.0],
                ..Default::default()
            }),
            "ma"
        );
        let adc = |bits, range| NoiseModel {
            adc: Some(Adc { bits, range }),
            ..Default::default()
        };
        assert_eq!(key(adc(0, [-1.0, 1.0])), "adc_bits");
        assert_eq!(key(adc(33, [-1.0, 1.0])), "adc_bits");
        assert_eq!(key(adc(10, [1.0, 1.0])), "adc_range");
        assert_eq!(key(adc(10, [f64::NEG_INFINITY, 1.0])), "adc_range");
        let drift = |amount, period| NoiseModel {
            variance_drift: Some(VarianceDrift {
                shape: DriftShape::Sine,
                amount,
                period,
            }),
            ..Default::default()
        };
        assert_eq!(key(drift(1.0, 1.0)), "variance_drift.amount");
        assert_eq!(key(drift(-0.1, 1.0)), "variance_drift.amount");
        assert_eq!(key(drift(0.3, 0.0)), "variance_drift.period");
        assert!(drift(0.3, 2.0).validate().is_ok());
        assert!(NoiseModel::default().is_white());
    }

    #[test]
    fn adc_levels_by_hand() {
        // 3 bits on [−1, 1): q = 0.25, levels −1, −0.75, …, 0.75.
        let adc = Adc {
            bits: 3,
            range: [-1.0, 1.0],
        };
        assert_eq!(adc.lsb(), 0.25);
        assert_eq!(adc.quantise(0.0), 0.0);
        assert_eq!(adc.quantise(0.1), 0.0);
        assert_eq!(adc.quantise(0.13), 0.25);
        assert_eq!(adc.quantise(0.125), 0.25); // tie: away from lo
        assert_eq!(adc.quantise(-0.13), -0.25);
        assert_eq!(adc.quantise(0.8), 0.75);
        assert_eq!(adc.quantise(0.99), 0.75); // saturates at hi − q
        assert_eq!(adc.quantise(-3.0), -1.0);
        assert!(adc.quantise(f64::NAN).is_nan());
        // Asymmetric range [0, 10), 2 bits: q = 2.5, levels 0, 2.5, 5, 7.5.
        let adc = Adc {
            bits: 2,
            range: [0.0, 10.0],
        };
        assert_eq!(adc.quantise(3.7), 2.5);
        assert_eq!(adc.quantise(3.8), 5.0);
        // Idempotent on its levels.
        for i in 0..4 {
            let l = 2.5 * i as f64;
            assert_eq!(adc.quantise(l), l);
        }
    }

    #[test]
    fn adc_error_is_at_most_half_an_lsb() {
        let adc = Adc {
            bits: 10,
            range: [-2e-4, 2e-4],
        };
        let q = adc.lsb();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20_000 {
            let u: f64 = rand_distr::StandardUniform.sample(&mut rng);
            let y = -2e-4 - 0.5 * q + u * (4e-4);
            let e = (adc.quantise(y) - y).abs();
            assert!(
                e <= 0.5 * q * (1.0 + 1e-12),
                "{y}: error {e} > q/2 = {}",
                0.5 * q
            );
        }
    }

    #[test]
    fn drift_scale_by_hand() {
        let sine = VarianceDrift {
            shape: DriftShape::Sine,
            amount: 0.3,
            period: 2.0,
        };
        assert_eq!(sine.scale(0.0), 1.0);
        assert!((sine.scale(0.5) - 1.3f64.sqrt()).abs() < 1e-15); // sin(π/2) = 1
        assert!((sine.scale(1.5) - 0.7f64.sqrt()).abs() < 1e-15);
        let lin = VarianceDrift {
            shape: DriftShape::Linear,
            amount: 0.3,
            period: 4.0,
        };
        assert_eq!(lin.scale(0.0), 0.7f64.sqrt());
        assert_eq!(lin.scale(2.0), 1.0);
        assert_eq!(lin.scale(3.0), 1.15f64.sqrt());
        assert_eq!(lin.scale(4.0), 1.3f64.sqrt());
        assert_eq!(lin.scale(9.0), 1.3f64.sqrt());
    }

    #[test]
    fn stationary_variance_by_hand() {
        // AR(1): 1/(1 − ρ²).
        let n = ArmaNoise::new(&[0.8], &[]).unwrap();
        assert!((n.stationary_variance() - 1.0 / 0.36).abs() < 1e-12);
        // MA(2): 1 + m1² + m2².
        let n = ArmaNoise::new(&[], &[0.5, -0.25]).unwrap();
        assert!((n.stationary_variance() - (1.0 + 0.25 + 0.0625)).abs() < 1e-12);
        // ARMA(1,1): (1 + 2ρm + m²)/(1 − ρ²).
        let (r, m) = (0.6, 0.3);
        let n = ArmaNoise::new(&[r], &[m]).unwrap();
        let want = (1.0 + 2.0 * r * m + m * m) / (1.0 - r * r);
        assert!((n.stationary_variance() - want).abs() < 1e-12);
        // AR(2) a = [0.5, 0.3]: γ0 = (1 − a2)/((1 + a2)((1 − a2)² − a1²)).
        let (a1, a2) = (0.5, 0.3);
        let n = ArmaNoise::new(&[a1, a2], &[]).unwrap();
        let want = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2) * (1.0 - a2) - a1 * a1));
        assert!((n.stationary_variance() - want).abs() < 1e-12);
        // A pole-zero cancellation is white (P singular but handled).
        let n = ArmaNoise::new(&[0.5], &[-0.5]).unwrap();
        assert!((n.stationary_variance() - 1.0).abs() < 1e-12);
    }

    /// Sample variance and autocorrelation of the unit-variance AR(1) and AR(2) generators against
    /// theory: ρ(h) = ρ^h for AR(1); Yule–Walker ρ(1) = a1/(1 − a2), ρ(2) = a1ρ(1) + a2 for AR(2).
    /// Intervals: for N = 2·10⁵ samples of an AR(1) with ρ = 0.8 the standard error of the sample
    /// variance is ≈ √(2(1 + ρ²)/(1 − ρ²)/N) ≈ 0.0096 and of ρ̂(1) ≈ √((1 − ρ²)/N) ≈ 0.0013; the
    /// bounds are ≥ 4 standard errors.
    #[test]
    fn arma_moments_match_theory() {
        let cases: [(&[f64], [f64; 3]); 2] = [
            (&[0.8], [0.8, 0.64, 0.512]),
            (&[0.5, 0.3], {
                let r1 = 0.5 / 0.7;
                let r2 = 0.5 * r1 + 0.3;
                [r1, r2, 0.5 * r2 + 0.3 * r1]
            }),
        ];
        for (ar, rho) in cases {
            let mut arma = ArmaNoise::new(ar, &[]).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            let n = 200_000;
            let mut x = Vec::with_capacity(n);
            for _ in 0..n {
                let e: f64 = StandardNormal.sample(&mut rng);
                x.push(arma.next(e, &mut || StandardNormal.sample(&mut rng)));
            }
            let mean = x.iter().sum::<f64>() / n as f64;
            let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
            assert!((var - 1.0).abs() < 0.05, "{ar:?}: variance {var}");
            assert!(mean.abs() < 0.05, "{ar:?}: mean {mean}");
            for (h, want) in rho.iter().enumerate() {
                let h = h + 1;
                let c = (0..n - h)
                    .map(|i| (x[i] - mean) * (x[i + h] - mean))
                    .sum::<f64>()
                    / n as f64
                    / var;
                assert!(
                    (c - want).abs() < 0.01,
                    "{ar:?}: ρ({h}) = {c}, theory {want}"
                );
            }
        }
    }

    /// The stationary start: the first value is already N(0, 1) — over many independent starts the
    /// variance of ν(0) and of ν(1) is 1 (a zero start would give 1/γ0 = 0.36 at k = 0).
    #[test]
    fn the_filter_starts_stationary() {
        let mut arma = ArmaNoise::new(&[0.8], &[0.4]).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let runs = 20_000;
        let (mut s0, mut s1) = (0.0, 0.0);
        for _ in 0..runs {
            arma.reset();
            let mut v = [0.0; 2];
            for slot in v.iter_mut() {
                let e: f64 = StandardNormal.sample(&mut rng);
                *slot = arma.next(e, &mut || StandardNormal.sample(&mut rng));
            }
            s0 += v[0] * v[0];
            s1 += v[1] * v[1];
        }
        // Standard error of a variance estimate from 2·10⁴ normals: √(2/N) = 0.01.
        for s in [s0, s1] {
            let var = s / runs as f64;
            assert!((var - 1.0).abs() < 0.05, "variance {var}");
        }
    }
}
