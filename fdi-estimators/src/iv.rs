//! Recursive instrumental variables with instruments from the known excitation (two-stage,
//! closed-loop IV) or from an auxiliary model (IVSVF, open loop), and the shared "IV-RLS" kernel
//! of [`crate::Els`] and [`Iv`].
//!
//! # Why
//! With measurement noise on y, the regressor φ(k) of a state-variable-filter structure holds
//! filtered past noise and the equation error is coloured, so least squares is biased; in closed
//! loop the noise also reaches the input through the controller. Instruments ζ(k) correlated with
//! φ(k) but not with the noise give a consistent estimate: θ̂ solves Σ ζ(φᵀθ − y) = 0.
//!
//! # Instruments from the excitation (two stages, per sample k)
//! 1. a bank of `filters` filters of the excitation w ([`InstrumentBank`], `crate::instruments`):
//!    cascaded equal-rate low-passes 1/(1 + δ/p)^i, or the orthonormal Laguerre functions of pole
//!    p (both δ realisations, 0 < pT < 1; the same span, very different conditioning), z(k)
//!    holding w up to k − 1. w is set by the experimenter, independent of the noise;
//! 2. the projection of φ on z, Γ̂ (filters × n), by recursive least squares with the estimator's
//!    own forgetting (P_z(0) = `pz0`·I): ζ(k) = Γ̂ᵀ z(k) — the part of φ(k) the excitation
//!    explains, i.e. an estimate of the noise-free regressor (two-stage least squares). With
//!    `instrument_lag` = L = 0 the Γ̂ of sample k − 1 is used; with L > 0 a snapshot taken every L
//!    samples and used from the next snapshot on, so L … 2L samples old (below);
//! 3. the IV update of (θ̂, P) with ζ(k) (the kernel below), then Γ̂ is updated with (z(k), φ(k))
//!    and the bank is advanced with w(k) — also when the IV update was skipped.
//!
//! **Why a lag.** Γ̂(k − 1) is a least-squares fit of the noisy φ(j), j < k; its error is a
//! weighted sum of the regressor noise φ̃(j) of the recent past, which is correlated with the
//! equation error e(k) (coloured: e = A(δ)/E(δ)·n, and in closed loop the noise also moves u).
//! So ζ(k) = Γ̂(k − 1)ᵀz(k) has a small component correlated with e(k), and Σ ζ e ≠ 0 in finite
//! samples: the many-instruments bias of two-stage least squares, of order (filters/N) × the
//! least-squares bias and growing with the number of filters (measured on the MLV study: 6, 10, 16
//! filters give a1 biases of +2.5, +2.7, +3.3 %). A projection that is at least L samples old,
//! with L longer than the correlation time of φ̃ and e, is (nearly) independent of e(k) — the
//! split-sample remedy of econometrics — and then more filters help instead of hurting. The
//! consistency condition is the usual one: E[z(k) e(k)] = 0 (w independent of the noise) and
//! E[ζ φᵀ] non-singular (w excites the closed loop persistently, of order ≥ n).
//!
//! **Warm-up.** Both sources start with `warmup` least-squares updates (ζ = φ); at the first
//! instrumental update P ← [`WARMUP_DISCOUNT`]·P, once, so the warm-up's biased information
//! weighs little.
//!
//! # Instruments from an auxiliary model ([`InstrumentSource::Auxiliary`])
//! When no excitation is known, the instruments can come from the model itself: fdi's SVF
//! structures regress the raw measured y(k) = φ(k)ᵀθ + e(k) with φ(k) built from filter states
//! holding data up to k − 1, so the noise-free output of the model θ̂ driven by u is
//! x̂(k) = φ_x(k)ᵀθ̂ with φ_x the same regressor built from a second filter state driven by
//! (u, x̂) (`ModelStructure::auxiliary_regress`; the detector keeps that state). The instrument is
//! ζ(k) = φ_x(k): the structure's regressor with the noise replaced by the simulation — IV with
//! the structure's fixed SVF prefilter E(δ) (Young and Garnier's IVSVF, SRIVC with a *fixed*
//! prefilter; SRIVC's iterated prefilter 1/Â(δ) is not done, so the estimate is consistent but
//! not of minimum variance). Per sample k (the detector protocol of
//! [`Estimator::uses_auxiliary_model`]):
//! 1. during the least-squares warm-up ([`Estimator::auxiliary_theta`] = `None`) the detector
//!    copies the measured filter state into the auxiliary one; at its end the auxiliary model
//!    starts from that state with the warm-up's θ̂;
//! 2. afterwards it simulates with a snapshot of θ̂ taken every `instrument_lag` = L samples and
//!    used from the next snapshot on (L … 2L samples old; L = 0: θ̂(k − 1)), so ζ(k) does not
//!    depend on the recent noise e(k) is correlated with;
//! 3. the IV update with ζ(k) (the kernel below).
//!
//! Consistency needs u independent of the noise: **open loop**. In closed loop u carries fed-back
//! noise, the simulated x̂ inherits it, and ζ is correlated with e — there the excitation's
//! instruments are the consistent choice.
//!
//! **Divergence guard** (scale-free, bounded): the simulated sample is refused when x̂(k) or φ_x(k)
//! is not finite or |x̂(k)| > [`AUX_BOUND`]·RMS(y), RMS(y) the root of a running mean square of the
//! measured target (cumulative mean over the first [`AUX_MEMORY`] samples, then exponentially
//! weighted with that memory). Then sample k is a least-squares update (ζ = φ), counted in
//! `GuardCounters::auxiliary_restarts`, and `auxiliary_theta` returns `None` for the next
//! sample, at which the detector restarts the auxiliary state from the measured one (a
//! least-squares update again). Nothing non-finite reaches θ̂, P or a filter state (the structure
//! holds its auxiliary state on a non-finite x̂).
//!
//! # The kernel (delta form c = T, w = Γ, f = 1/(1 − λT); shift form c = 1, w = f⁻¹ = λz)
//! ```text
//! ε   = y − φᵀθ̂
//! g   = Pζ,   h = Pᵀφ,   den = w + c·φᵀPζ
//! θ̂  ← θ̂ + (c/den)·ε·g
//! P   ← f·(P − (c/den)·g·hᵀ)
//! ```
//! With ζ = φ this is SPEC 4.1's hybrid delta RLS with exponential forgetting at rate λ (and SPEC
//! 4.2's shift RLS, P_shift = (T·λz/Γ)·P_delta), so both forms give the same θ̂ sequence. The IV
//! P is not symmetric; [`Estimator::covariance`] returns its symmetric part. With ζ ≠ φ, den can
//! fall to or below 0 (weak instruments against much noise, φᵀPζ < 0), where the recursion flips
//! sign and diverges: an update with den ≤ w/2 is **skipped** (θ̂ and P unchanged, the a-priori
//! residual still reported) and counted in `GuardCounters::bound_activations`. A non-finite
//! candidate is refused with an error (θ̂, P untouched). Nothing allocates per update: every
//! buffer is sized in `new`.

