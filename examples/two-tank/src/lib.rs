//! # fdi-example-two-tank — a downstream crate that adds a plant and a residual test to fdi
//!
//! Nothing in `fdi` was edited for this crate. It brings
//!
//! | plug-in | trait | scenario |
//! |---|---|---|
//! | [`TwoTankPlant`]: two cascaded tanks, pump flow in, level of tank 2 out ([`plant`]) | [`fdi::PlantPlugin`] | `[plant] kind = "two_tank"`, `[plant.two_tank]`, faults `[fault.area1]`, `[fault.area2]` |
//! | [`EwmaTest`]: the two-sided EWMA chart of `docs/adding-a-residual-test.md` ([`ewma`]) | [`fdi::TestPlugin`] | `"ewma"` in `[tests] enabled`, `[tests.ewma]` |
//!
//! and gets every fdi command for them from one line (`src/main.rs`):
//!
//! ```no_run
//! # use fdi_example_two_tank::{EwmaTest, TwoTankPlant};
//! fn main() -> std::process::ExitCode {
//!     fdi::Cli::default().plant::<TwoTankPlant>().test::<EwmaTest>().main()
//! }
//! ```
//!
//! The plant fits fdi's built-in `second_order` structure exactly; its physical map
//! ([`TwoTankMap`]) turns the estimated (a0, a1, b0) into the two outlet areas, so a clog of tank 2's
//! outlet is detected, isolated and sized.
//!
//! ## The crate's scenario, as a library call
//! ```
//! use fdi::experiment::{Experiment, Overrides};
//! use fdi::progress::Progress;
//! use fdi::run::{run_experiment, Input};
//! use fdi::scenario::Scenario;
//! use fdi_example_two_tank::{EwmaTest, TwoTankPlant};
//!
//! let cli = fdi::Cli::default().plant::<TwoTankPlant>().test::<EwmaTest>();
//! let mut sc = Scenario::from_toml(include_str!("../scenario.toml"), "scenario.toml")?;
//! sc.set_number("tests.calibration_runs", 4.0)?;
//! let exp = Experiment::resolve(cli.registry(), &sc, Overrides::default())?;
//! let out = std::env::temp_dir().join(format!("two-tank-doc-{}", std::process::id()));
//! let run = run_experiment(&exp, Input::Simulated, &out, Progress::new(true), false)?;
//! assert_eq!(run.summary.plugins.plant, "two_tank");
//! assert_eq!(run.summary.physical.names, ["area1", "area2"]);
//! assert_eq!(run.summary.isolated, ["area2"]); // area2 × 0.6: the clog is found
//! let ratio = run.summary.physical.ratio.as_ref().unwrap()["area2"].0;
//! assert!((ratio - 0.6).abs() < 0.1, "area2 after/before = {ratio}");
//! std::fs::remove_dir_all(&out)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod ewma;
pub mod plant;

pub use ewma::{Ewma, EwmaConfig, EwmaTable, EwmaTest};
pub use plant::{TwoTank, TwoTankConfig, TwoTankMap, TwoTankPlant};
