"""Against independent Python tools (versions pinned in python/requirements-test.txt):
scipy.signal.cont2discrete for the ZOH discretisation, scipy.stats for the tests' nominal
thresholds (SPEC 5), statsmodels' Clopper-Pearson interval for detection and per-run false-alarm
probabilities of a study."""

from __future__ import annotations

import numpy as np
import pytest
import scipy
import statsmodels
from scipy import signal, stats
from statsmodels.stats.proportion import proportion_confint

import fdi
from conftest import SHORT


def test_pinned_versions():
    # requirements-test.txt pins these; the tolerances below were set with them.
    assert scipy.__version__ == "1.17.1"
    assert statsmodels.__version__ == "0.15.0"


def delta_to_z(p: np.ndarray, dt: float, order: int) -> np.ndarray:
    """T^order · p((z − 1)/T) for p(δ) in descending powers: the z polynomial of a δ polynomial."""
    out = np.zeros(1)
    for c in p:  # Horner in δ = (z − 1)/T
        out = np.polyadd(np.polymul(out, [1.0 / dt, -1.0 / dt]), [c])
    return out * dt**order


CASES = [
    ([1.0], [1.0, 3.0, 2.0], 0.01),
    ([2.0, 1.0], [1.0, 0.5, 4.0, 1.5], 1e-3),
    # The MLV's current loop scale: 1/(L0 s + R) at the paper's T.
    ([1.0], [0.033, 7.0], 1e-4),
    ([1.0, 0.0], [1.0, 2.0, 100.0], 0.05),
]


@pytest.mark.parametrize("num,den,dt", CASES)
def test_discretize_matches_scipy_cont2discrete(num, den, dt):
    d = fdi.discretize(num, den, dt)
    zn, zd, _ = signal.cont2discrete((num, den), dt, method="zoh")
    zn = np.atleast_1d(np.squeeze(zn))
    zn, zd = zn / zd[0], zd / zd[0]
    # Both keep the numerator as long as the denominator (leading zeros included).
    assert len(d["z"]["num"]) == len(zn) and len(d["z"]["den"]) == len(zd)
    # scipy's own error: its numerator is a difference of characteristic polynomials (ss2tf) with
    # coefficients of the size of the denominator's, so its absolute error is a few ulps of
    # max|den| — far above the relative error of the tiny numerator coefficients at small T.
    tol = 64 * np.finfo(float).eps * np.max(np.abs(zd))
    np.testing.assert_allclose(d["z"]["den"], zd, rtol=0, atol=tol)
    np.testing.assert_allclose(d["z"]["num"], zn, rtol=0, atol=tol)
    # The δ form is the same transfer function: T^n N(δ), T^n D(δ) at δ = (z − 1)/T are the z form.
    order = len(d["delta"]["den"]) - 1
    back_den = delta_to_z(d["delta"]["den"], dt, order)
    back_num = delta_to_z(d["delta"]["num"], dt, order)
    lead = back_den[0]
    np.testing.assert_allclose(back_den / lead, zd, rtol=0, atol=tol)
    back_num = np.concatenate([np.zeros(len(zn) - len(back_num)), back_num])  # polyadd trims
    np.testing.assert_allclose(back_num / lead, zn, rtol=0, atol=tol)


@pytest.fixture(scope="module")
def short_run():
    return fdi.run(fdi.Scenario.from_toml(SHORT))


def test_nominal_thresholds_are_scipy_quantiles(short_run):
    s = short_run.summary
    alpha, n = 0.1, 100
    n_ref = round((0.15 - 0.05) / 1e-4)
    # χ² with σ̂0 estimated on N_ref samples: β/n ~ F(n, N_ref − 1) exactly (SPEC 5).
    chi2 = s["tests"]["chi2"]["threshold_nominal"]
    np.testing.assert_allclose(
        [chi2["lower"], chi2["upper"]],
        [n * stats.f.ppf(alpha / 2, n, n_ref - 1), n * stats.f.ppf(1 - alpha / 2, n, n_ref - 1)],
        rtol=1e-12,
    )
    fisher = s["tests"]["fisher"]["threshold_nominal"]
    np.testing.assert_allclose(
        [fisher["lower"], fisher["upper"]],
        [stats.f.ppf(alpha / 2, n - 1, n_ref - 1), stats.f.ppf(1 - alpha / 2, n - 1, n_ref - 1)],
        rtol=1e-12,
    )
    student = s["tests"]["student"]["threshold_nominal"]
    q = stats.t.ppf(1 - alpha / 2, n - 1)
    np.testing.assert_allclose([student["lower"], student["upper"]], [-q, q], rtol=1e-12)


def test_clopper_pearson_matches_statsmodels():
    sc = fdi.Scenario.from_toml(SHORT)
    study = fdi.montecarlo(sc, 6, seed=11)
    # summary.json's conventions: "Clopper-Pearson 95 %".
    assert "Clopper-Pearson 95 %" in study.summary["conventions"]["detection_rate"]
    conf = 0.95
    checked = 0
    for point in study.summary["points"]:
        for name, t in point["tests"].items():
            for th in (t["nominal"], t.get("calibrated")):
                if th is None:
                    continue
                for count, nobs, ci in [
                    (th["detected_runs"], th["fault_runs"], th["detection_rate_ci95"]),
                    (
                        round(th["p_false_alarm_per_run"] * th["null_runs"]),
                        th["null_runs"],
                        th["p_false_alarm_per_run_ci95"],
                    ),
                ]:
                    lo, hi = proportion_confint(count, nobs, alpha=1 - conf, method="beta")
                    np.testing.assert_allclose(ci, [lo, hi], rtol=1e-10, atol=1e-14, err_msg=name)
                    checked += 1
    assert checked >= 12