use alloc::borrow::Cow;
use alloc::format;
use alloc::vec;
use alloc::vec::Vec;
use core::marker::PhantomData;

use fdi_traits::{
    Estimator, FdiError, GuardCounters, Innovation, PMat, PVec, ParamAlloc, Real, Regression,
};
use nalgebra::{DefaultAllocator, Dim};

use crate::form::RlsForm;
use crate::instruments::Bank;
pub use crate::instruments::InstrumentBank;

/// Factor on P at the end of the RLS warm-up (module docs).
pub const WARMUP_DISCOUNT: f64 = 100.0;

/// Largest instrument bank accepted.
pub const MAX_FILTERS: usize = 32;

/// The IV-RLS kernel on n parameters (module docs), sizes fixed at construction.
#[derive(Clone, Debug)]
pub(crate) struct Kernel<T: Real> {
    n: usize,
    c: T,
    pub(crate) w: T,
    f: T,
    pub(crate) theta: Vec<T>,
    /// P, column-major n × n.
    pub(crate) p: Vec<T>,
    pn: Vec<T>,
    p0: Vec<T>,
    g: Vec<T>,
    h: Vec<T>,
}

/// Common settings of the kernel, in the delta form's numbers.
#[derive(Clone, Copy, Debug)]
pub(crate) struct KernelSettings {
    pub dt: f64,
    pub gamma: f64,
    pub lambda: f64,
}

