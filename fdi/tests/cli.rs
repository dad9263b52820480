//! End-to-end tests of the `fdi` binary: every command's outputs, determinism, isolation, recorded
//! data, and every bad-input branch (exit code 2, a message naming the problem, nothing written).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fdi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(args)
        .output()
        .expect("the fdi binary runs")
}

fn ok(args: &[&str]) -> String {
    let o = fdi(args);
    assert!(
        o.status.success(),
        "fdi {args:?} failed ({:?}):\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("utf-8")
}

/// Runs a command that must fail with exit code 2 and a message containing every `needles`.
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

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Columns of a CSV file by header name.
fn csv_columns(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols = vec![Vec::new(); header.len()];
    for l in lines {
        for (c, v) in cols.iter_mut().zip(l.split(',')) {
            c.push(v.parse::<f64>().unwrap());
        }
    }
    (header, cols)
}

fn column(path: &Path, name: &str) -> Vec<f64> {
    let (h, c) = csv_columns(path);
    let i = h
        .iter()
        .position(|x| x == name)
        .unwrap_or_else(|| panic!("no column {name} in {h:?}"));
    c[i].clone()
}

#[test]
fn discretize_prints_exact_zoh_coefficients() {
    // 1/(s + 2), dt = 0.1: z: ((1 − p)/2)/(z − p) with p = e^{−0.2}; δ den: δ + (1 − p)/dt.
    let out = ok(&["discretize", "--num", "1", "--den", "1,2", "--dt", "0.1"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p = (-0.2f64).exp();
    let zden: Vec<f64> = serde_json::from_value(v["z"]["den"].clone()).unwrap();
    let znum: Vec<f64> = serde_json::from_value(v["z"]["num"].clone()).unwrap();
    let dden: Vec<f64> = serde_json::from_value(v["delta"]["den"].clone()).unwrap();
    let dnum: Vec<f64> = serde_json::from_value(v["delta"]["num"].clone()).unwrap();
    assert_eq!(zden[0], 1.0);
    assert!((zden[1] + p).abs() < 1e-15);
    assert!((znum[1] - (1.0 - p) / 2.0).abs() < 1e-15);
    assert_eq!(dden[0], 1.0);
    assert!((dden[1] - (1.0 - p) / 0.1).abs() < 1e-13);
    assert!((dnum[1] - (1.0 - p) / 0.2).abs() < 1e-13);
}

#[test]
fn discretize_rejects_bad_input() {
    fails(
        &["discretize", "--num", "1,x", "--den", "1,2", "--dt", "0.1"],
        &["--num", "`x`"],
    );
    fails(
        &["discretize", "--num", "", "--den", "1,2", "--dt", "0.1"],
        &["empty"],
    );
    fails(
        &["discretize", "--num", "1", "--den", "1,2", "--dt", "0"],
        &["--dt", "> 0"],
    );
    fails(
        &["discretize", "--num", "1", "--den", "1,2", "--dt", "-1e-3"],
        &["--dt"],
    );
    fails(
        &["discretize", "--num", "1", "--den", "1,2", "--dt", "abc"],
        &["--dt"],
    );
    fails(
        &["discretize", "--num", "1", "--den", "1,inf", "--dt", "0.1"],
        &["not finite"],
    );
    fails(
        &[
            "discretize",
            "--num",
            "1,2,3",
            "--den",
            "1,2",
            "--dt",
            "0.1",
        ],
        &["num"],
    );
}

#[test]
fn print_default_is_a_valid_scenario() {
    let text = ok(&["scenario", "--print-default"]);
    assert!(text.contains("variant = \"paper\""));
    let d = tempfile::tempdir().unwrap();
    let p = write(
        d.path(),
        "s.toml",
        &text.replace("duration = 3.0", "duration = 1.8"),
    );
    let out = d.path().join("o");
    ok(&[
        "run",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.join("summary.json").exists());
}

/// The paper's experiment, full length (SPEC 7): Δa1/a1 and Δb0/b0 ≈ 0.47, R and L0 isolated.
#[test]
fn reproduce_matches_the_paper() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("rep");
    let table = ok(&["reproduce", "--out", out.to_str().unwrap()]);
    assert!(table.contains("0.47"), "{table}");
    let s = json(&out.join("summary.json"));
    for p in ["a1", "b0"] {
        let r = s["model"]["relative_change"][p].as_f64().unwrap();
        assert!((r - 0.47).abs() <= 0.03, "{p}: relative change {r}");
    }
    let iso: Vec<String> = serde_json::from_value(s["isolated"].clone()).unwrap();
    assert_eq!(iso, ["R", "L0"]);
    for p in ["R", "L0"] {
        let r = s["physical"]["ratio"][p].as_f64().unwrap();
        assert!((r - 1.9).abs() < 0.1, "{p}: ratio {r}");
    }
    for t in ["chi2", "fisher", "student"] {
        let x = &s["tests"][t];
        assert!(x["threshold_nominal"]["upper"].is_number(), "{t}");
        assert!(x["threshold_calibrated"]["upper"].is_number(), "{t}");
        assert!(x["false_alarm_rate"].is_number(), "{t}");
        assert_eq!(x["detected"], true, "{t}");
    }
    for f in [
        "summary.json",
        "trajectory.csv",
        "fig3_input_gap.png",
        "fig4_a0.png",
        "fig5_a1.png",
        "fig6_b0.png",
        "fig7_chi2.png",
        "fig8_fisher.png",
        "fig9_student.png",
        "overview.png",
    ] {
        let m = std::fs::metadata(out.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(m.len() > 0, "{f} empty");
    }
    let (h, cols) = csv_columns(&out.join("trajectory.csv"));
    for c in [
        "t",
        "w",
        "dv",
        "y",
        "eps",
        "phi1",
        "phi3",
        "theta1",
        "theta3",
        "a0",
        "a1",
        "b0",
        "chi2_stat",
        "chi2_alarm",
        "fisher_stat",
        "student_alarm",
    ] {
        assert!(h.iter().any(|x| x == c), "column {c} missing from {h:?}");
    }
    assert_eq!(cols[0].len(), 30_000);
}

fn scenario(dir: &Path, name: &str, body: &str) -> PathBuf {
    write(dir, name, body)
}

#[test]
fn noise_free_runs_are_deterministic_and_delta_equals_shift() {
    let d = tempfile::tempdir().unwrap();
    let base = "[run]\nduration = 1.6\n[noise]\nstd = 0.0\n[tests]\ncalibrate = false\n";
    let a = scenario(d.path(), "a.toml", base);
    let b = scenario(
        d.path(),
        "b.toml",
        &format!("{base}[estimator]\nform = \"shift\"\n"),
    );
    let (o1, o2, o3) = (d.path().join("1"), d.path().join("2"), d.path().join("3"));
    for (s, o) in [(&a, &o1), (&a, &o2), (&b, &o3)] {
        ok(&[
            "run",
            s.to_str().unwrap(),
            "--out",
            o.to_str().unwrap(),
            "--quiet",
        ]);
    }
    let t1 = std::fs::read(o1.join("trajectory.csv")).unwrap();
    let t2 = std::fs::read(o2.join("trajectory.csv")).unwrap();
    assert!(t1 == t2, "two noise-free runs differ");
    let mut worst: f64 = 0.0;
    for i in 1..=3 {
        let c = format!("theta{i}");
        let x = column(&o1.join("trajectory.csv"), &c);
        let y = column(&o3.join("trajectory.csv"), &c);
        let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (p, q) in x.iter().zip(&y).skip(100) {
            worst = worst.max((p - q).abs() / scale);
        }
    }
    assert!(
        worst < 1e-10,
        "delta vs shift: max relative θ̂ difference {worst:e}"
    );
}

#[test]
fn full3_isolates_single_faults() {
    let d = tempfile::tempdir().unwrap();
    for (r, l, want) in [(1.9, 1.0, "R"), (1.0, 1.9, "L0")] {
        let s = scenario(
            d.path(),
            "f.toml",
            &format!(
                "[plant]\nkind = \"mlv\"\n[plant.mlv]\nvariant = \"linearised\"\n\
                 [fault.R]\nfactor = {r}\n[fault.L0]\nfactor = {l}\n\
                 [structure]\nkind = \"full3\"\n[tests]\ncalibrate = false\n"
            ),
        );
        let o = d.path().join(want);
        ok(&[
            "run",
            s.to_str().unwrap(),
            "--out",
            o.to_str().unwrap(),
            "--quiet",
        ]);
        let sm = json(&o.join("summary.json"));
        let iso: Vec<String> = serde_json::from_value(sm["isolated"].clone()).unwrap();
        assert_eq!(iso, [want], "R×{r}, L0×{l}: {}", sm["physical"]["ratio"]);
        let ratio = sm["physical"]["ratio"][want].as_f64().unwrap();
        assert!((ratio - 1.9).abs() <= 0.1, "{want}: ratio {ratio}");
    }
}

#[test]
fn estimate_on_recorded_run_reproduces_its_estimates() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        "[run]\nduration = 2.0\n[tests]\ncalibrate = false\n",
    );
    let sim = d.path().join("sim");
    ok(&[
        "run",
        s.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
        "--quiet",
    ]);
    let traj = sim.join("trajectory.csv");
    let est = d.path().join("est");
    ok(&[
        "estimate",
        "--data",
        traj.to_str().unwrap(),
        "--input",
        "dv",
        "--output",
        "y",
        "--time",
        "t",
        "--config",
        s.to_str().unwrap(),
        "--out",
        est.to_str().unwrap(),
        "--quiet",
    ]);
    for c in ["theta1", "theta2", "theta3", "eps", "chi2_stat"] {
        let a = column(&traj, c);
        let b = column(&est.join("trajectory.csv"), c);
        assert_eq!(a.len(), b.len());
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(
                x == y || (x.is_nan() && y.is_nan()),
                "{c} differs at sample {k}: {x} vs {y}"
            );
        }
    }
    let s1 = json(&sim.join("summary.json"));
    let s2 = json(&est.join("summary.json"));
    assert_eq!(s1["model"]["after"], s2["model"]["after"]);
}

#[test]
fn estimate_rejects_bad_csv_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    let good: String = std::iter::once("t,u,y".to_string())
        .chain((0..12_000).map(|k| format!("{},{},{}", k as f64 * 1e-4, (k % 7) as f64, 0.0)))
        .collect::<Vec<_>>()
        .join("\n");
    let cases: Vec<(&str, String, Vec<&str>, Vec<&str>)> = vec![
        (
            "missing column",
            good.replace("t,u,y", "t,u,z"),
            vec![],
            vec!["no column `y`"],
        ),
        (
            "text",
            good.replacen("\n0.0001,1,0", "\n0.0001,abc,0", 1),
            vec![],
            vec!["line 3", "`u`", "not a number"],
        ),
        (
            "nan",
            good.replacen("\n0.0001,1,0", "\n0.0001,NaN,0", 1),
            vec![],
            vec!["line 3", "--nan skip"],
        ),
        (
            "inf",
            good.replacen("\n0.0001,1,0", "\n0.0001,1,inf", 1),
            vec![],
            vec!["line 3", "not finite"],
        ),
        (
            "non-increasing",
            good.replacen("\n0.0001,1,0", "\n0,1,0", 1),
            vec![],
            vec!["line 3", "not increasing"],
        ),
        (
            "uneven",
            good.replacen("\n0.0001,1,0", "\n0.00015,1,0", 1),
            vec![],
            vec!["uneven"],
        ),
        (
            "short",
            good.lines().take(50).collect::<Vec<_>>().join("\n"),
            vec![],
            vec!["fewer than"],
        ),
        ("empty", String::new(), vec![], vec!["empty"]),
    ];
    for (name, text, _extra, needles) in cases {
        let f = write(d.path(), "in.csv", &text);
        let out = d.path().join(format!("out-{}", name.replace(' ', "_")));
        let mut needles = needles.clone();
        let fname = f.to_str().unwrap().to_string();
        needles.push(&fname);
        fails(
            &[
                "estimate",
                "--data",
                &fname,
                "--input",
                "u",
                "--output",
                "y",
                "--time",
                "t",
                "--out",
                out.to_str().unwrap(),
            ],
            &needles,
        );
        assert!(!out.exists(), "{name}: output directory left behind");
    }
    // --nan skip accepts the file and counts the missing sample.
    let f = write(
        d.path(),
        "nan.csv",
        &good.replacen("\n0.0001,1,0", "\n0.0001,NaN,0", 1),
    );
    let out = d.path().join("skip");
    ok(&[
        "estimate",
        "--data",
        f.to_str().unwrap(),
        "--input",
        "u",
        "--output",
        "y",
        "--time",
        "t",
        "--nan",
        "skip",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(json(&out.join("summary.json"))["missing_samples"], 1);
    // Leftover staging directories would show up as dot-directories.
    let left: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(left.is_empty(), "staging directories left behind: {left:?}");
}

#[test]
fn malformed_scenarios_exit_2_and_write_nothing() {
    let d = tempfile::tempdir().unwrap();
    let cases = [
        ("[run]\nseed = \"one\"\n", vec!["line 2", "seed"]),
        ("[run]\ndtt = 1e-4\n", vec!["line 2", "dtt"]),
        ("[run]\ndt = 0.0\n", vec!["run.dt", "> 0"]),
        ("[run]\ndt = -1e-4\n", vec!["run.dt"]),
        (
            "[structure.paper2]\neta = 25000.0\n",
            vec!["structure.paper2.eta", "(0, 2)"],
        ),
        (
            "[estimator.rls.forgetting]\nlambda = 20000.0\n",
            vec!["estimator.rls.forgetting.lambda", "[0, 1)"],
        ),
        ("[tests.chi2]\nwindow = 1\n", vec!["tests.chi2.window"]),
        // Plug-in tables: unknown keys name the table, the key and the line.
        (
            "[plant.mlv]\nki = 44.0\nbogus = 1\n",
            vec!["line 3", "plant.mlv", "bogus"],
        ),
        (
            "[plant]\nkind = \"maglev\"\n",
            vec!["plant.kind", "maglev", "\"mlv\"", "\"dc_motor\""],
        ),
        (
            "[structure]\nkind = \"full4\"\n",
            vec!["structure.kind", "full4", "\"paper2\"", "\"full3\""],
        ),
        (
            "[estimator]\nkind = \"kalman\"\n",
            vec!["estimator.kind", "kalman", "\"rls\"", "\"ud\""],
        ),
        (
            "[fault.Rcoil]\nfactor = 1.5\n",
            vec!["fault.Rcoil", "\"R\"", "\"L0\"", "sensor_bias"],
        ),
        (
            "[plant]\nkind = \"dc_motor\"\n",
            vec!["fault.L0", "\"R\"", "\"b\""],
        ),
        (
            "[plant]\nvariant = \"paper\"\n",
            vec!["plant.variant", "kind = \"mlv\""],
        ),
        (
            "[tests]\nenabled = [\"chi3\"]\n",
            vec!["tests.enabled", "chi3"],
        ),
        ("[plant\n", vec!["line 1"]),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        let f = write(d.path(), &format!("bad{i}.toml"), body);
        let out = d.path().join(format!("o{i}"));
        let fname = f.to_str().unwrap().to_string();
        let mut n: Vec<&str> = needles.clone();
        n.push(&fname);
        fails(&["run", &fname, "--out", out.to_str().unwrap()], &n);
        assert!(!out.exists(), "{body}: output left behind");
        fails(
            &[
                "montecarlo",
                &fname,
                "--runs",
                "2",
                "--out",
                out.to_str().unwrap(),
            ],
            &n,
        );
        assert!(!out.exists(), "{body}: montecarlo output left behind");
    }
}

#[test]
fn montecarlo_is_identical_for_any_thread_count_and_sharding() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        "[run]\nduration = 2.0\n[fault]\nonset = 1.5\n[fault.R]\nfactor = 1.9\n[fault.L0]\nfactor = 1.9\n[tests]\ncalibration_runs = 2\n",
    );
    let sp = s.to_str().unwrap();
    let o = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    ok(&[
        "montecarlo",
        sp,
        "--runs",
        "6",
        "--threads",
        "1",
        "--out",
        &o("t1"),
        "--quiet",
    ]);
    ok(&[
        "montecarlo",
        sp,
        "--runs",
        "6",
        "--threads",
        "2",
        "--out",
        &o("t2"),
        "--quiet",
    ]);
    ok(&[
        "montecarlo",
        sp,
        "--runs",
        "6",
        "--shard",
        "0/2",
        "--out",
        &o("s0"),
        "--quiet",
    ]);
    ok(&[
        "montecarlo",
        sp,
        "--runs",
        "6",
        "--shard",
        "1/2",
        "--out",
        &o("s1"),
        "--quiet",
    ]);
    ok(&["merge", &o("s0"), &o("s1"), "--out", &o("m")]);
    let read = |dir: &str, f: &str| std::fs::read(Path::new(&o(dir)).join(f)).unwrap();
    assert!(
        read("t1", "runs.csv") == read("t2", "runs.csv"),
        "threads 1 vs 2"
    );
    assert!(read("t1", "summary.json") == read("t2", "summary.json"));
    assert!(
        read("t1", "runs.csv") == read("m", "runs.csv"),
        "merged shards vs unsharded"
    );
    assert!(read("t1", "summary.json") == read("m", "summary.json"));
    let rows = String::from_utf8(read("t1", "runs.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 12);
    // A missing shard is refused.
    fails(&["merge", &o("s0"), "--out", &o("bad")], &["missing"]);
    // Summary fields the issue names.
    let sm = json(&Path::new(&o("t1")).join("summary.json"));
    for t in ["chi2", "fisher", "student"] {
        for th in ["nominal", "calibrated"] {
            let x = &sm["points"][0]["tests"][t][th];
            for k in [
                "detection_rate",
                "detection_rate_ci95",
                "false_alarm_rate",
                "false_alarm_rate_ci95",
                "p_false_alarm_per_run",
                "p_false_alarm_per_run_ci95",
                "delay_mean_s",
                "delay_median_s",
                "delay_p90_s",
            ] {
                assert!(
                    !x[k].is_null() || k.starts_with("delay"),
                    "{t}/{th}/{k} missing"
                );
            }
        }
    }
    assert!(sm["points"][0]["estimates"]["before"]["a1"]["mean"].is_number());
    assert!(sm["points"][0]["estimates"]["after"]["R"]["std"].is_number());
    assert_eq!(sm["schema_version"], 4);
    // The null runs' residual diagnostics: every null run diagnosed, per check.
    let d = &sm["points"][0]["residual_diagnostics"];
    assert_eq!(d["residual"], "raw");
    for k in ["not_white", "not_gaussian", "non_constant_variance", "any"] {
        assert_eq!(d[k]["runs"], 6, "{k}: {d}");
    }
    assert_eq!(sm["points"][0]["overflows"], 0);
}

#[test]
fn merge_keeps_one_sided_calibrated_regions() {
    // An upper-only region has no lower bound (null in shard.json); the shards must still be one
    // study, and the merge must equal the unsharded run byte for byte.
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        "[run]\nduration = 1.8\n[tests]\nenabled = [\"cusum\", \"chi2\"]\ncalibration_runs = 2\n[tests.chi2]\nmode = \"upper\"\n",
    );
    let sp = s.to_str().unwrap();
    let o = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for (shard, out) in [("0/1", "all"), ("0/2", "a"), ("1/2", "b")] {
        ok(&[
            "montecarlo",
            sp,
            "--runs",
            "4",
            "--shard",
            shard,
            "--out",
            &o(out),
            "--quiet",
        ]);
    }
    ok(&["merge", &o("a"), &o("b"), "--out", &o("m")]);
    for f in ["runs.csv", "summary.json", "shard.json"] {
        let a = std::fs::read(Path::new(&o("all")).join(f)).unwrap();
        let m = std::fs::read(Path::new(&o("m")).join(f)).unwrap();
        assert!(a == m, "{f}: merged differs from unsharded");
    }
    let sm = json(&Path::new(&o("all")).join("summary.json"));
    assert!(sm["points"][0]["thresholds"]["chi2"]["lower"].is_null());
    assert!(sm["points"][0]["thresholds"]["chi2"]["upper"].is_number());
}

/// Every file of a study directory, by name.
fn study_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn assert_same_study(a: &Path, b: &Path, what: &str) {
    let (fa, fb) = (study_files(a), study_files(b));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fb), "{what}: different files");
    for f in ["runs.csv", "summary.json", "shard.json"] {
        assert!(fa.iter().any(|x| x.0 == f), "{what}: no {f}");
    }
    for ((name, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(x == y, "{what}: {name} differs");
    }
}

