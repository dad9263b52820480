//! The resolved experiment: a scenario validated and converted once, against the registry, into
//! everything the commands use — sample indices, windows, horizon, the fault schedule, the residual
//! tests with their calibration plan, the plant, and the detector factory (the type-erased
//! structure × estimator pair, [`crate::engine`]).
//!
//! Every value is checked here, with messages that name the file, the dotted key and what is
//! allowed; commands never look at the raw scenario again (a sweep point is a new resolution of the
//! edited document).

use std::sync::Arc;

use fdi_tests::Reference;
use fdi_tests::calibrate::CalibrationTarget as CalTarget;
use fdi_traits::{FaultEvent, FaultKind, FaultSchedule, FaultShape, FdiError, StructureInfo};

use crate::engine::{DetectorFactory, ModelChoice};
use crate::error::AppError;
use crate::registry::{
    PlantContext, PlantSetup, Registry, Signals, TableError, TestContext, TestSetup,
};
use crate::scenario::{
    CalibrationTarget, EventTable, ExcitationSection, Scenario, ScenarioFile, ShapeName,
};

/// Names of the sensor faults `[fault.<name>]` may give (the others are plant parameters).
pub const SENSOR_FAULTS: [&str; 4] = [
    "sensor_bias",
    "sensor_drift",
    "sensor_stuck",
    "sensor_dropout",
];

/// How the calibrated thresholds are obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationPlan {
    /// Fault-free calibration runs (their own seed stream).
    pub runs: u32,
    /// Per-sample rate or per-run probability.
    pub target: CalibrationTarget,
    /// The target value.
    pub rate: f64,
}

impl CalibrationPlan {
    /// The library's target.
    pub fn target(&self) -> CalTarget {
        match self.target {
            CalibrationTarget::PerSample => CalTarget::PerSampleRate(self.rate),
            CalibrationTarget::PerRun => CalTarget::PerRunProbability(self.rate),
        }
    }
}

/// Options of a resolution that the command line, not the file, decides.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Overrides {
    /// Master seed (`--seed`).
    pub seed: Option<u64>,
    /// Run length, s (`--duration`).
    pub duration: Option<f64>,
    /// Sampling period, s (recorded data).
    pub dt: Option<f64>,
}

/// A validated, resolved experiment.
pub struct Experiment {
    /// The scenario it came from (edited by sweeps, embedded in outputs).
    pub scenario: Scenario,
    /// Its typed view.
    pub file: ScenarioFile,
    /// Sampling period, s.
    pub dt: f64,
    /// Samples per run.
    pub steps: u64,
    /// Master seed.
    pub seed: u64,
    /// The plant.
    pub plant: Arc<dyn PlantSetup>,
    /// Its signal labels and units.
    pub signals: Signals,
    /// The fault events of a fault run.
    pub faults: FaultSchedule,
    /// The first faulty sample k_f = round(onset/dt) of the earliest event (`None`: no fault).
    pub fault_sample: Option<u64>,
    /// Measurement noise σ (output units; the stationary σ of coloured noise).
    pub noise_std: f64,
    /// The rest of `[noise]` (coloured noise, ADC, variance drift), validated.
    pub noise: fdi_plants::NoiseModel,
    /// The excitation.
    pub excitation: ExcitationSection,
    /// The model choice (structure, estimator, form, scalar, map).
    pub model: ModelChoice,
    /// The detector factory.
    pub factory: Arc<dyn DetectorFactory>,
    /// Units of the model parameters.
    pub model_units: Vec<String>,
    /// The enabled residual tests, in `[tests] enabled` order (wrapped in the conditioning).
    pub tests: Vec<Arc<dyn TestSetup>>,
    /// `[tests.whiten]` / `[tests.scale]` as resolved.
    pub conditioning: crate::plugins::tests::Conditioning,
    /// Per test of `tests`: whether it sees the scaled residual.
    pub scaled: Vec<bool>,
    /// The reference window.
    pub reference: Reference,
    /// First monitored sample (= end of the reference window).
    pub monitor_start: u64,
    /// Detection horizon, samples.
    pub horizon: u64,
    /// Calibration, when asked for and there are tests.
    pub calibration: Option<CalibrationPlan>,
    /// Estimate-averaging window, samples (≥ 1).
    pub estimate_window: u64,
    /// Isolation band.
    pub band: f64,
    /// True model parameters before and after the fault (where the structure matches the plant).
    pub true_model: Option<(Vec<f64>, Vec<f64>)>,
}

