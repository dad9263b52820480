//! A permanent-magnet DC motor: the second plant, open-loop stable.
//!
//! # Equations
//! Armature resistance R (Ω), inductance L (H), rotor inertia J (kg m²), viscous friction b (N m s),
//! torque / back-EMF constant K (N m/A = V s): with speed ω (rad/s), current i (A), voltage v (V)
//! and load torque τ_L (N m),
//!
//! ```text
//! J ω' = K i − b ω − τ_L
//! L i' = v − R i − K ω
//! ```
//!
//! State x = [ω, i], inputs `[v, τ_L]`, outputs `[ω, i]` (the motor starts at rest, so these are
//! also deviation variables). Speed over voltage:
//!
//! ```text
//! (δ-free, continuous)   (s² + a1 s + a0) ω = b0 v,
//! a1 = b/J + R/L,  a0 = (R b + K²)/(L J),  b0 = K/(L J)
//! ```
//!
//! Poles: the roots of s² + a1 s + a0; with positive parameters both have negative real parts
//! (a1 > 0, a0 > 0), so [`OpenLoop`](crate::OpenLoop) accepts the motor. Simulation: exact ZOH
//! (recomputed only when a fault changes the parameters).
//!
//! # Faults
//! Parameter names `"R"` (armature resistance, e.g. a degraded brush contact) and `"b"` (friction, e.g.
//! a bearing fault); others are rejected by [`DcMotor::new`]. Sensor faults in the schedule act on the
//! measured speed (applied by the loop wrapper).
//!
//! # Physical map (the inverse problem)
//! A 2nd-order δ model structure estimates a0, a1, b0. With K and J known (name-plate data), L, R, b
//! follow ([`dc_motor_physical`]; as the plant's [`PhysicalMap`]: [`DcMotorMap`], which
//! [`dc_motor_model`] attaches to the structure to make [`DcMotorModel`]): L = K/(J b0); the two
//! rates x = b/J and y = R/L satisfy x + y = a1 and x·y = a0 − K²/(LJ) = a0 − K b0, so they are the
//! roots of t² − a1 t + (a0 − K b0) = 0. The quadratic does not say which root is which: the
//! **physical root** is chosen by [`DcMotorRoot`] — by default the electrical rate is the faster
//! one, R/L ≥ b/J (the armature time constant L/R is far below the mechanical one J/b in ordinary
//! motors, as in [`DcMotorParams::default`]: R/L = 400 s⁻¹, b/J = 1 s⁻¹).
//!
//! ```
//! use fdi_plants::dc_motor::{dc_motor_physical, DcMotorParams};
//! let p = DcMotorParams::default();
//! let [r, l, b] = dc_motor_physical(p.a0(), p.a1(), p.b0(), p.k, p.j).unwrap();
//! assert!((r - p.r).abs() < 1e-12 * p.r && (l - p.l).abs() < 1e-12 * p.l);
//! assert!((b - p.b).abs() < 1e-9 * p.b);
//! ```

use alloc::format;

use fdi_delta::structure::{Mapped, NoOffset, Offset, SecondOrder, SecondOrderConfig};
use fdi_traits::arith::finite_mask_of;
use fdi_traits::{FaultSchedule, FdiError, Form, PhysicalMap, Real};
use nalgebra::{DMatrix, Matrix2, Vector2};

use crate::faults::{FactorCache, ParameterFaults};
use crate::lti::DiscreteLti;
use crate::plant::{LinearModel, PhysicalPlant};

/// The fault parameters of the DC motor, in factor order: `["R", "b"]`.
pub const DC_MOTOR_FAULT_PARAMETERS: [&str; 2] = ["R", "b"];
const INPUT_NAMES: [&str; 2] = ["v", "tau_load"];
const OUTPUT_NAMES: [&str; 2] = ["w", "i"];

