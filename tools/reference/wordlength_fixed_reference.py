#!/usr/bin/env python3
"""Independent reference values for the fixed-point coefficient study (`fdi wordlength --fixed`,
`fdi::wordlength::fixed`), issue 17's coefficient word-length table and the rounded forgetting factor.

Question 1 (coefficient word length): the `paper` MLV model (poles -212.1, -192.6, +100.4 1/s) at
T in {1, 0.1, 0.01} ms is written in a realisation's coefficients; each coefficient is rounded to
nearest to a two's-complement fixed-point word of W bits (sign included); how far do the continuous
poles move (worst |p_hat - p|/|p|), and what is the smallest W with an error <= 1e-3?

Coefficient sets and binary points (a Q format with I integer bits keeps F = W - 1 - I fraction
bits and represents [-2^I, 2^I - 2^-F]; I may be negative for small numbers):

* `z_q`      z polynomial prod(z - e^{p T}), monic (the leading 1 is not stored), one Q format for
             all stored coefficients: the smallest I at which every rounded coefficient fits;
* `delta_q`  delta polynomial prod(d - (e^{p T} - 1)/T), monic, one Q format;
* `rho_q`    the same in rho = delta/2^k (k = 8): coefficient j of d^(n-j) divided by 2^(j k)
             (exact), one Q format; rounded, multiplied back (exact), roots in delta;
* `delta_b`  delta polynomial, one binary point per coefficient (each its own smallest I);
* `z_b`      z polynomial, one binary point per coefficient;
* `phi_q`    state-space transition matrix Phi = expm(A T) of the physical realisation x = [dz,
             dz', di], entry by entry, one Q format for all nine entries;
* `phi_b`    the same, one binary point per entry (a zero entry stays zero).

Poles of the rounded coefficients: mpmath.polyroots (extra precision), continuous poles log(z)/T,
log(1 + T d)/T (eigenvalues of (Phi_rounded - I)/T for Phi), paired with the exact ones by nearest
distance. Everything in 80 digits; the rounding is done on exact rationals (Fraction), ties away
from zero (none occurs).

Question 2 (forgetting factor): the shift RLS stores lambda_z = 1 - lambda T; rounded to a Q(W-1)
fraction (Q15: W = 16, Q31: W = 32) it realises lambda_eff = (1 - round(lambda_z))/T. The delta RLS
stores lambda itself (lambda = 5 1/s, exact in any format with >= 3 integer bits).

Output: fdi/tests/data/wordlength_fixed.json.  Run: python3 tools/reference/wordlength_fixed_reference.py
"""
import json
import sys
from fractions import Fraction
from pathlib import Path

import mpmath as mp

mp.mp.dps = 80

# fdi's PaperModel, exact as f64 (the Rust test checks the bits), as in wordlength_reference.py.
DEN = ["1.0", "304.31168831168833", "222.22222222222263", "-4101010.101010101"]
A = [
    ["0.0", "1.0", "0.0"],
    ["19333.333333333332", "-92.19047619047619", "-14.666666666666666"],
    ["0.0", "0.0", "-212.12121212121212"],
]
DTS = [1e-3, 1e-4, 1e-5]
WS = list(range(8, 65))
RHO_K = 8
TOL = 1e-3
LAMBDA = 5.0


def exact(x: str):
    return mp.mpf(float(x))


def frac(x) -> Fraction:
    x = mp.mpf(x)
    if x == 0:
        return Fraction(0)
    m, e = abs(x).man_exp  # |x| = m * 2**e exactly (man_exp drops the sign)
    q = Fraction(int(m)) * (Fraction(2) ** int(e))
    return q if x > 0 else -q


def round_int(q: Fraction) -> int:
    """Round to nearest, ties away from zero (exact; as twofloat's round — no tie occurs here)."""
    f = abs(q).numerator // abs(q).denominator
    if abs(q) - f >= Fraction(1, 2):
        f += 1
    return f if q >= 0 else -f


def quantize(x: Fraction, w: int, i: int):
    """x rounded to W bits with I integer bits, or None if it does not fit."""
    f = w - 1 - i
    n = round_int(x * (Fraction(2) ** f))
    if n < -(2 ** (w - 1)) or n > 2 ** (w - 1) - 1:
        return None
    return Fraction(n) / (Fraction(2) ** f)


def smallest_i(values, w):
    """The smallest I at which every value rounds into W bits."""
    nz = [v for v in values if v != 0]
    if not nz:
        return 0
    top = max(abs(v) for v in nz)
    # start a little below floor(log2 |top|) + 1 and go up
    i = int(mp.floor(mp.log(mp.mpf(top.numerator) / top.denominator, 2))) - 1
    while True:
        if all(quantize(v, w, i) is not None for v in values):
            return i
        i += 1


def round_one_q(values, w):
    i = smallest_i(values, w)
    return [quantize(v, w, i) for v in values], [i] * len(values)


def round_per_coefficient(values, w):
    out, ints = [], []
    for v in values:
        if v == 0:
            out.append(Fraction(0))
            ints.append(0)
            continue
        i = smallest_i([v], w)
        out.append(quantize(v, w, i))
        ints.append(i)
    return out, ints


def expand(roots):
    p = [mp.mpc(1)]
    for r in roots:
        q = [mp.mpc(0)] * (len(p) + 1)
        for k, a in enumerate(p):
            q[k] += a
            q[k + 1] -= a * r
        p = q
    return [mp.re(a) for a in p]


