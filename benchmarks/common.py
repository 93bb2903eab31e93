"""What the benchmarks share; each script is run as ``python benchmarks/NAME.py``, so that this
folder is on ``sys.path`` and they import it as ``from common import ...``.

- :func:`timed`: steps per second of a callable that advances a fixed number of steps;
- :func:`batch_scene`: the paper's open-loop scene with every fish at one start (a large
  batch), set up for one solver kernel;
- :func:`add_kernel_argument`: the ``--kernel`` flag;
- :func:`version_line`: warpfish and Warp versions, the date and the device, for a header.
"""

from __future__ import annotations

import argparse
import datetime
import time

import warp as wp

import warpfish
from warpfish.scene import SOLVER_KERNELS, Scene
from warpfish.solver import scene_for_kernel

__all__ = ["add_kernel_argument", "batch_scene", "timed", "version_line"]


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


def batch_scene(kernel: str = "fish", path: str = "fukumoto2009.toml") -> Scene:
    """The scene ``path`` with ``[fish] spacing = 0`` (a large batch at one start) and the
    solver ``kernel`` (:func:`warpfish.solver.scene_for_kernel`)."""
    return scene_for_kernel(warpfish.load_scene(path).replace("fish", spacing=0.0), kernel)


def add_kernel_argument(p: argparse.ArgumentParser, note: str = "") -> None:
    """The ``--kernel`` flag (one of :data:`warpfish.scene.SOLVER_KERNELS`, default fish);
    ``note`` is added to its help."""
    p.add_argument(
        "--kernel",
        default="fish",
        choices=SOLVER_KERNELS,
        help="the solver kernel ([solver] kernel)" + note,
    )


def version_line(device) -> str:
    """``warpfish V, Warp V, DATE, DEVICE``."""
    return f"warpfish {warpfish.__version__}, Warp {wp.__version__}, {datetime.date.today().isoformat()}, {device.name}"
