//! # fdi-benches
//!
//! Shared fixtures for the criterion benches in `benches/` (see `benches/README.md` for how to run
//! and read them): the reference scenario in any form and scalar, a fault-free closed-loop record,
//! deterministic Gaussian inputs, and the constants that make the timed path the *monitoring* path.
//!
//! Everything here is built outside the timed closures; seeds are fixed.
//!
//! ```
//! use fdi::engine::{FormName, ScalarName};
//! use fdi_benches::{gaussian, record, scenario, form_name, scalar_name, WARM};
//!
//! let exp = scenario(FormName::Shift, ScalarName::F32);
//! assert_eq!((form_name(exp.model.form), scalar_name(exp.model.scalar)), ("shift", "f32"));
//! // The window tests only compute statistics after the reference window [0.5, 1.0) s and one
//! // window of 100 samples.
//! assert!(WARM >= exp.monitor_start + 100);
//! let (u, y) = record(&exp, 500).unwrap();          // fault-free closed loop, f64
//! assert_eq!((u.len(), y.len()), (500, 500));
//! assert!(y.iter().all(|v| v.abs() < 1e-3));        // the loop holds the gap
//! let g = gaussian(1000, 7);
//! assert_eq!(g, gaussian(1000, 7));                 // deterministic
//! let mean = g.iter().sum::<f64>() / 1000.0;
//! assert!(mean.abs() < 0.2);
//! ```

use fdi::detector::Source;
use fdi::engine::{FormName, ScalarName};
use fdi::error::AppError;
use fdi::experiment::{Experiment, Overrides};
use fdi::scenario::Scenario;
use fdi::sim::{RunKind, SimSource};

/// Samples per timed iteration of the per-sample benches. With 1000, criterion's time per
/// iteration in µs reads directly as ns per sample.
pub const BATCH: usize = 1000;

/// Samples run before timing starts: past the reference window [0.5, 1.0) s = samples 5000..10000
/// at dt = 0.1 ms and one further test window (100 samples), plus margin, so every window test is
/// in monitoring (computing its statistic) during the timed samples.
pub const WARM: u64 = 12_000;

/// Length of the cyclic monitoring part of a precomputed record (2¹⁶ samples = 6.55 s): long
/// enough that the wrap-around (one data discontinuity per 65 536 samples) is negligible.
pub const CYCLE: usize = 1 << 16;

/// The three operator forms, in bench-id order.
pub const FORMS: [FormName; 3] = [FormName::Delta, FormName::Shift, FormName::Direct];

/// The word lengths, in bench-id order: f64, f32 and the fixed-point Q31, Q15 (`fdi_traits::fixed`;
/// their scenarios run in scaled coordinates, see [`scenario`]).
pub const SCALARS: [ScalarName; 4] = [
    ScalarName::F64,
    ScalarName::F32,
    ScalarName::Q31,
    ScalarName::Q15,
];

/// `delta` | `shift` | `direct` (bench ids, as in scenario files).
pub fn form_name(f: FormName) -> &'static str {
    match f {
        FormName::Delta => "delta",
        FormName::Shift => "shift",
        FormName::Direct => "direct",
    }
}

/// `f64` | `f32` | `q31` | `q15`.
pub fn scalar_name(s: ScalarName) -> &'static str {
    s.name()
}

/// The reference scenario (SPEC 7: `paper` plant, dt = 0.1 ms, `paper2`, η = 300, λ = 5 s⁻¹,
/// χ²/Fisher/Student windows of 100 samples, reference window [0.5, 1.0) s) with the given form and
/// scalar. A fixed-point scalar runs in the scaled coordinates it needs
/// (`structure.paper2.scaling = "rate"`, `p0 = 1e3`, docs/numerics.md "Fixed point").
pub fn scenario(form: FormName, scalar: ScalarName) -> Experiment {
    let mut sc = Scenario::default_scenario();
    let name = |s: &str| toml::Value::String(s.to_string());
    if scalar.is_fixed() {
        sc.set("structure.paper2.scaling", name("rate"))
            .expect("a table");
        sc.set("structure.paper2.p0", toml::Value::Float(1e3))
            .expect("a table");
    }
    sc.set("estimator.form", name(form_name(form)))
        .expect("a table");
    sc.set("estimator.scalar", name(scalar_name(scalar)))
        .expect("a table");
    Experiment::resolve(&fdi::plugins::builtin(), &sc, Overrides::default())
        .expect("the reference scenario resolves")
}

