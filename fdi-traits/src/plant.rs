//! The simulated system.

use alloc::boxed::Box;
use core::any::Any;

use crate::error::FdiError;

/// A simulated plant: physical truth in `f64`, slice I/O, object-safe (`Box<dyn Plant>` works).
///
/// # Contract
/// [`Plant::step`] is called once per sample `k = 0, 1, 2, …`. It first writes the outputs *at* sample
/// `k` into `y` (measured before `u(k)` acts: plants are strictly proper), then advances the state from
/// `k` to `k + 1` holding `u(k)` constant over `[k·dt, (k+1)·dt)` (zero-order hold, SPEC 3.4). Faults are
/// part of the plant's construction (a [`FaultSchedule`](crate::FaultSchedule)); the step from `k` to
/// `k + 1` uses the faulty parameters when `k ≥ k_f`.
///
/// # A minimal implementation
/// ```
/// use fdi_traits::{FdiError, Plant};
/// /// x(k+1) = a·x(k) + u(k), y = x.
/// struct FirstOrder { a: f64, x: f64 }
/// impl Plant for FirstOrder {
///     fn dt(&self) -> f64 { 1e-3 }
///     fn n_inputs(&self) -> usize { 1 }
///     fn n_outputs(&self) -> usize { 1 }
///     fn step(&mut self, _k: u64, u: &[f64], y: &mut [f64], _rng: &mut dyn rand::Rng)
///         -> Result<(), FdiError> {
///         y[0] = self.x;
///         self.x = self.a * self.x + u[0];
///         Ok(())
///     }
///     fn reset(&mut self) { self.x = 0.0; }
/// }
/// # use rand::SeedableRng;
/// let mut p = FirstOrder { a: 0.5, x: 0.0 };
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let mut y = [0.0];
/// p.step(0, &[1.0], &mut y, &mut rng).unwrap();
/// p.step(1, &[0.0], &mut y, &mut rng).unwrap();
/// assert_eq!(y[0], 1.0);
/// ```
pub trait Plant: Send {
    /// Sampling period, s.
    fn dt(&self) -> f64;
    /// Number of inputs `u` expects.
    fn n_inputs(&self) -> usize;
    /// Number of outputs written to `y`.
    fn n_outputs(&self) -> usize;
    /// Writes the outputs at sample `k`, then advances to `k + 1` under input `u(k)`.
    fn step(
        &mut self,
        k: u64,
        u: &[f64],
        y: &mut [f64],
        rng: &mut dyn rand::Rng,
    ) -> Result<(), FdiError>;
    /// Returns to the initial state (equilibrium, zero deviation); the fault schedule is kept.
    fn reset(&mut self);
    /// Names of the outputs, in order (for CSV headers). Default: `y0, y1, …` is left to the caller.
    fn output_names(&self) -> &[&'static str] {
        &[]
    }
    /// This plant as [`Any`], so that a [lock-step form](Plant::lanes) can recognise copies of its
    /// own type among `others`. Default `None`.
    fn as_any(&self) -> Option<&dyn Any> {
        None
    }
    /// A lock-step form of this plant (lane 0) and `others` (lanes 1, …: copies of the same plant
    /// built for other runs, all at sample 0), or `None` (the default): then each copy runs by its
    /// own [`Plant::step`], so a plant never has to know about lanes.
    ///
    /// The returned form owns copies of the lanes' states; `self` and `others` are not advanced.
    /// Its [`LanePlant::step`] must give, lane by lane and bit for bit, the outputs and errors that
    /// lane's own `step` gives with the same inputs and generator (the contract of [`LanePlant`]).
    fn lanes(&self, others: &[&dyn Plant]) -> Option<Box<dyn LanePlant>> {
        let _ = others;
        None
    }
}

/// The generators of the lanes of a [`LanePlant`]: lane `l`'s own stream.
pub trait LaneRngs {
    /// Lane `l`'s generator.
    fn lane(&mut self, l: usize) -> &mut dyn rand::Rng;
}

