//! Windowed GLR for a mean change of unknown size and unknown onset (SPEC 5, beyond the paper;
//! Willsky & Jones 1976, Basseville & Nikiforov 1993 §2.4).

use alloc::format;
use alloc::vec::Vec;

use fdi_traits::{Bounds, Decision, FdiError, Observation, Real, ResidualTest};

use crate::common::{
    Mode, NanPolicy, Next, Reference, ResidualFront, ResidualInput, Threshold, check_nan,
    check_reference,
};
use crate::cusum::sequential_bounds;

/// The last M + 1 prefix sums Pⱼ = Σ_{i ≤ j} r(i), so that S_m(k) = P_k − P_{k−m} for every onset in
/// one independent subtraction (no serial running sum in the scan). The sums are re-based (the newest
/// subtracted from all entries) each time the write position wraps, so they never hold more than
/// ~2(M + 1) terms: no growth, no drift in f32 (amortised O(1) extra per sample).
#[derive(Clone, Debug)]
struct PrefixRing<T> {
    buf: Vec<T>,
    /// Index of the newest prefix sum.
    pos: usize,
    /// Older prefix sums available (≤ M).
    filled: usize,
    /// 1/(2m) stored by `M − m`: the weights of a contiguous run of older entries are a contiguous,
    /// forward slice too.
    rev_w: Vec<T>,
}

impl<T: Real> PrefixRing<T> {
    fn new(m: usize) -> Self {
        PrefixRing {
            buf: alloc::vec![T::zero(); m + 1],
            pos: 0,
            filled: 0,
            rev_w: (0..m).map(|i| T::lit(0.5 / (m - i) as f64)).collect(),
        }
    }

    fn clear(&mut self) {
        self.pos = 0;
        self.filled = 0;
        self.buf[0] = T::zero();
    }

    #[inline(always)]
    fn push(&mut self, x: T) {
        let cap = self.buf.len();
        let p = self.buf[self.pos] + x;
        self.pos += 1;
        if self.pos == cap {
            self.pos = 0;
        }
        self.buf[self.pos] = p;
        if self.filled < cap - 1 {
            self.filled += 1;
        }
        if self.pos == 0 {
            for v in self.buf.iter_mut() {
                *v -= p;
            }
        }
    }

    /// max over m = 1..filled of S_m²/(2m) (upper: max(S_m, 0)²/(2m)).
    #[inline(always)]
    fn scan(&self, upper: bool) -> T {
        let m = self.rev_w.len();
        let pos = self.pos;
        let pk = self.buf[pos];
        let (a, b) = self.buf.split_at(pos);
        // Onsets m = 1..=na sit at a[pos − na..pos] (m = pos − j), weights rev_w[M − na..M].
        let na = pos.min(self.filled);
        // Onsets m = pos + 1..=pos + nb sit at the last nb entries of b, weights
        // rev_w[M − pos − nb..M − pos].
        let nb = self.filled - na;
        let mut g = [T::zero(); 4];
        scan_segment(pk, &a[pos - na..], &self.rev_w[m - na..], upper, &mut g);
        scan_segment(
            pk,
            &b[b.len() - nb..],
            &self.rev_w[m - pos - nb..m - pos],
            upper,
            &mut g,
        );
        g[0].max(g[1]).max(g[2].max(g[3]))
    }
}

/// Four independent running maxima, so the scan is limited by throughput, not by the latency of one
/// max chain.
#[inline(always)]
fn scan_segment<T: Real>(pk: T, ps: &[T], ws: &[T], upper: bool, g: &mut [T; 4]) {
    debug_assert_eq!(ps.len(), ws.len());
    let zero = T::zero();
    let term = |p: T, w: T| {
        let s = pk - p;
        let v = if upper { s.max(zero) } else { s };
        v * v * w
    };
    let mut pc = ps.chunks_exact(4);
    let mut wc = ws.chunks_exact(4);
    for (p, w) in (&mut pc).zip(&mut wc) {
        for l in 0..4 {
            g[l] = g[l].max(term(p[l], w[l]));
        }
    }
    for (&p, &w) in pc.remainder().iter().zip(wc.remainder()) {
        g[0] = g[0].max(term(p, w));
    }
}

