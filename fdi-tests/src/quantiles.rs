//! Quantiles of the reference distributions, in f64, computed once at construction (SPEC 5).
//!
//! ## Method
//!
//! No statrs inverse is used (statrs 0.19's `inverse_cdf` starts from a poor value in the heavy tails,
//! panics for a tiny probability and can loop for a long reference window). Each quantile is the root
//! of one equation in the *smaller tail*, solved in logs on both sides:
//!
//! ```text
//!   G(s) = ln T(eˢ) − ln τ = 0,   s = ln x,   T the lower or upper tail, τ its target,
//! ```
//!
//! with T from this crate's regularised incomplete gamma / beta, themselves returned in logs with the
//! smaller tail computed directly ([`crate::special`]): χ²(ν) through P(ν/2, x/2); F(d1, d2) through
//! I_u(d1/2, d2/2), u = r/(1 + r), r = d1·x/d2 (1 − u = 1/(1 + r) formed directly, so F(1, 1) at
//! 1e-12 never forms 1 − 1e-24); Student's t through the beta relation
//! P(T > t) = ½ I_{ν/(ν+t²)}(ν/2, ½) (F(1, ν) = t_ν²), by symmetry for t < 0, and near the median on
//! the central probability P(0 < T < t) = p − ½ instead; Beta(a, b) directly. In (ln x, ln T) the
//! power-law tails (T ∝ x^{ν/2} near 0, T ∝ x^{−d2/2} above) are straight lines, so Newton's step is
//! exact there — this is what replaces the old polish, which refused a step into the √x region and kept
//! statrs's start (F(1, 1) at α = 1e-10 was 2.03e19 against 1.62e20).
//!
//! The root finder is safeguarded Newton (Numerical Recipes `rtsafe`): until a sign change is seen it
//! steps outwards with Newton steps or doubling steps inside the normal f64 range, afterwards it keeps
//! the bracket and bisects whenever Newton would leave it or does not halve the step. It stops when the
//! step in s (a relative step in x) is below 4 ulp, then takes one last Newton step in x itself (s has
//! only ~1e-14 absolute resolution at |s| ≈ 50). At most [`MAX_ITER`] = 200 iterations; otherwise, and
//! whenever an incomplete-function evaluation does not converge within its own cap, the result is
//! `FdiError::Numerical`, never a poor value and never a hang. The normal quantile is Wichura's
//! AS 241 (PPND16, ~1e-16 relative).
//!
//! ## Accepted input and accuracy
//!
//! Any probability in (0, 1) whose smaller tail min(p, 1 − p) is at least [`MIN_TAIL`] = 1e-300 and
//! whose quantile is a normal (finite, ≥ 2.2e-308) f64; any finite degrees of freedom > 0 (cost grows
//! like √ν only near the centre with both parameters large; ν up to 1e9 is fast). Anything else is a
//! typed `InvalidConfig { field: "probability" }` naming the probability and the range — for instance
//! χ²(1) at p = 1e-200, whose quantile is ~1e-400.
//!
//! Accuracy: every quantile of `tests/data/quantiles_tails.csv` — χ², F, t and normal at
//! α/2, 1 − α/2, 1 − α for α from 1e-12 to 0.2, degrees of freedom 1 … 1e6 (F: d1 ∈ {1, 2, 5, 19, 99,
//! 1000, …}, d2 ∈ {1, 2, 3, 5, …, 1e6}), plus tails 1e-30 … 1e-200 — is within 1e-12 relative of the
//! mpmath value at 60 digits (`tests/quantile_tails.rs`, reference data from
//! `tools/reference/quantiles_reference.py tails`); measured worst case 8.2e-14 over its 3 958 rows
//! (for tails ≪ 1e-12 the log-space evaluation costs ~|ln τ|·ε: 3e-14 at 1e-200). The closed forms (t(1)
//! Cauchy, t(2), F(1, 1) = t(1)², F(2, ν), χ²(2)) are checked by hand.
//!
//! ## p or the tail probability
//!
//! The two-sided thresholds are asked for at p = 1 − α/2; in f64 that p is rounded (1 − 5e-13 has an
//! error of up to 5.6e-17, i.e. 1e-4 of α/2), and the quantile returned is the exact one *at the
//! rounded p* (1 − p is exact in f64, so nothing further is lost). To ask for the upper tail without
//! that rounding, use the `*_upper` functions, which take q = P(X > x) directly.
//!
//! References: W. H. Press et al., *Numerical Recipes*, 3rd ed., §6.2, §6.4, §9.4 (`rtsafe`);
//! A. R. DiDonato, A. H. Morris, "Algorithm 708", ACM TOMS 18 (1992) (`brcomp`);
//! N. M. Temme, *Special Functions* (1996), §11.2; M. J. Wichura, "Algorithm AS 241", Applied
//! Statistics 37 (1988).
//!
//! ```
//! # use fdi_tests::quantiles;
//! // chi2.ppf(0.95, 10) = 18.307038053275146 (scipy 1.17.1)
//! let q = quantiles::chi_squared(10.0, 0.95).unwrap();
//! assert!((q - 18.307038053275146).abs() < 1e-12 * q);
//! // t(1) is Cauchy: the upper 1e-8 point is 1/tan(π·1e-8)
//! let t = quantiles::student_upper(1.0, 1e-8).unwrap();
//! assert!((t - 31_830_988.618_379_05).abs() < 1e-12 * t);
//! ```

