//! The magnetic levitation vehicle (MLV) of the seed paper, in the three variants of SPEC 2.2.
//!
//! # Constants (paper, section 4; SPEC 2.1)
//! k_i = 44 N/A, k_z = 58000 N/m, m = 3 kg, R = 7 Ω, L0 = 33 mH, i0 = 2 A, z0 = 1.5 mm, and the
//! derived model parameters of eq. 29: a0 = −k_z/m, a1 = k_i²/(mR), b0 = −k_i/(m L0), plus
//! Tm = L0/R and v0 = R i0 ([`MlvParams`]).
//!
//! # Variables
//! Deviation variables (SPEC notation): Δz = z − z0 (air gap, m, positive = larger gap),
//! Δi = i − i0 (A), Δv = v − v0 (V). The state is x = [Δz, Δz', Δi]; the inputs are
//! `[Δv, f_d]` with f_d a disturbance force (N, positive = increases the gap); the outputs are
//! `[Δz, Δi]` — deviation variables for **all** variants, including the nonlinear one, which integrates
//! the absolute state internally.
//!
//! # The variants ([`MlvVariant`])
//! * **`Paper`** — the paper's modified transfer function, **eq. 28**:
//!   ΔZ/ΔV = b0 / ((s + 1/Tm)(s² + a1 s + a0)), realised as
//!   m Δz'' = k_z Δz − k_i Δi − (k_i²/R) Δz' + f_d,  L0 Δi' = Δv − R Δi.
//!   (The paper has no f_d here; it enters as in eq. 22.) This is **not** the linearisation of the
//!   physics (SPEC 10.3): eq. 27 replaces the back-EMF coupling by a damping term.
//! * **`Linearised`** — the exact small-signal model, **eqs. 22–24** (with eq. 25 for L0):
//!   m Δz'' = k_z Δz − k_i Δi + f_d,  L0 Δi' = Δv − R Δi + k_i Δz'.
//!   Its transfer function is **eq. 26** exactly; its characteristic polynomial is
//!   s³ + (R/L0)s² + (k_i²/(m L0) − k_z/m)s − k_z R/(m L0), which differs from `Paper`'s
//!   (s + R/L0)(s² + a1 s + a0) by exactly −a1·s² (SPEC 2.2).
//! * **`Nonlinear`** — **eqs. 19–21** with absolute states [z, z', i]:
//!   m z'' = F0 − (K/4)(i/z)² + f_d,  (K/(2z) + Lσ) i' = v − R i + K i z'/(2z²).
//!   The paper's constants are **not mutually consistent** (SPEC 2.1, 10.1): eqs. 23 and 25 give
//!   K = μ0N²A = 2 k_i z0²/i0 = 2 L0 z0 = 9.9e-5 H·m, hence k_z = K i0²/(2 z0³) = k_i i0/z0 = 58667 N/m
//!   (not 58000), and a static force F0 = (K/4)(i0/z0)² = k_i i0/2 = 44 N (while m g = 29.43 N; the
//!   paper's eq. 21 also has the wrong sign, SPEC 10.2). This variant uses **K = 2 L0 z0** and the
//!   **static load F0 = (K/4)(i0/z0)²** (equivalently g_eff = F0/m = 14.67 m/s²), evaluated with the
//!   same expression as the force so that (i0, z0) is an equilibrium *exactly* in floating point. Its
//!   linearisation is the `Linearised` model with the K-consistent k_z = L0 i0²/z0² and
//!   k_i = L0 i0/z0 (= 44 for the paper's numbers); the `ki` and `kz` fields of [`MlvParams`] are not
//!   used by this variant. Integration: fixed-step RK4 with [`MlvConfig::nsub`] sub-steps per sample.
//!
//! # Faults (SPEC 2.2)
//! Parameter names `"R"` and `"L0"` ([`MLV_FAULT_PARAMETERS`]); anything else is rejected by
//! [`Mlv::new`]. With factors f_R, f_L active on the step from k to k + 1 (when k ≥ k_f):
//! * linear variants: R → f_R·R, L0 → f_L·L0 everywhere they appear (for `Paper` also in
//!   a1 = k_i²/(mR)); the exact ZOH is recomputed only when the factors change (a ramp changes them
//!   every sample during the ramp; then the ZOH is recomputed every sample, which allocates);
//! * `Nonlinear`: R → f_R·R; an L0 fault is a series (leakage) inductance Lσ = (f_L − 1)·L0 that
//!   produces no force. The operating voltage v0 either stays nominal, v0 = R i0 (default; then an R
//!   fault also acts as a −(R' − R) i0 voltage step), or, with [`MlvConfig::v0_tracks`], tracks the
//!   fault, v0' = R' i0 (like-for-like with the linear treatment).
//!
//! Sensor faults in the same schedule act on the measured gap and are applied by the loop wrapper
//! ([`ClosedLoop`](crate::ClosedLoop) / [`OpenLoop`](crate::OpenLoop)).
//!
//! All three variants are open-loop unstable (a real pole at +100.4, +112.1 and +113.0 s⁻¹), so
//! [`Mlv`] is a [`PhysicalPlant`] but not an [`fdi_traits::Plant`]: run it inside a
//! [`ClosedLoop`](crate::ClosedLoop).
//!
//! ```
//! use fdi_plants::{Mlv, MlvConfig, MlvParams, MlvVariant, PhysicalPlant};
//! let p = MlvParams::default();
//! assert!((p.a1() - 44.0f64.powi(2) / 21.0).abs() < 1e-12);
//! let mlv = Mlv::new(MlvConfig { variant: MlvVariant::Linearised, ..Default::default() }).unwrap();
//! let lin = mlv.linearise(&[1.0, 1.0]).unwrap();
//! assert!(!lin.is_stable());
//! ```

