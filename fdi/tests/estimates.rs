//! Estimates on demand (`Observer::estimates_from`): a run gives φ, θ̂ and the model parameters at
//! exactly the samples its observers ask for, equal bit for bit to what a run that asks for every
//! sample gives there — in the scalar runner and in each lane of the lock-step lanes engine — and
//! no observer's request hides another's.

use fdi::detector::{Observer, Sample, StepView};
use fdi::error::AppError;
use fdi::experiment::{Experiment, Overrides};
use fdi::scenario::Scenario;
use fdi::sim::{RunKind, SimSource};

/// One sample's estimates, as bits.
type Seen = (u64, Vec<u64>, Vec<u64>, Vec<u64>);

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Reads the estimates at every sample (the default `estimates_from`).
#[derive(Default)]
struct Every(Vec<Seen>);

impl Observer for Every {
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        assert!(!v.theta.is_empty() && !v.phi.is_empty() && !v.model.is_empty());
        self.0
            .push((v.k, bits(v.phi), bits(v.theta), bits(v.model)));
        Ok(())
    }
}

/// Reads the estimates inside `windows` only, and records which samples came with them.
struct Windows {
    windows: Vec<(u64, u64)>,
    seen: Vec<Seen>,
    /// Samples whose view carried estimates.
    given: Vec<u64>,
}

impl Windows {
    fn new(windows: &[(u64, u64)]) -> Self {
        Windows {
            windows: windows.to_vec(),
            seen: Vec::new(),
            given: Vec::new(),
        }
    }
    fn wants(&self, k: u64) -> bool {
        self.windows.iter().any(|&(a, b)| k >= a && k < b)
    }
}

impl Observer for Windows {
    fn estimates_from(&self, k: u64) -> u64 {
        self.windows
            .iter()
            .filter(|&&(a, b)| a < b && k < b)
            .map(|&(a, _)| a.max(k))
            .min()
            .unwrap_or(u64::MAX)
    }

    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if !v.theta.is_empty() {
            self.given.push(v.k);
        }
        if self.wants(v.k) {
            assert!(
                !v.theta.is_empty() && !v.phi.is_empty() && !v.model.is_empty(),
                "sample {} was asked for and came without estimates",
                v.k
            );
            self.seen
                .push((v.k, bits(v.phi), bits(v.theta), bits(v.model)));
        } else {
            // Not asked for by anyone in these runs: not computed (the point of the request).
            assert!(v.phi.is_empty() && v.theta.is_empty() && v.model.is_empty());
        }
        Ok(())
    }
}

fn experiment() -> Experiment {
    let sc = Scenario::from_toml(
        "[run]\nduration = 0.2\nseed = 3\n[fault]\nonset = 0.1\n[fault.R]\nfactor = 1.9\n[tests]\ncalibrate = false\nreference_start = 0.02\nreference_end = 0.05\nhorizon = 0.05\n",
        "estimates.toml",
    )
    .unwrap();
    Experiment::resolve(&fdi::plugins::builtin(), &sc, Overrides::default()).unwrap()
}

/// The whole run's estimates through the scalar runner.
fn every(exp: &Experiment, run: u64) -> Vec<Seen> {
    let mut det = exp.factory.make(&[]).unwrap();
    let mut src = SimSource::new(exp, run, RunKind::Fault).unwrap();
    let mut o = Every::default();
    det.run(&mut src, exp.steps, &mut [&mut o]).unwrap();
    assert_eq!(o.0.len() as u64, exp.steps);
    o.0
}

/// Windows per lane: single samples, the first and last sample, overlapping and empty windows.
fn windows(lane: u64, steps: u64) -> Vec<(u64, u64)> {
    let l = lane * 37;
    vec![
        (0, 1),
        (5 + l, 6 + l),
        (100 + l, 140 + l),
        (120 + l, 180 + l),
        (900, 900),
        (1500 - l, 1502 - l),
        (steps - 1, steps + 10),
    ]
}

fn check(w: &Windows, all: &[Seen]) {
    let want: Vec<u64> = all.iter().map(|s| s.0).filter(|&k| w.wants(k)).collect();
    assert_eq!(
        w.given, want,
        "estimates given at exactly the samples asked for"
    );
    let expected: Vec<&Seen> = all.iter().filter(|s| w.wants(s.0)).collect();
    assert_eq!(w.seen.len(), expected.len());
    for (a, b) in w.seen.iter().zip(expected) {
        assert_eq!(
            a, b,
            "sample {}: the estimates differ from a full run's",
            a.0
        );
    }
}

#[test]
fn the_scalar_runner_gives_estimates_where_asked_and_they_equal_a_full_run() {
    let exp = experiment();
    let all = every(&exp, 0);
    let mut det = exp.factory.make(&[]).unwrap();
    let mut src = SimSource::new(&exp, 0, RunKind::Fault).unwrap();
    let mut w = Windows::new(&windows(0, exp.steps));
    det.run(&mut src, exp.steps, &mut [&mut w]).unwrap();
    check(&w, &all);

    // Two observers: one asking for every sample hides nothing from the other, and gets them all.
    let mut det = exp.factory.make(&[]).unwrap();
    let mut src = SimSource::new(&exp, 0, RunKind::Fault).unwrap();
    let mut w = Windows::new(&windows(0, exp.steps));
    let mut e = Every::default();
    struct Both<'a>(&'a mut Windows);
    impl Observer for Both<'_> {
        fn estimates_from(&self, k: u64) -> u64 {
            self.0.estimates_from(k)
        }
        fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
            if self.0.wants(v.k) {
                self.0
                    .seen
                    .push((v.k, bits(v.phi), bits(v.theta), bits(v.model)));
            }
            Ok(())
        }
    }
    det.run(&mut src, exp.steps, &mut [&mut Both(&mut w), &mut e])
        .unwrap();
    assert_eq!(e.0, all);
    assert_eq!(
        w.seen,
        all.iter()
            .filter(|s| w.wants(s.0))
            .cloned()
            .collect::<Vec<_>>()
    );
}

#[test]
fn each_lane_gives_estimates_where_asked_and_they_equal_the_scalar_run() {
    let exp = experiment();
    let width = fdi::lanes::WIDTH as u64;
    let mut group = exp
        .factory
        .make_group(&[])
        .unwrap()
        .expect("the default scenario has a lock-step form");
    let mut src = SimSource::into_lanes(
        (0..width)
            .map(|l| SimSource::new(&exp, l, RunKind::Fault).unwrap())
            .collect(),
    );
    let mut ws: Vec<Windows> = (0..width)
        .map(|l| Windows::new(&windows(l, exp.steps)))
        .collect();
    // In two calls, as the benches make them: the request is asked again at the second start.
    let first = exp.steps / 3;
    for steps in [first, exp.steps - first] {
        let mut obs: Vec<Vec<&mut dyn Observer>> = ws
            .iter_mut()
            .map(|w| vec![w as &mut dyn Observer])
            .collect();
        group.run(&mut *src, steps, &mut obs).unwrap();
    }
    for (l, w) in ws.iter().enumerate() {
        check(w, &every(&exp, l as u64));
    }
}
