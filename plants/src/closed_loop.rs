//! A [`PhysicalPlant`] in closed loop with the reference controller: itself an [`fdi_traits::Plant`].
//!
//! # Per sample k (SPEC 3.4, steps 1, 2 and 6)
//! 1. read the plant's true outputs at k: the gap Δz(k) (output 0) and the current Δi(k) (output 1);
//! 2. measure: y(k) = Δz(k) + σ·n(k), then the schedule's sensor faults (see the measurement rules
//!    below);
//! 3. the controller computes Δv(k) = PID(y(k)) − Kc·Δi(k) + w(k) ([`PidController`]); the current is
//!    fed back noise-free (SPEC 2.3);
//! 4. the plant is advanced from k to k + 1 holding Δv(k) (and the passed-through inputs, e.g. f_d).
//!
//! # Inputs and outputs
//! Inputs: `[w, …]` — w is the excitation voltage added to Δv (V); the plant's further inputs follow
//! (for the MLV: f_d, N). Only w is required: missing trailing inputs are 0.
//! Outputs (indices [`Y_MEAS`], [`U`], [`CURRENT`], [`Y_TRUE`]):
//! `[y_meas(k), Δv(k), Δi(k), Δz_true(k)]`, named e.g. `["dz_meas", "dv", "di", "dz"]` for the MLV.
//!
//! # Measurement noise and sensor faults
//! Noise: white Gaussian with σ = [`ClosedLoopConfig::noise_std`] (0 allowed: deterministic), one
//! `StandardNormal` draw per sample from the `rng` passed to `step`, drawn whether or not a sensor
//! fault is active; optionally coloured (ARMA, σ its stationary standard deviation), with a slowly
//! varying variance and an ADC ([`ClosedLoopConfig::noise`], [`crate::noise`]). The controller sees
//! the measured (noisy, quantised) value, so the noise reaches Δv through the loop; the excitation
//! w(k) is added to the controller output (step 3), as a probe signal on a real rig is. Sensor faults come from the plant's fault schedule: bias and drift add to y;
//! stuck-at holds the last finite measured value from before the episode; **dropout** reports NaN in
//! `y_meas` (a missing sample: the detector's NaN policy applies) while the controller — which must
//! not see NaN — holds the last finite measured value.
//!
//! # Stability
//! [`ClosedLoop::new`] checks the discrete closed loop (exact ZOH of the plant's linearisation plus
//! the controller states I, D, y(k−1); [`ClosedLoopLinear`]) for the nominal parameters, each
//! parameter fault alone and all together at full size, and refuses a spectral radius ≥ 1 with
//! [`FdiError::Unstable`] unless [`ClosedLoopConfig::allow_unstable`] is set.
//!
//! ```
//! use fdi_plants::{ClosedLoop, ClosedLoopConfig, Mlv, MlvConfig, closed_loop};
//! use fdi_traits::Plant;
//! use rand::SeedableRng;
//! let mut cl = ClosedLoop::new(Mlv::new(MlvConfig::default()).unwrap(),
//!                              ClosedLoopConfig::default()).unwrap();
//! assert_eq!(cl.output_names(), ["dz_meas", "dv", "di", "dz"]);
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
//! let mut y = [0.0; 4];
//! for k in 0..100 {
//!     cl.step(k, &[1.0], &mut y, &mut rng).unwrap(); // 1 V step on w
//! }
//! assert!(y[closed_loop::Y_TRUE].abs() < 1e-4);       // held near the operating gap
//! ```

use alloc::boxed::Box;
use alloc::format;
use alloc::vec;
use alloc::vec::Vec;
use core::any::Any;

use fdi_traits::arith::finite_mask_of;
use fdi_traits::{FdiError, LanePlant, LaneRngs, Lanes, Plant};

use crate::controller::{ClosedLoopLinear, PidConfig, PidController, PidState};
use crate::measurement::Measurement;
use crate::noise::NoiseModel;
use crate::plant::{LanePhysical, MAX_LANES, PhysicalPlant, fault_cases};

