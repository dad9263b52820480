//! In-memory entry points for bindings (the Python package in `python/`): a run whose summary and
//! trajectory come back as values, estimation on caller-owned arrays, a Monte Carlo study's rows as
//! columns, discretisation as a value, and cancellation.
//!
//! Nothing here has its own numerics: a run goes through [`crate::run::run_observed`] (the loop
//! `fdi run` and `fdi estimate` use, with an in-memory sink instead of `trajectory.csv`), a study
//! through [`crate::montecarlo::simulate_with`], discretisation through
//! [`fdi_delta::discretize_zoh`]. The values are therefore the CLI's, bit for bit
//! (`python/tests/test_cli_equality.py` checks it against the files the CLI writes).
//!
//! ## Cancellation
//! A [`Control`] is shared between the caller and a long call. [`Control::cancel`] makes the call
//! return [`cancelled`] (an [`AppError::Usage`] with the message [`CANCELLED`];
//! [`is_cancelled`] recognises it) at its next check: before and after calibration, at the start
//! of every Monte Carlo run and every [`CHECK_EVERY`] samples inside a run. Nothing has been
//! written at that point (studies are written only after they finish). [`Control::samples`]
//! counts the samples processed so far (calibration runs excepted), for a progress display.
//!
//! ```
//! use fdi::api::{estimate, Control, TimeSlice};
//! use fdi::recorded::NanPolicy;
//!
//! let reg = fdi::plugins::builtin();
//! // A first-order plant y(k+1) = 0.9 y(k) + 0.1 u(k) driven by a ±1 square wave.
//! let n = 4000;
//! let u: Vec<f64> = (0..n).map(|k| if (k / 50) % 2 == 0 { 1.0 } else { -1.0 }).collect();
//! let mut y = vec![0.0; n];
//! for k in 1..n {
//!     y[k] = 0.9 * y[k - 1] + 0.1 * u[k - 1];
//! }
//! let control = Control::new();
//! let run = estimate(&reg, &u, &y, TimeSlice::Dt(1e-3), None, NanPolicy::Error, &control)?;
//! assert_eq!(run.trajectory.len(), n);
//! assert_eq!(run.trajectory.names[..3], ["k", "t", "w"]);
//! assert_eq!(run.summary.samples, n as u64);
//! # Ok::<(), fdi::error::AppError>(())
//! ```

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use serde::Serialize;

use crate::detector::{Observer, Recorded, Sample, Source, StepView};
use crate::error::AppError;
use crate::experiment::{Experiment, Overrides};
use crate::montecarlo::Study;
use crate::observe::Twin;
use crate::progress::Progress;
use crate::recorded::{Marks, NanPolicy, RecordedPlan};
use crate::registry::{Registry, Signal, Signals};
use crate::report::RunSummary;
use crate::run::{Input, TrajectoryLayout, run_observed};
use crate::scenario::Scenario;

/// Samples between two checks of the cancel flag inside a run.
pub const CHECK_EVERY: u64 = 1024;

/// The message of the error a cancelled call returns.
pub const CANCELLED: &str = "cancelled";

/// The error a cancelled call returns.
pub fn cancelled() -> AppError {
    AppError::Usage(CANCELLED.into())
}

/// True when `e` is [`cancelled`] (also inside a run's error).
pub fn is_cancelled(e: &AppError) -> bool {
    match e {
        AppError::Usage(m) => m == CANCELLED,
        AppError::InRun { source, .. } => is_cancelled(source),
        _ => false,
    }
}

/// A cancel flag and a sample counter shared between a caller and a long call.
#[derive(Debug, Default)]
pub struct Control {
    cancel: AtomicBool,
    samples: AtomicU64,
}

impl Control {
    /// Not cancelled, nothing counted.
    pub fn new() -> Control {
        Control::default()
    }

    /// Asks the call to stop at its next check.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// True once [`Control::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Samples processed so far (in chunks of [`CHECK_EVERY`], the rest of a run at its end).
    pub fn samples(&self) -> u64 {
        self.samples.load(Ordering::Relaxed)
    }

    /// `Err(cancelled())` once cancelled.
    pub fn check(&self) -> Result<(), AppError> {
        if self.is_cancelled() {
            Err(cancelled())
        } else {
            Ok(())
        }
    }

    /// An observer for one run: counts its samples and checks the flag every [`CHECK_EVERY`].
    pub fn observer(&self) -> ControlObserver<'_> {
        ControlObserver {
            control: self,
            pending: 0,
        }
    }
}

/// An observer that only checks the cancel flag every [`CHECK_EVERY`] samples (no counting): for
/// passes over the caller's data that are not the run itself (a segment calibration).
#[derive(Debug)]
pub struct CancelCheck<'a> {
    control: &'a Control,
    pending: u64,
}

impl Control {
    /// A [`CancelCheck`] for one pass.
    pub fn checker(&self) -> CancelCheck<'_> {
        CancelCheck {
            control: self,
            pending: 0,
        }
    }
}