use alloc::format;

use alloc::boxed::Box;
use alloc::vec::Vec;
use core::any::Any;

use fdi_traits::arith::finite_mask_of;
use fdi_traits::{FaultSchedule, FdiError, LaneRngs, Lanes};
use nalgebra::{DMatrix, Matrix3, Matrix3x2, Vector2, Vector3};

use crate::faults::{FactorCache, ParameterFaults};
use crate::integrate::rk4;
use crate::lti::{DiscreteLti, lti_step};
use crate::plant::{LanePhysical, LinearModel, MAX_LANES, PhysicalPlant};

/// The fault parameters of the MLV, in the order [`Mlv`] takes factors: `["R", "L0"]`.
pub const MLV_FAULT_PARAMETERS: [&str; 2] = ["R", "L0"];
/// Input index of Δv (V).
pub const MLV_DV: usize = 0;
/// Input index of the disturbance force f_d (N).
pub const MLV_FD: usize = 1;
/// Output index of Δz (m).
pub const MLV_DZ: usize = 0;
/// Output index of Δi (A).
pub const MLV_DI: usize = 1;

const INPUT_NAMES: [&str; 2] = ["dv", "fd"];
const OUTPUT_NAMES: [&str; 2] = ["dz", "di"];

/// Physical constants of the MLV (paper, section 4). `Default` is the paper's set.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct MlvParams {
    /// Force–current constant k_i, N/A (44).
    pub ki: f64,
    /// Force–gap constant k_z, N/m (58000).
    pub kz: f64,
    /// Suspended mass m, kg (3).
    pub m: f64,
    /// Winding resistance R, Ω (7).
    pub r: f64,
    /// Winding inductance at the operating point L0, H (0.033).
    pub l0: f64,
    /// Operating current i0, A (2).
    pub i0: f64,
    /// Operating air gap z0, m (1.5e-3).
    pub z0: f64,
}

