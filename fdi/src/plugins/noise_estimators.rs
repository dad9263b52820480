//! Estimators with a noise model (issue 16 item 4), in the delta or shift form like `rls`:
//!
//! * `els` — recursive extended least squares ([`fdi_estimators::Els`]): the structure's regressor
//!   extended with the last `order` a-posteriori residuals (an ARMAX-type moving-average equation
//!   error); table `[estimator.els]`.
//! * `iv` — recursive instrumental variables ([`fdi_estimators::Iv`]), table `[estimator.iv]`,
//!   with `instruments =`
//!   * `"excitation"` (default): a bank of `filters` filters of the known excitation w(k)
//!     projected on φ (two-stage IV, consistent in closed loop); needs the excitation, so it runs
//!     on simulated data or a recording with an excitation column (without one it is refused at
//!     the first sample);
//!   * `"auxiliary"`: the regressor of an auxiliary model — the structure's model with a lagged θ̂
//!     simulated from the input — as instruments (IVSVF; consistent in open loop only); needs no
//!     excitation.
//!
//! Both start from the structure's delta-form P(0) (SPEC 3.5) and map it to the shift form as the
//! RLS does (SPEC 4.2), and report the same covariance scale as the RLS.

use serde::{Deserialize, Serialize};

use nalgebra::{DefaultAllocator, Dim};

use fdi_estimators::{
    Els, ElsConfig, InstrumentBank, InstrumentSource, Iv, IvConfig, MAX_FILTERS, MAX_NOISE_ORDER,
};
use fdi_traits::{OperatorForm, PMat, PVec, ParamAlloc, Real};

use super::estimators::{check_common, check_lambda, covariance_scale_of};
use crate::error::AppError;
use crate::registry::{
    ConfigIssue, EstimatorContext, EstimatorForm, EstimatorPlugin, EstimatorVisitor,
};

/// The structure's P(0) as f64, column-major.
fn p0_of<T: Real, Np: Dim>(ctx: &EstimatorContext<T, Np>) -> Vec<f64>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    ctx.p0.iter().map(|x| x.to_f64()).collect()
}

/// `[estimator.els]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ElsTable {
    /// Normalisation Γ > 0 (delta form).
    pub gamma: f64,
    /// Forgetting rate λ, 1/s (0: none).
    pub lambda: f64,
    /// Noise-model order nc: past residuals in the regressor.
    pub order: usize,
    /// Typical residual magnitude (output units): the noise coefficients' P(0) is 1e6/noise_scale²
    /// (SPEC 3.5's scaling).
    pub noise_scale: f64,
}

impl Default for ElsTable {
    fn default() -> Self {
        ElsTable {
            gamma: 1.0,
            lambda: 5.0,
            order: 2,
            noise_scale: 1e-5,
        }
    }
}

/// Recursive extended least squares (`kind = "els"`).
pub struct ElsEstimator;

impl EstimatorPlugin for ElsEstimator {
    const NAME: &'static str = "els";
    const ABOUT: &'static str = "recursive extended least squares: regressor extended with past residuals (ARMAX-type MA noise model), delta / shift";
    type Config = ElsTable;

    fn validate(c: &ElsTable, dt: f64, form: OperatorForm) -> Result<(), ConfigIssue> {
        check_common(c.gamma, 1.0, form)?;
        check_lambda("lambda", c.lambda, dt)?;
        if !(1..=MAX_NOISE_ORDER).contains(&c.order) {
            return Err(ConfigIssue::new(
                "order",
                format!("must be 1 … {MAX_NOISE_ORDER}, got {}", c.order),
            ));
        }
        ConfigIssue::positive("noise_scale", c.noise_scale)
    }

    fn covariance_scale(c: &ElsTable, form: OperatorForm, dt: f64) -> f64 {
        covariance_scale_of(c.lambda, c.gamma, form, dt)
    }

    fn build<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        c: &ElsTable,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Result<V::Output, AppError>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send,
    {
        let cfg = ElsConfig {
            dt: ctx.dt,
            gamma: c.gamma,
            lambda: c.lambda,
            p0: p0_of(ctx),
            order: c.order,
            pc0: 1e6 / (c.noise_scale * c.noise_scale),
        };
        let np = ctx.p0.shape_generic().0;
        v.visit(Els::<T, Np, F::Kernel>::new(&cfg, np)?)
    }
}

/// `[estimator.iv] bank`: the excitation filter bank (fdi-estimators' `instruments` module).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BankKind {
    /// Cascaded equal-rate first-order low-passes (nearly collinear).
    LowPass,
    /// Orthonormal Laguerre functions with pole `filter_rate` (δ realisation).
    #[default]
    Laguerre,
}

impl From<BankKind> for InstrumentBank {
    fn from(b: BankKind) -> Self {
        match b {
            BankKind::LowPass => InstrumentBank::LowPass,
            BankKind::Laguerre => InstrumentBank::Laguerre,
        }
    }
}

/// `[estimator.iv] instruments`: where the instruments come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstrumentsKind {
    /// Filters of the known excitation w(k), projected on φ (two-stage IV; closed loop).
    #[default]
    Excitation,
    /// The regressor of an auxiliary model simulated from the input (IVSVF; open loop only; no
    /// excitation needed).
    Auxiliary,
}

impl From<InstrumentsKind> for InstrumentSource {
    fn from(i: InstrumentsKind) -> Self {
        match i {
            InstrumentsKind::Excitation => InstrumentSource::Excitation,
            InstrumentsKind::Auxiliary => InstrumentSource::Auxiliary,
        }
    }
}

