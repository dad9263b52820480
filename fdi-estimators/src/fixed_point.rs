//! The RLS in fixed point (feature `fixed`, `no_std`): [`DeltaRls`] and [`ShiftRls`] are generic
//! over `T: Real`, so `DeltaRls<Q31, U3>` is the bit-true Q31 kernel with no code of its own. The
//! functions here are its non-generic instantiations for the paper's three parameters: what a
//! `no_std` target links, and what the CI's `no_std` build compiles (a generic library alone would
//! compile nothing for `Q31`).
//!
//! ```
//! use fdi_estimators::{fixed_point::delta_rls_q31_update, DeltaRls, ExpForgetting, RlsConfig};
//! use fdi_traits::{fixed::Q31, Real, Regression};
//! use nalgebra::{U3, Vector3};
//! let cfg = RlsConfig::isotropic(U3, Q31::lit(1e-4), Q31::lit(1e3));
//! let mut est = DeltaRls::<Q31, U3>::new(cfg, ExpForgetting::rate(5.0)).unwrap();
//! let phi = Vector3::new(Q31::lit(1.0), Q31::lit(-0.5), Q31::lit(0.25));
//! let r = delta_rls_q31_update(&mut est, &Regression { k: 0, phi, y: Q31::lit(0.5) }).unwrap();
//! assert_eq!(r.error.to_f64(), 0.5); // θ̂(0) = 0
//! ```

use fdi_traits::fixed::Q31;
use fdi_traits::{Estimator, FdiError, Innovation, Regression};
use nalgebra::U3;

use crate::{DeltaRls, ShiftRls};

/// One update of the three-parameter hybrid delta RLS (exponential forgetting) in Q31.
pub fn delta_rls_q31_update(
    est: &mut DeltaRls<Q31, U3>,
    reg: &Regression<Q31, U3>,
) -> Result<Innovation<Q31>, FdiError> {
    est.update(reg)
}

/// One update of the three-parameter shift RLS (exponential forgetting) in Q31.
pub fn shift_rls_q31_update(
    est: &mut ShiftRls<Q31, U3>,
    reg: &Regression<Q31, U3>,
) -> Result<Innovation<Q31>, FdiError> {
    est.update(reg)
}
