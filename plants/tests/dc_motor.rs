//! The DC motor: analytic responses, faults, the physical map and identification through
//! `DcMotorModel`.

use fdi_plants::dc_motor::{DcMotorRoot, dc_motor_physical_with};
use fdi_plants::excitation::{Prbs, PrbsConfig, Signal};
use fdi_plants::{
    DcMotor, DcMotorConfig, DcMotorModel, DcMotorModelConfig, DcMotorParams, OpenLoop,
    OpenLoopConfig, PhysicalPlant, dc_motor_model, dc_motor_physical,
};
use fdi_traits::{Delta, FaultEvent, FaultSchedule, FaultShape, FdiError, ModelStructure, Plant};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::SeedableRng;

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(1)
}

fn open(faults: FaultSchedule) -> OpenLoop<DcMotor> {
    let m = DcMotor::new(DcMotorConfig {
        faults,
        ..Default::default()
    })
    .unwrap();
    OpenLoop::new(m, OpenLoopConfig::default()).unwrap()
}

/// Poles of s² + a1 s + a0 by the quadratic formula (distinct, real for the default motor).
fn poles(p: &DcMotorParams) -> (f64, f64) {
    let d = (p.a1() * p.a1() - 4.0 * p.a0()).sqrt();
    ((-p.a1() + d) / 2.0, (-p.a1() - d) / 2.0)
}

#[test]
fn coefficients_and_poles_by_hand() {
    let p = DcMotorParams::default();
    // a1 = 1e-4/1e-4 + 2/5e-3 = 401, a0 = (2·1e-4 + 0.05²)/(5e-3·1e-4) = 5400, b0 = 0.05/5e-7 = 1e5
    assert!((p.a1() - 401.0).abs() < 1e-12);
    assert!((p.a0() - 5400.0).abs() < 1e-9);
    assert!((p.b0() - 1e5).abs() < 1e-7);
    let (p1, p2) = poles(&p);
    assert!((p1 + 13.95174887).abs() < 1e-7 && (p2 + 387.04825113).abs() < 1e-7); // numpy.roots
    let m = DcMotor::new(DcMotorConfig::default()).unwrap();
    let mut got: Vec<f64> = m
        .linearise(&[1.0, 1.0])
        .unwrap()
        .poles()
        .iter()
        .map(|c| c.re)
        .collect();
    got.sort_by(f64::total_cmp);
    assert!((got[0] - p2).abs() < 1e-10 * p2.abs() && (got[1] - p1).abs() < 1e-10 * p1.abs());
}

#[test]
fn analytic_step_response() {
    // v = V from t = 0: ω(t) = V·(b0/a0)·(1 + (p2 e^{p1 t} − p1 e^{p2 t})/(p1 − p2)),
    // ω'(t) = V·(b0/a0)·p1 p2 (e^{p1 t} − e^{p2 t})/(p1 − p2), i = (J ω' + b ω)/K.
    let p = DcMotorParams::default();
    let (p1, p2) = poles(&p);
    let v = 3.0;
    let g = v * p.b0() / p.a0();
    let mut ol = open(FaultSchedule::none());
    let dt = ol.dt();
    let mut r = rng();
    let mut y = [0.0; 3];
    for k in 0..5000u64 {
        ol.step(k, &[v], &mut y, &mut r).unwrap();
        let t = k as f64 * dt;
        let w = g * (1.0 + (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p1 - p2));
        let wd = g * p1 * p2 * ((p1 * t).exp() - (p2 * t).exp()) / (p1 - p2);
        let i = (p.j * wd + p.b * w) / p.k;
        assert!((y[1] - w).abs() <= 1e-11 * g, "ω at {k}: {} vs {w}", y[1]);
        assert!(
            (y[2] - i).abs() <= 1e-11 * v / p.r,
            "i at {k}: {} vs {i}",
            y[2]
        );
        assert_eq!(y[0], y[1]); // σ = 0
    }
    // settled at the DC gain after 0.5 s (slow pole 13.95 s⁻¹: e^{−7} ≈ 1e-3 left)
    assert!((y[1] - v * p.dc_gain()).abs() < 1.5e-3 * v * p.dc_gain());
}

