//! TEMPORARY: the new structure + map combinations against the old fdi-delta structures with
//! built-in maps, bit for bit on random θ (including θ where the map errors).

use fdi_delta::structure::*;
use fdi_plants::{
    DcMotorModel, DcMotorModelConfig, DcMotorRoot, MlvParams, dc_motor_model, mlv_full3_model,
    mlv_paper2_model,
};
use fdi_traits::{Delta, DirectForm, ModelStructure, PVec, ParamAlloc, Real, Shift, StructureInfo};
use nalgebra::DefaultAllocator;
use rand::{RngExt, SeedableRng};

const N: usize = 400;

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

fn same_info(a: &StructureInfo, b: &StructureInfo) {
    assert_eq!(a, b);
}

fn compare<A, B>(old: &A, new: &B, ths: &[Vec<f64>]) -> (usize, usize)
where
    A: ModelStructure,
    B: ModelStructure<T = A::T, Np = A::Np>,
    DefaultAllocator: ParamAlloc<A::Np>,
{
    same_info(old.info(), new.info());
    let (mut ok, mut err) = (0, 0);
    for th in ths {
        let theta = PVec::<A::T, A::Np>::from_iterator_generic(
            old.n_params(),
            nalgebra::U1,
            th.iter().map(|&v| A::T::lit(v)),
        );
        let (mut a, mut b) = ([7.0; 3], [7.0; 3]);
        let ra = old.physical(&theta, &mut a);
        let rb = new.physical(&theta, &mut b);
        match (ra, rb) {
            (Ok(()), Ok(())) => {
                for (x, y) in a.iter().zip(&b) {
                    assert_eq!(x.to_bits(), y.to_bits(), "θ = {th:?}: {a:?} vs {b:?}");
                }
                ok += 1;
            }
            (Err(e1), Err(e2)) => {
                assert_eq!(
                    core::mem::discriminant(&e1),
                    core::mem::discriminant(&e2),
                    "θ = {th:?}: {e1:?} vs {e2:?}"
                );
                assert_eq!(e1.to_string(), e2.to_string(), "θ = {th:?}");
                err += 1;
            }
            (x, y) => panic!("θ = {th:?}: {x:?} vs {y:?}"),
        }
        // wrong output length: same error
        let e1 = old.physical(&theta, &mut [0.0; 2]).unwrap_err();
        let e2 = new.physical(&theta, &mut [0.0; 2]).unwrap_err();
        assert_eq!(e1.to_string(), e2.to_string());
        let n = old.info().model_names.len();
        let (mut ma, mut mb) = (vec![0.0; n], vec![0.0; n]);
        old.model_parameters(&theta, &mut ma);
        new.model_parameters(&theta, &mut mb);
        assert_eq!(
            ma.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            mb.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
    // regressions identical too
    let (mut sa, mut sb) = (old.init_state(), new.init_state());
    for k in 0..200u64 {
        let u = A::T::lit(if (k / 7) % 2 == 0 { 1.0 } else { -1.0 });
        let y = A::T::lit(1e-5 * (k as f64 * 0.01).sin());
        let ra = old.regress(&mut sa, k, u, y);
        let rb = new.regress(&mut sb, k, u, y);
        assert_eq!(ra.phi, rb.phi);
        assert_eq!(ra.y, rb.y);
    }
    println!("{}: {ok} ok, {err} errors", old.info().name);
    assert!(ok > 50 && err > 50, "{ok} ok / {err} errors: cover both");
    (ok, err)
}

const SP: [(usize, f64); 9] = [
    (0, 600.0),
    (1, 90_000.0),
    (2, 0.0),
    (0, f64::NAN),
    (1, f64::INFINITY),
    (2, f64::NEG_INFINITY),
    (2, 1e-310),
    (0, 1e308),
    (1, -1e308),
];

fn paper2_case<T: Real, F: fdi_traits::Form, O: Offset>(seed: u64)
where
    DefaultAllocator: ParamAlloc<O::Np3>,
{
    let p = MlvParams::default();
    let old = Paper2::<T, F, O>::new(Paper2Config::default()).unwrap();
    let new = mlv_paper2_model::<T, F, O>(&p, 300.0, 1e-4).unwrap();
    let mut nominal = vec![600.0 - p.a1(), 90_000.0 - p.a0(), p.b0()];
    if O::ON {
        nominal.push(0.3);
    }
    compare(&old, &new, &thetas(&nominal, &SP, seed));
    // the old Paper2 with other constants vs the new map with the same
    let cfg = Paper2Config {
        ki: 3.5,
        m: 0.7,
        tm: 0.002,
        ..Default::default()
    };
    let old = Paper2::<T, F, O>::new(cfg).unwrap();
    let inner = SecondOrder::<T, F, O>::new(SecondOrderConfig {
        eta: cfg.eta,
        dt: cfg.dt,
        tm: Some(cfg.tm),
    })
    .unwrap();
    let new = Mapped::named(
        inner,
        fdi_plants::MlvPaper2Map::new(3.5, 0.7).unwrap(),
        old.info().name,
    )
    .unwrap();
    compare(&old, &new, &thetas(&nominal, &SP, seed + 1));
}

fn full3_case<T: Real, F: fdi_traits::Form, O: Offset>(seed: u64)
where
    DefaultAllocator: ParamAlloc<O::Np4>,
{
    let p = MlvParams::default();
    let old = Full3::<T, F, O>::new(Full3Config::default()).unwrap();
    let new = mlv_full3_model::<T, F, O>(&p, 300.0, 1e-4).unwrap();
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
    compare(&old, &new, &thetas(&nominal, &sp, seed));
    // k̂z = 0 exactly: k_i = 3, m = 1, d̂0 = −3 → L̂0 = 1, ĉ1 = 9
    let old = Full3::<T, F, O>::new(Full3Config {
        ki: 3.0,
        m: 1.0,
        ..Default::default()
    })
    .unwrap();
    let new = Mapped::new(
        Full3::<T, F, O>::new(Full3Config::default()).unwrap(),
        fdi_plants::MlvFull3Map::new(3.0, 1.0).unwrap(),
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
    compare(&old, &new, &ths);
}

fn dc_case<T: Real, F: fdi_traits::Form, O: Offset>(seed: u64)
where
    DefaultAllocator: ParamAlloc<O::Np3>,
{
    let p = fdi_plants::DcMotorParams::default();
    for root in [DcMotorRoot::ElectricalFaster, DcMotorRoot::MechanicalFaster] {
        let cfg = DcMotorModelConfig {
            root,
            ..Default::default()
        };
        let old = DcMotorModel::<T, F, O>::new(cfg).unwrap();
        let new = dc_motor_model::<T, F, O>(cfg).unwrap();
        let mut nominal = vec![600.0 - p.a1(), 90_000.0 - p.a0(), p.b0()];
        if O::ON {
            nominal.push(0.3);
        }
        let mut ths = thetas(&nominal, &SP, seed);
        // near-nominal θ, so most succeed
        for th in ths.iter_mut().take(150) {
            th[0] = 600.0 - p.a1() * 1.1;
            th[1] = 90_000.0 - p.a0();
            th[2] = p.b0() * 0.9;
        }
        compare(&old, &new, &ths);
    }
}

#[test]
fn new_maps_equal_old_structures_bit_for_bit() {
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

#[test]
fn validation_matches() {
    let e = MlvParams {
        ki: 0.0,
        ..Default::default()
    }
    .paper2_map()
    .unwrap_err();
    let o = Paper2::<f64, Delta>::new(Paper2Config {
        ki: 0.0,
        ..Default::default()
    })
    .unwrap_err();
    assert_eq!(e.to_string(), o.to_string());
    let e = fdi_plants::MlvFull3Map::new(44.0, -1.0).unwrap_err();
    let o = Full3::<f64, Delta>::new(Full3Config {
        m: -1.0,
        ..Default::default()
    })
    .unwrap_err();
    assert_eq!(e.to_string(), o.to_string());
    for cfg in [
        DcMotorModelConfig {
            k: 0.0,
            ..Default::default()
        },
        DcMotorModelConfig {
            j: f64::NAN,
            ..Default::default()
        },
        DcMotorModelConfig {
            eta: 3e4,
            ..Default::default()
        },
    ] {
        let o = DcMotorModel::<f64, Delta>::new(cfg).unwrap_err();
        let n = dc_motor_model::<f64, Delta, NoOffset>(cfg).unwrap_err();
        assert_eq!(o.to_string(), n.to_string());
    }
}
