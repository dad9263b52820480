"""fdi — fault detection and isolation by recursive estimation in the delta operator.

The Python face of the fdi Rust crates (PyO3 + maturin). Everything runs the crates' own code, so
the numbers are those of the ``fdi`` command line, bit for bit:

>>> import fdi
>>> sc = fdi.Scenario.default()              # the paper's experiment (SPEC 7)
>>> sc["run.duration"] = 2.0
>>> run = fdi.run(sc)                         # summary.json and trajectory.csv, as values
>>> run.summary["isolated"]
['R', 'L0']
>>> run.trajectory["a1"][-1]                  # doctest: +SKIP
48.9...

* :class:`Scenario` — the scenario TOML (``Scenario.default()``, ``from_toml``, ``sc[key] = v``).
* :func:`run` — one simulated run → :class:`Run` (``.summary``, ``.trajectory``, ``.to_pandas()``).
* :func:`estimate` — the pipeline on your recorded arrays (numpy, pandas) → :class:`Run`.
* :func:`montecarlo`, :func:`merge`, :func:`read_study` → :class:`Study` (``.runs``, ``.summary``).
* :func:`discretize` — zero-order hold, z and δ forms; :func:`plugins` — what is registered.

Long calls release the GIL and stop on Ctrl-C (``KeyboardInterrupt``; nothing is written). Pass
``progress=True`` for a tqdm bar (if tqdm is installed) or a callable ``f(done, total)``. Errors are
the classes of :mod:`fdi.errors` (bad input is a ``ValueError`` subclass with ``key`` / ``sample``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _fdi
from .errors import DataError, FdiError, InvalidInput, RunError, ScenarioError

__all__ = [
    "Scenario",
    "Run",
    "Study",
    "run",
    "estimate",
    "montecarlo",
    "merge",
    "read_study",
    "discretize",
    "plugins",
    "default_toml",
    "FdiError",
    "InvalidInput",
    "ScenarioError",
    "DataError",
    "RunError",
    "__version__",
]

__version__: str = _fdi.version()

PathLike = Union[str, "os.PathLike[str]"]
Progress = Union[bool, Callable[[int, int], Any], None]


class Scenario:
    """A scenario: the TOML document ``fdi run`` reads (keys in docs/scenario-format.md).

    ``sc["fault.R.factor"] = 1.5`` sets a dotted key with the CLI's checks (type, unknown key:
    :class:`ScenarioError` with ``key``); values are range-checked when the scenario is run or
    :meth:`validate` is called. ``sc[key]`` reads a value (``KeyError`` if absent).
    """

    __slots__ = ("_doc",)

    def __init__(self, _doc: "_fdi.ScenarioDoc") -> None:
        self._doc = _doc

    @classmethod
    def default(cls) -> "Scenario":
        """The default scenario: the paper's experiment (``fdi scenario --print-default``)."""
        return cls(_fdi.ScenarioDoc.default())

    @classmethod
    def from_toml(cls, text_or_path: Union[str, "os.PathLike[str]"]) -> "Scenario":
        """A scenario from TOML text, or from a file when given a path (or a one-line string naming
        an existing file)."""
        if isinstance(text_or_path, os.PathLike):
            return cls(_fdi.ScenarioDoc.load(os.fspath(text_or_path)))
        if not isinstance(text_or_path, str):
            raise TypeError(
                f"from_toml takes TOML text or a path, got {type(text_or_path).__name__}"
            )
        if "\n" not in text_or_path and "=" not in text_or_path and os.path.isfile(text_or_path):
            return cls(_fdi.ScenarioDoc.load(text_or_path))
        return cls(_fdi.ScenarioDoc.from_toml(text_or_path, "<string>"))

    def to_toml(self) -> str:
        """The document as TOML text (comments are not kept)."""
        return self._doc.to_toml()

    @property
    def origin(self) -> str:
        """Where the document came from (a file name, ``<string>``, ``default scenario``)."""
        return self._doc.origin

    def get(self, key: str, default: Any = None) -> Any:
        """The value at a dotted key, or ``default``."""
        v = self._doc.get(key)
        return default if v is None else v

    def __getitem__(self, key: str) -> Any:
        v = self._doc.get(key)
        if v is None:
            raise KeyError(key)
        return v

    def __setitem__(self, key: str, value: Any) -> None:
        self._doc.set(key, value)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self._doc.get(key) is not None

    def validate(self) -> None:
        """Resolve the scenario as ``fdi run`` does; raises :class:`ScenarioError` on a bad value."""
        self._doc.validate()

    def copy(self) -> "Scenario":
        """An independent copy."""
        return Scenario(self._doc.__copy__())

    def __repr__(self) -> str:
        return f"<fdi.Scenario from {self.origin}>"


