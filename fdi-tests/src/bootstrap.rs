//! Thresholds from one fault-free stretch of dependent data: the **circular block bootstrap** of a
//! per-sample statistic's quantiles, with the block length chosen by the Politis–White rule.
//!
//! A residual test's statistic on a recording is strongly dependent (a window test of length N is
//! correlated over N lags, and real residuals are coloured too), so the iid order-statistic
//! interval of a quantile ([`crate::metrics::quantile_ranks`]) is far too narrow. The circular
//! block bootstrap (Politis & Romano 1992) resamples blocks of `L` consecutive values, starting at
//! uniformly drawn positions of the series wrapped into a circle, keeps their dependence inside a
//! block and estimates the quantile's sampling distribution from `B` resamples; the interval is the
//! percentile interval of the `B` resampled quantiles.
//!
//! * **Quantile**: the inverse of the empirical distribution function (type 1), `x₍⌈n·p⌉₎`, so at
//!   most `n·(1 − p)` values lie above the `p`-quantile — the convention of
//!   [`crate::calibrate::QuantileSketch::upper_threshold`]. [`tail_levels`] maps a target
//!   false-alarm rate and a [`Mode`] to the levels the way [`crate::Calibrator::bounds`] does
//!   (two-sided: half the rate in each tail).
//! * **Block length** ([`BlockLength::Auto`]): Politis & White (2004), *Automatic block-length
//!   selection for the dependent bootstrap*, Econometric Reviews 23(1), with the correction of
//!   Patton, Politis & White (2009), Econometric Reviews 28(4): `L = (2Ĝ²/D̂_CB)^{1/3} n^{1/3}`,
//!   `D̂_CB = (4/3) ĝ(0)²`, with the flat-top lag window over `M = 2m̂` autocovariances (m̂ the first
//!   lag after which `K_n = max(5, ⌊log₁₀ n⌋)` autocorrelations are below `2√(log₁₀ n / n)`),
//!   capped at `⌈min(3√n, n/3)⌉`. The rule targets the variance of the mean; for a quantile it is
//!   the usual practical choice (Lahiri 2003, *Resampling Methods for Dependent Data*, ch. 7), of
//!   the right order `n^{1/3}`. It is computed exactly as `arch` 9.0.0's `optimal_block_length`
//!   (`tools/reference/bootstrap_reference.py` checks it).
//! * **Reproducible**: the generator is ChaCha8 from `seed`; the same data and configuration give
//!   the same interval on every platform.
//! * **Bounded**: at most [`MAX_RESAMPLES`] resamples and [`MAX_WORK`] resampled values in all;
//!   beyond that the call is refused with [`FdiError::InvalidConfig`], not run for hours.
//!
//! ```
//! use fdi_tests::bootstrap::{BlockLength, BootstrapConfig, block_bootstrap_quantiles};
//! // An AR(1) series x(k) = 0.8 x(k−1) + e(k) from a simple deterministic "noise".
//! let mut x = vec![0.0f64; 4000];
//! for k in 1..x.len() {
//!     let e = ((k as f64 * 0.618_033_988_75).fract() - 0.5) * 3.4;
//!     x[k] = 0.8 * x[k - 1] + e;
//! }
//! let cfg = BootstrapConfig { resamples: 400, ..BootstrapConfig::default() };
//! let q = block_bootstrap_quantiles(&x, &[0.9], &cfg).unwrap();
//! let q90 = q.quantiles[0];
//! assert!(q90.interval.low <= q90.estimate && q90.estimate <= q90.interval.high);
//! assert!(q.block_length > 1); // dependent data: blocks longer than one sample
//! ```

use alloc::vec::Vec;

use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use fdi_traits::FdiError;

use crate::common::Mode;
use crate::metrics::Interval;

/// Largest number of bootstrap resamples accepted.
pub const MAX_RESAMPLES: u32 = 100_000;

/// Largest total number of resampled values (resamples × series length) accepted: about a minute
/// of selection work on one core.
pub const MAX_WORK: u64 = 5_000_000_000;

/// Fewest values a series must have to be bootstrapped.
pub const MIN_SAMPLES: usize = 20;

/// How the block length is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BlockLength {
    /// The Politis–White rule for the circular bootstrap ([`politis_white`]).
    Auto,
    /// A fixed length in samples (1: the iid bootstrap).
    Fixed(usize),
}

