//! The third-order structure `full3` (SPEC 3.3; beyond the paper, needed for single faults).

use core::marker::PhantomData;

use fdi_traits::{
    FdiError, Form, ModelStructure, PVec, ParamAlloc, Real, Regression, StructureInfo,
};
use nalgebra::{DefaultAllocator, DimName};

use super::{DEFAULT_DT, DEFAULT_ETA, NoOffset, Offset, P0Scaling, ScaleInfo, Scaled};
use crate::svf::{Svf, SvfState};

/// Configuration of [`Full3`] (defaults: SPEC 7).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Full3Config {
    /// SVF rate η of E(δ) = (δ + η)³, 1/s (default 300).
    pub eta: f64,
    /// Sampling period, s (default 1e-4).
    pub dt: f64,
}

impl Default for Full3Config {
    fn default() -> Self {
        Full3Config {
            eta: DEFAULT_ETA,
            dt: DEFAULT_DT,
        }
    }
}

/// Per-run filter state of [`Full3`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Full3State<T: Real> {
    y: SvfState<T, 3>,
    u: SvfState<T, 3>,
    off: SvfState<T, 3>,
}

impl<T: Real> Full3State<T> {
    /// The raw output-filter state.
    pub fn y_filter(&self) -> &SvfState<T, 3> {
        &self.y
    }
    /// The raw input-filter state.
    pub fn u_filter(&self) -> &SvfState<T, 3> {
        &self.u
    }
}

/// `full3`: (δ³ + c2δ² + c1δ + c0)·Δz = d0·Δv, E = (δ + η)³, no prefilter;
/// φ(k) = [δ²z_f, δz_f, z_f, v_f](k) (+ offset), θ = [e2 − c2, e1 − c1, e0 − c0, d0] (+ offset).
///
/// A non-finite u(k) or y(k) leaves the filters unchanged and returns a NaN target (NaN policy,
/// docs/numerics.md).
///
/// Model names `c0, c1, c2, d0` (+ `offset`); no physical map (the plant brings one, e.g.
/// fdi-plants' `MlvFull3Map`; attach it with [`Mapped`](super::Mapped)). For the MLV's
/// `linearised` variant c2 = R/L0, c1 = −k_z/m + k_i²/(m L0), c0 = −k_z R/(m L0), d0 = −k_i/(m L0)
/// (SPEC 3.3).
///
/// ```
/// use fdi_delta::structure::{Full3, Full3Config};
/// use fdi_traits::{Delta, ModelStructure};
/// use nalgebra::Vector4;
/// let f = Full3::<f64, Delta>::new(Full3Config::default()).unwrap();
/// assert_eq!(f.e(), [900.0, 270_000.0, 27e6]); // E(δ) = (δ + 300)³
/// let (c2, c1, c0, d0) = (212.0, 222.0, -4.1e6, -444.0);
/// let theta = Vector4::new(900.0 - c2, 270_000.0 - c1, 27e6 - c0, d0);
/// let m = f.model_named(&theta);
/// assert_eq!(m.names, ["c0", "c1", "c2", "d0"]);
/// assert_eq!(m.values, [c0, c1, c2, d0]);
/// assert!(f.info().physical_names.is_empty() && f.physical_named(&theta).is_err());
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Full3<T, F, O = NoOffset> {
    cfg: Full3Config,
    svf: Svf<T, F, 3>,
    e: [f64; 3],
    info: StructureInfo,
    scale: Option<ScaleInfo<5>>,
    _o: PhantomData<O>,
}

static THETA: [&str; 5] = ["e2-c2", "e1-c1", "e0-c0", "d0", "offset"];
static MODEL: [&str; 5] = ["c0", "c1", "c2", "d0", "offset"];

impl<T: Real, F: Form, O: Offset> Full3<T, F, O> {
    /// Validates the configuration: dt finite > 0, η finite > 0 with 0 < η·dt < 2.
    pub fn new(cfg: Full3Config) -> Result<Self, FdiError> {
        let svf = Svf::<T, F, 3>::new(cfg.eta, cfg.dt)?;
        let np = if O::ON { 5 } else { 4 };
        let info = StructureInfo {
            name: if O::ON { "full3+offset" } else { "full3" },
            theta_names: &THETA[..np],
            model_names: &MODEL[..np],
            physical_names: &[],
            warmup: 3,
        };
        Ok(Full3 {
            e: svf.coefficients(),
            cfg,
            svf,
            info,
            scale: None,
            _o: PhantomData,
        })
    }

    /// The same structure in scaled coordinates for fixed point (module docs of
    /// [`structure`](super)): filters in ρ = δ/σ, samples divided by `s.u_s`, `s.y_s` at the ADC,
    /// θ_i = m_i·θ̃_i with m = [σ, σ², σ³, σ³·y_s/u_s] (+ σ³·y_s for the offset).
    pub fn scaled(mut self, s: Scaled) -> Result<Self, FdiError> {
        s.validate()?;
        let sigma = s.time.sigma(self.cfg.eta);
        self.svf = Svf::with_time_scale(self.cfg.eta, self.cfg.dt, sigma)?;
        let s3 = sigma * sigma * sigma;
        self.scale = Some(ScaleInfo {
            m: [sigma, sigma * sigma, s3, s3 * s.y_s / s.u_s, s3 * s.y_s],
            sample: [s.u_s, s.y_s],
        });
        Ok(self)
    }

