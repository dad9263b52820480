//! # fdi-estimators — the RLS family of fdi
//!
//! Recursive estimators of θ in y = φᵀθ + e (SPEC section 4), all implementing
//! [`fdi_traits::Estimator`]:
//!
//! | type | what |
//! |---|---|
//! | [`Rls<T, Np, F, C>`](Rls) | one kernel: form `F` = [`Delta`](fdi_traits::Delta) (hybrid delta RLS, paper eq. 12, SPEC 4.1) or [`Shift`](fdi_traits::Shift) (SPEC 4.2); covariance modification `C` |
//! | [`DeltaRls`], [`ShiftRls`] | aliases with [`ExpForgetting`] as the default `C` |
//! | [`UdRls<T, Np, F>`](UdRls) | Bierman U-D factorised update with exponential forgetting |
//! | [`Els<T, Np, F>`](Els) | recursive extended least squares: φ extended with past residuals (ARMAX-type noise model) |
//! | [`Iv<T, Np, F>`](Iv) | recursive instrumental variables, instruments from the known excitation (two-stage) |
//! | [`AnyRls<T, Np, F>`](AnyRls) | either of the two, chosen at run time; the kernel's modifier is an [`AnyModifier`] (every built-in modification, and chains of them, behind one enum; bit-identical to the static types) |
//! | [`batch`] (feature `std`) | faer QR batch least squares, the reference for the tests |
//!
//! Update forms: [`UpdateForm::Symmetric`] (default; one triangle computed, then mirrored, so P is
//! exactly symmetric), [`UpdateForm::Naive`] (the textbook update as usually coded, which loses
//! symmetry and then positive definiteness with forgetting) and [`UpdateForm::NaiveRow`] (the literal
//! textbook formula), both for the numerical studies.
//! Covariance modifications ([`CovarianceModifier`], statically dispatched, composable with
//! [`Chain`]): [`ExpForgetting`] (corrected eq. 13), [`PaperEq13Typo`] (the printed eq. 13, for
//! comparison only), [`RandomWalk`] (Kalman, Ω = Q), [`Normalised`] (Γ = γ + μφᵀφ),
//! [`ConstantTrace`], [`Resetting`], [`TraceBounds`], [`EigenvalueBounds`], [`Directional`]
//! (directional forgetting), [`NoModification`]. See [`modifiers`] for sources and valid ranges.
//!
//! [`shift_equivalent`] (and, for any built-in modifier, [`AnyModifier::shift_equivalent`]) maps a delta configuration to the shift configuration with the same θ̂
//! sequence (λz = 1 − dt·λ, P_shift = (dt·λz/Γ)·P_delta, SPEC 4.2), so an application can offer
//! `form = delta | shift` from the same scenario numbers.
//!
//! Everything is generic over the scalar `T` ([`Real`](fdi_traits::Real): f32, f64) and the parameter
//! dimension `Np` (`Const<N>`: stack storage, no allocation, loops unrolled by the compiler; `Dyn`:
//! buffers allocated once in `new`), through one code path.
//!
//! ## End to end
//! A two-parameter model whose gain jumps at k = 3000, tracked by the hybrid delta RLS with
//! forgetting rate λ = 20 s⁻¹ at dt = 1 ms, next to its exactly equivalent shift form and the U-D form:
//! ```
//! use fdi_estimators::{shift_equivalent, DeltaRls, DeltaUdRls, ExpForgetting, RlsConfig, ShiftRls};
//! use fdi_traits::{Estimator, Regression};
//! use nalgebra::{Const, Vector2};
//!
//! let (dt, lambda) = (1e-3, 20.0);
//! let cfg = RlsConfig::isotropic(Const::<2>, dt, 1e3);
//! let mut delta = DeltaRls::new(cfg.clone(), ExpForgetting::rate(lambda))?;
//! let eq = shift_equivalent(&cfg, lambda)?;                 // λz = 0.98, P_s(0) = dt·λz·P_δ(0)
//! let mut shift = ShiftRls::new(eq.config, eq.forgetting)?;
//! let mut ud = DeltaUdRls::new(cfg, ExpForgetting::rate(lambda))?;
//!
//! let mut worst_gap = 0.0f64;
//! for k in 0..6000u64 {
//!     let theta = if k < 3000 { Vector2::new(2.0, -1.0) } else { Vector2::new(3.0, -1.0) };
//!     let phi = Vector2::new((0.05 * k as f64).sin(), 1.0 + 0.5 * (0.013 * k as f64).cos());
//!     let reg = Regression { k, phi, y: phi.dot(&theta) };
//!     let innov = delta.update(&reg)?;
//!     shift.update(&reg)?;
//!     ud.update(&reg)?;
//!     if k == 3000 {
//!         assert!(innov.error.abs() > 0.1);                   // the jump shows in the residual
//!     }
//!     worst_gap = worst_gap.max((delta.theta() - shift.theta()).norm());
//! }
//! assert!((delta.theta()[0] - 3.0).abs() < 1e-8);            // tracked the new gain
//! assert!(worst_gap < 1e-10);                                // delta ≡ shift (SPEC 4.2)
//! assert!((delta.theta() - ud.theta()).norm() < 1e-10);      // U-D computes the same estimator
//! assert_eq!(delta.counters().updates, 6000);
//! # Ok::<(), fdi_traits::FdiError>(())
//! ```
//!
//! ## Design notes (where this departs from the first sketch, and why)
//! * **λ lives in the modifier, not in [`RlsConfig`].** Forgetting is one covariance modification
//!   among several ([`RandomWalk`] has Q instead, [`Directional`] its own μ); a λ field in the config
//!   would mean nothing for most of them. [`ExpForgetting`] takes a rate λ (s⁻¹) or a factor λz,
//!   valid in either form (λz = 1 − dt·λ). [`shift_equivalent`] produces the shift configuration and
//!   forgetting from the delta numbers.
//! * **One kernel, two forms.** `den = w + c·φᵀPφ` with `c = dt` (delta) or `1` (shift); the shift
//!   form's `w = Γ·shift_weight()` makes Γ = 1 the classical `λz + φᵀPφ` and lets the Kalman
//!   modification use Γ = measurement variance. The form is a type parameter ([`RlsForm`], sealed to
//!   `Delta`/`Shift`), so the branch is folded at compile time.
//! * **Exact symmetry without a mirror pass.** The symmetric update writes
//!   `x_ij = a(p_ij) − a(κ)·(g_i·g_j)` for every element; since `g_i·g_j = g_j·g_i` and `p_ij = p_ji`
//!   bit for bit, `x_ji` is bitwise `x_ij`. For 5 ≤ n ≤ 16 the kernel computes the upper triangle and
//!   mirrors it instead (cheaper there, bit-identical). Exponential forgetting is fused into the same
//!   pass (hook [`CovarianceModifier::scaling`]), so one update is one pass over P.
//! * **Refused updates leave no trace.** The candidate P goes into the second buffer of a double
//!   buffer and θ̂ into scratch; both are committed only after every guard passed (φᵀPφ ≥ 0, finite
//!   P with positive diagonal, optional Cholesky every `pd_check_interval` updates, finite θ̂).
//! * **Two textbook forms.** [`UpdateForm::Naive`] is `P − K·gᵀ`, `g = Pφ` — what most code writes
//!   (φᵀP replaced by (Pφ)ᵀ): its skew rounding error is multiplied by exactly 1/λz per update and P
//!   loses positive definiteness after ≈ ln(1/eps)/ln(1/λz) updates (measured 661–686 in f64 and
//!   298–345 in f32 at λz = 0.95, against 703 and 311 predicted). [`UpdateForm::NaiveRow`] is the
//!   literal `P − K·(φᵀP)`; its skew error propagates by a contracting congruence and it does *not*
//!   lose definiteness on well-excited data (tests/numerics.rs). SPEC 4.3's sentence about "the
//!   textbook update" describes the first.
//!
//! ## Adding an estimator or a covariance modification
//! See `docs/adding-an-estimator.md` (its code is compiled as doctests of the `fdi` crate); the minimal
//! modifier is in the docs of [`CovarianceModifier`]. Every estimator's tests call
//! `fdi_traits::testing::estimator::check_all`.
//!
//! ## no_std
//! With `default-features = false` the crate is `no_std` + `alloc` (nalgebra with `libm`); the
//! [`batch`] reference (faer) needs `std`.
//!
//! ## serde
//! The feature `serde` (no_std-compatible) derives `Serialize`/`Deserialize` in snake_case on the
//! plain configuration enums [`UpdateForm`] (`"symmetric"`, `"naive"`, `"naive_row"`), [`PdPolicy`]
//! (`"error"`, `"repair"`) and [`Forgetting`] (`"none"`, `{ rate = 20.0 }`, `{ factor = 0.98 }`).
//! The generic matrix-carrying types (configurations, modifiers) have no serde form.
#![cfg_attr(not(feature = "std"), no_std)]
#![allow(non_snake_case)]
// Validation is written as `!(x > lo)` on purpose: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

