//! Plug-in registration: one small trait per plug-in kind, and the registry the application resolves
//! scenario files against.
//!
//! A plug-in brings everything the application needs to know about it — its name, its own config
//! type (serde, read from its own TOML table), its validation with its own key names, its labels and
//! units, its fault parameters — and, as **required** items without defaults, every choice whose
//! default would be silently wrong for a new plug-in:
//!
//! | kind | trait | table | required beyond `build` |
//! |---|---|---|---|
//! | plant | [`PlantPlugin`] | `[plant.<name>]` | fault parameters, signal labels/units, the identification that fits (known constants, physical map), the true model |
//! | model structure | [`StructurePlugin`] | `[structure.<name>]` | model-parameter units |
//! | estimator | [`EstimatorPlugin`] | `[estimator.<name>]` | covariance scale of its P |
//! | residual test | [`TestPlugin`] | `[tests.<name>]` | calibration region shape, restart after alarm, statistic label |
//!
//! Plants and residual tests are called coarsely (once per sample through `dyn Plant`, once per
//! sample per test through `dyn ResidualTest`, as before), so the registry keeps them as trait
//! objects. Structures and estimators form the monomorphised per-sample chain: the registry keeps
//! them as type-level lists ([`StructureList`], [`EstimatorList`]) so that every (structure,
//! estimator) pair is instantiated once, statically, and erased into a [`DetectorFactory`] once per
//! experiment (see [`crate::engine`]).
//!
//! The built-ins register in [`crate::plugins`], one line each; a downstream crate adds its own with
//! [`crate::commands::Cli`]'s builder.

use std::any::Any;
use std::fmt::Debug;
use std::sync::Arc;

use nalgebra::{DefaultAllocator, Dim};
use serde::Serialize;
use serde::de::DeserializeOwned;

use fdi_tests::{Mode, Reference, Threshold};
use fdi_traits::{
    Estimator, FaultSchedule, FdiError, Form, ModelStructure, OperatorForm, PMat, PVec, ParamAlloc,
    PhysicalMap, Plant, Real, ResidualTest,
};

use crate::error::AppError;

/// What a plug-in's configuration type must be: serde both ways (from its TOML table, into
/// `summary.json`), a `Default` (what `fdi scenario --print-default` shows), cloneable and shareable.
pub trait PluginConfig:
    Serialize + DeserializeOwned + Default + Clone + Debug + Send + Sync + 'static
{
}
impl<C> PluginConfig for C where
    C: Serialize + DeserializeOwned + Default + Clone + Debug + Send + Sync + 'static
{
}

/// One bad value in a plug-in's table: the key relative to the table (`"R"`, `"controller.kp"`) and
/// what was wrong and what is allowed. The application prefixes the table's path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigIssue {
    /// Key relative to the plug-in's table (or the full dotted key when `absolute`).
    pub key: String,
    /// What was wrong, and what is allowed.
    pub reason: String,
    /// `key` is a full dotted key outside the plug-in's table (e.g. `estimator.form`).
    pub absolute: bool,
}

impl ConfigIssue {
    /// An issue with `key` of the plug-in's table.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigIssue {
            key: key.into(),
            reason: reason.into(),
            absolute: false,
        }
    }

    /// An issue with a key outside the plug-in's table, named in full (e.g. `estimator.form` for
    /// an estimator that exists in one form only).
    pub fn elsewhere(key: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigIssue {
            key: key.into(),
            reason: reason.into(),
            absolute: true,
        }
    }

    /// Requires a finite `v > 0`.
    pub fn positive(key: &str, v: f64) -> Result<(), ConfigIssue> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(ConfigIssue::new(
                key,
                format!("must be a finite number > 0, got {v}"),
            ))
        }
    }

    /// Requires a finite `v ≥ 0`.
    pub fn non_negative(key: &str, v: f64) -> Result<(), ConfigIssue> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(ConfigIssue::new(
                key,
                format!("must be a finite number ≥ 0, got {v}"),
            ))
        }
    }

    /// Requires `v` in the open interval (lo, hi).
    pub fn open_interval(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigIssue> {
        if v > lo && v < hi {
            Ok(())
        } else {
            Err(ConfigIssue::new(
                key,
                format!("must lie in ({lo}, {hi}), got {v}"),
            ))
        }
    }
}

/// A signal's label and unit, for figures and tables.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Signal {
    /// Label, e.g. `"coil voltage Δv"`.
    pub label: String,
    /// Unit, e.g. `"V"` (`"-"` when unknown).
    pub unit: String,
}

impl Signal {
    /// A label with its unit.
    pub fn new(label: impl Into<String>, unit: impl Into<String>) -> Self {
        Signal {
            label: label.into(),
            unit: unit.into(),
        }
    }
}