use fdi_traits::FdiError;
// ln Γ is a closed form (Lanczos): no loop, no panic.
use statrs::function::gamma::ln_gamma;

use crate::special::{self, LnTails};

/// Smallest tail probability min(p, 1 − p) accepted.
pub const MIN_TAIL: f64 = 1e-300;

/// Iteration cap of the root finder.
pub const MAX_ITER: usize = 200;

/// Which tail a target probability refers to.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Tail {
    /// P(X ≤ x) = τ.
    Lower,
    /// P(X > x) = τ.
    Upper,
}

/// Splits a lower-tail probability p into the smaller tail: (Lower, p) or (Upper, 1 − p), the latter
/// exact in f64 for p ∈ [½, 1) (Sterbenz).
fn split_p(p: f64) -> (Tail, f64) {
    if p <= 0.5 {
        (Tail::Lower, p)
    } else {
        (Tail::Upper, 1.0 - p)
    }
}

/// The same for an upper-tail probability q.
fn split_q(q: f64) -> (Tail, f64) {
    if q <= 0.5 {
        (Tail::Upper, q)
    } else {
        (Tail::Lower, 1.0 - q)
    }
}

fn check_prob(field: &'static str, p: f64) -> Result<(), FdiError> {
    if !(p.is_finite() && p > 0.0 && p < 1.0) {
        return Err(FdiError::invalid(
            "probability",
            format!("a quantile needs a probability {field} in (0, 1), got {p}"),
        ));
    }
    let tail = p.min(1.0 - p);
    if tail < MIN_TAIL {
        return Err(FdiError::invalid(
            "probability",
            format!(
                "{field} = {p:e}: the smaller tail {tail:e} is below the supported minimum \
                 {MIN_TAIL:e} (accepted: {MIN_TAIL:e} ≤ {field} ≤ 1 − {MIN_TAIL:e})"
            ),
        ));
    }
    Ok(())
}

fn check_df(field: &'static str, df: f64) -> Result<(), FdiError> {
    if df.is_finite() && df > 0.0 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            field,
            format!("degrees of freedom must be finite and > 0, got {df}"),
        ))
    }
}

/// ln of the smallest / largest normal f64.
const S_MIN: f64 = -708.396_418_532_264_1;
const S_MAX: f64 = 709.782_712_893_384;

