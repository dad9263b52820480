//! `fdi._fdi`: the compiled half of the `fdi` Python package.
//!
//! Every function here is a thin conversion around the fdi crate's library API (`fdi::api`,
//! `fdi::montecarlo`, `fdi::scenario`, `fdi::plugins`): no numerics of its own, so the numbers are
//! those of the CLI. The pure-Python `fdi/__init__.py` builds the user-facing objects (`Run`,
//! `Study`) from what these return.
//!
//! Long calls run on a worker thread with the GIL released; the calling thread wakes every
//! [`POLL`] to run Python's signal handlers (`Python::check_signals`, so Ctrl-C raises
//! `KeyboardInterrupt`: the worker is cancelled through `fdi::api::Control` and joined, and nothing
//! has been written) and to call the progress callback. A panic in the worker becomes a
//! `RuntimeError`, never an abort.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use fdi::api::{self, Column, Control, Table, TimeSlice};
use fdi::error::AppError;
use fdi::experiment::{Experiment, Overrides};
use fdi::montecarlo::{self as mc, StudyOptions};
use fdi::progress::Progress;
use fdi::recorded::NanPolicy;
use fdi::run::Input;

/// How often the waiting thread checks for signals and reports progress.
const POLL: Duration = Duration::from_millis(20);
/// How often the progress callback is called at most.
const PROGRESS_EVERY: Duration = Duration::from_millis(100);

/// The exception for an fdi error: the classes of `fdi.errors`, with the CLI's message and what
/// is known of where (key, file, line, sample).
fn to_py(py: Python<'_>, e: &AppError) -> PyErr {
    match make_error(py, e) {
        Ok(err) => err,
        Err(err) => err,
    }
}

fn number_after(m: &str, word: &str) -> Option<u64> {
    let i = m.find(word)? + word.len();
    let digits: String = m[i..].chars().take_while(|c| c.is_ascii_digit()).collect();
    digits.parse().ok()
}

fn quoted_key(m: &str) -> Option<String> {
    let s = m.find('`')?;
    let rest = &m[s + 1..];
    let e = rest.find('`')?;
    Some(rest[..e].to_string())
}

fn make_error(py: Python<'_>, e: &AppError) -> PyResult<PyErr> {
    let errors = py.import("fdi.errors")?;
    let kw = PyDict::new(py);
    let inner = match e {
        AppError::InRun {
            source,
            run,
            kind,
            seed,
            ..
        } => {
            kw.set_item("run", *run)?;
            kw.set_item("run_kind", *kind)?;
            kw.set_item("seed", *seed)?;
            source.as_ref()
        }
        e => e,
    };
    let class = match inner {
        AppError::Config {
            file,
            line,
            column,
            message,
        } => {
            kw.set_item("file", file)?;
            kw.set_item("line", *line)?;
            kw.set_item("column", *column)?;
            kw.set_item("key", quoted_key(message))?;
            "ScenarioError"
        }
        AppError::ConfigValue { file, key, .. } => {
            kw.set_item("file", file)?;
            kw.set_item("key", key)?;
            "ScenarioError"
        }
        AppError::Input { file, message } => {
            kw.set_item("file", file)?;
            kw.set_item("line", number_after(message, "line "))?;
            kw.set_item("sample", number_after(message, "sample "))?;
            if let Some(c) = message
                .split_once(" of `")
                .and_then(|(_, r)| r.split_once('`'))
                .map(|(c, _)| c.to_string())
                .or_else(|| {
                    message
                        .split_once("column `")
                        .and_then(|(_, r)| r.split_once('`'))
                        .map(|(c, _)| c.to_string())
                })
            {
                kw.set_item("column", c)?;
            }
            "DataError"
        }
        AppError::Calibration { test, .. } => {
            kw.set_item("key", test)?;
            "InvalidInput"
        }
        other if other.exit_code() == 2 => "InvalidInput",
        _ => "RunError",
    };
    kw.set_item("exit_code", e.exit_code())?;
    let cls = errors.getattr(class)?;
    let obj = cls.call((e.to_string(),), Some(&kw))?;
    Ok(PyErr::from_value(obj))
}

