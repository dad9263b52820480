//! The fixed-point word-length study (`fdi wordlength --fixed`, issue 17 item 2): how many bits the
//! δ, ρ-scaled δ, state-space shift and direct-form z realisations need, swept over the total word
//! length W (sign included, default 12…40) at T ∈ {1, 0.1, 0.01} ms.
//!
//! Five measurements, each with its theory (docs/numerics.md, "Fixed-point word length"):
//!
//! * **Coefficient pole error** ([`coefficient_pole_error`]): the `paper` model's exact
//!   coefficients (as in (a) of the float study: [`super::exact`], double-double) stored in W-bit
//!   two's-complement words — one Q format for all coefficients of a realisation
//!   ([`BinaryPoint::Shared`]) or one binary point per coefficient ([`BinaryPoint::PerCoefficient`]);
//!   `rho_delta` is the δ polynomial written in ρ = δ/2^k (k = [`FixedConfig::rho_k`], 8), whose
//!   coefficients e_j/2^{jk} span one range instead of 300…4e6. The smallest W from which the
//!   worst relative continuous-pole error stays ≤ [`FixedConfig::tolerance`] (1e-3) for every
//!   larger W up to 64 is the [`WordlengthTable`] (issue 17's table, checked against mpmath by
//!   `fdi/tests/wordlength_fixed.rs`).
//! * **Rounded forgetting factor** ([`forgetting_rows`]): the shift RLS stores λ_z = 1 − λT in a
//!   Q(W−1) fraction (saturating below 1), so its effective rate is (1 − round(λ_z))/T; the δ RLS
//!   stores λ itself.
//! * **SVF roundoff noise** ([`noise_row`]): the unit-DC-gain state-variable filter
//!   η²/(δ + η)² (SPEC 3.1, normalised so that every state has the size of the signal) run
//!   bit-true in each realisation, against the same filter in f64 with the *same* rounded
//!   coefficients and the same W-bit input, so that only the roundoff of the arithmetic remains;
//!   compared with the predicted variance (q²/12)·G, G = Σ_r Σ_m (C·A^m·b_r)² the noise gain from
//!   every rounding point r to the output ([`noise_gain`]).
//! * **RLS tracking** ([`tracking_row`]): the rate at which the δ and shift RLS follow a
//!   parameter jump in fixed point, against the rate their rounded constants realise.
//! * **Zero-input drift** ([`deadband_row`]): from the output at half scale and zero input, the
//!   largest |output| over the last 4/(ηT) samples of 40/(ηT), in data LSBs, against the guard
//!   bits g of the states.
//!
//! # The bit-true realisations
//!
//! Data (input, output) and coefficients are W-bit words: data in Q0.(W−1) (LSB 2^−(W−1)), each
//! coefficient rounded to nearest to W bits ([`super::exact::FixedFormat`]). The filter states
//! carry g guard bits below the data LSB (default ⌈log₂(1/ηT)⌉, [`FixedConfig::guard_bits`]). The
//! arithmetic is `fdi_traits::fixed::Fix<FRAC>` with FRAC = W − 1 + g (exact sums, products
//! rounded to nearest, saturation counted; its 64-bit word is headroom the W-bit words never need
//! here — the `range_exceeded` column counts states outside the W-bit range ±1 instead). With
//! c = ηT, the states v = [δs̄/η, s̄] (s̄ = η²s_f the unit-gain output), and u the input:
//!
//! | realisation | update | stored coefficients (W bits) | roundings |
//! |---|---|---|---|
//! | `delta` | v₁ += c·v₀; v₀ += c·(u − 2v₀ − v₁) | c in the data format Q0.(W−1) | 2 |
//! | `rho_delta` | the same with c·x = (c_ρ·x)·2^−k, ρ = δ/2^k, 2^k ≤ 1/c < 2^{k+1} | c_ρ = 2^k·c in Q0.(W−1) (full precision) | 4 |
//! | `shift` | v₀ ← φ₀₀v₀ + φ₀₁v₁ + γu; v₁ += φ₁₀v₀ | Φ = [[1 − 2c, −c], [c, ·]], γ = c, one Q format | 4 |
//! | `direct` | y(k+1) = a₁y(k) − a₂y(k−1) + b·u(k) | a₁ = 2p, a₂ = p², b = c², p = 1 − c, one Q format | 3 |
//!
//! (the update of v₁ uses the old v₀ in all three state forms, as `fdi_delta::svf` does). The same
//! generic code runs in `f64` for the reference ([`run_svf`]).
//!
//! ```no_run
//! let cfg = fdi::wordlength::fixed::FixedConfig::default();
//! let report = fdi::wordlength::fixed::run(&cfg, std::path::Path::new("out/wordlength-fixed"), true, false)?;
//! println!("{}", report.table());
//! # Ok::<(), fdi::error::AppError>(())
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use fdi_traits::{FdiError, Real};

use super::exact::{self, BinaryPoint, FixedFormat, FixedPoleError, PolyForm};
use super::{PaperModel, num};
use crate::error::AppError;
use crate::output::Staged;
use crate::plot::{Line, Panel, file_name, save};
use crate::scenario::Scenario;

/// Version of the JSON summary ([`FixedSummary`]) and of the CSV layouts.
pub const SCHEMA_VERSION: u32 = 1;
/// The default sampling periods, s.
pub const FIXED_DTS: [f64; 3] = [1e-3, 1e-4, 1e-5];
/// W scanned for the [`WordlengthTable`] (independent of the sweep's W range).
pub const TABLE_W: std::ops::RangeInclusive<u32> = 8..=64;
/// Largest word length the sweeps accept.
pub const MAX_W: u32 = 48;
/// Largest number of guard bits the sweeps accept.
pub const MAX_GUARD: u32 = 14;

/// JSON summary file.
pub const JSON_NAME: &str = "wordlength_fixed.json";
/// Coefficient sweep.
pub const COEFFICIENTS_CSV: &str = "fixed_coefficients.csv";
/// Roundoff-noise sweep.
pub const NOISE_CSV: &str = "fixed_noise.csv";
/// Zero-input drift sweep.
pub const DEADBAND_CSV: &str = "fixed_deadband.csv";
/// Forgetting-factor rounding.
pub const FORGETTING_CSV: &str = "fixed_forgetting.csv";
/// RLS tracking after a parameter jump.
pub const TRACKING_CSV: &str = "fixed_tracking.csv";
/// Figure stem (the extension follows `--format`).
pub const PLOT_STEM: &str = "wordlength_fixed";

/// The realisations of the fixed-point study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FixedForm {
    /// δ operator, coefficients as they are.
    Delta,
    /// δ operator in ρ = δ/2^k (power-of-two time scale).
    RhoDelta,
    /// State-space shift (Φ = e^{AT} for the model, Φ = I + T·Ē for the SVF).
    Shift,
    /// Direct-form z polynomial.
    Direct,
}

impl FixedForm {
    /// All four, in table order.
    pub const ALL: [FixedForm; 4] = [
        FixedForm::Delta,
        FixedForm::RhoDelta,
        FixedForm::Shift,
        FixedForm::Direct,
    ];

    /// `delta` | `rho_delta` | `shift` | `direct`.
    pub const fn name(self) -> &'static str {
        match self {
            FixedForm::Delta => "delta",
            FixedForm::RhoDelta => "rho_delta",
            FixedForm::Shift => "shift",
            FixedForm::Direct => "direct",
        }
    }
}

/// The (realisation, binary point) pairs of the coefficient sweep, in table order.
pub const COEFFICIENT_CASES: [(FixedForm, BinaryPoint); 7] = [
    (FixedForm::Direct, BinaryPoint::Shared),
    (FixedForm::Delta, BinaryPoint::Shared),
    (FixedForm::RhoDelta, BinaryPoint::Shared),
    (FixedForm::Delta, BinaryPoint::PerCoefficient),
    (FixedForm::Direct, BinaryPoint::PerCoefficient),
    (FixedForm::Shift, BinaryPoint::Shared),
    (FixedForm::Shift, BinaryPoint::PerCoefficient),
];