/// Solves T(x) = τ for x > 0 on the given tail. `eval(x)` returns the tails in logs and
/// ln(x·f(x)) (f the density, so d ln T / d ln x = ±x f / T); `s0` is a start value for ln x and
/// `s_hi` the upper end of the support in logs (S_MAX, or ~0 for the Beta distribution). `what`
/// names the distribution in errors, `prob` the probability as the caller gave it.
fn solve(
    what: &str,
    prob: f64,
    tail: Tail,
    tau: f64,
    s0: f64,
    s_hi: f64,
    eval: impl Fn(f64) -> Result<(LnTails, f64), FdiError>,
) -> Result<f64, FdiError> {
    let ln_tau = tau.ln();
    // G increasing in s, and G' = dG/ds > 0.
    let g_of = |x: f64| -> Result<(f64, f64), FdiError> {
        let (t, ln_xpdf) = eval(x)?;
        Ok(match tail {
            Tail::Lower => (t.lower - ln_tau, (ln_xpdf - t.lower).exp()),
            Tail::Upper => (ln_tau - t.upper, (ln_xpdf - t.upper).exp()),
        })
    };
    let out_of_range = |below: bool| {
        FdiError::invalid(
            "probability",
            format!(
                "the {what} quantile at probability {prob:e} is {} the normal f64 range \
                 [2.2e-308, 1.8e308]; use a probability closer to ½",
                if below { "below" } else { "above" }
            ),
        )
    };
    let mut s = s0.clamp(S_MIN, s_hi);
    let (mut g, mut dg) = g_of(s.exp())?;
    let (mut lo, mut hi) = (S_MIN, s_hi);
    let (mut lo_ok, mut hi_ok) = (false, false);
    let mut out = 1.0_f64;
    let mut dx_old = f64::INFINITY;
    let mut converged = false;
    for _ in 0..MAX_ITER {
        if g == 0.0 {
            converged = true;
            break;
        }
        if g.is_nan() {
            return Err(FdiError::numerical(
                "quantile",
                format!("{what}: tail not computable at x = {:e}", s.exp()),
            ));
        }
        if g < 0.0 {
            lo = s;
            lo_ok = true;
            if s >= s_hi {
                return Err(out_of_range(false));
            }
        } else {
            hi = s;
            hi_ok = true;
            if s <= S_MIN {
                return Err(out_of_range(true));
            }
        }
        let newton = if dg.is_finite() && dg > 0.0 {
            s - g / dg
        } else {
            f64::NAN
        };
        let inside = newton > lo && newton < hi;
        let next = if lo_ok && hi_ok {
            if inside && (newton - s).abs() <= 0.5 * dx_old.abs() {
                newton
            } else {
                0.5 * (lo + hi)
            }
        } else if inside {
            newton
        } else {
            // not bracketed yet and Newton points outside the range: step outwards
            out *= 2.0;
            if g < 0.0 {
                (s + out).min(hi)
            } else {
                (s - out).max(lo)
            }
        };
        let dx = next - s;
        let tol = 4.0 * f64::EPSILON * s.abs().max(1.0);
        if dx.abs() <= tol || (lo_ok && hi_ok && hi - lo <= tol) {
            s = next;
            converged = true;
            break;
        }
        dx_old = dx;
        s = next;
        (g, dg) = g_of(s.exp())?;
    }
    if !converged {
        return Err(FdiError::numerical(
            "quantile",
            format!(
                "{what} at probability {prob:e}: root finder did not converge in {MAX_ITER} \
                 iterations (bracket in ln x: [{lo}, {hi}])"
            ),
        ));
    }
    // One Newton step in x itself: s = ln x resolves x only to ~|s|·ulp.
    let x = s.exp();
    let (g, dg) = g_of(x)?;
    let step = if dg.is_finite() && dg > 0.0 {
        g / dg
    } else {
        0.0
    };
    if step.is_nan() || step.abs() > 1e-12 {
        return Err(FdiError::numerical(
            "quantile",
            format!("{what} at probability {prob:e}: final correction {step:e} too large"),
        ));
    }
    let x = x * (-step).exp();
    if !(x.is_finite() && x >= f64::MIN_POSITIVE) {
        return Err(out_of_range(x < 1.0));
    }
    Ok(x)
}

