//! # fdi-tests — statistical residual tests, thresholds, calibration, isolation and metrics
//!
//! ("Tests" here are *statistical residual tests*, the residual-evaluation stage of an FDI scheme —
//! not unit tests.) Every residual test implements the object-safe
//! [`ResidualTest<T>`](fdi_traits::ResidualTest): it consumes an
//! [`Observation`](fdi_traits::Observation) (the estimator's innovation ε(k), and for the parameter
//! test θ̂(k) and P(k)) and returns a [`Decision`](fdi_traits::Decision) — `Warmup`, `NoFault` or
//! `Alarm` with the statistic and its acceptance bounds, or `Invalid` for an unusable sample. A
//! detection is a value, never an error.
//!
//! | test | name | statistic (SPEC 5) | H0 distribution | cost |
//! |---|---|---|---|---|
//! | [`ChiSquare`] | `chi2` | Σ_n r², r = ε/σ̂0 (eq. 14) | χ²(n); n·F(n, N_ref − 1) with σ̂0 | O(1) |
//! | [`Fisher`] | `fisher` / `fisher_ms` | s1²/s2² (eq. 15), centred or mean-square | F(n − 1, N_ref − 1) / F(n, N_ref) | O(1) |
//! | [`Student`] | `student` | (ē − μ0)/(s·c) (eq. 16) | t(n − 1), exact with μ̂0 | O(1) |
//! | [`Cusum`] | `cusum` | two-sided Page CUSUM on r | ARL (SPEC 8) | O(1) |
//! | [`CusumVariance`] | `cusum_var` | LLR CUSUM for σ² → κσ² | — | O(1) |
//! | [`Glr`] | `glr` | max over onsets of S_m²/2m | — | O(M) |
//! | [`PageHinkley`] | `page_hinkley` | CUSUM on r − running mean | — | O(1) |
//! | [`ParameterChange`] | `param_change` | Mahalanobis (θ̂ − θ_ref)ᵀ(σ̂²P)⁻¹(θ̂ − θ_ref) | χ²(p) | O(p³) |
//!
//! [`Persistent`] wraps any of them with an m-of-n rule; [`TestSpec`] / [`build_bank`] build a bank
//! `Vec<Box<dyn ResidualTest<T>>>` from configuration data.
//!
//! ## Conventions
//!
//! * **Configuration** is data: `XConfig` structs with public fields and `Default` (the paper's
//!   scenario, SPEC 7: window 100, ξ = α = 0.10, reference samples 5000..10000), validated once by
//!   `X::new(cfg) -> Result<X, FdiError>` (every bad field is an `InvalidConfig` naming it).
//! * **Reference**: [`Reference::Window`] estimates μ̂0 and σ̂0² from the first N_ref valid samples
//!   from `start` (warm-up until complete), then windows fill with later samples; [`Reference::Known`]
//!   for H0 studies.
//! * **Thresholds** ([`Threshold`]): `Nominal` quantiles come from statrs in f64, once at
//!   construction, polished to agree with scipy to < 1e-12 ([`quantiles`]); `Calibrated(bounds)`
//!   from fault-free runs ([`calibrate`]). The nominal α is *not* the actual false-alarm rate on a
//!   closed-loop RLS residual (SPEC 5); reports must say which threshold was used.
//! * **Arithmetic**: running sums and recursions run in the detector's scalar `T` (f32 or f64); the
//!   window sums re-base themselves on an exact n-term sum every n samples, so they do not drift in
//!   f32 (see [`window`]); statistics are reported in f64. No allocation after
//!   construction; window buffers are preallocated.
//! * **Invalid samples** (non-finite ε, missing P): state unchanged, `Decision::Invalid`, or an alarm
//!   after m consecutive ones ([`NanPolicy`]).
//!
//! ## Beyond the per-sample path
//!
//! * [`calibrate`]: bounded-memory, exactly mergeable quantile sketch and the [`calibrate::Calibrator`]
//!   for a per-sample false-alarm rate or a per-run probability of any false alarm.
//! * [`metrics`] (std): per-sample / per-run false-alarm rates, detection rate, delay mean / median /
//!   p90, ARL0, with Clopper–Pearson, Wilson, batch-means and order-statistic intervals; mergeable.
//! * [`bootstrap`] (std): circular block bootstrap of a dependent statistic's quantiles (thresholds
//!   and their intervals from one fault-free recording), Politis–White block length.
//! * [`scoring`] (std): exceedance scores, ROC points from per-run scores, the per-sample rate over
//!   runs with runs as batches.
//! * [`isolate`] (std): ratios after/before of physical parameters, band and delta-method interval
//!   rules, fault size, signature matching (SPEC 6).
//! * [`diagnostics`] (std): do the tests' assumptions hold? Autocorrelation with bands, Ljung–Box,
//!   Jarque–Bera, a CUSUM of squares, and a verdict ([`diagnostics::diagnose`]).
//! * [`whiten`] (std): AR prewhitening ([`Whitened`], Yule–Walker / Levinson–Durbin, order by BIC)
//!   and an EWMA scale ([`Scaled`]) as wrappers of any residual test.
//!
//! ## Features
//!
//! `std` (default) brings statrs: nominal thresholds, [`quantiles`], [`metrics`], [`isolate`].
//! Without it the crate is `no_std` + `alloc`; the residual tests, [`Persistent`], [`TestSpec`] and
//! [`calibrate`] still build, and an α-based nominal threshold is refused with
//! `FdiError::Unsupported` — pass `Threshold::Calibrated(bounds)` (the sequential tests' nominal `h`
//! needs no quantile and still works).
//!
//! ## End to end
//!
//! Calibrate a χ² test and a CUSUM on fault-free runs for a 1 % per-sample false-alarm rate, then
//! score a run with a residual variance step:
//!
//! ```
//! use fdi_tests::calibrate::{CalibrationTarget, Calibrator, SketchConfig};
//! use fdi_tests::metrics::{Metrics, RunScore, ScoringConfig};
//! use fdi_tests::{build_bank, ChiSquareConfig, CusumConfig, Mode, Reference, TestSpec, Threshold};
//! use fdi_traits::testing::{rng, standard_normal};
//! use fdi_traits::Observation;
//!
//! let reference = Reference::Window { start: 100, len: 500 };
//! let mut specs = vec![
//!     TestSpec::ChiSquare(ChiSquareConfig { window: 20, mode: Mode::Upper, reference,
//!                                           ..Default::default() }),
//!     TestSpec::Cusum(CusumConfig { reference, restart: false, ..Default::default() }),
//! ];
//! let (n, k_fault) = (2000u64, 1500u64);
//!
//! // 1. Fault-free runs: collect every monitoring statistic (never-alarming copies).
//! let mut cals = vec![Calibrator::new(SketchConfig::default()).unwrap(); specs.len()];
//! let calib: Vec<_> = specs.iter().map(|s| s.for_calibration()).collect();
//! let mut bank = build_bank::<f32>(&calib).unwrap();
//! for run in 0..20 {
//!     let mut r = rng(run);
//!     bank.iter_mut().for_each(|t| t.reset());
//!     for k in 0..n {
//!         let e = (1e-6 * standard_normal(&mut r)) as f32;     // σ = 1 µm
//!         for (t, c) in bank.iter_mut().zip(cals.iter_mut()) {
//!             c.push_decision(&t.update(&Observation::of_residual(k, e)));
//!         }
//!     }
//!     cals.iter_mut().for_each(|c| c.finish_run());
//! }
//! for (s, c) in specs.iter_mut().zip(&cals) {
//!     let b = c.bounds(s.calibration_mode(), CalibrationTarget::PerSampleRate(0.01)).unwrap();
//!     s.set_threshold(Threshold::Calibrated(b));
//! }
//!
//! // 2. A faulty run: σ doubles at k_fault.
//! let mut bank = build_bank::<f32>(&specs).unwrap();
//! let score = ScoringConfig { monitor_start: 600, fault_at: Some(k_fault), horizon: 400,
//!                             batch_len: 200 };
//! let mut scores: Vec<RunScore> = specs.iter().map(|_| RunScore::new(score)).collect();
//! let mut r = rng(99);
//! for k in 0..n {
//!     let sigma = if k < k_fault { 1e-6 } else { 2e-6 };
//!     let obs = Observation::of_residual(k, (sigma * standard_normal(&mut r)) as f32);
//!     for (t, s) in bank.iter_mut().zip(scores.iter_mut()) {
//!         s.observe(k, &t.update(&obs));
//!     }
//! }
//! for (spec, s) in specs.iter().zip(scores) {
//!     let mut m = Metrics::default();
//!     m.add(&s.finish());
//!     let sum = m.summary(0.95, 1e-4).unwrap();
//!     let fa = sum.per_sample_false_alarm.unwrap().rate;
//!     assert!(fa < 0.05, "{}: false-alarm rate {fa}", spec.name());
//!     if spec.name() == "chi2" {
//!         // the χ² window sees σ² × 4 within a few samples
//!         assert_eq!(sum.detection.unwrap().events, 1);
//!         assert!(sum.delay.unwrap().mean < 0.01);
//!     }
//! }
//! ```
#![cfg_attr(not(any(feature = "std", test)), no_std)]

