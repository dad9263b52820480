//! `AnyModifier` and `AnyRls` compute bit for bit what the statically typed estimators compute.

use fdi_estimators::*;
use fdi_traits::{Delta, Estimator, FdiError, Real, Regression, Shift};
use nalgebra::{Const, DMatrix, DVector, Dyn, Matrix3, Vector3};

/// Excited data with the occasional non-finite input, overflowing regressor and a stretch of weak
/// excitation, so the guards and the PD policy are exercised too.
fn data<T: Real>(steps: u64) -> Vec<Regression<T, Const<3>>> {
    (0..steps)
        .map(|k| {
            let kf = k as f64;
            let mut phi = Vector3::new(
                (0.3 * kf).sin(),
                2.0 * (0.071 * kf).cos(),
                1.0 + 0.1 * (1.3 * kf).sin(),
            );
            let theta = if k < 1000 {
                Vector3::new(1.0, -2.0, 0.5)
            } else {
                Vector3::new(1.5, -2.0, 0.5)
            };
            let mut y = phi.dot(&theta) + 1e-3 * (7.7 * kf).sin();
            if k % 97 == 13 {
                phi[1] = f64::NAN;
            }
            if k % 101 == 50 {
                y = f64::INFINITY;
            }
            if k % 333 == 200 {
                phi[0] = if T::eps().to_f64() > 1e-10 {
                    1e30
                } else {
                    1e200
                };
            }
            if (1500..1600).contains(&k) {
                phi *= 1e-4;
            }
            Regression {
                k,
                phi: phi.map(T::lit),
                y: T::lit(y),
            }
        })
        .collect()
}

/// `data` without the bad samples.
fn clean_data<T: Real>(steps: u64) -> Vec<Regression<T, Const<3>>> {
    data::<T>(steps)
        .into_iter()
        .map(|mut r| {
            r.phi = r.phi.map(|x| {
                if x.is_finite() && x.abs() < T::lit(10.0) {
                    x
                } else {
                    T::one()
                }
            });
            if !r.y.is_finite() {
                r.y = T::zero();
            }
            r
        })
        .collect()
}

fn dyn_data<T: Real>(n: usize, steps: u64) -> Vec<Regression<T, Dyn>> {
    (0..steps)
        .map(|k| {
            let kf = k as f64;
            let phi = DVector::from_fn(n, |i, _| (0.1 * (i + 1) as f64 * kf + i as f64).sin());
            let y =
                (0..n).map(|i| (i as f64 - 2.0) * phi[i]).sum::<f64>() + 1e-3 * (3.1 * kf).cos();
            Regression {
                k,
                phi: phi.map(T::lit),
                y: T::lit(y),
            }
        })
        .collect()
}

fn bits<T: Real>(xs: &[T]) -> Vec<u64> {
    xs.iter().map(|x| x.to_f64().to_bits()).collect()
}

/// Runs both estimators over `regs` and asserts identical results, θ̂, P and counters at every
/// step. Returns the number of refused updates (to check the data exercised the guards).
fn assert_same<A, B>(mut a: A, mut b: B, regs: &[Regression<A::T, A::Np>], what: &str) -> usize
where
    A: Estimator,
    B: Estimator<T = A::T, Np = A::Np>,
    nalgebra::DefaultAllocator: fdi_traits::ParamAlloc<A::Np>,
{
    let mut refused = 0;
    for r in regs {
        match (a.update(r), b.update(r)) {
            (Ok(x), Ok(y)) => {
                assert_eq!(x.k, y.k);
                assert_eq!(
                    x.error.to_f64().to_bits(),
                    y.error.to_f64().to_bits(),
                    "{what} k={}",
                    r.k
                );
                assert_eq!(
                    x.scale.to_f64().to_bits(),
                    y.scale.to_f64().to_bits(),
                    "{what} k={}",
                    r.k
                );
            }
            (Err(x), Err(y)) => {
                // Debug, not ==, so that NaN payloads compare too.
                assert_eq!(format!("{x:?}"), format!("{y:?}"), "{what} k={}", r.k);
                refused += 1;
            }
            (x, y) => panic!("{what} k={}: {x:?} vs {y:?}", r.k),
        }
        assert_eq!(
            bits(a.theta().as_slice()),
            bits(b.theta().as_slice()),
            "{what} k={}",
            r.k
        );
        assert_eq!(
            bits(a.covariance().as_slice()),
            bits(b.covariance().as_slice()),
            "{what} k={}",
            r.k
        );
        assert_eq!(a.counters(), b.counters(), "{what} k={}", r.k);
    }
    a.reset();
    b.reset();
    assert_eq!(bits(a.theta().as_slice()), bits(b.theta().as_slice()));
    assert_eq!(a.counters(), b.counters());
    refused
}