/// Wichura's AS 241 (PPND16): the standard normal quantile at p, given q = min(p, 1 − p) exactly.
// Coefficients as published (grouping as printed).
#[allow(clippy::inconsistent_digit_grouping, clippy::excessive_precision)]
fn ppnd16(p: f64, q_small: f64, lower: bool) -> f64 {
    let q = if lower { p - 0.5 } else { 0.5 - q_small };
    if q.abs() <= 0.425 {
        let r = 0.180625 - q * q;
        return q
            * (((((((2509.080_928_730_122_7 * r + 33430.575_583_588_128) * r
                + 67265.770_927_008_7)
                * r
                + 45921.953_931_549_87)
                * r
                + 13731.693_765_509_461)
                * r
                + 1971.590_950_306_551_3)
                * r
                + 133.141_667_891_784_38)
                * r
                + 3.387_132_872_796_366_5)
            / (((((((5226.495_278_852_545 * r + 28729.085_735_721_943) * r
                + 39307.895_800_092_71)
                * r
                + 21213.794_301_586_597)
                * r
                + 5394.196_021_424_751)
                * r
                + 687.187_007_492_057_9)
                * r
                + 42.313_330_701_600_91)
                * r
                + 1.0);
    }
    let mut r = (-q_small.ln()).sqrt();
    let v = if r <= 5.0 {
        r -= 1.6;
        (((((((7.745_450_142_783_414e-4 * r + 0.022_723_844_989_269_184) * r
            + 0.241_780_725_177_450_6)
            * r
            + 1.270_458_252_452_368_4)
            * r
            + 3.647_848_324_763_204_5)
            * r
            + 5.769_497_221_460_691)
            * r
            + 4.630_337_846_156_546)
            * r
            + 1.423_437_110_749_683_5)
            / (((((((1.050_750_071_644_416_9e-9 * r + 5.475_938_084_995_345e-4) * r
                + 0.015_198_666_563_616_457)
                * r
                + 0.148_103_976_427_480_08)
                * r
                + 0.689_767_334_985_1)
                * r
                + 1.676_384_830_183_803_8)
                * r
                + 2.053_191_626_637_759)
                * r
                + 1.0)
    } else {
        r -= 5.0;
        (((((((2.010_334_399_292_288_1e-7 * r + 2.711_555_568_743_487_6e-5) * r
            + 0.001_242_660_947_388_078_4)
            * r
            + 0.026_532_189_526_576_124)
            * r
            + 0.296_560_571_828_504_9)
            * r
            + 1.784_826_539_917_291_3)
            * r
            + 5.463_784_911_164_114)
            * r
            + 6.657_904_643_501_103)
            / (((((((2.044_263_103_389_939_7e-15 * r + 1.421_511_758_316_446e-7) * r
                + 1.846_318_317_510_054_8e-5)
                * r
                + 7.868_691_311_456_133e-4)
                * r
                + 0.014_875_361_290_850_615)
                * r
                + 0.136_929_880_922_735_8)
                * r
                + 0.599_832_206_555_888)
                * r
                + 1.0)
    };
    if lower { -v } else { v }
}

/// Normal quantile for a split target.
fn normal_split(tail: Tail, tau: f64) -> f64 {
    match tail {
        Tail::Lower => ppnd16(tau, tau, true),
        Tail::Upper => ppnd16(1.0 - tau, tau, false),
    }
}

// ---------------------------------------------------------------------------------------------
// χ²

fn chi_squared_split(df: f64, prob: f64, tail: Tail, tau: f64) -> Result<f64, FdiError> {
    let a = 0.5 * df;
    // Start: Wilson–Hilferty, or the lower-tail power law P ≈ (x/2)^a / Γ(a + 1) when WH fails.
    let z = normal_split(tail, tau);
    let h = 2.0 / (9.0 * df);
    let wh = df * (1.0 - h + z * h.sqrt()).powi(3);
    let s0 = if wh > 0.0 && wh.is_finite() {
        wh.ln()
    } else {
        core::f64::consts::LN_2 + (tau.ln() + ln_gamma(a + 1.0)) / a
    };
    let what = format!("chi-squared({df})");
    solve(&what, prob, tail, tau, s0, S_MAX, |x| {
        let t = special::gamma_ln_tails(a, 0.5 * x)?;
        // x f_χ²(x) = y f_Γ(y), y = x/2
        Ok((t, t.ln_front))
    })
}

/// Quantile `χ²_df(p)`: P(X ≤ x) = p (scipy `chi2.ppf(p, df)`).
pub fn chi_squared(df: f64, p: f64) -> Result<f64, FdiError> {
    check_df("df", df)?;
    check_prob("p", p)?;
    let (tail, tau) = split_p(p);
    chi_squared_split(df, p, tail, tau)
}

/// Upper quantile of χ²_df: P(X > x) = q (scipy `chi2.isf(q, df)`), without rounding 1 − q.
pub fn chi_squared_upper(df: f64, q: f64) -> Result<f64, FdiError> {
    check_df("df", df)?;
    check_prob("q", q)?;
    let (tail, tau) = split_q(q);
    chi_squared_split(df, q, tail, tau)
}

// ---------------------------------------------------------------------------------------------
// F

/// Arguments of the beta function for a ratio r ≥ 0 given with its logarithm:
/// (u, 1 − u, ln u, ln(1 − u)) for u = r/(1 + r), each without cancellation.
fn ratio_to_beta(r: f64, ln_r: f64) -> (f64, f64, f64, f64) {
    if r.is_finite() {
        let l1p = r.ln_1p();
        let ln_u = if r > 1.0 {
            -(1.0 / r).ln_1p()
        } else {
            ln_r - l1p
        };
        (r / (1.0 + r), 1.0 / (1.0 + r), ln_u, -l1p)
    } else {
        // r overflows: 1 − u = e^{−ln r} (u = 1 to working precision)
        let ln_y = -ln_r;
        (1.0, ln_y.exp(), -ln_y.exp(), ln_y)
    }
}