#[test]
fn merge_is_byte_for_byte_on_the_default_scenario() {
    // The default scenario (shortened, calibrated on 2 runs), 3 seeds × shard counts 2 and 3:
    // merging the shards, or the unsharded folder alone, writes exactly the unsharded files.
    let d = tempfile::tempdir().unwrap();
    let text = ok(&["scenario", "--print-default"]);
    assert!(text.contains("duration = 3.0") && text.contains("calibration_runs = 10"));
    let s = write(
        d.path(),
        "s.toml",
        &text
            .replace("duration = 3.0", "duration = 1.8")
            .replace("calibration_runs = 10", "calibration_runs = 2"),
    );
    let sp = s.to_str().unwrap();
    let o = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for seed in ["1", "7", "20240611"] {
        let mc = |shard: &str, out: &str| {
            ok(&[
                "montecarlo",
                sp,
                "--runs",
                "5",
                "--seed",
                seed,
                "--shard",
                shard,
                "--out",
                &o(out),
                "--quiet",
            ]);
        };
        let all = format!("all-{seed}");
        mc("0/1", &all);
        for n in [2, 3] {
            let parts: Vec<String> = (0..n).map(|i| format!("s{seed}-{i}of{n}")).collect();
            for (i, p) in parts.iter().enumerate() {
                mc(&format!("{i}/{n}"), p);
            }
            let m = format!("m{seed}-{n}");
            let mut args = vec!["merge".to_string()];
            // Any order of the directories.
            args.extend(parts.iter().rev().map(|p| o(p)));
            args.extend(["--out".into(), o(&m)]);
            ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
            assert_same_study(
                Path::new(&o(&all)),
                Path::new(&o(&m)),
                &format!("seed {seed}, {n} shards"),
            );
        }
        let m1 = format!("m{seed}-1");
        ok(&["merge", &o(&all), "--out", &o(&m1)]);
        assert_same_study(
            Path::new(&o(&all)),
            Path::new(&o(&m1)),
            &format!("seed {seed}, unsharded folder merged alone"),
        );
        let sj = json(&Path::new(&o(&m1)).join("shard.json"));
        assert_eq!(sj["shard"], serde_json::json!([0, 1]));
        assert_eq!(sj["meta"]["fdi_version"], env!("CARGO_PKG_VERSION"));
        let h = sj["meta"]["scenario_sha256"].as_str().unwrap();
        assert!(h.len() == 64 && h.bytes().all(|b| b.is_ascii_hexdigit()));
    }
}

