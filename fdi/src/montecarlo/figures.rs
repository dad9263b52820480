//! The figures of a study, drawn from its summary and rows (no statistic is computed here: the
//! rates, intervals, AUCs and delays are those of `summary.json`, see [`super::summary`]).
//!
//! * `detection_vs_sweep` (with a sweep): the **power curve**, detection probability against the
//!   first swept key at the calibrated thresholds (the nominal ones when the study is not
//!   calibrated), one line per test with its Clopper–Pearson 95 % band, the measured per-run
//!   false-alarm probability in the legend; a second panel at the nominal thresholds when asked
//!   ([`crate::plot::FigureOptions::nominal_panel`], `--nominal-panel`).
//! * `detection_heatmap` (two swept keys): detection probability per test over both fault sizes.
//! * `roc`: per test, the ROC of the per-run largest score at each sweep point with its AUC and
//!   DeLong interval in the legend, and the operating points of the nominal (●) and calibrated (▲)
//!   thresholds.
//! * `delays`: per test, the empirical distribution of the detection delay at the calibrated
//!   thresholds (fraction of fault runs detected within d), one line per point.
//! * `delay_vs_sweep` (with a sweep): mean and median delay against the first swept key with their
//!   intervals.

use std::collections::BTreeMap;
use std::path::Path;

use super::columns::Columns;
use super::rows::Layout;
use super::summary::{StudySummary, ThresholdStats, roc};
use crate::error::AppError;
use crate::plot::{self, AxisKind, HeatMap, Legend, Marker, Panel, Series};
use crate::scenario::ScenarioFile;

/// A swept key and value as a legend reads: `R × 1.05` for a factor key (`fault.R.factor`,
/// `fault.R_factor`), `std = 1e-6` otherwise (the last part of the key).
pub fn value_label(key: &str, v: f64) -> String {
    let parts: Vec<&str> = key.split('.').collect();
    let last = parts.last().copied().unwrap_or(key);
    if last == "factor" && parts.len() >= 2 {
        format!("{} × {v}", parts[parts.len() - 2])
    } else if let Some(stem) = last.strip_suffix("_factor") {
        format!("{stem} × {v}")
    } else {
        format!("{last} = {v}")
    }
}

/// The axis label of a swept key: `fault size: R factor (fault.R.factor)` for a factor key, the
/// key itself otherwise.
pub fn key_label(key: &str) -> String {
    let parts: Vec<&str> = key.split('.').collect();
    let last = parts.last().copied().unwrap_or(key);
    if last == "factor" && parts.len() >= 2 {
        format!("fault size: {} factor ({key})", parts[parts.len() - 2])
    } else if let Some(stem) = last.strip_suffix("_factor") {
        format!("fault size: {stem} factor ({key})")
    } else {
        key.to_string()
    }
}

/// Whether the study has calibrated thresholds (at any point).
fn has_calibration(summary: &StudySummary) -> bool {
    summary
        .points
        .iter()
        .any(|p| p.tests.values().any(|t| t.calibrated.is_some()))
}

/// The statistics of test `name` at point `p` under the calibrated (or nominal) threshold.
fn stats<'s>(
    summary: &'s StudySummary,
    p: usize,
    name: &str,
    calibrated: bool,
) -> Option<&'s ThresholdStats> {
    let t = summary.points.get(p)?.tests.get(name)?;
    if calibrated {
        t.calibrated.as_ref()
    } else {
        Some(&t.nominal)
    }
}

/// The points of each group of a sweep: all points for one key; per value of the second key for
/// two (label suffix, point indices in sweep order).
fn groups(summary: &StudySummary) -> Vec<(String, Vec<usize>)> {
    let mut g: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (p, pt) in summary.points.iter().enumerate() {
        let suffix = match (summary.sweep_keys.get(1), pt.values.get(1)) {
            (Some(k), Some(&v)) => format!(", {}", value_label(k, v)),
            _ => String::new(),
        };
        g.entry(suffix).or_default().push(p);
    }
    g.into_iter().collect()
}

/// "0.10" or "0.08–0.12": the measured per-run false-alarm probability over some points.
fn pfa_text(summary: &StudySummary, ps: &[usize], name: &str, calibrated: bool) -> String {
    let v: Vec<f64> = ps
        .iter()
        .filter_map(|&p| stats(summary, p, name, calibrated)?.p_false_alarm_per_run)
        .collect();
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() {
        "n/a".into()
    } else if hi - lo < 5e-3 {
        format!("{lo:.2}")
    } else {
        format!("{lo:.2}–{hi:.2}")
    }
}

