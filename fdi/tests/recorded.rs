//! `fdi estimate` on recordings (issue 16, items 1 and 5): no fault unless one is marked, rates over
//! the monitored part and no NaN on the console; `--fault-at`; thresholds from a fault-free segment
//! (`--calibrate-on`, `[recorded]`) with bootstrap intervals and the held-out check; every refusal
//! of a bad mark (exit code 2, the flag or key named). The recordings are simulated runs of the
//! default MLV loop (`fdi run` writes the trajectory that `fdi estimate` reads).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fdi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(args)
        .output()
        .expect("the fdi binary runs")
}

fn ok(args: &[&str]) -> (String, String) {
    let o = fdi(args);
    assert!(
        o.status.success(),
        "fdi {args:?} failed ({:?}):\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    (
        String::from_utf8(o.stdout).expect("utf-8"),
        String::from_utf8(o.stderr).expect("utf-8"),
    )
}

fn fails(args: &[&str], needles: &[&str]) {
    let o = fdi(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "fdi {args:?}: expected exit 2, stderr:\n{err}"
    );
    for n in needles {
        assert!(err.contains(n), "fdi {args:?}: stderr lacks `{n}`:\n{err}");
    }
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("file")).expect("json")
}

/// A 2 s recording of the default loop (white noise σ = 1 µm), with the extra `faults` TOML.
fn record(dir: &Path, name: &str, faults: &str) -> PathBuf {
    let sc = dir.join(format!("{name}.toml"));
    std::fs::write(
        &sc,
        format!("[run]\nduration = 2.0\nseed = 3\n[fault]\n{faults}"),
    )
    .unwrap();
    let out = dir.join(name);
    ok(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    out.join("trajectory.csv")
}

/// Settings for the recordings: reference window [0.2, 0.5) s, 300 resamples.
fn config(dir: &Path, extra: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let p = dir.join(format!("cfg{n}.toml"));
    let resamples = if extra.contains("resamples") {
        ""
    } else {
        "resamples = 300\n"
    };
    std::fs::write(
        &p,
        format!(
            "[tests]\nreference_start = 0.2\nreference_end = 0.5\nhorizon = 0.1\n[report]\nestimate_window = 0.1\n[recorded]\n{resamples}{extra}"
        ),
    )
    .unwrap();
    p
}

fn estimate<'a>(data: &'a Path, cfg: &'a Path, out: &'a Path, more: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "estimate",
        "--data",
        data.to_str().unwrap(),
        "--input",
        "dv",
        "--output",
        "y",
        "--time",
        "t",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
    ];
    a.extend_from_slice(more);
    a
}

