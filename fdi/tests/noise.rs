//! The `[noise]` section end to end: coloured noise, ADC and variance drift reach the simulated
//! plant; bad values name their key; the numeric keys sweep.

use fdi::error::AppError;
use fdi::experiment::{Experiment, Overrides};
use fdi::scenario::Scenario;
use fdi::sim::{RunKind, SimSource};

fn scenario(noise: &str) -> Scenario {
    Scenario::from_toml(
        &format!(
            "[run]\nduration = 1.2\n[fault]\n[tests]\ncalibrate = false\nenabled = []\n[noise]\n{noise}"
        ),
        "noise.toml",
    )
    .unwrap()
}

fn resolve(sc: &Scenario) -> Result<Experiment, AppError> {
    Experiment::resolve(&fdi::plugins::builtin(), sc, Overrides::default())
}

fn key_of(noise: &str) -> String {
    match resolve(&scenario(noise)) {
        Err(AppError::ConfigValue { key, .. }) => key,
        Err(e) => panic!("{noise}: {e}"),
        Ok(_) => panic!("{noise}: accepted"),
    }
}

fn measured(exp: &Experiment) -> Vec<f64> {
    let mut src = SimSource::new(exp, 0, RunKind::Null).unwrap();
    (0..exp.steps).map(|k| src.next(k).unwrap().y).collect()
}

use fdi::detector::Source;

#[test]
fn bad_noise_values_name_their_key() {
    assert_eq!(key_of("ar = 1.0"), "noise.ar");
    assert_eq!(key_of("ar = [0.5, 0.6]"), "noise.ar");
    assert_eq!(key_of("ma = [1.5]"), "noise.ma");
    assert_eq!(key_of("adc_bits = 10"), "noise.adc_range");
    assert_eq!(key_of("adc_range = [-1e-4, 1e-4]"), "noise.adc_bits");
    assert_eq!(
        key_of("adc_bits = 0\nadc_range = [-1e-4, 1e-4]"),
        "noise.adc_bits"
    );
    assert_eq!(
        key_of("adc_bits = 10\nadc_range = [1e-4, -1e-4]"),
        "noise.adc_range"
    );
    assert_eq!(
        key_of("[noise.variance_drift]\namount = 1.2"),
        "noise.variance_drift.amount"
    );
    assert_eq!(
        key_of("[noise.variance_drift]\nperiod = -1.0"),
        "noise.variance_drift.period"
    );
    // Unknown keys and wrong types are syntax-level errors with the line.
    let e = Scenario::from_toml("[noise]\nrho = 0.8\n", "n.toml")
        .and_then(|sc| resolve(&sc).map(|_| ()));
    assert!(matches!(e, Err(AppError::Config { line: 2, .. })), "{e:?}");
    let e = Scenario::from_toml(
        "[noise]\nadc_bits = 9.5\nadc_range = [-1.0, 1.0]\n",
        "n.toml",
    )
    .and_then(|sc| resolve(&sc).map(|_| ()));
    assert!(e.is_err());
}

/// The realistic sensor: every measured value is an ADC level, the saturation holds, and the
/// measured output is strongly autocorrelated (AR(1), ρ = 0.8, noise far above the signal).
#[test]
fn the_realistic_sensor_reaches_the_plant() {
    let (lo, hi, bits) = (-2e-4, 2e-4, 10);
    let q = (hi - lo) / 1024.0;
    let exp = resolve(&scenario(&format!(
        "std = 3e-5\nar = 0.8\nadc_bits = {bits}\nadc_range = [{lo:e}, {hi:e}]\n[noise.variance_drift]\namount = 0.3"
    )))
    .unwrap();
    let y = measured(&exp);
    for (k, v) in y.iter().enumerate() {
        let code = (v - lo) / q;
        assert!(
            (code - code.round()).abs() < 1e-9 && (0.0..1024.0).contains(&code),
            "sample {k}: {v} is not a level"
        );
    }
    let n = y.len();
    let mean = y.iter().sum::<f64>() / n as f64;
    let c = |h: usize| {
        (0..n - h)
            .map(|i| (y[i] - mean) * (y[i + h] - mean))
            .sum::<f64>()
    };
    let r1 = c(1) / c(0);
    assert!(r1 > 0.7, "lag-1 autocorrelation {r1}");
    // White noise of the same σ: far smaller lag-1 correlation (what remains is the plant's signal).
    let white = resolve(&scenario("std = 3e-5")).unwrap();
    let y = measured(&white);
    let mean = y.iter().sum::<f64>() / n as f64;
    let c = |h: usize| {
        (0..n - h)
            .map(|i| (y[i] - mean) * (y[i + h] - mean))
            .sum::<f64>()
    };
    assert!(c(1) / c(0) < 0.3, "white lag-1 {}", c(1) / c(0));
}

