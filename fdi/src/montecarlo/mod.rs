//! Monte Carlo detection studies (`fdi montecarlo`, `fdi merge`), SPEC 8.
//!
//! A study runs, for every sweep point, `N` fault runs and `N` fault-free ("null") runs of an
//! experiment in parallel (rayon). Run `i` of kind `fault`/`null` draws its noise from a generator
//! that depends only on (master seed, i, kind) ([`crate::sim::run_rng`]), so every run is the same
//! whatever the thread count or sharding. Calibrated thresholds come from separate fault-free
//! calibration runs (their own seed stream), computed identically in every shard.
//!
//! Each run is reduced to one typed row of `runs.csv` ([`rows`]) as it finishes; nothing per sample
//! outlives its run. `summary.json` ([`summary`]) is a pure function of the sorted rows and the
//! study's metadata (`shard.json`), which is what makes [`merge`] produce exactly the files an
//! unsharded study writes.
//!
//! ROC: the score of a run is its largest exceedance of the nominal acceptance region
//! (`fdi_tests::scoring::exceedance`) over the monitoring period (null) or the detection horizon
//! (fault), so the ROC (detection rate vs per-run false-alarm probability as the threshold on the
//! score moves) comes from the rows alone.

pub mod columns;
pub mod figures;
pub mod rows;
pub mod summary;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::api::Control;
use crate::calibration::{bank_with_calibration, calibrate_with};
use crate::detector::{Observer, Sample, StepView};
use crate::error::AppError;
use crate::experiment::Experiment;
use crate::observe::{DetectionTracker, ResidualKeeper, ScoreTracker, WindowMeans};
use crate::output::Staged;
use crate::progress::Progress;
use crate::registry::Registry;
use crate::report::{PluginsUsed, Region};
use crate::run::{plugins_used, scenario_json};
use crate::sim::{RunKind, SimSource};

pub use columns::Columns;
pub use rows::{DiagnosticFlags, Layout, RunRow, TestRow};
pub use summary::{StudySummary, ThresholdStats, threshold_stats};

/// Options of a study.
#[derive(Clone, Copy, Debug)]
pub struct StudyOptions {
    /// Runs per kind per sweep point.
    pub runs: u64,
    /// Worker threads (None: rayon's default).
    pub threads: Option<usize>,
    /// This shard (index, count): run indices i with i mod count = index.
    pub shard: (u64, u64),
    /// Progress bars.
    pub progress: Progress,
    /// Which engine runs the runs (results are the same; `summary.json` names it).
    pub engine: Engine,
}

/// The engine of a study's runs (issue 13).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// One run at a time.
    Scalar,
    /// Groups of [`crate::lanes::WIDTH`] runs in lock-step where the model choice has a lock-step
    /// form ([`crate::lanes`]), the scalar engine for the rest; the same results (the default: the
    /// byte-identity tests of `fdi/tests/lanes.rs` prove it, and it is faster, docs/numerics.md).
    #[default]
    Lanes,
}

/// The engine that ran a study, as `summary.json` and `shard.json` record it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EngineInfo {
    /// `scalar` or `lanes`.
    pub name: Engine,
    /// Runs per lock-step group (1 for the scalar engine).
    pub lane_width: u32,
    /// The lanes engine's instruction set found at run time ([`crate::lanes::instruction_set`]);
    /// absent for the scalar engine.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction_set: Option<String>,
}

impl EngineInfo {
    /// The record of `engine`.
    pub fn of(engine: Engine) -> EngineInfo {
        EngineInfo {
            name: engine,
            lane_width: match engine {
                Engine::Scalar => 1,
                Engine::Lanes => crate::lanes::WIDTH as u32,
            },
            instruction_set: (engine == Engine::Lanes)
                .then(|| crate::lanes::instruction_set().to_string()),
        }
    }
}

/// How a lanes study's groups ran: in lock-step, or (no lock-step form, or a group that left
/// lock-step) through the scalar engine.
#[derive(Debug, Default)]
struct LaneStats {
    grouped: std::sync::atomic::AtomicU64,
    scalar: std::sync::atomic::AtomicU64,
    /// Groups in lock-step whose plants stepped in lock-step too
    /// ([`crate::lanes::LaneSource::plants_in_lock_step`]).
    plants: std::sync::atomic::AtomicU64,
}

/// The defaults a study applies to its scenario before resolving it — the command's and the
/// Python binding's (`fdi.montecarlo`) one rule: a study's calibrated thresholds answer "at a
/// false-alarm rate per run I can live with", so the calibration target is per run unless the
/// scenario names one (the choice is then in the summary's scenario document). A `tests` that is
/// not a table cannot take the key; resolving reports it with its line.
pub fn study_defaults(sc: &mut crate::scenario::Scenario) {
    if sc.get("tests.calibration_target").is_none() {
        sc.set(
            "tests.calibration_target",
            toml::Value::String("per_run".into()),
        )
        .ok();
    }
}

/// Parses `I/N` (0 ≤ I < N).
pub fn parse_shard(s: &str) -> Result<(u64, u64), AppError> {
    let bad = || {
        AppError::Usage(format!(
            "--shard: expected I/N with 0 ≤ I < N (e.g. 0/4), got `{s}`"
        ))
    };
    let (a, b) = s.split_once('/').ok_or_else(bad)?;
    let i: u64 = a.trim().parse().map_err(|_| bad())?;
    let n: u64 = b.trim().parse().map_err(|_| bad())?;
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// What identifies a study (equal in every shard of it), stored in `shard.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyMeta {
    /// fdi's version.
    pub fdi_version: String,
    /// The scenario document.
    pub scenario: serde_json::Value,
    /// SHA-256 (lower-case hex) of the scenario document's canonical JSON ([`scenario_sha256`]).
    pub scenario_sha256: String,
    /// Which plug-ins ran.
    pub plugins: PluginsUsed,
    /// Runs per kind and point.
    pub runs: u64,
    /// Master seed.
    pub seed: u64,
    /// Values of the swept keys, per point.
    pub point_values: Vec<Vec<f64>>,
    /// Calibrated region of each test, per point.
    pub thresholds: Vec<BTreeMap<String, Option<Region>>>,
    /// The engine (absent in shards written before issue 13, and for a merge of shards that ran
    /// different engines).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<EngineInfo>,
}

