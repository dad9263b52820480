//! The word-length study (`fdi wordlength`, SPEC 9): how the delta, state-space shift and
//! direct-form z realisations behave in f32 (f64 as the reference) as the sampling period T (`dt`)
//! shrinks from 10 ms to 10 µs.
//!
//! For every T of the sweep and every (realisation, scalar) pair the study reports three things:
//!
//! * **(a) coefficient sensitivity** — the `paper` plant's exact ZOH model (SPEC 1) is written in the
//!   realisation's own coefficients, every coefficient is rounded to the scalar, and the continuous
//!   poles behind the rounded coefficients are compared with the exact ones (worst relative
//!   error). This measures **rounding only**: the exact coefficients and the roots of the rounded
//!   ones are computed in double-double ([`exact`]), so neither fdi's f64 discretisation nor f64
//!   root finding enters (both would add up to 577× the f64 rounding error of the z polynomial at
//!   0.1 ms):
//!   - `delta` → the δ-polynomial denominator A_δ(δ) = Π(δ − (e^{pᵢT} − 1)/T), poles
//!     p = ln(1 + T·δᵢ)/T;
//!   - `shift` → the state-space transition matrix Φ = e^{AT} of the plant's physical realisation
//!     x = [Δz, Δz', Δi] (`Mlv::continuous`), rounded entry by entry; poles p = ln(1 + T·λᵢ)/T
//!     from the eigenvalues λᵢ of (Φ_rounded − I)/T, against the exact eigenvalues of A;
//!   - `direct` → the z-polynomial denominator A_z(z) = Π(z − e^{pᵢT}), poles p = ln(zᵢ)/T.
//! * **(b) estimation error** — one closed-loop record of the `paper` plant per T, simulated in f64
//!   with the reference scenario's controller, PRBS excitation and 1 µm measurement noise
//!   (fault-free), is fed to the `paper2` structure + RLS in each (realisation, scalar); the f64
//!   record is rounded to the scalar at the ADC boundary only (as [`crate::detector::Detector`] does).
//!   The estimator is the one the application pairs with the form ([`FormEstimator`]):
//!   hybrid delta RLS for `delta`, shift RLS with λz = 1 − λT and P_shift(0) = (T·λz/Γ)·P_δ(0)
//!   for `shift` and `direct` (SPEC 4.2), so in exact arithmetic all six runs produce the same θ̂
//!   sequence. Two error measures, for each model parameter m ∈ {a0, a1, b0}, against the f64
//!   delta run (m_ref) on the same record:
//!   - `param_error` = max_m |m̄ − m̄_ref|/|m̄_ref|, with m̄ the mean of the estimate over the
//!     evaluation window (as the application reports estimates: window means) — the word-length
//!     **bias**; per parameter in `err_a0`, `err_a1`, `err_b0`;
//!   - `param_error_track` = max_m mean_k |m̂(k) − m_ref(k)|/|m_ref(k)| over the window — bias plus
//!     the sample-to-sample rounding jitter of the tracked estimate.
//!
//!   Both isolate the word-length effect: the structural O(T) bias (SPEC 1) and the noise are
//!   common to all runs and cancel (the bias of the reference against the true a0, a1, b0 is
//!   reported separately as `ref_bias`).
//! * **(c) conditioning** — from each realisation's f64 run, over the evaluation window:
//!   `cond_phi_raw` = κ(Σφφᵀ) of the regressor φ = [δz_f, z_f, v1_f] the estimator uses (in SI units,
//!   so dominated by the regressors' different magnitudes); `cond_phi` = κ of the same matrix after
//!   the diagonal (Jacobi) scaling D^{-1/2}·Σφφᵀ·D^{-1/2}, D = diag(Σφφᵀ), which removes the units;
//!   `cond_state` = the Jacobi-scaled κ of the information matrix of the numbers the realisation
//!   *stores* and forms φ from: [δz_f, z_f, v1_f] (= φ) for `delta` and `shift`, the stored outputs
//!   [z_f(k+1), z_f(k), v1_f(k)] for `direct` (whose derivatives are difference quotients of them).
//!   In exact arithmetic the three realisations have the same φ, so `cond_phi` agrees across them;
//!   `cond_state` is where the direct form differs. The f32 rows repeat the f64 values.
//!
//! # Choices (documented in docs/numerics.md, "Word-length study")
//! * SVF rate η = min(300 s⁻¹, 1/T), so that η·T ≤ 1 (the SVF is stable for 0 < ηT < 2, SPEC 3.1):
//!   η = 100 at 10 ms, 200 at 5 ms, 300 from 3.3 ms down. λ = 5 s⁻¹ (λT ≤ 0.05 < 1), Γ = α = 1,
//!   P(0) of SPEC 3.5 — the reference scenario's estimator.
//! * Run length 3 s (the reference scenario's), capped at [`WordlengthConfig::max_samples`]; the
//!   evaluation window is the last third (1 s ≫ the estimator's memory 1/λ = 0.2 s). At T = 10 µs
//!   this is 3e5 samples; the whole default study takes about 0.5 s in release.
//! * PRBS chip period max(2 ms, T) (a chip cannot be shorter than a sample).
//! * (b) and (c) need a stable closed loop and a valid structure. The reference controller (SPEC 2.3)
//!   does not stabilise the MLV at T ≥ 5 ms, and at T = 10 ms the `paper2` input prefilter
//!   1/(δ + 1/Tm) is itself unstable (T/Tm = 2.12 ≥ 2). Those rows carry NaN with the reason in
//!   `note`; (a) is reported at every T.
//! * A run whose estimator refuses an update (loss of positive definiteness, non-finite values)
//!   stops there: `param_error` = ∞ and `note` names the sample and the error.
//!
//! ```no_run
//! let report = fdi::wordlength::wordlength(std::path::Path::new("out/wordlength"), true)?;
//! println!("{}", report.table());
//! # Ok::<(), fdi::error::AppError>(())
//! ```