impl std::fmt::Debug for Experiment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Experiment")
            .field("origin", &self.scenario.origin)
            .field("dt", &self.dt)
            .field("steps", &self.steps)
            .field("plant", &self.plant.name())
            .field("structure", &self.model.structure.name)
            .field("estimator", &self.model.estimator.name)
            .field("tests", &self.tests)
            .finish()
    }
}

fn pos(key: &str, v: f64) -> Result<(), (String, String)> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be a finite number > 0, got {v}")))
    }
}

fn nonneg(key: &str, v: f64) -> Result<(), (String, String)> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be a finite number ≥ 0, got {v}")))
    }
}

/// A signal magnitude (noise σ, excitation amplitude, sensor-fault size): at most
/// [`crate::recorded::MAX_MAGNITUDE`], beyond which the filters' squares overflow.
fn magnitude(key: &str, v: f64) -> Result<(), (String, String)> {
    let max = crate::recorded::MAX_MAGNITUDE;
    if v.abs() <= max {
        Ok(())
    } else {
        Err((
            key.into(),
            format!(
                "{v:e} is beyond ±{max:e}, where the filters' squares overflow; use SI-scaled values"
            ),
        ))
    }
}

/// Largest sample count a run may have (2^53: every sample index is exact as an f64).
const MAX_SAMPLES: f64 = 9.007_199_254_740_992e15;

fn samples(key: &str, t: f64, dt: f64) -> Result<u64, (String, String)> {
    let n = (t / dt).round();
    if !(0.0..=MAX_SAMPLES).contains(&n) {
        return Err((
            key.into(),
            format!("{t:e} s at run.dt = {dt:e} s is {n:e} samples; at most 2^53 are allowed"),
        ));
    }
    Ok(n as u64)
}

