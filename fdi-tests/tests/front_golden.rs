//! Bit-for-bit regression of the residual tests' front end and statistics.
//!
//! Every residual-stream test (χ², both Fisher forms, Student, both CUSUMs, GLR, Page–Hinkley) runs
//! in f32 and f64 on fixed pseudo-random streams that exercise the whole front end: a reference
//! window with invalid samples inside it, a known reference, the normalised input with a zero and a
//! NaN scale, runs of NaN and ∞ under both NaN policies, a reference without spread, restarts after
//! alarms, and a `reset()` followed by a replay. Each run is summarised by an FNV-1a hash of every
//! decision (variant, statistic bits, bounds bits) and by the count of each variant, and compared
//! with `tests/data/front_golden.txt`, a GOLDEN REGRESSION FILE generated from the code before the
//! front end took over the standardisation (issue 10, item 7).
//!
//! Thresholds are calibrated bounds or the sequential tests' `h`, never nominal α-quantiles, so the
//! file depends on the front end and the statistics only, not on the quantile code.
//!
//! A deliberate change of behaviour regenerates the file with
//! `FDI_BLESS_GOLDEN=1 cargo test -p fdi-tests --test front_golden` (say why in the commit).

use fdi_tests::{
    ChiSquare, ChiSquareConfig, Cusum, CusumConfig, CusumVariance, CusumVarianceConfig, Fisher,
    FisherConfig, FisherForm, Glr, GlrConfig, Mode, NanPolicy, PageHinkley, PageHinkleyConfig,
    Reference, ResidualInput, Student, StudentConfig, Threshold,
};
use fdi_traits::{Bounds, Decision, Innovation, Observation, Real, ResidualTest};

const N: u64 = 1200;
const REPLAY: u64 = 400;
const MEAN: f64 = 2e-4;
const SIGMA: f64 = 1e-3;

/// splitmix64: a portable, exactly reproducible generator.
struct Rng(u64);

impl Rng {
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
    /// Irwin–Hall with 12 terms: mean 0, variance 1, arithmetic only (no libm).
    fn normal(&mut self) -> f64 {
        (0..12).map(|_| self.uniform()).sum::<f64>() - 6.0
    }
}

/// One sample of the stream: (ε, scale) in f64.
#[derive(Clone, Copy)]
struct Sample {
    error: f64,
    scale: f64,
}

/// The stream: noise around MEAN with σ = SIGMA, a mean step of 2σ at 800, σ × 3 from 1000, NaN at
/// 50 (before the reference), 230..233 (inside it), 500, 501 (monitoring), +∞ at 600; normalising
/// scale 1 + u/2 with 0 at 650 and NaN at 700. `flat_reference`: ε = MEAN exactly before 320.
fn stream(seed: u64, flat_reference: bool) -> Vec<Sample> {
    let mut rng = Rng(seed);
    (0..N)
        .map(|k| {
            let z = rng.normal();
            let u = rng.uniform();
            let mut error = match k {
                _ if flat_reference && k < 320 => MEAN,
                0..800 => MEAN + SIGMA * z,
                800..1000 => MEAN + 2.0 * SIGMA + SIGMA * z,
                _ => MEAN + 3.0 * SIGMA * z,
            };
            if matches!(k, 50 | 230..233 | 500 | 501) {
                error = f64::NAN;
            }
            if k == 600 {
                error = f64::INFINITY;
            }
            let scale = match k {
                650 => 0.0,
                700 => f64::NAN,
                _ => 1.0 + 0.5 * u,
            };
            Sample { error, scale }
        })
        .collect()
}

#[derive(Default)]
struct Summary {
    hash: u64,
    counts: [usize; 4],
}

