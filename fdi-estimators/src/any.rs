//! Estimators chosen at run time, still statically dispatched: [`AnyModifier`] (every built-in
//! covariance modification behind one enum) and [`AnyRls`] (the RLS kernel with an [`AnyModifier`],
//! or the U-D form).
//!
//! An application that reads its estimator from a scenario file needs one type per form instead of
//! one monomorphised copy per modifier: `Rls<T, Np, F, AnyModifier<T, Np>>` (one kernel, one match
//! per hook) or [`AnyRls<T, Np, F>`](AnyRls) (one match per call).

use alloc::borrow::Cow;
use alloc::vec::Vec;

use fdi_traits::{Estimator, FdiError, GuardCounters, Innovation, PMat, PVec, ParamAlloc, Real};
use fdi_traits::{Regression, Shift};
use nalgebra::{DefaultAllocator, Dim};

use crate::config::RlsConfig;
use crate::equivalence::shift_config;
use crate::form::RlsForm;
use crate::modifier::{
    Activity, CovarianceModifier, Gain, ModifyCtx, NoModification, Scaling, Setup,
};
use crate::modifiers::{
    ConstantTrace, Directional, EigenvalueBounds, ExpForgetting, Forgetting, Normalised,
    PaperEq13Typo, RandomWalk, Resetting, TraceBounds,
};
use crate::rls::Rls;
use crate::ud::UdRls;

/// Any built-in covariance modification, chosen at run time.
///
/// `Rls<T, Np, F, AnyModifier<T, Np>>` with `AnyModifier::Exp(m)` computes bit for bit what
/// `Rls<T, Np, F, ExpForgetting<T>>` with `m` computes (θ̂, P, innovations, counters, errors), and
/// likewise for every variant: each hook of [`CovarianceModifier`] is delegated, including the fused
/// [`scaling`](CovarianceModifier::scaling) and the run-time
/// [`modifies`](CovarianceModifier::modifies) (so a variant whose type has `MODIFIES = false` skips
/// the `modify` pass as its type does). The cost is one `match` per hook and update.
///
/// # Chains
/// `Chain(vec![m0, m1, …, mk])` behaves exactly as the right-nested
/// [`Chain`](crate::Chain)`(m0, Chain(m1, … Chain(mk−1, mk)))` of the same modifiers (same fusion
/// of the scalings, same order of every operation, shift weights multiplied as `w0·(w1·(…·wk))`);
/// `Chain(vec![m])` behaves as `m` and `Chain(vec![])` as [`NoModification`]. Other groupings are
/// nested `Chain` variants: `Chain(vec![Chain(vec![a, b]), c])` ≡ `Chain(Chain(a, b), c)`. The
/// vector is allocated at construction; an update iterates it without allocating.
///
/// # Delta → shift
/// [`AnyModifier::shift_equivalent`] maps a delta-form configuration and modifier to a shift-form
/// pair with the same θ̂ sequence in exact arithmetic (SPEC 4.2; in floating point they agree to
/// rounding, as [`shift_equivalent`](crate::shift_equivalent)). With P_shift = c·P_delta,
/// c = dt·λz/Γ (λz the product of the chain's forgetting factors, 1 without forgetting), every
/// variant but one has an exact counterpart:
///
/// | delta | shift |
/// |---|---|
/// | `Exp` (rate λ or factor λz) | `Exp(ExpForgetting::factor(λz))` |
/// | `NoModification` | `NoModification` |
/// | `RandomWalk(Q)` | `RandomWalk(c·dt·Q)` |
/// | `Normalised(μ)` | `Normalised(μ/Γ)` |
/// | `ConstantTrace(trace, floor)` | `ConstantTrace(c·trace, c·floor)` |
/// | `Resetting(every, below, above)` | `Resetting(every, c·below, c·above)` |
/// | `TraceBounds(min, max)`, `EigenvalueBounds(min, max)` | `(c·min, c·max)` |
/// | `Directional(μ, min_excitation)` | the same (ξ = c·φᵀPφ/w is form-independent) |
/// | `Chain(ms)` | `Chain` of the mapped `ms` |
/// | `PaperEq13Typo` | none: a delta-only formula ([`FdiError::Unsupported`]) |
///
/// The thresholds of `Resetting`, `TraceBounds` and `EigenvalueBounds` are comparisons: where the
/// two forms' rounding puts a trace or eigenvalue on opposite sides of a bound, they can act one
/// update apart.
///
/// ```
/// use fdi_estimators::{AnyModifier, DeltaRls, ExpForgetting, RlsConfig, TraceBounds};
/// use fdi_traits::{Estimator, Regression};
/// use nalgebra::{Const, Vector2};
///
/// let cfg = RlsConfig::isotropic(Const::<2>, 1e-3, 1e3);
/// let m = AnyModifier::Chain(vec![
///     ExpForgetting::rate(20.0).into(),
///     TraceBounds::at_most(1e4).into(),
/// ]);
/// let mut est = DeltaRls::new(cfg, m)?;
/// for k in 0..1000u64 {
///     let phi = Vector2::new((0.05 * k as f64).sin(), 1.0);
///     est.update(&Regression { k, phi, y: phi.dot(&Vector2::new(2.0, -1.0)) })?;
/// }
/// assert!((est.theta()[0] - 2.0).abs() < 1e-8);
/// # Ok::<(), fdi_traits::FdiError>(())
/// ```
#[derive(Clone, Debug)]
pub enum AnyModifier<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// [`ExpForgetting`].
    Exp(ExpForgetting<T>),
    /// [`PaperEq13Typo`] (delta form only).
    PaperEq13Typo(PaperEq13Typo<T>),
    /// [`RandomWalk`].
    RandomWalk(RandomWalk<T, Np>),
    /// [`Normalised`].
    Normalised(Normalised<T>),
    /// [`ConstantTrace`].
    ConstantTrace(ConstantTrace<T>),
    /// [`Resetting`].
    Resetting(Resetting<T>),
    /// [`TraceBounds`].
    TraceBounds(TraceBounds<T>),
    /// [`EigenvalueBounds`].
    EigenvalueBounds(EigenvalueBounds<T, Np>),
    /// [`Directional`].
    Directional(Directional<T>),
    /// [`NoModification`].
    NoModification,
    /// The modifiers in sequence, as the right-nested [`Chain`](crate::Chain) (see the type docs).
    Chain(Vec<AnyModifier<T, Np>>),
}

