//! `summary.json` of a study: a pure function of the sorted rows and the study's metadata, computed
//! with the library's statistics (`fdi_tests::metrics` for Clopper–Pearson intervals and delays,
//! `fdi_tests::scoring` for the pooled per-sample rate, the ROC, its AUC with DeLong's interval and
//! how well the calibration runs resolve the target).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use fdi_tests::metrics::{DelayStats, clopper_pearson};
use fdi_tests::scoring::{auc_delong, quantile_resolution, rate_over_runs_checked, roc_points};

use super::columns::{Columns, PointColumns, TestColumns};
use super::rows::{Layout, RunRow};
use super::{Study, StudyMeta};
use crate::error::AppError;
use crate::report::{Num, Region};
use crate::scenario::{CalibrationTarget, ScenarioFile};

/// Version of the `summary.json` layout of a study (3: AUC, delay intervals, calibration check;
/// 4: residual diagnostics of the null runs, fixed-point overflows).
pub const STUDY_SCHEMA_VERSION: u32 = 4;

/// The calibration check warns when the false-alarm rate a calibrated threshold achieves has a
/// larger relative standard deviation than this.
pub const CALIBRATION_WARN_RELATIVE_SD: f64 = 0.25;

/// The relative precisions for which the calibration check says how many runs are needed.
pub const CALIBRATION_PRECISIONS: [f64; 2] = [0.25, 0.1];

/// What the rates and intervals mean (written into every summary).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Conventions {
    /// Per-sample false-alarm rate.
    pub false_alarm_rate: String,
    /// Per-run false-alarm probability.
    pub p_false_alarm_per_run: String,
    /// Detection rate.
    pub detection_rate: String,
    /// Delays.
    pub delays: String,
    /// Estimates.
    pub estimates: String,
    /// AUC and its interval.
    pub auc: String,
    /// Delay intervals.
    pub delay_intervals: String,
}

impl Default for Conventions {
    fn default() -> Self {
        Conventions {
            false_alarm_rate: "per sample, null runs, monitoring period; interval: runs as batches"
                .into(),
            p_false_alarm_per_run:
                "null runs with >= 1 alarm in the monitoring period; Clopper-Pearson 95 %".into(),
            detection_rate:
                "fault runs with an alarm within the horizon after the fault; Clopper-Pearson 95 %"
                    .into(),
            delays:
                "seconds from the fault sample to the first alarm, detected runs; type-7 quantiles"
                    .into(),
            estimates: "fault runs; before = window ending at the fault, after = last window"
                .into(),
            auc: "area under the ROC of the per-run largest exceedance scores (fault runs within \
                  the horizon vs null runs after the reference window), ties count 1/2; interval: \
                  DeLong variance, normal 95 %, clipped to [0, 1]; the null window (monitoring \
                  period) is longer than the horizon, so a fault the test cannot see gives an AUC \
                  below 1/2 (about horizon/(horizon + monitoring period) for independent maxima)"
                .into(),
            delay_intervals: "mean: Student-t 95 %; median: distribution-free order-statistic 95 %"
                .into(),
        }
    }
}

/// Statistics of one test under one threshold at one point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdStats {
    /// Fault runs with an alarm within the horizon / fault runs.
    pub detection_rate: Option<f64>,
    /// Its Clopper–Pearson interval.
    pub detection_rate_ci95: Option<[f64; 2]>,
    /// Detected fault runs.
    pub detected_runs: u64,
    /// Fault runs.
    pub fault_runs: u64,
    /// Per-sample false-alarm rate over the null runs.
    pub false_alarm_rate: Num,
    /// Its interval (runs as batches).
    pub false_alarm_rate_ci95: Option<[f64; 2]>,
    /// Null runs with ≥ 1 false alarm / null runs.
    pub p_false_alarm_per_run: Option<f64>,
    /// Its Clopper–Pearson interval.
    pub p_false_alarm_per_run_ci95: Option<[f64; 2]>,
    /// Null runs.
    pub null_runs: u64,
    /// Mean delay of the detected runs, s.
    pub delay_mean_s: Option<f64>,
    /// Its Student-t interval (≥ 2 detected runs).
    pub delay_mean_ci95: Option<[f64; 2]>,
    /// Median delay, s.
    pub delay_median_s: Option<f64>,
    /// Its order-statistic interval (enough detected runs for the level).
    pub delay_median_ci95: Option<[f64; 2]>,
    /// 90 % quantile of the delay, s.
    pub delay_p90_s: Option<f64>,
}

