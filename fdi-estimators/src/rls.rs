//! The RLS estimator: one kernel for the delta (eq. 12) and shift forms, any covariance modifier.

use alloc::borrow::Cow;
use core::marker::PhantomData;

use fdi_traits::arith::finite_mask_of;
use fdi_traits::{
    Arith, Delta, Estimator, FdiError, GuardCounters, Innovation, Mask, PMat, PVec, ParamAlloc,
    Real, Regression, Shift,
};
use nalgebra::{DefaultAllocator, Dim};

use crate::config::{PdPolicy, RlsConfig, UpdateForm};
use crate::form::RlsForm;
use crate::guard::{self, Failure, Guarded};
use crate::linalg;
use crate::modifier::{Activity, CovarianceModifier, Gain, ModifyCtx, Scaling, Setup};
use crate::modifiers::ExpForgetting;

/// Recursive least squares in operator form `F` ([`Delta`] or [`Shift`]) with covariance
/// modification `C` (statically dispatched).
///
/// One update with regression (φ, y) at sample k (SPEC 4.1; the shift form is the special case
/// `c = 1`, SPEC 4.2):
///
/// ```text
/// ε   = y − φᵀθ̂                     a-priori residual (SPEC 3.4)
/// g   = Pφ,   s = φᵀg
/// den = w + c·s                      c = dt, w = Γe (delta)  |  c = 1, w = Γe·shift_weight (shift)
/// θ̂  ← θ̂ + (c·α/den)·ε·g            eq. 12
/// P   ← P − κP·g·gᵀ,   κP = c·α/den (= dt·N for the delta form)
/// P   ← Ω-modification (C)           e.g. corrected eq. 13: P ← P + dt·λ/(1 − dtλ)·P
/// ```
///
/// The innovation reported is `Innovation { k, error: ε, scale: den }`.
///
/// # Guards (GuardCounters)
/// The input checks, the PD policy loop and the counters are one implementation shared with
/// [`UdRls`](crate::UdRls) (crate-private module `guard`), so both refuse the same inputs with the
/// same errors.
/// * φ or y not finite → [`FdiError::NonFinite`] naming the step, θ̂ and P untouched
///   (`rejected_non_finite`);
/// * loss of positive definiteness → detected by cheap certificates every update (φᵀPφ ≥ 0,
///   diag(P) > 0, P finite) and optionally a Cholesky test every `pd_check_interval` updates; then
///   [`PdPolicy::Error`] (refuse, state untouched) or [`PdPolicy::Repair`] (P ← P(0), redo)
///   (`pd_losses`, `pd_repairs`);
/// * modifier activity (`covariance_resets`, `bound_activations`).
///
/// The candidate P is computed into a second buffer and swapped in only when every guard passed, so
/// a refused update leaves no trace in θ̂ or P. Nothing is allocated per update (`Const` sizes live
/// on the stack, `Dyn` buffers are allocated in `new`).
#[derive(Clone, Debug)]
pub struct Rls<T: Real, Np: Dim, F: RlsForm, C: CovarianceModifier<T, Np>>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    cfg: RlsConfig<T, Np>,
    modifier: C,
    theta: PVec<T, Np>,
    /// Double buffer for P: `bufs[cur]` is the current P, the other one receives the candidate.
    bufs: [PMat<T, Np>; 2],
    cur: usize,
    p_check: PMat<T, Np>,
    g: PVec<T, Np>,
    h: PVec<T, Np>,
    inv_dt: T,
    counters: GuardCounters,
    _form: PhantomData<F>,
}

/// Hybrid delta RLS (paper eq. 12, SPEC 4.1); exponential forgetting by default.
pub type DeltaRls<T, Np, C = ExpForgetting<T>> = Rls<T, Np, Delta, C>;
/// Shift-form RLS (SPEC 4.2); exponential forgetting by default.
pub type ShiftRls<T, Np, C = ExpForgetting<T>> = Rls<T, Np, Shift, C>;

/// Sizes up to this are computed inline (fully unrolled for `Const`); larger ones in out-of-line
/// functions whose `&`/`&mut` arguments carry no-alias information, which lets LLVM vectorise the
/// column loops. Both paths execute the same operations in the same order (bit-identical results).
const INLINE_MAX: usize = 4;

