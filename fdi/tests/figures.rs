//! The study figures and the figure formats (issue 15): every figure command writes valid SVG with
//! `--format svg` and PNG otherwise; the power curve is the summary's detection rates with their
//! Clopper–Pearson intervals; the calibration check warns when the calibration runs cannot resolve
//! the target. Studies here are tiny (few runs, 1.6 s), so the file stays quick.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fdi::experiment::{Experiment, Overrides};
use fdi::montecarlo::figures::power_curves;
use fdi::montecarlo::{self, StudyOptions, StudySummary};
use fdi::progress::Progress;
use fdi::residual::metrics::clopper_pearson;
use fdi::scenario::Scenario;
use fdi::sim::RunKind;

fn fdi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fdi"))
        .args(args)
        .output()
        .expect("the fdi binary runs")
}

fn ok(args: &[&str]) -> Output {
    let o = fdi(args);
    assert!(
        o.status.success(),
        "fdi {args:?} failed ({:?}):\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The figure files of an output folder: (name, bytes), sorted.
fn figures_in(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("png" | "svg")))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// Every figure in `dir` is a PNG (signature) or an SVG that parses as XML with an `<svg>` root
/// holding drawn elements and text, as `ext` says; returns their names.
fn check_figures(dir: &Path, ext: &str) -> Vec<String> {
    let figs = figures_in(dir);
    assert!(!figs.is_empty(), "no figures in {}", dir.display());
    for (name, bytes) in &figs {
        assert!(name.ends_with(&format!(".{ext}")), "{name} is not .{ext}");
        match ext {
            "png" => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}"),
            _ => {
                let text = std::str::from_utf8(bytes).expect("SVG is UTF-8");
                let doc = roxmltree::Document::parse(text)
                    .unwrap_or_else(|e| panic!("{name} is not well-formed XML: {e}"));
                let root = doc.root_element();
                assert_eq!(root.tag_name().name(), "svg", "{name}");
                let drawn = root
                    .descendants()
                    .filter(|n| matches!(n.tag_name().name(), "polyline" | "rect" | "path"))
                    .count();
                let texts = root
                    .descendants()
                    .filter(|n| n.tag_name().name() == "text")
                    .count();
                assert!(
                    drawn > 5 && texts > 5,
                    "{name}: {drawn} shapes, {texts} texts"
                );
            }
        }
    }
    figs.into_iter().map(|f| f.0).collect()
}

const QUICK: &str = "[run]\nduration = 1.6\n[tests]\nenabled = [\"chi2\", \"cusum\"]\n";

#[test]
fn every_figure_command_writes_svg_when_asked_and_png_otherwise() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let s = write(p, "s.toml", QUICK);
    let study = write(
        p,
        "study.toml",
        &format!(
            "{QUICK}calibration_runs = 3\n[sweep]\nkey = \"fault.R.factor\"\nvalues = [1.05, 1.9]\n\
             key2 = \"fault.L0.factor\"\nvalues2 = [1.0, 1.5]\n"
        ),
    );
    for ext in ["svg", "png"] {
        let fmt: &[&str] = if ext == "svg" {
            &["--format", "svg"]
        } else {
            &[]
        };
        let out = |name: &str| p.join(format!("{name}-{ext}"));
        let arg = |x: &Path| x.to_str().unwrap().to_string();
        let run = |args: Vec<String>| {
            let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
            a.extend_from_slice(fmt);
            if a[0] != "merge" {
                a.push("--quiet");
            }
            ok(&a)
        };
        run(vec![
            "reproduce".into(),
            "--duration".into(),
            "1.6".into(),
            "--out".into(),
            arg(&out("reproduce")),
        ]);
        let names = check_figures(&out("reproduce"), ext);
        for f in ["fig3_input_gap", "fig7_chi2", "overview"] {
            assert!(names.contains(&format!("{f}.{ext}")), "{f} in {names:?}");
        }
        run(vec![
            "run".into(),
            arg(&s),
            "--out".into(),
            arg(&out("run")),
        ]);
        check_figures(&out("run"), ext);
        let traj = out("reproduce").join("trajectory.csv");
        run(vec![
            "estimate".into(),
            "--data".into(),
            arg(&traj),
            "--input".into(),
            "dv".into(),
            "--output".into(),
            "y".into(),
            "--time".into(),
            "t".into(),
            "--out".into(),
            arg(&out("estimate")),
        ]);
        check_figures(&out("estimate"), ext);
        run(vec![
            "montecarlo".into(),
            arg(&study),
            "--runs".into(),
            "2".into(),
            "--nominal-panel".into(),
            "--out".into(),
            arg(&out("mc")),
        ]);
        let names = check_figures(&out("mc"), ext);
        for f in [
            "roc",
            "delays",
            "detection_vs_sweep",
            "detection_heatmap",
            "delay_vs_sweep",
        ] {
            assert!(names.contains(&format!("{f}.{ext}")), "{f} in {names:?}");
        }
        run(vec![
            "merge".into(),
            arg(&out("mc")),
            "--out".into(),
            arg(&out("merged")),
        ]);
        assert_eq!(check_figures(&out("merged"), ext), names);
    }
    // The manifest lists the SVG files, not PNG ones.
    let m = std::fs::read_to_string(p.join("mc-svg").join(".fdi-outputs.json")).unwrap();
    assert!(m.contains("roc.svg") && !m.contains("roc.png"), "{m}");
    // A bad format is a usage error naming the allowed values.
    let o = fdi(&["run", s.to_str().unwrap(), "--format", "pdf"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("png") && err.contains("svg"), "{err}");
}