/// The input the detector sees and the measured output, with units.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Signals {
    /// Input u (the applied input).
    pub input: Signal,
    /// Measured output y.
    pub output: Signal,
}

// ---------------------------------------------------------------------------------------------
// Plants
// ---------------------------------------------------------------------------------------------

/// What a plant's `build` gets: the sampling period, the fault schedule (parameter faults already
/// validated against [`PlantPlugin::fault_parameters`]; sensor faults too) and the measurement noise.
#[derive(Clone, Debug)]
pub struct PlantContext {
    /// Sampling period, s.
    pub dt: f64,
    /// Faults of this run (empty for fault-free runs).
    pub faults: FaultSchedule,
    /// Standard deviation of white Gaussian noise on the measured output (output units; `[noise]`);
    /// with coloured noise its stationary standard deviation.
    pub noise_std: f64,
    /// The rest of `[noise]`: coloured noise, ADC, variance drift (default: none). Plants built on
    /// fdi-plants' `ClosedLoop`/`OpenLoop` pass it on as their config's `noise`.
    pub noise: fdi_plants::NoiseModel,
}

/// A simulated plant ready to run: any [`Plant`] whose input 0 is the excitation w(k), and which of
/// its outputs the detector sees.
pub struct SimPlant {
    /// The plant (a closed loop, an open loop, …).
    pub plant: Box<dyn Plant>,
    /// Index of the measured output y in the plant's outputs.
    pub measured: usize,
    /// Index of the applied input u in the plant's outputs; `None`: u is the excitation itself.
    pub applied: Option<usize>,
}

/// How a model structure fits a plant: constants the structure may use (e.g. the known prefilter
/// time constant `tm` of `paper2`) and the physical map from model to physical parameters.
#[derive(Clone)]
pub struct Identification {
    /// Known constants offered to the structure, by name.
    pub known: Vec<(&'static str, f64)>,
    /// The physical map (SPEC 6); `None` when the plant has none for this structure.
    pub map: Option<Arc<dyn PhysicalMap>>,
}

impl Debug for Identification {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Identification")
            .field("known", &self.known)
            .field("physical", &self.map.as_ref().map(|m| m.physical_names()))
            .finish()
    }
}

/// A plant plug-in: `[plant] kind = "<NAME>"`, its config in `[plant.<NAME>]`.
///
/// Every item without a default is one the application would otherwise have to guess — and a guess
/// (the MLV's labels, the MLV's physical map) is silently wrong for a new plant.
pub trait PlantPlugin: Send + Sync + 'static {
    /// Name in scenario files.
    const NAME: &'static str;
    /// One line for `fdi plugins`.
    const ABOUT: &'static str;
    /// The model structure used when a scenario names none (one that
    /// [`PlantPlugin::identification`] accepts).
    const STRUCTURE: &'static str;
    /// The plug-in's table.
    type Config: PluginConfig;

    /// Checks the table (keys relative to it) for sampling period `dt`.
    fn validate(cfg: &Self::Config, dt: f64) -> Result<(), ConfigIssue>;
    /// Names of the parameters a `[fault.<name>]` event may change.
    fn fault_parameters(cfg: &Self::Config) -> &'static [&'static str];
    /// Labels and units of the input and the measured output.
    fn signals(cfg: &Self::Config) -> Signals;
    /// The structures that fit this plant and how: `Err` with a message listing the ones that fit.
    fn identification(cfg: &Self::Config, structure: &str) -> Result<Identification, String>;
    /// The true model parameters of `structure` (its `model_names` order, without an offset
    /// parameter) when every fault parameter `p` is scaled by `factor(p)`; `None` where the structure
    /// does not match the plant exactly.
    fn true_model(
        cfg: &Self::Config,
        structure: &str,
        factor: &dyn Fn(&str) -> f64,
    ) -> Option<Vec<f64>>;
    /// Builds one run's plant.
    fn build(cfg: &Self::Config, ctx: &PlantContext) -> Result<SimPlant, FdiError>;
}

/// A plant with its configuration resolved (object-safe form of [`PlantPlugin`]).
pub trait PlantSetup: Send + Sync + Debug {
    /// Plug-in name.
    fn name(&self) -> &'static str;
    /// See [`PlantPlugin::STRUCTURE`].
    fn default_structure(&self) -> &'static str;
    /// The configuration as JSON (for `summary.json`).
    fn config_json(&self) -> serde_json::Value;
    /// See [`PlantPlugin::fault_parameters`].
    fn fault_parameters(&self) -> &'static [&'static str];
    /// See [`PlantPlugin::signals`].
    fn signals(&self) -> Signals;
    /// See [`PlantPlugin::identification`].
    fn identification(&self, structure: &str) -> Result<Identification, String>;
    /// See [`PlantPlugin::true_model`].
    fn true_model(&self, structure: &str, factor: &dyn Fn(&str) -> f64) -> Option<Vec<f64>>;
    /// See [`PlantPlugin::build`].
    fn build(&self, ctx: &PlantContext) -> Result<SimPlant, FdiError>;
}