impl Experiment {
    /// Validates and resolves a scenario against the registry.
    pub fn resolve(reg: &Registry, sc: &Scenario, ov: Overrides) -> Result<Experiment, AppError> {
        let file = sc.typed()?;
        let origin = sc.origin.clone();
        let value = |(key, reason): (String, String)| AppError::ConfigValue {
            file: origin.clone(),
            key,
            reason,
        };
        let table = |path: &str, e: TableError| match e {
            TableError::Parse(m) => {
                let key = m.find('`').and_then(|i| {
                    m[i + 1..]
                        .find('`')
                        .map(|j| m[i + 1..i + 1 + j].to_string())
                });
                let full = key
                    .as_ref()
                    .map(|k| format!("{path}.{k}"))
                    .unwrap_or_else(|| path.to_string());
                AppError::Config {
                    file: origin.clone(),
                    line: sc.line_of(&full).max(sc.line_of(path)),
                    column: 0,
                    message: if let Some(k) = &key {
                        let rest = m.strip_prefix(&format!("`{k}`: ")).unwrap_or(&m);
                        format!("key `{full}`: {rest}")
                    } else {
                        format!("in `[{path}]`: {m}")
                    },
                }
            }
            TableError::Value(i) => AppError::ConfigValue {
                file: origin.clone(),
                key: if i.absolute {
                    i.key
                } else {
                    format!("{path}.{}", i.key)
                },
                reason: i.reason,
            },
        };

        // [run]
        let dt = ov.dt.unwrap_or(file.run.dt);
        pos("run.dt", dt).map_err(value)?;
        let duration = ov.duration.unwrap_or(file.run.duration);
        pos("run.duration", duration).map_err(value)?;
        let steps = samples("run.duration", duration, dt).map_err(value)?;
        if steps < 2 {
            return Err(value((
                "run.duration".into(),
                format!(
                    "{duration:e} s gives {steps} samples at run.dt = {dt:e} s; need at least 2"
                ),
            )));
        }
        let seed = ov.seed.unwrap_or(file.run.seed);

        // [plant]
        let plant_kind = if file.plant.kind.is_empty() {
            "mlv"
        } else {
            file.plant.kind.as_str()
        };
        let entry = reg.plant(plant_kind).ok_or_else(|| {
            value((
                "plant.kind".into(),
                format!(
                    "`{plant_kind}` is not a registered plant; registered: {:?}",
                    reg.plant_names()
                ),
            ))
        })?;
        let plant = entry
            .setup(file.plant.tables.get(plant_kind), dt)
            .map_err(|e| table(&format!("plant.{plant_kind}"), e))?;
        let signals = plant.signals();

        // [noise], [excitation]
        nonneg("noise.std", file.noise.std).map_err(value)?;
        magnitude("noise.std", file.noise.std).map_err(value)?;
        let noise = file.noise.model(duration).map_err(value)?;
        let x = &file.excitation;
        nonneg("excitation.amplitude", x.amplitude).map_err(value)?;
        magnitude("excitation.amplitude", x.amplitude).map_err(value)?;
        pos("excitation.chip_period", x.chip_period).map_err(value)?;
        pos("excitation.frequency", x.frequency).map_err(value)?;
        // Built once now, so that its own checks (a PRBS chip of at least one sample, …) name the
        // scenario key rather than fail in the first run.
        fdi_plants::excitation::Excitation::new(&crate::sim::excitation_config(x, 0), dt).map_err(
            |e| {
                value(match e {
                    FdiError::InvalidConfig { field, reason } => (
                        format!("excitation.{}", field.rsplit('.').next().unwrap_or(field)),
                        reason,
                    ),
                    e => ("excitation".into(), e.to_string()),
                })
            },
        )?;

        // [fault]
        let (faults, fault_sample) =
            fault_schedule(&file, plant.fault_parameters(), dt, steps).map_err(value)?;

        // Build the plant once now (fault-free, then each fault event alone, then all of them), so
        // that an unstable loop or constants without a model are refused up front with the key
        // that causes them.
        trial_builds(
            plant.as_ref(),
            plant_kind,
            &faults,
            dt,
            file.noise.std,
            &noise,
        )
        .map_err(|(key, reason, unstable)| {
            if unstable {
                AppError::UnstableLoop {
                    file: origin.clone(),
                    key,
                    reason,
                }
            } else {
                value((key, reason))
            }
        })?;

        // [structure], [estimator]
        let structure_kind = if file.structure.kind.is_empty() {
            plant.default_structure()
        } else {
            file.structure.kind.as_str()
        };
        let structure = (reg.structure_setup)(
            structure_kind,
            file.structure.tables.get(structure_kind),
            dt,
        )
        .ok_or_else(|| {
            value((
                "structure.kind".into(),
                format!(
                    "`{structure_kind}` is not a registered structure; registered: {:?}",
                    reg.structure_names()
                ),
            ))
        })?
        .map_err(|e| table(&format!("structure.{structure_kind}"), e))?;
        let ident = plant
            .identification(structure_kind)
            .map_err(|m| value(("structure.kind".into(), m)))?;
        let est_kind = file.estimator.kind.as_str();
        let form = file.estimator.form;
        let estimator = (reg.estimator_setup)(
            est_kind,
            file.estimator.tables.get(est_kind),
            dt,
            form.operator(),
        )
        .ok_or_else(|| {
            value((
                "estimator.kind".into(),
                format!(
                    "`{est_kind}` is not a registered estimator; registered: {:?}",
                    reg.estimator_names()
                ),
            ))
        })?
        .map_err(|e| table(&format!("estimator.{est_kind}"), e))?;
        let model = ModelChoice {
            dt,
            scalar: file.estimator.scalar,
            form,
            structure,
            estimator,
            known: ident.known.clone(),
            map: ident.map.clone(),
        };
        let factory: Arc<dyn DetectorFactory> = Arc::from((reg.factory)(&model)?);
        let info: StructureInfo = factory.info().clone();
        let model_units = (model.structure.units)(model.structure.config.as_ref(), &signals);

        // [tests]
        let t = &file.tests;
        nonneg("tests.reference_start", t.reference_start).map_err(value)?;
        if !(t.reference_end > t.reference_start && t.reference_end.is_finite()) {
            return Err(value((
                "tests.reference_end".into(),
                format!(
                    "must be later than tests.reference_start = {}, got {}",
                    t.reference_start, t.reference_end
                ),
            )));
        }
        let monitor_start = samples("tests.reference_end", t.reference_end, dt).map_err(value)?;
        if monitor_start >= steps {
            return Err(value((
                "tests.reference_end".into(),
                format!(
                    "the reference window [tests.reference_start, tests.reference_end) = [{}, {}) s ends at or after the end of the run (run.duration = {} s, {steps} samples at dt = {dt} s): nothing would be monitored; end it earlier or lengthen the run",
                    t.reference_start, t.reference_end, duration
                ),
            )));
        }
        let reference = Reference::seconds(t.reference_start, t.reference_end, dt)?;
        if reference.n_ref() == Some(0) {
            return Err(value((
                "tests.reference_end".into(),
                format!(
                    "the reference window [{}, {}) s holds no sample at dt = {dt} s",
                    t.reference_start, t.reference_end
                ),
            )));
        }
        pos("tests.horizon", t.horizon).map_err(value)?;
        let horizon = samples("tests.horizon", t.horizon, dt).map_err(value)?;
        if horizon == 0 {
            return Err(value((
                "tests.horizon".into(),
                format!(
                    "{} s is less than half a sample at dt = {dt} s: no alarm could count as a detection",
                    t.horizon
                ),
            )));
        }
        let ctx = TestContext {
            dt,
            reference,
            n_params: factory.n_params(),
            covariance_scale: model.estimator.covariance_scale,
        };
        let mut tests = Vec::new();
        for (i, name) in t.enabled.iter().enumerate() {
            if t.enabled[..i].contains(name) {
                return Err(value((
                    "tests.enabled".into(),
                    format!("`{name}` is listed twice"),
                )));
            }
            let e = reg.test(name).ok_or_else(|| {
                value((
                    "tests.enabled".into(),
                    format!(
                        "entry {i} `{name}` is not a registered residual test; registered: {:?}",
                        reg.test_names()
                    ),
                ))
            })?;
            let setup = e
                .setup(t.tables.get(name), &ctx)
                .map_err(|e| table(&format!("tests.{name}"), e))?;
            // Build once now, so a bad combination is reported before any run starts.
            setup.build_f64(fdi_tests::Threshold::Nominal)?;
            tests.push(setup);
        }
        // [tests.whiten] / [tests.scale]: every test's setup wrapped, so calibration and runs use
        // the same wrapped tests (plugins::tests::Conditioning).
        let (conditioning, scaled) =
            crate::plugins::tests::Conditioning::resolve(t, &ctx, &tests).map_err(value)?;
        let tests: Vec<Arc<dyn TestSetup>> = tests
            .into_iter()
            .zip(scaled.iter().copied())
            .map(|(s, sc)| conditioning.apply(s, sc))
            .collect();
        for k in t.tables.keys() {
            if reg.test(k).is_none() {
                return Err(value((
                    format!("tests.{k}"),
                    format!(
                        "`{k}` is not a registered residual test; registered: {:?}",
                        reg.test_names()
                    ),
                )));
            }
        }
        let calibration = if t.calibrate && !tests.is_empty() {
            if t.calibration_runs == 0 {
                return Err(value((
                    "tests.calibration_runs".into(),
                    "must be ≥ 1 when tests.calibrate = true".into(),
                )));
            }
            if !(t.calibration_rate > 0.0 && t.calibration_rate < 1.0) {
                return Err(value((
                    "tests.calibration_rate".into(),
                    format!("must lie in (0, 1), got {}", t.calibration_rate),
                )));
            }
            Some(CalibrationPlan {
                runs: t.calibration_runs,
                target: t.calibration_target,
                rate: t.calibration_rate,
            })
        } else {
            None
        };

        // [report], [sweep]
        pos("report.estimate_window", file.report.estimate_window).map_err(value)?;
        pos("report.isolation_band", file.report.isolation_band).map_err(value)?;
        let estimate_window = samples("report.estimate_window", file.report.estimate_window, dt)
            .map_err(value)?
            .max(1);
        if let Some(s) = &file.sweep {
            if s.values.is_empty() {
                return Err(value((
                    "sweep.values".into(),
                    "must list at least one value".into(),
                )));
            }
            if s.key2.is_some() && s.values2.is_empty() {
                return Err(value((
                    "sweep.values2".into(),
                    "must list at least one value when sweep.key2 is set".into(),
                )));
            }
        }

        // The true model, where the structure matches the plant exactly.
        let true_model = {
            let factor_after = |p: &str| -> f64 { event_factor(&file, p) };
            let pad = |mut v: Vec<f64>| {
                v.resize(info.model_names.len(), 0.0);
                v
            };
            match (
                plant.true_model(structure_kind, &|_| 1.0),
                plant.true_model(structure_kind, &factor_after),
            ) {
                (Some(b), Some(a)) => Some((pad(b), pad(a))),
                _ => None,
            }
        };

        Ok(Experiment {
            scenario: sc.clone(),
            dt,
            steps,
            seed,
            plant,
            signals,
            faults,
            fault_sample,
            noise_std: file.noise.std,
            noise,
            excitation: file.excitation.clone(),
            model,
            factory,
            model_units,
            tests,
            conditioning,
            scaled,
            reference,
            monitor_start,
            horizon,
            calibration,
            estimate_window,
            band: file.report.isolation_band,
            true_model,
            file,
        })
    }