impl KernelSettings {
    pub(crate) fn check(&self) -> Result<(), FdiError> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("must be finite and > 0, got {}", self.dt),
            ));
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0) {
            return Err(FdiError::invalid(
                "gamma",
                format!("Γ must be finite and > 0, got {}", self.gamma),
            ));
        }
        if !(self.lambda.is_finite() && self.lambda >= 0.0 && self.lambda * self.dt < 1.0) {
            return Err(FdiError::invalid(
                "lambda",
                format!(
                    "the forgetting rate λ must satisfy 0 ≤ λ·dt < 1 (s⁻¹), got λ = {} at dt = {}",
                    self.lambda, self.dt
                ),
            ));
        }
        Ok(())
    }
}

impl<T: Real> Kernel<T> {
    /// `p0_delta`: P(0) of the delta form, column-major n × n (the shift form rescales it).
    pub(crate) fn new<F: RlsForm>(s: KernelSettings, p0_delta: &[f64]) -> Result<Self, FdiError> {
        s.check()?;
        let n2 = p0_delta.len();
        let n = n2.isqrt();
        if n * n != n2 || n == 0 {
            return Err(FdiError::DimensionMismatch {
                what: "P(0)",
                expected: n * n,
                found: n2,
            });
        }
        if let Some(x) = p0_delta.iter().find(|x| !x.is_finite()) {
            return Err(FdiError::invalid(
                "p0",
                format!("P(0) must be finite, got {x}"),
            ));
        }
        let lz = 1.0 - s.lambda * s.dt;
        let (c, w, f, scale) = if F::IS_DELTA {
            (s.dt, s.gamma, 1.0 / lz, 1.0)
        } else {
            (1.0, lz, 1.0 / lz, s.dt * lz / s.gamma)
        };
        let p0: Vec<T> = p0_delta.iter().map(|x| T::lit(x * scale)).collect();
        Ok(Kernel {
            n,
            c: T::lit(c),
            w: T::lit(w),
            f: T::lit(f),
            theta: vec![T::zero(); n],
            p: p0.clone(),
            pn: p0.clone(),
            p0,
            g: vec![T::zero(); n],
            h: vec![T::zero(); n],
        })
    }

    /// One update with regressor `phi`, instruments `zeta` and target `y` (module docs); returns
    /// (ε, den). Refuses a non-finite input or result with the state untouched; returns den = NaN
    /// (and changes nothing) when den ≤ w/2, which only an IV update can reach (module docs).
    pub(crate) fn update(
        &mut self,
        k: u64,
        phi: &[T],
        zeta: &[T],
        y: T,
    ) -> Result<(T, T), FdiError> {
        let n = self.n;
        debug_assert!(phi.len() == n && zeta.len() == n);
        if !(y.is_finite() && phi.iter().chain(zeta).all(|x| x.is_finite())) {
            return Err(FdiError::NonFinite {
                what: "regression (φ, ζ, y)",
                step: k,
            });
        }
        let mut eps = y;
        for (t, x) in self.theta.iter().zip(phi) {
            eps -= *t * *x;
        }
        // g = Pζ, h = Pᵀφ (P column-major: column j is p[j n .. (j + 1) n]).
        self.g.iter_mut().for_each(|x| *x = T::zero());
        for j in 0..n {
            let col = &self.p[j * n..(j + 1) * n];
            let zj = zeta[j];
            let mut hj = T::zero();
            for i in 0..n {
                self.g[i] += col[i] * zj;
                hj += col[i] * phi[i];
            }
            self.h[j] = hj;
        }
        let mut s = T::zero();
        for (a, b) in phi.iter().zip(&self.g) {
            s += *a * *b;
        }
        let den = self.w + self.c * s;
        if !den.is_finite() {
            return Err(FdiError::NonFinite {
                what: "IV update denominator",
                step: k,
            });
        }
        if den <= self.w * T::lit(0.5) {
            // φ and ζ point apart in the metric P (weak instruments against much noise): the
            // recursion would flip sign or blow up. Skip the sample (counted by the caller).
            return Ok((eps, T::lit(f64::NAN)));
        }
        let kp = self.c / den;
        let mut ok = true;
        for j in 0..n {
            let hj = kp * self.h[j];
            for i in 0..n {
                let x = self.f * (self.p[j * n + i] - self.g[i] * hj);
                ok &= x.is_finite();
                self.pn[j * n + i] = x;
            }
        }
        let ke = kp * eps;
        ok &= self.g.iter().all(|g| (*g * ke).is_finite());
        if !ok {
            return Err(FdiError::NonFinite {
                what: "IV covariance update",
                step: k,
            });
        }
        for (t, g) in self.theta.iter_mut().zip(&self.g) {
            *t += *g * ke;
        }
        core::mem::swap(&mut self.p, &mut self.pn);
        Ok((eps, den))
    }

