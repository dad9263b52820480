//! The command line: [`Cli`], a builder that registers plug-ins and then runs every subcommand
//! (`reproduce`, `run`, `estimate`, `montecarlo` with sweeps and shards, `merge`, `discretize`,
//! `scenario`, `plugins`, `wordlength`) for them.
//!
//! A downstream crate gets the whole application for its own plug-ins in one line:
//!
//! ```no_run
//! # use fdi::plugins::{mlv::MlvPlant, tests::StudentTest};
//! # type Tank = MlvPlant; type Ewma = StudentTest;
//! fn main() -> std::process::ExitCode {
//!     fdi::Cli::default().plant::<Tank>().test::<Ewma>().main()
//! }
//! ```
//!
//! The commands are thin: each parses its arguments, resolves the scenario once into an
//! [`Experiment`] and calls the library ([`crate::run`], [`crate::montecarlo`]).

mod study;
mod tools;

use std::ffi::OsString;
use std::marker::PhantomData;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::error::AppError;
use crate::experiment::{Experiment, Overrides};
use crate::plot::{FigureFormat, FigureOptions};
use crate::plugins::{BuiltinEstimators, BuiltinStructures, builtin};
use crate::progress::Progress;
use crate::recorded::NanPolicy;
use crate::registry::{
    EstimatorList, EstimatorPlugin, PlantPlugin, Registry, StructureList, StructurePlugin,
    TestPlugin,
};
use crate::run::{Input, run_experiment};
use crate::scenario::Scenario;

pub use tools::Method;

/// The `fdi` application with its registered plug-ins (`Ss` and `Es` are the type-level lists of
/// structures and estimators; plants and residual tests are kept as trait objects).
pub struct Cli<Ss = BuiltinStructures, Es = BuiltinEstimators> {
    registry: Registry,
    _lists: PhantomData<fn() -> (Ss, Es)>,
}

impl Default for Cli {
    /// Every built-in plug-in ([`crate::plugins::builtin`]).
    fn default() -> Self {
        Cli {
            registry: builtin(),
            _lists: PhantomData,
        }
    }
}

impl<Ss: StructureList, Es: EstimatorList> Cli<Ss, Es> {
    /// Registers a plant (replacing a registered one of the same name).
    pub fn plant<P: PlantPlugin>(mut self) -> Self {
        self.registry.add_plant::<P>();
        self
    }

    /// Registers a residual test (replacing a registered one of the same name).
    pub fn test<P: TestPlugin>(mut self) -> Self {
        self.registry.add_test::<P>();
        self
    }

    /// Registers a model structure (it takes precedence over a registered one of the same name).
    pub fn structure<S: StructurePlugin>(self) -> Cli<(S, Ss), Es> {
        Cli {
            registry: self.registry.rebind::<(S, Ss), Es>(),
            _lists: PhantomData,
        }
    }

    /// Registers an estimator (it takes precedence over a registered one of the same name).
    pub fn estimator<E: EstimatorPlugin>(self) -> Cli<Ss, (E, Es)> {
        Cli {
            registry: self.registry.rebind::<Ss, (E, Es)>(),
            _lists: PhantomData,
        }
    }

    /// The registry (for library use: [`Experiment::resolve`], [`crate::montecarlo::simulate`]).
    pub fn registry(&self) -> &Registry {
        &self.registry
    }

    /// Parses the process's arguments and runs the command; prints errors and returns the exit code
    /// (0 ok, 2 bad input, 1 internal failure).
    pub fn main(self) -> ExitCode {
        self.main_from(std::env::args_os())
    }

    /// [`Cli::main`] with the given arguments (the first is the program name).
    pub fn main_from<I, T>(self, args: I) -> ExitCode
    where
        I: IntoIterator<Item = T>,
        T: Into<OsString> + Clone,
    {
        let args = match Args::try_parse_from(args) {
            Ok(a) => a,
            Err(e) => {
                // clap prints help/version to stdout (exit 0) and errors to stderr (exit 2); an
                // error echoes the bad value, which is cut when it is huge.
                if e.use_stderr() {
                    eprint!("{}", crate::error::shorten(&e.render().to_string()));
                } else {
                    let _ = e.print();
                }
                return ExitCode::from(e.exit_code().clamp(0, 255) as u8);
            }
        };
        // SIGINT/SIGTERM: remove the staging folders (a commit in progress finishes first) and exit
        // with 130. Installed once per process; a second `main_from` keeps the first handler.
        let _ = ctrlc::set_handler(|| {
            crate::output::interrupted();
            eprintln!("interrupted: unfinished outputs removed");
            std::process::exit(130);
        });
        match self.execute(args.command) {
            Ok(()) => ExitCode::SUCCESS,
            Err(AppError::Io { source, .. }) if source.kind() == std::io::ErrorKind::BrokenPipe => {
                // A closed stdout (`| head`) ends quietly, as grep does.
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {}", crate::error::shorten(&e.to_string()));
                ExitCode::from(e.exit_code().clamp(0, 255) as u8)
            }
        }
    }