impl Observer for CancelCheck<'_> {
    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    #[inline]
    fn on_step(&mut self, _s: &Sample, _v: &StepView<'_>) -> Result<(), AppError> {
        self.pending += 1;
        if self.pending == CHECK_EVERY {
            self.pending = 0;
            self.control.check()?;
        }
        Ok(())
    }
}

/// The observer of [`Control::observer`].
#[derive(Debug)]
pub struct ControlObserver<'a> {
    control: &'a Control,
    pending: u64,
}

impl Observer for ControlObserver<'_> {
    fn decisions_until(&self) -> u64 {
        0
    }

    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    #[inline]
    fn on_step(&mut self, _s: &Sample, _v: &StepView<'_>) -> Result<(), AppError> {
        self.pending += 1;
        if self.pending == CHECK_EVERY {
            self.control
                .samples
                .fetch_add(self.pending, Ordering::Relaxed);
            self.pending = 0;
            self.control.check()?;
        }
        Ok(())
    }
}

impl Drop for ControlObserver<'_> {
    fn drop(&mut self) {
        self.control
            .samples
            .fetch_add(self.pending, Ordering::Relaxed);
    }
}

/// Recorded input/output data borrowed from the caller: the same samples as [`Recorded`]
/// delivers for the same values, without a copy.
#[derive(Clone, Copy, Debug)]
pub struct RecordedSlice<'a> {
    /// Sampling period, s.
    pub dt: f64,
    /// Input samples.
    pub u: &'a [f64],
    /// Output samples (as long as `u`).
    pub y: &'a [f64],
    /// The recorded excitation (as long as `u`), if any.
    pub w: Option<&'a [f64]>,
}

impl RecordedSlice<'_> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }
}

impl Source for RecordedSlice<'_> {
    fn dt(&self) -> f64 {
        self.dt
    }
    fn next(&mut self, k: u64) -> Result<Sample, AppError> {
        crate::detector::recorded_sample(self.u, self.y, self.w, k)
    }
}

/// One column of a [`Table`].
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// Whole numbers (sample index, counts).
    Int(Vec<u64>),
    /// Numbers (NaN: none).
    Float(Vec<f64>),
    /// Flags (alarms).
    Flag(Vec<bool>),
    /// Text (a run's kind).
    Text(Vec<String>),
}

impl Column {
    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            Column::Int(v) => v.len(),
            Column::Float(v) => v.len(),
            Column::Flag(v) => v.len(),
            Column::Text(v) => v.len(),
        }
    }

    /// True when the column has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Named columns of equal length: a run's trajectory (the columns of `trajectory.csv`, same names,
/// same values) or a study's rows (the columns of `runs.csv`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Column names.
    pub names: Vec<String>,
    /// The columns, in the order of `names`.
    pub columns: Vec<Column>,
}

impl Table {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.columns.first().map(Column::len).unwrap_or(0)
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The column called `name`.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| &self.columns[i])
    }
}

/// Records a run's trajectory in memory: the columns [`crate::observe::TrajectoryCsv`] writes
/// (`k, t, w, dv, y, eps, phi1..N, theta1..N`, the model parameters, per test `<name>_stat`,
/// `<name>_alarm` and, with a calibrated threshold, `<name>_alarm_cal`), with the same values.
#[derive(Debug)]
pub struct TrajectoryColumns {
    dt: f64,
    twins: Vec<Twin>,
    k: Vec<u64>,
    floats: Vec<Vec<f64>>,
    flags: Vec<Vec<bool>>,
    n_phi: usize,
    n_model: usize,
}

impl TrajectoryColumns {
    /// Empty columns for a run of this layout (sized for all its samples).
    pub fn new(l: &TrajectoryLayout<'_>) -> TrajectoryColumns {
        let cap = l.steps as usize;
        let n_tests = l.test_names.len();
        let n_float = 5 + 2 * l.n_theta + l.model_names.len() + n_tests;
        let n_flag = n_tests + l.twins.iter().filter(|t| t.is_some()).count();
        TrajectoryColumns {
            dt: l.dt,
            twins: l.twins.to_vec(),
            k: Vec::with_capacity(cap),
            floats: (0..n_float).map(|_| Vec::with_capacity(cap)).collect(),
            flags: (0..n_flag).map(|_| Vec::with_capacity(cap)).collect(),
            n_phi: l.n_theta,
            n_model: l.model_names.len(),
        }
    }

    /// The column names of a run of this layout (those of `trajectory.csv`'s header).
    pub fn names(l: &TrajectoryLayout<'_>) -> Vec<String> {
        let mut h: Vec<String> = ["k", "t", "w", "dv", "y", "eps"].map(String::from).to_vec();
        h.extend((1..=l.n_theta).map(|i| format!("phi{i}")));
        h.extend((1..=l.n_theta).map(|i| format!("theta{i}")));
        h.extend(l.model_names.iter().map(|n| n.to_string()));
        for (n, c) in l.test_names.iter().zip(l.twins) {
            h.push(format!("{n}_stat"));
            h.push(format!("{n}_alarm"));
            if c.is_some() {
                h.push(format!("{n}_alarm_cal"));
            }
        }
        h
    }