/// Parameters of the fixed-point study. `Default` is what `fdi wordlength --fixed` runs.
#[derive(Clone, Debug, PartialEq)]
pub struct FixedConfig {
    /// Smallest total word length W of the sweeps (bits, sign included).
    pub w_min: u32,
    /// Largest W of the sweeps.
    pub w_max: u32,
    /// Sampling periods T, s.
    pub dts: Vec<f64>,
    /// ρ = δ/2^k for the model's δ polynomial (k ≤ 16).
    pub rho_k: u32,
    /// Worst relative pole error the table asks for.
    pub tolerance: f64,
    /// Upper limit of the SVF rate: η = min(eta_max, 1/T), 1/s (as the float study).
    pub eta_max: f64,
    /// Forgetting rate λ, 1/s.
    pub lambda: f64,
    /// Guard bits of the filter states in the noise sweep; `None`: ⌈log₂(1/ηT)⌉ at each T.
    pub guard_bits: Option<u32>,
    /// The drift sweep runs g = 0..=guard_max.
    pub guard_max: u32,
    /// Length of each noise run in filter time constants: noise_windows/(ηT) samples after a
    /// transient of 20/(ηT) (the output error is correlated over ≈ 2/(ηT) samples, so 2000 give
    /// ≈ 1000 independent samples: the measured variance to ≈ ±5 %).
    pub noise_windows: f64,
    /// Seed of the noise runs' input.
    pub seed: u64,
    /// The base scenario (the `paper` plant constants).
    pub scenario: Scenario,
}

impl Default for FixedConfig {
    fn default() -> Self {
        FixedConfig {
            w_min: 12,
            w_max: 40,
            dts: FIXED_DTS.to_vec(),
            rho_k: 8,
            tolerance: 1e-3,
            eta_max: 300.0,
            lambda: 5.0,
            guard_bits: None,
            guard_max: 12,
            noise_windows: 2000.0,
            seed: 1,
            scenario: Scenario::default_scenario(),
        }
    }
}

impl FixedConfig {
    /// Checks every field; errors name the field ([`FdiError::InvalidConfig`], exit code 2).
    pub fn validate(&self) -> Result<(), AppError> {
        let bad =
            |field: &'static str, reason: String| Err(FdiError::invalid(field, reason).into());
        if !(8..=MAX_W).contains(&self.w_min) || !(self.w_min..=MAX_W).contains(&self.w_max) {
            return bad(
                "w",
                format!(
                    "the word lengths must satisfy 8 ≤ w_min ≤ w_max ≤ {MAX_W}, got {}..={}",
                    self.w_min, self.w_max
                ),
            );
        }
        if self.dts.is_empty() {
            return bad("dts", "the sweep needs at least one sampling period".into());
        }
        for &dt in &self.dts {
            if !(dt.is_finite() && dt > 0.0 && dt <= 2e-3) {
                return bad(
                    "dts",
                    format!("every T must be finite and in (0, 2 ms] (ηT ≤ 0.6), got {dt}"),
                );
            }
        }
        if self.rho_k > 16 {
            return bad("rho_k", format!("must be ≤ 16, got {}", self.rho_k));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad(
                "tolerance",
                format!("must be finite and > 0, got {}", self.tolerance),
            );
        }
        if !(self.eta_max.is_finite() && self.eta_max > 0.0) {
            return bad(
                "eta_max",
                format!("must be finite and > 0 (1/s), got {}", self.eta_max),
            );
        }
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return bad(
                "lambda",
                format!("must be finite and > 0 (1/s), got {}", self.lambda),
            );
        }
        if let Some(g) = self.guard_bits
            && g > MAX_GUARD
        {
            return bad("guard_bits", format!("must be ≤ {MAX_GUARD}, got {g}"));
        }
        if self.guard_max > MAX_GUARD {
            return bad(
                "guard_max",
                format!("must be ≤ {MAX_GUARD}, got {}", self.guard_max),
            );
        }
        if !(10.0..=1e5).contains(&self.noise_windows) {
            return bad(
                "noise_windows",
                format!("must lie in [10, 1e5], got {}", self.noise_windows),
            );
        }
        Ok(())
    }

    /// The SVF rate at `dt`: min(eta_max, 1/dt).
    pub fn eta(&self, dt: f64) -> f64 {
        self.eta_max.min(1.0 / dt)
    }

    /// The default guard bits at `dt`: ⌈log₂(1/(ηT))⌉.
    pub fn default_guard(&self, dt: f64) -> u32 {
        (1.0 / (self.eta(dt) * dt)).log2().ceil().max(0.0) as u32
    }

    /// The guard bits of the noise sweep at `dt`.
    pub fn guard(&self, dt: f64) -> u32 {
        self.guard_bits.unwrap_or_else(|| self.default_guard(dt))
    }

    fn ws(&self) -> std::ops::RangeInclusive<u32> {
        self.w_min..=self.w_max
    }
}

// ---------------------------------------------------------------------------------------------
// Coefficients
// ---------------------------------------------------------------------------------------------

/// The worst relative continuous-pole error of the `paper` model at `dt` after storing the exact
/// coefficients of `form` in W-bit words with the binary point rule `point` (module docs);
/// `rho_k` is the ρ = δ/2^k of [`FixedForm::RhoDelta`] (ignored otherwise).
pub fn coefficient_pole_error(
    model: &PaperModel,
    dt: f64,
    form: FixedForm,
    point: BinaryPoint,
    rho_k: u32,
    w: u32,
) -> Result<FixedPoleError, AppError> {
    let fmt = FixedFormat { w, point };
    Ok(match form {
        FixedForm::Delta => {
            exact::fixed_polynomial_pole_error(&model.den, dt, PolyForm::Delta, 0, fmt)?
        }
        FixedForm::RhoDelta => {
            exact::fixed_polynomial_pole_error(&model.den, dt, PolyForm::Delta, rho_k, fmt)?
        }
        FixedForm::Direct => {
            exact::fixed_polynomial_pole_error(&model.den, dt, PolyForm::Z, 0, fmt)?
        }
        FixedForm::Shift => exact::fixed_state_space_pole_error(&model.a, dt, fmt)?,
    })
}

/// One row of `fixed_coefficients.csv`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CoefficientRow {
    /// T, s.
    pub dt: f64,
    /// The realisation.
    pub form: FixedForm,
    /// The binary point rule.
    pub binary_point: BinaryPoint,
    /// ρ = δ/2^k (`rho_delta` only; 0 otherwise).
    pub rho_k: u32,
    /// Total word length, bits.
    pub w: u32,
    /// Integer bits of each stored coefficient.
    pub int_bits: Vec<i32>,
    /// Worst relative continuous-pole error.
    pub pole_error: f64,
}

/// The smallest word lengths at one T (issue 17's table; `None`: not reached by W = 64).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TableRow {
    /// T, s.
    pub dt: f64,
    /// z polynomial, one Q format.
    pub direct_shared: Option<u32>,
    /// δ polynomial, one Q format.
    pub delta_shared: Option<u32>,
    /// ρ = δ/2^k polynomial, one Q format.
    pub rho_delta_shared: Option<u32>,
    /// δ polynomial, one binary point per coefficient.
    pub delta_per_coefficient: Option<u32>,
    /// z polynomial, one binary point per coefficient.
    pub direct_per_coefficient: Option<u32>,
    /// Φ = e^{AT}, one Q format.
    pub shift_shared: Option<u32>,
    /// Φ = e^{AT}, one binary point per entry.
    pub shift_per_coefficient: Option<u32>,
}