/// Runs `work` on a worker thread with the GIL released; see the module docs.
fn wait<T: Send>(
    py: Python<'_>,
    control: &Control,
    progress: Option<Py<PyAny>>,
    total: u64,
    work: impl FnOnce() -> Result<T, AppError> + Send,
) -> PyResult<T> {
    let (result, interrupt) = py.detach(|| {
        std::thread::scope(|s| {
            // The worker says when it is done, so a short call returns at once (not at the next
            // poll); a panic drops the sender, which also ends the wait.
            let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
            let handle = s.spawn(move || {
                let r = work();
                let _ = done_tx.send(());
                r
            });
            let mut interrupt: Option<PyErr> = None;
            let mut last = Instant::now();
            let mut report = |force: bool| {
                Python::attach(|py| {
                    if interrupt.is_none()
                        && let Err(e) = py.check_signals()
                    {
                        control.cancel();
                        interrupt = Some(e);
                    }
                    if let Some(cb) = &progress
                        && interrupt.is_none()
                        && (force || last.elapsed() >= PROGRESS_EVERY)
                    {
                        last = Instant::now();
                        let done = if force {
                            total
                        } else {
                            control.samples().min(total)
                        };
                        if let Err(e) = cb.bind(py).call1((done, total)) {
                            control.cancel();
                            interrupt = Some(e);
                        }
                    }
                })
            };
            while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = done_rx.recv_timeout(POLL) {
                report(false);
            }
            let r = handle.join();
            if matches!(r, Ok(Ok(_))) {
                report(true);
            }
            (r, interrupt)
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    match result {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, &e)),
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error (please report): a panic in fdi: {what}"
            )))
        }
    }
}

fn table_to_py<'py>(py: Python<'py>, t: Table) -> PyResult<Bound<'py, PyTuple>> {
    let cols = PyList::empty(py);
    for c in t.columns {
        match c {
            Column::Int(v) => cols.append(PyArray1::from_vec(py, v))?,
            Column::Float(v) => cols.append(PyArray1::from_vec(py, v))?,
            Column::Flag(v) => cols.append(PyArray1::from_vec(py, v))?,
            Column::Text(v) => cols.append(PyList::new(py, v)?)?,
        }
    }
    PyTuple::new(py, [PyList::new(py, t.names)?.into_any(), cols.into_any()])
}

fn json_string<T: serde::Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| PyRuntimeError::new_err(format!("internal error: {e}")))
}

/// A scenario document (TOML): `fdi.Scenario` wraps it.
#[pyclass(name = "ScenarioDoc", module = "fdi._fdi")]
#[derive(Clone)]
struct ScenarioDoc {
    sc: fdi::scenario::Scenario,
}

fn to_toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract()?;
            let sub = format!("{key}.{k}");
            t.insert(k, to_toml_value(&x, &sub)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if let Ok(l) = v.try_iter()
        && !v.is_instance_of::<PyString>()
    {
        let mut a = Vec::new();
        for x in l {
            a.push(to_toml_value(&x?, key)?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy scalars and other numbers.
    if let Ok(f) = v.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    Err(PyTypeError::new_err(format!(
        "`{key}`: cannot store a {} in a scenario (bool, int, float, str, list or dict)",
        v.get_type().name()?
    )))
}

fn from_toml_value<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(from_toml_value(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, from_toml_value(py, x)?)?;
            }
            d.into_any()
        }
    })
}

fn key_error(py: Python<'_>, key: &str, origin: &str, message: String) -> PyErr {
    // The scenario's messages start with the key; ConfigValue names it once.
    let message = message
        .strip_prefix(&format!("`{key}` "))
        .map(str::to_string)
        .unwrap_or(message);
    let e = AppError::ConfigValue {
        file: origin.to_string(),
        key: key.to_string(),
        reason: message,
    };
    to_py(py, &e)
}

#[pymethods]
impl ScenarioDoc {
    /// The default scenario (the paper's experiment, SPEC 7).
    #[staticmethod]
    fn default() -> Self {
        ScenarioDoc {
            sc: fdi::scenario::Scenario::default_scenario(),
        }
    }

