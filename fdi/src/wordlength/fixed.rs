//! The fixed-point word-length study (`fdi wordlength --fixed`, issue 17 item 2): how many bits the
//! δ, ρ-scaled δ, state-space shift and direct-form z realisations need, swept over the total word
//! length W (sign included, default 12…40) at T ∈ {1, 0.1, 0.01} ms.
//!
//! The measurements, each with its theory (docs/numerics.md, "Fixed-point word length"):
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
//!
//! (The bit-true SVF roundoff and zero-input sweeps need the fixed-point scalar of issue 17 item 1
//! and follow in the next commit.)

use serde::Serialize;

use fdi_traits::FdiError;

use super::PaperModel;
use super::exact::{self, BinaryPoint, FixedFormat, FixedPoleError, PolyForm};
use crate::error::AppError;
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
/// Cap on the terms of a noise-gain sum (the impulse response decays like (1 − ηT)^m).
pub const MAX_GAIN_TERMS: usize = 10_000_000;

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
    /// Samples of each noise run (after a transient of 20/(ηT) samples).
    pub noise_samples: usize,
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
            noise_samples: 1 << 14,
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
        if !(256..=1 << 24).contains(&self.noise_samples) {
            return bad(
                "noise_samples",
                format!("must lie in 256..=2^24, got {}", self.noise_samples),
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
    /// `shift` (stores λ_z = 1 − λT in Q0.(W−1)) or `delta` (stores λ, fewest integer bits).
    pub form: FixedForm,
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
                w,
                lambda: cfg.lambda,
                stored: l,
                lambda_eff: l,
                relative_shift: l / cfg.lambda - 1.0,
            });
        }
    }
    Ok(rows)
}