#[test]
fn load_torque_steady_state() {
    // ω_ss = (K v − R τ_L)/(R b + K²)
    let p = DcMotorParams::default();
    let mut ol = open(FaultSchedule::none());
    let mut r = rng();
    let mut y = [0.0; 3];
    for k in 0..40_000u64 {
        ol.step(k, &[2.0, 1e-3], &mut y, &mut r).unwrap();
    }
    let want = (p.k * 2.0 - p.r * 1e-3) / (p.r * p.b + p.k * p.k);
    assert!(
        (y[1] - want).abs() < 1e-9 * want.abs(),
        "{} vs {want}",
        y[1]
    );
}

#[test]
fn faults_in_r_and_b_take_effect_at_the_onset_and_change_the_steady_state() {
    let p = DcMotorParams::default();
    for (name, f) in [("R", 1.5), ("b", 3.0)] {
        let s = FaultSchedule::new(vec![FaultEvent::parameter(name, f, 0.01, FaultShape::Step)]);
        let kf = 100usize; // round(0.01 / 1e-4)
        let mut a = open(FaultSchedule::none());
        let mut b = open(s);
        let (mut ra, mut rb) = (rng(), rng());
        let (mut ya, mut yb) = ([0.0; 3], [0.0; 3]);
        for k in 0..60_000u64 {
            a.step(k, &[1.0], &mut ya, &mut ra).unwrap();
            b.step(k, &[1.0], &mut yb, &mut rb).unwrap();
            if k as usize <= kf {
                assert_eq!(ya, yb, "{name}: k = {k}");
            } else if k as usize == kf + 1 {
                assert_ne!(ya, yb, "{name}: no effect at k_f + 1");
            }
        }
        let (r, bb) = if name == "R" {
            (f * p.r, p.b)
        } else {
            (p.r, f * p.b)
        };
        let want = p.k / (r * bb + p.k * p.k);
        assert!(
            (yb[1] - want).abs() < 1e-9 * want,
            "{name}: {} vs {want}",
            yb[1]
        );
    }
    // an unknown name is refused at construction
    let bad = FaultSchedule::new(vec![FaultEvent::parameter(
        "L0",
        2.0,
        0.0,
        FaultShape::Step,
    )]);
    assert!(matches!(
        DcMotor::new(DcMotorConfig {
            faults: bad,
            ..Default::default()
        }),
        Err(FdiError::InvalidConfig {
            field: "fault.parameter",
            ..
        })
    ));
}

#[test]
fn open_loop_accepts_the_stable_motor() {
    let ol = open(FaultSchedule::none());
    assert_eq!(ol.output_names(), ["w_meas", "w", "i"]);
    assert_eq!(ol.n_inputs(), 2);
    assert_eq!(ol.n_outputs(), 3);
}

#[test]
fn physical_map_recovers_both_root_choices() {
    // ordinary motor: R/L = 400 > b/J = 1
    let p = DcMotorParams::default();
    let [r, l, b] = dc_motor_physical(p.a0(), p.a1(), p.b0(), p.k, p.j).unwrap();
    assert!((r - p.r).abs() < 1e-12 * p.r);
    assert!((l - p.l).abs() < 1e-14);
    assert!((b - p.b).abs() < 1e-9 * p.b);
    // a motor with a slow armature: R/L = 10 < b/J = 50 — needs MechanicalFaster
    let q = DcMotorParams {
        r: 1.0,
        l: 0.1,
        j: 0.01,
        b: 0.5,
        k: 0.05,
    };
    let [r, l, b] = dc_motor_physical_with(
        q.a0(),
        q.a1(),
        q.b0(),
        q.k,
        q.j,
        DcMotorRoot::MechanicalFaster,
    )
    .unwrap();
    assert!((r - q.r).abs() < 1e-12 && (l - q.l).abs() < 1e-14 && (b - q.b).abs() < 1e-12);
    // the default choice gives the other, swapped, solution: same a0, a1, b0
    let [r2, l2, b2] = dc_motor_physical(q.a0(), q.a1(), q.b0(), q.k, q.j).unwrap();
    let swapped = DcMotorParams {
        r: r2,
        l: l2,
        b: b2,
        ..q
    };
    assert!((swapped.a1() - q.a1()).abs() < 1e-12 * q.a1());
    assert!((swapped.a0() - q.a0()).abs() < 1e-12 * q.a0());
    assert!((r2 / l2 - 50.0).abs() < 1e-9 && (b2 / q.j - 10.0).abs() < 1e-9);
}

