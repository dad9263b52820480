//! Model structures (SPEC 3.2–3.5, 6): forms agree, exact regressions on exact δ-model data, batch
//! least squares recovers the δ-model (exactly) and the continuous model (with the O(dt) structural
//! bias of SPEC 1), validation branches, the `Mapped` combinator, P(0). The plants' physical maps
//! (SPEC 6) are tested in fdi-plants (`plants/tests/physical_maps.rs`).

#![allow(non_snake_case)]

use fdi_delta::structure::*;
use fdi_delta::zoh::Zoh;
use fdi_traits::testing::structure::check_forms_agree;
use fdi_traits::testing::tolerance;
use fdi_traits::{
    Delta, DirectForm, FdiError, ModelStructure, PVec, ParamAlloc, PhysicalMap, Real, Shift,
};
use nalgebra::{DMatrix, DVector, DefaultAllocator, Vector3, Vector4};

const N_AGREE: u64 = 3000;

/// `paper2` (SPEC 3.2): the second-order structure with the known prefilter 1/(δ + 1/Tm),
/// Tm = L0/R of the MLV.
fn paper2() -> SecondOrderConfig {
    SecondOrderConfig {
        tm: Some(0.033 / 7.0),
        ..Default::default()
    }
}

/// A toy physical map reading `a0, a1`: the undamped natural frequency √a0 and a1.
#[derive(Clone, Debug, PartialEq)]
struct Toy;
impl PhysicalMap for Toy {
    fn physical_names(&self) -> &'static [&'static str] {
        &["wn", "a1"]
    }
    fn model_names(&self) -> &'static [&'static str] {
        &["a0", "a1"]
    }
    fn physical(&self, m: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
        if m[0].is_nan() || m[0] < 0.0 {
            return Err(FdiError::numerical("toy map", format!("a0 = {}", m[0])));
        }
        out[0] = m[0].sqrt();
        out[1] = m[1];
        Ok(())
    }
}

#[test]
fn forms_agree_for_every_structure() {
    let so = SecondOrderConfig::default();
    let sop = SecondOrderConfig {
        tm: Some(0.005),
        ..so
    };
    let p2 = paper2();
    let f3 = Full3Config::default();
    macro_rules! agree {
        ($ty:ident, $cfg:expr, $o:ty) => {{
            let d = $ty::<f64, Delta, $o>::new($cfg).unwrap();
            let s = $ty::<f64, Shift, $o>::new($cfg).unwrap();
            let q = $ty::<f64, DirectForm, $o>::new($cfg).unwrap();
            let w1 = check_forms_agree(&d, &s, N_AGREE, 1e-11);
            let w2 = check_forms_agree(&d, &q, N_AGREE, 1e-9);
            println!("{:16} shift {w1:.1e} direct {w2:.1e}", d.info().name);
        }};
    }
    agree!(SecondOrder, so, NoOffset);
    agree!(SecondOrder, sop, NoOffset);
    agree!(SecondOrder, sop, WithOffset);
    agree!(SecondOrder, p2, NoOffset);
    agree!(SecondOrder, p2, WithOffset);
    agree!(Full3, f3, NoOffset);
    agree!(Full3, f3, WithOffset);
}

/// The per-sample order of SPEC 3.4, by hand: φ(k) uses data up to k − 1 only.
#[test]
fn per_sample_order_by_hand() {
    let dt = 1e-4;
    let p = SecondOrder::<f64, Delta>::new(paper2()).unwrap();
    let mut st = p.init_state();
    let e1 = 600.0;
    let r0 = p.regress(&mut st, 0, 1.0, 1.0); // impulse in both u and y at k = 0
    assert_eq!(r0.phi, Vector3::zeros());
    let r1 = p.regress(&mut st, 1, 0.0, 0.0);
    assert_eq!(r1.phi, Vector3::new(dt, 0.0, 0.0));
    let r2 = p.regress(&mut st, 2, 0.0, 0.0);
    assert!((r2.phi[0] / (dt * (1.0 - e1 * dt)) - 1.0).abs() < 1e-14);
    assert!((r2.phi[1] / (dt * dt) - 1.0).abs() < 1e-14);
    assert_eq!(r2.phi[2], 0.0); // v1(0) = 0 entered the u-SVF at k = 0; v1(1) = dt at k = 1
    let r3 = p.regress(&mut st, 3, 0.0, 0.0);
    assert!(
        (r3.phi[2] / dt.powi(3) - 1.0).abs() < 1e-14,
        "{}",
        r3.phi[2]
    );
    assert_eq!(p.info().warmup, 3);
    assert_eq!(r3.k, 3);
}

