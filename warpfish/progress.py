"""The progress line on stderr: one line rewritten in place (``\\r``), finished with a newline
before anything else is printed (:func:`end_line`), so that a message never lands on it."""

from __future__ import annotations

import sys
import time

__all__ = ["SimulationProgress", "end_line", "show"]

_open = False


def show(text: str) -> None:
    """Rewrite the progress line with ``text``."""
    global _open
    sys.stderr.write(f"\r{text}")
    sys.stderr.flush()
    _open = True


def end_line() -> None:
    """Finish the progress line, if one is showing."""
    global _open
    if _open:
        sys.stderr.write("\n")
        sys.stderr.flush()
        _open = False


class SimulationProgress:
    """``progress(done, total)`` for :func:`warpfish.simulate.simulate`: substeps done of the
    total, fish-substeps per second and the time left; silent for the first ``DELAY`` seconds
    (a short run prints nothing), then at most every ``INTERVAL`` seconds."""

    DELAY = 2.0
    INTERVAL = 0.5

    def __init__(self, fish: int):
        self.fish = int(fish)
        self.delay, self.interval = self.DELAY, self.INTERVAL
        self.t0 = time.perf_counter()
        self.last = -float("inf")

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        elapsed = now - self.t0
        if done < total and (elapsed < self.delay or now - self.last < self.interval):
            return
        if done >= total and not _open:
            return
        self.last = now
        width = 24
        filled = int(width * done / max(total, 1))
        rate = done * self.fish / max(elapsed, 1e-9)
        eta = elapsed / max(done, 1) * (total - done)
        show(f"[{'#' * filled}{'.' * (width - filled)}] substep {done:,}/{total:,} "
             f"{rate:,.0f} fish-substeps/s eta {eta:5.0f}s ")  # fmt: skip
        if done >= total:
            end_line()
