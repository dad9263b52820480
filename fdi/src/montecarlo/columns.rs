//! What `summary.json` and the figures need of a study's runs, by point, as per-run columns.
//!
//! A [`RunRow`] carries everything `runs.csv` shows (≈ 700 bytes on the heap for three tests); the
//! statistics need less, and need it by column: per test the delays and largest scores of the
//! fault runs and the scores and false-alarm counts of the null runs (exact medians, the ROC and
//! its AUC are functions of whole columns), and per estimate its values over the fault runs (mean
//! and standard deviation in two passes). [`Columns::push`] takes the rows one at a time in study
//! order, so `fdi merge` streams the shards' rows into the merged `runs.csv` and into these
//! columns without ever holding the rows: about 50 bytes per run and test plus 8 per estimate.

use super::rows::{Layout, RunRow, TestRow};
use crate::error::AppError;
use crate::sim::RunKind;

/// One test's columns at one point, in run order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TestColumns {
    /// Fault runs: delay of the first alarm within the horizon under the nominal threshold, s
    /// (NaN: none).
    pub fault_delay: Vec<f64>,
    /// Fault runs: the same under the calibrated threshold (NaN: none or not calibrated).
    pub fault_delay_cal: Vec<f64>,
    /// Fault runs: largest exceedance score within the horizon.
    pub fault_score: Vec<f64>,
    /// Null runs: largest exceedance score over the monitored part.
    pub null_score: Vec<f64>,
    /// Null runs: (false alarms, monitored decisions) under the nominal threshold.
    pub null_alarms: Vec<(u64, u64)>,
    /// Null runs that were calibrated: (false alarms under the calibrated threshold, decisions).
    pub null_alarms_cal: Vec<(u64, u64)>,
}

impl TestColumns {
    /// Adds one run's result (calibration runs have no row and are ignored).
    pub fn push(&mut self, kind: RunKind, t: &TestRow) {
        match kind {
            RunKind::Fault => {
                self.fault_delay.push(t.first_alarm_s);
                self.fault_delay_cal.push(t.first_alarm_s_cal);
                self.fault_score.push(t.max_score);
            }
            RunKind::Null => {
                self.null_score.push(t.max_score);
                self.null_alarms.push((t.false_alarms, t.samples));
                if let Some(fa) = t.false_alarms_cal {
                    self.null_alarms_cal.push((fa, t.samples));
                }
            }
            RunKind::Calibration => {}
        }
    }

    /// Fault-run delays under one threshold.
    pub fn delays(&self, calibrated: bool) -> &[f64] {
        if calibrated {
            &self.fault_delay_cal
        } else {
            &self.fault_delay
        }
    }

    /// Null-run (false alarms, decisions) under one threshold.
    pub fn alarms(&self, calibrated: bool) -> &[(u64, u64)] {
        if calibrated {
            &self.null_alarms_cal
        } else {
            &self.null_alarms
        }
    }
}

/// One point's columns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointColumns {
    /// Per test, layout order.
    pub tests: Vec<TestColumns>,
    /// Fault runs: model parameters before (layout order), one column each.
    pub model_before: Vec<Vec<f64>>,
    /// Fault runs: model parameters after.
    pub model_after: Vec<Vec<f64>>,
    /// Fault runs: physical parameters before.
    pub physical_before: Vec<Vec<f64>>,
    /// Fault runs: physical parameters after.
    pub physical_after: Vec<Vec<f64>>,
    /// Fault runs at this point.
    pub fault_runs: u64,
    /// Null runs at this point.
    pub null_runs: u64,
    /// Null runs: per assumption (white, Gaussian, constant variance) the (flagged, diagnosed)
    /// counts of the residual diagnostics, then (any flagged, all three diagnosed).
    pub diagnostics: [(u64, u64); 4],
    /// Fixed-point saturations, summed over the point's fault and null runs.
    pub overflows: u64,
    /// Runs (fault and null) with at least one saturation.
    pub runs_with_overflows: u64,
}

