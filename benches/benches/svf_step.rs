//! `svf_step/<form>/<scalar>/<order>`: one sample of a state-variable filter 1/(δ + η)ᴺ (SPEC 3.1)
//! — read the filter state [δᴺ⁻¹s_f, …, s_f] (what a structure builds φ from), then advance it
//! with the next input — in the delta, state-space shift and direct-form realisations, f64, f32 and
//! the fixed-point q31, q15 (in ρ = δ/η, the scaled coordinates fixed point runs in), orders 1–4
//! (`paper2` uses 2, `full3` 3).
//!
//! η = 300 s⁻¹, dt = 0.1 ms (SPEC 7). Input: 1000 N(0, 1) samples, fixed seed, converted to the
//! scalar outside the timed closure; each iteration filters all 1000 (criterion's µs per iteration =
//! ns per sample; `Throughput::Elements`). The filter state carries over between iterations (the
//! filter is stable, so it stays in its steady range).
//!
//! Run: `cargo bench -p fdi-benches --bench svf_step -- --warm-up-time 1 --measurement-time 2`

use std::hint::black_box;

use criterion::{
    BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main, measurement::WallTime,
};
use fdi::delta::Svf;
use fdi::traits::fixed::{Q15, Q31};
use fdi::traits::{Delta, DirectForm, Form, Real, Shift};
use fdi_benches::{BATCH, gaussian};

const ETA: f64 = 300.0;
const DT: f64 = 1e-4;

fn one<T: Real, F: Form, const N: usize>(g: &mut BenchmarkGroup<'_, WallTime>, input: &[f64]) {
    // Fixed point runs the filter in ρ = δ/η (states of the input's magnitude), as the scaled
    // structures do; floating point the plain δ filter.
    let sigma = if T::NAME.starts_with('q') { ETA } else { 1.0 };
    let f = Svf::<T, F, N>::with_time_scale(ETA, DT, sigma).expect("η·dt = 0.03 is a valid filter");
    let data: Vec<T> = input.iter().map(|&s| T::lit(s)).collect();
    let mut x = f.init();
    for &s in &data {
        f.step(&mut x, s);
    }
    let id = format!("{}/{}/{}", F::KIND.name(), T::NAME, N);
    g.bench_function(id, |b| {
        b.iter(|| {
            let mut acc = T::zero();
            for &s in &data {
                let out = f.output(&x);
                acc += out[0];
                f.step(&mut x, black_box(s));
            }
            black_box(acc)
        })
    });
}

fn orders<T: Real, F: Form>(g: &mut BenchmarkGroup<'_, WallTime>, input: &[f64]) {
    one::<T, F, 1>(g, input);
    one::<T, F, 2>(g, input);
    one::<T, F, 3>(g, input);
    one::<T, F, 4>(g, input);
}

fn forms<T: Real>(g: &mut BenchmarkGroup<'_, WallTime>, input: &[f64]) {
    orders::<T, Delta>(g, input);
    orders::<T, Shift>(g, input);
    orders::<T, DirectForm>(g, input);
}

fn benches(c: &mut Criterion) {
    let input = gaussian(BATCH, 11);
    let mut g = c.benchmark_group("svf_step");
    g.throughput(Throughput::Elements(BATCH as u64));
    forms::<f64>(&mut g, &input);
    forms::<f32>(&mut g, &input);
    forms::<Q31>(&mut g, &input);
    forms::<Q15>(&mut g, &input);
    g.finish();
}

criterion_group!(svf, benches);
criterion_main!(svf);
