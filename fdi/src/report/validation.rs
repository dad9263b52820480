//! The `validation` block of a recorded run's `summary.json` and its figure: the identified model,
//! frozen at the mean θ̂ over the estimate window before a held-out segment (`fdi estimate
//! --validate-on T0..T1`), predicts the segment's output one step ahead and simulates it from the
//! input alone (`fdi_delta::validate`); both are scored by MATLAB `compare`'s NRMSE fit, and
//! `validation.png` shows measured against simulated (and one-step) output.

use std::path::Path;

use serde::{Deserialize, Serialize};

use fdi_delta::validate::{Predictions, nrmse_fit};

use crate::error::AppError;
use crate::plot::{self, Line, Panel};
use crate::registry::Signals;
use crate::report::{Named, Num};

/// A simulation larger than this many times the segment's largest measured magnitude counts as
/// diverged (an unstable model from the input alone): cut there and reported without a fit — its
/// fit would be below −10⁸ % anyway.
pub const DIVERGED: f64 = 1e6;

/// The fit's definition, written into the report.
pub const FIT_DEFINITION: &str =
    "100·(1 − ‖y − ŷ‖/‖y − ȳ‖) over the segment, per cent (MATLAB compare's NRMSE fit)";

/// The model validation of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    /// Segment start, s.
    pub start_s: f64,
    /// Segment end (exclusive), s.
    pub end_s: f64,
    /// Samples in the segment.
    pub samples: u64,
    /// The window `[start, end)` s whose mean θ̂ is the validated model.
    pub model_window_s: [f64; 2],
    /// The model parameters (means over that window).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<Named>,
    /// Fit of the one-step-ahead prediction, per cent (`null`: see `one_step_error`).
    pub one_step_fit_percent: Num,
    /// Why there is no one-step fit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub one_step_error: Option<String>,
    /// Fit of the simulation from the input alone, per cent (`null`: see `simulation_error`).
    pub simulation_fit_percent: Num,
    /// Why there is no simulation fit (e.g. an unstable model whose simulation diverged).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simulation_error: Option<String>,
    /// How the fits are defined.
    pub fit: String,
}

/// What the validation figure needs.
#[derive(Clone, Debug)]
pub struct ValidationSeries {
    /// Time of each sample, s.
    pub t: Vec<f64>,
    /// Measured output.
    pub y: Vec<f64>,
    /// The model's predictions.
    pub predictions: Predictions,
}

fn fit(y: &[f64], yhat: &[f64]) -> (Num, Option<String>) {
    match nrmse_fit(y, yhat) {
        Ok(f) => (Num(f), None),
        Err(e) => (Num(f64::NAN), Some(e.to_string())),
    }
}

impl ValidationReport {
    /// Scores the predictions of `y` (the segment's measured output).
    pub fn new(
        segment: (u64, u64),
        window: (u64, u64),
        dt: f64,
        model: Option<Named>,
        y: &[f64],
        p: &Predictions,
    ) -> ValidationReport {
        let (one, one_err) = fit(y, &p.one_step);
        let (sim, mut sim_err) = fit(y, &p.simulated);
        if let Some(i) = p.simulated.iter().position(|v| !v.is_finite()) {
            sim_err = Some(format!(
                "the simulation from the input alone diverged at {} s (beyond {DIVERGED:e} times the largest measured output): the identified model is unstable on its own, as an open-loop unstable plant identified in closed loop (the MLV) is; the one-step fit is the meaningful one",
                (segment.0 + i as u64) as f64 * dt
            ));
        }
        ValidationReport {
            start_s: segment.0 as f64 * dt,
            end_s: segment.1 as f64 * dt,
            samples: segment.1 - segment.0,
            model_window_s: [window.0 as f64 * dt, window.1 as f64 * dt],
            model,
            one_step_fit_percent: one,
            one_step_error: one_err,
            simulation_fit_percent: sim,
            simulation_error: sim_err,
            fit: FIT_DEFINITION.into(),
        }
    }

    /// The terminal lines.
    pub fn table(&self) -> String {
        let t = |x: f64| {
            let s = format!("{x:.6}");
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        };
        let f = |n: Num, e: &Option<String>| match e {
            None if n.0.is_finite() => format!("{:.2} %", n.0),
            _ => format!("- ({})", e.as_deref().unwrap_or("no value")),
        };
        format!(
            "\nvalidation on [{}, {}) s, model = mean θ̂ over [{}, {}) s; fit = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖)\none-step prediction fit  {}\nsimulation fit           {}\n",
            t(self.start_s),
            t(self.end_s),
            t(self.model_window_s[0]),
            t(self.model_window_s[1]),
            f(self.one_step_fit_percent, &self.one_step_error),
            f(self.simulation_fit_percent, &self.simulation_error)
        )
    }
}

/// Writes `validation.png` (or `.svg`): measured and simulated output over the segment, and the
/// one-step prediction, decimated to at most 6000 points. Returns the file name.
pub fn figure(
    dir: &Path,
    s: &ValidationSeries,
    report: &ValidationReport,
    signals: &Signals,
) -> Result<String, AppError> {
    let every = (s.t.len() / 6000).max(1);
    let pick = |v: &[f64]| v.iter().step_by(every).copied().collect::<Vec<f64>>();
    let (t, y) = (pick(&s.t), pick(&s.y));
    let (sim, one) = (
        pick(&s.predictions.simulated),
        pick(&s.predictions.one_step),
    );
    let out = &signals.output;
    let pct = |n: Num| {
        if n.0.is_finite() {
            format!("{:.1} %", n.0)
        } else {
            "-".into()
        }
    };
    let panel = Panel {
        title: format!(
            "Validation: {} measured and simulated (fit {}; one-step {})",
            out.label,
            pct(report.simulation_fit_percent),
            pct(report.one_step_fit_percent)
        ),
        x_label: "time t".into(),
        y_label: format!("{} ({})", out.label, out.unit),
        x_unit: "s".into(),
        lines: vec![
            Line {
                label: "measured".into(),
                x: &t,
                y: &y,
                color: 0,
            },
            Line {
                label: format!("simulated, fit {}", pct(report.simulation_fit_percent)),
                x: &t,
                y: &sim,
                color: 1,
            },
            Line {
                label: format!("one-step, fit {}", pct(report.one_step_fit_percent)),
                x: &t,
                y: &one,
                color: 2,
            },
        ],
        ..Default::default()
    };
    let name = plot::file_name("validation");
    plot::save(&dir.join(&name), std::slice::from_ref(&panel), 1000, 420)?;
    Ok(name)
}
