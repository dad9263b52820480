//! Bierman's U-D factorised RLS with exponential forgetting.

use alloc::borrow::Cow;
use alloc::format;
use core::marker::PhantomData;

use fdi_traits::{
    Delta, Estimator, FdiError, GuardCounters, Innovation, PMat, PVec, ParamAlloc, Real,
    Regression, Shift,
};
use nalgebra::{DefaultAllocator, Dim, U1};

use crate::config::{PdPolicy, RlsConfig, UpdateForm};
use crate::form::RlsForm;
use crate::guard::{self, Failure, Guarded};
use crate::linalg;
use crate::modifier::Activity;
use crate::modifiers::ExpForgetting;

/// RLS in U-D factorised form, P = U·D·Uᵀ (U unit upper triangular, D diagonal), updated with
/// Bierman's algorithm; exponential forgetting scales D.
///
/// It computes the same estimator as [`Rls`](crate::Rls) with [`ExpForgetting`] (same θ̂ to rounding,
/// same `den`, the same delta/shift forms and configuration), but P is never formed: the factors
/// keep P symmetric by construction and positive definite as long as every d_i > 0, which is also an
/// *exact* and O(n) check — so `pd_check_interval` is not needed and ignored. Cost per update
/// ≈ 1.5n² + O(n) multiply-adds, like the symmetric form.
///
/// Measurement update (Bierman, *Factorization Methods for Discrete Sequential Estimation*, 1977;
/// Thornton & Bierman's formulation), for `P ← P − g·gᵀ/(r + s)` with `g = Pφ`, `s = φᵀPφ`:
/// ```text
/// f = Uᵀφ, v = D f, a₀ = r
/// for j = 1..n:  a_j = a_{j−1} + f_j v_j;  d_j ← d_j a_{j−1}/a_j;  b_j = v_j;  p = −f_j/a_{j−1}
///                for i < j:  u_ij ← u_ij + b_i p;  b_i ← b_i + u_ij(old) v_j
/// K = b/a_n
/// ```
/// The delta form's `P − dt·α·g·gᵀ/(Γ + dt·s)` is this with `r = Γ/(dt·α) + s·(1/α − 1)`; the shift
/// form's uses `r = Γ·λz/α + s·(1/α − 1)`. Then `D ← D + ρ·D` (delta, ρ = dtλ/(1 − dtλ)) or
/// `D ← D/λz` (shift). A U-D RLS with forgetting is also given in Åström & Wittenmark, *Adaptive
/// Control*.
///
/// [`covariance`](Estimator::covariance) returns P = U·D·Uᵀ as an owned, exactly symmetric matrix
/// (use [`covariance_into`](UdRls::covariance_into) to avoid the allocation for `Dyn`).
#[derive(Clone, Debug)]
pub struct UdRls<T: Real, Np: Dim, F: RlsForm>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    cfg: RlsConfig<T, Np>,
    forgetting: ExpForgetting<T>,
    theta: PVec<T, Np>,
    u: PMat<T, Np>,
    d: PVec<T, Np>,
    u0: PMat<T, Np>,
    d0: PVec<T, Np>,
    u_next: PMat<T, Np>,
    d_next: PVec<T, Np>,
    f: PVec<T, Np>,
    v: PVec<T, Np>,
    b: PVec<T, Np>,
    th_next: PVec<T, Np>,
    counters: GuardCounters,
    _form: PhantomData<F>,
}

/// U-D delta RLS.
pub type DeltaUdRls<T, Np> = UdRls<T, Np, Delta>;
/// U-D shift RLS.
pub type ShiftUdRls<T, Np> = UdRls<T, Np, Shift>;