    /// Parses TOML text (`origin` names it in messages).
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str, origin: &str) -> PyResult<Self> {
        fdi::scenario::Scenario::from_toml(text, origin)
            .map(|sc| ScenarioDoc { sc })
            .map_err(|e| to_py(py, &e))
    }

    /// Reads a scenario file.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        fdi::scenario::Scenario::load(&path)
            .map(|sc| ScenarioDoc { sc })
            .map_err(|e| to_py(py, &e))
    }

    /// An independent copy.
    fn __copy__(&self) -> Self {
        self.clone()
    }

    /// The document as TOML text.
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string(&self.sc.doc)
            .map_err(|e| PyRuntimeError::new_err(format!("internal error: {e}")))
    }

    /// Where the document came from.
    #[getter]
    fn origin(&self) -> String {
        self.sc.origin.clone()
    }

    /// The value at a dotted key, or None.
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.sc.get(key).map(|v| from_toml_value(py, v)).transpose()
    }

    /// Sets the value at a dotted key, checked as the CLI checks a file (types, unknown keys);
    /// on error the document is unchanged. A float on an integer key must be whole (a sweep
    /// point's rule); an int on a float key is stored as a float.
    fn set(&mut self, py: Python<'_>, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = to_toml_value(value, key)?;
        let origin = self.sc.origin.clone();
        let mut tries: Vec<fdi::scenario::Scenario> = Vec::new();
        let mut first_err: Option<PyErr> = None;
        let attempt = |f: &dyn Fn(&mut fdi::scenario::Scenario) -> Result<(), String>| {
            let mut sc = self.sc.clone();
            f(&mut sc).map(|_| sc)
        };
        match &v {
            toml::Value::Float(x) => match attempt(&|sc| sc.set_number(key, *x)) {
                Ok(sc) => tries.push(sc),
                Err(m) => first_err = Some(key_error(py, key, &origin, m)),
            },
            toml::Value::Integer(i) => {
                for c in [toml::Value::Integer(*i), toml::Value::Float(*i as f64)] {
                    match attempt(&|sc| sc.set(key, c.clone())) {
                        Ok(sc) => tries.push(sc),
                        Err(m) => {
                            first_err.get_or_insert_with(|| key_error(py, key, &origin, m));
                        }
                    }
                }
            }
            other => match attempt(&|sc| sc.set(key, other.clone())) {
                Ok(sc) => tries.push(sc),
                Err(m) => first_err = Some(key_error(py, key, &origin, m)),
            },
        }
        for sc in tries {
            match sc.typed() {
                Ok(_) => {
                    self.sc = sc;
                    return Ok(());
                }
                Err(e) => {
                    if first_err.is_none() {
                        // The key that was set is the one to blame (an edited document has no
                        // line to point at).
                        let err = match e {
                            AppError::Config { message, .. } => {
                                key_error(py, key, &origin, format!("is not accepted: {message}"))
                            }
                            e => to_py(py, &e),
                        };
                        let _ = err.value(py).setattr("key", key);
                        first_err = Some(err);
                    }
                }
            }
        }
        Err(first_err.unwrap_or_else(|| PyRuntimeError::new_err("internal error: no attempt")))
    }

    /// Resolves the scenario as `fdi run` does (every value checked); raises on the first problem.
    fn validate(&self, py: Python<'_>) -> PyResult<()> {
        let reg = fdi::plugins::builtin();
        Experiment::resolve(&reg, &self.sc, Overrides::default())
            .map(|_| ())
            .map_err(|e| to_py(py, &e))
    }
}

fn resolve(
    py: Python<'_>,
    reg: &fdi::registry::Registry,
    sc: &ScenarioDoc,
    seed: Option<u64>,
    duration: Option<f64>,
) -> PyResult<Experiment> {
    Experiment::resolve(
        reg,
        &sc.sc,
        Overrides {
            seed,
            duration,
            dt: None,
        },
    )
    .map_err(|e| to_py(py, &e))
}

