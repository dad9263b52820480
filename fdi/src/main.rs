//! The `fdi` command-line application: every built-in plug-in. `fdi --help` lists the subcommands;
//! each has `--help` with an example. A crate of your own gets the same application for its own
//! plug-ins with `fdi::Cli::default().plant::<MyPlant>().main()`.

fn main() -> std::process::ExitCode {
    fdi::Cli::default().main()
}
