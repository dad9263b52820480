//! The lock-step lanes engine (issue 13): [`WIDTH`] runs of one study point through one
//! detector chain, one run per lane, with results identical to the scalar engine's.
//!
//! What runs in lock-step is the structure and the estimator — the per-sample chain written once
//! over [`fdi_traits::Arith`] ([`SecondOrder::regress_lanes`], [`RlsLanes`]), so lane `i` is bit
//! for bit the scalar run `i` — and the residual tests that have a lock-step form
//! ([`ResidualTest::lanes`]: the window tests χ², Fisher, Student, one window of lane sums). The
//! signal sources come as one [`LaneSource`]: a study's simulated runs step their plants together
//! where the plant has a lock-step form (`fdi::sim::SimSource::into_lanes`, [`fdi_traits::Plant::lanes`]:
//! the closed-loop MLV's controller and ZOH step over `Arith`, each lane with its own excitation,
//! noise stream, sensor and parameter faults), any other source runs per lane ([`EachLane`]). The
//! rest stays the scalar code, per lane: the tests without a lock-step form and the observers that
//! reduce a run to its row (each lane has its own scalar [`Detector`], whose post-processing `Post`
//! the scalar step also calls). So a plant or residual test needs no lane kernel, and a structure or
//! estimator without one simply is not grouped ([`group`] returns `None`: the study runs through
//! the scalar engine).
//!
//! Supported in lock-step: f64 detectors with the `paper2`/second-order structure
//! ([`SecondOrder`], delta or shift form, with or without the offset regressor) and the `rls`
//! estimator in its symmetric update with exponential forgetting (or none), no Cholesky interval
//! ([`RlsLanes::from_rls`]), and an estimator that does not read the excitation.
//!
//! A branch that the lanes cannot take together ends the lock-step computation: any guard of the
//! estimator ([`fdi_estimators::LaneFallback`]), any error of a source or an observer. The study
//! then runs the whole group again through the scalar engine, which reproduces exactly what the
//! scalar engine does — the same rows, or the same error naming the same run index.

use std::any::Any;
use std::sync::Arc;

use nalgebra::{Const, SMatrix, SVector};

use fdi_delta::structure::{Mapped, NoOffset, Offset, SecondOrder, SecondOrderState, WithOffset};
use fdi_estimators::{AnyModifier, Rls, RlsForm, RlsLanes};
use fdi_traits::{
    Decision, Delta, Form, GuardCounters, Innovation, LaneTest, Lanes, ModelStructure, Observation,
    PhysicalMap, ResidualTest, Shift,
};

use crate::detector::{Detector, Observer, Sample, Source};
use crate::error::AppError;

/// The instruction set the lanes engine's loop runs with on this machine, as pulp's run-time
/// detection finds it: `x86-64-v3` (AVX2: one 256-bit register holds the four f64 lanes),
/// `x86-64-v4` (AVX-512), `aarch64-neon`, or `baseline` (the build's own target features, e.g.
/// SSE2 on any x86-64).
pub fn instruction_set() -> &'static str {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    {
        #[allow(unreachable_patterns)]
        match pulp::Arch::new() {
            pulp::Arch::V3(_) => "x86-64-v3",
            pulp::Arch::Scalar => "baseline",
            _ => "x86-64-v4",
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        #[allow(unreachable_patterns)]
        match pulp::Arch::new() {
            pulp::Arch::Scalar => "baseline",
            _ => "aarch64-neon",
        }
    }
    #[cfg(not(any(target_arch = "x86", target_arch = "x86_64", target_arch = "aarch64")))]
    {
        "baseline"
    }
}

/// Runs `f` compiled (when inlined) for the widest instruction set found at run time — the
/// dispatch the group loop uses, for callers that time lane kernels directly (the benches).
#[inline(always)]
pub fn with_widest_isa<R>(f: impl FnOnce() -> R) -> R {
    struct Op<F>(F);
    impl<R, F: FnOnce() -> R> pulp::WithSimd for Op<F> {
        type Output = R;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _: S) -> R {
            (self.0)()
        }
    }
    pulp::Arch::new().dispatch(Op(f))
}

/// Runs per group (lanes). Four f64 lanes: one AVX2 register, two SSE2/NEON registers.
pub const WIDTH: usize = 4;