impl TableRow {
    /// The entry of (form, point).
    pub fn get(&self, form: FixedForm, point: BinaryPoint) -> Option<u32> {
        match (form, point) {
            (FixedForm::Direct, BinaryPoint::Shared) => self.direct_shared,
            (FixedForm::Delta, BinaryPoint::Shared) => self.delta_shared,
            (FixedForm::RhoDelta, _) => self.rho_delta_shared,
            (FixedForm::Delta, BinaryPoint::PerCoefficient) => self.delta_per_coefficient,
            (FixedForm::Direct, BinaryPoint::PerCoefficient) => self.direct_per_coefficient,
            (FixedForm::Shift, BinaryPoint::Shared) => self.shift_shared,
            (FixedForm::Shift, BinaryPoint::PerCoefficient) => self.shift_per_coefficient,
        }
    }
}

/// The coefficient word-length table: the smallest W from which the worst relative pole error
/// stays ≤ `tolerance` for every W up to 64 ([`TABLE_W`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WordlengthTable {
    /// The pole-error bound.
    pub tolerance: f64,
    /// ρ = δ/2^k of the `rho_delta` column.
    pub rho_k: u32,
    /// One row per T.
    pub rows: Vec<TableRow>,
}

/// The smallest W of [`TABLE_W`] from which every larger W meets `tol`, given `err(w)`.
fn smallest_from(
    mut err: impl FnMut(u32) -> Result<f64, AppError>,
    tol: f64,
) -> Result<Option<u32>, AppError> {
    let mut from = None;
    for w in TABLE_W.rev() {
        if err(w)? <= tol {
            from = Some(w);
        } else {
            break;
        }
    }
    Ok(from)
}

/// The [`WordlengthTable`] of `cfg` (its T values, ρ and tolerance).
pub fn wordlength_table(cfg: &FixedConfig) -> Result<WordlengthTable, AppError> {
    cfg.validate()?;
    let model = PaperModel::new(&cfg.scenario)?;
    let mut rows = Vec::new();
    for &dt in &cfg.dts {
        let s = |form, point| {
            smallest_from(
                |w| Ok(coefficient_pole_error(&model, dt, form, point, cfg.rho_k, w)?.error),
                cfg.tolerance,
            )
        };
        use BinaryPoint::{PerCoefficient as B, Shared as Q};
        rows.push(TableRow {
            dt,
            direct_shared: s(FixedForm::Direct, Q)?,
            delta_shared: s(FixedForm::Delta, Q)?,
            rho_delta_shared: s(FixedForm::RhoDelta, Q)?,
            delta_per_coefficient: s(FixedForm::Delta, B)?,
            direct_per_coefficient: s(FixedForm::Direct, B)?,
            shift_shared: s(FixedForm::Shift, Q)?,
            shift_per_coefficient: s(FixedForm::Shift, B)?,
        });
    }
    Ok(WordlengthTable {
        tolerance: cfg.tolerance,
        rho_k: cfg.rho_k,
        rows,
    })
}

/// The coefficient sweep: every T, case of [`COEFFICIENT_CASES`] and W of the config.
pub fn coefficient_rows(cfg: &FixedConfig) -> Result<Vec<CoefficientRow>, AppError> {
    cfg.validate()?;
    let model = PaperModel::new(&cfg.scenario)?;
    let mut rows = Vec::new();
    for &dt in &cfg.dts {
        for (form, point) in COEFFICIENT_CASES {
            for w in cfg.ws() {
                let e = coefficient_pole_error(&model, dt, form, point, cfg.rho_k, w)?;
                rows.push(CoefficientRow {
                    dt,
                    form,
                    binary_point: point,
                    rho_k: if form == FixedForm::RhoDelta {
                        cfg.rho_k
                    } else {
                        0
                    },
                    w,
                    int_bits: e.int_bits,
                    pole_error: e.error,
                });
            }
        }
    }
    Ok(rows)
}

// ---------------------------------------------------------------------------------------------
// Forgetting factor
// ---------------------------------------------------------------------------------------------

/// One row of `fixed_forgetting.csv`: what a W-bit forgetting constant realises.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ForgettingRow {
    /// T, s.
    pub dt: f64,
    /// `shift` or `delta`.
    pub form: FixedForm,
    /// What is stored: `lambda_z` = 1 − λT (shift, Q0.(W−1)); `lambda` (an ideal δ form, fewest
    /// integer bits); `rho` = λT/(1 − λT) in Q0.(W−1) — what fdi's `ExpForgetting` keeps for the δ
    /// form (`P ← P + ρ·P`), so a single-format fixed-point scalar rounds it like λ_z.
    pub stored_quantity: &'static str,
    /// Word length, bits.
    pub w: u32,
    /// λ, 1/s.
    pub lambda: f64,
    /// The stored number after rounding (λ_z or λ).
    pub stored: f64,
    /// The forgetting rate it realises: (1 − stored)/T for shift, stored for delta, 1/s.
    pub lambda_eff: f64,
    /// λ_eff/λ − 1.
    pub relative_shift: f64,
}

/// The forgetting-factor rounding at every T of `cfg`, for W = 16 (Q15), 32 (Q31) and the sweep's W.
pub fn forgetting_rows(cfg: &FixedConfig) -> Result<Vec<ForgettingRow>, AppError> {
    cfg.validate()?;
    let mut ws: Vec<u32> = cfg.ws().collect();
    for w in [16, 32] {
        if !ws.contains(&w) {
            ws.push(w);
        }
    }
    ws.sort_unstable();
    let mut rows = Vec::new();
    for &dt in &cfg.dts {
        for &w in &ws {
            let lz = exact::round_one_minus_product(cfg.lambda, dt, w)?;
            let eff = (1.0 - lz) / dt;
            rows.push(ForgettingRow {
                dt,
                form: FixedForm::Shift,
                stored_quantity: "lambda_z",
                w,
                lambda: cfg.lambda,
                stored: lz,
                lambda_eff: eff,
                relative_shift: eff / cfg.lambda - 1.0,
            });
            let (l, _) = exact::round_word(cfg.lambda, w, None)?;
            rows.push(ForgettingRow {
                dt,
                form: FixedForm::Delta,
                stored_quantity: "lambda",
                w,
                lambda: cfg.lambda,
                stored: l,
                lambda_eff: l,
                relative_shift: l / cfg.lambda - 1.0,
            });
            // ρ = λT/(1 − λT): P ← (1 + ρ)·P is P/λz with λz = 1/(1 + ρ), so λ_eff = ρ/(T(1 + ρ)).
            let lt = cfg.lambda * dt;
            let (r, _) = exact::round_word(lt / (1.0 - lt), w, Some(0))?;
            let eff = r / (dt * (1.0 + r));
            rows.push(ForgettingRow {
                dt,
                form: FixedForm::Delta,
                stored_quantity: "rho",
                w,
                lambda: cfg.lambda,
                stored: r,
                lambda_eff: eff,
                relative_shift: eff / cfg.lambda - 1.0,
            });
        }
    }
    Ok(rows)
}
// ---------------------------------------------------------------------------------------------
// SVF realisations
// ---------------------------------------------------------------------------------------------

/// (A, the rounding points (b_r, w_r), C) of [`SvfRealisation::noise_model`].
pub type NoiseModel = ([[f64; 2]; 2], Vec<([f64; 2], f64)>, [f64; 2]);

/// The stored constants of one bit-true SVF realisation (values on their W-bit grids; exact in
/// f64), module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SvfRealisation {
    /// Which realisation.
    pub form: FixedForm,
    /// ηT.
    pub c_exact: f64,
    /// `delta`: [c]; `rho_delta`: [c_ρ, 2^−k]; `shift`: [φ₀₀, φ₀₁, γ, φ₁₀]; `direct`: [a₁, a₂, b].
    pub k: [f64; 4],
    /// ρ = δ/2^k of `rho_delta` (0 otherwise).
    pub rho_k: u32,
}

