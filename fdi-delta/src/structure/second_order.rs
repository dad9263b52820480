//! The generic second-order structure (δ² + a1δ + a0)·y = b0·u_p.
//!
//! With the known first-order prefilter u_p = u/(δ + 1/Tm) (`tm: Some(Tm)`) this is the paper's
//! `paper2` (SPEC 3.2, paper eqs. 32–37): A(δ)Δz = b0·v1, v1 = Δv/(δ + 1/Tm) with the MLV's
//! nominal, known Tm = L0/R, E = (δ + 300)², φ(k) = [δz_f(k), z_f(k), v1_f(k)],
//! θ = [e1 − a1, e0 − a0, b0]; the MLV's physical map (paper eq. 38) comes from fdi-plants
//! (`MlvPaper2Map`, attached with [`Mapped`](super::Mapped)). Without prefilter it is the DC
//! motor's structure.

use alloc::format;
use core::marker::PhantomData;

use fdi_traits::{
    Arith, FdiError, Form, Mask, ModelStructure, PVec, ParamAlloc, Real, Regression, StructureInfo,
};
use nalgebra::{DefaultAllocator, DimName};

use super::{DEFAULT_DT, DEFAULT_ETA, NoOffset, Offset, P0Scaling, ScaleInfo, Scaled};
use crate::svf::{Svf, SvfState};

/// Configuration of [`SecondOrder`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct SecondOrderConfig {
    /// SVF rate η of E(δ) = (δ + η)², 1/s (default 300).
    pub eta: f64,
    /// Sampling period, s (default 1e-4).
    pub dt: f64,
    /// Time constant of the optional input prefilter u_p = u/(δ + 1/tm), s (default `None`: u_p = u).
    pub tm: Option<f64>,
}

impl Default for SecondOrderConfig {
    fn default() -> Self {
        SecondOrderConfig {
            eta: DEFAULT_ETA,
            dt: DEFAULT_DT,
            tm: None,
        }
    }
}

/// Per-run filter state of [`SecondOrder`] (`T` a [`Real`]), or of `W` runs in lock-step (`T` a
/// [`Lanes`](fdi_traits::Lanes) of the structure's scalar; [`SecondOrder::regress_lanes`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondOrderState<T: Arith> {
    y: SvfState<T, 2>,
    u: SvfState<T, 2>,
    pre: SvfState<T, 1>,
    off: SvfState<T, 2>,
    off_pre: SvfState<T, 1>,
}

impl<S: Arith> SecondOrderState<S> {
    /// The state at rest (all zero): the initial state of every run (SPEC 3.4).
    pub fn zero() -> Self {
        SecondOrderState {
            y: SvfState::zero(),
            u: SvfState::zero(),
            pre: SvfState::zero(),
            off: SvfState::zero(),
            off_pre: SvfState::zero(),
        }
    }

    #[inline(always)]
    fn keep_where(&mut self, mask: Mask, old: &Self) {
        self.y.keep_where(mask, &old.y);
        self.u.keep_where(mask, &old.u);
        self.pre.keep_where(mask, &old.pre);
        self.off.keep_where(mask, &old.off);
        self.off_pre.keep_where(mask, &old.off_pre);
    }
}

impl<T: Real> SecondOrderState<T> {
    /// The raw output-filter state (see [`Svf::output`] to read it in any form).
    pub fn y_filter(&self) -> &SvfState<T, 2> {
        &self.y
    }
    /// The raw input-filter state.
    pub fn u_filter(&self) -> &SvfState<T, 2> {
        &self.u
    }
    /// The raw prefilter state (zero when there is no prefilter).
    pub fn prefilter(&self) -> &SvfState<T, 1> {
        &self.pre
    }
}

