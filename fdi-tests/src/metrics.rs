//! Detection metrics for Monte Carlo studies (SPEC 8), as mergeable accumulators.
//!
//! Per test and threshold: per-sample false-alarm rate before the fault, probability of ≥ 1 false
//! alarm per run, detection rate within a horizon, detection delay (mean, median, p90) and ARL0,
//! each with a confidence interval.
//!
//! * Rates: Clopper–Pearson (exact, via statrs Beta quantiles polished to ~1e-13, see
//!   [`crate::quantiles`]) and Wilson. For the per-sample rate, alarms of overlapping windows come
//!   in clusters (research note A4: mean cluster length 4), so the binomial interval is too narrow;
//!   [`BatchMeans`] gives the honest one.
//! * Every accumulator merges exactly (integer counts; delays are stored one f64 per detected run
//!   and sorted before any statistic is computed), so results are identical for any sharding and any
//!   merge order. One f64 per run is bounded by the number of runs (8 bytes × 10⁶ runs = 8 MB) and
//!   makes median and p90 exact; a histogram would bound memory further but make them approximate.
//!
//! ```
//! use fdi_tests::metrics::{Metrics, RunScore, ScoringConfig};
//! use fdi_traits::{Bounds, Decision};
//! let cfg = ScoringConfig { monitor_start: 10, fault_at: Some(100), horizon: 50, batch_len: 10 };
//! let mut m = Metrics::default();
//! for run in 0..20u64 {
//!     let mut s = RunScore::new(cfg);
//!     for k in 0..200u64 {
//!         // one false alarm at k = 50 in even runs; detection 5 + run samples after the fault
//!         let alarm = (k == 50 && run % 2 == 0) || k >= 105 + run;
//!         let d = if alarm { Decision::Alarm { statistic: 9.0, bounds: Bounds::upper(1.0) } }
//!                 else { Decision::NoFault { statistic: 0.0, bounds: Bounds::upper(1.0) } };
//!         s.observe(k, &d);
//!     }
//!     m.add(&s.finish());
//! }
//! let sum = m.summary(0.95, 1e-4).unwrap();
//! assert_eq!(sum.per_run_false_alarm.unwrap().rate, 0.5);
//! assert_eq!(sum.per_sample_false_alarm.unwrap().rate, 10.0 / (20.0 * 90.0));
//! let delay = sum.delay.unwrap();
//! assert!((delay.median - 14.5e-4).abs() < 1e-12); // delays 5..=24 samples
//! assert_eq!(sum.detection.unwrap().rate, 1.0);
//! assert_eq!(sum.arl1, Some(15.5));
//! ```

use statrs::distribution::{Binomial, DiscreteCDF};

use fdi_traits::{Decision, FdiError};

use crate::quantiles;

/// A two-sided confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

impl Interval {
    /// True if `x` lies in `[low, high]`.
    pub fn contains(&self, x: f64) -> bool {
        self.low <= x && x <= self.high
    }
}

fn check_confidence(c: f64) -> Result<(), FdiError> {
    if c.is_finite() && c > 0.0 && c < 1.0 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            "confidence",
            format!("confidence level must lie in (0, 1), got {c}"),
        ))
    }
}

fn check_counts(k: u64, n: u64) -> Result<(), FdiError> {
    if n == 0 {
        return Err(FdiError::invalid("trials", "need at least one trial"));
    }
    if k > n {
        return Err(FdiError::invalid(
            "events",
            format!("{k} events exceed {n} trials"),
        ));
    }
    Ok(())
}

/// Two-sided Clopper–Pearson ("exact") interval for k events in n trials at level `confidence`:
/// [B(α/2; k, n − k + 1), B(1 − α/2; k + 1, n − k)] with α = 1 − confidence (0 and 1 at the edges).
/// Equals scipy's `binomtest(k, n).proportion_ci(confidence, method="exact")`.
pub fn clopper_pearson(k: u64, n: u64, confidence: f64) -> Result<Interval, FdiError> {
    check_confidence(confidence)?;
    check_counts(k, n)?;
    let a = 1.0 - confidence;
    let (kf, nf) = (k as f64, n as f64);
    let low = if k == 0 {
        0.0
    } else {
        quantiles::beta(kf, nf - kf + 1.0, 0.5 * a)?
    };
    let high = if k == n {
        1.0
    } else {
        quantiles::beta(kf + 1.0, nf - kf, 1.0 - 0.5 * a)?
    };
    Ok(Interval { low, high })
}

