//! Configuration shared by the RLS estimators, validated once at construction.

use alloc::format;

use fdi_traits::{FdiError, PMat, PVec, ParamAlloc, Real};
use nalgebra::{DefaultAllocator, Dim, DimName, U1};

use crate::linalg;

/// How the covariance update is computed (SPEC 4.3, "numerically robust forms").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum UpdateForm {
    /// Exactly symmetric update (default): the upper triangle of `P − κ·g·gᵀ` is computed once and
    /// mirrored, so P is symmetric bit for bit after every update.
    #[default]
    Symmetric,
    /// The textbook update as most code writes it: `P ← P − K·gᵀ` with `g = Pφ`, `K = κ·g`, i.e. the
    /// row φᵀP replaced by (Pφ)ᵀ, which is only equal for an exactly symmetric P (numpy
    /// `P - np.outer(k, g)`; the research note's "conventional update"). Its rounding asymmetry is
    /// never damped: the skew part of P is multiplied by exactly 1/λz every update (linearisation:
    /// skew(dF(δ)) = δ/λz), so with forgetting P becomes asymmetric and then indefinite after about
    /// ln(1/eps)/ln(1/λz) updates (≈ 700 in f64, ≈ 300 in f32 at λz = 0.95). Kept for the numerical
    /// studies and as the negative control; never the default.
    Naive,
    /// The textbook update with the row computed from P: `P ← P − K·(φᵀP)`, `K = κ·Pφ` (the literal
    /// formula of SPEC 4.3). Not exactly symmetric either, but its skew rounding error propagates by
    /// the congruence δ ↦ (I − Kφᵀ)·δ·(I − Kφᵀ)ᵀ/λz, which contracts on well-excited data, so the
    /// asymmetry stays at the rounding level. For the studies.
    ///
    /// Serialized as `naive_row`; [`UpdateForm::name`]'s `naive-row` is accepted too.
    #[cfg_attr(feature = "serde", serde(alias = "naive-row"))]
    NaiveRow,
}

impl UpdateForm {
    /// Lower-case name used in bench ids and reports.
    pub const fn name(self) -> &'static str {
        match self {
            UpdateForm::Symmetric => "symmetric",
            UpdateForm::Naive => "naive",
            UpdateForm::NaiveRow => "naive-row",
        }
    }
}

/// What an estimator does when it detects that P lost positive definiteness.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum PdPolicy {
    /// Refuse the update with [`FdiError::NotPositiveDefinite`] naming the step; θ̂ and P keep their
    /// values from before the update (default).
    #[default]
    Error,
    /// Reset P to P(0) and redo the update from there (a covariance reset, as ArduPilot and most
    /// flight estimators do to guarantee recovery). Counted in `GuardCounters::pd_repairs`. If the
    /// redone update fails too, the error is returned as with [`PdPolicy::Error`].
    Repair,
}

