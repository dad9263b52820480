//! Size of the whitened and scaled residual tests under H0, and what they are for.
//!
//! One decision per run (the first window entirely `LATE` samples after the reference), R
//! independent runs, so the alarm count is Binomial(R, size) and its 99.9 % Clopper–Pearson interval
//! is a real interval for the size:
//! * white N(0, σ²) input: `Whitened` (χ², Student), `Scaled` (χ², Student) and both composed keep
//!   the nominal α = 0.1 inside the interval;
//! * AR(1) ρ = 0.8 input: the plain χ² test's size is far outside (so this harness can fail), the
//!   whitened one is back inside;
//! * a variance ramp of ±30 % over the run: the plain χ² test alarms nearly always, the scaled χ² and
//!   Student tests (half-life 100 samples) are back at α.
#![cfg(feature = "std")]

use fdi_tests::metrics::clopper_pearson;
use fdi_tests::{
    ChiSquare, ChiSquareConfig, Reference, ScaleConfig, Scaled, Student, StudentConfig,
    WhitenConfig, Whitened,
};
use fdi_traits::testing::{rng, standard_normal};
use fdi_traits::{Decision, Observation, ResidualTest};

const ALPHA: f64 = 0.1;
const RUNS: u64 = 3000;
const REF: Reference = Reference::Window {
    start: 20,
    len: 1000,
};
const WINDOW: usize = 50;
/// Samples between the end of the reference and the counted window's start (3 half-lives of the
/// scale, so its EWMA no longer remembers the reference variance).
const LATE: u64 = 1500;
const HALF_LIFE: f64 = 500.0;

fn chi2() -> Box<dyn ResidualTest<f64>> {
    Box::new(
        ChiSquare::<f64>::new(ChiSquareConfig {
            window: WINDOW,
            alpha: ALPHA,
            reference: REF,
            ..Default::default()
        })
        .unwrap(),
    )
}

fn student() -> Box<dyn ResidualTest<f64>> {
    Box::new(
        Student::<f64>::new(StudentConfig {
            window: WINDOW,
            alpha: ALPHA,
            reference: REF,
            ..Default::default()
        })
        .unwrap(),
    )
}

fn whiten(t: Box<dyn ResidualTest<f64>>) -> Box<dyn ResidualTest<f64>> {
    Box::new(
        Whitened::new(
            t,
            WhitenConfig {
                max_order: 10,
                reference: REF,
            },
        )
        .unwrap(),
    )
}

fn scale(t: Box<dyn ResidualTest<f64>>) -> Box<dyn ResidualTest<f64>> {
    scale_h(t, HALF_LIFE)
}

fn scale_h(t: Box<dyn ResidualTest<f64>>, half_life: f64) -> Box<dyn ResidualTest<f64>> {
    Box::new(
        Scaled::new(
            t,
            ScaleConfig {
                half_life,
                reference: REF,
            },
        )
        .unwrap(),
    )
}

enum Input {
    White,
    Ar1(f64),
    /// σ from 0.7 to 1.3 linearly over the run.
    Ramp,
}

/// Alarm count of each test over RUNS runs, one decision per run.
fn alarms(tests: &mut [Box<dyn ResidualTest<f64>>], input: Input, seed: u64) -> Vec<u64> {
    let (start, len) = (20u64, 1000u64);
    let decide = start + len + LATE + WINDOW as u64 - 1;
    let steps = decide + 1;
    let mut count = vec![0u64; tests.len()];
    for run in 0..RUNS {
        let mut r = rng(seed * 1_000_003 + run);
        tests.iter_mut().for_each(|t| t.reset());
        let mut x = 0.0;
        for k in 0..steps {
            let v = standard_normal(&mut r);
            let e = match input {
                Input::White => 2.5e-3 * v,
                Input::Ar1(rho) => {
                    x = rho * x + v;
                    x
                }
                Input::Ramp => (0.7 + 0.6 * k as f64 / steps as f64) * v,
            };
            let o = Observation::of_residual(k, e);
            for (t, c) in tests.iter_mut().zip(count.iter_mut()) {
                let d = t.update(&o);
                if k == decide {
                    assert!(
                        matches!(d, Decision::NoFault { .. } | Decision::Alarm { .. }),
                        "{}: {d:?}",
                        t.name()
                    );
                    *c += d.is_alarm() as u64;
                }
            }
        }
    }
    count
}

fn interval(k: u64) -> fdi_tests::metrics::Interval {
    clopper_pearson(k, RUNS, 0.999).unwrap()
}

#[test]
fn white_gaussian_input_keeps_the_size() {
    let mut tests = vec![
        whiten(chi2()),
        whiten(student()),
        scale(chi2()),
        scale(student()),
        whiten(scale(chi2())),
        chi2(),
    ];
    let labels = [
        "whiten chi2",
        "whiten student",
        "scale chi2",
        "scale student",
        "both chi2",
        "chi2",
    ];
    let count = alarms(&mut tests, Input::White, 1);
    eprintln!(
        "white input, alarms in {RUNS} runs: {:?}",
        labels.iter().zip(&count).collect::<Vec<_>>()
    );
    for (l, &c) in labels.iter().zip(&count) {
        let ci = interval(c);
        assert!(
            ci.contains(ALPHA),
            "{l}: {c} alarms in {RUNS} runs, 99.9 % CP [{}, {}] misses α = {ALPHA}",
            ci.low,
            ci.high
        );
    }
}

#[test]
fn coloured_input_breaks_the_plain_test_and_whitening_repairs_it() {
    let mut tests = vec![chi2(), whiten(chi2()), student(), whiten(student())];
    let count = alarms(&mut tests, Input::Ar1(0.8), 2);
    eprintln!("AR(1) 0.8, alarms in {RUNS} runs (chi2, whitened, student, whitened): {count:?}");
    let plain = interval(count[0]);
    assert!(
        plain.low > 2.0 * ALPHA,
        "plain χ² on AR(1) 0.8: {} alarms in {RUNS}",
        count[0]
    );
    assert!(
        interval(count[2]).low > 2.0 * ALPHA,
        "plain Student: {}",
        count[2]
    );
    for (l, c) in [("whitened chi2", count[1]), ("whitened student", count[3])] {
        let ci = interval(c);
        assert!(
            ci.contains(ALPHA),
            "{l}: {c} alarms in {RUNS}, CP [{}, {}]",
            ci.low,
            ci.high
        );
    }
}

#[test]
fn variance_ramp_is_absorbed_by_the_scale() {
    // The ramp is steep for these short runs (σ × 1.86 over 2.6 half-lives of 1000 samples): a
    // half-life of 100 samples follows it with a lag of ≈ 1.4 H.
    let mut tests = vec![chi2(), scale_h(chi2(), 100.0), scale_h(student(), 100.0)];
    let count = alarms(&mut tests, Input::Ramp, 3);
    eprintln!("ramp, alarms in {RUNS} runs (chi2, scaled chi2, scaled student): {count:?}");
    assert!(
        interval(count[0]).low > 3.0 * ALPHA,
        "plain χ² on the ramp: {}",
        count[0]
    );
    assert!(
        interval(count[1]).contains(ALPHA),
        "scaled χ² on the ramp: {} alarms in {RUNS}",
        count[1]
    );
    assert!(
        interval(count[2]).contains(ALPHA),
        "scaled Student on the ramp: {}",
        count[2]
    );
}
