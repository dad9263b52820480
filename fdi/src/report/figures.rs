//! The figures of a run: the input and output (Fig. 3 of the paper), one figure per model parameter
//! with its true value where known, one per residual test with its nominal and calibrated bounds,
//! and an overview. Labels and units come from the plug-ins. Nominal thresholds are solid, calibrated
//! ones dashed (in the legend too); time ticks carry their unit (`500 ms`), other values use
//! engineering notation; the format is the one in force ([`crate::plot::with_options`]).

use std::path::Path;

use crate::error::AppError;
use crate::observe::SeriesRecorder;
use crate::plot::{self, HRule, Line, Panel};
use crate::registry::Signals;

use super::RunFacts;

/// Labels of a run's figures, from the plug-ins.
#[derive(Clone, Debug)]
pub struct FigureLabels {
    /// Input and output labels and units (the plant's, or the recorded columns').
    pub signals: Signals,
    /// Units of the model parameters (the structure's, for those signals).
    pub model_units: Vec<String>,
    /// Per nominal test: the statistic's axis label and whether it is drawn on a log axis.
    pub tests: Vec<(String, bool)>,
}

/// Writes the figures of a run into `dir`: `fig3_input_gap.png`, one figure per model parameter
/// (`fig4_<name>.png`, …), one per test (after those), and `overview.png` (`.svg` with
/// `--format svg`). Returns the file names.
pub fn figures<'a>(
    dir: &Path,
    rec: &'a SeriesRecorder,
    summary: &RunFacts,
    labels: &FigureLabels,
) -> Result<Vec<String>, AppError> {
    let input_label = (
        labels.signals.input.label.as_str(),
        labels.signals.input.unit.as_str(),
    );
    let output_label = (
        labels.signals.output.label.as_str(),
        labels.signals.output.unit.as_str(),
    );
    let mut files = Vec::new();
    let t_end = rec.t.last().copied().unwrap_or(1.0);
    let fault_t = summary.fault_sample.map(|f| f as f64 * summary.dt);
    let marker = fault_t.map(|t| (t, "fault".to_string()));
    let xl = "time t".to_string();
    let time_axis = |p: Panel<'a>| -> Panel<'a> {
        Panel {
            x_unit: "s".into(),
            x_range: Some((0.0, t_end)),
            ..p
        }
    };

    let mut fig3 = vec![time_axis(Panel {
        title: format!("Input: {}", input_label.0),
        x_label: xl.clone(),
        y_label: format!("{} ({})", input_label.0, input_label.1),
        lines: vec![Line {
            label: input_label.0.into(),
            x: &rec.t,
            y: &rec.u,
            color: 0,
        }],
        marker: marker.clone(),
        ..Default::default()
    })];
    if rec.w.iter().any(|w| w.is_finite()) {
        fig3[0].lines.push(Line {
            label: "excitation w (V)".into(),
            x: &rec.t,
            y: &rec.w,
            color: 1,
        });
    }
    fig3.push(time_axis(Panel {
        title: format!("Output: {}", output_label.0),
        x_label: xl.clone(),
        y_label: format!("{} ({})", output_label.0, output_label.1),
        lines: vec![Line {
            label: output_label.0.into(),
            x: &rec.t,
            y: &rec.y,
            color: 0,
        }],
        marker: marker.clone(),
        ..Default::default()
    }));
    let name = plot::file_name("fig3_input_gap");
    plot::save(&dir.join(&name), &fig3, 1000, 360)?;
    files.push(name);

    let mut fig_no = 4;
    let mut overview: Vec<Panel<'_>> = vec![fig3[1].clone()];
    for (i, n) in summary.model_names.iter().enumerate() {
        let unit = labels.model_units.get(i).map(String::as_str).unwrap_or("-");
        let mut rules = Vec::new();
        if let Some((tb, ta)) = &summary.model_true {
            let f = fault_t.unwrap_or(t_end);
            rules.push(HRule {
                label: format!("true {n} before"),
                y: tb[i],
                x0: 0.0,
                x1: f,
                color: 2,
            });
            if fault_t.is_some() {
                rules.push(HRule {
                    label: format!("true {n} after"),
                    y: ta[i],
                    x0: f,
                    x1: t_end,
                    color: 1,
                });
            }
        }
        let p = time_axis(Panel {
            title: format!("Estimate of {n}"),
            x_label: xl.clone(),
            y_label: format!("{n} ({unit})"),
            lines: vec![Line {
                label: format!("estimated {n}"),
                x: &rec.t,
                y: &rec.model[i],
                color: 0,
            }],
            rules,
            marker: marker.clone(),
            ..Default::default()
        });
        let name = plot::file_name(&format!("fig{fig_no}_{n}"));
        plot::save(&dir.join(&name), std::slice::from_ref(&p), 1000, 420)?;
        files.push(name);
        overview.push(p);
        fig_no += 1;
    }
    for (i, t) in summary.tests.iter().enumerate() {
        let (stat_label, log_y) = labels
            .tests
            .get(i)
            .cloned()
            .unwrap_or_else(|| ("statistic".into(), false));
        // Nominal solid (vermillion), calibrated dashed (bluish green): told apart by colour and
        // by dash, so neither hides the other where they coincide.
        let mut solid = Vec::new();
        let mut dashed = Vec::new();
        for (b, label, color, calibrated) in [
            (t.nominal, "nominal", 1, false),
            (t.calibrated, "calibrated", 2, true),
        ] {
            if let Some(b) = b {
                for (y, side) in [(b.lower, "lower"), (b.upper, "upper")] {
                    if y.is_finite() {
                        let r = HRule {
                            label: format!("{label} {side} threshold"),
                            y,
                            x0: 0.0,
                            x1: t_end,
                            color,
                        };
                        if calibrated {
                            dashed.push(r);
                        } else {
                            solid.push(r);
                        }
                    }
                }
            }
        }
        let p = time_axis(Panel {
            title: format!("Residual test: {}", t.name),
            x_label: xl.clone(),
            y_label: format!("{stat_label} (-)"),
            lines: vec![Line {
                label: t.name.clone(),
                x: &rec.t,
                y: &rec.stats[i],
                color: 0,
            }],
            rules: dashed,
            solid_rules: solid,
            marker: marker.clone(),
            log_y,
            ..Default::default()
        });
        let name = plot::file_name(&format!("fig{fig_no}_{}", t.name));
        plot::save(&dir.join(&name), std::slice::from_ref(&p), 1000, 420)?;
        files.push(name);
        overview.push(p);
        fig_no += 1;
    }
    let name = plot::file_name("overview");
    plot::save(&dir.join(&name), &overview, 1000, 260)?;
    files.push(name);
    Ok(files)
}