impl SvfRealisation {
    /// The realisation of η²/(δ + η)² at `c` = ηT with W-bit coefficients.
    pub fn new(form: FixedForm, c: f64, w: u32) -> Result<Self, AppError> {
        if !(c > 0.0 && c < 1.0) {
            return Err(FdiError::invalid("eta", format!("ηT must lie in (0, 1), got {c}")).into());
        }
        let data = |x: f64| -> Result<f64, AppError> { Ok(exact::round_word(x, w, Some(0))?.0) };
        let (k, rho_k) = match form {
            FixedForm::Delta => ([data(c)?, 0.0, 0.0, 0.0], 0),
            FixedForm::RhoDelta => {
                // 2^k ≤ 1/c < 2^{k+1}: c_ρ = 2^k·c ∈ [1/2, 1) keeps all W − 1 bits.
                let kk = (1.0 / c).log2().floor() as u32;
                let s = 2f64.powi(kk as i32);
                ([data(c * s)?, 1.0 / s, 0.0, 0.0], kk)
            }
            FixedForm::Shift => {
                let vals = [1.0 - 2.0 * c, -c, c, c];
                let (r, _) = exact::round_words(&vals, w, BinaryPoint::Shared)?;
                ([r[0], r[1], r[2], r[3]], 0)
            }
            FixedForm::Direct => {
                let p = 1.0 - c;
                let vals = [2.0 * p, p * p, c * c];
                let (r, _) = exact::round_words(&vals, w, BinaryPoint::Shared)?;
                ([r[0], r[1], r[2], 0.0], 0)
            }
        };
        Ok(SvfRealisation {
            form,
            c_exact: c,
            k,
            rho_k,
        })
    }

    /// State transition A, the rounding points — each an injection vector b_r into the stored
    /// state (per unit rounding error) and a variance weight w_r (the rounding's variance in units
    /// of q²/12) — and the output row C, from the stored coefficients.
    ///
    /// A product that drops many bits has w = 1 (uniform error); the multiplication by 2^−k of
    /// `rho_delta` drops only k bits and hits exact ties, so its error takes the 2^k values
    /// j·2^−k·q with ties to even: w = 1 + 2^{1−2k} (1.5 for k = 1; 0 for k = 0, exact).
    pub fn noise_model(&self) -> NoiseModel {
        let k = self.k;
        match self.form {
            FixedForm::Delta => {
                let c = k[0];
                (
                    [[1.0 - 2.0 * c, -c], [c, 1.0]],
                    vec![([0.0, 1.0], 1.0), ([1.0, 0.0], 1.0)],
                    [0.0, 1.0],
                )
            }
            FixedForm::RhoDelta => {
                let c = k[0] * k[1];
                let w2 = if self.rho_k == 0 {
                    0.0
                } else {
                    1.0 + 2f64.powi(1 - 2 * self.rho_k as i32)
                };
                // (c_ρ·x)·2^−k: the first rounding is scaled by 2^−k, the second is not.
                (
                    [[1.0 - 2.0 * c, -c], [c, 1.0]],
                    vec![
                        ([0.0, k[1]], 1.0),
                        ([0.0, 1.0], w2),
                        ([k[1], 0.0], 1.0),
                        ([1.0, 0.0], w2),
                    ],
                    [0.0, 1.0],
                )
            }
            FixedForm::Shift => (
                [[k[0], k[1]], [k[3], 1.0]],
                vec![
                    ([1.0, 0.0], 1.0),
                    ([1.0, 0.0], 1.0),
                    ([1.0, 0.0], 1.0),
                    ([0.0, 1.0], 1.0),
                ],
                [0.0, 1.0],
            ),
            FixedForm::Direct => (
                [[k[0], -k[1]], [1.0, 0.0]],
                vec![([1.0, 0.0], 1.0), ([1.0, 0.0], 1.0), ([1.0, 0.0], 1.0)],
                [1.0, 0.0],
            ),
        }
    }

    /// The stored output at rest at `y` (the initial condition of the drift runs).
    fn state_at(&self, y: f64) -> [f64; 2] {
        match self.form {
            FixedForm::Direct => [y, y],
            _ => [0.0, y],
        }
    }
}

/// The spectral radius of a 2×2 matrix.
fn spectral_radius(a: &[[f64; 2]; 2]) -> f64 {
    let tr = a[0][0] + a[1][1];
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let disc = tr * tr / 4.0 - det;
    if disc >= 0.0 {
        let s = disc.sqrt();
        (tr / 2.0 + s).abs().max((tr / 2.0 - s).abs())
    } else {
        det.max(0.0).sqrt()
    }
}

/// The noise gain G = Σ_r w_r·Σ_{m≥0} (C·A^m·b_r)² of `r` (output variance in units of q²/12,
/// [`SvfRealisation::noise_model`]), exactly: G = Σ_r w_r·C·P_r·Cᵀ with P_r the solution of the discrete Lyapunov equation
/// P = A·P·Aᵀ + b_r·b_rᵀ (a 4×4 linear solve, no iteration). ∞ if the stored coefficients make
/// the realisation unstable (spectral radius ≥ 1: its roundoff does not decay).
pub fn noise_gain(r: &SvfRealisation) -> Result<f64, AppError> {
    let (a, inj, cc) = r.noise_model();
    if spectral_radius(&a) >= 1.0 {
        return Ok(f64::INFINITY);
    }
    // vec(P) = (I − A⊗A)⁻¹ vec(b bᵀ), row-major vec.
    let am = nalgebra::Matrix2::new(a[0][0], a[0][1], a[1][0], a[1][1]);
    let kron = am.kronecker(&am);
    let lu = (nalgebra::Matrix4::identity() - kron).lu();
    let mut total = 0.0;
    for (b, weight) in inj {
        let q = nalgebra::Vector4::new(b[0] * b[0], b[0] * b[1], b[1] * b[0], b[1] * b[1]);
        let p = lu.solve(&q).ok_or_else(|| {
            FdiError::numerical(
                "wordlength::fixed::noise_gain",
                format!("the Lyapunov equation of {} is singular", r.form.name()),
            )
        })?;
        let g = cc[0] * cc[0] * p[0] + cc[0] * cc[1] * (p[1] + p[2]) + cc[1] * cc[1] * p[3];
        if !(g.is_finite() && g >= 0.0) {
            return Err(FdiError::numerical(
                "wordlength::fixed::noise_gain",
                format!("noise gain of {} is {g}", r.form.name()),
            )
            .into());
        }
        total += weight * g;
    }
    Ok(total)
}

/// A bit-true SVF state in scalar `T`.
#[derive(Clone, Copy, Debug)]
struct SvfSim<T> {
    v: [T; 2],
    k: [T; 4],
    form: FixedForm,
}

impl<T: Real> SvfSim<T> {
    fn new(r: &SvfRealisation, v: [f64; 2]) -> Self {
        SvfSim {
            v: v.map(T::lit),
            k: r.k.map(T::lit),
            form: r.form,
        }
    }

    /// One sample; returns the output (s̄ for the state forms, y for direct).
    #[inline(always)]
    fn step(&mut self, u: T) -> T {
        let [v0, v1] = self.v;
        let k = self.k;
        match self.form {
            FixedForm::Delta => {
                let a = u - v0 - v0 - v1;
                self.v = [v0 + k[0] * a, v1 + k[0] * v0];
                self.v[1]
            }
            FixedForm::RhoDelta => {
                let a = u - v0 - v0 - v1;
                self.v = [v0 + (k[0] * a) * k[1], v1 + (k[0] * v0) * k[1]];
                self.v[1]
            }
            FixedForm::Shift => {
                self.v = [k[0] * v0 + k[1] * v1 + k[2] * u, v1 + k[3] * v0];
                self.v[1]
            }
            FixedForm::Direct => {
                let y = k[0] * v0 - k[1] * v1 + k[2] * u;
                self.v = [y, v0];
                y
            }
        }
    }

