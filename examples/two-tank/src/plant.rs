//! The plant: two cascaded tanks, pump into tank 1, tank 1 drains into tank 2, tank 2 drains out.
//!
//! # Equations
//! Tank cross-sections A1, A2 (m²), outlet areas a1, a2 (m², the scenario keys `area1`, `area2`),
//! operating levels h10, h20 (m), g = 9.81 m/s². Torricelli's outlet law q = a·√(2 g h), linearised
//! about the operating levels, gives the outlet conductances
//!
//! ```text
//! c_i = dq_i/dh_i = a_i·√(g/(2 h_i0))        (m²/s)
//! ```
//!
//! and with the pump flow deviation u (m³/s) and the level deviations h1, h2 (m):
//!
//! ```text
//! A1 h1' = u − c1 h1
//! A2 h2' = c1 h1 − c2 h2,          y = h2 + noise
//! H2/U = b0/(s² + a1 s + a0),  a1 = c1/A1 + c2/A2,  a0 = c1 c2/(A1 A2),  b0 = c1/(A1 A2)
//! ```
//!
//! which is exactly fdi's built-in `second_order` structure (model names `a0, a1, b0`). The poles
//! −c1/A1 and −c2/A2 are real and negative: the plant is open-loop stable, so it runs in fdi-plants'
//! [`OpenLoop`] (which adds the measurement noise and the sensor faults exactly as for the built-in
//! DC motor). Input 0 of the loop is the excitation w(k): the pump's operating flow is constant, so
//! its deviation is u = w (no controller; `applied: None`).
//!
//! # Faults
//! `area1`, `area2`: the outlet areas. A clog is a factor < 1. The fault scales the linearised
//! conductance c_i about the *nominal* operating point (the small-signal model the detector sees);
//! the slow drift of the operating levels that a real clog also causes is not modelled.
//!
//! # Physical map
//! From the estimated (a0, a1, b0) with A1, A2, h10, h20 known: c1 = b0·A1·A2, c2 = a0/b0, then
//! a_i = c_i/√(g/(2 h_i0)) ([`TwoTankMap`]). a1 is not needed (it is redundant).
//!
//! ```
//! use fdi_example_two_tank::{TwoTankConfig, TwoTankMap};
//! use fdi_traits::PhysicalMap;
//! let c = TwoTankConfig::default();
//! let [a0, a1, b0] = c.model([1.0, 1.0]);
//! let map = TwoTankMap::new(&c);
//! let mut areas = [0.0; 2];
//! map.physical(&[a0, a1, b0], &mut areas)?;
//! assert!((areas[0] - c.area1).abs() < 1e-12 * c.area1);
//! assert!((areas[1] - c.area2).abs() < 1e-12 * c.area2);
//! # Ok::<(), fdi_traits::FdiError>(())
//! ```

#![allow(non_snake_case)]

use std::sync::Arc;

use nalgebra::{DMatrix, Matrix2, Vector1, Vector2};
use serde::{Deserialize, Serialize};

use fdi::registry::{
    ConfigIssue, Identification, PlantContext, PlantPlugin, Signal, Signals, SimPlant,
};
use fdi_plants::lti::DiscreteLti;
use fdi_plants::plant::{LinearModel, PhysicalPlant};
use fdi_plants::{OpenLoop, OpenLoopConfig};
use fdi_traits::{FaultSchedule, FdiError, PhysicalMap};

/// Gravitational acceleration, m/s².
pub const G: f64 = 9.81;

/// The fault parameters, in factor order.
pub const FAULT_PARAMETERS: [&str; 2] = ["area1", "area2"];
const INPUT_NAMES: [&str; 1] = ["q_pump"];
const OUTPUT_NAMES: [&str; 2] = ["h2", "h1"];
static MODEL_NAMES: [&str; 3] = ["a0", "a1", "b0"];

/// `[plant.two_tank]`: the tank constants. `Default`: a lab-scale rig — tanks of 14 cm and 11 cm
/// diameter (A1 = 0.0154 m², A2 = 0.0095 m²), 10 mm outlets (8e-5 m²), both levels at 0.3 m
/// (q0 ≈ 1.94e-4 m³/s ≈ 11.6 l/min). Time constants A_i/c_i ≈ 47.6 s and 29.4 s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwoTankConfig {
    /// Cross-section of tank 1, m².
    pub A1: f64,
    /// Cross-section of tank 2, m².
    pub A2: f64,
    /// Outlet area of tank 1 (into tank 2), m².
    pub area1: f64,
    /// Outlet area of tank 2 (out of the rig), m².
    pub area2: f64,
    /// Operating level of tank 1, m.
    pub h10: f64,
    /// Operating level of tank 2, m; an equilibrium needs area1·√h10 = area2·√h20.
    pub h20: f64,
}

