//! The fixed-point word-length study (`fdi wordlength --fixed`, issue 17 item 2; docs/numerics.md
//! "Fixed-point word length"): what it asserts.
//!
//! Reference values come from `tools/reference/wordlength_fixed_reference.py` (mpmath 1.3.0,
//! 80 digits, exact rational rounding), committed as `tests/data/wordlength_fixed.json`.

use fdi::scenario::Scenario;
use fdi::wordlength::PaperModel;
use fdi::wordlength::exact::BinaryPoint;
use fdi::wordlength::fixed::{
    COEFFICIENT_CASES, FixedConfig, FixedForm, coefficient_pole_error, forgetting_rows,
    wordlength_table,
};

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/wordlength_fixed.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn model() -> PaperModel {
    PaperModel::new(&Scenario::default_scenario()).unwrap()
}

fn case(name: &str) -> (FixedForm, BinaryPoint) {
    match name {
        "z_q" => (FixedForm::Direct, BinaryPoint::Shared),
        "z_b" => (FixedForm::Direct, BinaryPoint::PerCoefficient),
        "delta_q" => (FixedForm::Delta, BinaryPoint::Shared),
        "rho_q" => (FixedForm::RhoDelta, BinaryPoint::Shared),
        "delta_b" => (FixedForm::Delta, BinaryPoint::PerCoefficient),
        "phi_q" => (FixedForm::Shift, BinaryPoint::Shared),
        "phi_b" => (FixedForm::Shift, BinaryPoint::PerCoefficient),
        other => panic!("unknown case {other}"),
    }
}

/// Every (T, realisation, binary point, W = 8…64) pole error and integer-bit choice equals the
/// mpmath value to 1e-6 relative (the rounding decisions are the same bits: the exact
/// coefficients are double-double here, 80 digits there).
#[test]
fn coefficient_pole_errors_match_mpmath() {
    let doc = reference();
    let m = model();
    let den: Vec<f64> = serde_json::from_value(doc["den"].clone()).unwrap();
    assert_eq!(den, m.den, "the reference is for another model");
    let rho_k = doc["rho_k"].as_u64().unwrap() as u32;
    let rows = doc["sweep"].as_array().unwrap();
    assert_eq!(rows.len(), 3 * 7 * 57);
    let mut checked = 0;
    for r in rows {
        let dt = r["dt"].as_f64().unwrap();
        let w = r["w"].as_u64().unwrap() as u32;
        let (form, point) = case(r["form"].as_str().unwrap());
        let got = coefficient_pole_error(&m, dt, form, point, rho_k, w).unwrap();
        let bits: Vec<i32> = serde_json::from_value(r["int_bits"].clone()).unwrap();
        assert_eq!(got.int_bits, bits, "T = {dt}, {form:?} {point:?}, W = {w}");
        let want = r["pole_error"].as_f64().unwrap();
        assert!(
            (got.error - want).abs() <= 1e-6 * want,
            "T = {dt}, {form:?} {point:?}, W = {w}: fdi {:e}, mpmath {want:e}",
            got.error
        );
        checked += 1;
    }
    assert_eq!(checked, 1197);
}