/// `shard.json`: a shard's place in its study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// Always [`SHARD_FORMAT`].
    pub format: String,
    /// Layout version.
    pub schema_version: u32,
    /// This shard: index and count (`[0, 1]` for an unsharded or merged study).
    pub shard: [u64; 2],
    /// The columns of `runs.csv`.
    pub layout: Layout,
    /// The study.
    pub meta: StudyMeta,
}

/// The format tag of `shard.json`.
pub const SHARD_FORMAT: &str = "fdi-montecarlo-shard";

/// SHA-256 (lower-case hex) of the canonical JSON of a scenario document: compact, the keys of
/// every object sorted, strings and numbers as serde_json writes them (floats round-trip).
pub fn scenario_sha256(doc: &serde_json::Value) -> String {
    let mut text = String::new();
    canonical_json(doc, &mut text);
    format!("{:x}", Sha256::digest(text.as_bytes()))
}

fn canonical_json(v: &serde_json::Value, out: &mut String) {
    use serde_json::Value;
    match v {
        Value::Object(m) => {
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String(k.clone()).to_string());
                out.push(':');
                canonical_json(&m[k], out);
            }
            out.push('}');
        }
        Value::Array(a) => {
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                canonical_json(x, out);
            }
            out.push(']');
        }
        other => out.push_str(&other.to_string()),
    }
}

/// Everything a shard computed: the rows and what is needed to summarise them.
#[derive(Clone, Debug)]
pub struct Study {
    /// Column layout.
    pub layout: Layout,
    /// Rows sorted by (point, run, kind).
    pub rows: Vec<RunRow>,
    /// The study's identity.
    pub meta: StudyMeta,
    /// This shard (index, count).
    pub shard: (u64, u64),
    /// Groups of runs the lanes engine ran in lock-step and through the scalar engine, and of the
    /// former those whose plants stepped in lock-step too (all 0 for the scalar engine, and for a
    /// study read back or merged); not written.
    pub lane_groups: [u64; 3],
}

/// The sweep points of an experiment: (values of the swept keys, the experiment at that point).
pub fn points(reg: &Registry, exp: &Experiment) -> Result<Vec<(Vec<f64>, Experiment)>, AppError> {
    let Some(sw) = exp.file.sweep.clone() else {
        return Ok(vec![(Vec::new(), clone_experiment(reg, exp)?)]);
    };
    let mut out = Vec::new();
    for &v in &sw.values {
        let e1 = exp.with_key(reg, &sw.key, v)?;
        match &sw.key2 {
            None => out.push((vec![v], e1)),
            Some(k2) => {
                for &v2 in &sw.values2 {
                    out.push((vec![v, v2], e1.with_key(reg, k2, v2)?));
                }
            }
        }
    }
    Ok(out)
}

fn clone_experiment(reg: &Registry, exp: &Experiment) -> Result<Experiment, AppError> {
    Experiment::resolve(
        reg,
        &exp.scenario,
        crate::experiment::Overrides {
            seed: Some(exp.seed),
            ..Default::default()
        },
    )
}

struct PointResult {
    layout: Layout,
    rows: Vec<RunRow>,
    thresholds: BTreeMap<String, Option<Region>>,
    lane_groups: [u64; 3],
}

/// What every run of a study point shares (the scalar and the lanes engine build each run's
/// observers and row from it, so both produce the same rows).
struct PointCtx<'a> {
    exp: &'a Experiment,
    point: usize,
    n: usize,
    dt: f64,
    steps: u64,
    kf: u64,
    monitor: u64,
    before: (u64, u64),
    after: (u64, u64),
    n_params: usize,
    n_model: usize,
    n_phys: usize,
    whiten: Option<usize>,
    seen: crate::report::diagnostics::Seen,
    ref_start: u64,
    twins: &'a [crate::observe::Twin],
    control: &'a Control,
}

/// A run's map from θ (f64 values) to its physical parameters.
type PhysicalOf<'a> = dyn Fn(&[f64]) -> Result<Vec<f64>, fdi_traits::FdiError> + 'a;

/// The observers of one run.
struct RunObs<'a> {
    i: u64,
    kind: RunKind,
    tracker: DetectionTracker,
    means: WindowMeans,
    scores: ScoreTracker,
    ctl: crate::api::ControlObserver<'a>,
    keeper: Option<ResidualKeeper>,
}

impl<'a> PointCtx<'a> {
    fn start(&self, i: u64, kind: RunKind) -> RunObs<'a> {
        let (exp, kf, steps, monitor) = (self.exp, self.kf, self.steps, self.monitor);
        let fault = (kind == RunKind::Fault)
            .then_some(kf)
            .filter(|&k| k < steps);
        let (from, to) = match kind {
            RunKind::Fault => (kf.max(monitor), kf.saturating_add(exp.horizon)),
            _ => (monitor, steps),
        };
        RunObs {
            i,
            kind,
            tracker: DetectionTracker::new(monitor, fault, exp.horizon, self.twins.to_vec()),
            means: WindowMeans::new(self.before, self.after, self.n_params, self.n_model),
            scores: ScoreTracker::new(from, to, self.n),
            ctl: self.control.observer(),
            // Null runs: the residual diagnostics of the monitored part (flags per check).
            keeper: (kind == RunKind::Null).then(|| {
                ResidualKeeper::new(self.ref_start, monitor, steps, self.whiten.unwrap_or(0))
            }),
        }
    }
}