#[test]
fn wordlength_figure_follows_the_format() {
    // The library call behind `fdi wordlength`, with a short configuration, under --format svg.
    let d = tempfile::tempdir().unwrap();
    let cfg = fdi::wordlength::WordlengthConfig {
        dts: vec![1e-2, 1e-3],
        duration: 1.0,
        eval_window: 0.5,
        ..Default::default()
    };
    let svg = fdi::plot::FigureOptions {
        format: fdi::plot::FigureFormat::Svg,
        nominal_panel: false,
    };
    let out = d.path().join("wl");
    fdi::plot::with_options(svg, || {
        fdi::wordlength::wordlength_with(&cfg, &out, true, false).unwrap()
    });
    assert_eq!(
        check_figures(&out, "svg"),
        vec!["wordlength.svg".to_string()]
    );
    // The flag parses for the command.
    let o = ok(&["wordlength", "--help"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("--format"));
}

fn study(dir: &Path, text: &str, runs: u64) -> (montecarlo::Study, StudySummary) {
    let reg = fdi::plugins::builtin();
    let path = write(dir, "study.toml", text);
    let sc = Scenario::load(&path).unwrap();
    let exp = Experiment::resolve(&reg, &sc, Overrides::default()).unwrap();
    let opts = StudyOptions {
        runs,
        threads: None,
        shard: (0, 1),
        progress: Progress::new(true),
        engine: fdi::montecarlo::Engine::Scalar,
    };
    let st = montecarlo::simulate(&reg, &exp, &opts).unwrap();
    let out = dir.join("out");
    montecarlo::write(&st, &out, false).unwrap();
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let s: StudySummary = serde_json::from_str(&text).unwrap();
    (st, s)
}

#[test]
fn the_power_curve_is_the_summarys_detection_rates_and_clopper_pearson_bands() {
    let d = tempfile::tempdir().unwrap();
    let text = format!(
        "{QUICK}calibration_runs = 4\ncalibration_target = \"per_run\"\n\
         [sweep]\nkey = \"fault.R.factor\"\nvalues = [1.02, 1.1, 1.9]\n"
    );
    let (st, s) = study(d.path(), &text, 6);
    for calibrated in [true, false] {
        let curves = power_curves(&s, &st.layout.tests, calibrated);
        assert_eq!(curves.len(), st.layout.tests.len());
        for (c, (t, name)) in curves.iter().zip(st.layout.tests.iter().enumerate()) {
            assert!(c.label.starts_with(name.as_str()), "{}", c.label);
            assert_eq!(c.dashed, !calibrated);
            let (lo, hi) = c.band.as_ref().unwrap();
            assert_eq!(c.x, vec![1.02, 1.1, 1.9]);
            for (p, pt) in s.points.iter().enumerate() {
                let ts = &pt.tests[name];
                let x = if calibrated {
                    ts.calibrated.as_ref().unwrap()
                } else {
                    &ts.nominal
                };
                // The figure's point and band are summary.json's numbers, bit for bit.
                assert_eq!(c.y[p].to_bits(), x.detection_rate.unwrap().to_bits());
                let ci = x.detection_rate_ci95.unwrap();
                assert_eq!([lo[p], hi[p]], ci);
                // And those are the detected fault runs over the fault runs with their
                // Clopper–Pearson interval, counted from the rows.
                let fault: Vec<_> = st
                    .rows
                    .iter()
                    .filter(|r| r.point == p && r.kind == RunKind::Fault)
                    .collect();
                let k = fault
                    .iter()
                    .filter(|r| r.tests[t].under(calibrated).0.is_finite())
                    .count() as u64;
                assert_eq!(x.detection_rate, Some(k as f64 / 6.0));
                let cp = clopper_pearson(k, 6, 0.95).unwrap();
                assert_eq!(ci, [cp.low, cp.high]);
            }
        }
    }
    // The ROC's AUC is in the summary with an interval around it.
    for pt in &s.points {
        for ts in pt.tests.values() {
            let a = ts.auc.as_ref().expect("auc");
            assert!(a.ci95[0] <= a.value && a.value <= a.ci95[1], "{a:?}");
        }
    }
}

fn warnings_of(stderr: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(stderr)
        .lines()
        .filter(|l| l.starts_with("warning:"))
        .map(String::from)
        .collect()
}

#[test]
fn the_calibration_warning_fires_when_the_runs_cannot_resolve_the_target() {
    let d = tempfile::tempdir().unwrap();
    let mc = |name: &str, cal: &str, mode: &str| {
        let sc = write(
            d.path(),
            &format!("{name}.toml"),
            &format!(
                "[run]\nduration = 1.6\n[tests]\nenabled = [\"chi2\"]\n{cal}\
                 [tests.chi2]\nmode = \"{mode}\"\n"
            ),
        );
        let out = d.path().join(name);
        let o = ok(&[
            "montecarlo",
            sc.to_str().unwrap(),
            "--runs",
            "2",
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        (warnings_of(&o.stderr), s)
    };
    // 10 runs for a per-run target of 0.1 (the study default target): one run expected beyond.
    let (w, s) = mc(
        "ten",
        "calibration_runs = 10\ncalibration_rate = 0.1\n",
        "upper",
    );
    assert_eq!(w.len(), 1, "{w:?}");
    for needle in [
        "calibration_runs = 10",
        "0.1",
        "±87 %",
        "142 calibration runs",
        "898",
    ] {
        assert!(w[0].contains(needle), "`{needle}` not in {}", w[0]);
    }
    let c = &s["calibration"];
    assert_eq!(c["target"], "per_run");
    assert_eq!(c["runs"], 10);
    assert_eq!(c["runs_needed"]["25%"], 142);
    assert_eq!(c["runs_needed"]["10%"], 898);
    assert!(c["warning"].is_string());
    assert_eq!(s["warnings"].as_array().unwrap().len(), 1);
    // A per-run target of 0.5 from 16 runs: ±24 % (< 25 %), no warning.
    let (w, s) = mc(
        "enough",
        "calibration_runs = 16\ncalibration_rate = 0.5\n",
        "upper",
    );
    assert!(w.is_empty(), "{w:?}");
    assert!(s["calibration"]["warning"].is_null());
    assert!(s["warnings"].as_array().unwrap().is_empty());
    // A two-sided region splits the target: 0.25 per side from 16 runs is ±41 %, a warning; 46
    // runs give ±25 % (0.75/(0.25·0.0625) − 2).
    let (w, s) = mc(
        "split",
        "calibration_runs = 16\ncalibration_rate = 0.5\n",
        "two_sided",
    );
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("±41 %") && w[0].contains("split 0.25"),
        "{}",
        w[0]
    );
    assert_eq!(s["calibration"]["tail"], 0.25);
    assert_eq!(s["calibration"]["runs_needed"]["25%"], 46);
    // A per-sample target counts the monitored samples: 3 runs resolve 0.1 easily.
    let (w, s) = mc(
        "samples",
        "calibration_runs = 3\ncalibration_target = \"per_sample\"\n",
        "two_sided",
    );
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(s["calibration"]["target"], "per_sample");
}