    fn in_range(&self) -> bool {
        self.v.iter().all(|x| x.to_f64().abs() < 1.0)
    }
}

/// Runs realisation `r` in `T` from state `v0` over `input` (values on the W-bit grid); returns
/// the outputs (as f64) and the samples at which a state left the W-bit range ±1.
pub fn run_svf<T: Real>(r: &SvfRealisation, v0: [f64; 2], input: &[f64]) -> (Vec<f64>, usize) {
    let mut sim = SvfSim::<T>::new(r, v0);
    let mut out = Vec::with_capacity(input.len());
    let mut exceeded = 0;
    for &u in input {
        out.push(sim.step(T::lit(u)).to_f64());
        if !sim.in_range() {
            exceeded += 1;
        }
    }
    (out, exceeded)
}

/// One row of `fixed_noise.csv`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NoiseRow {
    /// T, s.
    pub dt: f64,
    /// The realisation.
    pub form: FixedForm,
    /// Word length of data and coefficients, bits.
    pub w: u32,
    /// Guard bits of the states.
    pub guard_bits: u32,
    /// η, 1/s.
    pub eta: f64,
    /// ρ = δ/2^k of `rho_delta` (0 otherwise).
    pub rho_k: u32,
    /// Worst relative error of the filter's δ-domain poles (−η, double) behind the stored
    /// coefficients: max |(λᵢ − 1)/T + η|/η over the eigenvalues λᵢ of A.
    pub pole_error: f64,
    /// Noise gain G ([`noise_gain`]); ∞ when the rounded coefficients make the realisation
    /// unstable (then the measured columns are NaN).
    pub noise_gain: f64,
    /// Predicted output roundoff rms, data LSBs: sqrt(G/12)·2^−g.
    pub predicted_rms_lsb: f64,
    /// Measured output roundoff rms against f64 with the same coefficients and input, data LSBs.
    pub measured_rms_lsb: f64,
    /// measured²/predicted².
    pub ratio: f64,
    /// Saturations of the fixed-point arithmetic (its 64-bit word).
    pub overflows: u64,
    /// Samples with a state outside the W-bit range ±1.
    pub range_exceeded: usize,
    /// Why a column is NaN or ∞ (empty otherwise).
    pub note: String,
}

/// One row of `fixed_deadband.csv`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DeadbandRow {
    /// T, s.
    pub dt: f64,
    /// The realisation.
    pub form: FixedForm,
    /// Word length, bits.
    pub w: u32,
    /// Guard bits of the states.
    pub guard_bits: u32,
    /// ⌈log₂(1/ηT)⌉ at this T.
    pub default_guard_bits: u32,
    /// max |output| over the last 4/(ηT) of 40/(ηT) zero-input samples from half scale, data LSBs.
    pub drift_lsb: f64,
    /// Saturations of the fixed-point arithmetic.
    pub overflows: u64,
}

/// The worst relative error of the δ-domain poles behind the stored coefficients of `r`:
/// max |δᵢ + η|/η with δᵢ = (λᵢ − 1)/T, λᵢ the eigenvalues of its A — the SVF is (δ + η)², so
/// unrounded both poles are at λ = 1 − ηT exactly: max |λᵢ − 1 + ηT|/(ηT).
fn svf_pole_error(r: &SvfRealisation) -> f64 {
    let (a, _, _) = r.noise_model();
    let c = r.c_exact;
    let tr = a[0][0] + a[1][1];
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let disc = tr * tr / 4.0 - det;
    let eig: [nalgebra::Complex<f64>; 2] = if disc >= 0.0 {
        let q = disc.sqrt();
        [(tr / 2.0 + q).into(), (tr / 2.0 - q).into()]
    } else {
        let q = (-disc).sqrt();
        [
            nalgebra::Complex::new(tr / 2.0, q),
            nalgebra::Complex::new(tr / 2.0, -q),
        ]
    };
    eig.iter()
        .map(|l| (l - nalgebra::Complex::from(1.0 - c)).norm() / c)
        .fold(0.0, f64::max)
}

/// The measured roundoff of `r` in scalar `T` (= `Fix<W−1+g>`) over `input`: (rms of the output
/// error in units of `lsb`, overflows, range exceeded).
pub fn measure_noise<T: Real>(
    r: &SvfRealisation,
    input: &[f64],
    transient: usize,
    lsb: f64,
) -> (f64, u64, usize) {
    let before = overflow_count();
    let (fix, exceeded) = run_svf::<T>(r, [0.0; 2], input);
    let overflows = overflow_count() - before;
    let (refr, _) = run_svf::<f64>(r, [0.0; 2], input);
    let n = (input.len() - transient) as f64;
    let var = fix[transient..]
        .iter()
        .zip(&refr[transient..])
        .map(|(a, b)| ((a - b) / lsb).powi(2))
        .sum::<f64>()
        / n;
    (var.sqrt(), overflows, exceeded)
}

/// The zero-input drift of `r` in scalar `T` from half scale (see [`DeadbandRow::drift_lsb`]).
pub fn measure_drift<T: Real>(r: &SvfRealisation, lsb: f64) -> (f64, u64) {
    let c = r.c_exact;
    let n = (40.0 / c).ceil() as usize;
    let tail = (4.0 / c).ceil() as usize;
    let before = overflow_count();
    let (out, _) = run_svf::<T>(r, r.state_at(0.5), &vec![0.0; n]);
    let overflows = overflow_count() - before;
    let drift = out[n - tail..]
        .iter()
        .map(|x| x.abs() / lsb)
        .fold(0.0, f64::max);
    (drift, overflows)
}

fn overflow_count() -> u64 {
    fdi_traits::fixed::overflows()
}

/// Calls `$f::<fdi_traits::fixed::Fix<FRAC>>($args)` for a run-time FRAC in 7..=62.
macro_rules! with_fix {
    ($frac:expr, $f:ident $args:tt) => {
        with_fix!(@arms $frac, $f $args;
            7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36
            37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62)
    };
    (@arms $frac:expr, $f:ident $args:tt; $($n:literal)*) => {
        match $frac {
            $($n => Ok($f::<fdi_traits::fixed::Fix<$n>> $args),)*
            other => Err(FdiError::invalid(
                "guard_bits",
                format!("W − 1 + guard bits must lie in 7..=62, got {other}"),
            )),
        }
    };
}

/// The noise row of (dt, form, w, g).
pub fn noise_row(
    cfg: &FixedConfig,
    dt: f64,
    form: FixedForm,
    w: u32,
    g: u32,
) -> Result<NoiseRow, AppError> {
    let eta = cfg.eta(dt);
    let c = eta * dt;
    let r = SvfRealisation::new(form, c, w)?;
    let gain = noise_gain(&r)?;
    let transient = (20.0 / c).ceil() as usize;
    let lsb = 2f64.powi(-(w as i32 - 1));
    // Uniform input in ±1/4 of full scale on the W-bit grid (the states stay within ±1).
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let n = (cfg.noise_windows / c).ceil() as usize;
    let input: Vec<f64> = (0..transient + n)
        .map(|_| (rng.random_range(-0.25..0.25) / lsb).round() * lsb)
        .collect();
    let frac = w - 1 + g;
    let (measured, overflows, range_exceeded) = if gain.is_finite() {
        with_fix!(frac, measure_noise(&r, &input, transient, lsb))?
    } else {
        // Unstable after rounding: the roundoff does not decay and neither does the reference.
        (f64::NAN, 0, 0)
    };
    let predicted = (gain / 12.0).sqrt() * 2f64.powi(-(g as i32));
    Ok(NoiseRow {
        dt,
        form,
        w,
        guard_bits: g,
        eta,
        rho_k: r.rho_k,
        pole_error: svf_pole_error(&r),
        noise_gain: gain,
        predicted_rms_lsb: predicted,
        measured_rms_lsb: measured,
        ratio: (measured / predicted).powi(2),
        overflows,
        range_exceeded,
        note: if !gain.is_finite() {
            "the rounded coefficients put a pole on or outside the unit circle".into()
        } else if form == FixedForm::Direct && r.k[2] == 0.0 {
            "the input coefficient b = (ηT)² rounds to 0: no signal, no roundoff".into()
        } else {
            String::new()
        },
    })
}

