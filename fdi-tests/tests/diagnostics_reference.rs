//! Residual diagnostics against statsmodels 0.15.0 / scipy 1.17.1 on fixed series
//! (`tools/reference/diagnostics_reference.py` → `tests/data/diagnostics_reference.json`).
#![cfg(feature = "std")]

use fdi_tests::diagnostics::{
    DiagnosticsConfig, acf, bartlett_band, cusum_of_squares, diagnose, jarque_bera, kolmogorov_sf,
    ljung_box, ljung_box_lags,
};
use serde_json::Value;

fn data() -> Value {
    let text = include_str!("data/diagnostics_reference.json");
    serde_json::from_str(text).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

/// |a − b| ≤ tol · max(1, |b|) for statistics; relative for p-values (down to 1e-300).
fn close(what: &str, a: f64, b: f64, tol: f64) {
    let scale = b.abs().max(if b.abs() < 1e-3 { b.abs() } else { 1.0 });
    assert!(
        (a - b).abs() <= tol * scale.max(1e-300),
        "{what}: got {a:e}, reference {b:e}, diff {:e}",
        (a - b).abs()
    );
}

#[test]
fn matches_statsmodels_and_scipy() {
    let d = data();
    for c in d["cases"].as_array().unwrap() {
        let name = c["name"].as_str().unwrap();
        let x = vecf(&c["x"]);
        let n = x.len();
        let p = c["fitted_params"].as_u64().unwrap() as usize;
        let lags = c["acf_lags"].as_u64().unwrap() as usize;
        let h = c["ljung_box_lags"].as_u64().unwrap() as usize;
        assert_eq!(ljung_box_lags(n, p), h, "{name}: lag rule");
        let r = acf(&x, lags).unwrap();
        for (k, (a, b)) in r.iter().zip(vecf(&c["acf"])).enumerate() {
            close(&format!("{name} acf[{k}]"), *a, b, 1e-12);
        }
        let band = bartlett_band(&r, n, 0.95).unwrap();
        for (k, (a, b)) in band.iter().zip(vecf(&c["bartlett_half_width"])).enumerate() {
            close(&format!("{name} bartlett[{k}]"), *a, b, 1e-12);
        }
        let lb = ljung_box(&r, n, h, p).unwrap();
        close(
            &format!("{name} Q"),
            lb.statistic,
            f(&c["ljung_box_q"]),
            1e-12,
        );
        close(
            &format!("{name} Q p"),
            lb.p_value,
            f(&c["ljung_box_p"]),
            1e-12,
        );
        let jb = jarque_bera(&x).unwrap();
        close(
            &format!("{name} JB"),
            jb.statistic,
            f(&c["jarque_bera"]),
            1e-12,
        );
        close(
            &format!("{name} JB p"),
            jb.p_value,
            f(&c["jarque_bera_p"]),
            1e-12,
        );
        close(
            &format!("{name} skew"),
            jb.skewness,
            f(&c["skewness"]),
            1e-12,
        );
        close(
            &format!("{name} kurt"),
            jb.kurtosis,
            f(&c["kurtosis"]),
            1e-12,
        );
        let cs = cusum_of_squares(&x).unwrap();
        close(
            &format!("{name} CUSUM²"),
            cs.statistic,
            f(&c["cusum_of_squares"]),
            1e-12,
        );
        assert_eq!(
            cs.argmax as u64,
            c["cusum_of_squares_argmax"].as_u64().unwrap()
        );
        close(
            &format!("{name} CUSUM² p"),
            cs.p_value,
            f(&c["cusum_of_squares_p"]),
            1e-12,
        );
        // The one-call report carries the same numbers.
        let dg = diagnose(
            &x,
            &DiagnosticsConfig {
                fitted_params: p,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(dg.ljung_box, lb);
        assert_eq!(dg.acf.values.len(), lags + 1);
        assert_eq!(dg.white, lb.p_value >= 0.05 / 3.0);
    }
}

#[test]
fn kolmogorov_matches_scipy() {
    for pair in data()["kolmogorov_sf"].as_array().unwrap() {
        let x = f(&pair[0]);
        let q = f(&pair[1]);
        // near 1 the survival function is 1 − (tiny), compare absolutely there
        let got = kolmogorov_sf(x);
        assert!(
            (got - q).abs() <= 1e-12 * q.max(1e-300) || (q > 0.5 && (got - q).abs() < 1e-14),
            "kolmogorov({x}) = {got:e}, scipy {q:e}"
        );
    }
}

#[test]
fn verdicts_on_the_reference_series() {
    let d = data();
    let get = |name: &str| {
        let c = d["cases"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == name)
            .unwrap();
        diagnose(&vecf(&c["x"]), &DiagnosticsConfig::default()).unwrap()
    };
    let w = get("white_500");
    assert!(w.passed(), "{}", w.verdict);
    let ar = get("ar1_0.8_400");
    assert!(!ar.white && ar.failed.len() == 1, "{}", ar.verdict);
    let t3 = get("student_t3_250");
    assert!(
        !t3.gaussian && t3.constant_variance && t3.white,
        "{}",
        t3.verdict
    );
    let drift = get("drift_300");
    assert!(!drift.constant_variance, "{}", drift.verdict);
}