/// Wilson score interval (no continuity correction) at level `confidence`.
/// Equals scipy's `binomtest(k, n).proportion_ci(confidence, method="wilson")`.
pub fn wilson(k: u64, n: u64, confidence: f64) -> Result<Interval, FdiError> {
    check_confidence(confidence)?;
    check_counts(k, n)?;
    let z = quantiles::normal(1.0 - 0.5 * (1.0 - confidence))?;
    let nf = n as f64;
    let p = k as f64 / nf;
    let z2 = z * z;
    let den = 1.0 + z2 / nf;
    let centre = (p + z2 / (2.0 * nf)) / den;
    let half = z * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt() / den;
    // At k = 0 (k = n) the lower (upper) end is exactly 0 (1); the formula leaves a rounding residue.
    Ok(Interval {
        low: if k == 0 {
            0.0
        } else {
            (centre - half).max(0.0)
        },
        high: if k == n {
            1.0
        } else {
            (centre + half).min(1.0)
        },
    })
}

/// Events among trials (a binomial proportion). Merges exactly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RateCounter {
    /// Events (alarms, detections, runs with a false alarm).
    pub events: u64,
    /// Trials.
    pub trials: u64,
}

impl RateCounter {
    /// Counts one trial.
    pub fn add(&mut self, event: bool) {
        self.trials += 1;
        self.events += event as u64;
    }

    /// Adds another counter.
    pub fn merge(&mut self, other: &RateCounter) {
        self.events += other.events;
        self.trials += other.trials;
    }

    /// events/trials, `None` without trials.
    pub fn rate(&self) -> Option<f64> {
        (self.trials > 0).then(|| self.events as f64 / self.trials as f64)
    }

    /// Rate with both intervals, `None` without trials.
    pub fn estimate(&self, confidence: f64) -> Result<Option<RateEstimate>, FdiError> {
        check_confidence(confidence)?;
        if self.trials == 0 {
            return Ok(None);
        }
        Ok(Some(RateEstimate {
            events: self.events,
            trials: self.trials,
            rate: self.events as f64 / self.trials as f64,
            clopper_pearson: clopper_pearson(self.events, self.trials, confidence)?,
            wilson: wilson(self.events, self.trials, confidence)?,
        }))
    }
}

/// A rate with its intervals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateEstimate {
    /// Events.
    pub events: u64,
    /// Trials.
    pub trials: u64,
    /// events/trials.
    pub rate: f64,
    /// Clopper–Pearson interval.
    pub clopper_pearson: Interval,
    /// Wilson interval.
    pub wilson: Interval,
}

/// Batch means for a correlated 0/1 series (alarm indicators of overlapping windows): the series is
/// cut into consecutive batches of `batch_len` samples *within each run* (a partial batch at the end
/// of a run is dropped), and the interval is the Student-t interval of the batch means. Valid when
/// `batch_len` is much longer than the alarm clusters (≥ 10× the window is a safe choice).
/// Integer sums: merges exactly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchMeans {
    batch_len: u64,
    fill: u64,
    current: u64,
    batches: u64,
    sum: u128,
    sum_sq: u128,
}

impl BatchMeans {
    /// Batches of `batch_len ≥ 1` samples.
    pub fn new(batch_len: u64) -> Result<Self, FdiError> {
        if batch_len == 0 {
            return Err(FdiError::invalid("batch_len", "batch length must be >= 1"));
        }
        Ok(BatchMeans {
            batch_len,
            fill: 0,
            current: 0,
            batches: 0,
            sum: 0,
            sum_sq: 0,
        })
    }

