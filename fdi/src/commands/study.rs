//! `fdi estimate`, `fdi montecarlo` and `fdi merge`.

use std::path::{Path, PathBuf};

use crate::error::AppError;
use crate::experiment::{Experiment, Overrides};
use crate::montecarlo::{self, StudyOptions, StudySummary, parse_shard};
use crate::progress::Progress;
use crate::recorded::{self, NanPolicy, TimeBase};
use crate::registry::{Registry, Signal as Label, Signals};
use crate::run::{Input, run_experiment};
use crate::scenario::Scenario;

use super::tools::{finish_run, print};

/// Arguments of `fdi estimate`.
#[derive(Clone, Debug)]
pub struct EstimateArgs {
    /// CSV file.
    pub data: PathBuf,
    /// Input column.
    pub input: String,
    /// Output column.
    pub output: String,
    /// Excitation column (`--excitation`), if recorded.
    pub excitation: Option<String>,
    /// Sampling period.
    pub dt: Option<f64>,
    /// Time column.
    pub time: Option<String>,
    /// Settings file.
    pub config: Option<PathBuf>,
    /// Output directory.
    pub out: PathBuf,
    /// NaN policy.
    pub nan: NanPolicy,
    /// Quiet.
    pub quiet: bool,
    /// Write into a non-empty folder without fdi outputs.
    pub force: bool,
    /// `--fault-at` and `--calibrate-on`.
    pub marks: recorded::Marks,
}

/// `fdi estimate`: the structure, estimator and tests on recorded data.
pub fn estimate(reg: &Registry, a: &EstimateArgs) -> Result<(), AppError> {
    let mut inputs: Vec<&Path> = vec![&a.data];
    inputs.extend(a.config.as_deref());
    crate::output::preflight(&a.out, a.force, &inputs)?;
    let sc = a.config.as_deref().map(Scenario::load).transpose()?;
    let time = match (&a.time, a.dt) {
        (Some(c), _) => TimeBase::Column(c.clone()),
        (None, Some(dt)) => TimeBase::Dt(dt),
        (None, None) => return Err(AppError::Usage("give --dt or --time".into())),
    };
    let loaded = recorded::load(
        &a.data,
        &a.input,
        &a.output,
        a.excitation.as_deref(),
        &time,
        a.nan,
        2,
    )?;
    let dt_from = match &a.time {
        Some(c) => format!("the period of time column `{c}`"),
        None => "--dt".to_string(),
    };
    // The one set-up of recorded runs (the Python binding's too): no fault unless marked, no
    // calibration, the record long enough for the windows.
    let (exp, plan) = crate::api::estimate_experiment(
        reg,
        sc.as_ref(),
        loaded.data.dt,
        loaded.data.u.len(),
        &a.data.display().to_string(),
        &dt_from,
        &a.marks,
    )?;
    let missing = loaded.missing;
    let signals = Signals {
        input: Label::new(format!("input {}", a.input), "-"),
        output: Label::new(format!("output {}", a.output), "-"),
    };
    let outcome = run_experiment(
        &exp,
        Input::Recorded {
            data: loaded.data,
            signals,
            plan,
        },
        &a.out,
        Progress::new(a.quiet),
        a.force,
    )
    .map_err(|e| recorded_failure(e, &a.data))?;
    if !a.quiet && missing > 0 {
        print(&format!("{missing} samples marked missing (--nan skip)\n"))?;
    }
    finish_run(&outcome, a.quiet)
}

/// A numerical failure of the detector on recorded data is caused by the data (or by scales that do
/// not fit it): exit code 2 with the line of the sample it happened at (the header is line 1).
fn recorded_failure(e: AppError, data: &Path) -> AppError {
    use fdi_traits::FdiError as F;
    let step = match &e {
        AppError::Fdi(
            F::NonFinite { step, .. }
            | F::Diverged { step, .. }
            | F::NotPositiveDefinite { step, .. },
        ) => *step,
        _ => {
            return crate::api::excitation_needed(
                e,
                &data.display().to_string(),
                "give its column with --excitation COLUMN",
            );
        }
    };
    AppError::Input {
        file: data.display().to_string(),
        message: format!(
            "line {} (sample {step}): the estimator failed on the data: {e}; check the data there, or set the structure's y_scale and u_scale to the magnitudes of the output and input columns",
            step + 2
        ),
    }
}

