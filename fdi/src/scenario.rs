//! Scenario files: what one experiment is, as TOML (SPEC 7) — the raw form, before resolution.
//!
//! The application owns a few sections (`[run]`, `[noise]`, `[excitation]`, `[fault]`, `[tests]`'s
//! common keys, `[report]`, `[sweep]`); everything a plug-in owns lives in the plug-in's own table,
//! chosen by a `kind` key:
//!
//! ```toml
//! [plant]
//! kind = "mlv"                 # a registered plant
//! [plant.mlv]                  # the MLV's own table
//! variant = "paper"
//!
//! [structure]
//! kind = "paper2"
//! [estimator]
//! kind = "rls"
//! form = "delta"
//! [estimator.rls.forgetting]
//! lambda = 5.0
//!
//! [fault]
//! onset = 1.5                  # default onset of every event
//! [fault.R]                    # a parameter fault: the plant's parameter R
//! factor = 1.9
//!
//! [tests]
//! enabled = ["chi2", "student"]
//! [tests.chi2]                 # the χ² test's own knobs
//! window = 100
//! ```
//!
//! Every key is optional; `fdi scenario --print-default` prints the defaults with comments and
//! `fdi plugins` lists every registered plug-in's table. Syntax errors and unknown or mistyped keys
//! name the file, the line and the dotted key; a key of the first scenario format names its
//! replacement. Values are validated once, by [`crate::experiment::Experiment::resolve`].

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::engine::{FormName, ScalarName};
use crate::error::AppError;

/// A scenario file as written: the TOML document and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The document.
    pub doc: toml::Table,
    /// The source text (for line numbers in messages); empty for documents built in code.
    pub text: String,
    /// The file name (or another origin, e.g. `default scenario`).
    pub origin: String,
}

/// The typed view of a scenario document.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioFile {
    /// `[run]`: sampling period, length, seed.
    pub run: RunSection,
    /// `[plant]`: the simulated plant (`kind`) and the plug-ins' tables.
    pub plant: KindSection,
    /// `[structure]`: the identification model structure.
    pub structure: KindSection,
    /// `[estimator]`: the recursive estimator, its form and word length.
    pub estimator: EstimatorSection,
    /// `[fault]`: the fault events.
    pub fault: FaultSection,
    /// `[noise]`: measurement noise.
    pub noise: NoiseSection,
    /// `[excitation]`: the excitation signal w(k).
    pub excitation: ExcitationSection,
    /// `[tests]`: residual tests, reference window, calibration.
    pub tests: TestsSection,
    /// `[report]`: estimate windows and the isolation band.
    pub report: ReportSection,
    /// `[sweep]`: swept keys of a Monte Carlo study.
    pub sweep: Option<SweepSection>,
}

/// `[run]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSection {
    /// Sampling period T, s.
    pub dt: f64,
    /// Run length, s.
    pub duration: f64,
    /// Master seed (Monte Carlo run seeds derive from it).
    pub seed: u64,
}

impl Default for RunSection {
    fn default() -> Self {
        RunSection {
            dt: 1e-4,
            duration: 3.0,
            seed: 1,
        }
    }
}

/// A section that picks a plug-in by `kind` and holds plug-in tables by name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KindSection {
    /// The chosen plug-in (empty: the default — `mlv` for the plant, the plant's own structure).
    #[serde(default)]
    pub kind: String,
    /// Plug-in tables, by plug-in name (only the chosen one is read).
    #[serde(flatten)]
    pub tables: BTreeMap<String, toml::Table>,
}

/// `[estimator]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimatorSection {
    /// The chosen estimator plug-in.
    #[serde(default = "default_estimator")]
    pub kind: String,
    /// Operator form of the filters and the estimator.
    #[serde(default = "default_form")]
    pub form: FormName,
    /// The detector's word length.
    #[serde(default = "default_scalar")]
    pub scalar: ScalarName,
    /// Estimator tables by plug-in name.
    #[serde(flatten)]
    pub tables: BTreeMap<String, toml::Table>,
}