/// Issue 17's table (worst relative continuous-pole error ≤ 1e-3, smallest total W from which
/// every larger W stays within it): z 23/32/43, δ one Q format 27/25/26, δ/2⁸ 16/13/13, δ one
/// binary point per coefficient 14/13/13 at T = 1, 0.1, 0.01 ms — reproduced by mpmath and by
/// fdi. (The issue's numbers are right under this "from W on" reading; the *first* W that meets
/// 1e-3 is smaller in two cells, 30 for z at 0.1 ms and 14 for δ/2⁸ at 1 ms, because the error
/// is not monotone in W: mpmath gives both, see the JSON.)
#[test]
fn the_coefficient_wordlength_table_is_the_issues() {
    let cfg = FixedConfig::default();
    let t = wordlength_table(&cfg).unwrap();
    let want: [(f64, [u32; 4]); 3] = [
        (1e-3, [23, 27, 16, 14]),
        (1e-4, [32, 25, 13, 13]),
        (1e-5, [43, 26, 13, 13]),
    ];
    let doc = reference();
    for (row, (dt, w)) in t.rows.iter().zip(want) {
        assert_eq!(row.dt, dt);
        assert_eq!(
            [
                row.direct_shared,
                row.delta_shared,
                row.rho_delta_shared,
                row.delta_per_coefficient
            ],
            w.map(Some),
            "T = {dt}"
        );
        // Every column against mpmath's "from".
        let refrow = doc["table"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["dt"].as_f64() == Some(dt))
            .unwrap();
        for (name, v) in refrow["smallest_w"].as_object().unwrap() {
            let (form, point) = case(name);
            assert_eq!(
                row.get(form, point).map(u64::from),
                v["from"].as_u64(),
                "T = {dt}, {name}"
            );
        }
    }
    assert_eq!(COEFFICIENT_CASES.len(), 7);
}

/// "At 10 µs, direct-form z in Q31 has a pole error ≥ 0.1 while ρ-scaled δ stays ≤ 1e-5"
/// (Q31: W = 32, one Q format; mpmath 0.151 and 8.8e-9).
#[test]
fn at_10_us_q31_z_fails_and_rho_delta_holds() {
    let m = model();
    let z = coefficient_pole_error(&m, 1e-5, FixedForm::Direct, BinaryPoint::Shared, 8, 32)
        .unwrap()
        .error;
    let r = coefficient_pole_error(&m, 1e-5, FixedForm::RhoDelta, BinaryPoint::Shared, 8, 32)
        .unwrap()
        .error;
    assert!(z >= 0.1, "direct Q31 {z:e}");
    assert!(r <= 1e-5, "ρδ Q31 {r:e}");
}

/// λ_z = 1 − λT in Q15 shifts the effective forgetting rate by −2.34 % at 0.1 ms and +22.1 % at
/// 10 µs (by hand: 1 − λT = 0.9995 → 32752/32768, (1 − 32752/32768)/1e-4 = 4.8828; 0.99995 →
/// 32766/32768, 6.1035), +0.098 % at 1 ms; δ stores λ = 5 exactly. Also against mpmath.
#[test]
fn the_rounded_forgetting_factor() {
    let cfg = FixedConfig::default();
    let rows = forgetting_rows(&cfg).unwrap();
    let get = |dt: f64, w: u32, form: FixedForm| {
        rows.iter()
            .find(|r| r.dt == dt && r.w == w && r.form == form)
            .unwrap()
            .clone()
    };
    let s = get(1e-4, 16, FixedForm::Shift);
    assert_eq!(s.stored, 32752.0 / 32768.0);
    assert!((s.relative_shift - (-0.0234375)).abs() < 1e-12, "{s:?}");
    let s = get(1e-5, 16, FixedForm::Shift);
    assert_eq!(s.stored, 32766.0 / 32768.0);
    assert!((s.relative_shift - 0.220703125).abs() < 1e-9, "{s:?}");
    for dt in [1e-3, 1e-4, 1e-5] {
        for w in [16, 32] {
            assert_eq!(get(dt, w, FixedForm::Delta).relative_shift, 0.0);
        }
    }
    for r in reference()["forgetting"].as_array().unwrap() {
        let dt = r["dt"].as_f64().unwrap();
        let w = r["w"].as_u64().unwrap() as u32;
        let got = get(dt, w, FixedForm::Shift);
        assert_eq!(got.stored, r["lambda_z_rounded"].as_f64().unwrap());
        let want = r["relative_shift"].as_f64().unwrap();
        assert!(
            (got.relative_shift - want).abs() <= 1e-9 * want.abs().max(1e-6),
            "T = {dt}, W = {w}: {} vs {want}",
            got.relative_shift
        );
    }
}
