//! Per-sample cost of every residual test: `residual_step/<test>/<scalar>` (f64, f32, q31, q15).
//!
//! Each test is built with a known reference (no warm-up), run once over the whole input so its
//! window is full, then timed one `update` per iteration on a precomputed cycle of 4096 N(0, σ²)
//! residuals (inputs built outside the timed closure, fixed seed). Target: ≤ 10 ns per update for
//! the window tests (O(1) running sums, preallocated ring). The GLR is O(M) (M = 100 here) by design.
//!
//! Run: `cargo bench -p fdi-benches --bench residual_step -- --warm-up-time 1 --measurement-time 2`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fdi::residual::{
    ChiSquareConfig, CusumConfig, CusumVarianceConfig, FisherConfig, FisherForm, GlrConfig,
    PageHinkleyConfig, ParamReference, ParameterChange, ParameterChangeConfig, Reference,
    StudentConfig, TestSpec,
};
use fdi::traits::fixed::{Q15, Q31};
use fdi::traits::{Bounds, Decision, Innovation, Observation, Real, ResidualTest};

const N: usize = 4096;
const SIGMA: f64 = 1e-6;

/// Deterministic N(0, σ²) draws (xorshift64* + Box–Muller): no RNG dependency in the bench crate.
fn residuals(sigma: f64) -> Vec<f64> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut uniform = move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        ((s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    (0..N)
        .map(|_| {
            let (u1, u2) = (uniform(), uniform());
            sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        })
        .collect()
}

fn specs(sigma: f64) -> Vec<TestSpec> {
    let reference = Reference::Known { mean: 0.0, sigma };
    vec![
        TestSpec::ChiSquare(ChiSquareConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Fisher(FisherConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Fisher(FisherConfig {
            reference,
            form: FisherForm::MeanSquare,
            ..Default::default()
        }),
        TestSpec::Student(StudentConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Cusum(CusumConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::CusumVariance(CusumVarianceConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Glr(GlrConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::PageHinkley(PageHinkleyConfig {
            reference,
            ..Default::default()
        }),
    ]
}

/// Consumes a decision the way a runner does (alarm flag and statistic). Passing the whole 32-byte
/// `Decision` through `black_box` instead adds ~7 ns of store traffic per call on this machine that no
/// real consumer pays.
#[inline(always)]
fn consume(d: Decision) {
    black_box((d.is_alarm(), d.statistic()));
}

/// Times each test as the application holds it: a boxed bank entry from `TestSpec::build` (one
/// dynamic call per update, as in a `Vec<Box<dyn ResidualTest<T>>>` bank).
fn bench_scalar<T: Real>(c: &mut Criterion) {
    // Fixed point sees the residual in scaled coordinates, ε/y_s: σ = 0.1 for the MLV's 1e-6 m
    // noise and y_s = 1e-5 m (docs/numerics.md, "Fixed point"); floating point the physical 1e-6.
    let sigma = if T::NAME.starts_with('q') { 0.1 } else { SIGMA };
    let data: Vec<T> = residuals(sigma).into_iter().map(T::lit).collect();
    let mut group = c.benchmark_group("residual_step");
    for spec in specs(sigma) {
        let mut t = spec.build::<T>().expect("valid bench config");
        for (k, &e) in data.iter().enumerate() {
            t.update(&Observation::of_residual(k as u64, e));
        }
        let mut i = 0usize;
        group.bench_function(format!("{}/{}", spec.name(), T::NAME), |b| {
            b.iter(|| {
                let e = data[i & (N - 1)];
                i = i.wrapping_add(1);
                consume(t.update(&Observation::of_residual(i as u64, black_box(e))))
            })
        });
    }
    // Baseline: a memoryless |ε| limit, i.e. the harness, the observation and the decision alone.
    struct Limit(f64);
    impl<T: Real> ResidualTest<T> for Limit {
        fn name(&self) -> &str {
            "baseline"
        }
        #[inline]
        fn update(&mut self, o: &Observation<'_, T>) -> Decision {
            let e = o.innovation.error;
            if !e.is_finite() {
                return Decision::Invalid;
            }
            Decision::classify(e.to_f64().abs(), Bounds::upper(3.0 * self.0))
        }
        fn reset(&mut self) {}
    }
    let mut t: Box<dyn ResidualTest<T>> = Box::new(Limit(sigma));
    let mut i = 0usize;
    group.bench_function(format!("baseline/{}", T::NAME), |b| {
        b.iter(|| {
            let e = data[i & (N - 1)];
            i = i.wrapping_add(1);
            consume(t.update(&Observation::of_residual(i as u64, black_box(e))))
        })
    });

    // Parameter change, p = 3.
    let mut pc = ParameterChange::<T>::new(ParameterChangeConfig {
        n_params: 3,
        reference: ParamReference::Known {
            theta: vec![0.0; 3],
            sigma,
        },
        ..Default::default()
    })
    .unwrap();
    let p: Vec<T> = [4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 2.0]
        .iter()
        .map(|&v| T::lit(v * sigma * sigma))
        .collect();
    let thetas: Vec<[T; 3]> = data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let m = thetas.len();
    let mut i = 0usize;
    group.bench_function(format!("param_change/{}", T::NAME), |b| {
        b.iter(|| {
            let th = &thetas[i % m];
            i = i.wrapping_add(1);
            let obs = Observation {
                innovation: Innovation::residual(i as u64, th[0]),
                theta: black_box(&th[..]),
                covariance: Some(&p),
            };
            consume(pc.update(&obs))
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_scalar::<f64>(c);
    bench_scalar::<f32>(c);
    bench_scalar::<Q31>(c);
    bench_scalar::<Q15>(c);
}

criterion_group!(residual, benches);
criterion_main!(residual);
