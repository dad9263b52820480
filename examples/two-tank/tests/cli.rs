//! End-to-end tests of the `two-tank` binary: fdi's whole command line for a plant and a residual
//! test that live outside fdi.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenario.toml");

fn two_tank(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_two-tank"))
        .args(args)
        .output()
        .expect("the two-tank binary runs")
}

fn ok(args: &[&str]) -> String {
    let o = two_tank(args);
    assert!(
        o.status.success(),
        "two-tank {args:?} failed ({:?}):\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("utf-8")
}

/// Runs a command that must fail with exit code 2 and a message containing every one of `needles`.
fn fails(args: &[&str], needles: &[&str]) {
    let o = two_tank(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "two-tank {args:?}: expected exit 2, stderr:\n{err}"
    );
    for n in needles {
        assert!(
            err.contains(n),
            "two-tank {args:?}: stderr lacks `{n}`:\n{err}"
        );
    }
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("file")).expect("json")
}

fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The crate's scenario with `edits` (whole-line replacements) applied and `extra` appended.
fn scenario(dir: &Path, name: &str, edits: &[(&str, &str)], extra: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(SCENARIO).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "scenario.toml has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    text.push_str(extra);
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn plugins_lists_the_new_plant_and_test_next_to_the_builtins() {
    let out = ok(&["plugins"]);
    for name in [
        "# two_tank:",
        "# ewma:",
        "# mlv:",
        "# dc_motor:",
        "# second_order:",
        "# chi2:",
    ] {
        assert!(out.contains(name), "plugins lacks {name}:\n{out}");
    }
    assert!(out.contains("[plant.two_tank]") && out.contains("[tests.ewma]"));
    let v: serde_json::Value = serde_json::from_str(&ok(&["plugins", "--json"])).unwrap();
    let has = |kind: &str, name: &str| {
        v.as_array()
            .unwrap()
            .iter()
            .any(|p| p["kind"] == kind && p["name"] == name)
    };
    assert!(has("plant", "two_tank") && has("plant", "mlv"));
    assert!(has("test", "ewma") && has("test", "chi2"));
}

#[test]
fn run_identifies_the_tanks_and_isolates_the_clogged_outlet() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    ok(&["run", SCENARIO, "--out", out.to_str().unwrap(), "--quiet"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["plugins"]["plant"], "two_tank");
    assert_eq!(s["plugins"]["structure"], "second_order");
    assert_eq!(s["model"]["names"], serde_json::json!(["a0", "a1", "b0"]));
    // Units from the structure and the plant's signals (level in m, pump flow in m³/s).
    assert_eq!(
        s["model"]["units"],
        serde_json::json!(["1/s²", "1/s", "m/(m³/s s²)"])
    );
    assert_eq!(
        s["physical"]["names"],
        serde_json::json!(["area1", "area2"])
    );
    assert_eq!(s["isolated"], serde_json::json!(["area2"]));
    // The estimator converged before the fault: within 2 % of the true model.
    for p in ["a0", "a1", "b0"] {
        let (est, truth) = (
            num(&s["model"]["before"][p]),
            num(&s["model"]["true_before"][p]),
        );
        assert!(
            (est / truth - 1.0).abs() < 0.02,
            "{p}: {est} vs true {truth}"
        );
    }
    // Fault size: area2 × 0.6, area1 unchanged.
    let r2 = num(&s["physical"]["ratio"]["area2"]);
    let r1 = num(&s["physical"]["ratio"]["area1"]);
    assert!((r2 - 0.6).abs() < 0.05, "area2 ratio {r2}");
    assert!((r1 - 1.0).abs() < 0.05, "area1 ratio {r1}");
    assert_eq!(s["tests"]["ewma"]["detected_calibrated"], true);
    for f in ["trajectory.csv", "fig7_ewma.png", "overview.png"] {
        assert!(out.join(f).exists(), "{f}");
    }
}

#[test]
fn montecarlo_detection_rises_with_the_clog_and_calibration_is_two_sided() {
    let d = tempfile::tempdir().unwrap();
    let sizes = [0.95, 0.9, 0.75, 0.6];
    let s = scenario(
        d.path(),
        "mc.toml",
        &[("calibration_runs = 100 ", "calibration_runs = 200 ")],
        "\n[sweep]\nkey = \"fault.area2.factor\"\nvalues = [0.95, 0.9, 0.75, 0.6]\n",
    );
    let out = d.path().join("mc");
    ok(&[
        "montecarlo",
        s.to_str().unwrap(),
        "--runs",
        "100",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let sm = json(&out.join("summary.json"));
    assert_eq!(sm["sweep_keys"], serde_json::json!(["fault.area2.factor"]));
    let points = sm["points"].as_array().unwrap();
    assert_eq!(points.len(), sizes.len());
    let mut rates = Vec::new();
    for (p, size) in points.iter().zip(sizes) {
        assert_eq!(num(&p["values"][0]), size);
        let cal = &p["tests"]["ewma"]["calibrated"];
        rates.push(num(&cal["detection_rate"]));
        // The per-sample target lies inside the reported interval of the calibrated rate.
        let fa = num(&cal["false_alarm_rate"]);
        let ci = [
            num(&cal["false_alarm_rate_ci95"][0]),
            num(&cal["false_alarm_rate_ci95"][1]),
        ];
        assert!(
            ci[0] <= 0.01 && 0.01 <= ci[1],
            "ewma at {size}: calibrated FA rate {fa}, interval {ci:?} misses the target 0.01"
        );
        // The calibrated region of a signed statistic is two-sided and about symmetric.
        let th = &p["thresholds"]["ewma"];
        let (lo, hi) = (th["lower"].as_f64(), th["upper"].as_f64());
        let (Some(lo), Some(hi)) = (lo, hi) else {
            panic!("ewma at {size}: calibrated region {th} is not two-sided");
        };
        assert!(lo < 0.0 && 0.0 < hi, "ewma region [{lo}, {hi}]");
        assert!(
            (lo + hi).abs() < 0.1 * (hi - lo) / 2.0,
            "ewma region [{lo}, {hi}] is not about symmetric"
        );
    }
    eprintln!("ewma calibrated detection rates {sizes:?}: {rates:?}");
    for w in rates.windows(2) {
        assert!(
            w[0] <= w[1],
            "detection rate falls with the fault size: {rates:?}"
        );
    }
    assert!(
        rates[0] < rates[rates.len() - 1],
        "detection rate does not rise: {rates:?}"
    );
}

#[test]
fn merged_shards_equal_the_unsharded_study() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        &[("calibration_runs = 100 ", "calibration_runs = 6 ")],
        "\n[sweep]\nkey = \"fault.area2.factor\"\nvalues = [0.9, 0.6]\n",
    );
    let sp = s.to_str().unwrap();
    let o = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    ok(&[
        "montecarlo",
        sp,
        "--runs",
        "6",
        "--out",
        &o("all"),
        "--quiet",
    ]);
    for shard in ["0/2", "1/2"] {
        let dir = o(&format!("s{}", &shard[..1]));
        ok(&[
            "montecarlo",
            sp,
            "--runs",
            "6",
            "--shard",
            shard,
            "--out",
            &dir,
            "--quiet",
        ]);
    }
    ok(&["merge", &o("s0"), &o("s1"), "--out", &o("m")]);
    let read = |dir: &str, f: &str| std::fs::read(Path::new(&o(dir)).join(f)).unwrap();
    for f in ["runs.csv", "summary.json", "sweep.csv"] {
        assert!(read("all", f) == read("m", f), "{f}: merged shards differ");
    }
}

#[test]
fn bad_plant_keys_and_unknown_fault_parameters_exit_2() {
    let d = tempfile::tempdir().unwrap();
    // (file, line edits of scenario.toml, what stderr must say)
    type Case<'a> = (&'a str, &'a [(&'a str, &'a str)], Vec<&'a str>);
    let cases: [Case<'_>; 3] = [
        (
            "key.toml",
            &[("h20 = 0.3 ", "volume = 1.0\nh20 = 0.3 ")],
            // fdi names the table and the field (not the dotted key `plant.two_tank.volume`).
            vec!["plant.two_tank.volume", "unknown field `volume`", "line 20"],
        ),
        (
            "value.toml",
            &[("h20 = 0.3 ", "h20 = 0.5 ")],
            vec!["plant.two_tank.h20", "equilibrium"],
        ),
        (
            "fault.toml",
            &[("[fault.area2]", "[fault.area3]")],
            vec!["fault.area3", "\"area1\"", "\"area2\""],
        ),
    ];
    for (name, edits, mut needles) in cases {
        let f = scenario(d.path(), name, edits, "");
        let fname = f.to_str().unwrap().to_string();
        needles.push(&fname);
        let out = d.path().join(name).with_extension("out");
        fails(&["run", &fname, "--out", out.to_str().unwrap()], &needles);
        assert!(!out.exists(), "{name}: output left behind");
    }
}
