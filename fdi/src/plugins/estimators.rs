//! The built-in estimators (SPEC 4): the RLS family with every covariance modification (or a chain of
//! them) and every update form, and the U-D factorised RLS. Both run in the delta form (the hybrid
//! delta RLS, eq. 12) or the shift form; the direct-form filters use the shift estimator.
//!
//! Shift form: the delta numbers of the scenario are mapped to the shift estimator that produces the
//! same θ̂ sequence (SPEC 4.2: λz = 1 − λ·dt, P_shift(0) = (dt·λz/Γ)·P_delta(0), Γ_shift = 1, and
//! each covariance modification mapped by `fdi_estimators::AnyModifier::shift_equivalent`; the
//! printed eq. 13 has no shift form and is refused there).

use serde::{Deserialize, Serialize};

use nalgebra::{DefaultAllocator, Dim};

use fdi_estimators::{
    AnyModifier, ConstantTrace, Directional, EigenvalueBounds, ExpForgetting, Normalised,
    PaperEq13Typo, PdPolicy, RandomWalk, Resetting, Rls, RlsConfig, TraceBounds, UdRls, UpdateForm,
    shift_equivalent,
};
use fdi_traits::{OperatorForm, PMat, PVec, ParamAlloc, Real};

use crate::error::AppError;
use crate::registry::{
    ConfigIssue, EstimatorContext, EstimatorForm, EstimatorPlugin, EstimatorVisitor,
};

/// Update forms, as written in scenario files.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateName {
    /// Exactly symmetric P (default).
    #[default]
    Symmetric,
    /// The textbook P − K·(Pφ)ᵀ (loses symmetry; for studies).
    Naive,
    /// The literal P − K·(φᵀP).
    NaiveRow,
}

impl UpdateName {
    fn form(self) -> UpdateForm {
        match self {
            UpdateName::Symmetric => UpdateForm::Symmetric,
            UpdateName::Naive => UpdateForm::Naive,
            UpdateName::NaiveRow => UpdateForm::NaiveRow,
        }
    }
}

/// Reaction to a loss of positive definiteness, as written in scenario files.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PdName {
    /// Stop with an error naming the sample (default).
    #[default]
    Error,
    /// Repair P and count the event.
    Repair,
}

/// The covariance modifications of the RLS family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModifierName {
    /// Exponential forgetting at rate λ (corrected eq. 13).
    Forgetting,
    /// The printed eq. 13 (for comparison only).
    PaperEq13Typo,
    /// Random walk / Kalman: Ω = Q.
    RandomWalk,
    /// Normalised RLS: Γ = γ + μ·φᵀφ.
    Normalised,
    /// Constant trace.
    ConstantTrace,
    /// Covariance resetting.
    Resetting,
    /// Trace bounds.
    TraceBounds,
    /// Eigenvalue bounds.
    EigenvalueBounds,
    /// Directional forgetting.
    Directional,
    /// No modification (λ = 0).
    None,
}

/// `[estimator.rls.forgetting]` (and `paper_eq13_typo`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForgettingTable {
    /// Forgetting rate λ, 1/s (λz = 1 − λ·dt); needs 0 ≤ λ·dt < 1.
    pub lambda: f64,
}

impl Default for ForgettingTable {
    fn default() -> Self {
        ForgettingTable { lambda: 5.0 }
    }
}

/// `[estimator.rls.random_walk]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomWalkTable {
    /// Q = q·P(0): the parameter random-walk covariance relative to the structure's P(0).
    pub q: f64,
}

impl Default for RandomWalkTable {
    fn default() -> Self {
        RandomWalkTable { q: 1e-4 }
    }
}

/// `[estimator.rls.normalised]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MuTable {
    /// μ ≥ 0 in Γ = γ + μ·φᵀφ.
    pub mu: f64,
}

impl Default for MuTable {
    fn default() -> Self {
        MuTable { mu: 1.0 }
    }
}

