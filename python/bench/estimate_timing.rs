//! The Rust side of `python/bench/estimate_overhead.py`: times `fdi::api::estimate` — the library
//! call `fdi.estimate` makes — on the arrays of a CSV file (`u,y` columns), with the settings the
//! Python side uses (default scenario, dt = 1e-4 s), and prints the timings in seconds as JSON.
//!
//! `cargo run --release --manifest-path python/Cargo.toml --example estimate_timing -- DATA.csv REPEATS`

use std::time::Instant;

use fdi::api::{Control, TimeSlice, estimate};
use fdi::recorded::NanPolicy;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: estimate_timing DATA.csv REPEATS")?;
    let repeats: usize = args.next().unwrap_or_else(|| "10".into()).parse()?;
    let text = std::fs::read_to_string(&path)?;
    let (mut u, mut y) = (Vec::new(), Vec::new());
    for line in text.lines().skip(1) {
        let (a, b) = line.split_once(',').ok_or("expected two columns")?;
        u.push(a.trim().parse::<f64>()?);
        y.push(b.trim().parse::<f64>()?);
    }
    let reg = fdi::plugins::builtin();
    // Warm-up (as the Python side): page faults and allocator growth are not the call's cost.
    estimate(
        &reg,
        &u,
        &y,
        TimeSlice::Dt(1e-4),
        None,
        NanPolicy::Error,
        &Control::new(),
    )?;
    let mut times = Vec::with_capacity(repeats);
    let mut checksum = 0.0;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let run = estimate(
            &reg,
            &u,
            &y,
            TimeSlice::Dt(1e-4),
            None,
            NanPolicy::Error,
            &Control::new(),
        )?;
        times.push(t0.elapsed().as_secs_f64());
        checksum += run.trajectory.len() as f64;
    }
    println!(
        "{{\"samples\": {}, \"times_s\": {:?}, \"checksum\": {checksum}}}",
        u.len(),
        times
    );
    Ok(())
}