pub mod exact;
pub mod fixed;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Complex, DMatrix, Matrix3, SymmetricEigen, U3};

use fdi_delta::Domain;
use fdi_delta::sensitivity::continuous_poles;
use fdi_delta::structure::{P0Scaling, SecondOrder, SecondOrderConfig};
use fdi_estimators::{DeltaRls, ExpForgetting, RlsConfig, ShiftRls, shift_equivalent};
use fdi_plants::{Mlv, MlvConfig};
use fdi_traits::{Delta, DirectForm, Estimator, FdiError, Form, ModelStructure, PMat, Real, Shift};

use crate::detector::Source;
use crate::error::AppError;
use crate::experiment::{Experiment, Overrides};
use crate::output::Staged;
use crate::plot::{Line, Panel, save};
use crate::plugins::estimators::RlsTable;
use crate::plugins::mlv::MlvTable;
use crate::plugins::structures::Paper2Table;
use crate::scenario::Scenario;
use crate::sim::{RunKind, SimSource};

/// The default sweep of T (s): 10 ms to 10 µs, three points per decade.
pub const DEFAULT_DTS: [f64; 10] = [1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5];

/// Name of the CSV file the study writes.
pub const CSV_NAME: &str = "wordlength.csv";
/// Name of the figure the study writes.
pub const PLOT_NAME: &str = "wordlength.png";

/// The three realisations compared (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Realisation {
    /// Delta operator: δ-polynomial coefficients, delta SVF, hybrid delta RLS.
    Delta,
    /// State-space shift: Φ = I + T·A_δ, SVF x ← (I + TĒ)x + Tβs, shift RLS.
    Shift,
    /// Direct-form z: z-polynomial coefficients, SVF difference equations with difference quotients,
    /// shift RLS.
    Direct,
}

impl Realisation {
    /// All three, in table order.
    pub const ALL: [Realisation; 3] = [Realisation::Delta, Realisation::Shift, Realisation::Direct];

    /// `delta` | `shift` | `direct` (as in scenario files and bench ids).
    pub const fn name(self) -> &'static str {
        match self {
            Realisation::Delta => "delta",
            Realisation::Shift => "shift",
            Realisation::Direct => "direct",
        }
    }

    /// Which coefficients column (a) rounds: `delta_polynomial` | `state_space_phi` | `z_polynomial`.
    pub const fn coefficients(self) -> &'static str {
        match self {
            Realisation::Delta => "delta_polynomial",
            Realisation::Shift => "state_space_phi",
            Realisation::Direct => "z_polynomial",
        }
    }
}

/// Parameters of the study. `Default` is what `fdi wordlength` runs (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct WordlengthConfig {
    /// Sampling periods T, s (each finite and > 0).
    pub dts: Vec<f64>,
    /// Run length, s (> 0).
    pub duration: f64,
    /// Evaluation window at the end of each run, s (0 < eval_window < duration).
    pub eval_window: f64,
    /// Cap on the samples per run (≥ 100); the window keeps its share eval_window/duration.
    pub max_samples: u64,
    /// Upper limit of the SVF rate: η = min(eta_max, 1/T), 1/s (> 0).
    pub eta_max: f64,
    /// The base scenario: plant constants, controller, excitation, noise, seed, λ, Γ, α, P(0).
    /// Its `run.dt`, `structure.paper2.eta`, the PRBS chip period and the fault are replaced per point.
    pub scenario: Scenario,
}

impl Default for WordlengthConfig {
    fn default() -> Self {
        WordlengthConfig {
            dts: DEFAULT_DTS.to_vec(),
            duration: 3.0,
            eval_window: 1.0,
            max_samples: 1_000_000,
            eta_max: 300.0,
            scenario: Scenario::default_scenario(),
        }
    }
}

impl WordlengthConfig {
    /// Checks every field; errors name the field ([`FdiError::InvalidConfig`], exit code 2).
    pub fn validate(&self) -> Result<(), AppError> {
        if self.dts.is_empty() {
            return Err(
                FdiError::invalid("dts", "the sweep needs at least one sampling period").into(),
            );
        }
        if let Some(bad) = self.dts.iter().find(|d| !(d.is_finite() && **d > 0.0)) {
            return Err(FdiError::invalid(
                "dts",
                format!("every T must be finite and > 0 s, got {bad}"),
            )
            .into());
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(FdiError::invalid(
                "duration",
                format!("must be finite and > 0 s, got {}", self.duration),
            )
            .into());
        }
        if !(self.eval_window > 0.0 && self.eval_window < self.duration) {
            return Err(FdiError::invalid(
                "eval_window",
                format!(
                    "must lie in (0, duration = {} s), got {}",
                    self.duration, self.eval_window
                ),
            )
            .into());
        }
        if self.max_samples < 100 {
            return Err(FdiError::invalid(
                "max_samples",
                format!("must be ≥ 100, got {}", self.max_samples),
            )
            .into());
        }
        if !(self.eta_max.is_finite() && self.eta_max > 0.0) {
            return Err(FdiError::invalid(
                "eta_max",
                format!("must be finite and > 0 (1/s), got {}", self.eta_max),
            )
            .into());
        }
        Ok(())
    }

    /// The SVF rate used at `dt`: min(eta_max, 1/dt).
    pub fn eta(&self, dt: f64) -> f64 {
        self.eta_max.min(1.0 / dt)
    }

