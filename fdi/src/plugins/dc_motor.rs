//! The second built-in plant: a DC motor, open loop (stable), voltage in, measured speed out.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use fdi_plants::{
    DC_MOTOR_FAULT_PARAMETERS, DcMotor, DcMotorConfig, DcMotorMap, DcMotorParams, DcMotorRoot,
    OpenLoop, OpenLoopConfig,
};
use fdi_traits::FdiError;

use crate::registry::{
    ConfigIssue, Identification, PlantContext, PlantPlugin, Signal, Signals, SimPlant,
};

/// `[plant.dc_motor]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct DcMotorTable {
    /// Armature resistance, Ω.
    pub R: f64,
    /// Armature inductance, H.
    pub L: f64,
    /// Rotor inertia, kg m².
    pub J: f64,
    /// Viscous friction, N m s.
    pub b: f64,
    /// Torque / back-EMF constant, N m/A = V s.
    pub K: f64,
    /// Which root of the physical map's quadratic is the electrical pole R/L; default: the one the
    /// nominal constants give (R/L against b/J), so the map recovers R, L, b and not their swap.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub root: Option<DcMotorRoot>,
}

impl Default for DcMotorTable {
    fn default() -> Self {
        DcMotorTable {
            R: 1.0,
            L: 0.5,
            J: 0.01,
            b: 0.1,
            K: 0.01,
            root: None,
        }
    }
}

impl DcMotorTable {
    /// The root the map takes: as configured, or the nominal plant's.
    pub fn root(&self) -> DcMotorRoot {
        self.root.unwrap_or(if self.R / self.L > self.b / self.J {
            DcMotorRoot::ElectricalFaster
        } else {
            DcMotorRoot::MechanicalFaster
        })
    }

    fn params(&self) -> DcMotorParams {
        DcMotorParams {
            r: self.R,
            l: self.L,
            j: self.J,
            b: self.b,
            k: self.K,
        }
    }
}

/// The DC-motor plug-in (`kind = "dc_motor"`).
pub struct DcMotorPlant;

impl PlantPlugin for DcMotorPlant {
    const NAME: &'static str = "dc_motor";
    const ABOUT: &'static str = "DC motor, open loop: armature voltage in, measured speed out";
    const STRUCTURE: &'static str = "second_order";
    type Config = DcMotorTable;

    fn validate(c: &DcMotorTable, _dt: f64) -> Result<(), ConfigIssue> {
        for (k, v) in [("R", c.R), ("L", c.L), ("J", c.J), ("b", c.b), ("K", c.K)] {
            ConfigIssue::positive(k, v)?;
        }
        Ok(())
    }

    fn fault_parameters(_: &DcMotorTable) -> &'static [&'static str] {
        &DC_MOTOR_FAULT_PARAMETERS
    }

    fn signals(_: &DcMotorTable) -> Signals {
        Signals {
            input: Signal::new("voltage v", "V"),
            output: Signal::new("measured speed ω", "rad/s"),
        }
    }

    fn identification(c: &DcMotorTable, structure: &str) -> Result<Identification, String> {
        match structure {
            "second_order" => Ok(Identification {
                known: vec![],
                map: Some(Arc::new(
                    DcMotorMap::new(c.K, c.J, c.root()).map_err(|e| e.to_string())?,
                )),
            }),
            other => Err(format!(
                "structure `{other}` does not fit the dc_motor plant; it fits `second_order`"
            )),
        }
    }

    fn true_model(c: &DcMotorTable, structure: &str, f: &dyn Fn(&str) -> f64) -> Option<Vec<f64>> {
        if structure != "second_order" {
            return None;
        }
        let (r, b) = (c.R * f("R"), c.b * f("b"));
        Some(vec![
            (r * b + c.K * c.K) / (c.L * c.J),
            b / c.J + r / c.L,
            c.K / (c.L * c.J),
        ])
    }

    fn build(c: &DcMotorTable, ctx: &PlantContext) -> Result<SimPlant, FdiError> {
        let motor = DcMotor::new(DcMotorConfig {
            dt: ctx.dt,
            params: c.params(),
            faults: ctx.faults.clone(),
        })?;
        let ol = OpenLoop::new(
            motor,
            OpenLoopConfig {
                allow_unstable: false,
                noise_std: ctx.noise_std,
                noise: ctx.noise.clone(),
            },
        )?;
        Ok(SimPlant {
            plant: Box::new(ol),
            measured: 0,
            applied: None,
        })
    }
}