fn default_estimator() -> String {
    "rls".into()
}
fn default_form() -> FormName {
    FormName::Delta
}
fn default_scalar() -> ScalarName {
    ScalarName::F64
}

impl Default for EstimatorSection {
    fn default() -> Self {
        EstimatorSection {
            kind: default_estimator(),
            form: default_form(),
            scalar: default_scalar(),
            tables: BTreeMap::new(),
        }
    }
}

/// Fault shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeName {
    /// Full size from the onset.
    Step,
    /// Linear growth over `duration` s.
    Ramp,
    /// On for `on` s, off for `off` s, repeating.
    Intermittent,
}

/// `[fault]`: defaults for the events, and the events by name (absent: the paper's fault, see
/// [`FaultSection::default`]): a plant parameter
/// (`[fault.R] factor = 1.9`) or a sensor fault (`[fault.sensor_bias] value = …`,
/// `[fault.sensor_drift] rate = …`, `[fault.sensor_stuck]`, `[fault.sensor_dropout]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultSection {
    /// Default onset of every event, s.
    #[serde(default = "default_onset")]
    pub onset: f64,
    /// Default shape of every event.
    #[serde(default = "default_shape")]
    pub shape: ShapeName,
    /// Default ramp duration, s.
    #[serde(default = "default_ramp")]
    pub duration: f64,
    /// Default intermittent on-time, s.
    #[serde(default = "default_on")]
    pub on: f64,
    /// Default intermittent off-time, s.
    #[serde(default = "default_on")]
    pub off: f64,
    /// The events, by parameter or sensor-fault name.
    #[serde(flatten)]
    pub events: BTreeMap<String, EventTable>,
}

fn default_onset() -> f64 {
    1.5
}
fn default_shape() -> ShapeName {
    ShapeName::Step
}
fn default_ramp() -> f64 {
    0.1
}
fn default_on() -> f64 {
    0.05
}

impl Default for FaultSection {
    /// Without a `[fault]` table: the paper's fault, R and L0 × 1.9 from 1.5 s (SPEC 7). A `[fault]`
    /// table lists every event itself (none: a fault-free run).
    fn default() -> Self {
        let factor = |f: f64| EventTable {
            factor: Some(f),
            ..EventTable::default()
        };
        FaultSection {
            onset: default_onset(),
            shape: default_shape(),
            duration: default_ramp(),
            on: default_on(),
            off: default_on(),
            events: BTreeMap::from([
                ("L0".to_string(), factor(1.9)),
                ("R".to_string(), factor(1.9)),
            ]),
        }
    }
}

/// One fault event's table; unset keys take the `[fault]` defaults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EventTable {
    /// Parameter faults: the factor at full size (1 = no fault).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub factor: Option<f64>,
    /// `sensor_bias`: the bias at full size (output units).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// `sensor_drift`: the drift rate (output units per s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// Onset, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onset: Option<f64>,
    /// Shape.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeName>,
    /// Ramp duration, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Intermittent on-time, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub on: Option<f64>,
    /// Intermittent off-time, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub off: Option<f64>,
}

/// `[noise]`: the measurement path (fdi-plants' `noise` module; docs/scenario-format.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseSection {
    /// Standard deviation of the Gaussian noise on the measured output (output units); with `ar` /
    /// `ma` the **stationary** standard deviation of the coloured noise. 0 gives a deterministic run.
    pub std: f64,
    /// AR coefficients a1 … ap (a number is an AR(1): `ar = 0.8` ≡ `ar = [0.8]`, so it sweeps).
    #[serde(
        deserialize_with = "one_or_many",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub ar: Vec<f64>,
    /// MA coefficients m1 … mq (a number is an MA(1)).
    #[serde(
        deserialize_with = "one_or_many",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub ma: Vec<f64>,
    /// ADC resolution, bits (with `adc_range`; a whole number, also written as a float by a sweep).
    #[serde(
        deserialize_with = "whole_bits",
        skip_serializing_if = "Option::is_none"
    )]
    pub adc_bits: Option<u32>,
    /// ADC input range [lo, hi] (output units; with `adc_bits`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adc_range: Option<[f64; 2]>,
    /// `[noise.variance_drift]`: a slow variation of the noise variance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variance_drift: Option<VarianceDriftSection>,
}

