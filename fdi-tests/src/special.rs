//! The regularised incomplete gamma and beta functions in logs, accurate in both tails and for large
//! parameters (used by the quantiles in [`crate::quantiles`] and for nothing on the per-sample path).
//!
//! * Both tails are returned as logarithms, so a tail of 1e-200 neither underflows nor loses digits;
//!   the smaller tail is always the one computed directly (series / continued fraction on its fast
//!   side), the other is its complement.
//! * Incomplete gamma: series for P when x < a + 1, continued fraction for Q otherwise (Numerical
//!   Recipes §6.2); prefactor xᵃe⁻ˣ/Γ(a) in Temme's form for a ≥ 10.
//! * Incomplete beta: continued fraction on the side where it converges fast
//!   (x < (a + 1)/(a + b + 2), Numerical Recipes §6.4), in DiDonato & Morris's form with
//!   λ = a − (a + b)x (TOMS 708 `bfrac`), which does not cancel for x ≈ 1 and large b. Up to
//!   [`MAX_TERMS`] iterations (the fraction needs O(√max(a, b)) of them; statrs 0.19 stops at 140,
//!   which is what breaks its F(10, 1e5)). Prefactor
//!   xᵃ yᵇ / B(a, b) from ln B by Stirling differences written without cancellation ([`ln_beta`]),
//!   and for a, b ≥ 10 in the TOMS 708 (`brcomp`) form.
//! * Every loop is capped; a series that has not converged is a typed `FdiError::Numerical`, never a
//!   hang or a poor value.

use fdi_traits::FdiError;
use statrs::function::gamma::ln_gamma;

const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// Remainder of Stirling's series, ln Γ(x) − [(x − ½) ln x − x + ½ ln 2π], for x ≥ 10
/// (terms to x⁻¹³: truncation below 1e-16).
fn stirling_corr(x: f64) -> f64 {
    let r = 1.0 / x;
    let r2 = r * r;
    // Bernoulli coefficients B_{2k} / (2k (2k − 1)).
    const C: [f64; 7] = [
        1.0 / 12.0,
        -1.0 / 360.0,
        1.0 / 1260.0,
        -1.0 / 1680.0,
        1.0 / 1188.0,
        -691.0 / 360_360.0,
        1.0 / 156.0,
    ];
    let mut s = 0.0;
    for c in C.iter().rev() {
        s = s * r2 + c;
    }
    s * r
}

/// ln B(a, b) for a, b > 0, accurate to a few ulp of its magnitude plus ~1e-15 absolute.
pub(crate) fn ln_beta(a: f64, b: f64) -> f64 {
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    if lo >= 10.0 {
        // (lo − ½) ln(lo/(lo+hi)) + (hi − ½) ln(hi/(lo+hi)) − ½ ln(lo+hi) + ½ ln 2π + corrections
        let s = lo + hi;
        (lo - 0.5) * (lo / s).ln() - (hi - 0.5) * (lo / hi).ln_1p() - 0.5 * s.ln()
            + HALF_LN_2PI
            + stirling_corr(lo)
            + stirling_corr(hi)
            - stirling_corr(s)
    } else if hi >= 10.0 {
        // ln Γ(lo) + [ln Γ(hi) − ln Γ(lo + hi)], the bracket by Stirling differences:
        // −(hi − ½) ln(1 + lo/hi) − lo ln(lo + hi) + lo + corr(hi) − corr(lo + hi)
        let s = lo + hi;
        ln_gamma(lo) - (hi - 0.5) * (lo / hi).ln_1p() - lo * s.ln() + lo + stirling_corr(hi)
            - stirling_corr(s)
    } else {
        ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b)
    }
}

/// Iteration cap of every series and continued fraction here. The slowest case on accepted input
/// is a point near the centre with both shape parameters large, which needs O(√max(a, b)) terms
/// (~450 at a = b = 5e5, ~5 000 at 5e7); beyond the cap the evaluation is refused, never looped.
pub(crate) const MAX_TERMS: usize = 100_000;