extern crate alloc;

pub mod bank;
#[cfg(feature = "std")]
pub mod bootstrap;
pub mod calibrate;
pub mod common;
pub mod cusum;
#[cfg(feature = "std")]
pub mod diagnostics;
pub mod glr;
#[cfg(feature = "std")]
pub mod isolate;
#[cfg(feature = "std")]
pub mod metrics;
pub mod page_hinkley;
pub mod param_change;
pub mod persist;
#[cfg(feature = "std")]
pub mod quantiles;
mod ring;
#[cfg(feature = "std")]
pub mod scoring;
#[cfg(feature = "std")]
mod special;
#[cfg(feature = "std")]
pub mod whiten;
pub mod window;
mod window_lanes;

pub use bank::{TestSpec, build_bank};
pub use calibrate::{CalibrationTarget, Calibrator, QuantileSketch, SketchConfig};
pub use common::{Mode, NanPolicy, Reference, ResidualInput, Threshold};
pub use cusum::{Cusum, CusumConfig, CusumVariance, CusumVarianceConfig};
pub use glr::{Glr, GlrConfig};
pub use page_hinkley::{PageHinkley, PageHinkleyConfig};
pub use param_change::{ParamReference, ParameterChange, ParameterChangeConfig};
pub use persist::{PersistenceConfig, Persistent};
#[cfg(feature = "std")]
pub use whiten::{EwmaScale, ScaleConfig, Scaled, WhitenConfig, Whitened};
pub use window::{
    ChiSquare, ChiSquareConfig, Fisher, FisherConfig, FisherForm, Student, StudentConfig,
};
