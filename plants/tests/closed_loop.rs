//! The reference loop: stability for every variant, fault case and sampling period; agreement with an
//! independent Python loop; fault onset; determinism; sensor faults.

use fdi_plants::closed_loop::{CURRENT, N_OUTPUTS, U, Y_MEAS, Y_TRUE};
use fdi_plants::excitation::{Prbs, PrbsConfig, Signal};
use fdi_plants::{
    ClosedLoop, ClosedLoopConfig, ClosedLoopLinear, Mlv, MlvConfig, MlvVariant, OpenLoop,
    OpenLoopConfig, PhysicalPlant, PidConfig, PidController,
};
use fdi_traits::{FaultEvent, FaultKind, FaultSchedule, FaultShape, FdiError, Plant};
use nalgebra::DVector;
use rand::SeedableRng;

const VARIANTS: [MlvVariant; 3] = [
    MlvVariant::Paper,
    MlvVariant::Linearised,
    MlvVariant::Nonlinear,
];

fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

fn variant(name: &str) -> MlvVariant {
    match name {
        "paper" => MlvVariant::Paper,
        "linearised" => MlvVariant::Linearised,
        _ => MlvVariant::Nonlinear,
    }
}

fn faults(f_r: f64, f_l: f64, onset: f64) -> FaultSchedule {
    let mut ev = Vec::new();
    if f_r != 1.0 {
        ev.push(FaultEvent::parameter("R", f_r, onset, FaultShape::Step));
    }
    if f_l != 1.0 {
        ev.push(FaultEvent::parameter("L0", f_l, onset, FaultShape::Step));
    }
    FaultSchedule::new(ev)
}

fn closed(v: MlvVariant, dt: f64, faults: FaultSchedule, noise: f64) -> ClosedLoop<Mlv> {
    let mlv = Mlv::new(MlvConfig {
        variant: v,
        dt,
        faults,
        ..Default::default()
    })
    .unwrap();
    ClosedLoop::new(
        mlv,
        ClosedLoopConfig {
            noise_std: noise,
            ..Default::default()
        },
    )
    .unwrap()
}

fn prbs(dt: f64) -> Prbs {
    Prbs::new(&PrbsConfig::default(), dt).unwrap()
}

#[test]
fn controller_update_order_by_hand() {
    let dt = 1e-4;
    let cfg = PidConfig::default();
    let mut c = PidController::new(&cfg, dt).unwrap();
    let (c1, c2) = (0.5e-3 / 0.6e-3, 300.0 / 0.6e-3);
    // k = 0: y = 2e-6, Δi = 0.1, w = 1. y(−1) = 0, I(0) = 0, D(−1) = 0.
    let d0 = c2 * 2e-6;
    let want = 6e4 * 2e-6 + 0.0 + d0 - 20.0 * 0.1 + 1.0;
    assert!((c.update(2e-6, 0.1, 1.0) - want).abs() < 1e-14);
    // k = 1: y = −1e-6, I(1) = dt·2e-6, D(1) = c1·D(0) + c2·(−3e-6).
    let d1 = c1 * d0 + c2 * (-1e-6 - 2e-6);
    let i1 = dt * 2e-6;
    let want = 6e4 * -1e-6 + 6e5 * i1 + d1 - 20.0 * 0.0 + 0.0;
    assert!((c.update(-1e-6, 0.0, 0.0) - want).abs() < 1e-15);
    let s = c.state();
    assert!((s[0] - (i1 + dt * -1e-6)).abs() < 1e-22);
    assert!((s[1] - d1).abs() < 1e-15 && s[2] == -1e-6);
    c.reset();
    assert_eq!(c.state(), [0.0; 3]);
}