/// Physical constants of the DC motor. `Default`: a small servo motor, R = 2 Ω, L = 5 mH,
/// J = 1e-4 kg m², b = 1e-4 N m s, K = 0.05 N m/A (poles ≈ −13.952 and −387.048 s⁻¹).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct DcMotorParams {
    /// Armature resistance R, Ω.
    pub r: f64,
    /// Armature inductance L, H.
    pub l: f64,
    /// Rotor inertia J, kg m².
    pub j: f64,
    /// Viscous friction b, N m s.
    pub b: f64,
    /// Torque / back-EMF constant K, N m/A.
    pub k: f64,
}

impl Default for DcMotorParams {
    fn default() -> Self {
        DcMotorParams {
            r: 2.0,
            l: 5e-3,
            j: 1e-4,
            b: 1e-4,
            k: 0.05,
        }
    }
}

impl DcMotorParams {
    /// a1 = b/J + R/L, s⁻¹.
    pub fn a1(&self) -> f64 {
        self.b / self.j + self.r / self.l
    }
    /// a0 = (R b + K²)/(L J), s⁻².
    pub fn a0(&self) -> f64 {
        (self.r * self.b + self.k * self.k) / (self.l * self.j)
    }
    /// b0 = K/(L J), rad/(V s³).
    pub fn b0(&self) -> f64 {
        self.k / (self.l * self.j)
    }
    /// Static gain ω/v = b0/a0 = K/(R b + K²), rad/(V s).
    pub fn dc_gain(&self) -> f64 {
        self.k / (self.r * self.b + self.k * self.k)
    }

    /// Checks that every constant is finite and > 0.
    pub fn validate(&self) -> Result<(), FdiError> {
        for (name, v) in [
            ("params.r", self.r),
            ("params.l", self.l),
            ("params.j", self.j),
            ("params.b", self.b),
            ("params.k", self.k),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FdiError::invalid(
                    name,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// Configuration of a [`DcMotor`]. `Default`: dt = 0.1 ms, [`DcMotorParams::default`], no faults.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct DcMotorConfig {
    /// Sampling period, s (finite, > 0).
    pub dt: f64,
    /// Physical constants.
    pub params: DcMotorParams,
    /// Faults: parameters `"R"`, `"b"` and sensor faults on the measured speed.
    pub faults: FaultSchedule,
}

impl Default for DcMotorConfig {
    fn default() -> Self {
        DcMotorConfig {
            dt: 1e-4,
            params: DcMotorParams::default(),
            faults: FaultSchedule::none(),
        }
    }
}

/// The DC motor plant (module docs). Stable: use it in an [`OpenLoop`](crate::OpenLoop).
#[derive(Clone, Debug)]
pub struct DcMotor {
    cfg: DcMotorConfig,
    pf: ParameterFaults<2>,
    x: Vector2<f64>,
    lti: DiscreteLti<2, 2>,
    /// The factors `lti` was discretised for.
    cached: FactorCache<2>,
}

impl DcMotor {
    /// Validates the configuration (dt, constants, fault names and numbers); the motor starts at rest.
    pub fn new(cfg: DcMotorConfig) -> Result<Self, FdiError> {
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0 s, got {}", cfg.dt),
            ));
        }
        cfg.params.validate()?;
        let pf = ParameterFaults::new(&cfg.faults, &DC_MOTOR_FAULT_PARAMETERS, cfg.dt)?;
        let (a, b) = continuous(&cfg.params, [1.0, 1.0]);
        let lti = DiscreteLti::from_continuous(&a, &b, cfg.dt)?;
        Ok(DcMotor {
            cfg,
            pf,
            x: Vector2::zeros(),
            lti,
            cached: FactorCache::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DcMotorConfig {
        &self.cfg
    }

    /// The state [ω, i].
    pub fn state(&self) -> Vector2<f64> {
        self.x
    }
}

/// (A, B) for factors [f_R, f_b]; B's columns: v, τ_L.
fn continuous(p: &DcMotorParams, f: [f64; 2]) -> (Matrix2<f64>, Matrix2<f64>) {
    let r = f[0] * p.r;
    let b = f[1] * p.b;
    let a = Matrix2::new(-b / p.j, p.k / p.j, -p.k / p.l, -r / p.l);
    let bm = Matrix2::new(0.0, -1.0 / p.j, 1.0 / p.l, 0.0);
    (a, bm)
}

impl PhysicalPlant for DcMotor {
    fn name(&self) -> &'static str {
        "dc_motor"
    }

    fn dt(&self) -> f64 {
        self.cfg.dt
    }

    fn input_names(&self) -> &'static [&'static str] {
        &INPUT_NAMES
    }

    fn output_names(&self) -> &'static [&'static str] {
        &OUTPUT_NAMES
    }