fn cfg3<T: Real>(update: UpdateForm, policy: PdPolicy) -> RlsConfig<T, Const<3>> {
    let mut c = RlsConfig::isotropic(Const::<3>, T::lit(1e-3), T::lit(1e3));
    c.update = update;
    c.pd_policy = policy;
    c.pd_check_interval = 7;
    c
}

const FORMS: [UpdateForm; 3] = [
    UpdateForm::Symmetric,
    UpdateForm::Naive,
    UpdateForm::NaiveRow,
];
const POLICIES: [PdPolicy; 2] = [PdPolicy::Error, PdPolicy::Repair];

/// `Rls<F, M>` ≡ `Rls<F, AnyModifier>` holding `M`, every update form and PD policy.
fn wrapped_eq_unwrapped<T: Real, F: RlsForm, M>(m: M, what: &str)
where
    M: CovarianceModifier<T, Const<3>> + Into<AnyModifier<T, Const<3>>>,
{
    let regs = data::<T>(2000);
    for update in FORMS {
        for policy in POLICIES {
            let c = cfg3::<T>(update, policy);
            let plain = Rls::<T, Const<3>, F, M>::new(c.clone(), m.clone()).unwrap();
            let any =
                Rls::<T, Const<3>, F, AnyModifier<T, Const<3>>>::new(c, m.clone().into()).unwrap();
            let refused = assert_same(plain, any, &regs, what);
            assert!(refused > 0, "{what}: the data should exercise the guards");
        }
    }
}

fn q<T: Real>() -> Matrix3<T> {
    Matrix3::new(2e-4, 1e-5, 0.0, 1e-5, 1e-4, 0.0, 0.0, 0.0, 3e-4).map(T::lit)
}

fn every_modifier<T: Real, F: RlsForm>() {
    let shift = !F::IS_DELTA;
    wrapped_eq_unwrapped::<T, F, _>(
        if shift {
            ExpForgetting::factor(0.95)
        } else {
            ExpForgetting::rate(50.0)
        },
        "exp",
    );
    wrapped_eq_unwrapped::<T, F, _>(ExpForgetting::none(), "exp none");
    if !shift {
        wrapped_eq_unwrapped::<T, F, _>(PaperEq13Typo::rate(50.0), "typo");
    }
    wrapped_eq_unwrapped::<T, F, _>(RandomWalk::new(q::<T>()), "random walk");
    wrapped_eq_unwrapped::<T, F, _>(Normalised::new(0.5), "normalised");
    wrapped_eq_unwrapped::<T, F, _>(ConstantTrace::new(10.0, 1e-3), "constant trace");
    wrapped_eq_unwrapped::<T, F, _>(Resetting::every(50), "resetting");
    wrapped_eq_unwrapped::<T, F, _>(
        Resetting::on_trace(Some(1e-3), Some(1e4)),
        "resetting trace",
    );
    wrapped_eq_unwrapped::<T, F, _>(TraceBounds::between(1.0, 100.0), "trace bounds");
    wrapped_eq_unwrapped::<T, F, _>(EigenvalueBounds::between(1e-2, 1e2), "eigenvalue bounds");
    wrapped_eq_unwrapped::<T, F, _>(Directional::new(0.9), "directional");
    wrapped_eq_unwrapped::<T, F, _>(NoModification, "none");
}

