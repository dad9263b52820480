//! Type erasure once per experiment: from a resolved model choice (structure, estimator, operator
//! form, scalar) to a [`DetectorFactory`] whose detectors run a monomorphised per-sample loop.
//!
//! The runtime choices are turned into types exactly here: [`factory`] matches the scalar and the
//! form, then asks the registered [`StructureList`] to build the named structure (which may pick its
//! own concrete type, e.g. with or without the offset regressor), wraps it with the plant's physical
//! map ([`Mapped`]), and asks the [`EstimatorList`] to build the named estimator for that structure's
//! scalar and dimension. The pair becomes one [`Detector<M, E>`] behind `Box<dyn RunDetector>`,
//! built afresh for every run by the experiment's [`DetectorFactory`]: one virtual call per run, none
//! per sample inside the chain. [`visit_detector`] hands the concrete detector to any
//! [`DetectorVisitor`] (the benches time `Detector::step` through it).

use std::sync::Arc;

use nalgebra::DefaultAllocator;

use fdi_delta::structure::Mapped;
use fdi_tests::Threshold;
use fdi_traits::{
    Delta, DirectForm, Estimator, FdiError, GuardCounters, ModelStructure, OperatorForm, PMat,
    PVec, ParamAlloc, PhysicalMap, Shift, StructureInfo,
};

use crate::detector::{Detector, Observer, Source};
use crate::error::AppError;
use crate::registry::{
    EstimatorContext, EstimatorList, EstimatorSetup, EstimatorVisitor, Scalar, StructureContext,
    StructureList, StructureSetup, StructureVisitor, TestSetup,
};

/// The detector's word length.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScalarName {
    /// Double precision.
    F64,
    /// Single precision.
    F32,
    /// Fixed point, 15 fractional bits in a 64-bit word ([`fdi_traits::fixed::Q15`]).
    Q15,
    /// Fixed point, 31 fractional bits in a 64-bit word ([`fdi_traits::fixed::Q31`]).
    Q31,
}

impl ScalarName {
    /// The name as written in scenario files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ScalarName::F64 => "f64",
            ScalarName::F32 => "f32",
            ScalarName::Q15 => "q15",
            ScalarName::Q31 => "q31",
        }
    }

    /// True for the fixed-point scalars.
    pub fn is_fixed(self) -> bool {
        matches!(self, ScalarName::Q15 | ScalarName::Q31)
    }
}

/// The operator form of the filters and the estimator, as written in scenario files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FormName {
    /// Delta filters, delta estimator.
    Delta,
    /// State-space shift filters, shift estimator (λz = 1 − λ·dt, equivalent P(0)).
    Shift,
    /// Direct-form z filters, shift estimator (the classic implementation; word-length study).
    Direct,
}

impl FormName {
    /// The library's operator form.
    pub fn operator(self) -> OperatorForm {
        match self {
            FormName::Delta => OperatorForm::Delta,
            FormName::Shift => OperatorForm::Shift,
            FormName::Direct => OperatorForm::DirectForm,
        }
    }
}

/// Everything needed to build the detector type of an experiment.
#[derive(Clone)]
pub struct ModelChoice {
    /// Sampling period, s.
    pub dt: f64,
    /// Word length.
    pub scalar: ScalarName,
    /// Operator form.
    pub form: FormName,
    /// The structure and its configuration.
    pub structure: StructureSetup,
    /// The estimator and its configuration.
    pub estimator: EstimatorSetup,
    /// Constants the plant offers the structure.
    pub known: Vec<(&'static str, f64)>,
    /// The plant's physical map for this structure (`None`: no physical parameters).
    pub map: Option<Arc<dyn PhysicalMap>>,
}

impl std::fmt::Debug for ModelChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelChoice")
            .field("dt", &self.dt)
            .field("scalar", &self.scalar)
            .field("form", &self.form)
            .field("structure", &self.structure)
            .field("estimator", &self.estimator)
            .field("known", &self.known)
            .field("physical", &self.map.as_ref().map(|m| m.physical_names()))
            .finish()
    }
}

/// One residual test of a bank with the threshold it runs with.
#[derive(Clone, Debug)]
pub struct BankEntry {
    /// The test.
    pub test: Arc<dyn TestSetup>,
    /// Its threshold.
    pub threshold: Threshold,
}