    pub(crate) fn reset(&mut self) {
        self.theta.iter_mut().for_each(|x| *x = T::zero());
        self.p.copy_from_slice(&self.p0);
    }

    /// P ← s·P, θ̂ kept (the start of the IV phase after an RLS warm-up).
    pub(crate) fn scale_covariance(&mut self, s: T) {
        self.p.iter_mut().for_each(|x| *x *= s);
    }

    /// Writes the leading m × m block's symmetric part into `out` (column-major m × m).
    pub(crate) fn sym_block(&self, m: usize, out: &mut [T]) {
        let n = self.n;
        let half = T::lit(0.5);
        for j in 0..m {
            for i in 0..m {
                out[j * m + i] = half * (self.p[j * n + i] + self.p[i * n + j]);
            }
        }
    }
}

/// Configuration of [`Iv`] (delta-form numbers; the shift form maps them, SPEC 4.2).
#[derive(Clone, Debug, PartialEq)]
pub struct IvConfig {
    /// Sampling period T, s.
    pub dt: f64,
    /// Γ > 0 of the delta form.
    pub gamma: f64,
    /// Forgetting rate λ, s⁻¹ (0 ≤ λT < 1; 0: none — the consistent choice for a bias study).
    pub lambda: f64,
    /// P(0), column-major n × n, delta form (e.g. the structure's SPEC 3.5 P(0)).
    pub p0: Vec<f64>,
    /// Which filter bank ([`InstrumentBank`]).
    pub bank: InstrumentBank,
    /// Number of excitation filters (≥ n, ≤ [`MAX_FILTERS`]).
    pub filters: usize,
    /// Their rate p, 1/s (0 < p·T < 1; about the plant's bandwidth): the low-passes' rate, or the
    /// Laguerre pole.
    pub filter_rate: f64,
    /// P_z(0) = pz0·I of the projection's least squares (> 0; large: little prior).
    pub pz0: f64,
    /// Updates with ζ = φ (plain RLS) before the instruments are used.
    pub warmup: u64,
    /// Instrument lag L in samples (0: none): ζ(k) uses a snapshot of Γ̂ (excitation) or of the
    /// auxiliary model's θ̂ (auxiliary) that is L … 2L samples old (taken every L samples), so the
    /// instruments do not depend on the recent noise the equation error e(k) is correlated with
    /// (module docs). Needs `warmup` ≥ 2L.
    pub instrument_lag: u64,
    /// Where the instruments come from ([`InstrumentSource`]; default: the excitation).
    pub instruments: InstrumentSource,
}

/// Where [`Iv`] takes its instruments from (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InstrumentSource {
    /// Filters of the known excitation w(k), projected on φ (two-stage IV): consistent in closed
    /// loop. Needs the excitation ([`Estimator::uses_excitation`]).
    #[default]
    Excitation,
    /// The regressor of an auxiliary model — the structure's own model with a lagged θ̂,
    /// simulated from the input alone (`ModelStructure::auxiliary_regress`; IV with the
    /// structure's fixed SVF prefilter). Needs no excitation; consistent in open loop only.
    Auxiliary,
}

/// Bound of the auxiliary model's divergence guard: a simulated output with
/// |x̂(k)| > `AUX_BOUND`·RMS(y) restarts the auxiliary model (module docs).
pub const AUX_BOUND: f64 = 100.0;

