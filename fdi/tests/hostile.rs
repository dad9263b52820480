//! Hostile input against the `fdi` binary (issue 12): every refusal is exit code 2 with a message
//! that names the key, file, line or flag; nothing hangs, panics (exit 101) or is left behind.
//!
//! * fixed cases, one per class of the issue;
//! * two proptest fuzzers: one walks every key of every registered plug-in's table (taken from
//!   `fdi plugins --json` and `fdi scenario --print-default`, not from a list written here) and the
//!   command-line flags with hostile values; one mutates a valid CSV for `fdi estimate`. Failing
//!   seeds are kept in `hostile.proptest-regressions` beside this file (committed). The fuzzers start
//!   from a fixed seed (deterministic in CI); `FDI_FUZZ_SEED=n FDI_FUZZ_CASES=m` explores others;
//! * the signal test: SIGINT and SIGTERM during `run`, `estimate` and `montecarlo`.
//!
//! Every child has a time bound ([`LIMIT`]); the fuzzers' case counts keep the whole file well
//! under a minute with the debug binary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;

/// A fuzzer's configuration: `cases` cases from a fixed seed, so that CI is deterministic; set
/// `FDI_FUZZ_SEED` (a number) for other cases and `FDI_FUZZ_CASES` for more of them.
fn fuzz_config(cases: u32) -> ProptestConfig {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<u64>().ok());
    ProptestConfig {
        cases: env("FDI_FUZZ_CASES").map_or(cases, |c| c as u32),
        max_shrink_iters: 20,
        rng_seed: proptest::test_runner::RngSeed::Fixed(env("FDI_FUZZ_SEED").unwrap_or(12)),
        ..ProptestConfig::default()
    }
}

/// Longest a single hostile case may take.
const LIMIT: Duration = Duration::from_secs(60);

/// Runs the binary with a time bound; `None` on a timeout (the child is killed).
fn fdi_timed(args: &[&str], limit: Duration) -> Option<Output> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the fdi binary runs");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return Some(child.wait_with_output().expect("output"));
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn fdi(args: &[&str]) -> Output {
    fdi_timed(args, LIMIT).unwrap_or_else(|| panic!("fdi {args:?} took longer than {LIMIT:?}"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A command that must exit 2 with every needle in its message (and write nothing to `out`).
fn refused(args: &[&str], needles: &[&str]) -> String {
    let o = fdi(args);
    let err = stderr(&o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "fdi {args:?}: want exit 2:\n{err}"
    );
    for n in needles {
        assert!(err.contains(n), "fdi {args:?}: stderr lacks `{n}`:\n{err}");
    }
    err
}

fn ok(args: &[&str]) -> Output {
    let o = fdi(args);
    assert!(
        o.status.success(),
        "fdi {args:?} failed ({:?}):\n{}",
        o.status.code(),
        stderr(&o)
    );
    o
}

/// A short, fast scenario (0.2 s at dt = 1e-4, no calibration) with `extra` TOML appended.
const BASE: &str = r#"
[run]
duration = 0.2
[fault]
onset = 0.12
[fault.R]
factor = 1.9
[fault.L0]
factor = 1.9
[tests]
reference_start = 0.04
reference_end = 0.08
horizon = 0.05
calibrate = false
[report]
estimate_window = 0.03
"#;

fn scenario(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, format!("{BASE}\n{extra}")).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The folder holds nothing but `keep` (no output, no staging folder).
fn nothing_left(dir: &Path, keep: &[&str]) {
    let left: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect();
    assert!(
        left.is_empty(),
        "left behind in {}: {left:?}",
        dir.display()
    );
}

// ------------------------------------------------------------------------------------------------
// Hangs and panics, budgets
// ------------------------------------------------------------------------------------------------

#[test]
fn extreme_plant_constants_are_refused_up_front_not_iterated_forever() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    for (text, key) in [
        (format!("{BASE}\n[plant.mlv]\nkz = 1e20\n"), "plant.mlv.kz"),
        (format!("{BASE}\n[plant.mlv]\nm = 1e-300\n"), "plant.mlv.m"),
        (format!("{BASE}\n[plant.mlv]\nki = 1e200\n"), "plant.mlv.ki"),
        (
            BASE.replace("[fault.R]\nfactor = 1.9", "[fault.R]\nfactor = 1e300"),
            "fault.R.factor",
        ),
    ] {
        let sc = d.path().join("s.toml");
        std::fs::write(&sc, text).unwrap();
        refused(&["run", s(&sc), "--out", s(&out), "--quiet"], &[key]);
        nothing_left(d.path(), &["s.toml"]);
    }
}

#[test]
fn budgets_refuse_with_the_estimate_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let sc = scenario(d.path(), "s.toml", "");
    let t0 = Instant::now();
    refused(
        &[
            "montecarlo",
            s(&sc),
            "--runs",
            "100000000",
            "--out",
            s(&out),
            "--quiet",
        ],
        &["--runs 100000000", "GiB", "memory", "--force"],
    );
    let values: Vec<String> = (0..1000)
        .map(|i| format!("{}", 1.0 + i as f64 * 1e-3))
        .collect();
    let sweep = format!(
        "[sweep]\nkey = \"fault.R.factor\"\nvalues = [{v}]\nkey2 = \"noise.std\"\nvalues2 = [{v}]\n",
        v = values.join(", ")
    );
    let sc2 = scenario(d.path(), "sweep.toml", &sweep);
    refused(
        &[
            "montecarlo",
            s(&sc2),
            "--runs",
            "10",
            "--out",
            s(&out),
            "--quiet",
        ],
        &["1000000 sweep point", "GiB", "--force"],
    );
    let long = d.path().join("long.toml");
    std::fs::write(&long, BASE.replace("duration = 0.2", "duration = 1e9")).unwrap();
    refused(
        &["run", s(&long), "--out", s(&out), "--quiet"],
        &["trajectory.csv", "GiB", "disk", "run.duration", "--force"],
    );
    assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
    nothing_left(d.path(), &["s.toml", "sweep.toml", "long.toml"]);
}

#[test]
fn derived_sample_counts_are_checked() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    for (from, to, key) in [
        // 1e300 s at dt = 1e-4 is 1e304 samples, beyond 2^64 (and 2^53).
        ("horizon = 0.05", "horizon = 1e300", "tests.horizon"),
        ("horizon = 0.05", "horizon = 1e-300", "tests.horizon"),
        (
            "estimate_window = 0.03",
            "estimate_window = 1e300",
            "report.estimate_window",
        ),
        (
            "reference_end = 0.08",
            "reference_end = 1e300",
            "tests.reference_end",
        ),
        // A window that rounds to no sample.
        (
            "reference_end = 0.08",
            "reference_end = 0.04000001",
            "tests.reference_end",
        ),
        ("onset = 0.12", "onset = 1e300", "fault.onset"),
        ("duration = 0.2", "duration = 1e300", "run.duration"),
    ] {
        let sc = d.path().join("s.toml");
        std::fs::write(&sc, BASE.replace(from, to)).unwrap();
        refused(&["run", s(&sc), "--out", s(&out), "--quiet"], &[key]);
    }
    nothing_left(d.path(), &["s.toml"]);
}

