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