/// Delegates `$body` to the modifier of a leaf variant (bound to `$m`), or evaluates `$chain` with
/// the chain's items bound to `$c`. `NoModification` is delegated to a [`NoModification`] value.
macro_rules! delegate {
    ($self:expr, $none:expr, $m:ident => $body:expr, $c:ident => $chain:expr) => {
        match $self {
            AnyModifier::Exp($m) => $body,
            AnyModifier::PaperEq13Typo($m) => $body,
            AnyModifier::RandomWalk($m) => $body,
            AnyModifier::Normalised($m) => $body,
            AnyModifier::ConstantTrace($m) => $body,
            AnyModifier::Resetting($m) => $body,
            AnyModifier::TraceBounds($m) => $body,
            AnyModifier::EigenvalueBounds($m) => $body,
            AnyModifier::Directional($m) => $body,
            AnyModifier::NoModification => {
                let $m = $none;
                $body
            }
            AnyModifier::Chain($c) => $chain,
        }
    };
}

impl<T: Real, Np: Dim> AnyModifier<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
{
    /// A chain of modifiers (see the type docs for its semantics).
    pub fn chain(items: impl IntoIterator<Item = AnyModifier<T, Np>>) -> Self {
        AnyModifier::Chain(items.into_iter().collect())
    }