/// Makes detectors of one concrete type, one per run.
pub trait DetectorFactory: Send + Sync {
    /// The structure's names (θ, model and physical parameters).
    fn info(&self) -> &StructureInfo;
    /// Number of estimated parameters.
    fn n_params(&self) -> usize;
    /// A fresh detector with the given bank of residual tests.
    fn make(&self, bank: &[BankEntry]) -> Result<Box<dyn RunDetector>, AppError>;
    /// A fresh group of [`crate::lanes::WIDTH`] runs in lock-step with the given bank, or `None`
    /// when this choice has no lock-step form (then the lanes engine runs it scalar).
    fn make_group(
        &self,
        _bank: &[BankEntry],
    ) -> Result<Option<Box<dyn crate::lanes::GroupDetector>>, AppError> {
        Ok(None)
    }
}

/// One run's detector, type-erased: the loop over samples runs inside, monomorphised.
pub trait RunDetector {
    /// Runs `steps` samples of `src` through the chain, calling every observer after each sample.
    fn run(
        &mut self,
        src: &mut dyn Source,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), AppError>;
    /// Physical parameters of θ given as f64 values (e.g. a window mean of θ̂).
    fn physical_of(&self, theta: &[f64]) -> Result<Vec<f64>, FdiError>;
    /// The structure at θ (f64 values) predicting `y[start..]` one step ahead and simulating it
    /// from `u` ([`fdi_delta::validate::predict`]).
    fn predict(
        &self,
        theta: &[f64],
        u: &[f64],
        y: &[f64],
        start: usize,
        scale: f64,
        limit: f64,
    ) -> Result<fdi_delta::validate::Predictions, FdiError>;
    /// The estimator's guard counters, with `overflows` the fixed-point saturations of this
    /// detector's thread since the detector was built (0 for floating point; see
    /// [`fdi_traits::fixed`]: a run builds and runs its detector on one thread).
    fn counters(&self) -> GuardCounters;
    /// Samples seen as missing.
    fn missing(&self) -> u64;
    /// Names of the tests in the bank, as they report themselves.
    fn test_names(&self) -> Vec<String>;
    /// The structure's names.
    fn info(&self) -> StructureInfo;
    /// Number of estimated parameters.
    fn n_params(&self) -> usize;
}

fn build_bank<T: Scalar>(
    bank: &[BankEntry],
) -> Result<Vec<Box<dyn fdi_traits::ResidualTest<T>>>, AppError> {
    bank.iter()
        .map(|b| T::build_test(b.test.as_ref(), b.threshold).map_err(AppError::from))
        .collect()
}

/// The factory of a model choice: builds the structure and the estimator anew for every run (a few
/// microseconds once per run; the per-sample chain is what is monomorphised), so neither needs to be
/// shared between threads.
struct ChoiceFactory {
    choice: ModelChoice,
    info: StructureInfo,
    n_params: usize,
    make: MakeFn,
    make_group: MakeGroupFn,
}

type MakeFn = fn(&ModelChoice, &[BankEntry]) -> Result<Box<dyn RunDetector>, AppError>;
type MakeGroupFn = fn(
    &ModelChoice,
    &[BankEntry],
) -> Result<Option<Box<dyn crate::lanes::GroupDetector>>, AppError>;

impl DetectorFactory for ChoiceFactory {
    fn info(&self) -> &StructureInfo {
        &self.info
    }
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn make(&self, bank: &[BankEntry]) -> Result<Box<dyn RunDetector>, AppError> {
        (self.make)(&self.choice, bank)
    }
    fn make_group(
        &self,
        bank: &[BankEntry],
    ) -> Result<Option<Box<dyn crate::lanes::GroupDetector>>, AppError> {
        (self.make_group)(&self.choice, bank)
    }
}

impl<M, E> RunDetector for Detector<M, E>
where
    M: ModelStructure,
    E: Estimator<T = M::T, Np = M::Np>,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    fn run(
        &mut self,
        src: &mut dyn Source,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), AppError> {
        crate::detector::run(self, src, steps, observers)
    }
    fn physical_of(&self, theta: &[f64]) -> Result<Vec<f64>, FdiError> {
        Detector::physical_of(self, theta)
    }
    fn predict(
        &self,
        theta: &[f64],
        u: &[f64],
        y: &[f64],
        start: usize,
        scale: f64,
        limit: f64,
    ) -> Result<fdi_delta::validate::Predictions, FdiError> {
        let v = self.theta_of(theta)?;
        fdi_delta::validate::predict(self.model(), &v, u, y, start, scale, limit)
    }
    fn counters(&self) -> GuardCounters {
        Detector::counters(self)
    }
    fn missing(&self) -> u64 {
        Detector::missing(self)
    }
    fn test_names(&self) -> Vec<String> {
        Detector::test_names(self)
    }
    fn info(&self) -> StructureInfo {
        self.model().info().clone()
    }
    fn n_params(&self) -> usize {
        self.theta().len()
    }
}

/// No physical map: no physical parameters.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoPhysicalMap;