#[test]
fn merge_names_the_shard_and_what_is_wrong() {
    let d = tempfile::tempdir().unwrap();
    let base = "[run]\nduration = 1.6\n[tests]\ncalibrate = false\n";
    let s = scenario(d.path(), "s.toml", base);
    let other = scenario(
        d.path(),
        "o.toml",
        &base.replace("duration = 1.6", "duration = 1.7"),
    );
    let o = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let mc = |sc: &Path, extra: &[&str], out: &str| {
        let mut a = vec!["montecarlo", sc.to_str().unwrap()];
        if !extra.contains(&"--runs") {
            a.extend(["--runs", "3"]);
        }
        a.extend(extra);
        a.extend(["--out", out, "--quiet"]);
        ok(&a);
    };
    for i in 0..3 {
        mc(&s, &["--shard", &format!("{i}/3")], &o(&format!("s{i}")));
    }
    let bad = o("bad");
    let refused = |args: &[&str], needles: &[&str]| {
        let mut a = vec!["merge"];
        a.extend(args);
        a.extend(["--out", bad.as_str()]);
        fails(&a, needles);
        assert!(!Path::new(&bad).exists(), "{args:?}: output left behind");
    };
    let (s0, s1, s2) = (o("s0"), o("s1"), o("s2"));
    // A missing shard, by index and run range.
    refused(&[&s0, &s2], &[&s0, &s2, "shard 1 of 3 (run 1) is missing"]);
    // A shard made with another N.
    let h = o("half");
    mc(&s, &["--shard", "1/2"], &h);
    refused(
        &[&s0, &h, &s2],
        &[&h, "made with --shard 1/2, the others with /3"],
    );
    // A duplicate index.
    let dup = o("s1-again");
    std::fs::create_dir(&dup).unwrap();
    for f in std::fs::read_dir(&s1).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), Path::new(&dup).join(f.file_name())).unwrap();
    }
    refused(
        &[&s0, &s1, &dup, &s2],
        &[&dup, &s1, "duplicate shard", "shard 1 of 3 (run 1)"],
    );
    // Different studies: what differs.
    let seed = o("seed2");
    mc(&s, &["--shard", "1/3", "--seed", "2"], &seed);
    refused(
        &[&s0, &seed, &s2],
        &[&seed, "different study than", &s0, "seed 2 vs 1"],
    );
    let runs = o("runs4");
    mc(&s, &["--shard", "1/3", "--runs", "4"], &runs);
    refused(&[&s0, &runs, &s2], &[&runs, "run count (--runs) 4 vs 3"]);
    let sc = o("scenario");
    mc(&other, &["--shard", "1/3"], &sc);
    refused(
        &[&s0, &sc, &s2],
        &[&sc, "scenario SHA-256", "run.duration: 1.7 vs 1.6"],
    );
    // Another fdi version: refused unless --allow-mixed-versions.
    let old = o("old");
    std::fs::create_dir(&old).unwrap();
    for f in std::fs::read_dir(&s1).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), Path::new(&old).join(f.file_name())).unwrap();
    }
    let sj = Path::new(&old).join("shard.json");
    let this = format!("\"fdi_version\": \"{}\"", env!("CARGO_PKG_VERSION"));
    let text = std::fs::read_to_string(&sj).unwrap();
    assert!(text.contains(&this));
    std::fs::write(&sj, text.replace(&this, "\"fdi_version\": \"0.0.1-old\"")).unwrap();
    refused(
        &[&s0, &old, &s2],
        &[&old, "made by fdi 0.0.1-old", "--allow-mixed-versions"],
    );
    let m = o("mixed");
    ok(&[
        "merge",
        &s0,
        &old,
        &s2,
        "--out",
        &m,
        "--allow-mixed-versions",
    ]);
    let all = o("all");
    mc(&s, &[], &all);
    let read = |dir: &str, f: &str| std::fs::read(Path::new(dir).join(f)).unwrap();
    assert!(read(&all, "runs.csv") == read(&m, "runs.csv"));
    let v = json(&Path::new(&m).join("shard.json"));
    assert_eq!(
        v["meta"]["fdi_version"],
        format!("0.0.1-old, {}", env!("CARGO_PKG_VERSION"))
    );
    // An edited scenario no longer matches its hash.
    let text = std::fs::read_to_string(&sj).unwrap();
    std::fs::write(&sj, text.replace("\"duration\": 1.6", "\"duration\": 1.5")).unwrap();
    refused(
        &[&s0, &old, &s2],
        &["shard.json", "scenario_sha256", "edited"],
    );
    // The merge streams the rows, so a damaged runs.csv is caught row by row, with its line: rows
    // out of order (the shards are k-way merged by point, run, kind), a run of another shard.
    let copy = |name: &str| {
        let to = o(name);
        std::fs::create_dir(&to).unwrap();
        for f in std::fs::read_dir(&s1).unwrap() {
            let f = f.unwrap();
            std::fs::copy(f.path(), Path::new(&to).join(f.file_name())).unwrap();
        }
        Path::new(&to).join("runs.csv")
    };
    let swapped = copy("swapped");
    let text = std::fs::read_to_string(&swapped).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() >= 3, "header and two rows");
    lines.swap(1, 2);
    std::fs::write(&swapped, lines.join("\n") + "\n").unwrap();
    let dir = swapped.parent().unwrap().to_str().unwrap().to_string();
    refused(&[&s0, &dir, &s2], &["runs.csv", "line 3", "out of order"]);
    let foreign = copy("foreign");
    let text = std::fs::read_to_string(&foreign).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[1] = lines[1].replacen("0,1,", "0,2,", 1); // point 0, run 1 → run 2 (shard 2's)
    std::fs::write(&foreign, lines.join("\n") + "\n").unwrap();
    let dir = foreign.parent().unwrap().to_str().unwrap().to_string();
    refused(
        &[&s0, &dir, &s2],
        &["line 2", "run 2 is not in shard 1 of 3"],
    );
}