    /// The variant's name in snake case (`"exp"`, `"random_walk"`, …, `"chain"`), for reports.
    pub fn name(&self) -> &'static str {
        match self {
            AnyModifier::Exp(_) => "exp",
            AnyModifier::PaperEq13Typo(_) => "paper_eq13_typo",
            AnyModifier::RandomWalk(_) => "random_walk",
            AnyModifier::Normalised(_) => "normalised",
            AnyModifier::ConstantTrace(_) => "constant_trace",
            AnyModifier::Resetting(_) => "resetting",
            AnyModifier::TraceBounds(_) => "trace_bounds",
            AnyModifier::EigenvalueBounds(_) => "eigenvalue_bounds",
            AnyModifier::Directional(_) => "directional",
            AnyModifier::NoModification => "no_modification",
            AnyModifier::Chain(_) => "chain",
        }
    }

    /// The shift-form configuration and modifier that produce the same θ̂ sequence as `delta` with
    /// this modifier (see the table in the type docs). Requires α = 1 (`alpha`) and no
    /// [`PaperEq13Typo`] anywhere ([`FdiError::Unsupported`]); validates `delta` and the forgetting
    /// specifications against its `dt`. For a single `Exp` it gives the configuration of
    /// [`shift_equivalent`](crate::shift_equivalent).
    pub fn shift_equivalent(
        &self,
        delta: &RlsConfig<T, Np>,
    ) -> Result<AnyShiftEquivalent<T, Np>, FdiError> {
        delta.validate()?;
        let dt = delta.dt.to_f64();
        let lambda_z = self.lambda_z(dt)?;
        let (config, p_scale) = shift_config(delta, lambda_z)?;
        let modifier = self.to_shift(dt, delta.gamma.to_f64(), p_scale);
        Ok(AnyShiftEquivalent {
            config,
            modifier,
            lambda_z,
            p_scale,
        })
    }

    /// The product of the forgetting factors λz of every `Exp` (1 without), after validating them;
    /// refuses `PaperEq13Typo`.
    fn lambda_z(&self, dt: f64) -> Result<f64, FdiError> {
        match self {
            AnyModifier::Exp(m) => {
                let spec: Forgetting = m.spec();
                spec.validate(dt)?;
                Ok(spec.lambda_z(dt))
            }
            AnyModifier::PaperEq13Typo(_) => Err(FdiError::Unsupported {
                what: "PaperEq13Typo",
                reason: "the printed eq. 13 is a delta-form formula with no shift counterpart"
                    .into(),
            }),
            AnyModifier::Chain(items) => items
                .iter()
                .try_fold(1.0, |acc, m| Ok(acc * m.lambda_z(dt)?)),
            _ => Ok(1.0),
        }
    }

    /// The shift counterpart under P_shift = c·P_delta (`lambda_z` validated, no `PaperEq13Typo`).
    fn to_shift(&self, dt: f64, gamma: f64, c: f64) -> Self {
        match self {
            AnyModifier::Exp(m) => AnyModifier::Exp(ExpForgetting::factor(m.spec().lambda_z(dt))),
            AnyModifier::PaperEq13Typo(m) => AnyModifier::PaperEq13Typo(m.clone()),
            AnyModifier::RandomWalk(m) => {
                AnyModifier::RandomWalk(RandomWalk::new(m.q() * T::lit(c * dt)))
            }
            AnyModifier::Normalised(m) => AnyModifier::Normalised(Normalised::new(m.mu() / gamma)),
            AnyModifier::ConstantTrace(m) => {
                AnyModifier::ConstantTrace(ConstantTrace::new(c * m.trace(), c * m.floor()))
            }
            AnyModifier::Resetting(m) => {
                let mut r =
                    Resetting::on_trace(m.trace_below.map(|b| c * b), m.trace_above.map(|a| c * a));
                r.every = m.every;
                AnyModifier::Resetting(r)
            }
            AnyModifier::TraceBounds(m) => {
                AnyModifier::TraceBounds(TraceBounds::between(c * m.min, c * m.max))
            }
            AnyModifier::EigenvalueBounds(m) => {
                AnyModifier::EigenvalueBounds(EigenvalueBounds::between(c * m.min, c * m.max))
            }
            AnyModifier::Directional(m) => AnyModifier::Directional(m.clone()),
            AnyModifier::NoModification => AnyModifier::NoModification,
            AnyModifier::Chain(items) => {
                AnyModifier::Chain(items.iter().map(|m| m.to_shift(dt, gamma, c)).collect())
            }
        }
    }
}

