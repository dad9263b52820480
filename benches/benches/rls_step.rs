//! `rls_step/<form>/<variant>/<scalar>/<n>`: the cost of one RLS update.
//!
//! * form: `delta` (hybrid delta RLS, SPEC 4.1) | `shift` (SPEC 4.2, the exactly equivalent
//!   configuration from `shift_equivalent`);
//! * variant: `symmetric` (default update), `naive` (textbook K·gᵀ), `ud` (Bierman U-D), all with
//!   exponential forgetting (SPEC 7: λ = 5 s⁻¹ at dt = 0.1 ms); at n = 3 also a few modifiers;
//! * scalar: `f32` | `f64`, and the fixed-point `q31` at n = 3 and 10, `q15` at n = 3 (`Const`);
//! * n: `2, 3, 4, 8, 10` (`Const<N>`, stack, no allocation) and `dyn8, dyn10, dyn32, dyn50, dyn128`
//!   (`Dyn`).
//!
//! Inputs (256 regressions, φ ~ N(0, I), fixed seed) and the estimator are built outside the timed
//! region. Each timed batch replays the 256 updates on a fresh clone of the estimator (cloned
//! untimed), so every batch sees the same well-conditioned trajectory (no windup, no subnormals) and
//! the reported time is per update. Targets (issue 3): n = 3, f64, symmetric ≤ 25 ns; n = 10
//! ≤ 100 ns; n = 50 ≤ 2.5 µs.
//!
//! `rls_step/lanes/<W>/<form>/symmetric/f64/3` (issue 13): the lock-step kernel
//! ([`fdi::estimators::RlsLanes`]) updating W = [`fdi::lanes::WIDTH`] runs at once, each lane on its
//! own stream of the same 256 inputs (lane l starts at input 64·l); the time is reported **per
//! run-update** (the group's update / W), so it reads next to `rls_step/<form>/symmetric/f64/3`.
//!
//! Run: `cargo bench -p fdi-benches --bench rls_step -- --warm-up-time 1 --measurement-time 2 'rls_step/delta/.*/f64/3'`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{
    BenchmarkGroup, Criterion, criterion_group, criterion_main, measurement::WallTime,
};
use fdi::estimators::{
    Chain, ConstantTrace, DeltaRls, DeltaUdRls, Directional, ExpForgetting, RandomWalk, RlsConfig,
    RlsLanes, ShiftRls, ShiftUdRls, TraceBounds, UpdateForm, shift_equivalent,
};
use fdi::lanes::WIDTH;
use fdi::traits::Lanes;
use fdi::traits::fixed::{Q15, Q31};
use fdi::traits::{Estimator, PMat, PVec, ParamAlloc, Real, Regression};
use nalgebra::{Const, DefaultAllocator, Dim, Dyn, U1};

const BATCH: usize = 256;
const DT: f64 = 1e-4;
const LAMBDA: f64 = 5.0;

/// SplitMix64 (Steele, Lea & Flood 2014): a fixed, dependency-free stream for the inputs.
struct SplitMix(u64);
impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Box–Muller.
    fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

fn inputs<T: Real, Np: Dim>(np: Np) -> Vec<Regression<T, Np>>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let n = np.value();
    let mut r = SplitMix(0x5eed_0000 + n as u64);
    let theta: Vec<f64> = (0..n).map(|i| 1.0 - 0.1 * i as f64).collect();
    (0..BATCH)
        .map(|k| {
            let phi: Vec<f64> = (0..n).map(|_| r.normal()).collect();
            let y = phi.iter().zip(&theta).map(|(a, b)| a * b).sum::<f64>() + 0.1 * r.normal();
            Regression {
                k: k as u64,
                phi: PVec::<T, Np>::from_iterator_generic(np, U1, phi.iter().map(|&x| T::lit(x))),
                y: T::lit(y),
            }
        })
        .collect()
}

/// Times `BATCH` updates per batch on fresh clones of `est`; reports the time per update.
fn bench<E: Estimator>(
    g: &mut BenchmarkGroup<'_, WallTime>,
    id: String,
    est: E,
    regs: &[Regression<E::T, E::Np>],
) where
    DefaultAllocator: ParamAlloc<E::Np>,
{
    // The trajectory is deterministic: check it once, outside the timing.
    let mut probe = est.clone();
    for r in regs {
        probe.update(r).unwrap_or_else(|e| panic!("{id}: {e}"));
    }
    g.bench_function(id, |b| {
        b.iter_custom(|iters| {
            batched(iters, |m| {
                let mut e = est.clone();
                let start = Instant::now();
                for r in &regs[..m] {
                    let _ = black_box(e.update(black_box(r)));
                }
                start.elapsed()
            })
        })
    });
}

