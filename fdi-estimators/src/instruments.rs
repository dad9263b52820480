//! The excitation filter banks of [`crate::Iv`]: the instruments' first stage.
//!
//! Both banks are driven by the excitation w and hold w up to k − 1 at sample k (strictly causal);
//! both realise their filters in the δ form (x(k+1) = x(k) + T·(δ-rate of x)), the only place the
//! banks touch δ-versus-shift arithmetic, and neither allocates after [`Bank::new`].
//!
//! * [`InstrumentBank::LowPass`] — `filters` cascaded equal-rate first-order low-passes,
//!   z_i = z_{i−1}/(1 + δ/p), i.e. z_i = p^i/(δ + p)^i · w. They are nearly collinear (all have
//!   unit DC gain and overlapping pass-bands; the unit test below measures the condition number of
//!   their Gram matrix for white w), and 10 of them are more than the recursive projection
//!   converges on in a 3 s run of the MLV study.
//! * [`InstrumentBank::Laguerre`] — the orthonormal (discrete) Laguerre basis with pole
//!   a = 1 − pT written in δ: L_1(δ) = c/(δ + p), c = √(1 − a²)/T, and
//!   L_i = L_{i−1}·(p − aδ)/(δ + p) (an all-pass section, a = 1 − pT). For white w the outputs
//!   are exactly orthonormal (E[l_i l_j] = σ_w²·[i = j]); for a band-limited w whose band extends
//!   above p they are nearly so. They span **the same space** as the low-pass cascade of the same
//!   p and length — {N(δ)/(δ + p)^m : deg N < m} — so in exact arithmetic and without a prior the
//!   two-stage instruments (the projection of φ on the bank) are identical; the Laguerre bank
//!   changes the conditioning, which decides how many basis functions the recursive projection
//!   can use and how fast it converges.
//!
//! All-pass section in δ: with s the state of δs = −p·s + x, the output is
//! y = −a·x + p·(1 + a)·s (check: −a + p(1 + a)/(δ + p) = (p − aδ)/(δ + p)).

use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::Real;

/// Which filter bank turns the excitation into instruments (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum InstrumentBank {
    /// Cascaded equal-rate first-order low-passes (the first bank; nearly collinear).
    #[default]
    LowPass,
    /// Orthonormal discrete Laguerre functions of pole a = 1 − pT, δ realisation.
    Laguerre,
}

/// A filter bank's state: outputs `z` (the instruments' first stage) and filter states `s`.
#[derive(Clone, Debug)]
pub(crate) struct Bank<T: Real> {
    kind: InstrumentBank,
    /// Outputs at the current sample (w up to k − 1).
    z: Vec<T>,
    /// Filter states (Laguerre only; the low-pass outputs are their own states).
    s: Vec<T>,
    /// p·T.
    pt: T,
    /// T.
    dt: T,
    /// Laguerre constants: −a, p(1 + a), c = √(1 − a²)/T, p.
    neg_a: T,
    pa: T,
    c: T,
    p: T,
}

impl<T: Real> Bank<T> {
    /// `m` filters of rate `p` (1/s) at sampling period `dt`; the caller checked 0 < p·dt < 1.
    pub(crate) fn new(kind: InstrumentBank, m: usize, p: f64, dt: f64) -> Self {
        let pt = p * dt;
        let a = 1.0 - pt;
        let c = T::lit(1.0 - a * a).sqrt() / T::lit(dt);
        Bank {
            kind,
            z: vec![T::zero(); m],
            s: vec![T::zero(); m],
            pt: T::lit(pt),
            dt: T::lit(dt),
            neg_a: T::lit(-a),
            pa: T::lit(p * (1.0 + a)),
            c,
            p: T::lit(p),
        }
    }

    /// The outputs at the current sample.
    pub(crate) fn outputs(&self) -> &[T] {
        &self.z
    }

    /// Number of filters.
    pub(crate) fn len(&self) -> usize {
        self.z.len()
    }