    /// The table, columns in `names` order.
    pub fn finish(self, names: Vec<String>) -> Table {
        let mut floats = self.floats.into_iter();
        let mut flags = self.flags.into_iter();
        let mut columns = vec![Column::Int(self.k)];
        let fixed = 5 + 2 * self.n_phi + self.n_model;
        columns.extend(floats.by_ref().take(fixed).map(Column::Float));
        for twin in &self.twins {
            columns.extend(floats.next().map(Column::Float));
            columns.extend(flags.next().map(Column::Flag));
            if twin.is_some() {
                columns.extend(flags.next().map(Column::Flag));
            }
        }
        Table { names, columns }
    }
}

impl Observer for TrajectoryColumns {
    fn on_step(&mut self, s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        self.k.push(v.k);
        let mut f = self.floats.iter_mut();
        let mut push = |x: f64| {
            if let Some(c) = f.next() {
                c.push(x);
            }
        };
        push(v.k as f64 * self.dt);
        push(s.w);
        push(s.u);
        push(s.y);
        push(v.eps);
        for &x in v.phi.iter().chain(v.theta.iter()).chain(v.model) {
            push(x);
        }
        let mut g = self.flags.iter_mut();
        for (d, twin) in v.decisions.iter().zip(&self.twins) {
            push(d.statistic().unwrap_or(f64::NAN));
            if let Some(c) = g.next() {
                c.push(d.is_alarm());
            }
            if let Some(c) = twin.decision(d, v.decisions)
                && let Some(col) = g.next()
            {
                col.push(c.is_alarm());
            }
        }
        Ok(())
    }
}

/// A run's results as values: what `summary.json` and `trajectory.csv` hold.
#[derive(Debug)]
pub struct RunValues {
    /// The summary (the content of `summary.json`).
    pub summary: RunSummary,
    /// The trajectory (the columns of `trajectory.csv`).
    pub trajectory: Table,
}

/// Runs the experiment once ([`run_observed`], the loop of `fdi run`) and returns its summary and
/// trajectory; writes nothing.
pub fn run_values(
    exp: &Experiment,
    input: Input<'_>,
    progress: Progress,
    control: &Control,
) -> Result<RunValues, AppError> {
    let mut names = Vec::new();
    let (r, cols) = run_observed(exp, input, progress, control, |l| {
        names = TrajectoryColumns::names(l);
        Ok(TrajectoryColumns::new(l))
    })?;
    Ok(RunValues {
        summary: r.summary,
        trajectory: cols.finish(names),
    })
}

/// How the sampling period of arrays is known.
#[derive(Clone, Copy, Debug)]
pub enum TimeSlice<'a> {
    /// A uniform period, s.
    Dt(f64),
    /// A time array (strictly increasing, uniform to 1e-6 relative), as long as the data.
    Column(&'a [f64]),
}

const ARRAYS: &str = "arrays";

fn bad(message: String) -> AppError {
    AppError::Input {
        file: ARRAYS.into(),
        message,
    }
}

/// Checks recorded arrays as [`crate::recorded::load`] checks a CSV file — lengths, finite values
/// (unless `nan` is [`NanPolicy::Skip`]), a strictly increasing uniform time base — and returns the
/// sampling period and the number of samples with a non-finite input or output. Messages name the
/// array and the 0-based sample (`sample 12 of `y``).
pub fn check_arrays(
    u: &[f64],
    y: &[f64],
    time: TimeSlice<'_>,
    nan: NanPolicy,
) -> Result<(f64, u64), AppError> {
    if u.len() != y.len() {
        return Err(bad(format!(
            "`u` has {} samples and `y` has {}: they must be equally long",
            u.len(),
            y.len()
        )));
    }
    if u.is_empty() {
        return Err(bad("no samples (`u` and `y` are empty)".into()));
    }
    let mut missing = 0;
    for (i, (&a, &b)) in u.iter().zip(y).enumerate() {
        if a.is_finite() && b.is_finite() {
            continue;
        }
        if nan == NanPolicy::Skip {
            missing += 1;
            continue;
        }
        let (name, v) = if a.is_finite() { ("y", b) } else { ("u", a) };
        return Err(bad(format!(
            "sample {i} of `{name}`: value {v} is not finite; pass nan=\"skip\" to mark such samples missing"
        )));
    }
    let dt = match time {
        TimeSlice::Dt(dt) => {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(AppError::Usage(format!(
                    "dt must be a finite number > 0, got {dt}"
                )));
            }
            dt
        }
        TimeSlice::Column(t) => {
            if t.len() != u.len() {
                return Err(bad(format!(
                    "`t` has {} samples and `u` has {}: they must be equally long",
                    t.len(),
                    u.len()
                )));
            }
            if let Some(i) = t.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "sample {i} of `t`: time {} is not finite",
                    t[i]
                )));
            }
            if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
                return Err(bad(format!(
                    "sample {} of `t`: time {} is not increasing (previous {})",
                    i + 1,
                    t[i + 1],
                    t[i]
                )));
            }
            if t.len() < 2 {
                return Err(bad("`t`: need at least 2 samples to know the period".into()));
            }
            // The period as `fdi estimate --time` computes it.
            let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
            for (i, w) in t.windows(2).enumerate() {
                let d = w[1] - w[0];
                if ((d - dt) / dt).abs() > 1e-6 {
                    return Err(bad(format!(
                        "sample {} of `t`: uneven sampling: step {d} differs from the mean period {dt} by more than 1e-6 relative (resample the data first)",
                        i + 1
                    )));
                }
            }
            dt
        }
    };
    Ok((dt, missing))
}