/// A shift-form configuration and modifier equivalent to a delta-form pair (see
/// [`AnyModifier::shift_equivalent`]).
#[derive(Clone, Debug)]
pub struct AnyShiftEquivalent<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// The shift configuration: Γ = 1, P_shift(0) = (dt·λz/Γ_δ)·P_δ(0), everything else copied.
    pub config: RlsConfig<T, Np>,
    /// The shift modifier.
    pub modifier: AnyModifier<T, Np>,
    /// λz, the product of the forgetting factors (1 without forgetting).
    pub lambda_z: f64,
    /// The covariance scale c = dt·λz/Γ_δ: P_shift = c·P_delta at every step (in exact arithmetic).
    pub p_scale: f64,
}

/// Chain semantics over a slice, as the right-nested `Chain(items[0], Chain(items[1], …))`.
mod chain {
    use super::*;

    /// `MODIFIES && modifies()` of the nested chain: a two-or-more chain is a `Chain<A, B>`, whose
    /// `MODIFIES` is `true`.
    #[inline]
    pub(super) fn modifies<T: Real, Np: Dim>(items: &[AnyModifier<T, Np>]) -> bool
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
    {
        match items {
            [] => false,
            [only] => only.modifies(),
            _ => true,
        }
    }

    /// `Chain<A, B>::b_fused`: B's scaling is fused when A neither modifies nor scales.
    #[inline]
    fn rest_fused<T: Real, Np: Dim>(first: &AnyModifier<T, Np>) -> bool
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
    {
        !first.modifies() && first.scaling() == Scaling::None
    }

    #[inline]
    pub(super) fn scaling<T: Real, Np: Dim>(items: &[AnyModifier<T, Np>]) -> Scaling<T>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
    {
        match items {
            [] => Scaling::None,
            [only] => only.scaling(),
            [first, rest @ ..] => {
                if rest_fused(first) {
                    scaling(rest)
                } else {
                    first.scaling()
                }
            }
        }
    }

    #[inline]
    pub(super) fn shift_weight<T: Real, Np: Dim>(items: &[AnyModifier<T, Np>]) -> T
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
    {
        // w0·(w1·(…·wk)), as the nested chain multiplies.
        match items.split_last() {
            None => T::one(),
            Some((last, init)) => init
                .iter()
                .rev()
                .fold(last.shift_weight(), |acc, m| m.shift_weight() * acc),
        }
    }

    pub(super) fn modify<T: Real, Np: Dim>(
        items: &mut [AnyModifier<T, Np>],
        p: &mut PMat<T, Np>,
        ctx: &ModifyCtx<'_, T, Np>,
    ) -> Result<Activity, FdiError>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
    {
        match items {
            [] => Ok(Activity::NONE),
            [only] => {
                if only.modifies() {
                    only.modify(p, ctx)
                } else {
                    Ok(Activity::NONE)
                }
            }
            [first, rest @ ..] => {
                let a = if first.modifies() {
                    first.modify(p, ctx)?
                } else {
                    Activity::NONE
                };
                if !rest_fused(first) {
                    scaling(rest).apply_all(p.as_mut_slice());
                }
                let b = if modifies(rest) {
                    modify(rest, p, ctx)?
                } else {
                    Activity::NONE
                };
                Ok(a.plus(b))
            }
        }
    }
}

impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for AnyModifier<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
{
    // `MODIFIES` keeps its default `true`; `modifies` answers per variant.

    fn bind(&mut self, setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        delegate!(self, &mut NoModification, m => CovarianceModifier::<T, Np>::bind(m, setup),
            c => c.iter_mut().try_for_each(|m| m.bind(setup)))
    }

    #[inline(always)]
    fn modifies(&self) -> bool {
        fn of<T: Real, Np: Dim, M: CovarianceModifier<T, Np>>(m: &M) -> bool
        where
            DefaultAllocator: ParamAlloc<Np>,
        {
            M::MODIFIES && m.modifies()
        }
        delegate!(self, &NoModification, m => of::<T, Np, _>(m), c => chain::modifies(c))
    }

    #[inline(always)]
    fn normaliser(&self, gamma: T, phi: &PVec<T, Np>) -> T {
        delegate!(self, &NoModification, m => CovarianceModifier::<T, Np>::normaliser(m, gamma, phi),
            c => c.iter().fold(gamma, |g, m| m.normaliser(g, phi)))
    }

    #[inline(always)]
    fn shift_weight(&self) -> T {
        delegate!(self, &NoModification, m => CovarianceModifier::<T, Np>::shift_weight(m),
            c => chain::shift_weight(c))
    }

    #[inline(always)]
    fn downdate(&self, kappa: T, gain: Gain<T>) -> T {
        delegate!(self, &NoModification, m => CovarianceModifier::<T, Np>::downdate(m, kappa, gain),
            c => c.iter().fold(kappa, |k, m| m.downdate(k, gain)))
    }

    #[inline(always)]
    fn scaling(&self) -> Scaling<T> {
        delegate!(self, &NoModification, m => CovarianceModifier::<T, Np>::scaling(m),
            c => chain::scaling(c))
    }

    fn lane_kernel(&self) -> Option<crate::LaneModifier<T>> {
        match self {
            AnyModifier::Exp(m) => CovarianceModifier::<T, Np>::lane_kernel(m),
            AnyModifier::NoModification => {
                CovarianceModifier::<T, Np>::lane_kernel(&NoModification)
            }
            _ => None,
        }
    }

    #[inline(always)]
    fn modify(
        &mut self,
        p: &mut PMat<T, Np>,
        ctx: &ModifyCtx<'_, T, Np>,
    ) -> Result<Activity, FdiError> {
        delegate!(self, &mut NoModification, m => CovarianceModifier::<T, Np>::modify(m, p, ctx),
            c => chain::modify(c, p, ctx))
    }

    fn reset(&mut self) {
        delegate!(self, &mut NoModification, m => CovarianceModifier::<T, Np>::reset(m),
            c => c.iter_mut().for_each(|m| m.reset()))
    }
}

macro_rules! from_modifier {
    ($($ty:ty => $variant:ident),* $(,)?) => {$(
        impl<T: Real, Np: Dim> From<$ty> for AnyModifier<T, Np>
        where
            DefaultAllocator: ParamAlloc<Np>,
        {
            fn from(m: $ty) -> Self {
                AnyModifier::$variant(m)
            }
        }
    )*};
}

from_modifier!(
    ExpForgetting<T> => Exp,
    PaperEq13Typo<T> => PaperEq13Typo,
    RandomWalk<T, Np> => RandomWalk,
    Normalised<T> => Normalised,
    ConstantTrace<T> => ConstantTrace,
    Resetting<T> => Resetting,
    TraceBounds<T> => TraceBounds,
    EigenvalueBounds<T, Np> => EigenvalueBounds,
    Directional<T> => Directional,
    Vec<AnyModifier<T, Np>> => Chain,
);

impl<T: Real, Np: Dim> From<NoModification> for AnyModifier<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    fn from(_: NoModification) -> Self {
        AnyModifier::NoModification
    }
}

impl<T: Real, Np: Dim, A, B> From<crate::Chain<A, B>> for AnyModifier<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
    A: Into<AnyModifier<T, Np>>,
    B: Into<AnyModifier<T, Np>>,
{
    /// `Chain(a, b)` becomes `Chain(vec![a, b])`, the same computation.
    fn from(c: crate::Chain<A, B>) -> Self {
        AnyModifier::Chain(alloc::vec![c.0.into(), c.1.into()])
    }
}

