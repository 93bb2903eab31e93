"""What the benchmarks share; each script is run as ``python benchmarks/NAME.py``, so that this
folder is on ``sys.path`` and they import it as ``from common import ...``.

- :func:`timed`: steps per second of a callable that advances a fixed number of steps;
- :func:`batch_scene`: the paper's open-loop scene with every fish at one start (a large
  batch);
- :func:`version_line`: warpfish and Warp versions, the date and the device, for a header;
- :func:`finite_state`: whether a run's plates are still finite (a rate of a state that is not
  is a rate of garbage: the tables mark it);
- :data:`EQUAL_ACCURACY_DT`: the dt each simulator needs for its swimming speed within 1 % of
  its dt -> 0 limit, for the speed ratios per simulated second at equal accuracy.
"""

from __future__ import annotations

import datetime
import time

import numpy as np
import warp as wp

import warpfish
from warpfish.scene import Scene

__all__ = [
    "EQUAL_ACCURACY_DT",
    "NON_FINITE",
    "batch_scene",
    "finite_state",
    "timed",
    "version_line",
]

EQUAL_ACCURACY_DT = {"warpfish": 1.0e-3, "implicitfast": 2.5e-4, "Euler": 5.0e-4}
"""s: the largest dt of 2, 1, 0.5, ... ms at which each simulator's travelling-wave swimmer is
within 1 % of its own dt -> 0 speed, its speed measured by warpfish's one definition for both
(``python benchmarks/convergence.py``, CPU, 2026-12-22, commit 617a970: warpfish 1 ms, -0.81 %;
MuJoCo C implicitfast 0.25 ms, +0.93 %; Euler 0.5 ms, -0.84 %). A step costs the same at any
dt, so a simulator's simulated seconds per second at equal accuracy is its steps/s times this
dt."""


def timed(run_block, steps_per_block: int, min_seconds: float, device) -> float:
    """Steps per second of ``run_block`` (one warm-up call first)."""
    run_block()
    wp.synchronize_device(device)
    steps, t0 = 0, time.perf_counter()
    while True:
        for _ in range(4):
            run_block()
        steps += 4 * steps_per_block
        wp.synchronize_device(device)
        if time.perf_counter() - t0 >= min_seconds:
            return steps / (time.perf_counter() - t0)


def batch_scene(path: str = "fukumoto2009.toml") -> Scene:
    """The scene ``path`` with ``[fish] spacing = 0`` (a large batch at one start)."""
    return warpfish.load_scene(path).replace("fish", spacing=0.0)


def finite_state(state) -> bool:
    """Whether every plate pose and velocity of ``state`` (a :class:`warpfish.State`) is finite."""
    return all(np.isfinite(a.numpy()).all() for a in (state.plate_q, state.plate_v, state.plate_w))


NON_FINITE = " (non-finite state: a rate of garbage)"
"""What a table appends to a rate measured on a state that is not finite."""


def version_line(device) -> str:
    """``warpfish V, Warp V, DATE, DEVICE``."""
    return f"warpfish {warpfish.__version__}, Warp {wp.__version__}, {datetime.date.today().isoformat()}, {device.name}"