/// The drift row of (dt, form, w, g).
pub fn deadband_row(
    cfg: &FixedConfig,
    dt: f64,
    form: FixedForm,
    w: u32,
    g: u32,
) -> Result<DeadbandRow, AppError> {
    let c = cfg.eta(dt) * dt;
    let r = SvfRealisation::new(form, c, w)?;
    let lsb = 2f64.powi(-(w as i32 - 1));
    let (drift_lsb, overflows) = with_fix!(w - 1 + g, measure_drift(&r, lsb))?;
    Ok(DeadbandRow {
        dt,
        form,
        w,
        guard_bits: g,
        default_guard_bits: cfg.default_guard(dt),
        drift_lsb,
        overflows,
    })
}

// ---------------------------------------------------------------------------------------------
// RLS tracking after a parameter jump
// ---------------------------------------------------------------------------------------------

/// One row of `fixed_tracking.csv`: how fast the RLS of `form` follows a parameter jump in
/// `Fix<W − 1 + g>` (g = ⌈log₂(1/λT)⌉ guard bits for θ̂ and P), against the forgetting rate it
/// should realise.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrackingRow {
    /// T, s.
    pub dt: f64,
    /// `delta` (hybrid δ RLS, `ExpForgetting::rate(λ)`) or `shift` (shift RLS with λ_z rounded to
    /// W bits).
    pub form: FixedForm,
    /// Word length of data and λ_z, bits.
    pub w: u32,
    /// Guard bits of θ̂ and P.
    pub guard_bits: u32,
    /// λ, 1/s.
    pub lambda: f64,
    /// The rate the stored constants realise, 1/s: shift (1 − round_W(λ_z))/T; δ ρ̂/(T(1 + ρ̂))
    /// with ρ̂ = λT/(1 − λT) rounded to the scalar's 2^−(W−1+g).
    pub lambda_predicted: f64,
    /// The rate measured from the decay of |θ̂ − θ| over 1/(λT) samples after the jump, 1/s.
    pub lambda_measured: f64,
    /// The same measured in f64 with the unrounded constants (the method's own rate), 1/s.
    pub lambda_f64: f64,
    /// Saturations of the fixed-point arithmetic.
    pub overflows: u64,
}

/// θ̂ error decay of the scalar RLS y(k) = θ·1 after θ jumps 0.25 → 0.5 at k = 0, started in
/// steady state (θ̂ = 0.25, P the fixed point of the update): −ln(e(m)/e(0))/(m·T), m = 1/(λT).
/// Errors of the estimator are returned as they are.
fn tracking_rate<T: Real>(
    form: FixedForm,
    dt: f64,
    lambda: f64,
    lambda_z: f64,
    lsb: f64,
) -> Result<f64, AppError> {
    use fdi_estimators::{DeltaRls, ExpForgetting, RlsConfig, ShiftRls};
    use fdi_traits::{Estimator, PMat, PVec, Regression};
    use nalgebra::U1;
    let m = (1.0 / (lambda * dt)).round() as usize;
    let (theta0, theta1) = (0.25, 0.5);
    let y = if lsb > 0.0 {
        T::lit((theta1 / lsb).round() * lsb)
    } else {
        T::lit(theta1)
    };
    // Steady state of φ = 1: shift P = 1 − λz; δ P_δ = P_shift/(T·λz) (SPEC 4.2, Γ = 1).
    let p_shift = 1.0 - lambda_z;
    fn run<T: Real, E: Estimator<T = T, Np = U1>>(
        est: &mut E,
        m: usize,
        y: T,
        dt: f64,
        jump: (f64, f64),
    ) -> Result<f64, AppError> {
        let phi = PVec::<T, U1>::from_element(T::one());
        for k in 0..m as u64 {
            est.update(&Regression { k, phi, y })?;
        }
        let e = (jump.1 - est.theta()[0].to_f64()).abs();
        Ok(-(e / (jump.1 - jump.0)).ln() / (m as f64 * dt))
    }
    match form {
        FixedForm::Shift => {
            let mut cfg = RlsConfig::new(T::lit(dt), PMat::<T, U1>::from_element(T::lit(p_shift)));
            cfg.theta0 = PVec::<T, U1>::from_element(T::lit(theta0));
            let mut est = ShiftRls::new(cfg, ExpForgetting::factor(lambda_z))?;
            run(&mut est, m, y, dt, (theta0, theta1))
        }
        _ => {
            let mut cfg = RlsConfig::new(
                T::lit(dt),
                PMat::<T, U1>::from_element(T::lit(p_shift / (dt * lambda_z))),
            );
            cfg.theta0 = PVec::<T, U1>::from_element(T::lit(theta0));
            let mut est = DeltaRls::new(cfg, ExpForgetting::rate(lambda))?;
            run(&mut est, m, y, dt, (theta0, theta1))
        }
    }
}

fn tracking_in<T: Real>(
    form: FixedForm,
    dt: f64,
    lambda: f64,
    lambda_z: f64,
    lsb: f64,
) -> (Result<f64, AppError>, u64) {
    let before = overflow_count();
    let r = tracking_rate::<T>(form, dt, lambda, lambda_z, lsb);
    (r, overflow_count() - before)
}

/// The tracking row of (dt, form, w) with ⌈log₂(1/λT)⌉ guard bits.
pub fn tracking_row(
    cfg: &FixedConfig,
    dt: f64,
    form: FixedForm,
    w: u32,
) -> Result<TrackingRow, AppError> {
    let lt = cfg.lambda * dt;
    let g = (1.0 / lt).log2().ceil() as u32;
    let frac = w - 1 + g;
    let lsb = 2f64.powi(-(w as i32 - 1));
    let (lambda_z, predicted) = match form {
        FixedForm::Shift => {
            let lz = exact::round_one_minus_product(cfg.lambda, dt, w)?;
            (lz, (1.0 - lz) / dt)
        }
        _ => {
            // ρ lit into Fix<frac>: to nearest on 2^−frac (ρ·2^frac < 2^53, so f64 does it exactly).
            let scale = 2f64.powi(frac as i32);
            let rho = (lt / (1.0 - lt) * scale).round() / scale;
            (1.0 - lt, rho / (dt * (1.0 + rho)))
        }
    };
    let (measured, overflows) = with_fix!(frac, tracking_in(form, dt, cfg.lambda, lambda_z, lsb))?;
    let (reference, _) = tracking_in::<f64>(form, dt, cfg.lambda, 1.0 - lt, 0.0);
    Ok(TrackingRow {
        dt,
        form,
        w,
        guard_bits: g,
        lambda: cfg.lambda,
        lambda_predicted: predicted,
        lambda_measured: measured?,
        lambda_f64: reference?,
        overflows,
    })
}

// ---------------------------------------------------------------------------------------------
// The study and its outputs
// ---------------------------------------------------------------------------------------------

/// The goals of issue 17 this study checks, as measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Goals {
    /// T of the first goal (the smallest T of the sweep), s.
    pub dt: f64,
    /// Direct-form z in Q31 (W = 32, one Q format): pole error (goal ≥ 0.1 at 10 µs).
    pub direct_q31_pole_error: f64,
    /// ρ-scaled δ in Q31: pole error (goal ≤ 1e-5 at 10 µs).
    pub rho_delta_q31_pole_error: f64,
    /// Largest zero-input drift (data LSBs) of the δ and ρ-scaled δ SVF over every T and W of the
    /// sweep with ⌈log₂(1/ηT)⌉ guard bits (goal ≤ 2).
    pub delta_drift_at_default_guard_lsb: f64,
}

