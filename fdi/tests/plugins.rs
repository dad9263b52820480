//! The plug-in registry end to end: the former silent traps stay closed, every estimator variant and
//! covariance modification runs from a scenario, and the delta and shift forms agree where the
//! mapping exists (SPEC 4.2).

use serde::{Deserialize, Serialize};

use fdi::calibration::{bank_with_calibration, calibrate};
use fdi::detector::{Observer, Recorded, Sample, StepView};
use fdi::error::AppError;
use fdi::experiment::{Experiment, Overrides};
use fdi::observe::Twin;
use fdi::progress::Progress;
use fdi::registry::{ConfigIssue, Registry, TestContext, TestPlugin};
use fdi::run::{Input, run_experiment};
use fdi::scenario::Scenario;
use fdi::sim::{RunKind, SimSource};
use fdi_tests::common::{Next, ResidualFront};
use fdi_tests::{Mode, NanPolicy, ResidualInput, Threshold};
use fdi_traits::{Bounds, Decision, FdiError, Observation, Real, ResidualTest};

/// θ̂ after every sample.
#[derive(Default)]
struct Thetas(Vec<Vec<f64>>);

impl Observer for Thetas {
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        self.0.push(v.theta.to_vec());
        Ok(())
    }
}

fn scenario(extra: &str) -> Scenario {
    Scenario::from_toml(
        &format!("[run]\nduration = 1.6\n[tests]\ncalibrate = false\nenabled = []\n{extra}"),
        "test.toml",
    )
    .unwrap()
}

fn resolve(reg: &Registry, sc: &Scenario) -> Experiment {
    Experiment::resolve(reg, sc, Overrides::default()).unwrap()
}

/// θ̂ of the fault run 0 of `exp`, sample by sample.
fn thetas(exp: &Experiment) -> Vec<Vec<f64>> {
    let mut det = exp.factory.make(&[]).unwrap();
    let mut src = SimSource::new(exp, 0, RunKind::Fault).unwrap();
    let mut t = Thetas::default();
    det.run(&mut src, exp.steps, &mut [&mut t]).unwrap();
    t.0
}

