//! The magnetic levitation vehicle of the seed paper (SPEC 2) in the reference closed loop.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use fdi_plants::{
    ClosedLoop, ClosedLoopConfig, MLV_FAULT_PARAMETERS, Mlv, MlvConfig, MlvParams, MlvVariant,
    PhysicalPlant, PidConfig, closed_loop,
};
use fdi_traits::{FaultSchedule, FdiError};

use crate::registry::{
    ConfigIssue, Identification, PlantContext, PlantPlugin, Signal, Signals, SimPlant,
};

/// `[plant.mlv]`: the variant, the paper's constants and the reference controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct MlvTable {
    /// `paper` (eq. 28) | `linearised` (eqs. 22–24) | `nonlinear` (eqs. 19–21, RK4).
    pub variant: MlvVariant,
    /// RK4 sub-steps per sample (nonlinear variant).
    pub nsub: u32,
    /// Nonlinear variant: the operating voltage follows an R fault (v0' = R' i0).
    pub v0_tracks: bool,
    /// Force/current coefficient k_i, N/A.
    pub ki: f64,
    /// Force/gap coefficient k_z, N/m.
    pub kz: f64,
    /// Mass, kg.
    pub m: f64,
    /// Coil resistance, Ω.
    pub R: f64,
    /// Coil inductance at the operating point, H.
    pub L0: f64,
    /// Operating current, A.
    pub i0: f64,
    /// Operating gap, m.
    pub z0: f64,
    /// The reference controller (SPEC 2.3).
    pub controller: PidConfig,
}

impl Default for MlvTable {
    fn default() -> Self {
        let p = MlvParams::default();
        MlvTable {
            variant: MlvVariant::Paper,
            nsub: 4,
            v0_tracks: true,
            ki: p.ki,
            kz: p.kz,
            m: p.m,
            R: p.r,
            L0: p.l0,
            i0: p.i0,
            z0: p.z0,
            controller: PidConfig::default(),
        }
    }
}

impl MlvTable {
    /// The constants as the plant crate takes them.
    pub fn params(&self) -> MlvParams {
        MlvParams {
            ki: self.ki,
            kz: self.kz,
            m: self.m,
            r: self.R,
            l0: self.L0,
            i0: self.i0,
            z0: self.z0,
        }
    }
}

/// Largest |p|·dt allowed for the fastest open-loop pole p: a plant that grows by e^10 ≈ 2·10⁴ in
/// one sample cannot be sampled (let alone controlled) at that dt. The paper's MLV has |p|·dt = 0.01.
pub const MAX_POLE_DT: f64 = 10.0;

impl MlvTable {
    /// The constants by key, with the paper's values.
    fn constants(&self) -> [(&'static str, f64, f64); 7] {
        let d = MlvParams::default();
        [
            ("ki", self.ki, d.ki),
            ("kz", self.kz, d.kz),
            ("m", self.m, d.m),
            ("R", self.R, d.r),
            ("L0", self.L0, d.l0),
            ("i0", self.i0, d.i0),
            ("z0", self.z0, d.z0),
        ]
    }

    /// The constant farthest (by ratio) from the paper's value: the likeliest culprit when the
    /// constants together make no sense.
    fn culprit(&self) -> &'static str {
        self.constants()
            .iter()
            .map(|(k, v, d)| (*k, (v / d).ln().abs()))
            .fold(("kz", -1.0), |a, b| if b.1 > a.1 { b } else { a })
            .0
    }

