//! Identification model structures built on the state-variable filters (SPEC 3).
//!
//! | type | model | θ | Np |
//! |---|---|---|---|
//! | [`SecondOrder`] | (δ² + a1δ + a0) y = b0·u_p, u_p = u or u/(δ + 1/tm) | [e1 − a1, e0 − a0, b0] | 3 |
//! | [`Full3`] | (δ³ + c2δ² + c1δ + c0) y = d0·u (SPEC 3.3) | [e2 − c2, e1 − c1, e0 − c0, d0] | 4 |
//! | [`Mapped`] | any structure + a plant's [`PhysicalMap`](fdi_traits::PhysicalMap) (SPEC 6) | the inner's | the inner's |
//!
//! Each is generic over the scalar `T`, the form `F` ([`Delta`](fdi_traits::Delta),
//! [`Shift`](fdi_traits::Shift), [`DirectForm`](fdi_traits::DirectForm)) of all its filters, and the
//! offset mode `O` ([`NoOffset`], the default, or [`WithOffset`]).
//!
//! # Structures are plant-agnostic
//! A structure knows its regression and its model parameters (`a0, a1, b0` or `c0, c1, c2, d0`),
//! not the plant behind them: its `physical_names` are empty and its `physical()` is unsupported.
//! The map from model to physical parameters belongs to the plant (fdi-plants: the MLV's
//! `MlvPaper2Map` and `MlvFull3Map`, the DC motor's `DcMotorMap`) and is attached with
//! [`Mapped`], which delegates the per-sample path unchanged.
//!
//! # `paper2`
//! The paper's structure `paper2` (SPEC 3.2, paper eqs. 32–37) is [`SecondOrder`] with the known
//! first-order prefilter 1/(δ + 1/Tm), i.e. `tm: Some(Tm)`, Tm = L0/R nominal and known:
//! A(δ)Δz = b0·v1, A = δ² + a1δ + a0, v1 = Δv/(δ + 1/Tm), E = (δ + 300)²,
//! φ(k) = [δz_f(k), z_f(k), v1_f(k)], θ = [e1 − a1, e0 − a0, b0]. With the MLV's map (paper
//! eq. 38: R̂ = k_i²/(m·â1), L̂0 = −k_i/(m·b̂0), k̂z = −m·â0) it is fdi-plants' `MlvPaper2Model`;
//! it is valid only while Tm = L0/R is unchanged (the paper's combined fault).
//!
//! # The offset regressor
//! [`WithOffset`] appends one regressor: the constant 1 passed through the same filter chain as the
//! input (prefilter, if any, then the SVF), i.e. a constant input disturbance d enters as
//! θ_offset = b0·d (or d0·d). It absorbs operating-point offsets such as the −(R′ − R)·i0 voltage step
//! of a physical R fault (SPEC 3.3). The parameter is named `"offset"` in θ and model names, last,
//! so a physical map (which reads a prefix of the model names) ignores it. It is a type parameter
//! rather than a run-time flag so that the parameter count stays a compile-time `Const` (3 → 4,
//! 4 → 5) and no branch enters the hot path: `SecondOrder<f64, Delta, WithOffset>` has
//! `Np = Const<4>`.
//!
//! # Per-sample order (SPEC 3.4)
//! `regress(k, u, y)` (1) reads φ(k) from filter states that hold data up to k − 1, (2) pairs it with
//! y(k), then (3) advances the y filter with y(k), the input SVF with the prefilter's output at k
//! (u_p(k), computed from u up to k − 1) or u(k) itself without prefilter, and finally the prefilter
//! with u(k).
//!
//! # P(0)
//! Each structure's `p0_diagonal` implements SPEC 3.5 for the **delta** form:
//! P(0) = p0·diag(1/sᵢ²) with typical regressor magnitudes sᵢ (see [`P0Scaling`]). The shift-form
//! estimator needs P_shift(0) = (dt·λz/Γ)·P_delta(0) (SPEC 4.2) for the two to agree: multiply by
//! [`shift_p0_factor`].

