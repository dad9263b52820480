//! The small commands: `discretize`, `scenario --print-default`, `plugins`, and printing.

use std::io::Write;

use serde::Serialize;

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

/// A discretised transfer function, as `fdi discretize` prints it.
#[derive(Serialize)]
struct Discretised {
    method: &'static str,
    dt: f64,
    z: Coefficients,
    delta: Coefficients,
    /// True when a z coefficient is below the rounding error of the z form (the δ form is accurate
    /// there); `z_unreliable` says which.
    z_tiny_coefficients_unreliable: bool,
    z_unreliable: Flags,
}

#[derive(Serialize)]
struct Flags {
    num: Vec<bool>,
    den: Vec<bool>,
}

#[derive(Serialize)]
struct Coefficients {
    num: Vec<f64>,
    den: Vec<f64>,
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
    if !(dt.is_finite() && dt > 0.0) {
        return Err(AppError::Usage(format!(
            "--dt: the sampling period must be a finite number > 0, got {dt}"
        )));
    }
    let Method::Zoh = method;
    let d = fdi_delta::discretize_zoh(&num, &den, dt).map_err(|e| match e {
        fdi_traits::FdiError::InvalidConfig { .. } => AppError::Usage(e.to_string()),
        e => AppError::Usage(format!(
            "--dt {dt}: the ZOH of this transfer function at this sampling period is beyond the f64 range ({e}): a pole p with |p|·dt beyond about 700 makes e^(p·dt) overflow; use a smaller --dt or rescale the time unit"
        )),
    })?;
    // A coefficient beyond the f64 range would print as `null`: refuse it and say why.
    for (what, c) in [
        ("z numerator", d.z.num()),
        ("z denominator", d.z.den()),
        ("δ numerator", d.delta.num()),
        ("δ denominator", d.delta.den()),
    ] {
        if let Some((i, v)) = c.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            let order = den.len().saturating_sub(1);
            return Err(AppError::Usage(format!(
                "--dt {dt}: coefficient {i} of the {what} is {v}, beyond the f64 range: a ZOH of order {order} at this dt has coefficients of size up to about (1/dt)^{order} = {:e}; use a larger --dt, a lower order, or rescale the time unit",
                (1.0 / dt).powi(order as i32)
            )));
        }
    }
    let out = Discretised {
        method: "zoh",
        dt,
        z: Coefficients {
            num: d.z.num().to_vec(),
            den: d.z.den().to_vec(),
        },
        delta: Coefficients {
            num: d.delta.num().to_vec(),
            den: d.delta.den().to_vec(),
        },
        z_tiny_coefficients_unreliable: d.z_tiny_coefficients_unreliable(),
        z_unreliable: Flags {
            num: d.z_num_unreliable(),
            den: d.z_den_unreliable(),
        },
    };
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
    if !quiet {
        print(&o.summary.table())?;
        print(&format!("outputs in {}\n", o.out.display()))?;
    }
    Ok(())
}