    /// (samples per run, samples in the evaluation window) at `dt`.
    pub fn samples(&self, dt: f64) -> (usize, usize) {
        let n = ((self.duration / dt).round() as u64).clamp(2, self.max_samples) as usize;
        let w = ((n as f64 * self.eval_window / self.duration).round() as usize).clamp(1, n - 1);
        (n, w)
    }

    /// The scenario of the point `dt`: the base with T, η, the PRBS chip period max(chip, T) and no
    /// fault.
    pub fn scenario_at(&self, dt: f64) -> Result<Scenario, AppError> {
        let mut sc = self.scenario.clone();
        let chip = sc.typed()?.excitation.chip_period.max(dt);
        let bad = |reason: String| AppError::ConfigValue {
            file: sc_origin(&self.scenario),
            key: "wordlength".into(),
            reason,
        };
        sc.set_number("run.dt", dt).map_err(bad)?;
        sc.set_number("structure.paper2.eta", self.eta(dt))
            .map_err(bad)?;
        sc.set_number("excitation.chip_period", chip).map_err(bad)?;
        sc.set("fault", toml::Value::Table(toml::Table::new()))
            .map_err(bad)?;
        Ok(sc)
    }
}

fn sc_origin(sc: &Scenario) -> String {
    sc.origin.clone()
}

/// The tables of the built-in plug-ins the study uses (MLV, `paper2`, `rls`), defaults filled in.
pub fn tables(sc: &Scenario) -> Result<(MlvTable, Paper2Table, RlsTable), AppError> {
    fn table<C: serde::de::DeserializeOwned + Default>(
        sc: &Scenario,
        key: &str,
    ) -> Result<C, AppError> {
        match sc.get(key) {
            None => Ok(C::default()),
            Some(v) => C::deserialize(v.clone()).map_err(|e| AppError::Config {
                file: sc.origin.clone(),
                line: sc.line_of(key),
                column: 0,
                message: format!("in `[{key}]`: {}", e.message()),
            }),
        }
    }
    Ok((
        table(sc, "plant.mlv")?,
        table(sc, "structure.paper2")?,
        table(sc, "estimator.rls")?,
    ))
}

/// The estimator a form implies in this study: the hybrid delta RLS for δ, the equivalent shift RLS
/// (λz = 1 − λ·dt, P(0) = (dt·λz/Γ)·P_δ(0), SPEC 4.2) for the shift and direct forms.
pub trait FormEstimator<T: Real>: Form {
    /// The estimator type.
    type E: Estimator<T = T, Np = U3>;
    /// Builds it from the delta-form configuration and the forgetting rate λ (1/s).
    fn estimator(cfg: RlsConfig<T, U3>, lambda: f64) -> Result<Self::E, AppError>;
}

impl<T: Real> FormEstimator<T> for Delta {
    type E = DeltaRls<T, U3, ExpForgetting<T>>;
    fn estimator(cfg: RlsConfig<T, U3>, lambda: f64) -> Result<Self::E, AppError> {
        Ok(DeltaRls::new(cfg, ExpForgetting::rate(lambda))?)
    }
}

fn shift_from_delta<T: Real>(
    cfg: RlsConfig<T, U3>,
    lambda: f64,
) -> Result<ShiftRls<T, U3, ExpForgetting<T>>, AppError> {
    let eq = shift_equivalent(&cfg, lambda)?;
    Ok(ShiftRls::new(eq.config, eq.forgetting)?)
}

impl<T: Real> FormEstimator<T> for Shift {
    type E = ShiftRls<T, U3, ExpForgetting<T>>;
    fn estimator(cfg: RlsConfig<T, U3>, lambda: f64) -> Result<Self::E, AppError> {
        shift_from_delta(cfg, lambda)
    }
}

impl<T: Real> FormEstimator<T> for DirectForm {
    type E = ShiftRls<T, U3, ExpForgetting<T>>;
    fn estimator(cfg: RlsConfig<T, U3>, lambda: f64) -> Result<Self::E, AppError> {
        shift_from_delta(cfg, lambda)
    }
}

/// One row of `wordlength.csv`: one (T, realisation, scalar).
#[derive(Clone, Debug, PartialEq)]
pub struct WordlengthRow {
    /// Sampling period T, s.
    pub dt: f64,
    /// The realisation.
    pub realisation: Realisation,
    /// `f32` | `f64`.
    pub scalar: &'static str,
    /// SVF rate η used, 1/s.
    pub eta: f64,
    /// Forgetting rate λ used, 1/s.
    pub lambda: f64,
    /// Samples in the run.
    pub samples: usize,
    /// Samples in the evaluation window.
    pub eval_samples: usize,
    /// (a) worst relative continuous-pole error after rounding the realisation's coefficients.
    pub pole_error: f64,
    /// (b) max over a0, a1, b0 of the relative error of the window-mean estimate against the f64
    /// delta run's window mean (0 for that run itself; NaN where not applicable, ∞ if the estimator
    /// failed).
    pub param_error: f64,
    /// (b) the same per parameter, order a0, a1, b0.
    pub param_errors: [f64; 3],
    /// (b) max over a0, a1, b0 of the window mean of the per-sample relative error (bias + jitter).
    pub param_error_track: f64,
    /// Max relative error of the f64 delta run's window-mean a0, a1, b0 against the true `paper`
    /// values: the structural O(T) bias, common to every row of this T.
    pub ref_bias: f64,
    /// (c) κ(Σφφᵀ), SI units.
    pub cond_phi_raw: f64,
    /// (c) κ of the Jacobi-scaled Σφφᵀ.
    pub cond_phi: f64,
    /// (c) κ of the Jacobi-scaled information matrix of the stored filter state.
    pub cond_state: f64,
    /// Why a field is NaN or ∞ (empty otherwise).
    pub note: String,
}

