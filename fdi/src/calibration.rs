//! Calibrated thresholds (SPEC 5): every residual test's statistics are collected on fault-free
//! calibration runs (their own seed stream) and turned into an acceptance region of the test's own
//! shape ([`TestPlugin::calibration_region`](crate::registry::TestPlugin::calibration_region)) for
//! the experiment's target rate.
//!
//! How a calibrated threshold is then evaluated in a run depends on the test
//! ([`TestPlugin::restarts_after_alarm`](crate::registry::TestPlugin::restarts_after_alarm)): a test
//! whose statistic does not depend on its own alarms is evaluated exactly by reclassifying its
//! nominal statistic ([`Twin::Bounds`]); a test that restarts after an alarm gets a second copy with
//! the calibrated threshold ([`Twin::Bank`]).
//!
//! On recorded data there are no fault-free runs to simulate: [`calibrate_on_segment`] takes the
//! thresholds from one fault-free segment of the recording by a circular block bootstrap
//! (`fdi_tests::bootstrap`), with their confidence intervals.

use rayon::prelude::*;

use fdi_tests::Threshold;
use fdi_tests::bootstrap::{
    BootstrapConfig, QuantileInterval, block_bootstrap_quantiles, tail_levels,
};
use fdi_tests::calibrate::{Calibrator, SketchConfig};
use fdi_traits::Bounds;

use crate::detector::{Observer, Sample, Source, StepView};
use crate::engine::BankEntry;
use crate::error::AppError;
use crate::experiment::Experiment;
use crate::observe::{CalibrationCollector, Twin};
use crate::progress::Progress;
use crate::recorded::SegmentPlan;
use crate::sim::{RunKind, SimSource};

/// The nominal bank: every enabled test at its nominal threshold.
pub fn nominal_bank(exp: &Experiment) -> Vec<BankEntry> {
    exp.tests
        .iter()
        .map(|t| BankEntry {
            test: t.clone(),
            threshold: Threshold::Nominal,
        })
        .collect()
}

/// Calibrates every test on the experiment's fault-free calibration runs, in parallel (the result
/// does not depend on the thread count: calibrators merge exactly). `None` when the experiment asks
/// for no calibration.
pub fn calibrate(exp: &Experiment, progress: &Progress) -> Result<Option<Vec<Bounds>>, AppError> {
    calibrate_with(exp, progress, &crate::api::Control::new(), false)
}

