//! Fault-free runs with white residuals: each window test's per-sample false-alarm rate, measured and
//! summarised by the Monte Carlo code (runs as batches), lies inside its 99.9 % interval around α,
//! and the run's residual diagnostics pass (their false flags stay within their 5 % size).
//!
//! The "plant" is an estimator-friendly synthetic one: y(k) = 2·u(k) + e(k) with u, e i.i.d. normal,
//! identified by a static-gain structure (φ = u, no filters) and the delta RLS without forgetting.
//! After the first few hundred samples θ̂ has converged to within σ/√k, so the a-priori residual is
//! white N(0, σ²(1 + O(1/k))): the reference window starts at k = 5000, where the excess variance is
//! below 1e-3 and far inside the statistical resolution of this test.

use nalgebra::{Const, Matrix1, Vector1};
use rand::SeedableRng;

use fdi::detector::{Detector, Recorded, run};
use fdi::montecarlo::{DiagnosticFlags, RunRow, TestRow, threshold_stats};
use fdi::observe::{DetectionTracker, ResidualKeeper, Twin};
use fdi::report::diagnostics::residual_diagnostics;
use fdi::sim::RunKind;
use fdi_estimators::{DeltaRls, ExpForgetting, RlsConfig};
use fdi_tests::{ChiSquareConfig, FisherConfig, Reference, StudentConfig, TestSpec};
use fdi_traits::testing::standard_normal;
use fdi_traits::{ModelStructure, Regression, StructureInfo};

#[derive(Clone)]
struct Gain(StructureInfo);

impl ModelStructure for Gain {
    type T = f64;
    type Np = Const<1>;
    type State = ();
    fn info(&self) -> &StructureInfo {
        &self.0
    }
    fn n_params(&self) -> Const<1> {
        Const
    }
    fn init_state(&self) {}
    fn regress(&self, _: &mut (), k: u64, u: f64, y: f64) -> Regression<f64, Const<1>> {
        Regression {
            k,
            phi: Vector1::new(u),
            y,
        }
    }
}

#[test]
fn window_tests_have_their_nominal_size_on_white_residuals() {
    // The default scenario's tests: reference [0.5, 1) s at dt = 1e-4, window 100, α = 0.1.
    let reference = Reference::seconds(0.5, 1.0, 1e-4).unwrap();
    let specs = [
        TestSpec::ChiSquare(ChiSquareConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Fisher(FisherConfig {
            reference,
            ..Default::default()
        }),
        TestSpec::Student(StudentConfig {
            reference,
            ..Default::default()
        }),
    ];
    let names: Vec<&str> = specs.iter().map(|s| s.name()).collect();
    assert_eq!(names, ["chi2", "fisher", "student"]);
    let model = Gain(StructureInfo {
        name: "gain",
        theta_names: &["g"],
        model_names: &["g"],
        physical_names: &[],
        warmup: 0,
    });
    let runs = 40u64;
    let steps = 25_000u64;
    let monitor = 10_000;
    let mut rows = Vec::new();
    let mut flagged = 0u64;
    for i in 0..runs {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + i);
        let u: Vec<f64> = (0..steps).map(|_| standard_normal(&mut rng)).collect();
        let y: Vec<f64> = u
            .iter()
            .map(|u| 2.0 * u + 0.1 * standard_normal(&mut rng))
            .collect();
        let est = DeltaRls::new(
            RlsConfig::new(1e-4, Matrix1::new(1e6)),
            ExpForgetting::rate(0.0),
        )
        .unwrap();
        let bank = fdi_tests::build_bank::<f64>(&specs).unwrap();
        let mut det = Detector::new(model.clone(), est, bank);
        let mut src = Recorded {
            dt: 1e-4,
            u,
            y,
            w: None,
        };
        let mut tracker = DetectionTracker::new(monitor, None, 0, vec![Twin::None; 3]);
        let mut keeper = ResidualKeeper::new(5000, monitor, steps, 0);
        run(&mut det, &mut src, steps, &mut [&mut tracker, &mut keeper]).unwrap();
        let diag =
            residual_diagnostics(&keeper, &fdi::report::diagnostics::Seen::plain(None), 1e-4);
        let d = diag.raw.as_ref().unwrap();
        assert_eq!(d.samples, (steps - monitor) as usize);
        flagged += !d.passed() as u64;
        rows.push(RunRow {
            point: 0,
            run: i,
            kind: RunKind::Null,
            tests: tracker
                .finish()
                .iter()
                .map(|o| TestRow {
                    first_alarm_s: f64::NAN,
                    false_alarms: o.nominal.false_alarms,
                    samples: o.nominal.trials,
                    max_score: f64::NAN,
                    first_alarm_s_cal: f64::NAN,
                    false_alarms_cal: None,
                })
                .collect(),
            model_before: vec![],
            model_after: vec![],
            physical_before: vec![],
            physical_after: vec![],
            diagnostics: DiagnosticFlags::of(d),
            overflows: 0,
        });
    }
    // The residual diagnostics pass on these white residuals: any flag in at most 5 % of the runs
    // (the verdict's size), within the Clopper–Pearson interval of the count.
    let ci = fdi_tests::metrics::clopper_pearson(flagged, runs, 0.999).unwrap();
    eprintln!("residual diagnostics: {flagged} of {runs} runs flagged");
    assert!(ci.low <= 0.05, "{flagged} of {runs} white runs flagged");
    let refs: Vec<&RunRow> = rows.iter().collect();
    for (t, name) in names.iter().enumerate() {
        let s = threshold_stats(&refs, t, false, 0.999).unwrap();
        let rate = s.false_alarm_rate.0;
        let [lo, hi] = s.false_alarm_rate_ci95.unwrap();
        assert!(
            lo <= 0.1 && 0.1 <= hi,
            "{name}: per-sample false-alarm rate {rate:.4}, 99.9 % interval [{lo:.4}, {hi:.4}] excludes α = 0.1"
        );
        eprintln!(
            "{name}: per-sample false-alarm rate {rate:.4}, 99.9 % interval [{lo:.4}, {hi:.4}]"
        );
        // The interval must be informative (runs as batches over 40 × 15 000 samples).
        assert!(
            hi - lo < 0.03,
            "{name}: interval [{lo}, {hi}] too wide to test anything"
        );
    }
}
