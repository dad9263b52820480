//! The bias-versus-noise-level study of issue 16 item 4: least squares against the estimators with
//! a noise model (`els`, `iv`) on the closed-loop MLV (`paper` plant, `paper2` structure) with AR(1)
//! coloured measurement noise, against the true δ-domain parameters a0, a1, b0 of the plant.
//!
//! Per noise level σ (the stationary σ of the AR(1) noise) and estimator, `runs` fault-free runs
//! (run i uses the same generator for every estimator, so the estimators see the same data); each
//! run's estimate is θ̂ at the end of the run mapped to (a0, a1, b0), no forgetting (λ = 0: the
//! consistent setting; least squares is then the batch least-squares solution from the prior). The
//! study reports, per parameter, the mean relative error over the runs (the bias) with a 95 %
//! interval 1.96·s/√runs.
//!
//! `cargo run --release -p fdi --example noise_bias` writes the table of docs/numerics.md;
//! `fdi/tests/noise.rs` asserts the claim at one noise level.

use serde::Serialize;

use crate::detector::{Observer, Sample, StepView};
use crate::error::AppError;
use crate::experiment::{Experiment, Overrides};
use crate::registry::Registry;
use crate::scenario::Scenario;
use crate::sim::{RunKind, SimSource};

/// What to run.
#[derive(Clone, Debug, PartialEq)]
pub struct BiasStudy {
    /// Sampling period, s.
    pub dt: f64,
    /// Run length, s.
    pub duration: f64,
    /// AR(1) coefficient of the measurement noise.
    pub ar: f64,
    /// Noise levels σ (stationary), m.
    pub stds: Vec<f64>,
    /// Runs per (σ, estimator).
    pub runs: u64,
    /// Master seed.
    pub seed: u64,
    /// Estimator plug-ins, each with λ = 0 (`rls` is least squares).
    pub estimators: Vec<String>,
    /// Settings of the estimators' tables, as TOML (`[estimator.iv]\nfilters = 6`): each table's
    /// lines go into that estimator's scenario.
    pub extra: String,
    /// Other scenario tables, as TOML (e.g. `[plant]\nkind = "dc_motor"` with its
    /// `[structure.second_order]` and `[excitation]`); empty: the closed-loop MLV.
    pub setup: String,
}

impl Default for BiasStudy {
    fn default() -> Self {
        BiasStudy {
            dt: 5e-5,
            duration: 3.0,
            ar: 0.8,
            stds: vec![0.0, 2e-6, 4e-6, 6e-6, 8e-6],
            runs: 20,
            seed: 1,
            estimators: vec!["rls".into(), "els".into(), "iv".into()],
            extra: String::new(),
            setup: String::new(),
        }
    }
}

/// One (estimator, σ, parameter) cell.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BiasRow {
    /// Estimator plug-in.
    pub estimator: String,
    /// Noise σ, m.
    pub noise_std: f64,
    /// Model parameter name.
    pub parameter: String,
    /// Its true value.
    pub true_value: f64,
    /// Mean of m̂/m − 1 over the runs.
    pub bias: f64,
    /// Half-width of its 95 % interval, 1.96·s/√runs.
    pub ci95: f64,
    /// Runs.
    pub runs: u64,
    /// Updates the estimator skipped or bounded, summed over the runs (`bound_activations`; for
    /// `iv`: samples where the recursion's denominator fell below Γ/2).
    pub skipped: u64,
    /// Restarts of the auxiliary model of `iv` with `instruments = "auxiliary"` (its simulated
    /// output diverged), summed over the runs (`auxiliary_restarts`).
    pub restarts: u64,
}

/// The model parameters at the last sample.
#[derive(Default)]
struct Last(Vec<f64>);

impl Observer for Last {
    fn on_step(&mut self, _s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        self.0.clear();
        self.0.extend_from_slice(v.model);
        Ok(())
    }
}