/// The first `n` samples (Δv(k), y(k)) of the scenario's fault-free closed loop (run 0 of the
/// `null` stream of its seed), simulated in f64.
pub fn record(exp: &Experiment, n: usize) -> Result<(Vec<f64>, Vec<f64>), AppError> {
    record_run(exp, 0, n).map(|r| (r.u, r.y))
}

/// The lock-step group of [`fdi::lanes::WIDTH`] runs of `exp` with the given bank, warmed up by
/// [`WARM`] samples of `src` (lane l: run l), and a closure timing `iters` batches of [`BATCH`]
/// further samples: it returns the time **per run** (the group's time / WIDTH), so
/// `pipeline_step/lanes/…` and `closed_loop_step/lanes/…` read as ns per run-sample next to the
/// scalar ids. An error when the scenario has no lock-step form or the warm-up leaves lock-step;
/// the timing closure panics if a later batch does (criterion's `iter_custom` cannot return one).
pub fn lane_group(
    exp: &Experiment,
    bank: &[fdi::engine::BankEntry],
    mut src: Box<dyn fdi::lanes::LaneSource>,
) -> Result<impl FnMut(u64) -> std::time::Duration + use<>, AppError> {
    let w = fdi::lanes::WIDTH;
    if src.width() != w {
        return Err(AppError::Internal(format!(
            "a lock-step group takes {w} sources, got {}",
            src.width()
        )));
    }
    let mut group = exp.factory.make_group(bank)?.ok_or_else(|| {
        AppError::Internal("the scenario's model choice has no lock-step form".into())
    })?;
    let mut run = move |steps: u64| {
        let mut obs: Vec<Vec<&mut dyn fdi::detector::Observer>> =
            (0..w).map(|_| Vec::new()).collect();
        group.run(&mut *src, steps, &mut obs)
    };
    run(WARM).map_err(|f| {
        AppError::Internal(format!("the group left lock-step at {}: {}", f.k, f.reason))
    })?;
    Ok(move |iters| {
        let start = std::time::Instant::now();
        for _ in 0..iters {
            run(BATCH as u64)
                .unwrap_or_else(|f| panic!("the group left lock-step at {}: {}", f.k, f.reason));
        }
        start.elapsed() / w as u32
    })
}

/// A cyclic replay of a precomputed record as a source: sample k is `k` for k < [`WARM`], then
/// `WARM + (k − WARM) mod CYCLE` (the `pipeline_step` convention).
pub struct Replay {
    /// Input samples.
    pub u: Vec<f64>,
    /// Output samples.
    pub y: Vec<f64>,
}

impl Source for Replay {
    fn dt(&self) -> f64 {
        1e-4
    }
    fn next(&mut self, k: u64) -> Result<fdi::detector::Sample, AppError> {
        let i = if k < WARM {
            k as usize
        } else {
            WARM as usize + (k - WARM) as usize % CYCLE
        };
        Ok(fdi::detector::Sample {
            w: f64::NAN,
            u: self.u[i],
            y: self.y[i],
        })
    }
}

/// The first `n` samples of fault-free run `run` (as [`record`] does for run 0).
pub fn record_run(exp: &Experiment, run: u64, n: usize) -> Result<Replay, AppError> {
    let mut src = SimSource::new(exp, run, RunKind::Null)?;
    let mut u = Vec::with_capacity(n);
    let mut y = Vec::with_capacity(n);
    for k in 0..n as u64 {
        let s = src.next(k)?;
        u.push(s.u);
        y.push(s.y);
    }
    Ok(Replay { u, y })
}

/// `n` deterministic N(0, 1) draws (SplitMix64 + Box–Muller; no RNG dependency).
pub fn gaussian(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let u1 = 1.0 - next();
            let u2 = next();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        })
        .collect()
}
