//! Thresholds calibrated on fault-free runs (SPEC 5 "Calibration matters"), in bounded memory and
//! mergeable across shards.
//!
//! # Method: a log-bucketed histogram with relative accuracy (DDSketch-style)
//!
//! [`QuantileSketch`] counts values in buckets whose edges are ±m·γⁱ (m = `min_magnitude`,
//! γ = 1 + `relative_accuracy`), plus one bucket for |x| < m, one overflow bucket per sign beyond
//! `max_magnitude`, and exact counters for ±∞. This choice (Masson, Rim & Lee, "DDSketch", VLDB 2019)
//! over the alternatives:
//!
//! * **known accuracy**: the threshold returned for a target tail fraction is an *upper* bucket edge,
//!   so on the calibration data the fraction of statistics beyond it never exceeds the target, and it
//!   exceeds the exact empirical quantile by less than the factor γ (relative error < `relative_accuracy`;
//!   default 1e-3) — deterministic, whatever the distribution, no tuning;
//! * **exactly mergeable**: two sketches with the same configuration merge by adding integer bucket
//!   counts, so a sharded Monte Carlo gives bit-identical thresholds for any sharding and any order
//!   (P² is not mergeable; t-digest and KLL merge only approximately and depend on insertion order);
//! * **bounded memory**: at most 2·⌈ln(max/min)/ln γ⌉ + 5 buckets (≈ 83 000 for the defaults), but only
//!   pages of [`PAGE`] consecutive buckets that hold a value are stored (a sorted map of pages),
//!   typically a few for a test statistic. A push finds its page through a cache of the last page
//!   used (a test statistic moves little from one sample to the next) and counts with an index,
//!   not a map search per value.
//!
//! Bucket indices are computed with `ln` and then corrected against the same `exp`-based edge
//! function that produces thresholds, so a value is never counted on the wrong side of a returned
//! edge, even by one ulp.
//!
//! # Targets
//!
//! [`Calibrator`] feeds every monitoring-period statistic of a test into a per-sample sketch, and the
//! per-run maximum and minimum into two per-run sketches:
//!
//! * [`CalibrationTarget::PerSampleRate`]`(a)`: upper mode → upper bound with a fraction a of samples
//!   above; two-sided → a/2 below the lower and a/2 above the upper bound.
//! * [`CalibrationTarget::PerRunProbability`]`(b)`: a false alarm in a run ⇔ its maximum exceeds the
//!   upper bound (or its minimum is below the lower one), so the bound is the (1 − b) quantile of the
//!   run maxima; two-sided splits b/2 + b/2, which by the union bound gives P(any) ≤ b (slightly
//!   conservative: the two tails rarely both fire in one run).
//!
//! Sequential tests that restart after an alarm (CUSUM, Page–Hinkley): collect the statistics with
//! [`TestSpec::for_calibration`](crate::TestSpec::for_calibration) (it never alarms, so never
//! restarts). The first alarm is unaffected by restarts, so the per-run target is exact; a per-sample
//! target then refers to the non-restarting test (`restart: false`).

use alloc::boxed::Box;
use alloc::collections::BTreeMap;
use alloc::format;
use alloc::vec::Vec;

use fdi_traits::{Bounds, Decision, FdiError};

use crate::common::Mode;

/// Resolution and range of a [`QuantileSketch`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SketchConfig {
    /// Relative accuracy ρ of returned thresholds, 0 < ρ ≤ 0.1 (default 1e-3).
    pub relative_accuracy: f64,
    /// Magnitudes below this are one bucket (default 1e-6). Thresholds that fall there are returned
    /// as ±`min_magnitude`.
    pub min_magnitude: f64,
    /// Magnitudes above this are one overflow bucket per sign (default 1e12); a threshold that
    /// falls there is the exact extreme value seen (conservative, accuracy lost).
    pub max_magnitude: f64,
}

impl Default for SketchConfig {
    fn default() -> Self {
        SketchConfig {
            relative_accuracy: 1e-3,
            min_magnitude: 1e-6,
            max_magnitude: 1e12,
        }
    }
}

/// Consecutive bucket keys per page of a [`QuantileSketch`]'s store (8 KiB of counts).
pub const PAGE: usize = 1024;

/// The bucket counts: pages of [`PAGE`] consecutive keys, allocated when a key in them is first
/// counted, found through a sorted map of page numbers and a cache of the last page used.
#[derive(Clone, Debug, Default)]
struct PagedCounts {
    /// Page number (key div PAGE, rounded down) → index into `pages`, in key order.
    index: BTreeMap<i32, usize>,
    pages: Vec<Box<[u64; PAGE]>>,
    /// The last page used: (page number, index into `pages`).
    last: Option<(i32, usize)>,
    /// Keys with a count > 0.
    occupied: usize,
}