/// The experiment `fdi estimate` runs on `n` recorded samples at period `dt` — the one set-up of
/// the command and of [`estimate`]: the settings of `config` (the default scenario without its
/// fault when `None`, and without a fault when `config` has no `[fault]` table: recorded data has
/// no fault unless the user marks one), run length and period from the data, no calibration runs
/// (no fault-free runs to simulate), and the plan of the recording ([`RecordedPlan::resolve`]:
/// `marks` from the command line over `[recorded]` over the `[fault]` onset). Refuses data shorter
/// than the filters' warm-up and the reference window. `data` names the data in messages and
/// `dt_from` where the period came from (`--dt`, a time column): a period or length the scenario
/// cannot take blames them, not the file.
pub fn estimate_experiment(
    reg: &Registry,
    config: Option<&Scenario>,
    dt: f64,
    n: usize,
    data: &str,
    dt_from: &str,
    marks: &Marks,
) -> Result<(Experiment, RecordedPlan), AppError> {
    let mut sc = match config {
        Some(sc) => sc.clone(),
        None => Scenario::default_scenario(),
    };
    if config.is_none() || sc.get("fault").is_none() {
        sc.set("fault", toml::Value::Table(toml::Table::new()))
            .map_err(AppError::Internal)?;
    }
    let mut exp = Experiment::resolve(
        reg,
        &sc,
        Overrides {
            seed: None,
            duration: Some(n as f64 * dt),
            dt: Some(dt),
        },
    )
    .map_err(|e| match e {
        // The period and the length come from the caller and the data, not the file.
        AppError::ConfigValue { key, reason, .. } if key == "run.dt" || key == "run.duration" => {
            AppError::Usage(format!(
                "{dt_from} = {dt:e} s with {n} rows of {data}: {}",
                if key == "run.dt" {
                    reason
                } else {
                    format!("the record is {:e} s long: {reason}", n as f64 * dt)
                }
            ))
        }
        // Windows and onsets beyond the record: the record is too short for the settings.
        AppError::ConfigValue { key, reason, file }
            if key == "tests.reference_end" || key.starts_with("fault") =>
        {
            AppError::Input {
                file: data.into(),
                message: format!(
                    "{n} rows at dt = {dt:e} s ({:e} s) are fewer than `{key}` of {file} needs: {reason}",
                    n as f64 * dt
                ),
            }
        }
        e => e,
    })?;
    exp.calibration = None;
    let need = (exp.monitor_start + 1).max(exp.reference.n_ref().unwrap_or(0) as u64);
    let need = need.max(exp.info().warmup);
    if (n as u64) < need {
        return Err(AppError::Input {
            file: data.into(),
            message: format!(
                "{n} samples at dt = {dt} s is fewer than the {need} needed (filter warm-up and the reference window ending at tests.reference_end = {} s)",
                exp.file.tests.reference_end
            ),
        });
    }
    let plan = RecordedPlan::resolve(&exp, marks, n, data)?;
    Ok((exp, plan))
}

/// `fdi estimate` on arrays: checks them ([`check_arrays`]), resolves the experiment
/// ([`estimate_experiment`]) and runs it on the arrays without copying them (a copy is made only
/// when `nan` is [`NanPolicy::Skip`] and a value is infinite: the CSV reader stores such cells as
/// NaN, and so does this). The input and output are labelled `input u` and `output y`.
pub fn estimate(
    reg: &Registry,
    u: &[f64],
    y: &[f64],
    time: TimeSlice<'_>,
    config: Option<&Scenario>,
    nan: NanPolicy,
    control: &Control,
) -> Result<RunValues, AppError> {
    estimate_labelled(
        reg,
        u,
        y,
        None,
        time,
        config,
        nan,
        ("u", "y"),
        &Marks::default(),
        control,
    )
}