/// The power curves of a swept study: per test (and value of the second key), detection
/// probability against the first key under the calibrated (`calibrated`) or nominal thresholds,
/// with the Clopper–Pearson band: exactly the `detection_rate` and `detection_rate_ci95` of the
/// summary's points. Empty without a sweep.
pub fn power_curves(summary: &StudySummary, tests: &[String], calibrated: bool) -> Vec<Series> {
    if summary.sweep_keys.is_empty() {
        return Vec::new();
    }
    let gs = groups(summary);
    let mut out = Vec::new();
    for (ti, name) in tests.iter().enumerate() {
        for (gi, (suffix, ps)) in gs.iter().enumerate() {
            let mut x = Vec::new();
            let mut y = Vec::new();
            let mut lo = Vec::new();
            let mut hi = Vec::new();
            for &p in ps {
                let Some(st) = stats(summary, p, name, calibrated) else {
                    continue;
                };
                x.push(summary.points[p].values[0]);
                y.push(st.detection_rate.unwrap_or(f64::NAN));
                let ci = st.detection_rate_ci95.unwrap_or([f64::NAN, f64::NAN]);
                lo.push(ci[0]);
                hi.push(ci[1]);
            }
            let which = if calibrated { "calibrated" } else { "nominal" };
            out.push(Series {
                label: format!(
                    "{name}{suffix} ({which} P(FA/run) = {})",
                    pfa_text(summary, ps, name, calibrated)
                ),
                x,
                y,
                color: ti * gs.len() + gi,
                dashed: !calibrated,
                band: Some((lo, hi)),
                marker: Marker::Circle,
                ..Default::default()
            });
        }
    }
    out
}

fn rate_panel(
    title: String,
    x_label: String,
    y_label: &str,
    series: Vec<Series>,
) -> Panel<'static> {
    Panel {
        title,
        x_label,
        y_label: y_label.into(),
        series,
        y_kind: AxisKind::Rate,
        y_range: Some((-0.02, 1.02)),
        legend: Legend::Right,
        ..Default::default()
    }
}

/// The detection horizon of the study's scenario, s.
fn horizon_s(summary: &StudySummary) -> Option<f64> {
    serde_json::from_value::<ScenarioFile>(summary.scenario.clone())
        .ok()
        .map(|f| f.tests.horizon)
        .filter(|h| h.is_finite() && *h > 0.0)
}

fn power_figure(dir: &Path, layout: &Layout, summary: &StudySummary) -> Result<(), AppError> {
    let cal = has_calibration(summary);
    let tests = &layout.tests;
    let key = &summary.sweep_keys[0];
    let mut panels = vec![rate_panel(
        if cal {
            "Power curve: calibrated thresholds, 95 % Clopper–Pearson bands".into()
        } else {
            "Power curve: nominal thresholds (not calibrated), 95 % Clopper–Pearson".into()
        },
        key_label(key),
        "detection probability (fault runs)",
        power_curves(summary, tests, cal),
    )];
    if cal && plot::options().nominal_panel {
        panels.push(rate_panel(
            "Power curve: nominal thresholds (dashed), 95 % Clopper–Pearson".into(),
            key_label(key),
            "detection probability (fault runs)",
            power_curves(summary, tests, false),
        ));
    }
    plot::save(&dir.join("detection_vs_sweep"), &panels, 1000, 460)?;
    if summary.sweep_keys.len() == 2 {
        let k1 = &summary.sweep_keys[1];
        let mut xs: Vec<f64> = summary.points.iter().map(|p| p.values[0]).collect();
        let mut ys: Vec<f64> = summary.points.iter().map(|p| p.values[1]).collect();
        for v in [&mut xs, &mut ys] {
            v.sort_by(f64::total_cmp);
            v.dedup();
        }
        let maps: Vec<HeatMap> = tests
            .iter()
            .map(|name| {
                let mut values = vec![vec![f64::NAN; xs.len()]; ys.len()];
                for (p, pt) in summary.points.iter().enumerate() {
                    let ix = xs.iter().position(|&x| x == pt.values[0]);
                    let iy = ys.iter().position(|&y| y == pt.values[1]);
                    if let (Some(ix), Some(iy)) = (ix, iy) {
                        values[iy][ix] = stats(summary, p, name, cal)
                            .and_then(|s| s.detection_rate)
                            .unwrap_or(f64::NAN);
                    }
                }
                HeatMap {
                    title: format!(
                        "{name}: detection probability at the {} thresholds",
                        if cal { "calibrated" } else { "nominal" }
                    ),
                    x_label: key_label(key),
                    y_label: key_label(k1),
                    x_ticks: xs.iter().map(|v| v.to_string()).collect(),
                    y_ticks: ys.iter().map(|v| v.to_string()).collect(),
                    values,
                }
            })
            .collect();
        plot::save_heatmaps(&dir.join("detection_heatmap"), &maps, 760, 440)?;
    }
    Ok(())
}

