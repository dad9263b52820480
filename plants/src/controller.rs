//! The reference controller of SPEC 2.3 and the closed-loop analysis of a plant with it.
//!
//! PID on the measured gap with a filtered derivative, plus current feedback, in SPEC 2.3's exact
//! update order:
//!
//! ```text
//! D(k)   = c1·D(k−1) + c2·(y(k) − y(k−1))        c1 = τ/(τ+T), c2 = Kd/(τ+T)
//! Δv(k)  = Kp·y(k) + Ki·I(k) + D(k) − Kc·Δi(k) + w(k)
//! I(k+1) = I(k) + T·y(k)
//! ```
//!
//! with y(−1) = 0, I(0) = 0, D(−1) = 0 (SPEC 3.4). Default gains (robust for all MLV variants and
//! fault cases for T from 0.1 to 2 ms): Kp = 6e4 V/m, Ki = 6e5 V/(m s), Kd = 300 V s/m, τ = 0.5 ms,
//! Kc = 20 V/A.
//!
//! ```
//! use fdi_plants::{PidConfig, PidController};
//! let mut c = PidController::new(&PidConfig::default(), 1e-4).unwrap();
//! // First sample, y(0) = 1 µm: D(0) = c2·1e-6, Δv(0) = Kp·1e-6 + 0 + D(0).
//! let dv = c.update(1e-6, 0.0, 0.0);
//! let c2 = 300.0 / (0.5e-3 + 1e-4);
//! assert!((dv - (6e4 * 1e-6 + c2 * 1e-6)).abs() < 1e-15);
//! ```

use alloc::format;
use alloc::vec::Vec;

use fdi_traits::{Arith, FdiError};
use nalgebra::{Complex, DMatrix, DVector};

use crate::plant::LinearModel;

/// Gains of the reference controller (SPEC 2.3). `Default` is SPEC's set.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct PidConfig {
    /// Proportional gain Kp, V/m (6e4).
    pub kp: f64,
    /// Integral gain Ki, V/(m s) (6e5).
    pub ki: f64,
    /// Derivative gain Kd, V s/m (300).
    pub kd: f64,
    /// Derivative filter time constant τ, s (0.5e-3; 0 = unfiltered difference quotient).
    pub tau: f64,
    /// Current feedback gain Kc, V/A (20).
    pub kc: f64,
}

impl Default for PidConfig {
    fn default() -> Self {
        PidConfig {
            kp: 6e4,
            ki: 6e5,
            kd: 300.0,
            tau: 0.5e-3,
            kc: 20.0,
        }
    }
}

impl PidConfig {
    /// The derivative filter coefficients (c1, c2) = (τ/(τ+T), Kd/(τ+T)).
    pub fn coefficients(&self, dt: f64) -> (f64, f64) {
        (self.tau / (self.tau + dt), self.kd / (self.tau + dt))
    }

    fn validate(&self, dt: f64) -> Result<(), FdiError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0 s, got {dt}"),
            ));
        }
        for (name, v) in [
            ("controller.kp", self.kp),
            ("controller.ki", self.ki),
            ("controller.kd", self.kd),
            ("controller.kc", self.kc),
        ] {
            if !v.is_finite() {
                return Err(FdiError::invalid(
                    name,
                    format!("gain must be finite, got {v}"),
                ));
            }
        }
        if !(self.tau.is_finite() && self.tau >= 0.0) {
            return Err(FdiError::invalid(
                "controller.tau",
                format!(
                    "derivative filter time constant must be finite and ≥ 0 s, got {}",
                    self.tau
                ),
            ));
        }
        Ok(())
    }
}

/// The reference controller of SPEC 2.3 (a discrete PID with filtered derivative and current
/// feedback). Per sample: [`update`](Self::update) with y(k), Δi(k), w(k) returns Δv(k).
#[derive(Clone, Debug, PartialEq)]
pub struct PidController {
    cfg: PidConfig,
    dt: f64,
    c1: f64,
    c2: f64,
    state: PidState<f64>,
}

/// The controller's state [I(k), D(k−1), y(k−1)] over an [`Arith`] scalar: one loop (`f64`) or
/// several loops in lock-step ([`fdi_traits::Lanes`]), advanced by the one kernel [`PidController::step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidState<A> {
    /// I(k).
    pub integ: A,
    /// D(k−1).
    pub d_prev: A,
    /// y(k−1).
    pub y_prev: A,
}

impl<A: Arith<Elem = f64>> PidState<A> {
    /// At rest: I = D = y(−1) = 0.
    pub fn rest() -> Self {
        let z = A::splat(0.0);
        PidState {
            integ: z,
            d_prev: z,
            y_prev: z,
        }
    }
}

/// SPEC's name for [`PidController`] with [`PidConfig::default`].
pub type ReferenceController = PidController;

impl PidController {
    /// A controller with period `dt` at rest (I = D = y(−1) = 0). Errors name the bad field.
    pub fn new(cfg: &PidConfig, dt: f64) -> Result<Self, FdiError> {
        cfg.validate(dt)?;
        let (c1, c2) = cfg.coefficients(dt);
        Ok(PidController {
            cfg: *cfg,
            dt,
            c1,
            c2,
            state: PidState::rest(),
        })
    }

    /// The gains.
    pub fn config(&self) -> &PidConfig {
        &self.cfg
    }

