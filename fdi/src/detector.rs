//! The per-sample chain — model structure → estimator → bank of residual tests — and the loop that
//! drives it from a signal source (a simulated plant or recorded data) while observers record only
//! what was asked for.
//!
//! The order inside one sample is SPEC 3.4: the source delivers the measured output y(k) and the
//! input u(k) the controller applied at k; the structure builds φ(k) from filter states that hold
//! data up to k − 1 and then advances its filters; the estimator updates with (φ(k), y(k)) and returns
//! the a-priori residual ε(k); every residual test sees ε(k) and θ̂(k). Nothing here allocates per
//! sample.
//!
//! Quantisation to the detector's word length happens at exactly one place, [`Detector::step`]'s
//! conversion of the f64 signals to `T` (the ADC boundary, SPEC 9).

use std::borrow::Cow;

use nalgebra::DefaultAllocator;

use fdi_traits::{
    Decision, Estimator, FdiError, GuardCounters, Innovation, ModelStructure, Observation, PMat,
    PVec, ParamAlloc, Real, ResidualTest,
};

use crate::error::AppError;

/// A detector: structure, its filter state, estimator and a bank of residual tests.
pub struct Detector<M, E>
where
    M: ModelStructure,
    E: Estimator<T = M::T, Np = M::Np>,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    model: M,
    state: M::State,
    est: E,
    post: Post<M::T>,
    missing: u64,
    /// [u_s, y_s] of the structure's coordinates (the ADC divides by them).
    scale: [f64; 2],
    uses_excitation: bool,
    /// The auxiliary model's filter state, when the estimator
    /// [uses one](Estimator::uses_auxiliary_model).
    aux: Option<M::State>,
    /// The structure has no auxiliary form but the estimator needs one: returned by every step.
    aux_error: Option<FdiError>,
}

/// What follows the estimator update in a sample — the bank of residual tests and the f64 views
/// observers read — shared by [`Detector::step_excited`] and the lock-step lanes engine
/// (`crate::lanes`), which feeds it each lane's φ, innovation and θ̂.
pub(crate) struct Post<T: Real> {
    tests: Vec<Box<dyn ResidualTest<T>>>,
    decisions: Vec<Decision>,
    model_params: Vec<f64>,
    phi64: Vec<f64>,
    theta64: Vec<f64>,
    eps: f64,
    needs_cov: bool,
    y_scale: f64,
    /// Tests whose decisions the lock-step lanes engine writes itself (bit i: test i, through
    /// their [lock-step form](ResidualTest::lanes)); [`Post::finish`] does not update them.
    lane_decided: u64,
    /// From this sample on no observer reads the decisions ([`Observer::decisions_until`]): the
    /// tests are not updated and the view's `decisions` is empty.
    until: u64,
    /// The next sample at which an observer reads φ, θ̂ or the model parameters
    /// ([`Observer::estimates_from`]): before it the view's three are empty and not computed.
    /// Moved on by [`Post::observed`]; 0 outside a run (every view complete).
    estimates_next: u64,
    /// Every test of the bank is in `lane_decided`: [`Post::finish`] updates none.
    all_lane_decided: bool,
}

impl<T: Real> Post<T> {
    /// The start of a run (or of a batch of it) at sample `k0` with `observers`: what they read
    /// from here on ([`Observer::decisions_until`], [`Observer::estimates_from`]). Returns the
    /// samples' bound for the tests.
    pub(crate) fn begin(&mut self, observers: &[&mut dyn Observer], k0: u64) -> u64 {
        self.until = decisions_until(observers);
        self.estimates_next = estimates_from(observers, k0);
        self.until
    }

    /// After `observers` saw sample k: if the view carried the estimates, asks again from k + 1.
    #[inline(always)]
    pub(crate) fn observed(&mut self, observers: &[&mut dyn Observer], k: u64) {
        if k >= self.estimates_next {
            self.estimates_next = estimates_from(observers, k + 1);
        }
    }

    /// The end of a run: every later view complete again (a direct [`Detector::step`]).
    pub(crate) fn end(&mut self) {
        self.until = u64::MAX;
        self.estimates_next = 0;
    }

    /// Whether a test of the bank reads the covariance.
    pub(crate) fn needs_cov(&self) -> bool {
        self.needs_cov
    }