/// [`calibrate`] that `control` can cancel: checked at the start of every calibration run (its
/// samples are not counted: a caller's progress counts the study's or the run's own samples).
///
/// With `lanes` the runs go in groups of [`crate::lanes::WIDTH`] through the lock-step lanes
/// engine where the model choice has a lock-step form, and through the scalar engine otherwise
/// (and for a group that leaves lock-step) — the same thresholds either way: each lane's
/// statistics are its scalar run's, and calibrators merge exactly.
pub fn calibrate_with(
    exp: &Experiment,
    progress: &Progress,
    control: &crate::api::Control,
    lanes: bool,
) -> Result<Option<Vec<Bounds>>, AppError> {
    let Some(plan) = exp.calibration else {
        return Ok(None);
    };
    let runs = plan.runs as u64;
    let bank = never_alarming_bank(exp);
    let bar = progress.bar(runs, "calibration");
    let fresh = || -> Result<Vec<Calibrator>, AppError> {
        bank.iter()
            .map(|_| Calibrator::new(SketchConfig::default()).map_err(AppError::from))
            .collect()
    };
    let scalar_run = |i: u64| -> Result<Vec<Calibrator>, AppError> {
        let mut col = CalibrationCollector::new(exp.monitor_start, fresh()?);
        let go = |col: &mut CalibrationCollector| -> Result<(), AppError> {
            control.check()?;
            let mut det = exp.factory.make(&bank)?;
            let mut src = SimSource::new(exp, i, RunKind::Calibration)?;
            det.run(&mut src, exp.steps, &mut [col])
        };
        go(&mut col).map_err(|e| {
            exp.blame_numerics(e)
                .in_run(i, RunKind::Calibration, exp.seed)
        })?;
        col.finish_run();
        bar.inc(1);
        Ok(col.calibrators)
    };
    // A group in lock-step, or `None` (no lock-step form, cancelled, or it left lock-step: the
    // caller runs it scalar, which gives the scalar results or the scalar error with its run).
    let lane_group = |group: &[u64]| -> Result<Option<Vec<Vec<Calibrator>>>, AppError> {
        if control.check().is_err() {
            return Ok(None);
        }
        let Ok(Some(mut det)) = exp.factory.make_group(&bank) else {
            return Ok(None);
        };
        let mut srcs = Vec::with_capacity(group.len());
        for &i in group {
            match SimSource::new(exp, i, RunKind::Calibration) {
                Ok(s) => srcs.push(s),
                Err(_) => return Ok(None),
            }
        }
        let mut src = SimSource::into_lanes(srcs);
        let mut cols = group
            .iter()
            .map(|_| Ok(CalibrationCollector::new(exp.monitor_start, fresh()?)))
            .collect::<Result<Vec<_>, AppError>>()?;
        {
            let mut obs: Vec<Vec<&mut dyn Observer>> = cols
                .iter_mut()
                .map(|c| vec![c as &mut dyn Observer])
                .collect();
            if det.run(&mut *src, exp.steps, &mut obs).is_err() {
                return Ok(None);
            }
        }
        Ok(Some(
            cols.into_iter()
                .map(|mut c| {
                    c.finish_run();
                    bar.inc(1);
                    c.calibrators
                })
                .collect(),
        ))
    };
    let indices: Vec<u64> = (0..runs).collect();
    let width = if lanes { crate::lanes::WIDTH } else { 1 };
    let merged = indices
        .par_chunks(width)
        .map(|group| -> Result<Vec<Calibrator>, AppError> {
            let parts = match lanes.then(|| lane_group(group)).transpose()?.flatten() {
                Some(parts) => parts,
                None => group
                    .iter()
                    .map(|&i| scalar_run(i))
                    .collect::<Result<_, _>>()?,
            };
            parts.into_iter().try_fold(Vec::new(), merge)
        })
        .try_reduce(Vec::new, merge)?;
    bar.finish_and_clear();
    let target = plan.target();
    let bounds = exp
        .tests
        .iter()
        .zip(&merged)
        .map(|(t, c)| {
            c.bounds(t.calibration_region(), target)
                .map_err(|e| AppError::Calibration {
                    test: t.name().to_string(),
                    message: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Some(bounds))
}

/// Calibrators of two sets of runs, test by test (exact: the result does not depend on the order);
/// an empty side is no runs yet.
fn merge(mut a: Vec<Calibrator>, b: Vec<Calibrator>) -> Result<Vec<Calibrator>, AppError> {
    if a.is_empty() {
        return Ok(b);
    }
    for (x, y) in a.iter_mut().zip(&b) {
        x.merge(y)?;
    }
    Ok(a)
}

/// The bank (nominal tests first) and how each nominal test's calibrated threshold is evaluated.
pub fn bank_with_calibration(
    exp: &Experiment,
    cal: Option<&[Bounds]>,
) -> (Vec<BankEntry>, Vec<Twin>) {
    let mut bank = nominal_bank(exp);
    let mut twins = vec![Twin::None; bank.len()];
    if let Some(bounds) = cal {
        for (i, (t, b)) in exp.tests.iter().zip(bounds).enumerate() {
            twins[i] = if t.restarts_after_alarm() {
                bank.push(BankEntry {
                    test: t.clone(),
                    threshold: Threshold::Calibrated(*b),
                });
                Twin::Bank(bank.len() - 1)
            } else {
                Twin::Bounds(*b)
            };
        }
    }
    (bank, twins)
}

/// One test's thresholds from a calibration segment ([`calibrate_on_segment`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentTest {
    /// Statistics the test produced in the segment.
    pub samples: usize,
    /// Block length of the bootstrap, samples.
    pub block_length: usize,
    /// The lower bound's quantile and interval (two-sided tests).
    pub lower: Option<QuantileInterval>,
    /// The upper bound's quantile and interval.
    pub upper: QuantileInterval,
    /// The interval of the target: the segment's own alarm rate at the ends of the bounds'
    /// bootstrap intervals (the widest region gives the low end, the narrowest the high end) —
    /// the rates the calibration cannot tell from the target.
    pub target_interval: (f64, f64),
}

/// Thresholds taken from one fault-free segment of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentCalibration {
    /// Per test (bank order): the calibrated region.
    pub bounds: Vec<Bounds>,
    /// Per test: how it was obtained.
    pub tests: Vec<SegmentTest>,
}

/// Collects each nominal test's statistics on `[start, end)`.
struct SegmentCollector {
    start: u64,
    end: u64,
    stats: Vec<Vec<f64>>,
}

impl Observer for SegmentCollector {
    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.k >= self.start && v.k < self.end {
            for (s, d) in self.stats.iter_mut().zip(v.decisions) {
                if let Some(x) = d.statistic() {
                    s.push(x);
                }
            }
        }
        Ok(())
    }
}