/// What [`wordlength`] returns: the rows (also in `wordlength.csv`) and where the files went.
#[derive(Clone, Debug, PartialEq)]
pub struct WordlengthReport {
    /// Every row, in sweep order, then realisation order (delta, shift, direct), then f32, f64.
    pub rows: Vec<WordlengthRow>,
    /// The output directory.
    pub out: PathBuf,
    /// `out/wordlength.csv`.
    pub csv: PathBuf,
    /// `out/wordlength.png`.
    pub plot: PathBuf,
}

impl WordlengthReport {
    /// The row for (dt, realisation, scalar), if the sweep had it.
    pub fn row(&self, dt: f64, r: Realisation, scalar: &str) -> Option<&WordlengthRow> {
        self.rows
            .iter()
            .find(|x| x.dt == dt && x.realisation == r && x.scalar == scalar)
    }

    /// A fixed-width table of the f32 rows (pole and parameter errors, conditioning) for the terminal.
    pub fn table(&self) -> String {
        table(&self.rows)
    }
}

/// The fixed-width table of [`WordlengthReport::table`] for any rows: one line per T with the f32
/// pole and parameter errors of the three realisations and the direct form's `cond_state`.
pub fn table(rows: &[WordlengthRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>8} | {:>9} {:>9} {:>9} | {:>9} {:>9} {:>9} | {:>9} {:>9}",
        "T [s]", "pole δ", "pole Φ", "pole z", "param δ", "param ss", "param df", "κφ", "κ df"
    );
    let _ = writeln!(
        s,
        "{:>8} | {:^29} | {:^29} | {:^19}",
        "", "(a) f32 pole error", "(b) f32 param error", "(c) scaled κ"
    );
    let mut dts: Vec<f64> = Vec::new();
    for r in rows {
        if !dts.contains(&r.dt) {
            dts.push(r.dt);
        }
    }
    let get = |dt: f64, re: Realisation| {
        rows.iter()
            .find(|x| x.dt == dt && x.realisation == re && x.scalar == "f32")
    };
    let f = |v: Option<f64>| match v {
        Some(v) if v.is_nan() => format!("{:>9}", "—"),
        Some(v) => format!("{v:>9.2e}"),
        None => format!("{:>9}", ""),
    };
    for dt in dts {
        let [d, sh, df] = Realisation::ALL.map(|re| get(dt, re));
        let _ = writeln!(
            s,
            "{dt:>8.0e} | {} {} {} | {} {} {} | {} {}",
            f(d.map(|r| r.pole_error)),
            f(sh.map(|r| r.pole_error)),
            f(df.map(|r| r.pole_error)),
            f(d.map(|r| r.param_error)),
            f(sh.map(|r| r.param_error)),
            f(df.map(|r| r.param_error)),
            f(d.map(|r| r.cond_phi)),
            f(df.map(|r| r.cond_state)),
        );
    }
    s
}

// ---------------------------------------------------------------------------------------------
// (a) coefficient sensitivity
// ---------------------------------------------------------------------------------------------

/// The `paper` plant's continuous model in the two forms (a) needs.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperModel {
    /// Numerator of ΔZ/ΔV (descending s): [b0].
    pub num: Vec<f64>,
    /// Denominator (s + 1/Tm)(s² + a1 s + a0), descending s.
    pub den: Vec<f64>,
    /// Physical realisation A (x = [Δz, Δz', Δi]).
    pub a: DMatrix<f64>,
    /// Its input column for Δv.
    pub b: DMatrix<f64>,
    /// The true continuous poles (roots of `den`).
    pub poles: Vec<Complex<f64>>,
    /// The true model parameters [a0, a1, b0] of `paper2` (SPEC 3.2).
    pub params: [f64; 3],
}

impl PaperModel {
    /// The model of the scenario's MLV constants (nominal, no fault).
    pub fn new(sc: &Scenario) -> Result<Self, AppError> {
        let p = tables(sc)?.0.params();
        let (a0, a1, b0, itm) = (p.a0(), p.a1(), p.b0(), 1.0 / p.tm());
        let num = vec![b0];
        let den = vec![1.0, a1 + itm, a0 + itm * a1, itm * a0];
        let mlv = Mlv::new(MlvConfig {
            params: p,
            ..Default::default()
        })?;
        let (a, b) = mlv.continuous([1.0, 1.0]);
        let poles = continuous_poles(&den, Domain::S)?;
        Ok(PaperModel {
            num,
            den,
            a: DMatrix::from_column_slice(3, 3, a.as_slice()),
            b: DMatrix::from_fn(3, 1, |i, _| b[(i, 0)]),
            poles,
            params: [a0, a1, b0],
        })
    }
}

/// (a): the worst relative continuous-pole error of the `paper` model at `dt` after rounding the
/// exact coefficients of realisation `r` to `U` (module docs: δ-polynomial, Φ of the physical
/// state space, or z-polynomial). Rounding only: the exact coefficients and the roots of the
/// rounded ones are computed in double-double ([`exact`]), so the f64 rows measure f64 rounding
/// and not fdi's own f64 discretisation and root finding.
pub fn pole_error<U: Real>(model: &PaperModel, dt: f64, r: Realisation) -> Result<f64, AppError> {
    Ok(match r {
        Realisation::Delta => {
            exact::polynomial_pole_error::<U>(&model.den, dt, exact::PolyForm::Delta)?
        }
        Realisation::Direct => {
            exact::polynomial_pole_error::<U>(&model.den, dt, exact::PolyForm::Z)?
        }
        Realisation::Shift => exact::state_space_pole_error::<U>(&model.a, dt)?,
    })
}

// ---------------------------------------------------------------------------------------------
// (b), (c): estimation on one shared f64 record
// ---------------------------------------------------------------------------------------------