/// Out-of-line sizes up to this compute the upper triangle and mirror it; larger ones recompute the
/// lower triangle (no strided pass). Measured crossover on the development machine: n ≈ 16–32.
const MIRROR_MAX: usize = 16;

/// The candidate covariance of the symmetric form, `x_ij = a(p_ij) − a(κP)·(g_i·g_j)`. Exactly
/// symmetric by construction (g_i·g_j = g_j·g_i and p_ij = p_ji bit for bit, so x_ji recomputed
/// equals x_ij): a scalar `T` computes it in one pass over the whole matrix, without a strided
/// mirror pass; lanes of small size compute the upper triangle and store each element at its
/// mirror too (two thirds of the arithmetic; the faster choice for each, measured) — the same
/// values either way. Returns the finite mask of the result (bit i set iff lane i of every
/// element is finite; one bulk test, [`finite_mask_of`]).
///
/// Generic over [`Arith`]: the scalar estimator (`T`) and the lock-step lanes
/// ([`RlsLanes`](crate::RlsLanes)) run this one function.
#[inline(always)]
pub(crate) fn symmetric_body<T: Arith>(
    p: &[T],
    pn: &mut [T],
    g: &[T],
    kp: T,
    a: impl Fn(T) -> T,
) -> Mask {
    let n = g.len();
    if T::WIDTH > 1 && n <= INLINE_MAX {
        // Lanes, small sizes: the upper triangle, each element also stored at its mirror position
        // (docs/numerics.md, "Measured a ninth time"; the scalar update measured faster with the
        // full pass below).
        for j in 0..n {
            let gj = g[j];
            for i in 0..=j {
                let x = a(p[j * n + i]) - kp * (g[i] * gj);
                pn[j * n + i] = x;
                pn[i * n + j] = x;
            }
        }
        return finite_mask_of(pn);
    }
    for ((pcol, ncol), &gj) in p.chunks_exact(n).zip(pn.chunks_exact_mut(n)).zip(g) {
        for ((x, &pij), &gi) in ncol.iter_mut().zip(pcol).zip(g) {
            *x = a(pij) - kp * (gi * gj);
        }
    }
    finite_mask_of(pn)
}

/// `init + Σ a_i·b_i`, left to right (the order every caller relies on for bit-identical results).
#[inline(always)]
pub(crate) fn dot_from<T: Arith>(init: T, a: &[T], b: &[T]) -> T {
    let mut acc = init;
    for (&x, &y) in a.iter().zip(b) {
        acc += x * y;
    }
    acc
}

/// `a_0·b_0 + Σ_{i≥1} a_i·b_i`, left to right.
#[inline(always)]
pub(crate) fn dot<T: Arith>(a: &[T], b: &[T]) -> T {
    dot_from(a[0] * b[0], &a[1..], &b[1..])
}

/// The θ̂ candidate `h_i = θ_i + ke·g_i`; returns the finite mask.
#[inline(always)]
pub(crate) fn theta_candidate<T: Arith>(h: &mut [T], theta: &[T], g: &[T], ke: T) -> Mask {
    for ((hi, &ti), &gi) in h.iter_mut().zip(theta).zip(g) {
        *hi = ti + ke * gi;
    }
    finite_mask_of(h)
}

/// The textbook pass: `x_ij = a(p_ij) − (a(κP)·g_i)·h_j`, with h = g (Naive) or h = φᵀP (NaiveRow).
#[inline(always)]
fn naive_body<T: Real>(p: &[T], pn: &mut [T], g: &[T], h: &[T], kp: T, a: impl Fn(T) -> T) -> bool {
    let n = g.len();
    for ((pcol, ncol), &hj) in p.chunks_exact(n).zip(pn.chunks_exact_mut(n)).zip(h) {
        for ((x, &pij), &gi) in ncol.iter_mut().zip(pcol).zip(g) {
            *x = a(pij) - (kp * gi) * hj;
        }
    }
    linalg::all_finite(pn)
}