/// Configuration of [`Rls`](crate::Rls) and [`UdRls`](crate::UdRls) (SPEC 4.1, 4.2, 3.5).
///
/// The forgetting or other covariance modification is *not* here: it is the estimator's
/// [`CovarianceModifier`](crate::CovarianceModifier) type parameter, carrying its own parameters
/// (λ lives in [`ExpForgetting`](crate::ExpForgetting), Q in [`RandomWalk`](crate::RandomWalk), …).
/// That keeps one meaning per field whatever the modification, and lets modifications be chained.
///
/// All values are validated by the estimator's `new`; each violation is an
/// [`FdiError::InvalidConfig`] (or [`FdiError::DimensionMismatch`]) naming the field.
#[derive(Clone, Debug, PartialEq)]
pub struct RlsConfig<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Sampling period `dt` in seconds, finite and > 0. The delta form uses it in every update
    /// (eq. 12); both forms use it to convert a forgetting rate λ into a factor λz = 1 − dt·λ.
    pub dt: T,
    /// Gain α ∈ (0, 1] (eq. 12). The delta/shift equivalence (SPEC 4.2) needs α = 1.
    pub alpha: T,
    /// Normaliser Γ, finite and > 0. Delta form: `den = Γ + dt·φᵀPφ` (eq. 12). Shift form:
    /// `den = Γ·w + φᵀPφ`, where `w` is the modifier's
    /// [`shift_weight`](crate::CovarianceModifier::shift_weight) (λz for exponential forgetting), so
    /// Γ = 1 is the classical exponentially weighted RLS `den = λz + φᵀPφ`; for the Kalman
    /// (random-walk) modification Γ is the measurement-noise variance.
    pub gamma: T,
    /// Initial covariance P(0): square, finite, symmetric (to `16·eps·n` relative; it is then
    /// symmetrised exactly) and positive definite. Scale it to the regressors (SPEC 3.5, see
    /// [`scaled_p0`]).
    pub p0: PMat<T, Np>,
    /// Initial estimate θ̂(0), finite, of the same dimension as P(0) (SPEC 3.4: zero).
    pub theta0: PVec<T, Np>,
    /// Covariance update form (default [`UpdateForm::Symmetric`]).
    pub update: UpdateForm,
    /// Reaction to a detected loss of positive definiteness (default [`PdPolicy::Error`]).
    pub pd_policy: PdPolicy,
    /// A full Cholesky test of (the symmetric part of) P every this many updates, in addition to the
    /// cheap per-update certificates (φᵀPφ ≥ 0, diag(P) > 0, all finite). 0 (default) disables it.
    /// Costs O(n³) when it runs. Ignored by [`UdRls`](crate::UdRls), whose check (all d > 0) is exact.
    pub pd_check_interval: u32,
}

impl<T: Real, Np: Dim> RlsConfig<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// A configuration with the given `dt` and P(0), θ̂(0) = 0, α = Γ = 1 and the defaults above.
    pub fn new(dt: T, p0: PMat<T, Np>) -> Self {
        let (np, _) = p0.shape_generic();
        RlsConfig {
            dt,
            alpha: T::one(),
            gamma: T::one(),
            theta0: PVec::<T, Np>::zeros_generic(np, U1),
            p0,
            update: UpdateForm::Symmetric,
            pd_policy: PdPolicy::Error,
            pd_check_interval: 0,
        }
    }

    /// A configuration with P(0) = `p`·I of dimension `np`.
    pub fn isotropic(np: Np, dt: T, p: T) -> Self {
        Self::new(dt, PMat::<T, Np>::identity_generic(np, np) * p)
    }

    /// The parameter dimension.
    pub fn n_params(&self) -> usize {
        self.p0.nrows()
    }

    /// Checks every field; returns the first violation as a typed error naming the field.
    pub fn validate(&self) -> Result<(), FdiError> {
        validate_dt(self.dt.to_f64())?;
        let alpha = self.alpha.to_f64();
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(FdiError::invalid(
                "alpha",
                format!("must lie in (0, 1], got {alpha}"),
            ));
        }
        let gamma = self.gamma.to_f64();
        if !(gamma > 0.0 && gamma.is_finite()) {
            return Err(FdiError::invalid(
                "gamma",
                format!("must be finite and > 0, got {gamma}"),
            ));
        }
        validate_square_spd("p0", &self.p0)?;
        let n = self.p0.nrows();
        if self.theta0.len() != n {
            return Err(FdiError::DimensionMismatch {
                what: "theta0",
                expected: n,
                found: self.theta0.len(),
            });
        }
        if !linalg::all_finite(self.theta0.as_slice()) {
            return Err(FdiError::invalid("theta0", "must be finite"));
        }
        Ok(())
    }
}

impl<T: Real, Np: DimName> Default for RlsConfig<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// The reference scenario's numbers (SPEC 7): dt = 0.1 ms, α = Γ = 1, θ̂(0) = 0, with an isotropic
    /// P(0) = 1e6·I. For SI regressors replace P(0) by the scaled one of SPEC 3.5 ([`scaled_p0`]).
    fn default() -> Self {
        Self::isotropic(Np::name(), T::lit(1e-4), T::lit(1e6))
    }
}