#[test]
fn physical_map_errors() {
    let p = DcMotorParams::default();
    let num = |r: Result<[f64; 3], FdiError>| matches!(r, Err(FdiError::Numerical { .. }));
    assert!(num(dc_motor_physical(p.a0(), p.a1(), -1.0, p.k, p.j))); // b0 ≤ 0
    assert!(num(dc_motor_physical(p.a0(), -1.0, p.b0(), p.k, p.j))); // a1 ≤ 0
    assert!(num(dc_motor_physical(1.0, p.a1(), p.b0(), p.k, p.j))); // a0 − K b0 < 0
    assert!(num(dc_motor_physical(1e6, 10.0, p.b0(), p.k, p.j))); // complex rates
    assert!(num(dc_motor_physical(f64::NAN, p.a1(), p.b0(), p.k, p.j)));
    assert!(matches!(
        dc_motor_physical(p.a0(), p.a1(), p.b0(), 0.0, p.j),
        Err(FdiError::InvalidConfig { field: "k", .. })
    ));
    assert!(matches!(
        dc_motor_physical(p.a0(), p.a1(), p.b0(), p.k, -1.0),
        Err(FdiError::InvalidConfig { field: "j", .. })
    ));
    let m: DcMotorModel<f64, Delta> = dc_motor_model(DcMotorModelConfig::default()).unwrap();
    let mut out = [0.0; 2];
    assert!(matches!(
        m.physical(&Vector3::new(0.0, 0.0, 1.0), &mut out),
        Err(FdiError::DimensionMismatch { .. })
    ));
}

/// Batch least squares of the regressions of one run (noise-free), returns [R, L, b].
fn identify(ol: &mut OpenLoop<DcMotor>, k0: u64, n: u64) -> [f64; 3] {
    let model: DcMotorModel<f64, Delta> = dc_motor_model(DcMotorModelConfig::default()).unwrap();
    let mut st = model.init_state();
    let mut prbs = Prbs::new(
        &PrbsConfig {
            amplitude: 1.0,
            chip_period: 2e-3,
        },
        1e-4,
    )
    .unwrap();
    let mut r = rng();
    let mut y = [0.0; 3];
    let mut rows = Vec::new();
    let mut target = Vec::new();
    for k in 0..k0 + n {
        let v = prbs.value(k);
        ol.step(k, &[v], &mut y, &mut r).unwrap();
        let reg = model.regress(&mut st, k, v, y[0]);
        if k >= k0 {
            rows.extend(reg.phi.iter().copied());
            target.push(reg.y);
        }
    }
    let phi = DMatrix::from_row_slice(target.len(), 3, &rows);
    let theta = phi
        .svd(true, true)
        .solve(&DVector::from_vec(target), 1e-300)
        .unwrap();
    let mut out = [0.0; 3];
    model
        .physical(&Vector3::new(theta[0], theta[1], theta[2]), &mut out)
        .unwrap();
    out
}

#[test]
fn identification_recovers_r_l_b_and_the_fault_ratio() {
    let p = DcMotorParams::default();
    let est = identify(&mut open(FaultSchedule::none()), 2000, 20_000);
    eprintln!("nominal estimates R, L, b = {est:?}");
    // O(dt) structural bias of the B(δ) = b0 model (SPEC 1): measured 0.5 % on R, < 0.1 % on L
    // and b at dt = 0.1 ms (ω_n·dt ≈ 0.007).
    assert!((est[0] / p.r - 1.0).abs() < 0.02, "R̂ = {}", est[0]);
    assert!((est[1] / p.l - 1.0).abs() < 0.01, "L̂ = {}", est[1]);
    assert!((est[2] / p.b - 1.0).abs() < 0.02, "b̂ = {}", est[2]);
    // R × 1.5 from the start: the ratio to the fault-free estimate is the fault size.
    let s = FaultSchedule::new(vec![FaultEvent::parameter("R", 1.5, 0.0, FaultShape::Step)]);
    let faulty = identify(&mut open(s), 2000, 20_000);
    let ratio = faulty[0] / est[0];
    eprintln!("R × 1.5: estimates {faulty:?}, ratio {ratio}");
    assert!((ratio - 1.5).abs() < 0.01, "R ratio {ratio}");
    assert!((faulty[1] / est[1] - 1.0).abs() < 0.01, "L must not move");
    assert!((faulty[2] / est[2] - 1.0).abs() < 0.01, "b must not move");
}
