#!/usr/bin/env python3
"""Independent reference values for (a) of the word-length study (`fdi::wordlength::pole_error`).

The question: how far do the continuous poles of the `paper` MLV model move when the exact
coefficients of a realisation are rounded to a scalar (f64 or f32, round to nearest)? Rounding only:
everything else is done here in 80-digit arithmetic with mpmath.

Inputs (copied from fdi's PaperModel, exact as f64 decimal strings; the Rust test checks it has the
same bits): the s denominator `den` (descending) and the physical realisation `A`.

* exact poles p_i: mpmath.polyroots of den (as given) and the eigenvalues of A (as given);
* exact coefficients: z polynomial prod(z - exp(p_i T)), delta polynomial prod(d - (exp(p_i T)-1)/T),
  state-space Phi = expm(A T) (mpmath.expm);
* rounded to f64 by Fraction -> float (correctly rounded), to f32 by rounding that f64 once more
  (struct 'f', round to nearest; the same double rounding the Rust code does);
* roots of the rounded coefficients (polyroots with extra precision; for Phi the eigenvalues of
  (Phi_rounded - I)/T), continuous poles log(z)/T, log(1 + T d)/T, log(1 + T lambda)/T, paired with
  the exact ones by nearest distance; the worst |p_hat - p|/|p|.

Output: fdi/tests/data/wordlength_rounding.json. Run: python3 tools/reference/wordlength_reference.py
"""
import json
import struct
import sys
from fractions import Fraction
from pathlib import Path

import mpmath as mp

mp.mp.dps = 80

DEN = ["1.0", "304.31168831168833", "222.22222222222263", "-4101010.101010101"]
A = [
    ["0.0", "1.0", "0.0"],
    ["19333.333333333332", "-92.19047619047619", "-14.666666666666666"],
    ["0.0", "0.0", "-212.12121212121212"],
]
DTS = [1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5]


def exact(x: str):
    return mp.mpf(float(x))  # the f64 value, exactly (53 bits into 80 digits)


def to_f64(x) -> float:
    # correctly rounded: mpf -> exact rational -> float
    x = mp.mpf(x)
    if x == 0:
        return 0.0
    m, e = abs(x).man_exp  # |x| = m * 2**e exactly
    fr = Fraction(int(m)) * (Fraction(2) ** int(e)) if e >= 0 else Fraction(int(m), 2 ** int(-e))
    return float(fr) if x > 0 else -float(fr)


def to_f32(x) -> float:
    return struct.unpack("f", struct.pack("f", to_f64(x)))[0]


def expand(roots):
    p = [mp.mpc(1)]
    for r in roots:
        q = [mp.mpc(0)] * (len(p) + 1)
        for k, a in enumerate(p):
            q[k] += a
            q[k + 1] -= a * r
        p = q
    for a in p:
        assert abs(mp.im(a)) <= mp.mpf(10) ** -60 * max(abs(b) for b in p)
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
    return mp.polyroots(coeffs, maxsteps=500, extraprec=400)


def worst(exact_pairs, rounded, to_pole):
    used = [False] * len(rounded)
    out = mp.mpf(0)
    for r, p in exact_pairs:
        j = min((j for j in range(len(rounded)) if not used[j]), key=lambda j: abs(rounded[j] - r))
        used[j] = True
        out = max(out, abs(to_pole(rounded[j]) - p) / abs(p))
    return float(out)


def main():
    den = [exact(x) for x in DEN]
    A_ = mp.matrix([[exact(x) for x in row] for row in A])
    s_poles = roots([a / den[0] for a in den])
    a_poles = roots(charpoly(A_))
    rows = []
    for dt_f in DTS:
        T = mp.mpf(dt_f)
        for scalar, rnd in (("f64", to_f64), ("f32", to_f32)):
            z = [(mp.exp(p * T), p) for p in s_poles]
            zc = [mp.mpf(rnd(c)) for c in expand([r for r, _ in z])]
            ez = worst(z, roots(zc), lambda x: mp.log(x) / T)
            d = [((mp.exp(p * T) - 1) / T, p) for p in s_poles]
            dc = [mp.mpf(rnd(c)) for c in expand([r for r, _ in d])]
            ed = worst(d, roots(dc), lambda x: mp.log(1 + T * x) / T)
            phi = mp.expm(A_ * T)
            W = mp.matrix(3, 3)
            for i in range(3):
                for j in range(3):
                    W[i, j] = (mp.mpf(rnd(phi[i, j])) - (1 if i == j else 0)) / T
            lam = [((mp.exp(p * T) - 1) / T, p) for p in a_poles]
            es = worst(lam, roots(charpoly(W)), lambda x: mp.log(1 + T * x) / T)
            rows.append({"dt": dt_f, "scalar": scalar, "delta": ed, "shift": es, "direct": ez})
            print(dt_f, scalar, f"delta {ed:.3e} shift {es:.3e} direct {ez:.3e}", file=sys.stderr)
    out = {
        "generator": "tools/reference/wordlength_reference.py",
        "mpmath": mp.__version__,
        "python": sys.version.split()[0],
        "dps": mp.mp.dps,
        "den": [float(x) for x in DEN],
        "A": [[float(x) for x in r] for r in A],
        "rows": rows,
    }
    path = Path(__file__).resolve().parents[2] / "fdi" / "tests" / "data" / "wordlength_rounding.json"
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
