//! The lock-step form of the closed loop ([`Plant::lanes`]): lane by lane, bit for bit, what each
//! loop's own `step` gives — with every lane its own faults (parameter steps, ramps and intermittent
//! faults, sensor faults incl. dropout and stuck-at), its own noise path (white, ARMA, variance
//! drift, ADC) and its own generator — and the same errors; and the one ZOH kernel equal to
//! nalgebra's `Φx + Γu` to the bit.

use fdi_plants::excitation::{Prbs, PrbsConfig, Signal};
use fdi_plants::lti::{DiscreteLti, lti_step};
use fdi_plants::noise::{Adc, DriftShape, VarianceDrift};
use fdi_plants::{
    ClosedLoop, ClosedLoopConfig, DcMotor, DcMotorConfig, Mlv, MlvConfig, MlvVariant, NoiseModel,
    PidConfig,
};
use fdi_traits::{FaultEvent, FaultKind, FaultSchedule, FaultShape, FdiError, Plant};
use nalgebra::{SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn schedule(lane: usize) -> FaultSchedule {
    let ev = |kind: FaultKind, onset: f64, shape: FaultShape| FaultEvent { kind, onset, shape };
    FaultSchedule::new(match lane % 5 {
        0 => vec![],
        1 => vec![
            FaultEvent::parameter("R", 1.9, 0.05, FaultShape::Step),
            FaultEvent::parameter("L0", 1.5, 0.08, FaultShape::Ramp { duration: 0.02 }),
        ],
        2 => vec![
            FaultEvent::parameter(
                "L0",
                1.9,
                0.03,
                FaultShape::Intermittent {
                    on: 0.01,
                    off: 0.007,
                },
            ),
            ev(FaultKind::SensorDropout, 0.06, FaultShape::Step),
        ],
        3 => vec![
            ev(
                FaultKind::SensorStuck,
                0.04,
                FaultShape::Intermittent {
                    on: 0.005,
                    off: 0.01,
                },
            ),
            ev(
                FaultKind::SensorBias { value: 2e-6 },
                0.02,
                FaultShape::Step,
            ),
            ev(
                FaultKind::SensorDrift { rate: 1e-4 },
                0.07,
                FaultShape::Ramp { duration: 0.01 },
            ),
        ],
        _ => vec![ev(
            FaultKind::SensorDropout,
            0.01,
            FaultShape::Intermittent {
                on: 0.002,
                off: 0.003,
            },
        )],
    })
}

fn noise(lane: usize) -> NoiseModel {
    match lane % 3 {
        0 => NoiseModel::default(),
        1 => NoiseModel {
            ar: vec![0.8],
            ma: vec![0.3],
            ..Default::default()
        },
        _ => NoiseModel {
            adc: Some(Adc {
                bits: 10,
                range: [-2e-4, 2e-4],
            }),
            variance_drift: Some(VarianceDrift {
                shape: DriftShape::Sine,
                amount: 0.3,
                period: 0.05,
            }),
            ..Default::default()
        },
    }
}

fn mlv_loop(variant: MlvVariant, lane: usize, cfg: ClosedLoopConfig) -> ClosedLoop<Mlv> {
    let mlv = Mlv::new(MlvConfig {
        variant,
        dt: 1e-4,
        faults: schedule(lane),
        ..Default::default()
    })
    .unwrap();
    ClosedLoop::new(
        mlv,
        ClosedLoopConfig {
            noise: noise(lane),
            noise_std: if lane == 3 { 0.0 } else { 1e-6 },
            ..cfg
        },
    )
    .unwrap()
}

/// Runs `loops` scalar and (from copies) in lock-step for `steps` samples with a PRBS on w and a
/// disturbance input of lane-dependent size; every output compared bit for bit. Returns the
/// scalar error, if a lane had one (the lock-step form must then have failed at the same sample).
fn same_as_scalar(mut loops: Vec<ClosedLoop<Mlv>>, steps: u64) -> Option<(u64, FdiError)> {
    let width = loops.len();
    let others: Vec<&dyn Plant> = loops[1..].iter().map(|c| c as &dyn Plant).collect();
    let mut lanes = loops[0].lanes(&others).expect("a lock-step form");
    assert_eq!(lanes.width(), width);
    let seeds = |l: usize| ChaCha8Rng::seed_from_u64(100 + l as u64);
    let mut rngs: Vec<ChaCha8Rng> = (0..width).map(seeds).collect();
    let mut rngs_lane: Vec<ChaCha8Rng> = (0..width).map(seeds).collect();
    let mut prbs = Prbs::new(&PrbsConfig::default(), 1e-4).unwrap();
    let mut y = vec![0.0; 4];
    let mut y_lanes = vec![0.0; 4 * width];
    let mut u_lanes = vec![0.0; 2 * width];
    for k in 0..steps {
        let w = prbs.value(k);
        for l in 0..width {
            u_lanes[2 * l] = w * (1.0 + l as f64);
            u_lanes[2 * l + 1] = 1e-3 * l as f64;
        }
        let lane_result = lanes.step(k, &u_lanes, &mut y_lanes, &mut rngs_lane);
        let mut scalar_error = None;
        for (l, (c, r)) in loops.iter_mut().zip(&mut rngs).enumerate() {
            match c.step(k, &u_lanes[2 * l..2 * l + 2], &mut y, r) {
                Ok(()) => {
                    for (j, (a, b)) in y.iter().zip(&y_lanes[4 * l..4 * l + 4]).enumerate() {
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "lane {l} output {j} at k = {k}: {a} vs {b}"
                        );
                    }
                }
                Err(e) => scalar_error = scalar_error.or(Some(e)),
            }
        }
        match (scalar_error, lane_result) {
            (None, Ok(())) => {}
            (Some(e), Err(_)) => return Some((k, e)),
            (s, l) => panic!("at k = {k}: scalar {s:?}, lock-step {l:?}"),
        }
    }
    // The generators advanced alike (the same number of draws per lane).
    for (a, b) in rngs.iter_mut().zip(&mut rngs_lane) {
        assert_eq!(a.random::<u64>(), b.random::<u64>());
    }
    None
}