    /// The configuration.
    pub fn config(&self) -> &Full3Config {
        &self.cfg
    }

    /// The SVF.
    pub fn svf(&self) -> &Svf<T, F, 3> {
        &self.svf
    }

    /// [e2, e1, e0] of E(δ) = δ³ + e2δ² + e1δ + e0 (exact, f64).
    pub fn e(&self) -> [f64; 3] {
        self.e
    }

    /// φ(k) from the states (data up to k − 1; SPEC 3.4 step 3).
    #[inline(always)]
    fn phi_of(&self, st: &Full3State<T>) -> PVec<T, O::Np4>
    where
        DefaultAllocator: ParamAlloc<O::Np4>,
    {
        let xy = self.svf.output(&st.y);
        let mut phi = PVec::<T, O::Np4>::zeros();
        phi[0] = xy[0];
        phi[1] = xy[1];
        phi[2] = xy[2];
        phi[3] = self.svf.filtered(&st.u);
        if O::ON {
            phi[4] = self.svf.filtered(&st.off);
        }
        phi
    }

    /// Advances the filters with the finite sample (u(k), y(k)) (SPEC 3.4 step 5).
    #[inline(always)]
    fn advance(&self, st: &mut Full3State<T>, u: T, y: T) {
        self.svf.step(&mut st.y, y);
        self.svf.step(&mut st.u, u);
        if O::ON {
            self.svf.step(&mut st.off, T::one());
        }
    }

    fn model_of(&self, th: &[f64; 5]) -> [f64; 5] {
        let off = if O::ON { th[4] } else { 0.0 };
        [
            self.e[2] - th[2],
            self.e[1] - th[1],
            self.e[0] - th[0],
            th[3],
            off,
        ]
    }

    /// P(0) diagonal for the delta form (SPEC 3.5): p0/sᵢ² with
    /// s = [y_s/η, y_s/η², y_s/η³, v_s/η³] (+ 1/η³ for the offset). For the shift form multiply by
    /// [`shift_p0_factor`](super::shift_p0_factor).
    pub fn p0_diagonal(&self, s: &P0Scaling) -> Result<PVec<T, O::Np4>, FdiError>
    where
        DefaultAllocator: ParamAlloc<O::Np4>,
    {
        s.validate()?;
        let eta = self.cfg.eta;
        let e3 = eta * eta * eta;
        let sc = [
            s.y_s / eta,
            s.y_s / (eta * eta),
            s.y_s / e3,
            s.v_s / e3,
            1.0 / e3,
        ];
        let mut p = [0.0; 5];
        for (pi, si) in p.iter_mut().zip(sc) {
            *pi = s.p0 / (si * si);
        }
        ScaleInfo::p0(&self.scale, &mut p);
        Ok(PVec::<T, O::Np4>::from_fn(|i, _| T::lit(p[i])))
    }
}

impl<T: Real, F: Form, O: Offset> ModelStructure for Full3<T, F, O> {
    type T = T;
    type Np = O::Np4;
    type State = Full3State<T>;

    fn info(&self) -> &StructureInfo {
        &self.info
    }

    fn n_params(&self) -> O::Np4 {
        O::Np4::name()
    }

    fn init_state(&self) -> Full3State<T> {
        Full3State {
            y: SvfState::zero(),
            u: SvfState::zero(),
            off: SvfState::zero(),
        }
    }

    #[inline]
    fn regress(&self, st: &mut Full3State<T>, k: u64, u: T, y: T) -> Regression<T, O::Np4>
    where
        DefaultAllocator: ParamAlloc<O::Np4>,
    {
        let phi = self.phi_of(st);
        // NaN policy: a non-finite sample never enters a filter state (see SecondOrder).
        if !(u.is_finite() && y.is_finite()) {
            return Regression {
                k,
                phi,
                y: T::lit(f64::NAN),
            };
        }
        self.advance(st, u, y);
        Regression { k, phi, y }
    }

    /// The auxiliary model (trait docs): the target is the raw y(k) and φ(k) holds data up to
    /// k − 1 (y = δ³y_f + e2·δ²y_f + e1·δy_f + e0·y_f), so x̂(k) = φ_x(k)ᵀθ from the auxiliary state
    /// is the model θ's output driven by u (offset included). The same φ and advance as
    /// [`ModelStructure::regress`]; no allocation.
    #[inline]
    fn auxiliary_regress(
        &self,
        st: &mut Full3State<T>,
        k: u64,
        u: T,
        theta: &PVec<T, O::Np4>,
    ) -> Result<Regression<T, O::Np4>, FdiError>
    where
        DefaultAllocator: ParamAlloc<O::Np4>,
    {
        let phi = self.phi_of(st);
        let x = phi.dot(theta);
        if !(u.is_finite() && x.is_finite()) {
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

    fn model_parameters(&self, theta: &PVec<T, O::Np4>, out: &mut [f64])
    where
        DefaultAllocator: ParamAlloc<O::Np4>,
    {
        let mut th = [0.0; 5];
        for (t, v) in th.iter_mut().zip(theta.iter()) {
            *t = v.to_f64();
        }
        ScaleInfo::unscale(&self.scale, &mut th);
        fdi_traits::real::copy_to_f64(out, &self.model_of(&th));
    }
}