/// Simulates the δ-domain model A(δ)y = B·w exactly in f64 (companion δ state space), with
/// w = u or its prefiltered version, and an optional constant input offset d (w uses u + d).
struct DeltaPlant {
    a: Vec<f64>, // [a_{n−1}, …, a_0]
    b0: f64,
    tm: Option<f64>,
    d: f64,
    dt: f64,
}

impl DeltaPlant {
    fn run(&self, u: &[f64]) -> Vec<f64> {
        let n = self.a.len();
        let mut x = vec![0.0; n]; // [δ^{n−1}y, …, y]
        let mut v = 0.0;
        let mut y = Vec::with_capacity(u.len());
        for &uk in u {
            y.push(x[n - 1]);
            let w = match self.tm {
                Some(_) => v,
                None => uk + self.d,
            };
            let mut top = self.b0 * w;
            for j in 0..n {
                top -= self.a[j] * x[j];
            }
            for i in (1..n).rev() {
                x[i] += self.dt * x[i - 1];
            }
            x[0] += self.dt * top;
            if let Some(tm) = self.tm {
                v += self.dt * (uk + self.d - v / tm);
            }
        }
        y
    }
}

fn excitation(len: usize, dt: f64) -> Vec<f64> {
    // a few square waves and sines, incommensurate periods
    (0..len)
        .map(|k| {
            let t = k as f64 * dt;
            let sq = |p: f64| if (t / p).fract() < 0.5 { 1.0 } else { -1.0 };
            sq(0.013) + 0.5 * sq(0.031) + 0.3 * (2.0 * core::f64::consts::PI * 37.0 * t).sin()
        })
        .collect()
}

/// Column-scaled least squares by SVD (nalgebra), the reference for "batch LS".
fn batch_ls(rows: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let p = rows[0].len();
    let m = rows.len();
    let mut Phi = DMatrix::<f64>::zeros(m, p);
    for (i, r) in rows.iter().enumerate() {
        for j in 0..p {
            Phi[(i, j)] = r[j];
        }
    }
    let scale: Vec<f64> = (0..p).map(|j| Phi.column(j).norm().max(1e-300)).collect();
    for j in 0..p {
        let s = scale[j];
        Phi.column_mut(j).scale_mut(1.0 / s);
    }
    let svd = Phi.svd(true, true);
    let th = svd.solve(&DVector::from_column_slice(y), 1e-14).unwrap();
    (0..p).map(|j| th[j] / scale[j]).collect()
}

fn collect<M>(m: &M, u: &[f64], y: &[f64]) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>)
where
    M: ModelStructure,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    let mut st = m.init_state();
    let mut rows = Vec::new();
    let mut ys = Vec::new();
    let mut last = Vec::new();
    for (k, (&uk, &yk)) in u.iter().zip(y).enumerate() {
        let r = m.regress(&mut st, k as u64, M::T::lit(uk), M::T::lit(yk));
        last = r.phi.iter().map(|v| v.to_f64()).collect();
        rows.push(last.clone());
        ys.push(r.y.to_f64());
    }
    (rows, ys, last)
}

fn model_params<M>(m: &M, theta: &[f64]) -> Vec<f64>
where
    M: ModelStructure,
    DefaultAllocator: ParamAlloc<M::Np>,
{
    let np = m.info().model_names.len();
    let th = PVec::<M::T, M::Np>::from_iterator_generic(
        m.n_params(),
        nalgebra::U1,
        theta.iter().map(|&v| M::T::lit(v)),
    );
    let mut out = vec![0.0; np];
    m.model_parameters(&th, &mut out);
    out
}

