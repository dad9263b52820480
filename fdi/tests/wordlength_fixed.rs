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
            .find(|r| r.dt == dt && r.w == w && r.form == form && r.stored_quantity != "rho")
            .unwrap()
            .clone()
    };
    // fdi's δ ExpForgetting keeps ρ = λT/(1 − λT) in the scalar: in Q15 at 10 µs ρ = 5.00025e-5
    // rounds to 2/32768, λ_eff = ρ/(T(1 + ρ)) = 6.1031 (+22.06 %) — as bad as λ_z (by hand).
    let rho = rows
        .iter()
        .find(|r| r.dt == 1e-5 && r.w == 16 && r.stored_quantity == "rho")
        .unwrap();
    assert_eq!(rho.stored, 2.0 / 32768.0);
    let want = (2.0 / 32768.0) / (1e-5 * (1.0 + 2.0 / 32768.0)) / 5.0 - 1.0;
    assert!((rho.relative_shift - want).abs() < 1e-12 && (want - 0.2206).abs() < 1e-3);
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

/// Bit-true SVF roundoff (Fix<W − 1 + g>, ⌈log₂(1/ηT)⌉ guard bits) against the predicted
/// (q²/12)·G: the measured/predicted variance ratio lies in [0.75, 1.33] for every stable
/// realisation, T and W ∈ {16, 24, 32} (≈ 1000 independent samples each: ±5 % sampling error; the
/// model of white uniform rounding errors, with the exact tie statistics of the ρδ shifts).
/// Also the noise-gain ordering theory gives: the direct form's gain grows like (ηT)⁻³ and is
/// ≥ 50× the δ form's below 0.1 ms.
#[test]
fn svf_roundoff_matches_the_predicted_noise_gain() {
    use fdi::wordlength::fixed::noise_row;
    let cfg = FixedConfig::default();
    for dt in [1e-3, 1e-4, 1e-5] {
        let g = cfg.default_guard(dt);
        for w in [16, 24, 32] {
            let mut gains = std::collections::HashMap::new();
            for form in FixedForm::ALL {
                let r = noise_row(&cfg, dt, form, w, g).unwrap();
                assert_eq!(r.overflows, 0, "{r:?}");
                assert_eq!(r.range_exceeded, 0, "{r:?}");
                gains.insert(form, r.noise_gain);
                if !r.noise_gain.is_finite() || !r.note.is_empty() {
                    // Only the direct form at 10 µs with W = 16 is unstable after rounding.
                    assert!(form == FixedForm::Direct && dt == 1e-5 && w == 16, "{r:?}");
                    continue;
                }
                assert!(
                    (0.75..=1.33).contains(&r.ratio),
                    "T = {dt}, {form:?}, W = {w}: measured {:.3e} vs predicted {:.3e} LSB rms",
                    r.measured_rms_lsb,
                    r.predicted_rms_lsb
                );
            }
            if dt <= 1e-4 && gains[&FixedForm::Direct].is_finite() {
                assert!(gains[&FixedForm::Direct] >= 50.0 * gains[&FixedForm::Delta]);
            }
        }
    }
}

/// "With ⌈log₂(1/ηT)⌉ guard bits, the zero-input drift stays within 2 LSB" — for δ and ρδ, every
/// T and W = 12…40. And the dead band follows its theory: the δ integrator stops when
/// |ηT·x| < q_state/2, so from half scale the output sticks at up to 2^−g/(2ηT) data LSBs (ηT as
/// stored in W bits)
/// (×(1 + 2^−k) for ρδ's two roundings): at g = 0 the test sees it (≥ half the bound: the
/// dead band is real, 166 LSB at 10 µs), and each guard bit halves it.
#[test]
fn zero_input_drift_with_the_default_guard_bits() {
    use fdi::wordlength::fixed::deadband_row;
    let cfg = FixedConfig::default();
    for dt in [1e-3, 1e-4, 1e-5] {
        let c = cfg.eta(dt) * dt;
        let gdef = cfg.default_guard(dt);
        assert_eq!(gdef, (1.0 / c).log2().ceil() as u32);
        for form in [FixedForm::Delta, FixedForm::RhoDelta] {
            let k = if form == FixedForm::RhoDelta {
                (1.0 / c).log2().floor()
            } else {
                f64::INFINITY
            };
            for w in [12, 16, 24, 32, 40] {
                for g in [0, gdef / 2, gdef] {
                    let r = deadband_row(&cfg, dt, form, w, g).unwrap();
                    // The stored ηT (W bits) sets the dead band.
                    let st = fdi::wordlength::fixed::SvfRealisation::new(form, c, w).unwrap();
                    let cs = if form == FixedForm::RhoDelta {
                        st.k[0] * st.k[1]
                    } else {
                        st.k[0]
                    };
                    let bound = 2f64.powi(-(g as i32)) / (2.0 * cs) * (1.0 + 2f64.powf(-k));
                    assert!(
                        r.drift_lsb <= bound + 1e-12,
                        "T = {dt}, {form:?}, W = {w}, g = {g}: {} > {bound}",
                        r.drift_lsb
                    );
                    if g == 0 {
                        assert!(r.drift_lsb >= 0.5 * bound, "{r:?}");
                    }
                    if g == gdef {
                        assert!(r.drift_lsb <= 2.0, "{r:?}");
                    }
                    assert_eq!(r.overflows, 0);
                }
            }
        }
    }
}

