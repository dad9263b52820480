//! What flows between the stages of a detector: regressions, innovations, observations for residual
//! tests, decisions, and named parameter values.

use alloc::vec::Vec;
use nalgebra::{DefaultAllocator, Dim};

use crate::dims::{PVec, ParamAlloc};
use crate::real::Real;

/// One regression sample: φ(k) built from filter states holding data up to k − 1, and the target y(k)
/// (SPEC 3.4).
#[derive(Clone, Debug, PartialEq)]
pub struct Regression<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Sample index k.
    pub k: u64,
    /// Regressor φ(k).
    pub phi: PVec<T, Np>,
    /// Target y(k).
    pub y: T,
}

/// What an estimator reports for one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Innovation<T> {
    /// Sample index k.
    pub k: u64,
    /// A-priori residual ε(k) = y(k) − φ(k)ᵀθ̂(k−1).
    pub error: T,
    /// The update's normaliser: Γ + dt·φᵀPφ (delta RLS) or λz + φᵀPφ (shift RLS). It is the
    /// a-priori variance of ε in units of the noise variance, up to the form's scaling.
    pub scale: T,
}

impl<T: Real> Innovation<T> {
    /// An innovation with unit scale: handy for feeding raw residuals to a residual test.
    pub fn residual(k: u64, error: T) -> Self {
        Innovation {
            k,
            error,
            scale: T::one(),
        }
    }

    /// A missing sample (the estimator was not updated): `error` is NaN, so residual tests apply their
    /// NaN policy and report [`Decision::Invalid`].
    pub fn missing(k: u64) -> Self {
        Innovation {
            k,
            error: T::lit(f64::NAN),
            scale: T::one(),
        }
    }

    /// True when the residual is finite (a usable sample).
    pub fn is_valid(&self) -> bool {
        self.error.is_finite()
    }
}

/// What a residual test sees at one sample: the innovation and, for parameter-change tests, the
/// current estimate θ̂(k) and (when the runner was asked for it) the covariance P(k), column-major.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a, T> {
    /// The innovation of this sample.
    pub innovation: Innovation<T>,
    /// θ̂ after the update at k (empty if unavailable).
    pub theta: &'a [T],
    /// P after the update at k, column-major `n × n`, if provided.
    pub covariance: Option<&'a [T]>,
}

impl<'a, T: Real> Observation<'a, T> {
    /// An observation that carries only a residual (no estimate): for tests on raw residual streams.
    pub fn of_residual(k: u64, error: T) -> Self {
        Observation {
            innovation: Innovation::residual(k, error),
            theta: &[],
            covariance: None,
        }
    }

    /// An observation that carries an innovation and nothing else.
    pub fn of_innovation(innovation: Innovation<T>) -> Self {
        Observation {
            innovation,
            theta: &[],
            covariance: None,
        }
    }
}

/// Acceptance region of a test statistic: no fault while `lower ≤ statistic ≤ upper`.
/// One-sided tests use `lower = -∞` (or 0 for non-negative statistics).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Bounds {
    /// Lower edge of the acceptance region.
    pub lower: f64,
    /// Upper edge of the acceptance region.
    pub upper: f64,
}

impl Bounds {
    /// A one-sided (upper) region `(-∞, upper]`.
    pub const fn upper(upper: f64) -> Self {
        Bounds {
            lower: f64::NEG_INFINITY,
            upper,
        }
    }

    /// A two-sided region `[lower, upper]`.
    pub const fn two_sided(lower: f64, upper: f64) -> Self {
        Bounds { lower, upper }
    }

    /// True when `statistic` lies inside the acceptance region.
    pub fn accepts(&self, statistic: f64) -> bool {
        statistic >= self.lower && statistic <= self.upper
    }
}

/// The outcome of a residual test at one sample. A detection is a value, never an error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Decision {
    /// Not enough samples yet (window filling, reference not yet estimated).
    Warmup,
    /// The statistic lies in the acceptance region.
    NoFault {
        /// The test statistic.
        statistic: f64,
        /// The acceptance region used.
        bounds: Bounds,
    },
    /// The statistic left the acceptance region.
    Alarm {
        /// The test statistic.
        statistic: f64,
        /// The acceptance region used.
        bounds: Bounds,
    },
    /// The sample was unusable (missing or non-finite); the test state did not change.
    Invalid,
}

impl Decision {
    /// Classifies `statistic` against `bounds`.
    pub fn classify(statistic: f64, bounds: Bounds) -> Self {
        if bounds.accepts(statistic) {
            Decision::NoFault { statistic, bounds }
        } else {
            Decision::Alarm { statistic, bounds }
        }
    }

    /// True for [`Decision::Alarm`].
    pub fn is_alarm(&self) -> bool {
        matches!(self, Decision::Alarm { .. })
    }

    /// The statistic, if the test produced one.
    pub fn statistic(&self) -> Option<f64> {
        match *self {
            Decision::NoFault { statistic, .. } | Decision::Alarm { statistic, .. } => {
                Some(statistic)
            }
            Decision::Warmup | Decision::Invalid => None,
        }
    }

    /// The acceptance region, if the test produced a statistic.
    pub fn bounds(&self) -> Option<Bounds> {
        match *self {
            Decision::NoFault { bounds, .. } | Decision::Alarm { bounds, .. } => Some(bounds),
            Decision::Warmup | Decision::Invalid => None,
        }
    }
}

/// Named values: model parameters (a0, a1, b0) or physical parameters (R, L0, kz).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedValues {
    /// Names, in order.
    pub names: &'static [&'static str],
    /// Values, same order and length as `names`.
    pub values: Vec<f64>,
}

impl NamedValues {
    /// The value called `name`, if present.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.names
            .iter()
            .position(|n| *n == name)
            .map(|i| self.values[i])
    }

    /// Iterates over `(name, value)` pairs.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.names.iter().copied().zip(self.values.iter().copied())
    }
}

/// Counters of every guard and repair an estimator performed; readable at any time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GuardCounters {
    /// Successful updates.
    pub updates: u64,
    /// Updates refused because φ or y was not finite (θ̂ and P unchanged).
    pub rejected_non_finite: u64,
    /// Times loss of positive definiteness was detected.
    pub pd_losses: u64,
    /// Times P was repaired after such a loss.
    pub pd_repairs: u64,
    /// Covariance resets (scheduled or triggered).
    pub covariance_resets: u64,
    /// Times a trace or eigenvalue bound clipped P.
    pub bound_activations: u64,
    /// Restarts of an auxiliary model (instrumental variables) whose simulated output diverged.
    #[cfg_attr(feature = "serde", serde(default))]
    pub auxiliary_restarts: u64,
    /// Fixed-point saturations of the detector chain (`fixed` feature; always 0 for f32/f64). An
    /// estimator leaves it 0; the runner fills it from the thread's counter.
    #[cfg_attr(feature = "serde", serde(default))]
    pub overflows: u64,
}