    /// Runs one parsed command.
    pub fn execute(&self, command: Command) -> Result<(), AppError> {
        let figures = command.figure_options();
        crate::plot::with_options(figures, || self.execute_command(command))
    }

    fn execute_command(&self, command: Command) -> Result<(), AppError> {
        let reg = &self.registry;
        match command {
            Command::Discretize {
                num,
                den,
                dt,
                method,
            } => tools::discretize(&num, &den, &dt, method),
            Command::Scenario { print_default } => {
                if print_default {
                    tools::print(crate::scenario::DEFAULT_TOML)?;
                }
                Ok(())
            }
            Command::Plugins { json } => tools::plugins(reg, json),
            Command::Reproduce {
                out,
                seed,
                duration,
                quiet,
                force,
                ..
            } => {
                crate::output::preflight(&out, force, &[])?;
                let sc = Scenario::default_scenario();
                let exp = Experiment::resolve(
                    reg,
                    &sc,
                    Overrides {
                        seed,
                        duration,
                        dt: None,
                    },
                )
                .map_err(|e| match e {
                    AppError::ConfigValue { key, reason, .. } => AppError::ConfigValue {
                        file: "command line".into(),
                        key: if key == "run.duration" {
                            "--duration".into()
                        } else {
                            key
                        },
                        reason,
                    },
                    e => e,
                })?;
                simulate_into(&exp, &out, quiet, force)
            }
            Command::Run {
                scenario,
                out,
                quiet,
                force,
                ..
            } => {
                crate::output::preflight(&out, force, &[&scenario])?;
                let sc = Scenario::load(&scenario)?;
                let exp = Experiment::resolve(reg, &sc, Overrides::default())?;
                simulate_into(&exp, &out, quiet, force)
            }
            Command::Estimate {
                data,
                input,
                output,
                excitation,
                dt,
                time,
                config,
                out,
                nan,
                quiet,
                force,
                fault_at,
                calibrate_on,
                validate_on,
                ..
            } => study::estimate(
                reg,
                &study::EstimateArgs {
                    data,
                    input,
                    output,
                    excitation,
                    dt,
                    time,
                    config,
                    out,
                    nan,
                    quiet,
                    force,
                    marks: crate::recorded::Marks {
                        fault_at,
                        calibrate_on,
                        validate_on,
                    },
                },
            ),
            Command::Montecarlo {
                scenario,
                runs,
                seed,
                threads,
                shard,
                out,
                quiet,
                force,
                engine,
                bench_engines,
                ..
            } => {
                if bench_engines {
                    study::bench_engines(reg, &scenario, runs, seed, threads, &shard, quiet)
                } else {
                    study::montecarlo(
                        reg, &scenario, runs, seed, threads, &shard, &out, quiet, force, engine,
                    )
                }
            }
            Command::Merge {
                dirs,
                out,
                allow_mixed_versions,
                force,
                ..
            } => study::merge(&dirs, &out, allow_mixed_versions, force),
            Command::Wordlength {
                out,
                quiet,
                force,
                fixed,
                w_min,
                w_max,
                dt,
                guard_bits,
                ..
            } => {
                if fixed {
                    let out = out.unwrap_or_else(|| "out/wordlength-fixed".into());
                    crate::output::preflight(&out, force, &[])?;
                    let d = crate::wordlength::fixed::FixedConfig::default();
                    let cfg = crate::wordlength::fixed::FixedConfig {
                        w_min: w_min.unwrap_or(d.w_min),
                        w_max: w_max.unwrap_or(d.w_max),
                        dts: dt.unwrap_or(d.dts.clone()),
                        guard_bits,
                        ..d
                    };
                    let r = crate::wordlength::fixed::run(&cfg, &out, quiet, force)?;
                    if !quiet {
                        tools::print(&r.table())?;
                        tools::print(&format!("outputs in {}\n", out.display()))?;
                    }
                    return Ok(());
                }
                if w_min.is_some() || w_max.is_some() || dt.is_some() || guard_bits.is_some() {
                    return Err(AppError::Usage(
                        "--w-min, --w-max, --dt and --guard-bits belong to `fdi wordlength --fixed`"
                            .into(),
                    ));
                }
                let out = out.unwrap_or_else(|| "out/wordlength".into());
                crate::output::preflight(&out, force, &[])?;
                let cfg = crate::wordlength::WordlengthConfig::default();
                let r = crate::wordlength::wordlength_with(&cfg, &out, quiet, force)?;
                if !quiet {
                    tools::print(&r.table())?;
                    tools::print(&format!("outputs in {}\n", out.display()))?;
                }
                Ok(())
            }
        }
    }
}