extern crate alloc;

mod any;
#[cfg(feature = "std")]
pub mod batch;
mod config;
mod els;
mod equivalence;
#[cfg(feature = "fixed")]
pub mod fixed_point;
mod form;
mod guard;
mod instruments;
mod iv;
mod lanes;
mod linalg;
pub mod modifier;
pub mod modifiers;
mod rls;
mod ud;

pub use any::{AnyModifier, AnyRls, AnyShiftEquivalent, DeltaAnyRls, ShiftAnyRls};
pub use config::{PdPolicy, RlsConfig, UpdateForm, scaled_p0};
pub use els::{Els, ElsConfig, MAX_NOISE_ORDER};
pub use equivalence::{ShiftEquivalent, shift_equivalent};
pub use form::{RlsForm, form_name};
pub use iv::{AUX_BOUND, AUX_MEMORY, InstrumentBank, InstrumentSource, Iv, IvConfig, MAX_FILTERS};
pub use lanes::{LaneFallback, RlsLanes};
pub use modifier::{
    Activity, Chain, CovarianceModifier, Gain, LaneModifier, ModifyCtx, NoModification, Scaling,
    Setup,
};
pub use modifiers::{
    ConstantTrace, Directional, EigenvalueBounds, ExpForgetting, Forgetting, Normalised,
    PaperEq13Typo, RandomWalk, Resetting, TraceBounds,
};
pub use rls::{DeltaRls, Rls, ShiftRls};
pub use ud::{DeltaUdRls, ShiftUdRls, UdRls};
