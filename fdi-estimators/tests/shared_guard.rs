//! RLS and U-D share one regression guard (`guard.rs`): the same bad input is refused by both with
//! the same error (variant and fields), the same counters, and no trace in θ̂ or P.

use fdi_estimators::*;
use fdi_traits::{Estimator, FdiError, Real, Regression};
use nalgebra::{DMatrix, DVector, Dyn};

fn reg<T: Real>(k: u64, phi: &[f64], y: f64) -> Regression<T, Dyn> {
    Regression {
        k,
        phi: DVector::from_iterator(phi.len(), phi.iter().map(|&x| T::lit(x))),
        y: T::lit(y),
    }
}

fn good<T: Real>(k: u64) -> Regression<T, Dyn> {
    let kf = k as f64;
    let phi = [(0.3 * kf).sin(), (0.7 * kf).cos(), 1.0];
    reg(k, &phi, 1.5 * phi[0] - 0.5 * phi[1] + 0.25)
}

/// Bad inputs, each with the error both estimators must return.
fn bad<T: Real>(k: u64) -> Vec<(Regression<T, Dyn>, FdiError)> {
    let (nan, inf) = (f64::NAN, f64::INFINITY);
    let dim = |found| FdiError::DimensionMismatch {
        what: "regressor phi",
        expected: 3,
        found,
    };
    let regressor = FdiError::NonFinite {
        what: "regressor",
        step: k,
    };
    let output = FdiError::NonFinite {
        what: "output",
        step: k,
    };
    vec![
        (reg(k, &[1.0, 2.0], 1.0), dim(2)),
        (reg(k, &[1.0, 2.0, 3.0, 4.0], 1.0), dim(4)),
        (reg(k, &[], 1.0), dim(0)),
        // The dimension is checked before finiteness.
        (reg(k, &[nan, 2.0], nan), dim(2)),
        (reg(k, &[nan, 0.0, 1.0], 1.0), regressor.clone()),
        (reg(k, &[0.0, inf, 1.0], 1.0), regressor.clone()),
        (reg(k, &[0.0, 1.0, -inf], 1.0), regressor.clone()),
        (reg(k, &[1.0, 0.0, 0.0], nan), output.clone()),
        (reg(k, &[1.0, 0.0, 0.0], inf), output.clone()),
        (reg(k, &[1.0, 0.0, 0.0], -inf), output),
        // φ is checked before y.
        (reg(k, &[nan, 0.0, 0.0], nan), regressor),
    ]
}

fn same_refusals<T: Real>(form_delta: bool, policy: PdPolicy) {
    let mut cfg = RlsConfig::<T, Dyn>::new(T::lit(1e-3), DMatrix::identity(3, 3) * T::lit(10.0));
    cfg.pd_policy = policy;
    if form_delta {
        compare(
            DeltaRls::new(cfg.clone(), ExpForgetting::rate(20.0)).unwrap(),
            DeltaUdRls::new(cfg, ExpForgetting::rate(20.0)).unwrap(),
            policy,
        );
    } else {
        compare(
            ShiftRls::new(cfg.clone(), ExpForgetting::factor(0.98)).unwrap(),
            ShiftUdRls::new(cfg, ExpForgetting::factor(0.98)).unwrap(),
            policy,
        );
    }
}

fn bits<T: Real>(xs: &[T]) -> Vec<u64> {
    xs.iter().map(|x| x.to_f64().to_bits()).collect()
}

fn compare<T: Real, A, B>(mut rls: A, mut ud: B, policy: PdPolicy)
where
    A: Estimator<T = T, Np = Dyn>,
    B: Estimator<T = T, Np = Dyn>,
{
    let mut expected_rejected = 0;
    for k in 0..200u64 {
        if k % 10 == 3 {
            for (r, want) in bad::<T>(k) {
                let before = [
                    (rls.theta().clone(), rls.covariance().into_owned()),
                    (ud.theta().clone(), ud.covariance().into_owned()),
                ];
                assert_eq!(rls.update(&r).unwrap_err(), want, "rls, k = {k}");
                assert_eq!(ud.update(&r).unwrap_err(), want, "ud, k = {k}");
                if matches!(want, FdiError::NonFinite { .. }) {
                    expected_rejected += 1;
                }
                // No trace, bit for bit.
                assert_eq!(bits(rls.theta().as_slice()), bits(before[0].0.as_slice()));
                assert_eq!(
                    bits(rls.covariance().as_slice()),
                    bits(before[0].1.as_slice())
                );
                assert_eq!(bits(ud.theta().as_slice()), bits(before[1].0.as_slice()));
                assert_eq!(
                    bits(ud.covariance().as_slice()),
                    bits(before[1].1.as_slice())
                );
                assert_eq!(rls.counters(), ud.counters(), "k = {k}");
            }
        }
        let r = good::<T>(k);
        rls.update(&r).unwrap();
        ud.update(&r).unwrap();
        assert_eq!(rls.counters(), ud.counters(), "k = {k}");
    }
    let c = rls.counters();
    assert_eq!(c.rejected_non_finite, expected_rejected);
    assert_eq!(c.updates, 200);
    assert_eq!((c.pd_losses, c.pd_repairs), (0, 0));

    // An overflowing (finite) regressor: φᵀPφ = +inf is a detected loss of definiteness in both,
    // at the same step with the same offending value; only `what` names each one's covariance.
    let huge = if T::eps().to_f64() > 1e-10 {
        1e30
    } else {
        1e200
    };
    let r = reg::<T>(500, &[huge, 0.0, 0.0], 1.0);
    let theta = [rls.theta().clone(), ud.theta().clone()];
    let errs = [rls.update(&r).unwrap_err(), ud.update(&r).unwrap_err()];
    for (e, what) in errs.iter().zip(["covariance", "U-D factor D"]) {
        assert_eq!(
            e,
            &FdiError::NotPositiveDefinite {
                what,
                step: 500,
                min_diag: f64::INFINITY
            }
        );
    }
    assert_eq!(rls.theta(), &theta[0]);
    assert_eq!(ud.theta(), &theta[1]);
    assert_eq!(rls.counters(), ud.counters());
    let c = rls.counters();
    match policy {
        // Repair: P ← P(0), retried once, refused again.
        PdPolicy::Repair => assert_eq!((c.pd_losses, c.pd_repairs), (2, 1)),
        PdPolicy::Error => assert_eq!((c.pd_losses, c.pd_repairs), (1, 0)),
    }
    assert_eq!(c.updates, 200);
}

#[test]
fn rls_and_ud_refuse_the_same_inputs_f64() {
    for delta in [true, false] {
        for policy in [PdPolicy::Error, PdPolicy::Repair] {
            same_refusals::<f64>(delta, policy);
        }
    }
}

#[test]
fn rls_and_ud_refuse_the_same_inputs_f32() {
    for delta in [true, false] {
        for policy in [PdPolicy::Error, PdPolicy::Repair] {
            same_refusals::<f32>(delta, policy);
        }
    }
}
