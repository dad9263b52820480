"""Ctrl-C on a long study: KeyboardInterrupt within a bound, and nothing written."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

import fdi
from conftest import SHORT


@pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals")
def test_keyboard_interrupt_stops_a_long_study(tmp_path):
    sc = fdi.Scenario.from_toml(SHORT)
    sc["tests.calibrate"] = False
    out = tmp_path / "study"
    # A process started in the background by a non-interactive shell ignores SIGINT, and Python
    # then installs no handler: install Python's own, as an interactive session has it.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    # 2 × 3000 runs of 3000 samples: tens of seconds; it must stop within 2 s of the signal.
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    started = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            fdi.montecarlo(sc, 3000, threads=2, out=out)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    elapsed = time.monotonic() - started
    assert elapsed < 0.5 + 2.0, f"stopped {elapsed - 0.5:.2f} s after the signal"
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_progress_callback_sees_every_sample():
    sc = fdi.Scenario.from_toml(SHORT)
    seen = []
    fdi.montecarlo(sc, 2, progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (2 * 2 * 3000, 2 * 2 * 3000)
    assert all(d <= t for d, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_an_exception_in_the_progress_callback_stops_the_call():
    sc = fdi.Scenario.from_toml(SHORT)
    sc["tests.calibrate"] = False

    def boom(done, total):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        fdi.montecarlo(sc, 3000, threads=2, progress=boom)