/// y(k) = φ(k)ᵀθ_true at every sample on exact δ-model data; batch LS recovers θ_true.
fn exact_regression<T: Real>() {
    let dt = 1e-4;
    let len = 6000;
    let u = excitation(len, dt);
    // Second order with prefilter: a1 = 60, a0 = 4e4, b0 = 3e4, tm = 5 ms, offset d = 0.2
    let plant = DeltaPlant {
        a: vec![60.0, 4e4],
        b0: 3e4,
        tm: Some(0.005),
        d: 0.2,
        dt,
    };
    let y = plant.run(&u);
    let s = SecondOrder::<T, Delta, WithOffset>::new(SecondOrderConfig {
        tm: Some(0.005),
        ..Default::default()
    })
    .unwrap();
    let theta = [600.0 - 60.0, 9e4 - 4e4, 3e4, 3e4 * 0.2];
    let (rows, ys, _) = collect(&s, &u, &y);
    let ymax = ys.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut worst: f64 = 0.0;
    for (r, yk) in rows.iter().zip(&ys) {
        let pred: f64 = r.iter().zip(theta.iter()).map(|(a, b)| a * b).sum();
        worst = worst.max((pred - yk).abs() / ymax);
    }
    // f64: the filters and the plant round independently, errors stay at the level of
    // k·eps·(η/(ηdt))·… ; f32 carries its eps through the same chain.
    let tol = tolerance::<T>(32.0, 1);
    println!(
        "{} second_order+offset: max |y − φᵀθ| / max|y| = {worst:.2e}",
        T::NAME
    );
    assert!(
        worst <= tol,
        "{}: y − φᵀθ = {worst:e} of max|y| > {tol:e}",
        T::NAME
    );
    if T::NAME == "f64" {
        let est = batch_ls(&rows, &ys);
        let mp = model_params(&s, &est);
        let want = [4e4, 60.0, 3e4, 3e4 * 0.2];
        for (i, (a, b)) in mp.iter().zip(want.iter()).enumerate() {
            assert!((a - b).abs() <= 1e-6 * b.abs(), "param {i}: {a} vs {b}");
        }
    }

    // Full3 without prefilter: c2 = 500, c1 = 8e4, c0 = 3e6, d0 = 2e6
    let plant = DeltaPlant {
        a: vec![500.0, 8e4, 3e6],
        b0: 2e6,
        tm: None,
        d: 0.0,
        dt,
    };
    let y = plant.run(&u);
    let f = Full3::<T, Delta>::new(Full3Config::default()).unwrap();
    let theta = [900.0 - 500.0, 2.7e5 - 8e4, 2.7e7 - 3e6, 2e6];
    let (rows, ys, _) = collect(&f, &u, &y);
    let ymax = ys.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut worst: f64 = 0.0;
    for (r, yk) in rows.iter().zip(&ys) {
        let pred: f64 = r.iter().zip(theta.iter()).map(|(a, b)| a * b).sum();
        worst = worst.max((pred - yk).abs() / ymax);
    }
    println!("{} full3: max |y − φᵀθ| / max|y| = {worst:.2e}", T::NAME);
    assert!(
        worst <= tol,
        "{} full3: y − φᵀθ = {worst:e} of max|y| > {tol:e}",
        T::NAME
    );
    if T::NAME == "f64" {
        let est = batch_ls(&rows, &ys);
        let mp = model_params(&f, &est);
        let want = [3e6, 8e4, 500.0, 2e6];
        for (i, (a, b)) in mp.iter().zip(want.iter()).enumerate() {
            assert!(
                (a - b).abs() <= 1e-6 * b.abs(),
                "full3 param {i}: {a} vs {b}"
            );
        }
    }
}

fdi_traits::for_each_real!(exact_delta_model_regressions, |T| {
    exact_regression::<T>()
});