#[test]
fn each_modifier_wrapped_is_bit_identical_f64() {
    every_modifier::<f64, Delta>();
    every_modifier::<f64, Shift>();
}

#[test]
fn each_modifier_wrapped_is_bit_identical_f32() {
    every_modifier::<f32, Delta>();
    every_modifier::<f32, Shift>();
}

/// `Rls<_, _, F, AnyModifier::Exp>` ≡ `DeltaRls`/`ShiftRls` over 2000 excited updates, Const and
/// Dyn sizes (inline, mirrored and full-pass kernels).
fn exp_kernel<T: Real>() {
    let clean = clean_data::<T>(2000);
    let c = cfg3::<T>(UpdateForm::Symmetric, PdPolicy::Error);
    let refused = assert_same(
        DeltaRls::new(c.clone(), ExpForgetting::rate(20.0)).unwrap(),
        Rls::<T, _, Delta, AnyModifier<T, _>>::new(
            c.clone(),
            AnyModifier::Exp(ExpForgetting::rate(20.0)),
        )
        .unwrap(),
        &clean,
        "delta exp",
    );
    assert_eq!(refused, 0);
    let refused = assert_same(
        ShiftRls::new(c.clone(), ExpForgetting::factor(0.98)).unwrap(),
        Rls::<T, _, Shift, AnyModifier<T, _>>::new(
            c,
            AnyModifier::Exp(ExpForgetting::factor(0.98)),
        )
        .unwrap(),
        &clean,
        "shift exp",
    );
    assert_eq!(refused, 0);
    for n in [3, 6, 20] {
        let regs = dyn_data::<T>(n, 2000);
        let c = RlsConfig::<T, Dyn>::new(T::lit(1e-3), DMatrix::identity(n, n) * T::lit(100.0));
        assert_same(
            DeltaRls::new(c.clone(), ExpForgetting::rate(20.0)).unwrap(),
            Rls::<T, Dyn, Delta, AnyModifier<T, Dyn>>::new(
                c.clone(),
                ExpForgetting::rate(20.0).into(),
            )
            .unwrap(),
            &regs,
            "dyn delta exp",
        );
        assert_same(
            ShiftRls::new(c.clone(), ExpForgetting::factor(0.98)).unwrap(),
            Rls::<T, Dyn, Shift, AnyModifier<T, Dyn>>::new(c, ExpForgetting::factor(0.98).into())
                .unwrap(),
            &regs,
            "dyn shift exp",
        );
    }
}

#[test]
fn exp_kernel_is_bit_identical_f64() {
    exp_kernel::<f64>();
}

#[test]
fn exp_kernel_is_bit_identical_f32() {
    exp_kernel::<f32>();
}

fn any_rls<T: Real>() {
    let regs = data::<T>(2000);
    for policy in POLICIES {
        let c = cfg3::<T>(UpdateForm::Symmetric, policy);
        assert_same(
            DeltaUdRls::new(c.clone(), ExpForgetting::rate(50.0)).unwrap(),
            DeltaAnyRls::ud(c.clone(), ExpForgetting::rate(50.0)).unwrap(),
            &regs,
            "ud delta",
        );
        assert_same(
            ShiftUdRls::new(c.clone(), ExpForgetting::factor(0.95)).unwrap(),
            AnyRls::<T, _, Shift>::Ud(
                ShiftUdRls::new(c.clone(), ExpForgetting::factor(0.95)).unwrap(),
            ),
            &regs,
            "ud shift",
        );
        assert_same(
            DeltaRls::new(
                c.clone(),
                Chain(ExpForgetting::rate(50.0), TraceBounds::at_most(50.0)),
            )
            .unwrap(),
            DeltaAnyRls::rls(
                c.clone(),
                Chain(ExpForgetting::rate(50.0), TraceBounds::at_most(50.0)).into(),
            )
            .unwrap(),
            &regs,
            "any rls",
        );
    }
    let c = cfg3::<T>(UpdateForm::Symmetric, PdPolicy::Error);
    let e = ShiftAnyRls::ud(c.clone(), ExpForgetting::factor(0.95)).unwrap();
    assert_eq!(e.kind(), "ud");
    assert_eq!(e.config(), &c);
    let e = ShiftAnyRls::rls(c.clone(), AnyModifier::NoModification).unwrap();
    assert_eq!(e.kind(), "rls");
    // Construction errors are the wrapped constructors' errors.
    let mut bad = c;
    bad.update = UpdateForm::Naive;
    assert!(matches!(
        ShiftAnyRls::ud(bad, ExpForgetting::factor(0.95)),
        Err(FdiError::InvalidConfig {
            field: "update",
            ..
        })
    ));
}

