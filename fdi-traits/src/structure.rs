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
