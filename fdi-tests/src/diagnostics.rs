//! Residual diagnostics: do the residual tests' assumptions hold on this residual stream?
//!
//! The window tests' nominal thresholds (SPEC 5) assume that the residual is **white** (independent
//! samples), **Gaussian**, with **constant variance**. On recorded data none of the three is
//! guaranteed (a closed loop with coloured measurement noise gives lag-1 autocorrelations of 0.7–0.9,
//! issue 16), and a violated assumption makes every nominal false-alarm rate wrong without any sign.
//! [`diagnose`] checks the three on a fault-free stretch of residuals and returns a typed
//! [`ResidualDiagnostics`] with a plain-language verdict.
//!
//! | assumption | check | statistic | null distribution (H0: i.i.d. Gaussian) |
//! |---|---|---|---|
//! | white | Ljung–Box (1978) on h lags | Q = n(n+2) Σ_{k≤h} r_k²/(n−k) | χ²(h − p), p = AR order fitted before ([`ljung_box`]) |
//! | Gaussian | Jarque–Bera (1987) | JB = n/6 (S² + (K − 3)²/4) | χ²(2) (asymptotic) |
//! | constant variance | CUSUM of squares, fourth-moment corrected (Sansó, Aragó & Carrion 2004, κ₁) | sup_k \|C_k − (k/n) C_n\| / √(n ω̂₄) | sup \|Brownian bridge\| (Kolmogorov), asymptotic |
//!
//! * **Autocorrelation** ([`acf`]): r_k = Σ_{t≥k} d_t d_{t−k} / Σ d_t² with d = x − x̄ (statsmodels'
//!   `acf(adjusted=False)`), for lags 0..L with L = min(⌊10 log₁₀ n⌋, n − 1) (statsmodels' default);
//!   bands ±z/√n (white-noise band, z = Φ⁻¹(1 − (1 − c)/2), c = 0.95: ±1.96/√n) and Bartlett's
//!   ±z √((1 + 2 Σ_{j<k} r_j²)/n) (the band for r_k when the correlation stops after lag k − 1).
//! * **Ljung–Box lag rule**: h = min(10 + p, ⌊n/5⌋), the rule "h = 10 for non-seasonal data, at
//!   most n/5" of Hyndman & Athanasopoulos, *Forecasting: Principles and Practice* (2nd ed., 2018,
//!   §3.3), with the p fitted AR coefficients added so that h − p ≥ 10 degrees of freedom remain
//!   (statsmodels' `acorr_ljungbox(lags=[h], model_df=p)`).
//! * **Variance stationarity**: C_k = Σ_{t≤k} d_t², ω̂₄ = (1/n) Σ (d_t² − C_n/n)². With Gaussian
//!   kurtosis ω₄ = 2σ⁴ and the statistic is Inclán & Tiao's (1994) √(n/2) max_k |C_k/C_n − k/n|; the
//!   ω̂₄ correction keeps the size right for heavy-tailed but i.i.d. residuals, so the verdict on the
//!   variance is not a second verdict on Gaussianity. The p-value is the Kolmogorov survival function
//!   (scipy `special.kolmogorov`), exact as n → ∞; a slow variance drift of ±30 % over the record is
//!   what it is built for. It assumes independence: on a coloured residual read it after whitening.
//! * **Verdict**: an assumption fails when its check's p-value is below `level / 3` (Bonferroni over
//!   the three checks), so on i.i.d. Gaussian residuals the probability that *any* assumption is
//!   reported as failing is at most `level` (each check's false-flag rate ≤ level/3).
//!
//! Expected values in the tests come from statsmodels 0.15.0 and scipy 1.17.1
//! (`tools/reference/diagnostics_reference.py`, `tests/data/diagnostics_reference.json`).
//!
//! ```
//! use fdi_tests::diagnostics::{diagnose, DiagnosticsConfig};
//! use fdi_traits::testing::{rng, standard_normal};
//! let mut r = rng(7);
//! let white: Vec<f64> = (0..2000).map(|_| standard_normal(&mut r)).collect();
//! let d = diagnose(&white, &DiagnosticsConfig::default()).unwrap();
//! assert!(d.white && d.gaussian && d.constant_variance, "{}", d.verdict);
//! // AR(1) with ρ = 0.8: not white.
//! let mut x = 0.0;
//! let ar: Vec<f64> = white.iter().map(|e| { x = 0.8 * x + e; x }).collect();
//! let d = diagnose(&ar, &DiagnosticsConfig::default()).unwrap();
//! assert!(!d.white);
//! assert!((d.acf.values[1] - 0.8).abs() < 0.05);
//! ```

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