/// `--threads`: 1 ..= 64 per core (rayon would try to start every thread asked for).
fn check_threads(threads: Option<usize>) -> Result<(), AppError> {
    if let Some(t) = threads {
        let max = 64 * std::thread::available_parallelism().map_or(1, |n| n.get());
        if t == 0 || t > max {
            return Err(AppError::Usage(format!(
                "--threads {t}: give 1 ..= {max} worker threads (64 per core at most), or leave it out for one per core"
            )));
        }
    }
    Ok(())
}

/// A study's experiment: the scenario with the study defaults, resolved with `seed`.
fn study_experiment(
    reg: &Registry,
    scenario: &Path,
    seed: Option<u64>,
) -> Result<Experiment, AppError> {
    let mut sc = Scenario::load(scenario)?;
    montecarlo::study_defaults(&mut sc);
    Experiment::resolve(
        reg,
        &sc,
        Overrides {
            seed,
            ..Overrides::default()
        },
    )
}

/// `fdi montecarlo`.
#[allow(clippy::too_many_arguments)]
pub fn montecarlo(
    reg: &Registry,
    scenario: &Path,
    runs: u64,
    seed: Option<u64>,
    threads: Option<usize>,
    shard: &str,
    out: &Path,
    quiet: bool,
    force: bool,
    engine: montecarlo::Engine,
) -> Result<(), AppError> {
    check_threads(threads)?;
    crate::output::preflight(out, force, &[scenario])?;
    let exp = study_experiment(reg, scenario, seed)?;
    crate::budget::check_study(&exp, runs, crate::budget::sweep_points(&exp), force)?;
    let opts = StudyOptions {
        runs,
        threads,
        shard: parse_shard(shard)?,
        progress: Progress::new(quiet),
        engine,
    };
    let t0 = std::time::Instant::now();
    let study = montecarlo::simulate(reg, &exp, &opts)?;
    let secs = t0.elapsed().as_secs_f64();
    let s = montecarlo::write(&study, out, force)?;
    warn(&s);
    if !quiet {
        print_study(&s)?;
        let engine = match engine {
            montecarlo::Engine::Scalar => "scalar engine".to_string(),
            montecarlo::Engine::Lanes => format!(
                "lanes engine, {} lanes: {} groups in lock-step ({} with their plants), {} scalar",
                crate::lanes::WIDTH,
                study.lane_groups[0],
                study.lane_groups[2],
                study.lane_groups[1]
            ),
        };
        print(&format!(
            "{} runs in {secs:.2} s ({:.0} runs/s, {engine}); outputs in {}\n",
            study.rows.len(),
            study.rows.len() as f64 / secs,
            out.display()
        ))?;
    }
    Ok(())
}