/// The scenario of one (estimator, σ) cell.
pub fn scenario(study: &BiasStudy, estimator: &str, std: f64) -> Result<Scenario, AppError> {
    let forgetting = if estimator == "rls" {
        "[estimator.rls.forgetting]\nlambda = 0.0\n".to_string()
    } else {
        let own = format!("[estimator.{estimator}]");
        // Settings of this estimator in `extra` go into its table (a TOML table appears once).
        let mine = study
            .extra
            .split_once(&own)
            .map(|(_, rest)| rest.split("\n[").next().unwrap_or("").to_string())
            .unwrap_or_default();
        format!("{own}\nlambda = 0.0\n{}\n", mine.trim())
    };
    let text = format!(
        "[run]\ndt = {:e}\nduration = {:e}\nseed = {}\n[fault]\n[tests]\ncalibrate = false\nenabled = []\n\
         [noise]\nstd = {std:e}\nar = {:e}\n{}\n[estimator]\nkind = \"{estimator}\"\n{forgetting}",
        study.dt,
        study.duration,
        study.seed,
        study.ar,
        study.setup.trim()
    );
    Scenario::from_toml(&text, "noise-bias study")
}

/// Runs the study; rows ordered by σ, estimator, parameter.
pub fn run(reg: &Registry, study: &BiasStudy) -> Result<Vec<BiasRow>, AppError> {
    let mut rows = Vec::new();
    for &std in &study.stds {
        for est in &study.estimators {
            let exp = Experiment::resolve(reg, &scenario(study, est, std)?, Overrides::default())?;
            let names = exp.factory.make(&[])?.info().model_names;
            let truth = exp
                .true_model
                .clone()
                .map(|(before, _)| before)
                .ok_or_else(|| AppError::Internal("the study's plant has no true model".into()))?;
            let mut rel: Vec<Vec<f64>> = vec![Vec::new(); truth.len()];
            let (mut skipped, mut restarts) = (0, 0);
            for i in 0..study.runs {
                let mut det = exp.factory.make(&[])?;
                let mut src = SimSource::new(&exp, i, RunKind::Null)?;
                let mut last = Last::default();
                det.run(&mut src, exp.steps, &mut [&mut last])?;
                skipped += det.counters().bound_activations;
                restarts += det.counters().auxiliary_restarts;
                for (j, t) in truth.iter().enumerate() {
                    rel[j].push(last.0[j] / t - 1.0);
                }
            }
            for (j, t) in truth.iter().enumerate() {
                let n = rel[j].len() as f64;
                let mean = rel[j].iter().sum::<f64>() / n;
                let var =
                    rel[j].iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                rows.push(BiasRow {
                    estimator: est.clone(),
                    noise_std: std,
                    parameter: names.get(j).map(|s| s.to_string()).unwrap_or_default(),
                    true_value: *t,
                    bias: mean,
                    ci95: 1.96 * (var / n).sqrt(),
                    runs: study.runs,
                    skipped,
                    restarts,
                });
            }
        }
    }
    Ok(rows)
}

/// The rows as a markdown table: one line per (σ, estimator), bias ± interval in per cent.
pub fn markdown(rows: &[BiasRow]) -> String {
    let mut out = String::new();
    let params: Vec<&str> = {
        let mut p: Vec<&str> = Vec::new();
        for r in rows {
            if !p.contains(&r.parameter.as_str()) {
                p.push(&r.parameter);
            }
        }
        p
    };
    out.push_str("| σ (µm) | estimator |");
    for p in &params {
        out.push_str(&format!(" {p} bias (%) |"));
    }
    out.push_str(" skipped updates | auxiliary restarts |\n|---|---|");
    for _ in &params {
        out.push_str("---|");
    }
    out.push_str("---|---|\n");
    let mut i = 0;
    while i < rows.len() {
        let r = &rows[i];
        out.push_str(&format!("| {} | {} |", r.noise_std * 1e6, r.estimator));
        let mut j = i;
        while j < rows.len() && rows[j].estimator == r.estimator && rows[j].noise_std == r.noise_std
        {
            out.push_str(&format!(
                " {:+.2} ± {:.2} |",
                100.0 * rows[j].bias,
                100.0 * rows[j].ci95
            ));
            j += 1;
        }
        out.push_str(&format!(" {} | {} |\n", r.skipped, r.restarts));
        i = j;
    }
    out
}