/// [`estimate`] with the recorded excitation `w` (`--excitation`, `w` of `fdi.estimate`; for an
/// instrumental-variable estimator), the names of the input and output (`input <name>` in the
/// figures' labels, as `fdi estimate --input <name>` labels them) and the marks of `--fault-at`,
/// `--calibrate-on` and `--validate-on`. A non-finite excitation is refused like a non-finite
/// input, or under [`NanPolicy::Skip`] marks its sample missing.
#[allow(clippy::too_many_arguments)]
pub fn estimate_labelled(
    reg: &Registry,
    u: &[f64],
    y: &[f64],
    w: Option<&[f64]>,
    time: TimeSlice<'_>,
    config: Option<&Scenario>,
    nan: NanPolicy,
    labels: (&str, &str),
    marks: &Marks,
    control: &Control,
) -> Result<RunValues, AppError> {
    let (dt, mut missing) = check_arrays(u, y, time, nan)?;
    // The excitation: as long as u; a non-finite value is an error or (skip) a missing sample.
    let mut w_unknown = false;
    if let Some(w) = w {
        if w.len() != u.len() {
            return Err(bad(format!(
                "`w` has {} samples and `u` has {}: they must be equally long",
                w.len(),
                u.len()
            )));
        }
        for (i, v) in w.iter().enumerate() {
            if v.is_finite() {
                continue;
            }
            if nan == NanPolicy::Error {
                return Err(bad(format!(
                    "sample {i} of `w`: value {v} is not finite; pass nan=\"skip\" to mark such samples missing"
                )));
            }
            w_unknown = true;
            missing += (u[i].is_finite() && y[i].is_finite()) as u64;
        }
    }
    let (exp, plan) = estimate_experiment(reg, config, dt, u.len(), ARRAYS, "dt", marks)?;
    let signals = Signals {
        input: Signal::new(format!("input {}", labels.0), "-"),
        output: Signal::new(format!("output {}", labels.1), "-"),
    };
    let infinite = missing > 0
        && u.iter()
            .chain(y)
            .chain(w.unwrap_or(&[]))
            .any(|v| v.is_infinite());
    let input = if infinite || w_unknown {
        // As the CSV reader stores them: non-finite cells as NaN, and a sample whose excitation
        // is unknown missing (its input NaN).
        let nan_of = |v: &f64| if v.is_finite() { *v } else { f64::NAN };
        let known = |i: usize| w.is_none_or(|w| w[i].is_finite());
        Input::Recorded {
            data: Recorded {
                dt,
                u: u.iter()
                    .enumerate()
                    .map(|(i, v)| if known(i) { nan_of(v) } else { f64::NAN })
                    .collect(),
                y: y.iter().map(nan_of).collect(),
                w: w.map(|w| w.iter().map(nan_of).collect()),
            },
            signals,
            plan,
        }
    } else {
        Input::Borrowed {
            data: RecordedSlice { dt, u, y, w },
            signals,
            plan,
        }
    };
    run_values(&exp, input, Progress::new(true), control)
        .map_err(|e| excitation_needed(e, ARRAYS, "pass the excitation as `w`"))
}

/// An estimator that needs the excitation (`Estimator::uses_excitation`) ran on a recording
/// without one: bad input (exit code 2), saying how to give it (`how`).
pub fn excitation_needed(e: AppError, file: &str, how: &str) -> AppError {
    match e {
        AppError::Fdi(fdi_traits::FdiError::Unsupported {
            what: "excitation", ..
        }) => AppError::Input {
            file: file.into(),
            message: format!(
                "the estimator builds its instruments from the excitation (the known signal added to the controller output), which this recording does not give: {how}, or use an estimator that does not need it"
            ),
        },
        e => e,
    }
}