impl Default for TwoTankConfig {
    fn default() -> Self {
        TwoTankConfig {
            A1: 0.0154,
            A2: 0.0095,
            area1: 8e-5,
            area2: 8e-5,
            h10: 0.3,
            h20: 0.3,
        }
    }
}

impl TwoTankConfig {
    /// Outlet conductances [c1, c2] (m²/s) with the outlet areas scaled by `f`.
    pub fn conductances(&self, f: [f64; 2]) -> [f64; 2] {
        [
            f[0] * self.area1 * (G / (2.0 * self.h10)).sqrt(),
            f[1] * self.area2 * (G / (2.0 * self.h20)).sqrt(),
        ]
    }

    /// The true `second_order` parameters [a0, a1, b0] with the outlet areas scaled by `f`.
    pub fn model(&self, f: [f64; 2]) -> [f64; 3] {
        let [c1, c2] = self.conductances(f);
        let (A1, A2) = (self.A1, self.A2);
        [c1 * c2 / (A1 * A2), c1 / A1 + c2 / A2, c1 / (A1 * A2)]
    }

    /// The operating pump flow q0 = area1·√(2 g h10), m³/s.
    pub fn operating_flow(&self) -> f64 {
        self.area1 * (2.0 * G * self.h10).sqrt()
    }

    /// Checks every constant (finite, > 0) and that the operating point is an equilibrium
    /// (keys relative to `[plant.two_tank]`).
    pub fn check(&self) -> Result<(), ConfigIssue> {
        for (k, v) in [
            ("A1", self.A1),
            ("A2", self.A2),
            ("area1", self.area1),
            ("area2", self.area2),
            ("h10", self.h10),
            ("h20", self.h20),
        ] {
            ConfigIssue::positive(k, v)?;
        }
        for (k, a, big) in [
            ("area1", self.area1, self.A1),
            ("area2", self.area2, self.A2),
        ] {
            if a >= big {
                return Err(ConfigIssue::new(
                    k,
                    format!(
                        "an outlet must be smaller than its tank's cross-section ({big} m²), got {a}"
                    ),
                ));
            }
        }
        let h20 = self.h10 * (self.area1 / self.area2).powi(2);
        if ((self.h20 - h20) / h20).abs() > 1e-3 {
            return Err(ConfigIssue::new(
                "h20",
                format!(
                    "the operating point is no equilibrium: outflow of tank 2 must equal its inflow, area1·√h10 = area2·√h20, which needs h20 = {h20:.6} m, got {}",
                    self.h20
                ),
            ));
        }
        Ok(())
    }
}

/// The bare two-tank physics: an [`fdi_plants::plant::PhysicalPlant`] simulated by exact ZOH,
/// rediscretised when a fault changes the outlet areas. Outputs `[h2, h1]` (true levels), input
/// `[q_pump]`.
#[derive(Clone, Debug)]
pub struct TwoTank {
    cfg: TwoTankConfig,
    dt: f64,
    faults: FaultSchedule,
    x: Vector2<f64>,
    lti: DiscreteLti<2, 1>,
    cached: [f64; 2],
}

fn continuous(cfg: &TwoTankConfig, f: [f64; 2]) -> (Matrix2<f64>, nalgebra::Matrix2x1<f64>) {
    let [c1, c2] = cfg.conductances(f);
    // State [h1, h2].
    let a = Matrix2::new(-c1 / cfg.A1, 0.0, c1 / cfg.A2, -c2 / cfg.A2);
    let b = nalgebra::Matrix2x1::new(1.0 / cfg.A1, 0.0);
    (a, b)
}

impl TwoTank {
    /// Validates the constants, `dt` and the fault names (`area1`, `area2`); starts at the
    /// operating point (zero deviation).
    pub fn new(cfg: TwoTankConfig, dt: f64, faults: FaultSchedule) -> Result<Self, FdiError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0 s, got {dt}"),
            ));
        }
        cfg.check()
            .map_err(|i| FdiError::invalid("plant.two_tank", format!("{}: {}", i.key, i.reason)))?;
        faults.validate_parameters(&FAULT_PARAMETERS)?;
        let cached = factors(&faults, 0, dt);
        let (a, b) = continuous(&cfg, cached);
        let lti = DiscreteLti::from_continuous(&a, &b, dt)?;
        Ok(TwoTank {
            cfg,
            dt,
            faults,
            x: Vector2::zeros(),
            lti,
            cached,
        })
    }

    /// The level deviations [h1, h2], m.
    pub fn state(&self) -> Vector2<f64> {
        self.x
    }
}