/// Output index of the measured gap y_meas(k) (NaN during a sensor dropout).
pub const Y_MEAS: usize = 0;
/// Output index of the controller output Δv(k) (V), the plant input that a detector identifies from.
pub const U: usize = 1;
/// Output index of the current Δi(k) (A).
pub const CURRENT: usize = 2;
/// Output index of the true gap Δz(k) (m).
pub const Y_TRUE: usize = 3;
/// Number of outputs of a [`ClosedLoop`].
pub const N_OUTPUTS: usize = 4;

/// Configuration of a [`ClosedLoop`]. `Default`: SPEC 2.3's controller, σ = 1 µm (SPEC 7), stability
/// check on.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct ClosedLoopConfig {
    /// Controller gains.
    pub controller: PidConfig,
    /// Standard deviation σ of the white Gaussian noise on the measured output, in its units (m for
    /// the MLV gap). Finite and ≥ 0.
    pub noise_std: f64,
    /// Coloured noise, ADC and variance drift of the measurement path ([`crate::noise`]; default:
    /// none, white noise of σ = `noise_std`). σ stays the noise's (stationary) standard deviation.
    pub noise: NoiseModel,
    /// Build the loop even when its linearisation is unstable (spectral radius ≥ 1).
    pub allow_unstable: bool,
}

impl Default for ClosedLoopConfig {
    fn default() -> Self {
        ClosedLoopConfig {
            controller: PidConfig::default(),
            noise_std: 1e-6,
            noise: NoiseModel::default(),
            allow_unstable: false,
        }
    }
}

/// A plant in closed loop with the reference controller (module docs).
#[derive(Clone, Debug)]
pub struct ClosedLoop<P> {
    plant: P,
    cfg: ClosedLoopConfig,
    pid: PidController,
    meas: Measurement,
    /// Last finite measured value: what the controller sees during a dropout.
    y_ctrl: f64,
    py: Vec<f64>,
    pu: Vec<f64>,
    names: [&'static str; N_OUTPUTS],
}

impl<P: PhysicalPlant> ClosedLoop<P> {
    /// Wraps `plant` (needs ≥ 2 outputs [measured, current] and the actuator as input 0), validates
    /// the configuration and checks closed-loop stability (module docs).
    pub fn new(plant: P, cfg: ClosedLoopConfig) -> Result<Self, FdiError> {
        if plant.n_outputs() < 2 || plant.n_inputs() < 1 {
            return Err(FdiError::Unsupported {
                what: "ClosedLoop",
                reason: format!(
                    "plant `{}` must have outputs [measured, current, …] and the actuator as input 0; it has {} outputs and {} inputs",
                    plant.name(),
                    plant.n_outputs(),
                    plant.n_inputs()
                ),
            });
        }
        let dt = plant.dt();
        let pid = PidController::new(&cfg.controller, dt)?;
        let meas = Measurement::new(cfg.noise_std, &cfg.noise, dt, plant.faults())?;
        if !cfg.allow_unstable {
            for (label, factors) in fault_cases(plant.fault_parameters(), plant.faults()) {
                let lin = plant.linearise(&factors)?;
                let rho =
                    ClosedLoopLinear::new(&lin, &cfg.controller, dt)?.try_spectral_radius()?;
                if rho >= 1.0 {
                    return Err(FdiError::Unstable {
                        what: "closed loop",
                        reason: format!(
                            "`{}` with this controller at dt = {dt} s has spectral radius {rho:.6} ≥ 1 ({label}); change the gains or dt (ClosedLoopConfig::allow_unstable builds it anyway)",
                            plant.name()
                        ),
                    });
                }
            }
        }
        let out = plant.output_names();
        let names = [
            plant.measured_name(),
            plant.input_names()[0],
            out[1],
            out[0],
        ];
        Ok(ClosedLoop {
            py: vec![0.0; plant.n_outputs()],
            pu: vec![0.0; plant.n_inputs()],
            plant,
            cfg,
            pid,
            meas,
            y_ctrl: 0.0,
            names,
        })
    }

    /// The wrapped plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The wrapped plant, returned.
    pub fn into_inner(self) -> P {
        self.plant
    }

    /// The controller.
    pub fn controller(&self) -> &PidController {
        &self.pid
    }

    /// The configuration.
    pub fn config(&self) -> &ClosedLoopConfig {
        &self.cfg
    }