use fdi_traits::FdiError;
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Number of terms the Kolmogorov series may use (each series converges geometrically; 100 terms
/// are far more than needed for 1e-16 at every argument).
pub const KOLMOGOROV_MAX_TERMS: usize = 100;

/// Knobs of [`diagnose`].
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DiagnosticsConfig {
    /// Overall level of the verdict: each of the three checks flags at `level / 3`.
    pub level: f64,
    /// Confidence of the ACF bands (0.95: ±1.96/√n).
    pub band_confidence: f64,
    /// Lags of the ACF shown (`None`: min(⌊10 log₁₀ n⌋, n − 1)).
    pub acf_lags: Option<usize>,
    /// Ljung–Box lags (`None`: h = min(10 + p, ⌊n/5⌋)).
    pub ljung_box_lags: Option<usize>,
    /// AR coefficients fitted to the series before (whitening): Ljung–Box has h − p dof.
    pub fitted_params: usize,
    /// Number of equal segments whose variances are reported (for figures; not a test).
    pub segments: usize,
}

impl Default for DiagnosticsConfig {
    fn default() -> Self {
        DiagnosticsConfig {
            level: 0.05,
            band_confidence: 0.95,
            acf_lags: None,
            ljung_box_lags: None,
            fitted_params: 0,
            segments: 10,
        }
    }
}

/// The sample autocorrelation with its bands.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Acf {
    /// r_0 = 1, r_1, …, r_L.
    pub values: Vec<f64>,
    /// Half-width of the white-noise band, z/√n.
    pub white_band: f64,
    /// Half-width of Bartlett's band at each lag (0 at lag 0).
    pub bartlett_band: Vec<f64>,
    /// Confidence of the bands.
    pub confidence: f64,
}

/// Ljung–Box portmanteau test.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LjungBox {
    /// Lags summed, h.
    pub lags: usize,
    /// Degrees of freedom, h − p.
    pub dof: usize,
    /// Q.
    pub statistic: f64,
    /// P(χ²(dof) > Q).
    pub p_value: f64,
}

/// Jarque–Bera normality test.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JarqueBera {
    /// JB.
    pub statistic: f64,
    /// P(χ²(2) > JB) = exp(−JB/2).
    pub p_value: f64,
    /// Sample skewness m₃/m₂^{3/2}.
    pub skewness: f64,
    /// Sample kurtosis m₄/m₂² (3 for a Gaussian).
    pub kurtosis: f64,
}

/// The fourth-moment-corrected CUSUM of squares (variance stationarity).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CusumOfSquares {
    /// κ₁ = sup_k |C_k − (k/n) C_n| / √(n ω̂₄).
    pub statistic: f64,
    /// Kolmogorov survival function at κ₁ (asymptotic).
    pub p_value: f64,
    /// The k (1-based count of samples) where the supremum is reached: the most likely change point.
    pub argmax: usize,
}

/// An assumption of the nominal residual-test thresholds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Assumption {
    /// Independent samples (checked by Ljung–Box).
    White,
    /// Gaussian marginal (Jarque–Bera).
    Gaussian,
    /// Constant variance (CUSUM of squares).
    ConstantVariance,
}

impl Assumption {
    /// Plain name.
    pub fn name(self) -> &'static str {
        match self {
            Assumption::White => "white",
            Assumption::Gaussian => "Gaussian",
            Assumption::ConstantVariance => "constant variance",
        }
    }
}

/// What [`diagnose`] found.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ResidualDiagnostics {
    /// Samples used.
    pub samples: usize,
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1).
    pub std: f64,
    /// The overall level of the verdict.
    pub level: f64,
    /// Level of each check (`level / 3`).
    pub check_level: f64,
    /// AR order fitted before (Ljung–Box dof reduction).
    pub fitted_params: usize,
    /// Autocorrelation.
    pub acf: Acf,
    /// Whiteness.
    pub ljung_box: LjungBox,
    /// Gaussianity.
    pub jarque_bera: JarqueBera,
    /// Variance stationarity.
    pub cusum_of_squares: CusumOfSquares,
    /// Variances (n − 1) of `segments` consecutive equal segments (the last takes the remainder).
    pub segment_variances: Vec<f64>,
    /// Ljung–Box does not reject at `check_level`.
    pub white: bool,
    /// Jarque–Bera does not reject.
    pub gaussian: bool,
    /// The CUSUM of squares does not reject.
    pub constant_variance: bool,
    /// The assumptions that fail.
    pub failed: Vec<Assumption>,
    /// Plain-language verdict.
    pub verdict: String,
}

impl ResidualDiagnostics {
    /// True when no assumption fails.
    pub fn passed(&self) -> bool {
        self.failed.is_empty()
    }
}