/// `wordlength_fixed.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FixedSummary {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// W range of the sweeps.
    pub w_min: u32,
    /// W range of the sweeps.
    pub w_max: u32,
    /// λ, 1/s.
    pub lambda: f64,
    /// η at each T, 1/s.
    pub eta: Vec<f64>,
    /// The coefficient word-length table.
    pub table: WordlengthTable,
    /// Forgetting-factor rounding at W = 16 and 32.
    pub forgetting_q15_q31: Vec<ForgettingRow>,
    /// The goals as measured.
    pub goals: Goals,
}

/// What [`run`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct FixedReport {
    /// The summary (also in `wordlength_fixed.json`).
    pub summary: FixedSummary,
    /// Coefficient sweep rows.
    pub coefficients: Vec<CoefficientRow>,
    /// Noise rows.
    pub noise: Vec<NoiseRow>,
    /// Drift rows.
    pub deadband: Vec<DeadbandRow>,
    /// Forgetting rows.
    pub forgetting: Vec<ForgettingRow>,
    /// RLS tracking rows.
    pub tracking: Vec<TrackingRow>,
    /// The output directory.
    pub out: PathBuf,
}

impl FixedReport {
    /// A fixed-width terminal table: the coefficient word lengths, the λ rounding and the goals.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let t = &self.summary.table;
        let _ = writeln!(
            s,
            "smallest W (sign included) with worst relative pole error ≤ {:e} from there on:",
            t.tolerance
        );
        let _ = writeln!(
            s,
            "{:>8} | {:>6} {:>8} {:>8} {:>10} | {:>6} {:>6}",
            "T [s]",
            "z",
            "δ",
            format!("δ/2^{}", t.rho_k),
            "δ per-coef",
            "Φ",
            "Φ per"
        );
        let f = |v: Option<u32>| v.map_or("—".to_string(), |v| v.to_string());
        for r in &t.rows {
            let _ = writeln!(
                s,
                "{:>8.0e} | {:>6} {:>8} {:>8} {:>10} | {:>6} {:>6}",
                r.dt,
                f(r.direct_shared),
                f(r.delta_shared),
                f(r.rho_delta_shared),
                f(r.delta_per_coefficient),
                f(r.shift_shared),
                f(r.shift_per_coefficient)
            );
        }
        let _ = writeln!(s, "forgetting factor (λ = {} 1/s):", self.summary.lambda);
        for r in &self.summary.forgetting_q15_q31 {
            if r.form == FixedForm::Shift {
                let _ = writeln!(
                    s,
                    "  T = {:.0e}, Q{}: λ_z stored {:.10}, λ_eff = {:.6}, shift {:+.2} %",
                    r.dt,
                    r.w - 1,
                    r.stored,
                    r.lambda_eff,
                    100.0 * r.relative_shift
                );
            }
        }
        let g = &self.summary.goals;
        let _ = writeln!(
            s,
            "goals at T = {:.0e}: direct Q31 pole error {:.3e} (≥ 0.1), ρδ Q31 {:.3e} (≤ 1e-5); \
             δ drift with ⌈log₂(1/ηT)⌉ guard bits ≤ {:.2} LSB (≤ 2)",
            g.dt,
            g.direct_q31_pole_error,
            g.rho_delta_q31_pole_error,
            g.delta_drift_at_default_guard_lsb
        );
        s
    }
}

fn write_rows(path: &Path, header: &[&str], rows: Vec<Vec<String>>) -> Result<(), AppError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| AppError::io(path, e.into()))?;
    let io = |e: csv::Error| AppError::io(path, e.into());
    w.write_record(header).map_err(io)?;
    for r in rows {
        w.write_record(r).map_err(io)?;
    }
    w.flush().map_err(|e| AppError::io(path, e))?;
    Ok(())
}

/// Header of `fixed_coefficients.csv`.
pub const COEFFICIENTS_HEADER: [&str; 8] = [
    "schema_version",
    "dt_s",
    "realisation",
    "binary_point",
    "rho_k",
    "w",
    "int_bits",
    "pole_error",
];
/// Header of `fixed_noise.csv`.
pub const NOISE_HEADER: [&str; 15] = [
    "schema_version",
    "dt_s",
    "realisation",
    "w",
    "guard_bits",
    "eta_per_s",
    "rho_k",
    "svf_pole_error",
    "noise_gain",
    "predicted_rms_lsb",
    "measured_rms_lsb",
    "ratio",
    "overflows",
    "range_exceeded",
    "note",
];
/// Header of `fixed_deadband.csv`.
pub const DEADBAND_HEADER: [&str; 8] = [
    "schema_version",
    "dt_s",
    "realisation",
    "w",
    "guard_bits",
    "default_guard_bits",
    "drift_lsb",
    "overflows",
];
/// Header of `fixed_tracking.csv`.
pub const TRACKING_HEADER: [&str; 10] = [
    "schema_version",
    "dt_s",
    "realisation",
    "w",
    "guard_bits",
    "lambda_per_s",
    "lambda_predicted_per_s",
    "lambda_measured_per_s",
    "lambda_f64_per_s",
    "overflows",
];
/// Header of `fixed_forgetting.csv`.
pub const FORGETTING_HEADER: [&str; 9] = [
    "schema_version",
    "dt_s",
    "realisation",
    "stored_quantity",
    "w",
    "lambda_per_s",
    "stored",
    "lambda_eff_per_s",
    "relative_shift",
];

fn write_csvs(staged: &Staged, rep: &FixedReport) -> Result<(), AppError> {
    let v = SCHEMA_VERSION.to_string();
    write_rows(
        &staged.path(TRACKING_CSV),
        &TRACKING_HEADER,
        rep.tracking
            .iter()
            .map(|r| {
                vec![
                    v.clone(),
                    num(r.dt),
                    r.form.name().into(),
                    r.w.to_string(),
                    r.guard_bits.to_string(),
                    num(r.lambda),
                    num(r.lambda_predicted),
                    num(r.lambda_measured),
                    num(r.lambda_f64),
                    r.overflows.to_string(),
                ]
            })
            .collect(),
    )?;
    write_rows(
        &staged.path(COEFFICIENTS_CSV),
        &COEFFICIENTS_HEADER,
        rep.coefficients
            .iter()
            .map(|r| {
                vec![
                    v.clone(),
                    num(r.dt),
                    r.form.name().into(),
                    r.binary_point.name().into(),
                    r.rho_k.to_string(),
                    r.w.to_string(),
                    r.int_bits
                        .iter()
                        .map(|i| i.to_string())
                        .collect::<Vec<_>>()
                        .join(";"),
                    num(r.pole_error),
                ]
            })
            .collect(),
    )?;
    write_rows(
        &staged.path(NOISE_CSV),
        &NOISE_HEADER,
        rep.noise
            .iter()
            .map(|r| {
                vec![
                    v.clone(),
                    num(r.dt),
                    r.form.name().into(),
                    r.w.to_string(),
                    r.guard_bits.to_string(),
                    num(r.eta),
                    r.rho_k.to_string(),
                    num(r.pole_error),
                    num(r.noise_gain),
                    num(r.predicted_rms_lsb),
                    num(r.measured_rms_lsb),
                    num(r.ratio),
                    r.overflows.to_string(),
                    r.range_exceeded.to_string(),
                    r.note.clone(),
                ]
            })
            .collect(),
    )?;
    write_rows(
        &staged.path(DEADBAND_CSV),
        &DEADBAND_HEADER,
        rep.deadband
            .iter()
            .map(|r| {
                vec![
                    v.clone(),
                    num(r.dt),
                    r.form.name().into(),
                    r.w.to_string(),
                    r.guard_bits.to_string(),
                    r.default_guard_bits.to_string(),
                    num(r.drift_lsb),
                    r.overflows.to_string(),
                ]
            })
            .collect(),
    )?;
    write_rows(
        &staged.path(FORGETTING_CSV),
        &FORGETTING_HEADER,
        rep.forgetting
            .iter()
            .map(|r| {
                vec![
                    v.clone(),
                    num(r.dt),
                    r.form.name().into(),
                    r.stored_quantity.into(),
                    r.w.to_string(),
                    num(r.lambda),
                    num(r.stored),
                    num(r.lambda_eff),
                    num(r.relative_shift),
                ]
            })
            .collect(),
    )?;
    Ok(())
}

