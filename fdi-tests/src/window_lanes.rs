//! The lock-step form of the window tests χ², Fisher and Student ([`ResidualTest::lanes`]): up to
//! [`LANES`] runs' copies of one test advanced together.
//!
//! Each lane keeps its own front end (reference estimation, standardisation, NaN guard: the scalar
//! code, per lane) until every lane's front end is steady ([`ResidualFront::steady`]: reference
//! known, no invalid samples pending); from then on a sample whose residuals are all finite is
//! standardised in lock-step by the same [`Standardise::apply`] over [`Lanes`] (exactly what each
//! front end would return, and it would change no state), any other sample goes through the front
//! ends again. The lanes share one window of [`Lanes`] — the ring, the running sums and
//! their re-basing ([`WindowSums`] over [`Arith`](fdi_traits::Arith)), so lane `l`'s sums are bit
//! for bit those of its own test. The statistic of each lane is then the test's own
//! [`WindowStat::decide`]. While every lane's front end delivers a residual, or none does, the
//! lanes stay in step. When only some do (a missing sample in one run), the shared window is split
//! into one window per lane ([`WindowSums::lane`]) and from then on each lane is updated by its
//! own test's scalar code ([`window_update`]) — so the contract of [`LaneTest`] holds for every
//! input sequence.

use alloc::boxed::Box;
use alloc::vec::Vec;

use fdi_traits::{Decision, LaneTest, Lanes, Mask, Observation, Real, ResidualTest};

#[cfg(doc)]
use crate::common::ResidualFront;
use crate::common::{Next, Standardise};
use crate::ring::WindowSums;
use crate::window::{WindowStat, window_tail, window_update};

/// Lanes per lock-step window: four (one AVX2 register of f64; the application's lane width).
pub(crate) const LANES: usize = 4;

/// [`LANES`] or fewer copies of the window test `X`.
struct WindowLanes<T: Real, X> {
    /// Lane `l`'s test: its front end always, its window once the lanes have parted.
    tests: Vec<X>,
    /// The shared window while the lanes are in step (lanes past `tests.len()` repeat lane 0).
    win: WindowSums<Lanes<T, LANES>>,
    /// The lanes have parted: each lane runs its own test.
    apart: bool,
    /// Every lane's front end is steady: their standardisations as one (module docs).
    steady: Option<Standardise<Lanes<T, LANES>>>,
    /// Every lane's front end waits for its reference window, the earliest of which begins here
    /// ([`ResidualFront::waiting`]): before it a sample with every residual finite is warm-up in
    /// every lane, and no state changes.
    waiting: Option<u64>,
}

/// The earliest [`ResidualFront::waiting`] of `tests`, if every one waits.
fn waiting<T: Real, X: WindowStat<T>>(tests: &mut [X]) -> Option<u64> {
    tests
        .iter_mut()
        .map(|t| t.parts().0.waiting())
        .try_fold(u64::MAX, |m, w| w.map(|w| m.min(w)))
}

/// The lock-step form of `first` and `others` (all of type `X`, at most [`LANES`] in all), or
/// `None`. Lanes whose windows are not at the same position (tests fed different numbers of
/// residuals) start apart.
pub(crate) fn lanes_of<T: Real, X: WindowStat<T>>(
    first: &X,
    others: &[&dyn ResidualTest<T>],
) -> Option<Box<dyn LaneTest<T>>> {
    if others.len() >= LANES {
        return None;
    }
    let mut tests = Vec::with_capacity(others.len() + 1);
    tests.push(first.clone());
    for o in others {
        tests.push(o.as_any()?.downcast_ref::<X>()?.clone());
    }
    let windows: Vec<&WindowSums<T>> = tests.iter().map(|t| t.window()).collect();
    let (win, apart) = match WindowSums::from_lanes(&windows) {
        Some(w) => (w, false),
        None => (WindowSums::new(1), true),
    };
    let waiting = waiting(&mut tests);
    Some(Box::new(WindowLanes {
        tests,
        win,
        apart,
        steady: None,
        waiting,
    }))
}