impl PagedCounts {
    fn split(k: i32) -> (i32, usize) {
        (
            k.div_euclid(PAGE as i32),
            k.rem_euclid(PAGE as i32) as usize,
        )
    }

    /// Adds `c > 0` to the count of key `k`.
    #[inline(always)]
    fn add(&mut self, k: i32, c: u64) {
        let (page, at) = Self::split(k);
        let i = match self.last {
            Some((p, i)) if p == page => i,
            _ => self.open(page),
        };
        let n = &mut self.pages[i][at];
        self.occupied += usize::from(*n == 0);
        *n += c;
    }

    /// The index of `page` (allocated if new), which becomes the cached page.
    #[inline(never)]
    fn open(&mut self, page: i32) -> usize {
        let next = self.pages.len();
        let i = *self.index.entry(page).or_insert(next);
        if i == next {
            self.pages.push(Box::new([0; PAGE]));
        }
        self.last = Some((page, i));
        i
    }

    /// (key, count) of every key with a count > 0, in increasing key order.
    fn iter(&self) -> impl DoubleEndedIterator<Item = (i32, u64)> + '_ {
        self.index.iter().flat_map(move |(&page, &i)| {
            let base = page * PAGE as i32;
            self.pages[i]
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(move |(j, &c)| (base + j as i32, c))
        })
    }
}

/// Equal counts per key (the pages' allocation order and the cache do not matter).
impl PartialEq for PagedCounts {
    fn eq(&self, other: &Self) -> bool {
        self.occupied == other.occupied && self.iter().eq(other.iter())
    }
}

/// Streaming, mergeable quantile sketch with relative accuracy (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantileSketch {
    cfg: SketchConfig,
    ln_gamma: f64,
    /// Index of the last regular bucket (overflow is `top + 1`).
    top: i32,
    /// How close (in buckets) the estimate t = ln(a/m)/ln γ may come to an integer and still give
    /// the bucket without checking it against the edges ([`Self::index`]).
    margin: f64,
    /// Signed keys: 0 is |x| < m; +(i + 1) is [m γⁱ, m γⁱ⁺¹); −(i + 1) is (−m γⁱ⁺¹, −m γⁱ].
    buckets: PagedCounts,
    pos_inf: u64,
    neg_inf: u64,
    nan: u64,
    count: u64,
    min: f64,
    max: f64,
}