/// A closed-loop record: the applied input Δv(k) and the measured gap y(k), f64.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// Sampling period, s.
    pub dt: f64,
    /// Δv(k), V.
    pub u: Vec<f64>,
    /// y(k) = Δz(k) + noise, m.
    pub y: Vec<f64>,
}

/// Simulates `n` samples of the fault-free closed loop of `sc` (run 0, `RunKind::Null` stream of
/// its seed) in f64.
pub fn simulate(sc: &Scenario, n: usize) -> Result<Record, AppError> {
    // The loop only: a structure without prefilter and no residual tests, so that the record does
    // not depend on whether `paper2` can be built at this T (the runs below say so).
    let mut loop_only = sc.clone();
    let set = |sc: &mut Scenario, k: &str, v: toml::Value| {
        sc.set(k, v).map_err(|reason| AppError::ConfigValue {
            file: sc.origin.clone(),
            key: k.into(),
            reason,
        })
    };
    set(
        &mut loop_only,
        "structure.kind",
        toml::Value::String("full3".into()),
    )?;
    let eta = tables(sc)?.1.eta;
    set(
        &mut loop_only,
        "structure.full3.eta",
        toml::Value::Float(eta),
    )?;
    set(&mut loop_only, "tests.enabled", toml::Value::Array(vec![]))?;
    let exp = Experiment::resolve(&crate::plugins::builtin(), &loop_only, Overrides::default())?;
    let mut src = SimSource::new(&exp, 0, RunKind::Null)?;
    let mut u = Vec::with_capacity(n);
    let mut y = Vec::with_capacity(n);
    for k in 0..n as u64 {
        let s = src.next(k)?;
        u.push(s.u);
        y.push(s.y);
    }
    Ok(Record { dt: exp.dt, u, y })
}

/// One estimation run over a record.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOutcome {
    /// Model parameters [a0, a1, b0] after the update at each sample of the evaluation window (up to
    /// the failure, if any).
    pub model: Vec<[f64; 3]>,
    /// Σφφᵀ over the evaluation window (φ converted to f64).
    pub info_phi: Matrix3<f64>,
    /// Σssᵀ of the stored filter state s over the evaluation window (module docs).
    pub info_state: Matrix3<f64>,
    /// The estimator's error, with the sample, if it refused an update.
    pub failure: Option<String>,
}

/// Runs `paper2` + the form's RLS in scalar `T` and form `F` over `rec` (inputs rounded to `T` at
/// the ADC boundary), with η, λ, Γ, α, P(0) from `sc`; the last `eval` samples are the window.
/// Errors: the structure or the estimator cannot be built at this T (e.g.
/// [`FdiError::Unstable`] for the prefilter at T ≥ 2·Tm).
pub fn run_realisation<T, F>(
    sc: &Scenario,
    rec: &Record,
    eval: usize,
) -> Result<RunOutcome, AppError>
where
    T: Real,
    F: FormEstimator<T>,
{
    let dt = rec.dt;
    let (m, s, e) = tables(sc)?;
    let model = SecondOrder::<T, F>::new(SecondOrderConfig {
        eta: s.eta,
        dt,
        tm: Some(s.tm.unwrap_or(m.L0 / m.R)),
    })?;
    let p0 = model.p0_diagonal(&P0Scaling {
        p0: s.p0,
        y_s: s.y_scale,
        v_s: s.u_scale,
    })?;
    let mut cfg = RlsConfig::new(T::lit(dt), PMat::<T, U3>::from_diagonal(&p0));
    cfg.alpha = T::lit(e.alpha);
    cfg.gamma = T::lit(e.gamma);
    let mut est = F::estimator(cfg, e.forgetting.lambda)?;
    let n = rec.u.len().min(rec.y.len());
    let start = n.saturating_sub(eval);
    let mut out = RunOutcome {
        model: Vec::with_capacity(n - start),
        info_phi: Matrix3::zeros(),
        info_state: Matrix3::zeros(),
        failure: None,
    };
    let mut st = model.init_state();
    let mut mp = [0.0; 3];
    for k in 0..n {
        // The stored state before sample k (what φ(k) is formed from).
        let sy = *st.y_filter().raw();
        let su = *st.u_filter().raw();
        // ADC boundary: the only conversion to T.
        let reg = model.regress(&mut st, k as u64, T::lit(rec.u[k]), T::lit(rec.y[k]));
        if let Err(err) = est.update(&reg) {
            out.failure = Some(format!("estimator failed at sample {k}: {err}"));
            break;
        }
        if k >= start {
            let phi = [
                reg.phi[0].to_f64(),
                reg.phi[1].to_f64(),
                reg.phi[2].to_f64(),
            ];
            let s = [sy[0].to_f64(), sy[1].to_f64(), su[1].to_f64()];
            for i in 0..3 {
                for j in 0..3 {
                    out.info_phi[(i, j)] += phi[i] * phi[j];
                    out.info_state[(i, j)] += s[i] * s[j];
                }
            }
            model.model_parameters(est.theta(), &mut mp);
            out.model.push(mp);
        }
    }
    Ok(out)
}

/// κ = λ_max/λ_min of a symmetric positive semi-definite matrix (∞ if λ_min ≤ 0 or not finite).
pub fn condition_number(m: &Matrix3<f64>) -> f64 {
    if !m.iter().all(|x| x.is_finite()) {
        return f64::NAN;
    }
    let ev = SymmetricEigen::new(*m).eigenvalues;
    let (lo, hi) = ev
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// κ after the diagonal (Jacobi) scaling D^{-1/2}·M·D^{-1/2}, D = diag(M): the conditioning that no
/// choice of units can remove.
pub fn scaled_condition_number(m: &Matrix3<f64>) -> f64 {
    let d: Vec<f64> = (0..3).map(|i| m[(i, i)].sqrt()).collect();
    if d.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return f64::INFINITY;
    }
    condition_number(&Matrix3::from_fn(|i, j| m[(i, j)] / (d[i] * d[j])))
}