/// `fdi run` without files: returns (summary JSON, (names, columns)).
#[pyfunction]
#[pyo3(signature = (scenario, seed=None, duration=None, progress=None))]
fn run<'py>(
    py: Python<'py>,
    scenario: &ScenarioDoc,
    seed: Option<u64>,
    duration: Option<f64>,
    progress: Option<Py<PyAny>>,
) -> PyResult<(String, Bound<'py, PyTuple>)> {
    let reg = fdi::plugins::builtin();
    let exp = resolve(py, &reg, scenario, seed, duration)?;
    let control = Control::new();
    let v = wait(py, &control, progress, exp.steps, || {
        api::run_values(&exp, Input::Simulated, Progress::new(true), &control)
    })?;
    Ok((json_string(&v.summary)?, table_to_py(py, v.trajectory)?))
}

/// `fdi estimate` on arrays (contiguous float64, not copied): returns (summary JSON, table).
#[pyfunction]
#[pyo3(signature = (u, y, dt=None, t=None, config=None, nan="error", names=("u".to_string(), "y".to_string()), progress=None, fault_at=None, calibrate_on=None, validate_on=None, w=None))]
#[allow(clippy::too_many_arguments)]
fn estimate<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    dt: Option<f64>,
    t: Option<PyReadonlyArray1<'py, f64>>,
    config: Option<&ScenarioDoc>,
    nan: &str,
    names: (String, String),
    progress: Option<Py<PyAny>>,
    fault_at: Option<f64>,
    calibrate_on: Option<(f64, f64)>,
    validate_on: Option<(f64, f64)>,
    w: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<(String, Bound<'py, PyTuple>)> {
    let nan = match nan {
        "error" => NanPolicy::Error,
        "skip" => NanPolicy::Skip,
        other => {
            return Err(to_py(
                py,
                &AppError::Usage(format!("nan must be \"error\" or \"skip\", got {other:?}")),
            ));
        }
    };
    let contiguous = |what: &str| {
        to_py(
            py,
            &AppError::Usage(format!("`{what}` must be a contiguous float64 array")),
        )
    };
    let us = u.as_slice().map_err(|_| contiguous("u"))?;
    let ys = y.as_slice().map_err(|_| contiguous("y"))?;
    let ts = match &t {
        Some(a) => Some(a.as_slice().map_err(|_| contiguous("t"))?),
        None => None,
    };
    let ws = match &w {
        Some(a) => Some(a.as_slice().map_err(|_| contiguous("w"))?),
        None => None,
    };
    let time = match (ts, dt) {
        (Some(_), Some(_)) => {
            return Err(to_py(py, &AppError::Usage("give dt or t, not both".into())));
        }
        (Some(t), None) => TimeSlice::Column(t),
        (None, Some(dt)) => TimeSlice::Dt(dt),
        (None, None) => return Err(to_py(py, &AppError::Usage("give dt or t".into()))),
    };
    let reg = fdi::plugins::builtin();
    let sc = config.map(|c| c.sc.clone());
    let control = Control::new();
    let total = us.len() as u64;
    let v = wait(py, &control, progress, total, || {
        api::estimate_labelled(
            &reg,
            us,
            ys,
            ws,
            time,
            sc.as_ref(),
            nan,
            (&names.0, &names.1),
            &fdi::recorded::Marks {
                fault_at,
                calibrate_on,
                validate_on,
            },
            &control,
        )
    })?;
    Ok((json_string(&v.summary)?, table_to_py(py, v.trajectory)?))
}

/// A Monte Carlo study (this shard), as computed or read: `fdi.Study` wraps it.
#[pyclass(name = "StudyHandle", module = "fdi._fdi")]
struct StudyHandle {
    study: mc::Study,
}

#[pymethods]
impl StudyHandle {
    /// `summary.json` as JSON text.
    fn summary_json(&self, py: Python<'_>) -> PyResult<String> {
        let s = mc::summary::summary(&self.study).map_err(|e| to_py(py, &e))?;
        json_string(&s)
    }