#[test]
fn spectral_radius_below_one_for_every_case_and_matches_scipy() {
    let data: serde_json::Value =
        serde_json::from_str(include_str!("data/mlv_reference.json")).unwrap();
    let cases = data["closed_loop"].as_array().unwrap();
    assert_eq!(cases.len(), 3 * 4 * 4);
    for c in cases {
        let v = variant(c["variant"].as_str().unwrap());
        let f = [c["fR"].as_f64().unwrap(), c["fL"].as_f64().unwrap()];
        let dt = c["dt"].as_f64().unwrap();
        let want = c["spectral_radius"].as_f64().unwrap();
        let mlv = Mlv::new(MlvConfig {
            variant: v,
            dt,
            ..Default::default()
        })
        .unwrap();
        let cl =
            ClosedLoopLinear::new(&mlv.linearise(&f).unwrap(), &PidConfig::default(), dt).unwrap();
        let rho = cl.spectral_radius();
        eprintln!(
            "{:>10} fR={} fL={} dt={dt:.1e}: rho = {rho:.6}",
            v.as_str(),
            f[0],
            f[1]
        );
        assert!(rho < 1.0, "{v:?} {f:?} dt={dt}: spectral radius {rho}");
        assert!(
            (rho - want).abs() < 1e-9,
            "{v:?} {f:?} dt={dt}: {rho} vs scipy {want}"
        );
    }
}

/// A 3 s run: PRBS ±1 V, σ = 1 µm, the fault (if any) at 1.5 s; returns the peak |Δz| before the
/// fault, overall, and over the last 0.5 s. Panics on a non-finite output or a simulation error.
fn three_second_run(v: MlvVariant, v0_tracks: bool, f: (f64, f64), dt: f64) -> [f64; 3] {
    let mlv = Mlv::new(MlvConfig {
        variant: v,
        dt,
        v0_tracks,
        faults: faults(f.0, f.1, 1.5),
        ..Default::default()
    })
    .unwrap();
    let mut cl = ClosedLoop::new(mlv, ClosedLoopConfig::default()).unwrap();
    let mut w = prbs(dt);
    let mut r = rng(3);
    let mut y = [0.0; N_OUTPUTS];
    let n = (3.0 / dt).round() as u64;
    let mut peaks = [0.0f64; 3];
    for k in 0..n {
        cl.step(k, &[w.value(k)], &mut y, &mut r).unwrap();
        assert!(y.iter().all(|x| x.is_finite()), "{v:?} {f:?} dt={dt} k={k}");
        let a = y[Y_TRUE].abs();
        let t = k as f64 * dt;
        if t < 1.5 {
            peaks[0] = peaks[0].max(a);
        }
        peaks[1] = peaks[1].max(a);
        if t >= 2.5 {
            peaks[2] = peaks[2].max(a);
        }
    }
    peaks
}

#[test]
fn three_second_runs_stay_bounded_for_every_case() {
    // Bounded: finite, |Δz| < 100 µm (7 % of z0) throughout, and the last 0.5 s no larger than 3×
    // the pre-fault peak (the loop has settled back to its excitation response). For `Nonlinear`
    // both v0 options; with v0 nominal an R fault also injects a −(R' − R) i0 = −12.6 V step, whose
    // transient is far larger (measured 0.66–0.81 mm, about half of z0 — the gap stays open and the
    // loop recovers): there the bound is |Δz| < 0.9·z0.
    let z0 = 1.5e-3;
    for v in VARIANTS {
        for tracks in [false, true] {
            if tracks && v != MlvVariant::Nonlinear {
                continue;
            }
            for f in [(1.0, 1.0), (1.9, 1.0), (1.0, 1.9), (1.9, 1.9)] {
                for dt in [1e-4, 5e-4, 1e-3, 2e-3] {
                    let [pre, all, end] = three_second_run(v, tracks, f, dt);
                    eprintln!(
                        "{v:?} v0_tracks={tracks} fR={} fL={} dt={dt}: peak |Δz| before the fault {pre:.3e}, overall {all:.3e}, last 0.5 s {end:.3e}",
                        f.0, f.1
                    );
                    let voltage_step = v == MlvVariant::Nonlinear && !tracks && f.0 != 1.0;
                    let bound = if voltage_step { 0.9 * z0 } else { 1e-4 };
                    assert!(all < bound, "{v:?} {tracks} {f:?} dt={dt}: peak {all:e}");
                    assert!(
                        end < 3.0 * pre,
                        "{v:?} {tracks} {f:?} dt={dt}: {end:e} vs {pre:e}"
                    );
                }
            }
        }
    }
}