/// Per-parameter window-mean relative error of `run` against `reference` (module docs, (b)); ∞ if
/// the run failed or produced a non-finite value.
pub fn relative_errors(run: &RunOutcome, reference: &RunOutcome) -> [f64; 3] {
    if run.failure.is_some() || run.model.len() != reference.model.len() || run.model.is_empty() {
        return [f64::INFINITY; 3];
    }
    let mut acc = [0.0; 3];
    for (a, r) in run.model.iter().zip(&reference.model) {
        for i in 0..3 {
            acc[i] += (a[i] - r[i]).abs() / r[i].abs().max(f64::MIN_POSITIVE);
        }
    }
    let n = run.model.len() as f64;
    acc.map(|x| if x.is_finite() { x / n } else { f64::INFINITY })
}

/// Per-parameter relative error of the window-mean estimates: |mean m̂ − mean m_ref|/|mean m_ref|.
pub fn mean_errors(run: &RunOutcome, reference: &RunOutcome) -> [f64; 3] {
    if run.failure.is_some() || run.model.len() != reference.model.len() || run.model.is_empty() {
        return [f64::INFINITY; 3];
    }
    let (a, r) = (window_mean(run), window_mean(reference));
    core::array::from_fn(|i| {
        let e = (a[i] - r[i]).abs() / r[i].abs().max(f64::MIN_POSITIVE);
        if e.is_finite() { e } else { f64::INFINITY }
    })
}

fn window_mean(run: &RunOutcome) -> [f64; 3] {
    let n = run.model.len().max(1) as f64;
    let mut m = [0.0; 3];
    for r in &run.model {
        for i in 0..3 {
            m[i] += r[i] / n;
        }
    }
    m
}

/// Is this error "the configuration does not apply at this T" (stability limits), as opposed to a
/// failure of the study?
fn not_applicable(e: &AppError) -> bool {
    matches!(
        e,
        AppError::Fdi(FdiError::Unstable { .. }) | AppError::UnstableLoop { .. }
    )
}

type Runner = fn(&Scenario, &Record, usize) -> Result<RunOutcome, AppError>;

fn runner(r: Realisation, f32_: bool) -> Runner {
    match (r, f32_) {
        (Realisation::Delta, false) => run_realisation::<f64, Delta>,
        (Realisation::Shift, false) => run_realisation::<f64, Shift>,
        (Realisation::Direct, false) => run_realisation::<f64, DirectForm>,
        (Realisation::Delta, true) => run_realisation::<f32, Delta>,
        (Realisation::Shift, true) => run_realisation::<f32, Shift>,
        (Realisation::Direct, true) => run_realisation::<f32, DirectForm>,
    }
}

/// All six rows of one T: (a) for every realisation and scalar; (b) and (c) from one shared
/// record, or NaN with the reason in `note` where the loop or the structure cannot run at this T.
pub fn study_dt(dt: f64, cfg: &WordlengthConfig) -> Result<Vec<WordlengthRow>, AppError> {
    cfg.validate()?;
    let sc = cfg.scenario_at(dt)?;
    let (_, s_tab, e_tab) = tables(&sc)?;
    let model = PaperModel::new(&sc)?;
    let (n, eval) = cfg.samples(dt);
    let nan3 = [f64::NAN; 3];

    // (b), (c): the shared record and the f64 delta reference.
    let mut runs: Vec<Option<RunOutcome>> = vec![None; 6];
    let mut common_note = String::new();
    match simulate(&sc, n) {
        Ok(rec) => {
            for (i, (r, is32)) in cases().into_iter().enumerate() {
                match runner(r, is32)(&sc, &rec, eval) {
                    Ok(o) => runs[i] = Some(o),
                    Err(e) if not_applicable(&e) => {
                        common_note = format!("structure not applicable at this T: {e}");
                        break;
                    }
                    Err(e) => return Err(e),
                }
            }
        }
        Err(e) if not_applicable(&e) => common_note = format!("no closed-loop record: {e}"),
        Err(e) => return Err(e),
    }
    if !common_note.is_empty() {
        runs = vec![None; 6];
    }
    let reference = runs[0].clone();
    let ref_bias = match &reference {
        Some(r) if r.failure.is_none() => {
            let m = window_mean(r);
            (0..3)
                .map(|i| (m[i] - model.params[i]).abs() / model.params[i].abs())
                .fold(0.0, f64::max)
        }
        _ => f64::NAN,
    };

    let mut rows = Vec::with_capacity(6);
    for (i, (r, is32)) in cases().into_iter().enumerate() {
        let pole = if is32 {
            pole_error::<f32>(&model, dt, r)?
        } else {
            pole_error::<f64>(&model, dt, r)?
        };
        // Conditioning from the f64 run of this realisation.
        let f64_run = &runs[2 * (i / 2)];
        let (cond_phi_raw, cond_phi, cond_state) = match f64_run {
            Some(o) if o.failure.is_none() => (
                condition_number(&o.info_phi),
                scaled_condition_number(&o.info_phi),
                scaled_condition_number(&o.info_state),
            ),
            _ => (f64::NAN, f64::NAN, f64::NAN),
        };
        let (param_errors, track, note) = match (&runs[i], &reference) {
            (Some(o), Some(rf)) if rf.failure.is_none() => (
                mean_errors(o, rf),
                relative_errors(o, rf),
                o.failure.clone().unwrap_or_default(),
            ),
            (Some(_), Some(rf)) => (
                nan3,
                nan3,
                format!(
                    "the f64 delta reference failed: {}",
                    rf.failure.clone().unwrap_or_default()
                ),
            ),
            _ => (nan3, nan3, common_note.clone()),
        };
        rows.push(WordlengthRow {
            dt,
            realisation: r,
            scalar: if is32 { "f32" } else { "f64" },
            eta: s_tab.eta,
            lambda: e_tab.forgetting.lambda,
            samples: n,
            eval_samples: eval,
            pole_error: pole,
            param_error: max3(&param_errors),
            param_errors,
            param_error_track: max3(&track),
            ref_bias,
            cond_phi_raw,
            cond_phi,
            cond_state,
            note,
        });
    }
    Ok(rows)
}

