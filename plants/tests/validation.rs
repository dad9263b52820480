//! One test per validation branch: the error variant and the field it names.

use fdi_plants::excitation::{
    Excitation, ExcitationConfig, Prbs, PrbsConfig, StepConfig, WhiteNoise, WhiteNoiseConfig,
};
use fdi_plants::{
    ClosedLoop, ClosedLoopConfig, DcMotor, DcMotorConfig, DcMotorModel, DcMotorModelConfig,
    DcMotorParams, Mlv, MlvConfig, MlvParams, MlvVariant, OpenLoop, OpenLoopConfig, PhysicalPlant,
    PidConfig, PidController, dc_motor_model,
};
use fdi_traits::{Delta, FaultEvent, FaultKind, FaultSchedule, FaultShape, FdiError, Plant};
use rand::SeedableRng;

fn field(e: FdiError) -> &'static str {
    match e {
        FdiError::InvalidConfig { field, .. } => field,
        other => panic!("expected InvalidConfig, got {other:?}"),
    }
}

fn mlv_err(cfg: MlvConfig) -> &'static str {
    field(Mlv::new(cfg).unwrap_err())
}

#[test]
fn mlv_config_branches() {
    for dt in [0.0, -1e-4, f64::NAN, f64::INFINITY] {
        assert_eq!(
            mlv_err(MlvConfig {
                dt,
                ..Default::default()
            }),
            "dt"
        );
    }
    let base = MlvParams::default();
    let cases: [(&str, MlvParams); 7] = [
        ("params.ki", MlvParams { ki: 0.0, ..base }),
        ("params.kz", MlvParams { kz: -1.0, ..base }),
        (
            "params.m",
            MlvParams {
                m: f64::NAN,
                ..base
            },
        ),
        ("params.r", MlvParams { r: 0.0, ..base }),
        ("params.l0", MlvParams { l0: -0.1, ..base }),
        ("params.i0", MlvParams { i0: 0.0, ..base }),
        (
            "params.z0",
            MlvParams {
                z0: f64::INFINITY,
                ..base
            },
        ),
    ];
    for (name, params) in cases {
        assert_eq!(
            mlv_err(MlvConfig {
                params,
                ..Default::default()
            }),
            name
        );
    }
    for nsub in [0, 10_001] {
        assert_eq!(
            mlv_err(MlvConfig {
                variant: MlvVariant::Nonlinear,
                nsub,
                ..Default::default()
            }),
            "nsub"
        );
    }
    let with = |e: FaultEvent| MlvConfig {
        faults: FaultSchedule::new(vec![e]),
        ..Default::default()
    };
    assert_eq!(
        mlv_err(with(FaultEvent::parameter(
            "kz",
            1.1,
            1.0,
            FaultShape::Step
        ))),
        "fault.parameter"
    );
    assert_eq!(
        mlv_err(with(FaultEvent::parameter("R", 0.0, 1.0, FaultShape::Step))),
        "fault.factor"
    );
    assert_eq!(
        mlv_err(with(FaultEvent::parameter(
            "R",
            1.9,
            -1.0,
            FaultShape::Step
        ))),
        "fault.onset"
    );
    assert_eq!(
        mlv_err(with(FaultEvent::parameter(
            "L0",
            1.9,
            1.0,
            FaultShape::Ramp { duration: 0.0 }
        ))),
        "fault.duration"
    );
    assert_eq!(
        mlv_err(with(FaultEvent {
            kind: FaultKind::SensorBias { value: f64::NAN },
            onset: 0.0,
            shape: FaultShape::Step
        })),
        "fault.value"
    );
}

#[test]
fn linearise_checks_the_factors() {
    let m = Mlv::new(MlvConfig::default()).unwrap();
    assert!(matches!(
        m.linearise(&[1.0]),
        Err(FdiError::DimensionMismatch { expected: 2, .. })
    ));
    assert_eq!(field(m.linearise(&[1.0, 0.0]).unwrap_err()), "factors");
    let d = DcMotor::new(DcMotorConfig::default()).unwrap();
    assert!(matches!(
        d.linearise(&[1.0, 1.0, 1.0]),
        Err(FdiError::DimensionMismatch { .. })
    ));
}