    /// The discrete closed loop of the plant's linearisation with factors `factors` (noise-free).
    pub fn linear(&self, factors: &[f64]) -> Result<ClosedLoopLinear, FdiError> {
        let lin = self.plant.linearise(factors)?;
        ClosedLoopLinear::new(&lin, &self.cfg.controller, self.plant.dt())
    }
}

impl<P: PhysicalPlant + 'static> Plant for ClosedLoop<P> {
    fn dt(&self) -> f64 {
        self.plant.dt()
    }

    fn n_inputs(&self) -> usize {
        self.plant.n_inputs()
    }

    fn n_outputs(&self) -> usize {
        N_OUTPUTS
    }

    #[inline]
    fn step(
        &mut self,
        k: u64,
        u: &[f64],
        y: &mut [f64],
        rng: &mut dyn rand::Rng,
    ) -> Result<(), FdiError> {
        check_step(k, u, u.len(), self.pu.len(), y.len())?;
        self.plant.output(&mut self.py);
        let truth = self.py[0];
        let current = self.py[1];
        let ym = self.meas.measure(k, truth, rng);
        if ym.is_finite() {
            self.y_ctrl = ym;
        }
        let dv = self.pid.update(self.y_ctrl, current, u[0]);
        self.pu[0] = dv;
        for j in 1..self.pu.len() {
            self.pu[j] = u.get(j).copied().unwrap_or(0.0);
        }
        y[Y_MEAS] = ym;
        y[U] = dv;
        y[CURRENT] = current;
        y[Y_TRUE] = truth;
        self.plant.advance(k, &self.pu, rng)
    }

    fn reset(&mut self) {
        self.plant.reset();
        self.pid.reset();
        self.meas.reset();
        self.y_ctrl = 0.0;
    }

    fn output_names(&self) -> &[&'static str] {
        &self.names
    }

    fn as_any(&self) -> Option<&dyn Any> {
        Some(self)
    }

    /// Loops of one controller (the same gains and period) around plants whose physics has a
    /// lock-step form ([`PhysicalPlant::lanes`]): [`ClosedLoopLanes`]. Otherwise `None`.
    fn lanes(&self, others: &[&dyn Plant]) -> Option<Box<dyn LanePlant>> {
        if others.len() >= MAX_LANES {
            return None;
        }
        let mut loops: Vec<&ClosedLoop<P>> = vec![self];
        for o in others {
            let c = o.as_any()?.downcast_ref::<ClosedLoop<P>>()?;
            if c.cfg.controller != self.cfg.controller
                || c.plant.dt().to_bits() != self.plant.dt().to_bits()
                || c.pu.len() != self.pu.len()
                || c.py.len() != self.py.len()
            {
                return None;
            }
            loops.push(c);
        }
        let phys_others: Vec<&dyn Any> = loops[1..].iter().map(|c| &c.plant as &dyn Any).collect();
        let phys = self.plant.lanes(&phys_others)?;
        if phys.width() != loops.len() {
            return None;
        }
        let state = |l: usize| loops.get(l).map_or([0.0; 3], |c| c.pid.state());
        let lane = |i: usize| Lanes(core::array::from_fn(|l| state(l)[i]));
        Some(Box::new(ClosedLoopLanes {
            pid: self.pid.clone(),
            st: PidState {
                integ: lane(0),
                d_prev: lane(1),
                y_prev: lane(2),
            },
            meas: loops.iter().map(|c| c.meas.clone()).collect(),
            y_ctrl: core::array::from_fn(|l| loops.get(l).map_or(0.0, |c| c.y_ctrl)),
            py: vec![0.0; loops.len() * self.py.len()],
            pu: vec![0.0; loops.len() * self.pu.len()],
            n_py: self.py.len(),
            n_pu: self.pu.len(),
            phys,
        }))
    }
}

