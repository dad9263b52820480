#!/usr/bin/env python3
"""Independent reference values for fdi-delta's ZOH discretisation (SPEC 1).

For a handful of continuous SISO transfer functions b(s)/a(s) (descending powers) and sampling periods
dt this script writes, to fdi-delta/tests/data/zoh_reference.json:

* "scipy": scipy.signal.cont2discrete((num, den), dt, method="zoh") — the z transfer function as scipy
  computes it (tf2ss -> expm of the augmented matrix -> ss2tf), normalised to a monic denominator and a
  numerator of the same length as the denominator;
* "z" and "delta": the same ZOH model computed in 120-digit arithmetic with mpmath (controllable
  canonical realisation, exp of the augmented matrix [[A, B], [0, 0]]*dt by Taylor series with scaling
  and squaring, characteristic polynomials by Faddeev-LeVerrier), then rounded to double. The delta
  transfer function is the exact substitution z = 1 + dt*delta of the z one (SPEC 1), done in 120 digits.
  These are the reference values the Rust test compares to at relative 1e-10 or better.
* "stiff_systems": stiff SISO systems with a finite zero (poles spread over 2-6 decades) and a double
  pole at -1e6, each at dt = 1e-6, 1e-4, 1e-2. For these the delta transfer function is computed a
  second, independent way, directly in the delta operator as SPEC 1 prescribes: Omega by its Taylor
  series with scaling and doubling, A_delta = A Omega, B_delta = Omega B, den = det(x I - A_delta),
  num = det(x I - A_delta + B_delta C) - den + D den (Faddeev-LeVerrier; the subtraction cancels at
  most ~30 digits here, harmless at 120). The two paths must agree to 1e-90 ("delta_paths_rel"), the
  whole computation is repeated at 90 digits and must agree to 1e-70 ("mp_self_check_rel"), and the delta DC gain
  num[n]/den[n] must equal the continuous b_n/a_n to 1e-100 (ZOH preserves the DC gain exactly).
  Also recorded: componentwise relative condition numbers of every delta coefficient with respect to
  relative perturbations of the given s coefficients ("delta_num_cond", "delta_den_cond":
  sum_i |d c_k / d p_i| |p_i| / |c_k|, by central differences of size 1e-50 at 120 digits). The "z"
  values keep tiny coefficients such as 1.4e-87 (double pole at -1e6, dt = 1e-4) that a double
  computation cannot resolve.

scipy's ss2tf forms the numerator as poly(A - B C) + (D - 1) poly(A), which cancels digits when the
numerator coefficients are much smaller than the denominator's (z form at small dt: numerator ~ dt^n).
The header records how far scipy is from the mpmath values ("scipy_vs_mp_rel"), so the Rust test can
also check scipy's values to the accuracy scipy actually reaches.

Usage: python3 tools/reference/zoh_reference.py  (from the repository root)
"""
import json
import os
import platform
import sys

import mpmath as mp
import numpy as np
import scipy
from scipy import signal

WORK_DPS = 120  # working precision of every reference value
CHECK_DPS = 90  # the stiff cases are recomputed at this precision; the difference is recorded
mp.mp.dps = WORK_DPS

# MLV constants (SPEC 2.1)
KI, KZ, M, R, L0 = 44.0, 58000.0, 3.0, 7.0, 0.033
A0 = -KZ / M
A1 = KI**2 / (M * R)
B0 = -KI / (M * L0)
TM = L0 / R


def paper_tf():
    # b0 / ((s + 1/Tm)(s^2 + a1 s + a0)), the expansion done in double (the Rust test builds the same
    # double coefficients with the same formula, so both discretise identical inputs).
    p = 1.0 / TM
    den = [1.0, A1 + p, A0 + p * A1, p * A0]
    return [B0], den


