//! Heavy-tail quantiles (SPEC 5: every quantile the configuration accepts, α down to 1e-12 and degrees
//! of freedom from 1, accurate to 1e-12 relative): the mpmath grid of tests/data/quantiles_tails.csv
//! (tools/reference/quantiles_reference.py tails), closed forms by hand, and the inputs that used to
//! panic (tiny α) or hang (long reference window).
#![cfg(feature = "std")]

mod common;

use common::{csv_rows, rel};
use fdi_tests::quantiles;
use fdi_traits::FdiError;

const TOL: f64 = 1e-12;

/// The quantile a row asks for: `lower` rows call the p-function with p = prob, `upper` rows the
/// `*_upper` function with q = prob.
fn eval(dist: &str, tail: &str, prob: f64, a: f64, b: f64) -> Result<f64, FdiError> {
    match (dist, tail) {
        ("chi2", "lower") => quantiles::chi_squared(a, prob),
        ("chi2", "upper") => quantiles::chi_squared_upper(a, prob),
        ("f", "lower") => quantiles::fisher(a, b, prob),
        ("f", "upper") => quantiles::fisher_upper(a, b, prob),
        ("t", "lower") => quantiles::student(a, prob),
        ("t", "upper") => quantiles::student_upper(a, prob),
        ("norm", "lower") => quantiles::normal(prob),
        ("norm", "upper") => quantiles::normal_upper(prob),
        _ => panic!("unknown row {dist} {tail}"),
    }
}

#[test]
fn tail_grid_matches_mpmath() {
    let rows = csv_rows(include_str!("data/quantiles_tails.csv"));
    assert!(rows.len() > 3000, "{} rows", rows.len());
    let (mut worst, mut worst_row) = (0.0f64, String::new());
    let mut failures = Vec::new();
    let mut refused = 0;
    for r in &rows {
        let (dist, tail) = (r[0].as_str(), r[1].as_str());
        let prob: f64 = r[2].parse().unwrap();
        let a: f64 = r[3].parse().unwrap();
        let b: f64 = r[4].parse().unwrap();
        let got = eval(dist, tail, prob, a, b);
        if r[5] == "out_of_range" {
            // not a normal f64: must be a typed refusal naming the probability
            match got {
                Err(FdiError::InvalidConfig {
                    field: "probability",
                    ..
                }) => refused += 1,
                other => failures.push(format!(
                    "{dist}({a}, {b}) {tail} {prob:e}: expected a refusal, got {other:?}"
                )),
            }
            continue;
        }
        let want: f64 = r[5].parse().unwrap();
        match got {
            Ok(v) => {
                let e = rel(v, want);
                if e > worst {
                    worst = e;
                    worst_row = format!("{dist}({a}, {b}) {tail} {prob:e}: {v:e} vs {want:e}");
                }
                if e.is_nan() || e > TOL {
                    failures.push(format!(
                        "{dist}({a}, {b}) {tail} {prob:e}: {v:e} vs mpmath {want:e} (rel {e:.2e})"
                    ));
                }
            }
            Err(e) => failures.push(format!("{dist}({a}, {b}) {tail} {prob:e}: error {e}")),
        }
    }
    eprintln!(
        "{} rows, {refused} refused as out of range, worst relative error {worst:.3e} ({worst_row})",
        rows.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {} rows fail:\n{}",
        failures.len(),
        rows.len(),
        failures.join("\n")
    );
}

const PI: f64 = core::f64::consts::PI;

