//! Stiff systems with a finite zero (issue 11): `discretize_zoh` against 120-digit mpmath values
//! (tools/reference/zoh_reference.py, `stiff_systems`: poles spread over 2–6 decades, a zero, a
//! double pole at −1e6, dt = 1e-6, 1e-4, 1e-2; the versions of the tools are in the JSON header).
//!
//! Tolerance of δ coefficient k: `4·eps·(n+1)·κ_k`, where κ_k is the componentwise relative
//! condition number of that coefficient with respect to the given s coefficients (computed by the
//! generator, Σᵢ |∂c_k/∂pᵢ|·|pᵢ|/|c_k|; at most 2.0002 over these cases). An algorithm that is
//! componentwise backward stable with respect to the s coefficients, with a backward error of
//! (n+1) roundings per coefficient (the Hessenberg recurrences add at most n+1 products into each
//! coefficient), meets this with the safety factor 4: for n = 3 it is 7.1e-15.
//!
//! The DC gain num_δ[n]/den_δ[n] equals the continuous b_n/a_n exactly for ZOH (A_δ = AΩ with Ω
//! commuting with A, so C(−A_δ)⁻¹B_δ = C(−A)⁻¹B): tolerance 4·eps (three roundings).

use fdi_delta::discretize_zoh;
use serde_json::Value;

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn cases() -> Vec<Value> {
    let doc: Value =
        serde_json::from_str(include_str!("data/zoh_reference.json")).expect("valid JSON");
    assert!(doc["mpmath"].as_str().is_some(), "header records mpmath");
    let s = doc["stiff_systems"]
        .as_array()
        .expect("stiff_systems")
        .clone();
    assert!(s.len() >= 18);
    s
}

fn rel(got: f64, want: f64) -> f64 {
    if want == 0.0 {
        got.abs()
    } else {
        ((got - want) / want).abs()
    }
}

#[test]
fn stiff_delta_coefficients_match_mpmath() {
    let eps = f64::EPSILON;
    let mut worst = [(0.0_f64, String::new()), (0.0_f64, String::new())];
    let mut failures = Vec::new();
    for s in cases() {
        let name = s["name"].as_str().unwrap();
        let dt = s["dt"].as_f64().unwrap();
        let d = discretize_zoh(&vecf(&s["num_s"]), &vecf(&s["den_s"]), dt).expect("discretises");
        let n = d.delta.order();
        for part in ["num", "den"] {
            let got = if part == "num" {
                d.delta.num()
            } else {
                d.delta.den()
            };
            let want = vecf(&s["delta"][part]);
            let cond = &s[format!("delta_{part}_cond")];
            for k in 0..=n {
                let kappa = cond[k].as_f64().unwrap_or(1.0).max(1.0);
                let tol = 4.0 * eps * (n + 1) as f64 * kappa;
                let e = rel(got[k], want[k]);
                let w = &mut worst[usize::from(part == "den")];
                if e > w.0 {
                    *w = (e, format!("{name} {part}[{k}]"));
                }
                if e > tol {
                    failures.push(format!(
                        "{name} δ {part}[{k}]: relative error {e:.2e} > {tol:.2e} (κ = {kappa:.3}): got {:e}, want {:e}",
                        got[k], want[k]
                    ));
                }
            }
        }
    }
    for (part, w) in ["num", "den"].iter().zip(&worst) {
        println!(
            "worst δ {part} coefficient relative error {:.2e} at {}",
            w.0, w.1
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn stiff_delta_dc_gain_is_the_continuous_one() {
    let mut failures = Vec::new();
    for s in cases() {
        let name = s["name"].as_str().unwrap();
        let d = discretize_zoh(
            &vecf(&s["num_s"]),
            &vecf(&s["den_s"]),
            s["dt"].as_f64().unwrap(),
        )
        .unwrap();
        let n = d.delta.order();
        let g = d.delta.num()[n] / d.delta.den()[n];
        let want = s["dc_gain"].as_f64().unwrap();
        let e = rel(g, want);
        println!("{name:40} DC gain relative error {e:.2e}");
        if e > 4.0 * f64::EPSILON {
            failures.push(format!(
                "{name}: DC gain {g:e} vs {want:e} (relative {e:.2e})"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn z_denominator_is_exactly_monic_and_flags_tiny_coefficients() {
    for s in cases() {
        let name = s["name"].as_str().unwrap();
        let d = discretize_zoh(
            &vecf(&s["num_s"]),
            &vecf(&s["den_s"]),
            s["dt"].as_f64().unwrap(),
        )
        .unwrap();
        assert_eq!(d.z.den()[0], 1.0, "{name}: z den {:?}", d.z.den());
        assert_eq!(d.delta.den()[0], 1.0, "{name}: δ den {:?}", d.delta.den());
        // Every coefficient the flag calls reliable agrees with the exact one to 1e-9 relative;
        // every coefficient below 1e-20 of the largest is flagged.
        let want = vecf(&s["z"]["den"]);
        let flags = d.z_den_unreliable();
        assert_eq!(flags.len(), want.len());
        for (k, (&got, &w)) in d.z.den().iter().zip(&want).enumerate() {
            if w.abs() < 1e-20 {
                assert!(
                    flags[k],
                    "{name}: z den[{k}] = {got:e} (exact {w:e}) not flagged"
                );
            }
            if !flags[k] {
                assert!(
                    rel(got, w) < 1e-9,
                    "{name}: z den[{k}] = {got:e} (exact {w:e}) flagged reliable"
                );
            }
        }
        assert_eq!(d.z_tiny_coefficients_unreliable(), flags.iter().any(|&f| f));
    }
}

#[test]
fn double_pole_at_minus_1e6_dt_1e4() {
    // Exact z denominator [1, −2e^{−100}, e^{−200}] = [1, −7.44e-44, 1.38e-87]: a double computation
    // gets rounding noise of ~1e-16 there; the flag says so, and the δ form is accurate.
    let d = discretize_zoh(&[1.0], &[1.0, 2e6, 1e12], 1e-4).unwrap();
    assert_eq!(d.z.den()[0], 1.0);
    assert_eq!(d.z_den_unreliable(), vec![false, true, true]);
    assert!(d.z_tiny_coefficients_unreliable());
    let a = -(-100.0_f64).exp_m1() / 1e-4; // (1 − e^{−100})/dt
    let want = [1.0, 2.0 * a, a * a];
    for (g, w) in d.delta.den().iter().zip(want) {
        assert!(rel(*g, w) <= 4.0 * f64::EPSILON, "{:?}", d.delta.den());
    }
    // A benign case has no unreliable coefficient.
    let e = discretize_zoh(&[1.0], &[1.0, 3.0, 2.0], 0.1).unwrap();
    assert!(!e.z_tiny_coefficients_unreliable());
}
