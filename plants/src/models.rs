//! The MLV's identification models: fdi-delta's plant-agnostic structures with the MLV's physical
//! maps (SPEC 6).
//!
//! | map | reads | gives | with |
//! |---|---|---|---|
//! | [`MlvPaper2Map`] | a0, a1, b0 | R, L0, kz (paper eq. 38) | `SecondOrder` with tm = L0/R: [`MlvPaper2Model`] |
//! | [`MlvFull3Map`] | c0, c1, c2, d0 | R, L0, kz | `Full3`: [`MlvFull3Model`] |
//!
//! Both know k_i and m (SPEC 2.1) and nothing else; build them from the plant's constants with
//! [`MlvParams::paper2_map`] / [`MlvParams::full3_map`], or the whole model with
//! [`mlv_paper2_model`] / [`mlv_full3_model`]. A trailing `"offset"` model parameter is ignored.
//!
//! `paper2` is valid only while Tm = L0/R is unchanged (the paper's combined fault, SPEC 3.2); the
//! `full3` recovery holds for all three MLV variants (SPEC 6).
//!
//! ```
//! use fdi_plants::{MlvParams, MlvPaper2Model, mlv_paper2_model};
//! use fdi_traits::{Delta, ModelStructure};
//! use nalgebra::Vector3;
//! let p = MlvParams::default();
//! let model: MlvPaper2Model<f64, Delta> = mlv_paper2_model(&p, 300.0, 1e-4)?;
//! assert_eq!(model.info().name, "paper2");
//! // θ = [e1 − a1, e0 − a0, b0] for the nominal MLV (eq. 29), E = (δ + 300)²
//! let theta = Vector3::new(600.0 - p.a1(), 90_000.0 - p.a0(), p.b0());
//! let phys = model.physical_named(&theta)?;
//! assert!((phys.get("R").unwrap() - 7.0).abs() < 1e-12);
//! assert!((phys.get("L0").unwrap() - 0.033).abs() < 1e-15);
//! assert!((phys.get("kz").unwrap() - 58000.0).abs() < 1e-9);
//! # Ok::<(), fdi_traits::FdiError>(())
//! ```

use alloc::format;

use fdi_delta::structure::{
    Full3, Full3Config, Mapped, NoOffset, Offset, SecondOrder, SecondOrderConfig,
};
use fdi_traits::{FdiError, Form, PhysicalMap, Real};

use crate::mlv::MlvParams;

static PHYS: [&str; 3] = ["R", "L0", "kz"];
static PAPER2_MODEL: [&str; 3] = ["a0", "a1", "b0"];
static FULL3_MODEL: [&str; 4] = ["c0", "c1", "c2", "d0"];

/// The `paper2` physical map (paper eq. 38, SPEC 6): R̂ = k_i²/(m·â1), L̂0 = −k_i/(m·b̂0),
/// k̂z = −m·â0. Reads `a0, a1, b0`; gives `R, L0, kz`.
///
/// Errors: an `out` of length ≠ 3 ([`FdiError::DimensionMismatch`]); â1 or b̂0 zero or not
/// finite, â0 not finite, or a non-finite result ([`FdiError::Numerical`]); k_i or m not finite
/// and > 0 ([`FdiError::InvalidConfig`], also from [`MlvPaper2Map::new`]).
///
/// ```
/// use fdi_plants::MlvPaper2Map;
/// use fdi_traits::PhysicalMap;
/// let map = MlvPaper2Map::new(44.0, 3.0)?;
/// let (a0, a1, b0) = (-58000.0 / 3.0, 44.0f64.powi(2) / 21.0, -44.0 / (3.0 * 0.033));
/// let mut out = [0.0; 3];
/// map.physical(&[a0, a1, b0], &mut out)?;
/// assert!((out[0] - 7.0).abs() < 1e-12 && (out[1] - 0.033).abs() < 1e-15);
/// assert!(map.physical(&[a0, 0.0, b0], &mut out).is_err()); // â1 = 0
/// # Ok::<(), fdi_traits::FdiError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MlvPaper2Map {
    /// Force/current constant k_i, N/A.
    pub ki: f64,
    /// Mass m, kg.
    pub m: f64,
}

