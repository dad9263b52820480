//! Statistical residual tests ("residual evaluation" in FDI terms).

use alloc::boxed::Box;
use core::any::Any;

use crate::real::Real;
use crate::signal::{Decision, Observation};

/// A statistical test on the residual stream. Object-safe: a bank of heterogeneous tests is a
/// `Vec<Box<dyn ResidualTest<T>>>`. The scalar is a trait *parameter* so that `dyn ResidualTest<f32>`
/// can be named.
///
/// A detection is a [`Decision`] value, never an error. Non-finite residuals yield
/// [`Decision::Invalid`] and leave the test's state unchanged.
///
/// # A minimal implementation
/// A fixed threshold on |ε|:
/// ```
/// use fdi_traits::{Bounds, Decision, Observation, ResidualTest};
/// struct Limit { h: f64 }
/// impl ResidualTest<f64> for Limit {
///     fn name(&self) -> &str { "limit" }
///     fn update(&mut self, obs: &Observation<'_, f64>) -> Decision {
///         let e = obs.innovation.error;
///         if !e.is_finite() { return Decision::Invalid; }
///         Decision::classify(e.abs(), Bounds::upper(self.h))
///     }
///     fn reset(&mut self) {}
/// }
/// let mut t = Limit { h: 3.0 };
/// assert!(!t.update(&Observation::of_residual(0, 1.0)).is_alarm());
/// assert!(t.update(&Observation::of_residual(1, -4.0)).is_alarm());
/// assert_eq!(t.update(&Observation::of_residual(2, f64::NAN)), Decision::Invalid);
/// ```
pub trait ResidualTest<T: Real>: Send {
    /// Short name for reports and CSV columns (e.g. `"chi2"`).
    fn name(&self) -> &str;
    /// Processes one observation and decides.
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision;
    /// Returns to the state after construction (warm-up again).
    fn reset(&mut self);
    /// True if the test reads `Observation::covariance` (the runner provides P only then).
    fn needs_covariance(&self) -> bool {
        false
    }
    /// This test as [`Any`], so that its [lock-step form](ResidualTest::lanes) can recognise the
    /// same test of the other lanes. Default `None` (no lock-step form).
    fn as_any(&self) -> Option<&dyn Any> {
        None
    }
    /// The lock-step form of this test (lane 0) and `others` (lanes 1, 2, …: the same test of
    /// other runs, each in its own state): a [`LaneTest`] that from now on advances every lane at
    /// once, lane `l` starting from the state of its test. Default `None`: the lanes engine calls
    /// each lane's test itself — a test never has to know about lanes.
    fn lanes(&self, others: &[&dyn ResidualTest<T>]) -> Option<Box<dyn LaneTest<T>>> {
        let _ = others;
        None
    }
}

/// Several runs' copies of one residual test advanced together, one run per lane (the lock-step
/// lanes engine of the application), built by [`ResidualTest::lanes`].
///
/// # Contract
/// `update` writes into `out[l]` exactly — to the bit — the decision lane `l`'s own test would
/// return for `obs[l]`, for every sequence of observations (missing samples, a lane whose state
/// leaves the others', a reference that fails), `obs.len() == out.len()` being the number of lanes
/// it was built for. How it keeps that promise is its own affair: arithmetic over
/// [`Arith`](crate::Arith) lanes, masks, or going on lane by lane where the lanes part.
///
/// # A minimal implementation
/// The fixed threshold on |ε| of [`ResidualTest`]'s example, now with a lock-step form (the test
/// is stateless, so the lanes form just applies it lane by lane without the per-lane virtual call):
/// ```
/// use std::any::Any;
/// use fdi_traits::{Bounds, Decision, LaneTest, Observation, ResidualTest};
/// #[derive(Clone)]
/// struct Limit { h: f64 }
/// impl Limit {
///     fn decide(&self, e: f64) -> Decision {
///         if !e.is_finite() { return Decision::Invalid; }
///         Decision::classify(e.abs(), Bounds::upper(self.h))
///     }
/// }
/// impl ResidualTest<f64> for Limit {
///     fn name(&self) -> &str { "limit" }
///     fn update(&mut self, obs: &Observation<'_, f64>) -> Decision {
///         self.decide(obs.innovation.error)
///     }
///     fn reset(&mut self) {}
///     fn as_any(&self) -> Option<&dyn Any> { Some(self) }
///     fn lanes(&self, others: &[&dyn ResidualTest<f64>]) -> Option<Box<dyn LaneTest<f64>>> {
///         let mut lanes = vec![self.clone()];
///         for o in others {
///             lanes.push(o.as_any()?.downcast_ref::<Limit>()?.clone()); // not a Limit: no lanes
///         }
///         Some(Box::new(LimitLanes(lanes)))
///     }
/// }
/// struct LimitLanes(Vec<Limit>);
/// impl LaneTest<f64> for LimitLanes {
///     fn update(&mut self, obs: &[Observation<'_, f64>], out: &mut [Decision]) {
///         for ((t, o), d) in self.0.iter().zip(obs).zip(out) {
///             *d = t.decide(o.innovation.error);
///         }
///     }
/// }
/// let (a, b) = (Limit { h: 3.0 }, Limit { h: 1.0 });
/// let mut lanes = a.lanes(&[&b]).unwrap();
/// let mut out = [Decision::Warmup; 2];
/// lanes.update(&[Observation::of_residual(0, 2.0), Observation::of_residual(0, 2.0)], &mut out);
/// assert!(!out[0].is_alarm() && out[1].is_alarm());
/// ```
pub trait LaneTest<T: Real>: Send {
    /// One sample of every lane (the contract is in the trait docs).
    fn update(&mut self, obs: &[Observation<'_, T>], out: &mut [Decision]);
}

impl<T: Real, R: ResidualTest<T> + ?Sized> ResidualTest<T> for Box<R> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        (**self).update(obs)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn needs_covariance(&self) -> bool {
        (**self).needs_covariance()
    }
    fn as_any(&self) -> Option<&dyn Any> {
        (**self).as_any()
    }
    fn lanes(&self, others: &[&dyn ResidualTest<T>]) -> Option<Box<dyn LaneTest<T>>> {
        (**self).lanes(others)
    }
}
