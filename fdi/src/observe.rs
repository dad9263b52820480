//! Observers: the trajectory CSV writer, window means of the estimates, per-test detection scoring
//! (the library's `RunScore`), per-run largest exceedance scores and the series recorder behind the
//! figures. Each records only what it was built for;
//! buffers are sized at construction, so nothing allocates per sample.

use std::io::Write;

use fdi_tests::metrics::{RunOutcome, RunScore, ScoringConfig};
use fdi_tests::scoring::exceedance;
use fdi_traits::{Bounds, Decision};

use crate::detector::{Observer, Sample, StepView};
use crate::error::AppError;

/// How a test's calibrated threshold is evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Twin {
    /// No calibrated threshold.
    None,
    /// A second copy of the test, with the calibrated threshold, at this bank index — for tests whose
    /// state depends on their own alarms (a CUSUM or Page–Hinkley test that restarts after one).
    Bank(usize),
    /// The nominal test's own statistic classified against these bounds — exact for tests whose
    /// statistic does not depend on the threshold (window tests, GLR without restart, parameter change),
    /// and half the cost of a second copy.
    Bounds(Bounds),
}

impl Twin {
    /// True when there is a calibrated threshold.
    pub fn is_some(&self) -> bool {
        !matches!(self, Twin::None)
    }

    /// The calibrated decision for nominal test decision `own` at this sample, if any.
    #[inline]
    pub fn decision(&self, own: &Decision, decisions: &[Decision]) -> Option<Decision> {
        match *self {
            Twin::None => None,
            Twin::Bank(j) => Some(decisions[j]),
            Twin::Bounds(b) => Some(match own.statistic() {
                Some(s) => Decision::classify(s, b),
                None => *own,
            }),
        }
    }
}

/// Writes `trajectory.csv`: one row per sample with `t, w, dv, y, eps, phi1..N, theta1..N`, the
/// structure's named model parameters, and each test's statistic and alarm flag
/// (`<name>_stat, <name>_alarm`, plus `<name>_alarm_cal` when the test has a calibrated twin).
///
/// The bank holds the nominal tests first; `twins[i]` says how test i's calibrated threshold is
/// evaluated.
pub struct TrajectoryCsv<W: Write> {
    out: W,
    dt: f64,
    twins: Vec<Twin>,
    path: String,
}

impl<W: Write> TrajectoryCsv<W> {
    /// Writes the header. `test_names` are the nominal tests' names (bank order).
    pub fn new(
        mut out: W,
        path: &str,
        dt: f64,
        n_params: usize,
        model_names: &[&str],
        test_names: &[String],
        twins: Vec<Twin>,
    ) -> Result<Self, AppError> {
        let mut h = String::from("k,t,w,dv,y,eps");
        for i in 1..=n_params {
            h.push_str(&format!(",phi{i}"));
        }
        for i in 1..=n_params {
            h.push_str(&format!(",theta{i}"));
        }
        for n in model_names {
            h.push(',');
            h.push_str(n);
        }
        for (n, c) in test_names.iter().zip(&twins) {
            h.push_str(&format!(",{n}_stat,{n}_alarm"));
            if c.is_some() {
                h.push_str(&format!(",{n}_alarm_cal"));
            }
        }
        writeln!(out, "{h}").map_err(|e| AppError::io(path, e))?;
        Ok(TrajectoryCsv {
            out,
            dt,
            twins,
            path: path.to_string(),
        })
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> Result<W, AppError> {
        self.out.flush().map_err(|e| AppError::io(&self.path, e))?;
        Ok(self.out)
    }
}

impl<W: Write> Observer for TrajectoryCsv<W> {
    fn on_step(&mut self, s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        let o = &mut self.out;
        let io = |e| AppError::io(&self.path, e);
        write!(
            o,
            "{},{},{},{},{},{}",
            v.k,
            v.k as f64 * self.dt,
            s.w,
            s.u,
            s.y,
            v.eps
        )
        .map_err(io)?;
        for x in v.phi.iter().chain(v.theta.iter()) {
            write!(o, ",{x}").map_err(io)?;
        }
        for x in v.model {
            write!(o, ",{x}").map_err(io)?;
        }
        for (d, twin) in v.decisions.iter().zip(&self.twins) {
            let stat = d.statistic().unwrap_or(f64::NAN);
            write!(o, ",{stat},{}", d.is_alarm() as u8).map_err(io)?;
            if let Some(c) = twin.decision(d, v.decisions) {
                write!(o, ",{}", c.is_alarm() as u8).map_err(io)?;
            }
        }
        writeln!(o).map_err(io)
    }
}

/// Mean of θ̂ and of the named model parameters over two sample windows: `[b0, b1)` ("before") and
/// `[a0, a1)` ("after").
#[derive(Clone, Debug)]
pub struct WindowMeans {
    before: (u64, u64),
    after: (u64, u64),
    /// Sums of θ̂ over the windows.
    theta_sum: [Vec<f64>; 2],
    /// Sums of the model parameters over the windows.
    model_sum: [Vec<f64>; 2],
    count: [u64; 2],
}

impl WindowMeans {
    /// Windows in samples.
    pub fn new(before: (u64, u64), after: (u64, u64), n_theta: usize, n_model: usize) -> Self {
        WindowMeans {
            before,
            after,
            theta_sum: [vec![0.0; n_theta], vec![0.0; n_theta]],
            model_sum: [vec![0.0; n_model], vec![0.0; n_model]],
            count: [0, 0],
        }
    }

