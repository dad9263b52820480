//! # fdi-plants — simulated plants, the reference loop, excitation and faults
//!
//! The physical truth of fdi, in `f64` (SPEC 2, 9):
//!
//! | item | what |
//! |---|---|
//! | [`Mlv`] ([`MlvConfig`], [`MlvParams`], [`MlvVariant`]) | the magnetic levitation vehicle of the seed paper: `Paper` (eq. 28), `Linearised` (eqs. 22–26), `Nonlinear` (eqs. 19–21 with SPEC 2.1's consistent constants) |
//! | [`MlvPaper2Map`], [`MlvFull3Map`] ([`models`]) | the MLV's physical maps (SPEC 6) for fdi-delta's plant-agnostic `SecondOrder` (with tm = L0/R: `paper2`) and `Full3`; [`MlvPaper2Model`], [`MlvFull3Model`] and their constructors combine structure and map with `Mapped` |
//! | [`DcMotor`] ([`DcMotorConfig`]), [`DcMotorMap`], [`DcMotorModel`] | a second, open-loop-stable plant; its physical map to R, L, b and its identification model `Mapped<SecondOrder, DcMotorMap>` ([`dc_motor_model`]) |
//! | [`PhysicalPlant`] | the bare physics: output / advance split, faults, linearisation |
//! | [`ClosedLoop`] ([`ClosedLoopConfig`]) | plant + SPEC 2.3's reference controller + measurement path: an [`fdi_traits::Plant`] with input `[w, …]` and outputs `[y_meas, Δv, Δi, Δz]` |
//! | [`OpenLoop`] ([`OpenLoopConfig`]) | plant + measurement path, refusing unstable plants unless allowed |
//! | [`PidController`] ([`PidConfig`]), [`ClosedLoopLinear`] | the reference controller; the augmented discrete closed loop for pole checks |
//! | [`noise`] ([`NoiseModel`]) | the measurement path's options beyond white noise: ARMA coloured noise (σ its stationary std), ADC quantisation and saturation, a slowly varying variance |
//! | [`excitation`] | PRBS (SPEC 2.3's LFSR), steps, sines, white noise, all sample-indexed |
//! | [`faults`] | parameter faults compiled for the per-sample path; schedule splitting |
//! | [`integrate`], [`lti`] | RK4 with sub-steps; exact ZOH in fixed-size storage |
//!
//! Faults are data: a [`FaultSchedule`](fdi_traits::FaultSchedule) given to the plant's config holds
//! parameter faults (MLV: `"R"`, `"L0"`; DC motor: `"R"`, `"b"`; other names are rejected at
//! construction) and sensor faults on the measured output (bias, drift, stuck-at, dropout), which the
//! loop wrapper applies. The step from k to k + 1 uses the faulty parameters when
//! k ≥ k_f = round(t_f/dt) (SPEC 3.4).
//!
//! The MLV is open-loop unstable, so the bare [`Mlv`] is not an [`fdi_traits::Plant`]; it becomes one
//! in a [`ClosedLoop`] (stability-checked) or in an [`OpenLoop`] that refuses it unless
//! `allow_unstable` is set.
//!
//! Per-sample cost (release, no detector, measured with `examples/closed_loop_timing.rs`): closed-loop
//! `Paper` 24–30 ns, `Linearised` 22 ns, `Nonlinear` (RK4, 4 sub-steps) 210–250 ns. No per-sample heap
//! allocation: state, Φ and Γ are fixed-size nalgebra matrices; the ZOH is recomputed (allocating) only
//! when the fault factors change.
//!
//! Each plant brings the [`PhysicalMap`](fdi_traits::PhysicalMap) that turns a structure's model
//! parameters into its physical ones; the structures themselves (fdi-delta) know no plant.
//!
//! Feature `serde`: serde derives on every config (unknown keys are errors). Adding a plant:
//! `docs/adding-a-plant.md` (its code runs as doctests of the `fdi` crate, which also registers
//! the guide's plant as a plug-in).
//!
//! ## End to end: the reference scenario's plant, closed loop, PRBS, a fault at 10 ms
//! ```
//! use fdi_plants::excitation::{Excitation, ExcitationConfig, PrbsConfig, Signal};
//! use fdi_plants::{closed_loop, ClosedLoop, ClosedLoopConfig, Mlv, MlvConfig};
//! use fdi_traits::{FaultEvent, FaultSchedule, FaultShape, Plant};
//! use rand::SeedableRng;
//!
//! let dt = 1e-4;
//! let faults = FaultSchedule::new(vec![
//!     FaultEvent::parameter("R", 1.9, 0.01, FaultShape::Step),
//!     FaultEvent::parameter("L0", 1.9, 0.01, FaultShape::Step),
//! ]);
//! let mlv = Mlv::new(MlvConfig { dt, faults, ..Default::default() })?;
//! let mut plant = ClosedLoop::new(mlv, ClosedLoopConfig::default())?; // σ = 1 µm, SPEC 2.3 gains
//! let mut w = Excitation::new(&ExcitationConfig::Prbs(PrbsConfig::default()), dt)?; // ±1 V, 2 ms
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
//! let mut y = [0.0; closed_loop::N_OUTPUTS];
//! let mut peak: f64 = 0.0;
//! for k in 0..400 {
//!     plant.step(k, &[w.value(k)], &mut y, &mut rng)?;
//!     peak = peak.max(y[closed_loop::Y_TRUE].abs());
//! }
//! // The loop holds the gap within some tens of µm of z0 (1.5 mm) while ±1 V excites it.
//! assert!(peak > 1e-6 && peak < 1e-4, "peak |Δz| = {peak:e}");
//! assert_eq!(plant.output_names(), ["dz_meas", "dv", "di", "dz"]);
//! # Ok::<(), fdi_traits::FdiError>(())
//! ```

extern crate alloc;

pub mod closed_loop;
pub mod controller;
pub mod dc_motor;
pub mod excitation;
pub mod faults;
pub mod integrate;
pub mod lti;
mod measurement;
pub mod mlv;
pub mod models;
pub mod noise;
pub mod open_loop;
pub mod plant;

pub use closed_loop::{ClosedLoop, ClosedLoopConfig};
pub use controller::{ClosedLoopLinear, PidConfig, PidController, ReferenceController};
pub use dc_motor::{
    DC_MOTOR_FAULT_PARAMETERS, DcMotor, DcMotorConfig, DcMotorMap, DcMotorModel,
    DcMotorModelConfig, DcMotorParams, DcMotorRoot, dc_motor_model, dc_motor_physical,
};
pub use mlv::{MLV_FAULT_PARAMETERS, Mlv, MlvConfig, MlvParams, MlvVariant};
pub use models::{
    MlvFull3Map, MlvFull3Model, MlvPaper2Map, MlvPaper2Model, mlv_full3_model, mlv_paper2_model,
};
pub use noise::NoiseModel;
pub use open_loop::{OpenLoop, OpenLoopConfig};
pub use plant::{LinearModel, PhysicalPlant};
