//! The covariance-modification plug-in (SPEC 4.3): one trait, statically dispatched.
//!
//! One RLS update has three places where the variants of the family differ, and a modifier can hook
//! into each (all hooks have neutral defaults, so a modifier implements only what it changes):
//!
//! ```text
//!  ε   = y − φᵀθ̂                                        (a-priori residual)
//!  g   = Pφ,  s = φᵀg
//!  Γe  = normaliser(Γ, φ)                                 hook 1: normalised RLS
//!  w   = Γe (delta)  |  Γe·shift_weight() (shift)         hook 2: λz in the classical shift gain
//!  den = w + c·s,  c = dt (delta) | 1 (shift)
//!  κ   = c·α/den;   θ̂ ← θ̂ + κ·ε·g
//!  κP  = downdate(κ, Gain{cs, w})                         hook 3: directional forgetting
//!  P   ← a(P) − a(κP)·g·gᵀ,  a = scaling()                hook 4: exponential forgetting, fused
//!  modify(P, ctx)                                         hook 5: Ω — Q, trace, bounds, resets
//! ```
//!
//! Hook 4 is an elementwise scaling `a` (an increment `x + ρ·x` or a factor `x·f`) that the kernel
//! fuses into its single pass over P: `a(P − κP·ggᵀ) = a(P) − a(κP)·ggᵀ` for a linear `a`, and
//! `a(P)` does not depend on the current sample, so it is off the loop-carried dependency chain.
//!
//! The estimator validates a modifier once by calling [`CovarianceModifier::bind`] with the form,
//! `dt` and dimension, where the modifier checks its parameters and precomputes its constants.

use fdi_traits::{FdiError, OperatorForm, PMat, PVec, ParamAlloc, Real};
use nalgebra::{DefaultAllocator, Dim};

/// What a modifier learns when it is attached to an estimator.
#[derive(Debug)]
pub struct Setup<'a, T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// The estimator's operator form.
    pub form: OperatorForm,
    /// Sampling period (validated > 0).
    pub dt: T,
    /// Parameter dimension (allocate scratch of this size here, never per update).
    pub np: Np,
    /// The estimator's (validated, exactly symmetric) P(0).
    pub p0: &'a PMat<T, Np>,
}

/// The scalars of the gain, for [`CovarianceModifier::downdate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gain<T> {
    /// `c·φᵀPφ` (c = dt in the delta form, 1 in the shift form).
    pub cs: T,
    /// The weight `w` in `den = w + c·s`.
    pub w: T,
}

impl<T: Real> Gain<T> {
    /// The normalised excitation ξ = c·φᵀPφ / w (so den = w·(1 + ξ)); form-independent under the
    /// delta/shift mapping of SPEC 4.2.
    #[inline]
    pub fn xi(&self) -> T {
        self.cs / self.w
    }
}

/// What a modifier sees when it modifies P after the measurement update.
#[derive(Debug)]
pub struct ModifyCtx<'a, T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Sample index k of the regression.
    pub k: u64,
    /// Successful updates so far (before this one).
    pub updates: u64,
    /// The regressor φ(k).
    pub phi: &'a PVec<T, Np>,
    /// g = P(k−1)·φ(k).
    pub g: &'a PVec<T, Np>,
    /// The downdate coefficient used: P was replaced by `P − kappa·g·gᵀ` before `modify`.
    pub kappa: T,
    /// The gain scalars.
    pub gain: Gain<T>,
    /// The a-priori residual ε(k).
    pub error: T,
    /// The estimator's P(0) (target of covariance resets).
    pub p0: &'a PMat<T, Np>,
}

/// An elementwise scaling of P that the kernel fuses into its update pass (hook 4).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Scaling<T> {
    /// No scaling.
    #[default]
    None,
    /// `x ← x + ρ·x` (the delta form's increment, corrected eq. 13: P + dt·Ω with Ω = λ/(1 − dtλ)·P).
    Increment(T),
    /// `x ← x·f` (the shift form's `1/λz`).
    Factor(T),
}