fn check_series(x: &[f64], min: usize) -> Result<(), FdiError> {
    if x.len() < min {
        return Err(FdiError::invalid(
            "residuals",
            format!("diagnostics need at least {min} samples, got {}", x.len()),
        ));
    }
    if let Some(step) = x.iter().position(|v| !v.is_finite()) {
        return Err(FdiError::NonFinite {
            what: "residual",
            step: step as u64,
        });
    }
    Ok(())
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample autocorrelation r_0..r_L (demeaned, denominator n: statsmodels `acf(adjusted=False)`).
/// Needs ≥ 2 finite samples that are not all equal.
pub fn acf(x: &[f64], max_lag: usize) -> Result<Vec<f64>, FdiError> {
    check_series(x, 2)?;
    let m = mean(x);
    let mut d = Vec::with_capacity(x.len() + LAG_BLOCK);
    d.extend(x.iter().map(|v| v - m));
    let c0: f64 = d.iter().map(|v| v * v).sum();
    acf_of_deviations(d, c0, max_lag)
}

/// [`acf`] from the deviations d = x − x̄ (capacity for [`LAG_BLOCK`] more values spares a copy)
/// and c0 = Σ d² (in ascending order).
fn acf_of_deviations(d: Vec<f64>, c0: f64, max_lag: usize) -> Result<Vec<f64>, FdiError> {
    if c0.is_nan() || c0 <= 0.0 {
        return Err(FdiError::invalid(
            "residuals",
            "the series is constant: its autocorrelation is undefined",
        ));
    }
    let lags = max_lag.min(d.len() - 1);
    Ok(lag_products(d, lags).into_iter().map(|s| s / c0).collect())
}

/// Σ_{i < n−k} d(k + i)·d(i) for k = 0..=lags, each sum taken in ascending i exactly as the plain
/// one-lag-at-a-time loop takes it (the same roundings, bit for bit), but up to [`LAG_BLOCK`] lags
/// per pass over the data: the block's sums are independent chains the compiler keeps in vector
/// registers, instead of one latency-bound chain per lag (≈ 4× faster at 43 lags of 20 000
/// samples, the size the Monte Carlo study diagnoses per run; the fixed-size windows of
/// [`lag_block`] and blocks of up to 16 lags another ≈ 1.6× in a stand-alone micro-benchmark).
fn lag_products(mut d: Vec<f64>, lags: usize) -> Vec<f64> {
    let n = d.len();
    // zero padding, so the block's unused lags (past `lags`) read in bounds; their sums are dropped
    d.resize(n + LAG_BLOCK, 0.0);
    let mut out = Vec::with_capacity(lags + 1);
    let mut k0 = 0;
    while k0 <= lags {
        let rest = lags + 1 - k0;
        // the widest block that is not mostly unused lags
        let b = if rest > 8 {
            lag_block::<16>(&d, n, k0, rest.min(16), &mut out)
        } else if rest > 4 {
            lag_block::<8>(&d, n, k0, rest, &mut out)
        } else {
            lag_block::<4>(&d, n, k0, rest, &mut out)
        };
        k0 += b;
    }
    out
}

/// Appends the sums of lags `k0..k0 + b` (b ≤ B) to `out` (`d` holds n values and ≥ B − 1
/// padding zeros) and returns b.
fn lag_block<const B: usize>(
    d: &[f64],
    n: usize,
    k0: usize,
    b: usize,
    out: &mut Vec<f64>,
) -> usize {
    // −0.0: the neutral element `Iterator::sum` starts from
    let mut acc = [-0.0_f64; B];
    // terms every lag of the block has: the block's largest lag k0 + b − 1 has n − k0 − b + 1
    let common = n - (k0 + b - 1);
    // window i is d[k0 + i .. k0 + i + B]: the B lags' factors of the term with d(i)
    for (w, &di) in d[k0..k0 + common + B - 1].windows(B).zip(&d[..common]) {
        if let Ok(w) = <&[f64; B]>::try_from(w) {
            for (a, x) in acc.iter_mut().zip(w) {
                *a += x * di;
            }
        }
    }
    for (j, a) in acc.iter_mut().enumerate().take(b) {
        let k = k0 + j;
        for i in common..n - k {
            *a += d[k + i] * d[i];
        }
    }
    out.extend_from_slice(&acc[..b]);
    b
}

/// Most lags summed per pass in [`lag_products`].
const LAG_BLOCK: usize = 16;

/// Half-widths of Bartlett's band for r_0..r_L (statsmodels' `acf(alpha=1 − confidence)`):
/// 0 at lag 0, z/√n at lag 1, z √((1 + 2 Σ_{j=1}^{k−1} r_j²)/n) at lag k.
pub fn bartlett_band(r: &[f64], n: usize, confidence: f64) -> Result<Vec<f64>, FdiError> {
    let z = crate::quantiles::normal_upper((1.0 - confidence) / 2.0)?;
    let n = n as f64;
    let mut out = Vec::with_capacity(r.len());
    let mut s = 0.0;
    for k in 0..r.len() {
        out.push(match k {
            0 => 0.0,
            _ => z * ((1.0 + 2.0 * s) / n).sqrt(),
        });
        if k >= 1 {
            s += r[k] * r[k];
        }
    }
    Ok(out)
}

/// The documented lag rule: h = min(10 + p, ⌊n/5⌋).
pub fn ljung_box_lags(n: usize, fitted_params: usize) -> usize {
    (10 + fitted_params).min(n / 5)
}

/// Ljung–Box Q on the autocorrelation `r` (r_0..r_L, L ≥ h) of n samples, with `fitted_params`
/// AR coefficients fitted before: Q = n(n+2) Σ_{k=1}^{h} r_k²/(n − k) ~ χ²(h − p).
pub fn ljung_box(
    r: &[f64],
    n: usize,
    lags: usize,
    fitted_params: usize,
) -> Result<LjungBox, FdiError> {
    if lags == 0 || lags >= r.len() || lags >= n {
        return Err(FdiError::invalid(
            "ljung_box_lags",
            format!(
                "need 1 ≤ h < n and h ≤ the autocorrelation's lags ({}), got h = {lags} with n = {n}",
                r.len().saturating_sub(1)
            ),
        ));
    }
    if fitted_params >= lags {
        return Err(FdiError::invalid(
            "fitted_params",
            format!(
                "Ljung–Box on {lags} lags after {fitted_params} fitted AR coefficients has no degrees of freedom left (n = {n} samples is too short)"
            ),
        ));
    }
    let nf = n as f64;
    let q = nf
        * (nf + 2.0)
        * (1..=lags)
            .map(|k| r[k] * r[k] / (nf - k as f64))
            .sum::<f64>();
    let dof = lags - fitted_params;
    let chi = ChiSquared::new(dof as f64).map_err(|e| FdiError::invalid("dof", format!("{e}")))?;
    Ok(LjungBox {
        lags,
        dof,
        statistic: q,
        p_value: chi.sf(q),
    })
}

/// Jarque–Bera on `x` (≥ 3 finite samples, not all equal; statsmodels `jarque_bera`).
pub fn jarque_bera(x: &[f64]) -> Result<JarqueBera, FdiError> {
    check_series(x, 3)?;
    let m = mean(x);
    let (mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0);
    for v in x {
        let d = v - m;
        let d2 = d * d;
        m2 += d2;
        m3 += d2 * d;
        m4 += d2 * d2;
    }
    jarque_bera_of_sums(x.len(), m2, m3, m4)
}

/// [`jarque_bera`] from the sums Σd², Σd³, Σd⁴ (d = x − x̄, ascending order) of n samples.
fn jarque_bera_of_sums(n: usize, m2: f64, m3: f64, m4: f64) -> Result<JarqueBera, FdiError> {
    let n = n as f64;
    let (m2, m3, m4) = (m2 / n, m3 / n, m4 / n);
    if m2.is_nan() || m2 <= 0.0 {
        return Err(FdiError::invalid(
            "residuals",
            "the series is constant: skewness and kurtosis are undefined",
        ));
    }
    let skewness = m3 / m2.powf(1.5);
    let kurtosis = m4 / (m2 * m2);
    let jb = n / 6.0 * (skewness * skewness + (kurtosis - 3.0).powi(2) / 4.0);
    Ok(JarqueBera {
        statistic: jb,
        p_value: (-jb / 2.0).exp(),
        skewness,
        kurtosis,
    })
}

/// Survival function of the Kolmogorov distribution (sup of a Brownian bridge's |W⁰|):
/// Q(x) = 2 Σ_{j≥1} (−1)^{j−1} e^{−2j²x²} for x ≥ 1, and 1 − (√(2π)/x) Σ_{j≥1}
/// e^{−(2j−1)²π²/(8x²)} below (the two classical series; each stops when its terms no longer change
/// the sum, after at most [`KOLMOGOROV_MAX_TERMS`]). scipy `special.kolmogorov`. Written here
/// because statrs (the crate's distributions) has no Kolmogorov distribution; the series are the
/// textbook ones (e.g. Marsaglia, Tsang & Wang 2003, J. Stat. Softw. 8(18), eq. 1 and its Jacobi
/// transform), checked against scipy to 1e-12.
pub fn kolmogorov_sf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 1.0;
    }
    if x >= 1.0 {
        let mut s = 0.0;
        for j in 1..=KOLMOGOROV_MAX_TERMS {
            let jf = j as f64;
            let t = (-2.0 * jf * jf * x * x).exp();
            s += if j % 2 == 1 { t } else { -t };
            if t < 1e-17 * s.abs() || t == 0.0 {
                break;
            }
        }
        (2.0 * s).clamp(0.0, 1.0)
    } else {
        let c = core::f64::consts::PI * core::f64::consts::PI / (8.0 * x * x);
        let mut s = 0.0;
        for j in 1..=KOLMOGOROV_MAX_TERMS {
            let m = (2 * j - 1) as f64;
            let t = (-m * m * c).exp();
            s += t;
            if t < 1e-17 * s || t == 0.0 {
                break;
            }
        }
        let cdf = (2.0 * core::f64::consts::PI).sqrt() / x * s;
        (1.0 - cdf).clamp(0.0, 1.0)
    }
}