/// One test at one point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestStudy {
    /// Nominal threshold.
    pub nominal: ThresholdStats,
    /// Calibrated threshold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibrated: Option<ThresholdStats>,
    /// ROC points (per-run false-alarm probability, detection rate) from the per-run scores.
    pub roc: Vec<[f64; 2]>,
    /// Area under that ROC with its DeLong interval (≥ 2 runs of each kind).
    pub auc: Option<AucSummary>,
}

/// The area under a test's ROC at one point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AucSummary {
    /// Â.
    pub value: f64,
    /// DeLong interval.
    pub ci95: [f64; 2],
    /// DeLong variance of Â.
    pub variance: f64,
    /// Fault runs.
    pub fault_runs: u64,
    /// Null runs.
    pub null_runs: u64,
}

/// Whether the calibration runs resolve the calibration target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationCheck {
    /// `per_run` or `per_sample`.
    pub target: String,
    /// The target value (`tests.calibration_rate`).
    pub rate: f64,
    /// Fault-free calibration runs (`tests.calibration_runs`).
    pub runs: u64,
    /// Values the threshold is a quantile of: runs (per run) or runs × monitored samples per run
    /// (per sample; optimistic, since samples within a run are correlated).
    pub values: u64,
    /// Tail probability each bound is calibrated to: the rate, or half of it when a test's
    /// region is two-sided (the target is split between the tails).
    pub tail: f64,
    /// Values expected beyond a bound (values × tail).
    pub expected_beyond: f64,
    /// Relative standard deviation of the false-alarm rate the threshold achieves.
    pub relative_sd: f64,
    /// Calibration runs needed for a relative standard deviation of 25 % and of 10 %.
    pub runs_needed: BTreeMap<String, u64>,
    /// Set when `relative_sd` exceeds [`CALIBRATION_WARN_RELATIVE_SD`]: what is wrong and what helps.
    pub warning: Option<String>,
}

/// Mean and standard deviation of an estimate over the fault runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: Option<f64>,
    /// Sample standard deviation.
    pub std: Option<f64>,
    /// Finite values.
    pub n: u64,
}

/// Estimates over the fault runs of a point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimates {
    /// Before the fault (model and physical parameters).
    pub before: BTreeMap<String, MeanStd>,
    /// At the end.
    pub after: BTreeMap<String, MeanStd>,
    /// Physical after/before.
    pub physical_ratio: BTreeMap<String, MeanStd>,
}

/// One sweep point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointSummary {
    /// Values of the swept keys.
    pub values: Vec<f64>,
    /// Per test.
    pub tests: BTreeMap<String, TestStudy>,
    /// Estimates.
    pub estimates: Estimates,
    /// The calibrated region of each test at this point.
    pub thresholds: BTreeMap<String, Option<Region>>,
    /// The residual diagnostics of the null runs (`None`: no null run could be diagnosed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_diagnostics: Option<DiagnosticsStudy>,
    /// Fixed-point saturations, summed over the point's fault and null runs (0 for floating point).
    pub overflows: u64,
    /// Runs with at least one saturation.
    pub runs_with_overflows: u64,
}

/// Fraction of one check's flags over the diagnosed null runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlagRate {
    /// Null runs the check flagged.
    pub flagged: u64,
    /// Null runs diagnosed.
    pub runs: u64,
    /// flagged / runs.
    pub fraction: f64,
    /// Clopper–Pearson 95 % interval.
    pub ci95: [f64; 2],
}

/// The residual diagnostics of a point's null runs (docs/diagnostics.md): on white Gaussian
/// residuals each check flags at most level/3 of the runs and `any` at most the level (0.05).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticsStudy {
    /// The residual diagnosed: `"raw"` or `"whitened"` (`[tests.whiten]`).
    pub residual: String,
    /// Ljung–Box flags.
    pub not_white: FlagRate,
    /// Jarque–Bera flags.
    pub not_gaussian: FlagRate,
    /// CUSUM-of-squares flags.
    pub non_constant_variance: FlagRate,
    /// Runs with any flag.
    pub any: FlagRate,
}

