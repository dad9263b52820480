//! The lanes engine against the scalar engine (issue 13): byte-identical `runs.csv` and
//! `summary.json` (but for its `engine` record) over 70 runs (not a multiple of the lane width)
//! with parameter and sensor faults, missing samples and calibration — the plants in lock-step too
//! (with every noise option, the paper and linearised variants); a configuration without a
//! lock-step form runs scalar with the same files. (A lane whose estimator guard fires hands its
//! group back to the scalar engine: fdi-estimators' `tests/lanes.rs` checks the guard names the
//! lane and sample; the scalar rerun then reports exactly what the scalar engine reports.)

use std::path::Path;

use fdi::experiment::{Experiment, Overrides};
use fdi::montecarlo::{self, Engine, StudyOptions};
use fdi::progress::Progress;
use fdi::scenario::Scenario;

const BASE: &str = r#"
[run]
duration = 1.5
seed = 7

[fault]
onset = 1.2

[fault.R]
factor = 1.9

[fault.L0]
factor = 1.9

[fault.sensor_bias]
value = 2e-6
onset = 1.25

[fault.sensor_dropout]
onset = 1.1
shape = "intermittent"
on = 0.002
off = 0.011

[tests]
enabled = ["chi2", "fisher", "student", "cusum", "param_change"]
calibrate = true
calibration_runs = 4
"#;

fn study(
    dir: &Path,
    text: &str,
    runs: u64,
    engine: Engine,
    threads: usize,
) -> Result<(montecarlo::Study, Vec<u8>, serde_json::Value), String> {
    let reg = fdi::plugins::builtin();
    let path = dir.join(format!("{engine:?}-{threads}.toml"));
    std::fs::write(&path, text).unwrap();
    let mut sc = Scenario::load(&path).unwrap();
    montecarlo::study_defaults(&mut sc);
    let exp = Experiment::resolve(&reg, &sc, Overrides::default()).unwrap();
    let opts = StudyOptions {
        runs,
        threads: Some(threads),
        shard: (0, 1),
        progress: Progress::new(true),
        engine,
    };
    let st = montecarlo::simulate(&reg, &exp, &opts).map_err(|e| e.to_string())?;
    let out = dir.join(format!("out-{engine:?}-{threads}"));
    montecarlo::write(&st, &out, false).unwrap();
    let csv = std::fs::read(out.join("runs.csv")).unwrap();
    let mut summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let engine_record = summary.as_object_mut().unwrap().remove("engine").unwrap();
    assert_eq!(
        engine_record["name"],
        serde_json::json!(match engine {
            Engine::Scalar => "scalar",
            Engine::Lanes => "lanes",
        })
    );
    Ok((st, csv, summary))
}

fn same_files(text: &str, runs: u64, expect_lock_step: bool) {
    same_files_plants(text, runs, expect_lock_step, expect_lock_step)
}

/// [`same_files`], saying also whether the groups' plants step in lock-step (`SimSource::into_lanes`).
fn same_files_plants(text: &str, runs: u64, expect_lock_step: bool, expect_plants: bool) {
    let d = tempfile::tempdir().unwrap();
    let (s, csv_s, sum_s) = study(d.path(), text, runs, Engine::Scalar, 1).unwrap();
    assert_eq!(s.lane_groups, [0, 0, 0]);
    for threads in [1, 2] {
        let (l, csv_l, sum_l) = study(d.path(), text, runs, Engine::Lanes, threads).unwrap();
        assert!(csv_s == csv_l, "runs.csv differs ({threads} threads)");
        assert_eq!(sum_s, sum_l, "summary.json differs ({threads} threads)");
        // Fault runs and null runs are grouped apart (each kind's runs in groups of WIDTH).
        let groups = 2 * runs.div_ceil(fdi::lanes::WIDTH as u64);
        let plants = if expect_plants { groups } else { 0 };
        if expect_lock_step {
            assert_eq!(
                l.lane_groups,
                [groups, 0, plants],
                "every group in lock-step"
            );
        } else {
            assert_eq!(l.lane_groups, [0, groups, 0], "every group scalar");
        }
    }
    let text = String::from_utf8(csv_s).unwrap();
    assert_eq!(text.lines().count() as u64, 2 * runs + 1);
}

#[test]
fn lanes_equal_scalar_with_faults_dropouts_and_calibration() {
    // 35 runs per kind: 70 runs, 17 groups of 4 and one of 2
    same_files(BASE, 35, true);
}

/// The plants in lock-step too, with every noise option of the measurement path (coloured noise,
/// ADC, variance drift) and the linearised variant, against their own loops run one by one; the
/// nonlinear variant has no lock-step plant (its runs' sources step one by one) and the same files.
#[test]
fn plants_in_lock_step_with_noise_options_and_variants() {
    let noise = "[noise]\nstd = 1e-6\nar = [0.8]\nma = [0.2]\nadc_bits = 12\nadc_range = [-2e-4, 2e-4]\n\n[noise.variance_drift]\nshape = \"sine\"\namount = 0.3\nperiod = 0.4\n";
    let lin = "[plant.mlv]\nvariant = \"linearised\"\n";
    same_files_plants(&format!("{BASE}\n{noise}\n{lin}"), 9, true, true);
    let nl = "[plant.mlv]\nvariant = \"nonlinear\"\n";
    same_files_plants(&format!("{BASE}\n{nl}"), 5, true, false);
}

/// A group's lanes share one excitation value per sample where their excitations give the same
/// signal (`Excitation::same_signal`: the PRBS of the other tests, a sine) and keep their own
/// where they do not (a noise excitation, seeded per run).
#[test]
fn shared_and_per_run_excitations_in_lock_step() {
    let sine = "[excitation]\nkind = \"sine\"\namplitude = 0.7\nfrequency = 37.0\n";
    same_files(&format!("{BASE}\n{sine}"), 5, true);
    let noise = "[excitation]\nkind = \"noise\"\namplitude = 0.5\n";
    same_files(&format!("{BASE}\n{noise}"), 5, true);
}

#[test]
fn shift_form_with_offset_runs_in_lock_step_too() {
    let text =
        format!("{BASE}\n[structure.paper2]\noffset = true\n\n[estimator]\nform = \"shift\"\n");
    same_files(&text, 9, true);
}

#[test]
fn configurations_without_a_lock_step_form_run_scalar_with_the_same_files() {
    // the U-D estimator has no lane kernel
    same_files(&format!("{BASE}\n[estimator]\nkind = \"ud\"\n"), 6, false);
    // nor f32 (not grouped yet)
    same_files(
        &format!("{BASE}\n[estimator]\nscalar = \"f32\"\n"),
        6,
        false,
    );
}

/// `fdi montecarlo --bench-engines` runs both engines on the same study, says their rows are
/// identical and writes nothing.
#[test]
fn bench_engines_prints_both_rates_and_checks_the_rows() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.toml");
    std::fs::write(&path, BASE).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args([
            "montecarlo",
            "--runs",
            "5",
            "--threads",
            "1",
            "--quiet",
            "--bench-engines",
        ])
        .arg(&path)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("10 runs (fault and fault-free) per repeat"),
        "{text}"
    );
    assert!(text.contains("scalar engine:"), "{text}");
    assert!(text.contains("lanes engine, 4 lanes:"), "{text}");
    assert!(
        text.contains("rows identical in every repeat: yes"),
        "{text}"
    );
    // nothing written
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}
