//! Loading a user's recorded input/output data from CSV (`fdi estimate`).
//!
//! Every problem is reported with the file, the line (1-based, the header is line 1) and the column
//! name, and nothing is written. A missing or non-finite value is an error unless the caller chose
//! [`NanPolicy::Skip`], which marks the sample missing (the detector skips its update and the
//! residual tests see fewer valid samples) and counts it.

use std::path::Path;

use crate::detector::Recorded;
use crate::error::AppError;

/// What to do with NaN, inf or empty cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum NanPolicy {
    /// Refuse the file (default).
    #[default]
    Error,
    /// Mark the sample missing.
    Skip,
}

/// How the sampling period is known.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeBase {
    /// Uniform period given by the user, s.
    Dt(f64),
    /// A time column (must be strictly increasing and uniform to 1e-6 relative).
    Column(String),
}

/// Loaded data plus what was found in it.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The data as a source.
    pub data: Recorded,
    /// Samples marked missing under `NanPolicy::Skip`.
    pub missing: u64,
}

/// Largest magnitude accepted in a data column. The filters and the information matrix square and
/// scale the data (by η² and 1/y_scale², for instance), which must stay finite in f64: a value
/// beyond 1e100 is refused with its line and column (rescale the column instead).
pub const MAX_MAGNITUDE: f64 = 1e100;

/// How a cell that is not a finite number is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum CellRule {
    /// A data cell: NaN/inf/empty follow the policy.
    Data(NanPolicy),
    /// The time column: always required (it defines the sample grid).
    Time,
}

fn parse_cell(
    file: &str,
    line: u64,
    col: &str,
    cell: &str,
    rule: CellRule,
) -> Result<Option<f64>, AppError> {
    let s = cell.trim();
    let v = if s.is_empty() {
        f64::NAN
    } else {
        s.parse::<f64>().map_err(|_| AppError::Input {
            file: file.into(),
            message: format!("line {line}, column `{col}`: `{s}` is not a number"),
        })?
    };
    if v.is_finite() {
        if v.abs() > MAX_MAGNITUDE {
            return Err(AppError::Input {
                file: file.into(),
                message: format!(
                    "line {line}, column `{col}`: {v:e} is beyond ±{MAX_MAGNITUDE:e}, where squares and filter gains overflow; rescale the column (e.g. to SI units)"
                ),
            });
        }
        return Ok(Some(v));
    }
    match rule {
        CellRule::Data(NanPolicy::Skip) => Ok(None),
        CellRule::Data(NanPolicy::Error) => Err(AppError::Input {
            file: file.into(),
            message: format!(
                "line {line}, column `{col}`: value `{s}` is not finite; use `--nan skip` to mark such samples missing"
            ),
        }),
        CellRule::Time => Err(AppError::Input {
            file: file.into(),
            message: format!(
                "line {line}, time column `{col}`: value `{s}` is not a finite time; every row needs its time (`--nan skip` applies to data columns only)"
            ),
        }),
    }
}

