"""Errors that the command line reports as one ``warpfish: ...`` line (see :mod:`warpfish.cli`).

The modules' own errors (:class:`SceneError`, defined here because the scene layer and the
fish layout below it both raise it, ``CheckpointError``, ``GenomeError``, ``ExportError``,
``AnalysisError``, ``MovieError``, ``WorkerError``, ``OutputError``, ``RunLockedError``) are
refusals of what was asked, exit status 2, as is :class:`UsageError`, a bad command-line
value; :class:`UnstableError`, a simulation that went non-finite, exits with 1.
"""

from __future__ import annotations

import math

__all__ = ["SceneError", "UnstableError", "UsageError", "check_positive"]


class SceneError(ValueError):
    """A scene file is malformed; the message names the file and the field. (Here, below every
    module that checks a scene, :mod:`warpfish.scene` included, which exports it.)"""


class UsageError(ValueError):
    """A command-line value (or the matching function argument) is out of range; the message
    names the flag."""


class UnstableError(RuntimeError):
    """The simulation became non-finite: nothing was written that would pass for a result."""


def check_positive(name: str, value: float) -> float:
    """``value`` as a float if it is finite and > 0, else :class:`UsageError` naming ``name``."""
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise UsageError(f"{name} {value!r}: must be a finite number > 0")
    return v