//! # Scaled coordinates (fixed point)
//! In physical units the MLV's regressors span y_s/η … y_s/η³ (1e-10…1e-13 m) and P(0) reaches
//! 1e25: no fixed binary point holds both. [`SecondOrder::scaled`] and [`Full3::scaled`] move the
//! same structure into coordinates where every quantity is O(1) (the [`Scaled`] option): the samples
//! are divided by their typical magnitudes (ũ = u/u_s, ỹ = y/y_s, at the ADC boundary through
//! [`sample_scale`](fdi_traits::ModelStructure::sample_scale)), the filters run in ρ = δ/σ
//! ([`Svf::with_time_scale`](crate::svf::Svf::with_time_scale), σ = η or a power of two; the
//! prefilter with σ_p = 1/tm or a power of two), and φ̃ is the scaled filter state itself. Then
//! θ̃_i = θ_i/m_i with m = [σ, σ², σ²σ_p·y_s/u_s] (second order, + σ²σ_p·y_s for the offset) or
//! [σ, σ², σ³, σ³·y_s/u_s] (+ σ³·y_s) for `full3`, and P(0) = diag(y_s²·P_ii/m_i²) — p0·I for
//! σ = η — with the estimator's Γ unchanged: the RLS recursion is equivariant under this change of
//! coordinates, so θ̂ = m ⊙ θ̃̂ (reported through `model_parameters`, in f64) and the innovation
//! scale are those of the physical coordinates up to rounding, and the residual is ε/y_s (the window
//! tests standardise by their reference window, so they are unaffected). Estimated θ̃ and its
//! covariance are in the scaled coordinates; covariance modifiers with absolute bounds (trace or
//! eigenvalue limits, random-walk Q) then act on P̃.

mod full3;
mod mapped;
mod second_order;

pub use full3::{Full3, Full3Config, Full3State};
pub use mapped::Mapped;
pub use second_order::{SecondOrder, SecondOrderConfig, SecondOrderState};

use alloc::format;
use core::fmt::Debug;

use fdi_traits::FdiError;
use nalgebra::{DimName, U3, U4, U5};

/// Default SVF rate η = 300 s⁻¹ (SPEC 3.2, 7).
pub const DEFAULT_ETA: f64 = 300.0;
/// Default sampling period dt = 0.1 ms (SPEC 7).
pub const DEFAULT_DT: f64 = 1e-4;

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::NoOffset {}
    impl Sealed for super::WithOffset {}
}

/// Whether a structure carries the offset regressor (module docs). Sealed.
pub trait Offset: sealed::Sealed + Copy + Default + Debug + Send + Sync + 'static {
    /// True for [`WithOffset`].
    const ON: bool;
    /// Parameter count of the three-parameter structure ([`SecondOrder`]): 3 or 4.
    type Np3: DimName;
    /// Parameter count of the four-parameter structure ([`Full3`]): 4 or 5.
    type Np4: DimName;
}

/// No offset regressor (the default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NoOffset;
/// With the offset regressor (the constant 1 through the input's filter chain).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WithOffset;

impl Offset for NoOffset {
    const ON: bool = false;
    type Np3 = U3;
    type Np4 = U4;
}
impl Offset for WithOffset {
    const ON: bool = true;
    type Np3 = U4;
    type Np4 = U5;
}

/// The time scale σ of ρ = δ/σ in [`Scaled`] coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum TimeScale {
    /// σ = the filter's own rate (η for the SVF, 1/tm for the prefilter): ẽ are binomials.
    Rate,
    /// σ = the power of two nearest to the rate in log (2⁸ = 256 for η = 300): the ρ = δ/2^k of
    /// the word-length study, whose scaling by σ is a shift in hardware.
    Pow2,
}