/// (δ² + a1δ + a0)·y = b0·u_p with u_p = u/(δ + 1/tm) (optional), E(δ) = (δ + η)²;
/// φ(k) = [δy_f(k), y_f(k), u_p,f(k)] (+ offset), θ = [e1 − a1, e0 − a0, b0] (+ offset).
///
/// If u(k) or y(k) is not finite the filters hold their state and the returned target is NaN, so
/// the estimator refuses the sample with [`FdiError::NonFinite`] naming k (docs/numerics.md).
///
/// Model names `a0, a1, b0` (+ `offset`); no physical map: the plant brings one (the MLV's
/// `MlvPaper2Map`, the DC motor's `DcMotorMap` in fdi-plants) and [`Mapped`](super::Mapped)
/// attaches it. The prefilter follows the same form `F` as the SVF: delta
/// v ← v + dt·(u − v/tm), shift v ← (1 − dt/tm)·v + dt·u; for a first-order filter without derivative
/// outputs the direct-form difference equation is the shift one (it is [`Svf`] of order 1 with
/// η = 1/tm).
///
/// ```
/// use fdi_delta::structure::{SecondOrder, SecondOrderConfig};
/// use fdi_traits::{Delta, ModelStructure};
/// let s = SecondOrder::<f64, Delta>::new(SecondOrderConfig { tm: Some(0.01), ..Default::default() })
///     .unwrap();
/// let mut st = s.init_state();
/// let r = s.regress(&mut st, 0, 1.0, 0.5);
/// assert_eq!(r.phi.len(), 3);
/// assert_eq!(r.y, 0.5);
/// assert_eq!(s.info().model_names, &["a0", "a1", "b0"]);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct SecondOrder<T, F, O = NoOffset> {
    cfg: SecondOrderConfig,
    svf: Svf<T, F, 2>,
    pre: Option<Svf<T, F, 1>>,
    e: [f64; 2],
    info: StructureInfo,
    scale: Option<ScaleInfo<4>>,
    _o: PhantomData<O>,
}

static THETA: [&str; 4] = ["e1-a1", "e0-a0", "b0", "offset"];
static MODEL: [&str; 4] = ["a0", "a1", "b0", "offset"];

/// Validates and builds the input prefilter 1/(δ + 1/tm).
pub(crate) fn prefilter<T: Real, F: Form>(
    tm: f64,
    dt: f64,
    sigma: f64,
) -> Result<Svf<T, F, 1>, FdiError> {
    if !(tm.is_finite() && tm > 0.0) {
        return Err(FdiError::invalid(
            "tm",
            format!("prefilter time constant must be finite and > 0 (s), got {tm}"),
        ));
    }
    let r = dt / tm;
    if r >= 2.0 || r.is_nan() {
        return Err(FdiError::Unstable {
            what: "input prefilter 1/(δ + 1/tm)",
            reason: format!(
                "dt/tm = {r} must lie in (0, 2); with tm = {tm} s this needs dt < {:.4} ms",
                2.0 * tm * 1e3
            ),
        });
    }
    Svf::with_time_scale(1.0 / tm, dt, sigma)
}

impl<T: Real, F: Form, O: Offset> SecondOrder<T, F, O> {
    /// Validates the configuration (dt finite > 0, η finite > 0, 0 < η·dt < 2, tm finite > 0 and
    /// 0 < dt/tm < 2 when given).
    pub fn new(cfg: SecondOrderConfig) -> Result<Self, FdiError> {
        let name = if O::ON {
            "second_order+offset"
        } else {
            "second_order"
        };
        let svf = Svf::<T, F, 2>::new(cfg.eta, cfg.dt)?;
        let pre = match cfg.tm {
            Some(tm) => Some(prefilter::<T, F>(tm, cfg.dt, 1.0)?),
            None => None,
        };
        let np = if O::ON { 4 } else { 3 };
        let info = StructureInfo {
            name,
            theta_names: &THETA[..np],
            model_names: &MODEL[..np],
            physical_names: &[],
            warmup: 2 + u64::from(pre.is_some()),
        };
        Ok(SecondOrder {
            e: svf.coefficients(),
            cfg,
            svf,
            pre,
            info,
            scale: None,
            _o: PhantomData,
        })
    }

