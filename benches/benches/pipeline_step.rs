//! `pipeline_step/<form>/<scalar>/paper2`: one sample of the detector the reference scenario runs —
//! `paper2` regression (filters), estimator update (delta RLS for `delta`, the equivalent shift RLS
//! for `shift` and `direct`, SPEC 4.2) and the three window tests χ², Fisher, Student of the default
//! scenario (window 100, reference window [0.5, 1.0) s) — through `fdi::detector::Detector::step`,
//! the application's per-sample path (including the f64 → scalar conversion at the ADC boundary).
//!
//! The detector comes from `fdi::engine::visit_detector` (the one construction path `fdi run`
//! uses: the same monomorphised type). Input: a fault-free closed-loop record of the `paper` plant (f64, fixed seed), simulated
//! outside the timed closure. The detector is first run over the first `WARM` = 12 000 samples, past
//! the reference window, so the timed samples take the monitoring path (every test computes its
//! statistic). Each iteration then processes 1000 samples, cycling through the next 2¹⁶ of the
//! record (µs per iteration = ns per sample). Target (issue 7): `delta/f64` ≤ 60 ns per sample.
//!
//! For reading the split: `pipeline_step/<form>/<scalar>/paper2-no-tests` is the same detector with
//! an empty test bank (structure + estimator + the detector's per-sample bookkeeping), and
//! `pipeline_step/<form>/<scalar>/paper2-regress-update` the structure's `regress` and the
//! estimator's `update` called directly, without the detector.
//!
//! `pipeline_step/lanes/<W>/<form>/f64/paper2` (issue 13): the lock-step lanes engine's group of
//! W = `fdi::lanes::WIDTH` runs (`fdi::engine::DetectorFactory::make_group`), each lane replaying
//! its own fault-free record (runs 0..W), with the same tests and warm-up; the time is per
//! **run-sample** (the group's time / W), i.e. comparable with the scalar id of the same form.
//!
//! Run: `cargo bench -p fdi-benches --bench pipeline_step -- --warm-up-time 1 --measurement-time 2`

use std::hint::black_box;

use criterion::{
    BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main, measurement::WallTime,
};
use fdi::calibration::nominal_bank;
use fdi::detector::Detector;
use fdi::engine::{DetectorVisitor, visit_detector};
use fdi::engine::{FormName, ScalarName};
use fdi::error::AppError;
use fdi::plugins::{BuiltinEstimators, BuiltinStructures};
use fdi::registry::Scalar;
use fdi::traits::{Estimator, ModelStructure, ParamAlloc, Real};
use fdi_benches::{BATCH, CYCLE, FORMS, SCALARS, WARM, form_name, record, scalar_name, scenario};
use nalgebra::DefaultAllocator;

struct Bench<'g, 'c> {
    group: &'g mut BenchmarkGroup<'c, WallTime>,
    id: String,
    /// Time the structure's `regress` and the estimator's `update` alone (no detector around them).
    split: bool,
    u: &'g [f64],
    y: &'g [f64],
}

impl DetectorVisitor for Bench<'_, '_> {
    type Output = ();
    fn visit<M, E>(self, mut det: Detector<M, E>) -> Result<(), AppError>
    where
        M: ModelStructure + 'static,
        M::T: Scalar,
        E: Estimator<T = M::T, Np = M::Np> + 'static,
        DefaultAllocator: ParamAlloc<M::Np>,
    {
        if self.split {
            let (model, st, est) = det.parts_mut();
            // the ADC boundary as `Detector::step` does it (scaled coordinates divide first)
            let [su, sy] = model.sample_scale();
            let lit = <M::T as Real>::lit;
            for k in 0..WARM {
                let i = k as usize;
                let reg = model.regress(st, k, lit(self.u[i] / su), lit(self.y[i] / sy));
                est.update(&reg)?;
            }
            let (u, y) = (self.u, self.y);
            let mut k = WARM;
            self.group.bench_function(self.id, |b| {
                b.iter(|| {
                    let mut acc = 0.0;
                    for _ in 0..BATCH {
                        let i = WARM as usize + (k - WARM) as usize % CYCLE;
                        let reg = model.regress(
                            st,
                            k,
                            lit(black_box(u[i]) / su),
                            lit(black_box(y[i]) / sy),
                        );
                        acc += est.update(&reg).expect("fault-free record").error.to_f64();
                        k += 1;
                    }
                    black_box(acc)
                })
            });
            return Ok(());
        }
        for k in 0..WARM {
            let i = k as usize;
            det.step(k, self.u[i], self.y[i])?;
        }
        let (u, y) = (self.u, self.y);
        let mut k = WARM;
        self.group.bench_function(self.id, |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for _ in 0..BATCH {
                    let i = WARM as usize + (k - WARM) as usize % CYCLE;
                    let v = det
                        .step(k, black_box(u[i]), black_box(y[i]))
                        .expect("fault-free record");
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
    let base = scenario(FORMS[0], SCALARS[0]);
    let (u, y) = record(&base, WARM as usize + CYCLE).expect("the reference closed loop runs");
    let mut group = c.benchmark_group("pipeline_step");
    group.throughput(Throughput::Elements(BATCH as u64));
    for scalar in SCALARS {
        for form in FORMS {
            let exp = scenario(form, scalar);
            for (suffix, bank, split) in [
                ("", nominal_bank(&exp), false),
                ("-no-tests", Vec::new(), false),
                ("-regress-update", Vec::new(), true),
            ] {
                let job = Bench {
                    group: &mut group,
                    id: format!("{}/{}/paper2{suffix}", form_name(form), scalar_name(scalar)),
                    split,
                    u: &u,
                    y: &y,
                };
                visit_detector::<BuiltinStructures, BuiltinEstimators, _>(&exp.model, &bank, job)
                    .expect("the reference detector builds");
            }
        }
    }
    // pipeline_step/lanes/<W>/<form>/f64/paper2: WIDTH runs in lock-step, each replaying its own
    // fault-free record (runs 0..W of the null stream); time per run-sample.
    let w = fdi::lanes::WIDTH;
    let replays: Vec<fdi_benches::Replay> = (0..w as u64)
        .map(|l| {
            fdi_benches::record_run(&base, l, WARM as usize + CYCLE).expect("the closed loop runs")
        })
        .collect();
    for form in [FormName::Delta, FormName::Shift] {
        let exp = scenario(form, ScalarName::F64);
        let srcs = fdi::lanes::EachLane(
            replays
                .iter()
                .map(|r| fdi_benches::Replay {
                    u: r.u.clone(),
                    y: r.y.clone(),
                })
                .collect(),
        );
        let mut timed = fdi_benches::lane_group(&exp, &nominal_bank(&exp), Box::new(srcs))
            .expect("the reference scenario runs in lock-step");
        group.bench_function(format!("lanes/{w}/{}/f64/paper2", form_name(form)), |b| {
            b.iter_custom(&mut timed)
        });
    }
    group.finish();
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