def full3_linearised_tf():
    # SPEC 3.3 linearised: d0 / (s^3 + c2 s^2 + c1 s + c0)
    c2 = R / L0
    c1 = -KZ / M + KI**2 / (M * L0)
    c0 = -KZ * R / (M * L0)
    d0 = -KI / (M * L0)
    return [d0], [1.0, c2, c1, c0]


SYSTEMS = [
    ("first_order", [1.0], [1.0, 2.0], 0.1),
    ("first_order_biproper", [1.0, 1.0], [1.0, 5.0], 0.1),
    ("second_order_zero", [1.0, 3.0], [1.0, 2.0, 10.0], 0.05),
    ("double_integrator", [1.0], [1.0, 0.0, 0.0], 0.01),
    ("third_order_nonmonic", [2.0, 1.0, 5.0], [2.0, 8.0, 12.0, 8.0], 0.02),
    ("fourth_order", [0.5, 0.0, 3.0], [1.0, 1.2, 5.0, 2.0, 1.5], 0.1),
    ("paper_dt1e-4", *paper_tf(), 1e-4),
    ("paper_dt1e-3", *paper_tf(), 1e-3),
    ("full3_linearised_dt1e-4", *full3_linearised_tf(), 1e-4),
]


def mp_expm(Mx):
    """exp(Mx) for an mpmath matrix: Taylor series after scaling by 2^s, then s squarings."""
    n = Mx.rows
    norm = max(sum(abs(Mx[i, j]) for j in range(n)) for i in range(n))
    s = 0
    while norm > 0.5:
        norm /= 2
        s += 1
    X = Mx / (mp.mpf(2) ** s)
    E = mp.eye(n)
    term = mp.eye(n)
    for k in range(1, 200):
        term = term * X / k
        E = E + term
        if max(abs(term[i, j]) for i in range(n) for j in range(n)) < mp.mpf(10) ** (-mp.mp.dps - 10):
            break
    for _ in range(s):
        E = E * E
    return E


def charpoly(A):
    """Faddeev-LeVerrier: det(xI - A) = x^n + c[1] x^(n-1) + ... + c[n] (returns [1, c1, ..., cn])."""
    n = A.rows
    c = [mp.mpf(1)]
    Mk = mp.zeros(n, n)
    I = mp.eye(n)
    for k in range(1, n + 1):
        Mk = A * Mk + c[-1] * I
        ck = -sum((A * Mk)[i, i] for i in range(n)) / k
        c.append(ck)
    return c


def mp_zoh_tf(num, den, dt):
    num = [mp.mpf(x) for x in num]
    den = [mp.mpf(x) for x in den]
    lead = den[0]
    den = [x / lead for x in den]
    num = [x / lead for x in num]
    n = len(den) - 1
    num = [mp.mpf(0)] * (n + 1 - len(num)) + num  # pad to n + 1
    d = num[0]
    # controllable canonical form
    A = mp.zeros(n, n)
    for j in range(n):
        A[0, j] = -den[j + 1]
    for i in range(1, n):
        A[i, i - 1] = 1
    B = mp.zeros(n, 1)
    B[0, 0] = 1
    C = mp.zeros(1, n)
    for j in range(n):
        C[0, j] = num[j + 1] - den[j + 1] * d
    Maug = mp.zeros(n + 1, n + 1)
    for i in range(n):
        for j in range(n):
            Maug[i, j] = A[i, j] * dt
        Maug[i, n] = B[i, 0] * dt
    E = mp_expm(Maug)
    Phi = mp.zeros(n, n)
    Gam = mp.zeros(n, 1)
    for i in range(n):
        for j in range(n):
            Phi[i, j] = E[i, j]
        Gam[i, 0] = E[i, n]
    den_z = charpoly(Phi)
    # numerator: C adj(zI - Phi) Gam + d det(zI - Phi) = det(zI - Phi + Gam C) - det(zI - Phi) + d den
    pc = charpoly(Phi - Gam * C)
    num_z = [pc[i] - den_z[i] + d * den_z[i] for i in range(n + 1)]
    return num_z, den_z