/// A run's observers as one: each sample calls them in this order through static calls (one
/// virtual call per run sample instead of one per observer).
impl Observer for RunObs<'_> {
    /// Of the five, the detection and score trackers read decisions: a fault run's up to the end
    /// of its detection horizon, a null run's to its end.
    fn decisions_until(&self) -> u64 {
        self.tracker
            .decisions_until()
            .max(self.scores.decisions_until())
            .max(self.means.decisions_until())
            .max(self.ctl.decisions_until())
            .max(self.keeper.as_ref().map_or(0, |k| k.decisions_until()))
    }

    /// Of the five, only the window means read θ̂ and the model parameters (in their windows); the
    /// others are asked too, so that one that starts reading them cannot be missed.
    fn estimates_from(&self, k: u64) -> u64 {
        self.tracker
            .estimates_from(k)
            .min(self.means.estimates_from(k))
            .min(self.scores.estimates_from(k))
            .min(self.ctl.estimates_from(k))
            .min(
                self.keeper
                    .as_ref()
                    .map_or(u64::MAX, |o| o.estimates_from(k)),
            )
    }

    #[inline]
    fn on_step(&mut self, s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        self.tracker.on_step(s, v)?;
        self.means.on_step(s, v)?;
        self.scores.on_step(s, v)?;
        self.ctl.on_step(s, v)?;
        if let Some(k) = self.keeper.as_mut() {
            k.on_step(s, v)?;
        }
        Ok(())
    }
}

impl RunObs<'_> {
    /// The run's row; `physical_of` maps a θ (f64 values) through the run's structure.
    fn finish(self, ctx: &PointCtx<'_>, physical_of: &PhysicalOf<'_>, overflows: u64) -> RunRow {
        let (dt, whiten, n_model, n_phys) = (ctx.dt, ctx.whiten, ctx.n_model, ctx.n_phys);
        let diagnostics = self
            .keeper
            .map(|k| {
                let d = crate::report::diagnostics::residual_diagnostics(&k, &ctx.seen, dt);
                let seen = if whiten.is_some() { d.whitened } else { d.raw };
                seen.as_ref().map(DiagnosticFlags::of).unwrap_or_default()
            })
            .unwrap_or_default();
        let delay = |o: &fdi_tests::metrics::RunOutcome| match o.detection_delay {
            Some(d) => d as f64 * dt,
            None => f64::NAN,
        };
        let tests = self
            .tracker
            .finish()
            .iter()
            .zip(&self.scores.max)
            .map(|(o, &max_score)| TestRow {
                first_alarm_s: delay(&o.nominal),
                false_alarms: o.nominal.false_alarms,
                samples: o.nominal.trials,
                max_score,
                first_alarm_s_cal: o.calibrated.as_ref().map(delay).unwrap_or(f64::NAN),
                false_alarms_cal: o.calibrated.map(|c| c.false_alarms),
            })
            .collect();
        let means = &self.means;
        let model = |w: usize| {
            means
                .model_mean(w)
                .unwrap_or_else(|| vec![f64::NAN; n_model])
        };
        let phys = |w: usize| -> Vec<f64> {
            means
                .theta_mean(w)
                .and_then(|th| physical_of(&th).ok())
                .unwrap_or_else(|| vec![f64::NAN; n_phys])
        };
        RunRow {
            point: ctx.point,
            run: self.i,
            kind: self.kind,
            tests,
            model_before: model(0),
            model_after: model(1),
            physical_before: phys(0),
            physical_after: phys(1),
            diagnostics,
            overflows,
        }
    }
}

/// Runs `group` (at most [`crate::lanes::WIDTH`] runs) in lock-step; `None` when the model choice
/// has no lock-step form or the group left lock-step (the caller reruns it scalar, which
/// reproduces the scalar engine's rows or its error, with the run index). With the rows: whether
/// the plants stepped in lock-step too.
fn lane_group(
    ctx: &PointCtx<'_>,
    bank: &[crate::engine::BankEntry],
    group: &[(u64, RunKind)],
) -> Result<Option<(Vec<RunRow>, bool)>, AppError> {
    let exp = ctx.exp;
    if ctx.control.check().is_err() {
        return Ok(None);
    }
    let Ok(Some(mut det)) = exp.factory.make_group(bank) else {
        return Ok(None);
    };
    let mut srcs = Vec::with_capacity(group.len());
    for &(i, kind) in group {
        match SimSource::new(exp, i, kind) {
            Ok(s) => srcs.push(s),
            Err(_) => return Ok(None),
        }
    }
    let mut src = SimSource::into_lanes(srcs);
    let plants = src.plants_in_lock_step();
    let mut runs: Vec<RunObs<'_>> = group.iter().map(|&(i, kind)| ctx.start(i, kind)).collect();
    {
        let mut obs: Vec<Vec<&mut dyn Observer>> = runs
            .iter_mut()
            .map(|r| vec![r as &mut dyn Observer])
            .collect();
        if det.run(&mut *src, ctx.steps, &mut obs).is_err() {
            return Ok(None);
        }
    }
    let det = &*det;
    Ok(Some((
        runs.into_iter()
            .enumerate()
            .map(|(l, r)| r.finish(ctx, &|th| det.physical_of(l, th), det.counters(l).overflows))
            .collect(),
        plants,
    )))
}