/// Sweep points write numbers: `noise.ar` as an AR(1) coefficient and `noise.adc_bits` as a float
/// both resolve.
#[test]
fn noise_keys_sweep() {
    let mut sc = scenario("adc_range = [-2e-4, 2e-4]");
    sc.set_number("noise.ar", 0.5).unwrap();
    sc.set_number("noise.adc_bits", 12.0).unwrap();
    sc.set_number("noise.variance_drift.amount", 0.2).unwrap();
    let exp = resolve(&sc).unwrap();
    assert_eq!(exp.noise.ar, [0.5]);
    assert_eq!(exp.noise.adc.unwrap().bits, 12);
    // The drift's period defaults to the run's duration.
    assert_eq!(exp.noise.variance_drift.unwrap().period, 1.2);
}

fn bias_rows(study: &fdi::noise_bias::BiasStudy) -> Vec<fdi::noise_bias::BiasRow> {
    fdi::noise_bias::run(&fdi::plugins::builtin(), study).unwrap()
}

fn cell(rows: &[fdi::noise_bias::BiasRow], est: &str, p: &str) -> fdi::noise_bias::BiasRow {
    rows.iter()
        .find(|r| r.estimator == est && r.parameter == p)
        .unwrap()
        .clone()
}

/// Issue 16 item 4 at the table's setup (docs/numerics.md, "Estimators with a noise model"): the
/// closed-loop MLV with AR(1) (ρ = 0.8) measurement noise of σ = 6 µm, dt = 50 µs, 3 s runs. Least
/// squares (rls, λ = 0) is biased by more than 10 % on a0 and b0 (and by < −8 % on a1); instrumental
/// variables from the excitation (`iv`'s defaults: 12 Laguerre functions, instrument lag 20 ms) are
/// consistent, so what is left of their bias is
/// * the structural O(dt) bias of the `paper2` structure (no sampling zeros), shown by the
///   noise-free run: the same model mismatch least squares sees — with instruments that nearly span
///   the noise-free regressor, IV's noise-free limit is LS's (within 0.2 points) — below 1 % here;
/// * a finite-sample part (the IV ratio bias, O(1/N)), which must not be distinguishable from
///   < 1 % at 95 %.
///
/// a0 and b0 meet the goal (< 1 %). a1 does not at this dt: its structural part alone is +0.77 %
/// and the total +1.00 ± 0.21 % (2 000 runs); asserted below 2 %. The goal on all three is
/// asserted at dt = 25 µs (next test). 100 runs per estimator, the same data for both.
#[test]
fn iv_removes_the_least_squares_bias_of_coloured_noise() {
    let study = |std: f64, runs: u64| fdi::noise_bias::BiasStudy {
        stds: vec![std],
        runs,
        estimators: vec!["rls".into(), "iv".into()],
        ..Default::default()
    };
    let rows = bias_rows(&study(6e-6, 100));
    let clean = bias_rows(&study(0.0, 1));
    for p in ["a0", "b0"] {
        let (ls, iv) = (cell(&rows, "rls", p), cell(&rows, "iv", p));
        assert!(ls.bias - ls.ci95 > 0.10, "LS {p}: {ls:?}");
        assert!(iv.bias.abs() < 0.01, "IV {p}: {iv:?}");
        assert!(
            iv.bias.abs() + iv.ci95 < 0.25 * ls.bias,
            "IV {p}: {iv:?}, LS {ls:?}"
        );
    }
    let (ls, iv) = (cell(&rows, "rls", "a1"), cell(&rows, "iv", "a1"));
    assert!(ls.bias + ls.ci95 < -0.08, "LS a1: {ls:?}");
    let (ls0, iv0) = (cell(&clean, "rls", "a1"), cell(&clean, "iv", "a1"));
    assert!(iv0.bias.abs() < 0.01, "IV a1 noise-free: {iv0:?}");
    assert!(
        (iv0.bias - ls0.bias).abs() < 0.002,
        "noise-free IV {iv0:?}, LS {ls0:?}"
    );
    assert!(
        (iv.bias - iv0.bias).abs() - iv.ci95 < 0.01,
        "IV a1's noise-induced part: {iv:?}, noise-free {iv0:?}"
    );
    assert!(iv.bias.abs() < 0.02, "IV a1: {iv:?}");
}