    fn measured_name(&self) -> &'static str {
        "w_meas"
    }

    fn output(&self, y: &mut [f64]) {
        y[0] = self.x[0];
        y[1] = self.x[1];
    }

    fn advance(&mut self, k: u64, u: &[f64], _rng: &mut dyn rand::Rng) -> Result<(), FdiError> {
        let uv = Vector2::new(u[0], u[1]);
        if finite_mask_of(uv.as_slice()) == 0 {
            return Err(FdiError::NonFinite {
                what: "DC motor input",
                step: k,
            });
        }
        if !self.pf.is_empty()
            && let Some(f) = self.pf.refresh(k, &mut self.cached)
        {
            let (a, b) = continuous(&self.cfg.params, f);
            self.lti = DiscreteLti::from_continuous(&a, &b, self.cfg.dt)?;
            self.pf.commit(k, f, &mut self.cached);
        }
        self.x = self.lti.step(&self.x, &uv);
        Ok(())
    }

    fn reset(&mut self) {
        self.x = Vector2::zeros();
    }

    fn fault_parameters(&self) -> &'static [&'static str] {
        &DC_MOTOR_FAULT_PARAMETERS
    }

    fn faults(&self) -> &FaultSchedule {
        &self.cfg.faults
    }

    fn linearise(&self, factors: &[f64]) -> Result<LinearModel, FdiError> {
        if factors.len() != 2 {
            return Err(FdiError::DimensionMismatch {
                what: "DC motor fault factors [R, b]",
                expected: 2,
                found: factors.len(),
            });
        }
        let (a, b) = continuous(&self.cfg.params, [factors[0], factors[1]]);
        Ok(LinearModel {
            a: DMatrix::from_column_slice(2, 2, a.as_slice()),
            b: DMatrix::from_column_slice(2, 2, b.as_slice()),
            c: DMatrix::identity(2, 2),
        })
    }
}

/// Which root of t² − a1 t + (a0 − K b0) = 0 is the electrical rate R/L (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum DcMotorRoot {
    /// R/L is the larger root (L/R < J/b: ordinary motors). Default.
    #[default]
    ElectricalFaster,
    /// R/L is the smaller root (a slow, highly inductive armature or a very light rotor).
    MechanicalFaster,
}

/// Recovers [R, L, b] from the continuous coefficients a0, a1, b0 of (s² + a1 s + a0)ω = b0 v with K
/// and J known, taking the electrical rate as the faster root ([`DcMotorRoot::ElectricalFaster`]).
pub fn dc_motor_physical(a0: f64, a1: f64, b0: f64, k: f64, j: f64) -> Result<[f64; 3], FdiError> {
    dc_motor_physical_with(a0, a1, b0, k, j, DcMotorRoot::ElectricalFaster)
}

