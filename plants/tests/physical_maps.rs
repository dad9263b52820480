//! The plants' physical maps (SPEC 6) on fdi-delta's structures: `MlvPaper2Map` on `SecondOrder`
//! with tm = L0/R (`paper2`), `MlvFull3Map` on `Full3`, `DcMotorMap` on `SecondOrder`.
//!
//! Bit identity with the structures these replaced (fdi-delta's old `Paper2` and `Full3` with
//! built-in maps, and the old `DcMotorModel` wrapper) was shown by the first version of this file
//! (commit 7e19753: 400 random θ per case, f32 and f64, with and without offset, Ok values bit for
//! bit, errors with the same variant and message). Since the old code is gone, the same random θ
//! are now checked against the SPEC 6 formulas evaluated here by hand in the same operation order,
//! so the test keeps pinning every bit.

use fdi_delta::structure::*;
use fdi_plants::{
    DcMotorMap, DcMotorModel, DcMotorModelConfig, DcMotorParams, DcMotorRoot, MlvFull3Map,
    MlvFull3Model, MlvPaper2Map, MlvPaper2Model, MlvParams, dc_motor_model, mlv_full3_model,
    mlv_paper2_model,
};
use fdi_traits::{
    Delta, DirectForm, FdiError, Form, ModelStructure, PVec, ParamAlloc, PhysicalMap, Real, Shift,
};
use nalgebra::{DefaultAllocator, Vector3, Vector4};
use rand::{RngExt, SeedableRng};

const N: usize = 400;

/// Random θ around `nominal` (factors in [−3, 3]), 30 % of them with one entry replaced by a
/// special value from `specials` (zero denominators, NaN, ±inf, subnormal, huge).
fn thetas(nominal: &[f64], specials: &[(usize, f64)], seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..N)
        .map(|_| {
            let mut th: Vec<f64> = nominal
                .iter()
                .map(|v| v * rng.random_range(-3.0..3.0))
                .collect();
            if rng.random_bool(0.3) {
                let (i, v) = specials[rng.random_range(0..specials.len())];
                th[i] = v;
            }
            th
        })
        .collect()
}

/// An expected map result: the values, or the `Numerical` error's (what, reason).
type Expected = Result<[f64; 3], (&'static str, String)>;

fn usable(what: &'static str, name: &str, v: f64) -> Result<f64, (&'static str, String)> {
    if !v.is_finite() || v == 0.0 {
        return Err((
            what,
            format!("{name} = {v} is zero or not finite; the physical map is undefined"),
        ));
    }
    Ok(v)
}

fn finite(what: &'static str, names: [&str; 3], out: [f64; 3]) -> Expected {
    for (n, v) in names.iter().zip(out) {
        if !v.is_finite() {
            return Err((what, format!("{n} = {v} is not finite")));
        }
    }
    Ok(out)
}

/// SPEC 6 eq. 38 by hand: θ = [e1 − a1, e0 − a0, b0], e1 = 600, e0 = 90000;
/// R̂ = k_i²/(m·â1), L̂0 = −k_i/(m·b̂0), k̂z = −m·â0.
fn paper2_by_hand(th: &[f64], ki: f64, m: f64) -> Expected {
    const W: &str = "paper2 physical map";
    let (a0, a1, b0) = (90_000.0 - th[1], 600.0 - th[0], th[2]);
    let a1 = usable(W, "â1", a1)?;
    let b0 = usable(W, "b̂0", b0)?;
    if !a0.is_finite() {
        return Err((W, format!("â0 = {a0} is not finite")));
    }
    finite(
        W,
        ["R", "L0", "kz"],
        [ki * ki / (m * a1), -ki / (m * b0), -m * a0],
    )
}

/// SPEC 6 for full3 by hand: θ = [e2 − c2, e1 − c1, e0 − c0, d0], E = (δ + 300)³;
/// L̂0 = −k_i/(m·d̂0), k̂z = k_i²/L̂0 − m·ĉ1, R̂ = −m·L̂0·ĉ0/k̂z.
fn full3_by_hand(th: &[f64], ki: f64, m: f64) -> Expected {
    const W: &str = "full3 physical map";
    let (c0, c1, d0) = (2.7e7 - th[2], 270_000.0 - th[1], th[3]);
    if !(c0.is_finite() && c1.is_finite()) {
        return Err((W, format!("ĉ0 = {c0}, ĉ1 = {c1} must be finite")));
    }
    let d0 = usable(W, "d̂0", d0)?;
    let l0 = usable(W, "L̂0", -ki / (m * d0))?;
    let kz = usable(W, "k̂z", ki * ki / l0 - m * c1)?;
    finite(W, ["R", "L0", "kz"], [-m * l0 * c0 / kz, l0, kz])
}

/// Checks `model.physical` on every θ against `want`, bit for bit; returns (ok, err) counts.
fn check<M>(model: &M, ths: &[Vec<f64>], want: impl Fn(&[f64]) -> Expected) -> (usize, usize)
where
    M: ModelStructure,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    let (mut ok, mut err) = (0, 0);
    for th in ths {
        let theta = PVec::<M::T, M::Np>::from_iterator_generic(
            model.n_params(),
            nalgebra::U1,
            th.iter().map(|&v| M::T::lit(v)),
        );
        // the θ the structure sees (rounded to T), in f64
        let seen: Vec<f64> = theta.iter().map(|v| v.to_f64()).collect();
        let mut out = [7.0; 3];
        match (model.physical(&theta, &mut out), want(&seen)) {
            (Ok(()), Ok(w)) => {
                for (a, b) in out.iter().zip(&w) {
                    assert_eq!(a.to_bits(), b.to_bits(), "θ = {seen:?}: {out:?} vs {w:?}");
                }
                ok += 1;
            }
            (Err(FdiError::Numerical { what, reason }), Err((w, r))) => {
                assert_eq!((what, reason.as_str()), (w, r.as_str()), "θ = {seen:?}");
                err += 1;
            }
            (got, w) => panic!("θ = {seen:?}: {got:?} vs {w:?}"),
        }
    }
    println!("{}: {ok} ok, {err} errors", model.info().name);
    assert!(ok > 50 && err > 50, "{ok} ok / {err} errors: cover both");
    (ok, err)
}