/// The auxiliary model (`ModelStructure::auxiliary_regress`) with the true θ *is* the noise-free
/// δ-model driven by u: on exact δ-model data (the independent `DeltaPlant` recursion) its output
/// x̂(k) equals y(k) to rounding, for both structures, with and without the offset regressor and
/// prefilter, in every form. A free-running simulation
/// carries its rounding around the model's loop, so the tolerance is that of
/// `exact_delta_model_regressions` times 4 (measured: 1e-14 in f64, 1.4e-6 in f32), and for the
/// direct form times 4/(η·dt)^(n − 1) (its difference quotients lose 1/(η·dt) per derivative
/// order, SPEC 9; measured 1.6e-13 for second_order and 5.2e-11 for full3 in f64).
fn auxiliary_model_reproduces_the_delta_model<T: Real, F: fdi_traits::Form>() {
    let dt = 1e-4;
    let len = 6000;
    let u = excitation(len, dt);
    // The direct form's difference quotients lose a factor 1/(η·dt) per derivative order.
    let direct = |order: i32| match F::KIND {
        fdi_traits::OperatorForm::DirectForm => 4.0 * (300.0 * dt).powi(-(order - 1)),
        _ => 1.0,
    };
    fn check<M: ModelStructure>(m: &M, u: &[f64], y: &[f64], theta: &[f64], what: &str, cond: f64)
    where
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        let th = PVec::<M::T, M::Np>::from_iterator_generic(
            m.n_params(),
            nalgebra::U1,
            theta.iter().map(|&v| M::T::lit(v)),
        );
        let mut sa = m.init_state();
        let ymax = y.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let mut worst: f64 = 0.0;
        for (k, (&uk, &yk)) in u.iter().zip(y).enumerate() {
            let a = m
                .auxiliary_regress(&mut sa, k as u64, M::T::lit(uk), &th)
                .unwrap();
            worst = worst.max((a.y.to_f64() - yk).abs() / ymax);
        }
        let tol = tolerance::<M::T>(128.0 * cond, 1);
        println!(
            "{} {what}: max |x̂ − y| / max|y| = {worst:.2e} (tolerance {tol:.1e})",
            M::T::NAME
        );
        assert!(worst <= tol, "{} {what}: {worst:e} > {tol:e}", M::T::NAME);
    }
    for off in [0.0, 0.2] {
        let plant = DeltaPlant {
            a: vec![60.0, 4e4],
            b0: 3e4,
            tm: Some(0.005),
            d: off,
            dt,
        };
        let y = plant.run(&u);
        let cfg = SecondOrderConfig {
            tm: Some(0.005),
            ..Default::default()
        };
        let theta = [600.0 - 60.0, 9e4 - 4e4, 3e4, 3e4 * off];
        if off == 0.0 {
            let s = SecondOrder::<T, F>::new(cfg).unwrap();
            check(
                &s,
                &u,
                &y,
                &theta[..3],
                "second_order (prefilter)",
                direct(2),
            );
        }
        let s = SecondOrder::<T, F, WithOffset>::new(cfg).unwrap();
        check(
            &s,
            &u,
            &y,
            &theta,
            "second_order+offset (prefilter)",
            direct(2),
        );
        let s = Mapped::new(SecondOrder::<T, F, WithOffset>::new(cfg).unwrap(), Toy).unwrap();
        check(&s, &u, &y, &theta, "mapped second_order+offset", direct(2));
    }
    for off in [0.0, 0.1] {
        let plant = DeltaPlant {
            a: vec![500.0, 8e4, 3e6],
            b0: 2e6,
            tm: None,
            d: off,
            dt,
        };
        let y = plant.run(&u);
        let theta = [900.0 - 500.0, 2.7e5 - 8e4, 2.7e7 - 3e6, 2e6, 2e6 * off];
        if off == 0.0 {
            let f = Full3::<T, F>::new(Full3Config::default()).unwrap();
            check(&f, &u, &y, &theta[..4], "full3", direct(3));
        }
        let f = Full3::<T, F, WithOffset>::new(Full3Config::default()).unwrap();
        check(&f, &u, &y, &theta, "full3+offset", direct(3));
    }
}