/// The argument checks of a closed-loop step, scalar or in lock-step: one loop's `n_u` inputs
/// (1 ≤ n_u ≤ `n_pu`, the plant's inputs) and `n_y` outputs ([`N_OUTPUTS`]), every input finite.
fn check_step(k: u64, u: &[f64], n_u: usize, n_pu: usize, n_y: usize) -> Result<(), FdiError> {
    if n_u == 0 || n_u > n_pu {
        return Err(FdiError::DimensionMismatch {
            what: "closed-loop inputs [w, …]",
            expected: n_pu,
            found: n_u,
        });
    }
    if n_y != N_OUTPUTS {
        return Err(FdiError::DimensionMismatch {
            what: "closed-loop outputs",
            expected: N_OUTPUTS,
            found: n_y,
        });
    }
    // One branch-free pass: the inputs are a few values per lane and almost always finite.
    if finite_mask_of(u) == 0 {
        return Err(FdiError::NonFinite {
            what: "closed-loop input",
            step: k,
        });
    }
    Ok(())
}

/// One f64 lane per loop.
type Lane = Lanes<f64, MAX_LANES>;

/// One lane's share `n / width` of a lane-major slice of `n` values, or `usize::MAX` (a mismatch)
/// if `width` does not divide `n`. The widths a group has are divisions by constants, not the
/// 64-bit division (tens of cycles) that a per-sample `n / width` was.
#[inline(always)]
fn per_lane(n: usize, width: usize) -> usize {
    let q = match width {
        1 => n,
        2 => n / 2,
        3 => n / 3,
        4 => n / 4,
        _ => n / width.max(1),
    };
    if q * width == n { q } else { usize::MAX }
}

/// Up to [`MAX_LANES`] closed loops of one controller in lock-step ([`ClosedLoop`]'s
/// [`Plant::lanes`]): the controller runs in lane registers through the one kernel
/// [`PidController::step`] and the physics through its own lane form; each lane keeps its own
/// measurement path (its noise draws from its own generator, its sensor faults, its ADC) and its
/// own last finite measurement, exactly as [`ClosedLoop::step`] does.
struct ClosedLoopLanes {
    pid: PidController,
    st: PidState<Lane>,
    meas: Vec<Measurement>,
    y_ctrl: [f64; MAX_LANES],
    phys: Box<dyn LanePhysical>,
    /// The physics' outputs and inputs, lane-major.
    py: Vec<f64>,
    pu: Vec<f64>,
    n_py: usize,
    n_pu: usize,
}

impl LanePlant for ClosedLoopLanes {
    fn width(&self) -> usize {
        self.meas.len()
    }

    #[inline]
    fn step(
        &mut self,
        k: u64,
        u: &[f64],
        y: &mut [f64],
        rngs: &mut dyn LaneRngs,
    ) -> Result<(), FdiError> {
        let width = self.meas.len();
        // Lane-major slices: one lane's counts (a remainder is a mismatch too).
        let m = per_lane(u.len(), width);
        check_step(k, u, m, self.n_pu, per_lane(y.len(), width))?;
        self.phys.output(&mut self.py);
        let (mut yc, mut cur, mut w) = (Lane::splat(0.0), Lane::splat(0.0), Lane::splat(0.0));
        for (l, meas) in self.meas.iter_mut().enumerate() {
            let truth = self.py[l * self.n_py];
            let current = self.py[l * self.n_py + 1];
            let ym = meas.measure(k, truth, rngs.lane(l));
            if ym.is_finite() {
                self.y_ctrl[l] = ym;
            }
            (yc.0[l], cur.0[l], w.0[l]) = (self.y_ctrl[l], current, u[l * m]);
            let out = &mut y[l * N_OUTPUTS..(l + 1) * N_OUTPUTS];
            out[Y_MEAS] = ym;
            out[CURRENT] = current;
            out[Y_TRUE] = truth;
        }
        let dv = self.pid.step(&mut self.st, yc, cur, w);
        // The plant's inputs: the controller's, then the lane's further inputs, zeros past them.
        for ((pu, ul), (l, yl)) in self
            .pu
            .chunks_exact_mut(self.n_pu)
            .zip(u.chunks_exact(m))
            .zip(y.chunks_exact_mut(N_OUTPUTS).enumerate())
        {
            pu[0] = dv.0[l];
            // (One select per element, not `copy_from_slice` + `fill`: those become a `memcpy`
            // and a `memset` call per lane for one or two values.)
            for (j, p) in pu.iter_mut().enumerate().skip(1) {
                *p = if j < m { ul[j] } else { 0.0 };
            }
            yl[U] = dv.0[l];
        }
        self.phys.advance(k, &self.pu, rngs)
    }
}