    /// The same structure in scaled coordinates for fixed point (module docs of
    /// [`structure`](super)): filters in ρ = δ/σ, samples divided by `s.u_s`, `s.y_s` at the ADC,
    /// θ_i = m_i·θ̃_i with m = [σ, σ², σ²σ_p·y_s/u_s] (+ σ²σ_p·y_s), σ_p = 1 without prefilter.
    ///
    /// ```
    /// use fdi_delta::structure::{Scaled, SecondOrder, SecondOrderConfig, TimeScale, P0Scaling};
    /// use fdi_traits::{Delta, ModelStructure};
    /// let cfg = SecondOrderConfig { tm: Some(1.0 / 200.0), ..Default::default() };
    /// let s = SecondOrder::<f64, Delta>::new(cfg).unwrap()
    ///     .scaled(Scaled { time: TimeScale::Rate, y_s: 1e-5, u_s: 1.0 }).unwrap();
    /// assert_eq!(s.sample_scale(), [1.0, 1e-5]);
    /// // P(0) is p0·I in ρ = δ/η coordinates (up to the rounding of the two formulas)
    /// let p0 = s.p0_diagonal(&P0Scaling { y_s: 1e-5, ..Default::default() }).unwrap();
    /// assert!(p0.iter().all(|p| (p / 1e6 - 1.0).abs() < 1e-12));
    /// ```
    pub fn scaled(mut self, s: Scaled) -> Result<Self, FdiError> {
        s.validate()?;
        let sigma = s.time.sigma(self.cfg.eta);
        self.svf = Svf::with_time_scale(self.cfg.eta, self.cfg.dt, sigma)?;
        let mut sp = 1.0;
        if let Some(tm) = self.cfg.tm {
            sp = s.time.sigma(1.0 / tm);
            self.pre = Some(prefilter::<T, F>(tm, self.cfg.dt, sp)?);
        }
        let s2 = sigma * sigma;
        self.scale = Some(ScaleInfo {
            m: [sigma, s2, s2 * sp * s.y_s / s.u_s, s2 * sp * s.y_s],
            sample: [s.u_s, s.y_s],
        });
        Ok(self)
    }

    /// The per-sample regression of SPEC 3.4, written once for one run (`S = T`, what
    /// [`ModelStructure::regress`] calls) and for `W` runs in lock-step (`S` a
    /// [`Lanes`](fdi_traits::Lanes) of `T`): returns φ(k) (the first `Np` entries; the offset
    /// regressor is entry 3) from states holding data up to k − 1, then advances the filters with
    /// (u(k), y(k)), and the mask of the lanes whose sample was finite. A lane whose u or y is not
    /// finite holds every filter state (the NaN policy; its target is the caller's NaN), bit for
    /// bit what the scalar run does.
    #[inline(always)]
    pub fn regress_lanes<S: Arith<Elem = T>>(
        &self,
        st: &mut SecondOrderState<S>,
        u: S,
        y: S,
    ) -> ([S; 4], Mask) {
        let phi = self.phi_of(st);
        let ok = u.finite_mask() & y.finite_mask();
        if ok == 0 {
            return (phi, ok);
        }
        if ok == S::all() {
            self.advance(st, u, y);
        } else {
            let old = *st;
            self.advance(st, u, y);
            st.keep_where(ok, &old);
        }
        (phi, ok)
    }

    /// (3) φ(k) from states holding data up to k − 1: [δy_f, y_f, u_p,f, offset_f] (the offset
    /// entry 0 without the offset regressor).
    #[inline(always)]
    fn phi_of<S: Arith<Elem = T>>(&self, st: &SecondOrderState<S>) -> [S; 4] {
        let xy = self.svf.output(&st.y);
        let off = if O::ON {
            self.svf.filtered(&st.off)
        } else {
            S::splat_lit(0.0)
        };
        [xy[0], xy[1], self.svf.filtered(&st.u), off]
    }