    /// A detector failure during a simulated run of this experiment, with the keys whose values
    /// cause it ([`AppError::numerical_input`]).
    pub fn blame_numerics(&self, e: AppError) -> AppError {
        let s = self.model.structure.name;
        let est = self.model.estimator.name;
        e.numerical_input(|| {
            format!(
                "the values do not fit the signals: check structure.{s}.p0, structure.{s}.y_scale and structure.{s}.u_scale (the typical output and input magnitudes) against noise.std, excitation.amplitude and the plant's constants, and the estimator's settings (estimator.{est})"
            )
        })
    }

    /// The structure's names.
    pub fn info(&self) -> &StructureInfo {
        self.factory.info()
    }

    /// Number of estimated parameters.
    pub fn n_params(&self) -> usize {
        self.factory.n_params()
    }

    /// The fault schedule of a run of `kind`.
    pub fn faults_of(&self, kind: crate::sim::RunKind) -> FaultSchedule {
        if kind == crate::sim::RunKind::Fault {
            self.faults.clone()
        } else {
            FaultSchedule::none()
        }
    }

    /// The same scenario with one dotted key set (a sweep point), resolved anew.
    pub fn with_key(&self, reg: &Registry, key: &str, value: f64) -> Result<Experiment, AppError> {
        let mut sc = self.scenario.clone();
        if sc.get(key).is_none()
            && let Some(toml::Value::Integer(_)) = reg.default_value(key)
        {
            // An integer key the file does not set (e.g. `tests.chi2.window`): write it as one.
            if value.fract() == 0.0 && value.abs() < 9.0e15 {
                sc.set(key, toml::Value::Integer(value as i64))
                    .map_err(|reason| AppError::ConfigValue {
                        file: self.scenario.origin.clone(),
                        key: "sweep.key".into(),
                        reason,
                    })?;
            }
        }
        sc.set_number(key, value).map_err(|reason| AppError::ConfigValue {
            file: self.scenario.origin.clone(),
            key: "sweep.key".into(),
            reason: format!(
                "{reason} (use dotted keys such as fault.R.factor, noise.std, run.dt, estimator.rls.forgetting.lambda, tests.chi2.window)"
            ),
        })?;
        sc.origin = format!("{} (sweep {key} = {value})", self.scenario.origin);
        Experiment::resolve(
            reg,
            &sc,
            Overrides {
                seed: Some(self.seed),
                ..Overrides::default()
            },
        )
    }
}