impl QuantileSketch {
    /// An empty sketch; validates `cfg`.
    pub fn new(cfg: SketchConfig) -> Result<Self, FdiError> {
        let ra = cfg.relative_accuracy;
        if !(ra.is_finite() && ra > 0.0 && ra <= 0.1) {
            return Err(FdiError::invalid(
                "relative_accuracy",
                format!("must lie in (0, 0.1], got {ra}"),
            ));
        }
        if !(cfg.min_magnitude.is_finite() && cfg.min_magnitude > 0.0) {
            return Err(FdiError::invalid(
                "min_magnitude",
                format!("must be finite and > 0, got {}", cfg.min_magnitude),
            ));
        }
        if !(cfg.max_magnitude.is_finite() && cfg.max_magnitude > cfg.min_magnitude) {
            return Err(FdiError::invalid(
                "max_magnitude",
                format!(
                    "must be finite and > min_magnitude = {}, got {}",
                    cfg.min_magnitude, cfg.max_magnitude
                ),
            ));
        }
        let ln_gamma = libm::log1p(ra);
        let span = libm::log(cfg.max_magnitude / cfg.min_magnitude) / ln_gamma;
        if span > 1e7 {
            return Err(FdiError::invalid(
                "relative_accuracy",
                format!("{span:.0} buckets per sign are too many; widen the accuracy or the range"),
            ));
        }
        Ok(QuantileSketch {
            cfg,
            ln_gamma,
            top: libm::ceil(span) as i32,
            margin: index_margin(
                cfg.min_magnitude,
                cfg.max_magnitude / cfg.min_magnitude,
                ln_gamma,
            ),
            buckets: PagedCounts::default(),
            pos_inf: 0,
            neg_inf: 0,
            nan: 0,
            count: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SketchConfig {
        &self.cfg
    }

    /// Values counted (NaN excluded, ±∞ included).
    pub fn count(&self) -> u64 {
        self.count
    }

    /// NaN values seen (ignored).
    pub fn nan_count(&self) -> u64 {
        self.nan
    }

    /// Exact smallest and largest value seen.
    pub fn range(&self) -> Option<(f64, f64)> {
        (self.count > 0).then_some((self.min, self.max))
    }

    /// Occupied buckets (buckets holding a value).
    pub fn buckets(&self) -> usize {
        self.buckets.occupied
    }

    /// Allocated pages of [`PAGE`] bucket counts each (the memory in use: 8 KiB a page).
    pub fn pages(&self) -> usize {
        self.buckets.pages.len()
    }

    /// m γⁱ, the lower edge of regular bucket i ≥ 0 (the one function defining edges).
    fn edge(&self, i: i32) -> f64 {
        self.cfg.min_magnitude * libm::exp(i as f64 * self.ln_gamma)
    }

    /// Regular index i with edge(i) ≤ a < edge(i + 1) (a ≥ m), capped at the overflow index.
    ///
    /// The estimate i = ⌊t⌋, t = ln(a/m)/ln γ, is corrected against [`Self::edge`] — unless t lies
    /// farther than `margin` from an integer: then edge(i) ≤ a < edge(i + 1) holds by the rounding
    /// error bound of [`index_margin`], the corrections would not move i, and their two `exp` are
    /// skipped (the same index, for every a).
    #[inline]
    fn index(&self, a: f64) -> i32 {
        if a > self.cfg.max_magnitude {
            return self.top + 1;
        }
        let t = libm::log(a / self.cfg.min_magnitude) / self.ln_gamma;
        let fl = libm::floor(t);
        let frac = t - fl;
        if frac >= self.margin && frac <= 1.0 - self.margin && fl >= 0.0 && fl <= self.top as f64 {
            return fl as i32;
        }
        self.index_checked(a, fl)
    }

    /// [`Self::index`] from the estimate `fl` = ⌊t⌋, corrected against the edges.
    fn index_checked(&self, a: f64, fl: f64) -> i32 {
        let mut i = fl as i32;
        i = i.clamp(0, self.top);
        while i > 0 && a < self.edge(i) {
            i -= 1;
        }
        while i < self.top && a >= self.edge(i + 1) {
            i += 1;
        }
        i
    }

    fn key(&self, x: f64) -> i32 {
        let a = x.abs();
        if a < self.cfg.min_magnitude {
            0
        } else if x > 0.0 {
            self.index(a) + 1
        } else {
            -(self.index(a) + 1)
        }
    }

    /// Adds one value (NaN is counted apart and ignored).
    pub fn push(&mut self, x: f64) {
        if x.is_nan() {
            self.nan += 1;
            return;
        }
        self.count += 1;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
        if x == f64::INFINITY {
            self.pos_inf += 1;
        } else if x == f64::NEG_INFINITY {
            self.neg_inf += 1;
        } else {
            self.buckets.add(self.key(x), 1);
        }
    }

    /// Adds `other`'s counts. Exact: the result equals the sketch of the concatenated data.
    pub fn merge(&mut self, other: &QuantileSketch) -> Result<(), FdiError> {
        if self.cfg != other.cfg {
            return Err(FdiError::invalid(
                "sketch",
                "cannot merge sketches with different configurations",
            ));
        }
        for (k, c) in other.buckets.iter() {
            self.buckets.add(k, c);
        }
        self.pos_inf += other.pos_inf;
        self.neg_inf += other.neg_inf;
        self.nan += other.nan;
        self.count += other.count;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        Ok(())
    }

    /// Upper edge of the bucket with key `k` (values in it are ≤ this; for negative keys the edge is
    /// attained, which is fine since acceptance is `x ≤ upper`).
    fn upper_edge(&self, k: i32) -> f64 {
        if k == 0 {
            self.cfg.min_magnitude
        } else if k > 0 {
            let i = k - 1;
            if i > self.top {
                f64::INFINITY
            } else {
                self.edge(i + 1)
            }
        } else {
            let i = -k - 1;
            if i > self.top {
                // the negative overflow bucket holds values below −max_magnitude
                -self.cfg.max_magnitude
            } else {
                -self.edge(i)
            }
        }
    }

    /// Lower edge of bucket `k` (values in it are ≥ this), mirror of [`Self::upper_edge`].
    fn lower_edge(&self, k: i32) -> f64 {
        if k == 0 {
            -self.cfg.min_magnitude
        } else if k < 0 {
            let i = -k - 1;
            if i > self.top {
                f64::NEG_INFINITY
            } else {
                -self.edge(i + 1)
            }
        } else {
            let i = k - 1;
            if i > self.top {
                self.cfg.max_magnitude
            } else {
                self.edge(i)
            }
        }
    }

    fn allowed(&self, tail: f64) -> Result<u64, FdiError> {
        if !(tail.is_finite() && tail > 0.0 && tail < 1.0) {
            return Err(FdiError::invalid(
                "target",
                format!("tail fraction must lie in (0, 1), got {tail}"),
            ));
        }
        if self.count == 0 {
            return Err(FdiError::numerical(
                "calibration",
                "no statistics were collected",
            ));
        }
        Ok(libm::floor(tail * self.count as f64) as u64)
    }

    /// The smallest bucket edge u with #{x > u} ≤ ⌊tail·N⌋, tightened to the exact maximum: on the
    /// data, at most a fraction `tail` lies above u, and u < γ·q for the exact empirical quantile q
    /// (when q lies in a regular bucket). `+∞` if more than `tail·N` values are +∞.
    pub fn upper_threshold(&self, tail: f64) -> Result<f64, FdiError> {
        let allowed = self.allowed(tail)?;
        let mut above = self.pos_inf;
        if above > allowed {
            return Ok(f64::INFINITY);
        }
        for (k, c) in self.buckets.iter().rev() {
            if above + c > allowed {
                return Ok(self.upper_edge(k).min(self.max));
            }
            above += c;
        }
        // Everything finite may lie above: only −∞ remains below.
        Ok(if self.neg_inf > 0 {
            f64::NEG_INFINITY
        } else {
            self.min
        })
    }

    /// Mirror of [`Self::upper_threshold`]: the largest edge l with #{x < l} ≤ ⌊tail·N⌋.
    pub fn lower_threshold(&self, tail: f64) -> Result<f64, FdiError> {
        let allowed = self.allowed(tail)?;
        let mut below = self.neg_inf;
        if below > allowed {
            return Ok(f64::NEG_INFINITY);
        }
        for (k, c) in self.buckets.iter() {
            if below + c > allowed {
                return Ok(self.lower_edge(k).max(self.min));
            }
            below += c;
        }
        Ok(if self.pos_inf > 0 {
            f64::INFINITY
        } else {
            self.max
        })
    }
}

/// The margin (in buckets) of [`QuantileSketch::index`]'s unchecked estimate, for a sketch spanning
/// the magnitude ratio `ratio` = max/min from `min_magnitude` on, with ln γ = `ln_gamma`.
///
/// With u = 2⁻⁵³ and `log`, `exp` within 1 ulp (2u relative; libm documents < 1 ulp for both):
/// an edge m·exp(i ln γ) carries a logarithmic error of at most i·ln γ·u (the product i·ln γ) +
/// 2u (exp) + u (the product with m); the estimate's L·t = ln(a/m) up to u (a/m) + 2u·ln(a/m)
/// (log) + u·ln(a/m) (the division). With X = ln(ratio) + 2 ln γ ≥ i ln γ and ln(a/m), the sum is
/// below u·(4X + 5): when t's distance from the nearest integer exceeds that divided by ln γ,
/// edge(⌊t⌋) ≤ a < edge(⌊t⌋ + 1). The margin is 16 times this bound, and at least 1e-9 (a few
/// values in 10⁹ take the checked path).
fn index_margin(min_magnitude: f64, ratio: f64, ln_gamma: f64) -> f64 {
    if !(min_magnitude.is_normal() && ratio.is_finite()) {
        // a subnormal m·exp(…) is not within 1 ulp relative: always check.
        return 1.0;
    }
    let u = f64::EPSILON / 2.0;
    let x = libm::log(ratio) + 2.0 * ln_gamma;
    let bound = u * (4.0 * x + 5.0) / ln_gamma;
    let m = (16.0 * bound).max(1e-9);
    // NaN or a margin that leaves no room: always check.
    if m.is_finite() && m < 0.25 { m } else { 1.0 }
}

/// What a calibrated threshold should achieve on fault-free data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CalibrationTarget {
    /// Per-sample false-alarm rate a ∈ (0, 1).
    PerSampleRate(f64),
    /// Probability b ∈ (0, 1) of at least one false alarm per run.
    PerRunProbability(f64),
}

/// Collects a test's statistics over many fault-free runs and produces calibrated [`Bounds`]
/// (usable as [`Threshold::Calibrated`](crate::Threshold::Calibrated)). Memory is bounded (three
/// [`QuantileSketch`]es); [`Calibrator::merge`] is exact.
///
/// ```
/// use fdi_tests::calibrate::{CalibrationTarget, Calibrator, SketchConfig};
/// use fdi_tests::Mode;
/// let mut cal = Calibrator::new(SketchConfig::default()).unwrap();
/// for run in 0..100 {
///     for k in 0..100 {
///         cal.push(((run * 100 + k) % 1000) as f64 + 1.0); // 1..=1000, 10 times each
///     }
///     cal.finish_run();
/// }
/// let b = cal.bounds(Mode::Upper, CalibrationTarget::PerSampleRate(0.01)).unwrap();
/// // 1 % of 10⁴ values = 100 lie above 990; the bound is within 0.1 % above 990
/// assert!(b.upper >= 990.0 && b.upper < 990.0 * 1.001);
/// assert_eq!(b.lower, f64::NEG_INFINITY);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Calibrator {
    samples: QuantileSketch,
    run_max: QuantileSketch,
    run_min: QuantileSketch,
    /// (max, min) of the open run, if any statistic has been pushed since the last finish.
    open: Option<(f64, f64)>,
    runs: u64,
}

impl Calibrator {
    /// An empty calibrator.
    pub fn new(cfg: SketchConfig) -> Result<Self, FdiError> {
        let s = QuantileSketch::new(cfg)?;
        Ok(Calibrator {
            run_max: s.clone(),
            run_min: s.clone(),
            samples: s,
            open: None,
            runs: 0,
        })
    }

