//! `runs.csv`: one typed row per run, written and read with the `csv` crate.
//!
//! Floats are written with Rust's shortest round-trip formatting and read back with the standard
//! parser (correctly rounded), so a row survives a write/read cycle bit for bit; `NaN` marks a value
//! that does not exist (no alarm, no calibration, a failed physical map).

use std::io::{Read, Write};

use crate::error::AppError;
use crate::sim::RunKind;

/// One test's result in one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TestRow {
    /// Delay of the first alarm within the horizon after the fault, s (NaN: none / null run).
    pub first_alarm_s: f64,
    /// False alarms in the monitored part before the fault.
    pub false_alarms: u64,
    /// Monitored decisions before the fault.
    pub samples: u64,
    /// Largest exceedance score (fault runs: within the horizon; null runs: the monitored part).
    pub max_score: f64,
    /// The delay under the calibrated threshold (NaN: none).
    pub first_alarm_s_cal: f64,
    /// False alarms under the calibrated threshold (`None`: not calibrated).
    pub false_alarms_cal: Option<u64>,
}

impl TestRow {
    /// Column suffixes, in order.
    pub const COLUMNS: [&'static str; 6] = [
        "first_alarm_s",
        "false_alarms",
        "samples",
        "max_score",
        "first_alarm_s_cal",
        "false_alarms_cal",
    ];

    /// The delay and false alarms under one threshold.
    pub fn under(&self, calibrated: bool) -> (f64, Option<u64>) {
        if calibrated {
            (self.first_alarm_s_cal, self.false_alarms_cal)
        } else {
            (self.first_alarm_s, Some(self.false_alarms))
        }
    }
}

/// One run's result (one row of `runs.csv`).
#[derive(Clone, Debug, PartialEq)]
pub struct RunRow {
    /// Sweep point index.
    pub point: usize,
    /// Run index.
    pub run: u64,
    /// Fault or null.
    pub kind: RunKind,
    /// Per test (layout order).
    pub tests: Vec<TestRow>,
    /// Model parameters: means over the "before" window, then the "after" window.
    pub model_before: Vec<f64>,
    /// Means over the "after" window.
    pub model_after: Vec<f64>,
    /// Physical parameters before (NaN where the map failed).
    pub physical_before: Vec<f64>,
    /// Physical parameters after.
    pub physical_after: Vec<f64>,
    /// Null runs: which assumptions of the residual tests the residual diagnostics found to hold
    /// on the monitored part (the residual the tests see: whitened when `[tests.whiten]` is on).
    pub diagnostics: DiagnosticFlags,
    /// Fixed-point saturations in the run's detector chain (0 for floating point); the last column.
    pub overflows: u64,
}

/// Per assumption: `Some(true)` holds, `Some(false)` flagged by its check, `None` not diagnosed
/// (fault runs, or too few samples). `runs.csv`: `1`, `0`, empty.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DiagnosticFlags {
    /// White (Ljung–Box).
    pub white: Option<bool>,
    /// Gaussian (Jarque–Bera).
    pub gaussian: Option<bool>,
    /// Constant variance (CUSUM of squares).
    pub constant_variance: Option<bool>,
}

impl DiagnosticFlags {
    /// The columns of `runs.csv`.
    pub const COLUMNS: [&'static str; 3] =
        ["diag_white", "diag_gaussian", "diag_constant_variance"];

    /// The flags of one diagnostics block.
    pub fn of(d: &fdi_tests::diagnostics::ResidualDiagnostics) -> Self {
        DiagnosticFlags {
            white: Some(d.white),
            gaussian: Some(d.gaussian),
            constant_variance: Some(d.constant_variance),
        }
    }

    /// In [`DiagnosticFlags::COLUMNS`] order.
    pub fn values(&self) -> [Option<bool>; 3] {
        [self.white, self.gaussian, self.constant_variance]
    }
}

impl RunRow {
    /// after/before of each physical parameter.
    pub fn physical_ratio(&self) -> Vec<f64> {
        self.physical_after
            .iter()
            .zip(&self.physical_before)
            .map(|(a, b)| a / b)
            .collect()
    }

    /// The sort key of rows in a study.
    pub fn key(&self) -> (usize, u64, RunKind) {
        (self.point, self.run, self.kind)
    }
}

/// The study's column layout.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Layout {
    /// Swept keys.
    pub keys: Vec<String>,
    /// Test names (bank names).
    pub tests: Vec<String>,
    /// Model parameter names.
    pub model: Vec<String>,
    /// Physical parameter names.
    pub physical: Vec<String>,
}

impl Layout {
    /// The CSV header.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["point", "run", "kind"].map(String::from).to_vec();
        h.extend(self.keys.iter().cloned());
        for t in &self.tests {
            for c in TestRow::COLUMNS {
                h.push(format!("{t}_{c}"));
            }
        }
        for w in ["before", "after"] {
            for m in &self.model {
                h.push(format!("{m}_{w}"));
            }
        }
        for w in ["before", "after", "ratio"] {
            for p in &self.physical {
                h.push(format!("{p}_{w}"));
            }
        }
        h.extend(DiagnosticFlags::COLUMNS.map(String::from));
        h.push("overflows".into());
        h
    }

    fn width(&self) -> usize {
        4 + self.keys.len()
            + 6 * self.tests.len()
            + 2 * self.model.len()
            + 3 * self.physical.len()
            + DiagnosticFlags::COLUMNS.len()
    }
}

