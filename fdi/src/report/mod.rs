//! What a single run reports: the typed `summary.json` ([`RunSummary`]), the terminal table and the
//! figures ([`figures`]).
//!
//! Every float is written with its shortest round-trip representation (serde_json's `ryu`), and the
//! crate enables serde_json's `float_roundtrip`, so reading a summary back gives the same bits.
//! Non-finite values are written as `null` and read back as NaN.

pub mod diagnostics;
pub mod figures;
pub mod identifiability;
pub mod segment;
pub mod validation;

pub use identifiability::Identifiability;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use fdi_tests::isolate::{IsolationConfig, IsolationRule, PhysicalEstimate, isolate};
use fdi_tests::metrics::RunOutcome;
use fdi_traits::{Bounds, GuardCounters};

/// Version of the `summary.json` layout of a run (2: plug-in registry, typed; 3: the
/// `residual_diagnostics` block, `estimator_counters.overflows`, `detected` is `null` without a
/// fault, `calibration_segment` and `validation` of recorded runs).
pub const RUN_SCHEMA_VERSION: u32 = 3;

/// The paper's reported relative change of a1 and b0 (= 1 − 1/1.9).
pub const PAPER_RELATIVE_CHANGE: f64 = 0.47;

/// serde for f64 values that may be NaN or infinite: written as `null`, read back as NaN.
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `null` for a non-finite value.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    /// Reads `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// A finite f64 or NaN (written as `null`). Equal when the bits are equal or both are NaN, so a
/// value read back from JSON equals the one written (a missing bound stays "missing").
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Num(#[serde(with = "nan_as_null")] pub f64);

impl PartialEq for Num {
    fn eq(&self, other: &Num) -> bool {
        self.0.to_bits() == other.0.to_bits() || (self.0.is_nan() && other.0.is_nan())
    }
}

/// Named values, by name (sorted).
pub type Named = BTreeMap<String, Num>;

fn named(names: &[impl AsRef<str>], values: &[f64]) -> Named {
    names
        .iter()
        .zip(values)
        .map(|(n, v)| (n.as_ref().to_string(), Num(*v)))
        .collect()
}

/// An acceptance region.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// Lower bound (`null`: none).
    pub lower: Num,
    /// Upper bound (`null`: none).
    pub upper: Num,
}

impl From<Bounds> for Region {
    fn from(b: Bounds) -> Self {
        Region {
            lower: Num(b.lower),
            upper: Num(b.upper),
        }
    }
}

/// Model parameters: before the fault, at the end, and where known the truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelReport {
    /// Names (structure order).
    pub names: Vec<String>,
    /// Units, from the structure and the plant's signals.
    pub units: Vec<String>,
    /// Means over the window ending at the fault (or at the end of the reference window).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub before: Option<Named>,
    /// Means over the last window.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub after: Option<Named>,
    /// 1 − after/before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relative_change: Option<Named>,
    /// True values before the fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub true_before: Option<Named>,
    /// True values after the fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub true_after: Option<Named>,
    /// True 1 − after/before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub true_relative_change: Option<Named>,
}

/// Physical parameters through the plant's map (SPEC 6) and the isolation decision.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhysicalReport {
    /// Names (the map's order).
    pub names: Vec<String>,
    /// From the mean θ̂ before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub before: Option<Named>,
    /// Why there is no `before`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub before_error: Option<String>,
    /// From the mean θ̂ after.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub after: Option<Named>,
    /// Why there is no `after`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub after_error: Option<String>,
    /// after/before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio: Option<Named>,
}