def z_to_delta(p, dt, n):
    """p(z) of degree <= n (descending, length n+1) -> p(1 + dt*delta)/dt^n, descending."""
    # Taylor shift at 1: coefficients of p(1 + x), ascending in x
    asc = list(reversed(p))
    m = len(asc)
    out = [mp.mpf(0)] * m
    for k in range(m):
        # coefficient of x^k in p(1 + x) = sum_j binom(j, k) asc[j]
        out[k] = sum(mp.binomial(j, k) * asc[j] for j in range(k, m))
    # delta^k coefficient = out[k] * dt^k / dt^n
    res = [out[k] * mp.mpf(dt) ** k / mp.mpf(dt) ** n for k in range(m)]
    return list(reversed(res))


def _poly_from_roots(roots):
    """Monic polynomial with the given real roots, expanded in double (as the Rust tests do)."""
    p = [1.0]
    for r in roots:
        q = [0.0] * (len(p) + 1)
        for i, c in enumerate(p):
            q[i] += c
            q[i + 1] -= r * c
        p = q
    return p


def _mul(a, b):
    c = [0.0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            c[i + j] += x * y
    return c


# Stiff systems with a finite zero (issue 11): name, num_s, den_s (double coefficients, expanded in
# double; the reference is exact for these doubles).
STIFF = [
    # (s + 1)/((s + 1e4)(s + 1)(s + 1e-2)): a zero cancelling a pole (non-minimal realisation)
    ("stiff3_zero_cancel", [1.0, 1.0], _poly_from_roots([-1e4, -1.0, -1e-2])),
    # (s + 2)/((s + 1e4)(s + 1)(s + 1e-2))
    ("stiff3_zero", [1.0, 2.0], _poly_from_roots([-1e4, -1.0, -1e-2])),
    # (s + 10)/((s + 1e3)(s + 1e5))
    ("stiff2_zero10", [1.0, 10.0], _poly_from_roots([-1e3, -1e5])),
    # poles over 6 decades, zero near the slow pole: (s + 1.1e-3)/((s + 1e-3)(s + 1)(s + 1e3))
    ("stiff3_spread6_zero_near_slow", [1.0, 1.1e-3], _poly_from_roots([-1e-3, -1.0, -1e3])),
    # fourth order, two zeros, a lightly damped pair: (s + 0.5)(s + 20)/((s + 0.1)(s^2 + 30 s + 2500)(s + 1e5))
    (
        "stiff4_two_zeros",
        _mul([1.0, 0.5], [1.0, 20.0]),
        _mul(_mul(_poly_from_roots([-0.1, -1e5]), [1.0, 30.0, 2500.0]), [1.0]),
    ),
    # double pole at -1e6 with a zero: (s + 1e3)/(s + 1e6)^2 (z denominator [1, -2e^(-1e6 dt), e^(-2e6 dt)])
    ("double_pole_1e6_zero", [1.0, 1e3], _poly_from_roots([-1e6, -1e6])),
]
STIFF_DTS = [1e-6, 1e-4, 1e-2]


def _canonical(num, den):
    num = [mp.mpf(x) for x in num]
    den = [mp.mpf(x) for x in den]
    lead = den[0]
    den = [x / lead for x in den]
    num = [x / lead for x in num]
    n = len(den) - 1
    num = [mp.mpf(0)] * (n + 1 - len(num)) + num
    d = num[0]
    A = mp.zeros(n, n)
    for j in range(n):
        A[0, j] = -den[j + 1]
    for i in range(1, n):
        A[i, i - 1] = 1
    B = mp.zeros(n, 1)
    B[0, 0] = 1
    C = mp.zeros(1, n)
    for j in range(n):
        C[0, j] = num[j + 1] - den[j + 1] * d
    return A, B, C, d, n


def mp_omega(A, dt):
    """Omega = sum_k (A dt)^k/(k+1)! by the series at dt/2^s, then Omega(2h) = Omega(h) + E Omega(h)/2,
    E(2h) = 2E + E^2 with E = A h Omega(h) (the doublings of fdi-delta's zoh.rs, done in mpmath)."""
    n = A.rows
    dt = mp.mpf(dt)
    norm = max(sum(abs(A[i, j]) for j in range(n)) for i in range(n)) * dt
    s = 0
    while norm > 0.5:
        norm /= 2
        s += 1
    h = dt / mp.mpf(2) ** s
    Ah = A * h
    om = mp.eye(n)
    term = mp.eye(n)
    for k in range(1, 400):
        term = term * Ah / (k + 1)
        om = om + term
        if max(abs(term[i, j]) for i in range(n) for j in range(n)) < mp.mpf(10) ** (-mp.mp.dps - 10):
            break
    else:
        raise RuntimeError("Omega series did not converge")
    E = Ah * om
    for _ in range(s):
        om = om + E * om / 2
        E = 2 * E + E * E
    return om


def mp_zoh_delta_direct(num, den, dt):
    """The delta transfer function from (A Omega, Omega B, C, D) (no z form involved)."""
    A, B, C, d, n = _canonical(num, den)
    om = mp_omega(A, dt)
    Ad = A * om
    Bd = om * B
    den_d = charpoly(Ad)
    pc = charpoly(Ad - Bd * C)
    num_d = [pc[i] - den_d[i] + d * den_d[i] for i in range(n + 1)]
    return num_d, den_d


def _cond(num, den, dt, base_num, base_den):
    """Componentwise relative condition numbers of the delta coefficients w.r.t. the s coefficients."""
    h = mp.mpf(10) ** -50
    kn = [mp.mpf(0)] * len(base_num)
    kd = [mp.mpf(0)] * len(base_den)
    params = [("num", i) for i in range(len(num))] + [("den", i) for i in range(len(den))]
    for which, i in params:
        vals = num if which == "num" else den
        if vals[i] == 0:
            continue
        res = []
        for sgn in (1, -1):
            nn = [mp.mpf(x) for x in num]
            dd = [mp.mpf(x) for x in den]
            tgt = nn if which == "num" else dd
            tgt[i] = tgt[i] * (1 + sgn * h)
            res.append(mp_zoh_delta_direct(nn, dd, dt))
        (n1, d1), (n2, d2) = res
        for k in range(len(base_num)):
            kn[k] += abs(n1[k] - n2[k]) / (2 * h)
            kd[k] += abs(d1[k] - d2[k]) / (2 * h)
    cn = [float(kn[k] / abs(base_num[k])) if base_num[k] != 0 else None for k in range(len(base_num))]
    cd = [float(kd[k] / abs(base_den[k])) if base_den[k] != 0 else None for k in range(len(base_den))]
    return cn, cd


def _max_rel(a, b):
    """max_k |a_k - b_k| / |b_k| over b_k != 0 (mp numbers)."""
    m = mp.mpf(0)
    for x, y in zip(a, b):
        if y != 0:
            m = max(m, abs(x - y) / abs(y))
        elif x != 0:
            m = max(m, abs(x))
    return m


def stiff_case(name, num, den, dt):
    num_d, den_d = mp_zoh_delta_direct(num, den, dt)
    num_z, den_z = mp_zoh_tf(num, den, dt)
    n = len(den_z) - 1
    via_z = (z_to_delta(num_z, dt, n), z_to_delta(den_z, dt, n))
    paths = max(_max_rel(via_z[0], num_d), _max_rel(via_z[1], den_d))
    assert paths < mp.mpf(10) ** -90, (name, dt, paths)
    dc_s = mp.mpf(num[-1]) / mp.mpf(den[-1])
    dc_d = num_d[-1] / den_d[-1]
    assert abs(dc_d - dc_s) <= mp.mpf(10) ** -100 * abs(dc_s), (name, dt, dc_d, dc_s)
    with mp.workdps(CHECK_DPS):
        n2, d2 = mp_zoh_delta_direct(num, den, dt)
    self_check = max(_max_rel(n2, num_d), _max_rel(d2, den_d))
    assert self_check < mp.mpf(10) ** -70, (name, dt, self_check)
    cn, cd = _cond(num, den, dt, num_d, den_d)
    return {
        "name": f"{name}_dt{dt:g}",
        "num_s": num,
        "den_s": den,
        "dt": dt,
        "z": {"num": [float(x) for x in num_z], "den": [float(x) for x in den_z]},
        "delta": {"num": [float(x) for x in num_d], "den": [float(x) for x in den_d]},
        "dc_gain": float(dc_s),
        "delta_num_cond": cn,
        "delta_den_cond": cd,
        "delta_paths_rel": float(paths),
        "mp_self_check_rel": float(self_check),
    }


def scipy_tf(num, den, dt):
    numd, dend, _ = signal.cont2discrete((num, den), dt, method="zoh")
    numd = np.atleast_2d(numd)[0]
    dend = np.asarray(dend, dtype=float)
    lead = dend[0]
    numd = numd / lead
    dend = dend / lead
    n = len(dend) - 1
    numd = np.concatenate([np.zeros(n + 1 - len(numd)), numd])
    return [float(x) for x in numd], [float(x) for x in dend]


def rel_to_max(a, b):
    scale = max(abs(x) for x in b)
    if scale == 0:
        return 0.0
    return max(abs(x - y) for x, y in zip(a, b)) / scale


def main():
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out_path = os.path.join(root, "fdi-delta", "tests", "data", "zoh_reference.json")
    systems = []
    for name, num, den, dt in SYSTEMS:
        num_z, den_z = mp_zoh_tf(num, den, dt)
        n = len(den_z) - 1
        num_d = z_to_delta(num_z, dt, n)
        den_d = z_to_delta(den_z, dt, n)
        zn = [float(x) for x in num_z]
        zd = [float(x) for x in den_z]
        sn, sd = scipy_tf(num, den, dt)
        systems.append(
            {
                "name": name,
                "num_s": num,
                "den_s": den,
                "dt": dt,
                "z": {"num": zn, "den": zd},
                "delta": {"num": [float(x) for x in num_d], "den": [float(x) for x in den_d]},
                "scipy": {"num": sn, "den": sd},
                "scipy_vs_mp_rel": {"num": rel_to_max(sn, zn), "den": rel_to_max(sd, zd)},
            }
        )
    stiff = []
    for name, num, den in STIFF:
        for dt in STIFF_DTS:
            c = stiff_case(name, num, den, dt)
            stiff.append(c)
            worst = max(x for x in c["delta_num_cond"] if x is not None)
            print(f"{c['name']:40s} delta num cond {worst:.2e}  paths {c['delta_paths_rel']:.1e}  "
                  f"self-check {c['mp_self_check_rel']:.1e}")
    doc = {
        "generator": "tools/reference/zoh_reference.py",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "mpmath": mp.__version__,
        "mp_dps": mp.mp.dps,
        "mp_check_dps": CHECK_DPS,
        "conventions": "descending powers; denominators monic; numerators padded with leading zeros "
        "to the denominator's length; 'z' and 'delta' are 120-digit mpmath values rounded to double, "
        "'scipy' is scipy.signal.cont2discrete(method='zoh'); scipy_vs_mp_rel is max|scipy - mp| / "
        "max|mp| per vector",
        "systems": systems,
        "stiff_systems": stiff,
    }
    with open(out_path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    for s in systems:
        print(f"{s['name']:28s} scipy vs mp: num {s['scipy_vs_mp_rel']['num']:.2e} den {s['scipy_vs_mp_rel']['den']:.2e}")
    print("wrote", out_path, file=sys.stderr)


if __name__ == "__main__":
    main()