#[test]
fn discretize_beyond_f64_exits_2_saying_why() {
    // A pole at +1000 s⁻¹ at dt = 1 s: e^1000 overflows; no `null` is printed, the message says why.
    let err = refused(
        &["discretize", "--num", "1", "--den", "1,-1000", "--dt", "1"],
        &["--dt", "beyond the f64 range", "e^(p·dt)"],
    );
    assert!(!err.contains("null"), "{err}");
    // Order 9 at dt = 1e-40 (δ coefficients up to (1/dt)^9 = 1e360 without the exact Ω): finite.
    let o = ok(&[
        "discretize",
        "--num",
        "1",
        "--den",
        "1,1,1,1,1,1,1,1,1,1",
        "--dt",
        "1e-40",
    ]);
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(!out.contains("null"), "{out}");
}

// ------------------------------------------------------------------------------------------------
// Silent wrong results
// ------------------------------------------------------------------------------------------------

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn no_excitation_is_reported_and_isolates_nothing() {
    let d = tempfile::tempdir().unwrap();
    let good = d.path().join("good");
    let sc = scenario(d.path(), "s.toml", "");
    ok(&["run", s(&sc), "--out", s(&good), "--quiet"]);
    let v = summary(&good);
    assert_eq!(
        v["identifiability"]["identifiable"], true,
        "{}",
        v["identifiability"]
    );
    let kappa = v["identifiability"]["before"]["condition_number"]
        .as_f64()
        .unwrap();
    assert!((1.0..1e8).contains(&kappa), "{kappa}");

    // No excitation and no noise: the regressors stay exactly zero.
    let bad = d.path().join("bad");
    let sc = scenario(
        d.path(),
        "z.toml",
        "[excitation]\namplitude = 0.0\n[noise]\nstd = 0.0\n",
    );
    let o = ok(&["run", s(&sc), "--out", s(&bad), "--quiet"]);
    let err = stderr(&o);
    assert!(err.contains("warning: not identifiable"), "{err}");
    let v = summary(&bad);
    assert_eq!(v["identifiability"]["identifiable"], false);
    assert_eq!(v["isolated"], serde_json::json!([]));
    assert!(
        v["isolation_error"]
            .as_str()
            .unwrap()
            .contains("not identifiable"),
        "{}",
        v["isolation_error"]
    );
}