/// Calibrates every test on one fault-free segment of recorded data (`fdi estimate
/// --calibrate-on`): the detector runs once over `src` (`steps` samples) with copies that never
/// alarm — as the run calibration does, so a restarting test's statistic is its unrestarted path —
/// each test's statistics on `[plan.start, plan.end)` are collected, and its region is the
/// empirical quantiles for the per-sample target in the test's own shape
/// ([`tail_levels`]: upper tail only, or half the rate in each tail), with circular
/// block-bootstrap intervals ([`block_bootstrap_quantiles`]; test i uses seed `seed + i`).
pub fn calibrate_on_segment(
    exp: &Experiment,
    src: &mut dyn Source,
    steps: u64,
    plan: &SegmentPlan,
    control: &crate::api::Control,
) -> Result<SegmentCalibration, AppError> {
    control.check()?;
    let bank = never_alarming_bank(exp);
    let mut det = exp.factory.make(&bank)?;
    let len = (plan.end - plan.start) as usize;
    let mut col = SegmentCollector {
        start: plan.start,
        end: plan.end,
        stats: exp.tests.iter().map(|_| Vec::with_capacity(len)).collect(),
    };
    let mut ctl = control.checker();
    det.run(src, steps, &mut [&mut col, &mut ctl])?;
    let mut bounds = Vec::with_capacity(exp.tests.len());
    let mut tests = Vec::with_capacity(exp.tests.len());
    for (i, (t, stats)) in exp.tests.iter().zip(&col.stats).enumerate() {
        let fail = |e: fdi_traits::FdiError| AppError::Calibration {
            test: t.name().to_string(),
            message: format!(
                "on the calibration segment ({} statistics): {e}",
                stats.len()
            ),
        };
        let (lo, hi) = tail_levels(t.calibration_region(), plan.rate).map_err(fail)?;
        let ps: Vec<f64> = lo.into_iter().chain([hi]).collect();
        let cfg = BootstrapConfig {
            seed: plan.bootstrap.seed.wrapping_add(i as u64),
            ..plan.bootstrap
        };
        let r = block_bootstrap_quantiles(stats, &ps, &cfg).map_err(fail)?;
        let upper = r.quantiles[ps.len() - 1];
        let lower = lo.map(|_| r.quantiles[0]);
        let region = |lo: f64, hi: f64| match lower {
            Some(_) => Bounds::two_sided(lo, hi),
            None => Bounds::upper(hi),
        };
        let rate = |b: Bounds| {
            let n = stats.iter().filter(|x| x.is_finite()).count();
            let out = stats
                .iter()
                .filter(|x| x.is_finite() && !b.accepts(**x))
                .count();
            out as f64 / n.max(1) as f64
        };
        let (l, u) = (
            lower
                .map(|l| l.interval)
                .unwrap_or(fdi_tests::metrics::Interval {
                    low: f64::NEG_INFINITY,
                    high: f64::NEG_INFINITY,
                }),
            upper.interval,
        );
        let target_interval = (rate(region(l.low, u.high)), rate(region(l.high, u.low)));
        bounds.push(region(
            lower.map(|l| l.estimate).unwrap_or(f64::NEG_INFINITY),
            upper.estimate,
        ));
        tests.push(SegmentTest {
            samples: r.samples,
            block_length: r.block_length,
            lower,
            upper,
            target_interval,
        });
    }
    Ok(SegmentCalibration { bounds, tests })
}

/// The experiment's tests as copies that never alarm: no alarm also means no restart, so a
/// sequential test's statistic path is the unrestarted one — what calibration must record.
fn never_alarming_bank(exp: &Experiment) -> Vec<BankEntry> {
    let never = Threshold::Calibrated(Bounds::two_sided(f64::NEG_INFINITY, f64::INFINITY));
    exp.tests
        .iter()
        .map(|t| BankEntry {
            test: t.clone(),
            threshold: never,
        })
        .collect()
}