impl Default for MlvParams {
    fn default() -> Self {
        MlvParams {
            ki: 44.0,
            kz: 58000.0,
            m: 3.0,
            r: 7.0,
            l0: 0.033,
            i0: 2.0,
            z0: 1.5e-3,
        }
    }
}

impl MlvParams {
    /// a0 = −k_z/m (eq. 29), s⁻².
    pub fn a0(&self) -> f64 {
        -self.kz / self.m
    }
    /// a1 = k_i²/(mR) (eq. 29), s⁻¹.
    pub fn a1(&self) -> f64 {
        self.ki * self.ki / (self.m * self.r)
    }
    /// b0 = −k_i/(m L0) (eq. 29), m/(V s³).
    pub fn b0(&self) -> f64 {
        -self.ki / (self.m * self.l0)
    }
    /// Tm = L0/R (eq. 27), s.
    pub fn tm(&self) -> f64 {
        self.l0 / self.r
    }
    /// v0 = R i0, V.
    pub fn v0(&self) -> f64 {
        self.r * self.i0
    }
    /// K = μ0N²A = 2 L0 z0 (eq. 25), H·m — the nonlinear variant's magnet constant.
    pub fn magnet_constant(&self) -> f64 {
        2.0 * self.l0 * self.z0
    }
    /// The nonlinear variant's static load F0 = (K/4)(i0/z0)² (= k_i i0/2 = 44 N for the paper's
    /// numbers), N.
    pub fn static_load(&self) -> f64 {
        magnet_force(self.magnet_constant(), self.i0, 1.0 / self.z0)
    }
    /// k_i consistent with K (eq. 23): K i0/(2 z0²) = L0 i0/z0, N/A.
    pub fn ki_consistent(&self) -> f64 {
        let k = self.magnet_constant();
        k * self.i0 / (2.0 * self.z0 * self.z0)
    }
    /// k_z consistent with K (eq. 23): K i0²/(2 z0³) = L0 i0²/z0² (58667 N/m), N/m.
    pub fn kz_consistent(&self) -> f64 {
        let k = self.magnet_constant();
        k * self.i0 * self.i0 / (2.0 * self.z0 * self.z0 * self.z0)
    }

    /// Checks that every constant is finite and > 0.
    pub fn validate(&self) -> Result<(), FdiError> {
        let fields: [(&'static str, f64); 7] = [
            ("params.ki", self.ki),
            ("params.kz", self.kz),
            ("params.m", self.m),
            ("params.r", self.r),
            ("params.l0", self.l0),
            ("params.i0", self.i0),
            ("params.z0", self.z0),
        ];
        for (name, v) in fields {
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

/// The attraction force (K/4)(i/z)² of eq. 19 (K = μ0N²A), from 1/z (one division per evaluation
/// of the right-hand side). F0 uses the same expression, so (i0, z0) is an exact equilibrium.
#[inline(always)]
fn magnet_force(k: f64, i: f64, inv_z: f64) -> f64 {
    let r = i * inv_z;
    0.25 * k * (r * r)
}

/// Which MLV model (SPEC 2.2; see the module docs for the equations).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum MlvVariant {
    /// The paper's modified transfer function, eq. 28.
    #[default]
    Paper,
    /// The exact small-signal model, eqs. 22–24 (transfer function eq. 26).
    Linearised,
    /// The nonlinear electromagnet, eqs. 19–21, with SPEC 2.1's consistent K and F0.
    Nonlinear,
}

impl MlvVariant {
    /// `"paper"`, `"linearised"` or `"nonlinear"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            MlvVariant::Paper => "paper",
            MlvVariant::Linearised => "linearised",
            MlvVariant::Nonlinear => "nonlinear",
        }
    }
}

/// Configuration of an [`Mlv`]. `Default`: `Paper`, dt = 0.1 ms, the paper's constants, 4 RK4
/// sub-steps, v0 nominal, no faults.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct MlvConfig {
    /// Model variant.
    pub variant: MlvVariant,
    /// Sampling period, s (finite, > 0).
    pub dt: f64,
    /// Physical constants.
    pub params: MlvParams,
    /// RK4 sub-steps per sample for `Nonlinear` (1 ..= 10000; 4 is enough at 0.1 ms). Ignored by the
    /// linear variants (exact ZOH).
    pub nsub: usize,
    /// `Nonlinear` only: the operating voltage tracks an R fault (v0' = R' i0) instead of staying at
    /// the nominal R i0.
    pub v0_tracks: bool,
    /// Faults: parameters `"R"`, `"L0"` and sensor faults on the measured gap.
    pub faults: FaultSchedule,
}

