//! The residual diagnostics of a run (`residual_diagnostics` in `summary.json`, the figure
//! `residual_acf.png|svg`, the warnings on stderr): do the residual tests' assumptions — white,
//! Gaussian, constant variance — hold on the run's fault-free monitored residual?
//! The statistics are the library's ([`fdi_tests::diagnostics`]); this module only picks the
//! samples, repeats the run's whitening when `[tests.whiten]` is on, and words the warnings.
//!
//! * **Samples**: ε(k) over the monitored fault-free part `[monitor_start, fault)` (the whole
//!   monitored part when the run has no fault), as the run's [`ResidualKeeper`] kept it; missing
//!   samples are left out (the series is joined across them).
//! * **After whitening**: the AR model is fitted by [`fdi_tests::whiten::fit_ar`] on the reference
//!   window's residuals, exactly as every test's [`fdi_tests::Whitened`] wrapper fits it (same
//!   samples, same function: the same coefficients when no reference sample is missing), and the
//!   monitored part is whitened with the reference's last samples as its first lags. Ljung–Box then
//!   has h − p degrees of freedom.
//! * **After the adaptive scale** (`[tests.scale]`, for the tests it applies to): r(k) =
//!   (e − μ̂)/σ̂(k) of the (whitened) residual, by the tests' own [`EwmaScale`] started on the
//!   reference window's values — the series the scaled tests see, sample for sample, when no
//!   reference sample is missing. It answers whether the scale absorbed the variance drift
//!   (CUSUM of squares) and whether r is white and Gaussian (`scaled` in `summary.json`).
//! * **Warnings**: on each residual the tests see — the unscaled (or whitened) one for the tests
//!   the scale does not apply to, the scaled one for the others — naming those tests.

use std::path::Path;

use serde::{Deserialize, Serialize};

use fdi_tests::diagnostics::{Assumption, DiagnosticsConfig, ResidualDiagnostics, diagnose};
use fdi_tests::whiten::{ArFit, EwmaScale, ScaleConfig, fit_ar};

use crate::error::AppError;
use crate::experiment::Experiment;
use crate::observe::ResidualKeeper;
use crate::plot::{self, Legend, Marker, Panel, Series};

/// The `residual_diagnostics` block of `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticsReport {
    /// Start of the diagnosed part, s.
    pub from_s: f64,
    /// End of the diagnosed part (exclusive), s.
    pub to_s: f64,
    /// Valid samples diagnosed.
    pub samples: u64,
    /// Missing samples left out.
    pub missing: u64,
    /// Diagnostics of ε(k) as the estimator produced it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw: Option<ResidualDiagnostics>,
    /// Why `raw` is absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_error: Option<String>,
    /// The AR model of `[tests.whiten]`, fitted on the reference window.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub whitening: Option<ArFit>,
    /// Diagnostics of the whitened residual (what the tests see).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub whitened: Option<ResidualDiagnostics>,
    /// Why `whitened` is absent (or the whitening fell back to order 0), when whitening is on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub whitened_error: Option<String>,
    /// `[tests.scale]`'s half-life in samples, when the scaled residual was diagnosed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_half_life_samples: Option<f64>,
    /// Diagnostics of the scaled residual r(k) = (e − μ̂)/σ̂(k) that the `scaled_tests` see (after
    /// the whitening when it is on), reproduced with the tests' own [`EwmaScale`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scaled: Option<ResidualDiagnostics>,
    /// Why `scaled` is absent when the scale is on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scaled_error: Option<String>,
    /// The tests that see the scaled residual (empty without `[tests.scale]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scaled_tests: Vec<String>,
    /// The warnings printed on stderr.
    pub warnings: Vec<String>,
}

fn finite(x: &[f64]) -> Vec<f64> {
    x.iter().copied().filter(|v| v.is_finite()).collect()
}

/// [`diagnose`] of `values` whose model took `fitted` parameters: the diagnostics, or why not.
fn diagnosed(values: &[f64], fitted: usize) -> (Option<ResidualDiagnostics>, Option<String>) {
    let cfg = DiagnosticsConfig {
        fitted_params: fitted,
        ..Default::default()
    };
    match diagnose(values, &cfg) {
        Ok(d) => (Some(d), None),
        Err(e) => (None, Some(e.to_string())),
    }
}

