//! Identification model structures: signals → (φ, y), and θ → model and physical parameters.
//!
//! A [`ModelStructure`] is plant-agnostic: it knows its regression and its model parameters. The map
//! from model to physical parameters (SPEC 6) belongs to the plant the structure models and is a
//! [`PhysicalMap`]; fdi-delta's `Mapped` combines the two into one structure.

use alloc::boxed::Box;
use alloc::sync::Arc;

use nalgebra::{DefaultAllocator, Dim};

use crate::dims::{PVec, ParamAlloc};
use crate::error::FdiError;
use crate::real::Real;
use crate::signal::{NamedValues, Regression};

/// Static description of a model structure: names for reports, CSV columns and isolation.
#[derive(Clone, Debug, PartialEq)]
pub struct StructureInfo {
    /// Short name, e.g. `"paper2"`.
    pub name: &'static str,
    /// Names of the entries of θ, e.g. `["e1-a1", "e0-a0", "b0"]`.
    pub theta_names: &'static [&'static str],
    /// Names of the model parameters derived from θ, e.g. `["a0", "a1", "b0"]`.
    pub model_names: &'static [&'static str],
    /// Names of the physical parameters derived from θ, e.g. `["R", "L0", "kz"]` (may be empty).
    pub physical_names: &'static [&'static str],
    /// Samples before the filter states carry information (used to refuse too-short records).
    pub warmup: u64,
}

/// A model made linear in its parameters, y(k) = φ(k)ᵀθ + e(k).
///
/// The structure is an immutable description shared by many runs; its per-run filter state lives
/// outside it in [`ModelStructure::State`]. The δ-versus-shift arithmetic of the state-variable filters
/// lives inside [`ModelStructure::regress`] and nowhere else.
///
/// # A minimal implementation
/// A static gain y = θ·u (no filters):
/// ```
/// use fdi_traits::{ModelStructure, PVec, Regression, StructureInfo};
/// use nalgebra::{Const, Vector1};
/// struct Gain { info: StructureInfo }
/// impl ModelStructure for Gain {
///     type T = f64;
///     type Np = Const<1>;
///     type State = ();
///     fn info(&self) -> &StructureInfo { &self.info }
///     fn n_params(&self) -> Const<1> { Const }
///     fn init_state(&self) {}
///     fn regress(&self, _st: &mut (), k: u64, u: f64, y: f64) -> Regression<f64, Const<1>> {
///         Regression { k, phi: Vector1::new(u), y }
///     }
/// }
/// let g = Gain { info: StructureInfo { name: "gain", theta_names: &["g"], model_names: &["g"],
///                                      physical_names: &[], warmup: 0 } };
/// let r = g.regress(&mut g.init_state(), 0, 2.0, 6.0);
/// assert_eq!(r.phi[0], 2.0);
/// let mut out = [0.0];
/// g.model_parameters(&Vector1::new(3.0), &mut out);
/// assert_eq!(out, [3.0]);
/// ```
pub trait ModelStructure {
    /// Detector scalar.
    type T: Real;
    /// Parameter dimension: `Const<N>` for the paper's models, `Dyn` for large ones.
    type Np: Dim;
    /// Per-run filter state.
    type State: Clone + Send;

    /// Names and warm-up.
    fn info(&self) -> &StructureInfo;
    /// Number of parameters.
    fn n_params(&self) -> Self::Np;
    /// Filter state at rest (all deviation states zero, SPEC 3.4).
    fn init_state(&self) -> Self::State;
    /// Builds φ(k) from the filter states (data up to k − 1), pairs it with the target y(k), then
    /// advances the filters with u(k) and y(k) (SPEC 3.4, steps 3 and 5).
    fn regress(
        &self,
        st: &mut Self::State,
        k: u64,
        u: Self::T,
        y: Self::T,
    ) -> Regression<Self::T, Self::Np>
    where
        DefaultAllocator: ParamAlloc<Self::Np>;