#[test]
fn any_rls_is_bit_identical_f64() {
    any_rls::<f64>();
}

#[test]
fn any_rls_is_bit_identical_f32() {
    any_rls::<f32>();
}

/// Chain(vec![…]) ≡ the right-nested Chain of the same modifiers; nested variants give other
/// groupings.
fn chains<T: Real, F: RlsForm>() {
    type A<T> = AnyModifier<T, Const<3>>;
    let regs = data::<T>(2000);
    let exp = || {
        if F::IS_DELTA {
            ExpForgetting::rate(50.0)
        } else {
            ExpForgetting::factor(0.95)
        }
    };
    for update in FORMS {
        for policy in POLICIES {
            let c = cfg3::<T>(update, policy);
            macro_rules! same {
                ($nested:expr, $any:expr, $what:expr) => {{
                    let any: A<T> = $any;
                    assert_same(
                        Rls::<T, Const<3>, F, _>::new(c.clone(), $nested).unwrap(),
                        Rls::<T, Const<3>, F, A<T>>::new(c.clone(), any).unwrap(),
                        &regs,
                        $what,
                    );
                }};
            }
            // B's scaling fused (A neither scales nor modifies) and not fused.
            same!(
                Chain(exp(), TraceBounds::between(1.0, 100.0)),
                A::chain([exp().into(), TraceBounds::between(1.0, 100.0).into()]),
                "exp, trace"
            );
            same!(
                Chain(TraceBounds::between(1.0, 100.0), exp()),
                A::chain([TraceBounds::between(1.0, 100.0).into(), exp().into()]),
                "trace, exp (scaling not fused)"
            );
            same!(
                Chain(Directional::new(0.9), exp()),
                A::chain([Directional::new(0.9).into(), exp().into()]),
                "directional, exp (fused)"
            );
            same!(
                Chain(exp(), exp()),
                A::chain([exp().into(), exp().into()]),
                "exp, exp"
            );
            // Four deep, right-nested, with every hook.
            same!(
                Chain(
                    Normalised::new(0.5),
                    Chain(
                        exp(),
                        Chain(RandomWalk::new(q::<T>()), Resetting::every(70))
                    )
                ),
                A::chain([
                    Normalised::new(0.5).into(),
                    exp().into(),
                    RandomWalk::new(q::<T>()).into(),
                    Resetting::every(70).into(),
                ]),
                "normalised, exp, random walk, resetting"
            );
            same!(
                Chain(
                    Directional::new(0.8),
                    Chain(
                        NoModification,
                        Chain(exp(), EigenvalueBounds::between(1e-2, 1e2))
                    )
                ),
                A::chain([
                    Directional::new(0.8).into(),
                    A::NoModification,
                    exp().into(),
                    EigenvalueBounds::between(1e-2, 1e2).into(),
                ]),
                "directional, none, exp, eigenvalue bounds"
            );
            // Left nesting: a Chain variant inside.
            same!(
                Chain(Chain(exp(), ConstantTrace::new(10.0, 1e-3)), exp()),
                A::chain([
                    A::chain([exp().into(), ConstantTrace::new(10.0, 1e-3).into()]),
                    exp().into(),
                ]),
                "(exp, constant trace), exp"
            );
            same!(
                Chain(Chain(Directional::new(0.9), Normalised::new(0.1)), exp()),
                A::chain([
                    A::chain([Directional::new(0.9).into(), Normalised::new(0.1).into()]),
                    exp().into(),
                ]),
                "(directional, normalised), exp"
            );
            // From<Chain>: the nested value converts to the same computation.
            same!(
                Chain(
                    exp(),
                    Chain(TraceBounds::at_most(50.0), Resetting::every(40))
                ),
                Chain(
                    exp(),
                    Chain(TraceBounds::at_most(50.0), Resetting::every(40))
                )
                .into(),
                "from nested"
            );
            // One element ≡ that element, none ≡ NoModification.
            same!(exp(), A::chain([exp().into()]), "single");
            same!(NoModification, A::chain([]), "empty");
        }
    }
}