/// Factorises a symmetric positive definite `p` as U·D·Uᵀ (U unit upper triangular). Returns the
/// failing pivot if `p` is not positive definite in this arithmetic.
pub(crate) fn ud_factor<T: Real, Np: Dim>(
    p: &PMat<T, Np>,
    u: &mut PMat<T, Np>,
    d: &mut PVec<T, Np>,
) -> Result<(), T>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    let n = p.nrows();
    u.fill(T::zero());
    for j in (0..n).rev() {
        let mut dj = p[(j, j)];
        for k in (j + 1)..n {
            dj -= d[k] * u[(j, k)] * u[(j, k)];
        }
        if !(dj > T::zero() && dj.is_finite()) {
            return Err(dj);
        }
        d[j] = dj;
        u[(j, j)] = T::one();
        for i in 0..j {
            let mut s = p[(i, j)];
            for k in (j + 1)..n {
                s -= d[k] * u[(i, k)] * u[(j, k)];
            }
            u[(i, j)] = s / dj;
        }
    }
    Ok(())
}

impl<T: Real, Np: Dim, F: RlsForm> UdRls<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    /// Validates `cfg` (whose `update` must be [`UpdateForm::Symmetric`], the default) and the
    /// forgetting, factorises P(0) and builds the estimator.
    pub fn new(cfg: RlsConfig<T, Np>, mut forgetting: ExpForgetting<T>) -> Result<Self, FdiError> {
        cfg.validate()?;
        if cfg.update != UpdateForm::Symmetric {
            return Err(FdiError::invalid(
                "update",
                "UdRls has its own factorised update; the naive forms apply to Rls only",
            ));
        }
        forgetting.prepare(F::KIND, cfg.dt.to_f64())?;
        let (np, _) = cfg.p0.shape_generic();
        let mut u0 = PMat::<T, Np>::zeros_generic(np, np);
        let mut d0 = PVec::<T, Np>::zeros_generic(np, U1);
        let mut p0 = cfg.p0.clone();
        let n = p0.nrows();
        linalg::symmetrise_from_upper(p0.as_mut_slice(), n);
        if let Err(pivot) = ud_factor(&p0, &mut u0, &mut d0) {
            return Err(FdiError::invalid(
                "p0",
                format!(
                    "U-D factorisation failed (pivot {:e}): P(0) is too ill-conditioned for {}",
                    pivot.to_f64(),
                    T::NAME
                ),
            ));
        }
        Ok(UdRls {
            theta: cfg.theta0.clone(),
            u: u0.clone(),
            d: d0.clone(),
            u_next: u0.clone(),
            d_next: d0.clone(),
            f: d0.clone(),
            v: d0.clone(),
            b: d0.clone(),
            th_next: d0.clone(),
            u0,
            d0,
            forgetting,
            cfg,
            counters: GuardCounters::default(),
            _form: PhantomData,
        })
    }

    /// The validated configuration.
    pub fn config(&self) -> &RlsConfig<T, Np> {
        &self.cfg
    }

    /// The unit upper triangular factor U.
    pub fn u(&self) -> &PMat<T, Np> {
        &self.u
    }

    /// The diagonal factor D.
    pub fn d(&self) -> &PVec<T, Np> {
        &self.d
    }

    /// Writes P = U·D·Uᵀ (exactly symmetric) into `out` without allocating.
    pub fn covariance_into(&self, out: &mut PMat<T, Np>) {
        let n = self.d.len();
        let u = self.u.as_slice();
        let d = self.d.as_slice();
        let o = out.as_mut_slice();
        for j in 0..n {
            for i in 0..=j {
                // Σ_{k ≥ j} U_ik d_k U_jk, with U_jj = 1.
                let mut s = T::zero();
                for k in j..n {
                    s += u[k * n + i] * d[k] * u[k * n + j];
                }
                o[j * n + i] = s;
            }
        }
        linalg::symmetrise_from_upper(o, n);
    }

    fn attempt_update(&mut self, reg: &Regression<T, Np>) -> Result<Innovation<T>, Failure> {
        let n = self.d.len();
        let phi = reg.phi.as_slice();
        let mut yhat = T::zero();
        for (&f, &t) in phi.iter().zip(self.theta.as_slice()) {
            yhat += f * t;
        }
        let e = reg.y - yhat;

        let u = self.u.as_slice();
        let d = self.d.as_slice();
        // f = Uᵀφ, v = D f, s = fᵀv = φᵀPφ.
        let mut s = T::zero();
        {
            let f = self.f.as_mut_slice();
            let v = self.v.as_mut_slice();
            for j in 0..n {
                let col = &u[j * n..j * n + j];
                let mut acc = phi[j];
                for (&uij, &fi) in col.iter().zip(&phi[..j]) {
                    acc += uij * fi;
                }
                f[j] = acc;
                v[j] = d[j] * acc;
                s += acc * v[j];
            }
        }
        guard::quadratic_form(s)?;
        let (c, w) = if F::IS_DELTA {
            (self.cfg.dt, self.cfg.gamma)
        } else {
            (T::one(), self.cfg.gamma * self.forgetting.weight())
        };
        let alpha = self.cfg.alpha;
        let den = w + c * s;
        let r = if alpha == T::one() {
            w / c
        } else {
            w / (c * alpha) + s * (T::one() / alpha - T::one())
        };

        let f = self.f.as_slice();
        let v = self.v.as_slice();
        let b = self.b.as_mut_slice();
        let un = self.u_next.as_mut_slice();
        let dn = self.d_next.as_mut_slice();
        // One division per column: 1/a_j is reused as 1/a_{j−1} in the next column.
        let mut a = r;
        let mut inv_prev = T::one() / r;
        for j in 0..n {
            let a_prev = a;
            a = a_prev + f[j] * v[j];
            let inv = T::one() / a;
            dn[j] = d[j] * (a_prev * inv);
            b[j] = v[j];
            let pj = -f[j] * inv_prev;
            inv_prev = inv;
            let vj = v[j];
            let ucol = &u[j * n..j * n + j];
            let ncol = &mut un[j * n..j * n + j];
            for ((x, &uij), bi) in ncol.iter_mut().zip(ucol).zip(b[..j].iter_mut()) {
                *x = uij + *bi * pj;
                *bi += uij * vj;
            }
        }
        if !linalg::all_finite(dn) || !dn.iter().all(|&x| x > T::zero()) {
            return Err(Failure::Pd(
                dn.iter().fold(f64::INFINITY, |m, x| m.min(x.to_f64())),
            ));
        }
        self.forgetting.apply(dn);
        if !linalg::all_finite(dn) || !linalg::all_finite(un) {
            return Err(Failure::Pd(f64::INFINITY));
        }
        let ke = e * inv_prev;
        let th = self.th_next.as_mut_slice();
        for ((x, &t), &bi) in th.iter_mut().zip(self.theta.as_slice()).zip(b.iter()) {
            *x = t + ke * bi;
        }
        if !linalg::all_finite(th) {
            return Err(guard::theta_diverged(th, reg.k));
        }
        core::mem::swap(&mut self.theta, &mut self.th_next);
        core::mem::swap(&mut self.u, &mut self.u_next);
        core::mem::swap(&mut self.d, &mut self.d_next);
        guard::count_commit(&mut self.counters, Activity::NONE);
        Ok(Innovation {
            k: reg.k,
            error: e,
            scale: den,
        })
    }
}

impl<T: Real, Np: Dim, F: RlsForm> Guarded<T, Np> for UdRls<T, Np, F>
where
    DefaultAllocator: ParamAlloc<Np>,
{
    const COVARIANCE: &'static str = "U-D factor D";

    #[inline(always)]
    fn dimension(&self) -> usize {
        self.d.len()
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
        self.u.copy_from(&self.u0);
        self.d.copy_from(&self.d0);
    }
}

impl<T: Real, Np: Dim, F: RlsForm> Estimator for UdRls<T, Np, F>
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
        let mut out = self.u.clone();
        self.covariance_into(&mut out);
        Cow::Owned(out)
    }

    fn reset(&mut self) {
        self.theta.copy_from(&self.cfg.theta0);
        self.u.copy_from(&self.u0);
        self.d.copy_from(&self.d0);
        self.counters = GuardCounters::default();
    }

    fn counters(&self) -> GuardCounters {
        self.counters
    }
}