/// Memory, in samples, of the running mean square of y the divergence guard compares with (a
/// cumulative mean for the first `AUX_MEMORY` samples, then exponentially weighted).
pub const AUX_MEMORY: u64 = 65_536;

/// What one update uses as instruments.
enum Instr<'a, T: Real, Np: Dim>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// ζ = φ (least squares).
    None,
    /// The excitation w(k).
    Excitation(T),
    /// The auxiliary model's sample k (φ_x, x̂).
    Auxiliary(&'a Regression<T, Np>),
}

/// Recursive instrumental variables, instruments from the known excitation or from an auxiliary
/// model (module docs).
#[derive(Clone, Debug)]
pub struct Iv<T: Real, Np: Dim, F: RlsForm>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    kernel: Kernel<T>,
    theta: PVec<T, Np>,
    cov: PMat<T, Np>,
    phi: Vec<T>,
    zeta: Vec<T>,
    /// Filter bank (nz outputs z).
    bank: Bank<T>,
    /// Projection Γ̂, column-major nz × n.
    gam: Vec<T>,
    /// With a lag: the snapshot of Γ̂ the instruments use, and the next one (module docs).
    gam_used: Vec<T>,
    gam_next: Vec<T>,
    /// Instrument lag in samples (0: Γ̂(k − 1) itself).
    lag: u64,
    /// Samples the projection has taken.
    projected: u64,
    /// P_z, column-major nz × nz, its candidate buffer and its initial value.
    pz: Vec<T>,
    pz0: T,
    gz: Vec<T>,
    fz: T,
    warmup: u64,
    updates: u64,
    /// The instruments' phase has begun (the warm-up's P discount is applied once).
    iv_started: bool,
    source: InstrumentSource,
    /// Auxiliary model: the θ̂ snapshot it simulates with, and the next one (module docs).
    aux_used: PVec<T, Np>,
    aux_next: PVec<T, Np>,
    /// Auxiliary-model samples taken in the instruments' phase (for the snapshots).
    aux_samples: u64,
    /// A divergence was found: the detector restarts the auxiliary model at the next sample.
    aux_restart: bool,
    /// Running mean square of the finite targets y and how many went into it.
    ms_y: T,
    n_y: u64,
    counters: GuardCounters,
    _form: PhantomData<F>,
}