/// `[estimator.rls.directional]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DirectionalTable {
    /// Directional forgetting factor μ ∈ (0, 1] (forget only along the excited direction).
    pub mu: f64,
}

impl Default for DirectionalTable {
    fn default() -> Self {
        DirectionalTable { mu: 0.999 }
    }
}

/// `[estimator.rls.constant_trace]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantTraceTable {
    /// Trace kept, relative to trace P(0).
    pub trace: f64,
    /// Floor of the forgetting, in (0, 1].
    pub floor: f64,
}

impl Default for ConstantTraceTable {
    fn default() -> Self {
        ConstantTraceTable {
            trace: 1.0,
            floor: 0.5,
        }
    }
}

/// `[estimator.rls.resetting]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResettingTable {
    /// Reset P to P(0) every this many updates (0: never).
    pub every: u64,
    /// Reset when trace P falls below this, relative to trace P(0) (0: never).
    pub below: f64,
}

/// `[estimator.rls.trace_bounds]` and `[estimator.rls.eigenvalue_bounds]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoundsTable {
    /// Lower bound, relative to P(0) (trace for `trace_bounds`, largest diagonal entry for
    /// `eigenvalue_bounds`).
    pub min: f64,
    /// Upper bound, relative likewise.
    pub max: f64,
}

impl Default for BoundsTable {
    fn default() -> Self {
        BoundsTable {
            min: 1e-6,
            max: 1.0,
        }
    }
}

/// `[estimator.rls]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlsTable {
    /// Normalisation Γ > 0.
    pub gamma: f64,
    /// Gain α ∈ (0, 1] (the shift form needs 1).
    pub alpha: f64,
    /// `symmetric` | `naive` | `naive_row`.
    pub update: UpdateName,
    /// `error` | `repair` on a loss of positive definiteness.
    pub pd_policy: PdName,
    /// The covariance modification, or a chain applied in this order.
    pub modifiers: Vec<ModifierName>,
    /// Exponential forgetting.
    pub forgetting: ForgettingTable,
    /// The printed eq. 13.
    pub paper_eq13_typo: ForgettingTable,
    /// Random walk.
    pub random_walk: RandomWalkTable,
    /// Normalised RLS.
    pub normalised: MuTable,
    /// Constant trace.
    pub constant_trace: ConstantTraceTable,
    /// Resetting.
    pub resetting: ResettingTable,
    /// Trace bounds.
    pub trace_bounds: BoundsTable,
    /// Eigenvalue bounds.
    pub eigenvalue_bounds: BoundsTable,
    /// Directional forgetting.
    pub directional: DirectionalTable,
}

impl Default for RlsTable {
    fn default() -> Self {
        RlsTable {
            gamma: 1.0,
            alpha: 1.0,
            update: UpdateName::Symmetric,
            pd_policy: PdName::Error,
            modifiers: vec![ModifierName::Forgetting],
            forgetting: ForgettingTable::default(),
            paper_eq13_typo: ForgettingTable::default(),
            random_walk: RandomWalkTable::default(),
            normalised: MuTable::default(),
            constant_trace: ConstantTraceTable::default(),
            resetting: ResettingTable::default(),
            trace_bounds: BoundsTable::default(),
            eigenvalue_bounds: BoundsTable::default(),
            directional: DirectionalTable::default(),
        }
    }
}

pub(crate) fn check_lambda(key: &str, lambda: f64, dt: f64) -> Result<(), ConfigIssue> {
    ConfigIssue::non_negative(key, lambda)?;
    let l_dt = lambda * dt;
    if l_dt >= 1.0 {
        return Err(ConfigIssue::new(
            key,
            format!(
                "λ·dt = {l_dt} must lie in [0, 1) (λ is a forgetting rate in 1/s); with dt = {dt} this needs λ < {}",
                1.0 / dt
            ),
        ));
    }
    Ok(())
}

