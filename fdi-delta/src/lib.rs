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
//! | [`structure`] | model structures `SecondOrder`, `Paper2`, `Full3` (+ offset), P(0) scaling |
//! | [`sensitivity`] | continuous poles of discrete denominators, coefficient-rounding pole errors |
//!
//! End to end: noise-free data from the δ-domain model (δ² + a1δ + a0)·y = b0·v1,
//! v1 = u/(δ + 1/Tm), satisfies the `paper2` regression y(k) = φ(k)ᵀθ exactly (SPEC 3.2), and the
//! physical map returns the parameters behind θ:
//!
//! ```
//! use fdi_delta::structure::{Paper2, Paper2Config};
//! use fdi_traits::{Delta, ModelStructure};
//! use nalgebra::Vector3;
//!
//! let cfg = Paper2Config::default();                 // η = 300, dt = 0.1 ms, Tm = L0/R, k_i = 44, m = 3
//! let p2 = Paper2::<f64, Delta>::new(cfg).unwrap();
//! // A stable "plant" in δ form: R = 7, L0 = 0.033, kz = −20000 (a0 > 0 keeps it open-loop stable).
//! let (r, l0, kz) = (7.0, 0.033, -20000.0);
//! let (a1, a0, b0) = (cfg.ki * cfg.ki / (cfg.m * r), -kz / cfg.m, -cfg.ki / (cfg.m * l0));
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
//!     v1 += dt * (u - v1 / cfg.tm);
//! }
//! let phys = p2.physical_named(&theta).unwrap();
//! assert!((phys.get("R").unwrap() - r).abs() < 1e-12);
//! assert!((phys.get("kz").unwrap() - kz).abs() < 1e-9);
//! ```
//!
//! The same structure runs in the shift or direct form by changing the marker
//! (`Paper2::<f32, Shift>`), and with the offset regressor as `Paper2::<f64, Delta, WithOffset>`
//! ([`structure`] docs). How to add a structure: `docs/adding-a-model-structure.md`.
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
pub mod poly;
pub mod sensitivity;
pub mod ss;
pub mod structure;
pub mod svf;
pub mod tf;
pub mod zoh;

pub use discretize::{Discretized, discretize_zoh};
pub use structure::{
    Full3, Full3Config, NoOffset, Offset, P0Scaling, Paper2, Paper2Config, SecondOrder,
    SecondOrderConfig, WithOffset,
};
pub use svf::{Svf, SvfState};
pub use tf::{Domain, Tf};

/// docs/adding-a-model-structure.md, compiled and run as a doctest so the guide cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../../docs/adding-a-model-structure.md")]
pub struct AddingAModelStructureGuide;