fn simulate_point(
    exp: &Experiment,
    point: usize,
    opts: &StudyOptions,
    bar: &indicatif::ProgressBar,
    control: &Control,
) -> Result<PointResult, AppError> {
    let n = exp.tests.len();
    let cal = calibrate_with(
        exp,
        &Progress::new(true),
        control,
        opts.engine == Engine::Lanes,
    )?;
    let (bank, twins) = bank_with_calibration(exp, cal.as_deref());
    let names: Vec<String> = exp.factory.make(&bank)?.test_names()[..n].to_vec();
    let info = exp.info().clone();
    let dt = exp.dt;
    let steps = exp.steps;
    let kf = exp.fault_sample.unwrap_or(steps);
    let monitor = exp.monitor_start;
    let win = exp.estimate_window;
    let before_end = kf.min(steps);
    let before = (before_end.saturating_sub(win), before_end);
    let after = (steps.saturating_sub(win), steps);
    let (shard, shards) = opts.shard;
    let indices: Vec<(u64, RunKind)> = (0..opts.runs)
        .filter(|i| i % shards == shard)
        .flat_map(|i| [(i, RunKind::Fault), (i, RunKind::Null)])
        .collect();
    let n_model = info.model_names.len();
    let n_phys = info.physical_names.len();
    let n_params = exp.n_params();
    let whiten = exp.file.tests.whiten.as_ref().map(|w| w.max_order);
    let seen = crate::report::diagnostics::Seen::of(exp);
    let ref_start = match exp.reference {
        fdi_tests::Reference::Window { start, .. } => start,
        fdi_tests::Reference::Known { .. } => monitor,
    };
    let lane_stats = LaneStats::default();
    let ctx = PointCtx {
        exp,
        point,
        n,
        dt,
        steps,
        kf,
        monitor,
        before,
        after,
        n_params,
        n_model,
        n_phys,
        whiten,
        seen,
        ref_start,
        twins: &twins,
        control,
    };
    let scalar_run = |&(i, kind): &(u64, RunKind)| -> Result<RunRow, AppError> {
        let go = || -> Result<RunRow, AppError> {
            control.check()?;
            let mut det = exp.factory.make(&bank)?;
            let mut src = SimSource::new(exp, i, kind)?;
            let mut run = ctx.start(i, kind);
            det.run(&mut src, steps, &mut [&mut run])?;
            let row = run.finish(&ctx, &|th| det.physical_of(th), det.counters().overflows);
            bar.inc(1);
            Ok(row)
        };
        go().map_err(|e| exp.blame_numerics(e).in_run(i, kind, exp.seed))
    };
    let mut rows: Vec<RunRow> = match opts.engine {
        Engine::Scalar => indices
            .par_iter()
            .map(scalar_run)
            .collect::<Result<_, _>>()?,
        Engine::Lanes => {
            // Fault runs and null runs go in groups of their own: a fault run's tests stop at the
            // end of its detection horizon (`Observer::decisions_until`), which a group can use
            // only when every lane is a fault run. The rows are sorted below.
            let (faults, nulls): (Vec<_>, Vec<_>) = indices
                .iter()
                .partition(|(_, kind)| *kind == RunKind::Fault);
            let groups: Vec<Vec<RunRow>> = faults
                .par_chunks(crate::lanes::WIDTH)
                .chain(nulls.par_chunks(crate::lanes::WIDTH))
                .map(|group| -> Result<Vec<RunRow>, AppError> {
                    if let Some((rows, plants)) = lane_group(&ctx, &bank, group)? {
                        lane_stats
                            .grouped
                            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        lane_stats
                            .plants
                            .fetch_add(plants as u64, std::sync::atomic::Ordering::Relaxed);
                        for _ in &rows {
                            bar.inc(1);
                        }
                        return Ok(rows);
                    }
                    lane_stats
                        .scalar
                        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    group.iter().map(scalar_run).collect()
                })
                .collect::<Result<_, _>>()?;
            groups.into_iter().flatten().collect()
        }
    };
    rows.sort_by_key(|r| r.key());
    let thresholds = names
        .iter()
        .enumerate()
        .map(|(i, name)| (name.clone(), cal.as_ref().map(|c| Region::from(c[i]))))
        .collect();
    let keys = exp
        .file
        .sweep
        .as_ref()
        .map(|s| {
            let mut k = vec![s.key.clone()];
            k.extend(s.key2.clone());
            k
        })
        .unwrap_or_default();
    Ok(PointResult {
        layout: Layout {
            keys,
            tests: names,
            model: info.model_names.iter().map(|s| s.to_string()).collect(),
            physical: info.physical_names.iter().map(|s| s.to_string()).collect(),
        },
        rows,
        thresholds,
        lane_groups: [
            lane_stats.grouped.into_inner(),
            lane_stats.scalar.into_inner(),
            lane_stats.plants.into_inner(),
        ],
    })
}

/// Runs the study (this shard) and returns it, without writing.
pub fn simulate(reg: &Registry, exp: &Experiment, opts: &StudyOptions) -> Result<Study, AppError> {
    simulate_with(reg, exp, opts, &Control::new())
}