    /// Adds one monitoring-period statistic of the current run (NaN is ignored).
    pub fn push(&mut self, statistic: f64) {
        self.samples.push(statistic);
        if statistic.is_nan() {
            return;
        }
        self.open = Some(match self.open {
            None => (statistic, statistic),
            Some((hi, lo)) => (hi.max(statistic), lo.min(statistic)),
        });
    }

    /// Adds the statistic of a decision, if it has one (warm-up and invalid samples have none).
    /// Collect with the default [`NanPolicy::Invalid`](crate::NanPolicy::Invalid): the alarms of
    /// `NanPolicy::AlarmAfter` carry a count of invalid samples, not the test statistic.
    pub fn push_decision(&mut self, decision: &Decision) {
        if let Some(s) = decision.statistic() {
            self.push(s);
        }
    }

    /// Ends the current run. A run without any statistic counts as a run without false alarm.
    pub fn finish_run(&mut self) {
        let (hi, lo) = self
            .open
            .take()
            .unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        self.run_max.push(hi);
        self.run_min.push(lo);
        self.runs += 1;
    }

    /// True while statistics have been pushed since the last [`Calibrator::finish_run`].
    pub fn run_open(&self) -> bool {
        self.open.is_some()
    }

    /// Completed runs.
    pub fn runs(&self) -> u64 {
        self.runs
    }