/// The fourth-moment-corrected CUSUM of squares κ₁ of Sansó, Aragó & Carrion (2004) on `x`
/// (≥ 3 finite samples, not all equal), with its asymptotic Kolmogorov p-value.
pub fn cusum_of_squares(x: &[f64]) -> Result<CusumOfSquares, FdiError> {
    check_series(x, 3)?;
    let m = mean(x);
    let total: f64 = x.iter().map(|v| (v - m) * (v - m)).sum();
    cusum_of_squares_of(x, m, total)
}

/// [`cusum_of_squares`] with the mean `m` and `total` = Σ(x − m)² (ascending order) known: ω̂₄
/// and the running sums in one pass (ω̂₄'s check comes first, as when computed before the scan).
fn cusum_of_squares_of(x: &[f64], m: f64, total: f64) -> Result<CusumOfSquares, FdiError> {
    let n = x.len();
    let s2 = total / n as f64;
    // −0.0: where `Iterator::sum` starts
    let mut w4 = -0.0;
    let (mut c, mut best, mut argmax) = (0.0, -1.0, 0);
    for (k, v) in x.iter().enumerate() {
        let d2 = (v - m) * (v - m);
        w4 += (d2 - s2) * (d2 - s2);
        c += d2;
        let b = (c - (k + 1) as f64 / n as f64 * total).abs();
        if b > best {
            best = b;
            argmax = k + 1;
        }
    }
    let w4 = w4 / n as f64;
    if w4.is_nan() || w4 <= 0.0 {
        return Err(FdiError::invalid(
            "residuals",
            "the squared deviations are constant: the CUSUM of squares is undefined",
        ));
    }
    let statistic = best / (n as f64 * w4).sqrt();
    Ok(CusumOfSquares {
        statistic,
        p_value: kolmogorov_sf(statistic),
        argmax,
    })
}

