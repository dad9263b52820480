//! `two-tank`: the whole fdi command line (`run`, `montecarlo`, `merge`, `estimate`, `plugins`, …)
//! with the two-tank plant and the EWMA test registered next to the built-ins.

use fdi_example_two_tank::{EwmaTest, TwoTankPlant};

fn main() -> std::process::ExitCode {
    fdi::Cli::default()
        .plant::<TwoTankPlant>()
        .test::<EwmaTest>()
        .main()
}
