//! Lock-step lanes ([`RlsLanes`]) against the scalar [`Rls`]: bit for bit, lane by lane, with
//! missing samples; guards handed back with the lane and sample (issue 13).

use fdi_estimators::modifiers::ExpForgetting;
use fdi_estimators::{
    AnyModifier, LaneFallback, NoModification, Rls, RlsConfig, RlsForm, RlsLanes,
};
use fdi_traits::{Delta, Estimator, FdiError, Lanes, Real, Regression, Shift};
use nalgebra::{Const, SMatrix, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardUniform};

const N: usize = 3;

/// One regression stream per lane: φ a filtered random signal, y = φᵀθ* + noise, `missing`
/// marks samples the detector would skip.
struct Stream {
    phi: Vec<[f64; N]>,
    y: Vec<f64>,
    missing: Vec<bool>,
}

fn uni(rng: &mut ChaCha8Rng) -> f64 {
    StandardUniform.sample(rng)
}

fn stream(seed: u64, steps: usize) -> Stream {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let theta = [600.0 - 120.0, 9e4 + 1.7e5, -4.4e2];
    let mut x = [0.0; N];
    let (mut phi, mut y, mut missing) = (vec![], vec![], vec![]);
    for k in 0..steps {
        for (i, xi) in x.iter_mut().enumerate() {
            let r: f64 = uni(&mut rng) - 0.5;
            *xi = 0.99 * *xi + r * 10f64.powi(-(i as i32) - 6);
        }
        let e: f64 = (uni(&mut rng) - 0.5) * 1e-7;
        phi.push(x);
        y.push(theta.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + e);
        missing.push(k > 100 && uni(&mut rng) < 0.02);
    }
    Stream { phi, y, missing }
}

fn p0<T: Real>() -> SMatrix<T, N, N> {
    SMatrix::from_diagonal(&SVector::<T, N>::from_fn(|i, _| {
        T::lit(1e6 * 10f64.powi(2 * (i as i32 + 5)))
    }))
}

fn check<
    T: Real,
    F: RlsForm,
    C: fdi_estimators::CovarianceModifier<T, Const<N>>,
    const W: usize,
>(
    make: impl Fn() -> Rls<T, Const<N>, F, C>,
    runs: usize,
) {
    let steps = 3000;
    let streams: Vec<Stream> = (0..runs).map(|r| stream(100 + r as u64, steps)).collect();
    for group in streams.chunks(W) {
        let mut scalar: Vec<_> = group.iter().map(|_| make()).collect();
        let mut lanes = RlsLanes::<T, N, W>::from_rls(&make()).expect("has a lane form");
        for k in 0..steps {
            let mut phi = [Lanes::<T, W>::splat(T::zero()); N];
            let mut y = Lanes::<T, W>::splat(T::zero());
            let mut active = 0u64;
            for (l, s) in group.iter().enumerate() {
                for i in 0..N {
                    phi[i].0[l] = T::lit(s.phi[k][i]);
                }
                y.0[l] = T::lit(s.y[k]);
                active |= u64::from(!s.missing[k]) << l;
            }
            let (e, den) = lanes.update(k as u64, &phi, y, active).unwrap();
            for (l, (s, est)) in group.iter().zip(scalar.iter_mut()).enumerate() {
                if s.missing[k] {
                    continue;
                }
                let reg = Regression {
                    k: k as u64,
                    phi: SVector::<T, N>::from_fn(|i, _| phi[i].0[l]),
                    y: y.0[l],
                };
                let inn = est.update(&reg).unwrap();
                assert_eq!(
                    inn.error.to_f64().to_bits(),
                    e.0[l].to_f64().to_bits(),
                    "ε lane {l} k {k}"
                );
                assert_eq!(
                    inn.scale.to_f64().to_bits(),
                    den.0[l].to_f64().to_bits(),
                    "den lane {l} k {k}"
                );
            }
            for (l, est) in scalar.iter().enumerate() {
                let t = lanes.theta_of(l);
                for i in 0..N {
                    assert_eq!(
                        t[i].to_f64().to_bits(),
                        est.theta()[i].to_f64().to_bits(),
                        "θ lane {l} k {k}"
                    );
                }
            }
        }
        for (l, est) in scalar.iter().enumerate() {
            let p = lanes.p();
            for j in 0..N {
                for i in 0..N {
                    assert_eq!(
                        p[j][i].0[l].to_f64().to_bits(),
                        est.p()[(i, j)].to_f64().to_bits()
                    );
                }
            }
            assert_eq!(lanes.counters(l), est.counters());
        }
    }
}

