"""Overhead of the Python binding: `fdi.estimate` on 30 000 samples against the Rust library call
it makes (`fdi::api::estimate`, timed by bench/estimate_timing.rs built with the same release
profile as the wheel). Both get the same arrays: the default scenario's simulated input and output.

    python python/bench/estimate_overhead.py [--repeats 15]

Prints the median and minimum of each and their ratio (the issue asks for at most 1.2x).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import fdi

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()

    traj = fdi.run(fdi.Scenario.default()).trajectory  # 3 s at 0.1 ms: 30 000 samples
    u, y = traj["dv"], traj["y"]
    assert len(u) == 30_000

    with tempfile.TemporaryDirectory() as d:
        data = Path(d) / "data.csv"
        with open(data, "w") as f:
            f.write("u,y\n")
            f.writelines(f"{a!r},{b!r}\n" for a, b in zip(u.tolist(), y.tolist()))
        r = subprocess.run(
            ["cargo", "run", "-q", "--release", "--manifest-path", str(HERE.parent / "Cargo.toml"),
             "--example", "estimate_timing", "--", str(data), str(args.repeats)],
            check=True, capture_output=True, text=True,
        )
    rust = json.loads(r.stdout)["times_s"]

    fdi.estimate(u, y, dt=1e-4)  # warm-up
    py = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run = fdi.estimate(u, y, dt=1e-4)
        py.append(time.perf_counter() - t0)
        assert len(run.trajectory["k"]) == 30_000

    def show(name: str, t: list) -> None:
        print(f"{name:<28} median {statistics.median(t) * 1e3:8.2f} ms   min {min(t) * 1e3:8.2f} ms")

    show("Rust fdi::api::estimate", rust)
    show("Python fdi.estimate", py)
    print(
        f"ratio Python/Rust: median {statistics.median(py) / statistics.median(rust):.3f}, "
        f"min {min(py) / min(rust):.3f}  (samples: 30 000, repeats: {args.repeats})"
    )


if __name__ == "__main__":
    main()