#[test]
fn merge_names_differing_calibrated_thresholds() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        "[run]\nduration = 1.6\n[tests]\nenabled = [\"chi2\"]\ncalibration_runs = 2\n",
    );
    let o = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for i in 0..2 {
        ok(&[
            "montecarlo",
            s.to_str().unwrap(),
            "--runs",
            "3",
            "--shard",
            &format!("{i}/2"),
            "--out",
            &o(&format!("s{i}")),
            "--quiet",
        ]);
    }
    let sj = Path::new(&o("s1")).join("shard.json");
    let mut v = json(&sj);
    let up = &mut v["meta"]["thresholds"][0]["chi2"]["upper"];
    *up = serde_json::json!(up.as_f64().unwrap() + 1.0);
    std::fs::write(&sj, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    fails(
        &["merge", &o("s0"), &o("s1"), "--out", &o("bad")],
        &[&o("s1"), "calibrated thresholds (point 0, test chi2"],
    );
    assert!(!Path::new(&o("bad")).exists());
}

#[test]
fn montecarlo_sweep_writes_table_and_plots() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        "[run]\nduration = 1.8\n[tests]\ncalibrate = false\n[sweep]\nkey = \"fault.R.factor\"\nvalues = [1.0, 1.9]\n",
    );
    let o = d.path().join("sw");
    ok(&[
        "montecarlo",
        s.to_str().unwrap(),
        "--runs",
        "3",
        "--out",
        o.to_str().unwrap(),
        "--quiet",
    ]);
    for f in [
        "sweep.csv",
        "roc.png",
        "delays.png",
        "detection_vs_sweep.png",
        "runs.csv",
        "summary.json",
    ] {
        assert!(o.join(f).exists(), "{f}");
    }
    let sm = json(&o.join("summary.json"));
    assert_eq!(sm["points"].as_array().unwrap().len(), 2);
    let bad = scenario(
        d.path(),
        "b.toml",
        "[sweep]\nkey = \"fault.nope\"\nvalues = [1.0]\n",
    );
    fails(
        &[
            "montecarlo",
            bad.to_str().unwrap(),
            "--runs",
            "2",
            "--out",
            o.to_str().unwrap(),
        ],
        &["fault.nope"],
    );
}