    /// The bank.
    pub(crate) fn tests(&self) -> &[Box<dyn ResidualTest<T>>] {
        &self.tests
    }

    /// Hands the tests of `mask` (bit i: test i) to the lanes engine, which from now on writes
    /// their decisions with [`Post::set_decision`].
    pub(crate) fn set_lane_decided(&mut self, mask: u64) {
        self.lane_decided = mask;
        self.all_lane_decided =
            (0..self.tests.len()).all(|i| mask.checked_shr(i as u32).unwrap_or(0) & 1 == 1);
    }

    /// Test `i`'s decision of the coming [`Post::finish`], computed by the lanes engine.
    #[inline(always)]
    pub(crate) fn set_decision(&mut self, i: usize, d: Decision) {
        self.decisions[i] = d;
    }

    /// The tests' update with sample k's innovation and θ̂ (and P if a test needs it), then the
    /// f64 views of the step (φ, θ̂ and the model parameters only from `estimates_next` on; `phi`
    /// writes φ(k) as f64 values into its argument, called only then).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn finish<M: ModelStructure<T = T>>(
        &mut self,
        model: &M,
        k: u64,
        missing: bool,
        phi: impl FnOnce(&mut [f64]),
        innov: Innovation<T>,
        theta: &PVec<T, M::Np>,
        cov: Option<&PMat<T, M::Np>>,
    ) -> StepView<'_>
    where
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        self.eps = innov.error.to_f64() * self.y_scale;
        let live = k < self.until;
        if live && !self.all_lane_decided {
            let obs = Observation {
                innovation: innov,
                theta: theta.as_slice(),
                covariance: cov.map(|c| c.as_slice()),
            };
            for (i, (t, d)) in self
                .tests
                .iter_mut()
                .zip(self.decisions.iter_mut())
                .enumerate()
            {
                if self.lane_decided.checked_shr(i as u32).unwrap_or(0) & 1 == 0 {
                    *d = t.update(&obs);
                }
            }
        }
        let estimates = k >= self.estimates_next;
        if estimates {
            phi(&mut self.phi64);
            model.model_parameters(theta, &mut self.model_params);
            fdi_traits::real::copy_to_f64(&mut self.theta64, theta.as_slice());
        }
        let none: &[f64] = &[];
        StepView {
            k,
            missing,
            eps: self.eps,
            phi: if estimates { &self.phi64 } else { none },
            theta: if estimates { &self.theta64 } else { none },
            model: if estimates { &self.model_params } else { none },
            decisions: if live { &self.decisions } else { &[] },
        }
    }
}

/// What one sample produced, borrowed from the detector (valid until the next step). φ and θ̂ are
/// given as f64 values (exact for both detector scalars), so observers are not generic.
#[derive(Debug)]
pub struct StepView<'a> {
    /// Sample index.
    pub k: u64,
    /// True when the sample was missing (NaN input or output): no estimator update.
    pub missing: bool,
    /// A-priori residual ε(k) in output units (NaN for a missing sample).
    pub eps: f64,
    /// φ(k) used in the update at k; empty before the run's [`Observer::estimates_from`].
    pub phi: &'a [f64],
    /// θ̂ after the update at k; empty before the run's [`Observer::estimates_from`].
    pub theta: &'a [f64],
    /// Named model parameters after the update at k (structure's `model_names` order); empty
    /// before the run's [`Observer::estimates_from`].
    pub model: &'a [f64],
    /// Each test's decision at k (bank order); empty from the run's
    /// [`Observer::decisions_until`] on.
    pub decisions: &'a [Decision],
}