#[test]
fn no_fault_unless_marked_and_no_nan_on_the_console() {
    let dir = tempfile::tempdir().unwrap();
    let data = record(dir.path(), "ff", "");
    let cfg = config(dir.path(), "");
    let out = dir.path().join("e");
    let (stdout, _) = ok(&estimate(&data, &cfg, &out, &[]));
    assert!(stdout.contains("no fault marked"), "{stdout}");
    for bad in ["NaN", "not detected", "delay"] {
        assert!(!stdout.contains(bad), "`{bad}` on the console:\n{stdout}");
    }
    let s = json(&out.join("summary.json"));
    assert_eq!(s["schema_version"], 3);
    assert!(s["fault_time_s"].is_null());
    for t in ["chi2", "fisher", "student"] {
        let r = &s["tests"][t];
        assert!(r["detected"].is_null(), "{t}: {r}");
        // The whole monitored part [0.5, 2) s less each window's fill: 15000 − 99 decisions.
        assert_eq!(r["monitored_samples_before_fault"], 14901, "{t}");
        assert!(r["false_alarm_rate"].as_f64().unwrap().is_finite());
    }

    // --fault-at marks "before": rates before it, a detection flag after it.
    let (stdout, _) = ok(&estimate(&data, &cfg, &out, &["--fault-at", "1.5"]));
    assert!(stdout.contains("delay s (nominal)"), "{stdout}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["fault_time_s"], 1.5);
    assert_eq!(s["tests"]["chi2"]["monitored_samples_before_fault"], 9901);
    assert!(s["tests"]["chi2"]["detected"].is_boolean());

    // The [recorded] key does the same.
    let cfg2 = config(dir.path(), "fault_at = 1.5\n");
    ok(&estimate(&data, &cfg2, &out, &[]));
    assert_eq!(json(&out.join("summary.json"))["fault_time_s"], 1.5);
}

#[test]
fn bad_marks_are_refused_with_the_flag_or_key() {
    let dir = tempfile::tempdir().unwrap();
    let data = record(dir.path(), "ff", "");
    let cfg = config(dir.path(), "");
    let out = dir.path().join("e");
    let cases: &[(&[&str], &[&str])] = &[
        (&["--fault-at", "0.3"], &["--fault-at", "reference window"]),
        (&["--fault-at", "2.5"], &["--fault-at", "after the end"]),
        (&["--fault-at", "-1"], &["--fault-at"]),
        (
            &["--calibrate-on", "0.3..1.0"],
            &["--calibrate-on", "before the end of the reference window"],
        ),
        (
            &["--calibrate-on", "1.0..2.5"],
            &["--calibrate-on", "after the end"],
        ),
        (
            &["--calibrate-on", "1.0..0.8"],
            &["--calibrate-on", "not a segment"],
        ),
        (
            &["--calibrate-on", "0.5..2.0"],
            &["--calibrate-on", "whole monitored part"],
        ),
        (
            &["--calibrate-on", "0.6..1.6", "--fault-at", "1.5"],
            &["--calibrate-on", "past the fault"],
        ),
        (&["--calibrate-on", "1"], &["--calibrate-on", "START..END"]),
        (
            &["--calibrate-on", "a..1"],
            &["--calibrate-on", "not a number"],
        ),
    ];
    for (more, needles) in cases {
        fails(&estimate(&data, &cfg, &out, more), needles);
        assert!(!out.exists(), "{more:?} wrote outputs");
    }
    for (extra, needles) in [
        (
            "calibrate_on = [0.3, 1.0]\n",
            &["recorded.calibrate_on"][..],
        ),
        ("fault_at = 0.1\n", &["recorded.fault_at"]),
        (
            "resamples = 0\ncalibrate_on = [0.5, 1.0]\n",
            &["recorded.resamples"],
        ),
        (
            "confidence = 1.5\ncalibrate_on = [0.5, 1.0]\n",
            &["recorded.confidence"],
        ),
        (
            "block_length = 100000\ncalibrate_on = [0.5, 1.0]\n",
            &["recorded.block_length"],
        ),
        ("typo = 1\n", &["typo"]),
    ] {
        let c = config(dir.path(), extra);
        fails(&estimate(&data, &c, &out, &[]), needles);
    }
    let c = dir.path().join("perrun.toml");
    std::fs::write(
        &c,
        "[tests]\nreference_start = 0.2\nreference_end = 0.5\ncalibration_target = \"per_run\"\n",
    )
    .unwrap();
    fails(
        &estimate(&data, &c, &out, &["--calibrate-on", "0.5..1.0"]),
        &["tests.calibration_target", "per_sample"],
    );
}

#[test]
fn segment_thresholds_hold_out_on_stationary_data_and_flag_an_unmarked_fault() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "");
    // Fault-free: thresholds from [0.5, 1.25) s, checked on [1.25, 2) s.
    let data = record(dir.path(), "ff", "");
    let out = dir.path().join("e");
    let (stdout, stderr) = ok(&estimate(
        &data,
        &cfg,
        &out,
        &["--calibrate-on", "0.5..1.25"],
    ));
    assert!(stdout.contains("held out"), "{stdout}");
    let s = json(&out.join("summary.json"));
    let seg = &s["calibration_segment"];
    assert_eq!(seg["samples"], 7500);
    assert_eq!(seg["rate"], 0.1);
    assert_eq!(seg["block_length_rule"], "politis_white");
    for t in ["chi2", "fisher", "student"] {
        let r = &seg["tests"][t];
        let th = (
            r["threshold"]["lower"].as_f64().unwrap(),
            r["threshold"]["upper"].as_f64().unwrap(),
        );
        let (lo, hi) = (&r["lower_interval"], &r["upper_interval"]);
        assert!(lo[0].as_f64().unwrap() <= th.0 && th.0 <= lo[1].as_f64().unwrap());
        assert!(hi[0].as_f64().unwrap() <= th.1 && th.1 <= hi[1].as_f64().unwrap());
        // The run's calibrated region is the segment's.
        assert_eq!(s["tests"][t]["threshold_calibrated"], r["threshold"]);
        let h = &r["held_out"];
        assert_eq!(h["samples"], 7500, "{t}");
        let rate = h["rate"].as_f64().unwrap();
        // Stationary data: the held-out rate is the target's, within its interval.
        assert!((rate - 0.1).abs() < 0.04, "{t}: held-out rate {rate}");
        assert_eq!(h["consistent"], true, "{t}: {h}");
        let ti = &r["target_interval"];
        assert!(
            ti[0].as_f64().unwrap() < 0.1 && 0.1 < ti[1].as_f64().unwrap(),
            "{t}: {ti}"
        );
        assert!(
            r["block_length"].as_u64().unwrap() > 1,
            "{t}: dependent statistic"
        );
    }
    // No warning about the held-out rates (the residual diagnostics may warn separately: the
    // closed-loop RLS residual of this simulation is not white, docs/diagnostics.md).
    assert!(
        !stderr
            .lines()
            .any(|l| l.contains("warning") && !l.contains("residual diagnostics")),
        "{stderr}"
    );
    // The [recorded] key gives the same block.
    let cfg2 = config(dir.path(), "calibrate_on = [0.5, 1.25]\n");
    let out2 = dir.path().join("e2");
    ok(&estimate(&data, &cfg2, &out2, &[]));
    assert_eq!(
        json(&out2.join("summary.json"))["calibration_segment"],
        *seg
    );

    // An unmarked 3σ sensor bias in the held-out part: its alarm rate is far above the target,
    // flagged in summary.json and as a warning.
    let biased = record(
        dir.path(),
        "bias",
        "[fault.sensor_bias]\nvalue = 3e-6\nonset = 1.5\n",
    );
    let (_, stderr) = ok(&estimate(
        &biased,
        &cfg,
        &out,
        &["--calibrate-on", "0.5..1.25"],
    ));
    let s = json(&out.join("summary.json"));
    let h = &s["calibration_segment"]["tests"]["student"]["held_out"];
    assert_eq!(h["consistent"], false, "{h}");
    assert!(
        stderr.contains("warning: student: held-out alarm rate"),
        "{stderr}"
    );

    // Marked, the same bias is detected within 0.1 s at the calibrated thresholds.
    ok(&estimate(
        &biased,
        &cfg,
        &out,
        &["--calibrate-on", "0.5..1.25", "--fault-at", "1.5"],
    ));
    let s = json(&out.join("summary.json"));
    let d = s["tests"]["student"]["first_alarm_after_fault_s_calibrated"]
        .as_f64()
        .expect("detected");
    assert!(d <= 0.1, "delay {d} s");
}