/// ln(1 + t) − t without cancellation (t > −1).
pub(crate) fn log1pmx(t: f64) -> f64 {
    if t.abs() < 0.5 {
        // ln(1 + t) = 2 atanh(z), z = t/(2 + t); 2z − t = −t·z, so ln(1 + t) − t = −t z + 2(z³/3 + z⁵/5 + …)
        // with |z| ≤ 1/3: 17 terms reach 1e-17 relative.
        let z = t / (2.0 + t);
        let z2 = z * z;
        let mut zk = z * z2;
        let mut s = 0.0;
        let mut k = 3.0;
        for _ in 0..40 {
            let term = zk / k;
            s += term;
            if term.abs() <= 1e-17 * s.abs() {
                break;
            }
            zk *= z2;
            k += 2.0;
        }
        -t * z + 2.0 * s
    } else {
        t.ln_1p() - t
    }
}

/// Tails of a distribution at one point, in logs: ln P(X ≤ x), ln P(X > x), and ln of the
/// "front" factor that the caller turns into the density (see each constructor).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LnTails {
    /// ln P(X ≤ x).
    pub lower: f64,
    /// ln P(X > x).
    pub upper: f64,
    /// Gamma: ln(xᵃ e⁻ˣ / Γ(a)) = ln(x·f(x)). Beta: ln(xᵃ yᵇ / B(a, b)) = ln(x·y·f(x)).
    pub ln_front: f64,
}

fn not_converged(what: &'static str, a: f64, b: f64, x: f64) -> FdiError {
    FdiError::numerical(
        what,
        format!("did not converge in {MAX_TERMS} terms at a = {a:e}, b = {b:e}, x = {x:e}"),
    )
}

/// ln(1 − eˡ) for l ≤ 0 (the complement of a tail given in logs).
fn ln_complement(l: f64) -> f64 {
    if l > -core::f64::consts::LN_2 {
        (-l.exp_m1()).ln()
    } else {
        (-l.exp()).ln_1p()
    }
}

/// ln(xᵃ e⁻ˣ / Γ(a)) for x > 0. For a ≥ 10 as ½ ln(a/2π) + a·(ln(1 + t) − t) − corr(a),
/// t = (x − a)/a (Temme's form: no cancellation between a ln x, x and ln Γ(a) when x ≈ a is large).
fn gamma_ln_front(a: f64, x: f64, ln_x: f64) -> f64 {
    if a < 10.0 {
        a * ln_x - x - ln_gamma(a)
    } else {
        let t = (x - a) / a;
        let l = if t < -0.5 {
            // 1 + t = x/a is better formed from logs than from the rounded t
            ln_x - a.ln() - t
        } else {
            log1pmx(t)
        };
        0.5 * (a / (2.0 * core::f64::consts::PI)).ln() + a * l - stirling_corr(a)
    }
}