/// `iters` timed updates in batches of at most [`BATCH`] (each replaying the inputs from a fresh
/// state): the sum of `batch(m)`'s timings.
fn batched(iters: u64, mut batch: impl FnMut(usize) -> Duration) -> Duration {
    let mut total = Duration::ZERO;
    let mut done = 0u64;
    while done < iters {
        let m = ((iters - done) as usize).min(BATCH);
        total += batch(m);
        done += m as u64;
    }
    total
}

fn delta_cfg<T: Real, Np: Dim>(np: Np, update: UpdateForm) -> RlsConfig<T, Np>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    // Shift-equivalent P(0) = dt·λz·P_δ(0)/Γ = I.
    let mut c = RlsConfig::isotropic(np, T::lit(DT), T::lit(1.0 / (DT * (1.0 - DT * LAMBDA))));
    c.update = update;
    c
}

fn sizes<T: Real, Np: Dim>(g: &mut BenchmarkGroup<'_, WallTime>, np: Np, label: &str)
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
    PVec<T, Np>: Send,
{
    let regs = inputs::<T, Np>(np);
    let s = T::NAME;
    for update in [UpdateForm::Symmetric, UpdateForm::Naive] {
        let v = update.name();
        let dc = delta_cfg::<T, Np>(np, update);
        let eq = shift_equivalent(&dc, LAMBDA).expect("valid mapping");
        let d = DeltaRls::new(dc, ExpForgetting::rate(LAMBDA)).unwrap();
        bench(g, format!("delta/{v}/{s}/{label}"), d, &regs);
        let sh = ShiftRls::new(eq.config, eq.forgetting).unwrap();
        bench(g, format!("shift/{v}/{s}/{label}"), sh, &regs);
    }
    let dc = delta_cfg::<T, Np>(np, UpdateForm::Symmetric);
    let eq = shift_equivalent(&dc, LAMBDA).unwrap();
    let d = DeltaUdRls::new(dc, ExpForgetting::rate(LAMBDA)).unwrap();
    bench(g, format!("delta/ud/{s}/{label}"), d, &regs);
    let sh = ShiftUdRls::new(eq.config, eq.forgetting).unwrap();
    bench(g, format!("shift/ud/{s}/{label}"), sh, &regs);
}

fn modifiers(g: &mut BenchmarkGroup<'_, WallTime>) {
    let np = Const::<3>;
    let regs = inputs::<f64, _>(np);
    let dc = delta_cfg::<f64, _>(np, UpdateForm::Symmetric);
    let eq = shift_equivalent(&dc, LAMBDA).unwrap();
    let q = PMat::<f64, Const<3>>::identity() * 1e-2;
    bench(
        g,
        "delta/directional/f64/3".into(),
        DeltaRls::new(dc.clone(), Directional::new(0.9995)).unwrap(),
        &regs,
    );
    bench(
        g,
        "shift/directional/f64/3".into(),
        ShiftRls::new(eq.config.clone(), Directional::new(0.9995)).unwrap(),
        &regs,
    );
    bench(
        g,
        "delta/random_walk/f64/3".into(),
        DeltaRls::new(dc.clone(), RandomWalk::new(q)).unwrap(),
        &regs,
    );
    bench(
        g,
        "delta/exp+trace_bounds/f64/3".into(),
        DeltaRls::new(
            dc.clone(),
            Chain(ExpForgetting::rate(LAMBDA), TraceBounds::at_most(1e5)),
        )
        .unwrap(),
        &regs,
    );
    bench(
        g,
        "shift/constant_trace/f64/3".into(),
        ShiftRls::new(eq.config, ConstantTrace::new(3.0, 1e-3)).unwrap(),
        &regs,
    );
}

/// Calibration point, not an estimator of the crate: the research note's hand-rolled
/// `[[f64; N]; N]` shift update (upper triangle + mirror, no guards, no checks), timed exactly like
/// the others, so the reports can state how far the guarded generic kernel is from the bare
/// arithmetic on the same (shared, noisy) machine. Id `rls_step/reference/hand-rolled/f64/<n>`.
fn reference<const N: usize>(g: &mut BenchmarkGroup<'_, WallTime>) {
    let regs = inputs::<f64, Const<N>>(Const::<N>);
    let phis: Vec<([f64; N], f64)> = regs
        .iter()
        .map(|r| (core::array::from_fn(|i| r.phi[i]), r.y))
        .collect();
    let lz = 1.0 - DT * LAMBDA;
    let mut p0 = [[0.0f64; N]; N];
    for (i, row) in p0.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    g.bench_function(format!("reference/hand-rolled/f64/{N}"), |b| {
        b.iter_custom(|iters| {
            batched(iters, |m| {
                let (mut p, mut th) = (p0, [0.0f64; N]);
                let inv = 1.0 / lz;
                let start = Instant::now();
                for (phi, y) in &phis[..m] {
                    let phi = black_box(*phi);
                    let mut e = *y;
                    for i in 0..N {
                        e -= phi[i] * th[i];
                    }
                    let mut gv = [0.0; N];
                    for i in 0..N {
                        for j in 0..N {
                            gv[i] += p[i][j] * phi[j];
                        }
                    }
                    let mut den = lz;
                    for i in 0..N {
                        den += phi[i] * gv[i];
                    }
                    let k = 1.0 / den;
                    for i in 0..N {
                        th[i] += k * gv[i] * e;
                        for j in i..N {
                            let v = (p[i][j] - k * gv[i] * gv[j]) * inv;
                            p[i][j] = v;
                            p[j][i] = v;
                        }
                    }
                }
                black_box((&p, &th));
                start.elapsed()
            })
        })
    });
}

/// `rls_step/lanes/<W>/<form>/symmetric/f64/3` (module docs).
fn lanes(g: &mut BenchmarkGroup<'_, WallTime>) {
    const N: usize = 3;
    let regs = inputs::<f64, Const<N>>(Const::<N>);
    // Input i of lane l is regs[(i + 64 l) mod 256]: W different trajectories.
    let lane_in: Vec<([Lanes<f64, WIDTH>; N], Lanes<f64, WIDTH>)> = (0..BATCH)
        .map(|i| {
            let r = |l: usize| &regs[(i + 64 * l) % BATCH];
            (
                core::array::from_fn(|j| Lanes(core::array::from_fn(|l| r(l).phi[j]))),
                Lanes(core::array::from_fn(|l| r(l).y)),
            )
        })
        .collect();
    let dc = delta_cfg::<f64, Const<N>>(Const::<N>, UpdateForm::Symmetric);
    let eq = shift_equivalent(&dc, LAMBDA).expect("valid mapping");
    let delta = DeltaRls::new(dc, ExpForgetting::rate(LAMBDA)).unwrap();
    let shift = ShiftRls::new(eq.config, eq.forgetting).unwrap();
    let all = (1u64 << WIDTH) - 1;
    for (form, est) in [
        ("delta", RlsLanes::<f64, N, WIDTH>::from_rls(&delta)),
        ("shift", RlsLanes::<f64, N, WIDTH>::from_rls(&shift)),
    ] {
        let est = est.expect("the symmetric update with exponential forgetting has a lane form");
        // The trajectory is deterministic: check it once, outside the timing.
        let mut probe = est.clone();
        for (k, (phi, y)) in lane_in.iter().enumerate() {
            probe
                .update(k as u64, phi, *y, all)
                .unwrap_or_else(|f| panic!("lanes/{form}: guard {} at {k}", f.guard));
        }
        g.bench_function(format!("lanes/{WIDTH}/{form}/symmetric/f64/{N}"), |b| {
            b.iter_custom(|iters| {
                // One iteration = one group update = WIDTH run-updates; report per run-update.
                let total = batched(iters, |m| {
                    let mut e = est.clone();
                    // The instruction set the lanes engine picks at run time.
                    fdi::lanes::with_widest_isa(|| {
                        let start = Instant::now();
                        for (k, (phi, y)) in lane_in[..m].iter().enumerate() {
                            let _ = black_box(e.update(k as u64, black_box(phi), *y, all));
                        }
                        start.elapsed()
                    })
                });
                total / WIDTH as u32
            })
        });
    }
}

fn rls_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("rls_step");
    reference::<3>(&mut g);
    reference::<10>(&mut g);
    lanes(&mut g);
    for_scalars(&mut g);
    modifiers(&mut g);
    g.finish();
}