/// The columns of a study's `runs.csv` (same names, same order, same values; `kind` as text,
/// counts as whole numbers, a missing calibrated count as NaN).
pub fn study_table(study: &Study) -> Table {
    let l = &study.layout;
    let rows = &study.rows;
    let mut t = Table {
        names: l.header(),
        columns: Vec::new(),
    };
    let c = &mut t.columns;
    c.push(Column::Int(rows.iter().map(|r| r.point as u64).collect()));
    c.push(Column::Int(rows.iter().map(|r| r.run).collect()));
    c.push(Column::Text(
        rows.iter().map(|r| r.kind.name().to_string()).collect(),
    ));
    for j in 0..l.keys.len() {
        c.push(Column::Float(
            rows.iter()
                .map(|r| {
                    study
                        .meta
                        .point_values
                        .get(r.point)
                        .and_then(|v| v.get(j))
                        .copied()
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        ));
    }
    for i in 0..l.tests.len() {
        let col = |f: &dyn Fn(&crate::montecarlo::TestRow) -> f64| {
            Column::Float(rows.iter().map(|r| f(&r.tests[i])).collect())
        };
        let int = |f: &dyn Fn(&crate::montecarlo::TestRow) -> u64| {
            Column::Int(rows.iter().map(|r| f(&r.tests[i])).collect())
        };
        c.push(col(&|x| x.first_alarm_s));
        c.push(int(&|x| x.false_alarms));
        c.push(int(&|x| x.samples));
        c.push(col(&|x| x.max_score));
        c.push(col(&|x| x.first_alarm_s_cal));
        c.push(col(&|x| {
            x.false_alarms_cal.map(|v| v as f64).unwrap_or(f64::NAN)
        }));
    }
    type Part = fn(&crate::montecarlo::RunRow) -> Vec<f64>;
    let parts: [(Part, usize); 5] = [
        (|r| r.model_before.clone(), l.model.len()),
        (|r| r.model_after.clone(), l.model.len()),
        (|r| r.physical_before.clone(), l.physical.len()),
        (|r| r.physical_after.clone(), l.physical.len()),
        (|r| r.physical_ratio(), l.physical.len()),
    ];
    for (part, width) in parts {
        let values: Vec<Vec<f64>> = rows.iter().map(part).collect();
        for j in 0..width {
            c.push(Column::Float(
                values
                    .iter()
                    .map(|v| v.get(j).copied().unwrap_or(f64::NAN))
                    .collect(),
            ));
        }
    }
    // The residual-diagnostics flags (runs.csv: 1, 0, empty) as 1.0, 0.0, NaN.
    for j in 0..crate::montecarlo::DiagnosticFlags::COLUMNS.len() {
        c.push(Column::Float(
            rows.iter()
                .map(|r| match r.diagnostics.values()[j] {
                    Some(true) => 1.0,
                    Some(false) => 0.0,
                    None => f64::NAN,
                })
                .collect(),
        ));
    }
    c.push(Column::Int(rows.iter().map(|r| r.overflows).collect()));
    debug_assert_eq!(t.names.len(), t.columns.len(), "runs.csv header vs columns");
    t
}

/// A discretised transfer function: what `fdi discretize` prints, as a value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Discretised {
    /// Always `zoh`.
    pub method: &'static str,
    /// Sampling period, s.
    pub dt: f64,
    /// z form (monic denominator, descending powers).
    pub z: Coefficients,
    /// δ form (monic denominator, descending powers).
    pub delta: Coefficients,
    /// True when a z coefficient is below the rounding error of the z form.
    pub z_tiny_coefficients_unreliable: bool,
    /// Which z coefficients are unreliable.
    pub z_unreliable: Flags,
}

/// Numerator and denominator coefficients.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Coefficients {
    /// Numerator.
    pub num: Vec<f64>,
    /// Denominator.
    pub den: Vec<f64>,
}

/// Per coefficient flags.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Flags {
    /// Numerator.
    pub num: Vec<bool>,
    /// Denominator.
    pub den: Vec<bool>,
}

fn check_list(what: &str, v: &[f64]) -> Result<(), AppError> {
    if v.is_empty() {
        return Err(AppError::Usage(format!("`{what}`: the list is empty")));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(AppError::Usage(format!(
            "`{what}`: item {} `{}` is not finite",
            i + 1,
            v[i]
        )));
    }
    Ok(())
}

/// Zero-order-hold discretisation of num(s)/den(s) (descending powers) at period `dt`, z and δ
/// forms — `fdi discretize --num … --den … --dt …` as a value.
pub fn discretize(num: &[f64], den: &[f64], dt: f64) -> Result<Discretised, AppError> {
    discretize_named(num, den, dt, "`dt`")
}