    /// The batch length.
    pub fn batch_len(&self) -> u64 {
        self.batch_len
    }

    /// Completed batches.
    pub fn batches(&self) -> u64 {
        self.batches
    }

    /// Adds one indicator.
    pub fn push(&mut self, event: bool) {
        self.fill += 1;
        self.current += event as u64;
        if self.fill == self.batch_len {
            self.batches += 1;
            // An empty batch adds 0 to both sums: skip the u128 arithmetic.
            if self.current != 0 {
                let c = self.current as u128;
                self.sum += c;
                self.sum_sq += c * c;
            }
            self.fill = 0;
            self.current = 0;
        }
    }

    /// Ends a run: drops the partial batch.
    pub fn end_run(&mut self) {
        self.fill = 0;
        self.current = 0;
    }

    /// Adds the completed batches of `other` (same batch length).
    pub fn merge(&mut self, other: &BatchMeans) -> Result<(), FdiError> {
        if other.batch_len != self.batch_len {
            return Err(FdiError::invalid(
                "batch_len",
                format!(
                    "cannot merge batch means of lengths {} and {}",
                    self.batch_len, other.batch_len
                ),
            ));
        }
        self.batches += other.batches;
        self.sum += other.sum;
        self.sum_sq += other.sum_sq;
        Ok(())
    }

    /// Mean over the completed batches.
    pub fn mean(&self) -> Option<f64> {
        (self.batches > 0).then(|| self.sum as f64 / (self.batches * self.batch_len) as f64)
    }

    /// Student-t interval of the batch means (needs ≥ 2 batches), clamped to [0, 1].
    pub fn interval(&self, confidence: f64) -> Result<Option<Interval>, FdiError> {
        check_confidence(confidence)?;
        if self.batches < 2 {
            return Ok(None);
        }
        let b = self.batches as f64;
        let l = self.batch_len as f64;
        let mean_count = self.sum as f64 / b;
        // Σ(c − c̄)² = Σc² − (Σc)²/B, exact in integers up to the final division.
        let ss = self.sum_sq as f64 - (self.sum as f64) * mean_count;
        let var_count = (ss / (b - 1.0)).max(0.0);
        let t = quantiles::student(b - 1.0, 1.0 - 0.5 * (1.0 - confidence))?;
        let half = t * (var_count / b).sqrt() / l;
        let m = mean_count / l;
        Ok(Some(Interval {
            low: (m - half).max(0.0),
            high: (m + half).min(1.0),
        }))
    }
}

/// Detection delays, one f64 per detected run (exact quantiles; see the module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DelayStats {
    delays: Vec<f64>,
}

impl DelayStats {
    /// Adds one delay.
    pub fn push(&mut self, delay: f64) {
        self.delays.push(delay);
    }

    /// Appends another shard's delays.
    pub fn merge(&mut self, other: &DelayStats) {
        self.delays.extend_from_slice(&other.delays);
    }

    /// Number of delays.
    pub fn len(&self) -> usize {
        self.delays.len()
    }

    /// True without delays.
    pub fn is_empty(&self) -> bool {
        self.delays.is_empty()
    }

    fn sorted(&self) -> Vec<f64> {
        let mut v = self.delays.clone();
        v.sort_by(f64::total_cmp);
        v
    }