impl Default for NoiseSection {
    fn default() -> Self {
        NoiseSection {
            std: 1e-6,
            ar: Vec::new(),
            ma: Vec::new(),
            adc_bits: None,
            adc_range: None,
            variance_drift: None,
        }
    }
}

/// `[noise.variance_drift]`: σ²(t) = σ²·(1 + amount·w(t)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VarianceDriftSection {
    /// `sine` (w = sin 2πt/period) | `linear` (w from −1 at t = 0 to +1 at t = period).
    pub shape: fdi_plants::noise::DriftShape,
    /// Relative variance change in [0, 1) (0.3: ±30 %).
    pub amount: f64,
    /// Sine period or ramp duration, s (default: the run's duration).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
}

impl Default for VarianceDriftSection {
    fn default() -> Self {
        VarianceDriftSection {
            shape: fdi_plants::noise::DriftShape::Sine,
            amount: 0.3,
            period: None,
        }
    }
}

/// A whole number of bits, given as an integer or as a float with no fractional part.
fn whole_bits<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
    let x = f64::deserialize(d)?;
    if x.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&x) {
        Ok(Some(x as u32))
    } else {
        Err(serde::de::Error::custom(format!(
            "the number of ADC bits must be a whole number ≥ 0, got {x}"
        )))
    }
}

/// A number or an array of numbers.
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(f64),
        Many(Vec<f64>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(x) => vec![x],
        OneOrMany::Many(v) => v,
    })
}

impl NoiseSection {
    /// The plants' noise model of this section, validated; `duration` is the run length (the drift's
    /// default period). Errors name the key under `noise.`.
    pub fn model(&self, duration: f64) -> Result<fdi_plants::NoiseModel, (String, String)> {
        let adc = match (self.adc_bits, self.adc_range) {
            (None, None) => None,
            (Some(bits), Some(range)) => Some(fdi_plants::noise::Adc { bits, range }),
            (Some(_), None) => {
                return Err((
                    "noise.adc_range".into(),
                    "is required with noise.adc_bits: the ADC's input range [lo, hi] in output units"
                        .into(),
                ));
            }
            (None, Some(_)) => {
                return Err((
                    "noise.adc_bits".into(),
                    "is required with noise.adc_range: the ADC's resolution in bits".into(),
                ));
            }
        };
        let m = fdi_plants::NoiseModel {
            ar: self.ar.clone(),
            ma: self.ma.clone(),
            adc,
            variance_drift: self.variance_drift.as_ref().map(|d| {
                fdi_plants::noise::VarianceDrift {
                    shape: d.shape,
                    amount: d.amount,
                    period: d.period.unwrap_or(duration),
                }
            }),
        };
        m.validate().map_err(|e| match e {
            fdi_traits::FdiError::InvalidConfig { field, reason } => {
                (format!("noise.{field}"), reason)
            }
            e => ("noise".into(), e.to_string()),
        })?;
        Ok(m)
    }
}

/// Excitation kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExcitationKind {
    /// PRBS from the 10-bit LFSR of SPEC 2.3.
    Prbs,
    /// A sine of `frequency` Hz.
    Sine,
    /// A step of `amplitude` at t = 0.
    Step,
    /// White Gaussian noise of standard deviation `amplitude`.
    Noise,
}