/// Max of three errors; NaN if any is NaN.
fn max3(e: &[f64; 3]) -> f64 {
    if e.iter().any(|x| x.is_nan()) {
        f64::NAN
    } else {
        e.iter().copied().fold(0.0, f64::max)
    }
}

/// (realisation, is f32) in row order; the f64 delta reference comes first.
fn cases() -> [(Realisation, bool); 6] {
    [
        (Realisation::Delta, false),
        (Realisation::Delta, true),
        (Realisation::Shift, false),
        (Realisation::Shift, true),
        (Realisation::Direct, false),
        (Realisation::Direct, true),
    ]
}

// ---------------------------------------------------------------------------------------------
// Outputs
// ---------------------------------------------------------------------------------------------

/// A CSV cell of the word-length outputs: `NaN`, `inf`, `-inf` or the shortest exponent form.
pub(super) fn num(x: f64) -> String {
    if x.is_nan() {
        "NaN".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{x:e}")
    }
}

/// The CSV header of `wordlength.csv`.
pub const CSV_HEADER: [&str; 19] = [
    "dt_s",
    "realisation",
    "scalar",
    "eta_per_s",
    "lambda_per_s",
    "samples",
    "eval_samples",
    "pole_coefficients",
    "pole_error",
    "param_error",
    "err_a0",
    "err_a1",
    "err_b0",
    "param_error_track",
    "ref_bias",
    "cond_phi_raw",
    "cond_phi",
    "cond_state",
    "note",
];

/// Writes `rows` as CSV (header [`CSV_HEADER`], one row per (T, realisation, scalar), no timings).
pub fn write_csv(path: &Path, rows: &[WordlengthRow]) -> Result<(), AppError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| AppError::io(path, e.into()))?;
    let io = |e: csv::Error| AppError::io(path, e.into());
    w.write_record(CSV_HEADER).map_err(io)?;
    for r in rows {
        w.write_record([
            num(r.dt),
            r.realisation.name().into(),
            r.scalar.into(),
            num(r.eta),
            num(r.lambda),
            r.samples.to_string(),
            r.eval_samples.to_string(),
            r.realisation.coefficients().into(),
            num(r.pole_error),
            num(r.param_error),
            num(r.param_errors[0]),
            num(r.param_errors[1]),
            num(r.param_errors[2]),
            num(r.param_error_track),
            num(r.ref_bias),
            num(r.cond_phi_raw),
            num(r.cond_phi),
            num(r.cond_state),
            r.note.clone(),
        ])
        .map_err(io)?;
    }
    w.flush().map_err(|e| AppError::io(path, e))?;
    Ok(())
}

/// Draws the figure: parameter error, pole error and scaled conditioning against log10 T, with a
/// logarithmic y axis (a log-log plot).
pub fn write_plot(path: &Path, rows: &[WordlengthRow]) -> Result<(), AppError> {
    type Series = (String, usize, Vec<f64>, Vec<f64>);
    let series = |field: &dyn Fn(&WordlengthRow) -> f64, scalars: &[&str]| -> Vec<Series> {
        let mut out = Vec::new();
        for (ci, sc) in scalars.iter().enumerate() {
            for (ri, re) in Realisation::ALL.iter().enumerate() {
                let pts: Vec<&WordlengthRow> = rows
                    .iter()
                    .filter(|r| r.realisation == *re && r.scalar == *sc)
                    .collect();
                let x: Vec<f64> = pts.iter().map(|r| r.dt.log10()).collect();
                let y: Vec<f64> = pts.iter().map(|r| field(r)).collect();
                // A series with nothing to draw on a log axis (the f64 delta reference's zero
                // error, a T range without estimation) would only clutter the legend.
                if y.iter().any(|v: &f64| v.is_finite() && *v > 0.0) {
                    out.push((format!("{} {}", re.name(), sc), ri + 3 * ci, x, y));
                }
            }
        }
        out
    };
    let param = series(&|r| r.param_error, &["f32", "f64"]);
    let pole = series(&|r| r.pole_error, &["f32", "f64"]);
    let mut cond = series(&|r| r.cond_state, &["f64"]);
    for c in &mut cond {
        c.0 = format!("{} (stored state)", c.0.trim_end_matches(" f64"));
    }
    fn lines(s: &[(String, usize, Vec<f64>, Vec<f64>)]) -> Vec<Line<'_>> {
        s.iter()
            .map(|(label, color, x, y)| Line {
                label: label.clone(),
                x,
                y,
                color: *color,
            })
            .collect()
    }
    let x_label = "log10(T / s)".to_string();
    let panels = [
        Panel {
            title: "(b) parameter error vs the f64 delta run (max over a0, a1, b0)".into(),
            x_label: x_label.clone(),
            y_label: "relative error".into(),
            lines: lines(&param),
            log_y: true,
            ..Default::default()
        },
        Panel {
            title: "(a) continuous-pole error after rounding the coefficients".into(),
            x_label: x_label.clone(),
            y_label: "worst relative pole error".into(),
            lines: lines(&pole),
            log_y: true,
            ..Default::default()
        },
        Panel {
            title: "(c) Jacobi-scaled condition number of the information matrix".into(),
            x_label,
            y_label: "κ".into(),
            lines: lines(&cond),
            log_y: true,
            ..Default::default()
        },
    ];
    save(path, &panels, 1000, 420)
}

