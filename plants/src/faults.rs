//! Parameter faults compiled to sample counts, for the per-sample path.
//!
//! [`FaultSchedule::parameter_factor`] converts onsets and durations from seconds at every call and
//! compares parameter names as strings. A plant evaluates its factors at every sample, so it compiles
//! the schedule once: onset samples, ramp and intermittent lengths in samples, and the index of the
//! parameter each event changes. [`ParameterFaults::factors`] is bit-for-bit equal to
//! `FaultSchedule::parameter_factor` (same formula, same operation order; tested).
//!
//! Between fault events the factors do not change, and a plant need not evaluate them:
//! [`ParameterFaults::steady_until`] bounds the samples over which they provably hold, and
//! [`ParameterFaults::refresh`] with a [`FactorCache`] evaluates the schedule only when that bound
//! is passed (once at the onset of a step fault, instead of at every sample).

use alloc::format;
use alloc::vec::Vec;

use fdi_traits::{FaultEvent, FaultKind, FaultSchedule, FaultShape, FdiError};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Shape {
    Step,
    Ramp { n: f64 },
    Intermittent { n_on: f64, period: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Compiled {
    param: usize,
    factor: f64,
    onset: u64,
    shape: Shape,
}

impl Compiled {
    #[inline]
    fn activation(&self, k: u64) -> f64 {
        if k < self.onset {
            return 0.0;
        }
        let elapsed = (k - self.onset) as f64;
        match self.shape {
            Shape::Step => 1.0,
            Shape::Ramp { n } => (elapsed / n).min(1.0),
            Shape::Intermittent { n_on, period } => {
                if elapsed % period < n_on {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }
}

/// The parameter faults of a schedule, compiled for a plant with `P` fault parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterFaults<const P: usize> {
    events: Vec<Compiled>,
}

impl<const P: usize> ParameterFaults<P> {
    /// Validates `schedule` against the plant's parameter `names` (unknown names, bad numbers are
    /// [`FdiError::InvalidConfig`]) and compiles its parameter events for sampling period `dt`.
    pub fn new(
        schedule: &FaultSchedule,
        names: &[&'static str; P],
        dt: f64,
    ) -> Result<Self, FdiError> {
        schedule.validate_parameters(names)?;
        let mut events = Vec::new();
        for e in &schedule.events {
            if let FaultKind::Parameter { name, factor } = &e.kind {
                let param = names.iter().position(|n| n == name).ok_or_else(|| {
                    FdiError::invalid("fault.parameter", format!("unknown parameter `{name}`"))
                })?;
                events.push(Compiled {
                    param,
                    factor: *factor,
                    onset: e.onset_sample(dt),
                    shape: compile_shape(e, dt),
                });
            }
        }
        Ok(ParameterFaults { events })
    }

    /// True when the schedule has no parameter fault.
    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }

    /// The first sample after `k` at which the factors may differ from `factors(k)`: every sample
    /// in `[k, steady_until(k))` has exactly the factors of `k` (`u64::MAX`: none after `k`
    /// differs). Always `> k`, except at `k = u64::MAX` (saturated: nothing is skipped there).
    ///
    /// Per event (the bound is the smallest over the events): before the onset, the onset; a step
    /// after its onset and a ramp past its length (activation exactly 1: the ramp's `elapsed/n` is
    /// a correctly rounded quotient of integers ≥ 1), never; inside an intermittent cycle, the
    /// cycle's next switch (`elapsed % period` is exact on integer-valued floats below 2⁵³); a ramp
    /// still rising, the next sample.
    pub fn steady_until(&self, k: u64) -> u64 {
        let mut until = u64::MAX;
        for e in &self.events {
            let bound = if k < e.onset {
                e.onset
            } else {
                let elapsed = k - e.onset;
                match e.shape {
                    Shape::Step => u64::MAX,
                    Shape::Ramp { n } if elapsed as f64 >= n => u64::MAX,
                    Shape::Ramp { .. } => k.saturating_add(1),
                    Shape::Intermittent { n_on, period } if elapsed < 1 << 52 => {
                        let r = elapsed as f64 % period;
                        let left = if r < n_on { n_on - r } else { period - r };
                        k.saturating_add((left as u64).max(1))
                    }
                    Shape::Intermittent { .. } => k.saturating_add(1),
                }
            };
            until = until.min(bound);
        }
        until
    }

    /// The factors at sample `k` if they differ from those `cache` holds, `None` if they are the
    /// same: exactly the comparison of [`ParameterFaults::factors`]`(k)` with the cached factors,
    /// but the schedule is evaluated only when `k` leaves the samples over which `cache`'s factors
    /// provably hold ([`ParameterFaults::steady_until`]). A plant that applied the new factors
    /// [`commit`](ParameterFaults::commit)s them; one that failed to leaves `cache` as it was, and
    /// the next call compares again.
    #[inline]
    pub fn refresh(&self, k: u64, cache: &mut FactorCache<P>) -> Option<[f64; P]> {
        if k >= cache.from && k < cache.until {
            return None;
        }
        let f = self.factors(k);
        if f != cache.factors {
            return Some(f);
        }
        (cache.from, cache.until) = (k, self.steady_until(k));
        None
    }

    /// Records that the plant now applies `factors`, those of sample `k` (from
    /// [`refresh`](ParameterFaults::refresh)).
    #[inline]
    pub fn commit(&self, k: u64, factors: [f64; P], cache: &mut FactorCache<P>) {
        cache.factors = factors;
        (cache.from, cache.until) = (k, self.steady_until(k));
    }

    /// The factor of every parameter at sample `k`: the product over its events of
    /// `1 + (factor − 1)·activation(k)` (as `FaultSchedule::parameter_factor`).
    #[inline]
    pub fn factors(&self, k: u64) -> [f64; P] {
        let mut f = [1.0; P];
        for e in &self.events {
            f[e.param] *= 1.0 + (e.factor - 1.0) * e.activation(k);
        }
        f
    }
}

/// The factors a plant last applied, and the samples over which the schedule provably keeps them
/// ([`ParameterFaults::refresh`]). Starts at the nominal factors (all 1), valid nowhere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FactorCache<const P: usize> {
    factors: [f64; P],
    /// Every sample in `[from, until)` has `factors`.
    from: u64,
    until: u64,
}

impl<const P: usize> Default for FactorCache<P> {
    fn default() -> Self {
        FactorCache {
            factors: [1.0; P],
            from: 0,
            until: 0,
        }
    }
}

impl<const P: usize> FactorCache<P> {
    /// The factors held.
    pub fn factors(&self) -> [f64; P] {
        self.factors
    }
}

fn compile_shape(e: &FaultEvent, dt: f64) -> Shape {
    match e.shape {
        FaultShape::Step => Shape::Step,
        FaultShape::Ramp { duration } => Shape::Ramp {
            n: round(duration / dt).max(1.0),
        },
        FaultShape::Intermittent { on, off } => {
            let n_on = round(on / dt).max(1.0);
            let n_off = round(off / dt).max(0.0);
            Shape::Intermittent {
                n_on,
                period: n_on + n_off,
            }
        }
    }
}

/// Round half away from zero, as fdi-traits' fault module does.
fn round(x: f64) -> f64 {
    let t = x as i64 as f64;
    let d = x - t;
    if d >= 0.5 {
        t + 1.0
    } else if d <= -0.5 {
        t - 1.0
    } else {
        t
    }
}

/// Splits a schedule into its parameter faults and its sensor faults (bias, drift, stuck-at,
/// dropout), keeping the order of the events.
pub fn split_schedule(schedule: &FaultSchedule) -> (FaultSchedule, FaultSchedule) {
    let (p, s): (Vec<_>, Vec<_>) = schedule
        .events
        .iter()
        .cloned()
        .partition(|e| matches!(e.kind, FaultKind::Parameter { .. }));
    (FaultSchedule::new(p), FaultSchedule::new(s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    #[test]
    fn compiled_factors_equal_the_schedule_bit_for_bit() {
        let dt = 1e-4;
        let s = FaultSchedule::new(vec![
            FaultEvent::parameter("R", 1.9, 0.0123, FaultShape::Ramp { duration: 0.00731 }),
            FaultEvent::parameter("L0", 1.9, 0.015, FaultShape::Step),
            FaultEvent::parameter(
                "R",
                0.7,
                0.02,
                FaultShape::Intermittent {
                    on: 0.0011,
                    off: 0.00234,
                },
            ),
            FaultEvent {
                kind: FaultKind::SensorBias { value: 1e-6 },
                onset: 0.001,
                shape: FaultShape::Step,
            },
        ]);
        let c = ParameterFaults::<2>::new(&s, &["R", "L0"], dt).unwrap();
        for k in 0..400 {
            let f = c.factors(k);
            assert_eq!(
                f[0].to_bits(),
                s.parameter_factor("R", k, dt).to_bits(),
                "k={k}"
            );
            assert_eq!(
                f[1].to_bits(),
                s.parameter_factor("L0", k, dt).to_bits(),
                "k={k}"
            );
        }
    }

    /// `steady_until` against brute force: every sample of the promised interval has the factors
    /// of its start, to the bit, for steps, ramps and intermittent faults (incl. zero off-time and
    /// one-sample ramps) with onsets before, at and after the samples looked at; and `refresh`
    /// reports exactly the changes of `factors`.
    #[test]
    fn steady_intervals_hold_and_refresh_sees_every_change() {
        let dt = 1e-3;
        let shapes = [
            FaultShape::Step,
            FaultShape::Ramp { duration: 0.0004 },
            FaultShape::Ramp { duration: 0.0137 },
            FaultShape::Intermittent {
                on: 0.005,
                off: 0.0,
            },
            FaultShape::Intermittent {
                on: 0.0012,
                off: 0.0071,
            },
            FaultShape::Intermittent {
                on: 0.0001,
                off: 0.0003,
            },
        ];
        for (i, a) in shapes.iter().enumerate() {
            for (j, b) in shapes.iter().enumerate() {
                let s = FaultSchedule::new(vec![
                    FaultEvent::parameter("R", 1.9, 0.011 * (i as f64), *a),
                    FaultEvent::parameter("L0", 0.6, 0.0173, *b),
                    FaultEvent::parameter("R", 1.3, 0.0451 + 0.001 * j as f64, *b),
                ]);
                let c = ParameterFaults::<2>::new(&s, &["R", "L0"], dt).unwrap();
                let bits = |k| c.factors(k).map(f64::to_bits);
                let mut cache = FactorCache::<2>::default();
                let mut held = [1.0f64; 2].map(f64::to_bits);
                for k in 0..400u64 {
                    let until = c.steady_until(k);
                    assert!(until > k, "{i},{j} k={k}");
                    assert_eq!(c.steady_until(u64::MAX), u64::MAX, "{i},{j}: saturates");
                    for m in k..until.min(k + 500) {
                        assert_eq!(bits(m), bits(k), "{i},{j}: k={k}, m={m} < {until}");
                    }
                    let changed = c.refresh(k, &mut cache);
                    assert_eq!(changed.is_some(), bits(k) != held, "{i},{j} k={k}");
                    if let Some(f) = changed {
                        // A failed application first: the cache still holds the old factors.
                        assert_eq!(c.refresh(k, &mut cache), Some(f));
                        c.commit(k, f, &mut cache);
                    }
                    held = bits(k);
                    assert_eq!(cache.factors().map(f64::to_bits), held);
                }
            }
        }
    }

    #[test]
    fn unknown_parameter_is_rejected() {
        let s = FaultSchedule::new(vec![FaultEvent::parameter(
            "kz",
            1.1,
            0.0,
            FaultShape::Step,
        )]);
        let e = ParameterFaults::<2>::new(&s, &["R", "L0"], 1e-4).unwrap_err();
        assert!(matches!(
            e,
            FdiError::InvalidConfig {
                field: "fault.parameter",
                ..
            }
        ));
    }

    #[test]
    fn split_keeps_both_kinds() {
        let s = FaultSchedule::new(vec![
            FaultEvent::parameter("R", 1.9, 1.0, FaultShape::Step),
            FaultEvent {
                kind: FaultKind::SensorDropout,
                onset: 0.5,
                shape: FaultShape::Step,
            },
        ]);
        let (p, q) = split_schedule(&s);
        assert_eq!(p.events.len(), 1);
        assert_eq!(q.events.len(), 1);
        assert!(matches!(q.events[0].kind, FaultKind::SensorDropout));
    }
}