impl Default for MlvConfig {
    fn default() -> Self {
        MlvConfig {
            variant: MlvVariant::Paper,
            dt: 1e-4,
            params: MlvParams::default(),
            nsub: 4,
            v0_tracks: false,
            faults: FaultSchedule::none(),
        }
    }
}

/// The MLV plant (a [`PhysicalPlant`]; wrap it in a [`ClosedLoop`](crate::ClosedLoop)).
#[derive(Clone, Debug)]
pub struct Mlv {
    cfg: MlvConfig,
    pf: ParameterFaults<2>,
    /// Linear variants: deviation state [Δz, Δz', Δi]; nonlinear: absolute [z, z', i].
    x: Vector3<f64>,
    lti: DiscreteLti<3, 2>,
    /// The factors `lti` was discretised for.
    cached: FactorCache<2>,
    /// Nonlinear constants K and F0.
    k_mag: f64,
    f0: f64,
}

impl Mlv {
    /// Validates the configuration (dt, constants, nsub, fault names and numbers) and builds the
    /// plant at its equilibrium.
    pub fn new(cfg: MlvConfig) -> Result<Self, FdiError> {
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0 s, got {}", cfg.dt),
            ));
        }
        cfg.params.validate()?;
        if !(1..=10_000).contains(&cfg.nsub) {
            return Err(FdiError::invalid(
                "nsub",
                format!("RK4 sub-steps must lie in 1..=10000, got {}", cfg.nsub),
            ));
        }
        let pf = ParameterFaults::new(&cfg.faults, &MLV_FAULT_PARAMETERS, cfg.dt)?;
        let k_mag = cfg.params.magnet_constant();
        let f0 = cfg.params.static_load();
        let mut mlv = Mlv {
            lti: DiscreteLti {
                phi: Matrix3::identity(),
                gamma: Matrix3x2::zeros(),
            },
            cfg,
            pf,
            x: Vector3::zeros(),
            cached: FactorCache::default(),
            k_mag,
            f0,
        };
        if mlv.cfg.variant != MlvVariant::Nonlinear {
            mlv.lti = mlv.discrete([1.0, 1.0])?;
        }
        mlv.reset();
        Ok(mlv)
    }

    /// The configuration.
    pub fn config(&self) -> &MlvConfig {
        &self.cfg
    }

    /// The deviation state [Δz, Δz', Δi] at the current sample.
    pub fn state(&self) -> Vector3<f64> {
        match self.cfg.variant {
            MlvVariant::Nonlinear => {
                let p = &self.cfg.params;
                Vector3::new(self.x[0] - p.z0, self.x[1], self.x[2] - p.i0)
            }
            _ => self.x,
        }
    }

    /// The factors [f_R, f_L] acting on the step from k to k + 1.
    pub fn factors_at(&self, k: u64) -> [f64; 2] {
        self.pf.factors(k)
    }

    /// Continuous (A, B) of the linear model for factors [f_R, f_L]: the variant's own matrices for
    /// `Paper` and `Linearised`, the Jacobian at (i0, z0) for `Nonlinear`. B's columns: Δv, f_d.
    pub fn continuous(&self, factors: [f64; 2]) -> (Matrix3<f64>, Matrix3x2<f64>) {
        let p = &self.cfg.params;
        let r = factors[0] * p.r;
        let m = p.m;
        let (kz, ki, l) = match self.cfg.variant {
            MlvVariant::Nonlinear => {
                // Jacobian of eqs. 19–20 at (z0, 0, i0): ∂F/∂z = K i0²/(2z0³), ∂F/∂i = K i0/(2z0²),
                // winding inductance K/(2z0) + Lσ.
                let lsig = (factors[1] - 1.0) * p.l0;
                let l = self.k_mag / (2.0 * p.z0) + lsig;
                (p.kz_consistent(), p.ki_consistent(), l)
            }
            _ => (p.kz, p.ki, factors[1] * p.l0),
        };
        let a = match self.cfg.variant {
            MlvVariant::Paper => Matrix3::new(
                0.0,
                1.0,
                0.0,
                kz / m,
                -ki * ki / (m * r),
                -ki / m,
                0.0,
                0.0,
                -r / l,
            ),
            _ => Matrix3::new(0.0, 1.0, 0.0, kz / m, 0.0, -ki / m, 0.0, ki / l, -r / l),
        };
        let b = Matrix3x2::new(0.0, 0.0, 0.0, 1.0 / m, 1.0 / l, 0.0);
        (a, b)
    }

    /// The exact ZOH discretisation of [`continuous`](Self::continuous).
    pub fn discrete(&self, factors: [f64; 2]) -> Result<DiscreteLti<3, 2>, FdiError> {
        let (a, b) = self.continuous(factors);
        DiscreteLti::from_continuous(&a, &b, self.cfg.dt)
    }

    /// The state derivative in deviation coordinates, d/dt [Δz, Δz', Δi], at deviation state `dx` with
    /// inputs `[Δv, f_d]` and factors [f_R, f_L]: A dx + B u for the linear variants, eqs. 19–20 for
    /// `Nonlinear`.
    pub fn derivative(&self, dx: &Vector3<f64>, u: [f64; 2], factors: [f64; 2]) -> Vector3<f64> {
        match self.cfg.variant {
            MlvVariant::Nonlinear => {
                let p = &self.cfg.params;
                let xa = Vector3::new(p.z0 + dx[0], dx[1], p.i0 + dx[2]);
                let v = self.v0(factors) + u[0];
                self.nonlinear_rhs(&xa, v, u[1], factors)
            }
            _ => {
                let (a, b) = self.continuous(factors);
                a * dx + b * Vector2::new(u[0], u[1])
            }
        }
    }

    /// The operating voltage for factors: R i0, or R' i0 with `v0_tracks`.
    fn v0(&self, factors: [f64; 2]) -> f64 {
        let p = &self.cfg.params;
        if self.cfg.v0_tracks {
            factors[0] * p.r * p.i0
        } else {
            p.r * p.i0
        }
    }

    /// Eqs. 19–21 in absolute coordinates [z, z', i] with SPEC 2.1's K and F0.
    #[inline(always)]
    fn nonlinear_rhs(&self, x: &Vector3<f64>, v: f64, fd: f64, factors: [f64; 2]) -> Vector3<f64> {
        let p = &self.cfg.params;
        let k = self.k_mag;
        let (z, w, i) = (x[0], x[1], x[2]);
        let r = factors[0] * p.r;
        let lsig = (factors[1] - 1.0) * p.l0;
        let inv_z = 1.0 / z;
        let half_k_inv_z = 0.5 * k * inv_z; // K/(2z)
        let acc = (self.f0 - magnet_force(k, i, inv_z) + fd) / p.m;
        let di = (v - r * i + half_k_inv_z * inv_z * i * w) / (half_k_inv_z + lsig);
        Vector3::new(w, acc, di)
    }
}