fn float(v: f64) -> String {
    format!("{v}")
}

/// Writes `runs.csv` row by row: the header on creation, then one row per run with the sweep values
/// of its point (what [`write_csv`] writes, without holding the rows).
pub struct RowWriter<'a, W: Write> {
    w: csv::Writer<W>,
    point_values: &'a [Vec<f64>],
    rec: Vec<String>,
}

impl<'a, W: Write> RowWriter<'a, W> {
    /// Starts `runs.csv` on `out` (writes the header).
    pub fn new(out: W, layout: &Layout, point_values: &'a [Vec<f64>]) -> Result<Self, csv::Error> {
        let mut w = csv::WriterBuilder::new().from_writer(out);
        w.write_record(layout.header())?;
        Ok(RowWriter {
            w,
            point_values,
            rec: Vec::with_capacity(layout.width()),
        })
    }

    /// Writes one row.
    pub fn write(&mut self, r: &RunRow) -> Result<(), csv::Error> {
        let rec = &mut self.rec;
        rec.clear();
        rec.push(r.point.to_string());
        rec.push(r.run.to_string());
        rec.push(r.kind.name().to_string());
        if let Some(v) = self.point_values.get(r.point) {
            rec.extend(v.iter().map(|x| float(*x)));
        }
        for t in &r.tests {
            rec.push(float(t.first_alarm_s));
            rec.push(t.false_alarms.to_string());
            rec.push(t.samples.to_string());
            rec.push(float(t.max_score));
            rec.push(float(t.first_alarm_s_cal));
            rec.push(
                t.false_alarms_cal
                    .map(|x| x.to_string())
                    .unwrap_or_else(|| "NaN".into()),
            );
        }
        for v in r
            .model_before
            .iter()
            .chain(&r.model_after)
            .chain(&r.physical_before)
            .chain(&r.physical_after)
        {
            rec.push(float(*v));
        }
        for v in r.physical_ratio() {
            rec.push(float(v));
        }
        for f in r.diagnostics.values() {
            rec.push(match f {
                Some(true) => "1".into(),
                Some(false) => "0".into(),
                None => String::new(),
            });
        }
        rec.push(r.overflows.to_string());
        self.w.write_record(&*rec)
    }

    /// Flushes and returns the output.
    pub fn finish(self) -> Result<W, csv::Error> {
        self.w.into_inner().map_err(|e| e.into_error().into())
    }
}

/// Writes `runs.csv`: the header, then one row per run with the sweep values of its point.
pub fn write_csv<W: Write>(
    out: W,
    layout: &Layout,
    point_values: &[Vec<f64>],
    rows: &[RunRow],
) -> Result<W, csv::Error> {
    let mut w = RowWriter::new(out, layout, point_values)?;
    for r in rows {
        w.write(r)?;
    }
    w.finish()
}

/// Reads `runs.csv` written by [`write_csv`] row by row, checking the header against `layout`
/// first; every problem names the file and the line. Holds one record at a time.
pub struct RowReader<'a, R: Read> {
    rd: csv::Reader<R>,
    layout: &'a Layout,
    header: Vec<String>,
    file: String,
    rec: csv::StringRecord,
}

impl<'a, R: Read> RowReader<'a, R> {
    /// Opens `input` (named `file` in messages) and checks its header.
    pub fn new(input: R, layout: &'a Layout, file: &str) -> Result<Self, AppError> {
        let mut rd = csv::ReaderBuilder::new().from_reader(input);
        let header: Vec<String> = rd
            .headers()
            .map_err(|e| bad(file, 1, e.to_string()))?
            .iter()
            .map(String::from)
            .collect();
        if header != layout.header() {
            return Err(bad(
                file,
                1,
                "the columns are not those of this study (shard.json and runs.csv disagree)".into(),
            ));
        }
        Ok(RowReader {
            rd,
            layout,
            header,
            file: file.into(),
            rec: csv::StringRecord::new(),
        })
    }

    /// The next row and its line, `None` at the end.
    pub fn next_row(&mut self) -> Result<Option<(u64, RunRow)>, AppError> {
        let more = self.rd.read_record(&mut self.rec).map_err(|e| {
            let line = e.position().map(|p| p.line()).unwrap_or(0);
            bad(&self.file, line, e.to_string())
        })?;
        if !more {
            return Ok(None);
        }
        let line = self.rec.position().map(|p| p.line()).unwrap_or(0);
        parse_row(&self.rec, self.layout, &self.header, &self.file, line).map(|r| Some((line, r)))
    }
}