impl<T: Real> Scaling<T> {
    /// The same scaling with its constant splat to every lane of `S` (lock-step lanes,
    /// [`RlsLanes`](crate::RlsLanes)).
    #[inline(always)]
    pub fn splat<S: fdi_traits::Arith<Elem = T>>(self) -> Scaling<S> {
        match self {
            Scaling::None => Scaling::None,
            Scaling::Increment(r) => Scaling::Increment(S::splat(r)),
            Scaling::Factor(f) => Scaling::Factor(S::splat(f)),
        }
    }
}

impl<T: fdi_traits::Arith> Scaling<T> {
    /// Applies the scaling to one value.
    #[inline(always)]
    pub fn apply(self, x: T) -> T {
        match self {
            Scaling::None => x,
            Scaling::Increment(r) => x + r * x,
            Scaling::Factor(f) => x * f,
        }
    }

    /// The scaled downdate coefficient `a(κ)`: `κ·(1 + ρ)` or `κ·f`. One multiplication on the
    /// loop-carried chain (the increment form matters for the elements of P, not for this scalar).
    #[inline(always)]
    pub fn coefficient(self, kappa: T) -> T {
        match self {
            Scaling::None => kappa,
            Scaling::Increment(r) => kappa * (T::splat_lit(1.0) + r),
            Scaling::Factor(f) => kappa * f,
        }
    }

    /// Applies the scaling to every value of a slice.
    #[inline]
    pub fn apply_all(self, xs: &mut [T]) {
        match self {
            Scaling::None => {}
            Scaling::Increment(r) => xs.iter_mut().for_each(|x| *x += r * *x),
            Scaling::Factor(f) => xs.iter_mut().for_each(|x| *x *= f),
        }
    }
}

/// A modifier's whole action when it is an elementwise scaling of P and a shift weight
/// ([`CovarianceModifier::lane_kernel`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneModifier<T> {
    /// Hook 4.
    pub scaling: Scaling<T>,
    /// Hook 2.
    pub shift_weight: T,
}

/// Guard activity of one `modify` call, added to the estimator's
/// [`GuardCounters`](fdi_traits::GuardCounters) when the update is committed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Activity {
    /// Covariance resets performed.
    pub resets: u64,
    /// Times a trace or eigenvalue bound clipped P.
    pub bound_activations: u64,
}

impl Activity {
    /// No activity.
    pub const NONE: Activity = Activity {
        resets: 0,
        bound_activations: 0,
    };

    /// Sum of two activities.
    #[inline]
    pub fn plus(self, other: Activity) -> Activity {
        Activity {
            resets: self.resets + other.resets,
            bound_activations: self.bound_activations + other.bound_activations,
        }
    }
}

