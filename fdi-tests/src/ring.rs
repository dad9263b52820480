//! Sliding-window sums Σx and Σx² in O(1) per sample without drift.
//!
//! The running sums are updated by adding the new sample and subtracting the one that leaves the
//! window, so each update is two additions and two subtractions whatever the window length. In f32 that
//! alone would drift (each add/subtract pair leaves a rounding error behind, a random walk of
//! ~eps·√k·scale after k samples). So a second pair of sums accumulates, by additions only, the samples
//! written since the ring's write position was last at slot 0; when the position wraps to slot 0 again
//! those fresh sums hold exactly the sum of the current window contents, and they *replace* the running
//! sums. This is the "periodic exact recomputation" of the issue, done incrementally: every `n` samples
//! the sums are re-based on a pure n-term summation, in O(1) worst-case time per update (no O(n) pass
//! and no latency spike), so the error never exceeds that of ~2n roundings.

use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::{Arith, Lanes, Real};

#[derive(Clone, Debug)]
pub(crate) struct WindowSums<T> {
    buf: Vec<T>,
    head: usize,
    filled: usize,
    s1: T,
    s2: T,
    f1: T,
    f2: T,
}

impl<T: Arith> WindowSums<T> {
    /// Preallocates a window of `n ≥ 1` samples (the only allocation).
    pub(crate) fn new(n: usize) -> Self {
        debug_assert!(n >= 1);
        WindowSums {
            buf: vec![T::splat_lit(0.0); n],
            head: 0,
            filled: 0,
            s1: T::splat_lit(0.0),
            s2: T::splat_lit(0.0),
            f1: T::splat_lit(0.0),
            f2: T::splat_lit(0.0),
        }
    }

    pub(crate) fn clear(&mut self) {
        self.head = 0;
        self.filled = 0;
        self.s1 = T::splat_lit(0.0);
        self.s2 = T::splat_lit(0.0);
        self.f1 = T::splat_lit(0.0);
        self.f2 = T::splat_lit(0.0);
    }

    /// True once n samples have been pushed.
    #[inline(always)]
    pub(crate) fn full(&self) -> bool {
        self.filled == self.buf.len()
    }

    /// Σx over the window.
    #[inline(always)]
    pub(crate) fn sum(&self) -> T {
        self.s1
    }

    /// Σx² over the window.
    #[inline(always)]
    pub(crate) fn sum_sq(&self) -> T {
        self.s2
    }

    /// Lane `l` of a lock-step window (`T` a [`Lanes`](fdi_traits::Lanes)) as a window of its own:
    /// the same contents, position and sums, so pushing into it goes on exactly as lane `l` would.
    pub(crate) fn lane(&self, l: usize) -> WindowSums<T::Elem> {
        WindowSums {
            buf: self.buf.iter().map(|x| x.lane(l)).collect(),
            head: self.head,
            filled: self.filled,
            s1: self.s1.lane(l),
            s2: self.s2.lane(l),
            f1: self.f1.lane(l),
            f2: self.f2.lane(l),
        }
    }

    /// Pushes a sample; the oldest leaves once the window is full.
    #[inline(always)]
    pub(crate) fn push(&mut self, x: T) {
        let x2 = x * x;
        let n = self.buf.len();
        // SAFETY-free indexing: head < n always.
        let slot = &mut self.buf[self.head];
        if self.filled == n {
            let old = *slot;
            self.s1 += x - old;
            self.s2 += x2 - old * old;
        } else {
            self.s1 += x;
            self.s2 += x2;
            self.filled += 1;
        }
        *slot = x;
        self.f1 += x;
        self.f2 += x2;
        self.head += 1;
        if self.head == n {
            self.head = 0;
            self.s1 = self.f1;
            self.s2 = self.f2;
            self.f1 = T::splat_lit(0.0);
            self.f2 = T::splat_lit(0.0);
        }
    }
}

impl<T: Real> WindowSums<T> {
    /// The lock-step window of `ws` (lane `l` = `ws[l]`; lanes past `ws.len()` repeat `ws[0]`), or
    /// `None` if they are not at the same point (length, position, fill) or more than `W`.
    pub(crate) fn from_lanes<const W: usize>(
        ws: &[&WindowSums<T>],
    ) -> Option<WindowSums<Lanes<T, W>>> {
        let first = ws.first()?;
        let same = |w: &&WindowSums<T>| {
            w.buf.len() == first.buf.len() && w.head == first.head && w.filled == first.filled
        };
        if ws.len() > W || !ws.iter().all(same) {
            return None;
        }
        let lanes = |f: &dyn Fn(&WindowSums<T>) -> T| {
            Lanes(core::array::from_fn(|l| f(ws.get(l).unwrap_or(first))))
        };
        Some(WindowSums {
            buf: (0..first.buf.len()).map(|i| lanes(&|w| w.buf[i])).collect(),
            head: first.head,
            filled: first.filled,
            s1: lanes(&|w| w.s1),
            s2: lanes(&|w| w.s2),
            f1: lanes(&|w| w.f1),
            f2: lanes(&|w| w.f2),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_match_direct_sums() {
        let mut w = WindowSums::<f64>::new(3);
        let xs = [1.0, 2.0, 4.0, 8.0, 16.0, -3.0, 0.5];
        for (i, &x) in xs.iter().enumerate() {
            w.push(x);
            let lo = i.saturating_sub(2);
            let s: f64 = xs[lo..=i].iter().sum();
            let s2: f64 = xs[lo..=i].iter().map(|v| v * v).sum();
            assert_eq!(w.sum(), s, "at {i}");
            assert_eq!(w.sum_sq(), s2, "at {i}");
            assert_eq!(w.full(), i >= 2);
        }
    }

    #[test]
    fn f32_sums_do_not_drift() {
        // 10⁶ samples of a large offset plus a small signal: without re-basing, the add/subtract
        // running sum drifts by ~eps·√k·offset·n; with it the error stays at ~n roundings of the
        // window sum.
        let n = 100;
        let mut w = WindowSums::<f32>::new(n);
        let mut exact = std::collections::VecDeque::new();
        let mut worst = 0.0f64;
        for k in 0..1_000_000u32 {
            let x = 1000.0f32 + ((k.wrapping_mul(2_654_435_761) >> 16) as f32 / 65536.0);
            w.push(x);
            exact.push_back(x as f64);
            if exact.len() > n {
                exact.pop_front();
            }
            if k % 997 == 0 && exact.len() == n {
                let s: f64 = exact.iter().sum();
                worst = worst.max(((w.sum() as f64) - s).abs() / s);
            }
        }
        // 2n roundings of relative size eps/2 each, bound 2n·eps relative.
        let bound = 2.0 * n as f64 * f32::EPSILON as f64;
        assert!(worst < bound, "relative error {worst:e} > {bound:e}");
    }
}
