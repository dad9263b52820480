//! Observers: the trajectory CSV writer, window means of the estimates, per-test detection scoring
//! (the library's `RunScore`), per-run largest exceedance scores and the series recorder behind the
//! figures. Each records only what it was built for;
//! buffers are sized at construction, so nothing allocates per sample.

use std::io::Write;

use fdi_tests::metrics::{RunOutcome, RunScore, ScoringConfig};
use fdi_tests::scoring::ExceedanceHull;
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

impl WindowMeans {
    /// Adds sample `v` to window `w`.
    #[inline(never)]
    fn add(&mut self, w: usize, v: &StepView<'_>) {
        self.count[w] += 1;
        for (s, x) in self.theta_sum[w].iter_mut().zip(v.theta) {
            *s += *x;
        }
        for (s, x) in self.model_sum[w].iter_mut().zip(v.model) {
            *s += *x;
        }
    }
}

/// The first sample at or after `k` inside `[w.0, w.1)` (`u64::MAX`: none).
fn first_in(k: u64, w: (u64, u64)) -> u64 {
    if k < w.1 && w.0 < w.1 {
        k.max(w.0)
    } else {
        u64::MAX
    }
}

impl Observer for WindowMeans {
    fn decisions_until(&self) -> u64 {
        0
    }

    /// θ̂ and the model parameters are read inside the two windows only.
    fn estimates_from(&self, k: u64) -> u64 {
        first_in(k, self.before).min(first_in(k, self.after))
    }

