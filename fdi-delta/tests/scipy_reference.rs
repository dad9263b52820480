//! `discretize_zoh` against independent reference values (tools/reference/zoh_reference.py; the
//! versions of python, numpy, scipy and mpmath are in the JSON header).
//!
//! Error measure: per coefficient vector v (num or den), max_i |v_i − ref_i| / max_i |ref_i|, i.e.
//! relative to the largest coefficient magnitude of that vector (some coefficients are near zero,
//! e.g. the sampling-zero terms, so a per-coefficient relative error would be meaningless there).
//!
//! * `z` and `delta` (120-digit mpmath values rounded to double): required ≤ 1e-12 relative to the
//!   largest coefficient, and ≤ 1e-10 per coefficient for every coefficient above 1e-9 of the largest
//!   (measured ≤ 1e-15 resp. a few 1e-15: print the table with `--nocapture`).
//! * `scipy` (scipy.signal.cont2discrete, method "zoh"): scipy's own tf path (`ss2tf` forms the
//!   numerator as poly(A − BC) + (D − 1)·poly(A)) cancels digits when the numerator is much smaller
//!   than the denominator; the JSON records its distance from the 120-digit values. We require
//!   agreement with scipy to 1e-10 or to 2× scipy's own recorded error plus 1e-13, whichever is
//!   larger — and we require 1e-10 against the 120-digit values regardless.

use fdi_delta::discretize_zoh;
use serde_json::Value;

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn rel_to_max(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "lengths differ: {a:?} vs {b:?}");
    let scale = b.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let d = a
        .iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
    if scale == 0.0 { d } else { d / scale }
}

/// Worst per-coefficient relative error over the coefficients that are not negligible
/// (|ref| ≥ 1e-9·max|ref|): the small sampling-zero terms must be accurate too, not only the
/// large ones.
fn worst_coefficientwise(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .filter(|(_, y)| y.abs() >= 1e-9 * scale && **y != 0.0)
        .fold(0.0_f64, |m, (x, y)| m.max(((x - y) / y).abs()))
}

#[test]
fn zoh_matches_reference_values() {
    let text = include_str!("data/zoh_reference.json");
    let doc: Value = serde_json::from_str(text).expect("valid JSON");
    assert!(
        doc["scipy"].as_str().is_some(),
        "header records scipy version"
    );
    let systems = doc["systems"].as_array().expect("systems");
    assert!(systems.len() >= 8);
    let mut paper_seen = 0;
    for s in systems {
        let name = s["name"].as_str().unwrap();
        let num_s = vecf(&s["num_s"]);
        let den_s = vecf(&s["den_s"]);
        let dt = s["dt"].as_f64().unwrap();
        if name.starts_with("paper") {
            paper_seen += 1;
            // The inputs are the MLV `paper` variant built from the SPEC 2.1 constants.
            let (ki, kz, m, r, l0) = (44.0_f64, 58000.0_f64, 3.0_f64, 7.0_f64, 0.033_f64);
            let (a0, a1, b0, p) = (-kz / m, ki * ki / (m * r), -ki / (m * l0), r / l0);
            assert_eq!(num_s, vec![b0]);
            assert_eq!(den_s, vec![1.0, a1 + p, a0 + p * a1, p * a0]);
        }
        let d = discretize_zoh(&num_s, &den_s, dt).expect("discretises");
        let checks = [
            ("z.num", d.z.num(), vecf(&s["z"]["num"])),
            ("z.den", d.z.den(), vecf(&s["z"]["den"])),
            ("delta.num", d.delta.num(), vecf(&s["delta"]["num"])),
            ("delta.den", d.delta.den(), vecf(&s["delta"]["den"])),
        ];
        for (what, got, want) in checks {
            let e = rel_to_max(got, &want);
            let ec = worst_coefficientwise(got, &want);
            println!("{name:28} {what:10} vs 120-digit: {e:.2e} (coefficient-wise {ec:.2e})");
            assert!(
                e <= 1e-12,
                "{name} {what}: relative-to-max error {e:e} > 1e-12\n got  {got:?}\n want {want:?}"
            );
            assert!(
                ec <= 1e-10,
                "{name} {what}: coefficient-wise relative error {ec:e} > 1e-10\n got  {got:?}\n want {want:?}"
            );
        }
        for part in ["num", "den"] {
            let got = if part == "num" { d.z.num() } else { d.z.den() };
            let want = vecf(&s["scipy"][part]);
            let scipy_err = s["scipy_vs_mp_rel"][part].as_f64().unwrap();
            let tol = (2.0 * scipy_err + 1e-13).max(1e-10);
            let e = rel_to_max(got, &want);
            println!(
                "{name:28} z.{part:8} vs scipy:     {e:.2e} (scipy's own error {scipy_err:.2e})"
            );
            assert!(e <= tol, "{name} z.{part} vs scipy: {e:e} > {tol:e}");
        }
    }
    assert_eq!(paper_seen, 2, "paper at dt = 1e-4 and 1e-3");
}