#[test]
fn loop_config_branches() {
    let mlv = || Mlv::new(MlvConfig::default()).unwrap();
    for noise_std in [-1e-6, f64::NAN] {
        let e = ClosedLoop::new(
            mlv(),
            ClosedLoopConfig {
                noise_std,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert_eq!(field(e), "noise_std");
        let e = OpenLoop::new(
            DcMotor::new(DcMotorConfig::default()).unwrap(),
            OpenLoopConfig {
                noise_std,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert_eq!(field(e), "noise_std");
    }
    let pid = |c: PidConfig| {
        field(
            ClosedLoop::new(
                mlv(),
                ClosedLoopConfig {
                    controller: c,
                    ..Default::default()
                },
            )
            .unwrap_err(),
        )
    };
    let d = PidConfig::default();
    assert_eq!(pid(PidConfig { kp: f64::NAN, ..d }), "controller.kp");
    assert_eq!(
        pid(PidConfig {
            ki: f64::INFINITY,
            ..d
        }),
        "controller.ki"
    );
    assert_eq!(pid(PidConfig { kd: f64::NAN, ..d }), "controller.kd");
    assert_eq!(pid(PidConfig { kc: f64::NAN, ..d }), "controller.kc");
    assert_eq!(pid(PidConfig { tau: -1e-3, ..d }), "controller.tau");
    assert_eq!(field(PidController::new(&d, 0.0).unwrap_err()), "dt");
}

#[test]
fn dc_motor_branches() {
    assert_eq!(
        field(
            DcMotor::new(DcMotorConfig {
                dt: -1.0,
                ..Default::default()
            })
            .unwrap_err()
        ),
        "dt"
    );
    let p = DcMotorParams::default();
    for (name, params) in [
        ("params.r", DcMotorParams { r: 0.0, ..p }),
        ("params.l", DcMotorParams { l: -1.0, ..p }),
        ("params.j", DcMotorParams { j: f64::NAN, ..p }),
        ("params.b", DcMotorParams { b: 0.0, ..p }),
        ("params.k", DcMotorParams { k: 0.0, ..p }),
    ] {
        let e = DcMotor::new(DcMotorConfig {
            params,
            ..Default::default()
        })
        .unwrap_err();
        assert_eq!(field(e), name);
    }
    let m = |c: DcMotorModelConfig| dc_motor_model(c).map(|_: DcMotorModel<f64, Delta>| ());
    let d = DcMotorModelConfig::default();
    assert_eq!(
        field(m(DcMotorModelConfig { k: 0.0, ..d }).unwrap_err()),
        "k"
    );
    assert_eq!(
        field(m(DcMotorModelConfig { j: -1.0, ..d }).unwrap_err()),
        "j"
    );
    // η·dt ≥ 2 is the SVF's own error (fdi-delta)
    assert!(m(DcMotorModelConfig { eta: 3e4, ..d }).is_err());
}

#[test]
fn excitation_branches() {
    assert_eq!(
        field(
            Prbs::new(
                &PrbsConfig {
                    amplitude: f64::NAN,
                    chip_period: 2e-3
                },
                1e-4
            )
            .unwrap_err()
        ),
        "prbs.amplitude"
    );
    assert_eq!(
        field(Prbs::new(&PrbsConfig::default(), 0.0).unwrap_err()),
        "dt"
    );
    assert_eq!(
        field(
            Excitation::new(
                &ExcitationConfig::Step(StepConfig {
                    amplitude: 1.0,
                    onset: -1.0
                }),
                1e-4
            )
            .unwrap_err()
        ),
        "step.onset"
    );
    assert_eq!(
        field(WhiteNoise::new(&WhiteNoiseConfig { std: -1.0, seed: 0 }).unwrap_err()),
        "white_noise.std"
    );
}

#[test]
fn non_finite_input_is_refused_and_leaves_the_state() {
    let mut m = Mlv::new(MlvConfig {
        variant: MlvVariant::Nonlinear,
        ..Default::default()
    })
    .unwrap();
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    m.advance(0, &[0.1, 0.0], &mut r).unwrap();
    let before = m.state();
    assert!(matches!(
        m.advance(1, &[f64::NAN, 0.0], &mut r),
        Err(FdiError::NonFinite { step: 1, .. })
    ));
    assert_eq!(m.state(), before);
    let mut d = DcMotor::new(DcMotorConfig::default()).unwrap();
    assert!(matches!(
        d.advance(3, &[0.0, f64::INFINITY], &mut r),
        Err(FdiError::NonFinite { step: 3, .. })
    ));
}

#[test]
fn nonlinear_gap_closing_is_a_divergence() {
    // Open loop (explicitly allowed), +50 V: the current rises, the magnet pulls the body up and the
    // gap closes (z → 0): a Diverged error naming the sample, not a panic or a NaN.
    let mlv = Mlv::new(MlvConfig {
        variant: MlvVariant::Nonlinear,
        ..Default::default()
    })
    .unwrap();
    let mut ol = OpenLoop::new(
        mlv,
        OpenLoopConfig {
            allow_unstable: true,
            noise_std: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut y = [0.0; 3];
    let mut err = None;
    for k in 0..100_000u64 {
        if let Err(e) = ol.step(k, &[50.0], &mut y, &mut r) {
            err = Some(e);
            break;
        }
        assert!(y[1] > -1.5e-3 && y[1].is_finite());
    }
    assert!(
        matches!(err, Some(FdiError::Diverged { .. })),
        "got {err:?}"
    );
}