fdi_traits::for_each_real!(auxiliary_model_delta_form, |T| {
    auxiliary_model_reproduces_the_delta_model::<T, Delta>()
});
fdi_traits::for_each_real!(auxiliary_model_shift_form, |T| {
    auxiliary_model_reproduces_the_delta_model::<T, Shift>()
});

/// The direct form in f64 (in f32 its difference quotients break at this dt: SPEC 9).
#[test]
fn auxiliary_model_direct_form_f64() {
    auxiliary_model_reproduces_the_delta_model::<f64, DirectForm>()
}

/// The NaN policy of the auxiliary model: a non-finite input holds the state and returns a NaN
/// target; a non-finite simulated output (an overflowing θ) likewise.
#[test]
fn auxiliary_model_nan_policy() {
    let s = SecondOrder::<f64, Delta>::new(SecondOrderConfig::default()).unwrap();
    let th = Vector3::new(1.0, 2.0, 3.0);
    let mut st = s.init_state();
    for k in 0..5 {
        s.auxiliary_regress(&mut st, k, 1.0, &th).unwrap();
    }
    let before = st;
    let r = s.auxiliary_regress(&mut st, 5, f64::NAN, &th).unwrap();
    assert!(r.y.is_nan() && st == before);
    let huge = Vector3::new(f64::INFINITY, 1.0, 1.0);
    let r = s.auxiliary_regress(&mut st, 6, 1.0, &huge).unwrap();
    assert!(r.y.is_nan() && st == before);
    let f = Full3::<f32, Shift>::new(Full3Config::default()).unwrap();
    let mut st = f.init_state();
    f.auxiliary_regress(&mut st, 0, 1.0, &Vector4::new(1.0, 1.0, 1.0, 1.0))
        .unwrap();
    let before = st;
    let r = f
        .auxiliary_regress(&mut st, 1, f32::INFINITY, &Vector4::new(1.0, 1.0, 1.0, 1.0))
        .unwrap();
    assert!(r.y.is_nan() && st == before);
}

/// ZOH data of a continuous second-order plant b0/(s² + a1 s + a0) (exact discretisation, f64):
/// the structure B(δ) = b0 lacks the ZOH sampling zero, so batch LS has an O(dt) structural bias
/// (SPEC 1): the bias halves with dt.
#[test]
fn zoh_data_gives_first_order_structural_bias() {
    let (a1, a0, b0) = (60.0, 4e4, 3e4);
    let A = DMatrix::from_row_slice(2, 2, &[-a1, -a0, 1.0, 0.0]);
    let B = DMatrix::from_column_slice(2, 1, &[1.0, 0.0]);
    let mut prev: Option<f64> = None;
    for dt in [4e-4, 2e-4, 1e-4] {
        let len = (0.6 / dt) as usize;
        let u = excitation(len, dt);
        let z = Zoh::new(&A, &B, dt).unwrap();
        let mut x = DVector::<f64>::zeros(2);
        let mut y = Vec::with_capacity(len);
        for &uk in &u {
            y.push(b0 * x[1]);
            x = &z.phi * &x + &z.gamma * uk;
        }
        let s = SecondOrder::<f64, Delta>::new(SecondOrderConfig {
            dt,
            ..Default::default()
        })
        .unwrap();
        let (rows, ys, _) = collect(&s, &u, &y);
        let est = batch_ls(&rows, &ys);
        let mp = model_params(&s, &est); // a0, a1, b0
        let bias = [(mp[0] - a0) / a0, (mp[1] - a1) / a1, (mp[2] - b0) / b0]
            .iter()
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        println!(
            "dt = {dt:e}: a0 {:.4e} a1 {:.4e} b0 {:.4e}, worst relative bias {bias:.3e}",
            mp[0], mp[1], mp[2]
        );
        assert!(bias < 1e3 * dt, "bias {bias:e} at dt = {dt} is not O(dt)");
        if let Some(p) = prev {
            let r = p / bias;
            assert!(
                (1.6..=2.4).contains(&r),
                "bias ratio {r} for dt halving is not ≈ 2"
            );
        }
        prev = Some(bias);
    }
}