fn delta<T: Real>() -> Rls<T, Const<N>, Delta, ExpForgetting<T>> {
    Rls::new(RlsConfig::new(T::lit(1e-4), p0()), ExpForgetting::rate(5.0)).unwrap()
}

#[test]
fn delta_f64_lanes_are_the_scalar_runs() {
    // 10 runs: not a multiple of the width (the last group has idle lanes fed zeros)
    check::<f64, Delta, _, 4>(delta::<f64>, 10);
    check::<f64, Delta, _, 8>(delta::<f64>, 10);
}

#[test]
fn delta_f32_and_shift_and_any_modifier() {
    check::<f32, Delta, _, 8>(delta::<f32>, 8);
    check::<f64, Shift, _, 4>(
        || {
            let lz = 1.0 - 5.0 * 1e-4;
            let mut cfg = RlsConfig::new(1e-4, p0::<f64>() * (1e-4 * lz));
            cfg.gamma = lz;
            Rls::new(cfg, ExpForgetting::rate(5.0)).unwrap()
        },
        4,
    );
    check::<f64, Delta, _, 4>(
        || {
            Rls::new(
                RlsConfig::new(1e-4, p0()),
                AnyModifier::Exp(ExpForgetting::rate(5.0)),
            )
            .unwrap()
        },
        4,
    );
    check::<f64, Delta, _, 2>(
        || Rls::new(RlsConfig::new(1e-4, p0()), NoModification).unwrap(),
        2,
    );
}

#[test]
fn configurations_without_a_lane_form_are_refused() {
    let mut cfg = RlsConfig::new(1e-4, p0::<f64>());
    cfg.update = fdi_estimators::UpdateForm::Naive;
    let naive = Rls::<f64, Const<N>, Delta, _>::new(cfg, ExpForgetting::rate(5.0)).unwrap();
    assert!(RlsLanes::<f64, N, 4>::from_rls(&naive).is_none());
    let mut cfg = RlsConfig::new(1e-4, p0::<f64>());
    cfg.pd_check_interval = 10;
    let chol = Rls::<f64, Const<N>, Delta, _>::new(cfg, ExpForgetting::rate(5.0)).unwrap();
    assert!(RlsLanes::<f64, N, 4>::from_rls(&chol).is_none());
    let tb = Rls::<f64, Const<N>, Delta, _>::new(
        RlsConfig::new(1e-4, p0()),
        AnyModifier::TraceBounds(fdi_estimators::modifiers::TraceBounds::at_most(10.0)),
    )
    .unwrap();
    assert!(RlsLanes::<f64, N, 4>::from_rls(&tb).is_none());
}

/// A lane whose θ̂ overflows: the lock-step update refuses with that lane and sample, the state
/// untouched; the scalar run of that lane fails at the same sample.
#[test]
fn a_guard_names_the_lane_and_the_sample() {
    let mut lanes = RlsLanes::<f64, N, 4>::from_rls(&delta::<f64>()).unwrap();
    let mut scalar = delta::<f64>();
    let s = stream(7, 200);
    for k in 0..200 {
        let phi = s.phi[k].map(Lanes::<f64, 4>::splat);
        let mut y = Lanes::splat(s.y[k]);
        if k == 150 {
            y.0[2] = f64::MAX;
        }
        let r = lanes.update(k as u64, &phi, y, 0b1111);
        let reg = Regression {
            k: k as u64,
            phi: SVector::from(s.phi[k]),
            y: y.0[2],
        };
        let sr = scalar.update(&reg);
        if k < 150 {
            r.unwrap();
            sr.unwrap();
        } else {
            let before = lanes.theta_of(0);
            assert!(
                matches!(
                    r,
                    Err(LaneFallback {
                        k: 150,
                        lanes: 0b0100,
                        ..
                    })
                ),
                "{r:?}"
            );
            assert!(
                matches!(sr, Err(FdiError::Diverged { step: 150, .. })),
                "{sr:?}"
            );
            assert_eq!(lanes.theta_of(0), before);
            break;
        }
    }
}
