//! The bare physics of a plant ([`PhysicalPlant`]) and its small-signal model ([`LinearModel`]).
//!
//! A [`PhysicalPlant`] is a state, its parameters and its fault schedule, with the read-the-output /
//! advance-one-sample split a feedback loop needs (the controller must see y(k) before it chooses
//! u(k)). It is deliberately **not** an [`fdi_traits::Plant`]: a bare plant becomes one only inside a
//! loop wrapper, [`ClosedLoop`](crate::ClosedLoop) (stabilised by the reference controller) or
//! [`OpenLoop`](crate::OpenLoop) (which refuses an open-loop-unstable plant unless explicitly
//! allowed). So the unstable magnetic levitation vehicle cannot be simulated open loop by accident.
//!
//! Both wrappers add the measurement path (noise and the *sensor* faults of the plant's schedule);
//! the bare plant's outputs are the true values.

use alloc::boxed::Box;
use alloc::format;
use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;
use core::any::Any;

use fdi_delta::zoh::Zoh;
use fdi_traits::{FaultKind, FaultSchedule, FdiError, LaneRngs};
use nalgebra::{Complex, DMatrix};

/// The bare physics of a simulated plant (true values, f64, slice I/O, object-safe).
///
/// # Contract
/// * Per sample k a loop wrapper calls [`output`](PhysicalPlant::output) (the outputs *at* k, before
///   u(k) acts: the plant is strictly proper), then [`advance`](PhysicalPlant::advance) with u(k), which
///   holds u(k) over `[k·dt, (k+1)·dt)` (zero-order hold) and uses the faulty parameters when
///   `k ≥ k_f = round(t_f/dt)` (SPEC 3.4, step 6).
/// * The fault schedule is part of the construction. Parameter faults act in the plant; sensor faults
///   (bias, drift, stuck-at, dropout) are kept in the same schedule and applied by the loop wrapper to
///   the measured output 0.
/// * Output 0 is the measured (controlled) variable; for use in [`ClosedLoop`](crate::ClosedLoop),
///   output 1 is the current fed back by the controller's `Kc` term and input 0 is the actuator voltage.
///
/// See `docs/adding-a-plant.md` for a complete implementation (the DC motor).
pub trait PhysicalPlant: Send {
    /// Short name for messages and reports, e.g. `"mlv/paper"`.
    fn name(&self) -> &'static str;
    /// Sampling period, s.
    fn dt(&self) -> f64;
    /// Names of the inputs, in order (e.g. `["dv", "fd"]`).
    fn input_names(&self) -> &'static [&'static str];
    /// Names of the (true) outputs, in order (e.g. `["dz", "di"]`).
    fn output_names(&self) -> &'static [&'static str];
    /// Name of the measured version of output 0 (e.g. `"dz_meas"`).
    fn measured_name(&self) -> &'static str;
    /// Number of inputs.
    fn n_inputs(&self) -> usize {
        self.input_names().len()
    }
    /// Number of outputs.
    fn n_outputs(&self) -> usize {
        self.output_names().len()
    }
    /// Writes the true outputs at the current sample into `y` (`y.len() == n_outputs()`).
    fn output(&self, y: &mut [f64]);
    /// Advances from sample `k` to `k + 1` holding `u` (`u.len() == n_inputs()`). A non-finite input
    /// is an error and leaves the state unchanged.
    fn advance(&mut self, k: u64, u: &[f64], rng: &mut dyn rand::Rng) -> Result<(), FdiError>;
    /// Returns to the initial state (equilibrium, zero deviation); the fault schedule is kept.
    fn reset(&mut self);
    /// The parameter names faults may change (what the schedule was validated against).
    fn fault_parameters(&self) -> &'static [&'static str];
    /// The fault schedule given at construction (parameter and sensor faults).
    fn faults(&self) -> &FaultSchedule;
    /// The continuous-time small-signal model about the nominal operating point, with the fault
    /// parameters multiplied by `factors` (same order as [`fault_parameters`](Self::fault_parameters)).
    fn linearise(&self, factors: &[f64]) -> Result<LinearModel, FdiError>;
    /// A lock-step form of this plant (lane 0) and `others` (lanes 1, …: plants of the same type
    /// built for other runs, as [`Any`], all at the same sample), or `None` (the default): then a
    /// loop wrapper steps each plant by itself, so a plant never has to know about lanes. The
    /// form owns copies of the lanes' states and must follow [`LanePhysical`]'s contract.
    fn lanes(&self, others: &[&dyn Any]) -> Option<Box<dyn LanePhysical>> {
        let _ = others;
        None
    }
}

/// The widest lock-step group the built-in plants' lane forms take ([`PhysicalPlant::lanes`],
/// [`fdi_traits::Plant::lanes`]): four f64 lanes, one AVX2 register.
pub const MAX_LANES: usize = 4;

