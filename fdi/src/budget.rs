//! Up-front estimates of the memory and disk a command will use, refused beyond a budget before
//! any work starts (exit code 2 with the estimate; `--force` goes on anyway).
//!
//! The estimates are deliberately simple upper bounds from the sizes of the typed rows and of the
//! text a sample writes; they exist to turn an allocation abort (`montecarlo --runs 100000000`, a
//! 1000 × 1000 sweep) or a disk filled by `trajectory.csv` (`run.duration = 1e9`) into a message.
//!
//! | what | estimate | budget |
//! |---|---|---|
//! | Monte Carlo rows in memory | 2 · runs · points · [`row_bytes`] + points · [`POINT_BYTES`] | [`MEMORY_BUDGET`] |
//! | Monte Carlo `rows.csv` | 2 · runs · points · (columns · [`CSV_NUMBER_BYTES`]) | [`DISK_BUDGET`] |
//! | a run's `trajectory.csv` | samples · (columns · [`CSV_NUMBER_BYTES`]) | [`DISK_BUDGET`] |

use crate::error::AppError;
use crate::experiment::Experiment;

/// Memory a command may plan to hold before it is refused: 8 GiB (a third of the 24 GiB machines
/// this runs on; a cluster job's node is usually larger, `--force` there).
pub const MEMORY_BUDGET: u64 = 8 << 30;
/// Disk a command may plan to write before it is refused: 20 GiB.
pub const DISK_BUDGET: u64 = 20 << 30;
/// Bytes of one number in a CSV file, with its separator (`-1.2345678901234567e-5,`: at most 24).
pub const CSV_NUMBER_BYTES: u64 = 24;
/// Memory of one resolved sweep point (its experiment, plant, tests, scenario document).
pub const POINT_BYTES: u64 = 64 << 10;

/// Memory of one Monte Carlo row ([`crate::montecarlo::RunRow`]): the struct, its per-test rows
/// and its four parameter vectors, with allocator overhead. For the default three tests and
/// paper2 this is 672 bytes; measured (max RSS of the debug binary, 400 against 10 000 rows of the
/// short test scenario: 12.6 MB and 18.8 MB) about 660 bytes per row.
pub fn row_bytes(exp: &Experiment) -> u64 {
    let tests = exp.tests.len() as u64;
    let model = exp.info().model_names.len() as u64;
    let physical = exp.info().physical_names.len() as u64;
    256 + tests * 64 + 2 * 8 * (model + physical) + 4 * 32
}

/// Columns of one Monte Carlo `rows.csv` line.
fn row_columns(exp: &Experiment) -> u64 {
    let model = exp.info().model_names.len() as u64;
    let physical = exp.info().physical_names.len() as u64;
    4 + 6 * exp.tests.len() as u64 + 2 * model + 3 * physical
}

/// Columns of one `trajectory.csv` line (see [`crate::observe::TrajectoryCsv`]).
pub fn trajectory_columns(exp: &Experiment) -> u64 {
    let n = exp.n_params() as u64;
    6 + 2 * n + exp.info().model_names.len() as u64 + 3 * exp.tests.len() as u64
}

fn gib(b: u64) -> String {
    format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64)
}

fn refuse(what: String, need: u64, budget: u64, kind: &str, force: bool) -> Result<(), AppError> {
    if need <= budget || force {
        return Ok(());
    }
    Err(AppError::Usage(format!(
        "{what} needs about {} of {kind} (estimate), more than the budget of {}; reduce it, or pass --force to go on anyway",
        gib(need),
        gib(budget)
    )))
}

/// Refuses a Monte Carlo study of `runs` runs per kind and point over `points` sweep points whose
/// rows would not fit the memory or disk budget (unless `force`).
pub fn check_study(exp: &Experiment, runs: u64, points: u64, force: bool) -> Result<(), AppError> {
    let rows = (runs as u128) * 2 * (points.max(1) as u128);
    let sat = |x: u128| u64::try_from(x).unwrap_or(u64::MAX);
    let mem = sat(rows * row_bytes(exp) as u128 + points as u128 * POINT_BYTES as u128);
    let what = format!(
        "--runs {runs} over {} sweep point(s) ({rows} runs)",
        points.max(1)
    );
    refuse(what.clone(), mem, MEMORY_BUDGET, "memory", force)?;
    let disk = sat(rows * (row_columns(exp) * CSV_NUMBER_BYTES) as u128);
    refuse(what, disk, DISK_BUDGET, "disk (rows.csv)", force)
}

/// Refuses a run whose `trajectory.csv` would not fit the disk budget (unless `force`).
pub fn check_run(exp: &Experiment, samples: u64, force: bool) -> Result<(), AppError> {
    let disk =
        u64::try_from(samples as u128 * (trajectory_columns(exp) * CSV_NUMBER_BYTES) as u128)
            .unwrap_or(u64::MAX);
    refuse(
        format!(
            "trajectory.csv of {samples} samples (run.duration = {} s at run.dt = {} s)",
            samples as f64 * exp.dt,
            exp.dt
        ),
        disk,
        DISK_BUDGET,
        "disk",
        force,
    )
}

/// The number of sweep points of a scenario's `[sweep]` (1 without one), saturating.
pub fn sweep_points(exp: &Experiment) -> u64 {
    match &exp.file.sweep {
        None => 1,
        Some(s) => {
            let a = s.values.len() as u64;
            let b = if s.key2.is_some() {
                s.values2.len() as u64
            } else {
                1
            };
            a.saturating_mul(b)
        }
    }
}