/// `fdi montecarlo --bench-engines`: the same study through both engines, three times each,
/// interleaved (scalar, lanes, scalar, …), timed around `montecarlo::simulate` only (calibration
/// included, no output written); prints runs/s per repeat and whether every repeat's rows equal
/// the first scalar repeat's (compared by their `Debug` form: shortest round-trip floats, so equal
/// strings mean equal values). Rows that differ are an internal error (exit 1).
pub fn bench_engines(
    reg: &Registry,
    scenario: &Path,
    runs: u64,
    seed: Option<u64>,
    threads: Option<usize>,
    shard: &str,
    quiet: bool,
) -> Result<(), AppError> {
    const REPEATS: usize = 3;
    check_threads(threads)?;
    let exp = study_experiment(reg, scenario, seed)?;
    crate::budget::check_study(&exp, runs, crate::budget::sweep_points(&exp), false)?;
    let shard = parse_shard(shard)?;
    let engines = [montecarlo::Engine::Scalar, montecarlo::Engine::Lanes];
    let mut rates = [[0.0f64; REPEATS]; 2];
    let mut reference: Option<String> = None;
    let mut identical = true;
    let mut n_rows = 0;
    let mut grouped = [0u64; 3];
    for r in 0..REPEATS {
        for (e, &engine) in engines.iter().enumerate() {
            let opts = StudyOptions {
                runs,
                threads,
                shard,
                progress: Progress::new(true),
                engine,
            };
            let t0 = std::time::Instant::now();
            let study = montecarlo::simulate(reg, &exp, &opts)?;
            let secs = t0.elapsed().as_secs_f64();
            n_rows = study.rows.len();
            rates[e][r] = n_rows as f64 / secs;
            if engine == montecarlo::Engine::Lanes {
                grouped = study.lane_groups;
            }
            let rows = format!("{:?}", study.rows);
            match &reference {
                None => reference = Some(rows),
                Some(first) => identical &= *first == rows,
            }
            if !quiet {
                eprint!(".");
            }
        }
    }
    if !quiet {
        eprintln!();
    }
    let median = |v: &[f64; REPEATS]| {
        let mut v = *v;
        v.sort_by(f64::total_cmp);
        v[REPEATS / 2]
    };
    let fmt = |v: &[f64; REPEATS]| {
        v.iter()
            .map(|x| format!("{x:.0}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let threads_used = threads.unwrap_or_else(rayon::current_num_threads);
    print(&format!(
        "{n_rows} runs (fault and fault-free) per repeat, {threads_used} thread(s), {REPEATS} repeats interleaved\n\
         scalar engine:                 runs/s {}  (median {:.0})\n\
         lanes engine, {} lanes:         runs/s {}  (median {:.0}; {} groups in lock-step, {} with their plants, {} scalar)\n\
         lanes / scalar (medians): {:.2}×; rows identical in every repeat: {}\n",
        fmt(&rates[0]),
        median(&rates[0]),
        crate::lanes::WIDTH,
        fmt(&rates[1]),
        median(&rates[1]),
        grouped[0],
        grouped[2],
        grouped[1],
        median(&rates[1]) / median(&rates[0]),
        if identical { "yes" } else { "NO" }
    ))?;
    if !identical {
        return Err(AppError::Internal(
            "the lanes engine's rows differ from the scalar engine's (a bug: please report it with the scenario)".into(),
        ));
    }
    Ok(())
}

/// `fdi merge`.
pub fn merge(
    dirs: &[PathBuf],
    out: &Path,
    allow_mixed_versions: bool,
    force: bool,
) -> Result<(), AppError> {
    let inputs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
    crate::output::preflight(out, force, &inputs)?;
    let (s, _) = montecarlo::merge_into(dirs, allow_mixed_versions, out, force)?;
    warn(&s);
    print_study(&s)?;
    print(&format!(
        "merged {} shards into {}\n",
        dirs.len(),
        out.display()
    ))
}

/// The summary's warnings on stderr (also with --quiet: they say the numbers may mislead).
fn warn(s: &StudySummary) {
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
}

fn print_study(s: &StudySummary) -> Result<(), AppError> {
    let f = |v: Option<f64>| v.map(|v| format!("{v:.4}")).unwrap_or_else(|| "-".into());
    let mut o = String::new();
    for p in &s.points {
        if !s.sweep_keys.is_empty() {
            o.push_str(&format!(
                "sweep point {:?} = {:?}\n",
                s.sweep_keys, p.values
            ));
        }
        o.push_str("test        threshold   detection  P(FA/run)  FA/sample  delay median s\n");
        for (name, t) in &p.tests {
            for (th, x) in [
                ("nominal", Some(&t.nominal)),
                ("calibrated", t.calibrated.as_ref()),
            ] {
                let Some(x) = x else { continue };
                o.push_str(&format!(
                    "{name:<10}  {th:<10}  {:<9}  {:<9}  {:<9}  {}\n",
                    f(x.detection_rate),
                    f(x.p_false_alarm_per_run),
                    f(Some(x.false_alarm_rate.0).filter(|v| v.is_finite())),
                    f(x.delay_median_s)
                ));
            }
        }
    }
    print(&o)
}