/// The goal of issue 16 item 4 on all three parameters: the same sensor sampled at dt = 25 µs — the
/// same continuous-time AR(1) noise (per-sample ρ = √0.8, so the correlation time and the in-band
/// noise density are those of the 50 µs setup), σ = 8 µm. The structural O(dt) bias halves
/// (theory: ∝ dt; noise-free IV a1 +0.39 % against +0.77 % at 50 µs, asserted here below 0.5 %),
/// least squares is biased by more than 10 % on every parameter, IV by less than 1 % on every one.
/// 200 runs per estimator (the docs' table cell).
#[test]
fn iv_meets_the_one_per_cent_goal_at_25_microseconds() {
    let study = |std: f64, runs: u64| fdi::noise_bias::BiasStudy {
        dt: 2.5e-5,
        ar: 0.8f64.sqrt(),
        stds: vec![std],
        runs,
        estimators: vec!["rls".into(), "iv".into()],
        ..Default::default()
    };
    let rows = bias_rows(&study(8e-6, 200));
    let clean = bias_rows(&study(0.0, 1));
    for p in ["a0", "a1", "b0"] {
        let (ls, iv) = (cell(&rows, "rls", p), cell(&rows, "iv", p));
        assert!(ls.bias.abs() - ls.ci95 > 0.10, "LS {p}: {ls:?}");
        assert!(iv.bias.abs() < 0.01, "IV {p}: {iv:?}");
        let iv0 = cell(&clean, "iv", p);
        assert!(iv0.bias.abs() < 0.005, "IV {p} noise-free: {iv0:?}");
    }
}

/// The noise estimators' tables are validated with their own keys.
#[test]
fn noise_estimator_keys_are_validated() {
    let key = |extra: &str| {
        let sc = Scenario::from_toml(
            &format!(
                "[run]\nduration = 1.2\n[fault]\n[tests]\ncalibrate = false\nenabled = []\n{extra}"
            ),
            "e.toml",
        )
        .unwrap();
        match resolve(&sc) {
            Err(AppError::ConfigValue { key, .. }) => key,
            other => panic!("{extra}: {other:?}"),
        }
    };
    assert_eq!(
        key("[estimator]\nkind = \"iv\"\n[estimator.iv]\nfilters = 0"),
        "estimator.iv.filters"
    );
    assert_eq!(
        key("[estimator]\nkind = \"iv\"\n[estimator.iv]\nfilter_rate = 1e5"),
        "estimator.iv.filter_rate"
    );
    assert_eq!(
        key("[estimator]\nkind = \"iv\"\n[estimator.iv]\nlambda = -1.0"),
        "estimator.iv.lambda"
    );
    assert_eq!(
        key("[estimator]\nkind = \"iv\"\n[estimator.iv]\nwarmup = 0.1\ninstrument_lag = 0.06"),
        "estimator.iv.instrument_lag"
    );
    assert_eq!(
        key("[estimator]\nkind = \"iv\"\n[estimator.iv]\ninstrument_lag = -1.0"),
        "estimator.iv.instrument_lag"
    );
    assert_eq!(
        key("[estimator]\nkind = \"els\"\n[estimator.els]\norder = 0"),
        "estimator.els.order"
    );
    assert_eq!(
        key("[estimator]\nkind = \"els\"\n[estimator.els]\nnoise_scale = 0.0"),
        "estimator.els.noise_scale"
    );
}

/// `iv` needs the excitation: on recorded data without one it is refused at the first sample.
#[test]
fn iv_refuses_data_without_an_excitation() {
    let sc = Scenario::from_toml(
        "[run]\nduration = 1.2\n[fault]\n[tests]\ncalibrate = false\nenabled = []\n[estimator]\nkind = \"iv\"\n",
        "e.toml",
    )
    .unwrap();
    let exp = resolve(&sc).unwrap();
    let mut det = exp.factory.make(&[]).unwrap();
    let mut rec = fdi::detector::Recorded {
        dt: exp.dt,
        u: vec![0.1; 100],
        y: vec![0.0; 100],
        w: None,
    };
    let err = det.run(&mut rec, 100, &mut []).unwrap_err().to_string();
    assert!(err.contains("excitation"), "{err}");
}