/// `[excitation]`: the signal w(k) added to the plant's input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExcitationSection {
    /// `prbs` | `sine` | `step` | `noise`.
    pub kind: ExcitationKind,
    /// Amplitude (input units).
    pub amplitude: f64,
    /// PRBS chip period, s.
    pub chip_period: f64,
    /// Sine frequency, Hz.
    pub frequency: f64,
}

impl Default for ExcitationSection {
    fn default() -> Self {
        ExcitationSection {
            kind: ExcitationKind::Prbs,
            amplitude: 1.0,
            chip_period: 2e-3,
            frequency: 10.0,
        }
    }
}

/// Calibration targets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationTarget {
    /// Per-sample false-alarm rate = `calibration_rate`.
    PerSample,
    /// Probability of at least one false alarm per run = `calibration_rate`.
    PerRun,
}

impl CalibrationTarget {
    /// As written in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            CalibrationTarget::PerSample => "per_sample",
            CalibrationTarget::PerRun => "per_run",
        }
    }
}

/// `[tests]`: the common keys, and each enabled test's own table `[tests.<name>]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestsSection {
    /// Residual tests to run, by registered name.
    #[serde(default = "default_enabled")]
    pub enabled: Vec<String>,
    /// Start of the fault-free reference window, s.
    #[serde(default = "default_ref_start")]
    pub reference_start: f64,
    /// End of the reference window (exclusive) = start of monitoring, s.
    #[serde(default = "default_ref_end")]
    pub reference_end: f64,
    /// Detection horizon after the fault, s.
    #[serde(default = "default_horizon")]
    pub horizon: f64,
    /// Calibrate thresholds on fault-free runs.
    #[serde(default = "default_true")]
    pub calibrate: bool,
    /// Number of fault-free calibration runs.
    #[serde(default = "default_cal_runs")]
    pub calibration_runs: u32,
    /// `per_sample` | `per_run`.
    #[serde(default = "default_cal_target")]
    pub calibration_target: CalibrationTarget,
    /// Target rate of the calibration, in (0, 1) (default 0.1, the paper's ξ; each test has its
    /// own nominal α, so this is not derived from one).
    #[serde(default = "default_cal_rate")]
    pub calibration_rate: f64,
    /// Test tables by test name.
    #[serde(flatten)]
    pub tables: BTreeMap<String, toml::Table>,
}

fn default_enabled() -> Vec<String> {
    vec!["chi2".into(), "fisher".into(), "student".into()]
}
fn default_ref_start() -> f64 {
    0.5
}
fn default_ref_end() -> f64 {
    1.0
}
fn default_horizon() -> f64 {
    0.5
}
fn default_true() -> bool {
    true
}
fn default_cal_runs() -> u32 {
    10
}
fn default_cal_target() -> CalibrationTarget {
    CalibrationTarget::PerSample
}
fn default_cal_rate() -> f64 {
    0.1
}

impl Default for TestsSection {
    fn default() -> Self {
        TestsSection {
            enabled: default_enabled(),
            reference_start: default_ref_start(),
            reference_end: default_ref_end(),
            horizon: default_horizon(),
            calibrate: true,
            calibration_runs: default_cal_runs(),
            calibration_target: default_cal_target(),
            calibration_rate: default_cal_rate(),
            tables: BTreeMap::new(),
        }
    }
}

/// `[report]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReportSection {
    /// Length of the averaging windows for the estimates before the fault and at the end, s.
    pub estimate_window: f64,
    /// Isolation band: a physical parameter is isolated when |ratio − 1| > band.
    pub isolation_band: f64,
}

impl Default for ReportSection {
    fn default() -> Self {
        ReportSection {
            estimate_window: 0.2,
            isolation_band: 0.2,
        }
    }
}

/// `[sweep]`: one or two dotted keys to sweep in a Monte Carlo study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    /// Dotted key of the first swept value (e.g. `fault.R.factor`).
    pub key: String,
    /// Its values.
    pub values: Vec<f64>,
    /// Optional second key.
    #[serde(default)]
    pub key2: Option<String>,
    /// Values of the second key.
    #[serde(default)]
    pub values2: Vec<f64>,
}

