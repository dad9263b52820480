"""Reference block lengths for fdi-tests/src/bootstrap.rs (`politis_white`).

The series are deterministic (a Weyl sequence through an AR(1) or a moving sum), built with the same
f64 operations as the Rust test, so both sides see the same bits. The expected values are
`arch.bootstrap.optimal_block_length(x)["circular"]` (Politis & White 2004, Patton, Politis &
White 2009). Run: python3 -m venv v && v/bin/pip install arch numpy && v/bin/python this.py
"""
import arch
import numpy as np
from arch.bootstrap import optimal_block_length


def weyl(k):
    return ((k * 0.61803398875) % 1.0 - 0.5) * 3.4


def ar1(n, rho):
    x = [0.0] * n
    for k in range(1, n):
        x[k] = rho * x[k - 1] + weyl(k)
    return x


def moving_sum(n, w):
    e = [weyl(k) for k in range(n + w)]
    return [sum(e[k:k + w]) for k in range(n)]


print("arch", arch.__version__, "numpy", np.__version__)
for name, x in [("ar1(3000, 0.8)", ar1(3000, 0.8)), ("ar1(500, 0.3)", ar1(500, 0.3)),
                ("moving_sum(4000, 50)", moving_sum(4000, 50))]:
    b = optimal_block_length(np.array(x))["circular"].iloc[0]
    print(f"{name}: {b!r}")