    /// (5) advance: y filter with y(k), input SVF with u_p(k), then the prefilter with u(k).
    #[inline(always)]
    fn advance<S: Arith<Elem = T>>(&self, st: &mut SecondOrderState<S>, u: S, y: S) {
        let one = S::splat_lit(1.0);
        self.svf.step(&mut st.y, y);
        match &self.pre {
            Some(p) => {
                let up = p.filtered(&st.pre);
                self.svf.step(&mut st.u, up);
                p.step(&mut st.pre, u);
                if O::ON {
                    let op = p.filtered(&st.off_pre);
                    self.svf.step(&mut st.off, op);
                    p.step(&mut st.off_pre, one);
                }
            }
            None => {
                self.svf.step(&mut st.u, u);
                if O::ON {
                    self.svf.step(&mut st.off, one);
                }
            }
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SecondOrderConfig {
        &self.cfg
    }

    /// The SVF.
    pub fn svf(&self) -> &Svf<T, F, 2> {
        &self.svf
    }

    /// [e1, e0] of E(δ) = δ² + e1δ + e0 (exact, f64).
    pub fn e(&self) -> [f64; 2] {
        self.e
    }

    /// The model parameters [a0, a1, b0] (+ offset) of θ.
    fn model_of(&self, theta: &[f64]) -> [f64; 4] {
        let off = if O::ON { theta[3] } else { 0.0 };
        [self.e[1] - theta[1], self.e[0] - theta[0], theta[2], off]
    }

    /// The diagonal of P(0) = p0·diag(1/sᵢ²) for the delta form (SPEC 3.5) with
    /// s = [y_s/η, y_s/η², v_s·g/η²] (+ g/η² for the offset), g = tm with the prefilter (its DC gain),
    /// 1 without. For the shift form multiply by [`shift_p0_factor`](super::shift_p0_factor).
    pub fn p0_diagonal(&self, s: &P0Scaling) -> Result<PVec<T, O::Np3>, FdiError>
    where
        DefaultAllocator: ParamAlloc<O::Np3>,
    {
        s.validate()?;
        let eta = self.cfg.eta;
        let g = self.cfg.tm.unwrap_or(1.0);
        let sc = [
            s.y_s / eta,
            s.y_s / (eta * eta),
            s.v_s * g / (eta * eta),
            g / (eta * eta),
        ];
        let mut p = [0.0; 4];
        for (pi, si) in p.iter_mut().zip(sc) {
            *pi = s.p0 / (si * si);
        }
        ScaleInfo::p0(&self.scale, &mut p);
        Ok(PVec::<T, O::Np3>::from_fn(|i, _| T::lit(p[i])))
    }
}

impl<T: Real, F: Form, O: Offset> ModelStructure for SecondOrder<T, F, O> {
    type T = T;
    type Np = O::Np3;
    type State = SecondOrderState<T>;

    fn info(&self) -> &StructureInfo {
        &self.info
    }

    fn n_params(&self) -> O::Np3 {
        O::Np3::name()
    }

    fn init_state(&self) -> SecondOrderState<T> {
        SecondOrderState::zero()
    }

    #[inline(always)]
    fn regress(&self, st: &mut SecondOrderState<T>, k: u64, u: T, y: T) -> Regression<T, O::Np3>
    where
        DefaultAllocator: ParamAlloc<O::Np3>,
    {
        let (r, ok) = self.regress_lanes(st, u, y);
        let mut phi = PVec::<T, O::Np3>::zeros();
        for (p, x) in phi.iter_mut().zip(r) {
            *p = x;
        }
        // NaN policy (docs/numerics.md): a non-finite sample never enters a filter state; the
        // filters hold and the target is NaN, so the estimator refuses sample k by name.
        let y = if ok == 0 { T::lit(f64::NAN) } else { y };
        Regression { k, phi, y }
    }

    /// The auxiliary model (trait docs): the target of this structure is the raw y(k) and φ(k)
    /// holds data up to k − 1 (y = δ²y_f + e1·δy_f + e0·y_f at every sample, in every form), so
    /// x̂(k) = φ_x(k)ᵀθ with φ_x from the auxiliary state is the model θ's output driven by u
    /// (with the offset regressor: its filtered 1 included). The same φ and advance as
    /// [`ModelStructure::regress`]; no allocation.
    #[inline]
    fn auxiliary_regress(
        &self,
        st: &mut SecondOrderState<T>,
        k: u64,
        u: T,
        theta: &PVec<T, O::Np3>,
    ) -> Result<Regression<T, O::Np3>, FdiError>
    where
        DefaultAllocator: ParamAlloc<O::Np3>,
    {
        let mut phi = PVec::<T, O::Np3>::zeros();
        for (p, v) in phi.iter_mut().zip(self.phi_of(st)) {
            *p = v;
        }
        let x = phi.dot(theta);
        if !(u.is_finite() && x.is_finite()) {
            // NaN policy: a non-finite value never enters a filter state.
            return Ok(Regression {
                k,
                phi,
                y: T::lit(f64::NAN),
            });
        }
        self.advance(st, u, x);
        Ok(Regression { k, phi, y: x })
    }

    fn sample_scale(&self) -> [f64; 2] {
        self.scale.map_or([1.0, 1.0], |s| s.sample)
    }

    fn model_parameters(&self, theta: &PVec<T, O::Np3>, out: &mut [f64])
    where
        DefaultAllocator: ParamAlloc<O::Np3>,
    {
        let mut th = [0.0; 4];
        for (t, v) in th.iter_mut().zip(theta.iter()) {
            *t = v.to_f64();
        }
        ScaleInfo::unscale(&self.scale, &mut th);
        let n = if O::ON { 4 } else { 3 };
        fdi_traits::real::copy_to_f64(out, &self.model_of(&th)[..n]);
    }
}