#[test]
fn chain_is_bit_identical_to_nested_chain_f64() {
    chains::<f64, Delta>();
    chains::<f64, Shift>();
}

#[test]
fn chain_is_bit_identical_to_nested_chain_f32() {
    chains::<f32, Delta>();
    chains::<f32, Shift>();
}

#[test]
fn chain_binds_every_part() {
    let c = cfg3::<f64>(UpdateForm::Symmetric, PdPolicy::Error);
    let m = AnyModifier::chain([
        ExpForgetting::rate(1.0).into(),
        Normalised::new(-1.0).into(),
    ]);
    assert!(matches!(
        DeltaRls::new(c.clone(), m),
        Err(FdiError::InvalidConfig { field: "mu", .. })
    ));
    let m: AnyModifier<f64, Const<3>> = PaperEq13Typo::rate(1.0).into();
    assert!(matches!(
        ShiftRls::new(c, m),
        Err(FdiError::Unsupported { .. })
    ));
}

fn assert_send_sync_clone<X: Send + Sync + Clone>() {}

#[test]
fn any_types_are_send_sync_clone() {
    assert_send_sync_clone::<AnyModifier<f64, Const<3>>>();
    assert_send_sync_clone::<AnyModifier<f32, Dyn>>();
    assert_send_sync_clone::<DeltaAnyRls<f64, Const<3>>>();
    assert_send_sync_clone::<ShiftAnyRls<f32, Dyn>>();
    assert_send_sync_clone::<DeltaRls<f64, Dyn, AnyModifier<f64, Dyn>>>();
}

/// The shared estimator harness through the delegation (the recovery tolerance is loose: it
/// measures the P(0) regularisation bias, which conformance.rs bounds per estimator).
#[test]
fn conformance() {
    let c = RlsConfig::isotropic(Const::<3>, 1e-3, 1e3);
    let m = || {
        AnyModifier::chain([
            ExpForgetting::rate(5.0).into(),
            TraceBounds::at_most(1e5).into(),
        ])
    };
    fdi_traits::testing::estimator::check_all(|| DeltaAnyRls::rls(c.clone(), m()).unwrap(), 1e-3);
    fdi_traits::testing::estimator::check_all(
        || ShiftAnyRls::ud(c.clone(), ExpForgetting::factor(0.99)).unwrap(),
        1e-3,
    );
}