    /// Mean (summed in sorted order: independent of shard order).
    pub fn mean(&self) -> Option<f64> {
        let v = self.sorted();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// Quantile p ∈ [0, 1] by linear interpolation between order statistics (numpy's default,
    /// Hyndman–Fan type 7).
    pub fn quantile(&self, p: f64) -> Result<Option<f64>, FdiError> {
        if !(0.0..=1.0).contains(&p) {
            return Err(FdiError::invalid(
                "p",
                format!("quantile level must lie in [0, 1], got {p}"),
            ));
        }
        let v = self.sorted();
        Ok(type7(&v, p))
    }

    /// Summary in the delays' units times `unit` (e.g. dt to turn samples into seconds).
    pub fn summary(&self, confidence: f64, unit: f64) -> Result<Option<DelaySummary>, FdiError> {
        check_confidence(confidence)?;
        let v = self.sorted();
        let n = v.len();
        if n == 0 {
            return Ok(None);
        }
        let nf = n as f64;
        let mean = v.iter().sum::<f64>() / nf;
        let mean_interval = if n >= 2 {
            let ss: f64 = v.iter().map(|d| (d - mean) * (d - mean)).sum();
            let sd = (ss / (nf - 1.0)).sqrt();
            let t = quantiles::student(nf - 1.0, 1.0 - 0.5 * (1.0 - confidence))?;
            let half = t * sd / nf.sqrt();
            Some(Interval {
                low: (mean - half) * unit,
                high: (mean + half) * unit,
            })
        } else {
            None
        };
        let q = |p: f64| type7(&v, p).unwrap_or(f64::NAN) * unit;
        let qi = |p: f64| -> Result<Option<Interval>, FdiError> {
            Ok(
                quantile_ranks(n as u64, p, confidence)?.map(|(l, u)| Interval {
                    low: v[l as usize - 1] * unit,
                    high: v[u as usize - 1] * unit,
                }),
            )
        };
        Ok(Some(DelaySummary {
            count: n,
            mean: mean * unit,
            mean_interval,
            median: q(0.5),
            median_interval: qi(0.5)?,
            p90: q(0.9),
            p90_interval: qi(0.9)?,
        }))
    }
}

fn type7(v: &[f64], p: f64) -> Option<f64> {
    let n = v.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    Some(v[lo] + (h - lo as f64) * (v[hi] - v[lo]))
}

/// Ranks (1-based) of the distribution-free order-statistic interval for the p-quantile from n
/// observations: l the largest rank with B(l − 1; n, p) ≤ (1 − c)/2, u the smallest with
/// B(u − 1; n, p) ≥ 1 − (1 − c)/2 (B the Binomial(n, p) cdf), so P(X_(l) ≤ q_p ≤ X_(u)) ≥ c.
/// `None` when n is too small for the requested confidence.
pub fn quantile_ranks(n: u64, p: f64, confidence: f64) -> Result<Option<(u64, u64)>, FdiError> {
    check_confidence(confidence)?;
    if !(p > 0.0 && p < 1.0) {
        return Err(FdiError::invalid(
            "p",
            format!("quantile level must lie in (0, 1), got {p}"),
        ));
    }
    if n == 0 {
        return Ok(None);
    }
    let b = Binomial::new(p, n).map_err(|e| FdiError::numerical("binomial", e.to_string()))?;
    let a = 0.5 * (1.0 - confidence);
    // Largest j with cdf(j) ≤ a, l = j + 1 (l = 0 when cdf(0) > a).
    let mut l = 0u64;
    while l < n && b.cdf(l) <= a {
        l += 1;
    }
    // Smallest m with cdf(m) ≥ 1 − a, u = m + 1.
    let mut m = 0u64;
    while m <= n && b.cdf(m) < 1.0 - a {
        m += 1;
    }
    let u = m + 1;
    Ok((l >= 1 && u <= n).then_some((l, u)))
}

/// Detection-delay summary (in the unit passed to [`DelayStats::summary`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DelaySummary {
    /// Detected runs.
    pub count: usize,
    /// Mean delay.
    pub mean: f64,
    /// Student-t interval of the mean (≥ 2 delays).
    pub mean_interval: Option<Interval>,
    /// Median (type 7).
    pub median: f64,
    /// Order-statistic interval of the median.
    pub median_interval: Option<Interval>,
    /// 90th percentile (type 7).
    pub p90: f64,
    /// Order-statistic interval of the p90.
    pub p90_interval: Option<Interval>,
}

/// Run lengths to the first alarm, possibly censored (runs that ended without an alarm). Integer
/// sums: merges exactly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunLengths {
    /// Runs seen.
    pub runs: u64,
    /// Runs that ended in an alarm.
    pub alarms: u64,
    /// Σ run length over the alarmed runs.
    pub sum: u128,
    /// Σ run length² over the alarmed runs.
    pub sum_sq: u128,
    /// Σ samples observed over all runs (run length, or the censoring length).
    pub exposure: u128,
}