fn factors(faults: &FaultSchedule, k: u64, dt: f64) -> [f64; 2] {
    FAULT_PARAMETERS.map(|p| faults.parameter_factor(p, k, dt))
}

impl PhysicalPlant for TwoTank {
    fn name(&self) -> &'static str {
        "two_tank"
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn input_names(&self) -> &'static [&'static str] {
        &INPUT_NAMES
    }
    fn output_names(&self) -> &'static [&'static str] {
        &OUTPUT_NAMES
    }
    fn measured_name(&self) -> &'static str {
        "h2_meas"
    }
    fn output(&self, y: &mut [f64]) {
        y[0] = self.x[1];
        y[1] = self.x[0];
    }
    fn advance(&mut self, k: u64, u: &[f64], _rng: &mut dyn rand::Rng) -> Result<(), FdiError> {
        if !u[0].is_finite() {
            return Err(FdiError::NonFinite {
                what: "two-tank pump flow",
                step: k,
            });
        }
        // The step from k to k + 1 uses the factors at k (SPEC 3.4); rediscretise only when they
        // change (`parameters_change_at` is also true at k = 0, which covers a run after a reset).
        if self.faults.parameters_change_at(k, self.dt) {
            let f = factors(&self.faults, k, self.dt);
            if f != self.cached {
                let (a, b) = continuous(&self.cfg, f);
                self.lti = DiscreteLti::from_continuous(&a, &b, self.dt)?;
                self.cached = f;
            }
        }
        self.x = self.lti.step(&self.x, &Vector1::new(u[0]));
        Ok(())
    }
    fn reset(&mut self) {
        self.x = Vector2::zeros();
    }
    fn fault_parameters(&self) -> &'static [&'static str] {
        &FAULT_PARAMETERS
    }
    fn faults(&self) -> &FaultSchedule {
        &self.faults
    }
    fn linearise(&self, factors: &[f64]) -> Result<LinearModel, FdiError> {
        let f: [f64; 2] = factors
            .try_into()
            .map_err(|_| FdiError::DimensionMismatch {
                what: "two-tank fault factors [area1, area2]",
                expected: 2,
                found: factors.len(),
            })?;
        let (a, b) = continuous(&self.cfg, f);
        Ok(LinearModel {
            a: DMatrix::from_column_slice(2, 2, a.as_slice()),
            b: DMatrix::from_column_slice(2, 1, b.as_slice()),
            // Outputs [h2, h1].
            c: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0, 0.0]),
        })
    }
}

/// The physical map of the `second_order` structure for the two tanks (module docs): model
/// parameters `a0, a1, b0` → outlet areas `area1, area2`, with A1, A2, h10, h20 known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoTankMap {
    A1: f64,
    A2: f64,
    /// √(g/(2 h_i0)), s⁻¹: outlet area × k_i = conductance c_i.
    k1: f64,
    k2: f64,
}

static PHYSICAL_NAMES: [&str; 2] = ["area1", "area2"];

impl TwoTankMap {
    /// The map for the known constants of `cfg`.
    pub fn new(cfg: &TwoTankConfig) -> Self {
        TwoTankMap {
            A1: cfg.A1,
            A2: cfg.A2,
            k1: (G / (2.0 * cfg.h10)).sqrt(),
            k2: (G / (2.0 * cfg.h20)).sqrt(),
        }
    }
}

impl PhysicalMap for TwoTankMap {
    fn physical_names(&self) -> &'static [&'static str] {
        &PHYSICAL_NAMES
    }
    fn model_names(&self) -> &'static [&'static str] {
        &MODEL_NAMES
    }
    fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
        if model.len() < 3 {
            return Err(FdiError::DimensionMismatch {
                what: "two-tank physical map input (a0, a1, b0)",
                expected: 3,
                found: model.len(),
            });
        }
        if out.len() != 2 {
            return Err(FdiError::DimensionMismatch {
                what: "two-tank physical output (area1, area2)",
                expected: 2,
                found: out.len(),
            });
        }
        let (a0, b0) = (model[0], model[2]);
        if !(a0.is_finite() && b0.is_finite() && a0 > 0.0 && b0 > 0.0) {
            return Err(FdiError::numerical(
                "two-tank physical map",
                format!(
                    "needs a0 = c1c2/(A1A2) > 0 and b0 = c1/(A1A2) > 0, got a0 = {a0:e}, b0 = {b0:e}"
                ),
            ));
        }
        let c1 = b0 * self.A1 * self.A2;
        let c2 = a0 / b0;
        out[0] = c1 / self.k1;
        out[1] = c2 / self.k2;
        Ok(())
    }
}