/// Keys of the first scenario format, and what replaced them.
const RENAMED: &[(&str, &str)] = &[
    (
        "plant.variant",
        "`[plant] kind = \"mlv\"` with `[plant.mlv] variant = \"paper\"` (or `kind = \"dc_motor\"`)",
    ),
    ("plant.dt", "`run.dt`"),
    ("plant.nsub", "`plant.mlv.nsub`"),
    ("plant.v0_tracks", "`plant.mlv.v0_tracks`"),
    ("controller", "`[plant.mlv.controller]` (same keys)"),
    ("fault.time", "`fault.onset`"),
    (
        "fault.R_factor",
        "a parameter-fault table: `[fault.R] factor = …`",
    ),
    (
        "fault.L0_factor",
        "a parameter-fault table: `[fault.L0] factor = …`",
    ),
    (
        "fault.b_factor",
        "a parameter-fault table: `[fault.b] factor = …`",
    ),
    ("fault.ramp_duration", "`fault.duration`"),
    (
        "fault.sensor_bias",
        "a sensor-fault table: `[fault.sensor_bias] value = …`",
    ),
    (
        "fault.sensor_drift",
        "a sensor-fault table: `[fault.sensor_drift] rate = …`",
    ),
    ("noise.gap_std", "`noise.std`"),
    (
        "estimator.structure",
        "`[structure] kind = \"paper2\"` (or `full3`, `second_order`)",
    ),
    ("estimator.offset", "`structure.<kind>.offset`"),
    ("estimator.eta", "`structure.<kind>.eta`"),
    ("estimator.p0", "`structure.<kind>.p0`"),
    ("estimator.y_scale", "`structure.<kind>.y_scale`"),
    ("estimator.v_scale", "`structure.<kind>.u_scale`"),
    (
        "estimator.lambda",
        "`[estimator.rls.forgetting] lambda = …` (or `estimator.ud.lambda`)",
    ),
    ("estimator.gamma", "`estimator.rls.gamma`"),
    ("estimator.alpha", "`estimator.rls.alpha`"),
    ("tests.window", "each test's own `tests.<name>.window`"),
    ("tests.alpha", "each test's own `tests.<name>.alpha`"),
    ("tests.chi2_mode", "`tests.chi2.mode`"),
    (
        "tests.fisher_mode",
        "`tests.fisher.form` (`centred` | `mean_square`)",
    ),
    ("tests.cusum_drift", "`tests.cusum.drift`"),
    ("tests.cusum_h", "`tests.cusum.h`"),
];

impl Scenario {
    /// The default scenario (the paper's experiment).
    pub fn default_scenario() -> Scenario {
        // The embedded file is tested to parse (tests below); an empty document gives the same
        // defaults, so fall back to it rather than panic.
        Scenario::from_toml(DEFAULT_TOML, "default scenario").unwrap_or_else(|_| Scenario {
            doc: toml::Table::new(),
            text: String::new(),
            origin: "default scenario".into(),
        })
    }