fn segment_variances(x: &[f64], segments: usize) -> Vec<f64> {
    let len = x.len() / segments.max(1);
    if len < 2 {
        return Vec::new();
    }
    (0..segments)
        .map(|i| {
            let s = &x[i * len..if i + 1 == segments {
                x.len()
            } else {
                (i + 1) * len
            }];
            let m = mean(s);
            s.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (s.len() - 1) as f64
        })
        .collect()
}

/// Runs the three checks on a fault-free stretch of residuals `x` (finite; ≥ 20 samples so that
/// the default Ljung–Box rule has h ≥ 4; not constant) and gives the verdict.
pub fn diagnose(x: &[f64], cfg: &DiagnosticsConfig) -> Result<ResidualDiagnostics, FdiError> {
    if !(cfg.level > 0.0 && cfg.level < 1.0) {
        return Err(FdiError::invalid(
            "level",
            format!("must lie in (0, 1), got {}", cfg.level),
        ));
    }
    if !(cfg.band_confidence > 0.0 && cfg.band_confidence < 1.0) {
        return Err(FdiError::invalid(
            "band_confidence",
            format!("must lie in (0, 1), got {}", cfg.band_confidence),
        ));
    }
    check_series(x, 20)?;
    let n = x.len();
    let p = cfg.fitted_params;
    let h = cfg.ljung_box_lags.unwrap_or_else(|| ljung_box_lags(n, p));
    let shown = cfg
        .acf_lags
        .unwrap_or_else(|| ((10.0 * (n as f64).log10()) as usize).min(n - 1));
    // One mean and one pass for the sums every check takes (each check computed alone takes
    // them in the same order, so the results are the same bit for bit): the deviations d for the
    // ACF, Σd² (the ACF's c0, the CUSUM's total, the variance; also Jarque–Bera's m2, which starts
    // from +0.0 rather than −0.0 — no term d² is −0.0, so the sums agree), Σd³ and Σd⁴.
    let m = mean(x);
    let mut d = Vec::with_capacity(n + LAG_BLOCK);
    let (mut ss, mut m3, mut m4) = (-0.0, 0.0, 0.0);
    for v in x {
        let dv = v - m;
        d.push(dv);
        let d2 = dv * dv;
        ss += d2;
        m3 += d2 * dv;
        m4 += d2 * d2;
    }
    let r = acf_of_deviations(d, ss, shown.max(h))?;
    let lb = ljung_box(&r, n, h, p)?;
    let values: Vec<f64> = r[..=shown.min(r.len() - 1)].to_vec();
    let bartlett = bartlett_band(&values, n, cfg.band_confidence)?;
    let z = crate::quantiles::normal_upper((1.0 - cfg.band_confidence) / 2.0)?;
    let jb = jarque_bera_of_sums(n, ss, m3, m4)?;
    let cs = cusum_of_squares_of(x, m, ss)?;
    let std = (ss / (n - 1) as f64).sqrt();
    let check_level = cfg.level / 3.0;
    let white = lb.p_value >= check_level;
    let gaussian = jb.p_value >= check_level;
    let constant_variance = cs.p_value >= check_level;
    let failed: Vec<Assumption> = [
        (white, Assumption::White),
        (gaussian, Assumption::Gaussian),
        (constant_variance, Assumption::ConstantVariance),
    ]
    .into_iter()
    .filter_map(|(ok, a)| (!ok).then_some(a))
    .collect();
    let mut d = ResidualDiagnostics {
        samples: n,
        mean: m,
        std,
        level: cfg.level,
        check_level,
        fitted_params: p,
        acf: Acf {
            values,
            white_band: z / (n as f64).sqrt(),
            bartlett_band: bartlett,
            confidence: cfg.band_confidence,
        },
        ljung_box: lb,
        jarque_bera: jb,
        cusum_of_squares: cs,
        segment_variances: segment_variances(x, cfg.segments),
        white,
        gaussian,
        constant_variance,
        failed,
        verdict: String::new(),
    };
    d.verdict = d.verdict_of(&d.failed);
    Ok(d)
}