/// [`simulate`] that `control` can cancel (checked at the start of every run and every
/// [`crate::api::CHECK_EVERY`] samples in it) and that counts its samples there.
pub fn simulate_with(
    reg: &Registry,
    exp: &Experiment,
    opts: &StudyOptions,
    control: &Control,
) -> Result<Study, AppError> {
    if opts.runs == 0 {
        return Err(AppError::Usage("--runs must be ≥ 1".into()));
    }
    if opts.threads == Some(0) {
        return Err(AppError::Usage("--threads must be ≥ 1".into()));
    }
    let pts = points(reg, exp)?;
    let (shard, shards) = opts.shard;
    let mine = (0..opts.runs).filter(|i| i % shards == shard).count() as u64;
    let bar = opts.progress.bar(2 * mine * pts.len() as u64, "montecarlo");
    let work = || -> Result<Study, AppError> {
        let scenario = scenario_json(exp);
        let mut layout: Option<Layout> = None;
        let mut rows = Vec::new();
        let mut thresholds = Vec::new();
        let mut point_values = Vec::new();
        let mut lane_groups = [0, 0, 0];
        for (p, (values, pexp)) in pts.iter().enumerate() {
            control.check()?;
            let r = simulate_point(pexp, p, opts, &bar, control)?;
            match &layout {
                None => layout = Some(r.layout.clone()),
                Some(l) if *l != r.layout => {
                    return Err(AppError::Usage(
                        "sweep points produce different column layouts (a swept key changes the structure or the tests)".into(),
                    ));
                }
                Some(_) => {}
            }
            rows.extend(r.rows);
            thresholds.push(r.thresholds);
            lane_groups[0] += r.lane_groups[0];
            lane_groups[1] += r.lane_groups[1];
            lane_groups[2] += r.lane_groups[2];
            point_values.push(values.clone());
        }
        bar.finish_and_clear();
        let layout = layout.ok_or_else(|| AppError::Internal("a study without points".into()))?;
        Ok(Study {
            layout,
            rows,
            meta: StudyMeta {
                fdi_version: env!("CARGO_PKG_VERSION").to_string(),
                scenario_sha256: scenario_sha256(&scenario),
                scenario,
                plugins: plugins_used(exp),
                runs: opts.runs,
                seed: exp.seed,
                point_values,
                thresholds,
                engine: Some(EngineInfo::of(opts.engine)),
            },
            shard: opts.shard,
            lane_groups,
        })
    };
    match opts.threads {
        Some(k) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(k)
                .build()
                .map_err(|e| AppError::Usage(format!("--threads {k}: {e}")))?;
            pool.install(work)
        }
        None => work(),
    }
}

fn sweep_table(layout: &Layout, s: &StudySummary) -> String {
    let mut out = String::from("point");
    for k in &layout.keys {
        write!(out, ",{k}").ok();
    }
    for t in &layout.tests {
        for th in ["nominal", "calibrated"] {
            write!(
                out,
                ",{t}_{th}_detection_rate,{t}_{th}_p_false_alarm_per_run,{t}_{th}_false_alarm_rate,{t}_{th}_delay_median_s"
            )
            .ok();
        }
    }
    out.push('\n');
    let f = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_else(|| "NaN".into());
    for (p, pt) in s.points.iter().enumerate() {
        write!(out, "{p}").ok();
        for v in &pt.values {
            write!(out, ",{v}").ok();
        }
        for t in &layout.tests {
            let ts = &pt.tests[t];
            for x in [Some(&ts.nominal), ts.calibrated.as_ref()] {
                match x {
                    Some(x) => write!(
                        out,
                        ",{},{},{},{}",
                        f(x.detection_rate),
                        f(x.p_false_alarm_per_run),
                        f(Some(x.false_alarm_rate.0).filter(|v| v.is_finite())),
                        f(x.delay_median_s)
                    )
                    .ok(),
                    None => write!(out, ",NaN,NaN,NaN,NaN").ok(),
                };
            }
        }
        out.push('\n');
    }
    out
}

/// Writes a study into `out` atomically: runs.csv, summary.json, shard.json (for `merge`),
/// sweep.csv (with a sweep) and the figures, as one output set ([`crate::output::Staged`]: files
/// of an earlier set in `out` are removed; `force` writes into a non-empty `out` that holds no fdi
/// outputs). Returns the summary.
pub fn write(study: &Study, out: &Path, force: bool) -> Result<StudySummary, AppError> {
    let cols = Columns::of(&study.layout, study.meta.point_values.len(), &study.rows)?;
    let staged = Staged::new(out, force)?;
    let runs = staged.path("runs.csv");
    let file = std::fs::File::create(&runs).map_err(|e| AppError::io(&runs, e))?;
    let w = rows::write_csv(
        std::io::BufWriter::new(file),
        &study.layout,
        &study.meta.point_values,
        &study.rows,
    )
    .map_err(|e| AppError::Internal(format!("runs.csv: {e}")))?;
    w.into_inner()
        .map_err(|e| AppError::io(&runs, e.into_error()))?;
    let shard = ShardFile {
        format: SHARD_FORMAT.into(),
        schema_version: summary::STUDY_SCHEMA_VERSION,
        shard: [study.shard.0, study.shard.1],
        layout: study.layout.clone(),
        meta: study.meta.clone(),
    };
    let s = write_rest(&staged, &shard, &cols)?;
    staged.commit()?;
    Ok(s)
}

/// Everything of a study's output set but runs.csv, from its columns.
fn write_rest(
    staged: &Staged,
    shard: &ShardFile,
    cols: &Columns,
) -> Result<StudySummary, AppError> {
    let s = summary::summary_of(&shard.meta, &shard.layout, cols)?;
    staged.write_json("summary.json", &s)?;
    staged.write_json("shard.json", shard)?;
    if !shard.layout.keys.is_empty() {
        staged.write("sweep.csv", sweep_table(&shard.layout, &s).as_bytes())?;
    }
    figures::figures(&staged.path(""), &shard.layout, cols, &s)?;
    Ok(s)
}

