//! The `calibration_segment` block of a recorded run's `summary.json`: thresholds taken from one
//! fault-free segment of the recording (`fdi estimate --calibrate-on`), their bootstrap intervals,
//! and the alarm rate they give on the held-out rest of the recording, with its interval, and a flag
//! when that interval misses the interval of the target (the rates the calibration cannot tell from
//! the target, from the thresholds' own bootstrap intervals): both the calibration's and the
//! held-out part's sampling errors are allowed for, so a flag means the residual changed.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use fdi_tests::metrics::{BatchMeans, clopper_pearson};

use crate::calibration::SegmentCalibration;
use crate::detector::{Observer, Sample, StepView};
use crate::error::AppError;
use crate::observe::Twin;
use crate::recorded::SegmentPlan;
use crate::report::{Num, Region};

/// Batches of the held-out alarm indicator are this many bootstrap block lengths long (at least
/// [`MIN_BATCH`] samples): batch means over non-overlapping blocks of the Politis–White length
/// are Carlstein's (1986, Ann. Statist. 14(3)) block estimate of the variance of a mean of
/// dependent data, whose MSE-optimal block length has the same n^{1/3} order as the circular
/// bootstrap's (Politis & White 2004). Longer batches would leave too few of them (a t interval on
/// 3 batches is useless).
pub const BATCHES_PER_BLOCK: u64 = 1;

/// Shortest batch of the held-out interval, samples.
pub const MIN_BATCH: u64 = 20;

/// A confidence interval `[low, high]`.
pub type Span = [f64; 2];

/// The segment calibration of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentReport {
    /// Segment start, s.
    pub start_s: f64,
    /// Segment end (exclusive), s.
    pub end_s: f64,
    /// Samples in the segment.
    pub samples: u64,
    /// Always `per_sample`.
    pub target: String,
    /// Target per-sample false-alarm rate.
    pub rate: f64,
    /// Confidence level of every interval here.
    pub confidence: f64,
    /// Bootstrap resamples.
    pub resamples: u32,
    /// `politis_white` (automatic, per test) or `fixed` (`recorded.block_length`).
    pub block_length_rule: String,
    /// What the held-out rate counts.
    pub held_out: String,
    /// Per residual test.
    pub tests: BTreeMap<String, SegmentTestReport>,
    /// Tests whose held-out interval misses the interval of the target, in words.
    pub warnings: Vec<String>,
}

/// One test's segment calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentTestReport {
    /// Statistics of the test in the segment.
    pub statistics: u64,
    /// Bootstrap block length, samples.
    pub block_length: u64,
    /// The calibrated region (empirical quantiles of the segment's statistics).
    pub threshold: Region,
    /// Bootstrap interval of the lower bound (two-sided tests).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lower_interval: Option<Span>,
    /// Bootstrap interval of the upper bound.
    pub upper_interval: Span,
    /// The interval of the target: the segment's alarm rate at the ends of the bounds' bootstrap
    /// intervals (widest region: low end; narrowest: high end).
    pub target_interval: Span,
    /// The calibrated threshold on the held-out samples.
    pub held_out: HeldOut,
}

/// Alarms of a calibrated threshold on the held-out samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// Held-out decisions with a statistic.
    pub samples: u64,
    /// Alarms among them.
    pub alarms: u64,
    /// alarms / samples (`null`: no samples).
    pub rate: Num,
    /// Batch-means interval of the rate (dependent alarms), `null` with fewer than 2 batches.
    pub interval: Option<Span>,
    /// Batch length of that interval, samples.
    pub batch_length: u64,
    /// Clopper–Pearson interval (treats the alarms as independent: too narrow for clustered ones).
    pub interval_binomial: Option<Span>,
    /// `interval` (or, without it, `interval_binomial`) overlaps the interval of the target
    /// (`false`: the thresholds do not carry over to the held-out part).
    pub consistent: Option<bool>,
}

/// Counts each test's calibrated decisions on the held-out samples: monitored (from
/// `monitor_start`), before the fault, outside the segment.
#[derive(Debug)]
pub struct HeldOutTracker {
    from: u64,
    to: u64,
    segment: (u64, u64),
    twins: Vec<Twin>,
    counts: Vec<(u64, u64)>,
    batches: Vec<BatchMeans>,
}

