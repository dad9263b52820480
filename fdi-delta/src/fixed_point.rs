//! The filters and structures in fixed point (feature `fixed`, `no_std`): [`Svf`] and
//! [`SecondOrder`] are generic over `T: Real`, so `SecondOrder<Q31, Delta>` in scaled coordinates
//! ([`SecondOrder::scaled`]) is the bit-true Q31 `paper2` with no code of its own. The functions
//! here are its non-generic instantiations: what a `no_std` target links, and what the CI's
//! `no_std` build compiles (a generic library alone would compile nothing for `Q31`).
//!
//! ```
//! use fdi_delta::fixed_point::paper2_q31_regress;
//! use fdi_delta::structure::{Scaled, SecondOrder, SecondOrderConfig, TimeScale};
//! use fdi_traits::{fixed::Q31, Delta, ModelStructure, Real};
//! let cfg = SecondOrderConfig { tm: Some(1.0 / 212.0), ..Default::default() };
//! let m = SecondOrder::<Q31, Delta>::new(cfg).unwrap()
//!     .scaled(Scaled { time: TimeScale::Rate, y_s: 1e-5, u_s: 1.0 }).unwrap();
//! let mut st = m.init_state();
//! let r = paper2_q31_regress(&m, &mut st, 0, Q31::lit(1.0), Q31::lit(0.5));
//! assert_eq!(r.y.to_f64(), 0.5);
//! ```

use fdi_traits::fixed::Q31;
use fdi_traits::{Delta, ModelStructure, Regression};
use nalgebra::U3;

use crate::structure::{SecondOrder, SecondOrderState};
use crate::svf::{Svf, SvfState};

/// One sample of the `paper2` structure (delta form, no offset) in Q31.
pub fn paper2_q31_regress(
    m: &SecondOrder<Q31, Delta>,
    st: &mut SecondOrderState<Q31>,
    k: u64,
    u: Q31,
    y: Q31,
) -> Regression<Q31, U3> {
    m.regress(st, k, u, y)
}

/// One sample of the second-order delta SVF in Q31.
pub fn svf2_q31_step(f: &Svf<Q31, Delta, 2>, st: &mut SvfState<Q31, 2>, s: Q31) {
    f.step(st, s)
}