#[test]
fn validation_branches() {
    fn field<S>(r: Result<S, FdiError>) -> String {
        match r {
            Err(FdiError::InvalidConfig { field, .. }) => field.to_string(),
            Err(FdiError::Unstable { what, reason }) => format!("unstable:{what}:{reason}"),
            Err(e) => panic!("unexpected {e:?}"),
            Ok(_) => panic!("accepted"),
        }
    }
    let so = SecondOrderConfig::default();
    type S = SecondOrder<f64, Delta>;
    assert_eq!(field(S::new(SecondOrderConfig { dt: 0.0, ..so })), "dt");
    assert_eq!(
        field(S::new(SecondOrderConfig { dt: f64::NAN, ..so })),
        "dt"
    );
    assert_eq!(field(S::new(SecondOrderConfig { eta: -3.0, ..so })), "eta");
    assert_eq!(
        field(S::new(SecondOrderConfig {
            tm: Some(0.0),
            ..so
        })),
        "tm"
    );
    assert_eq!(
        field(S::new(SecondOrderConfig {
            tm: Some(f64::INFINITY),
            ..so
        })),
        "tm"
    );
    let un = field(S::new(SecondOrderConfig { dt: 7e-3, ..so }));
    assert!(
        un.contains("η·dt = 2.1") && un.contains("6.6667 ms"),
        "{un}"
    );
    let un = field(S::new(SecondOrderConfig {
        dt: 1e-3,
        tm: Some(4e-4),
        eta: 1.0,
    }));
    assert!(
        un.starts_with("unstable:input prefilter") && un.contains("dt < 0.8000 ms"),
        "{un}"
    );
    let p = paper2();
    type P = SecondOrder<f32, Shift>;
    assert_eq!(
        field(P::new(SecondOrderConfig {
            tm: Some(-1.0),
            ..p
        })),
        "tm"
    );
    assert_eq!(field(P::new(SecondOrderConfig { dt: -1.0, ..p })), "dt");
    assert!(
        field(P::new(SecondOrderConfig { eta: 3e4, ..p })).starts_with("unstable:state-variable")
    );
    let f = Full3Config::default();
    type F3 = Full3<f64, DirectForm, WithOffset>;
    assert_eq!(field(F3::new(Full3Config { eta: 0.0, ..f })), "eta");
    assert_eq!(
        field(F3::new(Full3Config {
            dt: f64::INFINITY,
            ..f
        })),
        "dt"
    );
    // Defaults (SPEC 7)
    assert_eq!((so.eta, so.dt, so.tm), (300.0, 1e-4, None));
    assert_eq!((f.eta, f.dt), (300.0, 1e-4));
    assert_eq!((DEFAULT_ETA, DEFAULT_DT), (300.0, 1e-4));
}

#[test]
fn structures_have_no_physical_map() {
    let mut out = [0.0; 3];
    let s = SecondOrder::<f64, Delta>::new(paper2()).unwrap();
    assert!(s.info().physical_names.is_empty());
    let e = s.physical(&Vector3::zeros(), &mut out).unwrap_err();
    assert!(
        matches!(e, FdiError::Unsupported { ref reason, .. } if reason.contains("second_order")),
        "{e}"
    );
    let f = Full3::<f32, Shift, WithOffset>::new(Full3Config::default()).unwrap();
    assert!(f.info().physical_names.is_empty());
    assert!(matches!(
        f.physical(&nalgebra::Vector5::zeros(), &mut out),
        Err(FdiError::Unsupported { .. })
    ));
}