/// `fdi merge`: combines the shards in `dirs` ([`merge_rows`]) and writes the merged study into
/// `out` as one output set — exactly the files an unsharded run writes — streaming: the rows go
/// from the shards' runs.csv into the merged runs.csv and into the summary's columns
/// ([`Columns`]), so memory holds the columns (about 50 bytes per run and test), not the rows.
/// Returns the summary and the number of rows.
pub fn merge_into(
    dirs: &[PathBuf],
    allow_mixed_versions: bool,
    out: &Path,
    force: bool,
) -> Result<(StudySummary, u64), AppError> {
    // Check the shards before anything is staged. The merged study has the columns and sweep
    // points of every shard (merge_rows refuses any that differ), so the first one's open the
    // outputs.
    let mut first = None;
    for d in dirs {
        let f = read_shard_file(d)?;
        first.get_or_insert(f);
    }
    let first =
        first.ok_or_else(|| AppError::Usage("merge needs at least one directory".into()))?;
    let staged = Staged::new(out, force)?;
    let runs = staged.path("runs.csv");
    let csv_err = |e: csv::Error| AppError::Internal(format!("{}: {e}", runs.display()));
    let file = std::fs::File::create(&runs).map_err(|e| AppError::io(&runs, e))?;
    let mut writer = rows::RowWriter::new(
        std::io::BufWriter::new(file),
        &first.layout,
        &first.meta.point_values,
    )
    .map_err(csv_err)?;
    let mut cols = Columns::new(&first.layout, first.meta.point_values.len());
    let (merged, n) = merge_rows(dirs, allow_mixed_versions, |row| {
        writer.write(&row).map_err(csv_err)?;
        cols.push(&row)
    })?;
    writer
        .finish()
        .map_err(csv_err)?
        .into_inner()
        .map_err(|e| AppError::io(&runs, e.into_error()))?;
    let s = write_rest(&staged, &merged, &cols)?;
    staged.commit()?;
    Ok((s, n))
}

/// Reads a study directory written by [`write`].
pub fn read(dir: &Path) -> Result<Study, AppError> {
    let shard = read_shard_file(dir)?;
    let runs = dir.join("runs.csv");
    let file =
        std::fs::File::open(&runs).map_err(|e| input_error(&runs, format!("cannot read: {e}")))?;
    let rows = rows::read_csv(
        std::io::BufReader::new(file),
        &shard.layout,
        &runs.display().to_string(),
    )?;
    Ok(Study {
        layout: shard.layout,
        rows,
        meta: shard.meta,
        shard: (shard.shard[0], shard.shard[1]),
        lane_groups: [0, 0, 0],
    })
}

fn input_error(p: &Path, message: String) -> AppError {
    AppError::Input {
        file: p.display().to_string(),
        message,
    }
}

/// Reads and checks `dir/shard.json` (format, version, scenario hash); not the rows.
fn read_shard_file(dir: &Path) -> Result<ShardFile, AppError> {
    let sj = dir.join("shard.json");
    let text =
        std::fs::read_to_string(&sj).map_err(|e| input_error(&sj, format!("cannot read: {e}")))?;
    let shard: ShardFile = serde_json::from_str(&text).map_err(|e| {
        input_error(
            &sj,
            format!("not an fdi montecarlo shard of this version ({e})"),
        )
    })?;
    if shard.format != SHARD_FORMAT || shard.schema_version != summary::STUDY_SCHEMA_VERSION {
        return Err(input_error(
            &sj,
            format!(
                "format `{}` version {} is not `{SHARD_FORMAT}` version {}",
                shard.format,
                shard.schema_version,
                summary::STUDY_SCHEMA_VERSION
            ),
        ));
    }
    let hash = scenario_sha256(&shard.meta.scenario);
    if hash != shard.meta.scenario_sha256 {
        return Err(input_error(
            &sj,
            format!(
                "`scenario_sha256` is {} but the scenario in the file hashes to {hash} (was shard.json edited?)",
                shard.meta.scenario_sha256
            ),
        ));
    }
    Ok(shard)
}

/// The run indices shard `index` of `count` owns in a study of `runs` runs per kind and point,
/// written for a message: `1, 4, 7, …, 28` (all of them when there are at most four).
fn run_list(index: u64, count: u64, runs: u64) -> String {
    let mine: Vec<u64> = (index..runs).step_by(count as usize).collect();
    match mine.len() {
        0 => "no runs".into(),
        1 => format!("run {}", mine[0]),
        n if n <= 4 => format!(
            "runs {}",
            mine.iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        n => format!(
            "runs {}, {}, {}, …, {}",
            mine[0],
            mine[1],
            mine[2],
            mine[n - 1]
        ),
    }
}

/// The dotted keys where two scenario documents differ, as `key: a vs b` (`unset` for a missing
/// key), at most `limit` of them.
fn scenario_diff(a: &serde_json::Value, b: &serde_json::Value, limit: usize) -> Vec<String> {
    fn walk(a: &serde_json::Value, b: &serde_json::Value, path: &str, out: &mut Vec<String>) {
        use serde_json::Value;
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(u, v, &p, out),
                        (Some(u), None) => out.push(format!("{p}: {u} vs unset")),
                        (None, Some(v)) => out.push(format!("{p}: unset vs {v}")),
                        (None, None) => {}
                    }
                }
            }
            _ if a != b => out.push(format!("{path}: {a} vs {b}")),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(a, b, "", &mut out);
    if out.len() > limit {
        out.truncate(limit);
        out.push("…".into());
    }
    out
}