#[test]
fn closed_forms() {
    let alphas = [1e-12, 1e-10, 1e-8, 1e-6, 1e-3, 0.05, 0.2];
    let mut probs: Vec<f64> = Vec::new();
    for a in alphas {
        probs.extend([0.5 * a, 1.0 - 0.5 * a, 1.0 - a]);
    }
    for &p in &probs {
        let q = 1.0 - p; // exact for p ≥ ½; the smaller tail otherwise p itself
        // t(1) is Cauchy: tan(π(p − ½)), written with the smaller tail to keep its digits:
        // the upper point at tail τ is 1/tan(πτ).
        let cauchy = if p > 0.5 {
            1.0 / (PI * q).tan()
        } else {
            -1.0 / (PI * p).tan()
        };
        let t1 = quantiles::student(1.0, p).unwrap();
        assert!(rel(t1, cauchy) < TOL, "t(1) at {p}: {t1} vs {cauchy}");
        // F(1, 1) = t(1)²: the F point at p is the t point at (1 + p)/2, i.e. √x = tan(πp/2),
        // = 1/tan(π(1 − p)/2) written with the small tail for p > ½.
        let tt = if p > 0.5 {
            1.0 / (0.5 * PI * q).tan()
        } else {
            (0.5 * PI * p).tan()
        };
        let f11 = quantiles::fisher(1.0, 1.0, p).unwrap();
        assert!(
            rel(f11, tt * tt) < TOL,
            "F(1,1) at {p}: {f11} vs {}",
            tt * tt
        );
        // t(2): (2p − 1)/√(2p(1 − p))
        let t2_exact = (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt();
        let t2 = quantiles::student(2.0, p).unwrap();
        assert!(rel(t2, t2_exact) < TOL, "t(2) at {p}: {t2} vs {t2_exact}");
        // χ²(2): −2 ln(1 − p)
        let c2 = quantiles::chi_squared(2.0, p).unwrap();
        let c2_exact = -2.0 * (-p).ln_1p();
        assert!(
            rel(c2, c2_exact) < TOL,
            "chi2(2) at {p}: {c2} vs {c2_exact}"
        );
        // F(2, ν): P(F > x) = (1 + 2x/ν)^{−ν/2}, so x = (ν/2)((1 − p)^{−2/ν} − 1)
        for nu in [1.0, 2.0, 5.0, 99.0, 19_999.0, 1e6] {
            let exact = 0.5 * nu * (-(2.0 / nu) * (-p).ln_1p()).exp_m1();
            let f = quantiles::fisher(2.0, nu, p).unwrap();
            assert!(
                rel(f, exact) < TOL,
                "F(2, {nu}) at {p}: {f} vs {exact} (rel {:e})",
                rel(f, exact)
            );
        }
    }
    // The cases quoted in issue 11.
    let f = quantiles::fisher(1.0, 1.0, 1.0 - 0.5e-10).unwrap();
    assert!(rel(f, 1.621_138_670_010_163_2e20) < TOL, "{f}");
    let t = quantiles::student(1.0, 1.0 - 0.5e-8).unwrap();
    assert!(rel(t, 6.366_197_762_366_195e7) < TOL, "{t}");
    // the upper-tail form takes α/2 itself, with no rounding of 1 − α/2
    let t = quantiles::student_upper(1.0, 0.5e-8).unwrap();
    assert!(rel(t, 1.0 / (PI * 0.5e-8).tan()) < TOL, "{t}");
    let c = quantiles::chi_squared_upper(2.0, 1e-200).unwrap();
    assert!(rel(c, 400.0 * 10f64.ln()) < TOL, "{c}");
}

#[test]
fn tiny_probability_is_typed_error_or_accurate_without_panic() {
    // α = 1e-200 at p = α/2, and beyond the supported minimum
    for (df, p) in [(1.0, 0.5e-200), (5.0, 0.5e-200), (1000.0, 1e-200)] {
        match quantiles::chi_squared(df, p) {
            Ok(x) => assert!(x.is_finite() && x > 0.0),
            Err(FdiError::InvalidConfig {
                field: "probability",
                reason,
            }) => assert!(reason.contains(&format!("{p:e}")), "{reason}"),
            Err(e) => panic!("unexpected {e:?}"),
        }
    }
    // χ²(1) at 1e-200 would be ~1e-400: refused, naming the probability
    assert!(matches!(
        quantiles::chi_squared(1.0, 1e-200),
        Err(FdiError::InvalidConfig {
            field: "probability",
            ..
        })
    ));
    // Cauchy at 1e-200 is representable: −1/(π·1e-200)
    let t = quantiles::student(1.0, 1e-200).unwrap();
    assert!(rel(t, -1.0 / (PI * 1e-200)) < TOL, "{t}");
    let z = quantiles::normal(1e-200).unwrap();
    assert!(rel(z, -30.205_594_179_579_64) < TOL, "{z}");
    // below MIN_TAIL: a typed refusal with the range
    for p in [1e-310, 1.0 - 1e-17] {
        for r in [
            quantiles::chi_squared(3.0, p),
            quantiles::fisher(1.0, 2.0, p),
            quantiles::student(4.0, p),
            quantiles::normal(p),
        ] {
            assert!(
                matches!(r, Err(FdiError::InvalidConfig { field: "probability", ref reason })
                    if reason.contains("1e-300") || reason.contains("(0, 1)")),
                "{p}: {r:?}"
            );
        }
    }
}

#[test]
fn very_long_reference_window_returns() {
    // df2 = 1e7 and 1e9 (issue 12: statrs's inv_beta_reg could loop): capped algorithm, accurate
    // value; F(d1, ∞) = χ²(d1)/d1 is the limit, approached at O(1/df2).
    for d2 in [1e7, 1e9, 1e12] {
        for d1 in [1.0, 2.0, 19.0, 999.0] {
            for p in [0.5e-12, 0.025, 0.975, 1.0 - 0.5e-12] {
                let f = quantiles::fisher(d1, d2, p).unwrap();
                let c = quantiles::chi_squared(d1, p).unwrap() / d1;
                assert!(
                    rel(f, c) < 100.0 * (d1 + 100.0) / d2,
                    "F({d1}, {d2}) at {p}: {f} vs chi2 limit {c}"
                );
            }
        }
    }
    // both degrees of freedom large: O(√df) continued-fraction terms, still well inside the cap
    let f = quantiles::fisher(1e6, 1e9, 0.975).unwrap();
    assert!(f > 1.0 && f < 1.01, "{f}");
    // Student with ν = 1e9 is the normal to O(1/ν)
    let t = quantiles::student(1e9, 1.0 - 0.5e-12).unwrap();
    let z = quantiles::normal(1.0 - 0.5e-12).unwrap();
    assert!(rel(t, z) < 1e-7, "{t} vs {z}");
    // parameters so large that the fraction would need more than its cap: a typed error (or a value),
    // never a hang
    match quantiles::fisher(1e300, 1e300, 0.3) {
        Ok(v) => assert!((v - 1.0).abs() < 1e-6, "{v}"),
        Err(e) => assert!(matches!(e, FdiError::Numerical { .. }), "{e:?}"),
    }
}