impl<M, E> Detector<M, E>
where
    M: ModelStructure,
    E: Estimator<T = M::T, Np = M::Np>,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    /// Assembles a detector. The bank may be empty.
    pub fn new(model: M, est: E, tests: Vec<Box<dyn ResidualTest<M::T>>>) -> Self {
        let state = model.init_state();
        let scale = model.sample_scale();
        let n_model = model.info().model_names.len();
        let needs_cov = tests.iter().any(|t| t.needs_covariance());
        let uses_excitation = est.uses_excitation();
        // An auxiliary-model estimator needs the structure's auxiliary form: probed once here on a
        // scratch state, so a structure without it fails at the first sample with its typed error.
        let (aux, aux_error) = if est.uses_auxiliary_model() && !uses_excitation {
            let mut probe = model.init_state();
            match model.auxiliary_regress(&mut probe, 0, M::T::lit(0.0), est.theta()) {
                Ok(_) => (Some(model.init_state()), None),
                Err(e) => (None, Some(e)),
            }
        } else {
            (None, None)
        };
        let n = est.theta().len();
        Detector {
            post: Post {
                decisions: vec![Decision::Warmup; tests.len()],
                model_params: vec![0.0; n_model],
                tests,
                phi64: vec![0.0; n],
                theta64: vec![0.0; n],
                eps: f64::NAN,
                needs_cov,
                y_scale: scale[1],
                lane_decided: 0,
                until: u64::MAX,
                estimates_next: 0,
                all_lane_decided: false,
            },
            model,
            state,
            est,
            missing: 0,
            scale,
            uses_excitation,
            aux,
            aux_error,
        }
    }

    /// The model structure.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The estimator.
    pub fn estimator(&self) -> &E {
        &self.est
    }

    /// The structure, its filter state and the estimator, for callers that drive the two directly
    /// (the benches' split of a sample's cost).
    pub fn parts_mut(&mut self) -> (&M, &mut M::State, &mut E) {
        (&self.model, &mut self.state, &mut self.est)
    }

    /// Current θ̂.
    pub fn theta(&self) -> &PVec<M::T, M::Np> {
        self.est.theta()
    }

    /// Current covariance.
    pub fn covariance(&self) -> Cow<'_, PMat<M::T, M::Np>> {
        self.est.covariance()
    }

    /// The estimator's guard counters.
    pub fn counters(&self) -> GuardCounters {
        self.est.counters()
    }

    /// Names of the tests in the bank, in order.
    pub fn test_names(&self) -> Vec<String> {
        self.post
            .tests
            .iter()
            .map(|t| t.name().to_string())
            .collect()
    }

    /// Physical parameters of a θ given as f64 values (e.g. a window mean of θ̂), through the
    /// structure's map; errors if its length is wrong or the map fails.
    pub fn physical_of(&self, theta: &[f64]) -> Result<Vec<f64>, FdiError> {
        let v = self.theta_of(theta)?;
        Ok(self.model.physical_named(&v)?.values)
    }

    /// θ given as f64 values in the detector's scalar and dimension.
    pub fn theta_of(&self, theta: &[f64]) -> Result<PVec<M::T, M::Np>, FdiError> {
        let (np, _) = self.est.theta().shape_generic();
        if theta.len() != self.est.theta().len() {
            return Err(FdiError::DimensionMismatch {
                what: "theta",
                expected: self.est.theta().len(),
                found: theta.len(),
            });
        }
        Ok(PVec::<M::T, M::Np>::from_iterator_generic(
            np,
            nalgebra::U1,
            theta.iter().map(|x| M::T::lit(*x)),
        ))
    }

    /// Samples seen as missing so far.
    pub fn missing(&self) -> u64 {
        self.missing
    }

    /// One sample: measured output `y` and applied input `u`, both f64 (converted to `T` here, the
    /// ADC boundary).
    ///
    /// A missing sample (`u` or `y` not finite, e.g. `--nan skip` on recorded data or a sensor
    /// dropout) holds the filters for that sample, skips the estimator update and gives every test an
    /// invalid observation (its state does not change); it is counted.
    pub fn step(&mut self, k: u64, u: f64, y: f64) -> Result<StepView<'_>, FdiError> {
        self.step_excited(k, u, y, f64::NAN)
    }

    /// [`Detector::step`] with the excitation w(k) of the sample (NaN: unknown). Only an estimator
    /// that [uses the excitation](Estimator::uses_excitation) reads it (through
    /// [`Estimator::update_with_excitation`]); for it an unknown w is an error naming the sample.
    ///
    /// An estimator that [uses an auxiliary model](Estimator::uses_auxiliary_model) gets it here:
    /// when [`Estimator::auxiliary_theta`] is `None` the auxiliary filter state restarts from the
    /// measured one (data up to k − 1) and the update is [`Estimator::update`]; otherwise the
    /// structure's [`auxiliary_regress`](ModelStructure::auxiliary_regress) simulates sample k
    /// with that θ and the update is [`Estimator::update_with_instruments`]. A missing sample
    /// holds the auxiliary state too. A structure without the auxiliary form: its
    /// [`FdiError::Unsupported`] at the first sample.
    pub fn step_excited(
        &mut self,
        k: u64,
        u: f64,
        y: f64,
        w: f64,
    ) -> Result<StepView<'_>, FdiError> {
        if let Some(e) = &self.aux_error {
            return Err(e.clone());
        }
        let missing = fdi_traits::arith::finite_mask_of(&[u, y]) == 0;
        if missing {
            self.missing += 1;
        }
        // A non-finite sample reaches the structure as NaN: it holds every filter state and returns a
        // NaN target (fdi-delta's NaN policy); the estimator is then skipped. The ADC: scaled
        // coordinates divide by the typical magnitudes first (in f64), then `lit` rounds to nearest
        // — for fixed point a checked cast that saturates and counts an overflow out of range.
        let (uu, yy) = adc::<M::T>(self.scale, u, y);
        if let Some(aux) = &mut self.aux
            && !missing
            && self.est.auxiliary_theta().is_none()
        {
            // (Re)start of the auxiliary model from the measured filter state (up to k − 1).
            aux.clone_from(&self.state);
        }
        let reg = self.model.regress(&mut self.state, k, uu, yy);
        let innov = if missing {
            Innovation::missing(k)
        } else if self.uses_excitation {
            if !w.is_finite() {
                return Err(FdiError::Unsupported {
                    what: "excitation",
                    reason: format!(
                        "the estimator builds its instruments from the excitation w(k), which is unknown at sample {k} (recorded data without an excitation column, or a non-finite value); use an estimator that does not need it"
                    ),
                });
            }
            self.est
                .update_with_excitation(&reg, M::T::lit(w / self.scale[0]))?
        } else if let Some(aux) = &mut self.aux {
            match self.est.auxiliary_theta() {
                Some(th) => {
                    let sim = self.model.auxiliary_regress(aux, k, uu, th)?;
                    self.est.update_with_instruments(&reg, &sim)?
                }
                None => self.est.update(&reg)?,
            }
        } else {
            self.est.update(&reg)?
        };
        let theta = self.est.theta();
        let cov = if self.post.needs_cov {
            Some(self.est.covariance())
        } else {
            None
        };
        Ok(self.post.finish(
            &self.model,
            k,
            missing,
            |out| fdi_traits::real::copy_to_f64(out, reg.phi.as_slice()),
            innov,
            theta,
            cov.as_deref(),
        ))
    }

    /// The parts the lock-step lanes engine drives: the structure, the ADC scale, the
    /// post-processing (tests and views) and the missing-sample counter.
    pub(crate) fn lane_parts(&mut self) -> (&M, [f64; 2], &mut Post<M::T>, &mut u64) {
        (&self.model, self.scale, &mut self.post, &mut self.missing)
    }

    /// True when the estimator reads more than (u, y) — the excitation, or an auxiliary model the
    /// detector simulates for it — so the detector has no lock-step form.
    pub(crate) fn needs_scalar_engine(&self) -> bool {
        self.uses_excitation || self.aux.is_some() || self.aux_error.is_some()
    }
}