fn flag_rate((flagged, runs): (u64, u64)) -> Result<Option<FlagRate>, AppError> {
    Ok(ci(flagged, runs, 0.95)?.map(|ci95| FlagRate {
        flagged,
        runs,
        fraction: flagged as f64 / runs as f64,
        ci95,
    }))
}

fn diagnostics_study(
    m: &StudyMeta,
    c: &PointColumns,
) -> Result<Option<DiagnosticsStudy>, AppError> {
    let d = c.diagnostics;
    let (Some(w), Some(g), Some(v), Some(a)) = (
        flag_rate(d[0])?,
        flag_rate(d[1])?,
        flag_rate(d[2])?,
        flag_rate(d[3])?,
    ) else {
        return Ok(None);
    };
    let whitened = m
        .scenario
        .get("tests")
        .and_then(|t| t.get("whiten"))
        .is_some();
    Ok(Some(DiagnosticsStudy {
        residual: if whitened { "whitened" } else { "raw" }.into(),
        not_white: w,
        not_gaussian: g,
        non_constant_variance: v,
        any: a,
    }))
}

/// `summary.json` of a study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudySummary {
    /// Layout version ([`STUDY_SCHEMA_VERSION`]).
    pub schema_version: u32,
    /// fdi's version.
    pub fdi_version: String,
    /// The scenario document.
    pub scenario: serde_json::Value,
    /// Runs per kind and point.
    pub runs: u64,
    /// Master seed.
    pub seed: u64,
    /// The engine that ran the runs and its lane width (issue 13; absent for a study merged from
    /// shards that ran different engines, or from shards written before it). Everything else in
    /// this file and `runs.csv` is the same for both engines.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<super::EngineInfo>,
    /// What the numbers mean.
    pub conventions: Conventions,
    /// Swept keys (empty without a sweep).
    pub sweep_keys: Vec<String>,
    /// How well the calibration runs resolve the target (`None` without calibration).
    pub calibration: Option<CalibrationCheck>,
    /// Warnings (also printed on stderr), e.g. the calibration check's.
    pub warnings: Vec<String>,
    /// One entry per point (one without a sweep).
    pub points: Vec<PointSummary>,
}

fn ci(k: u64, n: u64, confidence: f64) -> Result<Option<[f64; 2]>, AppError> {
    if n == 0 {
        return Ok(None);
    }
    let i = clopper_pearson(k, n, confidence)?;
    Ok(Some([i.low, i.high]))
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Statistics of test `t` (layout index) of `rows` under the nominal or calibrated threshold, with
/// intervals at `confidence` (the `*_ci95` fields then hold intervals at that level).
pub fn threshold_stats(
    rows: &[&RunRow],
    t: usize,
    calibrated: bool,
    confidence: f64,
) -> Result<ThresholdStats, AppError> {
    let mut c = TestColumns::default();
    for r in rows {
        c.push(r.kind, &r.tests[t]);
    }
    column_stats(&c, calibrated, confidence)
}

/// [`threshold_stats`] of one test's columns ([`TestColumns`]): what `summary.json` reports.
pub fn column_stats(
    c: &TestColumns,
    calibrated: bool,
    confidence: f64,
) -> Result<ThresholdStats, AppError> {
    let fault = c.delays(calibrated);
    let mut delays = DelayStats::default();
    let pair = |i: fdi_tests::metrics::Interval| [i.low, i.high];
    let mut detected = 0u64;
    for &d in fault {
        if d.is_finite() {
            detected += 1;
            delays.push(d);
        }
    }
    let per_run: Vec<(f64, f64)> = c
        .alarms(calibrated)
        .iter()
        .map(|&(fa, n)| (fa as f64, n as f64))
        .collect();
    let any_fa = per_run.iter().filter(|(e, _)| *e > 0.0).count() as u64;
    let pooled = rate_over_runs_checked(&per_run, confidence)?;
    let n_null = per_run.len() as u64;
    let dsum = delays.summary(confidence, 1.0)?;
    Ok(ThresholdStats {
        detection_rate: (!fault.is_empty()).then(|| detected as f64 / fault.len() as f64),
        detection_rate_ci95: ci(detected, fault.len() as u64, confidence)?,
        detected_runs: detected,
        fault_runs: fault.len() as u64,
        false_alarm_rate: Num(pooled.map(|p| p.rate).unwrap_or(f64::NAN)),
        false_alarm_rate_ci95: pooled.and_then(|p| p.interval).map(|i| [i.low, i.high]),
        p_false_alarm_per_run: (n_null > 0).then(|| any_fa as f64 / n_null as f64),
        p_false_alarm_per_run_ci95: ci(any_fa, n_null, confidence)?,
        null_runs: n_null,
        delay_mean_s: delays.mean().and_then(finite),
        delay_mean_ci95: dsum.and_then(|d| d.mean_interval).map(pair),
        delay_median_s: delays.quantile(0.5)?.and_then(finite),
        delay_median_ci95: dsum.and_then(|d| d.median_interval).map(pair),
        delay_p90_s: delays.quantile(0.9)?.and_then(finite),
    })
}

fn mean_std(v: impl Iterator<Item = f64>) -> MeanStd {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return MeanStd {
            mean: None,
            std: None,
            n: 0,
        };
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.len() > 1)
        .then(|| (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0)).sqrt());
    MeanStd {
        mean: finite(mean),
        std: std.and_then(finite),
        n: v.len() as u64,
    }
}

