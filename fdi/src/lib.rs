//! # fdi — fault detection and isolation by recursive estimation in the delta operator
//!
//! This crate is the facade and the application of the workspace: it re-exports the building blocks
//! ([`traits`], [`delta`], [`estimators`], [`residual`], [`plants`]) and turns them into experiments
//! that any plug-in can join.
//!
//! | layer | modules |
//! |---|---|
//! | plug-ins | [`registry`] (one small trait per kind: [`PlantPlugin`], [`StructurePlugin`], [`EstimatorPlugin`], [`TestPlugin`]), [`plugins`] (the built-ins, registered in one place) |
//! | scenario → experiment | [`scenario`] (the TOML file as written), [`experiment`] (validated and resolved once) |
//! | the per-sample chain | [`engine`] (type erasure once per experiment), [`detector`] (the runner owns the loop), [`observe`] (observers record), [`sim`] (simulated sources) |
//! | studies and reports | [`run`] (one run and its outputs), [`calibration`], [`montecarlo`] (studies, merge), [`report`] (typed `summary.json`, figures), [`recorded`], [`wordlength`] |
//! | the command line | [`commands`] ([`Cli`]: register plug-ins, get every subcommand) |
//! | bindings | [`api`] (in-memory runs, estimation on arrays, cancellation: the Python package) |
//!
//! Dependencies point down: commands → run / montecarlo / report → engine / detector / observe /
//! sim → registry; nothing imports the commands.
//!
//! ## A scenario, resolved and run
//! ```
//! use fdi::experiment::{Experiment, Overrides};
//! use fdi::progress::Progress;
//! use fdi::run::{run_experiment, Input};
//! use fdi::scenario::Scenario;
//!
//! let reg = fdi::plugins::builtin();
//! let mut sc = Scenario::default_scenario();          // SPEC 7: paper plant, R and L0 × 1.9 at 1.5 s
//! sc.set_number("run.duration", 2.0)?;
//! sc.set_number("tests.calibration_runs", 2.0)?;
//! let exp = Experiment::resolve(&reg, &sc, Overrides::default())?;
//! let out = std::env::temp_dir().join(format!("fdi-doc-{}", std::process::id()));
//! let run = run_experiment(&exp, Input::Simulated, &out, Progress::new(true), false)?;
//! // a1 = k_i²/(mR): R × 1.9 → a1/1.9, a relative change of 1 − 1/1.9 ≈ 0.47 (paper: 0.47).
//! let change = run.summary.model.relative_change.as_ref().unwrap()["a1"].0;
//! assert!((change - 0.47).abs() < 0.05, "Δa1/a1 = {change}");
//! assert_eq!(run.summary.model.names, ["a0", "a1", "b0"]);
//! assert_eq!(run.summary.isolated, ["R", "L0"]);
//! std::fs::remove_dir_all(&out)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Your own plug-in, with the whole command line
//! `docs/adding-a-plant.md`, `docs/adding-a-model-structure.md`, `docs/adding-an-estimator.md` and
//! `docs/adding-a-residual-test.md` each end with "make it selectable in a scenario"; the
//! `examples/two-tank` crate adds a plant and a residual test and gets `run`, `montecarlo`, `merge`
//! and the figures from `fdi::Cli::default().plant::<TwoTank>().test::<Ewma>().main()`.

pub mod api;
pub mod budget;
pub mod calibration;
pub mod commands;
pub mod detector;
pub mod engine;
pub mod error;
pub mod experiment;
pub mod lanes;
pub mod montecarlo;
pub mod noise_bias;
pub mod observe;
pub mod output;
pub mod plot;
pub mod plugins;
pub mod progress;
pub mod recorded;
pub mod registry;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod wordlength;

pub use commands::Cli;
pub use registry::{EstimatorPlugin, PlantPlugin, StructurePlugin, TestPlugin};

pub use fdi_delta as delta;
pub use fdi_estimators as estimators;
pub use fdi_plants as plants;
pub use fdi_tests as residual;
pub use fdi_traits as traits;

// The four guides of docs/, compiled and run as doctests of this crate: each ends with its plug-in
// registered and run by the application ("Make it selectable in a scenario"), which the library
// crates cannot do (they do not depend on `fdi`).

/// `docs/adding-a-plant.md`, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../../docs/adding-a-plant.md")]
pub struct AddingAPlantGuide;

/// `docs/adding-a-model-structure.md`, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../../docs/adding-a-model-structure.md")]
pub struct AddingAModelStructureGuide;

/// `docs/adding-an-estimator.md`, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../../docs/adding-an-estimator.md")]
pub struct AddingAnEstimatorGuide;

/// `docs/adding-a-residual-test.md`, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../../docs/adding-a-residual-test.md")]
pub struct AddingAResidualTestGuide;