impl ResidualDiagnostics {
    /// Why assumption `a` fails, in words with the check's numbers ("not white (Ljung–Box …)").
    pub fn reason(&self, a: Assumption) -> String {
        match a {
            Assumption::White => format!(
                "not white (Ljung–Box Q = {:.4} on {} lags, {} dof, p = {:.3e}; lag-1 autocorrelation {:.3})",
                self.ljung_box.statistic,
                self.ljung_box.lags,
                self.ljung_box.dof,
                self.ljung_box.p_value,
                self.acf.values.get(1).copied().unwrap_or(f64::NAN)
            ),
            Assumption::Gaussian => format!(
                "not Gaussian (Jarque–Bera {:.4}, p = {:.3e}; skewness {:.3}, kurtosis {:.3})",
                self.jarque_bera.statistic,
                self.jarque_bera.p_value,
                self.jarque_bera.skewness,
                self.jarque_bera.kurtosis
            ),
            Assumption::ConstantVariance => format!(
                "of non-constant variance (CUSUM of squares {:.4}, p = {:.3e}, largest change near sample {} of {})",
                self.cusum_of_squares.statistic,
                self.cusum_of_squares.p_value,
                self.cusum_of_squares.argmax,
                self.samples
            ),
        }
    }

    /// The plain-language verdict when `failed` are the failing assumptions.
    pub fn verdict_of(&self, failed: &[Assumption]) -> String {
        let (n, level) = (self.samples, self.check_level);
        if failed.is_empty() {
            format!(
                "the residual is consistent with white Gaussian noise of constant variance (each check at level {level:.4}, {n} samples): the nominal thresholds' assumptions hold"
            )
        } else {
            let reasons: Vec<String> = failed.iter().map(|a| self.reason(*a)).collect();
            format!(
                "the residual is {} (each check at level {level:.4}, {n} samples): the nominal thresholds of the residual tests do not hold",
                reasons.join("; ")
            )
        }
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_checked_acf_and_ljung_box() {
        // x = 1, 2, 3, 4: d = −1.5, −0.5, 0.5, 1.5, Σd² = 5; r1 = (0.75 − 0.25 + 0.75)/5 = 0.25
        let r = acf(&[1.0, 2.0, 3.0, 4.0], 2).unwrap();
        assert_eq!(r[0], 1.0);
        assert!((r[1] - 0.25).abs() < 1e-15, "{r:?}");
        // r2 = (d2 d0 + d3 d1)/5 = (−0.75 − 0.75)/5 = −0.3
        assert!((r[2] + 0.3).abs() < 1e-15);
        // Q = 4·6·(r1²/3) on one lag
        let lb = ljung_box(&r, 4, 1, 0).unwrap();
        assert!((lb.statistic - 24.0 * 0.0625 / 3.0).abs() < 1e-14);
        assert!(ljung_box(&r, 4, 1, 1).is_err());
        assert!(ljung_box(&r, 4, 3, 0).is_err());
    }

    #[test]
    fn blocked_lag_sums_equal_the_one_lag_loop_bit_for_bit() {
        // the definition, one lag at a time in ascending i (the reference the blocks must keep)
        let naive = |d: &[f64], k: usize| d[k..].iter().zip(d).map(|(a, b)| a * b).sum::<f64>();
        let mut s = 0x2545_f491_4f6c_dd1d_u64;
        for n in [1, 2, 7, 8, 9, 17, 100, 1000] {
            let d: Vec<f64> = (0..n)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0 + 1e-3 * (s % 7) as f64
                })
                .collect();
            for lags in [0, 1, 7, 8, 9, 15, 16, 43, n - 1] {
                let lags = lags.min(n - 1);
                let got = lag_products(d.clone(), lags);
                assert_eq!(got.len(), lags + 1);
                for (k, g) in got.iter().enumerate() {
                    assert_eq!(g.to_bits(), naive(&d, k).to_bits(), "n = {n}, lag {k}");
                }
            }
        }
        // an all-zero lag keeps the sign of `Iterator::sum`'s −0.0 start
        let d = [0.0, 1.0, 0.0];
        let got = lag_products(d.to_vec(), 2);
        assert_eq!(got[1].to_bits(), naive(&d, 1).to_bits());
    }

    /// The residual diagnostics as written before the one-pass sums (each check on its own, the
    /// ACF one lag at a time): the reference the fused [`diagnose`] must equal bit for bit.
    mod reference {
        use super::super::{
            Acf, Assumption, CusumOfSquares, DiagnosticsConfig, JarqueBera, ResidualDiagnostics,
            bartlett_band, check_series, kolmogorov_sf, ljung_box, ljung_box_lags, mean,
            segment_variances,
        };
        use alloc::string::String;
        use alloc::vec::Vec;
        use fdi_traits::FdiError;

        pub(super) fn acf(x: &[f64], max_lag: usize) -> Result<Vec<f64>, FdiError> {
            check_series(x, 2)?;
            let m = mean(x);
            let d: Vec<f64> = x.iter().map(|v| v - m).collect();
            let c0: f64 = d.iter().map(|v| v * v).sum();
            if c0.is_nan() || c0 <= 0.0 {
                return Err(FdiError::invalid(
                    "residuals",
                    "the series is constant: its autocorrelation is undefined",
                ));
            }
            let lags = max_lag.min(x.len() - 1);
            Ok((0..=lags)
                .map(|k| d[k..].iter().zip(&d).map(|(a, b)| a * b).sum::<f64>() / c0)
                .collect())
        }

        pub(super) fn jarque_bera(x: &[f64]) -> Result<JarqueBera, FdiError> {
            check_series(x, 3)?;
            let n = x.len() as f64;
            let m = mean(x);
            let (mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0);
            for v in x {
                let d = v - m;
                let d2 = d * d;
                m2 += d2;
                m3 += d2 * d;
                m4 += d2 * d2;
            }
            let (m2, m3, m4) = (m2 / n, m3 / n, m4 / n);
            if m2.is_nan() || m2 <= 0.0 {
                return Err(FdiError::invalid(
                    "residuals",
                    "the series is constant: skewness and kurtosis are undefined",
                ));
            }
            let skewness = m3 / m2.powf(1.5);
            let kurtosis = m4 / (m2 * m2);
            let jb = n / 6.0 * (skewness * skewness + (kurtosis - 3.0).powi(2) / 4.0);
            Ok(JarqueBera {
                statistic: jb,
                p_value: (-jb / 2.0).exp(),
                skewness,
                kurtosis,
            })
        }

        pub(super) fn cusum_of_squares(x: &[f64]) -> Result<CusumOfSquares, FdiError> {
            check_series(x, 3)?;
            let n = x.len();
            let m = mean(x);
            let total: f64 = x.iter().map(|v| (v - m) * (v - m)).sum();
            let s2 = total / n as f64;
            let w4 = x
                .iter()
                .map(|v| {
                    let d2 = (v - m) * (v - m);
                    (d2 - s2) * (d2 - s2)
                })
                .sum::<f64>()
                / n as f64;
            if w4.is_nan() || w4 <= 0.0 {
                return Err(FdiError::invalid(
                    "residuals",
                    "the squared deviations are constant: the CUSUM of squares is undefined",
                ));
            }
            let (mut c, mut best, mut argmax) = (0.0, -1.0, 0);
            for (k, v) in x.iter().enumerate() {
                c += (v - m) * (v - m);
                let b = (c - (k + 1) as f64 / n as f64 * total).abs();
                if b > best {
                    best = b;
                    argmax = k + 1;
                }
            }
            let statistic = best / (n as f64 * w4).sqrt();
            Ok(CusumOfSquares {
                statistic,
                p_value: kolmogorov_sf(statistic),
                argmax,
            })
        }

        pub(super) fn diagnose(
            x: &[f64],
            cfg: &DiagnosticsConfig,
        ) -> Result<ResidualDiagnostics, FdiError> {
            if !(cfg.level > 0.0 && cfg.level < 1.0) {
                return Err(FdiError::invalid(
                    "level",
                    format!("must lie in (0, 1), got {}", cfg.level),
                ));
            }
            if !(cfg.band_confidence > 0.0 && cfg.band_confidence < 1.0) {
                return Err(FdiError::invalid(
                    "band_confidence",
                    format!("must lie in (0, 1), got {}", cfg.band_confidence),
                ));
            }
            check_series(x, 20)?;
            let n = x.len();
            let p = cfg.fitted_params;
            let h = cfg.ljung_box_lags.unwrap_or_else(|| ljung_box_lags(n, p));
            let shown = cfg
                .acf_lags
                .unwrap_or_else(|| ((10.0 * (n as f64).log10()) as usize).min(n - 1));
            let r = acf(x, shown.max(h))?;
            let lb = ljung_box(&r, n, h, p)?;
            let values: Vec<f64> = r[..=shown.min(r.len() - 1)].to_vec();
            let bartlett = bartlett_band(&values, n, cfg.band_confidence)?;
            let z = crate::quantiles::normal_upper((1.0 - cfg.band_confidence) / 2.0)?;
            let jb = jarque_bera(x)?;
            let cs = cusum_of_squares(x)?;
            let m = mean(x);
            let std = (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64).sqrt();
            let check_level = cfg.level / 3.0;
            let white = lb.p_value >= check_level;
            let gaussian = jb.p_value >= check_level;
            let constant_variance = cs.p_value >= check_level;
            let failed: Vec<Assumption> = [
                (white, Assumption::White),
                (gaussian, Assumption::Gaussian),
                (constant_variance, Assumption::ConstantVariance),
            ]
            .into_iter()
            .filter_map(|(ok, a)| (!ok).then_some(a))
            .collect();
            let mut d = ResidualDiagnostics {
                samples: n,
                mean: m,
                std,
                level: cfg.level,
                check_level,
                fitted_params: p,
                acf: Acf {
                    values,
                    white_band: z / (n as f64).sqrt(),
                    bartlett_band: bartlett,
                    confidence: cfg.band_confidence,
                },
                ljung_box: lb,
                jarque_bera: jb,
                cusum_of_squares: cs,
                segment_variances: segment_variances(x, cfg.segments),
                white,
                gaussian,
                constant_variance,
                failed,
                verdict: String::new(),
            };
            d.verdict = d.verdict_of(&d.failed);
            Ok(d)
        }
    }

    fn series(seed: u64, n: usize, kind: u32) -> Vec<f64> {
        let mut s = seed | 1;
        let mut u = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut ar = 0.0;
        (0..n)
            .map(|k| {
                let g = (-2.0 * u().ln()).sqrt() * (2.0 * core::f64::consts::PI * u()).cos();
                match kind {
                    0 => g,
                    1 => {
                        ar = 0.8 * ar + g;
                        ar
                    }
                    2 => g * g * g,                             // heavy tails
                    3 => g * (1.0 + 0.5 * k as f64 / n as f64), // variance drift
                    4 => 1e-6 * g + 3e-3,                       // the study's scale, offset
                    5 => (k % 3) as f64,                        // few values, ties
                    6 => 1e150 * g,                             // squares near overflow
                    7 => 1e200 * g,                             // squares overflow to ∞
                    8 => {
                        if k % 2 == 0 {
                            1.0
                        } else {
                            -1.0
                        }
                    } // constant squares
                    _ => 5.0,                                   // constant
                }
            })
            .collect()
    }

    #[test]
    fn fused_diagnose_equals_the_checks_computed_alone() {
        for kind in 0..10 {
            for (seed, n) in [
                (1u64, 20usize),
                (2, 21),
                (3, 57),
                (4, 500),
                (5, 2000),
                (6, 20_000),
            ] {
                let x = series(seed * 31 + kind as u64, n, kind);
                for cfg in [
                    DiagnosticsConfig::default(),
                    DiagnosticsConfig {
                        fitted_params: 3,
                        acf_lags: Some(30),
                        segments: 7,
                        ..Default::default()
                    },
                    DiagnosticsConfig {
                        ljung_box_lags: Some(4),
                        acf_lags: Some(2),
                        ..Default::default()
                    },
                ] {
                    let got = diagnose(&x, &cfg);
                    let want = reference::diagnose(&x, &cfg);
                    // Debug prints every f64 so that it reads back to the same bits
                    assert_eq!(
                        format!("{got:?}"),
                        format!("{want:?}"),
                        "kind {kind}, n {n}"
                    );
                }
                assert_eq!(
                    format!("{:?}", acf(&x, 50)),
                    format!("{:?}", reference::acf(&x, 50))
                );
                assert_eq!(
                    format!("{:?}", jarque_bera(&x)),
                    format!("{:?}", reference::jarque_bera(&x))
                );
                assert_eq!(
                    format!("{:?}", cusum_of_squares(&x)),
                    format!("{:?}", reference::cusum_of_squares(&x))
                );
            }
        }
    }

    #[test]
    fn refuses_bad_series() {
        assert!(matches!(
            diagnose(&[1.0; 50], &DiagnosticsConfig::default()),
            Err(FdiError::InvalidConfig { .. })
        ));
        let mut x: Vec<f64> = (0..50).map(|k| k as f64).collect();
        x[7] = f64::NAN;
        assert!(matches!(
            diagnose(&x, &DiagnosticsConfig::default()),
            Err(FdiError::NonFinite { step: 7, .. })
        ));
        assert!(diagnose(&x[..10], &DiagnosticsConfig::default()).is_err());
        let cfg = DiagnosticsConfig {
            level: 1.5,
            ..Default::default()
        };
        assert!(diagnose(&x[8..], &cfg).is_err());
    }

    #[test]
    fn kolmogorov_limits() {
        assert_eq!(kolmogorov_sf(0.0), 1.0);
        assert_eq!(kolmogorov_sf(-1.0), 1.0);
        assert!(kolmogorov_sf(f64::NAN).is_nan());
        assert_eq!(kolmogorov_sf(40.0), 0.0);
        // both series agree where they meet
        let (a, b) = (kolmogorov_sf(1.0 - 1e-12), kolmogorov_sf(1.0));
        assert!((a - b).abs() < 1e-11);
    }
}