/// Settings of [`block_bootstrap_quantiles`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BootstrapConfig {
    /// Number of resamples B (1 ..= [`MAX_RESAMPLES`]).
    pub resamples: u32,
    /// Confidence level of the percentile interval, in (0, 1).
    pub confidence: f64,
    /// Block length.
    pub block: BlockLength,
    /// Seed of the ChaCha8 generator.
    pub seed: u64,
}

impl Default for BootstrapConfig {
    /// 1000 resamples, 95 %, automatic block length, seed 1.
    fn default() -> Self {
        BootstrapConfig {
            resamples: 1000,
            confidence: 0.95,
            block: BlockLength::Auto,
            seed: 1,
        }
    }
}

/// One quantile with its bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantileInterval {
    /// Level p.
    pub p: f64,
    /// The empirical p-quantile of the series (type 1).
    pub estimate: f64,
    /// Percentile interval of the resampled p-quantiles at the configured confidence.
    pub interval: Interval,
}

/// The result of [`block_bootstrap_quantiles`].
#[derive(Clone, Debug, PartialEq)]
pub struct BootstrapQuantiles {
    /// Values used (the finite ones).
    pub samples: usize,
    /// Block length used, samples.
    pub block_length: usize,
    /// Resamples drawn.
    pub resamples: u32,
    /// One entry per requested level, in order.
    pub quantiles: Vec<QuantileInterval>,
}

/// The levels (lower, upper) whose quantiles bound a region with false-alarm rate `rate` under
/// `mode` — [`crate::Calibrator::bounds`]'s convention for a per-sample target: `Upper` puts the
/// whole rate above (`p = 1 − rate`), `TwoSided` half in each tail.
pub fn tail_levels(mode: Mode, rate: f64) -> Result<(Option<f64>, f64), FdiError> {
    if !(rate.is_finite() && rate > 0.0 && rate < 1.0) {
        return Err(FdiError::invalid(
            "target",
            format!("false-alarm target must lie in (0, 1), got {rate}"),
        ));
    }
    Ok(match mode {
        Mode::Upper => (None, 1.0 - rate),
        Mode::TwoSided => (Some(0.5 * rate), 1.0 - 0.5 * rate),
    })
}

/// The empirical p-quantile (type 1, `x₍⌈n·p⌉₎`) of `v`, which it reorders. `v` must not be empty
/// and hold no NaN; `p` in (0, 1).
fn select_quantile(v: &mut [f64], p: f64) -> f64 {
    let n = v.len();
    let rank = ((n as f64 * p).ceil() as usize).clamp(1, n);
    let (_, x, _) = v.select_nth_unstable_by(rank - 1, f64::total_cmp);
    *x
}

/// The empirical p-quantile (type 1) of the finite values of `x`; `None` when there are none.
pub fn empirical_quantile(x: &[f64], p: f64) -> Option<f64> {
    let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    (!v.is_empty() && p > 0.0 && p < 1.0).then(|| select_quantile(&mut v, p))
}

/// The Politis–White (2004, corrected 2009) block length for the circular block bootstrap of `x`
/// (see the module docs), in samples as a real number, at least 1. `x` needs [`MIN_SAMPLES`]
/// finite values; a constant series gives 1.
pub fn politis_white(x: &[f64]) -> Result<f64, FdiError> {
    let n = x.len();
    if n < MIN_SAMPLES || x.iter().any(|v| !v.is_finite()) {
        return Err(FdiError::invalid(
            "series",
            format!("need at least {MIN_SAMPLES} finite values, got {n} values"),
        ));
    }
    let nf = n as f64;
    let mean = x.iter().sum::<f64>() / nf;
    let eps: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let b_max = (3.0 * nf.sqrt()).min(nf / 3.0).ceil();
    let kn = 5usize.max(nf.log10() as usize);
    let m_max = nf.sqrt().ceil() as usize + kn;
    let cv = 2.0 * (nf.log10() / nf).sqrt();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut acv = vec![0.0; m_max + 1];
    let mut abs_acorr = vec![0.0; m_max + 1];
    let mut opt_m = None;
    // The loop is bounded by m_max = ⌈√n⌉ + K_n lags (≤ n/2 for n ≥ 20).
    for i in 0..=m_max.min(n - 2) {
        let v1 = dot(&eps[i + 1..], &eps[i + 1..]);
        let v2 = dot(&eps[..n - i - 1], &eps[..n - i - 1]);
        let cross = dot(&eps[i..], &eps[..n - i]);
        acv[i] = cross / nf;
        abs_acorr[i] = if v1 > 0.0 && v2 > 0.0 {
            cross.abs() / (v1 * v2).sqrt()
        } else {
            0.0
        };
        if i >= kn && opt_m.is_none() && abs_acorr[i - kn..i].iter().all(|&r| r < cv) {
            opt_m = Some(i - kn);
        }
    }
    if acv[0] <= 0.0 {
        return Ok(1.0);
    }
    let m = match opt_m {
        Some(m) => (2 * m.max(1)).min(m_max),
        None => m_max,
    };
    let (mut g, mut lr) = (0.0, acv[0]);
    for k in 1..=m.min(acv.len() - 1) {
        let r = k as f64 / m as f64;
        let lam = if r <= 0.5 { 1.0 } else { 2.0 * (1.0 - r) };
        g += 2.0 * lam * k as f64 * acv[k];
        lr += 2.0 * lam * acv[k];
    }
    let d_cb = 4.0 / 3.0 * lr * lr;
    if d_cb.is_nan() || d_cb <= 0.0 {
        return Ok(b_max.max(1.0));
    }
    let b = (2.0 * g * g / d_cb).cbrt() * nf.cbrt();
    Ok(b.min(b_max).max(1.0))
}