/// Range of the normalisation Γ: a scale near 1 (SPEC 4); beyond it P(0)/Γ and Γ·φᵀPφ leave the
/// range in which the update's products stay finite.
pub const GAMMA_RANGE: (f64, f64) = (1e-6, 1e6);
/// Smallest gain α: below it the estimator practically stops adapting and the U-D update's
/// 1/α − 1 loses the scalar's range.
pub const MIN_ALPHA: f64 = 1e-6;

pub(crate) fn check_common(gamma: f64, alpha: f64, form: OperatorForm) -> Result<(), ConfigIssue> {
    ConfigIssue::positive("gamma", gamma)?;
    if !(GAMMA_RANGE.0..=GAMMA_RANGE.1).contains(&gamma) {
        return Err(ConfigIssue::new(
            "gamma",
            format!(
                "the normalisation Γ is a scale near 1 (SPEC 4); allowed [{:e}, {:e}], got {gamma:e}",
                GAMMA_RANGE.0, GAMMA_RANGE.1
            ),
        ));
    }
    if !(MIN_ALPHA..=1.0).contains(&alpha) {
        return Err(ConfigIssue::new(
            "alpha",
            format!(
                "must lie in [{MIN_ALPHA:e}, 1] (a gain below {MIN_ALPHA:e} stops the adaptation), got {alpha}"
            ),
        ));
    }
    if form != OperatorForm::Delta && alpha != 1.0 {
        return Err(ConfigIssue::new(
            "alpha",
            format!(
                "the {form} form is the shift estimator equivalent to the delta one, which needs alpha = 1 (SPEC 4.2), got {alpha}"
            ),
        ));
    }
    Ok(())
}

/// Cov(θ̂) ≈ c·σ̂²·P: c = 1 for the shift RLS; the delta RLS's P is the shift one divided by
/// dt·λz/Γ (SPEC 4.2).
pub(crate) fn covariance_scale_of(lambda: f64, gamma: f64, form: OperatorForm, dt: f64) -> f64 {
    match form {
        OperatorForm::Delta => dt * (1.0 - lambda * dt) / gamma,
        _ => 1.0,
    }
}

/// The delta-form configuration both estimators start from: the structure's P(0), α and Γ.
fn delta_config<T: Real, Np: Dim>(
    ctx: &EstimatorContext<T, Np>,
    alpha: f64,
    gamma: f64,
) -> RlsConfig<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let mut cfg = RlsConfig::new(T::lit(ctx.dt), ctx.p0.clone());
    cfg.alpha = T::lit(alpha);
    cfg.gamma = T::lit(gamma);
    cfg
}

impl RlsTable {
    /// The forgetting rate the shift mapping uses: the chain's exponential forgetting, if any.
    fn lambda(&self) -> f64 {
        if self.modifiers.contains(&ModifierName::Forgetting) {
            self.forgetting.lambda
        } else {
            0.0
        }
    }