    /// One sample of the **auxiliary model** of instrumental-variable estimators (the noise-free
    /// output of the model θ driven by the input alone): builds φ_x(k) from the auxiliary filter
    /// state `st` (data up to k − 1), computes the simulated output x̂(k) = φ_x(k)ᵀθ, then advances
    /// `st` with (u(k), x̂(k)) exactly as [`ModelStructure::regress`] advances the measured state
    /// with (u(k), y(k)). Returns `Regression { k, phi: φ_x(k), y: x̂(k) }`; φ_x(k) is the
    /// instrument ζ(k) of an auxiliary-model IV (`Estimator::update_with_instruments`).
    ///
    /// **Only a structure whose target is the raw measured output may implement it**: the method
    /// is correct when y(k) = φ(k)ᵀθ + e(k) holds with φ(k) built from states holding data up to
    /// k − 1 only (then the recursion above *is* the simulation of the model θ: x̂ satisfies the
    /// model's difference equation driven by u). A structure whose target is a filtered output, or
    /// whose φ(k) reads y(k), has no such form.
    ///
    /// NaN policy: if u(k) or x̂(k) is not finite, `st` is not advanced and the returned target is
    /// NaN (the caller restarts the auxiliary state).
    ///
    /// Default: [`FdiError::Unsupported`] naming the structure, so an auxiliary-model estimator on
    /// a structure that did not opt in fails with a typed error, never silently.
    ///
    /// ```
    /// use fdi_traits::{FdiError, ModelStructure, PVec, Regression, StructureInfo};
    /// use nalgebra::{Const, Vector1, Vector2};
    /// // First-order ARX y(k) = a·y(k−1) + b·u(k−1) + e(k): φ(k) = [y(k−1), u(k−1)] from the
    /// // state (data up to k − 1), target the raw y(k).
    /// struct Arx1 { info: StructureInfo }
    /// impl ModelStructure for Arx1 {
    ///     type T = f64;
    ///     type Np = Const<2>;
    ///     type State = [f64; 2];
    ///     fn info(&self) -> &StructureInfo { &self.info }
    ///     fn n_params(&self) -> Const<2> { Const }
    ///     fn init_state(&self) -> [f64; 2] { [0.0; 2] }
    ///     fn regress(&self, st: &mut [f64; 2], k: u64, u: f64, y: f64) -> Regression<f64, Const<2>> {
    ///         let phi = Vector2::new(st[0], st[1]);
    ///         if u.is_finite() && y.is_finite() { *st = [y, u]; }
    ///         Regression { k, phi, y: if u.is_finite() { y } else { f64::NAN } }
    ///     }
    ///     fn auxiliary_regress(&self, st: &mut [f64; 2], k: u64, u: f64, theta: &Vector2<f64>)
    ///         -> Result<Regression<f64, Const<2>>, FdiError> {
    ///         // the same φ, from the auxiliary state; x̂ = φᵀθ; advance with (u, x̂)
    ///         let phi = Vector2::new(st[0], st[1]);
    ///         let x = phi.dot(theta);
    ///         if !(u.is_finite() && x.is_finite()) {
    ///             return Ok(Regression { k, phi, y: f64::NAN });
    ///         }
    ///         *st = [x, u];
    ///         Ok(Regression { k, phi, y: x })
    ///     }
    /// }
    /// let info = StructureInfo { name: "arx1", theta_names: &["a", "b"], model_names: &["a", "b"],
    ///                            physical_names: &[], warmup: 1 };
    /// let s = Arx1 { info: info.clone() };
    /// let theta = Vector2::new(0.5, 2.0);
    /// let mut st = s.init_state();
    /// let x: Vec<f64> = (0..4)
    ///     .map(|k| s.auxiliary_regress(&mut st, k, 1.0, &theta).map(|r| r.y))
    ///     .collect::<Result<_, _>>()?;
    /// assert_eq!(x, [0.0, 2.0, 3.0, 3.5]); // the step response of 2/(z − 0.5)
    ///
    /// // A structure that does not implement it: a typed error naming it.
    /// struct Plain { info: StructureInfo }
    /// impl ModelStructure for Plain {
    ///     type T = f64;
    ///     type Np = Const<1>;
    ///     type State = ();
    ///     fn info(&self) -> &StructureInfo { &self.info }
    ///     fn n_params(&self) -> Const<1> { Const }
    ///     fn init_state(&self) {}
    ///     fn regress(&self, _: &mut (), k: u64, u: f64, y: f64) -> Regression<f64, Const<1>> {
    ///         Regression { k, phi: Vector1::new(u), y }
    ///     }
    /// }
    /// let p = Plain { info: StructureInfo { name: "plain", theta_names: &["g"], model_names: &["g"],
    ///                                     ..info } };
    /// match p.auxiliary_regress(&mut (), 0, 1.0, &Vector1::new(1.0)) {
    ///     Err(FdiError::Unsupported { what: "auxiliary model", reason }) => {
    ///         assert!(reason.contains("`plain`"))
    ///     }
    ///     other => panic!("{other:?}"),
    /// }
    /// # Ok::<(), FdiError>(())
    /// ```
    fn auxiliary_regress(
        &self,
        st: &mut Self::State,
        k: u64,
        u: Self::T,
        theta: &PVec<Self::T, Self::Np>,
    ) -> Result<Regression<Self::T, Self::Np>, FdiError>
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        let _ = (st, k, u, theta);
        Err(FdiError::Unsupported {
            what: "auxiliary model",
            reason: alloc::format!(
                "structure `{}` has no auxiliary-model form (instruments from a simulated model need a structure whose target is the raw output); use instruments from the excitation or another structure",
                self.info().name
            ),
        })
    }

    /// Typical magnitudes `[u_s, y_s]` of the samples in scaled coordinates: the ADC boundary (the
    /// runner) divides u(k) and y(k) by them before the cast to `T`, and the target and residual are
    /// then in units of y_s (fixed point: fdi-delta's `Scaled`). Default `[1, 1]` (physical units).
    fn sample_scale(&self) -> [f64; 2] {
        [1.0, 1.0]
    }

    /// Writes the named model parameters (in `info().model_names` order) into `out`.
    /// Default: θ itself.
    fn model_parameters(&self, theta: &PVec<Self::T, Self::Np>, out: &mut [f64])
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        crate::real::copy_to_f64(out, theta.as_slice());
    }

    /// Writes the physical parameters (in `info().physical_names` order) into `out` (SPEC 6).
    /// Default: unsupported. Structures are plant-agnostic; a plant's [`PhysicalMap`] is attached
    /// with fdi-delta's `Mapped`, which implements this method.
    fn physical(&self, theta: &PVec<Self::T, Self::Np>, out: &mut [f64]) -> Result<(), FdiError>
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        let _ = (theta, out);
        Err(FdiError::Unsupported {
            what: "physical parameters",
            reason: alloc::format!("structure `{}` has no physical map", self.info().name),
        })
    }

    /// The model parameters as named values (allocates; for reports, not the per-sample path).
    fn model_named(&self, theta: &PVec<Self::T, Self::Np>) -> NamedValues
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        let names = self.info().model_names;
        let mut values = alloc::vec![0.0; names.len()];
        self.model_parameters(theta, &mut values);
        NamedValues { names, values }
    }

    /// The physical parameters as named values (allocates; for reports and isolation).
    fn physical_named(&self, theta: &PVec<Self::T, Self::Np>) -> Result<NamedValues, FdiError>
    where
        DefaultAllocator: ParamAlloc<Self::Np>,
    {
        let names = self.info().physical_names;
        let mut values = alloc::vec![0.0; names.len()];
        self.physical(theta, &mut values)?;
        Ok(NamedValues { names, values })
    }
}