impl TimeScale {
    /// σ for a filter of rate `rate` (1/s).
    pub fn sigma(self, rate: f64) -> f64 {
        match self {
            TimeScale::Rate => rate,
            TimeScale::Pow2 => libm::exp2(libm::round(libm::log2(rate))),
        }
    }
}

/// Scaled coordinates for fixed-point detectors (module docs): the time scale of the filters and
/// the typical magnitudes of the samples (those of the P(0) scaling).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scaled {
    /// σ of ρ = δ/σ.
    pub time: TimeScale,
    /// Typical output magnitude y_s (the ADC divides y by it).
    pub y_s: f64,
    /// Typical input magnitude u_s (the ADC divides u by it).
    pub u_s: f64,
}

impl Scaled {
    pub(crate) fn validate(&self) -> Result<(), FdiError> {
        for (field, v) in [("y_s", self.y_s), ("u_s", self.u_s)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FdiError::invalid(
                    field,
                    format!("a sample scale must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// What a structure in scaled coordinates keeps: θ_i = m_i·θ̃_i and the sample scales.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ScaleInfo<const N: usize> {
    pub(crate) m: [f64; N],
    pub(crate) sample: [f64; 2],
}

impl<const N: usize> ScaleInfo<N> {
    /// θ (physical coordinates) of θ̃, in place.
    pub(crate) fn unscale(this: &Option<Self>, th: &mut [f64]) {
        if let Some(s) = this {
            for (t, m) in th.iter_mut().zip(s.m.iter()) {
                *t *= m;
            }
        }
    }
    /// P(0) of θ̃ from the physical one: y_s²·P_ii/m_i².
    pub(crate) fn p0(this: &Option<Self>, p: &mut [f64]) {
        if let Some(s) = this {
            let ys = s.sample[1];
            for (x, m) in p.iter_mut().zip(s.m.iter()) {
                *x *= ys * ys / (m * m);
            }
        }
    }
}

/// Typical magnitudes for the P(0) scaling of SPEC 3.5.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct P0Scaling {
    /// Overall scale p0 (default 1e6).
    pub p0: f64,
    /// Typical output magnitude y_s (default 1e-5 m).
    pub y_s: f64,
    /// Typical input magnitude v_s (default 1 V).
    pub v_s: f64,
}

impl Default for P0Scaling {
    fn default() -> Self {
        P0Scaling {
            p0: 1e6,
            y_s: 1e-5,
            v_s: 1.0,
        }
    }
}

impl P0Scaling {
    pub(crate) fn validate(&self) -> Result<(), FdiError> {
        for (field, v) in [("p0", self.p0), ("y_s", self.y_s), ("v_s", self.v_s)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FdiError::invalid(
                    field,
                    format!("P(0) scaling must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// The factor dt·λz/Γ that turns a delta-form P(0) into the shift-form one with the same θ̂ sequence
/// (SPEC 4.2): P_shift = (dt·λz/Γ)·P_delta, λz = 1 − dt·λ.
///
/// ```
/// // dt = 0.1 ms, λ = 5 s⁻¹ → λz = 0.9995; Γ = 1.
/// let f = fdi_delta::structure::shift_p0_factor(1e-4, 0.9995, 1.0).unwrap();
/// assert!((f - 0.9995e-4).abs() < 1e-18);
/// ```
pub fn shift_p0_factor(dt: f64, lambda_z: f64, gamma: f64) -> Result<f64, FdiError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(FdiError::invalid(
            "dt",
            format!("must be finite and > 0, got {dt}"),
        ));
    }
    if !(lambda_z.is_finite() && lambda_z > 0.0 && lambda_z <= 1.0) {
        return Err(FdiError::invalid(
            "lambda_z",
            format!("must lie in (0, 1], got {lambda_z}"),
        ));
    }
    if !(gamma.is_finite() && gamma > 0.0) {
        return Err(FdiError::invalid(
            "gamma",
            format!("must be finite and > 0, got {gamma}"),
        ));
    }
    Ok(dt * lambda_z / gamma)
}
