//! The RLS family on the fixed-point scalar `Q31` (issue 17) through the same fdi-traits
//! conformance harness as f32/f64: noise-free recovery, P symmetric positive definite over 2000
//! updates, reset, non-finite refusal (a NaN sample is `Q31::NAN`, which `is_finite` rejects).
//!
//! The harness's φ ~ N(0, I) and θ = O(1) are already the scaled coordinates fixed point needs, so
//! the tolerance is the workspace's `k·eps·size` with eps = one LSB = 2⁻³¹ and the same k = 4000 as
//! the floating-point conformance tests — no saturation may occur (asserted).

use fdi_estimators::*;
use fdi_traits::fixed::{Q31, overflows};
use fdi_traits::testing::estimator::check_all;
use fdi_traits::testing::tolerance;
use fdi_traits::{Estimator, ParamAlloc, Real};
use nalgebra::{Const, DefaultAllocator, U3};

const DT: f64 = 0.01;

fn tol(n: usize) -> f64 {
    tolerance::<Q31>(4000.0, n)
}

fn no_overflow<E: Estimator>(make: impl Fn() -> E, n: usize)
where
    DefaultAllocator: ParamAlloc<E::Np>,
{
    let before = overflows();
    check_all(make, tol(n));
    assert_eq!(
        overflows() - before,
        0,
        "saturations in the conformance run"
    );
}

#[test]
fn delta_rls_q31_conforms() {
    no_overflow(
        || {
            DeltaRls::new(
                RlsConfig::isotropic(U3, Q31::lit(DT), Q31::lit(100.0)),
                ExpForgetting::rate(5.0),
            )
            .unwrap()
        },
        3,
    );
}

#[test]
fn shift_rls_q31_conforms() {
    no_overflow(
        || {
            ShiftRls::new(
                RlsConfig::isotropic(Const::<4>, Q31::lit(DT), Q31::lit(1.0)),
                ExpForgetting::factor(0.95),
            )
            .unwrap()
        },
        4,
    );
}

#[test]
fn ud_rls_q31_conforms() {
    no_overflow(
        || {
            DeltaUdRls::new(
                RlsConfig::isotropic(U3, Q31::lit(DT), Q31::lit(100.0)),
                ExpForgetting::rate(5.0),
            )
            .unwrap()
        },
        3,
    );
}
