//! `W` runs of one RLS estimator in lock-step, one run per lane (issue 13).
//!
//! [`RlsLanes`] holds the θ̂ and P of `W` runs as [`Lanes`] and runs the arithmetic of
//! [`Rls`]'s update — the same generic functions (`dot`, `matvec_body`, `symmetric_body`,
//! `theta_candidate` in `rls.rs`, generic over [`Arith`]) in the same order — so lane `i` is bit
//! for bit the scalar estimator fed lane `i`'s regressions. It exists only for the configurations
//! whose every branch is data-independent or a guard: the symmetric update, no Cholesky interval,
//! and a modifier with a [lane kernel](crate::CovarianceModifier::lane_kernel) (exponential
//! forgetting, none). [`RlsLanes::from_rls`] returns `None` for every other configuration, whose
//! runs go through the scalar engine.
//!
//! Guards are lane masks: a lane whose sample is missing (bit clear in `active`) keeps its θ̂ and
//! P, like the scalar detector that skips the update. Any guard that fires in an active lane
//! (φ or y not finite, φᵀPφ < 0, a non-finite or non-positive diagonal of P, a non-finite θ̂) ends
//! the lock-step computation with a [`LaneFallback`] naming the lanes and the sample, leaving the
//! state untouched: the caller hands the group back to the scalar engine, which reproduces the
//! scalar behaviour (error policy, PD repair, counters, messages) exactly.
//!
//! ```
//! use fdi_estimators::{DeltaRls, RlsConfig, RlsLanes};
//! use fdi_estimators::modifiers::ExpForgetting;
//! use fdi_traits::{Estimator, Lanes, Regression};
//! use nalgebra::{Matrix2, Vector2};
//! let cfg = RlsConfig::new(1e-3, Matrix2::identity() * 100.0);
//! let mut one = DeltaRls::new(cfg, ExpForgetting::rate(5.0)).unwrap();
//! let mut four = RlsLanes::<f64, 2, 4>::from_rls(&one).unwrap();
//! for k in 0..50u64 {
//!     let x = (k as f64 * 0.3).sin();
//!     // lane 0 sees the scalar's data; the others their own
//!     let phi = [Lanes([x, 1.0, -x, 0.5]), Lanes([1.0, x, 2.0, x])];
//!     four.update(k, &phi, Lanes([2.0 * x + 1.0, 0.1, 0.2, 0.3]), 0b1111).unwrap();
//!     one.update(&Regression { k, phi: Vector2::new(x, 1.0), y: 2.0 * x + 1.0 }).unwrap();
//! }
//! assert_eq!(four.theta_of(0)[0].to_bits(), one.theta()[0].to_bits());
//! ```

use fdi_traits::arith::{finite_mask_of, nonnegative_finite_mask};
use fdi_traits::{Arith, GuardCounters, Lanes, Mask, PMat, PVec, ParamAlloc, Real};
use nalgebra::{Const, DefaultAllocator};

use crate::Rls;
use crate::config::UpdateForm;
use crate::form::RlsForm;
use crate::modifier::{CovarianceModifier, Scaling};
use crate::rls::{dot, dot_from, matvec_body, symmetric_body, theta_candidate};

/// A guard fired in lock-step: the group must be run by the scalar engine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LaneFallback {
    /// Sample index.
    pub k: u64,
    /// The lanes whose guard fired (bit i = lane i).
    pub lanes: Mask,
    /// Which guard: `"input"`, `"quadratic_form"`, `"covariance"` or `"theta"`.
    pub guard: &'static str,
}

/// `W` runs of an [`Rls`] in lock-step (module docs). `N` parameters, lanes of `T`.
#[derive(Clone, Debug)]
pub struct RlsLanes<T: Real, const N: usize, const W: usize> {
    theta: [Lanes<T, W>; N],
    theta0: [Lanes<T, W>; N],
    p: [[Lanes<T, W>; N]; N],
    p0: [[Lanes<T, W>; N]; N],
    alpha: Lanes<T, W>,
    /// `w/c` of `den/c = w/c + φᵀPφ`.
    w_over_c: Lanes<T, W>,
    /// `c` (dt for the delta form, 1 for the shift form).
    c: Lanes<T, W>,
    scaling: Scaling<Lanes<T, W>>,
    updates: [u64; W],
}

type L<T, const W: usize> = Lanes<T, W>;