impl PointColumns {
    fn new(layout: &Layout) -> Self {
        let cols = |n: usize| vec![Vec::new(); n];
        PointColumns {
            tests: vec![TestColumns::default(); layout.tests.len()],
            model_before: cols(layout.model.len()),
            model_after: cols(layout.model.len()),
            physical_before: cols(layout.physical.len()),
            physical_after: cols(layout.physical.len()),
            fault_runs: 0,
            null_runs: 0,
            diagnostics: [(0, 0); 4],
            overflows: 0,
            runs_with_overflows: 0,
        }
    }
}

/// A study's columns, point by point, filled row by row in study order.
#[derive(Clone, Debug, PartialEq)]
pub struct Columns {
    /// One entry per sweep point.
    pub points: Vec<PointColumns>,
    /// Monitored decisions of the study's first null run (first test): the length of a fault-free
    /// run's monitored part, which the calibration check needs.
    pub first_null_samples: Option<u64>,
    n_tests: usize,
    n_model: usize,
    n_physical: usize,
}

impl Columns {
    /// Empty columns for `points` points of `layout`.
    pub fn new(layout: &Layout, points: usize) -> Self {
        Columns {
            points: (0..points).map(|_| PointColumns::new(layout)).collect(),
            first_null_samples: None,
            n_tests: layout.tests.len(),
            n_model: layout.model.len(),
            n_physical: layout.physical.len(),
        }
    }

    /// The columns of `rows` (in study order).
    pub fn of<'a>(
        layout: &Layout,
        points: usize,
        rows: impl IntoIterator<Item = &'a RunRow>,
    ) -> Result<Self, AppError> {
        let mut c = Columns::new(layout, points);
        for r in rows {
            c.push(r)?;
        }
        Ok(c)
    }

    /// Adds one row (rows come in study order: by point, run, kind).
    pub fn push(&mut self, r: &RunRow) -> Result<(), AppError> {
        if r.tests.len() != self.n_tests
            || r.model_before.len() != self.n_model
            || r.model_after.len() != self.n_model
            || r.physical_before.len() != self.n_physical
            || r.physical_after.len() != self.n_physical
        {
            return Err(AppError::Internal(format!(
                "run {} of point {} does not have the study's columns",
                r.run, r.point
            )));
        }
        let n_points = self.points.len();
        let p = self.points.get_mut(r.point).ok_or_else(|| {
            AppError::Internal(format!(
                "run {} names point {}, the study has {n_points}",
                r.run, r.point
            ))
        })?;
        if r.kind != RunKind::Calibration {
            p.overflows = p.overflows.saturating_add(r.overflows);
            p.runs_with_overflows += u64::from(r.overflows > 0);
        }
        match r.kind {
            RunKind::Fault => {
                p.fault_runs += 1;
                for (c, t) in p.tests.iter_mut().zip(&r.tests) {
                    c.push(RunKind::Fault, t);
                }
                for (col, v) in p.model_before.iter_mut().zip(&r.model_before) {
                    col.push(*v);
                }
                for (col, v) in p.model_after.iter_mut().zip(&r.model_after) {
                    col.push(*v);
                }
                for (col, v) in p.physical_before.iter_mut().zip(&r.physical_before) {
                    col.push(*v);
                }
                for (col, v) in p.physical_after.iter_mut().zip(&r.physical_after) {
                    col.push(*v);
                }
            }
            RunKind::Null => {
                p.null_runs += 1;
                if self.first_null_samples.is_none() {
                    self.first_null_samples = r.tests.first().map(|t| t.samples);
                }
                for (c, t) in p.tests.iter_mut().zip(&r.tests) {
                    c.push(RunKind::Null, t);
                }
                let flags = r.diagnostics.values();
                for (c, f) in p.diagnostics.iter_mut().zip(flags) {
                    if let Some(holds) = f {
                        c.0 += !holds as u64;
                        c.1 += 1;
                    }
                }
                if flags.iter().all(|f| f.is_some()) {
                    p.diagnostics[3].0 += flags.contains(&Some(false)) as u64;
                    p.diagnostics[3].1 += 1;
                }
            }
            RunKind::Calibration => {
                return Err(AppError::Internal(format!(
                    "run {} of point {}: calibration runs have no row in a study",
                    r.run, r.point
                )));
            }
        }
        Ok(())
    }
}