/// The ROC of one test from its per-run largest scores.
pub fn roc(c: &TestColumns) -> Vec<(f64, f64)> {
    roc_points(&c.fault_score, &c.null_score)
}

/// The AUC of one test from its per-run largest scores, with its DeLong interval.
pub fn auc(c: &TestColumns, confidence: f64) -> Result<Option<AucSummary>, AppError> {
    let a = auc_delong(&c.fault_score, &c.null_score, confidence)?;
    Ok(a.map(|a| AucSummary {
        value: a.auc,
        ci95: [a.interval.low, a.interval.high],
        variance: a.variance,
        fault_runs: a.fault_runs,
        null_runs: a.null_runs,
    }))
}

/// The calibration check of a study: `None` when it was not calibrated.
pub fn calibration_check(
    meta: &StudyMeta,
    cols: &Columns,
) -> Result<Option<CalibrationCheck>, AppError> {
    let calibrated = meta
        .thresholds
        .iter()
        .any(|t| t.values().any(|v| v.is_some()));
    if !calibrated {
        return Ok(None);
    }
    let file: ScenarioFile = serde_json::from_value(meta.scenario.clone()).map_err(|e| {
        AppError::Internal(format!(
            "the study's scenario document does not read back: {e}"
        ))
    })?;
    let t = &file.tests;
    let runs = u64::from(t.calibration_runs);
    // Monitored samples of a fault-free run (calibration runs have the null runs' length).
    let per_run = cols.first_null_samples.map(|s| s.max(1)).unwrap_or(1);
    let (values, unit) = match t.calibration_target {
        CalibrationTarget::PerRun => (runs, 1),
        CalibrationTarget::PerSample => (runs.saturating_mul(per_run), per_run),
    };
    let rate = t.calibration_rate;
    let two_sided = meta.thresholds.iter().any(|m| {
        m.values()
            .flatten()
            .any(|r| r.lower.0.is_finite() && r.upper.0.is_finite())
    });
    let tail = if two_sided { 0.5 * rate } else { rate };
    let res = quantile_resolution(values, tail, CALIBRATION_WARN_RELATIVE_SD)?;
    let mut runs_needed = BTreeMap::new();
    for r in CALIBRATION_PRECISIONS {
        let need = quantile_resolution(values, tail, r)?.needed;
        runs_needed.insert(format!("{}%", (r * 100.0).round()), need.div_ceil(unit));
    }
    let warning = (res.relative_sd > CALIBRATION_WARN_RELATIVE_SD).then(|| {
        let what = match t.calibration_target {
            CalibrationTarget::PerRun => "per-run false-alarm target",
            CalibrationTarget::PerSample => "per-sample false-alarm target",
        };
        let need = |k: &str| runs_needed.get(k).copied().unwrap_or(0);
        let split = if two_sided {
            format!(" (split {tail} per side of a two-sided region)")
        } else {
            String::new()
        };
        format!(
            "tests.calibration_runs = {runs} cannot resolve the {what} tests.calibration_rate = \
             {rate}{split}: about {:.1} of {values} calibration values lie beyond a threshold, so \
             the false-alarm rate it achieves is uncertain by ±{:.0} % (relative standard \
             deviation); {} calibration runs give ±25 %, {} give ±10 %",
            res.expected_beyond,
            100.0 * res.relative_sd,
            need("25%"),
            need("10%"),
        )
    });
    Ok(Some(CalibrationCheck {
        target: t.calibration_target.name().to_string(),
        rate,
        runs,
        values,
        tail,
        expected_beyond: res.expected_beyond,
        relative_sd: res.relative_sd,
        runs_needed,
        warning,
    }))
}