/// What the bank's tests see, for [`residual_diagnostics`]: `[tests.whiten]`, `[tests.scale]` and
/// which tests the scale applies to.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Seen {
    /// `[tests.whiten] max_order` when whitening is on.
    pub whiten: Option<usize>,
    /// The EWMA scale of `[tests.scale]` when on.
    pub scale: Option<ScaleConfig>,
    /// The tests that see the scaled residual (bank order).
    pub scaled: Vec<String>,
    /// The tests that see the unscaled one.
    pub unscaled: Vec<String>,
}

impl Seen {
    /// What the tests of `exp` see.
    pub fn of(exp: &Experiment) -> Seen {
        let (mut scaled, mut unscaled) = (Vec::new(), Vec::new());
        for (t, &sc) in exp.tests.iter().zip(&exp.scaled) {
            // `scaled` is all false without [tests.scale] (plugins::tests::Conditioning).
            if sc {
                scaled.push(t.name().to_string());
            } else {
                unscaled.push(t.name().to_string());
            }
        }
        Seen {
            whiten: exp.conditioning.whiten.map(|w| w.max_order),
            scale: exp.conditioning.scale,
            scaled,
            unscaled,
        }
    }

    /// Unconditioned tests (`whiten` as given, no scale), for callers without an experiment.
    pub fn plain(whiten: Option<usize>) -> Seen {
        Seen {
            whiten,
            ..Default::default()
        }
    }
}

