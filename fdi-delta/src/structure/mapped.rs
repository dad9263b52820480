//! A structure plus a plant's physical map: [`Mapped`].

use alloc::format;
use alloc::vec;
use core::fmt;

use fdi_traits::{
    FdiError, ModelStructure, PVec, ParamAlloc, PhysicalMap, Regression, StructureInfo,
};
use nalgebra::DefaultAllocator;

/// Model parameters held on the stack by [`Mapped::physical`]; larger structures use the heap.
const STACK_MODEL: usize = 16;

/// A plant-agnostic [`ModelStructure`] `S` with the [`PhysicalMap`] `P` of the plant it models
/// (SPEC 6).
///
/// Everything is delegated to the inner structure (`regress` and `model_parameters` inline, so the
/// per-sample path costs the same as `S` alone); `info()` is the inner's with `physical_names` from
/// the map (and, with [`Mapped::named`], another name); `physical()` computes the inner's model
/// parameters and passes them to the map. The map reads a prefix of the model parameters, so a
/// trailing `"offset"` is ignored.
///
/// ```
/// use fdi_delta::structure::{Mapped, SecondOrder, SecondOrderConfig};
/// use fdi_traits::{Delta, FdiError, ModelStructure, PhysicalMap};
/// use nalgebra::Vector3;
///
/// /// The static gain b0/a0 of (δ² + a1δ + a0)y = b0·u.
/// struct DcGain;
/// impl PhysicalMap for DcGain {
///     fn physical_names(&self) -> &'static [&'static str] { &["gain"] }
///     fn model_names(&self) -> &'static [&'static str] { &["a0", "a1", "b0"] }
///     fn physical(&self, m: &[f64], out: &mut [f64]) -> Result<(), FdiError> {
///         if m[0] == 0.0 || !m[0].is_finite() {
///             return Err(FdiError::numerical("gain map", format!("a0 = {}", m[0])));
///         }
///         out[0] = m[2] / m[0];
///         Ok(())
///     }
/// }
/// let s = SecondOrder::<f64, Delta>::new(SecondOrderConfig::default())?;
/// let model = Mapped::named(s, DcGain, "gain2")?;
/// assert_eq!(model.info().name, "gain2");
/// assert_eq!(model.info().physical_names, ["gain"]);
/// // θ = [e1 − a1, e0 − a0, b0] with e1 = 600, e0 = 90000: a1 = 100, a0 = 4e4, b0 = 8e4
/// let phys = model.physical_named(&Vector3::new(500.0, 50_000.0, 80_000.0))?;
/// assert_eq!(phys.get("gain"), Some(2.0));
/// // a map that reads parameters the structure does not have is refused
/// struct Wrong;
/// impl PhysicalMap for Wrong {
///     fn physical_names(&self) -> &'static [&'static str] { &["x"] }
///     fn model_names(&self) -> &'static [&'static str] { &["c0"] }
///     fn physical(&self, _: &[f64], _: &mut [f64]) -> Result<(), FdiError> { Ok(()) }
/// }
/// let s = SecondOrder::<f64, Delta>::new(SecondOrderConfig::default())?;
/// assert!(matches!(Mapped::new(s, Wrong),
///                  Err(FdiError::InvalidConfig { field: "physical map", .. })));
/// # Ok::<(), FdiError>(())
/// ```
#[derive(Clone, PartialEq)]
pub struct Mapped<S, P> {
    inner: S,
    map: P,
    info: StructureInfo,
}

impl<S: ModelStructure, P: PhysicalMap> Mapped<S, P> {
    /// Attaches `map` to `inner`, keeping the inner's name.
    ///
    /// Errors ([`FdiError::InvalidConfig`], field `"physical map"`) unless `map.model_names()` is a
    /// prefix of `inner.info().model_names`.
    pub fn new(inner: S, map: P) -> Result<Self, FdiError> {
        let name = inner.info().name;
        Self::named(inner, map, name)
    }

    /// [`Mapped::new`] with another structure name in `info().name` (e.g. `"paper2"`).
    pub fn named(inner: S, map: P, name: &'static str) -> Result<Self, FdiError> {
        let have = inner.info().model_names;
        let want = map.model_names();
        if !have.starts_with(want) {
            return Err(FdiError::invalid(
                "physical map",
                format!(
                    "the map reads the model parameters {want:?}, which are not a prefix of \
                     structure `{}`'s {have:?}",
                    inner.info().name
                ),
            ));
        }
        let mut info = inner.info().clone();
        info.name = name;
        info.physical_names = map.physical_names();
        Ok(Mapped { inner, map, info })
    }

    /// The inner structure.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// The physical map.
    pub fn map(&self) -> &P {
        &self.map
    }
}

impl<S: fmt::Debug, P: PhysicalMap> fmt::Debug for Mapped<S, P> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mapped")
            .field("inner", &self.inner)
            .field("map_model_names", &self.map.model_names())
            .field("physical_names", &self.map.physical_names())
            .field("name", &self.info.name)
            .finish()
    }
}

impl<S: ModelStructure, P: PhysicalMap> ModelStructure for Mapped<S, P> {
    type T = S::T;
    type Np = S::Np;
    type State = S::State;

    #[inline]
    fn info(&self) -> &StructureInfo {
        &self.info
    }

    #[inline]
    fn n_params(&self) -> S::Np {
        self.inner.n_params()
    }

    #[inline]
    fn init_state(&self) -> S::State {
        self.inner.init_state()
    }

    #[inline]
    fn regress(&self, st: &mut S::State, k: u64, u: S::T, y: S::T) -> Regression<S::T, S::Np>
    where
        DefaultAllocator: ParamAlloc<S::Np>,
    {
        self.inner.regress(st, k, u, y)
    }

    #[inline]
    fn auxiliary_regress(
        &self,
        st: &mut S::State,
        k: u64,
        u: S::T,
        theta: &PVec<S::T, S::Np>,
    ) -> Result<Regression<S::T, S::Np>, FdiError>
    where
        DefaultAllocator: ParamAlloc<S::Np>,
    {
        self.inner.auxiliary_regress(st, k, u, theta)
    }

    fn sample_scale(&self) -> [f64; 2] {
        self.inner.sample_scale()
    }

    #[inline]
    fn model_parameters(&self, theta: &PVec<S::T, S::Np>, out: &mut [f64])
    where
        DefaultAllocator: ParamAlloc<S::Np>,
    {
        self.inner.model_parameters(theta, out)
    }

    /// The inner's model parameters through the map (SPEC 6). Allocates only for structures with
    /// more than 16 model parameters.
    fn physical(&self, theta: &PVec<S::T, S::Np>, out: &mut [f64]) -> Result<(), FdiError>
    where
        DefaultAllocator: ParamAlloc<S::Np>,
    {
        let n = self.inner.info().model_names.len();
        if n <= STACK_MODEL {
            let mut buf = [0.0; STACK_MODEL];
            self.inner.model_parameters(theta, &mut buf[..n]);
            self.map.physical(&buf[..n], out)
        } else {
            let mut buf = vec![0.0; n];
            self.inner.model_parameters(theta, &mut buf);
            self.map.physical(&buf, out)
        }
    }
}