struct PlantWith<P: PlantPlugin>(P::Config);

impl<P: PlantPlugin> Debug for PlantWith<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {:?}", P::NAME, self.0)
    }
}

impl<P: PlantPlugin> PlantSetup for PlantWith<P> {
    fn name(&self) -> &'static str {
        P::NAME
    }
    fn default_structure(&self) -> &'static str {
        P::STRUCTURE
    }
    fn config_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.0).unwrap_or(serde_json::Value::Null)
    }
    fn fault_parameters(&self) -> &'static [&'static str] {
        P::fault_parameters(&self.0)
    }
    fn signals(&self) -> Signals {
        P::signals(&self.0)
    }
    fn identification(&self, structure: &str) -> Result<Identification, String> {
        P::identification(&self.0, structure)
    }
    fn true_model(&self, structure: &str, factor: &dyn Fn(&str) -> f64) -> Option<Vec<f64>> {
        P::true_model(&self.0, structure, factor)
    }
    fn build(&self, ctx: &PlantContext) -> Result<SimPlant, FdiError> {
        P::build(&self.0, ctx)
    }
}

// ---------------------------------------------------------------------------------------------
// Residual tests
// ---------------------------------------------------------------------------------------------

/// What a residual test's `build` and `validate` get from the experiment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TestContext {
    /// Sampling period, s.
    pub dt: f64,
    /// The fault-free reference window (`[tests] reference_start/end`), in samples.
    pub reference: Reference,
    /// Number of estimated parameters.
    pub n_params: usize,
    /// Cov(θ̂) ≈ c·σ̂²·P: the estimator's factor c ([`EstimatorPlugin::covariance_scale`]).
    pub covariance_scale: f64,
}

/// A residual-test plug-in: listed in `[tests] enabled`, its knobs in `[tests.<NAME>]`.
pub trait TestPlugin: Send + Sync + 'static {
    /// Name in `[tests] enabled`.
    const NAME: &'static str;
    /// One line for `fdi plugins`.
    const ABOUT: &'static str;
    /// The plug-in's table.
    type Config: PluginConfig;

    /// Checks the table (keys relative to it).
    fn validate(cfg: &Self::Config, ctx: &TestContext) -> Result<(), ConfigIssue>;
    /// The shape of the calibrated acceptance region: [`Mode::TwoSided`] for a statistic that alarms
    /// on both tails (a signed mean statistic, a variance ratio), [`Mode::Upper`] for one that alarms
    /// on large values only.
    fn calibration_region(cfg: &Self::Config) -> Mode;
    /// True when the test's state depends on its own alarms (it restarts after one): its calibrated
    /// threshold then needs a second copy of the test instead of a reclassification of its statistic.
    fn restarts_after_alarm(cfg: &Self::Config) -> bool;
    /// Axis label of the statistic, e.g. `"χ² statistic β(k)"`.
    fn statistic_label(cfg: &Self::Config) -> String;
    /// Whether figures show the statistic on a log axis (a display choice; default linear).
    fn log_scale(_cfg: &Self::Config) -> bool {
        false
    }
    /// Builds the test for scalar `T` with the given threshold (nominal, or calibrated bounds).
    fn build<T: Real>(
        cfg: &Self::Config,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError>;
}

/// A residual test with its configuration resolved (object-safe form of [`TestPlugin`]).
pub trait TestSetup: Send + Sync + Debug {
    /// Plug-in name.
    fn name(&self) -> &'static str;
    /// The configuration as JSON.
    fn config_json(&self) -> serde_json::Value;
    /// See [`TestPlugin::calibration_region`].
    fn calibration_region(&self) -> Mode;
    /// See [`TestPlugin::restarts_after_alarm`].
    fn restarts_after_alarm(&self) -> bool;
    /// See [`TestPlugin::statistic_label`].
    fn statistic_label(&self) -> String;
    /// See [`TestPlugin::log_scale`].
    fn log_scale(&self) -> bool;
    /// Builds the f64 test.
    fn build_f64(&self, th: Threshold) -> Result<Box<dyn ResidualTest<f64>>, FdiError>;
    /// Builds the f32 test.
    fn build_f32(&self, th: Threshold) -> Result<Box<dyn ResidualTest<f32>>, FdiError>;
}

struct TestWith<P: TestPlugin> {
    cfg: P::Config,
    ctx: TestContext,
}

