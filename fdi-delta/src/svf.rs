//! State-variable filters E(δ) = (δ + η)ⁿ (Poisson moment functionals, SPEC 3.1, paper eqs. 6–10).
//!
//! E(δ) = δⁿ + e_{n−1}δ^{n−1} + … + e_0 with e_k = C(n, k)·η^{n−k}. For a signal s the filter state is
//! x = [δ^{n−1}s_f, …, δs_f, s_f] with δx = Ē x + β s, Ē the companion matrix with first row
//! [−e_{n−1} … −e_0] and ones on the sub-diagonal, β = e₁ (paper eq. 10).
//!
//! Three realisations of the same filter, selected by the form marker `F` (the `match F::KIND` folds
//! at compile time, so each is its own branch-free, allocation-free code path):
//!
//! | form | update | state kept |
//! |---|---|---|
//! | [`Delta`](fdi_traits::Delta) | x ← x + dt·(Ē x + β s) (increment, then add) | x |
//! | [`Shift`](fdi_traits::Shift) | x ← (I + dt·Ē) x + dt·β s, coefficients precomputed in `T` | x |
//! | [`DirectForm`](fdi_traits::DirectForm) | s_f(k+n) = −Σ c_j s_f(k+j) + dtⁿ·s(k), with (z − p)ⁿ = Σ c_j z^j, p = 1 − η·dt | [s_f(k+n−1), …, s_f(k)] |
//!
//! All three expose the same state through [`Svf::output`]: [δ^{n−1}s_f(k), …, s_f(k)]. The direct
//! form obtains the derivatives as forward difference quotients of its stored outputs,
//! δʲs_f(k) = Δʲs_f(k)/dtʲ: the classic shift implementation, whose differences of nearly equal
//! numbers break in f32 at fast sampling (SPEC 9). It is implemented faithfully for the word-length
//! study; use `Delta` (or `Shift`) for estimation.
//!
//! Rows 2..n of I + dt·Ē are [.., dt, 1, ..]: the shift and delta updates of those rows are the same
//! arithmetic, x_i + dt·x_{i−1}; they differ in row 1, where the shift form multiplies by the rounded
//! coefficients 1 − dt·e_{n−1}, −dt·e_{n−2}, … and the delta form adds dt times the increment.
//!
//! # Time scaling ρ = δ/σ (fixed point)
//!
//! [`Svf::with_time_scale`] realises the same filter in ρ = δ/σ: the stored state is
//! x̃_i = σ^{i+1}·x_i = [σ·δ^{n−1}s_f, σ²·δ^{n−2}s_f, …, σⁿ·s_f], which for σ ≈ η has the magnitude of
//! the input s in every entry (x_i itself shrinks like η^{−(i+1)}: 1e-5 of s for s_f at η = 300,
//! n = 2, which a fixed binary point cannot hold). Every form then runs the code above with dt
//! replaced by h = dt·σ and e_j by ẽ_j = e_j/σ^{j+1} = C(n, j+1)·(η/σ)^{j+1} (binomials for σ = η);
//! the direct form's poles p = 1 − η·dt are unchanged, its gain is hⁿ. σ = 1 is [`Svf::new`]
//! (bit-identical to the unscaled filter). [`Svf::output`] returns x̃.
//!
//! Stability: the filter's discrete poles are all at p = 1 − η·dt, so it is stable iff 0 < η·dt < 2
//! (η = 300 → dt < 6.667 ms); [`Svf::new`] refuses other values with the limit in the message.
//!
//! ```
//! use fdi_delta::svf::Svf;
//! use fdi_traits::Delta;
//! let f = Svf::<f64, Delta, 2>::new(300.0, 1e-4).unwrap();
//! let mut x = f.init();
//! let mut prev = f.output(&x);
//! for k in 0..1000 {
//!     let s = (k as f64 * 1e-3).sin();
//!     f.step(&mut x, s);
//!     let next = f.output(&x);
//!     // SVF identity: s = δ²s_f + e1·δs_f + e0·s_f, with δ²s_f = (δs_f(k+1) − δs_f(k))/dt.
//!     let e = f.coefficients();
//!     let d2 = (next[0] - prev[0]) / 1e-4;
//!     assert!((d2 + e[0] * prev[0] + e[1] * prev[1] - s).abs() < 1e-9);
//!     prev = next;
//! }
//! assert!(matches!(Svf::<f64, Delta, 2>::new(300.0, 7e-3),
//!     Err(fdi_traits::FdiError::Unstable { .. })));
//! ```