    /// Mean θ̂ over window `w` (0 = before, 1 = after); None if the window saw no valid sample.
    pub fn theta_mean(&self, w: usize) -> Option<Vec<f64>> {
        (self.count[w] > 0).then(|| {
            self.theta_sum[w]
                .iter()
                .map(|s| s / self.count[w] as f64)
                .collect()
        })
    }

    /// Mean model parameters over window `w`.
    pub fn model_mean(&self, w: usize) -> Option<Vec<f64>> {
        (self.count[w] > 0).then(|| {
            self.model_sum[w]
                .iter()
                .map(|s| s / self.count[w] as f64)
                .collect()
        })
    }
}

impl Observer for WindowMeans {
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.missing {
            return Ok(());
        }
        for (w, (lo, hi)) in [self.before, self.after].into_iter().enumerate() {
            if v.k >= lo && v.k < hi {
                self.count[w] += 1;
                for (s, x) in self.theta_sum[w].iter_mut().zip(v.theta) {
                    *s += *x;
                }
                for (s, x) in self.model_sum[w].iter_mut().zip(v.model) {
                    *s += *x;
                }
            }
        }
        Ok(())
    }
}

/// Scores every nominal test of a bank with [`fdi_tests::metrics::RunScore`] (false alarms in
/// `[monitor_start, fault)`, the first alarm in `[fault, fault + horizon)`), for the test itself and
/// for its calibrated threshold (`twins[i]`).
#[derive(Clone, Debug)]
pub struct DetectionTracker {
    twins: Vec<Twin>,
    nominal: Vec<RunScore>,
    calibrated: Vec<RunScore>,
}

/// One test's scored run under its nominal and (if any) calibrated threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TestOutcome {
    /// Under the nominal threshold.
    pub nominal: RunOutcome,
    /// Under the calibrated threshold.
    pub calibrated: Option<RunOutcome>,
}

impl DetectionTracker {
    /// `fault = None` for a fault-free run (the whole monitoring period counts as "before").
    pub fn new(monitor_start: u64, fault: Option<u64>, horizon: u64, twins: Vec<Twin>) -> Self {
        let cfg = ScoringConfig {
            monitor_start,
            fault_at: fault,
            horizon,
            batch_len: 1,
        };
        let n = twins.len();
        DetectionTracker {
            twins,
            nominal: vec![RunScore::new(cfg); n],
            calibrated: vec![RunScore::new(cfg); n],
        }
    }

    /// The outcomes, test by test.
    pub fn finish(self) -> Vec<TestOutcome> {
        self.nominal
            .into_iter()
            .zip(self.calibrated)
            .zip(self.twins)
            .map(|((n, c), t)| TestOutcome {
                nominal: n.finish(),
                calibrated: t.is_some().then(|| c.finish()),
            })
            .collect()
    }
}

impl Observer for DetectionTracker {
    #[inline]
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        for i in 0..self.twins.len() {
            let d = &v.decisions[i];
            self.nominal[i].observe(v.k, d);
            if let Some(c) = self.twins[i].decision(d, v.decisions) {
                self.calibrated[i].observe(v.k, &c);
            }
        }
        Ok(())
    }
}

/// Per-test largest exceedance score ([`fdi_tests::scoring::exceedance`]) over `[from, to)`.
#[derive(Clone, Debug)]
pub struct ScoreTracker {
    from: u64,
    to: u64,
    /// Per nominal test: the largest score (−∞ when none was seen).
    pub max: Vec<f64>,
}

impl ScoreTracker {
    /// Tracks the first `n` tests of the bank over `[from, to)`.
    pub fn new(from: u64, to: u64, n: usize) -> Self {
        ScoreTracker {
            from,
            to,
            max: vec![f64::NEG_INFINITY; n],
        }
    }
}

impl Observer for ScoreTracker {
    #[inline]
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.k < self.from || v.k >= self.to {
            return Ok(());
        }
        for (m, d) in self.max.iter_mut().zip(v.decisions) {
            if let Decision::NoFault { statistic, bounds } | Decision::Alarm { statistic, bounds } =
                d
            {
                let s = exceedance(*statistic, bounds);
                if s > *m {
                    *m = s;
                }
            }
        }
        Ok(())
    }
}

