//! The word-length study (SPEC 9, docs/numerics.md "Word-length study"): the bounds it asserts.
//!
//! Runs are short (1 s, window = last 0.5 s) and use only the T values each test needs, so the file
//! stays fast in the dev profile.
//!
//! **The "≥ 100× at T = 1e-4" is asserted at T ≤ 50 µs, not at 100 µs** — deliberately and
//! documented (docs/numerics.md): the direct-form realisation of SPEC 3.1 is implemented faithfully
//! (difference equations with the f32-rounded coefficients c of (z − 1 + ηT)², derivatives as
//! difference quotients), and its f32 parameter error is the bias that the rounding of c puts on the
//! filter's δ-coefficients: Δe0 = (δc1 + δc0)/T², hence |Δa0/a0| = |δc1 + δc0|/(T²·|a0|). At T = 1e-4
//! (p = 1 − ηT = 0.97) that is 1.5e-4 — and at most 4.6e-4 for any rounding of numbers of that
//! size — while the f32 delta realisation's error is 1e-6 to 4e-6, so the ratio is 35–140 depending on
//! rounding details of the RLS kernel, not a robust ≥ 100. The first test checks the direct-form
//! error against that independently derived value; the ratio ≥ 100 is asserted where it is robust.

use fdi::wordlength::{Realisation, WordlengthConfig, WordlengthRow, study_dt, wordlength_with};

fn short(dts: &[f64]) -> WordlengthConfig {
    WordlengthConfig {
        dts: dts.to_vec(),
        duration: 1.0,
        eval_window: 0.5,
        ..Default::default()
    }
}

fn get(rows: &[WordlengthRow], r: Realisation, scalar: &str) -> WordlengthRow {
    rows.iter()
        .find(|x| x.realisation == r && x.scalar == scalar)
        .cloned()
        .expect("row present")
}

/// |Δa0/a0| predicted from the f32 rounding of the direct-form SVF coefficients c1 = −2p, c0 = p²,
/// p = 1 − ηT (derivation in the module docs above).
fn predicted_direct_a0_bias(dt: f64, eta: f64) -> f64 {
    let p = 1.0 - eta * dt;
    let (c1, c0) = (-2.0 * p, p * p);
    let d1 = (c1 as f32) as f64 - c1;
    let d0 = (c0 as f32) as f64 - c0;
    let a0 = -58000.0 / 3.0; // −k_z/m (SPEC 2.1)
    ((d1 + d0) / (dt * dt) / a0).abs()
}

#[test]
fn direct_form_f32_error_at_100_us_is_the_coefficient_rounding_bias() {
    let dt = 1e-4;
    let rows = study_dt(dt, &short(&[dt])).unwrap();
    let direct = get(&rows, Realisation::Direct, "f32");
    let delta = get(&rows, Realisation::Delta, "f32");
    let pred = predicted_direct_a0_bias(dt, direct.eta);
    println!(
        "T = {dt}: direct f32 a0 error {:.3e} (predicted {pred:.3e}), delta f32 {:.3e}, ratio {:.0}",
        direct.param_errors[0],
        delta.param_error,
        direct.param_error / delta.param_error
    );
    assert!(
        (0.7 * pred..1.3 * pred).contains(&direct.param_errors[0]),
        "direct-form a0 error {:e} vs the coefficient-rounding prediction {pred:e}",
        direct.param_errors[0]
    );
    // a0 carries it: e0 is divided by T², e1 only by T.
    assert_eq!(direct.param_error, direct.param_errors[0]);
    // The delta realisation's f32 error is rounding-level: well below the direct form's, and small
    // in absolute terms (a few hundred f32 ulps at most).
    assert!(
        delta.param_error < 1e-4 * 0.3,
        "delta f32 {:e}",
        delta.param_error
    );
    assert!(
        direct.param_error >= 10.0 * delta.param_error,
        "direct {:e} vs delta {:e}",
        direct.param_error,
        delta.param_error
    );
}