/// The label of point `p` (`R × 1.05, L0 × 1.2`), or `all runs` without a sweep.
fn point_label(summary: &StudySummary, p: usize) -> String {
    if summary.sweep_keys.is_empty() {
        return "all runs".into();
    }
    summary
        .sweep_keys
        .iter()
        .zip(&summary.points[p].values)
        .map(|(k, &v)| value_label(k, v))
        .collect::<Vec<_>>()
        .join(", ")
}

fn roc_figure(
    dir: &Path,
    layout: &Layout,
    cols: &Columns,
    summary: &StudySummary,
) -> Result<(), AppError> {
    let cal = has_calibration(summary);
    let n_points = summary.points.len();
    let mut panels = Vec::new();
    for (t, name) in layout.tests.iter().enumerate() {
        // No chance diagonal: x (a false alarm anywhere in the monitoring period) and y (an alarm
        // within the shorter horizon) count different windows, so a test that cannot see the
        // fault lies below the diagonal (see docs/studies.md).
        let mut series = Vec::new();
        for p in 0..n_points {
            let r = roc(&cols.points[p].tests[t]);
            let auc = summary.points[p]
                .tests
                .get(name)
                .and_then(|x| x.auc.as_ref())
                .map(|a| format!(": AUC {:.3} [{:.3}, {:.3}]", a.value, a.ci95[0], a.ci95[1]))
                .unwrap_or_default();
            series.push(Series {
                label: format!("{}{auc}", point_label(summary, p)),
                x: r.iter().map(|x| x.0).collect(),
                y: r.iter().map(|x| x.1).collect(),
                color: p,
                ..Default::default()
            });
            for (calibrated, marker) in [(false, Marker::Circle), (true, Marker::Triangle)] {
                if let Some(s) = stats(summary, p, name, calibrated) {
                    series.push(Series {
                        x: vec![s.p_false_alarm_per_run.unwrap_or(f64::NAN)],
                        y: vec![s.detection_rate.unwrap_or(f64::NAN)],
                        color: p,
                        no_line: true,
                        marker,
                        ..Default::default()
                    });
                }
            }
        }
        // Legend entries for the marker shapes.
        series.push(Series {
            label: "nominal threshold".into(),
            color: 6,
            no_line: true,
            marker: Marker::Circle,
            ..Default::default()
        });
        if cal {
            series.push(Series {
                label: "calibrated threshold".into(),
                color: 6,
                no_line: true,
                marker: Marker::Triangle,
                ..Default::default()
            });
        }
        let mut panel = rate_panel(
            format!("ROC of {name}: per-run largest score, AUC with DeLong 95 %"),
            "P(false alarm per run): null runs, monitoring period".into(),
            "detection probability within the horizon",
            series,
        );
        panel.x_kind = AxisKind::Rate;
        panel.x_range = Some((-0.02, 1.02));
        panels.push(panel);
    }
    plot::save(&dir.join("roc"), &panels, 1000, 460)?;
    Ok(())
}

