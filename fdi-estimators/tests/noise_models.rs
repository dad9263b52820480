//! Extended least squares and instrumental variables: the conformance harness, equality with RLS
//! where the theory says so, and consistency where least squares is biased (textbook cases whose
//! limits are derived by hand in the comments).

use fdi_estimators::*;
use fdi_traits::testing::estimator::check_all;
use fdi_traits::testing::tolerance;
use fdi_traits::{Delta, Estimator, PVec, Real, Regression, Shift, for_each_real};
use nalgebra::{Const, Dyn, U1, Vector2};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

const DT: f64 = 0.01;
const P_D0: f64 = 100.0;

fn eye(n: usize, p: f64) -> Vec<f64> {
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = p;
    }
    v
}

fn iv_cfg(n: usize, lambda: f64) -> IvConfig {
    IvConfig {
        dt: DT,
        gamma: 1.0,
        lambda,
        p0: eye(n, P_D0),
        bank: InstrumentBank::LowPass,
        filters: 6,
        filter_rate: 20.0,
        pz0: 1e4,
        warmup: 0,
        instrument_lag: 0,
        instruments: InstrumentSource::Excitation,
    }
}

fn els_cfg(n: usize, lambda: f64) -> ElsConfig {
    ElsConfig {
        dt: DT,
        gamma: 1.0,
        lambda,
        p0: eye(n, P_D0),
        order: 2,
        pc0: P_D0,
    }
}

for_each_real!(conformance, |T| {
    let tol = tolerance::<T>(4000.0, 3);
    check_all(
        || Iv::<T, Const<3>, Delta>::new(&iv_cfg(3, 5.0), Const::<3>).unwrap(),
        tol,
    );
    check_all(
        || Iv::<T, Dyn, Shift>::new(&iv_cfg(4, 5.0), Dyn(4)).unwrap(),
        tolerance::<T>(4000.0, 4),
    );
    // Auxiliary instruments: `update` alone is the least-squares path of the same kernel.
    check_all(
        || {
            let cfg = IvConfig {
                instruments: InstrumentSource::Auxiliary,
                warmup: 10,
                ..iv_cfg(3, 5.0)
            };
            Iv::<T, Const<3>, Delta>::new(&cfg, Const::<3>).unwrap()
        },
        tol,
    );
    // ELS on noise-free data: the residuals are ~0, the noise regressors carry nothing.
    check_all(
        || Els::<T, Const<3>, Delta>::new(&els_cfg(3, 5.0), Const::<3>).unwrap(),
        tol,
    );
    check_all(
        || Els::<T, Dyn, Shift>::new(&els_cfg(4, 5.0), Dyn(4)).unwrap(),
        tolerance::<T>(4000.0, 4),
    );
});

/// Without an excitation the IV update is RLS (ζ = φ): the same θ̂ as the hybrid delta RLS with
/// forgetting (SPEC 4.1) to rounding, in both forms.
#[test]
fn iv_without_excitation_is_rls() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let mut iv = Iv::<f64, Const<2>, Delta>::new(&iv_cfg(2, 5.0), Const::<2>).unwrap();
    let mut ivs = Iv::<f64, Const<2>, Shift>::new(&iv_cfg(2, 5.0), Const::<2>).unwrap();
    let mut rls = DeltaRls::new(
        RlsConfig::isotropic(Const::<2>, DT, P_D0),
        ExpForgetting::rate(5.0),
    )
    .unwrap();
    for k in 0..2000 {
        let phi = Vector2::new(
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        let e: f64 = StandardNormal.sample(&mut rng);
        let reg = Regression {
            k,
            phi,
            y: 2.0 * phi[0] - phi[1] + 0.1 * e,
        };
        iv.update(&reg).unwrap();
        ivs.update(&reg).unwrap();
        rls.update(&reg).unwrap();
        for i in 0..2 {
            let r = rls.theta()[i];
            assert!(
                (iv.theta()[i] - r).abs() <= 1e-11 * (1.0 + r.abs()),
                "k = {k}"
            );
            assert!(
                (ivs.theta()[i] - r).abs() <= 1e-9 * (1.0 + r.abs()),
                "k = {k}"
            );
        }
    }
    // P of the IV recursion with ζ = φ is RLS's P.
    let (a, b) = (iv.covariance(), rls.covariance());
    assert!((a.as_ref() - b.as_ref()).norm() <= 1e-10 * b.norm());
}