#[test]
fn direct_form_f32_is_at_least_100x_worse_than_delta_at_fast_sampling() {
    let cfg = short(&[5e-5, 2e-5]);
    for &dt in &cfg.dts {
        let rows = study_dt(dt, &cfg).unwrap();
        let direct = get(&rows, Realisation::Direct, "f32");
        let delta = get(&rows, Realisation::Delta, "f32");
        let shift = get(&rows, Realisation::Shift, "f32");
        let ratio = direct.param_error / delta.param_error;
        println!(
            "T = {dt}: direct {:.3e}, shift {:.3e}, delta {:.3e}, ratio {ratio:.0}",
            direct.param_error, shift.param_error, delta.param_error
        );
        assert!(ratio >= 100.0, "T = {dt}: direct/delta = {ratio}");
        // The direct form's error follows the coefficient-rounding prediction here too.
        let pred = predicted_direct_a0_bias(dt, direct.eta);
        assert!(
            (0.7 * pred..1.3 * pred).contains(&direct.param_errors[0]),
            "T = {dt}: a0 error {:e} vs predicted {pred:e}",
            direct.param_errors[0]
        );
        // The state-space shift filter keeps the delta filter's state: it stays within a small
        // factor of delta (its first row 1 − T·e1 loses log10(1/(T·e1)) digits: ≤ u/(T·e1)·e1/a1).
        let bound = 4.0 * f32::EPSILON as f64 / (dt * 92.2);
        assert!(
            shift.param_error < bound,
            "T = {dt}: shift {:e} ≥ {bound:e}",
            shift.param_error
        );
        // f64: all three realisations compute the same θ̂ sequence (SPEC 4.2) to rounding.
        for r in [Realisation::Shift, Realisation::Direct] {
            let e = get(&rows, r, "f64").param_error;
            assert!(
                e < 1e-9,
                "T = {dt}: {} f64 differs from delta f64 by {e:e}",
                r.name()
            );
        }
        assert_eq!(get(&rows, Realisation::Delta, "f64").param_error, 0.0);
    }
}

#[test]
fn the_study_writes_csv_and_plot_and_marks_inapplicable_rows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("wl");
    // T = 10 ms: the reference loop is unstable there and paper2's prefilter needs T < 2·Tm; no
    // ordering of the realisations is assumed at this T (SPEC 9: shift may be the better one).
    let report = wordlength_with(&short(&[1e-2, 2e-4]), &out, true, false).unwrap();
    assert_eq!(report.rows.len(), 12);
    let text = std::fs::read_to_string(&report.csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("dt_s,realisation,scalar,"), "{header}");
    assert_eq!(lines.count(), 12);
    assert!(std::fs::metadata(&report.plot).unwrap().len() > 1000);
    for r in &report.rows {
        assert!(r.pole_error.is_finite() && r.pole_error >= 0.0, "{r:?}");
        if r.dt == 1e-2 {
            assert!(r.param_error.is_nan() && r.cond_phi.is_nan(), "{r:?}");
            assert!(r.note.contains("unstable"), "{}", r.note);
            assert_eq!(r.eta, 100.0); // η = min(300, 1/T)
        } else {
            assert!(r.param_error.is_finite() && r.note.is_empty(), "{r:?}");
            assert!(
                r.cond_phi.is_finite() && r.cond_state >= r.cond_phi * 0.999
                    || r.realisation != Realisation::Direct
            );
        }
    }
    // Staged output: no temporary directory is left next to the target.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 1, "{left:?}");
    println!("{}", report.table());
}

/// (a) measures rounding only: every f64 and f32 pole error of the study's T grid equals the
/// 80-digit mpmath value of `tools/reference/wordlength_reference.py` (mpmath 1.3.0) — exact
/// coefficients, rounded to nearest, roots of the rounded ones — to 1e-6 relative. fdi's own f64
/// discretisation and root finding would miss the f64 z values by up to 577× (the 1.8e-9
/// against 4.9e-11 at 0.1 ms).
#[test]
fn pole_errors_are_rounding_only_and_match_mpmath() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/wordlength_rounding.json"
    ))
    .unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    let model =
        fdi::wordlength::PaperModel::new(&fdi::scenario::Scenario::default_scenario()).unwrap();
    // The reference was computed for exactly this model.
    let den: Vec<f64> = serde_json::from_value(doc["den"].clone()).unwrap();
    assert_eq!(
        den, model.den,
        "the reference's s denominator is not PaperModel's"
    );
    let a: Vec<Vec<f64>> = serde_json::from_value(doc["A"].clone()).unwrap();
    for (i, row) in a.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            assert_eq!(v.to_bits(), model.a[(i, j)].to_bits(), "A[{i}][{j}]");
        }
    }
    let rows = doc["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 20);
    for r in rows {
        let dt = r["dt"].as_f64().unwrap();
        let scalar = r["scalar"].as_str().unwrap();
        for (re, key) in [
            (Realisation::Delta, "delta"),
            (Realisation::Shift, "shift"),
            (Realisation::Direct, "direct"),
        ] {
            let want = r[key].as_f64().unwrap();
            let got = if scalar == "f64" {
                fdi::wordlength::pole_error::<f64>(&model, dt, re).unwrap()
            } else {
                fdi::wordlength::pole_error::<f32>(&model, dt, re).unwrap()
            };
            assert!(
                (got - want).abs() <= 1e-6 * want,
                "T = {dt}, {key}, {scalar}: fdi {got:e}, mpmath {want:e}"
            );
        }
    }
    // The figure: rounding the exact z coefficients to f64 at 0.1 ms moves the poles 4.9e-11.
    let z = fdi::wordlength::pole_error::<f64>(&model, 1e-4, Realisation::Direct).unwrap();
    assert!((z - 4.9e-11).abs() < 0.05e-11, "{z:e}");
}