impl<T: Real, Np: Dim, F: RlsForm> Iv<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Validates `cfg` (errors name the field) and sizes every buffer; `np` is the parameter
    /// dimension (P(0) must be np × np).
    pub fn new(cfg: &IvConfig, np: Np) -> Result<Self, FdiError> {
        let kernel = Kernel::new::<F>(
            KernelSettings {
                dt: cfg.dt,
                gamma: cfg.gamma,
                lambda: cfg.lambda,
            },
            &cfg.p0,
        )?;
        let n = kernel.n;
        if n != np.value() {
            return Err(FdiError::DimensionMismatch {
                what: "IV P(0)",
                expected: np.value() * np.value(),
                found: cfg.p0.len(),
            });
        }
        if !(n..=MAX_FILTERS).contains(&cfg.filters) {
            return Err(FdiError::invalid(
                "filters",
                format!(
                    "the excitation bank needs between n = {n} (the parameter count) and {MAX_FILTERS} filters, got {}",
                    cfg.filters
                ),
            ));
        }
        let pt = cfg.filter_rate * cfg.dt;
        if !(pt.is_finite() && pt > 0.0 && pt < 1.0) {
            return Err(FdiError::invalid(
                "filter_rate",
                format!(
                    "the filters' rate p must satisfy 0 < p·dt < 1, got p = {} at dt = {}",
                    cfg.filter_rate, cfg.dt
                ),
            ));
        }
        if !(cfg.pz0.is_finite() && cfg.pz0 > 0.0) {
            return Err(FdiError::invalid(
                "pz0",
                format!("must be finite and > 0, got {}", cfg.pz0),
            ));
        }
        if cfg.instrument_lag > 0 && cfg.warmup < 2 * cfg.instrument_lag {
            return Err(FdiError::invalid(
                "instrument_lag",
                format!(
                    "the first snapshot of the instruments' projection is ready after 2 lags: needs warmup ≥ 2·instrument_lag, got warmup = {} and instrument_lag = {} samples",
                    cfg.warmup, cfg.instrument_lag
                ),
            ));
        }
        if cfg.instruments == InstrumentSource::Auxiliary && cfg.warmup == 0 {
            return Err(FdiError::invalid(
                "warmup",
                "the auxiliary model first simulates with the warm-up's least-squares estimate: needs warmup ≥ 1 sample with instruments = auxiliary",
            ));
        }
        let nz = cfg.filters;
        let mut pz = vec![T::zero(); nz * nz];
        for i in 0..nz {
            pz[i * nz + i] = T::lit(cfg.pz0);
        }
        let mut iv = Iv {
            theta: PVec::<T, Np>::zeros_generic(np, nalgebra::U1),
            cov: PMat::<T, Np>::zeros_generic(np, np),
            phi: vec![T::zero(); n],
            zeta: vec![T::zero(); n],
            bank: Bank::new(cfg.bank, nz, cfg.filter_rate, cfg.dt),
            gam: vec![T::zero(); nz * n],
            gam_used: vec![T::zero(); nz * n],
            gam_next: vec![T::zero(); nz * n],
            lag: cfg.instrument_lag,
            projected: 0,
            pz,
            pz0: T::lit(cfg.pz0),
            gz: vec![T::zero(); nz],
            fz: T::lit(1.0 / (1.0 - cfg.lambda * cfg.dt)),
            warmup: cfg.warmup,
            updates: 0,
            iv_started: false,
            source: cfg.instruments,
            aux_used: PVec::<T, Np>::zeros_generic(np, nalgebra::U1),
            aux_next: PVec::<T, Np>::zeros_generic(np, nalgebra::U1),
            aux_samples: 0,
            aux_restart: false,
            ms_y: T::zero(),
            n_y: 0,
            counters: GuardCounters::default(),
            kernel,
            _form: PhantomData,
        };
        iv.publish();
        Ok(iv)
    }

    fn publish(&mut self) {
        for (o, t) in self.theta.iter_mut().zip(&self.kernel.theta) {
            *o = *t;
        }
        let n = self.kernel.n;
        self.kernel.sym_block(n, self.cov.as_mut_slice());
    }

    /// Whether the auxiliary model's sample `a` has diverged (module docs): a non-finite entry, or
    /// |x̂| > [`AUX_BOUND`]·RMS(y).
    fn diverged(&self, a: &Regression<T, Np>) -> bool {
        let bound = T::lit(AUX_BOUND * AUX_BOUND) * self.ms_y;
        !(a.y.is_finite() && a.phi.iter().all(|x| x.is_finite())) || a.y * a.y > bound
    }

    /// One update: the instruments of `instr` (module docs), the kernel, then the excitation's
    /// projection and bank, or the auxiliary model's snapshots.
    fn step(
        &mut self,
        reg: &Regression<T, Np>,
        instr: Instr<'_, T, Np>,
    ) -> Result<Innovation<T>, FdiError> {
        let n = self.kernel.n;
        let nz = self.bank.len();
        for (o, x) in self.phi.iter_mut().zip(reg.phi.iter()) {
            *o = *x;
        }
        if !(reg.y.is_finite() && self.phi.iter().all(|x| x.is_finite())) {
            self.counters.rejected_non_finite += 1;
            return Err(FdiError::NonFinite {
                what: "regression (φ, y)",
                step: reg.k,
            });
        }
        let (w, aux) = match instr {
            Instr::None => (None, None),
            Instr::Excitation(w) => (Some(w), None),
            Instr::Auxiliary(a) => (None, Some(a)),
        };
        if w.is_some_and(|w| !w.is_finite()) {
            self.counters.rejected_non_finite += 1;
            return Err(FdiError::NonFinite {
                what: "excitation w",
                step: reg.k,
            });
        }
        if self.source == InstrumentSource::Auxiliary {
            // The divergence guard's scale: a running mean square of the measured target.
            self.n_y = (self.n_y + 1).min(AUX_MEMORY);
            self.ms_y += (reg.y * reg.y - self.ms_y) / T::lit(self.n_y as f64);
        }
        let in_iv = self.updates >= self.warmup;
        let mut use_iv = in_iv && (w.is_some() || aux.is_some());
        if let Some(a) = aux.filter(|_| use_iv)
            && self.diverged(a)
        {
            // Restart the auxiliary model (the detector copies the measured filter state at the
            // next sample); this sample is a least-squares update.
            self.counters.auxiliary_restarts += 1;
            self.aux_restart = true;
            use_iv = false;
        }
        if w.is_none() && aux.is_none() {
            // The detector restarted the auxiliary model at this sample (or there is none).
            self.aux_restart = false;
        }
        if use_iv && !self.iv_started {
            self.iv_started = true;
            if self.warmup > 0 {
                // The warm-up's least-squares information is biased: discount it (module docs).
                self.kernel.scale_covariance(T::lit(WARMUP_DISCOUNT));
            }
        }
        match aux {
            Some(a) if use_iv => {
                for (z, x) in self.zeta.iter_mut().zip(a.phi.iter()) {
                    *z = *x;
                }
            }
            _ if use_iv => {
                // Lagged instruments use the snapshot of Γ̂ taken `lag`…2·`lag` samples ago.
                let gam = if self.lag > 0 {
                    &self.gam_used
                } else {
                    &self.gam
                };
                for j in 0..n {
                    let col = &gam[j * nz..(j + 1) * nz];
                    self.zeta[j] = col
                        .iter()
                        .zip(self.bank.outputs())
                        .fold(T::zero(), |a, (g, z)| a + *g * *z);
                }
            }
            _ => self.zeta.copy_from_slice(&self.phi),
        }
        let (eps, den) = match self.kernel.update(reg.k, &self.phi, &self.zeta, reg.y) {
            Ok((eps, den)) if !den.is_finite() => {
                // Skipped θ̂/P update; the instruments' projection and bank still take sample k.
                self.counters.bound_activations += 1;
                (eps, self.kernel.w)
            }
            Ok(x) => {
                self.updates += 1;
                self.counters.updates += 1;
                self.publish();
                if self.source == InstrumentSource::Auxiliary && self.updates == self.warmup {
                    // End of the warm-up: the auxiliary model starts from its estimate.
                    self.aux_used.copy_from(&self.theta);
                    self.aux_next.copy_from(&self.theta);
                }
                x
            }
            Err(e) => {
                if matches!(e, FdiError::NonFinite { .. }) {
                    self.counters.rejected_non_finite += 1;
                }
                return Err(e);
            }
        };
        if aux.is_some() && in_iv {
            self.aux_samples += 1;
            if self.lag > 0 && self.aux_samples.is_multiple_of(self.lag) {
                // Snapshots: the θ̂ in use is `lag`…2·`lag` samples old (module docs).
                core::mem::swap(&mut self.aux_used, &mut self.aux_next);
                self.aux_next.copy_from(&self.theta);
            }
        }
        if let Some(w) = w {
            let z = self.bank.outputs();
            // Projection: Γ̂ ← Γ̂ + g_z (φ − Γ̂ᵀz)ᵀ, g_z = P_z z/(1 + zᵀP_z z), P_z ← f(P_z − g_z zᵀP_z).
            for i in 0..nz {
                let mut a = T::zero();
                for j in 0..nz {
                    a += self.pz[j * nz + i] * z[j];
                }
                self.gz[i] = a;
            }
            let s = z
                .iter()
                .zip(&self.gz)
                .fold(T::zero(), |a, (z, g)| a + *z * *g);
            let d = T::one() + s;
            for j in 0..nz {
                for i in 0..nz {
                    let x = self.fz * (self.pz[j * nz + i] - self.gz[i] * self.gz[j] / d);
                    self.pz[j * nz + i] = x;
                }
            }
            for j in 0..n {
                let col = &mut self.gam[j * nz..(j + 1) * nz];
                let pred = col.iter().zip(z).fold(T::zero(), |a, (g, z)| a + *g * *z);
                let r = (self.phi[j] - pred) / d;
                for (g, gz) in col.iter_mut().zip(&self.gz) {
                    *g += *gz * r;
                }
            }
            if !self.pz.iter().chain(&self.gam).all(|x| x.is_finite()) {
                return Err(FdiError::NonFinite {
                    what: "IV instrument projection",
                    step: reg.k,
                });
            }
            self.bank.advance(w);
            if !self.bank.is_finite() {
                return Err(FdiError::NonFinite {
                    what: "IV instrument bank",
                    step: reg.k,
                });
            }
            self.projected += 1;
            if self.lag > 0 && self.projected.is_multiple_of(self.lag) {
                // Snapshots: the one in use is at least `lag` samples old (module docs).
                core::mem::swap(&mut self.gam_used, &mut self.gam_next);
                self.gam_next.copy_from_slice(&self.gam);
            }
        }
        Ok(Innovation {
            k: reg.k,
            error: eps,
            scale: den,
        })
    }
}

