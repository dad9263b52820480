//! The small commands: `discretize`, `scenario --print-default`, `plugins`, and printing.

use std::io::Write;

use crate::error::AppError;
use crate::registry::Registry;
use crate::run::RunOutcome;

/// Discretisation methods of `fdi discretize`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Zero-order hold (exact for piecewise-constant inputs).
    Zoh,
}

/// Writes to stdout; a closed pipe becomes an I/O error the caller ends quietly on.
pub fn print(s: &str) -> Result<(), AppError> {
    let mut out = std::io::stdout().lock();
    out.write_all(s.as_bytes())
        .and_then(|_| out.flush())
        .map_err(|e| AppError::io("standard output", e))
}

fn parse_list(what: &str, items: &[String]) -> Result<Vec<f64>, AppError> {
    if items.is_empty() || items.iter().all(|s| s.trim().is_empty()) {
        return Err(AppError::Usage(format!("--{what}: the list is empty")));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let v: f64 = s.trim().parse().map_err(|_| {
                AppError::Usage(format!(
                    "--{what}: item {} `{}` is not a number",
                    i + 1,
                    s.trim()
                ))
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(AppError::Usage(format!(
                    "--{what}: item {} `{}` is not finite",
                    i + 1,
                    s.trim()
                )))
            }
        })
        .collect()
}

/// `fdi discretize`: prints `{"z": {"num", "den"}, "delta": {"num", "den"}}`.
pub fn discretize(
    num: &[String],
    den: &[String],
    dt: &str,
    method: Method,
) -> Result<(), AppError> {
    let num = parse_list("num", num)?;
    let den = parse_list("den", den)?;
    let dt: f64 = dt
        .trim()
        .parse()
        .map_err(|_| AppError::Usage(format!("--dt: `{dt}` is not a number")))?;
    let Method::Zoh = method;
    // The one implementation (the Python binding's `fdi.discretize` too).
    let out = crate::api::discretize_named(&num, &den, dt, "--dt")?;
    let text = serde_json::to_string_pretty(&out)
        .map_err(|e| AppError::Internal(format!("discretize: {e}")))?;
    print(&format!("{text}\n"))
}

/// `fdi plugins`: every registered plug-in with its table at its defaults.
pub fn plugins(reg: &Registry, json: bool) -> Result<(), AppError> {
    let infos = reg.infos();
    if json {
        let text = serde_json::to_string_pretty(&infos)
            .map_err(|e| AppError::Internal(format!("plugins: {e}")))?;
        return print(&format!("{text}\n"));
    }
    let mut s = String::new();
    let table = |kind: &str| match kind {
        "plant" => "plant",
        "structure" => "structure",
        "estimator" => "estimator",
        _ => "tests",
    };
    for kind in ["plant", "structure", "estimator", "test"] {
        s.push_str(&format!("# {kind}s\n"));
        for i in infos.iter().filter(|i| i.kind == kind) {
            s.push_str(&format!("\n# {}: {}\n", i.name, i.about));
            let mut doc = toml::Table::new();
            let mut inner = toml::Table::new();
            inner.insert(i.name.to_string(), toml::Value::Table(i.defaults.clone()));
            doc.insert(table(kind).to_string(), toml::Value::Table(inner));
            s.push_str(&toml::to_string(&doc).unwrap_or_default());
        }
        s.push('\n');
    }
    print(&s)
}

/// Prints a run's table and where its outputs are.
pub fn finish_run(o: &RunOutcome, quiet: bool) -> Result<(), AppError> {
    if let Some(r) = o
        .summary
        .identifiability
        .as_ref()
        .and_then(|i| i.reason.as_ref())
    {
        // Also under --quiet: the run's ratios are not to be trusted.
        eprintln!(
            "warning: not identifiable, nothing isolated: {}",
            crate::error::shorten(r)
        );
    }
    // Also under --quiet: the nominal rates are not to be trusted (docs/diagnostics.md).
    for w in o
        .summary
        .residual_diagnostics
        .iter()
        .flat_map(|d| &d.warnings)
    {
        eprintln!("warning: {w}");
    }
    if let Some(seg) = &o.summary.calibration_segment {
        // Also under --quiet: the calibrated rates do not hold on the rest of the recording.
        for w in &seg.warnings {
            eprintln!("warning: {}", crate::error::shorten(w));
        }
    }
    if !quiet {
        print(&o.summary.table())?;
        print(&format!("outputs in {}\n", o.out.display()))?;
    }
    Ok(())
}
