"""The Python API gives the CLI's results bit for bit: run, estimate, montecarlo (+ merge),
discretize, plugins. The CLI writes shortest round-trip floats, so parsing its files gives the
exact bits; study files are compared byte for byte."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import fdi
from conftest import cli


def read_csv(path: Path) -> dict:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [r[j] for r in body] for j, name in enumerate(header)}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values, NaN where NaN, and the same sign of zero."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return (
        a.shape == b.shape
        and np.array_equal(a, b, equal_nan=True)
        and np.array_equal(np.signbit(a), np.signbit(b))
    )


def assert_trajectory(run: fdi.Run, path: Path) -> None:
    text = read_csv(path)
    assert list(text) == list(run.trajectory), "the columns of trajectory.csv"
    for name, cells in text.items():
        got = run.trajectory[name]
        if got.dtype == np.bool_:
            assert [int(c) for c in cells] == got.astype(int).tolist(), name
        elif got.dtype == np.uint64:
            assert [int(c) for c in cells] == got.tolist(), name
        else:
            assert same_bits(np.array([float(c) for c in cells]), got), name


def test_run_is_fdi_run(fdi_bin, short_toml, tmp_path):
    out = tmp_path / "cli"
    cli(fdi_bin, "run", short_toml, "--out", out, "--quiet")
    run = fdi.run(fdi.Scenario.from_toml(short_toml))
    assert run.summary == json.loads((out / "summary.json").read_text())
    assert_trajectory(run, out / "trajectory.csv")
    assert len(run.trajectory["k"]) == 3000
    assert "R" in run.summary["isolated"]


@pytest.fixture()
def recording(short_toml):
    """Recorded data: the simulated plant's input and output (with its noise)."""
    run = fdi.run(fdi.Scenario.from_toml(short_toml))
    return run.trajectory["t"], run.trajectory["dv"], run.trajectory["y"]


def write_recording(path: Path, t, u, y, nan_at=None):
    with open(path, "w") as f:
        f.write("t,dv,y\n")
        for i, (a, b, c) in enumerate(zip(t, u, y)):
            # repr(float) round-trips: the CLI reads back exactly these values.
            f.write(f"{float(a)!r},{float(b)!r},{'' if i == nan_at else repr(float(c))}\n")


@pytest.mark.parametrize("time_column", [False, True])
def test_estimate_is_fdi_estimate(fdi_bin, short_toml, tmp_path, recording, time_column):
    t, u, y = recording
    data = tmp_path / "rec.csv"
    write_recording(data, t, u, y)
    out = tmp_path / "cli"
    time_args = ["--time", "t"] if time_column else ["--dt", "1e-4"]
    cli(fdi_bin, "estimate", "--data", data, "--input", "dv", "--output", "y", *time_args,
        "--config", short_toml, "--out", out, "--quiet")
    sc = fdi.Scenario.from_toml(short_toml)
    if time_column:
        run = fdi.estimate(u, y, t=t, config=sc)
    else:
        run = fdi.estimate(u, y, dt=1e-4, config=sc)
    assert run.summary == json.loads((out / "summary.json").read_text())
    assert_trajectory(run, out / "trajectory.csv")


def test_estimate_skip_is_fdi_estimate_nan_skip(fdi_bin, short_toml, tmp_path, recording):
    t, u, y = recording
    data = tmp_path / "rec.csv"
    write_recording(data, t, u, y, nan_at=1234)
    out = tmp_path / "cli"
    cli(fdi_bin, "estimate", "--data", data, "--input", "dv", "--output", "y", "--dt", "1e-4",
        "--nan", "skip", "--config", short_toml, "--out", out, "--quiet")
    y = y.copy()
    y[1234] = np.nan
    run = fdi.estimate(u, y, dt=1e-4, nan="skip", config=short_toml)
    assert run.summary["missing_samples"] == 1
    assert run.summary == json.loads((out / "summary.json").read_text())
    assert_trajectory(run, out / "trajectory.csv")


def test_estimate_marks_are_the_flags(fdi_bin, short_toml, tmp_path, recording):
    """fault_at= and calibrate_on= are --fault-at and --calibrate-on, bit for bit."""
    t, u, y = recording
    data = tmp_path / "rec.csv"
    write_recording(data, t, u, y)
    out = tmp_path / "cli"
    cli(fdi_bin, "estimate", "--data", data, "--input", "dv", "--output", "y", "--dt", "1e-4",
        "--fault-at", "0.22", "--calibrate-on", "0.15..0.2", "--validate-on", "0.25..0.3",
        "--config", short_toml, "--out", out, "--quiet")
    run = fdi.estimate(u, y, dt=1e-4, config=short_toml, fault_at=0.22, calibrate_on=(0.15, 0.2),
                       validate_on=(0.25, 0.3))
    assert run.summary == json.loads((out / "summary.json").read_text())
    seg = run.summary["calibration_segment"]
    assert seg["samples"] == 500 and set(seg["tests"]) == {"chi2", "fisher", "student"}
    assert run.summary["validation"]["samples"] == 500
    assert_trajectory(run, out / "trajectory.csv")


