//! # fdi-traits — the vocabulary of fdi
//!
//! Everything the other crates of the workspace agree on, and nothing else (no algorithms):
//!
//! | item | what |
//! |---|---|
//! | [`Real`] | the scalar (`f32`, `f64`; `fixed::Q15`, `fixed::Q31` with the `fixed` feature) |
//! | [`Form`], [`Delta`], [`Shift`], [`DirectForm`] | operator forms as zero-sized markers |
//! | [`ParamAlloc`], [`PVec`], [`PMat`] | one bundled nalgebra bound for `Const`/`Dyn` parameter sizes |
//! | [`Plant`] | the simulated system (f64 truth, slice I/O, object-safe) |
//! | [`ModelStructure`] | signals → regression φ(k), y(k); θ → model (and physical) parameters |
//! | [`PhysicalMap`] | model → physical parameters (SPEC 6), supplied by the plant |
//! | [`Estimator`] | recursive estimation of θ (RLS family) |
//! | [`ResidualTest`] | statistical residual tests (object-safe, decisions are values) |
//! | [`Regression`], [`Innovation`], [`Observation`], [`Decision`], [`NamedValues`] | signals between stages |
//! | [`FaultSchedule`] | faults as data |
//! | [`FdiError`] | the one error enum |
//!
//! The per-sample chain is structure → estimator → residual tests, statically dispatched except for
//! the test bank:
//!
//! ```
//! use fdi_traits::prelude::*;
//! use nalgebra::{Const, Vector1, Matrix1};
//! use std::borrow::Cow;
//!
//! // y = θ·u, estimated by scalar RLS, watched by a |ε| limit.
//! struct Gain(StructureInfo);
//! impl ModelStructure for Gain {
//!     type T = f64; type Np = Const<1>; type State = ();
//!     fn info(&self) -> &StructureInfo { &self.0 }
//!     fn n_params(&self) -> Const<1> { Const }
//!     fn init_state(&self) {}
//!     fn regress(&self, _: &mut (), k: u64, u: f64, y: f64) -> Regression<f64, Const<1>> {
//!         Regression { k, phi: Vector1::new(u), y }
//!     }
//! }
//! #[derive(Clone)]
//! struct Rls1 { th: Vector1<f64>, p: Matrix1<f64> }
//! impl Estimator for Rls1 {
//!     type T = f64; type Np = Const<1>;
//!     fn update(&mut self, r: &Regression<f64, Const<1>>) -> Result<Innovation<f64>, FdiError> {
//!         let e = r.y - r.phi.dot(&self.th);
//!         let s = 1.0 + (r.phi.transpose() * self.p * r.phi)[0];
//!         let k = self.p * r.phi / s;
//!         self.th += k * e;
//!         self.p -= k * r.phi.transpose() * self.p;
//!         Ok(Innovation { k: r.k, error: e, scale: s })
//!     }
//!     fn theta(&self) -> &Vector1<f64> { &self.th }
//!     fn covariance(&self) -> Cow<'_, Matrix1<f64>> { Cow::Borrowed(&self.p) }
//!     fn reset(&mut self) { *self = Rls1 { th: Vector1::zeros(), p: Matrix1::new(1e6) }; }
//! }
//! struct Limit;
//! impl ResidualTest<f64> for Limit {
//!     fn name(&self) -> &str { "limit" }
//!     fn update(&mut self, o: &Observation<'_, f64>) -> Decision {
//!         Decision::classify(o.innovation.error.abs(), Bounds::upper(0.5))
//!     }
//!     fn reset(&mut self) {}
//! }
//!
//! let model = Gain(StructureInfo { name: "gain", theta_names: &["g"], model_names: &["g"],
//!                                  physical_names: &[], warmup: 0 });
//! let mut est = Rls1 { th: Vector1::zeros(), p: Matrix1::new(1e6) };
//! let mut bank: Vec<Box<dyn ResidualTest<f64>>> = vec![Box::new(Limit)];
//! let mut st = model.init_state();
//! let mut first_alarm = None;
//! for k in 0..100u64 {
//!     let u = 1.0 + (k % 3) as f64;
//!     let gain = if k < 50 { 2.0 } else { 3.0 };            // a fault at k = 50
//!     let reg = model.regress(&mut st, k, u, gain * u);
//!     let innov = est.update(&reg).unwrap();
//!     let obs = Observation::of_innovation(innov);
//!     for t in bank.iter_mut() {
//!         if t.update(&obs).is_alarm() && k > 5 && first_alarm.is_none() { first_alarm = Some(k); }
//!     }
//! }
//! assert_eq!(first_alarm, Some(50));
//! ```
//!
//! ## no_std
//! With `default-features = false` the crate is `no_std` (it needs `alloc`); nalgebra then uses
//! `libm`. The `testing` feature (conformance harnesses) needs `std`.
#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

pub mod arith;
pub mod dims;
pub mod error;
pub mod estimator;
pub mod fault;
#[cfg(feature = "fixed")]
pub mod fixed;
pub mod form;
pub mod plant;
pub mod real;
pub mod residual_test;
pub mod signal;
pub mod structure;
#[cfg(feature = "testing")]
pub mod testing;

pub use arith::{Arith, Lanes, Mask};
pub use dims::{PMat, PVec, ParamAlloc};
pub use error::FdiError;
pub use estimator::Estimator;
pub use fault::{FaultEvent, FaultKind, FaultSchedule, FaultShape};
pub use form::{Delta, DirectForm, Form, OperatorForm, Shift};
pub use plant::{LanePlant, LaneRngs, Plant};
pub use real::Real;
pub use residual_test::{LaneTest, ResidualTest};
pub use signal::{
    Bounds, Decision, GuardCounters, Innovation, NamedValues, Observation, Regression,
};
pub use structure::{ModelStructure, PhysicalMap, StructureInfo};

/// Everything a plug-in author usually needs, in one import.
pub mod prelude {
    pub use crate::{
        Bounds, Decision, Delta, DirectForm, Estimator, FaultEvent, FaultKind, FaultSchedule,
        FaultShape, FdiError, Form, GuardCounters, Innovation, ModelStructure, NamedValues,
        Observation, OperatorForm, PMat, PVec, ParamAlloc, PhysicalMap, Plant, Real, Regression,
        ResidualTest, Shift, StructureInfo,
    };
}