impl<P: TestPlugin> Debug for TestWith<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {:?}", P::NAME, self.cfg)
    }
}

impl<P: TestPlugin> TestSetup for TestWith<P> {
    fn name(&self) -> &'static str {
        P::NAME
    }
    fn config_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.cfg).unwrap_or(serde_json::Value::Null)
    }
    fn calibration_region(&self) -> Mode {
        P::calibration_region(&self.cfg)
    }
    fn restarts_after_alarm(&self) -> bool {
        P::restarts_after_alarm(&self.cfg)
    }
    fn statistic_label(&self) -> String {
        P::statistic_label(&self.cfg)
    }
    fn log_scale(&self) -> bool {
        P::log_scale(&self.cfg)
    }
    fn build_f64(&self, th: Threshold) -> Result<Box<dyn ResidualTest<f64>>, FdiError> {
        P::build::<f64>(&self.cfg, &self.ctx, th)
    }
    fn build_f32(&self, th: Threshold) -> Result<Box<dyn ResidualTest<f32>>, FdiError> {
        P::build::<f32>(&self.cfg, &self.ctx, th)
    }
}

/// The detector scalars: f32 and f64. Builds a residual test of a [`TestSetup`] for `Self`.
pub trait Scalar: Real {
    /// `"f32"` or `"f64"`.
    const NAME: &'static str;
    /// Builds `t` for this scalar.
    fn build_test(
        t: &dyn TestSetup,
        th: Threshold,
    ) -> Result<Box<dyn ResidualTest<Self>>, FdiError>;
}

impl Scalar for f64 {
    const NAME: &'static str = "f64";
    fn build_test(
        t: &dyn TestSetup,
        th: Threshold,
    ) -> Result<Box<dyn ResidualTest<f64>>, FdiError> {
        t.build_f64(th)
    }
}

impl Scalar for f32 {
    const NAME: &'static str = "f32";
    fn build_test(
        t: &dyn TestSetup,
        th: Threshold,
    ) -> Result<Box<dyn ResidualTest<f32>>, FdiError> {
        t.build_f32(th)
    }
}

// ---------------------------------------------------------------------------------------------
// Model structures
// ---------------------------------------------------------------------------------------------

/// What a structure's `build` gets.
#[derive(Clone, Debug)]
pub struct StructureContext {
    /// Sampling period, s.
    pub dt: f64,
    /// Constants the plant offers ([`Identification::known`]).
    pub known: Vec<(&'static str, f64)>,
}

impl StructureContext {
    /// A known constant by name.
    pub fn known(&self, name: &str) -> Option<f64> {
        self.known.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }
}

/// Receives the concrete structure a [`StructurePlugin`] built, with its delta-form P(0) diagonal
/// (SPEC 3.5).
pub trait StructureVisitor<T: Real> {
    /// What the visit returns.
    type Output;
    /// Takes the structure.
    fn visit<M>(self, model: M, p0_diagonal: PVec<T, M::Np>) -> Result<Self::Output, AppError>
    where
        M: ModelStructure<T = T> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
        PMat<T, M::Np>: Send,
        PVec<T, M::Np>: Send;
}

/// A model-structure plug-in: `[structure] kind = "<NAME>"`, its config in `[structure.<NAME>]`.
pub trait StructurePlugin: Send + Sync + 'static {
    /// Name in scenario files (also the plant's [`PlantPlugin::identification`] key).
    const NAME: &'static str;
    /// One line for `fdi plugins`.
    const ABOUT: &'static str;
    /// The plug-in's table.
    type Config: PluginConfig;

    /// Checks the table for sampling period `dt`.
    fn validate(cfg: &Self::Config, dt: f64) -> Result<(), ConfigIssue>;
    /// Units of the model parameters (`info().model_names` order) given the plant's signal units.
    fn model_units(cfg: &Self::Config, signals: &Signals) -> Vec<String>;
    /// Builds the structure for scalar `T` and operator form `F` and hands it to `v`.
    fn build<T: Real, F: Form, V: StructureVisitor<T>>(
        cfg: &Self::Config,
        ctx: &StructureContext,
        v: V,
    ) -> Result<V::Output, AppError>;
}

// ---------------------------------------------------------------------------------------------
// Estimators
// ---------------------------------------------------------------------------------------------

/// The operator forms of the library, for plug-ins whose arithmetic only knows delta and shift: the
/// direct-form filters use the shift estimator (SPEC 3.1, 4.2).
pub trait EstimatorForm: Form {
    /// The estimator kernel's form.
    type Kernel: fdi_estimators::RlsForm;
}
impl EstimatorForm for fdi_traits::Delta {
    type Kernel = fdi_traits::Delta;
}
impl EstimatorForm for fdi_traits::Shift {
    type Kernel = fdi_traits::Shift;
}
impl EstimatorForm for fdi_traits::DirectForm {
    type Kernel = fdi_traits::Shift;
}

