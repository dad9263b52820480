//! Residual diagnostics end to end: `fdi run` on the MLV with AR(1) ρ = 0.9 measurement noise warns
//! that the residual is not white, writes the `residual_diagnostics` block and the figure, and with
//! `[tests.whiten]` diagnoses the whitened residual too.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn run(dir: &Path, name: &str, extra: &str) -> (Value, String) {
    let sc = dir.join(format!("{name}.toml"));
    std::fs::write(
        &sc,
        format!(
            "[run]\nduration = 1.5\n[fault]\nonset = 1.4\n[fault.R]\nfactor = 1.9\n[tests]\ncalibrate = false\n[noise]\nstd = 2e-6\nar = 0.9\n{extra}"
        ),
    )
    .unwrap();
    let out = dir.join(name);
    let o = Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(&sc)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    assert!(out.join("residual_acf.png").exists());
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["schema_version"], fdi::report::RUN_SCHEMA_VERSION);
    (s["residual_diagnostics"].clone(), stderr)
}

#[test]
fn coloured_noise_is_flagged_and_whitening_is_diagnosed() {
    let d = tempfile::tempdir().unwrap();
    let (raw, stderr) = run(d.path(), "raw", "");
    // the fault-free monitored part: [reference_end, fault) = [1.0, 1.4) s
    assert_eq!(raw["from_s"], 1.0);
    assert_eq!(raw["samples"], 4000);
    assert_eq!(raw["raw"]["white"], false, "{raw}");
    assert!(raw["whitened"].is_null());
    assert!(
        stderr.contains("warning: residual diagnostics") && stderr.contains("not white"),
        "{stderr}"
    );
    assert!(stderr.contains("[tests.whiten]"), "{stderr}");
    let (w, _) = run(d.path(), "whitened", "[tests.whiten]\nmax_order = 10\n");
    let order = w["whitening"]["order"].as_u64().unwrap();
    assert!(order >= 1, "{w}");
    assert_eq!(w["whitened"]["fitted_params"].as_u64(), Some(order));
    assert_eq!(w["whitened"]["ljung_box"]["dof"], 10);
    // the raw block is the same with and without whitening (the estimator does not change)
    assert_eq!(w["raw"], raw["raw"]);
    // whitening removes most of the lag-1 correlation
    let r1 = |v: &Value| v["acf"]["values"][1].as_f64().unwrap();
    assert!(r1(&w["whitened"]).abs() < 0.5 * r1(&w["raw"]).abs(), "{w}");
}