    /// Most samples lie in neither window, and their views carry no θ̂ unless another observer
    /// reads it ([`Observer::estimates_from`]): one test is all the work for them.
    #[inline]
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.theta.is_empty() {
            return Ok(());
        }
        let k = v.k;
        let in_before = k >= self.before.0 && k < self.before.1;
        let in_after = k >= self.after.0 && k < self.after.1;
        if (in_before || in_after) && !v.missing {
            if in_before {
                self.add(0, v);
            }
            if in_after {
                self.add(1, v);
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
    tests: Vec<TrackedTest>,
    monitor_start: u64,
    /// `fault + horizon` (None: fault-free, or past `u64::MAX`): no score changes from this sample
    /// on (a detection counts only inside the horizon), so the tracker stops looking there.
    end: Option<u64>,
}

/// One nominal test's scores and how its calibrated threshold is evaluated.
#[derive(Clone, Debug)]
struct TrackedTest {
    twin: Twin,
    nominal: RunScore,
    calibrated: RunScore,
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
        DetectionTracker {
            tests: twins
                .into_iter()
                .map(|twin| TrackedTest {
                    twin,
                    nominal: RunScore::new(cfg),
                    calibrated: RunScore::new(cfg),
                })
                .collect(),
            monitor_start,
            end: fault.and_then(|kf| kf.checked_add(horizon)),
        }
    }

    /// The outcomes, test by test.
    pub fn finish(self) -> Vec<TestOutcome> {
        self.tests
            .into_iter()
            .map(|t| TestOutcome {
                nominal: t.nominal.finish(),
                calibrated: t.twin.is_some().then(|| t.calibrated.finish()),
            })
            .collect()
    }
}

impl Observer for DetectionTracker {
    /// The scores look at no decision from `fault + horizon` on.
    fn decisions_until(&self) -> u64 {
        self.end.unwrap_or(u64::MAX)
    }

    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    /// What `RunScore::observe` of each test's decision and of [`Twin::decision`] gives, with the
    /// samples no score looks at (before `monitor_start`, from `fault + horizon` on) skipped as a
    /// whole, and a [`Twin::Bounds`] twin classified only when there is a statistic (its alarm is
    /// `!bounds.accepts(statistic)`, as `Decision::classify` decides it).
    #[inline]
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        let k = v.k;
        if k < self.monitor_start || self.end.is_some_and(|e| k >= e) {
            return Ok(());
        }
        for (t, d) in self.tests.iter_mut().zip(v.decisions) {
            match d.statistic() {
                Some(s) => {
                    t.nominal.observe_alarm(k, d.is_alarm());
                    match t.twin {
                        Twin::None => {}
                        Twin::Bank(j) => t.calibrated.observe(k, &v.decisions[j]),
                        Twin::Bounds(b) => t.calibrated.observe_alarm(k, !b.accepts(s)),
                    }
                }
                // Without a statistic only a second copy can score (the own decision, and so a
                // `Bounds` twin's, is ignored by RunScore).
                None => {
                    if let Twin::Bank(j) = t.twin {
                        t.calibrated.observe(k, &v.decisions[j]);
                    }
                }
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
    /// Per nominal test: which statistics cannot raise `max` (skips their exceedance).
    hulls: Vec<ExceedanceHull>,
}

impl ScoreTracker {
    /// Tracks the first `n` tests of the bank over `[from, to)`.
    pub fn new(from: u64, to: u64, n: usize) -> Self {
        ScoreTracker {
            from,
            to,
            max: vec![f64::NEG_INFINITY; n],
            hulls: vec![ExceedanceHull::new(); n],
        }
    }
}

impl Observer for ScoreTracker {
    fn decisions_until(&self) -> u64 {
        self.to
    }

    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

    /// For each decision with a statistic, `max = exceedance(statistic, bounds)` when that is
    /// larger ([`ExceedanceHull::raise`]: the same maximum, bit for bit).
    #[inline]
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        if v.k < self.from || v.k >= self.to {
            return Ok(());
        }
        for ((m, h), d) in self.max.iter_mut().zip(&mut self.hulls).zip(v.decisions) {
            if let Decision::NoFault { statistic, bounds } | Decision::Alarm { statistic, bounds } =
                d
            {
                h.raise(m, *statistic, bounds);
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
    /// The model parameters are read at the recorded samples (multiples of `every`).
    fn estimates_from(&self, k: u64) -> u64 {
        k.checked_next_multiple_of(self.every).unwrap_or(u64::MAX)
    }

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
    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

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
    fn decisions_until(&self) -> u64 {
        0
    }

    fn estimates_from(&self, _k: u64) -> u64 {
        u64::MAX
    }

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

#[cfg(test)]
mod tests {
    use super::*;
    use fdi_tests::scoring::exceedance;

    /// The detection scoring and the exceedance maximum as written before (every sample, every
    /// twin through `Twin::decision`, every exceedance evaluated).
    fn reference(
        monitor: u64,
        fault: Option<u64>,
        horizon: u64,
        twins: &[Twin],
        (from, to): (u64, u64),
        steps: &[Vec<Decision>],
    ) -> (Vec<TestOutcome>, Vec<f64>) {
        let cfg = ScoringConfig {
            monitor_start: monitor,
            fault_at: fault,
            horizon,
            batch_len: 1,
        };
        let mut nominal = vec![RunScore::new(cfg); twins.len()];
        let mut calibrated = vec![RunScore::new(cfg); twins.len()];
        let mut max = vec![f64::NEG_INFINITY; twins.len()];
        for (k, decisions) in steps.iter().enumerate() {
            let k = k as u64;
            for i in 0..twins.len() {
                let d = &decisions[i];
                nominal[i].observe(k, d);
                if let Some(c) = twins[i].decision(d, decisions) {
                    calibrated[i].observe(k, &c);
                }
            }
            if k >= from && k < to {
                for (m, d) in max.iter_mut().zip(decisions) {
                    if let Decision::NoFault { statistic, bounds }
                    | Decision::Alarm { statistic, bounds } = d
                    {
                        let s = exceedance(*statistic, bounds);
                        if s > *m {
                            *m = s;
                        }
                    }
                }
            }
        }
        let outcomes = nominal
            .into_iter()
            .zip(calibrated)
            .zip(twins)
            .map(|((n, c), t)| TestOutcome {
                nominal: n.finish(),
                calibrated: t.is_some().then(|| c.finish()),
            })
            .collect();
        (outcomes, max)
    }

    #[test]
    fn trackers_equal_the_plain_scoring() {
        let mut st = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            st
        };
        let nominal = [
            Bounds::upper(2.0),
            Bounds::two_sided(0.5, 1.5),
            Bounds::two_sided(-2.0, 2.0),
        ];
        for case in 0..200u64 {
            let steps_n = 300 + next() % 200;
            let monitor = next() % 60;
            let fault = (case % 3 != 0).then(|| next() % steps_n);
            let horizon = [0, 1, 50, 1000, u64::MAX][(next() % 5) as usize];
            let window = (next() % steps_n, next() % (2 * steps_n));
            // tests 0..3 nominal; test 2's twin is a second copy at index 3
            let twins = [
                Twin::Bounds(Bounds::upper(1.5)),
                if case % 2 == 0 {
                    Twin::Bounds(Bounds::two_sided(0.6, 1.4))
                } else {
                    Twin::None
                },
                Twin::Bank(3),
            ];
            let steps: Vec<Vec<Decision>> = (0..steps_n)
                .map(|_| {
                    (0..4)
                        .map(|i| {
                            let b = nominal[i.min(2)];
                            let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                            let s = match next() % 40 {
                                0 => return Decision::Warmup,
                                1 => return Decision::Invalid,
                                2 => f64::NAN,
                                3 => f64::INFINITY,
                                4 => -0.0,
                                5 => b.upper,
                                _ => (u - 0.2) * 3.0,
                            };
                            Decision::classify(s, b)
                        })
                        .collect()
                })
                .collect();
            let (want, want_max) = reference(monitor, fault, horizon, &twins, window, &steps);
            let mut tracker = DetectionTracker::new(monitor, fault, horizon, twins.to_vec());
            let mut scores = ScoreTracker::new(window.0, window.1, 3);
            // The same trackers handed no decisions from their `decisions_until` on (what the
            // detector does once no observer reads them) must score the same.
            let mut tracker_cut = tracker.clone();
            let mut scores_cut = scores.clone();
            let (t_until, s_until) = (tracker_cut.decisions_until(), scores_cut.decisions_until());
            let sample = Sample {
                w: 0.0,
                u: 0.0,
                y: 0.0,
            };
            let view = |k: usize, decisions| StepView {
                k: k as u64,
                missing: false,
                eps: 0.0,
                phi: &[],
                theta: &[],
                model: &[],
                decisions,
            };
            for (k, decisions) in steps.iter().enumerate() {
                tracker.on_step(&sample, &view(k, decisions)).unwrap();
                scores.on_step(&sample, &view(k, decisions)).unwrap();
                let cut = |until: u64| {
                    if (k as u64) < until {
                        &decisions[..]
                    } else {
                        &[]
                    }
                };
                tracker_cut
                    .on_step(&sample, &view(k, cut(t_until)))
                    .unwrap();
                scores_cut.on_step(&sample, &view(k, cut(s_until))).unwrap();
            }
            assert_eq!(tracker.finish(), want, "case {case}");
            assert_eq!(tracker_cut.finish(), want, "case {case}, decisions cut");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&scores.max), bits(&want_max), "case {case}");
            assert_eq!(bits(&scores_cut.max), bits(&want_max), "case {case}, cut");
        }
    }

    #[test]
    fn window_means_sum_only_valid_samples_in_their_windows() {
        let mut wm = WindowMeans::new((2, 5), (4, 8), 2, 1);
        let sample = Sample {
            w: 0.0,
            u: 0.0,
            y: 0.0,
        };
        for k in 0..10u64 {
            let th = [k as f64, 0.5 * k as f64];
            let model = [-(k as f64)];
            let view = StepView {
                k,
                missing: k == 6,
                eps: 0.0,
                phi: &[],
                theta: &th,
                model: &model,
                decisions: &[],
            };
            wm.on_step(&sample, &view).unwrap();
        }
        // before: k = 2, 3, 4; after: k = 4, 5, 7 (6 is missing)
        assert_eq!(wm.theta_mean(0), Some(vec![3.0, 1.5]));
        assert_eq!(wm.theta_mean(1), Some(vec![16.0 / 3.0, 8.0 / 3.0]));
        assert_eq!(wm.model_mean(1), Some(vec![-16.0 / 3.0]));
        let empty = WindowMeans::new((3, 3), (9, 2), 1, 1);
        assert_eq!(empty.theta_mean(0), None);
    }

    /// `estimates_from(k)` is the first sample ≥ k at which `reads` holds, by brute force.
    fn first_read(reads: impl Fn(u64) -> bool, k: u64, end: u64) -> u64 {
        (k..end).find(|&j| reads(j)).unwrap_or(u64::MAX)
    }

    /// WindowMeans asks for the estimates exactly inside its windows (empty, overlapping,
    /// touching, in either order); SeriesRecorder at its recorded samples.
    #[test]
    fn estimates_from_is_the_next_sample_read() {
        let end = 70;
        let cases = [
            ((10, 20), (30, 40)),
            ((30, 40), (10, 20)),
            ((10, 20), (20, 25)),
            ((10, 30), (15, 20)),
            ((10, 10), (50, 60)),
            ((12, 5), (0, 0)),
            ((0, 1), (69, 70)),
            ((0, 70), (3, 4)),
        ];
        for (before, after) in cases {
            let m = WindowMeans::new(before, after, 3, 3);
            let inside = |j: u64| (j >= before.0 && j < before.1) || (j >= after.0 && j < after.1);
            for k in 0..end {
                assert_eq!(
                    m.estimates_from(k),
                    first_read(inside, k, end),
                    "windows {before:?} {after:?}, k = {k}"
                );
            }
            assert_eq!(m.estimates_from(end), u64::MAX);
        }
        for (steps, points) in [(100, 7), (100, 1000), (99, 10)] {
            let r = SeriesRecorder::new(steps, 1e-3, points, 2, 1);
            let every = (steps / points as u64).max(1);
            for k in 0..steps {
                assert_eq!(
                    r.estimates_from(k),
                    first_read(|j| j % every == 0, k, steps + every),
                    "steps {steps}, points {points}, k = {k}"
                );
            }
            assert_eq!(r.estimates_from(u64::MAX), u64::MAX);
        }
        let d = DetectionTracker::new(0, Some(5), 10, vec![Twin::None]);
        assert_eq!(d.estimates_from(0), u64::MAX);
    }
}