fn progress(quiet: bool, len: u64) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} T values (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message("wordlength");
    pb
}

/// Runs the study of `cfg` and writes `wordlength.csv` and `wordlength.png` into `out` atomically
/// ([`Staged`]: nothing is left behind on failure). `quiet` hides the progress bar; `force` writes
/// into a non-empty `out` that holds no fdi outputs (refused otherwise).
pub fn wordlength_with(
    cfg: &WordlengthConfig,
    out: &Path,
    quiet: bool,
    force: bool,
) -> Result<WordlengthReport, AppError> {
    cfg.validate()?;
    let staged = Staged::new(out, force)?;
    let pb = progress(quiet, cfg.dts.len() as u64);
    let mut rows = Vec::with_capacity(6 * cfg.dts.len());
    for &dt in &cfg.dts {
        pb.set_message(format!("T = {dt:.0e}"));
        rows.extend(study_dt(dt, cfg)?);
        pb.inc(1);
    }
    pb.finish_and_clear();
    write_csv(&staged.path(CSV_NAME), &rows)?;
    write_plot(&staged.path(PLOT_NAME), &rows)?;
    let dir = staged.commit()?;
    Ok(WordlengthReport {
        rows,
        csv: dir.join(CSV_NAME),
        plot: dir.join(PLOT_NAME),
        out: dir,
    })
}

/// `fdi wordlength [--out DIR] [--quiet]` (without `--force`): the default study ([`WordlengthConfig::default`]) into
/// `out` (the CLI's default is `out/wordlength`). Returns the rows for the CLI to print
/// ([`WordlengthReport::table`]).
pub fn wordlength(out: &Path, quiet: bool) -> Result<WordlengthReport, AppError> {
    wordlength_with(&WordlengthConfig::default(), out, quiet, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condition_numbers_by_hand() {
        let m = Matrix3::from_diagonal(&nalgebra::Vector3::new(4.0, 1.0, 0.25));
        assert!((condition_number(&m) - 16.0).abs() < 1e-12);
        // A diagonal matrix is perfectly conditioned after Jacobi scaling.
        assert!((scaled_condition_number(&m) - 1.0).abs() < 1e-12);
        // [[1, c], [c, 1]] ⊕ 1: eigenvalues 1 ± c, 1 → κ = (1 + c)/(1 − c).
        let c = 0.9;
        let m = Matrix3::new(1.0, c, 0.0, c, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!((scaled_condition_number(&m) - 19.0).abs() < 1e-9);
        let singular = Matrix3::new(1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(scaled_condition_number(&singular) > 1e15);
    }

    #[test]
    fn validation_names_the_field() {
        let field = |cfg: WordlengthConfig| match cfg.validate() {
            Err(AppError::Fdi(FdiError::InvalidConfig { field, .. })) => field,
            other => panic!("{other:?}"),
        };
        let d = WordlengthConfig::default;
        assert_eq!(field(WordlengthConfig { dts: vec![], ..d() }), "dts");
        assert_eq!(
            field(WordlengthConfig {
                dts: vec![1e-4, 0.0],
                ..d()
            }),
            "dts"
        );
        assert_eq!(
            field(WordlengthConfig {
                duration: f64::NAN,
                ..d()
            }),
            "duration"
        );
        assert_eq!(
            field(WordlengthConfig {
                eval_window: 3.0,
                ..d()
            }),
            "eval_window"
        );
        assert_eq!(
            field(WordlengthConfig {
                max_samples: 10,
                ..d()
            }),
            "max_samples"
        );
        assert_eq!(
            field(WordlengthConfig {
                eta_max: -1.0,
                ..d()
            }),
            "eta_max"
        );
        assert!(d().validate().is_ok());
    }

    #[test]
    fn eta_and_samples_follow_the_documented_rules() {
        let c = WordlengthConfig::default();
        assert_eq!(c.eta(1e-2), 100.0);
        assert_eq!(c.eta(5e-3), 200.0);
        assert_eq!(c.eta(1e-4), 300.0);
        assert_eq!(c.samples(1e-4), (30_000, 10_000));
        let capped = WordlengthConfig {
            max_samples: 1000,
            ..c
        };
        assert_eq!(capped.samples(1e-5), (1000, 333));
    }

    #[test]
    fn relative_errors_by_hand() {
        let mk = |v: Vec<[f64; 3]>| RunOutcome {
            model: v,
            info_phi: Matrix3::zeros(),
            info_state: Matrix3::zeros(),
            failure: None,
        };
        let r = mk(vec![[1.0, 2.0, -4.0], [1.0, 2.0, -4.0]]);
        let a = mk(vec![[1.1, 2.0, -4.0], [0.9, 2.2, -4.0]]);
        let e = relative_errors(&a, &r);
        assert!((e[0] - 0.1).abs() < 1e-12 && (e[1] - 0.05).abs() < 1e-12 && e[2] == 0.0);
        // Window means: a0 (1.1 + 0.9)/2 = 1 → 0; a1 2.1 vs 2 → 0.05.
        let m = mean_errors(&a, &r);
        assert!(m[0].abs() < 1e-15 && (m[1] - 0.05).abs() < 1e-12 && m[2] == 0.0);
        let mut failed = a.clone();
        failed.failure = Some("x".into());
        assert_eq!(relative_errors(&failed, &r), [f64::INFINITY; 3]);
        assert_eq!(mean_errors(&failed, &r), [f64::INFINITY; 3]);
    }
}