    /// Parses TOML text; `origin` names the file in messages. Checks syntax, types, unknown keys and
    /// keys of the first format; values are checked when the scenario is resolved.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, AppError> {
        let doc: toml::Table = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((0, 0));
            AppError::Config {
                file: origin.to_string(),
                line,
                column,
                message: e.message().trim().to_string(),
            }
        })?;
        let sc = Scenario {
            doc,
            text: text.to_string(),
            origin: origin.to_string(),
        };
        sc.check_renamed()?;
        sc.typed()?;
        Ok(sc)
    }

    /// Reads and parses a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, AppError> {
        let text = std::fs::read_to_string(path).map_err(|e| AppError::Input {
            file: path.display().to_string(),
            message: format!("cannot read scenario file: {e}"),
        })?;
        Scenario::from_toml(&text, &path.display().to_string())
    }

    fn check_renamed(&self) -> Result<(), AppError> {
        for (old, new) in RENAMED {
            // `fault.sensor_bias` was a number; now it is an event table of the same name.
            let now_a_table = old.starts_with("fault.");
            if let Some(v) = self.get(old)
                && !(now_a_table && v.is_table())
            {
                return Err(AppError::Config {
                    file: self.origin.clone(),
                    line: self.line_of(old),
                    column: 0,
                    message: format!(
                        "key `{old}` belongs to the first scenario format; it is now {new} (see `fdi scenario --print-default`)"
                    ),
                });
            }
        }
        Ok(())
    }

    /// The typed view; type errors and unknown keys name the file, line and key.
    pub fn typed(&self) -> Result<ScenarioFile, AppError> {
        // From the source text when the document is still what it says (spans give the line);
        // from the edited document otherwise (a sweep point).
        if !self.text.is_empty()
            && toml::from_str::<toml::Table>(&self.text).is_ok_and(|d| d == self.doc)
        {
            return toml::from_str::<ScenarioFile>(&self.text).map_err(|e| {
                let (line, column) = e
                    .span()
                    .map(|s| line_col(&self.text, s.start))
                    .unwrap_or((0, 0));
                let message = e.message().trim().to_string();
                // The serde path names the key when the span does not (a table where a string
                // belongs, reported at line 1).
                let path = serde_path_to_error::deserialize::<_, ScenarioFile>(toml::Value::Table(
                    self.doc.clone(),
                ))
                .err()
                .map(|e| e.path().to_string())
                .filter(|p| p != "." && !p.is_empty());
                // A flattened table (`[fault.<event>]`) loses the path inside it.
                let path = path.map(|p| self.event_key(&p).unwrap_or(p));
                let message = match path {
                    Some(p)
                        if !message.contains(&format!("`{p}`"))
                            && key_on_line(&self.text, line).is_none() =>
                    {
                        format!("key `{p}`: {message}")
                    }
                    _ => message,
                };
                let message = match key_on_line(&self.text, line) {
                    // Unknown-field messages already name the key; type errors do not.
                    Some(k) if !message.contains(&format!("`{k}`")) => {
                        format!("key `{k}`: {message}")
                    }
                    _ => message,
                };
                AppError::Config {
                    file: self.origin.clone(),
                    line,
                    column,
                    message,
                }
            });
        }
        serde_path_to_error::deserialize::<_, ScenarioFile>(toml::Value::Table(self.doc.clone()))
            .map_err(|e| {
                let path = e.path().to_string();
                let message = e.inner().message().trim().to_string();
                let field =
                    message.starts_with("unknown field") || message.starts_with("missing field");
                let key = if field {
                    key_in_message(&message).map(|k| {
                        if path == "." || path == k || path.ends_with(&format!(".{k}")) {
                            if path == "." { k } else { path.clone() }
                        } else {
                            format!("{path}.{k}")
                        }
                    })
                } else {
                    (path != ".").then(|| self.event_key(&path).unwrap_or(path))
                };
                let message = match &key {
                    Some(k) if !message.contains(&format!("`{k}`")) => {
                        format!("key `{k}`: {message}")
                    }
                    _ => message,
                };
                AppError::Config {
                    file: self.origin.clone(),
                    line: key.as_deref().map(|k| self.line_of(k)).unwrap_or(0),
                    column: 0,
                    message,
                }
            })
    }

    /// For an error serde reports at the flattened `fault` section: the key inside the first fault
    /// event table that does not deserialize (`fault.R.factor`).
    fn event_key(&self, path: &str) -> Option<String> {
        if path != "fault" {
            return None;
        }
        let t = self.doc.get("fault")?.as_table()?;
        t.iter()
            .filter(|(_, v)| v.is_table())
            .find_map(|(name, v)| {
                serde_path_to_error::deserialize::<_, EventTable>(v.clone())
                    .err()
                    .map(|e| {
                        let p = e.path().to_string();
                        let m = e.inner().to_string();
                        let inner = if p == "." {
                            key_in_message(&m)
                        } else {
                            Some(p)
                        };
                        match inner {
                            Some(k) => format!("fault.{name}.{k}"),
                            None => format!("fault.{name}"),
                        }
                    })
            })
    }

    /// The value at a dotted key (`fault.R.factor`), if present.
    pub fn get(&self, key: &str) -> Option<&toml::Value> {
        let mut parts = key.split('.');
        let mut v = self.doc.get(parts.next()?)?;
        for p in parts {
            v = match v {
                toml::Value::Table(t) => t.get(p)?,
                toml::Value::Array(a) => a.get(p.parse::<usize>().ok()?)?,
                _ => return None,
            };
        }
        Some(v)
    }

    /// Sets the number at a dotted key, creating tables on the way (a sweep point). An integer key
    /// takes whole numbers only; a key that holds a non-number is refused.
    pub fn set_number(&mut self, key: &str, value: f64) -> Result<(), String> {
        let (t, last) = self.table_for(key)?;
        let integer = match t.get(last) {
            Some(toml::Value::Integer(_)) => true,
            Some(toml::Value::Float(_)) | None => false,
            Some(other) => {
                return Err(format!(
                    "`{key}` holds a {} in the scenario, not a number",
                    other.type_str()
                ));
            }
        };
        let v = if integer {
            if value.fract() != 0.0 || value.is_nan() || value.abs() >= 9.0e15 {
                return Err(format!("`{key}` takes whole numbers, got {value}"));
            }
            toml::Value::Integer(value as i64)
        } else {
            toml::Value::Float(value)
        };
        t.insert(last.to_string(), v);
        Ok(())
    }

    /// The table that holds the last part of a dotted key (created on the way), and that part.
    fn table_for<'k>(&mut self, key: &'k str) -> Result<(&mut toml::Table, &'k str), String> {
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(format!("`{key}` is not a dotted key"));
        }
        let (last, path) = parts.split_last().ok_or_else(|| "empty key".to_string())?;
        let mut t = &mut self.doc;
        for p in path {
            let entry = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = match entry {
                toml::Value::Table(t) => t,
                _ => return Err(format!("`{p}` in `{key}` is not a table")),
            };
        }
        Ok((t, last))
    }

    /// Sets any value at a dotted key (tables created on the way).
    pub fn set(&mut self, key: &str, value: toml::Value) -> Result<(), String> {
        let (t, last) = self.table_for(key)?;
        t.insert(last.to_string(), value);
        Ok(())
    }

    /// Best-effort 1-based line of a dotted key in the source text (0 if not found).
    pub fn line_of(&self, key: &str) -> usize {
        line_of_key(&self.text, key)
    }
}