/// What an estimator's `build` gets.
#[derive(Clone, Debug)]
pub struct EstimatorContext<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Sampling period, s.
    pub dt: f64,
    /// The structure's delta-form P(0) (SPEC 3.5); a shift-form estimator rescales it (SPEC 4.2).
    pub p0: PMat<T, Np>,
}

/// Receives the concrete estimator an [`EstimatorPlugin`] built.
pub trait EstimatorVisitor<T: Real, Np: Dim> {
    /// What the visit returns.
    type Output;
    /// Takes the estimator.
    fn visit<E>(self, est: E) -> Result<Self::Output, AppError>
    where
        E: Estimator<T = T, Np = Np> + 'static,
        DefaultAllocator: ParamAlloc<Np>;
}

/// An estimator plug-in: `[estimator] kind = "<NAME>"`, its config in `[estimator.<NAME>]`.
pub trait EstimatorPlugin: Send + Sync + 'static {
    /// Name in scenario files.
    const NAME: &'static str;
    /// One line for `fdi plugins`.
    const ABOUT: &'static str;
    /// The plug-in's table.
    type Config: PluginConfig;

    /// Checks the table for sampling period `dt` and operator form `form`.
    fn validate(cfg: &Self::Config, dt: f64, form: OperatorForm) -> Result<(), ConfigIssue>;
    /// Cov(θ̂) ≈ c·σ̂²·P(k) for this estimator's P in `form`: the factor c (the parameter-change test
    /// needs it; e.g. 1 for the classical shift RLS, dt·λz/Γ for the hybrid delta RLS, SPEC 4.2).
    fn covariance_scale(cfg: &Self::Config, form: OperatorForm, dt: f64) -> f64;
    /// Builds the estimator for scalar `T`, form `F` and dimension `Np` and hands it to `v`.
    fn build<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        cfg: &Self::Config,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Result<V::Output, AppError>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send;
}

// ---------------------------------------------------------------------------------------------
// Descriptions and parsing, shared by every kind
// ---------------------------------------------------------------------------------------------

/// A registered plug-in as `fdi plugins` lists it.
#[derive(Clone, Debug, Serialize)]
pub struct PluginInfo {
    /// `plant`, `structure`, `estimator` or `test`.
    pub kind: &'static str,
    /// Name.
    pub name: &'static str,
    /// One line.
    pub about: &'static str,
    /// Its table with every key at its default.
    pub defaults: toml::Table,
}

/// Where a plug-in table went wrong, before the application adds the file and the table path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TableError {
    /// The table does not deserialize (unknown key, wrong type): the parser's message.
    Parse(String),
    /// A value out of range.
    Value(ConfigIssue),
}

fn parse_table<C: PluginConfig>(table: Option<&toml::Table>) -> Result<C, TableError> {
    match table {
        None => Ok(C::default()),
        Some(t) => {
            serde_path_to_error::deserialize::<_, C>(toml::Value::Table(t.clone())).map_err(|e| {
                // Name the key relative to the table (`controller.kp`) as the application expects.
                let path = e.path().to_string();
                let m = e.into_inner().to_string();
                // `unknown field `x`` / `missing field `x``: x is inside the table at `path`.
                let field = (m.starts_with("unknown field") || m.starts_with("missing field"))
                    .then(|| m.split('`').nth(1).map(str::to_string))
                    .flatten();
                let key = match (path.as_str(), field) {
                    (".", Some(f)) => f,
                    (".", None) => return TableError::Parse(m),
                    // An unknown field's path already ends with it.
                    (p, Some(f)) if p == f || p.ends_with(&format!(".{f}")) => p.to_string(),
                    (p, Some(f)) => format!("{p}.{f}"),
                    (p, None) => p.to_string(),
                };
                TableError::Parse(format!("`{key}`: {m}"))
            })
        }
    }
}

fn defaults_of<C: PluginConfig>() -> toml::Table {
    match toml::Value::try_from(C::default()) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    }
}

/// A registered plant (object-safe).
pub trait PlantEntry: Send + Sync {
    /// Description.
    fn info(&self) -> PluginInfo;
    /// Parses and validates `[plant.<name>]`.
    fn setup(
        &self,
        table: Option<&toml::Table>,
        dt: f64,
    ) -> Result<Arc<dyn PlantSetup>, TableError>;
}

struct PlantReg<P>(std::marker::PhantomData<fn() -> P>);

