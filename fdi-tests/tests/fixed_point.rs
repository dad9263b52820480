//! Every residual test on the fixed-point scalar `Q31` (issue 17) through the fdi-traits
//! conformance harness `check_reset_and_nan`: `reset` repeats the decisions exactly, a NaN residual
//! (`Q31::NAN`) gives `Invalid` and leaves the state unchanged, the first decision is `Warmup`. The
//! statistics are the same generic code as f32/f64 (running sums in `T`, the statistic in f64); the
//! harness's N(0, 1) residuals are the magnitude of the scaled-coordinate residual ε/y_s.
#![cfg(feature = "std")]

use fdi_tests::{
    ChiSquareConfig, CusumConfig, CusumVarianceConfig, FisherConfig, FisherForm, GlrConfig,
    PageHinkleyConfig, Reference, StudentConfig, TestSpec,
};
use fdi_traits::fixed::{Q31, overflows};
use fdi_traits::testing::residual_test::check_reset_and_nan;

#[test]
fn every_test_conforms_in_q31() {
    let reference = Reference::Window {
        start: 10,
        len: 100,
    };
    let specs = [
        TestSpec::ChiSquare(ChiSquareConfig {
            window: 50,
            reference,
            ..Default::default()
        }),
        TestSpec::Fisher(FisherConfig {
            window: 50,
            reference,
            ..Default::default()
        }),
        TestSpec::Fisher(FisherConfig {
            window: 50,
            reference,
            form: FisherForm::MeanSquare,
            ..Default::default()
        }),
        TestSpec::Student(StudentConfig {
            window: 50,
            reference,
            ..Default::default()
        }),
        TestSpec::Cusum(CusumConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::CusumVariance(CusumVarianceConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Glr(GlrConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::PageHinkley(PageHinkleyConfig {
            reference,
            ..Default::default()
        }),
    ];
    let before = overflows();
    for spec in &specs {
        let mut t = spec.build::<Q31>().expect("valid config");
        check_reset_and_nan(t.as_mut(), false);
    }
    assert_eq!(overflows() - before, 0, "saturations in the residual tests");
}