    fn modifier<T: Real, Np: Dim>(&self, m: ModifierName, p0: &PMat<T, Np>) -> AnyModifier<T, Np>
    where
        DefaultAllocator: ParamAlloc<Np>,
    {
        let tr0 = p0.trace().to_f64();
        let d0 = p0.diagonal().iter().map(|x| x.to_f64()).fold(0.0, f64::max);
        match m {
            ModifierName::Forgetting => {
                AnyModifier::Exp(ExpForgetting::rate(self.forgetting.lambda))
            }
            ModifierName::PaperEq13Typo => {
                AnyModifier::PaperEq13Typo(PaperEq13Typo::rate(self.paper_eq13_typo.lambda))
            }
            ModifierName::RandomWalk => {
                AnyModifier::RandomWalk(RandomWalk::new(p0.clone() * T::lit(self.random_walk.q)))
            }
            ModifierName::Normalised => {
                AnyModifier::Normalised(Normalised::new(self.normalised.mu))
            }
            ModifierName::ConstantTrace => AnyModifier::ConstantTrace(ConstantTrace::new(
                self.constant_trace.trace * tr0,
                self.constant_trace.floor,
            )),
            ModifierName::Resetting => AnyModifier::Resetting(if self.resetting.every > 0 {
                Resetting::every(self.resetting.every)
            } else {
                Resetting::on_trace(Some(self.resetting.below * tr0), None)
            }),
            ModifierName::TraceBounds => AnyModifier::TraceBounds(TraceBounds::between(
                self.trace_bounds.min * tr0,
                self.trace_bounds.max * tr0,
            )),
            ModifierName::EigenvalueBounds => {
                AnyModifier::EigenvalueBounds(EigenvalueBounds::between(
                    self.eigenvalue_bounds.min * d0,
                    self.eigenvalue_bounds.max * d0,
                ))
            }
            ModifierName::Directional => {
                AnyModifier::Directional(Directional::new(self.directional.mu))
            }
            ModifierName::None => AnyModifier::NoModification,
        }
    }
}

/// The RLS family (`kind = "rls"`).
pub struct RlsEstimator;

impl EstimatorPlugin for RlsEstimator {
    const NAME: &'static str = "rls";
    const ABOUT: &'static str = "RLS (hybrid delta eq. 12 / shift): forgetting, random walk, normalised, constant trace, resetting, trace/eigenvalue bounds, directional, chains; symmetric/naive/naive_row updates";
    type Config = RlsTable;

    fn validate(c: &RlsTable, dt: f64, form: OperatorForm) -> Result<(), ConfigIssue> {
        check_common(c.gamma, c.alpha, form)?;
        if c.modifiers.is_empty() {
            return Err(ConfigIssue::new(
                "modifiers",
                "lists no covariance modification; use [\"none\"] for plain least squares",
            ));
        }
        if form != OperatorForm::Delta && c.modifiers.contains(&ModifierName::PaperEq13Typo) {
            return Err(ConfigIssue::new(
                "modifiers",
                format!(
                    "`paper_eq13_typo` (the printed eq. 13) exists in the delta form only, not in the {form} form"
                ),
            ));
        }
        for (i, m) in c.modifiers.iter().enumerate() {
            if c.modifiers[..i].contains(m) {
                return Err(ConfigIssue::new(
                    "modifiers",
                    format!("`{m:?}` is listed twice"),
                ));
            }
            match m {
                ModifierName::Forgetting => {
                    check_lambda("forgetting.lambda", c.forgetting.lambda, dt)?
                }
                ModifierName::PaperEq13Typo => {
                    check_lambda("paper_eq13_typo.lambda", c.paper_eq13_typo.lambda, dt)?
                }
                ModifierName::RandomWalk => {
                    ConfigIssue::non_negative("random_walk.q", c.random_walk.q)?
                }
                ModifierName::Normalised => {
                    ConfigIssue::non_negative("normalised.mu", c.normalised.mu)?
                }
                ModifierName::ConstantTrace => {
                    ConfigIssue::positive("constant_trace.trace", c.constant_trace.trace)?;
                    if !(c.constant_trace.floor > 0.0 && c.constant_trace.floor <= 1.0) {
                        return Err(ConfigIssue::new(
                            "constant_trace.floor",
                            format!("must lie in (0, 1], got {}", c.constant_trace.floor),
                        ));
                    }
                }
                ModifierName::Resetting => {
                    if c.resetting.every == 0 {
                        ConfigIssue::positive("resetting.below", c.resetting.below)?;
                    }
                }
                ModifierName::TraceBounds | ModifierName::EigenvalueBounds => {
                    let (key, b) = if *m == ModifierName::TraceBounds {
                        ("trace_bounds", &c.trace_bounds)
                    } else {
                        ("eigenvalue_bounds", &c.eigenvalue_bounds)
                    };
                    ConfigIssue::positive(&format!("{key}.min"), b.min)?;
                    if !(b.max > b.min && b.max.is_finite()) {
                        return Err(ConfigIssue::new(
                            format!("{key}.max"),
                            format!("must be finite and > {key}.min = {}, got {}", b.min, b.max),
                        ));
                    }
                }
                ModifierName::Directional => {
                    if !(c.directional.mu > 0.0 && c.directional.mu <= 1.0) {
                        return Err(ConfigIssue::new(
                            "directional.mu",
                            format!("must lie in (0, 1], got {}", c.directional.mu),
                        ));
                    }
                }
                ModifierName::None => {}
            }
        }
        Ok(())
    }