#[test]
fn mapped_delegates_and_maps() {
    let inner = SecondOrder::<f64, Shift, WithOffset>::new(paper2()).unwrap();
    let m = Mapped::new(inner.clone(), Toy).unwrap();
    // info: the inner's with the map's physical names
    let mut want = inner.info().clone();
    want.physical_names = &["wn", "a1"];
    assert_eq!(m.info(), &want);
    assert_eq!(m.info().name, "second_order+offset");
    assert_eq!(
        Mapped::named(inner.clone(), Toy, "toy2")
            .unwrap()
            .info()
            .name,
        "toy2"
    );
    assert_eq!(m.inner(), &inner);
    assert_eq!(m.map(), &Toy);
    // the per-sample path is the inner's, bit for bit
    let (mut a, mut b) = (inner.init_state(), m.init_state());
    for k in 0..300u64 {
        let u = if (k / 11) % 2 == 0 { 1.0 } else { -0.5 };
        let y = 1e-5 * (0.02 * k as f64).sin();
        let (ra, rb) = (inner.regress(&mut a, k, u, y), m.regress(&mut b, k, u, y));
        assert_eq!((ra.k, ra.phi, ra.y), (rb.k, rb.phi, rb.y));
    }
    assert_eq!(a, b);
    // θ = [e1 − a1, e0 − a0, b0, offset]: a1 = 100, a0 = 4e4; the offset is not read
    let theta = Vector4::new(500.0, 50_000.0, 3.0, 1e9);
    assert_eq!(m.model_named(&theta), inner.model_named(&theta));
    let phys = m.physical_named(&theta).unwrap();
    assert_eq!(phys.names, ["wn", "a1"]);
    assert_eq!(phys.values, [200.0, 100.0]);
    // the map's errors come through unchanged
    let e = m
        .physical(&Vector4::new(500.0, 1e6, 3.0, 0.0), &mut [0.0; 2])
        .unwrap_err();
    assert!(
        matches!(
            e,
            FdiError::Numerical {
                what: "toy map",
                ..
            }
        ),
        "{e}"
    );
    // Debug names the map's parameters without needing P: Debug
    let d = format!("{m:?}");
    assert!(d.contains("Mapped") && d.contains("\"wn\""), "{d}");
    // as a trait object behind Arc
    let shared: std::sync::Arc<dyn PhysicalMap> = std::sync::Arc::new(Toy);
    let full = Full3::<f64, Delta>::new(Full3Config::default()).unwrap();
    let e = Mapped::new(full, shared.clone()).unwrap_err();
    assert!(
        matches!(e, FdiError::InvalidConfig { field: "physical map", ref reason }
            if reason.contains("full3") && reason.contains("\"c0\"")),
        "{e}"
    );
    let m2 = Mapped::new(inner, &*shared).unwrap();
    assert_eq!(m2.physical_named(&theta).unwrap(), phys);
}

/// A map that reads more model parameters than the structure has, or other ones, is refused.
#[test]
fn mapped_refuses_a_map_that_does_not_fit() {
    struct Reads(&'static [&'static str]);
    impl PhysicalMap for Reads {
        fn physical_names(&self) -> &'static [&'static str] {
            &["x"]
        }
        fn model_names(&self) -> &'static [&'static str] {
            self.0
        }
        fn physical(&self, _: &[f64], _: &mut [f64]) -> Result<(), FdiError> {
            Ok(())
        }
    }
    let s = SecondOrder::<f64, Delta>::new(SecondOrderConfig::default()).unwrap();
    for names in [
        &["a0", "a1", "b0", "offset"][..],
        &["a1", "a0"][..],
        &["b0"][..],
    ] {
        let e = Mapped::new(s.clone(), Reads(names)).unwrap_err();
        assert!(
            matches!(
                e,
                FdiError::InvalidConfig {
                    field: "physical map",
                    ..
                }
            ),
            "{e}"
        );
    }
    // an empty prefix and the full list fit
    assert!(Mapped::new(s.clone(), Reads(&[])).is_ok());
    assert!(Mapped::new(s, Reads(&["a0", "a1", "b0"])).is_ok());
}