/// What differs between the study of a shard (`a`) and that of the reference shard (`b`), each as
/// `what: a's vs b's`. Empty when they are one study (the fdi version is compared only when
/// `versions`; the calibrated thresholds only when nothing they follow from differs).
fn differences(a: &ShardFile, b: &ShardFile, versions: bool) -> Vec<String> {
    let (x, y) = (&a.meta, &b.meta);
    let mut out = Vec::new();
    if x.scenario_sha256 != y.scenario_sha256 || x.scenario != y.scenario {
        let short = |h: &str| h.chars().take(12).collect::<String>();
        out.push(format!(
            "scenario SHA-256 {}… vs {}… ({})",
            short(&x.scenario_sha256),
            short(&y.scenario_sha256),
            scenario_diff(&x.scenario, &y.scenario, 3).join(", ")
        ));
    }
    if x.seed != y.seed {
        out.push(format!("seed {} vs {}", x.seed, y.seed));
    }
    if x.runs != y.runs {
        out.push(format!("run count (--runs) {} vs {}", x.runs, y.runs));
    }
    if versions && x.fdi_version != y.fdi_version {
        out.push(format!(
            "fdi version {} vs {}",
            x.fdi_version, y.fdi_version
        ));
    }
    if x.plugins != y.plugins {
        out.push("plug-ins differ".into());
    }
    if x.point_values != y.point_values {
        out.push(format!(
            "sweep points {:?} vs {:?}",
            x.point_values, y.point_values
        ));
    } else if out.is_empty() && x.thresholds != y.thresholds {
        // Thresholds follow from the scenario, seed and version: named only when those agree.
        let region = |r: Option<&Option<Region>>| {
            r.map(|r| serde_json::to_string(r).unwrap_or_default())
                .unwrap_or_else(|| "none".into())
        };
        let (p, t) = x
            .thresholds
            .iter()
            .zip(&y.thresholds)
            .enumerate()
            .find_map(|(p, (tx, ty))| {
                tx.keys()
                    .chain(ty.keys())
                    .find(|k| tx.get(*k) != ty.get(*k))
                    .map(|k| (p, k.clone()))
            })
            .unwrap_or_default();
        out.push(format!(
            "calibrated thresholds (point {p}, test {t}: {} vs {})",
            region(x.thresholds.get(p).and_then(|m| m.get(&t))),
            region(y.thresholds.get(p).and_then(|m| m.get(&t)))
        ));
    }
    if a.layout != b.layout {
        out.push("the columns of runs.csv".into());
    }
    out
}

/// Combines shards into exactly the study an unsharded run writes.
///
/// The shards must be of one study (same scenario, seed, run count, sweep, thresholds and fdi
/// version; mixed versions only with `allow_mixed_versions`), all made with the same shard count
/// N, each index once and none missing (a shard that owns no runs may be left out). The merged
/// study is shard `[0, 1]`; with mixed versions its `fdi_version` lists them (`0.1.0, 0.2.0`).
/// This holds the merged rows in memory; [`merge_rows`] streams them.
pub fn merge(dirs: &[PathBuf], allow_mixed_versions: bool) -> Result<Study, AppError> {
    let mut rows = Vec::new();
    let (shard, _) = merge_rows(dirs, allow_mixed_versions, |r| {
        rows.push(r);
        Ok(())
    })?;
    Ok(Study {
        layout: shard.layout,
        rows,
        meta: shard.meta,
        shard: (0, 1),
        lane_groups: [0, 0, 0],
    })
}