type Lane = Lanes<f64, WIDTH>;

/// Why a group left lock-step (the caller reruns it through the scalar engine).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GroupFallback {
    /// Sample index.
    pub k: u64,
    /// What ended it.
    pub reason: String,
}

/// The signal sources of a group's lanes: sample k of every lane at once.
pub trait LaneSource {
    /// Number of lanes (≤ [`WIDTH`]).
    fn width(&self) -> usize;
    /// Delivers sample k of every lane into `out[l]` (`out.len() == width()`; called for
    /// k = 0, 1, … in order). An error of any lane ends the group's lock-step run.
    fn next(&mut self, k: u64, out: &mut [Sample]) -> Result<(), AppError>;
    /// True when the lanes' plants step in lock-step ([`fdi_traits::Plant::lanes`]) rather than
    /// one source after the other. Default `false`.
    fn plants_in_lock_step(&self) -> bool {
        false
    }
}

/// Any sources, one per lane, each delivering its own samples ([`Source::next`]).
pub struct EachLane<S>(pub Vec<S>);

impl<S: Source> LaneSource for EachLane<S> {
    fn width(&self) -> usize {
        self.0.len()
    }
    #[inline]
    fn next(&mut self, k: u64, out: &mut [Sample]) -> Result<(), AppError> {
        for (src, s) in self.0.iter_mut().zip(out) {
            *s = src.next(k)?;
        }
        Ok(())
    }
}

/// Up to [`WIDTH`] runs in lock-step, built fresh for one group (like a scalar detector for one
/// run).
pub trait GroupDetector {
    /// Runs the next `steps` samples (k = samples run so far, …) of lane `l` of `src` through lane
    /// `l` (`src.width() ≤ WIDTH`, the same on every call), calling lane `l`'s observers `obs[l]`
    /// after each sample. A run is one call with all its samples; the benches call it in batches.
    fn run(
        &mut self,
        src: &mut dyn LaneSource,
        steps: u64,
        obs: &mut [Vec<&mut dyn Observer>],
    ) -> Result<(), GroupFallback>;
    /// Physical parameters of θ (f64 values) through lane `l`'s structure.
    fn physical_of(&self, l: usize, theta: &[f64]) -> Result<Vec<f64>, fdi_traits::FdiError>;
    /// Lane `l`'s estimator counters.
    fn counters(&self, l: usize) -> GuardCounters;
}

type Model<F, O> = Mapped<SecondOrder<f64, F, O>, Arc<dyn PhysicalMap>>;
type Est<FE, const N: usize> = Rls<f64, Const<N>, FE, AnyModifier<f64, Const<N>>>;

struct LaneGroup<F: Form, O: Offset<Np3 = Const<N>>, FE: RlsForm, const N: usize> {
    dets: Vec<Detector<Model<F, O>, Est<FE, N>>>,
    rls: RlsLanes<f64, N, WIDTH>,
    model: SecondOrder<f64, F, O>,
    st: SecondOrderState<Lane>,
    /// The bank's tests that have a lock-step form (bank index, the form over every lane); the
    /// others run per lane in each detector's `Post`.
    tests: Vec<(usize, Box<dyn LaneTest<f64>>)>,
    /// Samples run so far.
    k: u64,
}

/// The lock-step group of `dets` (one fresh detector per lane, [`WIDTH`] of them, all of one
/// model choice), or `None` if their type has no lock-step form (module docs).
pub fn group(dets: Vec<Box<dyn Any>>) -> Option<Box<dyn GroupDetector>> {
    if dets.len() != WIDTH {
        return None;
    }
    macro_rules! try_type {
        ($f:ty, $o:ty, $fe:ty, $n:literal) => {
            if dets[0].is::<Detector<Model<$f, $o>, Est<$fe, $n>>>() {
                return LaneGroup::<$f, $o, $fe, $n>::boxed(dets);
            }
        };
    }
    try_type!(Delta, NoOffset, Delta, 3);
    try_type!(Delta, WithOffset, Delta, 4);
    try_type!(Shift, NoOffset, Shift, 3);
    try_type!(Shift, WithOffset, Shift, 4);
    None
}