impl RunLengths {
    /// A run whose first alarm came at its `length`-th decision (≥ 1).
    pub fn push_alarm(&mut self, length: u64) {
        self.runs += 1;
        self.alarms += 1;
        self.sum += length as u128;
        self.sum_sq += (length as u128) * (length as u128);
        self.exposure += length as u128;
    }

    /// A run that ended after `observed` decisions without an alarm.
    pub fn push_censored(&mut self, observed: u64) {
        self.runs += 1;
        self.exposure += observed as u128;
    }

    /// Adds another accumulator.
    pub fn merge(&mut self, other: &RunLengths) {
        self.runs += other.runs;
        self.alarms += other.alarms;
        self.sum += other.sum;
        self.sum_sq += other.sum_sq;
        self.exposure += other.exposure;
    }

    /// Mean run length and its Student-t interval, from the alarmed runs only; meaningful (unbiased)
    /// when no run was censored.
    pub fn mean(&self, confidence: f64) -> Result<Option<(f64, Option<Interval>)>, FdiError> {
        check_confidence(confidence)?;
        if self.alarms == 0 {
            return Ok(None);
        }
        let n = self.alarms as f64;
        let mean = self.sum as f64 / n;
        if self.alarms < 2 {
            return Ok(Some((mean, None)));
        }
        let ss = (self.sum_sq as f64 - self.sum as f64 * mean).max(0.0);
        let sd = (ss / (n - 1.0)).sqrt();
        let t = quantiles::student(n - 1.0, 1.0 - 0.5 * (1.0 - confidence))?;
        let half = t * sd / n.sqrt();
        Ok(Some((
            mean,
            Some(Interval {
                low: mean - half,
                high: mean + half,
            }),
        )))
    }

    /// ARL = exposure / alarms (the maximum-likelihood estimate for geometric run lengths, which
    /// handles censored runs), with the Garwood (exact Poisson) interval on the alarm count:
    /// rate ∈ [χ²_{2k}(α/2)/(2E), χ²_{2k+2}(1 − α/2)/(2E)], ARL ∈ [1/high, 1/low].
    pub fn arl(&self, confidence: f64) -> Result<Option<ArlSummary>, FdiError> {
        check_confidence(confidence)?;
        if self.exposure == 0 {
            return Ok(None);
        }
        let a = 1.0 - confidence;
        let e = self.exposure as f64;
        let k = self.alarms as f64;
        let rate_low = if self.alarms == 0 {
            0.0
        } else {
            quantiles::chi_squared(2.0 * k, 0.5 * a)? / (2.0 * e)
        };
        let rate_high = quantiles::chi_squared(2.0 * k + 2.0, 1.0 - 0.5 * a)? / (2.0 * e);
        Ok(Some(ArlSummary {
            alarms: self.alarms,
            exposure: e,
            arl: if self.alarms == 0 {
                f64::INFINITY
            } else {
                e / k
            },
            interval: Interval {
                low: 1.0 / rate_high,
                high: if rate_low > 0.0 {
                    1.0 / rate_low
                } else {
                    f64::INFINITY
                },
            },
        }))
    }
}

/// Average run length (in decisions) with its interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArlSummary {
    /// Alarms (uncensored runs).
    pub alarms: u64,
    /// Decisions observed.
    pub exposure: f64,
    /// exposure/alarms (∞ without alarms).
    pub arl: f64,
    /// Garwood interval.
    pub interval: Interval,
}

/// How one run is scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScoringConfig {
    /// Decisions at samples k < `monitor_start` are ignored (SPEC 7: monitoring from 1.0 s).
    pub monitor_start: u64,
    /// First faulty sample k_f (`None`: fault-free run).
    pub fault_at: Option<u64>,
    /// Detection horizon in samples: a detection is the first alarm at k_f ≤ k < k_f + horizon.
    pub horizon: u64,
    /// Batch length for the batch-means interval of the per-sample rate.
    pub batch_len: u64,
}