/// Names in a folder, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The files the output manifest of `dir` lists.
fn manifest(dir: &Path) -> Vec<String> {
    let m = json(&dir.join(".fdi-outputs.json"));
    assert_eq!(m["format"], "fdi-outputs");
    assert_eq!(m["version"], 1);
    serde_json::from_value(m["files"].clone()).unwrap()
}

#[test]
fn an_output_folder_holds_one_output_set() {
    let d = tempfile::tempdir().unwrap();
    let quick = "[run]\nduration = 1.6\n[tests]\ncalibrate = false\n";
    let sweep = scenario(
        d.path(),
        "sweep.toml",
        &format!("{quick}[sweep]\nkey = \"fault.R.factor\"\nvalues = [1.0, 1.9]\n"),
    );
    let plain = scenario(d.path(), "plain.toml", quick);
    let o = d.path().join("o");
    let os = o.to_str().unwrap();
    let mc = |s: &Path| {
        ok(&[
            "montecarlo",
            s.to_str().unwrap(),
            "--runs",
            "2",
            "--out",
            os,
            "--quiet",
        ]);
    };
    // (a) A study without sweep after a sweep study: no sweep.csv nor its figure left.
    mc(&sweep);
    assert!(o.join("sweep.csv").exists());
    assert!(manifest(&o).contains(&"sweep.csv".to_string()));
    mc(&plain);
    assert!(!o.join("sweep.csv").exists());
    assert!(!o.join("detection_vs_sweep.png").exists());
    let mut listed = manifest(&o);
    listed.push(".fdi-outputs.json".into());
    listed.sort();
    assert_eq!(names(&o), listed);
    // A file the user put there is never touched.
    std::fs::write(o.join("mine.txt"), "m").unwrap();
    // (c) A run after a study: the study's files go, the run's come.
    ok(&["run", plain.to_str().unwrap(), "--out", os, "--quiet"]);
    for f in ["runs.csv", "shard.json", "roc.png", "delays.png"] {
        assert!(!o.join(f).exists(), "{f} of the study left behind");
    }
    assert!(o.join("trajectory.csv").exists());
    assert!(o.join("summary.json").exists());
    assert_eq!(std::fs::read(o.join("mine.txt")).unwrap(), b"m");
    let listed = manifest(&o);
    assert!(listed.contains(&"trajectory.csv".to_string()), "{listed:?}");
    assert!(!listed.contains(&"mine.txt".to_string()));
    // And a study after the run: no trajectory.csv next to the study's summary.json.
    mc(&plain);
    assert!(!o.join("trajectory.csv").exists());
    assert!(o.join("runs.csv").exists());
    assert_eq!(std::fs::read(o.join("mine.txt")).unwrap(), b"m");
}