impl PhysicalMap for NoPhysicalMap {
    fn physical_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn model_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn physical(&self, _model: &[f64], _out: &mut [f64]) -> Result<(), FdiError> {
        Ok(())
    }
}

/// Receives the concrete detector of a model choice (the per-sample loop's type).
pub trait DetectorVisitor {
    /// What the visit returns.
    type Output;
    /// Takes the detector.
    fn visit<M, E>(self, det: Detector<M, E>) -> Result<Self::Output, AppError>
    where
        M: ModelStructure + 'static,
        M::T: Scalar,
        E: Estimator<T = M::T, Np = M::Np> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>;
}

/// Boxes the detector as a [`RunDetector`].
struct Boxed;

impl DetectorVisitor for Boxed {
    type Output = Box<dyn RunDetector>;
    fn visit<M, E>(self, det: Detector<M, E>) -> Result<Self::Output, AppError>
    where
        M: ModelStructure + 'static,
        M::T: Scalar,
        E: Estimator<T = M::T, Np = M::Np> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        Ok(Box::new(det))
    }
}

struct WithStructure<'a, Es, D> {
    choice: &'a ModelChoice,
    bank: &'a [BankEntry],
    then: D,
    _es: std::marker::PhantomData<fn() -> Es>,
}

impl<T: Scalar, Es: EstimatorList, D: DetectorVisitor> StructureVisitor<T>
    for WithStructure<'_, Es, D>
{
    type Output = D::Output;

    fn visit<M>(self, model: M, p0: PVec<T, M::Np>) -> Result<Self::Output, AppError>
    where
        M: ModelStructure<T = T> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
        PMat<T, M::Np>: Send,
        PVec<T, M::Np>: Send,
    {
        let map: Arc<dyn PhysicalMap> = match &self.choice.map {
            Some(m) => m.clone(),
            None => Arc::new(NoPhysicalMap),
        };
        let name = self.choice.structure.name;
        let model = Mapped::named(model, map, name)?;
        let ctx = EstimatorContext {
            dt: self.choice.dt,
            p0: PMat::<T, M::Np>::from_diagonal(&p0),
        };
        let est = self.choice.estimator.name;
        let v = WithModel {
            model,
            bank: self.bank,
            then: self.then,
        };
        let out = match self.choice.form {
            FormName::Delta => Es::visit::<T, Delta, M::Np, _>(&self.choice.estimator, &ctx, v),
            FormName::Shift => Es::visit::<T, Shift, M::Np, _>(&self.choice.estimator, &ctx, v),
            FormName::Direct => {
                Es::visit::<T, DirectForm, M::Np, _>(&self.choice.estimator, &ctx, v)
            }
        };
        out.unwrap_or_else(|| {
            Err(AppError::Internal(format!(
                "estimator `{est}` was resolved but is not registered"
            )))
        })
    }
}

struct WithModel<'a, M, D> {
    model: M,
    bank: &'a [BankEntry],
    then: D,
}

impl<M, D: DetectorVisitor> EstimatorVisitor<M::T, M::Np> for WithModel<'_, M, D>
where
    M: ModelStructure + 'static,
    M::T: Scalar,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    type Output = D::Output;
    fn visit<E>(self, est: E) -> Result<Self::Output, AppError>
    where
        E: Estimator<T = M::T, Np = M::Np> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        let tests = build_bank::<M::T>(self.bank)?;
        self.then.visit(Detector::new(self.model, est, tests))
    }
}

fn with_scalar<T: Scalar, Ss: StructureList, Es: EstimatorList, D: DetectorVisitor>(
    c: &ModelChoice,
    bank: &[BankEntry],
    then: D,
) -> Result<D::Output, AppError> {
    let ctx = StructureContext {
        dt: c.dt,
        known: c.known.clone(),
    };
    let v = WithStructure::<Es, D> {
        choice: c,
        bank,
        then,
        _es: std::marker::PhantomData,
    };
    let out = match c.form {
        FormName::Delta => Ss::visit::<T, Delta, _>(&c.structure, &ctx, v),
        FormName::Shift => Ss::visit::<T, Shift, _>(&c.structure, &ctx, v),
        FormName::Direct => Ss::visit::<T, DirectForm, _>(&c.structure, &ctx, v),
    };
    out.unwrap_or_else(|| {
        Err(AppError::Internal(format!(
            "structure `{}` was resolved but is not registered",
            c.structure.name
        )))
    })
}

