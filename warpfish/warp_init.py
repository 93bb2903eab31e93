"""Warp, started quietly: the one place warpfish sets Warp's logging up (``init_warp``).

Warp 1.19 dropped ``wp.config.quiet``; its messages go through ``wp.config.log_level``, read
when the runtime starts (the ``Warp 1.19.0 initialized`` banner) and at every module load
(``Module ... load on device 'cpu' took ...``). ``init_warp()`` sets it to
``wp.LOG_WARNING`` (Warp's warnings and errors still show) *before* ``wp.init()``, so neither
appears. One line comes from Warp's native library instead, written straight to the process's
stderr when the runtime starts on a machine without a GPU (``Warp CUDA warning: Could not find
or load the NVIDIA CUDA driver...``); a quiet start drops that line, and only that line, of what
the native start-up writes there.

The device a command runs on when ``--device`` is not given (:func:`default_device`, and the
help that says so, :data:`DEVICE_HELP`) is chosen here too, below the command line
(:mod:`warpfish.cli`) and the renderer (:mod:`warpfish.render`) that both offer it.
"""

from __future__ import annotations

import os
import sys
import tempfile

__all__ = ["DEVICE_HELP", "default_device", "init_warp"]

NO_DRIVER_NOTICE = "Could not find or load the NVIDIA CUDA driver"
"""The native start-up's notice on a machine without a GPU (``warp/native/cuda_util.cpp``)."""


def init_warp(*, quiet: bool = True) -> None:
    """Start Warp's runtime (a no-op when it runs already). ``quiet``: Warp logs warnings and
    errors only, and the no-GPU notice of the native start-up is dropped; ``quiet=False``:
    Warp's own default (banner and module loads)."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING if quiet else wp.LOG_INFO
    if not quiet:
        wp.init()
        return
    _init_dropping_notice(wp)


def _init_dropping_notice(wp) -> None:
    """``wp.init()`` with file descriptor 2 sent to a temporary file, then everything it wrote
    there except the no-driver notice passed on to ``sys.stderr``."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode(errors="replace")
    kept = "".join(line for line in text.splitlines(keepends=True) if NO_DRIVER_NOTICE not in line)
    if kept:
        sys.stderr.write(kept)
        sys.stderr.flush()


def default_device() -> str:
    """``cuda`` where Warp sees a GPU, else ``cpu``. (From 2026-12-15 to 12-21 it was ``cpu``
    everywhere: the direct joint solve had diverged on the one H100 it had run on; at the
    current kernel CUDA agrees with the CPU to rounding, ``benchmarks/device_agreement.py``,
    2026-12-21.)"""
    import warp as wp

    return "cuda" if wp.get_cuda_device_count() > 0 else "cpu"


DEVICE_HELP = "Warp device (cpu, cuda, cuda:0); default: cuda where Warp sees a GPU, else cpu"
"""The ``--device`` help of every command, which says :func:`default_device`."""