/// Several copies of one [`PhysicalPlant`] in lock-step, one run per lane (the bare physics under a
/// loop wrapper's lane form).
///
/// # Contract
/// Lane `l`'s outputs are `y[l·n .. (l+1)·n]` and its inputs `u[l·m .. (l+1)·m]`, with `n` and `m`
/// the plant's [`n_outputs`](PhysicalPlant::n_outputs) and [`n_inputs`](PhysicalPlant::n_inputs).
/// Lane by lane, [`output`](LanePhysical::output) and [`advance`](LanePhysical::advance) give bit
/// for bit what that lane's own plant gives; `advance` fails where any lane's own `advance` would
/// fail (the caller then reruns the lanes one by one), and after a failure the form is not used
/// again.
pub trait LanePhysical: Send {
    /// Number of lanes.
    fn width(&self) -> usize;
    /// Every lane's true outputs at the current sample.
    fn output(&self, y: &mut [f64]);
    /// Advances every lane from sample `k` to `k + 1`, lane `l` holding its inputs.
    fn advance(&mut self, k: u64, u: &[f64], rngs: &mut dyn LaneRngs) -> Result<(), FdiError>;
}

/// A continuous-time linear model ẋ = A x + B u, y = C x (deviation variables).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearModel {
    /// State matrix, n × n.
    pub a: DMatrix<f64>,
    /// Input matrix, n × m.
    pub b: DMatrix<f64>,
    /// Output matrix, p × n.
    pub c: DMatrix<f64>,
}

/// Cap on the total QR iterations of [`eigenvalues`] per matrix row (LAPACK's `dhseqr` allows 30
/// per eigenvalue; well-scaled matrices of the loops here need fewer than 10).
pub const EIGEN_ITERATIONS_PER_ROW: usize = 100;

/// The eigenvalues of a square matrix: balanced ([`fdi_delta::zoh::balance`], exact in binary), then
/// nalgebra's Schur decomposition with an iteration cap (its `complex_eigenvalues` iterates without
/// one and spins on badly scaled input such as k_z = 1e20). A non-finite entry or no convergence
/// within [`EIGEN_ITERATIONS_PER_ROW`]·n iterations is [`FdiError::Numerical`].
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, FdiError> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(FdiError::DimensionMismatch {
            what: "eigenvalues (square matrix)",
            expected: n,
            found: a.ncols(),
        });
    }
    if let Some(x) = a.iter().find(|x| !x.is_finite()) {
        return Err(FdiError::numerical(
            "eigenvalues",
            format!("the matrix has a non-finite entry ({x})"),
        ));
    }
    if n == 0 {
        return Ok(Vec::new());
    }
    let d = fdi_delta::zoh::balance(a);
    let ab = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[j] / d[i]);
    let cap = EIGEN_ITERATIONS_PER_ROW * n;
    let schur = nalgebra::Schur::try_new(ab, f64::EPSILON, cap).ok_or_else(|| {
        FdiError::numerical(
            "eigenvalues",
            format!("the QR iteration did not converge in {cap} iterations (badly scaled matrix)"),
        )
    })?;
    let ev: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    if ev.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
        return Err(FdiError::numerical(
            "eigenvalues",
            "an eigenvalue is not finite",
        ));
    }
    Ok(ev)
}

impl LinearModel {
    /// The eigenvalues of A (continuous poles, s⁻¹); NaN where [`LinearModel::try_poles`] fails.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        self.try_poles()
            .unwrap_or_else(|_| vec![Complex::new(f64::NAN, f64::NAN); self.a.nrows()])
    }

    /// The eigenvalues of A (continuous poles, s⁻¹), with the iteration cap of [`eigenvalues`].
    pub fn try_poles(&self) -> Result<Vec<Complex<f64>>, FdiError> {
        eigenvalues(&self.a)
    }

    /// The largest real part of the poles (s⁻¹); NaN where [`LinearModel::try_poles`] fails.
    pub fn max_real_pole(&self) -> f64 {
        match self.try_poles() {
            Ok(p) => p.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max),
            Err(_) => f64::NAN,
        }
    }

    /// True when every pole has a negative real part.
    pub fn is_stable(&self) -> bool {
        self.max_real_pole() < 0.0
    }

    /// The exact ZOH discretisation of (A, B) (SPEC 1, via Ω).
    pub fn zoh(&self, dt: f64) -> Result<Zoh, FdiError> {
        Zoh::new(&self.a, &self.b, dt)
    }
}

/// The parameter sets a stability check covers: the nominal one, each parameter fault alone at full
/// size, and all parameter faults together at full size. Each entry is a label and the factors in
/// `names` order. (Ramps pass through intermediate sets; for monotone faults these lie between the
/// checked end points, which a check at the end points does not prove but covers in practice.)
pub fn fault_cases(names: &[&str], faults: &FaultSchedule) -> Vec<(String, Vec<f64>)> {
    let mut cases = vec![(String::from("nominal"), vec![1.0; names.len()])];
    let mut all = vec![1.0; names.len()];
    let mut n_param = 0;
    for (i, e) in faults.events.iter().enumerate() {
        if let FaultKind::Parameter { name, factor } = &e.kind
            && let Some(j) = names.iter().position(|n| n == name)
        {
            let mut f = vec![1.0; names.len()];
            f[j] = *factor;
            all[j] *= *factor;
            cases.push((format!("event {i} ({name} × {factor})"), f));
            n_param += 1;
        }
    }
    if n_param > 1 {
        cases.push((String::from("all parameter faults"), all));
    }
    cases
}