/// Regularised incomplete gamma P(a, x), Q(a, x) in logs (Numerical Recipes §6.2): the series for P
/// when x < a + 1, the continued fraction (modified Lentz) for Q otherwise, so that the smaller tail
/// is always computed directly and the other one as its complement. Typed error if the series or
/// fraction does not converge within [`MAX_TERMS`].
pub(crate) fn gamma_ln_tails(a: f64, x: f64) -> Result<LnTails, FdiError> {
    if !(a > 0.0 && a.is_finite() && x >= 0.0) {
        return Err(FdiError::numerical(
            "incomplete gamma",
            format!("arguments outside the domain: a = {a}, x = {x}"),
        ));
    }
    if x == 0.0 {
        return Ok(LnTails {
            lower: f64::NEG_INFINITY,
            upper: 0.0,
            ln_front: f64::NEG_INFINITY,
        });
    }
    if x == f64::INFINITY {
        return Ok(LnTails {
            lower: 0.0,
            upper: f64::NEG_INFINITY,
            ln_front: f64::NEG_INFINITY,
        });
    }
    let ln_front = gamma_ln_front(a, x, x.ln());
    if x < a + 1.0 {
        // P = front · Σ_{n≥0} xⁿ / (a (a+1) ⋯ (a+n))
        let mut term = 1.0 / a;
        let mut sum = term;
        let mut ap = a;
        let mut done = false;
        for _ in 0..MAX_TERMS {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term <= sum * (0.5 * f64::EPSILON) {
                done = true;
                break;
            }
        }
        if !done {
            return Err(not_converged("incomplete gamma series", a, 0.0, x));
        }
        let lower = ln_front + sum.ln();
        Ok(LnTails {
            lower,
            upper: ln_complement(lower),
            ln_front,
        })
    } else {
        // Q = front · 1/(x + 1 − a − 1·(1 − a)/(x + 3 − a − 2·(2 − a)/(x + 5 − a − …)))
        const FPMIN: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / FPMIN;
        let mut d = 1.0 / b;
        let mut h = d;
        let mut done = false;
        for i in 1..MAX_TERMS {
            let i = i as f64;
            let an = -i * (i - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < FPMIN {
                d = FPMIN;
            }
            c = b + an / c;
            if c.abs() < FPMIN {
                c = FPMIN;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() <= f64::EPSILON {
                done = true;
                break;
            }
        }
        if !(done && h > 0.0 && h.is_finite()) {
            return Err(not_converged("incomplete gamma fraction", a, 0.0, x));
        }
        let upper = ln_front + h.ln();
        Ok(LnTails {
            lower: ln_complement(upper),
            upper,
            ln_front,
        })
    }
}

/// Continued fraction of I_x(a, b) / (xᵃ yᵇ / B(a, b)) in the form of DiDonato & Morris (TOMS 708,
/// `bfrac`), written with λ = a − (a + b)·x = (a + b)·y − b supplied by the caller: the classical
/// (Numerical Recipes) fraction forms 1 − (a + b)x/(a + 1), which cancels near its switch point and
/// loses ~eps·b relative when x ≈ 1 and b is large (F(1, 1e6) upper tail: 5e-11; F(1, 1e12): 1e-4);
/// here the same quantity is (1 + λ)/(a + 1) with λ formed from the smaller of x, y. Needs λ > −1
/// (true on the fast side x < (a + 1)/(a + b + 2)). `None` if not converged within [`MAX_TERMS`].
fn beta_frac(a: f64, b: f64, x: f64, y: f64, lambda: f64) -> Option<f64> {
    let c = 1.0 + lambda;
    let c0 = b / a;
    let c1 = 1.0 + 1.0 / a;
    let yp1 = y + 1.0;
    let (mut n, mut p, mut s) = (0.0, 1.0, a + 1.0);
    let (mut an, mut bn, mut anp1, mut bnp1) = (0.0, 1.0, 1.0, c / c1);
    let mut r = c1 / c;
    for _ in 0..MAX_TERMS {
        n += 1.0;
        let t = n / a;
        let w = n * (b - n) * x;
        let e = a / s;
        let alpha = (p * (p + c0) * e * e) * (w * x);
        let e = (1.0 + t) / (c1 + t + t);
        let beta = n + w / s + e * (c + n * yp1);
        p = 1.0 + t;
        s += 2.0;
        let t = alpha * an + beta * anp1;
        an = anp1;
        anp1 = t;
        let t = alpha * bn + beta * bnp1;
        bn = bnp1;
        bnp1 = t;
        let r0 = r;
        r = anp1 / bnp1;
        if !r.is_finite() {
            return None;
        }
        if (r - r0).abs() <= f64::EPSILON * r {
            return (r > 0.0).then_some(r);
        }
        // rescale
        an /= bnp1;
        bn /= bnp1;
        anp1 = r;
        bnp1 = 1.0;
    }
    None
}

/// ln(xᵃ yᵇ / B(a, b)), y = 1 − x. With both parameters ≥ 10 in the form of DiDonato & Morris (TOMS
/// 708, `brcomp`): √(ab/(a+b))/√(2π) · exp(a·L(e_a) + b·L(e_b) − Δcorr), L(t) = ln(1 + t) − t,
/// e_a = x/x₀ − 1, e_b = y/y₀ − 1, x₀ = a/(a+b) — no cancellation between a ln x, b ln y and ln B
/// when a, b ≈ 1e6.
fn beta_ln_front(a: f64, b: f64, x: f64, y: f64, ln_x: f64, ln_y: f64) -> f64 {
    if a.min(b) < 10.0 {
        return a * ln_x + b * ln_y - ln_beta(a, b);
    }
    let s = a + b;
    // λ = a − s·x = s·y − b, from the smaller of x, y
    let lambda = if x <= y { a - s * x } else { s * y - b };
    let ln_s = s.ln();
    let ea = -lambda / a;
    let eb = lambda / b;
    let la = if ea < -0.5 {
        ln_x - (a.ln() - ln_s) - ea
    } else {
        log1pmx(ea)
    };
    let lb = if eb < -0.5 {
        ln_y - (b.ln() - ln_s) - eb
    } else {
        log1pmx(eb)
    };
    let dcorr = stirling_corr(a) + stirling_corr(b) - stirling_corr(s);
    -HALF_LN_2PI + 0.5 * (a.ln() + b.ln() - ln_s) + a * la + b * lb - dcorr
}

/// Regularised incomplete beta I_x(a, b) and its complement in logs, at x with y = 1 − x and
/// ln x, ln y supplied by the caller (so that each can be formed without cancellation, e.g. from
/// ln_1p). The continued fraction is evaluated on the side where it converges fast
/// (x < (a + 1)/(a + b + 2): I_x(a, b) directly; otherwise I_y(b, a) = 1 − I_x(a, b)), which is also
/// the smaller tail away from the centre; the other tail is its complement.
pub(crate) fn beta_ln_tails(
    a: f64,
    b: f64,
    x: f64,
    y: f64,
    ln_x: f64,
    ln_y: f64,
) -> Result<LnTails, FdiError> {
    if !(a > 0.0
        && b > 0.0
        && a.is_finite()
        && b.is_finite()
        && (0.0..=1.0).contains(&x)
        && (0.0..=1.0).contains(&y))
    {
        return Err(FdiError::numerical(
            "incomplete beta",
            format!("arguments outside the domain: a = {a}, b = {b}, x = {x}, y = {y}"),
        ));
    }
    // x (or y) may have underflowed to 0 while its logarithm is still finite (t(1) at 1e-200:
    // x = 1/(1 + t²) ≈ 1e-399): only a true 0 is the end of the support.
    if ln_x == f64::NEG_INFINITY {
        return Ok(LnTails {
            lower: f64::NEG_INFINITY,
            upper: 0.0,
            ln_front: f64::NEG_INFINITY,
        });
    }
    if ln_y == f64::NEG_INFINITY {
        return Ok(LnTails {
            lower: 0.0,
            upper: f64::NEG_INFINITY,
            ln_front: f64::NEG_INFINITY,
        });
    }
    let ln_front = beta_ln_front(a, b, x, y, ln_x, ln_y);
    // λ = a − (a + b)x, from the smaller of x and y
    let lambda = if x <= y {
        a - (a + b) * x
    } else {
        (a + b) * y - b
    };
    if x < (a + 1.0) / (a + b + 2.0) {
        let cf = beta_frac(a, b, x, y, lambda)
            .ok_or_else(|| not_converged("incomplete beta", a, b, x))?;
        let lower = ln_front + cf.ln();
        Ok(LnTails {
            lower,
            upper: ln_complement(lower),
            ln_front,
        })
    } else {
        let cf = beta_frac(b, a, y, x, -lambda)
            .ok_or_else(|| not_converged("incomplete beta", b, a, y))?;
        let upper = ln_front + cf.ln();
        Ok(LnTails {
            lower: ln_complement(upper),
            upper,
            ln_front,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_beta_hand_values() {
        // B(a, 1) = 1/a; B(½, ½) = π; B(m, n) = (m−1)!(n−1)!/(m+n−1)!.
        assert!((ln_beta(20.0, 1.0) + 20f64.ln()).abs() < 1e-14);
        assert!((ln_beta(0.5, 0.5) - core::f64::consts::PI.ln()).abs() < 1e-14);
        // ln B(12, 15) = ln(11! 14! / 26!)
        let f = |n: u32| (1..=n).map(|i| (i as f64).ln()).sum::<f64>();
        let exact = f(11) + f(14) - f(26);
        assert!((ln_beta(12.0, 15.0) - exact).abs() < 1e-13 * exact.abs());
        assert!((ln_beta(3.0, 15.0) - (f(2) + f(14) - f(17))).abs() < 1e-13);
        // Symmetric.
        assert_eq!(ln_beta(3.5, 70.0), ln_beta(70.0, 3.5));
    }

    fn tails(a: f64, b: f64, x: f64) -> (f64, f64) {
        let t = beta_ln_tails(a, b, x, 1.0 - x, x.ln(), (-x).ln_1p()).unwrap();
        (t.lower.exp(), t.upper.exp())
    }

    #[test]
    fn tails_hand_values() {
        // I_x(a, 1) = xᵃ; I_x(1, b) = 1 − (1 − x)ᵇ.
        let (lo, hi) = tails(3.0, 1.0, 0.4);
        assert!((lo - 0.064).abs() < 1e-14 && (hi - 0.936).abs() < 1e-14);
        let (lo, hi) = tails(1.0, 4.0, 0.25);
        assert!((hi - 0.75f64.powi(4)).abs() < 1e-14, "{hi}");
        assert!((lo + hi - 1.0).abs() < 1e-15);
        // far tail, directly: I_x(1, b) upper = (1 − x)ᵇ
        let t = beta_ln_tails(1.0, 50.0, 0.9, 0.1, 0.9f64.ln(), 0.1f64.ln()).unwrap();
        assert!((t.upper - 50.0 * 0.1f64.ln()).abs() < 1e-13 * 115.0);
        // symmetric large parameters: I_½(a, a) = ½ (the TOMS 708 prefactor path)
        let (lo, hi) = tails(5e5, 5e5, 0.5);
        assert!(
            (lo - 0.5).abs() < 1e-13 && (hi - 0.5).abs() < 1e-13,
            "{lo} {hi}"
        );
        assert!(beta_ln_tails(-1.0, 1.0, 0.5, 0.5, -1.0, -1.0).is_err());
    }

    #[test]
    fn gamma_hand_values() {
        // a = 1: Q(1, x) = e⁻ˣ, in logs exactly −x even where e⁻ˣ underflows.
        for x in [1e-10, 0.5, 3.0, 40.0, 800.0] {
            let t = gamma_ln_tails(1.0, x).unwrap();
            assert!((t.upper + x).abs() <= 1e-14 * x.max(1.0), "{x}: {t:?}");
            assert!(
                (t.lower - (-(-x).exp_m1()).ln()).abs() < 1e-13,
                "{x}: {t:?}"
            );
        }
        // a = ½: P(½, x) = erf(√x)
        let t = gamma_ln_tails(0.5, 0.5).unwrap();
        assert!((t.lower.exp() - 0.682_689_492_137_085_9).abs() < 1e-15);
        // large a: P(a, a) → ½ + 1/(3√(2πa)) (Temme), within O(1/a)
        let a = 1e6;
        let t = gamma_ln_tails(a, a).unwrap();
        let approx = 0.5 + 1.0 / (3.0 * (2.0 * core::f64::consts::PI * a).sqrt());
        assert!((t.lower.exp() - approx).abs() < 1e-8, "{t:?}");
        assert!(gamma_ln_tails(0.0, 1.0).is_err());
    }

    #[test]
    fn log1pmx_matches_direct_form() {
        for t in [-0.9f64, -0.49, -0.1, 0.3, 0.49, 2.0] {
            let direct = t.ln_1p() - t;
            assert!((log1pmx(t) - direct).abs() <= 1e-14 * direct.abs(), "{t}");
        }
        // small t: the Taylor series −t²/2 + t³/3 − t⁴/4, where the direct form cancels
        for t in [-1e-5f64, 1e-8, 3e-5] {
            let taylor = -t * t / 2.0 + t * t * t / 3.0 - t.powi(4) / 4.0 + t.powi(5) / 5.0;
            assert!((log1pmx(t) - taylor).abs() <= 1e-15 * taylor.abs(), "{t}");
        }
    }
}