#[test]
fn lock_step_loops_equal_each_loops_own_step_to_the_bit() {
    for variant in [MlvVariant::Paper, MlvVariant::Linearised] {
        for width in 1..=4 {
            for offset in [0, 1, 3] {
                let loops = (0..width)
                    .map(|l| mlv_loop(variant, l + offset, ClosedLoopConfig::default()))
                    .collect();
                assert_eq!(
                    same_as_scalar(loops, 1500),
                    None,
                    "{variant:?} width {width}"
                );
            }
        }
    }
}

/// A loop that diverges (no stability check, an absurd gain): the lock-step form fails at the
/// sample where the lane's own step fails.
#[test]
fn lock_step_fails_where_a_lane_fails() {
    let wild = ClosedLoopConfig {
        controller: PidConfig {
            kp: -1e9,
            ..Default::default()
        },
        allow_unstable: true,
        ..Default::default()
    };
    let loops = [
        mlv_loop(MlvVariant::Paper, 0, ClosedLoopConfig::default()),
        mlv_loop(MlvVariant::Paper, 1, wild.clone()),
    ];
    // Different controllers are not one lock-step group.
    let others: Vec<&dyn Plant> = vec![&loops[1]];
    assert!(loops[0].lanes(&others).is_none());
    let loops = vec![
        mlv_loop(MlvVariant::Paper, 0, wild.clone()),
        mlv_loop(MlvVariant::Paper, 1, wild),
    ];
    let (k, e) = same_as_scalar(loops, 5000).expect("the wild loop diverges");
    assert!(k > 0 && matches!(e, FdiError::NonFinite { .. }), "{k}: {e}");
}

/// No lock-step form where one does not exist: the nonlinear MLV, mixed variants, plants of
/// another type, more than four lanes.
#[test]
fn no_lock_step_form_where_the_lanes_differ() {
    let cfg = ClosedLoopConfig::default;
    let nl = mlv_loop(MlvVariant::Nonlinear, 0, cfg());
    assert!(nl.lanes(&[]).is_none());
    let p = mlv_loop(MlvVariant::Paper, 0, cfg());
    let lin = mlv_loop(MlvVariant::Linearised, 0, cfg());
    assert!(p.lanes(&[&lin]).is_none());
    let motor = ClosedLoop::new(
        DcMotor::new(DcMotorConfig::default()).unwrap(),
        ClosedLoopConfig {
            allow_unstable: true,
            ..cfg()
        },
    )
    .expect("the DC motor in the reference loop (stability check off)");
    assert!(p.lanes(&[&motor]).is_none());
    assert!(motor.lanes(&[]).is_none());
    let five: Vec<ClosedLoop<Mlv>> = (0..5)
        .map(|l| mlv_loop(MlvVariant::Paper, l, cfg()))
        .collect();
    let others: Vec<&dyn Plant> = five[1..].iter().map(|c| c as &dyn Plant).collect();
    assert!(five[0].lanes(&others).is_none());
    assert!(five[0].lanes(&others[..3]).is_some());
}

/// The one ZOH kernel equals nalgebra's `Φx + Γu` bit for bit (the scalar step called nalgebra
/// before it called the kernel), over values of very different magnitudes and signs.
#[test]
fn lti_kernel_is_nalgebras_phi_x_plus_gamma_u() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let val = |rng: &mut ChaCha8Rng| {
        let m: f64 = rng.random_range(-1.0..1.0);
        let e: i32 = rng.random_range(-30..30);
        if rng.random_range(0..20) == 0 {
            0.0
        } else {
            m * 2f64.powi(e)
        }
    };
    for _ in 0..20_000 {
        let phi = SMatrix::<f64, 3, 3>::from_fn(|_, _| val(&mut rng));
        let gamma = SMatrix::<f64, 3, 2>::from_fn(|_, _| val(&mut rng));
        let x = SVector::<f64, 3>::from_fn(|_, _| val(&mut rng));
        let u = SVector::<f64, 2>::from_fn(|_, _| val(&mut rng));
        let want = phi * x + gamma * u;
        let got = DiscreteLti { phi, gamma }.step(&x, &u);
        let direct = lti_step(
            |i, j| phi[(i, j)],
            |i, j| gamma[(i, j)],
            &[x[0], x[1], x[2]],
            &[u[0], u[1]],
        );
        for i in 0..3 {
            assert_eq!(want[i].to_bits(), got[i].to_bits());
            assert_eq!(want[i].to_bits(), direct[i].to_bits());
        }
    }
}