/// One sample of a signal source: excitation w(k), applied input u(k), measured output y(k).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Excitation (NaN for recorded data without one).
    pub w: f64,
    /// Input the detector sees (Δv for the MLV).
    pub u: f64,
    /// Measured output (Δz + noise for the MLV).
    pub y: f64,
}

/// A signal source: a simulated closed loop or recorded data.
pub trait Source {
    /// Sampling period, s.
    fn dt(&self) -> f64;
    /// Delivers sample k (called for k = 0, 1, … in order).
    fn next(&mut self, k: u64) -> Result<Sample, AppError>;
}

impl<S: Source + ?Sized> Source for Box<S> {
    fn dt(&self) -> f64 {
        (**self).dt()
    }
    #[inline]
    fn next(&mut self, k: u64) -> Result<Sample, AppError> {
        (**self).next(k)
    }
}

impl<S: Source + ?Sized> Source for &mut S {
    fn dt(&self) -> f64 {
        (**self).dt()
    }
    #[inline]
    fn next(&mut self, k: u64) -> Result<Sample, AppError> {
        (**self).next(k)
    }
}

/// Records what a run needs (argmin's observer shape): called after every sample.
pub trait Observer {
    /// Called after every sample.
    fn on_step(&mut self, s: &Sample, v: &StepView<'_>) -> Result<(), AppError>;

    /// The first sample from which this observer no longer reads [`StepView::decisions`]
    /// (default `u64::MAX`: it reads them at every sample; 0: never). From the largest value of a
    /// run's observers on, the run's residual tests are not updated and `decisions` is empty —
    /// nothing an observer reads changes (a fault run's scores end with the detection horizon).
    fn decisions_until(&self) -> u64 {
        u64::MAX
    }

    /// The first sample at or after `k` at which this observer reads [`StepView::phi`],
    /// [`StepView::theta`] or [`StepView::model`] (`u64::MAX`: never again). Default `k`: it reads
    /// them at every sample, which is always safe. The runner asks every observer at the start of
    /// a run and again after each sample at which it gave them, and gives them from the smallest
    /// answer on; before it the three are empty and not computed. Nothing else changes: θ̂ is the
    /// estimator's, not the view's (an observer that reads θ̂ in two windows, as
    /// [`crate::observe::WindowMeans`] does, costs nothing between them).
    fn estimates_from(&self, k: u64) -> u64 {
        k
    }
}

/// The largest [`Observer::decisions_until`] of `observers` (`u64::MAX` without observers).
fn decisions_until(observers: &[&mut dyn Observer]) -> u64 {
    observers
        .iter()
        .map(|o| o.decisions_until())
        .max()
        .unwrap_or(u64::MAX)
}

/// The smallest [`Observer::estimates_from`]`(k)` of `observers` (`k` without observers: the
/// views stay complete).
fn estimates_from(observers: &[&mut dyn Observer], k: u64) -> u64 {
    observers
        .iter()
        .map(|o| o.estimates_from(k))
        .min()
        .unwrap_or(k)
}

/// Runs `steps` samples from `src` through `det`, calling every observer after each sample.
pub fn run<M, E>(
    det: &mut Detector<M, E>,
    src: &mut dyn Source,
    steps: u64,
    observers: &mut [&mut dyn Observer],
) -> Result<(), AppError>
where
    M: ModelStructure,
    E: Estimator<T = M::T, Np = M::Np>,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    det.post.begin(observers, 0);
    let out = (|| {
        for k in 0..steps {
            let s = src.next(k)?;
            let v = det.step_excited(k, s.u, s.y, s.w)?;
            for o in observers.iter_mut() {
                o.on_step(&s, &v)?;
            }
            det.post.observed(observers, k);
        }
        Ok(())
    })();
    det.post.end();
    out
}