/// g = Pφ as a sum of columns (contiguous, vectorisable); generic over [`Arith`] like
/// [`symmetric_body`].
#[inline(always)]
pub(crate) fn matvec_body<T: Arith>(p: &[T], phi: &[T], g: &mut [T]) {
    let n = g.len();
    let f0 = phi[0];
    for (gi, &pi0) in g.iter_mut().zip(&p[..n]) {
        *gi = pi0 * f0;
    }
    for (col, &fj) in p[n..].chunks_exact(n).zip(&phi[1..]) {
        for (gi, &pij) in g.iter_mut().zip(col) {
            *gi += pij * fj;
        }
    }
}

#[inline(never)]
fn matvec_outlined<T: Real, Np: Dim>(p: &PMat<T, Np>, phi: &PVec<T, Np>, g: &mut PVec<T, Np>)
where
    DefaultAllocator: ParamAlloc<Np>,
{
    matvec_body(p.as_slice(), phi.as_slice(), g.as_mut_slice());
}

#[inline(never)]
fn symmetric_outlined<T: Real, Np: Dim>(
    p: &PMat<T, Np>,
    pn: &mut PMat<T, Np>,
    g: &PVec<T, Np>,
    kp: T,
    a: impl Fn(T) -> T,
) -> bool
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let (p, pn, g) = (p.as_slice(), pn.as_mut_slice(), g.as_slice());
    let n = g.len();
    if n > MIRROR_MAX {
        return symmetric_body(p, pn, g, kp, a) != 0;
    }
    // Mid sizes: the upper triangle, then mirrored (half the arithmetic; the strided copy is cheap
    // while P fits in a few cache lines). Bit-identical to the full pass.
    let mut finite = true;
    for (j, ((pcol, ncol), &gj)) in p
        .chunks_exact(n)
        .zip(pn.chunks_exact_mut(n))
        .zip(g)
        .enumerate()
    {
        for ((x, &pij), &gi) in ncol[..=j].iter_mut().zip(&pcol[..=j]).zip(&g[..=j]) {
            let v = a(pij) - kp * (gi * gj);
            finite &= v.is_finite();
            *x = v;
        }
    }
    linalg::symmetrise_from_upper(pn, n);
    finite
}

#[inline(never)]
fn naive_outlined<T: Real, Np: Dim>(
    p: &PMat<T, Np>,
    pn: &mut PMat<T, Np>,
    g: &PVec<T, Np>,
    h: &PVec<T, Np>,
    kp: T,
    a: impl Fn(T) -> T,
) -> bool
where
    DefaultAllocator: ParamAlloc<Np>,
{
    naive_body(
        p.as_slice(),
        pn.as_mut_slice(),
        g.as_slice(),
        h.as_slice(),
        kp,
        a,
    )
}

/// The covariance pass of either form, inline for small sizes, out of line otherwise.
#[inline(always)]
fn covariance_pass<T: Real, Np: Dim>(
    p: &PMat<T, Np>,
    pn: &mut PMat<T, Np>,
    g: &PVec<T, Np>,
    h: Option<&PVec<T, Np>>,
    kp: T,
    a: impl Fn(T) -> T,
) -> bool
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let small = g.len() <= INLINE_MAX;
    match (h, small) {
        (None, true) => symmetric_body(p.as_slice(), pn.as_mut_slice(), g.as_slice(), kp, a) != 0,
        (None, false) => symmetric_outlined(p, pn, g, kp, a),
        (Some(h), true) => naive_body(
            p.as_slice(),
            pn.as_mut_slice(),
            g.as_slice(),
            h.as_slice(),
            kp,
            a,
        ),
        (Some(h), false) => naive_outlined(p, pn, g, h, kp, a),
    }
}