#[test]
fn names_and_offset_dimensions() {
    let p = SecondOrder::<f64, Delta, WithOffset>::new(paper2()).unwrap();
    assert_eq!(p.info().theta_names, &["e1-a1", "e0-a0", "b0", "offset"]);
    assert_eq!(p.info().model_names, &["a0", "a1", "b0", "offset"]);
    assert!(p.info().physical_names.is_empty());
    assert_eq!(p.info().name, "second_order+offset");
    let f = Full3::<f32, Shift, WithOffset>::new(Full3Config::default()).unwrap();
    assert_eq!(f.info().model_names, &["c0", "c1", "c2", "d0", "offset"]);
    let r = f.regress(&mut f.init_state(), 0, 1.0, 1.0);
    assert_eq!(r.phi.len(), 5);
    // the offset regressor is the step response of the input chain: after 3 samples dt³
    let mut st = f.init_state();
    let mut last = 0.0_f32;
    for k in 0..4 {
        last = f.regress(&mut st, k, 0.0, 0.0).phi[4];
    }
    assert!((last as f64 - 1e-12).abs() < 1e-18, "{last}");
}

#[test]
fn p0_diagonal_by_hand() {
    let s = P0Scaling::default();
    let p = SecondOrder::<f64, Delta, WithOffset>::new(paper2()).unwrap();
    let d = p.p0_diagonal(&s).unwrap();
    let tm: f64 = 0.033 / 7.0;
    let want = [
        1e6 / (1e-5 / 300.0f64).powi(2),
        1e6 / (1e-5 / 9e4f64).powi(2),
        1e6 / (tm / 9e4).powi(2),
        1e6 / (tm / 9e4).powi(2),
    ];
    for (a, b) in d.iter().zip(want) {
        assert!((a / b - 1.0).abs() < 1e-14, "{a} vs {b}");
    }
    let f = Full3::<f32, Delta>::new(Full3Config::default()).unwrap();
    let d = f.p0_diagonal(&s).unwrap();
    let want = [
        1e6 / (1e-5 / 300.0f64).powi(2),
        1e6 / (1e-5 / 9e4f64).powi(2),
        1e6 / (1e-5 / 2.7e7f64).powi(2),
        1e6 / (1.0 / 2.7e7f64).powi(2),
    ];
    for (a, b) in d.iter().zip(want) {
        assert!((*a as f64 / b - 1.0).abs() < 1e-6, "{a} vs {b}");
    }
    assert!(p.p0_diagonal(&P0Scaling { y_s: 0.0, ..s }).is_err());
    // SPEC 4.2 factor
    assert!((shift_p0_factor(1e-4, 0.9995, 1.0).unwrap() - 0.9995e-4).abs() < 1e-18);
    assert!(shift_p0_factor(1e-4, 1.5, 1.0).is_err());
}

#[test]
fn structures_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<SecondOrder<f32, Delta, WithOffset>>();
    check::<Full3<f64, DirectForm>>();
    check::<SecondOrder<f64, Shift>>();
    check::<Mapped<SecondOrder<f32, Delta>, Toy>>();
    check::<Mapped<Full3<f64, Shift>, std::sync::Arc<dyn PhysicalMap>>>();
    check::<<SecondOrder<f64, Delta> as ModelStructure>::State>();
    check::<<Full3<f32, Delta> as ModelStructure>::State>();
}

#[test]
fn non_finite_samples_never_enter_the_filters() {
    let p = SecondOrder::<f64, Delta, WithOffset>::new(paper2()).unwrap();
    let f = Full3::<f32, Shift>::new(Full3Config::default()).unwrap();
    let mut sp = p.init_state();
    let mut sf = f.init_state();
    for k in 0..50 {
        p.regress(&mut sp, k, 1.0, 1e-5);
        f.regress(&mut sf, k, 1.0, 1e-5);
    }
    let (before_p, before_f) = (sp, sf);
    for (u, y) in [
        (f64::NAN, 0.0),
        (0.0, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NAN),
    ] {
        let r = p.regress(&mut sp, 50, u, y);
        assert!(r.y.is_nan() && r.phi.iter().all(|v| v.is_finite()));
        assert_eq!(sp, before_p, "paper2 state changed on a non-finite sample");
        let r = f.regress(&mut sf, 50, u as f32, y as f32);
        assert!(r.y.is_nan() && r.phi.iter().all(|v| v.is_finite()));
        assert_eq!(sf, before_f, "full3 state changed on a non-finite sample");
    }
}