use core::marker::PhantomData;

use alloc::format;

use fdi_traits::{Arith, FdiError, Form, OperatorForm, Real};

/// The filter state of one signal (internal layout depends on the form; read it with
/// [`Svf::output`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SvfState<T, const N: usize> {
    w: [T; N],
}

impl<S: Arith, const N: usize> SvfState<S, N> {
    /// The state at rest (all zero).
    pub fn zero() -> Self {
        SvfState {
            w: [S::splat_lit(0.0); N],
        }
    }

    /// The raw internal state: x for `Delta`/`Shift`, the stored outputs
    /// [s_f(k+n−1), …, s_f(k)] for `DirectForm`.
    pub fn raw(&self) -> &[S; N] {
        &self.w
    }

    /// Keeps lane `i` of `self` where bit `i` of `mask` is set and takes lane `i` of `old`
    /// elsewhere (a lock-step hold of the lanes whose sample was missing).
    #[inline(always)]
    pub fn keep_where(&mut self, mask: fdi_traits::Mask, old: &Self) {
        for (x, o) in self.w.iter_mut().zip(old.w.iter()) {
            *x = S::select(mask, *x, *o);
        }
    }
}

/// A state-variable filter 1/(δ + η)ᴺ in form `F` (module docs). Immutable; its per-signal state is
/// an [`SvfState`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Svf<T, F, const N: usize> {
    eta: f64,
    dt: f64,
    /// Time scale σ of ρ = δ/σ (1: unscaled).
    sigma: f64,
    /// ẽ_{n−1}, …, ẽ_0 (the first row of −Ē in ρ; e_j itself for σ = 1) in `T`.
    e: [T; N],
    /// h = dt·σ in `T`.
    dt_t: T,
    /// Shift form: first row of I + dt·Ē, rounded to `T`.
    row0: [T; N],
    /// Direct form: c_{n−1}, …, c_0 of (z − p)ⁿ = zⁿ + c_{n−1}z^{n−1} + … + c_0, in `T`.
    c: [T; N],
    /// Direct form: dtⁿ in `T`.
    gain: T,
    /// Direct form: 1/h in `T`.
    inv_dt: T,
    _form: PhantomData<F>,
}

/// Checks 0 < η·dt < 2 (and finiteness, positivity) for a filter pole 1 − η·dt. `what` names the
/// filter, `eta_field`/`eta_name` the rate in messages.
pub(crate) fn check_rate(
    what: &'static str,
    eta_field: &'static str,
    eta: f64,
    dt: f64,
) -> Result<(), FdiError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(FdiError::invalid(
            "dt",
            format!("sampling period must be finite and > 0, got {dt}"),
        ));
    }
    if !(eta.is_finite() && eta > 0.0) {
        return Err(FdiError::invalid(
            eta_field,
            format!("filter rate must be finite and > 0 (1/s), got {eta}"),
        ));
    }
    let r = eta * dt;
    if r >= 2.0 || r.is_nan() {
        return Err(FdiError::Unstable {
            what,
            reason: format!(
                "η·dt = {r} must lie in (0, 2); with η = {eta} this needs dt < {:.4} ms (dt = {} ms)",
                2.0 / eta * 1e3,
                dt * 1e3
            ),
        });
    }
    Ok(())
}

