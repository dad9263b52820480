//! # fdi-delta — the delta-operator toolbox
//!
//! Everything of fdi that knows about the δ operator δ = (z − 1)/dt (SPEC 1, 3):
//!
//! | module | what |
//! |---|---|
//! | [`poly`] | polynomials in descending powers, Taylor shift, argument scaling, roots |
//! | [`tf`] | SISO transfer functions in s, z, δ ([`tf::Domain`]), exact z ↔ δ conversion, responses |
//! | [`ss`] | SISO state space ↔ transfer function, ZOH to z and δ form |
//! | [`zoh`] | ZOH via Ω computed directly (never (Φ − I)/dt) |
//! | [`discretize`] | [`discretize_zoh`]: continuous TF → z and δ TFs (the `fdi discretize` command) |
//! | [`svf`] | state-variable filters (δ + η)ⁿ in delta, shift and direct-form realisations |
//! | [`structure`] | plant-agnostic model structures `SecondOrder` (with prefilter: `paper2`), `Full3` (+ offset), the combinator `Mapped` (structure + a plant's physical map), P(0) scaling |
//! | [`sensitivity`] | continuous poles of discrete denominators, coefficient-rounding pole errors |
//! | [`validate`] | model validation on held-out data: one-step prediction and simulation through any structure's regression, MATLAB `compare`'s NRMSE fit |
//!
//! End to end: noise-free data from the δ-domain model (δ² + a1δ + a0)·y = b0·v1,
//! v1 = u/(δ + 1/Tm), satisfies the `paper2` regression y(k) = φ(k)ᵀθ exactly (SPEC 3.2; `paper2`
//! is [`SecondOrder`] with the known prefilter 1/(δ + 1/Tm)), and θ gives back the model
//! parameters; a plant's [`PhysicalMap`](fdi_traits::PhysicalMap) attached with
//! [`Mapped`] gives the physical ones:
//!
//! ```
//! use fdi_delta::structure::{Mapped, SecondOrder, SecondOrderConfig};
//! use fdi_traits::{Delta, FdiError, ModelStructure, PhysicalMap};
//! use nalgebra::Vector3;
//!
//! let tm = 0.033 / 7.0;                              // the known prefilter time constant Tm = L0/R
//! let cfg = SecondOrderConfig { tm: Some(tm), ..Default::default() }; // η = 300, dt = 0.1 ms
//! let p2 = SecondOrder::<f64, Delta>::new(cfg).unwrap();
//! // A stable "plant" in δ form (a0 > 0 keeps it open-loop stable).
//! let (a1, a0, b0) = (92.19, 6666.7, -444.4);
//! let theta = Vector3::new(600.0 - a1, 90_000.0 - a0, b0);   // [e1 − a1, e0 − a0, b0]
//!
//! let dt = cfg.dt;
//! let (mut dy, mut y, mut v1) = (0.0_f64, 0.0_f64, 0.0_f64);
//! let mut st = p2.init_state();
//! for k in 0..20_000u64 {
//!     let u = if (k / 500).is_multiple_of(2) { 1.0 } else { -1.0 };      // a square wave
//!     let reg = p2.regress(&mut st, k, u, y);
//!     let pred = reg.phi.dot(&theta);
//!     assert!((reg.y - pred).abs() <= 1e-9 * y.abs().max(1e-6), "k = {k}: {} vs {pred}", reg.y);
//!     // advance the δ-model: δ(δy) = −a1 δy − a0 y + b0 v1, δy = dy, δv1 = u − v1/Tm
//!     let ddy = -a1 * dy - a0 * y + b0 * v1;
//!     y += dt * dy;
//!     dy += dt * ddy;
//!     v1 += dt * (u - v1 / tm);
//! }
//! let m = p2.model_named(&theta);
//! assert!((m.get("a1").unwrap() - a1).abs() < 1e-12 && m.get("b0") == Some(b0));
//!
//! // The plant's map (here a toy one: the static gain b0/a0) makes it a structure with physics.
//! struct Gain;
//! impl PhysicalMap for Gain {
//!     fn physical_names(&self) -> &'static [&'static str] { &["gain"] }
//!     fn model_names(&self) -> &'static [&'static str] { &["a0", "a1", "b0"] }
//!     fn physical(&self, m: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
//!         out[0] = m[2] / m[0];
//!         Ok(())
//!     }
//! }
//! let model = Mapped::named(p2, Gain, "paper2")?;
//! let phys = model.physical_named(&theta)?;
//! assert!((phys.get("gain").unwrap() - b0 / a0).abs() < 1e-15);
//! # Ok::<(), FdiError>(())
//! ```
//!
//! The same structure runs in the shift or direct form by changing the marker
//! (`SecondOrder::<f32, Shift>`), and with the offset regressor as
//! `SecondOrder::<f64, Delta, WithOffset>` ([`structure`] docs). The MLV's and the DC motor's
//! physical maps live with the plants in fdi-plants. How to add a structure:
//! `docs/adding-a-model-structure.md`.
//!
//! ## no_std
//! With `default-features = false` the crate is `no_std` + `alloc` (nalgebra with `libm`);
//! only [`zoh::naive_delta_from_phi`] (nalgebra's matrix `exp`) needs `std`.
//! The per-sample paths ([`svf::Svf::step`], `regress` for `Const` sizes) never allocate.
//!
//! ## Features
//! `std` (default), `serde` (derives on the configuration structs, `deny_unknown_fields`).
#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

mod dd;
pub mod discretize;
#[cfg(feature = "fixed")]
pub mod fixed_point;
pub mod poly;
pub mod sensitivity;
pub mod ss;
pub mod structure;
pub mod svf;
pub mod tf;
pub mod validate;
pub mod zoh;

pub use discretize::{Discretized, discretize_zoh};
pub use structure::{
    Full3, Full3Config, Mapped, NoOffset, Offset, P0Scaling, SecondOrder, SecondOrderConfig,
    WithOffset,
};
pub use svf::{Svf, SvfState};
pub use tf::{Domain, Tf};