/// The open-loop DC motor (`dc_motor`, stable) for the auxiliary-model IV: dt = 1 ms, 60 s runs,
/// PRBS ±1 V with 50 ms chips, `second_order` with η = 10 1/s (about the plant's bandwidth;
/// poles 2 and 10 1/s) and y_s = 0.1 rad/s.
const DC_MOTOR: &str = "[plant]\nkind = \"dc_motor\"\n[structure.second_order]\neta = 10.0\ny_scale = 0.1\n[excitation]\nchip_period = 0.05\n";

const AUXILIARY: &str = "[estimator.iv]\ninstruments = \"auxiliary\"\n";

/// The auxiliary instruments with a warm-up and an instrument lag of several of the DC motor's
/// time constants (0.1 and 0.5 s): 2 s and 0.5 s (the defaults, 0.3 s and 20 ms, are the MLV's;
/// on this slow plant they leave a few runs with an unconverged start — heavy-tailed estimates,
/// docs/numerics.md).
const AUXILIARY_DC: &str =
    "[estimator.iv]\ninstruments = \"auxiliary\"\nwarmup = 2.0\ninstrument_lag = 0.5\n";

fn dc_motor_study(std: f64, runs: u64) -> fdi::noise_bias::BiasStudy {
    fdi::noise_bias::BiasStudy {
        dt: 1e-3,
        duration: 60.0,
        stds: vec![std],
        runs,
        estimators: vec!["rls".into(), "iv".into()],
        extra: AUXILIARY_DC.into(),
        setup: DC_MOTOR.into(),
        ..Default::default()
    }
}

/// Open loop, AR(1) (ρ = 0.8) speed noise σ = 0.01 rad/s (the speed's RMS is ≈ 0.07 rad/s):
/// least squares is biased by ≈ −21 % on a1 and −16 % on b0; instrumental variables from the
/// auxiliary model (no excitation used) are consistent in open loop, so what is left is the
/// structural O(dt) bias of `second_order` (noise-free: a1 +0.27 %, asserted < 0.5 %) and the
/// finite-sample spread. The goal "IV < 1 % where LS > 10 %": LS biased by more than 10 % beyond
/// its interval on a1 and b0; aux-IV below 1 % on every parameter, and its 95 % interval inside
/// ±1.5 % (measured: −0.15 ± 0.47, −0.01 ± 0.60, −0.16 ± 0.58 %). 100 runs of 60 s.
#[test]
fn auxiliary_iv_removes_the_least_squares_bias_in_open_loop() {
    let rows = bias_rows(&dc_motor_study(0.01, 100));
    print!("{}", fdi::noise_bias::markdown(&rows));
    let clean = bias_rows(&dc_motor_study(0.0, 1));
    for p in ["a1", "b0"] {
        let ls = cell(&rows, "rls", p);
        assert!(ls.bias + ls.ci95 < -0.10, "LS {p}: {ls:?}");
    }
    for p in ["a0", "a1", "b0"] {
        let iv = cell(&rows, "iv", p);
        assert!(iv.bias.abs() < 0.01, "aux-IV {p}: {iv:?}");
        assert!(iv.bias.abs() + iv.ci95 < 0.015, "aux-IV {p}: {iv:?}");
        let iv0 = cell(&clean, "iv", p);
        assert!(iv0.bias.abs() < 0.005, "aux-IV {p} noise-free: {iv0:?}");
    }
}

/// Closed loop (the MLV table's setup: σ = 6 µm AR(1) ρ = 0.8, dt = 50 µs, 3 s, 100 runs): the
/// auxiliary model is the *open-loop* model driven by the applied input, and the MLV is open-loop
/// unstable (a real pole near +100 1/s), so its simulation diverges and is restarted again and
/// again; besides, in closed loop the input carries the fed-back noise, so even a stable
/// auxiliary model would give instruments correlated with the equation error (inconsistent). The
/// excitation IV is the consistent choice there. Measured and reported (docs/numerics.md);
/// asserted: the auxiliary model is restarted, the auxiliary-model IV is off by more than 10 % on
/// some parameter, the excitation IV by less than 2 % on every one.
#[test]
fn auxiliary_iv_in_closed_loop_is_not_the_consistent_choice() {
    let study = |extra: &str| fdi::noise_bias::BiasStudy {
        stds: vec![6e-6],
        runs: 100,
        estimators: vec!["iv".into()],
        extra: extra.into(),
        ..Default::default()
    };
    let aux = bias_rows(&study(AUXILIARY));
    let exc = bias_rows(&study(""));
    print!("auxiliary:\n{}", fdi::noise_bias::markdown(&aux));
    print!("excitation:\n{}", fdi::noise_bias::markdown(&exc));
    assert!(aux[0].restarts > 0, "{aux:?}");
    assert!(aux.iter().any(|r| r.bias.abs() > 0.10), "{aux:?}");
    assert!(exc.iter().all(|r| r.bias.abs() < 0.02), "{exc:?}");
}