/// The `full3` physical map (SPEC 6, k_i and m known): L̂0 = −k_i/(m·d̂0),
/// k̂z = k_i²/L̂0 − m·ĉ1, R̂ = −m·L̂0·ĉ0/k̂z. Reads `c0, c1, c2, d0` (`Full3`'s model order; ĉ2
/// is not used); gives `R, L0, kz`.
///
/// For the `linearised` plant c2 = R/L0, c1 = −k_z/m + k_i²/(m L0), c0 = −k_z R/(m L0),
/// d0 = −k_i/(m L0) (SPEC 3.3); the recovery holds for all three variants.
///
/// Errors: an `out` of length ≠ 3 ([`FdiError::DimensionMismatch`]); ĉ0 or ĉ1 not finite, d̂0,
/// L̂0 or k̂z zero or not finite, or a non-finite result ([`FdiError::Numerical`]); k_i or m not
/// finite and > 0 ([`FdiError::InvalidConfig`], also from [`MlvFull3Map::new`]).
///
/// ```
/// use fdi_plants::MlvFull3Map;
/// use fdi_traits::PhysicalMap;
/// let map = MlvFull3Map::new(44.0, 3.0)?;
/// let (ki, kz, m, r, l0) = (44.0, 58000.0, 3.0, 7.0, 0.033);
/// let (c2, c1, c0, d0) = (r / l0, -kz / m + ki * ki / (m * l0), -kz * r / (m * l0), -ki / (m * l0));
/// let mut out = [0.0; 3];
/// map.physical(&[c0, c1, c2, d0], &mut out)?;
/// assert!((out[0] / r - 1.0).abs() < 1e-12);
/// assert!((out[1] / l0 - 1.0).abs() < 1e-12);
/// assert!((out[2] / kz - 1.0).abs() < 1e-12);
/// # Ok::<(), fdi_traits::FdiError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MlvFull3Map {
    /// Force/current constant k_i, N/A.
    pub ki: f64,
    /// Mass m, kg.
    pub m: f64,
}

fn check_constants(ki: f64, m: f64) -> Result<(), FdiError> {
    if !(ki.is_finite() && ki > 0.0) {
        return Err(FdiError::invalid(
            "ki",
            format!("force/current constant k_i must be finite and > 0, got {ki}"),
        ));
    }
    if !(m.is_finite() && m > 0.0) {
        return Err(FdiError::invalid(
            "m",
            format!("mass m must be finite and > 0, got {m}"),
        ));
    }
    Ok(())
}

/// A denominator estimate usable in a physical map: finite and nonzero.
fn usable(what: &'static str, name: &str, v: f64) -> Result<f64, FdiError> {
    if !v.is_finite() || v == 0.0 {
        return Err(FdiError::Numerical {
            what,
            reason: format!("{name} = {v} is zero or not finite; the physical map is undefined"),
        });
    }
    Ok(v)
}

/// Checks that every physical value is finite.
fn all_finite(what: &'static str, names: &[&str], out: &[f64]) -> Result<(), FdiError> {
    for (n, v) in names.iter().zip(out) {
        if !v.is_finite() {
            return Err(FdiError::Numerical {
                what,
                reason: format!("{n} = {v} is not finite"),
            });
        }
    }
    Ok(())
}

fn check_input(what: &'static str, model: &[f64], n: usize) -> Result<(), FdiError> {
    if model.len() < n {
        return Err(FdiError::DimensionMismatch {
            what,
            expected: n,
            found: model.len(),
        });
    }
    Ok(())
}

impl MlvPaper2Map {
    /// Validates k_i and m (finite, > 0).
    pub fn new(ki: f64, m: f64) -> Result<Self, FdiError> {
        check_constants(ki, m)?;
        Ok(MlvPaper2Map { ki, m })
    }
}

impl MlvFull3Map {
    /// Validates k_i and m (finite, > 0).
    pub fn new(ki: f64, m: f64) -> Result<Self, FdiError> {
        check_constants(ki, m)?;
        Ok(MlvFull3Map { ki, m })
    }
}

impl MlvParams {
    /// The `paper2` physical map with this plant's k_i and m.
    pub fn paper2_map(&self) -> Result<MlvPaper2Map, FdiError> {
        MlvPaper2Map::new(self.ki, self.m)
    }

    /// The `full3` physical map with this plant's k_i and m.
    pub fn full3_map(&self) -> Result<MlvFull3Map, FdiError> {
        MlvFull3Map::new(self.ki, self.m)
    }
}