/// max over samples k ≥ skip of |a − b| / max|a| per parameter, the largest over parameters.
fn worst_relative(a: &[Vec<f64>], b: &[Vec<f64>], skip: usize) -> f64 {
    let n = a[0].len();
    (0..n)
        .map(|i| {
            let scale = a.iter().fold(0.0f64, |m, v| m.max(v[i].abs()));
            a.iter()
                .zip(b)
                .skip(skip)
                .map(|(x, y)| (x[i] - y[i]).abs() / scale)
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

const MODIFIERS: [&str; 10] = [
    "forgetting",
    "paper_eq13_typo",
    "random_walk",
    "normalised",
    "constant_trace",
    "resetting",
    "trace_bounds",
    "eigenvalue_bounds",
    "directional",
    "none",
];

#[test]
fn every_modifier_and_update_form_runs_from_a_scenario_and_delta_equals_shift() {
    let reg = fdi::plugins::builtin();
    for m in MODIFIERS {
        for update in ["symmetric", "naive_row"] {
            let body = |form: &str| {
                format!(
                    "[estimator]\nkind = \"rls\"\nform = \"{form}\"\n[estimator.rls]\nupdate = \"{update}\"\nmodifiers = [\"{m}\"]\n[estimator.rls.resetting]\nevery = 5000\n"
                )
            };
            let delta = resolve(&reg, &scenario(&body("delta")));
            let d = thetas(&delta);
            assert!(
                d.last().unwrap().iter().all(|x| x.is_finite()),
                "{m}/{update}"
            );
            if m == "paper_eq13_typo" {
                // The printed eq. 13 has no shift form: refused with the key named.
                let err =
                    Experiment::resolve(&reg, &scenario(&body("shift")), Overrides::default())
                        .unwrap_err()
                        .to_string();
                assert!(err.contains("estimator.rls.modifiers"), "{err}");
                continue;
            }
            let shift = resolve(&reg, &scenario(&body("shift")));
            let s = thetas(&shift);
            let w = worst_relative(&d, &s, 100);
            eprintln!("{m}/{update}: delta vs shift {w:e}");
            // Bounds compare against thresholds: the two forms may clip one update apart; the
            // literal textbook update (naive_row, for studies) rounds more than the symmetric one.
            let tol = if m.ends_with("bounds") {
                1e-9
            } else if update == "naive_row" {
                1e-11
            } else {
                1e-12
            };
            assert!(
                w < tol,
                "{m}/{update}: delta vs shift, max relative θ̂ difference {w:e}"
            );
        }
    }
    // A chain, applied in order.
    let chain = "[estimator.rls]\nmodifiers = [\"forgetting\", \"trace_bounds\"]\n[estimator.rls.trace_bounds]\nmin = 1e-9\nmax = 10.0\n";
    let d = thetas(&resolve(&reg, &scenario(chain)));
    let s = thetas(&resolve(
        &reg,
        &scenario(&format!("{chain}[estimator]\nform = \"shift\"\n")),
    ));
    assert!(worst_relative(&d, &s, 100) < 1e-12);
}

#[test]
fn ud_equals_the_symmetric_rls_on_the_default_run() {
    let reg = fdi::plugins::builtin();
    let rls = thetas(&resolve(&reg, &scenario("")));
    let ud = thetas(&resolve(&reg, &scenario("[estimator]\nkind = \"ud\"\n")));
    let w = worst_relative(&rls, &ud, 100);
    assert!(w < 1e-10, "U-D vs symmetric RLS: {w:e}");
    let ud_shift = thetas(&resolve(
        &reg,
        &scenario("[estimator]\nkind = \"ud\"\nform = \"shift\"\n"),
    ));
    assert!(worst_relative(&rls, &ud_shift, 100) < 1e-10);
}

#[test]
fn the_plant_brings_its_labels_units_and_physical_map() {
    let reg = fdi::plugins::builtin();
    // The motor is slow (R/L = 2/s, b/J = 10/s): a longer run and slower PRBS chips.
    let dc = resolve(
        &reg,
        &Scenario::from_toml(
            "[run]\nduration = 4.0\n[plant]\nkind = \"dc_motor\"\n[fault]\nonset = 2.0\n[fault.b]\nfactor = 1.5\n\
             [excitation]\nchip_period = 0.05\n[tests]\ncalibrate = false\nenabled = []\n",
            "dc.toml",
        )
        .unwrap(),
    );
    assert_eq!(dc.model.structure.name, "second_order");
    assert_eq!(dc.signals.output.unit, "rad/s");
    // (δ² + a1δ + a0)ω = b0·v: b0 in (rad/s)/(V s²), not the MLV's m/(V s³).
    assert_eq!(dc.model_units, ["1/s²", "1/s", "rad/s/(V s²)"]);
    assert_eq!(dc.info().physical_names, ["R", "L", "b"]);
    let dir = tempfile::tempdir().unwrap();
    let run = run_experiment(
        &dc,
        Input::Simulated,
        &dir.path().join("dc"),
        Progress::new(true),
        false,
    )
    .unwrap();
    // A friction fault is seen as one — not as the R of the swapped root of the map's quadratic
    // (the plant picks the root from its own constants).
    let ratio = run.summary.physical.ratio.as_ref().unwrap();
    assert!(
        (ratio["b"].0 - 1.5).abs() < 0.05,
        "b ratio {:?}",
        ratio["b"]
    );
    assert!(
        (ratio["R"].0 - 1.0).abs() < 0.05,
        "R ratio {:?}",
        ratio["R"]
    );
    assert_eq!(run.summary.isolated, ["b"]);
    let t = run.summary.model.true_after.as_ref().unwrap();
    assert!(t["a1"].0.is_finite());
    // The MLV's own units and map, for contrast.
    let mlv = resolve(&reg, &scenario(""));
    assert_eq!(mlv.model_units, ["1/s²", "1/s", "m/(V s³)"]);
    assert_eq!(mlv.info().physical_names, ["R", "L0", "kz"]);
    // A structure that does not fit the plant is refused, naming the ones that do.
    let err = Experiment::resolve(
        &reg,
        &scenario("[plant]\nkind = \"dc_motor\"\n[fault.b]\nfactor = 1.5\n[structure]\nkind = \"paper2\"\n"),
        Overrides::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("structure.kind") && err.contains("second_order"),
        "{err}"
    );
}

/// A two-sided test of the plug-in kind: |r| of the standardised residual itself. Its statistic is
/// signed, so its calibrated region must have two finite bounds.
struct Signed;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SignedTable {
    upper_only: bool,
}

struct SignedTest<T: Real> {
    front: ResidualFront<T>,
    bounds: Bounds,
}

impl<T: Real> ResidualTest<T> for SignedTest<T> {
    fn name(&self) -> &str {
        "signed"
    }
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        match self.front.next(obs) {
            Next::Residual { r, .. } => Decision::classify(r.to_f64(), self.bounds),
            Next::Return(d) => d,
        }
    }
    fn reset(&mut self) {
        self.front.reset();
    }
}

impl TestPlugin for Signed {
    const NAME: &'static str = "signed";
    const ABOUT: &'static str = "r itself, two-sided (test plug-in)";
    type Config = SignedTable;
    fn validate(_: &SignedTable, _: &TestContext) -> Result<(), ConfigIssue> {
        Ok(())
    }
    fn calibration_region(c: &SignedTable) -> Mode {
        if c.upper_only {
            Mode::Upper
        } else {
            Mode::TwoSided
        }
    }
    fn restarts_after_alarm(_: &SignedTable) -> bool {
        false
    }
    fn statistic_label(_: &SignedTable) -> String {
        "r(k)".into()
    }
    fn build<T: Real>(
        _: &SignedTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        let bounds = match threshold {
            Threshold::Nominal => Bounds::two_sided(-3.0, 3.0),
            Threshold::Calibrated(b) => b,
        };
        Ok(Box::new(SignedTest {
            front: ResidualFront::new(ctx.reference, ResidualInput::Raw, NanPolicy::Invalid),
            bounds,
        }))
    }
}

#[test]
fn a_two_sided_plug_in_test_gets_a_two_sided_calibrated_region() {
    let mut reg = fdi::plugins::builtin();
    reg.add_test::<Signed>();
    let text = "[run]\nduration = 1.6\n[tests]\nenabled = [\"signed\"]\ncalibration_runs = 3\ncalibration_rate = 0.02\n";
    let exp = resolve(&reg, &Scenario::from_toml(text, "s.toml").unwrap());
    let b = calibrate(&exp, &Progress::new(true)).unwrap().unwrap()[0];
    // r ~ N(0, 1)-like: both tails at about ±2.3 for a 2 % per-sample rate (1 % per tail).
    assert!(b.lower.is_finite() && b.lower < -1.0, "{b:?}");
    assert!(b.upper.is_finite() && b.upper > 1.0, "{b:?}");
    assert!(
        (b.upper + b.lower).abs() < 0.5 * b.upper,
        "not symmetric: {b:?}"
    );
    // The same test declaring an upper region gets one finite bound only: the declaration, not a
    // default, decides.
    let upper = resolve(
        &reg,
        &Scenario::from_toml(
            &format!("{text}[tests.signed]\nupper_only = true\n"),
            "s.toml",
        )
        .unwrap(),
    );
    let b = calibrate(&upper, &Progress::new(true)).unwrap().unwrap()[0];
    assert!(
        !b.lower.is_finite() || b.lower == f64::NEG_INFINITY,
        "{b:?}"
    );
}

#[test]
fn a_restarting_test_is_calibrated_exactly_with_a_twin() {
    let reg = fdi::plugins::builtin();
    let text = "[run]\nduration = 2.0\n[tests]\nenabled = [\"cusum\", \"chi2\"]\ncalibration_runs = 2\ncalibration_rate = 0.01\n[tests.cusum]\nrestart = true\n";
    let exp = resolve(&reg, &Scenario::from_toml(text, "s.toml").unwrap());
    let cal = calibrate(&exp, &Progress::new(true)).unwrap().unwrap();
    let (bank, twins) = bank_with_calibration(&exp, Some(&cal));
    // CUSUM restarts after an alarm: a second copy with the calibrated threshold; χ² does not:
    // its own statistic is reclassified.
    assert_eq!(twins[0], Twin::Bank(2));
    assert_eq!(twins[1], Twin::Bounds(cal[1]));
    assert_eq!(bank.len(), 3);
    assert_eq!(bank[2].threshold, Threshold::Calibrated(cal[0]));
    // The twin's decisions are those of a CUSUM built with the calibrated threshold alone — which a
    // reclassification of the restarting nominal statistic would not give.
    let mut src = SimSource::new(&exp, 0, RunKind::Fault).unwrap();
    let n = exp.steps as usize;
    let (mut u, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..exp.steps {
        let s = fdi::detector::Source::next(&mut src, k).unwrap();
        u.push(s.u);
        y.push(s.y);
    }
    #[derive(Default)]
    struct Alarms(Vec<Vec<bool>>);
    impl Observer for Alarms {
        fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
            self.0
                .push(v.decisions.iter().map(|d| d.is_alarm()).collect());
            Ok(())
        }
    }
    let run = |bank: &[fdi::engine::BankEntry]| {
        let mut det = exp.factory.make(bank).unwrap();
        let mut src = Recorded {
            dt: exp.dt,
            u: u.clone(),
            y: y.clone(),
            w: None,
        };
        let mut a = Alarms::default();
        det.run(&mut src, exp.steps, &mut [&mut a]).unwrap();
        a.0
    };
    let together = run(&bank);
    let alone = run(&bank[2..]);
    let twin: Vec<bool> = together.iter().map(|d| d[2]).collect();
    let single: Vec<bool> = alone.iter().map(|d| d[0]).collect();
    assert_eq!(twin, single);
    assert!(twin.iter().any(|a| *a), "the fault must be detected");
}

#[test]
fn sensor_events_and_sweeps_of_unset_integer_keys() {
    let reg = fdi::plugins::builtin();
    // `fault.sensor_bias` was a number in the first format; as an event table it is accepted.
    let exp = resolve(
        &reg,
        &scenario("[fault]\nonset = 1.2\n[fault.sensor_bias]\nvalue = 1e-5\n"),
    );
    assert_eq!(exp.fault_sample, Some(12_000));
    assert!(matches!(
        exp.faults.events[0].kind,
        fdi_traits::FaultKind::SensorBias { value } if value == 1e-5
    ));
    let err = Scenario::from_toml("[fault]\nsensor_bias = 1e-5\n", "old.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("[fault.sensor_bias] value"), "{err}");
    // A sweep point on an integer key the file does not set is written as an integer.
    let base = resolve(
        &reg,
        &Scenario::from_toml(
            "[run]\nduration = 1.6\n[tests]\ncalibrate = false\nenabled = [\"chi2\"]\n",
            "s.toml",
        )
        .unwrap(),
    );
    let p = base.with_key(&reg, "tests.chi2.window", 50.0).unwrap();
    assert_eq!(p.tests[0].config_json()["window"], 50);
    assert!(base.with_key(&reg, "tests.chi2.window", 50.5).is_err());
}