/// Scores the decisions of one test over one run (no allocation per sample).
///
/// Before the fault (or throughout a fault-free run), each decision with a statistic is a trial of
/// the per-sample false-alarm rate; warm-up and invalid samples are not. The run has a false alarm
/// if any of those trials alarmed; its ARL0 run length is the number of trials up to and including
/// the first false alarm (censored at the end of the pre-fault period otherwise). After the fault,
/// the first alarm within the horizon is the detection, with delay k − k_f samples (an alarm at k_f
/// itself has delay 0; the run length ARL1 is delay + 1).
#[derive(Clone, Debug)]
pub struct RunScore {
    cfg: ScoringConfig,
    trials: u64,
    alarms: u64,
    first_false_alarm: Option<u64>,
    delay: Option<u64>,
    batches: BatchMeans,
}

impl RunScore {
    /// A fresh score (a `batch_len` of 0 is treated as 1).
    pub fn new(cfg: ScoringConfig) -> Self {
        RunScore {
            trials: 0,
            alarms: 0,
            first_false_alarm: None,
            delay: None,
            batches: BatchMeans {
                batch_len: cfg.batch_len.max(1),
                fill: 0,
                current: 0,
                batches: 0,
                sum: 0,
                sum_sq: 0,
            },
            cfg,
        }
    }

    /// Scores the decision at sample `k`.
    #[inline]
    pub fn observe(&mut self, k: u64, d: &Decision) {
        if d.statistic().is_some() {
            self.observe_alarm(k, d.is_alarm());
        }
    }

    /// Scores a decision at sample `k` that has a statistic (a [`Decision::NoFault`] for
    /// `alarm = false`, a [`Decision::Alarm`] for `alarm = true`): the same as [`Self::observe`]
    /// of that decision, for callers that classified the statistic themselves.
    #[inline]
    pub fn observe_alarm(&mut self, k: u64, alarm: bool) {
        if k < self.cfg.monitor_start {
            return;
        }
        match self.cfg.fault_at {
            Some(kf) if k >= kf => {
                if alarm && self.delay.is_none() && k - kf < self.cfg.horizon {
                    self.delay = Some(k - kf);
                }
            }
            _ => {
                self.trials += 1;
                // Batches of one sample are the trials themselves: `finish` adds them at once.
                if self.batches.batch_len != 1 {
                    self.batches.push(alarm);
                }
                if alarm {
                    self.alarms += 1;
                    if self.first_false_alarm.is_none() {
                        self.first_false_alarm = Some(self.trials);
                    }
                }
            }
        }
    }

    /// The run's outcome.
    pub fn finish(mut self) -> RunOutcome {
        if self.batches.batch_len == 1 {
            // What `push` gives for each of the trials: a completed batch of count 0 or 1 (so
            // Σc = Σc² = the alarms), nothing left partial.
            self.batches.batches += self.trials;
            self.batches.sum += self.alarms as u128;
            self.batches.sum_sq += self.alarms as u128;
        }
        self.batches.end_run();
        RunOutcome {
            trials: self.trials,
            false_alarms: self.alarms,
            first_false_alarm: self.first_false_alarm,
            faulty: self.cfg.fault_at.is_some(),
            detection_delay: self.delay,
            batches: self.batches,
        }
    }
}

/// What one run contributed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOutcome {
    /// Pre-fault decisions.
    pub trials: u64,
    /// Pre-fault alarms.
    pub false_alarms: u64,
    /// Run length (in pre-fault decisions) to the first false alarm.
    pub first_false_alarm: Option<u64>,
    /// The run had a fault.
    pub faulty: bool,
    /// Delay (samples) of the detection within the horizon.
    pub detection_delay: Option<u64>,
    /// The run's completed batches.
    pub batches: BatchMeans,
}

