//! Exponential forgetting (SPEC 4.1, 4.2) and the paper's printed eq. 13 (a typo, for comparison).

use alloc::format;

use fdi_traits::{FdiError, OperatorForm, PMat, ParamAlloc, Real};
use nalgebra::{DefaultAllocator, Dim};

use crate::config::validate_dt;
use crate::modifier::{Activity, CovarianceModifier, ModifyCtx, Scaling, Setup};

/// How much to forget, in either domain. The two are related by λz = 1 − dt·λ (SPEC 4.1, 4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Forgetting {
    /// No forgetting (λ = 0, λz = 1).
    None,
    /// A forgetting **rate** λ in s⁻¹, the delta form's natural parameter: 0 ≤ λ·dt < 1
    /// (the paper's "λ ≤ 1" is the shift-domain condition, SPEC 4.1). Memory ≈ 1/λ seconds.
    Rate(f64),
    /// A forgetting **factor** λz ∈ (0, 1], the shift form's natural parameter. Memory ≈ 1/(1 − λz)
    /// samples (MATLAB's guidance: 0.97–0.995 is typical).
    Factor(f64),
}

impl Forgetting {
    /// Checks the value against `dt`; the error names `lambda` (rate) or `lambda_z` (factor).
    pub fn validate(self, dt: f64) -> Result<(), FdiError> {
        validate_dt(dt)?;
        match self {
            Forgetting::None => Ok(()),
            Forgetting::Rate(l) => {
                if !(l >= 0.0 && l.is_finite()) {
                    return Err(FdiError::invalid(
                        "lambda",
                        format!("the forgetting rate must be finite and >= 0 (1/s), got {l}"),
                    ));
                }
                if !(l * dt < 1.0) {
                    return Err(FdiError::invalid(
                        "lambda",
                        format!(
                            "needs 0 <= lambda*dt < 1 (SPEC 4.1); lambda = {l} 1/s with dt = {dt} s \
                             gives {}",
                            l * dt
                        ),
                    ));
                }
                Ok(())
            }
            Forgetting::Factor(lz) => {
                if !(lz > 0.0 && lz <= 1.0) {
                    return Err(FdiError::invalid(
                        "lambda_z",
                        format!("the forgetting factor must lie in (0, 1], got {lz}"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// dt·λ = 1 − λz, computed from whichever was given.
    pub fn dt_lambda(self, dt: f64) -> f64 {
        match self {
            Forgetting::None => 0.0,
            Forgetting::Rate(l) => l * dt,
            Forgetting::Factor(lz) => 1.0 - lz,
        }
    }

    /// The shift-domain factor λz = 1 − dt·λ.
    pub fn lambda_z(self, dt: f64) -> f64 {
        match self {
            Forgetting::None => 1.0,
            Forgetting::Rate(l) => 1.0 - l * dt,
            Forgetting::Factor(lz) => lz,
        }
    }

    /// The delta-domain rate λ = (1 − λz)/dt in s⁻¹.
    pub fn rate(self, dt: f64) -> f64 {
        self.dt_lambda(dt) / dt
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Action<T> {
    Identity,
    /// Delta: P ← P + dt·Ω, Ω = λ/(1 − dtλ)·P, i.e. P + ρ·P with ρ = dtλ/(1 − dtλ) (increment form).
    Increment {
        rho: T,
    },
    /// Shift: P ← P/λz, as a multiplication by 1/λz.
    Scale {
        inv: T,
    },
}

/// Exponential forgetting: the corrected eq. 13 in the delta form, `P ← P/λz` in the shift form.
///
/// Delta (SPEC 4.1): after the downdate `P_c = P − dt·N`, `Ω = λ/(1 − dt·λ)·P_c` and
/// `P ← P_c + dt·Ω`. The increment `dt·Ω = ρ·P_c`, `ρ = dtλ/(1 − dtλ)`, is computed from dt and λ
/// directly, so at fast sampling (dtλ ≪ 1) the forgetting keeps its relative accuracy instead of
/// being rounded into `1/λz`. Shift (SPEC 4.2): `P ← P_c/λz` and the gain denominator weight is λz
/// (`den = Γ·λz + φᵀPφ`, classical for Γ = 1).
///
/// Either form accepts either parametrisation ([`Forgetting::Rate`] or [`Forgetting::Factor`]);
/// they are converted with λz = 1 − dt·λ.
///
/// Source: SPEC 4.1/4.2; Ljung & Söderström, *Theory and Practice of Recursive Identification*
/// (1983); the MATLAB System Identification Toolbox "forgetting factor" algorithm. Valid ranges:
/// see [`Forgetting`].
///
/// Without excitation P grows like λz⁻ᵏ (windup, research note A1-1); chain it with
/// [`TraceBounds`](crate::TraceBounds) or use [`Directional`](crate::Directional) where excitation
/// can vanish.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpForgetting<T> {
    spec: Forgetting,
    action: Action<T>,
    weight: T,
}

impl<T: Real> ExpForgetting<T> {
    /// Forgetting from a [`Forgetting`] specification.
    pub fn new(spec: Forgetting) -> Self {
        ExpForgetting {
            spec,
            action: Action::Identity,
            weight: T::one(),
        }
    }

    /// A forgetting rate λ in s⁻¹ (delta form's parameter; SPEC 7 uses λ = 5 s⁻¹).
    pub fn rate(lambda: f64) -> Self {
        Self::new(Forgetting::Rate(lambda))
    }

    /// A forgetting factor λz ∈ (0, 1] (shift form's parameter).
    pub fn factor(lambda_z: f64) -> Self {
        Self::new(Forgetting::Factor(lambda_z))
    }

    /// No forgetting (pure RLS).
    pub fn none() -> Self {
        Self::new(Forgetting::None)
    }

    /// The specification this modifier was built from.
    pub fn spec(&self) -> Forgetting {
        self.spec
    }

    /// Validates for `form` and `dt` and precomputes the constants (shared with [`UdRls`](crate::UdRls)).
    pub(crate) fn prepare(&mut self, form: OperatorForm, dt: f64) -> Result<(), FdiError> {
        self.spec.validate(dt)?;
        let dtl = self.spec.dt_lambda(dt);
        self.weight = T::one();
        self.action = if dtl == 0.0 {
            Action::Identity
        } else {
            match form {
                OperatorForm::Delta => Action::Increment {
                    rho: T::lit(dtl / (1.0 - dtl)),
                },
                OperatorForm::Shift => {
                    let lz = self.spec.lambda_z(dt);
                    self.weight = T::lit(lz);
                    Action::Scale {
                        inv: T::lit(1.0 / lz),
                    }
                }
                OperatorForm::DirectForm => {
                    return Err(FdiError::Unsupported {
                        what: "exponential forgetting",
                        reason: "no estimator runs in the direct form; use Delta or Shift".into(),
                    });
                }
            }
        };
        Ok(())
    }

    /// Applies the forgetting to a slice of values (the diagonal D of a U-D factor).
    #[inline(always)]
    pub(crate) fn apply(&self, xs: &mut [T]) {
        <Self as CovarianceModifier<T, nalgebra::U1>>::scaling(self).apply_all(xs);
    }

    /// The shift-form denominator weight (λz, or 1 in the delta form / without forgetting).
    #[inline(always)]
    pub(crate) fn weight(&self) -> T {
        self.weight
    }
}

impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for ExpForgetting<T>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    const MODIFIES: bool = false;

    fn bind(&mut self, setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        self.prepare(setup.form, setup.dt.to_f64())
    }

    #[inline(always)]
    fn shift_weight(&self) -> T {
        self.weight
    }

    #[inline(always)]
    fn scaling(&self) -> Scaling<T> {
        match self.action {
            Action::Identity => Scaling::None,
            Action::Increment { rho } => Scaling::Increment(rho),
            Action::Scale { inv } => Scaling::Factor(inv),
        }
    }

    fn lane_kernel(&self) -> Option<crate::LaneModifier<T>> {
        Some(crate::LaneModifier {
            scaling: CovarianceModifier::<T, Np>::scaling(self),
            shift_weight: self.weight,
        })
    }
}

/// **The paper's printed eq. 13, which is a typo** — kept only to compare against (SPEC 4.1, 10.5).
///
/// The paper prints `Ω = (1/(1 − dt·λ))·(λ·P − dt·N)` with P the covariance *before* the downdate.
/// That mixes units (λP is P/s, dt·N is P·s) and is not the exponentially weighted least-squares
/// solution; the correct expression is `Ω = λ/(1 − dt·λ)·(P − dt·N)` ([`ExpForgetting`]). With
/// `P_c = P − dt·N` and `dt·N = κ·g·gᵀ` the printed form is
/// `P ← P_c + (dt·λ/λz)·P_c + (dt·(λ − 1)/λz)·κ·g·gᵀ`, λz = 1 − dt·λ, which is what this computes.
///
/// Delta form only (binding it to a shift estimator is [`FdiError::Unsupported`]); λ is a rate in
/// s⁻¹ with 0 ≤ λ·dt < 1.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperEq13Typo<T> {
    lambda: f64,
    rho: T,
    beta: T,
}

impl<T: Real> PaperEq13Typo<T> {
    /// The printed eq. 13 with forgetting rate λ (s⁻¹).
    pub fn rate(lambda: f64) -> Self {
        PaperEq13Typo {
            lambda,
            rho: T::zero(),
            beta: T::zero(),
        }
    }
}

impl<T: Real, Np: Dim> CovarianceModifier<T, Np> for PaperEq13Typo<T>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    fn bind(&mut self, setup: &Setup<'_, T, Np>) -> Result<(), FdiError> {
        if setup.form != OperatorForm::Delta {
            return Err(FdiError::Unsupported {
                what: "PaperEq13Typo",
                reason: "the printed eq. 13 is a delta-form formula; use ExpForgetting".into(),
            });
        }
        let dt = setup.dt.to_f64();
        Forgetting::Rate(self.lambda).validate(dt)?;
        let lz = 1.0 - self.lambda * dt;
        self.rho = T::lit(self.lambda * dt / lz);
        self.beta = T::lit(dt * (self.lambda - 1.0) / lz);
        Ok(())
    }

    fn modify(
        &mut self,
        p: &mut PMat<T, Np>,
        ctx: &ModifyCtx<'_, T, Np>,
    ) -> Result<Activity, FdiError> {
        let n = p.nrows();
        let g = ctx.g.as_slice();
        let bk = self.beta * ctx.kappa;
        let ps = p.as_mut_slice();
        for j in 0..n {
            for i in 0..n {
                let x = ps[j * n + i];
                ps[j * n + i] = x + self.rho * x + bk * (g[i] * g[j]);
            }
        }
        Ok(Activity::NONE)
    }
}
