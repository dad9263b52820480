"""Shared fixtures: the CLI binary (for the bit-for-bit comparisons) and a short scenario."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# The paper's experiment, shortened so that a debug-built CLI runs it in about a second: 0.3 s
# (3000 samples), the fault at 0.22 s, two calibration runs.
SHORT = """\
[run]
duration = 0.3
seed = 7

[fault]
onset = 0.22

[fault.R]
factor = 1.9

[fault.L0]
factor = 1.9

[tests]
reference_start = 0.05
reference_end = 0.15
horizon = 0.05
calibration_runs = 2

[report]
estimate_window = 0.05
"""


@pytest.fixture(scope="session")
def fdi_bin() -> Path:
    """The `fdi` command line: $FDI_BIN, or `cargo build -p fdi` (target/debug/fdi)."""
    env = os.environ.get("FDI_BIN")
    if env:
        return Path(env)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    subprocess.run(["cargo", "build", "-q", "-p", "fdi"], cwd=REPO, check=True)
    return target / "debug" / "fdi"


@pytest.fixture()
def short_toml(tmp_path: Path) -> Path:
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def cli(fdi_bin: Path, *args: object) -> subprocess.CompletedProcess:
    """Runs the CLI; fails the test with its stderr if it fails."""
    r = subprocess.run([str(fdi_bin), *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r