/// One residual test's result in one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestReport {
    /// Nominal acceptance region (from α), as last seen.
    pub threshold_nominal: Option<Region>,
    /// Per-sample false-alarm rate before the fault (nominal threshold).
    pub false_alarm_rate: Num,
    /// False alarms before the fault.
    pub false_alarms: u64,
    /// Monitored decisions before the fault.
    pub monitored_samples_before_fault: u64,
    /// Delay of the first alarm within the horizon after the fault, s.
    pub first_alarm_after_fault_s: Option<f64>,
    /// An alarm within the horizon after the fault (`null`: no fault, nothing to detect; then
    /// `false_alarm_rate` is the alarm rate over the whole monitored part).
    pub detected: Option<bool>,
    /// The calibrated region.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threshold_calibrated: Option<Region>,
    /// Per-sample false-alarm rate with the calibrated threshold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub false_alarm_rate_calibrated: Option<Num>,
    /// Delay with the calibrated threshold, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_alarm_after_fault_s_calibrated: Option<Option<f64>>,
    /// Detection with the calibrated threshold (absent without a calibration or without a fault).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detected_calibrated: Option<bool>,
}

/// How the calibrated thresholds were obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// `per_sample` | `per_run`.
    pub target: String,
    /// Target rate.
    pub rate: f64,
    /// Fault-free calibration runs.
    pub runs: u32,
}

/// Which plug-ins ran.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PluginsUsed {
    /// Plant.
    pub plant: String,
    /// Model structure.
    pub structure: String,
    /// Estimator.
    pub estimator: String,
    /// Operator form.
    pub form: String,
    /// Detector scalar.
    pub scalar: String,
}

/// `summary.json` of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Layout version ([`RUN_SCHEMA_VERSION`]).
    pub schema_version: u32,
    /// fdi's version.
    pub fdi_version: String,
    /// Which plug-ins ran.
    pub plugins: PluginsUsed,
    /// Number of samples.
    pub samples: u64,
    /// Sampling period, s.
    pub dt: f64,
    /// The first faulty sample's time, s (`null`: no fault).
    pub fault_time_s: Option<f64>,
    /// Model parameters.
    pub model: ModelReport,
    /// Physical parameters.
    pub physical: PhysicalReport,
    /// Physical parameters isolated by the band rule (`fdi_tests::isolate`).
    pub isolated: Vec<String>,
    /// Why isolation could not run, if it could not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub isolation_error: Option<String>,
    /// The isolation band.
    pub isolation_band: f64,
    /// Per residual test (bank names).
    pub tests: BTreeMap<String, TestReport>,
    /// The calibration, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationReport>,
    /// Recorded data: the thresholds from a fault-free segment and their held-out check
    /// (`fdi estimate --calibrate-on`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_segment: Option<segment::SegmentReport>,
    /// Recorded data: the identified model's fit on a held-out segment (`--validate-on`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<validation::ValidationReport>,
    /// The estimator's guard counters.
    pub estimator_counters: Counters,
    /// Samples marked missing.
    pub missing_samples: u64,
    /// Excitation and information in the "before" and "after" windows
    /// ([`identifiability`]); without it nothing is isolated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identifiability: Option<Identifiability>,
    /// Whether the residual tests' assumptions hold on the fault-free monitored residual
    /// ([`diagnostics`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_diagnostics: Option<diagnostics::DiagnosticsReport>,
    /// The scenario document that produced the run.
    pub scenario: serde_json::Value,
}

/// The estimator's guard counters ([`GuardCounters`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Successful updates.
    pub updates: u64,
    /// Updates refused because φ or y was not finite.
    pub rejected_non_finite: u64,
    /// Detected losses of positive definiteness.
    pub pd_losses: u64,
    /// Repairs after such a loss.
    pub pd_repairs: u64,
    /// Covariance resets.
    pub covariance_resets: u64,
    /// Bound activations.
    pub bound_activations: u64,
    /// Fixed-point saturations in the detector chain (0 for floating point).
    pub overflows: u64,
    /// Restarts of the auxiliary model of `iv` with `instruments = "auxiliary"` (written only
    /// when non-zero).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub auxiliary_restarts: u64,
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