/// All SPEC 8 metrics of one test, accumulated over runs; merges exactly.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    /// Per-sample false alarms (pre-fault decisions).
    pub per_sample: RateCounter,
    /// Runs with ≥ 1 false alarm (among runs with ≥ 1 pre-fault decision).
    pub per_run: RateCounter,
    /// Detections within the horizon among faulty runs.
    pub detection: RateCounter,
    /// Detection delays in samples.
    pub delays: DelayStats,
    /// Pre-fault run lengths to the first false alarm.
    pub arl0: RunLengths,
    /// Batch means of the per-sample alarm indicator (`None` until the first run is added).
    pub batches: Option<BatchMeans>,
}

impl Metrics {
    /// Adds one run (runs scored with different batch lengths keep the first one's batches).
    pub fn add(&mut self, o: &RunOutcome) {
        self.per_sample.events += o.false_alarms;
        self.per_sample.trials += o.trials;
        if o.trials > 0 {
            self.per_run.add(o.false_alarms > 0);
            match o.first_false_alarm {
                Some(l) => self.arl0.push_alarm(l),
                None => self.arl0.push_censored(o.trials),
            }
        }
        if o.faulty {
            self.detection.add(o.detection_delay.is_some());
            if let Some(d) = o.detection_delay {
                self.delays.push(d as f64);
            }
        }
        match &mut self.batches {
            None => self.batches = Some(o.batches),
            Some(b) => {
                let _ = b.merge(&o.batches);
            }
        }
    }

    /// Adds another shard's metrics.
    pub fn merge(&mut self, other: &Metrics) -> Result<(), FdiError> {
        self.per_sample.merge(&other.per_sample);
        self.per_run.merge(&other.per_run);
        self.detection.merge(&other.detection);
        self.delays.merge(&other.delays);
        self.arl0.merge(&other.arl0);
        match (&mut self.batches, &other.batches) {
            (_, None) => {}
            (None, Some(b)) => self.batches = Some(*b),
            (Some(a), Some(b)) => a.merge(b)?,
        }
        Ok(())
    }

    /// Estimates with intervals at `confidence`; delays are reported in seconds (samples × `dt`),
    /// ARL0 in decisions.
    pub fn summary(&self, confidence: f64, dt: f64) -> Result<MetricsSummary, FdiError> {
        check_confidence(confidence)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0, got {dt}"),
            ));
        }
        Ok(MetricsSummary {
            confidence,
            per_sample_false_alarm: self.per_sample.estimate(confidence)?,
            per_sample_batch_interval: match &self.batches {
                Some(b) => b.interval(confidence)?,
                None => None,
            },
            per_run_false_alarm: self.per_run.estimate(confidence)?,
            detection: self.detection.estimate(confidence)?,
            delay: self.delays.summary(confidence, dt)?,
            arl1: self.delays.mean().map(|d| d + 1.0),
            arl0: self.arl0.arl(confidence)?,
        })
    }
}

