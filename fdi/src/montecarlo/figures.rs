//! The figures of a study: ROC per test, detection-delay distributions, detection rate against the
//! first swept key.

use std::collections::BTreeMap;
use std::path::Path;

use super::Study;
use super::rows::RunRow;
use super::summary::{StudySummary, roc};
use crate::error::AppError;
use crate::plot::{self, Line, Panel};
use crate::sim::RunKind;

/// A labelled curve (x, y, label).
type Curve = (Vec<f64>, Vec<f64>, String);

fn panel<'a>(title: String, x: String, y: String, curves: &'a [Curve]) -> Panel<'a> {
    Panel {
        title,
        x_label: x,
        y_label: y,
        lines: curves
            .iter()
            .enumerate()
            .map(|(i, (x, y, lab))| Line {
                label: lab.clone(),
                x,
                y,
                color: i,
            })
            .collect(),
        ..Default::default()
    }
}

/// Writes `roc.png`, `delays.png` and (with a sweep) `detection_vs_sweep.png` into `dir`.
pub fn figures(dir: &Path, study: &Study, summary: &StudySummary) -> Result<(), AppError> {
    let l = &study.layout;
    let label = |p: usize| -> String {
        if l.keys.is_empty() {
            "ROC".to_string()
        } else {
            l.keys
                .iter()
                .zip(&study.meta.point_values[p])
                .map(|(k, v)| format!("{k} = {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let rocs: Vec<Vec<Curve>> = (0..l.tests.len())
        .map(|t| {
            (0..study.meta.point_values.len())
                .map(|p| {
                    let rows: Vec<&RunRow> = study.rows.iter().filter(|r| r.point == p).collect();
                    let r = roc(&rows, t);
                    (
                        r.iter().map(|x| x.0).collect(),
                        r.iter().map(|x| x.1).collect(),
                        label(p),
                    )
                })
                .collect()
        })
        .collect();
    let panels: Vec<Panel<'_>> = l
        .tests
        .iter()
        .zip(&rocs)
        .map(|(name, curves)| {
            panel(
                format!("ROC: {name} (threshold scaled around the nominal one)"),
                "probability of a false alarm per run (-)".into(),
                "detection rate (-)".into(),
                curves,
            )
        })
        .collect();
    plot::save(&dir.join("roc.png"), &panels, 900, 380)?;

    let rows0: Vec<&RunRow> = study
        .rows
        .iter()
        .filter(|r| r.point == 0 && r.kind == RunKind::Fault)
        .collect();
    let cdfs: Vec<Curve> = l
        .tests
        .iter()
        .enumerate()
        .map(|(t, name)| {
            let mut d: Vec<f64> = rows0
                .iter()
                .map(|r| r.tests[t].first_alarm_s)
                .filter(|x| x.is_finite())
                .collect();
            d.sort_by(f64::total_cmp);
            let n = rows0.len().max(1) as f64;
            let y: Vec<f64> = (1..=d.len()).map(|i| i as f64 / n).collect();
            (d, y, name.clone())
        })
        .collect();
    let p = panel(
        "Detection delay distribution (nominal thresholds, first sweep point)".into(),
        "delay after the fault (s)".into(),
        "fraction of fault runs detected (-)".into(),
        &cdfs,
    );
    plot::save(&dir.join("delays.png"), std::slice::from_ref(&p), 900, 420)?;

    if !l.keys.is_empty() {
        let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (p, v) in study.meta.point_values.iter().enumerate() {
            let g = if v.len() > 1 {
                format!(", {} = {}", l.keys[1], v[1])
            } else {
                String::new()
            };
            groups.entry(g).or_default().push(p);
        }
        let mut series: Vec<Curve> = Vec::new();
        for name in &l.tests {
            for (g, ps) in &groups {
                let x: Vec<f64> = ps.iter().map(|&p| study.meta.point_values[p][0]).collect();
                let y: Vec<f64> = ps
                    .iter()
                    .map(|&p| {
                        summary.points[p].tests[name]
                            .nominal
                            .detection_rate
                            .unwrap_or(f64::NAN)
                    })
                    .collect();
                series.push((x, y, format!("{name}{g}")));
            }
        }
        let p = panel(
            format!("Detection rate vs {} (nominal thresholds)", l.keys[0]),
            l.keys[0].clone(),
            "detection rate (-)".into(),
            &series,
        );
        plot::save(
            &dir.join("detection_vs_sweep.png"),
            std::slice::from_ref(&p),
            900,
            420,
        )?;
    }
    Ok(())
}