/// Model parameters → physical parameters (SPEC 6). Supplied by the plant a structure models.
///
/// The map reads a prefix of the structure's model parameters (so an appended `"offset"` parameter
/// is ignored) and writes the physical ones. It must never return inf or NaN: a zero or non-finite
/// denominator estimate is an [`FdiError::Numerical`], an `out` of the wrong length an
/// [`FdiError::DimensionMismatch`]. Object-safe: `Arc<dyn PhysicalMap>` is a `PhysicalMap` too (as
/// are `&P` and `Box<P>`).
///
/// # A minimal implementation
/// A gain g = b0/a0 from the model parameters `a0, b0`:
/// ```
/// use fdi_traits::{FdiError, PhysicalMap};
/// use std::sync::Arc;
/// struct Gain;
/// impl PhysicalMap for Gain {
///     fn physical_names(&self) -> &'static [&'static str] { &["g"] }
///     fn model_names(&self) -> &'static [&'static str] { &["a0", "b0"] }
///     fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
///         if out.len() != 1 {
///             return Err(FdiError::DimensionMismatch { what: "gain output", expected: 1,
///                                                      found: out.len() });
///         }
///         if !(model[0].is_finite() && model[0] != 0.0) {
///             return Err(FdiError::numerical("gain map", format!("a0 = {} is unusable", model[0])));
///         }
///         out[0] = model[1] / model[0];
///         Ok(())
///     }
/// }
/// let mut out = [0.0];
/// Gain.physical(&[2.0, 6.0, 0.5], &mut out).unwrap(); // a trailing "offset" is ignored
/// assert_eq!(out, [3.0]);
/// assert!(Gain.physical(&[0.0, 6.0], &mut out).is_err());
/// let shared: Arc<dyn PhysicalMap> = Arc::new(Gain);
/// assert_eq!(shared.physical_names(), ["g"]);
/// ```
pub trait PhysicalMap: Send + Sync {
    /// Physical parameter names, in output order (e.g. `["R", "L0", "kz"]`).
    fn physical_names(&self) -> &'static [&'static str];
    /// The model parameter names the map reads, in order; must be a prefix of the structure's
    /// `model_names` (so an appended "offset" parameter is ignored).
    fn model_names(&self) -> &'static [&'static str];
    /// Writes the physical parameters of the model parameters `model` (at least
    /// `model_names().len()` values, structure order) into `out` (`physical_names().len()` values).
    fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError>;
}

macro_rules! forward_physical_map {
    ($($ty:ty),*) => {$(
        impl<P: PhysicalMap + ?Sized> PhysicalMap for $ty {
            #[inline]
            fn physical_names(&self) -> &'static [&'static str] {
                (**self).physical_names()
            }
            #[inline]
            fn model_names(&self) -> &'static [&'static str] {
                (**self).model_names()
            }
            #[inline]
            fn physical(&self, model: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
                (**self).physical(model, out)
            }
        }
    )*};
}

forward_physical_map!(&P, Box<P>, Arc<P>);