/// Reads `path`, taking columns `input` and `output` (and the time column, if any).
/// `min_samples` is the structure's warm-up: shorter records are refused.
pub fn load(
    path: &Path,
    input: &str,
    output: &str,
    time: &TimeBase,
    nan: NanPolicy,
    min_samples: u64,
) -> Result<Loaded, AppError> {
    let file = path.display().to_string();
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| AppError::Input {
            file: file.clone(),
            message: format!("cannot open: {e}"),
        })?;
    let headers = rdr
        .headers()
        .map_err(|e| AppError::Input {
            file: file.clone(),
            message: format!("line 1: cannot read the header: {e}"),
        })?
        .clone();
    if headers.is_empty() || (headers.len() == 1 && headers[0].is_empty()) {
        return Err(AppError::Input {
            file,
            message: "the file is empty (no header line)".into(),
        });
    }
    let find = |name: &str| {
        let mut at = headers.iter().enumerate().filter(|(_, h)| *h == name);
        if let (Some((a, _)), Some((b, _))) = (at.next(), at.next()) {
            return Err(AppError::Input {
                file: file.clone(),
                message: format!(
                    "line 1: column `{name}` appears twice (columns {} and {}); rename one",
                    a + 1,
                    b + 1
                ),
            });
        }
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| AppError::Input {
                file: file.clone(),
                message: format!(
                    "line 1: no column `{name}`; the columns are {:?}",
                    headers.iter().collect::<Vec<_>>()
                ),
            })
    };
    let iu = find(input)?;
    let iy = find(output)?;
    let it = match time {
        TimeBase::Column(c) => Some(find(c)?),
        TimeBase::Dt(dt) => {
            if !(dt.is_finite() && *dt > 0.0) {
                return Err(AppError::Usage(format!(
                    "--dt must be a finite number > 0, got {dt}"
                )));
            }
            None
        }
    };
    let (mut u, mut y, mut t) = (Vec::new(), Vec::new(), Vec::new());
    let mut missing = 0;
    for (i, rec) in rdr.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| AppError::Input {
            file: file.clone(),
            message: format!("line {line}: {e}"),
        })?;
        let cell = |j: usize, name: &str| -> Result<&str, AppError> {
            rec.get(j).ok_or_else(|| AppError::Input {
                file: file.clone(),
                message: format!("line {line}: column `{name}` is missing from this row"),
            })
        };
        let uv = parse_cell(&file, line, input, cell(iu, input)?, CellRule::Data(nan))?;
        let yv = parse_cell(&file, line, output, cell(iy, output)?, CellRule::Data(nan))?;
        if let (Some(j), TimeBase::Column(name)) = (it, time) {
            // Time must always be present and finite: it defines the sample grid.
            let tv =
                parse_cell(&file, line, name, cell(j, name)?, CellRule::Time)?.unwrap_or(f64::NAN);
            if let Some(&prev) = t.last()
                && tv <= prev
            {
                return Err(AppError::Input {
                    file: file.clone(),
                    message: format!(
                        "line {line}, column `{name}`: time {tv} is not increasing (previous {prev})"
                    ),
                });
            }
            t.push(tv);
        }
        if uv.is_none() || yv.is_none() {
            missing += 1;
        }
        u.push(uv.unwrap_or(f64::NAN));
        y.push(yv.unwrap_or(f64::NAN));
    }
    if u.is_empty() {
        return Err(AppError::Input {
            file,
            message: "no data rows after the header".into(),
        });
    }
    let dt = match time {
        TimeBase::Dt(dt) => *dt,
        TimeBase::Column(name) => {
            if t.len() < 2 {
                return Err(AppError::Input {
                    file,
                    message: format!("column `{name}`: need at least 2 samples to know the period"),
                });
            }
            let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
            for (i, w) in t.windows(2).enumerate() {
                let d = w[1] - w[0];
                if ((d - dt) / dt).abs() > 1e-6 {
                    return Err(AppError::Input {
                        file,
                        message: format!(
                            "line {}, column `{name}`: uneven sampling: step {d} differs from the mean period {dt} by more than 1e-6 relative (resample the data first)",
                            i + 3
                        ),
                    });
                }
            }
            dt
        }
    };
    if (u.len() as u64) < min_samples {
        return Err(AppError::Input {
            file,
            message: format!(
                "{} samples is fewer than the {min_samples} the filters need to warm up",
                u.len()
            ),
        });
    }
    Ok(Loaded {
        data: Recorded { dt, u, y },
        missing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn write(text: &str) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(text.as_bytes()).unwrap();
        f
    }

    fn err(text: &str, time: TimeBase, nan: NanPolicy) -> String {
        let f = write(text);
        load(f.path(), "u", "y", &time, nan, 2)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn good_file_with_time_column() {
        let f = write("t,u,y\n0.0,1,2\n0.1,3,4\n0.2,5,6\n");
        let l = load(
            f.path(),
            "u",
            "y",
            &TimeBase::Column("t".into()),
            NanPolicy::Error,
            2,
        )
        .unwrap();
        assert!((l.data.dt - 0.1).abs() < 1e-15);
        assert_eq!(l.data.u, vec![1.0, 3.0, 5.0]);
        assert_eq!(l.data.y, vec![2.0, 4.0, 6.0]);
    }

    #[test]
    fn bad_files_name_line_and_column() {
        let dt = || TimeBase::Dt(0.1);
        let m = err("u,y\n1,2\n3,x\n", dt(), NanPolicy::Error);
        assert!(
            m.contains("line 3") && m.contains("`y`") && m.contains("`x`"),
            "{m}"
        );
        let m = err("a,y\n1,2\n", dt(), NanPolicy::Error);
        assert!(m.contains("no column `u`"), "{m}");
        let m = err("u,y\n1,NaN\n2,3\n", dt(), NanPolicy::Error);
        assert!(m.contains("line 2") && m.contains("--nan skip"), "{m}");
        let m = err("u,y\n1,inf\n2,3\n", dt(), NanPolicy::Error);
        assert!(m.contains("not finite"), "{m}");
        let m = err("", dt(), NanPolicy::Error);
        assert!(m.contains("empty"), "{m}");
        let m = err("u,y\n", dt(), NanPolicy::Error);
        assert!(m.contains("no data rows"), "{m}");
        let m = err(
            "t,u,y\n0,1,2\n0.1,1,2\n0.1,1,2\n",
            TimeBase::Column("t".into()),
            NanPolicy::Error,
        );
        assert!(m.contains("line 4") && m.contains("not increasing"), "{m}");
        let m = err(
            "t,u,y\n0,1,2\n0.1,1,2\n0.3,1,2\n",
            TimeBase::Column("t".into()),
            NanPolicy::Error,
        );
        assert!(m.contains("uneven"), "{m}");
        let f = write("u,y\n1,2\n");
        let m = load(f.path(), "u", "y", &dt(), NanPolicy::Error, 10)
            .unwrap_err()
            .to_string();
        assert!(m.contains("warm up"), "{m}");
    }

    #[test]
    fn skip_marks_missing() {
        let f = write("u,y\n1,2\n3,NaN\n5,\n7,8\n");
        let l = load(f.path(), "u", "y", &TimeBase::Dt(1.0), NanPolicy::Skip, 2).unwrap();
        assert_eq!(l.missing, 2);
        assert!(l.data.y[1].is_nan() && l.data.y[2].is_nan());
    }
}