/// The diagnostics of the residual `keeper` kept, as the tests `seen` describes see it: raw, after
/// the whitening, and after the adaptive scale (each when on).
pub fn residual_diagnostics(keeper: &ResidualKeeper, seen: &Seen, dt: f64) -> DiagnosticsReport {
    let whiten = seen.whiten;
    let raw_values = finite(&keeper.monitored);
    let missing = (keeper.monitored.len() - raw_values.len()) as u64;
    let (from_s, to_s) = (
        keeper.monitor_start as f64 * dt,
        (keeper.monitor_start + keeper.monitored.len() as u64) as f64 * dt,
    );
    let (raw, raw_error) = diagnosed(&raw_values, 0);
    let skip = (keeper.reference_start - keeper.from) as usize;
    // The residual the scale sees (whitened first when on), over [from, end), NaN kept.
    let mut base = keeper.reference.clone();
    base.extend_from_slice(&keeper.monitored);
    let (mut whitening, mut whitened, mut whitened_error) = (None, None, None);
    let mut fitted = 0;
    if let Some(max_order) = whiten {
        let ref_values = finite(keeper.reference.get(skip..).unwrap_or(&[]));
        let fit = match fit_ar(&ref_values, max_order) {
            Ok(f) => Some(f),
            Err(e) => {
                whitened_error = Some(format!(
                    "the AR fit on the reference window failed ({e}); the tests use order 0 (the reference mean removed)"
                ));
                None
            }
        };
        let applied = fit.clone().unwrap_or_else(|| {
            let m = ref_values.iter().sum::<f64>() / ref_values.len().max(1) as f64;
            ArFit::identity(if m.is_finite() { m } else { 0.0 })
        });
        base = applied.whiten(&base);
        fitted = applied.order;
        let (d, e) = diagnosed(&finite(&base[keeper.reference.len()..]), fitted);
        whitened = d;
        // A failed diagnosis says more than the fallback of a failed fit.
        whitened_error = e.or(whitened_error);
        whitening = fit;
    }
    // The adaptive scale, repeated exactly as fdi_tests::Scaled runs it: started on the reference
    // window's values, then one EWMA step per monitored sample.
    let (mut scaled, mut scaled_error): (Option<ResidualDiagnostics>, Option<String>) =
        (None, None);
    if let Some(cfg) = seen.scale.filter(|_| !seen.scaled.is_empty()) {
        let reference = finite(base.get(skip..keeper.reference.len()).unwrap_or(&[]));
        let mut scale = EwmaScale::from_reference(&reference, cfg.beta());
        let r: Vec<f64> = base[keeper.reference.len()..]
            .iter()
            .map(|&e| scale.next(e))
            .collect();
        (scaled, scaled_error) = diagnosed(&finite(&r), fitted);
    }
    let what = if whiten.is_some() {
        "whitened residual"
    } else {
        "residual"
    };
    let mut warnings = Vec::new();
    let range = format!("fault-free part [{from_s}, {to_s}) s");
    let mut warn = |what: String, d: &ResidualDiagnostics, hint_scale: bool| {
        if d.failed.is_empty() {
            return;
        }
        let failed = &d.failed;
        let hint = match (whiten.is_some(), failed.contains(&Assumption::White)) {
            (false, true) => {
                "; whiten it ([tests.whiten]) or calibrate the thresholds on comparable fault-free data"
            }
            (true, true) => {
                "; raise tests.whiten.max_order or calibrate the thresholds on comparable fault-free data"
            }
            _ if failed.contains(&Assumption::ConstantVariance) => {
                if hint_scale {
                    "; the adaptive scale did not absorb the variance change: shorten tests.scale.half_life"
                } else {
                    "; for the mean tests an adaptive scale ([tests.scale]) absorbs a slow variance drift"
                }
            }
            _ => "",
        };
        warnings.push(format!(
            "residual diagnostics ({what}, {range}): {}: the nominal false-alarm rates are not to be trusted{hint}",
            d.verdict_of(failed)
                .strip_suffix(": the nominal thresholds of the residual tests do not hold")
                .unwrap_or_default()
        ));
    };
    let unscaled_seen = if whiten.is_some() {
        (&whitened, &whitened_error)
    } else {
        (&raw, &raw_error)
    };
    let mut errors = Vec::new();
    // The unscaled residual: what every test sees without [tests.scale], or the tests it skips.
    if seen.scale.is_none() || !seen.unscaled.is_empty() {
        let what = if seen.scale.is_some() {
            format!("{what}, seen by {}", seen.unscaled.join(", "))
        } else {
            what.to_string()
        };
        match unscaled_seen {
            (Some(d), _) => warn(what, d, false),
            (None, Some(e)) => errors.push(e.clone()),
            (None, None) => {}
        }
    }
    if seen.scale.is_some() && !seen.scaled.is_empty() {
        let what = format!("scaled {what}, seen by {}", seen.scaled.join(", "));
        match (&scaled, &scaled_error) {
            (Some(d), _) => warn(what, d, true),
            (None, Some(e)) => errors.push(e.clone()),
            (None, None) => {}
        }
    }
    errors.dedup();
    for e in errors {
        warnings.push(format!(
            "residual diagnostics: not computed on the {range}: {e}"
        ));
    }
    DiagnosticsReport {
        from_s,
        to_s,
        samples: raw_values.len() as u64,
        missing,
        raw,
        raw_error,
        whitening,
        whitened,
        whitened_error,
        scale_half_life_samples: seen
            .scale
            .filter(|_| scaled.is_some() || scaled_error.is_some())
            .map(|c| c.half_life),
        scaled,
        scaled_error,
        scaled_tests: seen.scaled.clone(),
        warnings,
    }
}