def _scenario(s: Union[Scenario, str, "os.PathLike[str]", None]) -> Scenario:
    if s is None:
        return Scenario.default()
    if isinstance(s, Scenario):
        return s
    if isinstance(s, (str, os.PathLike)):
        return Scenario.from_toml(s)
    raise TypeError(f"expected a Scenario, TOML text or a path, got {type(s).__name__}")


def _progress(progress: Progress, what: str) -> Tuple[Optional[Callable[[int, int], Any]], Any]:
    if not progress:
        return None, None
    if callable(progress):
        return progress, None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is optional
        return None, None
    bar = tqdm(desc=what, unit="sample", unit_scale=True, leave=False)

    def update(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.update(done - bar.n)

    return update, bar


def _call(what: str, progress: Progress, f: Callable[[Optional[Callable[[int, int], Any]]], Any]) -> Any:
    cb, bar = _progress(progress, what)
    try:
        return f(cb)
    finally:
        if bar is not None:
            bar.close()


def _columns(table: Tuple[List[str], List[Any]]) -> Dict[str, np.ndarray]:
    names, cols = table
    return {n: (np.asarray(c) if isinstance(c, list) else c) for n, c in zip(names, cols)}


class Run:
    """One run's results: what ``fdi run`` / ``fdi estimate`` write, as values.

    ``summary``: the content of ``summary.json`` (a dict); ``trajectory``: the columns of
    ``trajectory.csv`` (name → numpy array: ``k`` uint64, alarms bool, the rest float64).
    """

    __slots__ = ("summary", "trajectory")

    def __init__(self, summary: Dict[str, Any], trajectory: Dict[str, np.ndarray]) -> None:
        self.summary = summary
        self.trajectory = trajectory

    def to_pandas(self) -> "Any":
        """The trajectory as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.trajectory)

    def __repr__(self) -> str:
        p = self.summary.get("plugins", {})
        return (
            f"<fdi.Run {self.summary.get('samples')} samples, plant {p.get('plant')}, "
            f"isolated {self.summary.get('isolated')}>"
        )


def run(
    scenario: Union[Scenario, str, "os.PathLike[str]", None] = None,
    *,
    seed: Optional[int] = None,
    duration: Optional[float] = None,
    progress: Progress = False,
) -> Run:
    """Run a scenario once (``fdi run``; the default scenario is ``fdi reproduce``) and return its
    summary and trajectory without writing files. ``seed`` / ``duration`` override the scenario's
    (as ``fdi reproduce --seed --duration``)."""
    sc = _scenario(scenario)
    summary, table = _call(
        "run", progress, lambda cb: _fdi.run(sc._doc, seed=seed, duration=duration, progress=cb)
    )
    return Run(json.loads(summary), _columns(table))


def _array(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in "fiu":
        raise TypeError(
            f"`{name}` must hold real numbers (a float or integer array), got dtype {a.dtype}"
        )
    if a.ndim != 1:
        raise DataError(
            f"arrays: `{name}` must be one-dimensional, got shape {a.shape}",
            exit_code=2,
            file="arrays",
            column=name,
        )
    # No copy for a contiguous float64 array: the Rust side reads it in place.
    return np.ascontiguousarray(a, dtype=np.float64)


def estimate(
    u: Any,
    y: Any,
    dt: Optional[float] = None,
    t: Any = None,
    config: Union[Scenario, str, "os.PathLike[str]", None] = None,
    nan: str = "error",
    *,
    progress: Progress = False,
    fault_at: Optional[float] = None,
    calibrate_on: Optional[Tuple[float, float]] = None,
    validate_on: Optional[Tuple[float, float]] = None,
    w: Any = None,
) -> Run:
    """The structure, estimator and residual tests on recorded data (``fdi estimate``), bit for bit.

    ``u`` is the applied input, ``y`` the measured output (1-D, equally long; numpy arrays, pandas
    Series or sequences — contiguous float64 arrays are read without a copy). Give the sampling
    period ``dt`` (s) or a time array ``t`` (strictly increasing, uniform to 1e-6 relative).
    ``config`` supplies the plant / structure / estimator / tests / report settings (its ``[fault]``
    onset, if any, marks where "before" ends). ``nan="skip"`` marks samples with a NaN or inf
    missing; the default refuses them (:class:`DataError` with ``sample``). Recorded data has no
    fault unless one is marked: ``fault_at`` (s, ``--fault-at``), ``[recorded] fault_at`` or the
    config's ``[fault]`` onset. ``calibrate_on=(t0, t1)`` (``--calibrate-on T0..T1``) takes the
    thresholds from that fault-free segment by a block bootstrap and checks them on the rest
    (``summary["calibration_segment"]``); ``validate_on=(t0, t1)`` (``--validate-on``) scores
    the identified model on that held-out segment (``summary["validation"]``: one-step and
    simulation fit in per cent, as MATLAB's ``compare``). ``w`` is the recorded excitation (the
    known signal added to the controller output, ``--excitation``; as long as ``u``), from which
    ``estimator.kind = "iv"`` builds its instruments; a non-finite ``w`` follows ``nan``. See
    docs/recorded-data.md.
    """
    names = (
        str(getattr(u, "name", None) or "u"),
        str(getattr(y, "name", None) or "y"),
    )
    ua, ya = _array(u, "u"), _array(y, "y")
    ta = None if t is None else _array(t, "t")
    wa = None if w is None else _array(w, "w")
    cfg = None if config is None else _scenario(config)._doc
    if dt is not None:
        dt = float(dt)
    summary, table = _call(
        "estimate",
        progress,
        lambda cb: _fdi.estimate(
            ua,
            ya,
            dt=dt,
            t=ta,
            config=cfg,
            nan=nan,
            names=names,
            progress=cb,
            fault_at=None if fault_at is None else float(fault_at),
            calibrate_on=None
            if calibrate_on is None
            else (float(calibrate_on[0]), float(calibrate_on[1])),
            validate_on=None
            if validate_on is None
            else (float(validate_on[0]), float(validate_on[1])),
            w=wa,
        ),
    )
    return Run(json.loads(summary), _columns(table))


class Study:
    """A Monte Carlo study (or one shard of it): ``runs`` (one row per run, the columns of
    ``runs.csv``), ``summary`` (``summary.json``), :meth:`write` (the CLI's files, byte for byte)."""

    __slots__ = ("_h", "_summary", "_columns")

    def __init__(self, _handle: "_fdi.StudyHandle") -> None:
        self._h = _handle
        self._summary: Optional[Dict[str, Any]] = None
        self._columns: Optional[Dict[str, np.ndarray]] = None

    @property
    def summary(self) -> Dict[str, Any]:
        """The content of ``summary.json``."""
        if self._summary is None:
            self._summary = json.loads(self._h.summary_json())
        return self._summary

    @property
    def columns(self) -> Dict[str, np.ndarray]:
        """The rows as columns (name → array), in ``runs.csv``'s order."""
        if self._columns is None:
            self._columns = _columns(self._h.table())
        return self._columns

    @property
    def runs(self) -> np.ndarray:
        """The rows as a structured numpy array (fields: the columns of ``runs.csv``)."""
        cols = self.columns
        return np.rec.fromarrays(list(cols.values()), names=list(cols.keys()))

    def to_pandas(self) -> "Any":
        """The rows as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.columns)

    @property
    def shard(self) -> Tuple[int, int]:
        """(index, count) of this shard; (0, 1) for a whole or merged study."""
        return self._h.shard

    def write(self, out: "PathLike", force: bool = False) -> Dict[str, Any]:
        """Write runs.csv, summary.json, shard.json (and sweep.csv, the figures) into ``out`` as one
        output set — the bytes ``fdi montecarlo`` / ``fdi merge`` write. Returns the summary."""
        return json.loads(self._h.write(os.fspath(out), force))

    def __len__(self) -> int:
        return len(self._h)

    def __repr__(self) -> str:
        i, n = self.shard
        return f"<fdi.Study {len(self)} runs, shard {i}/{n}>"


def _shard(shard: Union[None, str, Sequence[int]]) -> Tuple[int, int]:
    if shard is None:
        return (0, 1)
    if isinstance(shard, str):
        a, sep, b = shard.partition("/")
        try:
            if not sep:
                raise ValueError
            return (int(a), int(b))
        except ValueError:
            raise InvalidInput(
                f"shard: expected \"I/N\" with 0 ≤ I < N (e.g. \"0/4\"), got {shard!r}", exit_code=2
            ) from None
    i, n = shard
    return (int(i), int(n))


def montecarlo(
    scenario: Union[Scenario, str, "os.PathLike[str]", None],
    runs: int,
    *,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    shard: Union[None, str, Sequence[int]] = None,
    out: Optional["PathLike"] = None,
    force: bool = False,
    progress: Progress = False,
) -> Study:
    """A Monte Carlo study (``fdi montecarlo``): ``runs`` fault and ``runs`` fault-free runs per
    sweep point. The same rows for any ``threads`` and sharding (``shard="I/N"`` or ``(I, N)``).
    With ``out``, the study is also written there (only once it finished)."""
    sc = _scenario(scenario)
    h = _call(
        "montecarlo",
        progress,
        lambda cb: _fdi.montecarlo(
            sc._doc, int(runs), seed=seed, threads=threads, shard=_shard(shard), progress=cb
        ),
    )
    study = Study(h)
    if out is not None:
        study._summary = study.write(out, force)
    return study


def merge(
    dirs: Iterable["PathLike"],
    *,
    allow_mixed_versions: bool = False,
    out: Optional["PathLike"] = None,
    force: bool = False,
) -> Study:
    """Combine shard folders into exactly the unsharded study (``fdi merge``)."""
    study = Study(_fdi.merge([os.fspath(d) for d in dirs], allow_mixed_versions))
    if out is not None:
        study._summary = study.write(out, force)
    return study


def read_study(dir: "PathLike") -> Study:
    """Read a study folder written by ``fdi montecarlo`` or :meth:`Study.write`."""
    return Study(_fdi.read_study(os.fspath(dir)))


def discretize(num: Sequence[float], den: Sequence[float], dt: float) -> Dict[str, Any]:
    """Zero-order-hold discretisation of num(s)/den(s) (descending powers of s) at period ``dt``
    (``fdi discretize``): ``{"z": {"num", "den"}, "delta": {"num", "den"}, ...}`` with numpy
    coefficient arrays (monic denominators, descending powers)."""
    d = json.loads(
        _fdi.discretize(
            [float(x) for x in np.asarray(num, dtype=float).ravel()],
            [float(x) for x in np.asarray(den, dtype=float).ravel()],
            float(dt),
        )
    )
    for form in ("z", "delta"):
        for part in ("num", "den"):
            d[form][part] = np.asarray(d[form][part], dtype=np.float64)
    return d


def plugins() -> List[Dict[str, Any]]:
    """Every registered plant, structure, estimator and residual test with its table at the
    defaults (``fdi plugins --json``)."""
    return json.loads(_fdi.plugins())


def default_toml() -> str:
    """The default scenario as commented TOML (``fdi scenario --print-default``)."""
    return _fdi.default_toml()