fn for_scalars(g: &mut BenchmarkGroup<'_, WallTime>) {
    fn one<T: Real>(g: &mut BenchmarkGroup<'_, WallTime>) {
        sizes::<T, _>(g, Const::<2>, "2");
        sizes::<T, _>(g, Const::<3>, "3");
        sizes::<T, _>(g, Const::<4>, "4");
        sizes::<T, _>(g, Const::<8>, "8");
        sizes::<T, _>(g, Const::<10>, "10");
        for n in [8, 10, 32, 50, 128] {
            sizes::<T, _>(g, Dyn(n), &format!("dyn{n}"));
        }
    }
    one::<f64>(g);
    one::<f32>(g);
    // Fixed point: the paper's size, and n = 10 for Q31, Const only (the inputs are O(1), P(0) ≈ 1e4
    // fits). Q15 at n = 10 loses positive definiteness of P within 11 updates on these inputs (its
    // 15 fractional bits do not resolve the shrinking P; docs/numerics.md, "Fixed point"), so it has
    // no n = 10 id: the trajectory check below would stop the bench.
    sizes::<Q31, _>(g, Const::<3>, "3");
    sizes::<Q31, _>(g, Const::<10>, "10");
    sizes::<Q15, _>(g, Const::<3>, "3");
}

fn config() -> Criterion {
    // Short defaults for a shared 2-core machine; command-line flags override them.
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(1))
        .sample_size(30)
}

criterion_group! { name = benches; config = config(); targets = rls_step }
criterion_main!(benches);