impl<T: Real, X: WindowStat<T>> LaneTest<T> for WindowLanes<T, X> {
    #[inline]
    fn update(&mut self, obs: &[Observation<'_, T>], out: &mut [Decision]) {
        if self.apart {
            for ((t, o), d) in self.tests.iter_mut().zip(obs).zip(out) {
                *d = window_update(t, o);
            }
            return;
        }
        let n = self.tests.len();
        // Lanes past `n` repeat lane 0 (its residual and its standardisation). When the caller
        // gives every lane a view (the lanes engine does, its spare lanes repeating lane 0), the
        // residuals are read as they stand: a spare lane's value never reaches lanes 0..n.
        let e = match obs.first_chunk::<LANES>() {
            Some(all) => Lanes(core::array::from_fn(|l| all[l].innovation.error)),
            _ => Lanes(core::array::from_fn(|l| {
                obs[if l < n { l } else { 0 }].innovation.error
            })),
        };
        let all: Mask = (1 << LANES) - 1;
        if let Some(start) = self.waiting
            && e.finite_mask() == all
            && obs[..n].iter().all(|o| o.innovation.k < start)
        {
            out[..n].fill(Decision::Warmup);
            return;
        }
        let r = match self.steady {
            Some(st) if st.is_set() && e.finite_mask() == all => st.apply(e),
            _ => {
                self.steady = None;
                let mut r = Lanes([T::zero(); LANES]);
                let mut pushed: Mask = 0;
                for (l, ((t, o), d)) in self
                    .tests
                    .iter_mut()
                    .zip(obs)
                    .zip(out.iter_mut())
                    .enumerate()
                {
                    match t.parts().0.next(o) {
                        Next::Residual { r: x, .. } => {
                            r.0[l] = x;
                            pushed |= 1 << l;
                        }
                        Next::Return(dec) => *d = dec,
                    }
                }
                if self.waiting.is_some() {
                    self.waiting = waiting(&mut self.tests);
                }
                if pushed == 0 {
                    return;
                }
                if pushed != (1 << n) - 1 {
                    // The lanes part here: each lane's window becomes its own, and the lanes that
                    // have a residual finish this sample with their own test.
                    for (l, t) in self.tests.iter_mut().enumerate() {
                        *t.parts().1 = self.win.lane(l);
                    }
                    self.apart = true;
                    for (l, (t, d)) in self.tests.iter_mut().zip(out.iter_mut()).enumerate() {
                        if pushed >> l & 1 != 0 {
                            *d = window_tail(t, r.0[l]);
                        }
                    }
                    return;
                }
                for l in n..LANES {
                    r.0[l] = r.0[0];
                }
                // From the next sample on, lock-step standardisation if every front end is steady.
                let mut st = [Standardise::unset(); LANES];
                let mut steady = true;
                for (s, t) in st.iter_mut().zip(self.tests.iter_mut()) {
                    match t.parts().0.steady() {
                        Some(x) => *s = x,
                        None => steady = false,
                    }
                }
                self.steady = steady.then(|| Standardise::lanes(&st[..n])).flatten();
                r
            }
        };
        self.win.push(r);
        if !self.win.full() {
            out[..n].fill(Decision::Warmup);
            return;
        }
        let (s1, s2) = (self.win.sum(), self.win.sum_sq());
        for (l, (t, d)) in self.tests.iter().zip(out.iter_mut()).enumerate() {
            *d = t.decide(s1.0[l], s2.0[l]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ChiSquare, ChiSquareConfig, Fisher, FisherConfig, FisherForm, Reference, Student};
    use crate::{NanPolicy, StudentConfig};

    /// Lane l's residual at k: white noise with a lane-dependent scale, a mean shift in lane 2
    /// from k = 300, and NaN (missing) samples where `gap(l, k)`.
    fn residual(l: usize, k: u64, gap: &dyn Fn(usize, u64) -> bool) -> f64 {
        if gap(l, k) {
            return f64::NAN;
        }
        let mut z = (k.wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (l as u64 + 1).wrapping_mul(0xbf58_476d_1ce4_e5b9))
        .wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 29;
        let u = (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        u * (1.0 + 0.1 * l as f64) + if l == 2 && k >= 300 { 0.8 } else { 0.0 }
    }

    /// Runs `make()` per lane through the scalar tests and through their lock-step form, and
    /// asserts the decisions equal to the bit at every sample.
    fn same_as_scalar<T: Real>(
        make: &dyn Fn() -> Box<dyn ResidualTest<T>>,
        lanes: usize,
        gap: &dyn Fn(usize, u64) -> bool,
    ) -> bool {
        let mut scalar: Vec<Box<dyn ResidualTest<T>>> = (0..lanes).map(|_| make()).collect();
        let copies: Vec<Box<dyn ResidualTest<T>>> = (0..lanes).map(|_| make()).collect();
        let others: Vec<&dyn ResidualTest<T>> = copies[1..].iter().map(|t| &**t).collect();
        let mut lane = copies[0]
            .lanes(&others)
            .expect("window tests have a lane form");
        let mut out = vec![Decision::Invalid; lanes];
        let mut parted = false;
        for k in 0..1500u64 {
            let obs: Vec<Observation<'_, T>> = (0..lanes)
                .map(|l| Observation::of_residual(k, T::lit(residual(l, k, gap))))
                .collect();
            lane.update(&obs, &mut out);
            for (l, t) in scalar.iter_mut().enumerate() {
                let want = t.update(&obs[l]);
                let got = out[l];
                assert_eq!(
                    format!("{want:?}"),
                    format!("{got:?}"),
                    "{} lane {l} at k = {k}",
                    t.name()
                );
                parted |= matches!(want, Decision::Invalid);
            }
        }
        parted
    }

    fn reference() -> Reference {
        Reference::Window {
            start: 50,
            len: 200,
        }
    }

    #[test]
    fn lock_step_decisions_equal_each_lanes_own_test_to_the_bit() {
        type Make<T> = Box<dyn Fn() -> Box<dyn ResidualTest<T>>>;
        fn makers<T: Real>() -> Vec<Make<T>> {
            vec![
                Box::new(|| {
                    Box::new(
                        ChiSquare::<T>::new(ChiSquareConfig {
                            window: 40,
                            reference: reference(),
                            ..Default::default()
                        })
                        .unwrap(),
                    )
                }),
                Box::new(|| {
                    Box::new(
                        Fisher::<T>::new(FisherConfig {
                            window: 33,
                            reference: reference(),
                            ..Default::default()
                        })
                        .unwrap(),
                    )
                }),
                Box::new(|| {
                    Box::new(
                        Fisher::<T>::new(FisherConfig {
                            window: 33,
                            form: FisherForm::MeanSquare,
                            reference: Reference::Known {
                                mean: 0.0,
                                sigma: 0.3,
                            },
                            ..Default::default()
                        })
                        .unwrap(),
                    )
                }),
                Box::new(|| {
                    Box::new(
                        Student::<T>::new(StudentConfig {
                            window: 25,
                            reference: reference(),
                            nan: NanPolicy::Invalid,
                            ..Default::default()
                        })
                        .unwrap(),
                    )
                }),
                // A NaN run pending (AlarmAfter counts it) when the lock-step front end resumes.
                Box::new(|| {
                    Box::new(
                        ChiSquare::<T>::new(ChiSquareConfig {
                            window: 30,
                            reference: reference(),
                            nan: NanPolicy::AlarmAfter(3),
                            ..Default::default()
                        })
                        .unwrap(),
                    )
                }),
            ]
        }
        let none = |_: usize, _: u64| false;
        // lane 1 misses samples 700..703 (the lanes part there), lane 3 one in the reference
        let gaps = |l: usize, k: u64| (l == 1 && (700..703).contains(&k)) || (l == 3 && k == 120);
        // every lane misses 800..806 and 900 (the lanes stay together; the lock-step front end
        // stops there and resumes), and lane 2 misses 1000 later (the lanes part there)
        let together =
            |l: usize, k: u64| (800..806).contains(&k) || k == 900 || (l == 2 && k == 1000);
        // before the reference (from 50): every lane misses 10..13, lane 0 also 20 and 48..50 (the
        // waiting front ends step one by one there, a NaN run pending at the reference's start)
        let early = |l: usize, k: u64| {
            (10..13).contains(&k) || (l == 0 && (k == 20 || (48..50).contains(&k)))
        };
        for lanes in 1..=LANES {
            for m in makers::<f64>() {
                assert!(!same_as_scalar(&*m, lanes, &none));
                assert_eq!(same_as_scalar(&*m, lanes, &gaps), lanes > 1);
                assert!(same_as_scalar(&*m, lanes, &together));
                same_as_scalar(&*m, lanes, &early);
            }
            for m in makers::<f32>() {
                same_as_scalar(&*m, lanes, &gaps);
            }
        }
    }

    #[test]
    fn no_lane_form_beyond_the_lane_width_or_across_types() {
        let chi = || ChiSquare::<f64>::new(ChiSquareConfig::default()).unwrap();
        let fisher = Fisher::<f64>::new(FisherConfig::default()).unwrap();
        let (a, b, c, d) = (chi(), chi(), chi(), chi());
        assert!(a.lanes(&[&b, &c, &d]).is_some());
        assert!(a.lanes(&[&b, &c, &d, &chi()]).is_none());
        assert!(a.lanes(&[&b, &fisher]).is_none());
    }
}