impl<R: rand::Rng> LaneRngs for alloc::vec::Vec<R> {
    #[inline(always)]
    fn lane(&mut self, l: usize) -> &mut dyn rand::Rng {
        &mut self[l]
    }
}

impl<R: rand::Rng, const N: usize> LaneRngs for [R; N] {
    #[inline(always)]
    fn lane(&mut self, l: usize) -> &mut dyn rand::Rng {
        &mut self[l]
    }
}

/// Several copies of one [`Plant`] stepped in lock-step ([`Plant::lanes`]), one run per lane.
///
/// # Contract
/// [`LanePlant::step`] is sample `k` of every lane. Lane `l`'s inputs are
/// `u[l·m .. (l+1)·m]` with `m = u.len() / width()` (as many as one lane's `step` takes), its
/// outputs go to `y[l·n .. (l+1)·n]` with `n` the plant's [`Plant::n_outputs`], and its generator
/// is `rngs.lane(l)`. Lane `l`'s outputs are, bit for bit, what lane `l`'s own [`Plant::step`]
/// would write for the same inputs and generator; where any lane's `step` would fail, this `step`
/// fails (the caller then reruns the lanes one by one to learn which lane and why), and after a
/// failure the form is not used again.
///
/// ```
/// use fdi_traits::plant::{LanePlant, LaneRngs};
/// use fdi_traits::{FdiError, Plant};
/// use std::any::Any;
/// # use rand::SeedableRng;
/// /// x(k+1) = a·x(k) + u(k), y = x.
/// #[derive(Clone)]
/// struct FirstOrder { a: f64, x: f64 }
/// impl Plant for FirstOrder {
///     fn dt(&self) -> f64 { 1e-3 }
///     fn n_inputs(&self) -> usize { 1 }
///     fn n_outputs(&self) -> usize { 1 }
///     fn step(&mut self, _k: u64, u: &[f64], y: &mut [f64], _rng: &mut dyn rand::Rng)
///         -> Result<(), FdiError> {
///         y[0] = self.x;
///         self.x = self.a * self.x + u[0];
///         Ok(())
///     }
///     fn reset(&mut self) { self.x = 0.0; }
///     fn as_any(&self) -> Option<&dyn Any> { Some(self) }
///     fn lanes(&self, others: &[&dyn Plant]) -> Option<Box<dyn LanePlant>> {
///         let mut lanes = vec![self.clone()];
///         for o in others {
///             lanes.push(o.as_any()?.downcast_ref::<FirstOrder>()?.clone());
///         }
///         Some(Box::new(Lanes(lanes)))
///     }
/// }
/// struct Lanes(Vec<FirstOrder>);
/// impl LanePlant for Lanes {
///     fn width(&self) -> usize { self.0.len() }
///     fn step(&mut self, _k: u64, u: &[f64], y: &mut [f64], _rngs: &mut dyn LaneRngs)
///         -> Result<(), FdiError> {
///         for (l, p) in self.0.iter_mut().enumerate() {
///             y[l] = p.x;
///             p.x = p.a * p.x + u[l];
///         }
///         Ok(())
///     }
/// }
/// let (a, b) = (FirstOrder { a: 0.5, x: 0.0 }, FirstOrder { a: 0.25, x: 0.0 });
/// let mut lanes = a.lanes(&[&b]).unwrap();
/// let mut rngs = [rand_chacha::ChaCha8Rng::seed_from_u64(1), rand_chacha::ChaCha8Rng::seed_from_u64(2)];
/// let mut y = [0.0; 2];
/// lanes.step(0, &[1.0, 2.0], &mut y, &mut rngs).unwrap();
/// lanes.step(1, &[1.0, 1.0], &mut y, &mut rngs).unwrap();
/// assert_eq!(y, [1.0, 2.0]);
/// ```
pub trait LanePlant: Send {
    /// Number of lanes.
    fn width(&self) -> usize;
    /// Sample `k` of every lane (the contract is in the trait docs).
    fn step(
        &mut self,
        k: u64,
        u: &[f64],
        y: &mut [f64],
        rngs: &mut dyn LaneRngs,
    ) -> Result<(), FdiError>;
}