impl<T: Real, Np: Dim, F: RlsForm, C: CovarianceModifier<T, Np>> Rls<T, Np, F, C>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Validates `cfg` and the modifier (each violation a typed error naming the field) and builds
    /// the estimator at θ̂(0), P(0).
    pub fn new(mut cfg: RlsConfig<T, Np>, mut modifier: C) -> Result<Self, FdiError> {
        cfg.validate()?;
        let n = cfg.p0.nrows();
        linalg::symmetrise_from_upper(cfg.p0.as_mut_slice(), n);
        let (np, _) = cfg.p0.shape_generic();
        modifier.bind(&Setup {
            form: F::KIND,
            dt: cfg.dt,
            np,
            p0: &cfg.p0,
        })?;
        Ok(Rls {
            theta: cfg.theta0.clone(),
            bufs: [cfg.p0.clone(), cfg.p0.clone()],
            cur: 0,
            p_check: cfg.p0.clone(),
            g: cfg.theta0.clone(),
            h: cfg.theta0.clone(),
            inv_dt: T::one() / cfg.dt,
            modifier,
            cfg,
            counters: GuardCounters::default(),
            _form: PhantomData,
        })
    }

    /// The validated configuration (P(0) exactly symmetrised).
    pub fn config(&self) -> &RlsConfig<T, Np> {
        &self.cfg
    }

    /// The covariance modifier.
    pub fn modifier(&self) -> &C {
        &self.modifier
    }

    /// The stored covariance P (exactly symmetric in the symmetric form).
    pub fn p(&self) -> &PMat<T, Np> {
        &self.bufs[self.cur]
    }

    /// The parameter dimension.
    pub fn n_params(&self) -> usize {
        self.theta.len()
    }

    /// One attempt at an update from the current (θ̂, P). Commits only on success.
    #[inline]
    fn attempt_update(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, Failure> {
        let n = self.theta.len();
        let update = self.cfg.update;
        let phi = reg.phi.as_slice();
        let (lo, hi) = self.bufs.split_at_mut(1);
        let (p, pn) = if self.cur == 0 {
            (&lo[0], &mut hi[0])
        } else {
            (&hi[0], &mut lo[0])
        };

        // ε = y − φᵀθ̂
        let e = reg.y - dot(phi, self.theta.as_slice());

        // g = Pφ; NaiveRow also needs h = φᵀP, computed from P as the textbook does.
        if n <= INLINE_MAX {
            matvec_body(p.as_slice(), phi, self.g.as_mut_slice());
        } else {
            matvec_outlined(p, &reg.phi, &mut self.g);
        }
        if update == UpdateForm::NaiveRow {
            let ps = p.as_slice();
            let h = self.h.as_mut_slice();
            for (hj, col) in h.iter_mut().zip(ps.chunks_exact(n)) {
                let mut acc = T::zero();
                for (&pij, &fi) in col.iter().zip(phi) {
                    acc += pij * fi;
                }
                *hj = acc;
            }
        }
        let g = self.g.as_slice();
        // s = φᵀg for the checks, and den/c = w/c + φᵀg accumulated separately with w/c first, so
        // the loop-carried chain has one addition fewer than computing s and then adding w/c.
        let s = dot(phi, g);
        // φᵀPφ ≥ 0 for a positive semidefinite P; NaN and +inf fail too.
        guard::quadratic_form(s)?;

        // den = w + c·s. Delta: κ = dt·α/den = α/(w/dt + s), which keeps one multiplication off
        // the loop-carried chain; the reported scale is dt·(w/dt + s) = den.
        let gamma_e = self.modifier.normaliser(self.cfg.gamma, &reg.phi);
        let (w, w_over_c, c) = if F::IS_DELTA {
            (gamma_e, gamma_e * self.inv_dt, self.cfg.dt)
        } else {
            let w = gamma_e * self.modifier.shift_weight();
            (w, w, T::one())
        };
        let den_c = dot_from(w_over_c, phi, g);
        let kappa = self.cfg.alpha / den_c;
        let den = c * den_c;
        let kp = self.modifier.downdate(kappa, Gain { cs: c * s, w });

        // Candidate P (fused with the modifier's elementwise scaling) in the other buffer.
        let scaling = self.modifier.scaling();
        let kp_a = scaling.coefficient(kp);
        let h = match update {
            UpdateForm::Symmetric => None,
            UpdateForm::Naive => Some(&self.g),
            UpdateForm::NaiveRow => Some(&self.h),
        };
        let g = &self.g;
        let finite = match scaling {
            Scaling::None => covariance_pass(p, pn, g, h, kp_a, |x| x),
            Scaling::Increment(r) => covariance_pass(p, pn, g, h, kp_a, move |x| x + r * x),
            Scaling::Factor(f) => covariance_pass(p, pn, g, h, kp_a, move |x| x * f),
        };
        // (`finite` covers the diagonal.)
        if !(finite && linalg::positive_diag(pn.as_slice(), n)) {
            return Err(Failure::Pd(linalg::min_diag(pn.as_slice(), n).to_f64()));
        }

        let activity = if C::MODIFIES && self.modifier.modifies() {
            let ctx = ModifyCtx {
                k: reg.k,
                updates: self.counters.updates,
                phi: &reg.phi,
                g: &self.g,
                kappa: kp,
                gain: Gain { cs: c * s, w },
                error: e,
                p0: &self.cfg.p0,
            };
            let a = match self.modifier.modify(pn, &ctx) {
                Ok(a) => a,
                Err(FdiError::NotPositiveDefinite { min_diag, .. }) => {
                    return Err(Failure::Pd(min_diag));
                }
                Err(other) => return Err(Failure::Other(other)),
            };
            let pns = pn.as_slice();
            debug_assert!(
                update != UpdateForm::Symmetric || linalg::relative_asymmetry(pns, n) == 0.0,
                "a covariance modifier broke the exact symmetry of P"
            );
            if !linalg::finite_with_positive_diag(pns, n) {
                return Err(Failure::Pd(linalg::min_diag(pns, n).to_f64()));
            }
            a
        } else {
            Activity::NONE
        };
        let interval = self.cfg.pd_check_interval as u64;
        if interval > 0 && (self.counters.updates + 1).is_multiple_of(interval) {
            self.p_check.copy_from(pn);
            let pc = self.p_check.as_mut_slice();
            if update != UpdateForm::Symmetric {
                linalg::symmetric_part(pc, n);
            }
            if let Err(pivot) = linalg::cholesky_in_place(pc, n) {
                return Err(Failure::Pd(pivot.to_f64()));
            }
        }

        // θ̂ candidate into h, then commit.
        let ke = kappa * e;
        {
            let h = self.h.as_mut_slice();
            if theta_candidate(h, self.theta.as_slice(), self.g.as_slice(), ke) == 0 {
                return Err(guard::theta_diverged(h, reg.k));
            }
        }
        core::mem::swap(&mut self.theta, &mut self.h);
        self.cur ^= 1;
        guard::count_commit(&mut self.counters, activity);
        Ok(Innovation {
            k: reg.k,
            error: e,
            scale: den,
        })
    }
}