impl<T: Real, Np: Dim, F: RlsForm> Estimator for Iv<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
    PVec<T, Np>: Send,
{
    type T = T;
    type Np = Np;

    /// Without instruments: the RLS update (ζ = φ); with auxiliary instruments also the sample
    /// at which the detector restarted the auxiliary model.
    fn update(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, FdiError> {
        self.step(reg, Instr::None)
    }

    fn theta(&self) -> &PVec<T, Np> {
        &self.theta
    }

    /// The symmetric part of the IV recursion's P (= P for ζ = φ).
    fn covariance(&self) -> Cow<'_, PMat<T, Np>> {
        Cow::Borrowed(&self.cov)
    }

    fn reset(&mut self) {
        self.kernel.reset();
        self.bank.reset();
        self.gam
            .iter_mut()
            .chain(self.gam_used.iter_mut())
            .chain(self.gam_next.iter_mut())
            .for_each(|x| *x = T::zero());
        self.projected = 0;
        let nz = self.bank.len();
        self.pz.iter_mut().for_each(|x| *x = T::zero());
        for i in 0..nz {
            self.pz[i * nz + i] = self.pz0;
        }
        self.updates = 0;
        self.iv_started = false;
        self.aux_used.fill(T::zero());
        self.aux_next.fill(T::zero());
        self.aux_samples = 0;
        self.aux_restart = false;
        self.ms_y = T::zero();
        self.n_y = 0;
        self.counters = GuardCounters::default();
        self.publish();
    }

    fn counters(&self) -> GuardCounters {
        self.counters
    }

    fn uses_excitation(&self) -> bool {
        self.source == InstrumentSource::Excitation
    }

    /// With auxiliary instruments: `update(reg)` (w is not used).
    fn update_with_excitation(
        &mut self,
        reg: &Regression<T, Np>,
        w: T,
    ) -> Result<Innovation<T>, FdiError> {
        match self.source {
            InstrumentSource::Excitation => self.step(reg, Instr::Excitation(w)),
            InstrumentSource::Auxiliary => self.step(reg, Instr::None),
        }
    }

    fn uses_auxiliary_model(&self) -> bool {
        self.source == InstrumentSource::Auxiliary
    }

    /// After the warm-up and unless a restart is pending: the snapshot of θ̂ that is `lag`…2·`lag`
    /// samples old (θ̂ itself with lag 0; the warm-up's estimate for the first 2·`lag` samples).
    fn auxiliary_theta(&self) -> Option<&PVec<T, Np>> {
        let ready = self.source == InstrumentSource::Auxiliary
            && self.warmup > 0
            && self.updates >= self.warmup
            && !self.aux_restart;
        ready.then_some(if self.lag > 0 {
            &self.aux_used
        } else {
            &self.theta
        })
    }

    /// With excitation instruments: `update(reg)` (`aux` is not used).
    fn update_with_instruments(
        &mut self,
        reg: &Regression<T, Np>,
        aux: &Regression<T, Np>,
    ) -> Result<Innovation<T>, FdiError> {
        match self.source {
            InstrumentSource::Auxiliary => self.step(reg, Instr::Auxiliary(aux)),
            InstrumentSource::Excitation => self.step(reg, Instr::None),
        }
    }
}