fn point_summary(
    meta: &StudyMeta,
    layout: &Layout,
    p: usize,
    c: &PointColumns,
) -> Result<PointSummary, AppError> {
    let has_cal = meta
        .thresholds
        .get(p)
        .is_some_and(|t| t.values().any(|v| v.is_some()));
    let mut tests = BTreeMap::new();
    for (tc, name) in c.tests.iter().zip(&layout.tests) {
        tests.insert(
            name.clone(),
            TestStudy {
                nominal: column_stats(tc, false, 0.95)?,
                calibrated: if has_cal {
                    Some(column_stats(tc, true, 0.95)?)
                } else {
                    None
                },
                roc: roc(tc).into_iter().map(|(a, b)| [a, b]).collect(),
                auc: auc(tc, 0.95)?,
            },
        );
    }
    let mut before = BTreeMap::new();
    let mut after = BTreeMap::new();
    let mut ratio = BTreeMap::new();
    for (i, name) in layout.model.iter().enumerate() {
        before.insert(name.clone(), mean_std(c.model_before[i].iter().copied()));
        after.insert(name.clone(), mean_std(c.model_after[i].iter().copied()));
    }
    for (i, name) in layout.physical.iter().enumerate() {
        let (b, a) = (&c.physical_before[i], &c.physical_after[i]);
        before.insert(name.clone(), mean_std(b.iter().copied()));
        after.insert(name.clone(), mean_std(a.iter().copied()));
        ratio.insert(name.clone(), mean_std(a.iter().zip(b).map(|(a, b)| a / b)));
    }
    Ok(PointSummary {
        values: meta.point_values[p].clone(),
        tests,
        estimates: Estimates {
            before,
            after,
            physical_ratio: ratio,
        },
        thresholds: meta.thresholds.get(p).cloned().unwrap_or_default(),
        residual_diagnostics: diagnostics_study(meta, c)?,
        overflows: c.overflows,
        runs_with_overflows: c.runs_with_overflows,
    })
}

/// The study's summary.
pub fn summary(study: &Study) -> Result<StudySummary, AppError> {
    let cols = Columns::of(&study.layout, study.meta.point_values.len(), &study.rows)?;
    summary_of(&study.meta, &study.layout, &cols)
}

/// The summary of a study from its columns ([`Columns`], filled from the rows in study order):
/// what [`summary`] computes, for callers that stream the rows (`fdi merge`).
pub fn summary_of(
    m: &StudyMeta,
    layout: &Layout,
    cols: &Columns,
) -> Result<StudySummary, AppError> {
    if cols.points.len() != m.point_values.len() {
        return Err(AppError::Internal(format!(
            "{} points of columns for a study of {}",
            cols.points.len(),
            m.point_values.len()
        )));
    }
    let calibration = calibration_check(m, cols)?;
    let warnings = calibration
        .as_ref()
        .and_then(|c| c.warning.clone())
        .into_iter()
        .collect();
    Ok(StudySummary {
        schema_version: STUDY_SCHEMA_VERSION,
        fdi_version: m.fdi_version.clone(),
        scenario: m.scenario.clone(),
        runs: m.runs,
        seed: m.seed,
        engine: m.engine.clone(),
        conventions: Conventions::default(),
        sweep_keys: layout.keys.clone(),
        calibration,
        warnings,
        points: cols
            .points
            .iter()
            .enumerate()
            .map(|(p, c)| point_summary(m, layout, p, c))
            .collect::<Result<_, _>>()?,
    })
}