impl PhysicalPlant for Mlv {
    fn name(&self) -> &'static str {
        match self.cfg.variant {
            MlvVariant::Paper => "mlv/paper",
            MlvVariant::Linearised => "mlv/linearised",
            MlvVariant::Nonlinear => "mlv/nonlinear",
        }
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
        "dz_meas"
    }

    #[inline]
    fn output(&self, y: &mut [f64]) {
        debug_assert_eq!(y.len(), 2);
        match self.cfg.variant {
            MlvVariant::Nonlinear => {
                y[0] = self.x[0] - self.cfg.params.z0;
                y[1] = self.x[2] - self.cfg.params.i0;
            }
            _ => {
                y[0] = self.x[0];
                y[1] = self.x[2];
            }
        }
    }

    #[inline]
    fn advance(&mut self, k: u64, u: &[f64], _rng: &mut dyn rand::Rng) -> Result<(), FdiError> {
        debug_assert_eq!(u.len(), 2);
        let (dv, fd) = (u[0], u[1]);
        if finite_mask_of(&[dv, fd]) == 0 {
            return Err(FdiError::NonFinite {
                what: "MLV input",
                step: k,
            });
        }
        match self.cfg.variant {
            MlvVariant::Nonlinear => {
                let factors = if self.pf.is_empty() {
                    [1.0, 1.0]
                } else {
                    self.pf.factors(k)
                };
                let v = self.v0(factors) + dv;
                let next = rk4(&self.x, self.cfg.dt, self.cfg.nsub, |x| {
                    self.nonlinear_rhs(x, v, fd, factors)
                });
                let z = next[0];
                let lsig = (factors[1] - 1.0) * self.cfg.params.l0;
                let inductance = self.k_mag / (2.0 * z) + lsig;
                if finite_mask_of(next.as_slice()) == 0 || !(z > 0.0 && inductance > 0.0) {
                    return Err(FdiError::Diverged {
                        what: "MLV air gap z (the nonlinear model needs z > 0)",
                        step: k,
                        value: z,
                    });
                }
                self.x = next;
            }
            _ => {
                if let Some(factors) = self.pf.refresh(k, &mut self.cached) {
                    self.lti = self.discrete(factors)?;
                    self.pf.commit(k, factors, &mut self.cached);
                }
                let next = self.lti.step(&self.x, &Vector2::new(dv, fd));
                if finite_mask_of(next.as_slice()) == 0 {
                    return Err(FdiError::NonFinite {
                        what: "MLV state",
                        step: k,
                    });
                }
                self.x = next;
            }
        }
        Ok(())
    }

    fn reset(&mut self) {
        let p = self.cfg.params;
        self.x = match self.cfg.variant {
            MlvVariant::Nonlinear => Vector3::new(p.z0, 0.0, p.i0),
            _ => Vector3::zeros(),
        };
    }

    fn fault_parameters(&self) -> &'static [&'static str] {
        &MLV_FAULT_PARAMETERS
    }

    /// The linear variants (`Paper`, `Linearised`) in lock-step ([`MlvLanes`]); the nonlinear one
    /// runs per lane.
    fn lanes(&self, others: &[&dyn Any]) -> Option<Box<dyn LanePhysical>> {
        if self.cfg.variant == MlvVariant::Nonlinear || others.len() >= MAX_LANES {
            return None;
        }
        let mut lanes = alloc::vec![self.clone()];
        for o in others {
            let m = o.downcast_ref::<Mlv>()?;
            if m.cfg.variant != self.cfg.variant {
                return None;
            }
            lanes.push(m.clone());
        }
        Some(Box::new(MlvLanes::new(lanes)))
    }

    fn faults(&self) -> &FaultSchedule {
        &self.cfg.faults
    }

    fn linearise(&self, factors: &[f64]) -> Result<LinearModel, FdiError> {
        if factors.len() != 2 {
            return Err(FdiError::DimensionMismatch {
                what: "MLV fault factors [R, L0]",
                expected: 2,
                found: factors.len(),
            });
        }
        if factors.iter().any(|f| !(f.is_finite() && *f > 0.0)) {
            return Err(FdiError::invalid(
                "factors",
                format!("fault factors must be finite and > 0, got {factors:?}"),
            ));
        }
        let (a, b) = self.continuous([factors[0], factors[1]]);
        Ok(LinearModel {
            a: DMatrix::from_column_slice(3, 3, a.as_slice()),
            b: DMatrix::from_column_slice(3, 2, b.as_slice()),
            c: DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        })
    }
}
/// One f64 lane per run.
type Lane = Lanes<f64, MAX_LANES>;