/// Builds the concrete detector of a model choice with the bank `bank` and hands it to `v` — the
/// one construction path of every detector (runs box it; benches time its `step` directly).
pub fn visit_detector<Ss: StructureList, Es: EstimatorList, D: DetectorVisitor>(
    c: &ModelChoice,
    bank: &[BankEntry],
    v: D,
) -> Result<D::Output, AppError> {
    match c.scalar {
        ScalarName::F64 => with_scalar::<f64, Ss, Es, D>(c, bank, v),
        ScalarName::F32 => with_scalar::<f32, Ss, Es, D>(c, bank, v),
        ScalarName::Q15 => with_scalar::<fdi_traits::fixed::Q15, Ss, Es, D>(c, bank, v),
        ScalarName::Q31 => with_scalar::<fdi_traits::fixed::Q31, Ss, Es, D>(c, bank, v),
    }
}

fn make<Ss: StructureList, Es: EstimatorList>(
    c: &ModelChoice,
    bank: &[BankEntry],
) -> Result<Box<dyn RunDetector>, AppError> {
    let base = fdi_traits::fixed::overflows();
    let det = visit_detector::<Ss, Es, _>(c, bank, Boxed)?;
    Ok(Box::new(Counted { det, base }))
}

/// Boxes the detector as `Any`, for the lanes engine's downcast to the types it has a lock-step
/// form of.
struct AnyBoxed;

impl DetectorVisitor for AnyBoxed {
    type Output = Box<dyn std::any::Any>;
    fn visit<M, E>(self, det: Detector<M, E>) -> Result<Self::Output, AppError>
    where
        M: ModelStructure + 'static,
        M::T: Scalar,
        E: Estimator<T = M::T, Np = M::Np> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        Ok(Box::new(det))
    }
}

fn make_group<Ss: StructureList, Es: EstimatorList>(
    c: &ModelChoice,
    bank: &[BankEntry],
) -> Result<Option<Box<dyn crate::lanes::GroupDetector>>, AppError> {
    // Lock-step forms exist for f64 only (fixed point counts per-thread overflows, f32 is not
    // grouped yet).
    if c.scalar != ScalarName::F64 {
        return Ok(None);
    }
    let dets = (0..crate::lanes::WIDTH)
        .map(|_| visit_detector::<Ss, Es, _>(c, bank, AnyBoxed))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(crate::lanes::group(dets))
}

/// A detector that adds its thread's fixed-point overflows since `base` to its counters.
struct Counted {
    det: Box<dyn RunDetector>,
    base: u64,
}

impl RunDetector for Counted {
    fn run(
        &mut self,
        src: &mut dyn Source,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), AppError> {
        let r = self.det.run(src, steps, observers);
        let n = fdi_traits::fixed::overflows().wrapping_sub(self.base);
        match r {
            // A numerical failure after saturations: say so (the saturations are the likely cause).
            Err(AppError::Fdi(
                e @ (FdiError::NonFinite { .. }
                | FdiError::Diverged { .. }
                | FdiError::NotPositiveDefinite { .. }),
            )) if n > 0 => Err(AppError::NumericalInput {
                source: e,
                hint: format!(
                    "{n} fixed-point saturations preceded it in this run: a value in the scaled coordinates exceeded the word's range (docs/numerics.md, \"Fixed point\"); check the structure's p0, y_scale and u_scale against the signals"
                ),
            }),
            r => r,
        }
    }
    fn physical_of(&self, theta: &[f64]) -> Result<Vec<f64>, FdiError> {
        self.det.physical_of(theta)
    }
    fn predict(
        &self,
        theta: &[f64],
        u: &[f64],
        y: &[f64],
        start: usize,
        scale: f64,
        limit: f64,
    ) -> Result<fdi_delta::validate::Predictions, FdiError> {
        self.det.predict(theta, u, y, start, scale, limit)
    }
    fn counters(&self) -> GuardCounters {
        let mut c = self.det.counters();
        c.overflows += fdi_traits::fixed::overflows().wrapping_sub(self.base);
        c
    }
    fn missing(&self) -> u64 {
        self.det.missing()
    }
    fn test_names(&self) -> Vec<String> {
        self.det.test_names()
    }
    fn info(&self) -> StructureInfo {
        self.det.info()
    }
    fn n_params(&self) -> usize {
        self.det.n_params()
    }
}

/// The factory for a model choice, with the structures `Ss` and estimators `Es` registered. Builds
/// one detector now, so that every error of the choice is reported before a run starts.
pub fn factory<Ss: StructureList, Es: EstimatorList>(
    c: &ModelChoice,
) -> Result<Box<dyn DetectorFactory>, AppError> {
    let probe = make::<Ss, Es>(c, &[])?;
    Ok(Box::new(ChoiceFactory {
        choice: c.clone(),
        info: probe.info(),
        n_params: probe.n_params(),
        make: make::<Ss, Es>,
        make_group: make_group::<Ss, Es>,
    }))
}