const SP2: [(usize, f64); 9] = [
    (0, 600.0),    // â1 = 0
    (1, 90_000.0), // â0 = 0
    (2, 0.0),      // b̂0 = 0
    (0, f64::NAN),
    (1, f64::INFINITY),
    (2, f64::NEG_INFINITY),
    (2, 1e-310), // L̂0 overflows
    (0, 1e308),
    (1, -1e308),
];

fn paper2_case<T: Real, F: Form, O: Offset>(seed: u64)
where
    DefaultAllocator: ParamAlloc<O::Np3>,
{
    let p = MlvParams::default();
    let model = mlv_paper2_model::<T, F, O>(&p, 300.0, 1e-4).unwrap();
    assert_eq!(model.inner().e(), [600.0, 90_000.0]);
    assert_eq!(model.inner().config().tm, Some(0.033 / 7.0));
    let mut nominal = vec![600.0 - p.a1(), 90_000.0 - p.a0(), p.b0()];
    if O::ON {
        nominal.push(0.3);
    }
    check(&model, &thetas(&nominal, &SP2, seed), |th| {
        paper2_by_hand(th, 44.0, 3.0)
    });
    // other constants
    let inner = SecondOrder::<T, F, O>::new(SecondOrderConfig {
        tm: Some(0.002),
        ..Default::default()
    })
    .unwrap();
    let model = Mapped::new(inner, MlvPaper2Map::new(3.5, 0.7).unwrap()).unwrap();
    check(&model, &thetas(&nominal, &SP2, seed + 1), |th| {
        paper2_by_hand(th, 3.5, 0.7)
    });
}

fn full3_case<T: Real, F: Form, O: Offset>(seed: u64)
where
    DefaultAllocator: ParamAlloc<O::Np4>,
{
    let p = MlvParams::default();
    let model = mlv_full3_model::<T, F, O>(&p, 300.0, 1e-4).unwrap();
    assert_eq!(model.inner().e(), [900.0, 270_000.0, 2.7e7]);
    let (ki, kz, m, r, l0) = (p.ki, p.kz, p.m, p.r, p.l0);
    let (c2, c1, c0, d0) = (
        r / l0,
        -kz / m + ki * ki / (m * l0),
        -kz * r / (m * l0),
        -ki / (m * l0),
    );
    let mut nominal = vec![900.0 - c2, 270_000.0 - c1, 2.7e7 - c0, d0];
    if O::ON {
        nominal.push(0.3);
    }
    let sp = [
        (3, 0.0),
        (1, 270_000.0),
        (0, f64::NAN),
        (2, f64::INFINITY),
        (3, 1e-310),
        (3, 1e308),
        (1, -1e308),
        (2, 2.7e7),
    ];
    check(&model, &thetas(&nominal, &sp, seed), |th| {
        full3_by_hand(th, 44.0, 3.0)
    });
    // k̂z = 0 exactly: k_i = 3, m = 1, d̂0 = −3 → L̂0 = 1, ĉ1 = 9
    let model = Mapped::new(
        Full3::<T, F, O>::new(Full3Config::default()).unwrap(),
        MlvFull3Map::new(3.0, 1.0).unwrap(),
    )
    .unwrap();
    let mut nominal = vec![1.0, 270_000.0 - 9.0, 1.0, -3.0];
    if O::ON {
        nominal.push(0.3);
    }
    let mut ths = thetas(&nominal, &sp, seed + 1);
    for th in ths.iter_mut().take(100) {
        th[1] = 270_000.0 - 9.0;
        th[3] = -3.0;
    }
    check(&model, &ths, |th| full3_by_hand(th, 3.0, 1.0));
}