/// `reproduce` and `run`: one simulated run into `out`, then the table.
fn simulate_into(
    exp: &Experiment,
    out: &std::path::Path,
    quiet: bool,
    force: bool,
) -> Result<(), AppError> {
    let o = run_experiment(exp, Input::Simulated, out, Progress::new(quiet), force)?;
    tools::finish_run(&o, quiet)
}

/// Fault detection and isolation by recursive parameter estimation in the delta operator.
#[derive(Parser, Debug)]
#[command(name = "fdi", version, about, long_about = None)]
pub struct Args {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Discretise a continuous transfer function by zero-order hold; print z and δ forms as JSON.
    #[command(
        after_help = "Example:\n  fdi discretize --num 1 --den 1,3,2 --dt 0.01\n\n\
        Coefficients in descending powers of s; output denominators are monic, descending powers."
    )]
    Discretize {
        /// Numerator coefficients, descending powers of s (comma separated).
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        num: Vec<String>,
        /// Denominator coefficients, descending powers of s (comma separated).
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        den: Vec<String>,
        /// Sampling period, s.
        #[arg(long, allow_hyphen_values = true)]
        dt: String,
        /// Discretisation method.
        #[arg(long, default_value = "zoh")]
        method: Method,
    },
    /// Print the default scenario (the paper's experiment) as commented TOML.
    #[command(after_help = "Example:\n  fdi scenario --print-default > my.toml")]
    Scenario {
        /// Print the default scenario.
        #[arg(long, required = true)]
        print_default: bool,
    },
    /// List every registered plant, structure, estimator and residual test with its table.
    #[command(after_help = "Example:\n  fdi plugins\n  fdi plugins --json")]
    Plugins {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Reproduce the paper's experiment (SPEC 7): summary.json, trajectory.csv and figures.
    #[command(after_help = "Example:\n  fdi reproduce --out out/reproduce --seed 1")]
    Reproduce {
        /// Output directory.
        #[arg(long, default_value = "out/reproduce")]
        out: PathBuf,
        /// Master seed (overrides the default scenario's).
        #[arg(long, allow_hyphen_values = true)]
        seed: Option<u64>,
        /// Run length in s (overrides the default 3 s; for quick looks).
        #[arg(long, allow_hyphen_values = true)]
        duration: Option<f64>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Write into a non-empty output directory that holds no fdi outputs (no .fdi-outputs.json),
        /// keeping its other files; and go on beyond the memory and disk budget (docs/errors.md).
        #[arg(long)]
        force: bool,
        /// Figures as PNG (default) or SVG (vector, for papers).
        #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
        format: FigureFormat,
    },
    /// Run any scenario file like `reproduce`.
    #[command(
        after_help = "Example:\n  fdi scenario --print-default > s.toml && fdi run s.toml --out out/s"
    )]
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Write into a non-empty output directory that holds no fdi outputs (no .fdi-outputs.json),
        /// keeping its other files; and go on beyond the memory and disk budget (docs/errors.md).
        #[arg(long)]
        force: bool,
        /// Figures as PNG (default) or SVG (vector, for papers).
        #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
        format: FigureFormat,
    },
    /// Run the structure, estimator and residual tests on your own recorded CSV data.
    #[command(
        after_help = "Example:\n  fdi estimate --data rec.csv --input dv --output y --time t --out out/rec\n\n\
        The scenario file given with --config supplies [plant] (for its identification and physical \
        map), [structure], [estimator], [tests], [report] and [recorded]. Recorded data has no fault \
        unless one is marked (--fault-at, [recorded] fault_at, or the config's [fault] onset); \
        without one, alarm rates count the whole monitored part.\n\n\
        Thresholds from a fault-free part of the recording (block bootstrap, see docs/recorded-data.md):\n  \
        fdi estimate --data rec.csv --input dv --output y --time t --calibrate-on 1.0..2.0 --out out/rec\n\n\
        Model validation on a held-out part (one-step and simulation fit, validation.png):\n  \
        fdi estimate --data rec.csv --input dv --output y --time t --validate-on 2.0..3.0 --out out/rec"
    )]
    Estimate {
        /// CSV file with a header line.
        #[arg(long)]
        data: PathBuf,
        /// Input column (the applied input, e.g. Δv).
        #[arg(long)]
        input: String,
        /// Output column (the measured output, e.g. Δz).
        #[arg(long)]
        output: String,
        /// Excitation column: the known signal added to the controller output (e.g. the probe
        /// signal, `w` of `fdi run`'s trajectory.csv), from which `estimator.kind = "iv"` builds
        /// its instruments.
        #[arg(long, value_name = "COLUMN")]
        excitation: Option<String>,
        /// Sampling period, s (or give --time).
        #[arg(
            long,
            conflicts_with = "time",
            required_unless_present = "time",
            allow_hyphen_values = true
        )]
        dt: Option<f64>,
        /// Time column, s (uniformly sampled).
        #[arg(long)]
        time: Option<String>,
        /// Scenario file for the plant/structure/estimator/tests/report settings.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/estimate")]
        out: PathBuf,
        /// What to do with NaN/inf/empty cells.
        #[arg(long, value_enum, default_value = "error")]
        nan: NanPolicy,
        /// Time of the first faulty sample, s ("before" ends there; default: no fault).
        #[arg(long, allow_hyphen_values = true)]
        fault_at: Option<f64>,
        /// Fault-free segment START..END (s) to take the thresholds from by a block bootstrap;
        /// the rest of the monitored part checks them.
        #[arg(long, value_name = "T0..T1", value_parser = crate::recorded::parse_segment, allow_hyphen_values = true)]
        calibrate_on: Option<(f64, f64)>,
        /// Held-out segment START..END (s) to validate the identified model on: one-step and
        /// simulation fit in per cent (MATLAB compare), validation.png.
        #[arg(long, value_name = "T0..T1", value_parser = crate::recorded::parse_segment, allow_hyphen_values = true)]
        validate_on: Option<(f64, f64)>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Write into a non-empty output directory that holds no fdi outputs (no .fdi-outputs.json),
        /// keeping its other files; and go on beyond the memory and disk budget (docs/errors.md).
        #[arg(long)]
        force: bool,
        /// Figures as PNG (default) or SVG (vector, for papers).
        #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
        format: FigureFormat,
    },
    /// Monte Carlo study: N fault and N fault-free runs (optionally swept), detection statistics.
    #[command(
        after_help = "Examples:\n  fdi montecarlo s.toml --runs 200 --out out/mc\n  \
        fdi montecarlo s.toml --runs 1000 --shard 0/4 --out out/mc-0   # one of four shards\n  \
        fdi merge out/mc-0 out/mc-1 out/mc-2 out/mc-3 --out out/mc\n\n\
        Results are bit-identical for any --threads and any sharding."
    )]
    Montecarlo {
        /// Scenario file (TOML); may contain a [sweep] section.
        scenario: PathBuf,
        /// Runs per kind (fault and fault-free) and sweep point.
        #[arg(long, allow_hyphen_values = true)]
        runs: u64,
        /// Master seed (overrides run.seed).
        #[arg(long, allow_hyphen_values = true)]
        seed: Option<u64>,
        /// Worker threads (default: all cores).
        #[arg(long, allow_hyphen_values = true)]
        threads: Option<usize>,
        /// Run only shard I of N (run indices i with i mod N = I), e.g. 0/4.
        #[arg(long, default_value = "0/1", allow_hyphen_values = true)]
        shard: String,
        /// Output directory.
        #[arg(long, default_value = "out/montecarlo")]
        out: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Write into a non-empty output directory that holds no fdi outputs (no .fdi-outputs.json),
        /// keeping its other files; and go on beyond the memory and disk budget (docs/errors.md).
        #[arg(long)]
        force: bool,
        /// Figures as PNG (default) or SVG (vector, for papers).
        #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
        format: FigureFormat,
        /// Also draw the power curve at the nominal thresholds (a second panel).
        #[arg(long)]
        nominal_panel: bool,
        /// Engine: `lanes` (default: groups of runs in lock-step where the model choice has a
        /// lock-step form, the scalar engine for the rest, docs/numerics.md) or `scalar` (one run
        /// at a time); both give the same runs.csv and summary.json except the summary's `engine`
        /// record.
        #[arg(long, value_enum, default_value_t = crate::montecarlo::Engine::Lanes)]
        engine: crate::montecarlo::Engine,
        /// Instead of a study: run the same study with the scalar and the lanes engine, three times
        /// each, interleaved, and print runs/s of each and whether their rows are identical
        /// (writes nothing; --engine, --out and --force are ignored).
        #[arg(long)]
        bench_engines: bool,
    },
    /// Word-length study: δ vs state-space shift vs direct-form z, f32 against f64, T = 10 ms … 10 µs;
    /// with --fixed the bit-true fixed-point sweep over the word length W.
    #[command(after_help = "Examples:\n  fdi wordlength --out out/wordlength\n  \
        fdi wordlength --fixed --w-min 12 --w-max 40 --dt 1e-3,1e-4,1e-5\n\n\
        Writes wordlength.csv (pole error, parameter error against the f64 delta run, regressor \
        conditioning per T, realisation and scalar) and wordlength.png; with --fixed \
        wordlength_fixed.json (word-length table, forgetting factor, goals), fixed_coefficients.csv, \
        fixed_noise.csv, fixed_deadband.csv, fixed_forgetting.csv, fixed_tracking.csv and wordlength_fixed.png; see \
        docs/numerics.md.")]
    Wordlength {
        /// Output directory (default out/wordlength, with --fixed out/wordlength-fixed).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The fixed-point study: δ, ρ-scaled δ, state-space shift and direct z in W-bit words.
        #[arg(long)]
        fixed: bool,
        /// --fixed: smallest total word length W, bits (sign included; default 12, ≥ 8).
        #[arg(long)]
        w_min: Option<u32>,
        /// --fixed: largest W, bits (default 40, ≤ 48).
        #[arg(long)]
        w_max: Option<u32>,
        /// --fixed: sampling periods T, s, comma-separated (default 1e-3,1e-4,1e-5).
        #[arg(long, value_delimiter = ',')]
        dt: Option<Vec<f64>>,
        /// --fixed: guard bits of the filter states in the noise sweep (default ⌈log₂(1/ηT)⌉).
        #[arg(long)]
        guard_bits: Option<u32>,
        /// No progress output, no table.
        #[arg(long)]
        quiet: bool,
        /// Write into a non-empty output directory that holds no fdi outputs (no .fdi-outputs.json),
        /// keeping its other files; and go on beyond the memory and disk budget (docs/errors.md).
        #[arg(long)]
        force: bool,
        /// Figures as PNG (default) or SVG (vector, for papers).
        #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
        format: FigureFormat,
    },
    /// Merge shard directories of one study into what an unsharded run writes.
    #[command(after_help = "Example:\n  fdi merge out/mc-0 out/mc-1 --out out/mc")]
    Merge {
        /// Shard directories written by `fdi montecarlo --shard`.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Merge shards written by different fdi versions (refused by default: they need not
        /// compute the same runs). The merged `fdi_version` lists them.
        #[arg(long)]
        allow_mixed_versions: bool,
        /// Write into a non-empty output directory that holds no fdi outputs (no .fdi-outputs.json),
        /// keeping its other files; and go on beyond the memory and disk budget (docs/errors.md).
        #[arg(long)]
        force: bool,
        /// Figures as PNG (default) or SVG (vector, for papers).
        #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
        format: FigureFormat,
        /// Also draw the power curve at the nominal thresholds (a second panel).
        #[arg(long)]
        nominal_panel: bool,
    },
}

impl Command {
    /// How the command writes its figures (`--format`, `--nominal-panel`); defaults for commands
    /// without figures.
    pub fn figure_options(&self) -> FigureOptions {
        let (format, nominal_panel) = match self {
            Command::Reproduce { format, .. }
            | Command::Run { format, .. }
            | Command::Estimate { format, .. }
            | Command::Wordlength { format, .. } => (*format, false),
            Command::Montecarlo {
                format,
                nominal_panel,
                ..
            }
            | Command::Merge {
                format,
                nominal_panel,
                ..
            } => (*format, *nominal_panel),
            _ => (FigureFormat::Png, false),
        };
        FigureOptions {
            format,
            nominal_panel,
        }
    }
}
