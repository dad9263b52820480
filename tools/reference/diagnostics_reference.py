#!/usr/bin/env python3
"""Independent reference values for fdi-tests' residual diagnostics (fdi-tests/src/diagnostics.rs).

Writes fdi-tests/tests/data/diagnostics_reference.json: a few fixed series (seeded numpy draws,
written with repr() so they round-trip exactly) and, for each, the values of
* statsmodels.tsa.stattools.acf(x, nlags=L, adjusted=False, fft=False, alpha=0.05): the sample
  autocorrelation and the half-width of its Bartlett 95 % band (confint[:, 1] - acf);
* statsmodels.stats.diagnostic.acorr_ljungbox(x, lags=[h], model_df=p): Ljung-Box Q and its
  chi2(h - p) p-value, for the lag rule h = min(10 + p, n // 5) used by fdi;
* statsmodels.stats.stattools.jarque_bera(x): JB, its chi2(2) p-value, skewness and kurtosis;
* the fourth-moment-corrected CUSUM of squares of Sanso, Arago and Carrion (2004), kappa_1
  (= the Inclan-Tiao (1994) statistic sqrt(T/2) max|D_k| under Gaussian kurtosis), computed here in
  numpy from its definition, with the asymptotic p-value scipy.special.kolmogorov(kappa_1)
  (the survival function of sup|Brownian bridge|), and the argmax k (1-based).
* scipy.special.kolmogorov at a few points.

Usage: /tmp/venv/bin/python tools/reference/diagnostics_reference.py   (from the repository root)
"""
import json
import os
import platform

import numpy as np
import scipy
import statsmodels
from scipy import special
from statsmodels.stats.diagnostic import acorr_ljungbox
from statsmodels.stats.stattools import jarque_bera
from statsmodels.tsa.stattools import acf

OUT = os.path.join(os.path.dirname(__file__), "..", "..", "fdi-tests", "tests", "data")


def series():
    rng = np.random.default_rng(20261215)
    out = []
    out.append(("white_500", rng.normal(0.0, 2.5e-3, 500), 0))
    e = rng.normal(0.0, 1.0, 400)
    x = np.empty(400)
    x[0] = e[0]
    for k in range(1, 400):
        x[k] = 0.8 * x[k - 1] + e[k]
    out.append(("ar1_0.8_400", x + 3.0, 0))
    out.append(("ar1_0.8_400_model_df_2", x + 3.0, 2))
    s = np.linspace(0.7, 1.3, 300)
    out.append(("drift_300", s * rng.normal(0.0, 1.0, 300), 0))
    out.append(("student_t3_250", rng.standard_t(3, 250), 0))
    out.append(("short_37", rng.normal(1.0, 0.1, 37), 1))
    return out


def cusum_of_squares(x):
    d = x - x.mean()
    d2 = d * d
    c = np.cumsum(d2)
    t = len(x)
    s2 = c[-1] / t
    w4 = np.mean((d2 - s2) ** 2)
    k = np.arange(1, t + 1)
    b = c - k / t * c[-1]
    i = int(np.argmax(np.abs(b)))
    stat = abs(b[i]) / np.sqrt(t * w4)
    return float(stat), i + 1


def main():
    cases = []
    for name, x, p in series():
        n = len(x)
        nlags = int(min(10 * np.log10(n), n - 1))
        r, conf = acf(x, nlags=nlags, adjusted=False, fft=False, alpha=0.05)
        h = min(10 + p, n // 5)
        lb = acorr_ljungbox(x, lags=[h], model_df=p)
        jb, jbp, skew, kurt = jarque_bera(x)
        cs, arg = cusum_of_squares(x)
        cases.append({
            "name": name,
            "x": [float(v) for v in x],
            "fitted_params": p,
            "acf_lags": nlags,
            "acf": [float(v) for v in r],
            "bartlett_half_width": [float(v) for v in (conf[:, 1] - r)],
            "ljung_box_lags": h,
            "ljung_box_q": float(lb["lb_stat"].iloc[0]),
            "ljung_box_p": float(lb["lb_pvalue"].iloc[0]),
            "jarque_bera": float(jb),
            "jarque_bera_p": float(jbp),
            "skewness": float(skew),
            "kurtosis": float(kurt),
            "cusum_of_squares": cs,
            "cusum_of_squares_argmax": arg,
            "cusum_of_squares_p": float(special.kolmogorov(cs)),
        })
    kol = [[float(v), float(special.kolmogorov(v))] for v in [0.2, 0.5, 0.8, 1.0, 1.224, 1.358, 1.628, 2.5, 4.0]]
    doc = {
        "generated_by": "tools/reference/diagnostics_reference.py",
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     "scipy": scipy.__version__, "statsmodels": statsmodels.__version__},
        "cases": cases,
        "kolmogorov_sf": kol,
    }
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, "diagnostics_reference.json"), "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