/// `[estimator.iv]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IvTable {
    /// Normalisation Γ > 0 (delta form).
    pub gamma: f64,
    /// Forgetting rate λ, 1/s (0: none), also of the instruments' projection.
    pub lambda: f64,
    /// The excitation filter bank: `"laguerre"` (default) or `"low_pass"` (the first bank).
    pub bank: BankKind,
    /// Number of excitation filters (≥ the parameter count). The low-passes share one rate, so many
    /// of them are nearly collinear: 10 of them leave the projection unconverged on the MLV study
    /// (1 425 skipped updates in 100 runs); the orthonormal Laguerre bank takes 12–24.
    pub filters: usize,
    /// Their rate p, 1/s (0 < p·dt < 1): the low-passes' rate or the Laguerre pole (about the
    /// closed loop's bandwidth; the MLV study: 150).
    pub filter_rate: f64,
    /// Prior P_z(0) = pz0·I of the projection (excitation units⁻²).
    pub pz0: f64,
    /// Samples of plain RLS before the instruments are used, s.
    pub warmup: f64,
    /// Instrument lag, s (0: none): the instruments use a snapshot of the projection (or, with
    /// auxiliary instruments, of the θ̂ the auxiliary model simulates with) at least this old,
    /// refreshed this often (≤ warmup/2).
    pub instrument_lag: f64,
    /// `"excitation"` (default: filters of the known excitation; consistent in closed loop) or
    /// `"auxiliary"` (an auxiliary model simulated from the input; needs no excitation; consistent
    /// in open loop only). `bank`, `filters`, `filter_rate` and `pz0` apply to `"excitation"`.
    pub instruments: InstrumentsKind,
}

impl Default for IvTable {
    fn default() -> Self {
        IvTable {
            gamma: 1.0,
            lambda: 5.0,
            bank: BankKind::Laguerre,
            filters: 12,
            filter_rate: 150.0,
            pz0: 1e6,
            warmup: 0.3,
            instrument_lag: 0.02,
            instruments: InstrumentsKind::Excitation,
        }
    }
}

/// Recursive instrumental variables from the excitation (`kind = "iv"`).
pub struct IvEstimator;

impl EstimatorPlugin for IvEstimator {
    const NAME: &'static str = "iv";
    const ABOUT: &'static str = "recursive instrumental variables, instruments from the known excitation w (two-stage, closed-loop IV) or from an auxiliary model (open loop), delta / shift";
    type Config = IvTable;

    fn validate(c: &IvTable, dt: f64, form: OperatorForm) -> Result<(), ConfigIssue> {
        check_common(c.gamma, 1.0, form)?;
        check_lambda("lambda", c.lambda, dt)?;
        if !(1..=MAX_FILTERS).contains(&c.filters) {
            return Err(ConfigIssue::new(
                "filters",
                format!(
                    "must be 1 … {MAX_FILTERS} (and at least the parameter count), got {}",
                    c.filters
                ),
            ));
        }
        let pt = c.filter_rate * dt;
        if !(pt.is_finite() && pt > 0.0 && pt < 1.0) {
            return Err(ConfigIssue::new(
                "filter_rate",
                format!(
                    "must satisfy 0 < filter_rate·dt < 1, got {} at dt = {dt}",
                    c.filter_rate
                ),
            ));
        }
        ConfigIssue::positive("pz0", c.pz0)?;
        ConfigIssue::non_negative("warmup", c.warmup)?;
        ConfigIssue::non_negative("instrument_lag", c.instrument_lag)?;
        if c.instruments == InstrumentsKind::Auxiliary && (c.warmup / dt).round() < 1.0 {
            return Err(ConfigIssue::new(
                "warmup",
                format!(
                    "with instruments = \"auxiliary\" the auxiliary model starts from the warm-up's least-squares estimate: needs warmup ≥ dt = {dt} s, got {} s",
                    c.warmup
                ),
            ));
        }
        if (c.instrument_lag / dt).round() > (c.warmup / dt).round() / 2.0 {
            return Err(ConfigIssue::new(
                "instrument_lag",
                format!(
                    "must be at most warmup/2 (the first snapshot of the projection is ready after two lags), got {} s with warmup = {} s",
                    c.instrument_lag, c.warmup
                ),
            ));
        }
        Ok(())
    }

    fn covariance_scale(c: &IvTable, form: OperatorForm, dt: f64) -> f64 {
        covariance_scale_of(c.lambda, c.gamma, form, dt)
    }

    fn build<T: Real, F: EstimatorForm, Np: Dim, V: EstimatorVisitor<T, Np>>(
        c: &IvTable,
        ctx: &EstimatorContext<T, Np>,
        v: V,
    ) -> Result<V::Output, AppError>
    where
        DefaultAllocator: ParamAlloc<Np>,
        PMat<T, Np>: Send,
        PVec<T, Np>: Send,
    {
        let cfg = IvConfig {
            dt: ctx.dt,
            gamma: c.gamma,
            lambda: c.lambda,
            p0: p0_of(ctx),
            bank: c.bank.into(),
            filters: c.filters,
            filter_rate: c.filter_rate,
            pz0: c.pz0,
            warmup: (c.warmup / ctx.dt).round() as u64,
            instrument_lag: (c.instrument_lag / ctx.dt).round() as u64,
            instruments: c.instruments.into(),
        };
        let np = ctx.p0.shape_generic().0;
        v.visit(Iv::<T, Np, F::Kernel>::new(&cfg, np)?)
    }
}