/// Writes `residual_acf.png|svg` into `dir`: the autocorrelation with its white-noise and Bartlett
/// bands, and the segment variances, of the raw (and whitened) residual. `None` when there was
/// nothing to diagnose.
pub fn figure(dir: &Path, rep: &DiagnosticsReport) -> Result<Option<String>, AppError> {
    let parts: Vec<(&str, &ResidualDiagnostics, usize, Marker)> = [
        ("residual ε", rep.raw.as_ref(), 0, Marker::Circle),
        (
            "whitened residual",
            rep.whitened.as_ref(),
            1,
            Marker::Triangle,
        ),
        ("scaled residual", rep.scaled.as_ref(), 2, Marker::Square),
    ]
    .into_iter()
    .filter_map(|(l, d, c, m)| d.map(|d| (l, d, c, m)))
    .collect();
    let Some(first) = parts.first() else {
        return Ok(None);
    };
    let lags = first.1.acf.values.len();
    let mut acf = Panel {
        title: format!(
            "Residual autocorrelation, fault-free part [{:.4}, {:.4}) s",
            rep.from_s, rep.to_s
        ),
        x_label: "lag (samples)".into(),
        y_label: "autocorrelation r_k".into(),
        legend: Legend::Right,
        ..Default::default()
    };
    let x: Vec<f64> = (1..lags).map(|k| k as f64).collect();
    let b = first.1.acf.white_band;
    acf.series.push(Series {
        label: format!(
            "{:.0} % white-noise band ±{b:.3}",
            100.0 * first.1.acf.confidence
        ),
        x: x.clone(),
        y: vec![0.0; x.len()],
        color: usize::MAX,
        band: Some((vec![-b; x.len()], vec![b; x.len()])),
        ..Default::default()
    });
    for (label, d, color, marker) in &parts {
        let n = d.acf.values.len().min(lags);
        let xs: Vec<f64> = (1..n).map(|k| k as f64).collect();
        acf.series.push(Series {
            label: format!("{label} (Ljung–Box p = {:.2e})", d.ljung_box.p_value),
            x: xs.clone(),
            y: d.acf.values[1..n].to_vec(),
            color: *color,
            no_line: true,
            marker: *marker,
            ..Default::default()
        });
        for sign in [1.0, -1.0] {
            acf.series.push(Series {
                label: if sign > 0.0 {
                    format!("Bartlett band, {label}")
                } else {
                    String::new()
                },
                x: xs.clone(),
                y: d.acf.bartlett_band[1..n].iter().map(|v| sign * v).collect(),
                color: *color,
                dashed: true,
                ..Default::default()
            });
        }
    }
    let mut seg = Panel {
        title: "Variance of consecutive segments (constant variance: flat)".into(),
        x_label: "segment centre t".into(),
        x_unit: "s".into(),
        y_label: "segment variance".into(),
        legend: Legend::Right,
        ..Default::default()
    };
    for (label, d, color, marker) in &parts {
        let m = d.segment_variances.len();
        if m == 0 {
            continue;
        }
        let w = (rep.to_s - rep.from_s) / m as f64;
        seg.series.push(Series {
            label: format!(
                "{label} (CUSUM of squares p = {:.2e})",
                d.cusum_of_squares.p_value
            ),
            x: (0..m).map(|i| rep.from_s + (i as f64 + 0.5) * w).collect(),
            y: d.segment_variances.clone(),
            color: *color,
            marker: *marker,
            ..Default::default()
        });
    }
    let top = seg
        .series
        .iter()
        .flat_map(|s| s.y.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    if top > 0.0 {
        seg.y_range = Some((0.0, 1.15 * top));
    }
    let name = plot::file_name("residual_acf");
    plot::save(&dir.join(&name), &[acf, seg], 1000, 380)?;
    Ok(Some(name))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fdi_traits::testing::{rng, standard_normal};

    fn keeper(x: &[f64], reference: usize) -> ResidualKeeper {
        let mut k = ResidualKeeper::new(10, 10 + reference as u64, x.len() as u64, 5);
        k.reference = x[5..10 + reference].to_vec();
        k.monitored = x[10 + reference..].to_vec();
        k
    }

    #[test]
    fn coloured_residual_warns_and_whitening_clears_it() {
        let mut r = rng(11);
        let mut s = 0.0;
        let x: Vec<f64> = (0..6000)
            .map(|_| {
                s = 0.8 * s + standard_normal(&mut r);
                s
            })
            .collect();
        let k = keeper(&x, 2000);
        let raw = residual_diagnostics(&k, &Seen::plain(None), 1e-3);
        assert!(!raw.raw.as_ref().unwrap().white);
        assert_eq!(raw.warnings.len(), 1, "{:?}", raw.warnings);
        assert!(
            raw.warnings[0].contains("[tests.whiten]"),
            "{}",
            raw.warnings[0]
        );
        assert_eq!(raw.samples, 6000 - 2010);
        let w = residual_diagnostics(&k, &Seen::plain(Some(10)), 1e-3);
        assert_eq!(w.whitening.as_ref().unwrap().order, 1);
        let wd = w.whitened.as_ref().unwrap();
        assert!(wd.white, "{}", wd.verdict);
        assert_eq!(wd.fitted_params, 1);
        assert!(w.warnings.is_empty(), "{:?}", w.warnings);
        // the report round-trips through JSON
        let j = serde_json::to_string(&w).unwrap();
        assert_eq!(serde_json::from_str::<DiagnosticsReport>(&j).unwrap(), w);
    }

    /// White Gaussian residual whose σ doubles linearly over the run: the unscaled residual fails
    /// the constant-variance check, the scaled one (half-life 50 samples) passes it, and the
    /// scaled series is exactly what `fdi_tests::Scaled` hands its inner test.
    #[test]
    fn the_scaled_residual_is_diagnosed_as_the_scaled_tests_see_it() {
        use fdi_tests::{Reference, Scaled};
        use fdi_traits::{Decision, Observation, ResidualTest};
        let mut r = rng(5);
        let n = 8000;
        let x: Vec<f64> = (0..n)
            .map(|k| (1.0 + k as f64 / n as f64) * standard_normal(&mut r))
            .collect();
        let k = keeper(&x, 2000);
        let scale = ScaleConfig {
            half_life: 50.0,
            reference: Reference::Window {
                start: 10,
                len: 2000,
            },
        };
        let seen = Seen {
            whiten: None,
            scale: Some(scale),
            scaled: vec!["student".into()],
            unscaled: vec!["fisher".into()],
        };
        let rep = residual_diagnostics(&k, &seen, 1e-3);
        let raw = rep.raw.as_ref().unwrap();
        assert!(
            raw.failed.contains(&Assumption::ConstantVariance),
            "{}",
            raw.verdict
        );
        let sc = rep.scaled.as_ref().unwrap();
        assert!(sc.failed.is_empty(), "{}", sc.verdict);
        assert_eq!(rep.scaled_tests, ["student"]);
        assert_eq!(rep.scale_half_life_samples, Some(50.0));
        // one warning, for the unscaled residual the variance test sees
        assert_eq!(rep.warnings.len(), 1, "{:?}", rep.warnings);
        assert!(
            rep.warnings[0].contains("seen by fisher"),
            "{}",
            rep.warnings[0]
        );
        // The series diagnosed is the one Scaled feeds its inner test: record it.
        struct Tap(Vec<f64>);
        impl ResidualTest<f64> for Tap {
            fn name(&self) -> &str {
                "tap"
            }
            fn update(&mut self, o: &Observation<'_, f64>) -> Decision {
                self.0.push(o.innovation.error);
                Decision::Warmup
            }
            fn reset(&mut self) {}
        }
        let mut t = Scaled::new(Tap(Vec::new()), scale).unwrap();
        for (i, &v) in x.iter().enumerate() {
            t.update(&Observation::of_residual(i as u64, v));
        }
        let tapped = &t.inner().0[2000..];
        let mut es = EwmaScale::from_reference(&x[10..2010], scale.beta());
        let mine: Vec<f64> = x[2010..].iter().map(|&e| es.next(e)).collect();
        assert_eq!(tapped.len(), mine.len());
        assert!(
            tapped
                .iter()
                .zip(&mine)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        // and the report's scaled diagnostics are those of the series Scaled really fed its test
        assert_eq!(rep.scaled, diagnosed(tapped, 0).0);
        let j = serde_json::to_string(&rep).unwrap();
        assert_eq!(serde_json::from_str::<DiagnosticsReport>(&j).unwrap(), rep);
    }

    #[test]
    fn too_short_a_part_is_reported_not_failed() {
        let x: Vec<f64> = (0..40).map(|k| (k as f64).sin()).collect();
        let k = keeper(&x, 25);
        let rep = residual_diagnostics(&k, &Seen::plain(None), 1.0);
        assert!(rep.raw.is_none());
        assert!(rep.raw_error.as_ref().unwrap().contains("at least 20"));
        assert!(
            rep.warnings[0].contains("not computed"),
            "{:?}",
            rep.warnings
        );
    }
}