/// Up to [`MAX_LANES`] linear MLVs (`Paper` or `Linearised`) in lock-step: the state and each lane's
/// own Φ, Γ in lane registers, advanced by the one ZOH kernel [`lti_step`] that
/// [`DiscreteLti::step`] also calls. Each lane keeps its own plant for its fault schedule and
/// rediscretises (scalar, as the plant itself does) when its factors change.
struct MlvLanes {
    /// Lane l's plant (its schedule and discretisation; its own state is not used).
    lanes: Vec<Mlv>,
    x: [Lane; 3],
    phi: [[Lane; 3]; 3],
    gamma: [[Lane; 2]; 3],
}

impl MlvLanes {
    fn new(lanes: Vec<Mlv>) -> Self {
        // Spare lanes (past `lanes.len()`) repeat lane 0's system at rest: finite, never read.
        let src = |l: usize| if l < lanes.len() { l } else { 0 };
        let x = core::array::from_fn(|i| {
            Lanes(core::array::from_fn(|l| {
                if l < lanes.len() { lanes[l].x[i] } else { 0.0 }
            }))
        });
        let phi = core::array::from_fn(|i| {
            core::array::from_fn(|j| Lanes(core::array::from_fn(|l| lanes[src(l)].lti.phi[(i, j)])))
        });
        let gamma = core::array::from_fn(|i| {
            core::array::from_fn(|j| {
                Lanes(core::array::from_fn(|l| lanes[src(l)].lti.gamma[(i, j)]))
            })
        });
        MlvLanes {
            lanes,
            x,
            phi,
            gamma,
        }
    }
}

