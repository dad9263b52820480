"""The exceptions of fdi.

Every error the Rust crates report becomes one of these, with the CLI's message (``str(e)``) and
what is known of where it happened as attributes (``None`` when not known):

``FdiError``
    the base class; ``exit_code`` is what the CLI would exit with (2 bad input, 1 runtime).
``InvalidInput(FdiError, ValueError)``
    bad input (exit code 2): arguments, values out of range.
``ScenarioError(InvalidInput)``
    a scenario key or value: ``key`` (dotted, e.g. ``"fault.R.factor"``), ``file``, ``line``.
``DataError(InvalidInput)``
    recorded data: ``file`` (``"arrays"`` for numpy input), ``line`` (CSV), ``sample`` (0-based
    index into the arrays), ``column`` (``"u"``, ``"y"``, ``"t"`` or the CSV column).
``RunError(FdiError, RuntimeError)``
    a failure while running (exit code 1), with ``run`` / ``run_kind`` for a Monte Carlo run.
"""

from __future__ import annotations

from typing import Optional

__all__ = ["FdiError", "InvalidInput", "ScenarioError", "DataError", "RunError"]


class FdiError(Exception):
    """Base class of fdi's errors."""

    exit_code: int
    key: Optional[str]
    file: Optional[str]
    line: Optional[int]
    column: Optional[object]
    sample: Optional[int]
    run: Optional[int]
    run_kind: Optional[str]

    def __init__(
        self,
        message: str,
        *,
        exit_code: int = 1,
        key: Optional[str] = None,
        file: Optional[str] = None,
        line: Optional[int] = None,
        column: Optional[object] = None,
        sample: Optional[int] = None,
        run: Optional[int] = None,
        run_kind: Optional[str] = None,
    ) -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.key = key
        self.file = file
        self.line = line if line else None
        self.column = column
        self.sample = sample
        self.run = run
        self.run_kind = run_kind


class InvalidInput(FdiError, ValueError):
    """Bad input: what, where and what is allowed (the CLI exits with 2 on these)."""


class ScenarioError(InvalidInput):
    """A scenario key or value: ``key`` names it."""


class DataError(InvalidInput):
    """Recorded data: ``sample`` (arrays) or ``line`` (CSV) says where."""


class RunError(FdiError, RuntimeError):
    """A failure while running (the CLI exits with 1 on these)."""