fn dc_case<T: Real, F: Form, O: Offset>(seed: u64)
where
    DefaultAllocator: ParamAlloc<O::Np3>,
{
    let p = DcMotorParams::default();
    for root in [DcMotorRoot::ElectricalFaster, DcMotorRoot::MechanicalFaster] {
        let cfg = DcMotorModelConfig {
            root,
            ..Default::default()
        };
        let model: DcMotorModel<T, F, O> = dc_motor_model(cfg).unwrap();
        let mut nominal = vec![600.0 - p.a1(), 90_000.0 - p.a0(), p.b0()];
        if O::ON {
            nominal.push(0.3);
        }
        let mut ths = thetas(&nominal, &SP2, seed);
        for th in ths.iter_mut().take(150) {
            th[0] = 600.0 - p.a1() * 1.1;
            th[1] = 90_000.0 - p.a0();
            th[2] = p.b0() * 0.9;
        }
        check(&model, &ths, |th| {
            let (a0, a1, b0) = (90_000.0 - th[1], 600.0 - th[0], th[2]);
            fdi_plants::dc_motor::dc_motor_physical_with(a0, a1, b0, p.k, p.j, root).map_err(|e| {
                match e {
                    FdiError::Numerical { what, reason } => (what, reason),
                    e => panic!("{e}"),
                }
            })
        });
    }
}

#[test]
fn maps_match_spec6_by_hand_bit_for_bit() {
    paper2_case::<f64, Delta, NoOffset>(1);
    paper2_case::<f64, Shift, WithOffset>(2);
    paper2_case::<f32, Delta, NoOffset>(3);
    paper2_case::<f32, DirectForm, WithOffset>(4);
    full3_case::<f64, Delta, NoOffset>(5);
    full3_case::<f64, Delta, WithOffset>(6);
    full3_case::<f32, Shift, NoOffset>(7);
    full3_case::<f32, Delta, WithOffset>(8);
    dc_case::<f64, Delta, NoOffset>(9);
    dc_case::<f64, Delta, WithOffset>(10);
    dc_case::<f32, Shift, NoOffset>(11);
}

/// The nominal MLV: θ of eq. 29 gives back R, L0, kz (the old `Paper2` / `Full3` doctests).
#[test]
fn nominal_mlv_round_trip() {
    let p = MlvParams::default();
    let m: MlvPaper2Model<f64, Delta> = mlv_paper2_model(&p, 300.0, 1e-4).unwrap();
    let (a1, a0, b0) = (
        44.0f64.powi(2) / 21.0,
        -58000.0 / 3.0,
        -44.0 / (3.0 * 0.033),
    );
    let phys = m
        .physical_named(&Vector3::new(600.0 - a1, 90000.0 - a0, b0))
        .unwrap();
    assert_eq!(phys.names, ["R", "L0", "kz"]);
    assert!((phys.get("R").unwrap() - 7.0).abs() < 1e-12);
    assert!((phys.get("L0").unwrap() - 0.033).abs() < 1e-15);
    assert!((phys.get("kz").unwrap() - 58000.0).abs() < 1e-9);
    let f: MlvFull3Model<f64, Delta> = mlv_full3_model(&p, 300.0, 1e-4).unwrap();
    let (ki, kz, m, r, l0) = (44.0, 58000.0, 3.0, 7.0, 0.033);
    let (c2, c1, c0, d0) = (
        r / l0,
        -kz / m + ki * ki / (m * l0),
        -kz * r / (m * l0),
        -ki / (m * l0),
    );
    let theta = Vector4::new(900.0 - c2, 270_000.0 - c1, 27e6 - c0, d0);
    let q = f.physical_named(&theta).unwrap();
    assert!((q.get("R").unwrap() / r - 1.0).abs() < 1e-12);
    assert!((q.get("L0").unwrap() / l0 - 1.0).abs() < 1e-12);
    assert!((q.get("kz").unwrap() / kz - 1.0).abs() < 1e-12);
}