/// The dotted key defined on 1-based `line` (section header + key), for messages; a header's
/// trailing comment is not part of it.
fn key_on_line(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let l = lines.get(line.checked_sub(1)?)?.split('#').next()?.trim();
    if l.starts_with('[') {
        return None;
    }
    let key = l.split('=').next()?.trim();
    if key.is_empty() {
        return None;
    }
    let section = lines[..line - 1]
        .iter()
        .rev()
        .map(|s| s.split('#').next().unwrap_or("").trim())
        .find(|s| s.starts_with('['))
        .map(|s| {
            s.trim_matches(|c| c == '[' || c == ']')
                .trim()
                .replace('"', "")
        });
    let key = key.replace('"', "");
    Some(match section {
        Some(sec) => format!("{sec}.{key}"),
        None => key.to_string(),
    })
}

/// The key a serde message quotes (`unknown field `x``, `missing field `x``), if any.
fn key_in_message(m: &str) -> Option<String> {
    let start = m.find('`')?;
    let rest = &m[start + 1..];
    let end = rest.find('`')?;
    Some(rest[..end].to_string())
}

/// The line on which the dotted `key` is defined: under a `[table]` header that, joined with the
/// key on the line, gives `key`, or as a dotted key on one line. Headers may carry comments.
pub fn line_of_key(text: &str, key: &str) -> usize {
    let mut section = String::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.starts_with('[') {
            section = line
                .trim_start_matches('[')
                .trim_end_matches(']')
                .trim()
                .to_string();
            if section == key {
                return i + 1;
            }
            continue;
        }
        let Some((k, _)) = line.split_once('=') else {
            continue;
        };
        let k = k.trim().trim_matches('"');
        let full = if section.is_empty() {
            k.to_string()
        } else {
            format!("{section}.{k}")
        };
        if full == key || full.ends_with(&format!(".{key}")) || k == key {
            return i + 1;
        }
    }
    0
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|i| offset - i).unwrap_or(offset + 1);
    (line, col)
}