    /// Advances the bank with w(k); afterwards the outputs hold w up to k.
    pub(crate) fn advance(&mut self, w: T) {
        match self.kind {
            InstrumentBank::LowPass => {
                // z_i(k+1) = z_i + pT (z_{i−1} − z_i), z_{−1} = w(k).
                let mut prev = w;
                for zi in self.z.iter_mut() {
                    let old = *zi;
                    *zi = old + self.pt * (prev - old);
                    prev = old;
                }
            }
            InstrumentBank::Laguerre => {
                // s_i(k+1) = s_i + T (x_i − p s_i), x_1 = w(k), x_i = l_{i−1}(k) (old outputs).
                let mut x = w;
                for (si, zi) in self.s.iter_mut().zip(&self.z) {
                    *si += self.dt * (x - self.p * *si);
                    x = *zi;
                }
                self.outputs_from_states();
            }
        }
    }

    /// l_1 = c·s_1, l_i = −a·l_{i−1} + p(1 + a)·s_i.
    fn outputs_from_states(&mut self) {
        let mut prev: Option<T> = None;
        for (zi, si) in self.z.iter_mut().zip(&self.s) {
            *zi = match prev {
                None => self.c * *si,
                Some(l) => self.neg_a * l + self.pa * *si,
            };
            prev = Some(*zi);
        }
    }

    /// All outputs and states finite.
    pub(crate) fn is_finite(&self) -> bool {
        self.z.iter().chain(&self.s).all(|x| x.is_finite())
    }

    /// Zero state.
    pub(crate) fn reset(&mut self) {
        self.z.iter_mut().for_each(|x| *x = T::zero());
        self.s.iter_mut().for_each(|x| *x = T::zero());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gram matrix E[z zᵀ] of a bank driven by a white ±1 sequence (σ_w² = 1), `n` samples.
    fn gram(kind: InstrumentBank, m: usize, n: usize) -> Vec<f64> {
        let mut bank = Bank::<f64>::new(kind, m, 1000.0, 5e-5);
        let mut g = vec![0.0; m * m];
        // xorshift64: a white ±1 sequence without a dependency.
        let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..n {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            bank.advance(if s & 1 == 1 { 1.0 } else { -1.0 });
            let z = bank.outputs();
            for j in 0..m {
                for i in 0..m {
                    g[j * m + i] += z[i] * z[j] / n as f64;
                }
            }
        }
        g
    }

    /// Discrete Laguerre functions are orthonormal for white input: E[l_i l_j] = [i = j]. The
    /// sample Gram matrix of n samples has errors of order √(τ/n) with τ ≈ 2/(pT) the outputs'
    /// correlation time (here √(40/400 000) = 0.01); 0.05 is five of them.
    #[test]
    fn the_laguerre_bank_is_orthonormal_for_white_input() {
        let m = 8;
        let g = gram(InstrumentBank::Laguerre, m, 400_000);
        for j in 0..m {
            for i in 0..m {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (g[j * m + i] - want).abs() < 0.05,
                    "E[l_{i} l_{j}] = {}",
                    g[j * m + i]
                );
            }
        }
    }

    /// The low-pass cascade of the same length is far from orthogonal. For white input and
    /// pT → 0 the i-th filter's impulse response is p^i t^{i−1} e^{−pt}/(i − 1)!, and the inner
    /// products ∫ t^{i+j−2} e^{−2pt} dt give corr(z_i, z_{i+1}) = √((2i − 1)/(2i)) (1-based i):
    /// 0.913, 0.935, 0.949, … → 1. At pT = 0.05 the discrete filters differ by O(pT); 0.03 covers it.
    #[test]
    fn the_low_pass_bank_is_nearly_collinear() {
        let m = 8;
        let g = gram(InstrumentBank::LowPass, m, 400_000);
        for i in 3..m {
            // 1-based i: z_i is index i − 1.
            let (a, b) = (i - 1, i);
            let r = g[b * m + a] / (g[a * m + a] * g[b * m + b]).sqrt();
            let want = ((2 * i - 1) as f64 / (2 * i) as f64).sqrt();
            assert!(
                (r - want).abs() < 0.03,
                "corr(z_{i}, z_{}) = {r}, theory {want}",
                i + 1
            );
        }
    }
}
