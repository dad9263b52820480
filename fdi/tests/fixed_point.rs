//! The fixed-point detector chain end to end (issue 17): `estimator.scalar = "q31"` runs the same
//! generic structure → RLS → residual tests in `fdi_traits::fixed::Q31`, in scaled coordinates
//! (`structure.paper2.scaling = "rate"`), and agrees with f64 — a small-size version of the issue's
//! goal (200 Monte Carlo runs at T = 0.1 ms; measured in docs/numerics.md, "Fixed point").
//!
//! Tolerances: the goal allows 0.5 % on the R and L0 ratios; asserted here is 1e-4, with the
//! measured worst case over 200 runs 1.1e-6 (the Q31 LSB of θ̃ ≈ 1 is 4.7e-10, amplified by the
//! RLS memory 1/(λT) = 2000 samples and the physical map's quotients).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fdi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(args)
        .output()
        .expect("the fdi binary runs")
}

fn ok(args: &[&str]) {
    let o = fdi(args);
    assert!(
        o.status.success(),
        "fdi {args:?} failed ({:?}):\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("file")).expect("json")
}

fn scenario(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p
}

/// The default experiment with P(0) = 1e3 (which fits Q31 in scaled coordinates) in `scalar`,
/// with or without the scaled coordinates.
fn body(scalar: &str, scaling: &str, extra: &str) -> String {
    format!(
        "[run]\nduration = 3.0\n[structure.paper2]\np0 = 1e3\nscaling = \"{scaling}\"\n{extra}[estimator]\nscalar = \"{scalar}\"\n"
    )
}

fn run(dir: &Path, name: &str, text: &str) -> serde_json::Value {
    let s = scenario(dir, &format!("{name}.toml"), text);
    let out = dir.join(name);
    ok(&[
        "run",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    json(&out.join("summary.json"))
}

#[test]
fn q31_run_agrees_with_f64() {
    let d = tempfile::tempdir().unwrap();
    let f = run(d.path(), "f64", &body("f64", "none", ""));
    let q = run(d.path(), "q31", &body("q31", "rate", ""));
    assert_eq!(q["plugins"]["scalar"], "q31");
    assert_eq!(q["estimator_counters"]["overflows"], 0);
    assert_eq!(f["estimator_counters"]["overflows"], 0);
    assert_eq!(q["isolated"], f["isolated"]);
    for p in ["R", "L0", "kz"] {
        let (a, b) = (
            f["physical"]["ratio"][p].as_f64().unwrap(),
            q["physical"]["ratio"][p].as_f64().unwrap(),
        );
        assert!((b / a - 1.0).abs() < 1e-4, "{p}: f64 {a}, q31 {b}");
    }
    for t in ["chi2", "fisher", "student"] {
        for k in [
            "detected",
            "first_alarm_after_fault_s",
            "false_alarms",
            "detected_calibrated",
        ] {
            assert_eq!(q["tests"][t][k], f["tests"][t][k], "{t}.{k}");
        }
    }
}

/// The scaled coordinates change nothing in f64 but the rounding: the same estimates to 1e-9.
#[test]
fn scaled_coordinates_are_the_same_estimator_in_f64() {
    let d = tempfile::tempdir().unwrap();
    let f = run(d.path(), "plain", &body("f64", "none", ""));
    for scaling in ["rate", "pow2"] {
        let s = run(d.path(), scaling, &body("f64", scaling, ""));
        for m in ["a0", "a1", "b0"] {
            for w in ["before", "after"] {
                let (a, b) = (
                    f["model"][w][m].as_f64().unwrap(),
                    s["model"][w][m].as_f64().unwrap(),
                );
                assert!((b / a - 1.0).abs() < 1e-9, "{scaling} {w} {m}: {a} vs {b}");
            }
        }
    }
}

#[test]
fn q31_montecarlo_matches_f64_run_for_run() {
    let d = tempfile::tempdir().unwrap();
    let mut cols = Vec::new();
    for (name, text) in [
        ("f64", body("f64", "none", "")),
        ("q31", body("q31", "rate", "")),
    ] {
        let s = scenario(d.path(), &format!("{name}.toml"), &text);
        let out = d.path().join(name);
        ok(&[
            "montecarlo",
            s.to_str().unwrap(),
            "--runs",
            "8",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        let text = std::fs::read_to_string(out.join("runs.csv")).unwrap();
        let mut lines = text.lines();
        let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        let rows: Vec<Vec<String>> = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        let summary = json(&out.join("summary.json"));
        assert_eq!(summary["points"][0]["overflows"], 0, "{name}");
        cols.push((header, rows));
    }
    let (h, f) = &cols[0];
    let (hq, q) = &cols[1];
    assert_eq!(h, hq);
    assert_eq!(h.last().map(String::as_str), Some("overflows"));
    assert_eq!(f.len(), 16);
    for (rf, rq) in f.iter().zip(q) {
        for (i, name) in h.iter().enumerate() {
            if name.contains("first_alarm") || name.contains("false_alarms") || name == "overflows"
            {
                assert_eq!(rf[i], rq[i], "run {} {}: {name}", rf[1], rf[2]);
            }
            if name == "R_ratio" || name == "L0_ratio" {
                let (a, b): (f64, f64) = (rf[i].parse().unwrap(), rq[i].parse().unwrap());
                assert!(
                    (b / a - 1.0).abs() < 1e-4,
                    "run {}: {name} {a} vs {b}",
                    rf[1]
                );
            }
        }
    }
}

/// A wrong scale makes the chain saturate: u_scale = 1e-10 V puts ũ at ~1e10, beyond Q31's
/// ±4.3e9 at the ADC, and the products after it saturate too. P then loses positive definiteness;
/// the run stops with exit 2 and the message counts the saturations that preceded the failure
/// (P(0) itself is p0·I whatever u_scale is, so the P(0) check cannot catch this).
#[test]
fn saturations_are_counted_and_named_when_the_chain_fails() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "o.toml",
        &body("q31", "rate", "u_scale = 1e-10\n").replace("duration = 3.0", "duration = 1.6"),
    );
    let out = d.path().join("o");
    let o = fdi(&[
        "run",
        s.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("positive definite"), "{err}");
    let n: u64 = err
        .split(" fixed-point saturations preceded it")
        .next()
        .and_then(|h| h.rsplit(' ').next())
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no saturation count in: {err}"));
    assert!(n > 0, "{err}");
    assert!(!out.join("summary.json").exists());
}

#[test]
fn fixed_point_needs_scaled_coordinates_and_a_fitting_p0() {
    let d = tempfile::tempdir().unwrap();
    for (name, text, needles) in [
        (
            "unscaled",
            body("q31", "none", ""),
            &["structure.paper2.p0", "scaling = \"rate\"", "q31"][..],
        ),
        (
            "p0",
            body("q31", "rate", "").replace("p0 = 1e3", "p0 = 1e6"),
            &["structure.paper2.p0", "p0 ≤ 6.5536e4"][..],
        ),
    ] {
        let s = scenario(d.path(), &format!("{name}.toml"), &text);
        let out = d.path().join(name);
        let o = fdi(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        for n in needles {
            assert!(err.contains(n), "{name}: stderr lacks `{n}`:\n{err}");
        }
        assert!(!out.join("summary.json").exists());
    }
}

/// The Python binding's study table (`fdi::api::study_table`) has runs.csv's columns, the new
/// `overflows` last, for a fixed-point study too.
#[test]
fn study_table_carries_the_overflow_column() {
    use fdi::api::{Column, study_table};
    use fdi::experiment::{Experiment, Overrides};
    use fdi::montecarlo::{StudyOptions, simulate};
    use fdi::progress::Progress;
    use fdi::scenario::Scenario;
    let text = body("q31", "rate", "").replace("duration = 3.0", "duration = 1.6");
    let reg = fdi::plugins::builtin();
    let sc = Scenario::from_toml(&text, "test").unwrap();
    let exp = Experiment::resolve(&reg, &sc, Overrides::default()).unwrap();
    let opts = StudyOptions {
        runs: 2,
        threads: Some(1),
        shard: (0, 1),
        progress: Progress::new(true),
        engine: fdi::montecarlo::Engine::Scalar,
    };
    let study = simulate(&reg, &exp, &opts).unwrap();
    let t = study_table(&study);
    assert_eq!(t.names.len(), t.columns.len());
    assert_eq!(t.names.last().map(String::as_str), Some("overflows"));
    match t.columns.last() {
        Some(Column::Int(v)) => assert_eq!(v, &vec![0; 4]),
        other => panic!("{other:?}"),
    }
}