/// `AnyModifier::shift_equivalent`: the mapped shift pair tracks the delta pair's θ̂ (to rounding)
/// and P_shift = p_scale·P_delta, for every variant that has a mapping.
#[test]
fn shift_equivalent_of_every_mapped_variant() {
    type A = AnyModifier<f64, Const<3>>;
    let regs = clean_data::<f64>(2000);
    let mut delta_cfg = RlsConfig::isotropic(Const::<3>, 1e-3, 50.0);
    delta_cfg.gamma = 2.0;
    let cases: Vec<(&str, A)> = vec![
        ("exp rate", ExpForgetting::rate(20.0).into()),
        ("exp factor", ExpForgetting::factor(0.97).into()),
        ("exp none", ExpForgetting::none().into()),
        ("none", A::NoModification),
        ("random walk", RandomWalk::new(q::<f64>() * 1e3).into()),
        ("normalised", Normalised::new(0.5).into()),
        ("constant trace", ConstantTrace::new(20.0, 0.01).into()),
        ("resetting", Resetting::every(70).into()),
        (
            "resetting trace",
            Resetting::on_trace(Some(1e-2), Some(1e3)).into(),
        ),
        ("trace bounds", TraceBounds::between(0.5, 30.0).into()),
        (
            "eigenvalue bounds",
            EigenvalueBounds::between(1e-2, 20.0).into(),
        ),
        ("directional", Directional::new(0.9).into()),
        (
            "chain",
            A::chain([
                Normalised::new(0.2).into(),
                ExpForgetting::rate(20.0).into(),
                RandomWalk::new(q::<f64>()).into(),
                TraceBounds::at_most(100.0).into(),
            ]),
        ),
        (
            "nested chain",
            A::chain([
                Directional::new(0.95).into(),
                A::chain([
                    ExpForgetting::rate(10.0).into(),
                    ExpForgetting::factor(0.99).into(),
                ]),
                Resetting::every(300).into(),
            ]),
        ),
    ];
    for (what, m) in cases {
        let eq = m.shift_equivalent(&delta_cfg).unwrap();
        let mut d = DeltaRls::new(delta_cfg.clone(), m).unwrap();
        let mut s = ShiftRls::new(eq.config.clone(), eq.modifier.clone()).unwrap();
        let mut worst = 0.0f64;
        for r in &regs {
            let a = d.update(r).unwrap();
            let b = s.update(r).unwrap();
            let th = d.theta().norm().max(1e-300);
            worst = worst.max((d.theta() - s.theta()).norm() / th);
            assert!(
                (a.error - b.error).abs() <= 1e-8 * (1.0 + a.error.abs()),
                "{what}"
            );
            let p_gap = (d.p() * eq.p_scale - s.p()).norm() / s.p().norm();
            assert!(p_gap < 1e-8, "{what} k={}: P gap {p_gap:e}", r.k);
        }
        assert!(worst < 1e-9, "{what}: relative theta gap {worst:e}");
        let (cd, cs) = (d.counters(), s.counters());
        if what == "eigenvalue bounds" {
            // After a clip an eigenvalue sits on the bound; rounding can put the other form's
            // copy a hair outside and count one more (negligible) clip.
            assert_eq!(cd.updates, cs.updates);
            assert!(
                cd.bound_activations.abs_diff(cs.bound_activations) <= 2,
                "{cd:?} {cs:?}"
            );
        } else {
            assert_eq!(cd, cs, "{what}");
        }
    }
}

#[test]
fn shift_equivalent_matches_the_exp_map_and_refuses_the_typo() {
    let delta_cfg = RlsConfig::isotropic(Const::<3>, 1e-3, 50.0);
    let m: AnyModifier<f64, Const<3>> = ExpForgetting::rate(20.0).into();
    let eq = m.shift_equivalent(&delta_cfg).unwrap();
    let reference = shift_equivalent(&delta_cfg, 20.0).unwrap();
    assert_eq!(eq.config, reference.config);
    assert_eq!(eq.lambda_z.to_bits(), reference.lambda_z.to_bits());
    assert_eq!(eq.p_scale.to_bits(), reference.p_scale.to_bits());
    match eq.modifier {
        AnyModifier::Exp(f) => assert_eq!(f, reference.forgetting),
        other => panic!("{other:?}"),
    }
    let typo: AnyModifier<f64, Const<3>> = PaperEq13Typo::rate(20.0).into();
    assert!(matches!(
        typo.shift_equivalent(&delta_cfg),
        Err(FdiError::Unsupported { .. })
    ));
    let chained = AnyModifier::chain([TraceBounds::at_most(10.0).into(), typo]);
    assert!(matches!(
        chained.shift_equivalent(&delta_cfg),
        Err(FdiError::Unsupported { .. })
    ));
    let mut c = delta_cfg.clone();
    c.alpha = 0.5;
    assert!(matches!(
        m.shift_equivalent(&c),
        Err(FdiError::InvalidConfig { field: "alpha", .. })
    ));
    let fast: AnyModifier<f64, Const<3>> = ExpForgetting::rate(2000.0).into();
    assert!(matches!(
        fast.shift_equivalent(&delta_cfg),
        Err(FdiError::InvalidConfig {
            field: "lambda",
            ..
        })
    ));
}