    fn covariance_scale(c: &RlsTable, form: OperatorForm, dt: f64) -> f64 {
        covariance_scale_of(c.lambda(), c.gamma, form, dt)
    }

    fn build<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        c: &RlsTable,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Result<V::Output, AppError>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send,
    {
        let mut cfg = delta_config(ctx, c.alpha, c.gamma);
        cfg.update = c.update.form();
        cfg.pd_policy = match c.pd_policy {
            PdName::Error => PdPolicy::Error,
            PdName::Repair => PdPolicy::Repair,
        };
        let mods: Vec<AnyModifier<T, Np>> = c
            .modifiers
            .iter()
            .map(|m| c.modifier(*m, &cfg.p0))
            .collect();
        let modifier = if mods.len() == 1 {
            mods.into_iter()
                .next()
                .unwrap_or(AnyModifier::NoModification)
        } else {
            AnyModifier::Chain(mods)
        };
        // The shift form: the shift estimator with the same θ̂ sequence (SPEC 4.2, every modifier
        // mapped by `AnyModifier::shift_equivalent`).
        let (cfg, modifier) = if F::KIND == OperatorForm::Delta {
            (cfg, modifier)
        } else {
            let eq = modifier.shift_equivalent(&cfg)?;
            (eq.config, eq.modifier)
        };
        v.visit(Rls::<T, Np, F::Kernel, AnyModifier<T, Np>>::new(
            cfg, modifier,
        )?)
    }
}

/// `[estimator.ud]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UdTable {
    /// Normalisation Γ > 0.
    pub gamma: f64,
    /// Gain α ∈ (0, 1] (the shift form needs 1).
    pub alpha: f64,
    /// Forgetting rate λ, 1/s.
    pub lambda: f64,
}

impl Default for UdTable {
    fn default() -> Self {
        UdTable {
            gamma: 1.0,
            alpha: 1.0,
            lambda: 5.0,
        }
    }
}

/// The Bierman U-D factorised RLS with exponential forgetting (`kind = "ud"`).
pub struct UdEstimator;

impl EstimatorPlugin for UdEstimator {
    const NAME: &'static str = "ud";
    const ABOUT: &'static str =
        "Bierman U-D factorised RLS with exponential forgetting (delta / shift)";
    type Config = UdTable;

    fn validate(c: &UdTable, dt: f64, form: OperatorForm) -> Result<(), ConfigIssue> {
        check_common(c.gamma, c.alpha, form)?;
        check_lambda("lambda", c.lambda, dt)
    }

    fn covariance_scale(c: &UdTable, form: OperatorForm, dt: f64) -> f64 {
        covariance_scale_of(c.lambda, c.gamma, form, dt)
    }

    fn build<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        c: &UdTable,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Result<V::Output, AppError>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send,
    {
        let cfg = delta_config(ctx, c.alpha, c.gamma);
        let (cfg, forgetting) = if F::KIND == OperatorForm::Delta {
            (cfg, ExpForgetting::rate(c.lambda))
        } else {
            let eq = shift_equivalent(&cfg, c.lambda)?;
            (eq.config, eq.forgetting)
        };
        v.visit(UdRls::<T, Np, F::Kernel>::new(cfg, forgetting)?)
    }
}