/// Circular block bootstrap of the p-quantiles of `x` for each level of `ps`: the empirical
/// quantiles and their percentile intervals (module docs). Non-finite values (warm-up, invalid
/// samples) are dropped first. Errors: fewer than [`MIN_SAMPLES`] finite values, a level outside
/// (0, 1), a confidence outside (0, 1), 0 or more than [`MAX_RESAMPLES`] resamples, more than
/// [`MAX_WORK`] resampled values, or a fixed block length of 0 or beyond the series.
pub fn block_bootstrap_quantiles(
    x: &[f64],
    ps: &[f64],
    cfg: &BootstrapConfig,
) -> Result<BootstrapQuantiles, FdiError> {
    let data: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let n = data.len();
    if n < MIN_SAMPLES {
        return Err(FdiError::invalid(
            "series",
            format!("need at least {MIN_SAMPLES} finite values, got {n}"),
        ));
    }
    if let Some(p) = ps.iter().find(|p| !(**p > 0.0 && **p < 1.0)) {
        return Err(FdiError::invalid(
            "p",
            format!("quantile level must lie in (0, 1), got {p}"),
        ));
    }
    let c = cfg.confidence;
    if !(c.is_finite() && c > 0.0 && c < 1.0) {
        return Err(FdiError::invalid(
            "confidence",
            format!("confidence level must lie in (0, 1), got {c}"),
        ));
    }
    if cfg.resamples == 0 || cfg.resamples > MAX_RESAMPLES {
        return Err(FdiError::invalid(
            "resamples",
            format!(
                "need 1 ..= {MAX_RESAMPLES} resamples, got {}",
                cfg.resamples
            ),
        ));
    }
    let work = cfg.resamples as u64 * n as u64;
    if work > MAX_WORK {
        return Err(FdiError::invalid(
            "resamples",
            format!(
                "{} resamples of {n} values is {work} values to resample, beyond the cap of {MAX_WORK}; use fewer resamples or a shorter segment",
                cfg.resamples
            ),
        ));
    }
    let block = match cfg.block {
        BlockLength::Auto => politis_white(&data)?.round() as usize,
        BlockLength::Fixed(l) if l >= 1 && l <= n => l,
        BlockLength::Fixed(l) => {
            return Err(FdiError::invalid(
                "block_length",
                format!("must lie in 1 ..= {n} (the series length), got {l}"),
            ));
        }
    }
    .clamp(1, n);
    let mut sorted = data.clone();
    let estimates: Vec<f64> = ps
        .iter()
        .map(|&p| select_quantile(&mut sorted, p))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let b = cfg.resamples as usize;
    let mut boot: Vec<Vec<f64>> = ps.iter().map(|_| Vec::with_capacity(b)).collect();
    let mut buf = vec![0.0; n];
    for _ in 0..b {
        let mut filled = 0;
        while filled < n {
            let start = rng.random_range(0..n as u64) as usize;
            let take = block.min(n - filled);
            for j in 0..take {
                buf[filled + j] = data[(start + j) % n];
            }
            filled += take;
        }
        for (q, &p) in boot.iter_mut().zip(ps) {
            q.push(select_quantile(&mut buf, p));
        }
    }
    let lo = 0.5 * (1.0 - c);
    let quantiles = ps
        .iter()
        .zip(estimates)
        .zip(boot.iter_mut())
        .map(|((&p, estimate), q)| {
            let low = select_quantile(q, lo);
            let high = select_quantile(q, 1.0 - lo);
            QuantileInterval {
                p,
                estimate,
                interval: Interval { low, high },
            }
        })
        .collect();
    Ok(BootstrapQuantiles {
        samples: n,
        block_length: block,
        resamples: cfg.resamples,
        quantiles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::quantile_ranks;
    use rand_distr::{Distribution, StandardNormal};

    fn ar1(n: usize, rho: f64, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let s = (1.0 - rho * rho).sqrt();
        let mut x = Vec::with_capacity(n);
        let mut v: f64 = StandardNormal.sample(&mut rng);
        for _ in 0..n {
            x.push(v);
            let e: f64 = StandardNormal.sample(&mut rng);
            v = rho * v + s * e;
        }
        x
    }

    fn weyl(k: usize) -> f64 {
        ((k as f64 * 0.618_033_988_75) % 1.0 - 0.5) * 3.4
    }

    #[test]
    fn politis_white_equals_arch() {
        // arch 9.0.0 `optimal_block_length(x)["circular"]`, numpy 2.4.6, on the same series
        // (tools/reference/bootstrap_reference.py builds them with the same f64 operations).
        let ar = |n: usize, rho: f64| {
            let mut x = vec![0.0; n];
            for k in 1..n {
                x[k] = rho * x[k - 1] + weyl(k);
            }
            x
        };
        let (n, w) = (4000, 50);
        let e: Vec<f64> = (0..n + w).map(weyl).collect();
        let ms: Vec<f64> = (0..n)
            .map(|k| e[k..k + w].iter().fold(0.0, |a, b| a + b))
            .collect();
        for (x, want) in [
            (ar(3000, 0.8), 165.0),
            (ar(500, 0.3), 68.0),
            (ms, 55.386_766_354_335_93),
        ] {
            let got = politis_white(&x).unwrap();
            assert!((got - want).abs() <= 1e-9 * want, "{got} vs arch {want}");
        }
    }

    #[test]
    fn type1_quantile_by_hand() {
        let x = [5.0, 1.0, 4.0, 2.0, 3.0];
        // ⌈5·0.5⌉ = 3rd smallest, ⌈5·0.9⌉ = 5th, ⌈5·0.21⌉ = 2nd.
        assert_eq!(empirical_quantile(&x, 0.5), Some(3.0));
        assert_eq!(empirical_quantile(&x, 0.9), Some(5.0));
        assert_eq!(empirical_quantile(&x, 0.21), Some(2.0));
        assert_eq!(empirical_quantile(&[f64::NAN], 0.5), None);
    }

    #[test]
    fn tail_levels_split_like_the_calibrator() {
        assert_eq!(tail_levels(Mode::Upper, 0.1).unwrap(), (None, 0.9));
        assert_eq!(
            tail_levels(Mode::TwoSided, 0.1).unwrap(),
            (Some(0.05), 0.95)
        );
        assert!(matches!(
            tail_levels(Mode::Upper, 1.0),
            Err(FdiError::InvalidConfig {
                field: "target",
                ..
            })
        ));
    }

    #[test]
    fn politis_white_matches_theory_on_ar1() {
        // Theory for AR(1) with coefficient ρ (γ(k) = σ²ρ^|k|): g(0) = σ²(1+ρ)/(1−ρ),
        // G = Σ|k|γ(k) = 2σ²ρ/(1−ρ)², L = (1.5 G²/g(0)²)^{1/3} n^{1/3}. Mean over 20 series.
        let (n, rho) = (20_000usize, 0.5f64);
        let g0 = (1.0 + rho) / (1.0 - rho);
        let g = 2.0 * rho / ((1.0 - rho) * (1.0 - rho));
        let theory = (1.5 * g * g / (g0 * g0)).cbrt() * (n as f64).cbrt();
        let mean = (0..20)
            .map(|s| politis_white(&ar1(n, rho, 100 + s)).unwrap())
            .sum::<f64>()
            / 20.0;
        assert!(
            (mean / theory - 1.0).abs() < 0.25,
            "mean {mean}, theory {theory}"
        );
        // White noise: L near 1.
        let w = politis_white(&ar1(n, 0.0, 7)).unwrap();
        assert!(w < 4.0, "{w}");
    }

    #[test]
    fn iid_bootstrap_reproduces_the_order_statistic_interval() {
        // On iid data the bootstrap distribution of the quantile is that of x(rank) with
        // rank ~ Binomial(n, p): its percentile interval spans about the order-statistic ranks.
        let n = 4000;
        let mut x = ar1(n, 0.0, 3);
        let cfg = BootstrapConfig {
            resamples: 2000,
            block: BlockLength::Fixed(1),
            seed: 11,
            confidence: 0.95,
        };
        let r = block_bootstrap_quantiles(&x, &[0.9], &cfg).unwrap();
        let q = r.quantiles[0];
        x.sort_by(f64::total_cmp);
        let rank = |v: f64| x.iter().position(|&a| a == v).unwrap() as f64 + 1.0;
        let (l, u) = quantile_ranks(n as u64, 0.9, 0.95).unwrap().unwrap();
        let half = 0.5 * (u - l) as f64;
        for (got, want) in [(rank(q.interval.low), l), (rank(q.interval.high), u)] {
            assert!(
                (got - want as f64).abs() < 0.2 * half,
                "rank {got} vs order-statistic rank {want} (half width {half})"
            );
        }
        assert_eq!(q.estimate, x[(0.9 * n as f64).ceil() as usize - 1]);
    }

    #[test]
    fn block_bootstrap_covers_on_ar1_where_the_iid_one_does_not() {
        // ρ = 0.9: the true 0.9-quantile is z₀.₉ = 1.2815515655446004 (scipy.stats.norm.ppf(0.9),
        // scipy 1.17.1; stationary variance 1). 120 series of 2000 values; nominal 90 %.
        let q_true = 1.281_551_565_544_600_4;
        let (reps, n) = (120u64, 2000usize);
        let mut hits = [0u64; 2];
        let mut width = [0.0; 2];
        for r in 0..reps {
            let x = ar1(n, 0.9, 1000 + r);
            for (i, block) in [BlockLength::Auto, BlockLength::Fixed(1)]
                .into_iter()
                .enumerate()
            {
                let cfg = BootstrapConfig {
                    resamples: 300,
                    confidence: 0.9,
                    block,
                    seed: r,
                };
                let q = block_bootstrap_quantiles(&x, &[0.9], &cfg)
                    .unwrap()
                    .quantiles[0];
                hits[i] += q.interval.contains(q_true) as u64;
                width[i] += q.interval.high - q.interval.low;
            }
        }
        let ci = |k| crate::metrics::clopper_pearson(k, reps, 0.99).unwrap();
        // The block bootstrap's coverage is consistent with ≥ 80 % (finite-n percentile intervals
        // of quantiles under-cover a little); the iid one misses most of the time.
        assert!(ci(hits[0]).high >= 0.8, "block coverage {}/{reps}", hits[0]);
        assert!(ci(hits[1]).high < 0.7, "iid coverage {}/{reps}", hits[1]);
        assert!(width[0] > 1.5 * width[1], "widths {width:?}");
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let x = ar1(100, 0.0, 1);
        let cfg = BootstrapConfig::default();
        let field = |r: Result<BootstrapQuantiles, FdiError>| match r {
            Err(FdiError::InvalidConfig { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            field(block_bootstrap_quantiles(&x[..10], &[0.5], &cfg)),
            "series"
        );
        assert_eq!(field(block_bootstrap_quantiles(&x, &[1.0], &cfg)), "p");
        let c = BootstrapConfig {
            resamples: 0,
            ..cfg
        };
        assert_eq!(
            field(block_bootstrap_quantiles(&x, &[0.5], &c)),
            "resamples"
        );
        let c = BootstrapConfig {
            resamples: MAX_RESAMPLES,
            ..cfg
        };
        let big = vec![0.0; (MAX_WORK / MAX_RESAMPLES as u64) as usize + 1];
        assert_eq!(
            field(block_bootstrap_quantiles(&big, &[0.5], &c)),
            "resamples"
        );
        let c = BootstrapConfig {
            block: BlockLength::Fixed(0),
            ..cfg
        };
        assert_eq!(
            field(block_bootstrap_quantiles(&x, &[0.5], &c)),
            "block_length"
        );
        let c = BootstrapConfig {
            confidence: 1.0,
            ..cfg
        };
        assert_eq!(
            field(block_bootstrap_quantiles(&x, &[0.5], &c)),
            "confidence"
        );
        // A constant series: block length 1, a degenerate interval.
        let r = block_bootstrap_quantiles(&[2.0; 50], &[0.9], &cfg).unwrap();
        assert_eq!(r.block_length, 1);
        assert_eq!(
            r.quantiles[0].interval,
            Interval {
                low: 2.0,
                high: 2.0
            }
        );
    }
}