    fn listed(&self) -> String {
        self.constants()
            .iter()
            .map(|(k, v, _)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Refuses constants without a usable small-signal model at `dt`: the linearisation must be
    /// finite and its fastest pole p must have |p|·dt ≤ [`MAX_POLE_DT`] (eigenvalues with an
    /// iteration cap, [`fdi_plants::plant::eigenvalues`]).
    fn physical_sense(&self, dt: f64) -> Result<(), ConfigIssue> {
        let poles = Mlv::new(MlvConfig {
            variant: self.variant,
            dt,
            params: self.params(),
            nsub: self.nsub as usize,
            v0_tracks: self.v0_tracks,
            faults: FaultSchedule::none(),
        })
        .and_then(|m| m.linearise(&[1.0; MLV_FAULT_PARAMETERS.len()]))
        .and_then(|l| l.try_poles());
        let fastest = match poles {
            Ok(p) => p.iter().map(|z| z.norm()).fold(0.0, f64::max),
            Err(e) => {
                return Err(ConfigIssue::new(
                    self.culprit(),
                    format!(
                        "the constants ({}) give no usable small-signal model ({e}); physical values are near the paper's (kz = 58000 N/m, m = 3 kg, …)",
                        self.listed()
                    ),
                ));
            }
        };
        if (fastest * dt).is_nan() || fastest * dt > MAX_POLE_DT {
            return Err(ConfigIssue::new(
                self.culprit(),
                format!(
                    "the constants ({}) put an open-loop pole at {fastest:.4e} s⁻¹: it grows e^{:.3e}-fold per sample at run.dt = {dt} s (at most e^{MAX_POLE_DT} can be sampled); check the constants or shorten run.dt",
                    self.listed(),
                    fastest * dt
                ),
            ));
        }
        Ok(())
    }
}

/// The MLV plug-in (`kind = "mlv"`).
pub struct MlvPlant;

impl PlantPlugin for MlvPlant {
    const NAME: &'static str = "mlv";
    const ABOUT: &'static str =
        "magnetic levitation vehicle (paper | linearised | nonlinear) in the SPEC 2.3 loop";
    const STRUCTURE: &'static str = "paper2";
    type Config = MlvTable;

    fn validate(c: &MlvTable, dt: f64) -> Result<(), ConfigIssue> {
        for (k, v) in [
            ("ki", c.ki),
            ("kz", c.kz),
            ("m", c.m),
            ("R", c.R),
            ("L0", c.L0),
            ("i0", c.i0),
            ("z0", c.z0),
        ] {
            ConfigIssue::positive(k, v)?;
        }
        if c.nsub == 0 || c.nsub > 10_000 {
            return Err(ConfigIssue::new(
                "nsub",
                format!("must lie in 1 ..= 10000, got {}", c.nsub),
            ));
        }
        let p = &c.controller;
        for (k, v) in [
            ("controller.kp", p.kp),
            ("controller.ki", p.ki),
            ("controller.kd", p.kd),
            ("controller.kc", p.kc),
        ] {
            ConfigIssue::non_negative(k, v)?;
        }
        // τ = 0 is the unfiltered difference quotient (fdi_plants::PidConfig).
        ConfigIssue::non_negative("controller.tau", p.tau)?;
        c.physical_sense(dt)
    }

    fn fault_parameters(_: &MlvTable) -> &'static [&'static str] {
        &MLV_FAULT_PARAMETERS
    }

    fn signals(_: &MlvTable) -> Signals {
        Signals {
            input: Signal::new("coil voltage Δv", "V"),
            output: Signal::new("measured gap Δz", "m"),
        }
    }

    fn identification(c: &MlvTable, structure: &str) -> Result<Identification, String> {
        let p = c.params();
        match structure {
            "paper2" => Ok(Identification {
                known: vec![("tm", c.L0 / c.R)],
                map: Some(Arc::new(p.paper2_map().map_err(|e| e.to_string())?)),
            }),
            "full3" => Ok(Identification {
                known: vec![],
                map: Some(Arc::new(p.full3_map().map_err(|e| e.to_string())?)),
            }),
            other => Err(format!(
                "structure `{other}` does not fit the mlv plant; it fits `paper2` (SPEC 3.2) and `full3` (SPEC 3.3)"
            )),
        }
    }

    fn true_model(c: &MlvTable, structure: &str, f: &dyn Fn(&str) -> f64) -> Option<Vec<f64>> {
        let (r, l0) = (c.R * f("R"), c.L0 * f("L0"));
        let (ki, m) = (c.ki, c.m);
        match (c.variant, structure) {
            (MlvVariant::Paper, "paper2") => {
                Some(vec![-c.kz / m, ki * ki / (m * r), -ki / (m * l0)])
            }
            (MlvVariant::Paper, "full3") => {
                let (a0, a1, b0, itm) = (-c.kz / m, ki * ki / (m * r), -ki / (m * l0), r / l0);
                Some(vec![a0 * itm, a0 + a1 * itm, a1 + itm, b0])
            }
            (MlvVariant::Linearised | MlvVariant::Nonlinear, "full3") => {
                // Nonlinear: the K-consistent k_z of its linearisation (SPEC 2.1).
                let kz = if c.variant == MlvVariant::Nonlinear {
                    ki * c.i0 / c.z0
                } else {
                    c.kz
                };
                Some(vec![
                    -kz * r / (m * l0),
                    -kz / m + ki * ki / (m * l0),
                    r / l0,
                    -ki / (m * l0),
                ])
            }
            _ => None,
        }
    }

    fn build(c: &MlvTable, ctx: &PlantContext) -> Result<SimPlant, FdiError> {
        let mlv = Mlv::new(MlvConfig {
            variant: c.variant,
            dt: ctx.dt,
            params: c.params(),
            nsub: c.nsub as usize,
            v0_tracks: c.v0_tracks,
            faults: ctx.faults.clone(),
        })?;
        let cl = ClosedLoop::new(
            mlv,
            ClosedLoopConfig {
                controller: c.controller,
                noise_std: ctx.noise_std,
                noise: ctx.noise.clone(),
                allow_unstable: false,
            },
        )
        .map_err(|e| match e {
            // The library's hint (ClosedLoopConfig::allow_unstable) is no scenario key.
            FdiError::Unstable { reason, .. } => FdiError::Unstable {
                what: "closed loop (plant.mlv.controller)",
                reason: format!(
                    "{}; change the gains in [plant.mlv.controller], run.dt or the fault factors ([fault.<parameter>] factor)",
                    reason.split("; change").next().unwrap_or(&reason)
                ),
            },
            FdiError::Numerical { reason, .. } => FdiError::InvalidConfig {
                field: "plant.mlv",
                reason: format!(
                    "no stability check is possible for these constants and fault factors ({reason}); check [plant.mlv] and the [fault.<parameter>] factors"
                ),
            },
            e => e,
        })?;
        Ok(SimPlant {
            plant: Box::new(cl),
            measured: closed_loop::Y_MEAS,
            applied: Some(closed_loop::U),
        })
    }
}
