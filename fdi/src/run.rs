//! One run of an experiment — simulated, or on recorded data — with its outputs: `trajectory.csv`,
//! `summary.json` and the figures, staged and committed as a unit ([`crate::output::Staged`]).
//!
//! This is what `fdi reproduce`, `fdi run` and `fdi estimate` do, as a library call.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::api::{Control, RecordedSlice};
use crate::calibration::{bank_with_calibration, calibrate_on_segment, calibrate_with};
use crate::detector::{Observer, Recorded, Sample, Source, StepView};
use crate::error::AppError;
use crate::experiment::Experiment;
use crate::observe::{
    DetectionTracker, ResidualKeeper, SeriesRecorder, TrajectoryCsv, Twin, WindowMeans,
};
use crate::output::Staged;
use crate::progress::Progress;
use crate::recorded::RecordedPlan;
use crate::registry::Signals;
use crate::report::figures::{FigureLabels, figures};
use crate::report::identifiability::ExcitationObserver;
use crate::report::segment::HeldOutTracker;
use crate::report::validation::{ValidationReport, ValidationSeries};
use crate::report::{CalibrationReport, PluginsUsed, RunFacts, RunSummary, TestFacts};
use crate::sim::{RunKind, SimSource};

/// Where a run's signals come from.
pub enum Input<'a> {
    /// Simulate the experiment's plant (run 0 of the fault kind).
    Simulated,
    /// Recorded data, with the labels of its columns.
    Recorded {
        /// The data.
        data: Recorded,
        /// Labels and units of its input and output columns.
        signals: Signals,
        /// Where "before" ends (a fault marked by the user) and the calibration segment, if any.
        plan: RecordedPlan,
    },
    /// Recorded data borrowed from the caller (the Python binding's arrays, not copied).
    Borrowed {
        /// The data.
        data: RecordedSlice<'a>,
        /// Labels and units of its input and output columns.
        signals: Signals,
        /// Where "before" ends and the calibration segment, if any.
        plan: RecordedPlan,
    },
}

/// A finished run.
#[derive(Debug)]
pub struct RunOutcome {
    /// Its summary (as written to `summary.json`).
    pub summary: RunSummary,
    /// Where the outputs are.
    pub out: PathBuf,
}

struct ProgressObserver(indicatif::ProgressBar);

impl Observer for ProgressObserver {
    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.k.is_multiple_of(4096) {
            self.0.set_position(v.k);
        }
        Ok(())
    }
}

/// Which plug-ins an experiment uses.
pub fn plugins_used(exp: &Experiment) -> PluginsUsed {
    PluginsUsed {
        plant: exp.plant.name().to_string(),
        structure: exp.model.structure.name.to_string(),
        estimator: exp.model.estimator.name.to_string(),
        form: exp.model.form.operator().name().to_string(),
        scalar: exp.model.scalar.name().into(),
    }
}

/// The scenario document as JSON (embedded in outputs).
pub fn scenario_json(exp: &Experiment) -> serde_json::Value {
    serde_json::to_value(&exp.scenario.doc).unwrap_or(serde_json::Value::Null)
}

/// What a run computed, before anything is written: its summary and what its figures need.
#[derive(Debug)]
pub struct RunResult {
    /// The summary (as written to `summary.json`).
    pub summary: RunSummary,
    /// The decimated series behind the figures.
    pub series: SeriesRecorder,
    /// The facts the summary was made of.
    pub facts: RunFacts,
    /// Labels of the figures.
    pub labels: FigureLabels,
    /// The model validation's series (recorded data with a validation segment).
    pub validation: Option<ValidationSeries>,
}

/// What a run's trajectory holds, per sample (the columns of `trajectory.csv`): given to the sink
/// of [`run_observed`] before the first sample.
#[derive(Debug)]
pub struct TrajectoryLayout<'a> {
    /// Sampling period, s.
    pub dt: f64,
    /// Samples the run will have.
    pub steps: u64,
    /// Number of estimated parameters (φ and θ̂ columns).
    pub n_theta: usize,
    /// The structure's model parameter names.
    pub model_names: &'a [&'static str],
    /// The nominal tests' names (bank order).
    pub test_names: &'a [String],
    /// How each test's calibrated threshold is evaluated.
    pub twins: &'a [Twin],
}