    /// One sample: from the measured gap y(k), the current Δi(k) and the excitation w(k), returns
    /// Δv(k) and advances I, D and y(k−1) (SPEC 2.3's order).
    #[inline]
    pub fn update(&mut self, y: f64, current: f64, w: f64) -> f64 {
        let mut st = self.state;
        let dv = self.step(&mut st, y, current, w);
        self.state = st;
        dv
    }

    /// The update of [`PidController::update`] on a state `st` of any [`Arith`] scalar — the one
    /// implementation, which the scalar update and the lock-step loops
    /// ([`ClosedLoop`](crate::ClosedLoop)'s lane form) both call, so that lane `i` of a lock-step
    /// update is bit for bit the scalar update on lane `i`'s values.
    #[inline(always)]
    pub fn step<A: Arith<Elem = f64>>(&self, st: &mut PidState<A>, y: A, current: A, w: A) -> A {
        let s = A::splat;
        let d = s(self.c1) * st.d_prev + s(self.c2) * (y - st.y_prev);
        let dv = s(self.cfg.kp) * y + s(self.cfg.ki) * st.integ + d - s(self.cfg.kc) * current + w;
        st.integ += s(self.dt) * y;
        st.d_prev = d;
        st.y_prev = y;
        dv
    }

    /// The controller state [I(k), D(k−1), y(k−1)] before the next update.
    pub fn state(&self) -> [f64; 3] {
        [self.state.integ, self.state.d_prev, self.state.y_prev]
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.state = PidState::rest();
    }
}

/// The discrete closed loop of a linear plant with the reference controller, noise-free:
/// ξ(k+1) = A_cl ξ(k) + b_w w(k) with ξ = [x; I; D(k−1); y(k−1)].
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedLoopLinear {
    /// A_cl, (n + 3) × (n + 3).
    pub a: DMatrix<f64>,
    /// The excitation column b_w.
    pub b_w: DVector<f64>,
}

impl ClosedLoopLinear {
    /// Builds the closed loop of `plant` (exact ZOH with period `dt`; C row 0 = measured gap, C row 1
    /// = current, B column 0 = actuator) with the controller `pid`:
    ///
    /// ```text
    /// Δv(k)  = (Kp + c2)·C₀x + Ki·I + c1·D(k−1) − c2·y(k−1) − Kc·C₁x + w
    /// x(k+1) = Φx + Γ₀Δv,  I(k+1) = I + T·C₀x,  D(k) = c1·D(k−1) + c2·(C₀x − y(k−1)),  y(k) = C₀x
    /// ```
    pub fn new(plant: &LinearModel, pid: &PidConfig, dt: f64) -> Result<Self, FdiError> {
        pid.validate(dt)?;
        let n = plant.a.nrows();
        if plant.c.nrows() < 2 || plant.b.ncols() < 1 {
            return Err(FdiError::Unsupported {
                what: "closed-loop analysis",
                reason: format!(
                    "needs outputs [measured, current] and the actuator as input 0; the model has {} outputs and {} inputs",
                    plant.c.nrows(),
                    plant.b.ncols()
                ),
            });
        }
        let z = plant.zoh(dt)?;
        let (c1, c2) = pid.coefficients(dt);
        let g = z.gamma.column(0).into_owned();
        let cy = plant.c.row(0).into_owned();
        let ci = plant.c.row(1).into_owned();
        let kx = &cy * (pid.kp + c2) - &ci * pid.kc; // 1 × n
        let mut a = DMatrix::<f64>::zeros(n + 3, n + 3);
        let top = &z.phi + &g * &kx;
        a.view_mut((0, 0), (n, n)).copy_from(&top);
        a.view_mut((0, n), (n, 1)).copy_from(&(&g * pid.ki));
        a.view_mut((0, n + 1), (n, 1)).copy_from(&(&g * c1));
        a.view_mut((0, n + 2), (n, 1)).copy_from(&(&g * -c2));
        // I(k+1) = I + T·y
        a.view_mut((n, 0), (1, n)).copy_from(&(&cy * dt));
        a[(n, n)] = 1.0;
        // D(k) = c1·D(k−1) + c2·y − c2·y(k−1)
        a.view_mut((n + 1, 0), (1, n)).copy_from(&(&cy * c2));
        a[(n + 1, n + 1)] = c1;
        a[(n + 1, n + 2)] = -c2;
        // y(k) = C₀x
        a.view_mut((n + 2, 0), (1, n)).copy_from(&cy);
        let mut b_w = DVector::<f64>::zeros(n + 3);
        b_w.rows_mut(0, n).copy_from(&g);
        Ok(ClosedLoopLinear { a, b_w })
    }

    /// The closed-loop eigenvalues (z-plane); NaN where [`ClosedLoopLinear::try_poles`] fails.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        self.try_poles()
            .unwrap_or_else(|_| alloc::vec![Complex::new(f64::NAN, f64::NAN); self.a.nrows()])
    }

    /// The closed-loop eigenvalues (z-plane), with an iteration cap ([`crate::plant::eigenvalues`]).
    pub fn try_poles(&self) -> Result<Vec<Complex<f64>>, FdiError> {
        crate::plant::eigenvalues(&self.a)
    }

    /// The spectral radius max |λ| (stable iff < 1); NaN where the eigenvalues fail.
    pub fn spectral_radius(&self) -> f64 {
        self.try_spectral_radius().unwrap_or(f64::NAN)
    }

    /// The spectral radius max |λ|, or the eigenvalue routine's error.
    pub fn try_spectral_radius(&self) -> Result<f64, FdiError> {
        Ok(self
            .try_poles()?
            .iter()
            .map(|p| p.norm())
            .fold(0.0, f64::max))
    }
}