impl Summary {
    fn new() -> Self {
        Summary {
            hash: 0xcbf2_9ce4_8422_2325,
            counts: [0; 4],
        }
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.hash ^= x as u64;
            self.hash = self.hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn push(&mut self, d: &Decision) {
        let (tag, s, b) = match *d {
            Decision::Warmup => (0u8, 0.0, Bounds::upper(0.0)),
            Decision::NoFault { statistic, bounds } => (1, statistic, bounds),
            Decision::Alarm { statistic, bounds } => (2, statistic, bounds),
            Decision::Invalid => (3, 0.0, Bounds::upper(0.0)),
        };
        self.counts[tag as usize] += 1;
        self.bytes(&[tag]);
        if tag == 1 || tag == 2 {
            self.bytes(&s.to_bits().to_le_bytes());
            self.bytes(&b.lower.to_bits().to_le_bytes());
            self.bytes(&b.upper.to_bits().to_le_bytes());
        }
    }
}

/// Runs `t` over the stream, resets it and replays the first REPLAY samples.
fn run<T: Real>(t: &mut dyn ResidualTest<T>, xs: &[Sample]) -> Summary {
    let mut s = Summary::new();
    let mut feed = |t: &mut dyn ResidualTest<T>, k: u64| {
        let x = xs[k as usize];
        let inn = Innovation {
            k,
            error: T::lit(x.error),
            scale: T::lit(x.scale),
        };
        s.push(&t.update(&Observation::of_innovation(inn)));
    };
    for k in 0..N {
        feed(t, k);
    }
    t.reset();
    for k in 0..REPLAY {
        feed(t, k);
    }
    s
}

/// (front-end label, reference, input, NaN policy, flat reference)
type Front = (&'static str, Reference, ResidualInput, NanPolicy, bool);

fn fronts() -> [Front; 4] {
    let window = Reference::Window {
        start: 100,
        len: 200,
    };
    [
        (
            "window_raw_invalid",
            window,
            ResidualInput::Raw,
            NanPolicy::Invalid,
            false,
        ),
        (
            "window_normalised_alarm2",
            window,
            ResidualInput::Normalised,
            NanPolicy::AlarmAfter(2),
            false,
        ),
        (
            "known_raw_alarm3",
            Reference::Known {
                mean: MEAN,
                sigma: SIGMA,
            },
            ResidualInput::Raw,
            NanPolicy::AlarmAfter(3),
            false,
        ),
        (
            "flat_reference",
            window,
            ResidualInput::Raw,
            NanPolicy::Invalid,
            true,
        ),
    ]
}

fn tests<T: Real>(
    reference: Reference,
    input: ResidualInput,
    nan: NanPolicy,
) -> Vec<(&'static str, Box<dyn ResidualTest<T>>)> {
    let cal = |lo: f64, hi: f64| Threshold::Calibrated(Bounds::two_sided(lo, hi));
    let chi2 = ChiSquareConfig {
        window: 20,
        reference,
        threshold: cal(8.0, 35.0),
        input,
        nan,
        ..Default::default()
    };
    let fisher = FisherConfig {
        window: 20,
        reference,
        threshold: cal(0.4, 1.8),
        input,
        nan,
        ..Default::default()
    };
    let student = StudentConfig {
        window: 20,
        reference,
        threshold: cal(-2.0, 2.0),
        input,
        nan,
        ..Default::default()
    };
    let cusum = CusumConfig {
        h: 4.0,
        reference,
        input,
        nan,
        ..Default::default()
    };
    let cusum_var = CusumVarianceConfig {
        h: 4.0,
        reference,
        input,
        nan,
        ..Default::default()
    };
    let glr = GlrConfig {
        window: 30,
        h: 6.0,
        reference,
        input,
        nan,
        ..Default::default()
    };
    let ph = PageHinkleyConfig {
        h: 4.0,
        reference,
        input,
        nan,
        ..Default::default()
    };
    vec![
        ("chi2", Box::new(ChiSquare::<T>::new(chi2).unwrap()) as _),
        (
            "chi2_upper",
            Box::new(
                ChiSquare::<T>::new(ChiSquareConfig {
                    mode: Mode::Upper,
                    threshold: Threshold::Calibrated(Bounds::upper(30.0)),
                    ..chi2
                })
                .unwrap(),
            ) as _,
        ),
        ("fisher", Box::new(Fisher::<T>::new(fisher).unwrap()) as _),
        (
            "fisher_ms",
            Box::new(
                Fisher::<T>::new(FisherConfig {
                    form: FisherForm::MeanSquare,
                    ..fisher
                })
                .unwrap(),
            ) as _,
        ),
        (
            "student",
            Box::new(Student::<T>::new(student).unwrap()) as _,
        ),
        ("cusum", Box::new(Cusum::<T>::new(cusum).unwrap()) as _),
        (
            "cusum_upper_norestart",
            Box::new(
                Cusum::<T>::new(CusumConfig {
                    mode: Mode::Upper,
                    restart: false,
                    ..cusum
                })
                .unwrap(),
            ) as _,
        ),
        (
            "cusum_var",
            Box::new(CusumVariance::<T>::new(cusum_var).unwrap()) as _,
        ),
        ("glr", Box::new(Glr::<T>::new(glr).unwrap()) as _),
        (
            "glr_upper_restart",
            Box::new(
                Glr::<T>::new(GlrConfig {
                    mode: Mode::Upper,
                    restart: true,
                    ..glr
                })
                .unwrap(),
            ) as _,
        ),
        (
            "page_hinkley",
            Box::new(PageHinkley::<T>::new(ph).unwrap()) as _,
        ),
        (
            "page_hinkley_upper_norestart",
            Box::new(
                PageHinkley::<T>::new(PageHinkleyConfig {
                    mode: Mode::Upper,
                    restart: false,
                    ..ph
                })
                .unwrap(),
            ) as _,
        ),
    ]
}

fn lines_for<T: Real>(out: &mut Vec<String>) {
    for (label, reference, input, nan, flat) in fronts() {
        let xs = stream(7, flat);
        for (name, mut t) in tests::<T>(reference, input, nan) {
            let s = run(&mut *t, &xs);
            out.push(format!(
                "{name} {label} {} {:016x} warmup={} nofault={} alarm={} invalid={}",
                T::NAME,
                s.hash,
                s.counts[0],
                s.counts[1],
                s.counts[2],
                s.counts[3]
            ));
        }
    }
}

const HEADER: &str = "\
# GOLDEN REGRESSION FILE: do not edit by hand.
# Bit-for-bit summaries of every residual test's decisions on the fixed streams of
# fdi-tests/tests/front_golden.rs (FNV-1a hash of variant, statistic and bounds bits; counts).
# Generated from the code before the front end took over the standardisation (issue 10, item 7).
# Regenerate only for an intended change of behaviour:
#   FDI_BLESS_GOLDEN=1 cargo test -p fdi-tests --test front_golden
";

#[test]
fn decisions_match_golden_file_bit_for_bit() {
    let mut lines = Vec::new();
    lines_for::<f32>(&mut lines);
    lines_for::<f64>(&mut lines);
    let got = format!("{HEADER}{}\n", lines.join("\n"));
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/front_golden.txt");
    if std::env::var_os("FDI_BLESS_GOLDEN").is_some() {
        std::fs::write(path, &got).unwrap();
        return;
    }
    let want = include_str!("data/front_golden.txt");
    let (mut bad, mut n) = (Vec::new(), 0);
    let want_lines: Vec<&str> = want.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(want_lines.len(), lines.len(), "number of golden lines");
    for (w, g) in want_lines.iter().zip(&lines) {
        n += 1;
        if w != g {
            bad.push(format!("  want {w}\n  got  {g}"));
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {n} runs differ from tests/data/front_golden.txt:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// The streams really exercise what the golden file is meant to pin down.
#[test]
fn streams_exercise_the_front_end() {
    let lines = {
        let mut l = Vec::new();
        lines_for::<f64>(&mut l);
        l
    };
    let count = |line: &str, key: &str| -> usize {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(key))
            .unwrap()
            .parse()
            .unwrap()
    };
    for l in &lines {
        let (nofault, alarm) = (count(l, "nofault="), count(l, "alarm="));
        if l.contains("flat_reference") {
            // σ̂0 = 0: every monitoring sample is Invalid, except for Fisher's mean-square form
            // (scaled by the reference's root mean square about zero, which is MEAN ≠ 0).
            continue;
        }
        assert!(alarm > 0 && nofault > 0, "{l}");
    }
    assert!(
        lines
            .iter()
            .any(|l| l.contains("flat_reference") && count(l, "nofault=") + count(l, "alarm=") == 0)
    );
}
