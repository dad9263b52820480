//! Instrumental variables with instruments from an auxiliary model (`InstrumentSource::Auxiliary`)
//! on an open-loop, stable second-order δ-model, against least squares — with the expected values
//! from theory, not from the code:
//!
//! * the data come from the exact δ recursion δ²x + a1·δx + a0·x = b0·u written out below
//!   (independent of fdi's plants and filters), so the structure `second_order` holds the true
//!   system and θ_true = [e1 − a1, e0 − a0, b0] exactly;
//! * noise-free, every consistent estimator converges to θ_true; the auxiliary model then
//!   simulates the true system, so IV must reach θ_true to the prior's residual effect (~1e-6);
//! * with measurement noise the SVF regressor holds filtered noise and the equation error
//!   A(δ)/E(δ)·n is correlated with it: least squares is biased (white noise too, since the
//!   equation error is coloured by A/E); the auxiliary model is driven by the open-loop input
//!   alone, independent of the noise, so its regressor is a valid instrument and IV is
//!   consistent (Söderström & Stoica, System Identification, ch. 8; Young's IVSVF);
//! * a structure without the auxiliary form fails with `FdiError::Unsupported`.
//!
//! The driver `run` follows the detector protocol of `Estimator::uses_auxiliary_model`.

use fdi_delta::structure::{P0Scaling, SecondOrder, SecondOrderConfig};
use fdi_estimators::*;
use fdi_traits::{
    Delta, Estimator, FdiError, ModelStructure, PVec, Real, Regression, Shift, StructureInfo,
};
use nalgebra::{Const, Vector1, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

const DT: f64 = 1e-3;
/// The true system: ωn = 20 rad/s, ζ = 0.4, unit DC gain.
const A1: f64 = 16.0;
const A0: f64 = 400.0;
const B0: f64 = 400.0;
/// SVF rate η of E(δ) = (δ + η)², about 2ωn.
const ETA: f64 = 40.0;

fn structure<T: Real>() -> SecondOrder<T, Delta> {
    SecondOrder::new(SecondOrderConfig {
        eta: ETA,
        dt: DT,
        tm: None,
    })
    .unwrap()
}

/// Open-loop data: random ±1 chips of `chip` samples into the exact δ recursion, plus AR(1)
/// measurement noise n(k) = ρ·n(k−1) + √(1 − ρ²)·σ·v(k) (stationary σ; ρ = 0: white).
fn data(n: usize, sigma: f64, rho: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let chip = 50;
    let (mut x, mut dx) = (0.0, 0.0);
    let v0: f64 = StandardNormal.sample(&mut rng);
    let mut nz = sigma * v0;
    let mut level = 1.0;
    let (mut u, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n {
        if k % chip == 0 {
            let s: f64 = StandardNormal.sample(&mut rng);
            level = if s >= 0.0 { 1.0 } else { -1.0 };
        }
        let v: f64 = StandardNormal.sample(&mut rng);
        nz = rho * nz + (1.0 - rho * rho).sqrt() * sigma * v;
        y.push(x + nz);
        u.push(level);
        // δx = dx, δ(dx) = −a1·dx − a0·x + b0·u (forward δ, exact for the δ-model)
        let ddx = -A1 * dx - A0 * x + B0 * level;
        x += DT * dx;
        dx += DT * ddx;
    }
    (u, y)
}

fn p0<T: Real>() -> Vec<f64> {
    let d = structure::<T>()
        .p0_diagonal(&P0Scaling {
            p0: 1e6,
            y_s: 1.0,
            v_s: 1.0,
        })
        .unwrap();
    let mut p = vec![0.0; 9];
    for i in 0..3 {
        p[i * 3 + i] = d[i].to_f64();
    }
    p
}

fn cfg<T: Real>(instruments: InstrumentSource, warmup: u64, lag: u64) -> IvConfig {
    IvConfig {
        dt: DT,
        gamma: 1.0,
        lambda: 0.0,
        p0: p0::<T>(),
        bank: InstrumentBank::Laguerre,
        filters: 6,
        filter_rate: 20.0,
        pz0: 1e6,
        warmup,
        instrument_lag: lag,
        instruments,
    }
}

/// The detector protocol (`Estimator::uses_auxiliary_model`): restart the auxiliary state from
/// the measured one when the estimator asks (`auxiliary_theta() == None`), else simulate one
/// sample and update with its instruments.
fn run<M, E>(m: &M, est: &mut E, u: &[f64], y: &[f64]) -> Result<(), FdiError>
where
    M: ModelStructure,
    E: Estimator<T = M::T, Np = M::Np>,
    nalgebra::DefaultAllocator: fdi_traits::ParamAlloc<M::Np>,
{
    let mut st = m.init_state();
    let mut aux = m.init_state();
    for (k, (&uk, &yk)) in u.iter().zip(y).enumerate() {
        let (k, uk, yk) = (k as u64, M::T::lit(uk), M::T::lit(yk));
        if !est.uses_auxiliary_model() {
            est.update(&m.regress(&mut st, k, uk, yk))?;
            continue;
        }
        match est.auxiliary_theta() {
            None => {
                aux.clone_from(&st);
                let reg = m.regress(&mut st, k, uk, yk);
                est.update(&reg)?;
            }
            Some(th) => {
                let reg = m.regress(&mut st, k, uk, yk);
                let a = m.auxiliary_regress(&mut aux, k, uk, th)?;
                est.update_with_instruments(&reg, &a)?;
            }
        }
    }
    Ok(())
}

/// Relative errors of (a0, a1, b0) of an estimate.
fn rel_errors<T: Real>(theta: &PVec<T, Const<3>>) -> [f64; 3] {
    let mut m = [0.0; 3];
    structure::<T>().model_parameters(theta, &mut m);
    [m[0] / A0 - 1.0, m[1] / A1 - 1.0, m[2] / B0 - 1.0]
}

/// Mean and standard error of the relative errors of (a0, a1, b0) over the runs, for least
/// squares (λ = 0: the batch solution from the prior) and aux-IV, on the same data per seed.
struct Study {
    ls: [f64; 3],
    iv: [f64; 3],
    iv_se: [f64; 3],
}

fn study<T: Real, F: RlsForm>(n: usize, sigma: f64, rho: f64, seeds: u64, lag: u64) -> Study {
    let m = structure::<T>();
    let (mut ls, mut ivs) = (Vec::new(), Vec::new());
    for seed in 0..seeds {
        let (u, y) = data(n, sigma, rho, 500 + seed);
        // least squares: the same estimator with a warm-up as long as the record
        let mut l = Iv::<T, Const<3>, F>::new(
            &cfg::<T>(InstrumentSource::Auxiliary, n as u64, 0),
            Const::<3>,
        )
        .unwrap();
        let mut a = Iv::<T, Const<3>, F>::new(
            &cfg::<T>(InstrumentSource::Auxiliary, 2000, lag),
            Const::<3>,
        )
        .unwrap();
        run(&m, &mut l, &u, &y).unwrap();
        run(&m, &mut a, &u, &y).unwrap();
        let c = a.counters();
        assert_eq!(
            (
                c.auxiliary_restarts,
                c.bound_activations,
                c.rejected_non_finite
            ),
            (0, 0, 0),
            "{c:?}"
        );
        ls.push(rel_errors(l.theta()));
        ivs.push(rel_errors(a.theta()));
    }
    let mean = |v: &[[f64; 3]], j: usize| v.iter().map(|r| r[j]).sum::<f64>() / v.len() as f64;
    let se = |v: &[[f64; 3]], j: usize| {
        let m = mean(v, j);
        let var = v.iter().map(|r| (r[j] - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0);
        (var / v.len() as f64).sqrt()
    };
    let s = Study {
        ls: [0, 1, 2].map(|j| mean(&ls, j)),
        iv: [0, 1, 2].map(|j| mean(&ivs, j)),
        iv_se: [0, 1, 2].map(|j| se(&ivs, j)),
    };
    println!(
        "{} {}: σ = {sigma}, ρ = {rho}, {seeds} × {n} samples, lag {lag}: LS (a0, a1, b0) {:+.4?}, aux-IV {:+.4?} ± {:.4?}",
        T::NAME,
        form_name::<F>(),
        s.ls,
        s.iv,
        s.iv_se
    );
    s
}

/// Issue 16's goal where LS is biased by > 10 %: AR(1) noise with ρ = 0.8, σ = 0.6 (the output's
/// RMS is about 0.5), 400 000 samples per run. LS is biased by ≈ +15 % on a0 (the equation error
/// A(δ)/E(δ)·n is correlated with the filtered noise in φ); aux-IV is consistent, so its mean error
/// over 24 runs must be below 1 % on every parameter (measured: a few tenths of a per cent, its
/// standard error ≈ 0.25 % on a1, per-run spread ≈ 1.3 %) — the goal "IV < 1 % where LS > 10 %".
fn coloured_noise<T: Real, F: RlsForm>(lag: u64) {
    let s = study::<T, F>(400_000, 0.6, 0.8, 24, lag);
    assert!(s.ls[0] > 0.10, "LS a0 bias {:+.4}", s.ls[0]);
    for j in 0..3 {
        assert!(
            s.iv[j].abs() < 0.01,
            "aux-IV parameter {j}: {:+.4}",
            s.iv[j]
        );
        assert!(
            s.iv[j].abs() < 4.0 * s.iv_se[j] + 1e-3,
            "aux-IV parameter {j}: {:+.4} is not noise (se {:.4})",
            s.iv[j],
            s.iv_se[j]
        );
    }
}

fdi_traits::for_each_real!(coloured_noise_delta, |T| {
    coloured_noise::<T, Delta>(200)
});

#[test]
fn coloured_noise_shift_without_lag() {
    coloured_noise::<f64, Shift>(0)
}

/// White measurement noise: the SVF equation error A(δ)/E(δ)·n is coloured all the same, so LS is
/// biased (≈ +15 % on a1 at σ = 0.35); aux-IV is not (< 1 %).
#[test]
fn white_noise() {
    let s = study::<f64, Delta>(400_000, 0.35, 0.0, 12, 200);
    assert!(s.ls[1] > 0.10, "LS a1 bias {:+.4}", s.ls[1]);
    for j in 0..3 {
        assert!(
            s.iv[j].abs() < 0.01,
            "aux-IV parameter {j}: {:+.4}",
            s.iv[j]
        );
    }
}

/// Noise-free: the data are in the model class, the warm-up's LS is exact, the auxiliary model
/// then simulates the true system and IV keeps θ_true up to the prior's residual pull
/// (P(0)⁻¹θ̂(0) against Σζφᵀ: ~1e-9 here). Asserted: 1e-6 relative in f64; in f32 the rounding of
/// the filters and the kernel (measured ≈ 9e-6) against 1e-4.
fn noise_free<T: Real>() {
    let s = study::<T, Delta>(200_000, 0.0, 0.0, 1, 200);
    let tol = if T::NAME == "f64" { 1e-6 } else { 1e-4 };
    for j in 0..3 {
        assert!(s.iv[j].abs() < tol, "parameter {j}: {:e}", s.iv[j]);
    }
}

fdi_traits::for_each_real!(noise_free_converges_to_the_truth, |T| { noise_free::<T>() });

/// The divergence guard by hand: an auxiliary sample with |x̂| > AUX_BOUND·RMS(y), or a non-finite
/// one, is not used (a least-squares update instead), counted, and makes `auxiliary_theta` ask
/// for a restart; the restart sample (`update`) clears it. θ̂ stays finite throughout.
#[test]
fn a_diverging_auxiliary_model_is_restarted() {
    let mut iv =
        Iv::<f64, Const<3>, Delta>::new(&cfg::<f64>(InstrumentSource::Auxiliary, 5, 0), Const::<3>)
            .unwrap();
    assert!(iv.uses_auxiliary_model() && !iv.uses_excitation());
    let reg = |k: u64| Regression {
        k,
        phi: Vector3::new(0.01 * k as f64, 0.001, 0.002 * (k % 3) as f64),
        y: 1.0 + (k % 2) as f64,
    };
    for k in 0..5 {
        assert!(iv.auxiliary_theta().is_none(), "warm-up at {k}");
        iv.update(&reg(k)).unwrap();
    }
    assert!(iv.auxiliary_theta().is_some());
    let rms = (2.5f64).sqrt(); // y alternates 1, 2
    for (k, x) in [(5, 101.0 * rms * 2.0), (7, f64::NAN), (9, f64::INFINITY)] {
        let bad = Regression {
            k,
            phi: reg(k).phi,
            y: x,
        };
        iv.update_with_instruments(&reg(k), &bad).unwrap();
        assert!(iv.auxiliary_theta().is_none(), "restart asked at {k}");
        iv.update(&reg(k + 1)).unwrap();
        assert!(iv.auxiliary_theta().is_some());
        assert!(iv.theta().iter().all(|t| t.is_finite()));
    }
    assert_eq!(iv.counters().auxiliary_restarts, 3);
    // a bounded simulated output is used
    let good = Regression {
        k: 11,
        phi: reg(11).phi * 0.9,
        y: 1.2,
    };
    iv.update_with_instruments(&reg(11), &good).unwrap();
    assert!(iv.auxiliary_theta().is_some());
    assert_eq!(iv.counters().auxiliary_restarts, 3);
    // reset clears it all
    iv.reset();
    assert!(iv.auxiliary_theta().is_none());
    assert_eq!(iv.counters().auxiliary_restarts, 0);
}

/// A 3-sample warm-up leaves a poor, here unstable, first auxiliary model (noisy data, σ = 0.6,
/// ρ = 0.8): the run stays finite, the divergences are counted and restarted (2 at this seed),
/// and IV still converges (one 100 000-sample run: errors within a few per cent, the per-run
/// spread at this length; asserted 10 %). Noise-free, the same warm-up gives θ_true to 1e-6.
#[test]
fn a_short_warm_up_is_survived() {
    let m = structure::<f64>();
    let (u, y) = data(100_000, 0.6, 0.8, 3);
    let mut a =
        Iv::<f64, Const<3>, Delta>::new(&cfg::<f64>(InstrumentSource::Auxiliary, 3, 0), Const::<3>)
            .unwrap();
    run(&m, &mut a, &u, &y).unwrap();
    let c = a.counters();
    println!("short warm-up: {c:?}, errors {:?}", rel_errors(a.theta()));
    assert!(c.auxiliary_restarts >= 1, "{c:?}");
    for e in rel_errors(a.theta()) {
        assert!(e.abs() < 0.10, "{e}");
    }
    let (u, y) = data(200_000, 0.0, 0.0, 3);
    a.reset();
    run(&m, &mut a, &u, &y).unwrap();
    for e in rel_errors(a.theta()) {
        assert!(e.abs() < 1e-6, "{e}");
    }
}

/// `instruments = auxiliary` needs a warm-up (the first auxiliary model is its estimate).
#[test]
fn auxiliary_needs_a_warm_up() {
    let e =
        Iv::<f64, Const<3>, Delta>::new(&cfg::<f64>(InstrumentSource::Auxiliary, 0, 0), Const::<3>);
    assert!(
        matches!(
            e,
            Err(FdiError::InvalidConfig {
                field: "warmup",
                ..
            })
        ),
        "{e:?}"
    );
}

/// A structure without the auxiliary form: the auxiliary-model IV fails with a typed error
/// naming it, at the first sample it would simulate — never silently.
#[test]
fn a_structure_without_the_auxiliary_form_is_refused() {
    struct Gain(StructureInfo);
    impl ModelStructure for Gain {
        type T = f64;
        type Np = Const<1>;
        type State = ();
        fn info(&self) -> &StructureInfo {
            &self.0
        }
        fn n_params(&self) -> Const<1> {
            Const
        }
        fn init_state(&self) {}
        fn regress(&self, _: &mut (), k: u64, u: f64, y: f64) -> Regression<f64, Const<1>> {
            Regression {
                k,
                phi: Vector1::new(u),
                y,
            }
        }
    }
    let g = Gain(StructureInfo {
        name: "gain",
        theta_names: &["g"],
        model_names: &["g"],
        physical_names: &[],
        warmup: 0,
    });
    let c = IvConfig {
        p0: vec![100.0],
        filters: 1,
        ..cfg::<f64>(InstrumentSource::Auxiliary, 10, 0)
    };
    let mut iv = Iv::<f64, Const<1>, Shift>::new(&c, Const::<1>).unwrap();
    let u: Vec<f64> = (0..50).map(|k| (k % 3) as f64).collect();
    let y: Vec<f64> = u.iter().map(|u| 2.0 * u).collect();
    match run(&g, &mut iv, &u, &y) {
        Err(FdiError::Unsupported {
            what: "auxiliary model",
            reason,
        }) => assert!(reason.contains("`gain`"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // the warm-up ran (10 least-squares updates), then the first auxiliary sample failed
    assert_eq!(iv.counters().updates, 10);
}