/// Runs the experiment once — the one run loop of `fdi run`, `fdi estimate` and the Python
/// binding — with `sink` (made from the trajectory's layout, after calibration) seeing every
/// sample. Nothing is written here. `control` can cancel the run (checked every
/// [`crate::api::CHECK_EVERY`] samples) and counts its samples.
pub fn run_observed<S: Observer>(
    exp: &Experiment,
    input: Input<'_>,
    progress: Progress,
    control: &Control,
    sink: impl FnOnce(&TrajectoryLayout<'_>) -> Result<S, AppError>,
) -> Result<(RunResult, S), AppError> {
    control.check()?;
    let simulated = matches!(input, Input::Simulated);
    // Recorded data calibrates on its own fault-free segment, if the user marked one.
    let segment = match &input {
        Input::Simulated => None,
        Input::Recorded { data, plan, .. } => plan.calibrate.map(|p| {
            let view = RecordedSlice {
                dt: data.dt,
                u: &data.u,
                y: &data.y,
                w: data.w.as_deref(),
            };
            (p, view)
        }),
        Input::Borrowed { data, plan, .. } => plan.calibrate.map(|p| (p, *data)),
    }
    .map(|(p, mut view)| {
        let steps = view.len() as u64;
        calibrate_on_segment(exp, &mut view, steps, &p, control).map(|c| (p, c))
    })
    .transpose()?;
    let cal = if simulated {
        calibrate_with(exp, &progress, control, false)?
    } else {
        segment.as_ref().map(|(_, c)| c.bounds.clone())
    };
    control.check()?;
    let n = exp.tests.len();
    let (bank, twins) = bank_with_calibration(exp, cal.as_deref());
    let mut det = exp.factory.make(&bank)?;
    let names: Vec<String> = det.test_names()[..n].to_vec();
    let info = exp.info().clone();
    let n_theta = exp.n_params();
    // Recorded data is read through one borrowed view, which the model validation reads again
    // after the run.
    let plan = match &input {
        Input::Simulated => RecordedPlan::default(),
        Input::Recorded { plan, .. } | Input::Borrowed { plan, .. } => *plan,
    };
    let (owned, borrowed, signals) = match input {
        Input::Simulated => (None, None, exp.signals.clone()),
        Input::Recorded { data, signals, .. } => (Some(data), None, signals),
        Input::Borrowed { data, signals, .. } => (None, Some(data), signals),
    };
    let view: Option<RecordedSlice<'_>> = owned
        .as_ref()
        .map(|d| RecordedSlice {
            dt: d.dt,
            u: &d.u,
            y: &d.y,
            w: d.w.as_deref(),
        })
        .or(borrowed);
    let (mut src, steps, split): (Box<dyn Source + '_>, u64, Option<u64>) = match view {
        None => (
            Box::new(SimSource::new(exp, 0, RunKind::Fault)?),
            exp.steps,
            exp.fault_sample,
        ),
        Some(v) => (Box::new(v), v.len() as u64, plan.split),
    };
    let dt = src.dt();
    let win = exp.estimate_window;
    let split = split.filter(|&s| s < steps);
    let before_end = split.unwrap_or_else(|| exp.monitor_start.min(steps));
    let before = (before_end.saturating_sub(win), before_end);
    let after = (steps.saturating_sub(win), steps);
    let mut traj = sink(&TrajectoryLayout {
        dt,
        steps,
        n_theta,
        model_names: info.model_names,
        test_names: &names,
        twins: &twins,
    })?;
    let mut means = WindowMeans::new(before, after, n_theta, info.model_names.len());
    let mut excitation = ExcitationObserver::new(before, after, n_theta);
    let mut tracker = DetectionTracker::new(exp.monitor_start, split, exp.horizon, twins.clone());
    let mut series = SeriesRecorder::new(steps, dt, 6000, info.model_names.len(), n);
    let whiten = exp.file.tests.whiten.as_ref().map(|w| w.max_order);
    let (ref_start, ref_len) = match exp.reference {
        fdi_tests::Reference::Window { start, len } => (start, len as u64),
        fdi_tests::Reference::Known { .. } => (exp.monitor_start, 0),
    };
    let mut keeper = ResidualKeeper::new(
        ref_start,
        (ref_start + ref_len).max(exp.monitor_start),
        split.unwrap_or(steps),
        whiten.unwrap_or(0),
    );
    let mut prog = ProgressObserver(progress.bar(steps, "run"));
    let numerics = |e: AppError| if simulated { exp.blame_numerics(e) } else { e };
    let mut ctl = control.observer();
    // The validated model: the mean θ̂ over the window before the validation segment.
    let mut model_window = plan
        .validate
        .map(|(_, w)| WindowMeans::new(w, w, n_theta, info.model_names.len()));
    let mut held_out = segment
        .as_ref()
        .map(|(p, c)| HeldOutTracker::new(exp.monitor_start, split, p, c, twins.clone()))
        .transpose()?;
    let mut observers: Vec<&mut dyn Observer> = vec![
        &mut traj,
        &mut means,
        &mut excitation,
        &mut tracker,
        &mut series,
        &mut keeper,
        &mut prog,
        &mut ctl,
    ];
    if let Some(h) = held_out.as_mut() {
        observers.push(h);
    }
    if let Some(m) = model_window.as_mut() {
        observers.push(m);
    }
    det.run(src.as_mut(), steps, &mut observers)
        .map_err(numerics)?;
    drop(observers);
    prog.0.finish_and_clear();

    let physical = |w: usize| -> Result<Vec<f64>, String> {
        let th = means
            .theta_mean(w)
            .ok_or_else(|| "no valid sample in the window".to_string())?;
        det.physical_of(&th).map_err(|e| e.to_string())
    };
    let outcomes = tracker.finish();
    let tests: Vec<TestFacts> = (0..n)
        .map(|i| TestFacts {
            name: names[i].clone(),
            nominal: series.bounds[i],
            calibrated: cal.as_ref().map(|b| b[i]),
            outcome: outcomes[i].nominal,
            outcome_calibrated: outcomes[i].calibrated,
        })
        .collect();
    let facts = RunFacts {
        model_names: info.model_names.iter().map(|s| s.to_string()).collect(),
        model_units: exp.model_units.clone(),
        physical_names: info.physical_names,
        model_means: (means.model_mean(0), means.model_mean(1)),
        model_true: if simulated {
            exp.true_model.clone()
        } else {
            None
        },
        physical: (physical(0), physical(1)),
        tests,
        fault_sample: split,
        samples: steps,
        dt,
        identifiability: Some(excitation.finish(n_theta)),
    };
    let mut summary = RunSummary::new(
        &facts,
        exp.band,
        plugins_used(exp),
        cal.as_ref()
            .and(exp.calibration)
            .map(|c| CalibrationReport {
                target: c.target.name().into(),
                rate: c.rate,
                runs: c.runs,
            }),
        det.counters(),
        det.missing(),
        scenario_json(exp),
    );
    summary.residual_diagnostics = Some(crate::report::diagnostics::residual_diagnostics(
        &keeper,
        &crate::report::diagnostics::Seen::of(exp),
        dt,
    ));
    if let (Some(h), Some((p, c))) = (held_out, segment.as_ref()) {
        summary.calibration_segment = Some(h.finish(p, c, &names, dt)?);
    }
    let mut validation = None;
    if let (Some(((k0, k1), w)), Some(m), Some(v)) = (plan.validate, model_window, view) {
        let (k0, k1) = (k0 as usize, k1 as usize);
        let theta = m.theta_mean(0).ok_or_else(|| AppError::Input {
            file: "the recording".into(),
            message: format!(
                "no valid sample in the model window [{}, {}) s before the validation segment",
                w.0 as f64 * dt,
                w.1 as f64 * dt
            ),
        })?;
        let seg = &v.y[k0..k1];
        let mean = seg.iter().sum::<f64>() / seg.len() as f64;
        let sd = (seg.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / seg.len() as f64).sqrt();
        let scale = if sd > 0.0 { sd } else { mean.abs().max(1.0) };
        let peak = seg.iter().fold(0.0f64, |a, y| a.max(y.abs()));
        let limit = crate::report::validation::DIVERGED * peak.max(scale);
        let p = det
            .predict(&theta, &v.u[..k1], &v.y[..k1], k0, scale, limit)
            .map_err(|e| AppError::Input {
                file: "the recording".into(),
                message: format!(
                    "model validation on [{}, {}) s: {e}",
                    k0 as f64 * dt,
                    k1 as f64 * dt
                ),
            })?;
        let model = m.model_mean(0).map(|v| {
            info.model_names
                .iter()
                .zip(v)
                .map(|(n, x)| (n.to_string(), crate::report::Num(x)))
                .collect()
        });
        let r = ValidationReport::new((k0 as u64, k1 as u64), w, dt, model, seg, &p);
        summary.validation = Some(r);
        validation = Some(ValidationSeries {
            t: (k0..k1).map(|k| k as f64 * dt).collect(),
            y: seg.to_vec(),
            predictions: p,
        });
    }
    let labels = FigureLabels {
        model_units: exp.model_units.clone(),
        tests: exp
            .tests
            .iter()
            .map(|t| (t.statistic_label(), t.log_scale()))
            .collect(),
        signals,
    };
    Ok((
        RunResult {
            summary,
            series,
            facts,
            labels,
            validation,
        },
        traj,
    ))
}

/// Runs the experiment once and writes its outputs into `out` (atomically, as one output set:
/// [`crate::output::Staged`]). `force` writes into a non-empty `out` that holds no fdi outputs
/// (refused with exit code 2 otherwise).
pub fn run_experiment(
    exp: &Experiment,
    input: Input<'_>,
    out: &Path,
    progress: Progress,
    force: bool,
) -> Result<RunOutcome, AppError> {
    if matches!(input, Input::Simulated) {
        // trajectory.csv goes to disk: refuse a run beyond the disk budget up front.
        crate::budget::check_run(exp, exp.steps, force)?;
    }
    let mut staged = None;
    let (r, traj) = run_observed(exp, input, progress, &Control::new(), |l| {
        let st = Staged::new(out, force)?;
        let traj_path = st.path("trajectory.csv");
        let file = File::create(&traj_path).map_err(|e| AppError::io(&traj_path, e))?;
        let traj = TrajectoryCsv::new(
            BufWriter::with_capacity(1 << 20, file),
            &traj_path.display().to_string(),
            l.dt,
            l.n_theta,
            l.model_names,
            l.test_names,
            l.twins.to_vec(),
        )?;
        staged = Some(st);
        Ok(traj)
    })?;
    traj.finish()?;
    let staged = staged.ok_or_else(|| AppError::Internal("the run wrote no trajectory".into()))?;
    let doc = serde_json::to_string_pretty(&r.summary)
        .map_err(|e| AppError::Internal(format!("summary.json: {e}")))?;
    staged.write("summary.json", doc.as_bytes())?;
    figures(&staged.path(""), &r.series, &r.facts, &r.labels)?;
    if let Some(d) = &r.summary.residual_diagnostics {
        crate::report::diagnostics::figure(&staged.path(""), d)?;
    }
    if let (Some(v), Some(rep)) = (&r.validation, &r.summary.validation) {
        crate::report::validation::figure(&staged.path(""), v, rep, &r.labels.signals)?;
    }
    let out = staged.commit()?;
    Ok(RunOutcome {
        summary: r.summary,
        out,
    })
}
