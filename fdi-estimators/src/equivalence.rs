//! The exact delta ↔ shift equivalence of SPEC 4.2, as a configuration map.

use alloc::format;

use fdi_traits::{FdiError, ParamAlloc, Real};
use nalgebra::{DefaultAllocator, Dim};

use crate::config::RlsConfig;
use crate::modifiers::{ExpForgetting, Forgetting};

/// A shift-form configuration equivalent to a delta-form one (see [`shift_equivalent`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ShiftEquivalent<T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// The shift configuration: Γ = 1, P_shift(0) = (dt·λz/Γ_δ)·P_δ(0), everything else copied.
    pub config: RlsConfig<T, Np>,
    /// The shift forgetting, `ExpForgetting::factor(λz)`.
    pub forgetting: ExpForgetting<T>,
    /// λz = 1 − dt·λ.
    pub lambda_z: f64,
    /// The covariance scale c = dt·λz/Γ_δ: P_shift = c·P_delta at every step (in exact arithmetic).
    pub p_scale: f64,
}

/// Maps a delta-form configuration with forgetting rate λ (s⁻¹) to the shift-form configuration that
/// produces **the same θ̂ sequence** (SPEC 4.2): λz = 1 − dt·λ, Γ_shift = 1 (classical
/// `den = λz + φᵀPφ`) and P_shift(0) = (dt·λz/Γ)·P_δ(0). Both estimators then also report innovations
/// with the same ε; their `scale`s differ by the factor λz/Γ and their covariances by `p_scale`.
///
/// Proof sketch: with P_s = c·P_δ, c = dt·λz/Γ, the shift gain `P_sφ/(λz + φᵀP_sφ)` equals
/// `dt·P_δφ/(Γ + dt·φᵀP_δφ)` and the downdates scale alike, so `P_s(k) = c·P_δ(k)` for all k.
///
/// Requires α = 1 (the equivalence does not hold otherwise: [`FdiError::InvalidConfig`] on `alpha`)
/// and a valid λ for the configured dt (`lambda`).
///
/// ```
/// use fdi_estimators::{shift_equivalent, DeltaRls, ExpForgetting, RlsConfig, ShiftRls};
/// use fdi_traits::{Estimator, Regression};
/// use nalgebra::{Const, Vector2};
///
/// let delta_cfg = RlsConfig::isotropic(Const::<2>, 1e-3, 50.0);
/// let eq = shift_equivalent(&delta_cfg, 20.0).unwrap();          // λ = 20 1/s → λz = 0.98
/// assert!((eq.lambda_z - 0.98).abs() < 1e-15);
/// let mut d = DeltaRls::new(delta_cfg, ExpForgetting::rate(20.0)).unwrap();
/// let mut s = ShiftRls::new(eq.config, eq.forgetting).unwrap();
/// for k in 0..500u64 {
///     let phi = Vector2::new((0.3 * k as f64).sin(), (0.7 * k as f64).cos());
///     let reg = Regression { k, phi, y: phi.dot(&Vector2::new(1.5, -0.5)) + 1e-3 * (k as f64).sin() };
///     d.update(&reg).unwrap();
///     s.update(&reg).unwrap();
///     let rel = (d.theta() - s.theta()).norm() / d.theta().norm().max(1e-300);
///     assert!(rel < 1e-12, "k = {k}: {rel:e}");
/// }
/// ```
pub fn shift_equivalent<T: Real, Np: Dim>(
    delta: &RlsConfig<T, Np>,
    lambda: f64,
) -> Result<ShiftEquivalent<T, Np>, FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    delta.validate()?;
    check_alpha(delta)?;
    let dt = delta.dt.to_f64();
    Forgetting::Rate(lambda).validate(dt)?;
    let lambda_z = 1.0 - dt * lambda;
    let (config, p_scale) = shift_config(delta, lambda_z)?;
    Ok(ShiftEquivalent {
        config,
        forgetting: ExpForgetting::factor(lambda_z),
        lambda_z,
        p_scale,
    })
}

fn check_alpha<T: Real, Np: Dim>(delta: &RlsConfig<T, Np>) -> Result<(), FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    if delta.alpha != T::one() {
        return Err(FdiError::invalid(
            "alpha",
            format!(
                "the delta/shift equivalence (SPEC 4.2) holds only for alpha = 1, got {}",
                delta.alpha.to_f64()
            ),
        ));
    }
    Ok(())
}

/// The shift configuration for the overall forgetting factor `lambda_z` (validated by the caller):
/// Γ = 1, P_shift(0) = c·P_δ(0) with c = dt·λz/Γ_δ; returns it with c. Checks α = 1.
pub(crate) fn shift_config<T: Real, Np: Dim>(
    delta: &RlsConfig<T, Np>,
    lambda_z: f64,
) -> Result<(RlsConfig<T, Np>, f64), FdiError>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    check_alpha(delta)?;
    let dt = delta.dt.to_f64();
    let p_scale = dt * lambda_z / delta.gamma.to_f64();
    let mut config = delta.clone();
    config.gamma = T::one();
    config.p0 = delta.p0.clone() * T::lit(p_scale);
    Ok((config, p_scale))
}