// ------------------------------------------------------------------------------------------------
// CSV input
// ------------------------------------------------------------------------------------------------

/// A config for `estimate` on short records at dt = 1e-3.
const EST: &str = r#"
[tests]
reference_start = 0.02
reference_end = 0.2
horizon = 0.05
[report]
estimate_window = 0.05
"#;

/// A valid record: t, u (a ±1 square wave), y (a first-order response), `n` rows at dt = 1e-3.
fn record(n: usize) -> String {
    let mut s = String::from("t,u,y\n");
    let mut y = 0.0f64;
    for k in 0..n {
        let u = if (k / 7) % 2 == 0 { 1.0 } else { -1.0 };
        s.push_str(&format!("{},{u},{y}\n", k as f64 * 1e-3));
        y = 0.9 * y + 0.1 * u + 1e-3 * ((k * 7919 % 13) as f64 - 6.0);
    }
    s
}

#[test]
fn csv_duplicates_and_huge_values_name_file_line_column() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(&cfg, EST).unwrap();
    let out = d.path().join("out");
    let dup = d.path().join("dup.csv");
    std::fs::write(&dup, record(300).replacen("t,u,y", "u,y,u", 1)).unwrap();
    refused(
        &[
            "estimate",
            "--data",
            s(&dup),
            "--input",
            "u",
            "--output",
            "y",
            "--dt",
            "1e-3",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--quiet",
        ],
        &["dup.csv", "`u` appears twice", "columns 1 and 3"],
    );
    let big = d.path().join("big.csv");
    let mut text = record(300);
    text = text.replacen("\n0.005,", "\n0.005,1e300,", 1);
    let text = text
        .replacen("1e300,1,", "1e300,", 1)
        .replacen("1e300,-1,", "1e300,", 1);
    std::fs::write(&big, text).unwrap();
    refused(
        &[
            "estimate",
            "--data",
            s(&big),
            "--input",
            "u",
            "--output",
            "y",
            "--time",
            "t",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--quiet",
        ],
        &["big.csv", "line 7", "column `u`", "1e300"],
    );
    // The time column is always required; the message does not suggest the flag already given.
    let gap = d.path().join("gap.csv");
    std::fs::write(&gap, record(300).replacen("\n0.005,", "\nNaN,", 1)).unwrap();
    let err = refused(
        &[
            "estimate",
            "--data",
            s(&gap),
            "--input",
            "u",
            "--output",
            "y",
            "--time",
            "t",
            "--nan",
            "skip",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--quiet",
        ],
        &["gap.csv", "line 7", "time column `t`"],
    );
    assert!(!err.contains("use `--nan skip`"), "{err}");
    let good = d.path().join("good.csv");
    std::fs::write(&good, record(300)).unwrap();
    let err = refused(
        &[
            "estimate",
            "--data",
            s(&good),
            "--input",
            "u",
            "--output",
            "y",
            "--dt",
            "1e308",
            "--config",
            s(&cfg),
            "--out",
            s(&out),
            "--quiet",
        ],
        &["--dt = 1e308"],
    );
    assert!(!err.contains("run.duration"), "{err}");
    nothing_left(
        d.path(),
        &["c.toml", "dup.csv", "big.csv", "gap.csv", "good.csv"],
    );
}

// ------------------------------------------------------------------------------------------------
// Outputs and inputs
// ------------------------------------------------------------------------------------------------

#[test]
fn an_output_folder_that_holds_an_input_or_is_a_file_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "s.toml", "");
    let (s0, s1) = (d.path().join("s0"), d.path().join("s1"));
    for (i, dir) in [&s0, &s1].into_iter().enumerate() {
        ok(&[
            "montecarlo",
            s(&sc),
            "--runs",
            "2",
            "--shard",
            &format!("{i}/2"),
            "--out",
            s(dir),
            "--quiet",
        ]);
    }
    let before = std::fs::read(s0.join("shard.json")).unwrap();
    refused(
        &["merge", s(&s0), s(&s1), "--out", s(&s0)],
        &["holds the input", "s0"],
    );
    assert_eq!(std::fs::read(s0.join("shard.json")).unwrap(), before);

    let rec = d.path().join("rec");
    std::fs::create_dir(&rec).unwrap();
    let data = rec.join("x.csv");
    std::fs::write(&data, record(300)).unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(&cfg, EST).unwrap();
    refused(
        &[
            "estimate",
            "--data",
            s(&data),
            "--input",
            "u",
            "--output",
            "y",
            "--time",
            "t",
            "--config",
            s(&cfg),
            "--out",
            s(&rec),
            "--quiet",
            "--force",
        ],
        &["holds the input", "x.csv"],
    );
    assert_eq!(std::fs::read_to_string(&data).unwrap(), record(300));

    let file = d.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    refused(
        &["run", s(&sc), "--out", s(&file), "--quiet"],
        &["is a file", "--out"],
    );
    refused(
        &[
            "run",
            s(&sc),
            "--out",
            &format!("{}/sub", s(&file)),
            "--quiet",
        ],
        &["--out"],
    );
}