/// An RLS estimator chosen at run time: the [`Rls`] kernel with any built-in modifier, or the U-D
/// form [`UdRls`]. [`Estimator`] is implemented by delegation (one `match` per call); each variant
/// computes bit for bit what the wrapped estimator computes alone.
///
/// `Clone`, `Send` and `Sync` hold where the parts do (every `Const<N>` and `Dyn` size).
#[derive(Clone, Debug)]
pub enum AnyRls<T: Real, Np: Dim, F: RlsForm>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
{
    /// The RLS kernel with a run-time modifier.
    Rls(Rls<T, Np, F, AnyModifier<T, Np>>),
    /// The U-D factorised form (exponential forgetting).
    Ud(UdRls<T, Np, F>),
}

/// Delta-form [`AnyRls`].
pub type DeltaAnyRls<T, Np> = AnyRls<T, Np, fdi_traits::Delta>;
/// Shift-form [`AnyRls`].
pub type ShiftAnyRls<T, Np> = AnyRls<T, Np, Shift>;

impl<T: Real, Np: Dim, F: RlsForm> AnyRls<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
{
    /// [`Rls::new`] with a run-time modifier.
    pub fn rls(cfg: RlsConfig<T, Np>, modifier: AnyModifier<T, Np>) -> Result<Self, FdiError> {
        Rls::new(cfg, modifier).map(AnyRls::Rls)
    }

    /// [`UdRls::new`].
    pub fn ud(cfg: RlsConfig<T, Np>, forgetting: ExpForgetting<T>) -> Result<Self, FdiError> {
        UdRls::new(cfg, forgetting).map(AnyRls::Ud)
    }

    /// The validated configuration.
    pub fn config(&self) -> &RlsConfig<T, Np> {
        match self {
            AnyRls::Rls(e) => e.config(),
            AnyRls::Ud(e) => e.config(),
        }
    }

    /// `"rls"` or `"ud"`, for reports.
    pub fn kind(&self) -> &'static str {
        match self {
            AnyRls::Rls(_) => "rls",
            AnyRls::Ud(_) => "ud",
        }
    }
}

impl<T: Real, Np: Dim, F: RlsForm> From<Rls<T, Np, F, AnyModifier<T, Np>>> for AnyRls<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
{
    fn from(e: Rls<T, Np, F, AnyModifier<T, Np>>) -> Self {
        AnyRls::Rls(e)
    }
}

impl<T: Real, Np: Dim, F: RlsForm> From<UdRls<T, Np, F>> for AnyRls<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
{
    fn from(e: UdRls<T, Np, F>) -> Self {
        AnyRls::Ud(e)
    }
}

impl<T: Real, Np: Dim, F: RlsForm> Estimator for AnyRls<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
    PVec<T, Np>: Send,
{
    type T = T;
    type Np = Np;

    #[inline]
    fn update(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, FdiError> {
        match self {
            AnyRls::Rls(e) => e.update(reg),
            AnyRls::Ud(e) => e.update(reg),
        }
    }

    #[inline]
    fn theta(&self) -> &PVec<T, Np> {
        match self {
            AnyRls::Rls(e) => e.theta(),
            AnyRls::Ud(e) => e.theta(),
        }
    }

    fn covariance(&self) -> Cow<'_, PMat<T, Np>> {
        match self {
            AnyRls::Rls(e) => e.covariance(),
            AnyRls::Ud(e) => e.covariance(),
        }
    }

    fn reset(&mut self) {
        match self {
            AnyRls::Rls(e) => e.reset(),
            AnyRls::Ud(e) => e.reset(),
        }
    }

    #[inline]
    fn counters(&self) -> GuardCounters {
        match self {
            AnyRls::Rls(e) => e.counters(),
            AnyRls::Ud(e) => e.counters(),
        }
    }
}