    /// The rows as (names, columns) — the columns of `runs.csv`.
    fn table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        table_to_py(py, api::study_table(&self.study))
    }

    /// Writes the study's files (runs.csv, summary.json, shard.json, figures) into `out` as one
    /// output set, as `fdi montecarlo --out` does; returns summary JSON.
    #[pyo3(signature = (out, force=false))]
    fn write(&self, py: Python<'_>, out: PathBuf, force: bool) -> PyResult<String> {
        let study = &self.study;
        let s = py
            .detach(|| mc::write(study, &out, force))
            .map_err(|e| to_py(py, &e))?;
        json_string(&s)
    }

    /// (index, count) of this shard.
    #[getter]
    fn shard(&self) -> (u64, u64) {
        self.study.shard
    }

    /// Number of rows.
    fn __len__(&self) -> usize {
        self.study.rows.len()
    }
}

/// `fdi montecarlo` without files.
#[pyfunction]
#[pyo3(signature = (scenario, runs, seed=None, threads=None, shard=(0, 1), progress=None))]
fn montecarlo(
    py: Python<'_>,
    scenario: &ScenarioDoc,
    runs: u64,
    seed: Option<u64>,
    threads: Option<usize>,
    shard: (u64, u64),
    progress: Option<Py<PyAny>>,
) -> PyResult<StudyHandle> {
    let reg = fdi::plugins::builtin();
    if shard.1 == 0 || shard.0 >= shard.1 {
        return Err(to_py(
            py,
            &AppError::Usage(format!(
                "shard: expected (I, N) with 0 ≤ I < N, got ({}, {})",
                shard.0, shard.1
            )),
        ));
    }
    // The study defaults of `fdi montecarlo` (per-run calibration target unless named).
    let mut sc = scenario.sc.clone();
    mc::study_defaults(&mut sc);
    let exp = resolve(py, &reg, &ScenarioDoc { sc }, seed, None)?;
    let opts = StudyOptions {
        runs,
        threads,
        shard,
        progress: Progress::new(true),
        engine: mc::Engine::default(),
    };
    let points = mc::points(&reg, &exp).map_err(|e| to_py(py, &e))?.len() as u64;
    let mine = (0..runs).filter(|i| i % shard.1 == shard.0).count() as u64;
    let total = 2 * mine * points * exp.steps;
    let control = Control::new();
    let study = wait(py, &control, progress, total, || {
        mc::simulate_with(&reg, &exp, &opts, &control)
    })?;
    Ok(StudyHandle { study })
}

/// `fdi merge` without files: the merged study.
#[pyfunction]
#[pyo3(signature = (dirs, allow_mixed_versions=false))]
fn merge(py: Python<'_>, dirs: Vec<PathBuf>, allow_mixed_versions: bool) -> PyResult<StudyHandle> {
    py.detach(|| mc::merge(&dirs, allow_mixed_versions))
        .map(|study| StudyHandle { study })
        .map_err(|e| to_py(py, &e))
}

/// Reads a study folder written by `fdi montecarlo` or `Study.write`.
#[pyfunction]
fn read_study(py: Python<'_>, dir: PathBuf) -> PyResult<StudyHandle> {
    mc::read(&dir)
        .map(|study| StudyHandle { study })
        .map_err(|e| to_py(py, &e))
}

/// `fdi discretize` as JSON text.
#[pyfunction]
fn discretize(py: Python<'_>, num: Vec<f64>, den: Vec<f64>, dt: f64) -> PyResult<String> {
    let d = api::discretize(&num, &den, dt).map_err(|e| to_py(py, &e))?;
    json_string(&d)
}

/// `fdi plugins --json` as JSON text.
#[pyfunction]
fn plugins() -> PyResult<String> {
    json_string(&fdi::plugins::builtin().infos())
}

/// The default scenario as commented TOML (`fdi scenario --print-default`).
#[pyfunction]
fn default_toml() -> &'static str {
    fdi::scenario::DEFAULT_TOML
}

/// The fdi crate's version.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _fdi(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<ScenarioDoc>()?;
    m.add_class::<StudyHandle>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(read_study, m)?)?;
    m.add_function(wrap_pyfunction!(discretize, m)?)?;
    m.add_function(wrap_pyfunction!(plugins, m)?)?;
    m.add_function(wrap_pyfunction!(default_toml, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