impl From<GuardCounters> for Counters {
    fn from(c: GuardCounters) -> Self {
        Counters {
            updates: c.updates,
            rejected_non_finite: c.rejected_non_finite,
            pd_losses: c.pd_losses,
            pd_repairs: c.pd_repairs,
            covariance_resets: c.covariance_resets,
            bound_activations: c.bound_activations,
            overflows: c.overflows,
            auxiliary_restarts: c.auxiliary_restarts,
        }
    }
}

/// What a run measured, before it becomes a [`RunSummary`].
#[derive(Clone, Debug)]
pub struct RunFacts {
    /// Names of the model parameters.
    pub model_names: Vec<String>,
    /// Their units.
    pub model_units: Vec<String>,
    /// Names of the physical parameters.
    pub physical_names: &'static [&'static str],
    /// Mean model parameters before / after.
    pub model_means: (Option<Vec<f64>>, Option<Vec<f64>>),
    /// True model before / after.
    pub model_true: Option<(Vec<f64>, Vec<f64>)>,
    /// Physical parameters before / after.
    pub physical: (Result<Vec<f64>, String>, Result<Vec<f64>, String>),
    /// Per nominal test: name, nominal region, calibrated region, outcome (nominal, calibrated).
    pub tests: Vec<TestFacts>,
    /// Fault sample.
    pub fault_sample: Option<u64>,
    /// Samples in the run.
    pub samples: u64,
    /// dt.
    pub dt: f64,
    /// The identifiability diagnostics of the windows.
    pub identifiability: Option<Identifiability>,
}

/// One test's facts.
#[derive(Clone, Debug)]
pub struct TestFacts {
    /// Bank name.
    pub name: String,
    /// Nominal region as last seen.
    pub nominal: Option<Bounds>,
    /// Calibrated region.
    pub calibrated: Option<Bounds>,
    /// Scored under the nominal threshold.
    pub outcome: RunOutcome,
    /// Scored under the calibrated threshold.
    pub outcome_calibrated: Option<RunOutcome>,
}

fn rate(o: &RunOutcome) -> f64 {
    if o.trials == 0 {
        f64::NAN
    } else {
        o.false_alarms as f64 / o.trials as f64
    }
}

fn delay(o: &RunOutcome, fault: Option<u64>, dt: f64) -> Option<f64> {
    match (o.detection_delay, fault) {
        (Some(d), Some(_)) => Some(d as f64 * dt),
        _ => None,
    }
}