/// Keeps selected per-sample series for the figures, decimated to at most `max_points` points.
#[derive(Clone, Debug)]
pub struct SeriesRecorder {
    every: u64,
    /// Time, s.
    pub t: Vec<f64>,
    /// Excitation w.
    pub w: Vec<f64>,
    /// Applied input u.
    pub u: Vec<f64>,
    /// Measured output y.
    pub y: Vec<f64>,
    /// Named model parameters, one series per name.
    pub model: Vec<Vec<f64>>,
    /// Test statistics, one series per test.
    pub stats: Vec<Vec<f64>>,
    /// Test acceptance regions (last seen), one per test.
    pub bounds: Vec<Option<Bounds>>,
    dt: f64,
}

impl SeriesRecorder {
    /// Records a run of `steps` samples.
    pub fn new(steps: u64, dt: f64, max_points: usize, n_model: usize, n_tests: usize) -> Self {
        let every = (steps / max_points.max(1) as u64).max(1);
        let cap = (steps / every + 1) as usize;
        let v = || Vec::with_capacity(cap);
        SeriesRecorder {
            every,
            t: v(),
            w: v(),
            u: v(),
            y: v(),
            model: (0..n_model).map(|_| v()).collect(),
            stats: (0..n_tests).map(|_| v()).collect(),
            bounds: vec![None; n_tests],
            dt,
        }
    }
}

impl Observer for SeriesRecorder {
    fn on_step(&mut self, s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        for (b, d) in self.bounds.iter_mut().zip(v.decisions) {
            if let Decision::NoFault { bounds, .. } | Decision::Alarm { bounds, .. } = d {
                *b = Some(*bounds);
            }
        }
        if !v.k.is_multiple_of(self.every) {
            return Ok(());
        }
        self.t.push(v.k as f64 * self.dt);
        self.w.push(s.w);
        self.u.push(s.u);
        self.y.push(s.y);
        for (series, x) in self.model.iter_mut().zip(v.model) {
            series.push(if v.missing { f64::NAN } else { *x });
        }
        // `stats` has one series per nominal test (the first ones in the bank).
        for (series, d) in self.stats.iter_mut().zip(v.decisions) {
            series.push(d.statistic().unwrap_or(f64::NAN));
        }
        Ok(())
    }
}

/// Feeds every monitoring-period statistic of each nominal test into its calibrator.
pub struct CalibrationCollector {
    monitor_start: u64,
    /// One calibrator per test (bank order).
    pub calibrators: Vec<fdi_tests::calibrate::Calibrator>,
}

impl CalibrationCollector {
    /// Collects from sample `monitor_start` on.
    pub fn new(monitor_start: u64, calibrators: Vec<fdi_tests::calibrate::Calibrator>) -> Self {
        CalibrationCollector {
            monitor_start,
            calibrators,
        }
    }

    /// Ends the run in every calibrator.
    pub fn finish_run(&mut self) {
        for c in &mut self.calibrators {
            c.finish_run();
        }
    }
}

impl Observer for CalibrationCollector {
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.k >= self.monitor_start {
            for (c, d) in self.calibrators.iter_mut().zip(v.decisions) {
                c.push_decision(d);
            }
        }
        Ok(())
    }
}

/// Most residual samples a [`ResidualKeeper`] keeps of the monitored fault-free part (8 MB); a longer
/// part is diagnosed on its first `MAX_KEPT` samples.
pub const MAX_KEPT: u64 = 1_000_000;

/// Keeps the residual ε(k) of a run's fault-free part for the residual diagnostics
/// ([`crate::report::diagnostics`]): the reference window with the `lags` samples before it (the
/// AR fit of the whitening and its lags) and the monitored part `[monitor_start, end)` (end = the
/// fault sample, or the end of the run), NaN for a missing sample. Buffers sized at construction.
#[derive(Clone, Debug)]
pub struct ResidualKeeper {
    /// First kept sample (reference start − lags).
    pub from: u64,
    /// Reference start.
    pub reference_start: u64,
    /// First monitored sample (= end of the reference window).
    pub monitor_start: u64,
    /// End of the monitored fault-free part (exclusive).
    pub end: u64,
    /// ε over `[from, monitor_start)`.
    pub reference: Vec<f64>,
    /// ε over `[monitor_start, end)` (at most [`MAX_KEPT`]).
    pub monitored: Vec<f64>,
}

impl ResidualKeeper {
    /// Keeps `[reference_start − lags, monitor_start)` and `[monitor_start, end)`.
    pub fn new(reference_start: u64, monitor_start: u64, end: u64, lags: usize) -> Self {
        let from = reference_start.saturating_sub(lags as u64);
        let end = end
            .min(monitor_start.saturating_add(MAX_KEPT))
            .max(monitor_start);
        ResidualKeeper {
            from,
            reference_start,
            monitor_start,
            end,
            reference: Vec::with_capacity(monitor_start.saturating_sub(from) as usize),
            monitored: Vec::with_capacity((end - monitor_start) as usize),
        }
    }
}

impl Observer for ResidualKeeper {
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        let e = if v.missing { f64::NAN } else { v.eps };
        if v.k >= self.from && v.k < self.monitor_start {
            self.reference.push(e);
        } else if v.k >= self.monitor_start && v.k < self.end {
            self.monitored.push(e);
        }
        Ok(())
    }
}