fn fisher_split(d1: f64, d2: f64, prob: f64, tail: Tail, tau: f64) -> Result<f64, FdiError> {
    let (a, b) = (0.5 * d1, 0.5 * d2);
    let ln_ratio = d1.ln() - d2.ln();
    // Start: the F quantile is near 1 for large d1, d2, and a power law otherwise: both are met by
    // the bracket search in a few steps.
    let s0 = 0.0;
    let what = format!("F({d1}, {d2})");
    solve(&what, prob, tail, tau, s0, S_MAX, |x| {
        let ln_x = x.ln();
        let r = d1 * x / d2;
        let ln_r = if r >= f64::MIN_POSITIVE && r.is_finite() {
            r.ln()
        } else {
            ln_ratio + ln_x
        };
        let (u, y, ln_u, ln_y) = ratio_to_beta(r, ln_r);
        let t = special::beta_ln_tails(a, b, u, y, ln_u, ln_y)?;
        // x f_F(x) = u y f_β(u) = uᵃ yᵇ / B(a, b)
        Ok((t, t.ln_front))
    })
}

/// Quantile `F_{d1,d2}(p)` of the Fisher–Snedecor distribution (scipy `f.ppf(p, d1, d2)`).
pub fn fisher(d1: f64, d2: f64, p: f64) -> Result<f64, FdiError> {
    check_df("df1", d1)?;
    check_df("df2", d2)?;
    check_prob("p", p)?;
    let (tail, tau) = split_p(p);
    fisher_split(d1, d2, p, tail, tau)
}

/// Upper quantile of F(d1, d2): P(X > x) = q (scipy `f.isf(q, d1, d2)`), without rounding 1 − q.
pub fn fisher_upper(d1: f64, d2: f64, q: f64) -> Result<f64, FdiError> {
    check_df("df1", d1)?;
    check_df("df2", d2)?;
    check_prob("q", q)?;
    let (tail, tau) = split_q(q);
    fisher_split(d1, d2, q, tail, tau)
}

// ---------------------------------------------------------------------------------------------
// Student

/// t > 0 with P(T > t) = tau (tau ≤ ½).
fn student_positive(df: f64, prob: f64, tau: f64) -> Result<f64, FdiError> {
    let (a, b) = (0.5 * df, 0.5);
    let ln_df = df.ln();
    // With r = t²/ν: P(T > t) = ½ I_{1/(1+r)}(ν/2, ½) (the beta side) and
    // P(0 < T < t) = ½ I_{r/(1+r)}(½, ν/2); t f(t) = (1/(1+r))^{ν/2} (r/(1+r))^{½} / B(ν/2, ½).
    let eval = |t: f64| -> Result<(LnTails, f64), FdiError> {
        let ln_t = t.ln();
        let ln_r = 2.0 * ln_t - ln_df;
        let q = t / df.sqrt();
        let r = q * q;
        let (u, y, ln_u, ln_y) = ratio_to_beta(r, ln_r);
        // beta in w = 1/(1+r) = y with parameters (ν/2, ½)
        let bt = special::beta_ln_tails(a, b, y, u, ln_y, ln_u)?;
        let half = core::f64::consts::LN_2;
        let tails = LnTails {
            // lower here = central P(0 < T < t), upper = P(T > t)
            lower: bt.upper - half,
            upper: bt.lower - half,
            ln_front: bt.ln_front,
        };
        Ok((tails, bt.ln_front))
    };
    let z = ppnd16(1.0 - tau, tau, false);
    let s0 = if z > 0.0 { z.ln() } else { 0.0 };
    let what = format!("Student t({df})");
    if tau > 0.25 {
        // near the median: solve on the central probability 0.5 − τ (exact), which keeps the
        // relative accuracy of a small t
        solve(&what, prob, Tail::Lower, 0.5 - tau, s0, S_MAX, eval)
    } else {
        solve(&what, prob, Tail::Upper, tau, s0, S_MAX, eval)
    }
}

fn student_split(df: f64, prob: f64, tail: Tail, tau: f64) -> Result<f64, FdiError> {
    if tau == 0.5 {
        return Ok(0.0);
    }
    let t = student_positive(df, prob, tau)?;
    Ok(match tail {
        Tail::Lower => -t,
        Tail::Upper => t,
    })
}