impl<P: PlantPlugin> PlantEntry for PlantReg<P> {
    fn info(&self) -> PluginInfo {
        PluginInfo {
            kind: "plant",
            name: P::NAME,
            about: P::ABOUT,
            defaults: defaults_of::<P::Config>(),
        }
    }
    fn setup(
        &self,
        table: Option<&toml::Table>,
        dt: f64,
    ) -> Result<Arc<dyn PlantSetup>, TableError> {
        let cfg: P::Config = parse_table(table)?;
        P::validate(&cfg, dt).map_err(TableError::Value)?;
        Ok(Arc::new(PlantWith::<P>(cfg)))
    }
}

/// A registered residual test (object-safe).
pub trait TestEntry: Send + Sync {
    /// Description.
    fn info(&self) -> PluginInfo;
    /// Parses and validates `[tests.<name>]`.
    fn setup(
        &self,
        table: Option<&toml::Table>,
        ctx: &TestContext,
    ) -> Result<Arc<dyn TestSetup>, TableError>;
}

struct TestReg<P>(std::marker::PhantomData<fn() -> P>);

impl<P: TestPlugin> TestEntry for TestReg<P> {
    fn info(&self) -> PluginInfo {
        PluginInfo {
            kind: "test",
            name: P::NAME,
            about: P::ABOUT,
            defaults: defaults_of::<P::Config>(),
        }
    }
    fn setup(
        &self,
        table: Option<&toml::Table>,
        ctx: &TestContext,
    ) -> Result<Arc<dyn TestSetup>, TableError> {
        let cfg: P::Config = parse_table(table)?;
        P::validate(&cfg, ctx).map_err(TableError::Value)?;
        Ok(Arc::new(TestWith::<P> { cfg, ctx: *ctx }))
    }
}

/// A structure's configuration, parsed and validated, type-erased until the engine downcasts it.
#[derive(Clone)]
pub struct StructureSetup {
    /// Plug-in name.
    pub name: &'static str,
    /// The typed config (`S::Config`).
    pub config: Arc<dyn Any + Send + Sync>,
    /// The configuration as JSON.
    pub json: serde_json::Value,
    /// Units of its model parameters for the plant's signals.
    pub units: fn(&(dyn Any + Send + Sync), &Signals) -> Vec<String>,
}

impl Debug for StructureSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StructureSetup({}, {})", self.name, self.json)
    }
}

/// An estimator's configuration, parsed and validated, type-erased until the engine downcasts it.
#[derive(Clone)]
pub struct EstimatorSetup {
    /// Plug-in name.
    pub name: &'static str,
    /// The typed config (`E::Config`).
    pub config: Arc<dyn Any + Send + Sync>,
    /// The configuration as JSON.
    pub json: serde_json::Value,
    /// [`EstimatorPlugin::covariance_scale`] of this configuration.
    pub covariance_scale: f64,
}

impl Debug for EstimatorSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EstimatorSetup({}, {})", self.name, self.json)
    }
}

fn internal_downcast(what: &str) -> AppError {
    AppError::Internal(format!(
        "the {what} configuration does not belong to the plug-in that resolved it"
    ))
}

/// A type-level list of structure plug-ins: `()` or `(S, Rest)`.
pub trait StructureList: Send + Sync + 'static {
    /// Descriptions, in registration order.
    fn infos(out: &mut Vec<PluginInfo>);
    /// Parses and validates `[structure.<name>]`; `None` if no plug-in has that name.
    fn setup(
        name: &str,
        table: Option<&toml::Table>,
        dt: f64,
    ) -> Option<Result<StructureSetup, TableError>>;
    /// Builds the named structure for `T`, `F` and visits it; `None` if no plug-in has that name.
    fn visit<T: Real, F: Form, V: StructureVisitor<T>>(
        setup: &StructureSetup,
        ctx: &StructureContext,
        v: V,
    ) -> Option<Result<V::Output, AppError>>;
}

impl StructureList for () {
    fn infos(_out: &mut Vec<PluginInfo>) {}
    fn setup(
        _: &str,
        _: Option<&toml::Table>,
        _: f64,
    ) -> Option<Result<StructureSetup, TableError>> {
        None
    }
    fn visit<T: Real, F: Form, V: StructureVisitor<T>>(
        _: &StructureSetup,
        _: &StructureContext,
        _: V,
    ) -> Option<Result<V::Output, AppError>> {
        None
    }
}