/// Errors in variables: x(k) is a low-pass of the excitation w, the regressor is x + n, the target
/// θ·x + 0.8·n + e. Least squares converges to θ·σx²/(σx² + σn²) + 0.8·σn²/(σx² + σn²) (here
/// σn² = σx²-ish: far from θ); the instruments from w are uncorrelated with n and e, so IV converges to θ.
fn errors_in_variables<T: Real>() -> (f64, f64) {
    errors_in_variables_with::<T>(InstrumentBank::LowPass, 4, 0)
}

/// [`errors_in_variables`] with another bank, bank size and instrument lag (samples).
fn errors_in_variables_with<T: Real>(
    bank: InstrumentBank,
    filters: usize,
    instrument_lag: u64,
) -> (f64, f64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let cfg = IvConfig {
        lambda: 0.0,
        warmup: 200,
        instrument_lag,
        bank,
        filters,
        ..iv_cfg(1, 0.0)
    };
    let mut iv = Iv::<T, Const<1>, Delta>::new(&cfg, Const::<1>).unwrap();
    let mut ls = Iv::<T, Const<1>, Delta>::new(&cfg, Const::<1>).unwrap();
    let theta = 1.5;
    let pt = cfg.filter_rate * DT;
    let mut x = 0.0;
    let mut w = 0.0;
    for k in 0..40_000u64 {
        if k % 10 == 0 {
            let s: f64 = StandardNormal.sample(&mut rng);
            w = if s > 0.0 { 1.0 } else { -1.0 };
        }
        let n: f64 = 0.3 * Distribution::<f64>::sample(&StandardNormal, &mut rng);
        let e: f64 = 0.1 * Distribution::<f64>::sample(&StandardNormal, &mut rng);
        let reg = Regression {
            k,
            phi: PVec::<T, Const<1>>::from_element_generic(Const::<1>, U1, T::lit(x + n)),
            y: T::lit(theta * x + 0.8 * n + e),
        };
        iv.update_with_excitation(&reg, T::lit(w)).unwrap();
        ls.update(&reg).unwrap();
        // x is the bank's first filter of w: x(k+1) = x + pT (w(k) − x).
        x += pt * (w - x);
    }
    (
        iv.theta()[0].to_f64() - theta,
        ls.theta()[0].to_f64() - theta,
    )
}

for_each_real!(iv_is_consistent_where_ls_is_biased, |T| {
    let (iv, ls) = errors_in_variables::<T>();
    // σx² of a ±1 chip signal through a first-order low-pass of pT = 0.2 per sample and 10-sample
    // chips is ≈ 0.5; σn² = 0.09, so the LS limit is ≈ 1.5 − 0.7·0.09/0.59 ≈ 1.39.
    assert!(ls.abs() > 0.05, "LS error {ls}");
    assert!(iv.abs() < 0.01, "IV error {iv} (LS {ls})");
    // The orthonormal Laguerre bank, with and without an instrument lag of 50 samples (≥ the
    // equation error's correlation length here, which is 1: e and n are white): consistent too.
    for (m, lag) in [(4, 0), (8, 0), (8, 50)] {
        let (iv, ls2) = errors_in_variables_with::<T>(InstrumentBank::Laguerre, m, lag);
        assert_eq!(ls, ls2);
        assert!(
            iv.abs() < 0.01,
            "Laguerre {m}, lag {lag}: IV error {iv} (LS {ls})"
        );
    }
});

/// The Laguerre functions and the low-pass cascade of one pole p and length m span the same space,
/// {N(δ)/(δ + p)^m : deg N < m}, so the projection of φ on either bank — the two-stage instruments
/// — is the same up to the projection's prior P_z(0) = pz0·I (its effect decays like
/// 1/(pz0·λ_min(Σ z zᵀ))) and rounding; the IV estimates agree to that order.
#[test]
fn laguerre_and_low_pass_banks_give_the_same_instruments() {
    let (low, _) = errors_in_variables_with::<f64>(InstrumentBank::LowPass, 4, 0);
    let (lag, _) = errors_in_variables_with::<f64>(InstrumentBank::Laguerre, 4, 0);
    // Here pz0 = 1e4 against Σ z zᵀ of 40 000 samples: the prior is negligible and what remains is
    // the low-pass bank's ill-conditioned rounding (measured 9e-11 on θ = 1.5).
    assert!((lag - low).abs() < 1e-8, "low-pass {low}, Laguerre {lag}");
}

