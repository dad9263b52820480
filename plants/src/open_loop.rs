//! A [`PhysicalPlant`] driven open loop: an [`fdi_traits::Plant`] whose inputs go straight to the
//! plant. Refuses an open-loop-unstable plant unless explicitly allowed.
//!
//! # Inputs and outputs
//! Inputs: the plant's own (`[v, τ_L]` for the DC motor; only the first is required, missing
//! trailing inputs are 0). Outputs: `[y_meas(k), true outputs…]`, e.g. `["w_meas", "w", "i"]` for the
//! DC motor; y_meas is output 0 plus noise and the schedule's sensor faults, with the same rules as
//! [`ClosedLoop`](crate::ClosedLoop) (one `StandardNormal` draw per sample when σ > 0; dropout = NaN; the options of
//! [`OpenLoopConfig::noise`]).
//!
//! # Stability
//! [`OpenLoop::new`] computes the poles of the plant's linearisation for the nominal parameters, each
//! parameter fault alone and all together at full size; a pole with real part ≥ 0 is refused with
//! [`FdiError::Unstable`] unless [`OpenLoopConfig::allow_unstable`] is set. The MLV is refused:
//!
//! ```
//! use fdi_plants::{Mlv, MlvConfig, OpenLoop, OpenLoopConfig};
//! use fdi_traits::FdiError;
//! let mlv = Mlv::new(MlvConfig::default()).unwrap();
//! let err = OpenLoop::new(mlv.clone(), OpenLoopConfig::default()).unwrap_err();
//! assert!(matches!(err, FdiError::Unstable { .. }));
//! // …unless asked for explicitly:
//! let ol = OpenLoop::new(mlv, OpenLoopConfig { allow_unstable: true, ..Default::default() });
//! assert!(ol.is_ok());
//! ```

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::{FdiError, Plant};

use crate::measurement::Measurement;
use crate::noise::NoiseModel;
use crate::plant::{PhysicalPlant, fault_cases};

/// Configuration of an [`OpenLoop`]. `Default`: no noise, stability check on.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct OpenLoopConfig {
    /// Simulate even when the plant is open-loop unstable.
    pub allow_unstable: bool,
    /// σ of the white Gaussian noise on the measured output 0 (its units). Finite and ≥ 0.
    pub noise_std: f64,
    /// Coloured noise, ADC and variance drift of the measurement path ([`crate::noise`]).
    pub noise: NoiseModel,
}

/// A plant driven open loop (module docs).
#[derive(Clone, Debug)]
pub struct OpenLoop<P> {
    plant: P,
    meas: Measurement,
    py: Vec<f64>,
    pu: Vec<f64>,
    names: Vec<&'static str>,
}

impl<P: PhysicalPlant> OpenLoop<P> {
    /// Wraps `plant`; refuses an unstable one unless `cfg.allow_unstable` (module docs).
    pub fn new(plant: P, cfg: OpenLoopConfig) -> Result<Self, FdiError> {
        if plant.n_outputs() < 1 || plant.n_inputs() < 1 {
            return Err(FdiError::Unsupported {
                what: "OpenLoop",
                reason: format!(
                    "plant `{}` needs at least one input and one output",
                    plant.name()
                ),
            });
        }
        let meas = Measurement::new(cfg.noise_std, &cfg.noise, plant.dt(), plant.faults())?;
        if !cfg.allow_unstable {
            for (label, factors) in fault_cases(plant.fault_parameters(), plant.faults()) {
                let lin = plant.linearise(&factors)?;
                let worst = lin
                    .try_poles()?
                    .iter()
                    .map(|p| p.re)
                    .fold(f64::NEG_INFINITY, f64::max);
                if worst >= 0.0 {
                    return Err(FdiError::Unstable {
                        what: "open-loop plant",
                        reason: format!(
                            "`{}` has a pole with real part {worst:.4} s⁻¹ ≥ 0 ({label}); run it in a ClosedLoop, or set OpenLoopConfig::allow_unstable = true to simulate it open loop anyway",
                            plant.name()
                        ),
                    });
                }
            }
        }
        let mut names = vec![plant.measured_name()];
        names.extend_from_slice(plant.output_names());
        Ok(OpenLoop {
            py: vec![0.0; plant.n_outputs()],
            pu: vec![0.0; plant.n_inputs()],
            plant,
            meas,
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
}

impl<P: PhysicalPlant> Plant for OpenLoop<P> {
    fn dt(&self) -> f64 {
        self.plant.dt()
    }

    fn n_inputs(&self) -> usize {
        self.plant.n_inputs()
    }

    fn n_outputs(&self) -> usize {
        self.plant.n_outputs() + 1
    }

    #[inline]
    fn step(
        &mut self,
        k: u64,
        u: &[f64],
        y: &mut [f64],
        rng: &mut dyn rand::Rng,
    ) -> Result<(), FdiError> {
        if u.is_empty() || u.len() > self.pu.len() {
            return Err(FdiError::DimensionMismatch {
                what: "open-loop inputs",
                expected: self.pu.len(),
                found: u.len(),
            });
        }
        if y.len() != self.py.len() + 1 {
            return Err(FdiError::DimensionMismatch {
                what: "open-loop outputs",
                expected: self.py.len() + 1,
                found: y.len(),
            });
        }
        self.plant.output(&mut self.py);
        y[0] = self.meas.measure(k, self.py[0], rng);
        y[1..].copy_from_slice(&self.py);
        for j in 0..self.pu.len() {
            self.pu[j] = u.get(j).copied().unwrap_or(0.0);
        }
        self.plant.advance(k, &self.pu, rng)
    }

    fn reset(&mut self) {
        self.plant.reset();
        self.meas.reset();
    }

    fn output_names(&self) -> &[&'static str] {
        &self.names
    }
}