/// A covariance modification Ω (SPEC 4.3): exponential forgetting, random walk, constant trace, …
///
/// # Contract
/// * `bind` validates the parameters against the form and `dt` and returns a typed error naming the
///   offending field; it is called once, by the estimator's constructor.
/// * The kernel applies [`scaling`](CovarianceModifier::scaling) (fused with the downdate) and then
///   [`modify`](CovarianceModifier::modify); a modifier must not apply its scaling again in `modify`.
///   Set [`MODIFIES`](CovarianceModifier::MODIFIES) to `false` when `modify` is the default no-op, so
///   the kernel skips that pass and its checks (a run-time choice can refine it with
///   [`modifies`](CovarianceModifier::modifies)).
/// * `modify` receives an exactly symmetric P (in [`UpdateForm::Symmetric`](crate::UpdateForm)) and
///   must leave it exactly symmetric: elementwise operations, adding a symmetric matrix and
///   `P_ij − c·(v_i·v_j)` all do; otherwise finish with
///   [`symmetrise_from_upper`]. It must not allocate (use
///   scratch allocated in `bind`) and should be stateless across updates (the estimator may discard
///   a candidate P after `modify` when a guard fires); per-update state goes in `ctx`.
/// * Returning [`FdiError::NotPositiveDefinite`] from `modify` is handled by the estimator's
///   [`PdPolicy`](crate::PdPolicy); any other error is returned to the caller unchanged.
///
/// # A minimal implementation
/// A modifier that adds a constant `q` to every diagonal element of P (a scalar random walk):
/// ```
/// use fdi_estimators::{Activity, CovarianceModifier, DeltaRls, ModifyCtx, RlsConfig, Setup};
/// use fdi_traits::{Estimator, FdiError, PMat, ParamAlloc, Real, Regression};
/// use nalgebra::{Const, DefaultAllocator, Dim, Vector2};
///
/// #[derive(Clone, Debug)]
/// struct DiagonalDrift<T> { q: T }
/// impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for DiagonalDrift<T>
/// where DefaultAllocator: ParamAlloc<Np>
/// {
///     fn bind(&mut self, _setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
///         if !(self.q >= T::zero() && self.q.is_finite()) {
///             return Err(FdiError::invalid("q", "must be finite and >= 0"));
///         }
///         Ok(())
///     }
///     fn modify(&mut self, p: &mut PMat<T, Np>, _ctx: &ModifyCtx<'_, T, Np>)
///         -> Result<Activity, FdiError>
///     {
///         for i in 0..p.nrows() { p[(i, i)] += self.q; }
///         Ok(Activity::NONE)
///     }
/// }
///
/// let cfg = RlsConfig::isotropic(Const::<2>, 1e-3, 1e9);
/// assert!(DeltaRls::new(cfg.clone(), DiagonalDrift { q: -1.0 }).is_err());
/// let mut est = DeltaRls::new(cfg, DiagonalDrift { q: 1e-6 }).unwrap();
/// for k in 0..2000 {
///     let phi = Vector2::new((k as f64 * 0.1).sin(), 1.0);
///     est.update(&Regression { k, phi, y: phi.dot(&Vector2::new(2.0, -1.0)) }).unwrap();
/// }
/// assert!((est.theta()[0] - 2.0).abs() < 1e-6);
/// ```
pub trait CovarianceModifier<T: Real, Np: Dim>: Clone + core::fmt::Debug + Send
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// False when [`modify`](CovarianceModifier::modify) does nothing (the kernel then skips it).
    const MODIFIES: bool = true;

    /// The run-time refinement of [`MODIFIES`](CovarianceModifier::MODIFIES), for modifiers whose
    /// variant is chosen at run time ([`AnyModifier`](crate::AnyModifier)): the kernel and
    /// [`Chain`] call [`modify`](CovarianceModifier::modify) only when `MODIFIES && modifies()`.
    /// Default: `MODIFIES` (so it folds at compile time). Must be `false` only when `modify` is a
    /// no-op for this value.
    #[inline(always)]
    fn modifies(&self) -> bool {
        Self::MODIFIES
    }

    /// Validates the parameters for this form, `dt` and size, and precomputes constants and scratch.
    fn bind(&mut self, setup: &Setup<'_, T, Np>) -> Result<(), FdiError>;

    /// Hook 1: the effective normaliser Γe from the configured Γ and φ (default: Γ).
    #[inline(always)]
    fn normaliser(&self, gamma: T, _phi: &PVec<T, Np>) -> T {
        gamma
    }

    /// Hook 2: the factor on Γe in the *shift* form's denominator (default 1). Exponential
    /// forgetting returns λz, so that Γ = 1 gives the classical `den = λz + φᵀPφ` (SPEC 4.2). Not
    /// used by the delta form, whose denominator is `Γ + dt·φᵀPφ` whatever the forgetting (eq. 12).
    #[inline(always)]
    fn shift_weight(&self) -> T {
        T::one()
    }

    /// Hook 3: the coefficient of the rank-one downdate `P − κP·g·gᵀ`, given the gain coefficient
    /// κ = c·α/den (default: κ). Directional forgetting changes it.
    #[inline(always)]
    fn downdate(&self, kappa: T, _gain: Gain<T>) -> T {
        kappa
    }

    /// Hook 4: an elementwise scaling of P, fused into the downdate (default: none).
    #[inline(always)]
    fn scaling(&self) -> Scaling<T> {
        Scaling::None
    }

    /// The lock-step form of this modifier, if it has one (default `None`: the lanes engine runs
    /// an estimator with this modifier through the scalar engine). `Some` promises that the
    /// normaliser is Γ, the downdate is κ, `modify` is a no-op and the whole modification is the
    /// returned scaling and shift weight — then [`RlsLanes`](crate::RlsLanes) reproduces
    /// [`Rls`](crate::Rls) bit for bit.
    #[inline]
    fn lane_kernel(&self) -> Option<LaneModifier<T>> {
        None
    }

    /// Hook 5: Ω, applied to P after the downdate and the scaling (default: nothing).
    #[inline(always)]
    fn modify(
        &mut self,
        _p: &mut PMat<T, Np>,
        _ctx: &ModifyCtx<'_, T, Np>,
    ) -> Result<Activity, FdiError> {
        Ok(Activity::NONE)
    }

    /// Clears any state (called by the estimator's `reset`). Default: nothing.
    fn reset(&mut self) {}
}