/// The plug-in: `[plant] kind = "two_tank"`, constants in `[plant.two_tank]`.
pub struct TwoTankPlant;

impl PlantPlugin for TwoTankPlant {
    const NAME: &'static str = "two_tank";
    const ABOUT: &'static str = "two cascaded tanks, open loop: pump flow in, measured level of tank 2 out (examples/two-tank)";
    const STRUCTURE: &'static str = "second_order";
    type Config = TwoTankConfig;

    fn validate(cfg: &TwoTankConfig, _dt: f64) -> Result<(), ConfigIssue> {
        cfg.check()
    }

    fn fault_parameters(_: &TwoTankConfig) -> &'static [&'static str] {
        &FAULT_PARAMETERS
    }

    fn signals(_: &TwoTankConfig) -> Signals {
        Signals {
            input: Signal::new("pump flow u", "m³/s"),
            output: Signal::new("measured level h2", "m"),
        }
    }

    fn identification(cfg: &TwoTankConfig, structure: &str) -> Result<Identification, String> {
        match structure {
            "second_order" => Ok(Identification {
                known: vec![],
                map: Some(Arc::new(TwoTankMap::new(cfg))),
            }),
            other => Err(format!(
                "structure `{other}` does not fit the two_tank plant; it fits `second_order`"
            )),
        }
    }

    fn true_model(
        cfg: &TwoTankConfig,
        structure: &str,
        factor: &dyn Fn(&str) -> f64,
    ) -> Option<Vec<f64>> {
        (structure == "second_order")
            .then(|| cfg.model([factor("area1"), factor("area2")]).to_vec())
    }

    fn build(cfg: &TwoTankConfig, ctx: &PlantContext) -> Result<SimPlant, FdiError> {
        let tanks = TwoTank::new(cfg.clone(), ctx.dt, ctx.faults.clone())?;
        let plant = OpenLoop::new(
            tanks,
            OpenLoopConfig {
                allow_unstable: false,
                noise_std: ctx.noise_std,
                noise: ctx.noise.clone(),
            },
        )?;
        Ok(SimPlant {
            plant: Box::new(plant),
            measured: 0,
            applied: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fdi_traits::{FaultEvent, FaultShape, Plant};
    use rand::SeedableRng;

    #[test]
    fn steady_state_gain_is_one_over_c2() {
        let c = TwoTankConfig::default();
        let [a0, _, b0] = c.model([1.0, 1.0]);
        let [_, c2] = c.conductances([1.0, 1.0]);
        assert!((b0 / a0 - 1.0 / c2).abs() < 1e-9 / c2);
        // Noise-free step of 1e-5 m³/s for 20 time constants: h2 → u/c2.
        let mut p = OpenLoop::new(
            TwoTank::new(c, 0.5, FaultSchedule::none()).unwrap(),
            OpenLoopConfig::default(),
        )
        .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut y = [0.0; 3];
        for k in 0..2000 {
            p.step(k, &[1e-5], &mut y, &mut rng).unwrap();
        }
        assert!((y[0] - 1e-5 / c2).abs() < 1e-6 * 1e-5 / c2, "{y:?}");
    }

    #[test]
    fn clog_raises_the_level_and_is_refused_by_name() {
        let c = TwoTankConfig::default();
        let f = FaultSchedule::new(vec![FaultEvent::parameter(
            "area2",
            0.5,
            10.0,
            FaultShape::Step,
        )]);
        let mut p = TwoTank::new(c.clone(), 0.5, f).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for k in 0..4000 {
            p.advance(k, &[1e-5], &mut rng).unwrap();
        }
        let [_, c2] = c.conductances([1.0, 0.5]);
        assert!((p.state()[1] - 1e-5 / c2).abs() < 1e-6 * 1e-5 / c2);
        let bad = FaultSchedule::new(vec![FaultEvent::parameter(
            "area3",
            0.5,
            1.0,
            FaultShape::Step,
        )]);
        assert!(TwoTank::new(c, 0.5, bad).is_err());
    }

    #[test]
    fn equilibrium_is_checked() {
        let c = TwoTankConfig {
            h20: 0.5,
            ..Default::default()
        };
        let e = c.check().unwrap_err();
        assert_eq!(e.key, "h20");
        assert!(e.reason.contains("0.300000"), "{}", e.reason);
    }
}