/// [`dc_motor_physical`] with an explicit root choice.
///
/// Errors: K or J not finite and > 0 ([`FdiError::InvalidConfig`]); estimates for which no positive
/// R, L, b exist ([`FdiError::Numerical`]): b0 ≤ 0, a1 ≤ 0, a0 − K b0 < 0 (R·b < 0), or a negative
/// discriminant a1² − 4(a0 − K b0) (no real split of a1 into two rates).
pub fn dc_motor_physical_with(
    a0: f64,
    a1: f64,
    b0: f64,
    k: f64,
    j: f64,
    root: DcMotorRoot,
) -> Result<[f64; 3], FdiError> {
    if !(k.is_finite() && k > 0.0) {
        return Err(FdiError::invalid(
            "k",
            format!("torque constant must be finite and > 0, got {k}"),
        ));
    }
    if !(j.is_finite() && j > 0.0) {
        return Err(FdiError::invalid(
            "j",
            format!("inertia must be finite and > 0, got {j}"),
        ));
    }
    let what = "DC motor physical map";
    if !(a0.is_finite() && a1.is_finite() && b0.is_finite()) {
        return Err(FdiError::numerical(
            what,
            format!("non-finite model parameters a0 = {a0}, a1 = {a1}, b0 = {b0}"),
        ));
    }
    if b0 <= 0.0 {
        return Err(FdiError::numerical(
            what,
            format!("b0 = K/(LJ) must be > 0, got {b0}"),
        ));
    }
    if a1 <= 0.0 {
        return Err(FdiError::numerical(
            what,
            format!("a1 = b/J + R/L must be > 0, got {a1}"),
        ));
    }
    let l = k / (j * b0);
    let prod = a0 - k * b0; // (b/J)(R/L)
    if prod < 0.0 {
        return Err(FdiError::numerical(
            what,
            format!("a0 − K·b0 = R b/(L J) must be ≥ 0, got {prod:e}"),
        ));
    }
    let disc = a1 * a1 - 4.0 * prod;
    if disc < 0.0 {
        return Err(FdiError::numerical(
            what,
            format!("a1² − 4(a0 − K b0) = {disc:e} < 0: no real rates b/J, R/L"),
        ));
    }
    // Roots without cancellation: the larger by the formula, the smaller from the product.
    let big = 0.5 * (a1 + disc.sqrt());
    let small = if big > 0.0 { prod / big } else { 0.0 };
    let (rl, bj) = match root {
        DcMotorRoot::ElectricalFaster => (big, small),
        DcMotorRoot::MechanicalFaster => (small, big),
    };
    Ok([rl * l, l, bj * j])
}

/// Configuration of a [`DcMotorModel`]: the SVF of the inner [`SecondOrder`] structure plus the known
/// constants of the physical map. `Default`: η = 300 s⁻¹, dt = 0.1 ms, the default motor's K and J,
/// electrical root faster.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct DcMotorModelConfig {
    /// SVF rate η of E(δ) = (δ + η)², s⁻¹ (finite, > 0, η·dt < 2).
    pub eta: f64,
    /// Sampling period, s.
    pub dt: f64,
    /// Known torque constant K, N m/A.
    pub k: f64,
    /// Known inertia J, kg m².
    pub j: f64,
    /// Which root of the rate quadratic is R/L.
    pub root: DcMotorRoot,
}

impl Default for DcMotorModelConfig {
    fn default() -> Self {
        let p = DcMotorParams::default();
        DcMotorModelConfig {
            eta: 300.0,
            dt: 1e-4,
            k: p.k,
            j: p.j,
            root: DcMotorRoot::default(),
        }
    }
}

static DC_PHYS: [&str; 3] = ["R", "L", "b"];

/// The identification structure for the DC motor: fdi-delta's [`SecondOrder`]
/// (δ² + a1δ + a0)ω = b0·v (no input prefilter; θ = [e1 − a1, e0 − a0, b0], model names
/// `a0, a1, b0`) with the physical map [`DcMotorMap`] to `R, L, b`, combined by fdi-delta's
/// [`Mapped`]. Build it with [`dc_motor_model`]; the inner structure is [`Mapped::inner`] (for
/// its `p0_diagonal`).
///
/// The δ-model coefficients estimate the continuous a0, a1, b0 with an O(dt) bias (SPEC 1: the ZOH
/// sampling zero b1·δ is not in the structure), so R̂, L̂, b̂ carry it too; fault *sizes* are ratios
/// to the fault-free reference estimate, which cancels most of it (SPEC 6).
///
/// ```
/// use fdi_plants::dc_motor::{dc_motor_model, DcMotorModel, DcMotorModelConfig, DcMotorParams};
/// use fdi_traits::{Delta, ModelStructure};
/// use nalgebra::Vector3;
/// let m: DcMotorModel<f64, Delta> = dc_motor_model(DcMotorModelConfig::default()).unwrap();
/// assert_eq!(m.info().name, "dc_motor2");
/// let p = DcMotorParams::default();
/// // θ = [e1 − a1, e0 − a0, b0] with E = (δ + 300)²: e1 = 600, e0 = 90000.
/// let theta = Vector3::new(600.0 - p.a1(), 90000.0 - p.a0(), p.b0());
/// let phys = m.physical_named(&theta).unwrap();
/// assert!((phys.get("R").unwrap() - 2.0).abs() < 1e-9);
/// assert!((phys.get("L").unwrap() - 5e-3).abs() < 1e-12);
/// ```
pub type DcMotorModel<T, F, O = NoOffset> = Mapped<SecondOrder<T, F, O>, DcMotorMap>;