def test_estimate_excitation_is_fdi_estimate_excitation(fdi_bin, short_toml, tmp_path):
    """w= is --excitation, and an instrumental-variable estimator on a simulated run's recording
    (with its excitation) computes exactly the run's estimates."""
    toml = tmp_path / "iv.toml"
    toml.write_text(short_toml.read_text() + '\n[estimator]\nkind = "iv"\n[estimator.iv]\nwarmup = 0.1\n')
    sim = fdi.run(fdi.Scenario.from_toml(toml))
    t, u, y, w = (sim.trajectory[c] for c in ("t", "dv", "y", "w"))
    data = tmp_path / "rec.csv"
    with open(data, "w") as f:
        f.write("t,dv,y,w\n")
        for row in zip(t, u, y, w):
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    out = tmp_path / "cli"
    cli(fdi_bin, "estimate", "--data", data, "--input", "dv", "--output", "y", "--dt", "1e-4",
        "--excitation", "w", "--config", toml, "--out", out, "--quiet")
    run = fdi.estimate(u, y, dt=1e-4, config=toml, w=w)
    assert run.summary == json.loads((out / "summary.json").read_text())
    assert run.summary["model"]["after"] == sim.summary["model"]["after"]
    with pytest.raises(fdi.DataError, match="excitation"):
        fdi.estimate(u, y, dt=1e-4, config=toml)
    with pytest.raises(fdi.DataError, match="`w` has 10 samples"):
        fdi.estimate(u, y, dt=1e-4, config=toml, w=w[:10])


STUDY_FILES = ["runs.csv", "summary.json", "shard.json"]


def test_montecarlo_and_merge_are_the_cli_bytes(fdi_bin, short_toml, tmp_path):
    out = tmp_path / "cli"
    cli(fdi_bin, "montecarlo", short_toml, "--runs", 3, "--seed", 5, "--threads", 2,
        "--out", out, "--quiet")
    sc = fdi.Scenario.from_toml(short_toml)
    study = fdi.montecarlo(sc, 3, seed=5, threads=1, out=tmp_path / "py")
    for f in STUDY_FILES:
        assert (tmp_path / "py" / f).read_bytes() == (out / f).read_bytes(), f
    assert study.summary == json.loads((out / "summary.json").read_text())
    # The rows as columns are runs.csv's.
    text = read_csv(out / "runs.csv")
    assert list(text) == list(study.columns)
    for name, cells in text.items():
        got = study.columns[name]
        if got.dtype.kind in "U":
            assert cells == got.tolist(), name
        else:
            # (the residual-diagnostics flags leave a cell empty where not diagnosed: NaN here)
            vals = [float(c) if c != "" else float("nan") for c in cells]
            assert same_bits(np.array(vals), got.astype(np.float64)), name
    assert len(study.runs) == 6 and study.runs["kind"].tolist() == ["fault", "null"] * 3
    # Two shards merged are the unsharded study, byte for byte.
    dirs = []
    for i in range(2):
        d = tmp_path / f"shard{i}"
        s = fdi.montecarlo(sc, 3, seed=5, shard=f"{i}/2")
        assert s.shard == (i, 2)
        s.write(d)
        dirs.append(d)
    fdi.merge(dirs, out=tmp_path / "merged")
    for f in STUDY_FILES:
        assert (tmp_path / "merged" / f).read_bytes() == (out / f).read_bytes(), f
    back = fdi.read_study(out)
    assert back.summary == study.summary


@pytest.mark.parametrize(
    "num,den,dt",
    [([1.0], [1.0, 3.0, 2.0], 0.01), ([2.0, 1.0], [1.0, 0.5, 4.0, 1.5], 1e-3)],
)
def test_discretize_is_fdi_discretize(fdi_bin, num, den, dt):
    r = cli(fdi_bin, "discretize", "--num", ",".join(map(repr, num)),
            "--den", ",".join(map(repr, den)), "--dt", repr(dt))
    want = json.loads(r.stdout)
    got = fdi.discretize(num, den, dt)
    assert set(got) == set(want)
    for form in ("z", "delta"):
        for part in ("num", "den"):
            assert same_bits(got[form][part], np.array(want[form][part])), (form, part)
    assert got["z_unreliable"] == want["z_unreliable"]
    assert got["dt"] == want["dt"] and got["method"] == "zoh"


def test_plugins_are_fdi_plugins(fdi_bin):
    r = cli(fdi_bin, "plugins", "--json")
    assert fdi.plugins() == json.loads(r.stdout)
    kinds = {p["kind"] for p in fdi.plugins()}
    assert kinds == {"plant", "structure", "estimator", "test"}


def test_default_scenario_is_the_cli_default(fdi_bin):
    r = cli(fdi_bin, "scenario", "--print-default")
    assert fdi.default_toml() == r.stdout
    # to_toml round-trips the document.
    sc = fdi.Scenario.default()
    again = fdi.Scenario.from_toml(sc.to_toml())
    assert again.to_toml() == sc.to_toml()
    assert sc["run.dt"] == 1e-4 and sc["fault.R.factor"] == 1.9