#[test]
fn a_folder_without_fdi_outputs_is_refused_unless_forced() {
    let d = tempfile::tempdir().unwrap();
    let s = scenario(
        d.path(),
        "s.toml",
        "[run]\nduration = 1.6\n[tests]\ncalibrate = false\n",
    );
    let o = d.path().join("notes");
    std::fs::create_dir(&o).unwrap();
    std::fs::write(o.join("notes.txt"), "keep me").unwrap();
    let args = |force: bool| {
        let mut a = vec![
            "run",
            s.to_str().unwrap(),
            "--out",
            o.to_str().unwrap(),
            "--quiet",
        ];
        if force {
            a.push("--force");
        }
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let refused = args(false);
    let refused: Vec<&str> = refused.iter().map(String::as_str).collect();
    fails(&refused, &[o.to_str().unwrap(), "--force"]);
    assert_eq!(names(&o), ["notes.txt"]);
    assert_eq!(std::fs::read(o.join("notes.txt")).unwrap(), b"keep me");
    // Nothing staged is left next to it either.
    assert_eq!(names(d.path()), ["notes", "s.toml"]);
    let forced = args(true);
    let forced: Vec<&str> = forced.iter().map(String::as_str).collect();
    ok(&forced);
    assert_eq!(std::fs::read(o.join("notes.txt")).unwrap(), b"keep me");
    assert!(o.join("trajectory.csv").exists());
    assert!(!manifest(&o).contains(&"notes.txt".to_string()));
    // Now it holds fdi outputs: a second run needs no --force and keeps notes.txt.
    ok(&refused);
    assert_eq!(std::fs::read(o.join("notes.txt")).unwrap(), b"keep me");
    // An empty existing folder is fine.
    let e = d.path().join("empty");
    std::fs::create_dir(&e).unwrap();
    ok(&[
        "run",
        s.to_str().unwrap(),
        "--out",
        e.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(e.join("summary.json").exists());
}