impl PhysicalMap for MlvPaper2Map {
    fn physical_names(&self) -> &'static [&'static str] {
        &PHYS
    }

    fn model_names(&self) -> &'static [&'static str] {
        &PAPER2_MODEL
    }

    fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
        const WHAT: &str = "paper2 physical map";
        if out.len() != 3 {
            return Err(FdiError::DimensionMismatch {
                what: "paper2 physical output (R, L0, kz)",
                expected: 3,
                found: out.len(),
            });
        }
        check_input("paper2 physical map input (a0, a1, b0)", model, 3)?;
        let (ki, m) = (self.ki, self.m);
        check_constants(ki, m)?;
        let (a0, a1, b0) = (model[0], model[1], model[2]);
        let a1 = usable(WHAT, "â1", a1)?;
        let b0 = usable(WHAT, "b̂0", b0)?;
        if !a0.is_finite() {
            return Err(FdiError::Numerical {
                what: WHAT,
                reason: format!("â0 = {a0} is not finite"),
            });
        }
        out[0] = ki * ki / (m * a1);
        out[1] = -ki / (m * b0);
        out[2] = -m * a0;
        all_finite(WHAT, &PHYS, out)
    }
}

impl PhysicalMap for MlvFull3Map {
    fn physical_names(&self) -> &'static [&'static str] {
        &PHYS
    }

    fn model_names(&self) -> &'static [&'static str] {
        &FULL3_MODEL
    }

    fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
        const WHAT: &str = "full3 physical map";
        if out.len() != 3 {
            return Err(FdiError::DimensionMismatch {
                what: "full3 physical output (R, L0, kz)",
                expected: 3,
                found: out.len(),
            });
        }
        check_input("full3 physical map input (c0, c1, c2, d0)", model, 4)?;
        let (ki, m) = (self.ki, self.m);
        check_constants(ki, m)?;
        let (c0, c1, d0) = (model[0], model[1], model[3]);
        if !(c0.is_finite() && c1.is_finite()) {
            return Err(FdiError::Numerical {
                what: WHAT,
                reason: format!("ĉ0 = {c0}, ĉ1 = {c1} must be finite"),
            });
        }
        let d0 = usable(WHAT, "d̂0", d0)?;
        let l0 = usable(WHAT, "L̂0", -ki / (m * d0))?;
        let kz = usable(WHAT, "k̂z", ki * ki / l0 - m * c1)?;
        out[0] = -m * l0 * c0 / kz;
        out[1] = l0;
        out[2] = kz;
        all_finite(WHAT, &PHYS, out)
    }
}

/// `paper2` for the MLV: fdi-delta's `SecondOrder` with the known prefilter 1/(δ + 1/Tm),
/// Tm = L0/R (SPEC 3.2), plus [`MlvPaper2Map`]. Named `paper2` (`paper2+offset`).
pub type MlvPaper2Model<T, F, O = NoOffset> = Mapped<SecondOrder<T, F, O>, MlvPaper2Map>;

/// `full3` for the MLV: fdi-delta's `Full3` plus [`MlvFull3Map`].
pub type MlvFull3Model<T, F, O = NoOffset> = Mapped<Full3<T, F, O>, MlvFull3Map>;

/// Builds [`MlvPaper2Model`]: SVF rate `eta` (1/s), sampling period `dt` (s), Tm = `params.tm()`
/// and the map from `params` (validation as `SecondOrder::new` and [`MlvPaper2Map::new`]).
pub fn mlv_paper2_model<T: Real, F: Form, O: Offset>(
    params: &MlvParams,
    eta: f64,
    dt: f64,
) -> Result<MlvPaper2Model<T, F, O>, FdiError> {
    let map = params.paper2_map()?;
    let inner = SecondOrder::<T, F, O>::new(SecondOrderConfig {
        eta,
        dt,
        tm: Some(params.tm()),
    })?;
    Mapped::named(inner, map, if O::ON { "paper2+offset" } else { "paper2" })
}

/// Builds [`MlvFull3Model`]: SVF rate `eta` (1/s), sampling period `dt` (s) and the map from
/// `params` (validation as `Full3::new` and [`MlvFull3Map::new`]).
pub fn mlv_full3_model<T: Real, F: Form, O: Offset>(
    params: &MlvParams,
    eta: f64,
    dt: f64,
) -> Result<MlvFull3Model<T, F, O>, FdiError> {
    let map = params.full3_map()?;
    let inner = Full3::<T, F, O>::new(Full3Config { eta, dt })?;
    Mapped::new(inner, map)
}