/// `fdi wordlength --fixed` writes its files atomically with `schema_version`; bad flags exit 2
/// with the field named.
#[test]
fn the_fixed_study_writes_its_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("wlf");
    let cfg = FixedConfig {
        w_min: 15,
        w_max: 17,
        dts: vec![1e-4],
        guard_max: 3,
        noise_windows: 200.0,
        ..Default::default()
    };
    let rep = fdi::wordlength::fixed::run(&cfg, &out, true, false).unwrap();
    for f in [
        "wordlength_fixed.json",
        "fixed_coefficients.csv",
        "fixed_noise.csv",
        "fixed_deadband.csv",
        "fixed_forgetting.csv",
        "fixed_tracking.csv",
        "wordlength_fixed.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("wordlength_fixed.json")).unwrap())
            .unwrap();
    assert_eq!(json["schema_version"], 1);
    assert_eq!(json["table"]["rows"][0]["direct_shared"], 32);
    let noise = std::fs::read_to_string(out.join("fixed_noise.csv")).unwrap();
    assert!(noise.starts_with("schema_version,dt_s,realisation,w,guard_bits,"));
    assert_eq!(noise.lines().count(), 1 + 4 * 3);
    assert_eq!(rep.deadband.len(), 4 * 3 * 4);
    assert_eq!(rep.coefficients.len(), 7 * 3);
    assert!(rep.table().contains("smallest W"));
    // Bad configurations name the field.
    for (bad, field) in [
        (
            FixedConfig {
                w_min: 7,
                ..Default::default()
            },
            "w",
        ),
        (
            FixedConfig {
                dts: vec![5e-3],
                ..Default::default()
            },
            "dts",
        ),
        (
            FixedConfig {
                guard_bits: Some(20),
                ..Default::default()
            },
            "guard_bits",
        ),
    ] {
        match bad.validate() {
            Err(fdi::error::AppError::Fdi(fdi_traits::FdiError::InvalidConfig {
                field: f,
                ..
            })) => {
                assert_eq!(f, field)
            }
            other => panic!("{other:?}"),
        }
    }
}

/// The CLI: `--fixed` flags reach the study, a bad value exits 2 naming the key, and the fixed-only
/// flags are refused without `--fixed`.
#[test]
fn the_cli_flags() {
    let fdi = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_fdi"))
            .args(args)
            .output()
            .unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    let r = fdi(&["wordlength", "--fixed", "--w-max", "60", "--out", o]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("w_max") || err.contains("w_min"), "{err}");
    assert!(!out.exists());
    let r = fdi(&["wordlength", "--dt", "1e-4", "--out", o]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--fixed"));
    let r = fdi(&[
        "wordlength",
        "--fixed",
        "--w-min",
        "16",
        "--w-max",
        "16",
        "--dt",
        "1e-3",
        "--guard-bits",
        "3",
        "--quiet",
        "--out",
        o,
    ]);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let noise = std::fs::read_to_string(out.join("fixed_noise.csv")).unwrap();
    assert!(
        noise
            .lines()
            .skip(1)
            .all(|l| l.split(',').nth(4) == Some("3")),
        "{noise}"
    );
}

/// RLS tracking after a parameter jump, bit-true (Fix<W − 1 + g>, g = ⌈log₂(1/λT)⌉): the shift RLS
/// with λ_z in W bits tracks at the rounded rate — −2.3 % at 0.1 ms and +22 % at 10 µs in Q15
/// (W = 16), measured from the θ̂ decay — while fdi's δ RLS, whose ρ sits in the guard-bit format,
/// tracks at the f64 rate to 1e-3 (the measured rates are relative to the f64 run, which realises
/// −ln(λ_z)/T).
#[test]
fn rls_tracking_follows_the_rounded_forgetting_rate() {
    use fdi::wordlength::fixed::tracking_row;
    let cfg = FixedConfig::default();
    for dt in [1e-3, 1e-4, 1e-5] {
        for w in [16, 24, 32] {
            let s = tracking_row(&cfg, dt, FixedForm::Shift, w).unwrap();
            let got = s.lambda_measured / s.lambda_f64;
            let want = s.lambda_predicted / s.lambda;
            assert!((got - want).abs() <= 2e-3, "{s:?}");
            let d = tracking_row(&cfg, dt, FixedForm::Delta, w).unwrap();
            assert!(
                (d.lambda_measured / d.lambda_f64 - 1.0).abs() <= 1e-3,
                "{d:?}"
            );
            assert_eq!(s.overflows + d.overflows, 0);
        }
    }
    let q15 = |dt| {
        let r = tracking_row(&cfg, dt, FixedForm::Shift, 16).unwrap();
        r.lambda_measured / r.lambda_f64 - 1.0
    };
    assert!((q15(1e-4) + 0.0234).abs() < 2e-3, "{}", q15(1e-4));
    assert!((q15(1e-5) - 0.2207).abs() < 2e-3, "{}", q15(1e-5));
}