#[test]
fn validation_on_a_held_out_segment() {
    let dir = tempfile::tempdir().unwrap();
    // A stable open-loop plant without noise: the identified model predicts and simulates the
    // held-out output closely.
    let sc = dir.path().join("dc.toml");
    std::fs::write(
        &sc,
        "[run]\nduration = 4.0\ndt = 1e-3\n[plant]\nkind = \"dc_motor\"\n[fault]\n[noise]\nstd = 0.0\n[tests]\ncalibrate = false\n[excitation]\nchip_period = 0.05\n",
    )
    .unwrap();
    let rec = dir.path().join("dc");
    ok(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        rec.to_str().unwrap(),
        "--quiet",
    ]);
    let data = rec.join("trajectory.csv");
    let out = dir.path().join("e");
    let (stdout, _) = ok(&estimate(&data, &sc, &out, &["--validate-on", "2.5..4.0"]));
    assert!(stdout.contains("simulation fit"), "{stdout}");
    let s = json(&out.join("summary.json"));
    let v = &s["validation"];
    assert_eq!(v["samples"], 1500);
    assert_eq!(v["model_window_s"][1], 2.5);
    assert!(v["one_step_fit_percent"].as_f64().unwrap() > 99.9, "{v}");
    assert!(v["simulation_fit_percent"].as_f64().unwrap() > 90.0, "{v}");
    assert!(out.join("validation.png").exists());

    // The MLV is open-loop unstable: its simulation from the input alone diverges and is reported
    // without a fit; the one-step fit remains.
    let data = record(dir.path(), "ff", "");
    let cfg = config(dir.path(), "validate_on = [1.5, 2.0]\n");
    ok(&estimate(&data, &cfg, &out, &[]));
    let v = &json(&out.join("summary.json"))["validation"];
    assert!(v["simulation_fit_percent"].is_null(), "{v}");
    assert!(
        v["simulation_error"].as_str().unwrap().contains("diverged"),
        "{v}"
    );
    assert!(v["one_step_fit_percent"].as_f64().unwrap() > 50.0, "{v}");

    // In the structure's scaled coordinates (fixed point's) the validation divides the samples by
    // the scales and multiplies the predictions back: the same fit as in physical coordinates.
    let cfg = config(
        dir.path(),
        "validate_on = [1.5, 2.0]\n[structure.paper2]\nscaling = \"rate\"\n",
    );
    let out_s = dir.path().join("scaled");
    ok(&estimate(&data, &cfg, &out_s, &[]));
    let vs = &json(&out_s.join("summary.json"))["validation"];
    let (a, b) = (
        v["one_step_fit_percent"].as_f64().unwrap(),
        vs["one_step_fit_percent"].as_f64().unwrap(),
    );
    assert!(
        (a - b).abs() < 1e-6 * a.abs(),
        "physical {a} %, scaled {b} %"
    );

    let cfg = config(dir.path(), "");
    for (more, needle) in [
        (
            &["--validate-on", "0.4..1.0"][..],
            "before a model to validate exists",
        ),
        (&["--validate-on", "1.0..2.5"], "after the end"),
        (&["--validate-on", "1.0..1.0"], "not a segment"),
    ] {
        fails(
            &estimate(&data, &cfg, &out, more),
            &["--validate-on", needle],
        );
    }
}