impl LanePhysical for MlvLanes {
    fn width(&self) -> usize {
        self.lanes.len()
    }

    #[inline]
    fn output(&self, y: &mut [f64]) {
        for l in 0..self.lanes.len() {
            y[2 * l] = self.x[0].0[l];
            y[2 * l + 1] = self.x[2].0[l];
        }
    }

    #[inline]
    fn advance(&mut self, k: u64, u: &[f64], _rngs: &mut dyn LaneRngs) -> Result<(), FdiError> {
        let mut dv = Lane::splat(0.0);
        let mut fd = Lane::splat(0.0);
        for (l, p) in self.lanes.iter_mut().enumerate() {
            let (v, f) = (u[2 * l], u[2 * l + 1]);
            if !(v.is_finite() && f.is_finite()) {
                return Err(FdiError::NonFinite {
                    what: "MLV input",
                    step: k,
                });
            }
            (dv.0[l], fd.0[l]) = (v, f);
            if p.pf.is_empty() {
                continue;
            }
            if let Some(factors) = p.pf.refresh(k, &mut p.cached) {
                p.lti = p.discrete(factors)?;
                p.pf.commit(k, factors, &mut p.cached);
                for i in 0..3 {
                    for j in 0..3 {
                        self.phi[i][j].0[l] = p.lti.phi[(i, j)];
                    }
                    for j in 0..2 {
                        self.gamma[i][j].0[l] = p.lti.gamma[(i, j)];
                    }
                }
            }
        }
        let next = lti_step(
            |i, j| self.phi[i][j],
            |i, j| self.gamma[i][j],
            &self.x,
            &[dv, fd],
        );
        let used = (1 << self.lanes.len()) - 1;
        if finite_mask_of(&next) & used != used {
            return Err(FdiError::NonFinite {
                what: "MLV state",
                step: k,
            });
        }
        self.x = next;
        Ok(())
    }
}