/// Checks the shards' `shard.json` files (one study, one shard count, each index once, none
/// missing), then streams the rows of their `runs.csv` files in study order — a k-way merge of
/// the per-shard files, which are sorted by (point, run, kind) — into `sink`, checking that every
/// row belongs to its shard, that each file is sorted and that no run appears twice. Memory holds
/// one row per shard. Returns the merged study's `shard.json` (shard `[0, 1]`) and the row count.
pub fn merge_rows(
    dirs: &[PathBuf],
    allow_mixed_versions: bool,
    mut sink: impl FnMut(RunRow) -> Result<(), AppError>,
) -> Result<(ShardFile, u64), AppError> {
    let all = || {
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let bad = |d: &Path, message: String| AppError::Input {
        file: d.display().to_string(),
        message,
    };
    if dirs.is_empty() {
        return Err(AppError::Usage("merge needs at least one directory".into()));
    }
    let shards: Vec<(&Path, ShardFile)> = dirs
        .iter()
        .map(|d| read_shard_file(d).map(|s| (d.as_path(), s)))
        .collect::<Result<_, _>>()?;
    let (first, reference) = &shards[0];
    // One study.
    for (d, s) in &shards[1..] {
        if !allow_mixed_versions && s.meta.fdi_version != reference.meta.fdi_version {
            return Err(bad(
                d,
                format!(
                    "made by fdi {}, {} by fdi {}: shards of different versions need not compute the same runs (--allow-mixed-versions merges them anyway)",
                    s.meta.fdi_version,
                    first.display(),
                    reference.meta.fdi_version
                ),
            ));
        }
        let diff = differences(s, reference, false);
        if !diff.is_empty() {
            return Err(bad(
                d,
                format!(
                    "belongs to a different study than {} (this shard's vs that one's): {}",
                    first.display(),
                    diff.join("; ")
                ),
            ));
        }
    }
    // One shard count: the most common one (the first shard's on a tie).
    let mut counts: Vec<(u64, usize)> = Vec::new();
    for (_, s) in &shards {
        match counts.iter_mut().find(|(n, _)| *n == s.shard[1]) {
            Some((_, k)) => *k += 1,
            None => counts.push((s.shard[1], 1)),
        }
    }
    let n = counts
        .iter()
        .fold(counts[0], |best, &c| if c.1 > best.1 { c } else { best })
        .0;
    for (d, s) in &shards {
        if s.shard[1] != n {
            return Err(bad(
                d,
                format!(
                    "made with --shard {}/{}, the others with /{n}",
                    s.shard[0], s.shard[1]
                ),
            ));
        }
    }
    // Each index once, none missing.
    let runs = reference.meta.runs;
    let points = reference.meta.point_values.len();
    let mut seen: BTreeMap<u64, &Path> = BTreeMap::new();
    for (d, s) in &shards {
        let i = s.shard[0];
        if let Some(other) = seen.insert(i, d) {
            return Err(bad(
                d,
                format!(
                    "duplicate shard: this is shard {i} of {n} ({}), and so is {}",
                    run_list(i, n, runs),
                    other.display()
                ),
            ));
        }
    }
    let missing: Vec<String> = (0..n.min(runs))
        .filter(|i| !seen.contains_key(i))
        .map(|i| format!("shard {i} of {n} ({}) is missing", run_list(i, n, runs)))
        .collect();
    if !missing.is_empty() {
        return Err(AppError::Input {
            file: all(),
            message: missing.join("; "),
        });
    }
    let mut versions: Vec<&str> = shards
        .iter()
        .map(|(_, s)| s.meta.fdi_version.as_str())
        .collect();
    versions.sort_unstable();
    versions.dedup();
    let mut merged = reference.clone();
    merged.meta.fdi_version = versions.join(", ");
    // The engine: the shards' one engine; none recorded when they ran different ones.
    if shards
        .iter()
        .any(|(_, s)| s.meta.engine != reference.meta.engine)
    {
        merged.meta.engine = None;
    }
    merged.shard = [0, 1];
    // Stream the rows: a k-way merge by (point, run, kind).
    let files: Vec<PathBuf> = shards.iter().map(|(d, _)| d.join("runs.csv")).collect();
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    let mut readers = Vec::with_capacity(shards.len());
    for (k, (_, s)) in shards.iter().enumerate() {
        let f = std::fs::File::open(&files[k])
            .map_err(|e| input_error(&files[k], format!("cannot read: {e}")))?;
        readers.push(rows::RowReader::new(
            std::io::BufReader::new(f),
            &s.layout,
            &names[k],
        )?);
    }
    type Key = (usize, u64, RunKind);
    let mut heads: Vec<Option<(u64, RunRow)>> = Vec::with_capacity(readers.len());
    let mut heap: std::collections::BinaryHeap<std::cmp::Reverse<(Key, usize)>> =
        std::collections::BinaryHeap::new();
    let mut counts = vec![0u64; readers.len()];
    let mut last: Vec<Option<Key>> = vec![None; readers.len()];
    // Reads shard k's next row, checks it belongs there and is in order, and queues it.
    let mut advance = |k: usize,
                       readers: &mut Vec<
        rows::RowReader<'_, std::io::BufReader<std::fs::File>>,
    >,
                       heads: &mut Vec<Option<(u64, RunRow)>>,
                       heap: &mut std::collections::BinaryHeap<std::cmp::Reverse<(Key, usize)>>|
     -> Result<(), AppError> {
        let next = readers[k].next_row()?;
        if let Some((line, r)) = &next {
            let i = shards[k].1.shard[0];
            let at = |m: String| AppError::Input {
                file: names[k].clone(),
                message: format!("line {line}: {m}"),
            };
            if r.run % n != i || r.run >= runs {
                return Err(at(format!(
                    "run {} is not in shard {i} of {n} (runs 0..{runs})",
                    r.run
                )));
            }
            if r.point >= points {
                return Err(at(format!(
                    "point {} is not a point of this study (it has {points})",
                    r.point
                )));
            }
            if last[k].is_some_and(|l| l >= r.key()) {
                return Err(at(format!(
                    "run {} ({}) of point {} is out of order or repeated (rows are written sorted by point, run, kind)",
                    r.run,
                    r.kind.name(),
                    r.point
                )));
            }
            last[k] = Some(r.key());
            counts[k] += 1;
            heap.push(std::cmp::Reverse((r.key(), k)));
        }
        heads[k] = next;
        Ok(())
    };
    for k in 0..readers.len() {
        heads.push(None);
        advance(k, &mut readers, &mut heads, &mut heap)?;
    }
    let mut previous: Option<Key> = None;
    let mut total = 0u64;
    while let Some(std::cmp::Reverse((key, k))) = heap.pop() {
        let Some((_, row)) = heads[k].take() else {
            return Err(AppError::Internal("merge: a queued row is gone".into()));
        };
        if previous == Some(key) {
            return Err(AppError::Input {
                file: all(),
                message: format!(
                    "run {} ({}) of point {} appears twice",
                    row.run,
                    row.kind.name(),
                    row.point
                ),
            });
        }
        previous = Some(key);
        total += 1;
        sink(row)?;
        advance(k, &mut readers, &mut heads, &mut heap)?;
    }
    for (k, (d, s)) in shards.iter().enumerate() {
        let i = s.shard[0];
        let owned = (i..runs).step_by(n as usize).count() as u64;
        let want = 2 * points as u64 * owned;
        if counts[k] != want {
            return Err(bad(
                d,
                format!(
                    "runs.csv holds {} rows, shard {i} of {n} has {want} (2 kinds × {points} points × {owned} runs)",
                    counts[k]
                ),
            ));
        }
    }
    let expected = 2 * runs * points as u64;
    if total != expected {
        return Err(AppError::Internal(format!(
            "merged {total} runs, the study has {expected}"
        )));
    }
    Ok((merged, total))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parsing() {
        assert_eq!(parse_shard("1/4").unwrap(), (1, 4));
        for bad in ["4/4", "x/2", "1", "1/0"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn scenario_hash_is_of_compact_sorted_json() {
        let doc = serde_json::json!({"b": 1, "a": {"d": "x", "c": [1.5, true]}});
        let text = r#"{"a":{"c":[1.5,true],"d":"x"},"b":1}"#;
        assert_eq!(
            scenario_sha256(&doc),
            format!("{:x}", Sha256::digest(text.as_bytes()))
        );
    }

    #[test]
    fn run_lists_are_short() {
        assert_eq!(run_list(1, 3, 30), "runs 1, 4, 7, …, 28");
        assert_eq!(run_list(1, 3, 8), "runs 1, 4, 7");
        assert_eq!(run_list(1, 3, 3), "run 1");
        assert_eq!(run_list(3, 4, 3), "no runs");
    }
}