/// [`discretize`], naming the sampling period `dt_name` in messages (`--dt` for the command).
pub fn discretize_named(
    num: &[f64],
    den: &[f64],
    dt: f64,
    dt_name: &str,
) -> Result<Discretised, AppError> {
    check_list("num", num)?;
    check_list("den", den)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(AppError::Usage(format!(
            "{dt_name}: the sampling period must be a finite number > 0, got {dt}"
        )));
    }
    let d = fdi_delta::discretize_zoh(num, den, dt).map_err(|e| match e {
        fdi_traits::FdiError::InvalidConfig { .. } => AppError::Usage(e.to_string()),
        e => AppError::Usage(format!(
            "{dt_name} {dt}: the ZOH of this transfer function at this sampling period is beyond the f64 range ({e}): a pole p with |p|·dt beyond about 700 makes e^(p·dt) overflow; use a smaller {dt_name} or rescale the time unit"
        )),
    })?;
    // A coefficient beyond the f64 range would print as `null`: refuse it and say why.
    for (what, c) in [
        ("z numerator", d.z.num()),
        ("z denominator", d.z.den()),
        ("δ numerator", d.delta.num()),
        ("δ denominator", d.delta.den()),
    ] {
        if let Some((i, v)) = c.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            let order = den.len().saturating_sub(1);
            return Err(AppError::Usage(format!(
                "{dt_name} {dt}: coefficient {i} of the {what} is {v}, beyond the f64 range: a ZOH of order {order} at this dt has coefficients of size up to about (1/dt)^{order} = {:e}; use a larger {dt_name}, a lower order, or rescale the time unit",
                (1.0 / dt).powi(order as i32)
            )));
        }
    }
    Ok(Discretised {
        method: "zoh",
        dt,
        z: Coefficients {
            num: d.z.num().to_vec(),
            den: d.z.den().to_vec(),
        },
        delta: Coefficients {
            num: d.delta.num().to_vec(),
            den: d.delta.den().to_vec(),
        },
        z_tiny_coefficients_unreliable: d.z_tiny_coefficients_unreliable(),
        z_unreliable: Flags {
            num: d.z_num_unreliable(),
            den: d.z_den_unreliable(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::run_experiment;

    fn short() -> Scenario {
        let mut sc = Scenario::default_scenario();
        for (k, v) in [
            ("run.duration", 0.3),
            ("fault.onset", 0.22),
            ("tests.reference_start", 0.05),
            ("tests.reference_end", 0.15),
            ("tests.horizon", 0.05),
            ("tests.calibration_runs", 2.0),
            ("report.estimate_window", 0.05),
        ] {
            sc.set_number(k, v).unwrap();
        }
        sc
    }

    fn csv_values(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
        let mut lines = text.lines();
        let names = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        (names, rows)
    }

    fn cell(c: &Column, i: usize) -> String {
        match c {
            Column::Int(v) => v[i].to_string(),
            Column::Float(v) => v[i].to_string(),
            Column::Flag(v) => (v[i] as u8).to_string(),
            Column::Text(v) => v[i].clone(),
        }
    }

    /// The in-memory trajectory is `trajectory.csv`, cell for cell (the CSV writes shortest
    /// round-trip floats, so equal text is equal bits), and the summaries agree.
    #[test]
    fn values_are_the_files() {
        let reg = crate::plugins::builtin();
        let exp = Experiment::resolve(&reg, &short(), Overrides::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let o = run_experiment(&exp, Input::Simulated, &out, Progress::new(true), false).unwrap();
        let v = run_values(&exp, Input::Simulated, Progress::new(true), &Control::new()).unwrap();
        assert_eq!(
            serde_json::to_string(&o.summary).unwrap(),
            serde_json::to_string(&v.summary).unwrap()
        );
        let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        let (names, rows) = csv_values(&text);
        assert_eq!(names, v.trajectory.names);
        assert!(names.iter().any(|n| n.ends_with("_alarm_cal")), "{names:?}");
        assert_eq!(rows.len(), v.trajectory.len());
        assert_eq!(rows.len(), 3000);
        for (i, row) in rows.iter().enumerate() {
            for (j, c) in v.trajectory.columns.iter().enumerate() {
                assert_eq!(row[j], cell(c, i), "row {i}, column {}", names[j]);
            }
        }
    }

    #[test]
    fn cancel_stops_a_run_and_a_study() {
        let reg = crate::plugins::builtin();
        let exp = Experiment::resolve(&reg, &short(), Overrides::default()).unwrap();
        let c = Control::new();
        c.cancel();
        let e = run_values(&exp, Input::Simulated, Progress::new(true), &c).unwrap_err();
        assert!(is_cancelled(&e), "{e}");
        let opts = crate::montecarlo::StudyOptions {
            runs: 4,
            threads: Some(1),
            shard: (0, 1),
            progress: Progress::new(true),
            engine: crate::montecarlo::Engine::Scalar,
        };
        let e = crate::montecarlo::simulate_with(&reg, &exp, &opts, &c).unwrap_err();
        assert!(is_cancelled(&e), "{e}");
        // Not cancelled: every sample of every run is counted.
        let c = Control::new();
        let s = crate::montecarlo::simulate_with(&reg, &exp, &opts, &c).unwrap();
        assert_eq!(s.rows.len(), 8);
        assert_eq!(c.samples(), 8 * exp.steps);
    }

    #[test]
    fn calibration_runs_can_be_cancelled() {
        let reg = crate::plugins::builtin();
        let exp = Experiment::resolve(&reg, &short(), Overrides::default()).unwrap();
        assert!(exp.calibration.is_some(), "the short scenario calibrates");
        let c = Control::new();
        c.cancel();
        let e =
            crate::calibration::calibrate_with(&exp, &Progress::new(true), &c, false).unwrap_err();
        assert!(is_cancelled(&e), "{e}");
        // Not cancelled: thresholds, and the calibration samples are not counted as the caller's.
        let c = Control::new();
        let t = crate::calibration::calibrate_with(&exp, &Progress::new(true), &c, false).unwrap();
        assert!(t.is_some());
        assert_eq!(c.samples(), 0);
    }

    #[test]
    fn a_cancel_during_a_run_stops_it_at_the_next_check() {
        #[derive(Debug)]
        struct CancelAt<'a>(&'a Control, u64);
        impl Observer for CancelAt<'_> {
            fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
                if v.k == self.1 {
                    self.0.cancel();
                }
                Ok(())
            }
        }
        let reg = crate::plugins::builtin();
        let exp = Experiment::resolve(&reg, &short(), Overrides::default()).unwrap();
        let c = Control::new();
        let e = run_observed(&exp, Input::Simulated, Progress::new(true), &c, |_| {
            Ok(CancelAt(&c, 100))
        })
        .unwrap_err();
        assert!(is_cancelled(&e), "{e}");
        assert_eq!(c.samples(), CHECK_EVERY);
    }

    fn first_order(n: usize) -> (Vec<f64>, Vec<f64>) {
        let u: Vec<f64> = (0..n)
            .map(|k| if (k / 37) % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let mut y = vec![0.0; n];
        for k in 1..n {
            y[k] = 0.9 * y[k - 1] + 0.1 * u[k - 1];
        }
        (u, y)
    }

    #[test]
    fn arrays_are_checked_like_a_csv_file() {
        let (u, y) = first_order(10);
        let t: Vec<f64> = (0..10).map(|k| k as f64 * 0.1).collect();
        let (dt, m) = check_arrays(&u, &y, TimeSlice::Column(&t), NanPolicy::Error).unwrap();
        assert_eq!(dt, (t[9] - t[0]) / 9.0);
        assert_eq!(m, 0);
        let msg = |r: Result<(f64, u64), AppError>| r.unwrap_err().to_string();
        let m = msg(check_arrays(
            &u,
            &y[..9],
            TimeSlice::Dt(0.1),
            NanPolicy::Error,
        ));
        assert!(m.contains("`u` has 10 samples and `y` has 9"), "{m}");
        let mut y2 = y.clone();
        y2[4] = f64::NAN;
        let m = msg(check_arrays(&u, &y2, TimeSlice::Dt(0.1), NanPolicy::Error));
        assert!(
            m.contains("sample 4 of `y`") && m.contains("nan=\"skip\""),
            "{m}"
        );
        let (_, m) = check_arrays(&u, &y2, TimeSlice::Dt(0.1), NanPolicy::Skip).unwrap();
        assert_eq!(m, 1);
        let m = msg(check_arrays(&u, &y, TimeSlice::Dt(0.0), NanPolicy::Error));
        assert!(m.contains("dt must be a finite number > 0"), "{m}");
        let mut t2 = t.clone();
        t2[3] = t2[2];
        let m = msg(check_arrays(
            &u,
            &y,
            TimeSlice::Column(&t2),
            NanPolicy::Error,
        ));
        assert!(
            m.contains("sample 3 of `t`") && m.contains("not increasing"),
            "{m}"
        );
        let mut t3 = t.clone();
        t3[5] += 0.05;
        let m = msg(check_arrays(
            &u,
            &y,
            TimeSlice::Column(&t3),
            NanPolicy::Error,
        ));
        assert!(m.contains("sample 5 of `t`") && m.contains("uneven"), "{m}");
    }

    #[test]
    fn estimate_on_arrays_is_estimate_on_the_csv() {
        let reg = crate::plugins::builtin();
        let (u, mut y) = first_order(3000);
        y[1234] = f64::INFINITY;
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("rec.csv");
        let mut text = String::from("u,y\n");
        for (a, b) in u.iter().zip(&y) {
            text.push_str(&format!("{a},{b}\n"));
        }
        std::fs::write(&csv, text).unwrap();
        let loaded = crate::recorded::load(
            &csv,
            "u",
            "y",
            None,
            &crate::recorded::TimeBase::Dt(1e-3),
            NanPolicy::Skip,
            2,
        )
        .unwrap();
        let (exp, plan) = estimate_experiment(
            &reg,
            None,
            1e-3,
            u.len(),
            "rec.csv",
            "--dt",
            &Marks::default(),
        )
        .unwrap();
        let signals = Signals {
            input: Signal::new("input u", "-"),
            output: Signal::new("output y", "-"),
        };
        let from_csv = run_values(
            &exp,
            Input::Recorded {
                data: loaded.data,
                signals,
                plan,
            },
            Progress::new(true),
            &Control::new(),
        )
        .unwrap();
        let from_arrays = estimate(
            &reg,
            &u,
            &y,
            TimeSlice::Dt(1e-3),
            None,
            NanPolicy::Skip,
            &Control::new(),
        )
        .unwrap();
        assert_eq!(from_arrays.summary.missing_samples, 1);
        assert_eq!(
            serde_json::to_string(&from_csv.summary).unwrap(),
            serde_json::to_string(&from_arrays.summary).unwrap()
        );
        for (a, b) in from_csv
            .trajectory
            .columns
            .iter()
            .zip(&from_arrays.trajectory.columns)
        {
            for i in 0..a.len() {
                assert_eq!(cell(a, i), cell(b, i));
            }
        }
    }

    #[test]
    fn discretize_checks_its_arguments() {
        let d = discretize(&[1.0], &[1.0, 1.0], 0.1).unwrap();
        // 1/(s+1) by ZOH: (1 − e^{−T}) / (z − e^{−T}).
        let p = (-0.1f64).exp();
        assert!((d.z.den[1] + p).abs() < 1e-15, "{:?}", d.z);
        assert!((d.z.num.last().unwrap() - (1.0 - p)).abs() < 1e-15);
        for (num, den, dt, what) in [
            (vec![], vec![1.0], 0.1, "`num`: the list is empty"),
            (vec![1.0], vec![f64::NAN], 0.1, "`den`: item 1"),
            (vec![1.0], vec![1.0, 1.0], -1.0, "`dt`"),
        ] {
            let m = discretize(&num, &den, dt).unwrap_err().to_string();
            assert!(m.contains(what), "{m}");
        }
    }
}
