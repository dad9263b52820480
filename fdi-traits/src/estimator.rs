//! Recursive parameter estimators.

use alloc::borrow::Cow;
use nalgebra::{DefaultAllocator, Dim};

use crate::dims::{PMat, PVec, ParamAlloc};
use crate::error::FdiError;
use crate::real::Real;
use crate::signal::{GuardCounters, Innovation, Regression};

/// A recursive estimator of θ in y = φᵀθ + e. Its state (θ̂, P) lives inside; `Clone` lets a run be
/// snapshotted.
///
/// # Contract
/// * `update` computes the a-priori residual ε(k) = y(k) − φ(k)ᵀθ̂(k−1), then updates θ̂ and P.
/// * A non-finite φ or y is refused with [`FdiError::NonFinite`] naming the step; θ̂ and P do not change.
/// * `reset` restores the initial θ̂(0) and P(0).
///
/// # A minimal implementation
/// Normalised LMS on one parameter (P is a constant step size):
/// ```
/// use std::borrow::Cow;
/// use fdi_traits::{Estimator, FdiError, Innovation, PMat, PVec, Regression};
/// use nalgebra::{Const, Matrix1, Vector1};
/// #[derive(Clone)]
/// struct Lms { theta: Vector1<f64>, mu: Matrix1<f64> }
/// impl Estimator for Lms {
///     type T = f64;
///     type Np = Const<1>;
///     fn update(&mut self, r: &Regression<f64, Const<1>>) -> Result<Innovation<f64>, FdiError> {
///         if !(r.phi[0].is_finite() && r.y.is_finite()) {
///             return Err(FdiError::NonFinite { what: "regression", step: r.k });
///         }
///         let e = r.y - r.phi.dot(&self.theta);
///         let scale = 1.0 + r.phi.norm_squared();
///         self.theta += self.mu * r.phi * e / scale;
///         Ok(Innovation { k: r.k, error: e, scale })
///     }
///     fn theta(&self) -> &Vector1<f64> { &self.theta }
///     fn covariance(&self) -> Cow<'_, Matrix1<f64>> { Cow::Borrowed(&self.mu) }
///     fn reset(&mut self) { self.theta = Vector1::zeros(); }
/// }
/// let mut est = Lms { theta: Vector1::zeros(), mu: Matrix1::new(0.5) };
/// for k in 0..200 {
///     let u = if k % 2 == 0 { 1.0 } else { -2.0 };
///     est.update(&Regression { k, phi: Vector1::new(u), y: 3.0 * u }).unwrap();
/// }
/// assert!((est.theta()[0] - 3.0).abs() < 1e-9);
/// ```
pub trait Estimator: Clone + Send {
    /// Scalar.
    type T: Real;
    /// Parameter dimension.
    type Np: Dim;

    /// One update with the regression of sample k.
    fn update(
        &mut self,
        reg: &Regression<Self::T, Self::Np>,
    ) -> Result<Innovation<Self::T>, FdiError>
    where
        DefaultAllocator: ParamAlloc<Self::Np>;
    /// The current estimate θ̂.
    fn theta(&self) -> &PVec<Self::T, Self::Np>
    where
        DefaultAllocator: ParamAlloc<Self::Np>;
    /// The current covariance P, in this estimator's own form and scaling (borrowed where it is stored,
    /// computed where the estimator keeps a factorisation).
    fn covariance(&self) -> Cow<'_, PMat<Self::T, Self::Np>>
    where
        DefaultAllocator: ParamAlloc<Self::Np>;
    /// Restores θ̂(0) and P(0) and clears the counters.
    fn reset(&mut self);
    /// Guard and repair counters. Default: none kept.
    fn counters(&self) -> GuardCounters {
        GuardCounters::default()
    }
    /// Whether this estimator needs the excitation w(k) that drove the experiment (instrumental
    /// variables built from a known excitation). Default: no. A detector whose estimator returns
    /// true calls [`Estimator::update_with_excitation`] instead of [`Estimator::update`] and refuses
    /// a source without an excitation.
    fn uses_excitation(&self) -> bool {
        false
    }
    /// One update with the regression of sample k and the excitation w(k) (the signal added to the
    /// input by the experimenter: known in simulation, or a recorded column). Default: `update(reg)`,
    /// ignoring w.
    fn update_with_excitation(
        &mut self,
        reg: &Regression<Self::T, Self::Np>,
        w: Self::T,
    ) -> Result<Innovation<Self::T>, FdiError>
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        let _ = w;
        self.update(reg)
    }
    /// Whether this estimator takes its instruments from an **auxiliary model** (the structure's
    /// [`ModelStructure::auxiliary_regress`](crate::ModelStructure::auxiliary_regress): the model
    /// θ̂ simulated from the input alone). Default: no. A detector whose estimator returns true
    /// keeps a second filter state of the structure for the auxiliary model and, per sample k:
    /// * if [`Estimator::auxiliary_theta`] is `None`, copies the measured filter state (data up to
    ///   k − 1) into the auxiliary one — the (re)start — and calls [`Estimator::update`];
    /// * otherwise runs the auxiliary model one sample with that θ (`aux`: ζ(k) = φ_x(k) in
    ///   `aux.phi`, the simulated output x̂(k) in `aux.y`) and calls
    ///   [`Estimator::update_with_instruments`] with the measured regression and `aux`.
    ///
    /// A structure without the auxiliary form makes such a detector fail with
    /// [`FdiError::Unsupported`].
    fn uses_auxiliary_model(&self) -> bool {
        false
    }
    /// The θ the auxiliary model simulates sample k with, read before the update at k (e.g. a
    /// snapshot of θ̂ refreshed every few samples), or `None`: do not run the auxiliary model at
    /// this sample but restart it from the measured output's filter state (during a least-squares
    /// warm-up, or after the estimator found the simulation diverged). Default: `None`.
    fn auxiliary_theta(&self) -> Option<&PVec<Self::T, Self::Np>>
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        None
    }
    /// One update with the regression of sample k and the auxiliary model's sample k (`aux.phi`:
    /// the instruments ζ(k), `aux.y`: the simulated output x̂(k), which the estimator may check
    /// for divergence; it then asks for a restart through [`Estimator::auxiliary_theta`]).
    /// Default: `update(reg)`, ignoring `aux`.
    fn update_with_instruments(
        &mut self,
        reg: &Regression<Self::T, Self::Np>,
        aux: &Regression<Self::T, Self::Np>,
    ) -> Result<Innovation<Self::T>, FdiError>
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        let _ = aux;
        self.update(reg)
    }
}