impl<T: Real, Np: Dim, F: RlsForm, C: CovarianceModifier<T, Np>> Guarded<T, Np> for Rls<T, Np, F, C>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    const COVARIANCE: &'static str = "covariance";

    #[inline(always)]
    fn dimension(&self) -> usize {
        self.theta.len()
    }

    #[inline(always)]
    fn pd_policy(&self) -> PdPolicy {
        self.cfg.pd_policy
    }

    #[inline(always)]
    fn counters_mut(&mut self) -> &mut GuardCounters {
        &mut self.counters
    }

    #[inline(always)]
    fn attempt(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, Failure> {
        self.attempt_update(reg)
    }

    fn restore_p0(&mut self) {
        self.bufs[self.cur].copy_from(&self.cfg.p0);
    }
}

/// `Send` of the storage is spelled out because nalgebra cannot prove it for a generic `Np`; every
/// concrete `Const<N>` and `Dyn` satisfies it.
impl<T: Real, Np: Dim, F: RlsForm, C: CovarianceModifier<T, Np>> Estimator for Rls<T, Np, F, C>
where
    DefaultAllocator: ParamAlloc<Np>,
    PMat<T, Np>: Send,
    PVec<T, Np>: Send,
{
    type T = T;
    type Np = Np;

    fn update(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, FdiError> {
        guard::guarded_update(self, reg)
    }

    fn theta(&self) -> &PVec<T, Np> {
        &self.theta
    }

    fn covariance(&self) -> Cow<'_, PMat<T, Np>> {
        Cow::Borrowed(&self.bufs[self.cur])
    }

    fn reset(&mut self) {
        self.theta.copy_from(&self.cfg.theta0);
        self.bufs[self.cur].copy_from(&self.cfg.p0);
        self.modifier.reset();
        self.counters = GuardCounters::default();
    }

    fn counters(&self) -> GuardCounters {
        self.counters
    }
}