/// Quantile `t_df(p)` of Student's t distribution (scipy `t.ppf(p, df)`).
pub fn student(df: f64, p: f64) -> Result<f64, FdiError> {
    check_df("df", df)?;
    check_prob("p", p)?;
    let (tail, tau) = split_p(p);
    student_split(df, p, tail, tau)
}

/// Upper quantile of t_df: P(T > t) = q (scipy `t.isf(q, df)`), without rounding 1 − q.
pub fn student_upper(df: f64, q: f64) -> Result<f64, FdiError> {
    check_df("df", df)?;
    check_prob("q", q)?;
    let (tail, tau) = split_q(q);
    student_split(df, q, tail, tau)
}

// ---------------------------------------------------------------------------------------------
// normal, Beta

/// Quantile `z(p)` of the standard normal distribution (scipy `norm.ppf(p)`), Wichura's AS 241.
pub fn normal(p: f64) -> Result<f64, FdiError> {
    check_prob("p", p)?;
    let (tail, tau) = split_p(p);
    Ok(normal_split(tail, tau))
}

/// Upper quantile of the standard normal: P(Z > z) = q (scipy `norm.isf(q)`).
pub fn normal_upper(q: f64) -> Result<f64, FdiError> {
    check_prob("q", q)?;
    let (tail, tau) = split_q(q);
    Ok(normal_split(tail, tau))
}

/// Quantile of the Beta(a, b) distribution (scipy `beta.ppf(p, a, b)`): used by Clopper–Pearson.
/// Accurate relative to x; for a quantile near 1, 1 − x carries the absolute error of x.
pub fn beta(a: f64, b: f64, p: f64) -> Result<f64, FdiError> {
    check_df("a", a)?;
    check_df("b", b)?;
    check_prob("p", p)?;
    let (tail, tau) = split_p(p);
    let m = a / (a + b);
    let what = format!("Beta({a}, {b})");
    // support (0, 1): s ≤ ln(1 − ε/2)
    let s_hi = -0.5 * f64::EPSILON;
    solve(&what, p, tail, tau, m.ln(), s_hi, |x| {
        let t = special::beta_ln_tails(a, b, x, 1.0 - x, x.ln(), (-x).ln_1p())?;
        // x f(x) = xᵃ y^{b−1} / B = front / y
        let ln_xpdf = t.ln_front - (-x).ln_1p();
        Ok((t, ln_xpdf))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_values() {
        // χ²_2 has F(x) = 1 − exp(−x/2): the quantile is −2 ln(1 − p), exactly.
        for p in [0.001, 0.05, 0.5, 0.9, 0.999] {
            let q = chi_squared(2.0, p).unwrap();
            let exact = -2.0 * (-p).ln_1p();
            assert!((q - exact).abs() <= 1e-13 * exact, "{p}: {q} vs {exact}");
        }
        // t_1 is Cauchy: quantile tan(π(p − 1/2)).
        for p in [0.01, 0.2, 0.8, 0.995] {
            let q = student(1.0, p).unwrap();
            let exact = (core::f64::consts::PI * (p - 0.5)).tan();
            assert!(
                (q - exact).abs() <= 1e-12 * exact.abs(),
                "{p}: {q} vs {exact}"
            );
        }
        // Beta(1, 1) is uniform; Beta(a, 1) has quantile p^{1/a}.
        assert!((beta(1.0, 1.0, 0.3).unwrap() - 0.3).abs() < 1e-14);
        let x = beta(3.0, 1.0, 1e-9).unwrap();
        assert!((x - 1e-3).abs() < 1e-14 * 1e-3, "{x}");
        assert_eq!(student(7.0, 0.5).unwrap(), 0.0);
    }

    #[test]
    fn bad_arguments_are_typed_errors() {
        assert!(matches!(
            chi_squared(3.0, 1.0),
            Err(FdiError::InvalidConfig {
                field: "probability",
                ..
            })
        ));
        assert!(matches!(
            chi_squared(0.0, 0.5),
            Err(FdiError::InvalidConfig { field: "df", .. })
        ));
        assert!(matches!(
            fisher(1.0, f64::NAN, 0.5),
            Err(FdiError::InvalidConfig { field: "df2", .. })
        ));
        assert!(matches!(
            beta(1.0, -1.0, 0.5),
            Err(FdiError::InvalidConfig { field: "b", .. })
        ));
        assert!(matches!(normal(0.0), Err(FdiError::InvalidConfig { .. })));
        assert!(matches!(
            student(3.0, 1e-310),
            Err(FdiError::InvalidConfig {
                field: "probability",
                ..
            })
        ));
    }
}