    /// Statistics collected.
    pub fn samples(&self) -> u64 {
        self.samples.count()
    }

    /// The per-sample sketch.
    pub fn sample_sketch(&self) -> &QuantileSketch {
        &self.samples
    }

    /// The sketch of per-run maxima.
    pub fn run_max_sketch(&self) -> &QuantileSketch {
        &self.run_max
    }

    /// The sketch of per-run minima.
    pub fn run_min_sketch(&self) -> &QuantileSketch {
        &self.run_min
    }

    /// Merges a calibrator of another shard. Both must have no open run and the same configuration.
    pub fn merge(&mut self, other: &Calibrator) -> Result<(), FdiError> {
        if self.run_open() || other.run_open() {
            return Err(FdiError::invalid(
                "calibrator",
                "finish_run() before merging: a run is still open",
            ));
        }
        self.samples.merge(&other.samples)?;
        self.run_max.merge(&other.run_max)?;
        self.run_min.merge(&other.run_min)?;
        self.runs += other.runs;
        Ok(())
    }

    /// Calibrated bounds for `target`; `mode` says which tails (upper only, or both split evenly).
    /// Per-run targets use completed runs only.
    pub fn bounds(&self, mode: Mode, target: CalibrationTarget) -> Result<Bounds, FdiError> {
        match (mode, target) {
            (Mode::Upper, CalibrationTarget::PerSampleRate(a)) => {
                Ok(Bounds::upper(self.samples.upper_threshold(a)?))
            }
            (Mode::TwoSided, CalibrationTarget::PerSampleRate(a)) => {
                check_target(a)?;
                Ok(Bounds::two_sided(
                    self.samples.lower_threshold(0.5 * a)?,
                    self.samples.upper_threshold(0.5 * a)?,
                ))
            }
            (Mode::Upper, CalibrationTarget::PerRunProbability(b)) => {
                Ok(Bounds::upper(self.run_max.upper_threshold(b)?))
            }
            (Mode::TwoSided, CalibrationTarget::PerRunProbability(b)) => {
                check_target(b)?;
                Ok(Bounds::two_sided(
                    self.run_min.lower_threshold(0.5 * b)?,
                    self.run_max.upper_threshold(0.5 * b)?,
                ))
            }
        }
    }
}

fn check_target(t: f64) -> Result<(), FdiError> {
    if t.is_finite() && t > 0.0 && t < 1.0 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            "target",
            format!("false-alarm target must lie in (0, 1), got {t}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;

    fn sketch() -> QuantileSketch {
        QuantileSketch::new(SketchConfig::default()).unwrap()
    }

    /// The paged store against a sorted map of the same (key, count) additions: keys on both
    /// sides of page boundaries, negative keys (the page of −1 is −1, not 0), repeats, the
    /// cached page and a jump away from it; both iteration orders; equality regardless of the
    /// order in which pages were allocated.
    #[test]
    fn paged_counts_are_a_sorted_map() {
        let p = PAGE as i32;
        let keys = [
            0,
            1,
            -1,
            p - 1,
            p,
            -p,
            -p - 1,
            -p + 1,
            3 * p + 7,
            -5 * p,
            0,
            0,
            p,
            -1,
            2 * p - 1,
            83_000,
            -83_000,
            42,
            41,
            43,
            42,
        ];
        let mut store = PagedCounts::default();
        let mut reference = BTreeMap::new();
        for (j, &k) in keys.iter().enumerate() {
            let c = 1 + j as u64 % 3;
            store.add(k, c);
            *reference.entry(k).or_insert(0u64) += c;
        }
        let want: Vec<(i32, u64)> = reference.iter().map(|(&k, &c)| (k, c)).collect();
        assert_eq!(store.iter().collect::<Vec<_>>(), want);
        let mut rev = want.clone();
        rev.reverse();
        assert_eq!(store.iter().rev().collect::<Vec<_>>(), rev);
        assert_eq!(store.occupied, reference.len());

        let mut backwards = PagedCounts::default();
        for &(k, c) in want.iter().rev() {
            backwards.add(k, c);
        }
        assert_eq!(backwards, store);
        backwards.add(1, 1);
        assert_ne!(backwards, store);
    }

    /// `buckets()` and `pages()` of a sketch, from the bucket keys worked out by hand (γ − 1 =
    /// 1e-3, m = 1e-6: key(x) = ⌊ln(x/m)/ln(1.001)⌋ + 1 for x > 0): 1.0 → 13 823 and 1.5 →
    /// 14 229 (both in page 13 = keys 13 312..14 335), 1e3 → 20 734 (page 20), −1.0 → −13 823
    /// (page −14); 1.0 twice is one bucket.
    #[test]
    fn pages_hold_the_occupied_buckets() {
        let mut s = sketch();
        assert_eq!((s.buckets(), s.pages()), (0, 0));
        for x in [1.0, 1.5, 1.0, 1e3, -1.0] {
            s.push(x);
        }
        assert_eq!(s.buckets(), 4);
        assert_eq!(s.pages(), 3);
    }

    /// The bucket index as it was computed before the unchecked fast path (ln, then corrected
    /// against the exp-based edges on every value).
    fn index_reference(s: &QuantileSketch, a: f64) -> i32 {
        if a > s.cfg.max_magnitude {
            return s.top + 1;
        }
        let mut i = libm::floor(libm::log(a / s.cfg.min_magnitude) / s.ln_gamma) as i32;
        i = i.clamp(0, s.top);
        while i > 0 && a < s.edge(i) {
            i -= 1;
        }
        while i < s.top && a >= s.edge(i + 1) {
            i += 1;
        }
        i
    }

    fn key_reference(s: &QuantileSketch, x: f64) -> i32 {
        let a = x.abs();
        if a < s.cfg.min_magnitude {
            0
        } else if x > 0.0 {
            index_reference(s, a) + 1
        } else {
            -(index_reference(s, a) + 1)
        }
    }

    fn index_configs() -> Vec<SketchConfig> {
        let d = SketchConfig::default();
        vec![
            d,
            SketchConfig {
                relative_accuracy: 1e-2,
                ..d
            },
            SketchConfig {
                relative_accuracy: 0.1,
                min_magnitude: 1e-3,
                max_magnitude: 1e3,
            },
            SketchConfig {
                relative_accuracy: 1e-5,
                min_magnitude: 0.5,
                max_magnitude: 2.0,
            },
            SketchConfig {
                relative_accuracy: 3e-4,
                min_magnitude: 1e-300,
                max_magnitude: 1e-290,
            },
            SketchConfig {
                relative_accuracy: 1e-3,
                min_magnitude: 1e280,
                max_magnitude: 1e300,
            },
            SketchConfig {
                relative_accuracy: 0.05,
                min_magnitude: 1e-310,
                max_magnitude: 1e-300,
            },
        ]
    }

    #[test]
    fn fast_bucket_index_equals_the_checked_one_at_every_edge() {
        for cfg in index_configs() {
            let s = QuantileSketch::new(cfg).unwrap();
            let mut fast = 0u64;
            // every edge and its neighbours up to 3 ulps either side, both signs
            for i in 0..=s.top + 1 {
                let e = s.edge(i);
                for d in -3i64..=3 {
                    let a = f64::from_bits((e.to_bits() as i64 + d) as u64);
                    for x in [a, -a] {
                        assert_eq!(s.key(x), key_reference(&s, x), "{cfg:?}: {x:e} (edge {i})");
                    }
                    if a >= cfg.min_magnitude && a <= cfg.max_magnitude {
                        let t = libm::log(a / cfg.min_magnitude) / s.ln_gamma;
                        let f = t - libm::floor(t);
                        fast += (f >= s.margin && f <= 1.0 - s.margin) as u64;
                    }
                }
            }
            // the edges themselves and their neighbours take the checked path
            assert_eq!(fast, 0, "{cfg:?}");
        }
    }

    #[test]
    fn fast_bucket_index_equals_the_checked_one_on_random_values() {
        let mut st = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            st
        };
        for cfg in index_configs() {
            let s = QuantileSketch::new(cfg).unwrap();
            let (lo, hi) = (libm::log(cfg.min_magnitude), libm::log(cfg.max_magnitude));
            for _ in 0..300_000 {
                let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                // log-uniform over a range a little wider than the sketch's, and raw bit patterns
                let x = if next() % 8 == 0 {
                    f64::from_bits(next())
                } else {
                    libm::exp(lo - 1.0 + u * (hi - lo + 2.0))
                };
                if !x.is_finite() {
                    continue;
                }
                let x = if next() % 2 == 0 { x } else { -x };
                assert_eq!(s.key(x), key_reference(&s, x), "{cfg:?}: {x:e}");
            }
        }
    }

    #[test]
    fn index_margin_is_small_for_the_default_sketch() {
        let s = sketch();
        assert!(s.margin > 0.0 && s.margin < 1e-8, "{}", s.margin);
        // a subnormal minimum always checks
        let t = QuantileSketch::new(SketchConfig {
            relative_accuracy: 0.05,
            min_magnitude: 1e-310,
            max_magnitude: 1e-300,
        })
        .unwrap();
        assert_eq!(t.margin, 1.0);
    }

    #[test]
    fn thresholds_bracket_exact_order_statistics() {
        // Deterministic pseudo-random values across signs and magnitudes.
        let mut xs: Vec<f64> = (0..20_000u64)
            .map(|i| {
                let u = ((i.wrapping_mul(6_364_136_223_846_793_005) >> 11) as f64)
                    / (1u64 << 53) as f64;
                (u - 0.3) * 50.0 * (1.0 + (i % 7) as f64)
            })
            .collect();
        let mut s = sketch();
        for &x in &xs {
            s.push(x);
        }
        xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let n = xs.len();
        for tail in [0.001, 0.01, 0.05, 0.2, 0.5, 0.9] {
            let allowed = (tail * n as f64).floor() as usize;
            let u = s.upper_threshold(tail).unwrap();
            let above = xs.iter().filter(|&&x| x > u).count();
            assert!(above <= allowed, "tail {tail}: {above} > {allowed}");
            // exact empirical quantile: the value with `allowed` values above it
            let q = xs[n - 1 - allowed];
            assert!(u >= q, "tail {tail}: {u} < {q}");
            let slack = if q > 0.0 { q * 1e-3 } else { q.abs() * 1e-3 };
            assert!(u - q <= slack + 1e-6, "tail {tail}: {u} vs {q}");
            let l = s.lower_threshold(tail).unwrap();
            let below = xs.iter().filter(|&&x| x < l).count();
            assert!(below <= allowed);
            let q = xs[allowed];
            assert!(
                l <= q && q - l <= q.abs() * 1e-3 + 1e-6,
                "tail {tail}: {l} vs {q}"
            );
        }
    }

    #[test]
    fn merge_is_exact_and_order_free() {
        let xs: Vec<f64> = (1..5000)
            .map(|i| (i as f64).sqrt() * if i % 3 == 0 { -1.0 } else { 1.0 })
            .collect();
        let mut all = sketch();
        xs.iter().for_each(|&x| all.push(x));
        let (a, b) = xs.split_at(1234);
        let mut sa = sketch();
        let mut sb = sketch();
        a.iter().for_each(|&x| sa.push(x));
        b.iter().rev().for_each(|&x| sb.push(x));
        let mut ab = sa.clone();
        ab.merge(&sb).unwrap();
        let mut ba = sb.clone();
        ba.merge(&sa).unwrap();
        assert_eq!(ab, all);
        assert_eq!(ba, all);
        let other = QuantileSketch::new(SketchConfig {
            relative_accuracy: 1e-2,
            ..SketchConfig::default()
        })
        .unwrap();
        assert!(matches!(
            ab.merge(&other),
            Err(FdiError::InvalidConfig {
                field: "sketch",
                ..
            })
        ));
    }

    #[test]
    fn infinities_and_nan() {
        let mut s = sketch();
        for _ in 0..10 {
            s.push(f64::INFINITY);
        }
        s.push(f64::NAN);
        for i in 0..90 {
            s.push(i as f64 + 1.0);
        }
        assert_eq!(s.count(), 100);
        assert_eq!(s.nan_count(), 1);
        assert_eq!(s.upper_threshold(0.05).unwrap(), f64::INFINITY);
        // 10 infinities plus 10 finite above allowed at 20 %: u just above 80
        let u = s.upper_threshold(0.2).unwrap();
        assert!((80.0..80.0 * 1.001).contains(&u), "{u}");
    }

    #[test]
    fn bad_configs_and_targets() {
        let bad = |cfg: SketchConfig| QuantileSketch::new(cfg).unwrap_err();
        let d = SketchConfig::default();
        assert!(matches!(
            bad(SketchConfig {
                relative_accuracy: 0.0,
                ..d
            }),
            FdiError::InvalidConfig {
                field: "relative_accuracy",
                ..
            }
        ));
        assert!(matches!(
            bad(SketchConfig {
                min_magnitude: -1.0,
                ..d
            }),
            FdiError::InvalidConfig {
                field: "min_magnitude",
                ..
            }
        ));
        assert!(matches!(
            bad(SketchConfig {
                max_magnitude: 1e-9,
                ..d
            }),
            FdiError::InvalidConfig {
                field: "max_magnitude",
                ..
            }
        ));
        assert!(matches!(
            bad(SketchConfig {
                relative_accuracy: 1e-9,
                ..d
            }),
            FdiError::InvalidConfig {
                field: "relative_accuracy",
                ..
            }
        ));
        let mut c = Calibrator::new(d).unwrap();
        assert!(matches!(
            c.bounds(Mode::Upper, CalibrationTarget::PerSampleRate(0.1)),
            Err(FdiError::Numerical { .. })
        ));
        c.push(1.0);
        assert!(matches!(
            c.bounds(Mode::TwoSided, CalibrationTarget::PerRunProbability(1.5)),
            Err(FdiError::InvalidConfig {
                field: "target",
                ..
            })
        ));
        let c2 = c.clone();
        assert!(matches!(
            c.merge(&c2),
            Err(FdiError::InvalidConfig {
                field: "calibrator",
                ..
            })
        ));
    }

    #[test]
    fn per_run_target_uses_run_extremes() {
        let mut c = Calibrator::new(SketchConfig::default()).unwrap();
        // 100 runs; run r has statistics 0..10 plus one value r + 100 (its maximum) and −r (minimum).
        for r in 0..100 {
            for k in 0..10 {
                c.push(k as f64);
            }
            c.push(r as f64 + 100.0);
            c.push(-(r as f64) - 1.0);
            c.finish_run();
        }
        c.finish_run(); // an empty run: no false alarm possible
        assert_eq!(c.runs(), 101);
        let b = c
            .bounds(Mode::Upper, CalibrationTarget::PerRunProbability(0.1))
            .unwrap();
        // 101 runs, 10 allowed above: maxima 190..199 above, bound just above 189
        assert!(b.upper >= 189.0 && b.upper < 189.0 * 1.001, "{b:?}");
        let b = c
            .bounds(Mode::TwoSided, CalibrationTarget::PerRunProbability(0.1))
            .unwrap();
        // 5 allowed each side: maxima 195..199 above 194; minima −100..−96 below −95
        assert!(b.upper >= 194.0 && b.upper < 194.0 * 1.001, "{b:?}");
        assert!(b.lower <= -95.0 && b.lower > -95.0 * 1.001, "{b:?}");
    }
}
