"""Bad input becomes the right exception with the CLI's message and where it is: wrong dtype,
wrong shape, NaN without nan="skip", mismatched lengths, unknown keys, values out of range."""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from conftest import SHORT


def data(n=3000):
    rng = np.random.default_rng(3)
    u = np.sign(rng.standard_normal(n))
    y = np.convolve(u, [0.0, 0.1, 0.05])[:n]
    return u, y


def test_error_classes():
    assert issubclass(fdi.InvalidInput, ValueError)
    assert issubclass(fdi.ScenarioError, fdi.InvalidInput)
    assert issubclass(fdi.DataError, fdi.InvalidInput)
    assert issubclass(fdi.RunError, RuntimeError)
    assert issubclass(fdi.InvalidInput, fdi.FdiError)


def test_wrong_dtype():
    u, y = data()
    with pytest.raises(TypeError, match=r"`y` must hold real numbers.*complex128"):
        fdi.estimate(u, y.astype(complex), dt=1e-4)
    with pytest.raises(TypeError, match=r"`u` must hold real numbers.*<U"):
        fdi.estimate(u.astype(str), y, dt=1e-4)
    # Integers and float32 are converted (a copy); float64 is read in place.
    fdi.estimate(u.astype(np.int64), y, dt=1e-4, config=SHORT)


def test_wrong_shape():
    u, y = data()
    with pytest.raises(fdi.DataError, match=r"`u` must be one-dimensional, got shape \(1500, 2\)") as e:
        fdi.estimate(u.reshape(1500, 2), y, dt=1e-4)
    assert e.value.column == "u"


def test_mismatched_lengths():
    u, y = data()
    with pytest.raises(fdi.DataError, match=r"`u` has 3000 samples and `y` has 2999") as e:
        fdi.estimate(u, y[:-1], dt=1e-4)
    assert e.value.exit_code == 2
    with pytest.raises(fdi.DataError, match=r"`t` has 10 samples and `u` has 3000"):
        fdi.estimate(u, y, t=np.arange(10.0))


def test_nan_without_skip_names_the_sample():
    u, y = data()
    y[1717] = np.nan
    with pytest.raises(fdi.DataError) as e:
        fdi.estimate(u, y, dt=1e-4)
    assert e.value.sample == 1717 and e.value.column == "y"
    assert 'sample 1717 of `y`: value NaN is not finite; pass nan="skip"' in str(e.value)
    u[5] = np.inf
    with pytest.raises(fdi.DataError) as e:
        fdi.estimate(u, y, dt=1e-4)
    assert e.value.sample == 5 and e.value.column == "u"
    run = fdi.estimate(u, y, dt=1e-4, nan="skip", config=SHORT)
    assert run.summary["missing_samples"] == 2
    with pytest.raises(fdi.InvalidInput, match=r'nan must be "error" or "skip", got "drop"'):
        fdi.estimate(u, y, dt=1e-4, nan="drop")


def test_time_base():
    u, y = data()
    t = np.arange(3000) * 1e-4
    t[100] = t[99]
    with pytest.raises(fdi.DataError, match="not increasing") as e:
        fdi.estimate(u, y, t=t)
    assert e.value.sample == 100
    with pytest.raises(fdi.InvalidInput, match="dt must be a finite number > 0, got -1"):
        fdi.estimate(u, y, dt=-1.0)
    with pytest.raises(fdi.InvalidInput, match="give dt or t"):
        fdi.estimate(u, y)


def test_too_short_for_the_reference_window():
    u, y = data(500)
    # The record, not the scenario, is blamed: its 500 samples end before the reference window.
    with pytest.raises(fdi.DataError, match=r"500 rows at dt = 1e-4 s .*fewer than `tests.reference_end`"):
        fdi.estimate(u, y, dt=1e-4)


def test_unknown_key_is_refused_and_leaves_the_scenario_unchanged():
    sc = fdi.Scenario.default()
    before = sc.to_toml()
    with pytest.raises(fdi.ScenarioError, match=r"unknown field `factr`") as e:
        sc["fault.R.factr"] = 1.5
    assert e.value.key == "fault.R.factr"
    assert sc.to_toml() == before
    with pytest.raises(fdi.ScenarioError, match=r"unknown field `tset`"):
        sc["tset.x"] = 1
    with pytest.raises(KeyError):
        sc["fault.R.nothing"]


def test_wrong_type_and_out_of_range_values():
    sc = fdi.Scenario.default()
    with pytest.raises(fdi.ScenarioError) as e:
        sc["run.dt"] = "fast"
    assert e.value.key == "run.dt"
    with pytest.raises(fdi.ScenarioError, match="takes whole numbers, got 2.5"):
        sc["run.seed"] = 2.5
    sc["fault.R.factor"] = 2  # an int on a float key is stored as a float
    assert sc["fault.R.factor"] == 2.0
    sc["run.dt"] = -1e-4  # types are fine; the value is checked when resolved
    with pytest.raises(fdi.ScenarioError) as e:
        sc.validate()
    assert e.value.key == "run.dt" and "run.dt" in str(e.value)
    with pytest.raises(fdi.ScenarioError) as e:
        fdi.run(sc)
    assert e.value.key == "run.dt"


def test_scenario_text_errors_name_the_line():
    with pytest.raises(fdi.ScenarioError) as e:
        fdi.Scenario.from_toml("[run]\ndt = 1e-4\nduraton = 3\n")
    assert e.value.line == 3 and "duraton" in str(e.value)
    with pytest.raises(fdi.ScenarioError) as e:
        fdi.Scenario.from_toml("[run\n")
    assert e.value.line == 1


def test_study_and_discretize_arguments():
    sc = fdi.Scenario.from_toml(SHORT)
    with pytest.raises(fdi.InvalidInput, match="--runs must be"):
        fdi.montecarlo(sc, 0)
    with pytest.raises(fdi.InvalidInput, match="shard"):
        fdi.montecarlo(sc, 2, shard="2/2")
    with pytest.raises(fdi.InvalidInput, match="shard"):
        fdi.montecarlo(sc, 2, shard="x")
    with pytest.raises(fdi.InvalidInput, match=r"`den`: item 2 `NaN` is not finite"):
        fdi.discretize([1.0], [1.0, float("nan")], 0.1)
    with pytest.raises(fdi.InvalidInput, match="`num`: the list is empty"):
        fdi.discretize([], [1.0, 1.0], 0.1)
    with pytest.raises(fdi.DataError):
        fdi.read_study("/nonexistent/study")