/// No modification: pure recursive least squares (λ = 1). With exact initialisation it equals batch
/// least squares (SPEC 4.3), which the tests check against the faer reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NoModification;

impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for NoModification
where
    DefaultAllocator: ParamAlloc<Np>,
{
    const MODIFIES: bool = false;

    fn bind(&mut self, _setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        Ok(())
    }

    fn lane_kernel(&self) -> Option<LaneModifier<T>> {
        Some(LaneModifier {
            scaling: Scaling::None,
            shift_weight: T::one(),
        })
    }
}

/// Two modifications in sequence: `A` first, then `B` (normalisers and downdates compose, shift
/// weights multiply; P gets A's scaling (fused), A's `modify`, B's scaling, B's `modify`). Example: forgetting with a trace cap,
/// `Chain(ExpForgetting::factor(0.95), TraceBounds::at_most(10.0))`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Chain<A, B>(pub A, pub B);

impl<A, B> Chain<A, B> {
    /// B's scaling can be fused into the kernel pass when A neither scales nor modifies.
    #[inline(always)]
    fn b_fused<T: Real, Np: Dim>(&self) -> bool
    where
        DefaultAllocator: ParamAlloc<Np>,
        A: CovarianceModifier<T, Np>,
        B: CovarianceModifier<T, Np>,
    {
        !(A::MODIFIES && self.0.modifies()) && self.0.scaling() == Scaling::None
    }
}

impl<T: Real, Np: Dim, A, B> CovarianceModifier<T, Np> for Chain<A, B>
where
    DefaultAllocator: ParamAlloc<Np>,
    A: CovarianceModifier<T, Np>,
    B: CovarianceModifier<T, Np>,
{
    fn bind(&mut self, setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        self.0.bind(setup)?;
        self.1.bind(setup)
    }

    #[inline(always)]
    fn normaliser(&self, gamma: T, phi: &PVec<T, Np>) -> T {
        self.1.normaliser(self.0.normaliser(gamma, phi), phi)
    }

    #[inline(always)]
    fn shift_weight(&self) -> T {
        self.0.shift_weight() * self.1.shift_weight()
    }

    #[inline(always)]
    fn downdate(&self, kappa: T, gain: Gain<T>) -> T {
        self.1.downdate(self.0.downdate(kappa, gain), gain)
    }

    #[inline(always)]
    fn scaling(&self) -> Scaling<T> {
        if self.b_fused() {
            self.1.scaling()
        } else {
            self.0.scaling()
        }
    }

    #[inline(always)]
    fn modify(
        &mut self,
        p: &mut PMat<T, Np>,
        ctx: &ModifyCtx<'_, T, Np>,
    ) -> Result<Activity, FdiError> {
        let a = if A::MODIFIES && self.0.modifies() {
            self.0.modify(p, ctx)?
        } else {
            Activity::NONE
        };
        if !self.b_fused() {
            self.1.scaling().apply_all(p.as_mut_slice());
        }
        let b = if B::MODIFIES && self.1.modifies() {
            self.1.modify(p, ctx)?
        } else {
            Activity::NONE
        };
        Ok(a.plus(b))
    }

    fn reset(&mut self) {
        self.0.reset();
        self.1.reset();
    }
}

/// Makes a square matrix exactly symmetric by copying its upper triangle onto the lower one (for
/// modifiers whose arithmetic is not symmetric by construction).
pub fn symmetrise_from_upper<T: Real, Np: Dim>(p: &mut PMat<T, Np>)
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let n = p.nrows();
    crate::linalg::symmetrise_from_upper(p.as_mut_slice(), n);
}