#[test]
fn a_read_only_output_folder_is_refused_before_the_run() {
    use std::os::unix::fs::PermissionsExt;
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "s.toml", "");
    let ro = d.path().join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    if std::fs::write(ro.join("probe"), "x").is_ok() {
        // Root ignores permission bits (CI runs as root): nothing to test here.
        eprintln!("skipped: this user can write into a 0555 folder");
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
        return;
    }
    let out = ro.join("out");
    refused(
        &["run", s(&sc), "--out", s(&out), "--quiet"],
        &["cannot write", "--out"],
    );
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn stale_staging_folders_of_dead_processes_are_swept() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "s.toml", "");
    // A process that has exited: its pid is not alive.
    let mut c = Command::new("true").spawn().unwrap();
    let dead = c.id();
    c.wait().unwrap();
    let stale = d.path().join(format!(".out.tmp-{dead}"));
    std::fs::create_dir(&stale).unwrap();
    std::fs::write(stale.join("trajectory.csv"), "k,t\n").unwrap();
    // A staging folder of a live process (this test) is left alone.
    let live = d.path().join(format!(".out.tmp-{}", std::process::id()));
    std::fs::create_dir(&live).unwrap();
    let out = d.path().join("out");
    ok(&["run", s(&sc), "--out", s(&out), "--quiet"]);
    assert!(!stale.exists(), "stale staging folder kept");
    assert!(live.exists(), "a live process's staging folder was removed");
    std::fs::remove_dir(&live).unwrap();
    nothing_left(d.path(), &["s.toml", "out"]);
}

// ------------------------------------------------------------------------------------------------
// Exit codes and messages
// ------------------------------------------------------------------------------------------------

#[test]
fn input_caused_failures_exit_2_and_blame_the_right_key() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let run = |name: &str, text: &str, needles: &[&str]| -> String {
        let sc = d.path().join(name);
        std::fs::write(&sc, text).unwrap();
        refused(&["run", s(&sc), "--out", s(&out), "--quiet"], needles)
    };
    // An unstable loop: the keys, and no option that no scenario accepts.
    let err = run(
        "u.toml",
        &format!("{BASE}\n[plant.mlv.controller]\nkp = 0.0\n"),
        &["plant.mlv.controller", "unstable"],
    );
    assert!(!err.contains("allow_unstable"), "{err}");
    // A reference window longer than the run.
    run(
        "r.toml",
        &BASE.replace("reference_end = 0.08", "reference_end = 5.0"),
        &["tests.reference_end", "run.duration"],
    );
    // P(0) out of range names its key and says what is wrong.
    let err = run(
        "p.toml",
        &format!("{BASE}\n[structure.paper2]\np0 = 1e300\n"),
        &["structure.paper2.p0", "P(0)"],
    );
    assert!(!err.contains("found NaN"), "{err}");
    let err = run(
        "y.toml",
        &format!("{BASE}\n[structure.paper2]\ny_scale = 1e300\n"),
        &["structure.paper2.y_scale", "P(0)"],
    );
    assert!(!err.contains("positive definite"), "{err}");
    // A tiny alpha inside (0, 1) runs or blames alpha, never a `probability` of 1.
    let sc = d.path().join("a.toml");
    std::fs::write(&sc, format!("{BASE}\n[tests.chi2]\nalpha = 1e-20\n")).unwrap();
    let o = fdi(&["run", s(&sc), "--out", s(&out), "--quiet"]);
    match o.status.code() {
        Some(0) => {}
        Some(2) => assert!(stderr(&o).contains("tests.chi2.alpha"), "{}", stderr(&o)),
        c => panic!("alpha = 1e-20: exit {c:?}:\n{}", stderr(&o)),
    }
    // A key under a header with a trailing comment: the path has no comment in it.
    let err = run(
        "c.toml",
        &format!("{BASE}\n[plant.mlv]   # the paper's constants (section 4)\nki = \"x\"\n"),
        &["plant.mlv.ki"],
    );
    assert!(!err.contains("section 4"), "{err}");
    // A huge string value is cut in the message.
    let huge = "q".repeat(1 << 20);
    let err = run(
        "h.toml",
        &format!("{BASE}\n[plant]\nkind = \"{huge}\"\n"),
        &["plant.kind", "bytes)"],
    );
    assert!(err.len() < 4000, "{} bytes of stderr", err.len());
}

// ------------------------------------------------------------------------------------------------
// Fuzzer 1: every key of every registered plug-in, and the command-line flags
// ------------------------------------------------------------------------------------------------