/// The figure: per T, (a) coefficient pole error vs W (shared binary point, per realisation),
/// (b) measured and predicted roundoff rms vs W, (c) zero-input drift vs guard bits (at the
/// largest W of the sweep); log y.
fn write_plot(path: &Path, rep: &FixedReport) -> Result<(), AppError> {
    type S = (String, usize, Vec<f64>, Vec<f64>);
    let mut panels_data: Vec<(String, String, String, Vec<S>)> = Vec::new();
    for &dt in &rep.summary.eta_dts() {
        let mut a: Vec<S> = Vec::new();
        for (ci, (form, point)) in COEFFICIENT_CASES.iter().enumerate() {
            let pts: Vec<&CoefficientRow> = rep
                .coefficients
                .iter()
                .filter(|r| r.dt == dt && r.form == *form && r.binary_point == *point)
                .collect();
            a.push((
                format!("{} {}", form.name(), point.name()),
                ci,
                pts.iter().map(|r| r.w as f64).collect(),
                pts.iter().map(|r| r.pole_error.max(1e-18)).collect(),
            ));
        }
        panels_data.push((
            format!("T = {dt:.0e} s: coefficient pole error"),
            "W (bits)".into(),
            "worst relative pole error".into(),
            a,
        ));
        let mut b: Vec<S> = Vec::new();
        for (fi, form) in FixedForm::ALL.iter().enumerate() {
            let pts: Vec<&NoiseRow> = rep
                .noise
                .iter()
                .filter(|r| r.dt == dt && r.form == *form)
                .collect();
            b.push((
                format!("{} measured", form.name()),
                fi,
                pts.iter().map(|r| r.w as f64).collect(),
                pts.iter().map(|r| r.measured_rms_lsb).collect(),
            ));
            b.push((
                format!("{} predicted", form.name()),
                fi + 4,
                pts.iter().map(|r| r.w as f64).collect(),
                pts.iter().map(|r| r.predicted_rms_lsb).collect(),
            ));
        }
        panels_data.push((
            format!("T = {dt:.0e} s: SVF roundoff rms"),
            "W (bits)".into(),
            "rms (data LSB)".into(),
            b,
        ));
        let mut c: Vec<S> = Vec::new();
        let wmax = rep.summary.w_max;
        for (fi, form) in FixedForm::ALL.iter().enumerate() {
            let pts: Vec<&DeadbandRow> = rep
                .deadband
                .iter()
                .filter(|r| r.dt == dt && r.form == *form && r.w == wmax)
                .collect();
            c.push((
                form.name().into(),
                fi,
                pts.iter().map(|r| r.guard_bits as f64).collect(),
                pts.iter().map(|r| r.drift_lsb.max(1e-3)).collect(),
            ));
        }
        panels_data.push((
            format!("T = {dt:.0e} s: zero-input drift, W = {wmax}"),
            "guard bits".into(),
            "max |output| (data LSB)".into(),
            c,
        ));
    }
    let panels: Vec<Panel<'_>> = panels_data
        .iter()
        .map(|(title, xl, yl, series)| Panel {
            title: title.clone(),
            x_label: xl.clone(),
            y_label: yl.clone(),
            lines: series
                .iter()
                .map(|(label, color, x, y)| Line {
                    label: label.clone(),
                    x,
                    y,
                    color: *color,
                })
                .collect(),
            log_y: true,
            ..Default::default()
        })
        .collect();
    save(path, &panels, 1000, 380)
}

impl FixedSummary {
    fn eta_dts(&self) -> Vec<f64> {
        self.table.rows.iter().map(|r| r.dt).collect()
    }
}

fn progress(quiet: bool, len: u64) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg:>14} [{bar:40}] {pos}/{len} (eta {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb
}

/// Computes every part of the study of `cfg` (no files).
pub fn compute(cfg: &FixedConfig, quiet: bool) -> Result<FixedReport, AppError> {
    cfg.validate()?;
    let pb = progress(quiet, cfg.dts.len() as u64 * 4);
    pb.set_message("coefficients");
    let table = wordlength_table(cfg)?;
    let coefficients = coefficient_rows(cfg)?;
    pb.inc(cfg.dts.len() as u64);
    let forgetting = forgetting_rows(cfg)?;
    let mut noise = Vec::new();
    let mut deadband = Vec::new();
    let mut tracking = Vec::new();
    for &dt in &cfg.dts {
        pb.set_message(format!("T = {dt:.0e}"));
        for form in FixedForm::ALL {
            for w in cfg.ws() {
                if matches!(form, FixedForm::Delta | FixedForm::Shift) {
                    tracking.push(tracking_row(cfg, dt, form, w)?);
                }
                noise.push(noise_row(cfg, dt, form, w, cfg.guard(dt))?);
                for g in 0..=cfg.guard_max {
                    deadband.push(deadband_row(cfg, dt, form, w, g)?);
                }
            }
        }
        pb.inc(3);
    }
    pb.finish_and_clear();
    let model = PaperModel::new(&cfg.scenario)?;
    let dt_goal = cfg.dts.iter().copied().fold(f64::INFINITY, f64::min);
    let q31 = |form| -> Result<f64, AppError> {
        Ok(
            coefficient_pole_error(&model, dt_goal, form, BinaryPoint::Shared, cfg.rho_k, 32)?
                .error,
        )
    };
    let drift = deadband
        .iter()
        .filter(|r| {
            matches!(r.form, FixedForm::Delta | FixedForm::RhoDelta)
                && r.guard_bits == r.default_guard_bits
        })
        .map(|r| r.drift_lsb)
        .fold(0.0, f64::max);
    let summary = FixedSummary {
        schema_version: SCHEMA_VERSION,
        w_min: cfg.w_min,
        w_max: cfg.w_max,
        lambda: cfg.lambda,
        eta: cfg.dts.iter().map(|&dt| cfg.eta(dt)).collect(),
        table,
        forgetting_q15_q31: forgetting
            .iter()
            .filter(|r| r.w == 16 || r.w == 32)
            .cloned()
            .collect(),
        goals: Goals {
            dt: dt_goal,
            direct_q31_pole_error: q31(FixedForm::Direct)?,
            rho_delta_q31_pole_error: q31(FixedForm::RhoDelta)?,
            delta_drift_at_default_guard_lsb: drift,
        },
    };
    Ok(FixedReport {
        summary,
        coefficients,
        noise,
        deadband,
        forgetting,
        tracking,
        out: PathBuf::new(),
    })
}

/// Runs the study and writes its files into `out` atomically ([`Staged`]): `wordlength_fixed.json`,
/// the five CSV files and the figure.
pub fn run(
    cfg: &FixedConfig,
    out: &Path,
    quiet: bool,
    force: bool,
) -> Result<FixedReport, AppError> {
    cfg.validate()?;
    let staged = Staged::new(out, force)?;
    let mut rep = compute(cfg, quiet)?;
    staged.write_json(JSON_NAME, &rep.summary)?;
    write_csvs(&staged, &rep)?;
    write_plot(&staged.path(&file_name(PLOT_STEM)), &rep)?;
    rep.out = staged.commit()?;
    Ok(rep)
}