impl<F: Form, O: Offset<Np3 = Const<N>>, FE: RlsForm, const N: usize> LaneGroup<F, O, FE, N> {
    fn boxed(dets: Vec<Box<dyn Any>>) -> Option<Box<dyn GroupDetector>> {
        let dets: Vec<Detector<Model<F, O>, Est<FE, N>>> = dets
            .into_iter()
            .map(|d| d.downcast().ok().map(|b| *b))
            .collect::<Option<_>>()?;
        if dets[0].needs_scalar_engine() {
            return None;
        }
        let rls = RlsLanes::from_rls(dets[0].estimator())?;
        let model = dets[0].model().inner().clone();
        let mut dets = dets;
        let tests = lane_tests(&mut dets);
        Some(Box::new(LaneGroup {
            rls,
            model,
            st: SecondOrderState::<Lane>::zero(),
            tests,
            k: 0,
            dets,
        }))
    }
}

/// The lock-step forms of the bank's tests ([`ResidualTest::lanes`] of lane 0's test with the other
/// lanes' copies), each handed over by the lanes' `Post`s; tests without one stay there.
fn lane_tests<M, E>(dets: &mut [Detector<M, E>]) -> Vec<(usize, Box<dyn LaneTest<f64>>)>
where
    M: ModelStructure<T = f64>,
    E: fdi_traits::Estimator<T = f64, Np = M::Np>,
    nalgebra::DefaultAllocator: fdi_traits::ParamAlloc<M::Np>,
{
    let Some((first, rest)) = dets.split_first_mut() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let bank = first.lane_parts().2.tests();
    for (i, t) in bank.iter().enumerate().take(64) {
        let others: Vec<&dyn ResidualTest<f64>> = rest
            .iter_mut()
            .map(|d| &*d.lane_parts().2.tests()[i])
            .collect();
        if let Some(lt) = t.lanes(&others) {
            out.push((i, lt));
        }
    }
    let mask = out.iter().fold(0u64, |m, (i, _)| m | 1 << i);
    for d in dets.iter_mut() {
        d.lane_parts().2.set_lane_decided(mask);
    }
    out
}

impl<F: Form, O: Offset<Np3 = Const<N>>, FE: RlsForm, const N: usize> GroupDetector
    for LaneGroup<F, O, FE, N>
{
    fn run(
        &mut self,
        src: &mut dyn LaneSource,
        steps: u64,
        obs: &mut [Vec<&mut dyn Observer>],
    ) -> Result<(), GroupFallback> {
        /// The loop below compiled inside pulp's `#[target_feature]` context of the instruction set
        /// found at run time (module docs, "Instruction set").
        struct Op<'a, 'b, 'c, G> {
            group: &'a mut G,
            src: &'a mut (dyn LaneSource + 'b),
            steps: u64,
            obs: &'a mut [Vec<&'c mut dyn Observer>],
        }
        impl<F: Form, O: Offset<Np3 = Const<N>>, FE: RlsForm, const N: usize> pulp::WithSimd
            for Op<'_, '_, '_, LaneGroup<F, O, FE, N>>
        {
            type Output = Result<(), GroupFallback>;
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
                self.group.run_loop(self.src, self.steps, self.obs)
            }
        }
        pulp::Arch::new().dispatch(Op {
            group: self,
            src,
            steps,
            obs,
        })
    }

    fn physical_of(&self, l: usize, theta: &[f64]) -> Result<Vec<f64>, fdi_traits::FdiError> {
        self.dets[l].physical_of(theta)
    }

    fn counters(&self, l: usize) -> GuardCounters {
        self.rls.counters(l)
    }
}