fn leaves(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => leaves(&key, t, out),
            v => out.push((key, v.clone())),
        }
    }
}

/// A fuzz target: a base document that selects the plug-in (kind, enabled test) and one key in it.
#[derive(Clone, Debug)]
struct Target {
    base: toml::Table,
    key: String,
}

fn set(doc: &mut toml::Table, key: &str, v: toml::Value) {
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = doc;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .expect("a table on the way");
    }
    t.insert(parts[parts.len() - 1].to_string(), v);
}

fn base_doc() -> toml::Table {
    toml::from_str(BASE).unwrap()
}

/// Every key the registry knows: the default scenario's (`fdi scenario --print-default`) and every
/// plug-in's table at its defaults (`fdi plugins --json`), each in a base that selects the plug-in.
fn targets(dir: &Path) -> Vec<Target> {
    let mut out = Vec::new();
    let default = String::from_utf8(ok(&["scenario", "--print-default"]).stdout).unwrap();
    let default: toml::Table = toml::from_str(&default).unwrap();
    let mut keys = Vec::new();
    for (sec, v) in &default {
        // Plug-in tables are walked below, each with its plug-in selected.
        if let toml::Value::Table(t) = v {
            let mut own = toml::Table::new();
            for (k, x) in t {
                if !(x.is_table()
                    && ["plant", "structure", "estimator", "tests"].contains(&sec.as_str()))
                {
                    own.insert(k.clone(), x.clone());
                }
            }
            leaves(sec, &own, &mut keys);
        }
    }
    for (k, _) in keys {
        out.push(Target {
            base: base_doc(),
            key: k,
        });
    }
    let infos: serde_json::Value =
        serde_json::from_slice(&ok(&["plugins", "--json"]).stdout).unwrap();
    for info in infos.as_array().unwrap() {
        let kind = info["kind"].as_str().unwrap();
        let name = info["name"].as_str().unwrap();
        let defaults: toml::Table =
            toml::Table::try_from(info["defaults"].clone()).unwrap_or_default();
        let section = if kind == "test" { "tests" } else { kind };
        // Candidate bases: the plug-in selected on the default plant, then on every other plant.
        let plants: Vec<String> = infos
            .as_array()
            .unwrap()
            .iter()
            .filter(|i| i["kind"] == "plant")
            .map(|i| i["name"].as_str().unwrap().to_string())
            .collect();
        let mut chosen = None;
        for plant in std::iter::once("mlv".to_string()).chain(plants) {
            let mut b = base_doc();
            if plant != "mlv" {
                // BASE's fault events are the MLV's parameters: a fault-free run elsewhere.
                if let Some(toml::Value::Table(f)) = b.get_mut("fault") {
                    f.retain(|_, v| !v.is_table());
                }
            }
            set(&mut b, "plant.kind", toml::Value::String(plant.clone()));
            match kind {
                "plant" => set(&mut b, "plant.kind", toml::Value::String(name.into())),
                "test" => set(
                    &mut b,
                    "tests.enabled",
                    toml::Value::Array(vec![toml::Value::String(name.into())]),
                ),
                _ => set(
                    &mut b,
                    &format!("{section}.kind"),
                    toml::Value::String(name.into()),
                ),
            }
            let p = dir.join("probe.toml");
            std::fs::write(&p, toml::to_string(&b).unwrap()).unwrap();
            let o = fdi(&[
                "run",
                s(&p),
                "--out",
                s(&dir.join("probe-out")),
                "--quiet",
                "--force",
            ]);
            if o.status.success() {
                chosen = Some(b);
                break;
            }
        }
        let base =
            chosen.unwrap_or_else(|| panic!("no plant runs the {kind} `{name}` at its defaults"));
        let mut ks = Vec::new();
        leaves(&format!("{section}.{name}"), &defaults, &mut ks);
        for (k, _) in ks {
            out.push(Target {
                base: base.clone(),
                key: k,
            });
        }
    }
    out
}

fn hostile_value() -> impl Strategy<Value = toml::Value> {
    use toml::Value as V;
    prop_oneof![
        Just(V::Float(0.0)),
        Just(V::Float(-1.0)),
        Just(V::Float(5e-324)),
        Just(V::Float(1e-308)),
        Just(V::Float(1e308)),
        Just(V::Float(-1e308)),
        Just(V::Float(f64::NAN)),
        Just(V::Float(f64::INFINITY)),
        Just(V::Float(f64::NEG_INFINITY)),
        Just(V::Integer(0)),
        Just(V::Integer(-1)),
        Just(V::Integer(i64::MAX)),
        Just(V::Integer(i64::MIN)),
        Just(V::String("x".into())),
        Just(V::String("".into())),
        Just(V::String("h".repeat(100_000))),
        Just(V::Boolean(true)),
        Just(V::Array(vec![V::Float(1.0)])),
        Just(V::Table(toml::Table::new())),
        (-30i32..30).prop_map(|e| V::Float(10f64.powi(e))),
    ]
}