/// The DC motor's physical map (module docs): model parameters `a0, a1, b0` of
/// (δ² + a1δ + a0)ω = b0·v → `R, L, b`, with K and J known and the root choice `root`
/// ([`dc_motor_physical_with`]).
///
/// ```
/// use fdi_plants::dc_motor::{DcMotorMap, DcMotorParams, DcMotorRoot};
/// use fdi_traits::PhysicalMap;
/// let p = DcMotorParams::default();
/// let map = DcMotorMap::new(p.k, p.j, DcMotorRoot::ElectricalFaster)?;
/// let mut out = [0.0; 3];
/// map.physical(&[p.a0(), p.a1(), p.b0()], &mut out)?;
/// assert!((out[0] - p.r).abs() < 1e-12 * p.r && (out[1] - p.l).abs() < 1e-12 * p.l);
/// assert_eq!(map.physical_names(), ["R", "L", "b"]);
/// # Ok::<(), fdi_traits::FdiError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DcMotorMap {
    /// Known torque constant K, N m/A.
    pub k: f64,
    /// Known inertia J, kg m².
    pub j: f64,
    /// Which root of the rate quadratic is R/L.
    pub root: DcMotorRoot,
}

impl DcMotorMap {
    /// Validates K and J (finite, > 0; fields `"k"`, `"j"`).
    pub fn new(k: f64, j: f64, root: DcMotorRoot) -> Result<Self, FdiError> {
        for (field, v) in [("k", k), ("j", j)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FdiError::invalid(
                    field,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(DcMotorMap { k, j, root })
    }
}

static DC_MODEL: [&str; 3] = ["a0", "a1", "b0"];

impl PhysicalMap for DcMotorMap {
    fn physical_names(&self) -> &'static [&'static str] {
        &DC_PHYS
    }

    fn model_names(&self) -> &'static [&'static str] {
        &DC_MODEL
    }

    fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
        if out.len() != 3 {
            return Err(FdiError::DimensionMismatch {
                what: "DC motor physical output (R, L, b)",
                expected: 3,
                found: out.len(),
            });
        }
        if model.len() < 3 {
            return Err(FdiError::DimensionMismatch {
                what: "DC motor physical map input (a0, a1, b0)",
                expected: 3,
                found: model.len(),
            });
        }
        let rlb = dc_motor_physical_with(model[0], model[1], model[2], self.k, self.j, self.root)?;
        out.copy_from_slice(&rlb);
        Ok(())
    }
}

/// Builds the DC motor's identification model [`DcMotorModel`] from `cfg`: validates K and J
/// ([`DcMotorMap::new`]) and the SVF's (dt, η) as `SecondOrder::new` does; named `dc_motor2`
/// (`dc_motor2+offset`).
pub fn dc_motor_model<T: Real, F: Form, O: Offset>(
    cfg: DcMotorModelConfig,
) -> Result<DcMotorModel<T, F, O>, FdiError> {
    let map = DcMotorMap::new(cfg.k, cfg.j, cfg.root)?;
    let inner = SecondOrder::<T, F, O>::new(SecondOrderConfig {
        eta: cfg.eta,
        dt: cfg.dt,
        tm: None,
    })?;
    Mapped::named(
        inner,
        map,
        if O::ON {
            "dc_motor2+offset"
        } else {
            "dc_motor2"
        },
    )
}