impl<S: StructurePlugin, R: StructureList> StructureList for (S, R) {
    fn infos(out: &mut Vec<PluginInfo>) {
        R::infos(out);
        out.push(PluginInfo {
            kind: "structure",
            name: S::NAME,
            about: S::ABOUT,
            defaults: defaults_of::<S::Config>(),
        });
    }
    fn setup(
        name: &str,
        table: Option<&toml::Table>,
        dt: f64,
    ) -> Option<Result<StructureSetup, TableError>> {
        if name != S::NAME {
            return R::setup(name, table, dt);
        }
        Some((|| {
            let cfg: S::Config = parse_table(table)?;
            S::validate(&cfg, dt).map_err(TableError::Value)?;
            let json = serde_json::to_value(&cfg).unwrap_or(serde_json::Value::Null);
            fn units<S: StructurePlugin>(c: &(dyn Any + Send + Sync), s: &Signals) -> Vec<String> {
                c.downcast_ref::<S::Config>()
                    .map(|c| S::model_units(c, s))
                    .unwrap_or_default()
            }
            Ok(StructureSetup {
                name: S::NAME,
                config: Arc::new(cfg),
                json,
                units: units::<S>,
            })
        })())
    }
    fn visit<T: Real, F: Form, V: StructureVisitor<T>>(
        setup: &StructureSetup,
        ctx: &StructureContext,
        v: V,
    ) -> Option<Result<V::Output, AppError>> {
        if setup.name != S::NAME {
            return R::visit::<T, F, V>(setup, ctx, v);
        }
        Some(match setup.config.downcast_ref::<S::Config>() {
            Some(cfg) => S::build::<T, F, V>(cfg, ctx, v),
            None => Err(internal_downcast("structure")),
        })
    }
}

/// A type-level list of estimator plug-ins: `()` or `(E, Rest)`.
pub trait EstimatorList: Send + Sync + 'static {
    /// Descriptions, in registration order.
    fn infos(out: &mut Vec<PluginInfo>);
    /// Parses and validates `[estimator.<name>]`; `None` if no plug-in has that name.
    fn setup(
        name: &str,
        table: Option<&toml::Table>,
        dt: f64,
        form: OperatorForm,
    ) -> Option<Result<EstimatorSetup, TableError>>;
    /// Builds the named estimator and visits it; `None` if no plug-in has that name.
    fn visit<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        setup: &EstimatorSetup,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Option<Result<V::Output, AppError>>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send;
}

impl EstimatorList for () {
    fn infos(_out: &mut Vec<PluginInfo>) {}
    fn setup(
        _: &str,
        _: Option<&toml::Table>,
        _: f64,
        _: OperatorForm,
    ) -> Option<Result<EstimatorSetup, TableError>> {
        None
    }
    fn visit<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        _: &EstimatorSetup,
        _: &EstimatorContext<T, Np>,
        _: V,
    ) -> Option<Result<V::Output, AppError>>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send,
    {
        None
    }
}

impl<E: EstimatorPlugin, R: EstimatorList> EstimatorList for (E, R) {
    fn infos(out: &mut Vec<PluginInfo>) {
        R::infos(out);
        out.push(PluginInfo {
            kind: "estimator",
            name: E::NAME,
            about: E::ABOUT,
            defaults: defaults_of::<E::Config>(),
        });
    }
    fn setup(
        name: &str,
        table: Option<&toml::Table>,
        dt: f64,
        form: OperatorForm,
    ) -> Option<Result<EstimatorSetup, TableError>> {
        if name != E::NAME {
            return R::setup(name, table, dt, form);
        }
        Some((|| {
            let cfg: E::Config = parse_table(table)?;
            E::validate(&cfg, dt, form).map_err(TableError::Value)?;
            let json = serde_json::to_value(&cfg).unwrap_or(serde_json::Value::Null);
            let covariance_scale = E::covariance_scale(&cfg, form, dt);
            Ok(EstimatorSetup {
                name: E::NAME,
                config: Arc::new(cfg),
                json,
                covariance_scale,
            })
        })())
    }
    fn visit<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        setup: &EstimatorSetup,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Option<Result<V::Output, AppError>>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send,
    {
        if setup.name != E::NAME {
            return R::visit::<T, F, Np, V>(setup, ctx, v);
        }
        Some(match setup.config.downcast_ref::<E::Config>() {
            Some(cfg) => E::build::<T, F, Np, V>(cfg, ctx, v),
            None => Err(internal_downcast("estimator")),
        })
    }
}

/// Builds a [`DetectorFactory`](crate::engine::DetectorFactory) for a resolved model choice; an
/// instance of [`crate::engine::factory`] for the registered lists.
pub type FactoryFn =
    fn(&crate::engine::ModelChoice) -> Result<Box<dyn crate::engine::DetectorFactory>, AppError>;

/// Parses and validates a structure table; `None` for an unknown name.
pub type StructureSetupFn =
    fn(&str, Option<&toml::Table>, f64) -> Option<Result<StructureSetup, TableError>>;

/// Parses and validates an estimator table; `None` for an unknown name.
pub type EstimatorSetupFn =
    fn(&str, Option<&toml::Table>, f64, OperatorForm) -> Option<Result<EstimatorSetup, TableError>>;