/// The last two key segments (`kz`, `mlv.kz`) and every ancestor table path of two or more
/// segments: an exit-2 message must name the key or a table that holds it.
fn named(err: &str, key: &str) -> bool {
    let parts: Vec<&str> = key.split('.').collect();
    (2..=parts.len()).any(|n| err.contains(&parts[..n].join(".")))
}

/// One case: exit 0 with a parseable summary whose estimates are finite where identifiable, or
/// exit 2 naming the key and nothing left behind; never a panic or a timeout.
fn check_case(dir: &Path, doc: &toml::Table, key: &str) -> Result<(), TestCaseError> {
    let _ = std::fs::remove_dir_all(dir.join("out"));
    let p = dir.join("case.toml");
    std::fs::write(&p, toml::to_string(doc).unwrap()).unwrap();
    let out = dir.join("out");
    let o = fdi_timed(&["run", s(&p), "--out", s(&out), "--quiet"], LIMIT)
        .ok_or_else(|| TestCaseError::fail(format!("{key}: timeout")))?;
    let err = stderr(&o);
    match o.status.code() {
        Some(0) => {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                    .map_err(|e| TestCaseError::fail(format!("{key}: summary.json: {e}")))?;
            if v["identifiability"]["identifiable"] == true {
                for (n, x) in v["model"]["after"].as_object().into_iter().flatten() {
                    prop_assert!(x.is_f64(), "{key}: exit 0 with model.after.{n} = {x}");
                }
            }
        }
        Some(2) => {
            prop_assert!(named(&err, key), "{key}: exit 2 without naming it:\n{err}");
            prop_assert!(!out.exists(), "{key}: output left after a refusal");
        }
        c => prop_assert!(false, "{key}: exit {c:?}:\n{err}"),
    }
    let stale: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    prop_assert!(stale.is_empty(), "{key}: staging folder left");
    Ok(())
}

#[test]
fn fuzz_every_plugin_key_with_hostile_values() {
    let d = tempfile::tempdir().unwrap();
    let all = targets(d.path());
    assert!(all.len() > 50, "only {} keys found", all.len());
    let n = all.len();
    let cfg = fuzz_config(96);
    proptest!(cfg, |(i in 0..n, v in hostile_value())| {
        let t = &all[i];
        let mut doc = t.base.clone();
        set(&mut doc, &t.key, v);
        check_case(d.path(), &doc, &t.key)?;
    });
}

/// Flags with the values that may go wrong, and what an exit-2 message must name.
fn flag_case() -> impl Strategy<Value = (Vec<String>, String)> {
    let hostile = prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("5e-324".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("".to_string()),
        Just("x".to_string()),
        Just("18446744073709551616".to_string()),
        Just("18446744073709551615".to_string()),
        Just("9".repeat(400)),
        Just("1/0".to_string()),
        Just("3/2".to_string()),
    ];
    let flags = prop_oneof![
        Just(("run", "--out")),
        Just(("montecarlo", "--runs")),
        Just(("montecarlo", "--seed")),
        Just(("montecarlo", "--threads")),
        Just(("montecarlo", "--shard")),
        Just(("reproduce", "--duration")),
        Just(("estimate", "--dt")),
        Just(("discretize", "--dt")),
        Just(("discretize", "--num")),
        Just(("discretize", "--den")),
    ];
    (flags, hostile).prop_map(|((cmd, flag), v)| {
        let v2 = v.clone();
        let strs = |a: &[&str]| a.iter().map(|x| x.to_string()).collect::<Vec<String>>();
        let mut args = match cmd {
            "run" => strs(&["run", "@S", "--quiet", "--out"]),
            "montecarlo" if flag == "--runs" => {
                strs(&["montecarlo", "@S", "--out", "@O", "--quiet"])
            }
            "montecarlo" => strs(&["montecarlo", "@S", "--out", "@O", "--quiet", "--runs", "2"]),
            "reproduce" => strs(&["reproduce", "--out", "@O", "--quiet"]),
            "estimate" => strs(&[
                "estimate", "--data", "@D", "--input", "u", "--output", "y", "--config", "@C",
                "--out", "@O", "--quiet",
            ]),
            _ => strs(&["discretize"]),
        };
        if cmd == "discretize" {
            for (f, d) in [("--num", "1"), ("--den", "1,3,2"), ("--dt", "0.01")] {
                args.push(f.into());
                args.push(if f == flag { v2.clone() } else { d.into() });
            }
        } else if cmd == "run" {
            // Inside the test's folder, whatever the value.
            args.push(format!("@O{v}"));
        } else {
            args.push(flag.into());
            args.push(v);
        }
        (args, flag.to_string())
    })
}