/// The ADC boundary of a detector, the one for both engines: u(k) and y(k) divided by the
/// structure's sample scale `[u_s, y_s]` in f64, then rounded to `T` (for fixed point a checked cast
/// that saturates and counts an overflow).
#[inline(always)]
pub(crate) fn adc<T: Real>(scale: [f64; 2], u: f64, y: f64) -> (T, T) {
    (T::lit(u / scale[0]), T::lit(y / scale[1]))
}

/// Recorded input/output data as a source.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// Sampling period, s.
    pub dt: f64,
    /// Input samples.
    pub u: Vec<f64>,
    /// Output samples.
    pub y: Vec<f64>,
    /// The excitation w(k) added to the controller output, when it was recorded (as long as `u`;
    /// an instrumental-variable estimator builds its instruments from it). `None`: unknown.
    pub w: Option<Vec<f64>>,
}

impl Source for Recorded {
    fn dt(&self) -> f64 {
        self.dt
    }
    fn next(&mut self, k: u64) -> Result<Sample, AppError> {
        recorded_sample(&self.u, &self.y, self.w.as_deref(), k)
    }
}

/// Sample `k` of recorded columns (`w`: the recorded excitation, if any; NaN otherwise): the one
/// reader of owned ([`Recorded`]) and borrowed (`fdi::api`) records.
pub fn recorded_sample(
    u: &[f64],
    y: &[f64],
    w: Option<&[f64]>,
    k: u64,
) -> Result<Sample, AppError> {
    let i = k as usize;
    match (u.get(i), y.get(i)) {
        (Some(&u), Some(&y)) => Ok(Sample {
            w: w.and_then(|w| w.get(i).copied()).unwrap_or(f64::NAN),
            u,
            y,
        }),
        _ => Err(AppError::Usage(format!(
            "recorded data has {} samples; sample {k} was requested",
            u.len()
        ))),
    }
}