impl RunSummary {
    /// Assembles the summary; isolation by the band rule of `fdi_tests::isolate`.
    pub fn new(
        facts: &RunFacts,
        band: f64,
        plugins: PluginsUsed,
        calibration: Option<CalibrationReport>,
        counters: GuardCounters,
        missing: u64,
        scenario: serde_json::Value,
    ) -> RunSummary {
        let f = facts;
        let names = &f.model_names;
        let (mb, ma) = &f.model_means;
        let rel = match (mb, ma) {
            (Some(b), Some(a)) => Some(
                a.iter()
                    .zip(b)
                    .map(|(a, b)| 1.0 - a / b)
                    .collect::<Vec<_>>(),
            ),
            _ => None,
        };
        let model = ModelReport {
            names: names.clone(),
            units: f.model_units.clone(),
            before: mb.as_ref().map(|v| named(names, v)),
            after: ma.as_ref().map(|v| named(names, v)),
            relative_change: rel.as_ref().map(|v| named(names, v)),
            true_before: f.model_true.as_ref().map(|(b, _)| named(names, b)),
            true_after: f.model_true.as_ref().map(|(_, a)| named(names, a)),
            true_relative_change: f.model_true.as_ref().map(|(b, a)| {
                let r: Vec<f64> = a.iter().zip(b).map(|(a, b)| 1.0 - a / b).collect();
                named(names, &r)
            }),
        };
        let pn = f.physical_names;
        let (pb, pa) = &f.physical;
        let ratio = match (pb, pa) {
            (Ok(b), Ok(a)) => Some(a.iter().zip(b).map(|(a, b)| a / b).collect::<Vec<_>>()),
            _ => None,
        };
        let physical = PhysicalReport {
            names: pn.iter().map(|s| s.to_string()).collect(),
            before: pb.as_ref().ok().map(|v| named(pn, v)),
            before_error: pb.as_ref().err().cloned(),
            after: pa.as_ref().ok().map(|v| named(pn, v)),
            after_error: pa.as_ref().err().cloned(),
            ratio: ratio.as_ref().map(|v| named(pn, v)),
        };
        let unidentifiable = f
            .identifiability
            .as_ref()
            .and_then(|i| i.reason.clone())
            .map(|r| format!("not identifiable, nothing isolated: {r}"));
        let (isolated, isolation_error) = match (pb, pa) {
            _ if unidentifiable.is_some() => (Vec::new(), unidentifiable),
            (Ok(b), Ok(a)) if !pn.is_empty() => {
                let est = |v: &Vec<f64>| PhysicalEstimate {
                    names: pn,
                    values: v.clone(),
                    covariance: None,
                };
                let cfg = IsolationConfig {
                    rule: IsolationRule::Band(band),
                    ..IsolationConfig::default()
                };
                match isolate(&est(b), &est(a), &cfg) {
                    Ok(iso) => (
                        iso.flagged_names().iter().map(|s| s.to_string()).collect(),
                        None,
                    ),
                    Err(e) => (Vec::new(), Some(e.to_string())),
                }
            }
            (Err(e), _) | (_, Err(e)) => (Vec::new(), Some(e.clone())),
            _ => (Vec::new(), None),
        };
        let fault = f.fault_sample;
        let tests = f
            .tests
            .iter()
            .map(|t| {
                let o = &t.outcome;
                let c = t
                    .outcome_calibrated
                    .as_ref()
                    .filter(|_| t.calibrated.is_some());
                (
                    t.name.clone(),
                    TestReport {
                        threshold_nominal: t.nominal.map(Region::from),
                        false_alarm_rate: Num(rate(o)),
                        false_alarms: o.false_alarms,
                        monitored_samples_before_fault: o.trials,
                        first_alarm_after_fault_s: delay(o, fault, f.dt),
                        detected: fault.map(|_| o.detection_delay.is_some()),
                        threshold_calibrated: t.calibrated.map(Region::from),
                        false_alarm_rate_calibrated: c.map(|c| Num(rate(c))),
                        first_alarm_after_fault_s_calibrated: c.map(|c| delay(c, fault, f.dt)),
                        detected_calibrated: c
                            .filter(|_| fault.is_some())
                            .map(|c| c.detection_delay.is_some()),
                    },
                )
            })
            .collect();
        RunSummary {
            schema_version: RUN_SCHEMA_VERSION,
            fdi_version: env!("CARGO_PKG_VERSION").to_string(),
            plugins,
            samples: f.samples,
            dt: f.dt,
            fault_time_s: fault.map(|k| k as f64 * f.dt),
            model,
            physical,
            isolated,
            isolation_error,
            isolation_band: band,
            tests,
            calibration,
            calibration_segment: None,
            validation: None,
            estimator_counters: counters.into(),
            missing_samples: missing,
            identifiability: f.identifiability.clone(),
            residual_diagnostics: None,
            scenario,
        }
    }

    /// Named values in structure order.
    fn ordered(&self, v: &Named, names: &[String]) -> Vec<f64> {
        names
            .iter()
            .map(|n| v.get(n).map(|x| x.0).unwrap_or(f64::NAN))
            .collect()
    }

    /// Physical ratios after/before, in map order.
    pub fn physical_ratio(&self) -> Option<Vec<f64>> {
        self.physical
            .ratio
            .as_ref()
            .map(|r| self.ordered(r, &self.physical.names))
    }