impl HeldOutTracker {
    /// Tracks `[monitor_start, fault or end)` minus the segment; batch lengths from the
    /// segment's block lengths.
    pub fn new(
        monitor_start: u64,
        split: Option<u64>,
        plan: &SegmentPlan,
        cal: &SegmentCalibration,
        twins: Vec<Twin>,
    ) -> Result<HeldOutTracker, AppError> {
        let batches = cal
            .tests
            .iter()
            .map(|t| BatchMeans::new((BATCHES_PER_BLOCK * t.block_length as u64).max(MIN_BATCH)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(HeldOutTracker {
            from: monitor_start,
            to: split.unwrap_or(u64::MAX),
            segment: (plan.start, plan.end),
            counts: vec![(0, 0); twins.len()],
            twins,
            batches,
        })
    }

    /// The report.
    pub fn finish(
        self,
        plan: &SegmentPlan,
        cal: &SegmentCalibration,
        names: &[String],
        dt: f64,
    ) -> Result<SegmentReport, AppError> {
        let c = plan.bootstrap.confidence;
        let span = |i: fdi_tests::metrics::Interval| [i.low, i.high];
        let mut tests = BTreeMap::new();
        let mut warnings = Vec::new();
        for (i, name) in names.iter().enumerate() {
            let (n, k) = self.counts[i];
            let mut b = self.batches[i];
            b.end_run();
            let interval = b.interval(c)?.map(span);
            let interval_binomial = if n > 0 {
                Some(span(clopper_pearson(k, n, c)?))
            } else {
                None
            };
            let t = &cal.tests[i];
            let (tlo, thi) = t.target_interval;
            let check = interval.or(interval_binomial);
            let consistent = check.map(|[lo, hi]| lo <= thi && tlo <= hi);
            if let (Some(false), Some([lo, hi])) = (consistent, check) {
                warnings.push(format!(
                    "{name}: held-out alarm rate {:.4} (interval [{lo:.4}, {hi:.4}]) misses the target {} (interval [{tlo:.4}, {thi:.4}] from the thresholds' bootstrap intervals): the segment's thresholds do not carry over to the rest of the recording (non-stationary residual, or a fault in it)",
                    k as f64 / n as f64,
                    plan.rate
                ));
            }
            tests.insert(
                name.clone(),
                SegmentTestReport {
                    statistics: t.samples as u64,
                    block_length: t.block_length as u64,
                    threshold: cal.bounds[i].into(),
                    lower_interval: t.lower.map(|q| span(q.interval)),
                    upper_interval: span(t.upper.interval),
                    target_interval: [tlo, thi],
                    held_out: HeldOut {
                        samples: n,
                        alarms: k,
                        rate: Num(if n > 0 { k as f64 / n as f64 } else { f64::NAN }),
                        interval,
                        batch_length: b.batch_len(),
                        interval_binomial,
                        consistent,
                    },
                },
            );
        }
        Ok(SegmentReport {
            start_s: plan.start as f64 * dt,
            end_s: plan.end as f64 * dt,
            samples: plan.end - plan.start,
            target: "per_sample".into(),
            rate: plan.rate,
            confidence: c,
            resamples: plan.bootstrap.resamples,
            block_length_rule: match plan.bootstrap.block {
                fdi_tests::bootstrap::BlockLength::Auto => "politis_white".into(),
                fdi_tests::bootstrap::BlockLength::Fixed(_) => "fixed".into(),
            },
            held_out:
                "monitored samples (from tests.reference_end) before the fault, outside the segment"
                    .into(),
            tests,
            warnings,
        })
    }
}

impl Observer for HeldOutTracker {
    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    #[inline]
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.k < self.from || v.k >= self.to || (v.k >= self.segment.0 && v.k < self.segment.1) {
            return Ok(());
        }
        for i in 0..self.twins.len() {
            if let Some(d) = self.twins[i].decision(&v.decisions[i], v.decisions)
                && d.statistic().is_some()
            {
                let a = d.is_alarm();
                self.counts[i].0 += 1;
                self.counts[i].1 += a as u64;
                self.batches[i].push(a);
            }
        }
        Ok(())
    }
}

impl SegmentReport {
    /// The terminal table of the segment calibration.
    pub fn table(&self) -> String {
        let pct = 100.0 * self.confidence;
        let mut s = format!(
            "\ncalibrated on [{}, {}) s ({} samples) for a per-sample rate {}, {} bootstrap resamples\n",
            self.start_s, self.end_s, self.samples, self.rate, self.resamples
        );
        s.push_str(&format!(
            "test        bound  threshold      {pct}% bootstrap interval       block\n"
        ));
        let f = |v: f64| format!("{v:.6e}");
        for (name, t) in &self.tests {
            let mut row = |bound: &str, v: f64, [a, b]: Span| {
                s.push_str(&format!(
                    "{name:<10}  {bound:<5}  {:<13}  [{}, {}]  {}\n",
                    f(v),
                    f(a),
                    f(b),
                    t.block_length
                ));
            };
            if let Some(iv) = t.lower_interval {
                row("lower", t.threshold.lower.0, iv);
            }
            row("upper", t.threshold.upper.0, t.upper_interval);
        }
        s.push_str(&format!(
            "held out ({}):\ntest        samples   alarms    rate      {pct}% interval        target interval     consistent\n",
            self.held_out
        ));
        for (name, t) in &self.tests {
            let h = &t.held_out;
            let rate = if h.rate.0.is_finite() {
                format!("{:.4}", h.rate.0)
            } else {
                "no samples".into()
            };
            let iv = h
                .interval
                .or(h.interval_binomial)
                .map(|[a, b]| format!("[{a:.4}, {b:.4}]"))
                .unwrap_or_else(|| "-".into());
            let ti = format!("[{:.4}, {:.4}]", t.target_interval[0], t.target_interval[1]);
            let ok = match h.consistent {
                Some(true) => "yes",
                Some(false) => "NO",
                None => "-",
            };
            s.push_str(&format!(
                "{name:<10}  {:<8}  {:<8}  {rate:<8}  {iv:<18}  {ti:<18}  {ok}\n",
                h.samples, h.alarms
            ));
        }
        s
    }
}
