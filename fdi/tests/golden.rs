//! `fdi reproduce` against the golden files of `tests/golden/` (fdi's own output before the plug-in
//! redesign — a regression guard, not a reference): every scalar of the old `summary.json` (the
//! scenario echo excepted) at the same key path, bit for bit, and a byte-identical `trajectory.csv`.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use sha2::{Digest, Sha256};

fn leaves(v: &Value, path: String, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                leaves(x, p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                leaves(x, format!("{path}[{i}]"), out);
            }
        }
        x => out.push((path, x.clone())),
    }
}

fn at<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    let mut cur = v;
    for part in path.split('.') {
        let (key, idx) = match part.find('[') {
            Some(i) => (
                &part[..i],
                Some(part[i + 1..part.len() - 1].parse::<usize>().ok()?),
            ),
            None => (part, None),
        };
        cur = cur.get(key)?;
        if let Some(i) = idx {
            cur = cur.get(i)?;
        }
    }
    Some(cur)
}

#[test]
fn reproduce_equals_the_golden_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let st = Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(["reproduce", "--seed", "1", "--quiet", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let golden_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let golden: Value = serde_json::from_str(
        &std::fs::read_to_string(golden_dir.join("reproduce-seed1-summary.json")).unwrap(),
    )
    .unwrap();
    let now: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let mut old = Vec::new();
    leaves(&golden, String::new(), &mut old);
    let mut checked = 0;
    for (path, want) in old.iter().filter(|(p, _)| !p.starts_with("scenario")) {
        let got = at(&now, path).unwrap_or_else(|| panic!("{path} is missing from summary.json"));
        match (want, got) {
            (Value::Number(a), Value::Number(b)) => {
                let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
                assert_eq!(a.to_bits(), b.to_bits(), "{path}: {a} then, {b} now");
            }
            (a, b) => assert_eq!(a, b, "{path}"),
        }
        checked += 1;
    }
    assert!(checked > 80, "only {checked} fields compared");
    same_sha(
        &golden_dir.join("reproduce-seed1-trajectory.sha256"),
        &out.join("trajectory.csv"),
        "trajectory.csv differs",
    );
}

/// The file `path` has the SHA-256 that the golden file `sha` starts with.
fn same_sha(sha: &Path, path: &Path, what: &str) {
    let want = std::fs::read_to_string(sha).unwrap();
    let got = format!("{:x}", Sha256::digest(std::fs::read(path).unwrap()));
    assert_eq!(want.split_whitespace().next().unwrap(), got, "{what}");
}

/// `fdi montecarlo` of the default scenario, and of the same with both faults weakened to 1.03
/// (the largest score of a fault run then falls anywhere in its detection horizon), 10 + 10 runs and
/// the calibration runs each, against the SHA-256 of the `runs.csv` written at 135e161 — before the
/// fault runs' tests stopped at the end of the detection horizon (`Observer::decisions_until`), the
/// plants skipped their fault schedule between events and the window tests standardised in
/// lock-step: both engines, byte-identical.
#[test]
fn montecarlo_runs_equal_the_golden_study_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(["scenario", "--print-default"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let weak = text.replace("\nfactor = 1.9\n", "\nfactor = 1.03\n");
    assert_eq!(weak.matches("factor = 1.03").count(), 2);
    let golden_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    for (name, text) in [("default", &text), ("weak", &weak)] {
        check_study(dir.path(), name, text, &golden_dir);
    }
}

/// Both engines' `runs.csv` of the study `text` against `montecarlo-<name>-runs10.sha256`.
fn check_study(dir: &Path, name: &str, text: &str, golden_dir: &Path) {
    let scenario = dir.join(format!("{name}.toml"));
    std::fs::write(&scenario, text).unwrap();
    let file = golden_dir.join(format!("montecarlo-{name}-runs10.sha256"));
    for engine in ["scalar", "lanes"] {
        let out = dir.join(format!("{name}-{engine}"));
        let st = Command::new(env!("CARGO_BIN_EXE_fdi"))
            .arg("montecarlo")
            .arg(&scenario)
            .args([
                "--runs",
                "10",
                "--threads",
                "2",
                "--quiet",
                "--engine",
                engine,
            ])
            .arg("--out")
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success(), "{name}, {engine}");
        same_sha(
            &file,
            &out.join("runs.csv"),
            &format!("runs.csv of the {engine} engine differs from the golden study `{name}`"),
        );
    }
}