    /// Relative change 1 − after/before of each model parameter, structure order.
    pub fn relative_change(&self) -> Option<Vec<f64>> {
        self.model
            .relative_change
            .as_ref()
            .map(|r| self.ordered(r, &self.model.names))
    }

    /// The short terminal table: relative changes against the paper's 0.47, isolation, detection.
    pub fn table(&self) -> String {
        let mut s = String::new();
        if let (Some(r), Some(b), Some(a)) = (
            self.relative_change(),
            self.model.before.as_ref(),
            self.model.after.as_ref(),
        ) {
            let (b, a) = (
                self.ordered(b, &self.model.names),
                self.ordered(a, &self.model.names),
            );
            s.push_str("parameter   before          after           1-after/before   paper\n");
            let paper_fault = self.plugins.plant == "mlv" && self.plugins.structure == "paper2";
            for (i, n) in self.model.names.iter().enumerate() {
                let paper = match n.as_str() {
                    "a1" | "b0" if paper_fault => format!("{PAPER_RELATIVE_CHANGE:.2}"),
                    _ => "-".into(),
                };
                s.push_str(&format!(
                    "{n:<10}  {:<14.6e}  {:<14.6e}  {:>15.4}   {paper}\n",
                    b[i], a[i], r[i]
                ));
            }
        }
        if let Some(r) = self.physical_ratio() {
            s.push_str("\nphysical    ratio after/before\n");
            for (n, r) in self.physical.names.iter().zip(r) {
                s.push_str(&format!("{n:<10}  {r:.4}\n"));
            }
            s.push_str(&format!(
                "isolated (|ratio - 1| > {}): {:?}\n",
                self.isolation_band, self.isolated
            ));
            if let Some(e) = &self.isolation_error {
                s.push_str(&format!("isolation: {e}\n"));
            }
        }
        if !self.tests.is_empty() {
            let fa = |v: f64| {
                if v.is_finite() {
                    format!("{v:.4}")
                } else {
                    "no samples".into()
                }
            };
            if self.fault_time_s.is_none() {
                // No fault marked: every monitored sample is a trial, and there is no delay.
                s.push_str("\nno fault marked: alarm rates over the monitored part (from tests.reference_end to the end)\n");
                s.push_str("test        samples   alarm rate (nominal)  alarm rate (calibrated)\n");
                for (name, t) in &self.tests {
                    let cal = t
                        .false_alarm_rate_calibrated
                        .map(|r| fa(r.0))
                        .unwrap_or_else(|| "-".into());
                    s.push_str(&format!(
                        "{:<10}  {:<8}  {:<20}  {}\n",
                        name,
                        t.monitored_samples_before_fault,
                        fa(t.false_alarm_rate.0),
                        cal
                    ));
                }
            } else {
                s.push_str("\ntest        FA rate (nominal)  delay s (nominal)  FA rate (calibrated)  delay s (calibrated)\n");
                let d = |v: Option<f64>| match v {
                    Some(x) => format!("{x:.4}"),
                    None => "not detected".into(),
                };
                for (name, t) in &self.tests {
                    let cal = match (
                        t.false_alarm_rate_calibrated,
                        t.first_alarm_after_fault_s_calibrated,
                    ) {
                        (Some(r), Some(dl)) => (fa(r.0), d(dl)),
                        _ => ("-".into(), "-".into()),
                    };
                    s.push_str(&format!(
                        "{:<10}  {:<17}  {:<17}  {:<20}  {}\n",
                        name,
                        fa(t.false_alarm_rate.0),
                        d(t.first_alarm_after_fault_s),
                        cal.0,
                        cal.1
                    ));
                }
            }
        }
        if let Some(seg) = &self.calibration_segment {
            s.push_str(&seg.table());
        }
        if let Some(v) = &self.validation {
            s.push_str(&v.table());
        }
        s
    }
}