/// The dotted key an error of the plant's `build` names: its field in full (`plant.mlv.controller`),
/// a field of the plant's table, or else `fallback`.
/// The third item says whether the loop is unstable (or has no stability check).
fn plant_issue(e: FdiError, kind: &str, fallback: &str) -> (String, String, bool) {
    match e {
        FdiError::InvalidConfig { field, reason } if field.contains('.') => {
            (field.into(), reason, false)
        }
        FdiError::InvalidConfig { field, reason } => {
            (format!("plant.{kind}.{field}"), reason, false)
        }
        FdiError::Unstable { what, reason } => {
            // `what` may name the key: "closed loop (plant.mlv.controller)".
            let key = what
                .split_once('(')
                .and_then(|(_, k)| k.strip_suffix(')'))
                .unwrap_or(fallback)
                .to_string();
            // The library's hint (`allow_unstable`) is no scenario key.
            let reason: Vec<&str> = reason
                .split("; ")
                .filter(|part| !part.contains("allow_unstable"))
                .collect();
            (key, format!("is unstable: {}", reason.join("; ")), true)
        }
        e => (fallback.to_string(), e.to_string(), false),
    }
}

/// Builds the plant fault-free, with each fault event alone and with all of them; the first failure
/// names its key (a fault event's failure names the event's table).
fn trial_builds(
    plant: &dyn PlantSetup,
    kind: &str,
    faults: &FaultSchedule,
    dt: f64,
    noise_std: f64,
    noise: &fdi_plants::NoiseModel,
) -> Result<(), (String, String, bool)> {
    let build = |f: FaultSchedule| {
        plant
            .build(&PlantContext {
                dt,
                faults: f,
                noise_std,
                noise: noise.clone(),
            })
            .map(|_| ())
    };
    build(FaultSchedule::none()).map_err(|e| plant_issue(e, kind, &format!("plant.{kind}")))?;
    for ev in &faults.events {
        let (name, what) = match &ev.kind {
            FaultKind::Parameter { name, .. } => (name.clone(), "factor"),
            FaultKind::SensorBias { .. } => ("sensor_bias".into(), "value"),
            FaultKind::SensorDrift { .. } => ("sensor_drift".into(), "rate"),
            FaultKind::SensorStuck => ("sensor_stuck".into(), "onset"),
            FaultKind::SensorDropout => ("sensor_dropout".into(), "onset"),
        };
        build(FaultSchedule::new(vec![ev.clone()])).map_err(|e| {
            let (_, reason, unstable) = plant_issue(e, kind, "");
            (
                format!("fault.{name}.{what}"),
                format!("with this fault the plant cannot be simulated: {reason}"),
                unstable,
            )
        })?;
    }
    if faults.events.len() > 1 {
        build(faults.clone()).map_err(|e| {
            let (_, reason, unstable) = plant_issue(e, kind, "");
            (
                "fault".to_string(),
                format!("with all fault events together the plant cannot be simulated: {reason}"),
                unstable,
            )
        })?;
    }
    Ok(())
}

