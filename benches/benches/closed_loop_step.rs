//! `closed_loop_step/<form>/<scalar>/paper`: one sample of the whole simulated experiment — the
//! `paper` MLV plant (exact ZOH), the reference controller (SPEC 2.3), the PRBS excitation, the
//! 1 µm measurement noise (ChaCha8) through `fdi::sim::SimSource`, then the detector of
//! `pipeline_step` (`paper2` + RLS + χ²/Fisher/Student) — exactly what `fdi run` executes per sample.
//! `closed_loop_step/plant-only/f64/paper` is the same source without a detector, for reading the
//! split.
//!
//! The run is fault-free (the `null` run of the default seed) so it is stationary; the source and
//! detector are first advanced `WARM` = 12 000 samples (past the tests' reference window), then each
//! iteration continues the same run by 1000 samples (µs per iteration = ns per sample).
//! Target (issue 7): ≤ 100 ns per sample.
//!
//! `closed_loop_step/lanes/<W>/<form>/f64/paper` (issue 13): W = `fdi::lanes::WIDTH` simulated
//! runs (0..W of the null stream) through the lock-step group, their closed loops in lock-step too
//! (`SimSource::into_lanes`); time per **run-sample** (the group's time / W).
//! `closed_loop_step/plant-only/lanes/<W>/f64/paper` is that lock-step source alone, per
//! run-sample, next to `plant-only/f64/paper`.
//!
//! Run: `cargo bench -p fdi-benches --bench closed_loop_step -- --warm-up-time 1 --measurement-time 2`

use std::hint::black_box;

use criterion::{
    BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main, measurement::WallTime,
};
use fdi::calibration::nominal_bank;
use fdi::detector::{Detector, Source};
use fdi::engine::{DetectorVisitor, visit_detector};
use fdi::engine::{FormName, ScalarName};
use fdi::error::AppError;
use fdi::experiment::Experiment;
use fdi::plugins::{BuiltinEstimators, BuiltinStructures};
use fdi::registry::Scalar;
use fdi::sim::{RunKind, SimSource};
use fdi::traits::{Estimator, ModelStructure, ParamAlloc};
use fdi_benches::{BATCH, FORMS, SCALARS, WARM, form_name, scalar_name, scenario};
use nalgebra::DefaultAllocator;

struct Bench<'g, 'c, 'e> {
    group: &'g mut BenchmarkGroup<'c, WallTime>,
    id: String,
    exp: &'e Experiment,
}

impl DetectorVisitor for Bench<'_, '_, '_> {
    type Output = ();
    fn visit<M, E>(self, mut det: Detector<M, E>) -> Result<(), AppError>
    where
        M: ModelStructure + 'static,
        M::T: Scalar,
        E: Estimator<T = M::T, Np = M::Np> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        let mut src = SimSource::new(self.exp, 0, RunKind::Null)?;
        for k in 0..WARM {
            let s = src.next(k)?;
            det.step(k, s.u, s.y)?;
        }
        let mut k = WARM;
        self.group.bench_function(self.id, |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for _ in 0..BATCH {
                    let s = src.next(k).expect("the reference loop is stable");
                    let v = det.step(k, s.u, s.y).expect("fault-free run");
                    acc += v.eps;
                    k += 1;
                }
                black_box(acc)
            })
        });
        Ok(())
    }
}

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("closed_loop_step");
    group.throughput(Throughput::Elements(BATCH as u64));
    {
        let exp = scenario(FORMS[0], SCALARS[0]);
        let mut src = SimSource::new(&exp, 0, RunKind::Null).expect("the reference loop builds");
        let mut k = 0u64;
        while k < WARM {
            src.next(k).expect("stable");
            k += 1;
        }
        group.bench_function("plant-only/f64/paper", |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for _ in 0..BATCH {
                    let s = src.next(k).expect("the reference loop is stable");
                    acc += s.y;
                    k += 1;
                }
                black_box(acc)
            })
        });
    }
    // plant-only/lanes/<W>/f64/paper: the same source for runs 0..W in lock-step
    // (`SimSource::into_lanes`, the plant's `Plant::lanes`), per run-sample.
    {
        let exp = scenario(FORMS[0], SCALARS[0]);
        let mut src = lane_sources(&exp);
        let w = src.width();
        let mut out = vec![
            fdi::detector::Sample {
                w: 0.0,
                u: 0.0,
                y: 0.0
            };
            w
        ];
        let mut k = 0u64;
        while k < WARM {
            src.next(k, &mut out).expect("stable");
            k += 1;
        }
        group.bench_function(format!("plant-only/lanes/{w}/f64/paper"), |b| {
            b.iter_custom(|iters| {
                let start = std::time::Instant::now();
                let mut acc = 0.0;
                for _ in 0..iters {
                    for _ in 0..BATCH {
                        src.next(k, &mut out).expect("the reference loop is stable");
                        acc += out[0].y;
                        k += 1;
                    }
                }
                black_box(acc);
                start.elapsed() / w as u32
            })
        });
    }
    for scalar in SCALARS {
        for form in FORMS {
            let exp = scenario(form, scalar);
            let job = Bench {
                group: &mut group,
                id: format!("{}/{}/paper", form_name(form), scalar_name(scalar)),
                exp: &exp,
            };
            visit_detector::<BuiltinStructures, BuiltinEstimators, _>(
                &exp.model,
                &nominal_bank(&exp),
                job,
            )
            .expect("the reference detector builds");
        }
    }
    // closed_loop_step/lanes/<W>/<form>/f64/paper: WIDTH simulated runs (0..W, null stream) in
    // lock-step; time per run-sample.
    let w = fdi::lanes::WIDTH;
    for form in [FormName::Delta, FormName::Shift] {
        let exp = scenario(form, ScalarName::F64);
        let mut timed = fdi_benches::lane_group(&exp, &nominal_bank(&exp), lane_sources(&exp))
            .expect("the reference scenario runs in lock-step");
        group.bench_function(format!("lanes/{w}/{}/f64/paper", form_name(form)), |b| {
            b.iter_custom(&mut timed)
        });
    }
    group.finish();
}

/// Runs 0..WIDTH of the null stream as one lock-step source (the study's path).
fn lane_sources(exp: &Experiment) -> Box<dyn fdi::lanes::LaneSource> {
    SimSource::into_lanes(
        (0..fdi::lanes::WIDTH as u64)
            .map(|l| SimSource::new(exp, l, RunKind::Null).expect("the reference loop builds"))
            .collect(),
    )
}

criterion_group!(closed_loop, benches);
criterion_main!(closed_loop);