/// Configuration of [`Glr`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlrConfig {
    /// Window M ≥ 1: onsets up to M − 1 samples back are considered (default 100).
    pub window: usize,
    /// Decision threshold h > 0 on the log-likelihood ratio (default 10). The statistic has no
    /// closed-form H0 distribution (for one onset, 2g ~ χ²(1)); calibrate it.
    pub h: f64,
    /// Two-sided (default: a change of either sign) or upper (an increase only).
    pub mode: Mode,
    /// μ0, σ0.
    pub reference: Reference,
    /// Nominal (h) or calibrated bounds.
    pub threshold: Threshold,
    /// Clear the window after an alarm (default `false`: like the window tests, the alarm holds
    /// while the change is in the window).
    pub restart: bool,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for GlrConfig {
    fn default() -> Self {
        GlrConfig {
            window: 100,
            h: 10.0,
            mode: Mode::TwoSided,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            restart: false,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Windowed GLR for a mean change: with r = (ε − μ0)/σ0 and S_m(k) the sum of the last m residuals,
/// g(k) = max_{1 ≤ m ≤ M} S_m(k)²/(2m) (upper mode: max(S_m, 0)²/(2m)) — the log-likelihood ratio
/// maximised over the change size (μ̂ = S_m/m) and the onset k − m + 1. Alarm when g > h.
///
/// Cost: O(M) per sample (a scan over the preallocated ring of the last M + 1 prefix sums, one
/// subtract-square-scale-max per onset with four independent maxima, no allocation): constant in the
/// run length, but not in M — the one test here that is not O(1) in its window. Use M ≈ the expected
/// detection delay.
///
/// ```
/// use fdi_tests::{Glr, GlrConfig, Reference};
/// use fdi_traits::{Observation, ResidualTest};
/// let mut t = Glr::<f64>::new(GlrConfig {
///     window: 3, reference: Reference::Known { mean: 0.0, sigma: 1.0 }, ..Default::default()
/// }).unwrap();
/// let mut g = None;
/// for (k, e) in [-1.0, 2.0, 2.0].into_iter().enumerate() {
///     g = t.update(&Observation::of_residual(k as u64, e)).statistic();
/// }
/// // m = 1: 4/2 = 2; m = 2: 16/4 = 4; m = 3: 9/6 = 1.5 → g = 4
/// assert_eq!(g, Some(4.0));
/// ```
#[derive(Clone, Debug)]
pub struct Glr<T: Real> {
    cfg: GlrConfig,
    front: ResidualFront<T>,
    ring: PrefixRing<T>,
    bounds: Bounds,
}

impl<T: Real> Glr<T> {
    /// Validates `cfg` and preallocates the window.
    pub fn new(cfg: GlrConfig) -> Result<Self, FdiError> {
        if cfg.window < 1 {
            return Err(FdiError::invalid(
                "window",
                format!("GLR window must be >= 1, got {}", cfg.window),
            ));
        }
        let bounds = sequential_bounds(cfg.h, &cfg.threshold)?;
        check_reference(&cfg.reference, 2)?;
        check_nan(&cfg.nan)?;
        Ok(Glr {
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan),
            ring: PrefixRing::new(cfg.window),
            bounds,
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &GlrConfig {
        &self.cfg
    }
}

impl<T: Real> ResidualTest<T> for Glr<T> {
    fn name(&self) -> &str {
        "glr"
    }

    #[inline]
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let r = match self.front.next(obs) {
            Next::Residual { r, .. } => r,
            Next::Return(d) => return d,
        };
        self.ring.push(r);
        let g = self.ring.scan(self.cfg.mode == Mode::Upper);
        let d = Decision::classify(g.to_f64(), self.bounds);
        if self.cfg.restart && d.is_alarm() {
            self.ring.clear();
        }
        d
    }

    fn reset(&mut self) {
        self.front.reset();
        self.ring.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;

    /// Brute force: max over m ≤ min(M, t) of S_m²/(2m) from the raw residual history.
    fn brute(xs: &[f64], m: usize, upper: bool) -> f64 {
        let mut g = 0.0f64;
        let mut s = 0.0;
        for (i, x) in xs.iter().rev().take(m).enumerate() {
            s += x;
            let v = if upper { s.max(0.0) } else { s };
            g = g.max(v * v / (2.0 * (i + 1) as f64));
        }
        g
    }

    fn check<T: Real>(m: usize, mode: Mode, tol: f64) {
        let mut t = Glr::<T>::new(GlrConfig {
            window: m,
            mode,
            reference: Reference::Known {
                mean: 0.5,
                sigma: 2.0,
            },
            threshold: Threshold::Calibrated(Bounds::upper(f64::INFINITY)),
            ..Default::default()
        })
        .unwrap();
        let mut hist: Vec<f64> = Vec::new();
        let mut state = 12345u64;
        for k in 0..(7 * (m as u64 + 1) + 3) {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            let e = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.4) * 6.0;
            let et = T::lit(e);
            let x = ((et.to_f64()) - 0.5) / 2.0;
            hist.push(x);
            let g = t
                .update(&Observation::of_residual(k, et))
                .statistic()
                .unwrap();
            let want = brute(&hist, m, mode == Mode::Upper);
            assert!(
                (g - want).abs() <= tol * (1.0 + want),
                "M = {m}, k = {k}: {g} vs brute force {want}"
            );
        }
    }

    #[test]
    fn prefix_scan_equals_brute_force() {
        for m in [1usize, 2, 3, 4, 5, 7, 8, 13, 100] {
            for mode in [Mode::TwoSided, Mode::Upper] {
                check::<f64>(m, mode, 1e-12);
                check::<f32>(m, mode, 2e-5);
            }
        }
    }
}