#[test]
fn fuzz_command_line_flags() {
    let d = tempfile::tempdir().unwrap();
    let sc = scenario(d.path(), "s.toml", "");
    let data = d.path().join("x.csv");
    std::fs::write(&data, record(300)).unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(&cfg, EST).unwrap();
    let out = d.path().join("out");
    let conf = fuzz_config(40);
    proptest!(conf, |((args, flag) in flag_case())| {
        let _ = std::fs::remove_dir_all(&out);
        let args: Vec<String> = args
            .into_iter()
            .map(|a| match a.as_str() {
                "@S" => s(&sc).to_string(),
                "@O" => s(&out).to_string(),
                "@D" => s(&data).to_string(),
                "@C" => s(&cfg).to_string(),
                x if x.starts_with("@O") => format!("{}/{}", s(&out), &x[2..]),
                _ => a,
            })
            .collect();
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = fdi_timed(&argv, LIMIT)
            .ok_or_else(|| TestCaseError::fail(format!("{argv:?}: timeout")))?;
        let err = stderr(&o);
        match o.status.code() {
            Some(0) => {}
            Some(2) => {
                let key = match flag.as_str() {
                    "--duration" => "run.duration",
                    _ => flag.as_str(),
                };
                prop_assert!(
                    err.contains(flag.as_str()) || err.contains(key) || err.contains(&flag[2..]),
                    "{argv:?}: exit 2 without naming {flag}:\n{err}"
                );
                prop_assert!(!out.exists(), "{argv:?}: output left after a refusal");
            }
            c => prop_assert!(false, "{argv:?}: exit {c:?}:\n{err}"),
        }
    });
}

// ------------------------------------------------------------------------------------------------
// Fuzzer 2: mutated CSV records
// ------------------------------------------------------------------------------------------------

#[derive(Clone, Debug)]
enum Mutation {
    Truncate(usize),
    Byte(usize, u8),
    Bom,
    Crlf,
    Separator(char),
    DuplicateHeader,
    NonUniformTime(usize),
    DropCell(usize),
    Huge(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0usize..20_000).prop_map(Mutation::Truncate),
        (0usize..20_000, any::<u8>()).prop_map(|(i, b)| Mutation::Byte(i, b)),
        Just(Mutation::Bom),
        Just(Mutation::Crlf),
        prop_oneof![Just(';'), Just('\t'), Just(' '), Just('|')].prop_map(Mutation::Separator),
        Just(Mutation::DuplicateHeader),
        (1usize..300).prop_map(Mutation::NonUniformTime),
        (1usize..300).prop_map(Mutation::DropCell),
        (1usize..300).prop_map(Mutation::Huge),
    ]
}

fn apply(text: &str, m: &[Mutation]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for m in m {
        let lines = |b: &[u8]| -> Vec<String> {
            String::from_utf8_lossy(b)
                .lines()
                .map(String::from)
                .collect()
        };
        match m {
            Mutation::Truncate(i) => b.truncate(*i % (b.len() + 1)),
            Mutation::Byte(i, x) => {
                if !b.is_empty() {
                    let n = b.len();
                    b[*i % n] = *x;
                }
            }
            Mutation::Bom => b.splice(0..0, [0xEF, 0xBB, 0xBF]).for_each(drop),
            Mutation::Crlf => {
                b = String::from_utf8_lossy(&b)
                    .replace('\n', "\r\n")
                    .into_bytes()
            }
            Mutation::Separator(c) => {
                b = String::from_utf8_lossy(&b)
                    .replace(',', &c.to_string())
                    .into_bytes()
            }
            Mutation::DuplicateHeader => {
                let mut l = lines(&b);
                if let Some(h) = l.first_mut() {
                    *h = h.replacen('t', "y", 1);
                }
                b = (l.join("\n") + "\n").into_bytes();
            }
            Mutation::NonUniformTime(i) | Mutation::DropCell(i) | Mutation::Huge(i) => {
                let mut l = lines(&b);
                if l.len() > 1 {
                    let j = 1 + i % (l.len() - 1);
                    let cells: Vec<String> = l[j].split(',').map(String::from).collect();
                    l[j] = match m {
                        Mutation::NonUniformTime(_) => {
                            let t: f64 = cells[0].parse().unwrap_or(0.0);
                            std::iter::once(format!("{}", t + 3e-4))
                                .chain(cells[1..].iter().cloned())
                                .collect::<Vec<_>>()
                                .join(",")
                        }
                        Mutation::DropCell(_) => cells[..cells.len().saturating_sub(1)].join(","),
                        _ => std::iter::once(cells[0].clone())
                            .chain(std::iter::once("-1e300".to_string()))
                            .chain(cells.iter().skip(2).cloned())
                            .collect::<Vec<_>>()
                            .join(","),
                    };
                }
                b = (l.join("\n") + "\n").into_bytes();
            }
        }
    }
    b
}