#[test]
fn physical_maps_refuse_undefined_values() {
    let p = MlvParams::default();
    let m = mlv_paper2_model::<f64, Delta, NoOffset>(&p, 300.0, 1e-4).unwrap();
    let mut out = [0.0; 3];
    // â1 = e1 − θ0 = 0
    let e = m
        .physical(&Vector3::new(600.0, 1.0, -400.0), &mut out)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "numerical failure in paper2 physical map: â1 = 0 is zero or not finite; the physical map \
         is undefined"
    );
    // b̂0 = 0
    let e = m
        .physical(&Vector3::new(500.0, 1.0, 0.0), &mut out)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "numerical failure in paper2 physical map: b̂0 = 0 is zero or not finite; the physical map \
         is undefined"
    );
    let e = m
        .physical(&Vector3::new(500.0, f64::NAN, 1.0), &mut out)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "numerical failure in paper2 physical map: â0 = NaN is not finite"
    );
    let e = m
        .physical(&Vector3::new(500.0, 1.0, 1.0), &mut [0.0; 2])
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "paper2 physical output (R, L0, kz): expected dimension 3, found 2"
    );
    let f = mlv_full3_model::<f64, Delta, NoOffset>(&p, 300.0, 1e-4).unwrap();
    let e = f
        .physical(&Vector4::new(1.0, 1.0, 1.0, 0.0), &mut out)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "numerical failure in full3 physical map: d̂0 = 0 is zero or not finite; the physical map \
         is undefined"
    );
    let e = f
        .physical(&Vector4::new(1.0, 1.0, f64::INFINITY, 1.0), &mut out)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "numerical failure in full3 physical map: ĉ0 = -inf, ĉ1 = 269999 must be finite"
    );
    assert!(matches!(
        f.physical(&Vector4::new(1.0, 1.0, 1.0, 1.0), &mut [0.0; 4]),
        Err(FdiError::DimensionMismatch {
            expected: 3,
            found: 4,
            ..
        })
    ));
    // k̂z = k_i²/L̂0 − m ĉ1 = 0 exactly: k_i = 3, m = 1, d̂0 = −3 → L̂0 = 1, ĉ1 = 9.
    let f = Mapped::new(
        Full3::<f64, Delta>::new(Full3Config::default()).unwrap(),
        MlvFull3Map::new(3.0, 1.0).unwrap(),
    )
    .unwrap();
    let e = f
        .physical(&Vector4::new(1.0, 270_000.0 - 9.0, 1.0, -3.0), &mut out)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "numerical failure in full3 physical map: k̂z = 0 is zero or not finite; the physical map \
         is undefined"
    );
    // the maps alone refuse too-short model slices
    assert!(matches!(
        MlvPaper2Map::new(44.0, 3.0)
            .unwrap()
            .physical(&[1.0, 2.0], &mut out),
        Err(FdiError::DimensionMismatch { expected: 3, .. })
    ));
    assert!(matches!(
        MlvFull3Map::new(44.0, 3.0)
            .unwrap()
            .physical(&[1.0, 2.0, 3.0], &mut out),
        Err(FdiError::DimensionMismatch { expected: 4, .. })
    ));
}