/// The default scenario as commented TOML (what `fdi scenario --print-default` prints).
pub const DEFAULT_TOML: &str = include_str!("default_scenario.toml");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_toml_parses_to_the_defaults_of_the_common_sections() {
        let sc = Scenario::from_toml(DEFAULT_TOML, "default").unwrap();
        let f = sc.typed().unwrap();
        let d = ScenarioFile::default();
        assert_eq!(f.run, d.run);
        assert_eq!(f.noise, d.noise);
        assert_eq!(f.excitation, d.excitation);
        assert_eq!(f.report, d.report);
        assert_eq!(f.tests.enabled, d.tests.enabled);
        assert_eq!(f.plant.kind, "mlv");
        assert_eq!(f.structure.kind, "paper2");
    }

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let err = Scenario::from_toml("[run]\ndt = 1e-4\nbogus = 3\n", "x.toml").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("x.toml"), "{msg}");
        assert!(msg.contains("line 3"), "{msg}");
        assert!(msg.contains("bogus"), "{msg}");
    }

    #[test]
    fn wrong_type_is_reported_with_its_line() {
        let err = Scenario::from_toml("[run]\nseed = \"one\"\n", "x.toml").unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
    }

    #[test]
    fn old_keys_name_their_replacement() {
        for (text, old, new) in [
            (
                "[plant]\nvariant = \"paper\"\n",
                "plant.variant",
                "kind = \"mlv\"",
            ),
            (
                "[fault]\nR_factor = 1.5\n",
                "fault.R_factor",
                "[fault.R] factor",
            ),
            (
                "[estimator]\nlambda = 5.0\n",
                "estimator.lambda",
                "forgetting",
            ),
            (
                "[tests]\nwindow = 50\n",
                "tests.window",
                "tests.<name>.window",
            ),
            (
                "[controller]\nkp = 1.0\n",
                "controller",
                "plant.mlv.controller",
            ),
        ] {
            let msg = Scenario::from_toml(text, "old.toml")
                .unwrap_err()
                .to_string();
            assert!(msg.contains(old) && msg.contains(new), "{text}: {msg}");
            assert!(msg.contains("line "), "{msg}");
        }
    }

    #[test]
    fn header_comments_do_not_leak_into_key_lines() {
        let text = "[plant.mlv]   # the paper's constants (section 4)\nki = 44.0\n";
        assert_eq!(line_of_key(text, "plant.mlv.ki"), 2);
    }

    #[test]
    fn sweep_keys_are_set_as_numbers() {
        let mut sc = Scenario::default_scenario();
        sc.set_number("fault.R.factor", 1.5).unwrap();
        assert_eq!(sc.get("fault.R.factor"), Some(&toml::Value::Float(1.5)));
        sc.set_number("tests.chi2.window", 50.0).unwrap();
        assert_eq!(sc.get("tests.chi2.window"), Some(&toml::Value::Integer(50)));
        assert!(sc.set_number("tests.chi2.window", 50.5).is_err());
        assert!(sc.set_number("plant.kind", 1.0).is_err());
    }
}