/// The scaled initial covariance of SPEC 3.5: `P(0) = p0·diag(1/s_i²)` for typical regressor
/// magnitudes `s` (one per parameter; `n = s.len()` must match `np`).
///
/// ```
/// use fdi_estimators::scaled_p0;
/// use nalgebra::Const;
/// // paper2 (SPEC 3.5): s = [y_s/η, y_s/η², v_s·Tm/η²], y_s = 1e-5 m, v_s = 1 V, η = 300, Tm = L0/R.
/// let (ys, eta, tm) = (1e-5, 300.0, 0.033 / 7.0);
/// let p = scaled_p0::<f64, _>(Const::<3>, 1e6, &[ys / eta, ys / (eta * eta), tm / (eta * eta)]).unwrap();
/// assert!((p[(0, 0)] - 1e6 * (eta / ys).powi(2)).abs() < 1e-3 * p[(0, 0)]);
/// assert_eq!(p[(0, 1)], 0.0);
/// ```
pub fn scaled_p0<T: Real, Np: Dim>(np: Np, p0: f64, s: &[f64]) -> Result<PMat<T, Np>, FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    if s.len() != np.value() {
        return Err(FdiError::DimensionMismatch {
            what: "typical magnitudes s",
            expected: np.value(),
            found: s.len(),
        });
    }
    if !(p0 > 0.0 && p0.is_finite()) {
        return Err(FdiError::invalid(
            "p0",
            format!("the scale must be finite and > 0, got {p0}"),
        ));
    }
    if let Some(bad) = s.iter().find(|x| !(x.is_finite() && **x != 0.0)) {
        return Err(FdiError::invalid(
            "s",
            format!("typical magnitudes must be finite and non-zero, got {bad}"),
        ));
    }
    let mut p = PMat::<T, Np>::zeros_generic(np, np);
    for (i, si) in s.iter().enumerate() {
        let v = p0 / (si * si);
        if !(v.is_finite() && T::lit(v).is_finite() && T::lit(v) > T::zero()) {
            return Err(FdiError::invalid(
                "p0",
                format!("p0/s[{i}]^2 = {v:e} is not representable in {}", T::NAME),
            ));
        }
        p[(i, i)] = T::lit(v);
    }
    Ok(p)
}

pub(crate) fn validate_dt(dt: f64) -> Result<(), FdiError> {
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(FdiError::invalid(
            "dt",
            format!("the sampling period must be finite and > 0, got {dt}"),
        ));
    }
    Ok(())
}

/// Square, finite, symmetric to `16·eps·n` relative, positive definite (Cholesky).
pub(crate) fn validate_square_spd<T: Real, Np: Dim>(
    field: &'static str,
    m: &PMat<T, Np>,
) -> Result<(), FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let n = m.nrows();
    if m.ncols() != n {
        return Err(FdiError::DimensionMismatch {
            what: field,
            expected: n,
            found: m.ncols(),
        });
    }
    if n == 0 {
        return Err(FdiError::invalid(field, "must have at least one row"));
    }
    if !linalg::all_finite(m.as_slice()) {
        return Err(FdiError::invalid(
            field,
            "must be finite (found NaN or ±inf)",
        ));
    }
    let asym = linalg::relative_asymmetry(m.as_slice(), n);
    let tol = 16.0 * T::eps().to_f64() * n as f64;
    if asym > tol {
        return Err(FdiError::invalid(
            field,
            format!("must be symmetric; relative asymmetry {asym:e} exceeds {tol:e}"),
        ));
    }
    let mut work = m.clone();
    linalg::symmetrise_from_upper(work.as_mut_slice(), n);
    if let Err(pivot) = linalg::cholesky_in_place(work.as_mut_slice(), n) {
        return Err(FdiError::invalid(
            field,
            format!(
                "must be positive definite (Cholesky pivot {:e})",
                pivot.to_f64()
            ),
        ));
    }
    Ok(())
}