def charpoly(M):
    n = M.rows
    c = [mp.mpf(1)]
    Mk = mp.zeros(n, n)
    for k in range(1, n + 1):
        Mk = M * Mk + c[-1] * mp.eye(n)
        c.append(-sum((M * Mk)[i, i] for i in range(n)) / k)
    return c


def roots(coeffs):
    return mp.polyroots(coeffs, maxsteps=2000, extraprec=600)


def worst(exact_pairs, rounded, to_pole):
    used = [False] * len(rounded)
    out = mp.mpf(0)
    for r, p in exact_pairs:
        j = min((j for j in range(len(rounded)) if not used[j]), key=lambda j: abs(rounded[j] - r))
        used[j] = True
        x = rounded[j]
        if to_pole is None:
            pole = x
        else:
            pole = to_pole(x)
        out = max(out, abs(pole - p) / abs(p))
    return out


def as_json(x):
    x = mp.mpf(x)
    return float(x) if mp.isfinite(x) else "inf"


def main():
    den = [exact(x) for x in DEN]
    A_ = mp.matrix([[exact(x) for x in row] for row in A])
    s_poles = roots([a / den[0] for a in den])
    a_poles = roots(charpoly(A_))
    sweep = []
    table = []
    for dt_f in DTS:
        T = mp.mpf(dt_f)
        z_exact = [(mp.exp(p * T), p) for p in s_poles]
        d_exact = [((mp.exp(p * T) - 1) / T, p) for p in s_poles]
        lam_exact = [((mp.exp(p * T) - 1) / T, p) for p in a_poles]
        zc = [frac(c) for c in expand([r for r, _ in z_exact])[1:]]
        dc = [frac(c) for c in expand([r for r, _ in d_exact])[1:]]
        rc = [c / (Fraction(2) ** (RHO_K * (j + 1))) for j, c in enumerate(dc)]
        phi = mp.expm(A_ * T)
        pc = [frac(phi[i, j]) for i in range(3) for j in range(3)]

        def z_err(c):
            return worst(z_exact, roots([mp.mpf(1)] + [mp.mpf(x.numerator) / x.denominator for x in c]),
                         lambda x: mp.log(x) / T)

        def d_err(c):
            return worst(d_exact, roots([mp.mpf(1)] + [mp.mpf(x.numerator) / x.denominator for x in c]),
                         lambda x: mp.log(1 + T * x) / T)

        def r_err(c):
            back = [x * (Fraction(2) ** (RHO_K * (j + 1))) for j, x in enumerate(c)]
            return d_err(back)

        def p_err(c):
            W_ = mp.matrix(3, 3)
            for i in range(3):
                for j in range(3):
                    v = c[3 * i + j]
                    W_[i, j] = (mp.mpf(v.numerator) / v.denominator - (1 if i == j else 0)) / T
            return worst(lam_exact, roots(charpoly(W_)), lambda x: mp.log(1 + T * x) / T)

        forms = {
            "z_q": (zc, round_one_q, z_err),
            "z_b": (zc, round_per_coefficient, z_err),
            "delta_q": (dc, round_one_q, d_err),
            "rho_q": (rc, round_one_q, r_err),
            "delta_b": (dc, round_per_coefficient, d_err),
            "phi_q": (pc, round_one_q, p_err),
            "phi_b": (pc, round_per_coefficient, p_err),
        }
        smallest = {}
        for name, (coeffs, rounder, err) in forms.items():
            errs = []
            for w in WS:
                rounded, ints = rounder(coeffs, w)
                e = err(rounded)
                errs.append(e)
                sweep.append({"dt": dt_f, "form": name, "w": w, "int_bits": ints, "pole_error": as_json(e)})
            # smallest W with error <= TOL, and the smallest W from which every larger W passes
            first = next((w for w, e in zip(WS, errs) if e <= TOL), None)
            stay = None
            for k in range(len(WS) - 1, -1, -1):
                if errs[k] <= TOL:
                    stay = WS[k]
                else:
                    break
            smallest[name] = {"first": first, "from": stay}
            print(dt_f, name, first, stay, file=sys.stderr)
        table.append({"dt": dt_f, "smallest_w": smallest})

    forgetting = []
    for dt_f in DTS:
        T = Fraction(dt_f)
        lz = 1 - Fraction(LAMBDA) * T
        for w in (16, 32):
            r = quantize(lz, w, 0)
            eff = (1 - r) / T
            forgetting.append({
                "dt": dt_f, "w": w, "lambda": LAMBDA, "lambda_z_rounded": float(r),
                "lambda_eff": float(eff), "relative_shift": float((eff - Fraction(LAMBDA)) / Fraction(LAMBDA)),
            })
    out = {
        "generator": "tools/reference/wordlength_fixed_reference.py",
        "mpmath": mp.__version__,
        "python": sys.version.split()[0],
        "dps": mp.mp.dps,
        "den": [float(x) for x in DEN],
        "A": [[float(x) for x in r] for r in A],
        "rho_k": RHO_K,
        "tolerance": TOL,
        "table": table,
        "sweep": sweep,
        "forgetting": forgetting,
    }
    path = Path(__file__).resolve().parents[2] / "fdi" / "tests" / "data" / "wordlength_fixed.json"
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