/// Everything registered: what scenario files are resolved against.
#[derive(Clone)]
pub struct Registry {
    pub(crate) plants: Vec<Arc<dyn PlantEntry>>,
    pub(crate) tests: Vec<Arc<dyn TestEntry>>,
    pub(crate) structures: Vec<PluginInfo>,
    pub(crate) estimators: Vec<PluginInfo>,
    pub(crate) structure_setup: StructureSetupFn,
    pub(crate) estimator_setup: EstimatorSetupFn,
    pub(crate) factory: FactoryFn,
}

impl Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("plants", &self.plant_names())
            .field("structures", &self.structure_names())
            .field("estimators", &self.estimator_names())
            .field("tests", &self.test_names())
            .finish()
    }
}

impl Registry {
    /// A registry with the given structure and estimator lists and no plants or tests.
    pub fn with_lists<Ss: StructureList, Es: EstimatorList>() -> Registry {
        let mut structures = Vec::new();
        Ss::infos(&mut structures);
        let mut estimators = Vec::new();
        Es::infos(&mut estimators);
        Registry {
            plants: Vec::new(),
            tests: Vec::new(),
            structures,
            estimators,
            structure_setup: Ss::setup,
            estimator_setup: Es::setup,
            factory: crate::engine::factory::<Ss, Es>,
        }
    }

    /// The same plants and tests with other structure and estimator lists.
    pub fn rebind<Ss: StructureList, Es: EstimatorList>(self) -> Registry {
        let mut r = Registry::with_lists::<Ss, Es>();
        r.plants = self.plants;
        r.tests = self.tests;
        r
    }

    /// Registers a plant (a later one with the same name replaces the earlier).
    pub fn add_plant<P: PlantPlugin>(&mut self) {
        self.plants.retain(|p| p.info().name != P::NAME);
        self.plants
            .push(Arc::new(PlantReg::<P>(std::marker::PhantomData)));
    }

    /// Registers a residual test (a later one with the same name replaces the earlier).
    pub fn add_test<P: TestPlugin>(&mut self) {
        self.tests.retain(|t| t.info().name != P::NAME);
        self.tests
            .push(Arc::new(TestReg::<P>(std::marker::PhantomData)));
    }

    /// The plant named `name`.
    pub fn plant(&self, name: &str) -> Option<&Arc<dyn PlantEntry>> {
        self.plants.iter().find(|p| p.info().name == name)
    }

    /// The residual test named `name`.
    pub fn test(&self, name: &str) -> Option<&Arc<dyn TestEntry>> {
        self.tests.iter().find(|p| p.info().name == name)
    }

    /// Registered plant names.
    pub fn plant_names(&self) -> Vec<&'static str> {
        self.plants.iter().map(|p| p.info().name).collect()
    }

    /// Registered structure names.
    pub fn structure_names(&self) -> Vec<&'static str> {
        self.structures.iter().map(|p| p.name).collect()
    }

    /// Registered estimator names.
    pub fn estimator_names(&self) -> Vec<&'static str> {
        self.estimators.iter().map(|p| p.name).collect()
    }

    /// Registered residual-test names.
    pub fn test_names(&self) -> Vec<&'static str> {
        self.tests.iter().map(|p| p.info().name).collect()
    }

    /// The default value at a dotted key: from the default scenario, or from the plug-in table the
    /// key is in (`tests.chi2.window` → the `chi2` test's default `window`).
    pub fn default_value(&self, key: &str) -> Option<toml::Value> {
        let parts: Vec<&str> = key.split('.').collect();
        let walk = |mut v: &toml::Value, rest: &[&str]| -> Option<toml::Value> {
            for p in rest {
                v = v.as_table()?.get(*p)?;
            }
            Some(v.clone())
        };
        if let Ok(doc) = toml::from_str::<toml::Value>(crate::scenario::DEFAULT_TOML)
            && let Some(v) = walk(&doc, &parts)
        {
            return Some(v);
        }
        let (section, name) = (parts.first()?, parts.get(1)?);
        let kind = match *section {
            "plant" => "plant",
            "structure" => "structure",
            "estimator" => "estimator",
            "tests" => "test",
            _ => return None,
        };
        let info = self
            .infos()
            .into_iter()
            .find(|i| i.kind == kind && i.name == *name)?;
        walk(&toml::Value::Table(info.defaults), &parts[2..])
    }

    /// Every registered plug-in, by kind and registration order.
    pub fn infos(&self) -> Vec<PluginInfo> {
        let mut v: Vec<PluginInfo> = self.plants.iter().map(|p| p.info()).collect();
        v.extend(self.structures.iter().cloned());
        v.extend(self.estimators.iter().cloned());
        v.extend(self.tests.iter().map(|t| t.info()));
        v
    }
}