impl<F: Form, O: Offset<Np3 = Const<N>>, FE: RlsForm, const N: usize> LaneGroup<F, O, FE, N> {
    #[inline(always)]
    fn run_loop(
        &mut self,
        src: &mut dyn LaneSource,
        steps: u64,
        obs: &mut [Vec<&mut dyn Observer>],
    ) -> Result<(), GroupFallback> {
        let used = src.width();
        assert!(
            used <= WIDTH && obs.len() == used,
            "a group has at most WIDTH runs"
        );
        let fallback = |k: u64, reason: String| Err(GroupFallback { k, reason });
        let model = &self.model;
        let st = &mut self.st;
        let scale = self.dets[0].model().sample_scale();
        let mut samples = [Sample {
            w: 0.0,
            u: 0.0,
            y: 0.0,
        }; WIDTH];
        let used_mask: u64 = (1 << used) - 1;
        // Each lane's tests run while its observers read decisions; the lock-step tests while any
        // lane's do ([`Observer::decisions_until`]).
        let mut tests_until = 0;
        let k0 = self.k;
        for (det, lane_obs) in self.dets.iter_mut().zip(obs.iter()) {
            tests_until = tests_until.max(det.lane_parts().2.begin(lane_obs, k0));
        }
        for k in k0..k0 + steps {
            self.k = k + 1;
            let mut u = Lane::splat(0.0);
            let mut y = Lane::splat(0.0);
            let mut missing = 0u64;
            if let Err(e) = src.next(k, &mut samples[..used]) {
                return fallback(k, format!("source: {e}"));
            }
            for (l, s) in samples[..used].iter().enumerate() {
                (u.0[l], y.0[l]) = crate::detector::adc::<f64>(scale, s.u, s.y);
                if !(s.u.is_finite() && s.y.is_finite()) {
                    missing |= 1 << l;
                }
            }
            let (phi, ok) = model.regress_lanes(st, u, y);
            let active = ok & used_mask & !missing;
            let phi_n: [Lane; N] = core::array::from_fn(|i| phi[i]);
            let (e, den) = match self.rls.update(k, &phi_n, y, active) {
                Ok(r) => r,
                Err(f) => {
                    return fallback(
                        k,
                        format!("estimator guard `{}` in lanes {:#b}", f.guard, f.lanes),
                    );
                }
            };
            let theta = self.rls.theta();
            let p = self.rls.p();
            // Each lane's innovation, θ̂ and (if a test reads it) P; lanes past `used` repeat
            // lane 0, so that a lock-step test's spare lanes stay in step with it.
            let src = |l: usize| if l < used { l } else { 0 };
            let innov: [Innovation<f64>; WIDTH] = core::array::from_fn(|l| {
                let l = src(l);
                if missing >> l & 1 != 0 {
                    Innovation::missing(k)
                } else {
                    Innovation {
                        k,
                        error: e.0[l],
                        scale: den.0[l],
                    }
                }
            });
            let th: [SVector<f64, N>; WIDTH] =
                core::array::from_fn(|l| SVector::from_fn(|i, _| theta[i].0[src(l)]));
            let cov: Option<[SMatrix<f64, N, N>; WIDTH]> = self.dets[0]
                .lane_parts()
                .2
                .needs_cov()
                .then(|| core::array::from_fn(|l| SMatrix::from_fn(|i, j| p[j][i].0[src(l)])));
            if !self.tests.is_empty() && k < tests_until {
                let views: [Observation<'_, f64>; WIDTH] = core::array::from_fn(|l| Observation {
                    innovation: innov[l],
                    theta: th[l].as_slice(),
                    covariance: cov.as_ref().map(|c| c[l].as_slice()),
                });
                let mut out = [Decision::Warmup; WIDTH];
                for (i, t) in self.tests.iter_mut() {
                    t.update(&views, &mut out);
                    for (det, d) in self.dets.iter_mut().zip(&out).take(used) {
                        det.lane_parts().2.set_decision(*i, *d);
                    }
                }
            }
            for (l, (det, lane_obs)) in self.dets.iter_mut().zip(obs.iter_mut()).enumerate() {
                if l >= used {
                    break;
                }
                let is_missing = missing >> l & 1 != 0;
                let (m, _, post, count) = det.lane_parts();
                if is_missing {
                    *count += 1;
                }
                let view = post.finish(
                    m,
                    k,
                    is_missing,
                    |out| {
                        for (o, p) in out.iter_mut().zip(&phi) {
                            *o = p.0[l];
                        }
                    },
                    innov[l],
                    &th[l],
                    cov.as_ref().map(|c| &c[l]),
                );
                for o in lane_obs.iter_mut() {
                    if let Err(e) = o.on_step(&samples[l], &view) {
                        return fallback(k, format!("observer of lane {l}: {e}"));
                    }
                }
                post.observed(lane_obs, k);
            }
        }
        Ok(())
    }
}