impl<T: Real, const N: usize, const W: usize> RlsLanes<T, N, W> {
    /// `W` copies of `est` in its current state, or `None` if this configuration has no lock-step
    /// form (module docs): another update form, a Cholesky interval, a modifier without a lane
    /// kernel, or an estimator that has already refused or repaired an update (its counters are
    /// not only `updates`).
    pub fn from_rls<F: RlsForm, C: CovarianceModifier<T, Const<N>>>(
        est: &Rls<T, Const<N>, F, C>,
    ) -> Option<Self>
    where
        DefaultAllocator: ParamAlloc<Const<N>>,
        PMat<T, Const<N>>: Send,
        PVec<T, Const<N>>: Send,
    {
        let cfg = est.config();
        if cfg.update != UpdateForm::Symmetric || cfg.pd_check_interval != 0 || N == 0 || W > 64 {
            return None;
        }
        let lk = est.modifier().lane_kernel()?;
        let cnt = fdi_traits::Estimator::counters(est);
        if cnt
            != (GuardCounters {
                updates: cnt.updates,
                ..GuardCounters::default()
            })
        {
            return None;
        }
        // The scalar kernel's constants, computed by the same expressions (rls.rs).
        let gamma_e = cfg.gamma;
        let (w_over_c, c) = if F::IS_DELTA {
            (gamma_e * (T::one() / cfg.dt), cfg.dt)
        } else {
            (gamma_e * lk.shift_weight, T::one())
        };
        let splat_vec = |v: &[T]| core::array::from_fn(|i| L::<T, W>::splat(v[i]));
        let splat_mat = |m: &[T]| -> [[L<T, W>; N]; N] {
            core::array::from_fn(|j| core::array::from_fn(|i| L::<T, W>::splat(m[j * N + i])))
        };
        let p = splat_mat(est.p().as_slice());
        Some(RlsLanes {
            theta: splat_vec(fdi_traits::Estimator::theta(est).as_slice()),
            theta0: splat_vec(cfg.theta0.as_slice()),
            p,
            p0: splat_mat(cfg.p0.as_slice()),
            alpha: L::splat(cfg.alpha),
            w_over_c: L::splat(w_over_c),
            c: L::splat(c),
            scaling: lk.scaling.splat(),
            updates: [cnt.updates; W],
        })
    }

    /// One update of every lane in `active` with (φ(k), y(k)); the other lanes keep θ̂ and P (a
    /// missing sample). Returns the a-priori residual ε and the denominator `den` (the innovation's
    /// scale) of every lane (meaningful in the active ones), or the guard that fired, with the
    /// state untouched.
    #[inline(always)]
    pub fn update(
        &mut self,
        k: u64,
        phi: &[L<T, W>; N],
        y: L<T, W>,
        active: Mask,
    ) -> Result<(L<T, W>, L<T, W>), LaneFallback> {
        let fail = |lanes: Mask, guard| {
            Err(LaneFallback {
                k,
                lanes: lanes & active,
                guard,
            })
        };
        let inputs = finite_mask_of(phi) & finite_mask_of(core::slice::from_ref(&y));
        if inputs & active != active {
            return fail(!inputs, "input");
        }
        // The candidate P, g and the θ̂ candidate live in local arrays (registers where they
        // suffice; no store can alias them) and the candidates are committed into the one P and θ̂
        // below. Measured against the former double buffer in the struct, whose index chose every
        // address at run time: docs/numerics.md, "Measured a ninth time".
        let mut cand = [[L::<T, W>::splat(T::zero()); N]; N];
        let (p, pn) = (self.p.as_flattened(), cand.as_flattened_mut());

        let e = y - dot(phi, &self.theta);
        let mut g = [L::<T, W>::splat(T::zero()); N];
        matvec_body(p, phi, &mut g);
        let s = dot(phi, &g);
        let zero = L::<T, W>::splat(T::zero());
        let ok = nonnegative_finite_mask(s);
        if ok & active != active {
            return fail(!ok, "quadratic_form");
        }
        let den_c = dot_from(self.w_over_c, phi, &g);
        let kappa = self.alpha / den_c;
        let den = self.c * den_c;
        let kp_a = self.scaling.coefficient(kappa);
        let finite = match self.scaling {
            Scaling::None => symmetric_body(p, pn, &g, kp_a, |x| x),
            Scaling::Increment(r) => symmetric_body(p, pn, &g, kp_a, move |x| x + r * x),
            Scaling::Factor(f) => symmetric_body(p, pn, &g, kp_a, move |x| x * f),
        };
        // `finite` covers the diagonal.
        let mut diag = finite;
        for i in 0..N {
            diag &= pn[i * N + i].gt_mask(zero);
        }
        if diag & active != active {
            return fail(!diag, "covariance");
        }
        let ke = kappa * e;
        let mut h = [L::<T, W>::splat(T::zero()); N];
        let th_ok = theta_candidate(&mut h, &self.theta, &g, ke);
        if th_ok & active != active {
            return fail(!th_ok, "theta");
        }
        if active == <L<T, W> as Arith>::all() {
            self.theta = h;
            self.p = cand;
        } else {
            // keep the inactive lanes: θ̂ and P take the candidate where active
            for (t, h) in self.theta.iter_mut().zip(h.iter()) {
                *t = L::select(active, *h, *t);
            }
            for (x, c) in self
                .p
                .as_flattened_mut()
                .iter_mut()
                .zip(cand.as_flattened())
            {
                *x = L::select(active, *c, *x);
            }
        }
        for (i, u) in self.updates.iter_mut().enumerate() {
            *u += active >> i & 1;
        }
        Ok((e, den))
    }

    /// θ̂ of every lane.
    pub fn theta(&self) -> &[L<T, W>; N] {
        &self.theta
    }

    /// θ̂ of lane `i`.
    pub fn theta_of(&self, i: usize) -> [T; N] {
        core::array::from_fn(|j| self.theta[j].0[i])
    }

    /// P of every lane (column-major, exactly symmetric).
    pub fn p(&self) -> &[[L<T, W>; N]; N] {
        &self.p
    }

    /// The guard counters of lane `i` (only `updates` can be non-zero: any other guard activity
    /// ends the lock-step computation).
    pub fn counters(&self, i: usize) -> GuardCounters {
        GuardCounters {
            updates: self.updates[i],
            ..GuardCounters::default()
        }
    }

    /// Every lane back to θ̂(0), P(0), no updates.
    pub fn reset(&mut self) {
        self.theta = self.theta0;
        self.p = self.p0;
        self.updates = [0; W];
    }
}