/// The full-size factor of parameter `p` in the scenario's fault (1 when it has no event).
fn event_factor(file: &ScenarioFile, p: &str) -> f64 {
    file.fault
        .events
        .get(p)
        .and_then(|e| e.factor)
        .unwrap_or(1.0)
}

fn shape_of(
    key: &str,
    e: &EventTable,
    file: &ScenarioFile,
) -> Result<FaultShape, (String, String)> {
    let f = &file.fault;
    Ok(match e.shape.unwrap_or(f.shape) {
        ShapeName::Step => FaultShape::Step,
        ShapeName::Ramp => {
            let d = e.duration.unwrap_or(f.duration);
            pos(&format!("{key}.duration"), d)?;
            FaultShape::Ramp { duration: d }
        }
        ShapeName::Intermittent => {
            let (on, off) = (e.on.unwrap_or(f.on), e.off.unwrap_or(f.off));
            pos(&format!("{key}.on"), on)?;
            nonneg(&format!("{key}.off"), off)?;
            FaultShape::Intermittent { on, off }
        }
    })
}

fn fault_schedule(
    file: &ScenarioFile,
    parameters: &[&str],
    dt: f64,
    steps: u64,
) -> Result<(FaultSchedule, Option<u64>), (String, String)> {
    let f = &file.fault;
    nonneg("fault.onset", f.onset)?;
    let mut events = Vec::new();
    for (name, e) in &f.events {
        let key = format!("fault.{name}");
        let onset = e.onset.unwrap_or(f.onset);
        nonneg(&format!("{key}.onset"), onset)?;
        let shape = shape_of(&key, e, file)?;
        let unused = |what: &str, present: bool| -> Result<(), (String, String)> {
            if present {
                Err((
                    format!("{key}.{what}"),
                    format!("does not apply to a `{name}` fault"),
                ))
            } else {
                Ok(())
            }
        };
        let kind = if parameters.contains(&name.as_str()) {
            unused("value", e.value.is_some())?;
            unused("rate", e.rate.is_some())?;
            let factor = e.factor.ok_or_else(|| {
                (
                    format!("{key}.factor"),
                    "a parameter fault needs its factor (1 = no fault)".to_string(),
                )
            })?;
            pos(&format!("{key}.factor"), factor)?;
            if factor == 1.0 {
                continue;
            }
            FaultKind::Parameter {
                name: name.clone(),
                factor,
            }
        } else if SENSOR_FAULTS.contains(&name.as_str()) {
            unused("factor", e.factor.is_some())?;
            match name.as_str() {
                "sensor_bias" => {
                    unused("rate", e.rate.is_some())?;
                    let v = e.value.ok_or_else(|| {
                        (
                            format!("{key}.value"),
                            "a sensor bias needs its value".to_string(),
                        )
                    })?;
                    if !v.is_finite() {
                        return Err((format!("{key}.value"), format!("must be finite, got {v}")));
                    }
                    magnitude(&format!("{key}.value"), v)?;
                    if v == 0.0 {
                        continue;
                    }
                    FaultKind::SensorBias { value: v }
                }
                "sensor_drift" => {
                    unused("value", e.value.is_some())?;
                    let r = e.rate.ok_or_else(|| {
                        (
                            format!("{key}.rate"),
                            "a sensor drift needs its rate".to_string(),
                        )
                    })?;
                    if !r.is_finite() {
                        return Err((format!("{key}.rate"), format!("must be finite, got {r}")));
                    }
                    magnitude(&format!("{key}.rate"), r)?;
                    if r == 0.0 {
                        continue;
                    }
                    FaultKind::SensorDrift { rate: r }
                }
                "sensor_stuck" => {
                    unused("value", e.value.is_some())?;
                    unused("rate", e.rate.is_some())?;
                    FaultKind::SensorStuck
                }
                _ => {
                    unused("value", e.value.is_some())?;
                    unused("rate", e.rate.is_some())?;
                    FaultKind::SensorDropout
                }
            }
        } else {
            let mut allowed: Vec<&str> = parameters.to_vec();
            allowed.extend(SENSOR_FAULTS);
            return Err((
                key,
                format!(
                    "`{name}` is neither a parameter of this plant nor a sensor fault; allowed: {allowed:?}"
                ),
            ));
        };
        events.push(FaultEvent { kind, onset, shape });
    }
    let first = events
        .iter()
        .map(|e| e.onset_sample(dt))
        .min()
        .filter(|_| !events.is_empty());
    if let Some(k) = first
        && k >= steps
    {
        return Err((
            "fault.onset".into(),
            format!(
                "the fault starts at sample {k}, at or after the end of the run ({steps} samples): it would never happen"
            ),
        ));
    }
    Ok((FaultSchedule::new(events), first))
}