/// The goal procedure of `examples/recorded/goal.sh` (held-out fault-free rate within [α/2, 2α] at
/// α = 0.1 and 0.01; a 3σ sensor bias detected within 0.1 s at the calibrated thresholds) at a
/// small size, on the white-noise stand-in of its realistic recording.
#[test]
fn the_goal_procedure_runs_on_a_small_recording() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let o = Command::new("bash")
        .arg(root.join("examples/recorded/goal.sh"))
        .arg(root.join("examples/recorded/white.toml"))
        .arg(dir.path())
        .env("FDI", env!("CARGO_BIN_EXE_fdi"))
        .env("CAL", "1.0..2.0")
        .env("FAULT_AT", "2.5")
        .output()
        .expect("bash runs");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "goal.sh failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rows = stdout
        .lines()
        .filter(|l| l.contains(" held-out ") && l.matches(" ok ").count() == 2)
        .count();
    assert_eq!(rows, 6, "{stdout}");
}

/// `--excitation`: the recorded probe signal reaches an instrumental-variable estimator, which on
/// the trajectory of a simulated run then computes exactly the run's estimates; without the column
/// it is refused naming the excitation, and a missing column names the columns there are.
#[test]
fn a_recorded_excitation_feeds_the_instrumental_variables() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("iv.toml");
    std::fs::write(
        &sc,
        "[run]\nduration = 1.5\nseed = 5\n[fault]\n[tests]\ncalibrate = false\nreference_start = 0.5\nreference_end = 0.8\n[estimator]\nkind = \"iv\"\n",
    )
    .unwrap();
    let rec = dir.path().join("run");
    ok(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        rec.to_str().unwrap(),
        "--quiet",
    ]);
    let data = rec.join("trajectory.csv");
    let out = dir.path().join("e");
    // --dt, not the time column: the period recovered from printed times may differ in its last
    // bit from the run's, and with it every filter coefficient.
    let args = |more: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "estimate",
            "--data",
            data.to_str().unwrap(),
            "--input",
            "dv",
            "--output",
            "y",
            "--dt",
            "1e-4",
            "--config",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--force",
            "--quiet",
        ]
        .map(String::from)
        .to_vec();
        a.extend(more.iter().map(|s| s.to_string()));
        a
    };
    let run = |more: &[&str]| {
        let a = args(more);
        fdi(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = run(&["--excitation", "w"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sim = json(&rec.join("summary.json"));
    let est = json(&out.join("summary.json"));
    assert_eq!(est["plugins"]["estimator"], "iv", "{}", est["plugins"]);
    assert_eq!(est["model"]["after"], sim["model"]["after"]);
    assert_eq!(
        est["estimator_counters"]["skipped"],
        sim["estimator_counters"]["skipped"]
    );

    let a = args(&[]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["excitation", "--excitation COLUMN"],
    );
    let a = args(&["--excitation", "probe"]);
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &["no column `probe`", "\"w\""],
    );
}