#[test]
fn closed_loop_run_matches_the_independent_python_loop() {
    let data: serde_json::Value =
        serde_json::from_str(include_str!("data/mlv_reference.json")).unwrap();
    let t = &data["trajectory"];
    let dt = t["dt"].as_f64().unwrap();
    let kf = t["fault_sample"].as_u64().unwrap();
    let dz: Vec<f64> = t["dz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let dv: Vec<f64> = t["dv"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let onset = kf as f64 * dt;
    let mut cl = closed(MlvVariant::Paper, dt, faults(1.9, 1.9, onset), 0.0);
    let mut w = prbs(dt);
    let mut r = rng(0);
    let mut y = [0.0; N_OUTPUTS];
    let zs = dz.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let vs = dv.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    for k in 0..dz.len() {
        cl.step(k as u64, &[w.value(k as u64)], &mut y, &mut r)
            .unwrap();
        assert!(
            (y[Y_TRUE] - dz[k]).abs() < 1e-9 * zs,
            "Δz at {k}: {} vs {}",
            y[Y_TRUE],
            dz[k]
        );
        assert!(
            (y[U] - dv[k]).abs() < 1e-9 * vs,
            "Δv at {k}: {} vs {}",
            y[U],
            dv[k]
        );
        assert_eq!(y[Y_MEAS], y[Y_TRUE]); // σ = 0
    }
}

#[test]
fn simulation_equals_the_augmented_linear_system() {
    // Linear variants, noise-free: ClosedLoop and ξ(k+1) = A_cl ξ + b_w w agree to rounding.
    for v in [MlvVariant::Paper, MlvVariant::Linearised] {
        let dt = 5e-4;
        let mut cl = closed(v, dt, FaultSchedule::none(), 0.0);
        let lin = cl.linear(&[1.0, 1.0]).unwrap();
        let mut xi = DVector::<f64>::zeros(6);
        let mut w = prbs(dt);
        let mut r = rng(0);
        let mut y = [0.0; N_OUTPUTS];
        let mut scale: f64 = 0.0;
        for k in 0..2000u64 {
            let wk = w.value(k);
            cl.step(k, &[wk], &mut y, &mut r).unwrap();
            scale = scale.max(xi[0].abs());
            assert!(
                (y[Y_TRUE] - xi[0]).abs() <= 1e-11 * scale.max(1e-12),
                "{v:?} k={k}"
            );
            assert!((y[CURRENT] - xi[2]).abs() <= 1e-11 * 1e3 * scale.max(1e-12));
            xi = &lin.a * &xi + &lin.b_w * wk;
        }
    }
}

#[test]
fn fault_onset_takes_effect_exactly_at_the_onset_sample() {
    // onset 1.6 ms at dt = 0.1 ms: k_f = round(16.000000000000004) = 16. Outputs at k ≤ k_f are those of the
    // fault-free run, bit for bit; the step from k_f to k_f + 1 is the first faulty one.
    let dt = 1e-4;
    let kf = 16usize;
    for v in VARIANTS {
        for (f_r, f_l) in [(1.9, 1.0), (1.0, 1.9), (1.9, 1.9)] {
            let run = |s: FaultSchedule| {
                let mut cl = closed(v, dt, s, 1e-6);
                let mut w = prbs(dt);
                let mut r = rng(11);
                let mut out = Vec::new();
                let mut y = [0.0; N_OUTPUTS];
                for k in 0..40u64 {
                    cl.step(k, &[w.value(k)], &mut y, &mut r).unwrap();
                    out.push(y);
                }
                out
            };
            let a = run(FaultSchedule::none());
            let b = run(faults(f_r, f_l, 1.6e-3));
            for k in 0..=kf {
                for j in 0..N_OUTPUTS {
                    assert_eq!(a[k][j].to_bits(), b[k][j].to_bits(), "{v:?} k={k} j={j}");
                }
            }
            assert!(
                (0..N_OUTPUTS).any(|j| a[kf + 1][j] != b[kf + 1][j]),
                "{v:?} fR={f_r} fL={f_l}: no effect at k_f + 1"
            );
        }
    }
}

#[test]
fn ramp_fault_recomputes_the_discretisation_per_sample() {
    // The plant with a ramp must equal a manual loop that discretises at every sample's factors.
    let dt = 1e-4;
    let s = FaultSchedule::new(vec![
        FaultEvent::parameter("R", 1.9, 0.002, FaultShape::Ramp { duration: 0.003 }),
        FaultEvent::parameter("L0", 1.5, 0.003, FaultShape::Step),
    ]);
    let mut m = Mlv::new(MlvConfig {
        variant: MlvVariant::Linearised,
        dt,
        faults: s.clone(),
        ..Default::default()
    })
    .unwrap();
    let reference = m.clone();
    let mut x = nalgebra::Vector3::<f64>::zeros();
    let mut r = rng(0);
    let mut y = [0.0; 2];
    for k in 0..80u64 {
        let u = [((k % 5) as f64) - 2.0, 0.0];
        let f = [
            s.parameter_factor("R", k, dt),
            s.parameter_factor("L0", k, dt),
        ];
        assert_eq!(m.factors_at(k), f);
        m.output(&mut y);
        assert_eq!(y[0].to_bits(), x[0].to_bits(), "k={k}");
        m.advance(k, &u, &mut r).unwrap();
        x = reference
            .discrete(f)
            .unwrap()
            .step(&x, &nalgebra::Vector2::new(u[0], u[1]));
    }
}

#[test]
fn same_seed_same_output_bit_for_bit() {
    for v in VARIANTS {
        let s = faults(1.9, 1.9, 0.1);
        let run = |seed: u64, cl: &mut ClosedLoop<Mlv>| {
            let mut w = prbs(1e-4);
            let mut r = rng(seed);
            let mut y = [0.0; N_OUTPUTS];
            let mut out = Vec::with_capacity(3000 * N_OUTPUTS);
            for k in 0..3000u64 {
                cl.step(k, &[w.value(k)], &mut y, &mut r).unwrap();
                out.extend(y.iter().map(|x| x.to_bits()));
            }
            out
        };
        let mut c1 = closed(v, 1e-4, s.clone(), 1e-6);
        let mut c2 = closed(v, 1e-4, s.clone(), 1e-6);
        let a = run(5, &mut c1);
        assert_eq!(a, run(5, &mut c2), "{v:?}: two plants, same seed");
        c1.reset();
        assert_eq!(a, run(5, &mut c1), "{v:?}: after reset");
        assert_ne!(a, run(6, &mut c2), "{v:?}: another seed must differ");
    }
}

#[test]
fn sensor_faults_act_on_the_measurement_only() {
    let dt = 1e-4;
    let ev = |kind: FaultKind, onset: f64, shape: FaultShape| FaultEvent { kind, onset, shape };
    let run = |events: Vec<FaultEvent>| {
        let mut cl = closed(MlvVariant::Paper, dt, FaultSchedule::new(events), 1e-6);
        let mut w = prbs(dt);
        let mut r = rng(9);
        let mut y = [0.0; N_OUTPUTS];
        let mut out = Vec::new();
        for k in 0..600u64 {
            cl.step(k, &[w.value(k)], &mut y, &mut r).unwrap();
            out.push(y);
        }
        out
    };
    let base = run(vec![]);
    // bias 5 µm from sample 200: measured = base-run measured + 5 µm only until the loop reacts; at
    // the onset sample itself the plant is unchanged, so y_meas(200) = base(200) + bias exactly.
    let bias = run(vec![ev(
        FaultKind::SensorBias { value: 5e-6 },
        0.02,
        FaultShape::Step,
    )]);
    assert_eq!(bias[199], base[199]);
    assert_eq!(bias[200][Y_MEAS], base[200][Y_MEAS] + 5e-6);
    assert_eq!(bias[200][Y_TRUE], base[200][Y_TRUE]);
    // the loop regulates the *measured* gap: the true gap moves to −bias on average at the end
    let tail: f64 = bias[500..].iter().map(|y| y[Y_TRUE]).sum::<f64>() / 100.0;
    assert!(tail < -2e-6, "true gap should follow −bias, mean {tail:e}");
    // drift: rate·(k − k_f)·dt on top, exactly at the first samples
    let drift = run(vec![ev(
        FaultKind::SensorDrift { rate: 1e-3 },
        0.02,
        FaultShape::Step,
    )]);
    assert_eq!(drift[200][Y_MEAS], base[200][Y_MEAS]);
    assert_eq!(drift[201][Y_MEAS], base[201][Y_MEAS] + 1e-3 * dt);
    // stuck-at: frozen at the last value before the onset
    let stuck = run(vec![ev(FaultKind::SensorStuck, 0.02, FaultShape::Step)]);
    for k in 200..600 {
        assert_eq!(stuck[k][Y_MEAS], base[199][Y_MEAS]);
    }
    // dropout for 5 ms: NaN reported, the controller holds the last good value (finite Δv),
    // and the loop survives.
    let drop = run(vec![ev(
        FaultKind::SensorDropout,
        0.02,
        FaultShape::Intermittent {
            on: 0.005,
            off: 1.0,
        },
    )]);
    for k in 200..250 {
        assert!(drop[k][Y_MEAS].is_nan(), "k={k}");
        assert!(drop[k][U].is_finite() && drop[k][Y_TRUE].is_finite());
    }
    assert!(drop[250][Y_MEAS].is_finite());
    assert!(drop[599][Y_TRUE].abs() < 1e-4);
    // During the dropout the controller sees y(199) constantly, so D decays and I ramps: check
    // sample 200 by hand from the base run's controller inputs.
    assert_eq!(drop[200][CURRENT], base[200][CURRENT]);
}

#[test]
fn v0_tracking_decides_the_steady_voltage_after_an_r_fault() {
    // Nonlinear, R × 1.9 at 0.2 s, no noise or excitation: integral action brings the gap back to z0,
    // so the current returns to i0 and the steady Δv is R' i0 − v0: (1.9 − 1)·7·2 = 12.6 V with v0
    // nominal, 0 with v0 tracking.
    for (tracks, want) in [(false, 12.6), (true, 0.0)] {
        let mlv = Mlv::new(MlvConfig {
            variant: MlvVariant::Nonlinear,
            faults: faults(1.9, 1.0, 0.2),
            v0_tracks: tracks,
            ..Default::default()
        })
        .unwrap();
        let mut cl = ClosedLoop::new(
            mlv,
            ClosedLoopConfig {
                noise_std: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let mut r = rng(0);
        let mut y = [0.0; N_OUTPUTS];
        for k in 0..30_000u64 {
            cl.step(k, &[0.0], &mut y, &mut r).unwrap();
        }
        assert!(
            (y[U] - want).abs() < 1e-6,
            "v0_tracks={tracks}: Δv = {}",
            y[U]
        );
        assert!(y[Y_TRUE].abs() < 1e-12 && y[CURRENT].abs() < 1e-9);
    }
}

#[test]
fn open_loop_is_refused_for_the_unstable_mlv() {
    for v in VARIANTS {
        let mlv = Mlv::new(MlvConfig {
            variant: v,
            ..Default::default()
        })
        .unwrap();
        match OpenLoop::new(mlv.clone(), OpenLoopConfig::default()) {
            Err(FdiError::Unstable { what, reason }) => {
                assert_eq!(what, "open-loop plant");
                assert!(reason.contains("ClosedLoop") && reason.contains("allow_unstable"));
            }
            other => panic!("{v:?}: expected Unstable, got {other:?}"),
        }
        let mut ol = OpenLoop::new(
            mlv,
            OpenLoopConfig {
                allow_unstable: true,
                noise_std: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        // …and then it really diverges: e^{100 s⁻¹ · 0.1 s} ≈ 2e4 growth of a 1 mV step response.
        let mut r = rng(0);
        let mut y = [0.0; 3];
        let mut last = 0.0;
        for k in 0..1000u64 {
            if ol.step(k, &[-1e-3], &mut y, &mut r).is_err() {
                break; // the nonlinear gap may close (Diverged): also a divergence
            }
            last = y[1];
        }
        assert!(f64::abs(last) > 1e-5, "{v:?}: {last}");
        assert_eq!(ol.output_names(), ["dz_meas", "dz", "di"]);
    }
}

#[test]
fn unstable_closed_loop_is_refused() {
    // Without derivative action and with a tiny Kp the loop cannot stabilise the MLV.
    let mlv = Mlv::new(MlvConfig::default()).unwrap();
    let cfg = ClosedLoopConfig {
        controller: PidConfig {
            kp: 1.0,
            ki: 0.0,
            kd: 0.0,
            tau: 0.0,
            kc: 0.0,
        },
        ..Default::default()
    };
    assert!(matches!(
        ClosedLoop::new(mlv.clone(), cfg.clone()),
        Err(FdiError::Unstable {
            what: "closed loop",
            ..
        })
    ));
    assert!(
        ClosedLoop::new(
            mlv,
            ClosedLoopConfig {
                allow_unstable: true,
                ..cfg
            }
        )
        .is_ok()
    );
}

#[test]
fn loop_inputs_and_outputs() {
    let mut cl = closed(MlvVariant::Linearised, 1e-4, FaultSchedule::none(), 0.0);
    assert_eq!(cl.n_inputs(), 2);
    assert_eq!(cl.n_outputs(), 4);
    assert_eq!(cl.output_names(), ["dz_meas", "dv", "di", "dz"]);
    let mut r = rng(0);
    let mut y = [0.0; 4];
    // [w] and [w, f_d] are both accepted; a disturbance force moves the gap
    let mut with_fd = cl.clone();
    for k in 0..50 {
        cl.step(k, &[0.0], &mut y, &mut r).unwrap();
    }
    assert_eq!(y[Y_TRUE], 0.0);
    for k in 0..50 {
        with_fd.step(k, &[0.0, 1.0], &mut y, &mut r).unwrap();
    }
    assert!(y[Y_TRUE] > 0.0, "a positive force increases the gap");
    assert!(matches!(
        cl.step(50, &[], &mut y, &mut r),
        Err(FdiError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        cl.step(50, &[0.0; 3], &mut y, &mut r),
        Err(FdiError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        cl.step(50, &[0.0], &mut [0.0; 3], &mut r),
        Err(FdiError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        cl.step(50, &[f64::NAN], &mut y, &mut r),
        Err(FdiError::NonFinite { step: 50, .. })
    ));
}

#[test]
fn loop_types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<ClosedLoop<Mlv>>();
    check::<OpenLoop<fdi_plants::DcMotor>>();
    check::<Mlv>();
    check::<Prbs>();
    let _boxed: Box<dyn Plant> =
        Box::new(closed(MlvVariant::Paper, 1e-4, FaultSchedule::none(), 0.0));
}

/// nalgebra's uncapped Schur iteration spun forever on the loop of k_z = 1e20 (issue 12); the
/// capped eigenvalues return within a bounded number of iterations, as a value or a typed error.
#[test]
fn extreme_constants_end_the_stability_check_with_a_typed_result() {
    use fdi_plants::MlvParams;
    let t0 = std::time::Instant::now();
    for (kz, m) in [(1e20, 3.0), (1e300, 3.0), (58000.0, 1e-300)] {
        let mlv = Mlv::new(MlvConfig {
            params: MlvParams {
                kz,
                m,
                ..MlvParams::default()
            },
            ..MlvConfig::default()
        });
        let Ok(mlv) = mlv else { continue };
        match ClosedLoop::new(mlv, ClosedLoopConfig::default()) {
            Ok(_) => panic!("k_z = {kz}, m = {m}: a loop this stiff cannot be stable at 0.1 ms"),
            Err(FdiError::Unstable { .. } | FdiError::Numerical { .. }) => {}
            Err(e) => panic!("k_z = {kz}, m = {m}: unexpected {e}"),
        }
    }
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(5),
        "{:?}",
        t0.elapsed()
    );
    // A non-finite matrix is refused before any iteration.
    let a = nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
    assert!(matches!(
        fdi_plants::plant::eigenvalues(&a),
        Err(FdiError::Numerical { .. })
    ));
    // By hand: [[0, 1], [−2, −3]] has eigenvalues −1 and −2.
    let a = nalgebra::DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -3.0]);
    let mut ev: Vec<f64> = fdi_plants::plant::eigenvalues(&a)
        .unwrap()
        .iter()
        .map(|z| z.re)
        .collect();
    ev.sort_by(f64::total_cmp);
    assert!(
        (ev[0] + 2.0).abs() < 1e-12 && (ev[1] + 1.0).abs() < 1e-12,
        "{ev:?}"
    );
}
