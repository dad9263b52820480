//! Loading a user's recorded input/output data from CSV (`fdi estimate`).
//!
//! Every problem is reported with the file, the line (1-based, the header is line 1) and the column
//! name, and nothing is written. A missing or non-finite value is an error unless the caller chose
//! [`NanPolicy::Skip`], which marks the sample missing (the detector skips its update and the
//! residual tests see fewer valid samples) and counts it.

use std::path::Path;

use fdi_tests::bootstrap::{BlockLength, BootstrapConfig};

use crate::detector::Recorded;
use crate::error::AppError;
use crate::experiment::Experiment;
use crate::scenario::CalibrationTarget;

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

/// What the user marks on a recording from the command line (`--fault-at`, `--calibrate-on`,
/// `--validate-on`); each overrides the `[recorded]` key of the same name.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Marks {
    /// Time of the first faulty sample, s.
    pub fault_at: Option<f64>,
    /// Fault-free calibration segment `[start, end)`, s.
    pub calibrate_on: Option<(f64, f64)>,
    /// Held-out model validation segment `[start, end)`, s.
    pub validate_on: Option<(f64, f64)>,
}

/// Parses `T0..T1` (seconds) as `--calibrate-on` and `--validate-on` take it.
pub fn parse_segment(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once("..").ok_or_else(|| {
        format!("`{s}`: give the segment as START..END in seconds, e.g. 1.0..2.5")
    })?;
    let num = |v: &str, what: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{s}`: the {what} `{}` is not a number", v.trim()))
    };
    Ok((num(a, "start")?, num(b, "end")?))
}

/// A fault-free segment of a recording to calibrate the thresholds on (SPEC 5 on one recording):
/// sample indices `[start, end)`, the per-sample target rate and the bootstrap's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentPlan {
    /// First sample of the segment.
    pub start: u64,
    /// One past its last sample.
    pub end: u64,
    /// Target per-sample false-alarm rate (`tests.calibration_rate`).
    pub rate: f64,
    /// The block bootstrap's settings (`[recorded]`).
    pub bootstrap: BootstrapConfig,
}

/// How a recording is split and calibrated: the resolved [`Marks`] and `[recorded]` keys.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RecordedPlan {
    /// The first faulty sample ("before" ends there), if a fault is marked.
    pub split: Option<u64>,
    /// The calibration segment, if any.
    pub calibrate: Option<SegmentPlan>,
    /// The model validation segment `[start, end)` (samples) and the window `[start, end)` whose
    /// mean θ̂ is the validated model (the report's estimate window ending at the segment).
    pub validate: Option<((u64, u64), (u64, u64))>,
}

impl RecordedPlan {
    /// Resolves the marks against the experiment of `n` recorded samples: the command line wins
    /// over `[recorded]`, which wins over the `[fault]` onset of the config. `data` names the data
    /// in messages. A fault must come after the reference window and inside the record; a segment
    /// must lie in the monitored part, before the fault, and leave monitored samples to hold out.
    pub fn resolve(
        exp: &Experiment,
        marks: &Marks,
        n: usize,
        data: &str,
    ) -> Result<RecordedPlan, AppError> {
        let rec = &exp.file.recorded;
        let file = exp.scenario.origin.clone();
        let dt = exp.dt;
        let n = n as u64;
        let end_s = n as f64 * dt;
        let ref_end = exp.file.tests.reference_end;
        // Who set a value: the flag's name or the config key, for the messages.
        let blame = |flag: bool, name: &str, key: &str, reason: String| {
            if flag {
                AppError::Usage(format!("{name}: {reason}"))
            } else {
                AppError::ConfigValue {
                    file: file.clone(),
                    key: key.into(),
                    reason,
                }
            }
        };
        let sample = |t: f64| (t / dt).round() as u64;
        let validate = match (marks.validate_on, rec.validate_on) {
            (None, None) => None,
            (f, c) => {
                let flag = f.is_some();
                let (t0, t1) = f.or(c.map(|[a, b]| (a, b))).unwrap_or_default();
                let bad = |r: String| blame(flag, "--validate-on", "recorded.validate_on", r);
                if !(t0.is_finite() && t1.is_finite() && t0 < t1 && t0 >= 0.0) {
                    return Err(bad(format!(
                        "[{t0}, {t1}) s is not a segment: give finite times 0 ≤ start < end in s"
                    )));
                }
                let (k0, k1) = (sample(t0), sample(t1));
                if k1 > n {
                    return Err(bad(format!(
                        "the segment ends at {t1} s, after the end of {data} ({n} samples, {end_s} s)"
                    )));
                }
                if k1 < k0 + 2 {
                    return Err(bad(format!(
                        "[{t0}, {t1}) s holds fewer than 2 samples at dt = {dt} s"
                    )));
                }
                let win = exp.estimate_window;
                let need = (exp.monitor_start).max(win);
                if k0 < need {
                    return Err(bad(format!(
                        "the segment starts at {t0} s, before a model to validate exists: the model is the mean θ̂ over the report.estimate_window = {} s before the segment, after the reference window (tests.reference_end = {ref_end} s); start it at {} s or later",
                        exp.file.report.estimate_window,
                        need as f64 * dt
                    )));
                }
                Some(((k0, k1), (k0 - win, k0)))
            }
        };
        let split = match (marks.fault_at, rec.fault_at) {
            (None, None) => exp.fault_sample,
            (f, c) => {
                let flag = f.is_some();
                let t = f.or(c).unwrap_or(f64::NAN);
                let bad = |r: String| blame(flag, "--fault-at", "recorded.fault_at", r);
                if !t.is_finite() {
                    return Err(bad(format!("{t} is not a finite time in s")));
                }
                let k = sample(t.max(0.0));
                if t < 0.0 || k <= exp.monitor_start {
                    return Err(bad(format!(
                        "{t} s is not after the reference window: the tests estimate the fault-free residual on [tests.reference_start, tests.reference_end) = [{}, {ref_end}) s, so a fault must come later (or move the window)",
                        exp.file.tests.reference_start
                    )));
                }
                if k >= n {
                    return Err(bad(format!(
                        "{t} s is at or after the end of {data} ({n} samples, {end_s} s)"
                    )));
                }
                Some(k)
            }
        };
        let seg = match (marks.calibrate_on, rec.calibrate_on) {
            (None, None) => None,
            (f, c) => Some((
                f.is_some(),
                f.or(c.map(|[a, b]| (a, b))).unwrap_or_default(),
            )),
        };
        let Some((flag, (t0, t1))) = seg else {
            return Ok(RecordedPlan {
                split,
                calibrate: None,
                validate,
            });
        };
        let bad = |r: String| blame(flag, "--calibrate-on", "recorded.calibrate_on", r);
        if !(t0.is_finite() && t1.is_finite() && t0 < t1) {
            return Err(bad(format!(
                "[{t0}, {t1}) s is not a segment: give finite times start < end in s"
            )));
        }
        let (k0, k1) = (sample(t0.max(0.0)), sample(t1.max(0.0)));
        if t0 < 0.0 || k0 < exp.monitor_start {
            return Err(bad(format!(
                "the segment starts at {t0} s, before the end of the reference window (tests.reference_end = {ref_end} s): the tests have no statistic there; start it at {ref_end} s or later"
            )));
        }
        if k1 > n {
            return Err(bad(format!(
                "the segment ends at {t1} s, after the end of {data} ({n} samples, {end_s} s)"
            )));
        }
        if let Some(kf) = split
            && k1 > kf
        {
            return Err(bad(format!(
                "the segment [{t0}, {t1}) s reaches past the fault at {} s: it must be fault-free",
                kf as f64 * dt
            )));
        }
        let monitored_end = split.unwrap_or(n);
        if k0 <= exp.monitor_start && k1 >= monitored_end {
            return Err(bad(format!(
                "the segment [{t0}, {t1}) s covers the whole monitored part [{ref_end}, {}) s: nothing is left to check the thresholds on; calibrate on a part of it",
                monitored_end as f64 * dt
            )));
        }
        let t = &exp.file.tests;
        let cfg = |key: &str, reason: String| AppError::ConfigValue {
            file: file.clone(),
            key: key.into(),
            reason,
        };
        if t.calibration_target != CalibrationTarget::PerSample {
            return Err(cfg(
                "tests.calibration_target",
                "a segment calibration targets a per-sample rate (one recording has no runs to count): use \"per_sample\"".into(),
            ));
        }
        if !(t.calibration_rate > 0.0 && t.calibration_rate < 1.0) {
            return Err(cfg(
                "tests.calibration_rate",
                format!("must lie in (0, 1), got {}", t.calibration_rate),
            ));
        }
        if rec.resamples == 0 || rec.resamples > fdi_tests::bootstrap::MAX_RESAMPLES {
            return Err(cfg(
                "recorded.resamples",
                format!(
                    "must lie in 1 ..= {}, got {}",
                    fdi_tests::bootstrap::MAX_RESAMPLES,
                    rec.resamples
                ),
            ));
        }
        if !(rec.confidence > 0.0 && rec.confidence < 1.0) {
            return Err(cfg(
                "recorded.confidence",
                format!("must lie in (0, 1), got {}", rec.confidence),
            ));
        }
        let block = match rec.block_length {
            None => BlockLength::Auto,
            Some(l) if l >= 1 && l <= k1 - k0 => BlockLength::Fixed(l as usize),
            Some(l) => {
                return Err(cfg(
                    "recorded.block_length",
                    format!(
                        "must lie in 1 ..= {} (the segment's samples), got {l}",
                        k1 - k0
                    ),
                ));
            }
        };
        Ok(RecordedPlan {
            split,
            validate,
            calibrate: Some(SegmentPlan {
                start: k0,
                end: k1,
                rate: t.calibration_rate,
                bootstrap: BootstrapConfig {
                    resamples: rec.resamples,
                    confidence: rec.confidence,
                    block,
                    seed: rec.seed,
                },
            }),
        })
    }
}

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

/// Reads `path`, taking columns `input` and `output` (and the time column and the `excitation`
/// column, if any: the signal added to the controller output, for an instrumental-variable
/// estimator). `min_samples` is the structure's warm-up: shorter records are refused. A
/// non-finite excitation follows `nan` like the data columns; skipped, its sample is missing.
pub fn load(
    path: &Path,
    input: &str,
    output: &str,
    excitation: Option<&str>,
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
    let iw = excitation.map(|c| find(c).map(|j| (j, c))).transpose()?;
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
    let mut w = iw.map(|_| Vec::new());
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
        let mut uv = uv;
        if let (Some((j, name)), Some(w)) = (iw, w.as_mut()) {
            let wv = parse_cell(&file, line, name, cell(j, name)?, CellRule::Data(nan))?;
            if wv.is_none() {
                // The excitation unknown: the sample is missing.
                uv = None;
            }
            w.push(wv.unwrap_or(f64::NAN));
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
        data: Recorded { dt, u, y, w },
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
        load(f.path(), "u", "y", None, &time, nan, 2)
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
            None,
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
        let m = load(f.path(), "u", "y", None, &dt(), NanPolicy::Error, 10)
            .unwrap_err()
            .to_string();
        assert!(m.contains("warm up"), "{m}");
    }

    #[test]
    fn skip_marks_missing() {
        let f = write("u,y\n1,2\n3,NaN\n5,\n7,8\n");
        let l = load(
            f.path(),
            "u",
            "y",
            None,
            &TimeBase::Dt(1.0),
            NanPolicy::Skip,
            2,
        )
        .unwrap();
        assert_eq!(l.missing, 2);
        assert!(l.data.y[1].is_nan() && l.data.y[2].is_nan());
    }
}