/// `instruments` is validated: an unknown value names the key's line and the allowed values; the
/// auxiliary instruments need a warm-up.
#[test]
fn iv_instruments_key_is_validated() {
    let text = |iv: &str| {
        format!(
            "[run]\nduration = 1.2\n[fault]\n[tests]\ncalibrate = false\nenabled = []\n[estimator]\nkind = \"iv\"\n[estimator.iv]\n{iv}"
        )
    };
    let e = Scenario::from_toml(&text("instruments = \"model\""), "e.toml")
        .and_then(|sc| resolve(&sc).map(|_| ()));
    match e {
        Err(e @ AppError::Config { line: 10, .. }) => {
            let m = e.to_string();
            assert!(m.contains("excitation") && m.contains("auxiliary"), "{m}");
        }
        other => panic!("{other:?}"),
    }
    let sc = Scenario::from_toml(
        &text("instruments = \"auxiliary\"\nwarmup = 0.0\ninstrument_lag = 0.0"),
        "e.toml",
    )
    .unwrap();
    match resolve(&sc) {
        Err(AppError::ConfigValue { key, .. }) => assert_eq!(key, "estimator.iv.warmup"),
        other => panic!("{other:?}"),
    }
}

/// With auxiliary instruments `iv` needs no excitation: recorded data without a `w` column run,
/// and the detector has no lock-step form (it keeps the auxiliary model's state).
#[test]
fn auxiliary_iv_runs_on_data_without_an_excitation() {
    let sc = Scenario::from_toml(
        &format!("[run]\nduration = 1.2\n[fault]\n[tests]\ncalibrate = false\nenabled = []\n[estimator]\nkind = \"iv\"\n{AUXILIARY}"),
        "e.toml",
    )
    .unwrap();
    let exp = resolve(&sc).unwrap();
    let mut det = exp.factory.make(&[]).unwrap();
    let n = 12_000;
    let u: Vec<f64> = (0..n)
        .map(|k| if (k / 40) % 3 == 0 { 1.0 } else { -0.5 })
        .collect();
    let mut rec = fdi::detector::Recorded {
        dt: exp.dt,
        u,
        y: (0..n).map(|k| 1e-6 * ((k as f64) * 0.01).sin()).collect(),
        w: None,
    };
    det.run(&mut rec, n as u64, &mut []).unwrap();
    assert!(det.counters().updates > 0);
}

/// A plug-in structure without the auxiliary form under the auxiliary-model IV: the detector
/// returns the structure's typed `Unsupported` error at the first sample (never a silent
/// fallback).
#[test]
fn a_structure_without_the_auxiliary_form_fails_at_the_first_sample() {
    use fdi_estimators::{InstrumentBank, InstrumentSource, Iv, IvConfig};
    use fdi_traits::{Delta, FdiError, ModelStructure, Regression, StructureInfo};
    use nalgebra::{Const, Vector1};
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
    let g = Gain(StructureInfo {
        name: "gain",
        theta_names: &["g"],
        model_names: &["g"],
        physical_names: &[],
        warmup: 0,
    });
    let cfg = IvConfig {
        dt: 1e-3,
        gamma: 1.0,
        lambda: 0.0,
        p0: vec![100.0],
        bank: InstrumentBank::Laguerre,
        filters: 1,
        filter_rate: 10.0,
        pz0: 1.0,
        warmup: 5,
        instrument_lag: 0,
        instruments: InstrumentSource::Auxiliary,
    };
    let iv = Iv::<f64, Const<1>, Delta>::new(&cfg, Const::<1>).unwrap();
    let mut det = fdi::detector::Detector::new(g, iv, vec![]);
    match det.step(0, 1.0, 2.0) {
        Err(FdiError::Unsupported {
            what: "auxiliary model",
            reason,
        }) => assert!(reason.contains("`gain`"), "{reason}"),
        other => panic!("{:?}", other.map(|v| v.k)),
    }
}