/// ARMAX(1, 1, 1): y(k) = a·y(k−1) + b·u(k−1) + e(k) + c·e(k−1). With φ = [y(k−1), u(k−1)] the
/// equation error e(k) + c·e(k−1) is correlated with y(k−1) (through c·e(k−1)), so LS is biased:
/// â_LS − a = c·σe²/σy² (u white, independent of y(k−1)), σy² = b²/(1 − a²) + (1 + 2ac + c²)/(1 − a²)
/// = 6.275, so ≈ 0.0956; ELS (nc = 2 ≥ 1) models the MA part and is consistent.
fn armax<E: Estimator<T = f64, Np = Const<2>>>(mut est: E) -> [f64; 2] {
    let (a, b, c) = (0.7, 1.0, 0.6);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let (mut y1, mut u1, mut e1) = (0.0, 0.0, 0.0);
    for k in 0..60_000u64 {
        let e: f64 = StandardNormal.sample(&mut rng);
        let u: f64 = StandardNormal.sample(&mut rng);
        let y = a * y1 + b * u1 + e + c * e1;
        est.update(&Regression {
            k,
            phi: Vector2::new(y1, u1),
            y,
        })
        .unwrap();
        (y1, u1, e1) = (y, u, e);
    }
    [est.theta()[0] - a, est.theta()[1] - b]
}

#[test]
fn els_is_consistent_on_armax_data_where_ls_is_biased() {
    let shift = |cfg: ElsConfig| ElsConfig {
        lambda: 0.0,
        p0: eye(2, 1e4),
        pc0: 1e4,
        ..cfg
    };
    let els = armax(Els::<f64, Const<2>, Shift>::new(&shift(els_cfg(2, 0.0)), Const::<2>).unwrap());
    let ls = armax(
        Iv::<f64, Const<2>, Shift>::new(
            &IvConfig {
                p0: eye(2, 1e4),
                ..iv_cfg(2, 0.0)
            },
            Const::<2>,
        )
        .unwrap(),
    );
    let want = 0.6 / (1.0 / 0.51 + (1.0 + 0.84 + 0.36) / 0.51);
    assert!(
        (ls[0] - want).abs() < 0.01,
        "LS error on a: {ls:?}, theory {want}"
    );
    assert!(
        els[0].abs() < 0.01 && els[1].abs() < 0.02,
        "ELS error {els:?} (LS {ls:?})"
    );
}

#[test]
fn each_validation_branch_names_its_field() {
    let field = |e: FdiError| match e {
        FdiError::InvalidConfig { field, .. } => field,
        e => panic!("{e:?}"),
    };
    use fdi_traits::FdiError;
    let iv = |c: IvConfig| Iv::<f64, Const<2>, Delta>::new(&c, Const::<2>).map(|_| ());
    assert_eq!(
        field(
            iv(IvConfig {
                bank: InstrumentBank::LowPass,
                filters: 1,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "filters"
    );
    assert_eq!(
        field(
            iv(IvConfig {
                bank: InstrumentBank::LowPass,
                filters: 33,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "filters"
    );
    assert_eq!(
        field(
            iv(IvConfig {
                filter_rate: 100.0,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "filter_rate"
    );
    assert_eq!(
        field(
            iv(IvConfig {
                pz0: 0.0,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "pz0"
    );
    assert_eq!(
        field(
            iv(IvConfig {
                lambda: 100.0,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "lambda"
    );
    assert_eq!(
        field(
            iv(IvConfig {
                gamma: 0.0,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "gamma"
    );
    assert_eq!(
        field(
            iv(IvConfig {
                warmup: 99,
                instrument_lag: 50,
                ..iv_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "instrument_lag"
    );
    assert!(matches!(
        iv(IvConfig {
            p0: eye(3, 1.0),
            ..iv_cfg(2, 0.0)
        }),
        Err(FdiError::DimensionMismatch { .. })
    ));
    let els = |c: ElsConfig| Els::<f64, Const<2>, Delta>::new(&c, Const::<2>).map(|_| ());
    assert_eq!(
        field(
            els(ElsConfig {
                order: 0,
                ..els_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "order"
    );
    assert_eq!(
        field(
            els(ElsConfig {
                pc0: -1.0,
                ..els_cfg(2, 0.0)
            })
            .unwrap_err()
        ),
        "pc0"
    );
    // A non-finite excitation is refused naming the sample, θ̂ untouched.
    let mut e = Iv::<f64, Const<2>, Delta>::new(&iv_cfg(2, 0.0), Const::<2>).unwrap();
    let reg = Regression {
        k: 7,
        phi: Vector2::new(1.0, 2.0),
        y: 1.0,
    };
    assert!(matches!(
        e.update_with_excitation(&reg, f64::NAN),
        Err(FdiError::NonFinite { step: 7, .. })
    ));
    assert_eq!(e.theta(), &Vector2::zeros());
    assert!(e.uses_excitation());
    let els2 = Els::<f64, Const<2>, Delta>::new(&els_cfg(2, 0.0), Const::<2>).unwrap();
    assert!(!els2.uses_excitation());
}