impl<T: Real, F: Form, const N: usize> Svf<T, F, N> {
    /// A filter (δ + η)ᴺ at period `dt`. Errors: `dt` or `eta` not finite and positive
    /// ([`FdiError::InvalidConfig`]), N = 0 (`InvalidConfig { field: "order" }`), η·dt ≥ 2
    /// ([`FdiError::Unstable`], the message gives the limit on dt).
    pub fn new(eta: f64, dt: f64) -> Result<Self, FdiError> {
        Self::with_time_scale(eta, dt, 1.0)
    }

    /// The filter (δ + η)ᴺ realised in ρ = δ/σ (module docs): the state is x̃_i = σ^{i+1}·x_i.
    /// Errors as [`Svf::new`], and `InvalidConfig { field: "time_scale" }` unless σ is finite and
    /// positive.
    pub fn with_time_scale(eta: f64, dt: f64, sigma: f64) -> Result<Self, FdiError> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(FdiError::invalid(
                "time_scale",
                format!("time scale σ of ρ = δ/σ must be finite and > 0 (1/s), got {sigma}"),
            ));
        }
        if N == 0 {
            return Err(FdiError::invalid(
                "order",
                "a state-variable filter needs order ≥ 1",
            ));
        }
        check_rate("state-variable filter", "eta", eta, dt)?;
        // e_k = C(n, k) η^{n−k}; stored e[i] = coefficient of δ^{n−1−i} = C(n, n−1−i)·η^{i+1}.
        let mut e = [T::zero(); N];
        let mut c = [T::zero(); N];
        let mut row0 = [T::zero(); N];
        let p = 1.0 - eta * dt;
        let mut binom = 1.0_f64; // C(N, i+1) built iteratively
        let mut eta_pow = 1.0_f64; // (η/σ)^{i+1}
        let mut mp_pow = 1.0_f64; // (−p)^{i+1}
        let h = dt * sigma;
        let r = eta / sigma;
        for i in 0..N {
            binom = binom * (N - i) as f64 / (i + 1) as f64;
            eta_pow *= r;
            mp_pow *= -p;
            let ei = binom * eta_pow;
            e[i] = T::lit(ei);
            // (z − p)^N: coefficient of z^{N−1−i} = C(N, i+1)(−p)^{i+1}.
            c[i] = T::lit(binom * mp_pow);
            row0[i] = if i == 0 {
                T::lit(1.0 - h * ei)
            } else {
                T::lit(-h * ei)
            };
        }
        let mut gain = 1.0_f64;
        for _ in 0..N {
            gain *= h;
        }
        Ok(Svf {
            eta,
            dt,
            sigma,
            e,
            dt_t: T::lit(h),
            row0,
            c,
            gain: T::lit(gain),
            inv_dt: T::lit(1.0 / h),
            _form: PhantomData,
        })
    }

    /// η, 1/s.
    pub fn eta(&self) -> f64 {
        self.eta
    }

    /// Sampling period, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Time scale σ of ρ = δ/σ (1 for [`Svf::new`]).
    pub fn time_scale(&self) -> f64 {
        self.sigma
    }

    /// The form of this realisation.
    pub fn form(&self) -> OperatorForm {
        F::KIND
    }

    /// [e_{n−1}, …, e_0] of E(δ) = δⁿ + e_{n−1}δ^{n−1} + … + e_0, exact binomials in f64.
    pub fn coefficients(&self) -> [f64; N] {
        let mut out = [0.0; N];
        let mut binom = 1.0_f64;
        let mut eta_pow = 1.0_f64;
        for (i, o) in out.iter_mut().enumerate() {
            binom = binom * (N - i) as f64 / (i + 1) as f64;
            eta_pow *= self.eta;
            *o = binom * eta_pow;
        }
        out
    }

    /// The coefficients as rounded to `T` (those the filter uses): e_{n−1}, …, e_0, or in ρ = δ/σ
    /// ẽ_j = e_j/σ^{j+1}.
    pub fn coefficients_t(&self) -> &[T; N] {
        &self.e
    }

    /// The state at rest.
    pub fn init(&self) -> SvfState<T, N> {
        SvfState::zero()
    }

    /// Advances the state by one sample with input `s` (no allocation, no branch on the form at run
    /// time). Generic over the [`Arith`] whose lanes are `T`: the scalar state (`S = T`) and `W`
    /// runs in lock-step ([`fdi_traits::Lanes`]) run this one kernel, lane `i` bit for bit the
    /// scalar computation on lane `i`'s input.
    #[inline(always)]
    pub fn step<S: Arith<Elem = T>>(&self, st: &mut SvfState<S, N>, s: S) {
        let x = &mut st.w;
        let dt = S::splat(self.dt_t);
        match F::KIND {
            OperatorForm::Delta => {
                // increment δ^n s_f = s − Σ e_j x_j, then x ← x + dt·δx (rows 2..n: δx_i = x_{i−1})
                let mut acc = s;
                for j in 0..N {
                    acc -= S::splat(self.e[j]) * x[j];
                }
                for i in (1..N).rev() {
                    x[i] += dt * x[i - 1];
                }
                x[0] += dt * acc;
            }
            OperatorForm::Shift => {
                // x ← (I + dt Ē) x + dt β s
                let mut acc = dt * s;
                for j in 0..N {
                    acc += S::splat(self.row0[j]) * x[j];
                }
                for i in (1..N).rev() {
                    x[i] += dt * x[i - 1];
                }
                x[0] = acc;
            }
            OperatorForm::DirectForm => {
                // w = [s_f(k+n−1), …, s_f(k)]: s_f(k+n) = −Σ_j c_j s_f(k+j) + dt^n s(k)
                let mut acc = S::splat(self.gain) * s;
                for j in 0..N {
                    acc -= S::splat(self.c[j]) * x[j];
                }
                for i in (1..N).rev() {
                    x[i] = x[i - 1];
                }
                x[0] = acc;
            }
        }
    }

    /// The filter state [δ^{n−1}s_f(k), …, δs_f(k), s_f(k)] (identical for the three forms in exact
    /// arithmetic), each entry times σ^{i+1} with a time scale (module docs). For `DirectForm` the
    /// derivatives are forward difference quotients of the stored outputs.
    #[inline(always)]
    pub fn output<S: Arith<Elem = T>>(&self, st: &SvfState<S, N>) -> [S; N] {
        match F::KIND {
            OperatorForm::Delta | OperatorForm::Shift => st.w,
            OperatorForm::DirectForm => {
                // d holds s_f(k), s_f(k+1), …, s_f(k+n−1) (ascending time); after j passes of
                // forward differencing d[0] = Δʲ s_f(k)/dtʲ.
                let zero = S::splat(T::zero());
                let mut d = [zero; N];
                for i in 0..N {
                    d[i] = st.w[N - 1 - i];
                }
                let mut out = [zero; N];
                out[N - 1] = d[0];
                let inv_dt = S::splat(self.inv_dt);
                for j in 1..N {
                    for i in 0..N - j {
                        d[i] = (d[i + 1] - d[i]) * inv_dt;
                    }
                    out[N - 1 - j] = d[0];
                }
                out
            }
        }
    }

    /// s_f(k), the lowest-order filtered signal (the last entry of [`Svf::output`]), cheaply.
    #[inline(always)]
    pub fn filtered<S: Arith<Elem = T>>(&self, st: &SvfState<S, N>) -> S {
        st.w[N - 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fdi_traits::{Delta, DirectForm, Shift};

    #[test]
    fn first_order_by_hand() {
        // (δ + 2)^{-1} at dt = 0.25: x ← x + 0.25(−2x + s) = 0.5x + 0.25 s.
        let f = Svf::<f64, Delta, 1>::new(2.0, 0.25).unwrap();
        let mut x = f.init();
        f.step(&mut x, 1.0);
        assert_eq!(f.output(&x), [0.25]);
        f.step(&mut x, 1.0);
        assert_eq!(f.output(&x), [0.375]);
        let g = Svf::<f64, DirectForm, 1>::new(2.0, 0.25).unwrap();
        let mut w = g.init();
        g.step(&mut w, 1.0);
        g.step(&mut w, 1.0);
        assert_eq!(g.output(&w), [0.375]);
    }

    /// ρ = δ/σ: the scaled state is σ^{i+1} times the unscaled one, in every form.
    #[test]
    fn time_scaled_state_is_the_scaled_unscaled_state() {
        fn check<F: fdi_traits::Form>() {
            let (eta, dt, sigma) = (300.0, 1e-4, 256.0);
            let f = Svf::<f64, F, 3>::new(eta, dt).unwrap();
            let g = Svf::<f64, F, 3>::with_time_scale(eta, dt, sigma).unwrap();
            let (mut x, mut y) = (f.init(), g.init());
            let mut worst = 0.0_f64;
            for k in 0..3000 {
                let s = (k as f64 * 7e-3).sin() + 0.3;
                f.step(&mut x, s);
                g.step(&mut y, s);
                let (a, b) = (f.output(&x), g.output(&y));
                for i in 0..3 {
                    let want = a[i] * sigma.powi(i as i32 + 1);
                    worst = worst.max((b[i] - want).abs() / want.abs().max(1e-3));
                }
            }
            // the two realisations round differently: a few hundred eps (direct form: its
            // difference quotients amplify rounding by 1/(η·dt)² ≈ 1e3, docs/numerics.md §3.2)
            let tol = if F::KIND == OperatorForm::DirectForm {
                1e-9
            } else {
                1e-12
            };
            assert!(worst < tol, "{:?}: {worst}", F::KIND);
        }
        check::<Delta>();
        check::<Shift>();
        check::<DirectForm>();
        let g = Svf::<f64, Delta, 2>::with_time_scale(300.0, 1e-4, 300.0).unwrap();
        assert_eq!(g.coefficients_t(), &[2.0, 1.0]); // (ρ + 1)²
        assert_eq!(g.coefficients(), [600.0, 90_000.0]);
        assert!(matches!(
            Svf::<f64, Delta, 2>::with_time_scale(300.0, 1e-4, 0.0),
            Err(FdiError::InvalidConfig {
                field: "time_scale",
                ..
            })
        ));
    }

    #[test]
    fn coefficients_are_binomial() {
        let f = Svf::<f64, Shift, 3>::new(300.0, 1e-4).unwrap();
        assert_eq!(f.coefficients(), [900.0, 270_000.0, 27_000_000.0]);
        let f2 = Svf::<f64, Delta, 2>::new(300.0, 1e-4).unwrap();
        assert_eq!(f2.coefficients(), [600.0, 90_000.0]);
    }

    #[test]
    fn validation() {
        let e = Svf::<f64, Delta, 2>::new(300.0, 1e-2).unwrap_err();
        match e {
            FdiError::Unstable { reason, .. } => {
                assert!(
                    reason.contains("(0, 2)") && reason.contains("6.6667 ms"),
                    "{reason}"
                )
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            Svf::<f64, Delta, 2>::new(-1.0, 1e-4),
            Err(FdiError::InvalidConfig { field: "eta", .. })
        ));
        assert!(matches!(
            Svf::<f32, Shift, 2>::new(300.0, 0.0),
            Err(FdiError::InvalidConfig { field: "dt", .. })
        ));
        assert!(matches!(
            Svf::<f32, Shift, 0>::new(300.0, 1e-4),
            Err(FdiError::InvalidConfig { field: "order", .. })
        ));
        // η·dt = 2 exactly is on the stability boundary: refused.
        assert!(matches!(
            Svf::<f64, Delta, 1>::new(2.0, 1.0),
            Err(FdiError::Unstable { .. })
        ));
    }
}