#[test]
fn fuzz_mutated_csv_records() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(&cfg, EST).unwrap();
    let valid = record(300);
    let out = d.path().join("out");
    let data = d.path().join("x.csv");
    let conf = fuzz_config(48);
    proptest!(conf, |(ms in proptest::collection::vec(mutation(), 1..4), time in any::<bool>())| {
        let _ = std::fs::remove_dir_all(&out);
        std::fs::write(&data, apply(&valid, &ms)).unwrap();
        let mut args = vec!["estimate", "--data", s(&data), "--input", "u", "--output", "y",
                            "--config", s(&cfg), "--out", s(&out), "--quiet"];
        if time {
            args.extend(["--time", "t"]);
        } else {
            args.extend(["--dt", "1e-3"]);
        }
        let o = fdi_timed(&args, LIMIT).ok_or_else(|| TestCaseError::fail(format!("{ms:?}: timeout")))?;
        let err = stderr(&o);
        match o.status.code() {
            Some(0) => prop_assert!(out.join("summary.json").exists()),
            Some(2) => {
                prop_assert!(err.contains("x.csv") || err.contains("--dt") || err.contains("--time"),
                             "{ms:?}: exit 2 without naming the file:\n{err}");
                prop_assert!(!out.exists(), "{ms:?}: output left after a refusal");
            }
            c => prop_assert!(false, "{ms:?}: exit {c:?}:\n{err}"),
        }
    });
}

// ------------------------------------------------------------------------------------------------
// Signals
// ------------------------------------------------------------------------------------------------

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn staging(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .map(|e| e.path())
        .collect()
}

/// Starts `args`, waits until `ready` holds (or `wait` passed), sends `sig`, and checks exit 130
/// with no staging folder and no output left.
fn interrupt(
    dir: &Path,
    args: &[&str],
    sig: nix::sys::signal::Signal,
    ready: &dyn Fn() -> bool,
    wait: Duration,
) {
    let mut child = spawn(args);
    let t0 = Instant::now();
    while !ready() && t0.elapsed() < wait {
        if let Some(st) = child.try_wait().unwrap() {
            panic!("{args:?} ended ({st}) before the signal; make the case longer");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, sig).unwrap();
    let t1 = Instant::now();
    let st = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        assert!(t1.elapsed() < LIMIT, "{args:?}: still running after {sig}");
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(st.code(), Some(130), "{args:?} after {sig}: {st}\n{err}");
    assert!(
        staging(dir).is_empty(),
        "{args:?} after {sig}: {:?}",
        staging(dir)
    );
    assert!(
        !dir.join("out").exists(),
        "{args:?} after {sig}: output placed"
    );
}

#[test]
fn sigint_and_sigterm_remove_the_staging_folder_and_exit_130() {
    use nix::sys::signal::Signal::{SIGINT, SIGTERM};
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().to_path_buf();
    let out = dir.join("out");
    // A run long enough to be interrupted while it writes its trajectory (3 s at dt = 1e-4).
    let long = dir.join("long.toml");
    std::fs::write(
        &long,
        BASE.replace("duration = 0.2", "duration = 30.0")
            .replace("onset = 0.12", "onset = 15.0"),
    )
    .unwrap();
    let has_staging = || !staging(&dir).is_empty();
    for sig in [SIGINT, SIGTERM] {
        interrupt(
            &dir,
            &["run", s(&long), "--out", s(&out), "--quiet"],
            sig,
            &has_staging,
            LIMIT,
        );
    }
    // estimate on a long record.
    let data = dir.join("x.csv");
    std::fs::write(&data, record(400_000)).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, EST).unwrap();
    for sig in [SIGINT, SIGTERM] {
        interrupt(
            &dir,
            &[
                "estimate",
                "--data",
                s(&data),
                "--input",
                "u",
                "--output",
                "y",
                "--dt",
                "1e-3",
                "--config",
                s(&cfg),
                "--out",
                s(&out),
                "--quiet",
            ],
            sig,
            &has_staging,
            LIMIT,
        );
    }
    // montecarlo: interrupted while it simulates (no staging folder exists yet).
    let sc = scenario(&dir, "s.toml", "");
    for sig in [SIGINT, SIGTERM] {
        interrupt(
            &dir,
            &[
                "montecarlo",
                s(&sc),
                "--runs",
                "100000",
                "--out",
                s(&out),
                "--quiet",
            ],
            sig,
            &|| false,
            Duration::from_millis(500),
        );
    }
    // The next run into the same folder succeeds.
    ok(&["run", s(&sc), "--out", s(&out), "--quiet"]);
    assert!(out.join("summary.json").exists());
}