fn delay_figures(
    dir: &Path,
    layout: &Layout,
    cols: &Columns,
    summary: &StudySummary,
) -> Result<(), AppError> {
    let cal = has_calibration(summary);
    let which = if cal { "calibrated" } else { "nominal" };
    let horizon = horizon_s(summary);
    let mut panels = Vec::new();
    for (t, name) in layout.tests.iter().enumerate() {
        let mut series = Vec::new();
        for p in 0..summary.points.len() {
            let fault = cols.points[p].tests[t].delays(cal);
            let mut d: Vec<f64> = fault.iter().copied().filter(|x| x.is_finite()).collect();
            d.sort_by(f64::total_cmp);
            let n = fault.len().max(1) as f64;
            // The empirical CDF: 0 at delay 0, a step of 1/n per detected run, held to the end of
            // the horizon (where it is the detection rate).
            let mut x = vec![0.0];
            let mut y = vec![0.0];
            for (i, v) in d.iter().enumerate() {
                x.push(*v);
                y.push((i + 1) as f64 / n);
            }
            if let Some(h) = horizon {
                x.push(h);
                y.push(d.len() as f64 / n);
            }
            series.push(Series {
                label: point_label(summary, p),
                x,
                y,
                color: p,
                steps: true,
                ..Default::default()
            });
        }
        let mut panel = rate_panel(
            format!("{name}: detection delay, {which} thresholds"),
            "delay after the fault".into(),
            "fraction of fault runs detected",
            series,
        );
        panel.x_unit = "s".into();
        panel.x_range = horizon.map(|h| (0.0, h));
        panels.push(panel);
    }
    plot::save(&dir.join("delays"), &panels, 1000, 400)?;

    if summary.sweep_keys.is_empty() {
        return Ok(());
    }
    let gs = groups(summary);
    let key = &summary.sweep_keys[0];
    let mut mean = Vec::new();
    let mut median = Vec::new();
    for (ti, name) in layout.tests.iter().enumerate() {
        for (gi, (suffix, ps)) in gs.iter().enumerate() {
            let pts: Vec<(f64, &ThresholdStats)> = ps
                .iter()
                .filter_map(|&p| Some((summary.points[p].values[0], stats(summary, p, name, cal)?)))
                .collect();
            let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
            let get = |f: &dyn Fn(&ThresholdStats) -> Option<f64>| -> Vec<f64> {
                pts.iter().map(|p| f(p.1).unwrap_or(f64::NAN)).collect()
            };
            // Delays are ≥ 0: a Student-t band that reaches below 0 (few, skewed delays) is drawn
            // from 0; summary.json keeps the interval as computed.
            let band = |f: &dyn Fn(&ThresholdStats) -> Option<[f64; 2]>| {
                (
                    pts.iter()
                        .map(|p| f(p.1).map(|c| c[0].max(0.0)).unwrap_or(f64::NAN))
                        .collect(),
                    pts.iter()
                        .map(|p| f(p.1).map(|c| c[1]).unwrap_or(f64::NAN))
                        .collect(),
                )
            };
            let color = ti * gs.len() + gi;
            mean.push(Series {
                label: format!("{name}{suffix}"),
                x: x.clone(),
                y: get(&|s| s.delay_mean_s),
                band: Some(band(&|s| s.delay_mean_ci95)),
                color,
                marker: Marker::Circle,
                ..Default::default()
            });
            median.push(Series {
                label: format!("{name}{suffix}"),
                x,
                y: get(&|s| s.delay_median_s),
                band: Some(band(&|s| s.delay_median_ci95)),
                color,
                marker: Marker::Square,
                ..Default::default()
            });
        }
    }
    let panel = |title: String, series: Vec<Series>| Panel {
        title,
        x_label: key_label(key),
        y_label: "delay after the fault (detected runs)".into(),
        series,
        y_unit: "s".into(),
        legend: Legend::Right,
        ..Default::default()
    };
    plot::save(
        &dir.join("delay_vs_sweep"),
        &[
            panel(
                format!("Mean delay, {which} thresholds (Student-t 95 %)"),
                mean,
            ),
            panel(
                format!("Median delay, {which} thresholds (order-statistic 95 %)"),
                median,
            ),
        ],
        1000,
        400,
    )?;
    Ok(())
}

/// Writes the study's figures into `dir` (see the module docs for which), in the format in force
/// ([`crate::plot::with_options`]).
pub fn figures(
    dir: &Path,
    layout: &Layout,
    cols: &Columns,
    summary: &StudySummary,
) -> Result<(), AppError> {
    roc_figure(dir, layout, cols, summary)?;
    delay_figures(dir, layout, cols, summary)?;
    if !summary.sweep_keys.is_empty() {
        power_figure(dir, layout, summary)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legends_read_by_value() {
        assert_eq!(value_label("fault.R.factor", 1.05), "R × 1.05");
        assert_eq!(value_label("fault.R_factor", 1.5), "R × 1.5");
        assert_eq!(value_label("noise.std", 1e-6), "std = 0.000001");
        assert_eq!(
            key_label("fault.L0.factor"),
            "fault size: L0 factor (fault.L0.factor)"
        );
        assert_eq!(key_label("noise.std"), "noise.std");
    }
}