#[test]
fn validation_branches() {
    fn field<S: core::fmt::Debug>(r: Result<S, FdiError>) -> &'static str {
        match r {
            Err(FdiError::InvalidConfig { field, .. }) => field,
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(field(MlvPaper2Map::new(0.0, 3.0)), "ki");
    assert_eq!(field(MlvPaper2Map::new(44.0, -1.0)), "m");
    assert_eq!(field(MlvFull3Map::new(f64::NAN, 3.0)), "ki");
    assert_eq!(field(MlvFull3Map::new(44.0, 0.0)), "m");
    let e = MlvPaper2Map::new(0.0, 3.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid configuration `ki`: force/current constant k_i must be finite and > 0, got 0"
    );
    let e = MlvFull3Map::new(44.0, -1.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid configuration `m`: mass m must be finite and > 0, got -1"
    );
    let p = MlvParams::default();
    assert_eq!(field(MlvParams { ki: -1.0, ..p }.paper2_map()), "ki");
    assert_eq!(
        field(
            MlvParams {
                m: f64::INFINITY,
                ..p
            }
            .full3_map()
        ),
        "m"
    );
    assert_eq!(p.paper2_map().unwrap(), MlvPaper2Map { ki: 44.0, m: 3.0 });
    assert_eq!(p.full3_map().unwrap(), MlvFull3Map { ki: 44.0, m: 3.0 });
    assert_eq!(
        field(mlv_paper2_model::<f32, Shift, NoOffset>(
            &MlvParams { m: 0.0, ..p },
            300.0,
            1e-4
        )),
        "m"
    );
    assert_eq!(
        field(mlv_paper2_model::<f32, Shift, NoOffset>(&p, 300.0, -1.0)),
        "dt"
    );
    assert_eq!(
        field(mlv_paper2_model::<f32, Shift, NoOffset>(
            &MlvParams { l0: -1.0, ..p },
            300.0,
            1e-4
        )),
        "tm"
    );
    assert_eq!(
        field(mlv_full3_model::<f64, DirectForm, WithOffset>(
            &MlvParams { ki: f64::NAN, ..p },
            300.0,
            1e-4
        )),
        "ki"
    );
    assert_eq!(
        field(mlv_full3_model::<f64, DirectForm, WithOffset>(
            &p, 0.0, 1e-4
        )),
        "eta"
    );
    // A map built by struct literal with bad constants is refused when used, not NaN.
    let bad = MlvPaper2Map { ki: 44.0, m: 0.0 };
    assert_eq!(field(bad.physical(&[1.0, 1.0, 1.0], &mut [0.0; 3])), "m");
    assert_eq!(
        field(DcMotorMap::new(0.0, 1e-4, DcMotorRoot::default())),
        "k"
    );
    assert_eq!(
        field(DcMotorMap::new(0.05, -1.0, DcMotorRoot::default())),
        "j"
    );
}

#[test]
fn names_offset_and_dimensions() {
    let p = MlvParams::default();
    let m = mlv_paper2_model::<f64, Delta, WithOffset>(&p, 300.0, 1e-4).unwrap();
    assert_eq!(m.info().name, "paper2+offset");
    assert_eq!(m.info().theta_names, &["e1-a1", "e0-a0", "b0", "offset"]);
    assert_eq!(m.info().model_names, &["a0", "a1", "b0", "offset"]);
    assert_eq!(m.info().physical_names, &["R", "L0", "kz"]);
    assert_eq!(m.info().warmup, 3);
    assert_eq!(
        mlv_paper2_model::<f32, Delta, NoOffset>(&p, 300.0, 1e-4)
            .unwrap()
            .info()
            .name,
        "paper2"
    );
    let f = mlv_full3_model::<f32, Shift, WithOffset>(&p, 300.0, 1e-4).unwrap();
    assert_eq!(f.info().name, "full3+offset");
    assert_eq!(f.info().model_names, &["c0", "c1", "c2", "d0", "offset"]);
    assert_eq!(f.info().physical_names, &["R", "L0", "kz"]);
    let d: DcMotorModel<f64, Delta, WithOffset> = dc_motor_model(Default::default()).unwrap();
    assert_eq!(d.info().name, "dc_motor2+offset");
    assert_eq!(d.info().physical_names, &["R", "L", "b"]);
    // the physical map ignores the offset: any offset value gives the same physics
    let theta = |off: f64| Vector4::new(600.0 - 92.19, 90_000.0 + 19_333.3, -444.4, off);
    let a = m.physical_named(&theta(123.0)).unwrap();
    let b = m.physical_named(&theta(-7e9)).unwrap();
    assert_eq!(a, b);
    // P(0) is the inner structure's (SPEC 3.5, s3 = v_s·Tm/η²)
    let d = m.inner().p0_diagonal(&P0Scaling::default()).unwrap();
    let tm: f64 = 0.033 / 7.0;
    assert!((d[2] / (1e6 / (tm / 9e4).powi(2)) - 1.0).abs() < 1e-14);
    // map names
    let map = p.paper2_map().unwrap();
    assert_eq!(map.model_names(), ["a0", "a1", "b0"]);
    assert_eq!(
        p.full3_map().unwrap().model_names(),
        ["c0", "c1", "c2", "d0"]
    );
}

#[test]
fn maps_and_models_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<MlvPaper2Map>();
    check::<MlvFull3Map>();
    check::<DcMotorMap>();
    check::<MlvPaper2Model<f32, Delta, WithOffset>>();
    check::<MlvFull3Model<f64, DirectForm>>();
    check::<DcMotorModel<f64, Shift>>();
    check::<<MlvPaper2Model<f64, Delta> as ModelStructure>::State>();
}