/// Everything [`Metrics::summary`] reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricsSummary {
    /// Confidence level of every interval.
    pub confidence: f64,
    /// Per-sample false-alarm rate (binomial intervals: too narrow for correlated alarms).
    pub per_sample_false_alarm: Option<RateEstimate>,
    /// Batch-means interval of the per-sample rate (use this one for overlapping windows).
    pub per_sample_batch_interval: Option<Interval>,
    /// Probability of ≥ 1 false alarm per run.
    pub per_run_false_alarm: Option<RateEstimate>,
    /// Detection rate within the horizon.
    pub detection: Option<RateEstimate>,
    /// Detection delay in seconds.
    pub delay: Option<DelaySummary>,
    /// ARL1 in samples: mean detection delay + 1 (an alarm at the first faulty sample is a run
    /// length of 1), over the detected runs.
    pub arl1: Option<f64>,
    /// ARL0 in decisions.
    pub arl0: Option<ArlSummary>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use fdi_traits::Bounds;

    /// The scoring as it was written before the batch-of-one shortcut and the skipped empty
    /// batches: every pre-fault trial pushed, every completed batch added in u128.
    fn reference(cfg: ScoringConfig, decisions: &[(u64, Decision)]) -> RunOutcome {
        let batch_len = cfg.batch_len.max(1);
        let (mut fill, mut current, mut batches, mut sum, mut sum_sq) =
            (0u64, 0u64, 0u64, 0u128, 0u128);
        let (mut trials, mut alarms) = (0u64, 0u64);
        let (mut first, mut delay) = (None, None);
        for &(k, ref d) in decisions {
            if k < cfg.monitor_start || d.statistic().is_none() {
                continue;
            }
            let alarm = d.is_alarm();
            match cfg.fault_at {
                Some(kf) if k >= kf => {
                    if alarm && delay.is_none() && k - kf < cfg.horizon {
                        delay = Some(k - kf);
                    }
                }
                _ => {
                    trials += 1;
                    fill += 1;
                    current += alarm as u64;
                    if fill == batch_len {
                        batches += 1;
                        sum += current as u128;
                        sum_sq += (current as u128) * (current as u128);
                        fill = 0;
                        current = 0;
                    }
                    if alarm {
                        alarms += 1;
                        if first.is_none() {
                            first = Some(trials);
                        }
                    }
                }
            }
        }
        RunOutcome {
            trials,
            false_alarms: alarms,
            first_false_alarm: first,
            faulty: cfg.fault_at.is_some(),
            detection_delay: delay,
            batches: BatchMeans {
                batch_len,
                fill: 0,
                current: 0,
                batches,
                sum,
                sum_sq,
            },
        }
    }

    #[test]
    fn run_score_equals_the_plain_scoring() {
        let mut s = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let b = Bounds::upper(1.0);
        for case in 0..400u64 {
            let cfg = ScoringConfig {
                monitor_start: next() % 50,
                fault_at: (case % 3 != 0).then(|| next() % 300),
                horizon: next() % 100,
                batch_len: [0, 1, 1, 2, 3, 7, 10][(case % 7) as usize],
            };
            // alarms in clusters of varying density, warm-up and invalid samples in between
            let density = next() % 100;
            let decisions: Vec<(u64, Decision)> = (0..400u64)
                .map(|k| {
                    let r = next() % 100;
                    let d = match r {
                        0..=4 => Decision::Warmup,
                        5..=7 => Decision::Invalid,
                        _ if r < 8 + density / 3 => Decision::Alarm {
                            statistic: 2.0,
                            bounds: b,
                        },
                        _ => Decision::NoFault {
                            statistic: 0.5,
                            bounds: b,
                        },
                    };
                    (k, d)
                })
                .collect();
            let mut score = RunScore::new(cfg);
            for (k, d) in &decisions {
                score.observe(*k, d);
            }
            assert_eq!(
                score.finish(),
                reference(cfg, &decisions),
                "case {case}: {cfg:?}"
            );
            // the same through observe_alarm (the decisions that have a statistic)
            let mut score = RunScore::new(cfg);
            for (k, d) in &decisions {
                if d.statistic().is_some() {
                    score.observe_alarm(*k, d.is_alarm());
                }
            }
            assert_eq!(score.finish(), reference(cfg, &decisions), "case {case}");
        }
    }

    #[test]
    fn batch_means_skip_of_empty_batches_keeps_the_sums() {
        for batch_len in [1u64, 2, 5] {
            let mut b = BatchMeans::new(batch_len).unwrap();
            let (mut sum, mut sum_sq, mut cur, mut fill, mut batches) =
                (0u128, 0u128, 0u64, 0u64, 0u64);
            for i in 0..1000u64 {
                let e = (i * i + 3 * i) % 7 < 2;
                b.push(e);
                fill += 1;
                cur += e as u64;
                if fill == batch_len {
                    batches += 1;
                    sum += cur as u128;
                    sum_sq += (cur as u128) * (cur as u128);
                    fill = 0;
                    cur = 0;
                }
            }
            assert_eq!(
                (b.batches, b.sum, b.sum_sq, b.fill, b.current),
                (batches, sum, sum_sq, fill, cur)
            );
        }
    }
}