fn bad(file: &str, line: u64, m: String) -> AppError {
    AppError::Input {
        file: file.into(),
        message: format!("line {line}: {m}"),
    }
}

fn parse_row(
    rec: &csv::StringRecord,
    layout: &Layout,
    header: &[String],
    file: &str,
    line: u64,
) -> Result<RunRow, AppError> {
    let cell = |i: usize| rec.get(i).unwrap_or("");
    let num = |i: usize| -> Result<f64, AppError> {
        cell(i).parse::<f64>().map_err(|_| {
            bad(
                file,
                line,
                format!("column `{}`: `{}` is not a number", header[i], cell(i)),
            )
        })
    };
    let int = |i: usize| -> Result<u64, AppError> {
        cell(i).parse::<u64>().map_err(|_| {
            bad(
                file,
                line,
                format!("column `{}`: `{}` is not a count", header[i], cell(i)),
            )
        })
    };
    let point = int(0)? as usize;
    let run = int(1)?;
    let kind = match cell(2) {
        "fault" => RunKind::Fault,
        "null" => RunKind::Null,
        k => {
            return Err(bad(
                file,
                line,
                format!("kind `{k}` is neither fault nor null"),
            ));
        }
    };
    let mut i = 3 + layout.keys.len();
    let mut tests = Vec::with_capacity(layout.tests.len());
    for _ in &layout.tests {
        tests.push(TestRow {
            first_alarm_s: num(i)?,
            false_alarms: int(i + 1)?,
            samples: int(i + 2)?,
            max_score: num(i + 3)?,
            first_alarm_s_cal: num(i + 4)?,
            false_alarms_cal: if cell(i + 5) == "NaN" {
                None
            } else {
                Some(int(i + 5)?)
            },
        });
        i += 6;
    }
    let mut take = |n: usize| -> Result<Vec<f64>, AppError> {
        let v = (i..i + n).map(&num).collect::<Result<Vec<_>, _>>()?;
        i += n;
        Ok(v)
    };
    let (nm, np) = (layout.model.len(), layout.physical.len());
    let model_before = take(nm)?;
    let model_after = take(nm)?;
    let physical_before = take(np)?;
    let physical_after = take(np)?;
    i += np; // the ratio columns are derived
    let flag = |j: usize| -> Result<Option<bool>, AppError> {
        match cell(i + j) {
            "" => Ok(None),
            "1" => Ok(Some(true)),
            "0" => Ok(Some(false)),
            v => Err(bad(
                file,
                line,
                format!("column `{}`: `{v}` is not 1, 0 or empty", header[i + j]),
            )),
        }
    };
    let diagnostics = DiagnosticFlags {
        white: flag(0)?,
        gaussian: flag(1)?,
        constant_variance: flag(2)?,
    };
    let overflows = int(i + DiagnosticFlags::COLUMNS.len())?; // after the diagnostics columns
    Ok(RunRow {
        point,
        run,
        kind,
        tests,
        model_before,
        model_after,
        physical_before,
        physical_after,
        diagnostics,
        overflows,
    })
}

/// Reads `runs.csv` written by [`write_csv`] with the expected `layout`; every problem names the
/// file and the line.
pub fn read_csv<R: Read>(input: R, layout: &Layout, file: &str) -> Result<Vec<RunRow>, AppError> {
    let mut rd = RowReader::new(input, layout, file)?;
    let mut rows = Vec::new();
    while let Some((_, r)) = rd.next_row()? {
        rows.push(r);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_bit_for_bit() {
        let layout = Layout {
            keys: vec!["fault.R.factor".into()],
            tests: vec!["chi2".into()],
            model: vec!["a0".into()],
            physical: vec!["R".into()],
        };
        let row = RunRow {
            point: 0,
            run: 7,
            kind: RunKind::Null,
            tests: vec![TestRow {
                first_alarm_s: f64::NAN,
                false_alarms: 3,
                samples: 19_901,
                max_score: 0.1 + 0.2,
                first_alarm_s_cal: f64::NAN,
                false_alarms_cal: None,
            }],
            model_before: vec![-0.9575326412727793],
            model_after: vec![1e-300],
            physical_before: vec![f64::NAN],
            physical_after: vec![6.5],
            diagnostics: DiagnosticFlags {
                white: Some(false),
                gaussian: Some(true),
                constant_variance: None,
            },
            overflows: 12,
        };
        let bytes = write_csv(
            Vec::new(),
            &layout,
            &[vec![1.05]],
            std::slice::from_ref(&row),
        )
        .unwrap();
        let back = read_csv(bytes.as_slice(), &layout, "runs.csv").unwrap();
        assert_eq!(back.len(), 1);
        let b = &back[0];
        assert_eq!(b.tests[0].max_score.to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(
            b.model_before[0].to_bits(),
            (-0.9575326412727793f64).to_bits()
        );
        assert_eq!(b.tests[0].false_alarms_cal, None);
        assert!(b.physical_before[0].is_nan());
        assert_eq!(b.physical_after, row.physical_after);
        assert_eq!(b.diagnostics, row.diagnostics);
    }
}
