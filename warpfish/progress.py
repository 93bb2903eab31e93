"""The progress line on stderr: one line rewritten in place (``\\r``), finished with a newline
before anything else is printed (:func:`end_line`, :func:`note`), so that a message never lands
on it. A :class:`Ticker` (a background thread) keeps the line moving while a long step runs
without reporting: Warp compiling the kernels on the first run, a long generation, the end of a
run; every write takes one lock, so the thread and the main thread never interleave."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable

__all__ = ["SimulationProgress", "Ticker", "end_line", "eta_seconds", "note", "show"]

_open = False
_lock = threading.RLock()

COMPILING = "loading the kernels (compiled on the first run only, up to a minute)"
"""What the line says while nothing has run yet: the first launch of each kernel loads it,
compiling it if the kernel cache does not hold it."""


def show(text: str) -> None:
    """Rewrite the progress line with ``text``."""
    global _open
    with _lock:
        sys.stderr.write(f"\r{text}\x1b[K" if sys.stderr.isatty() else f"\r{text}")
        sys.stderr.flush()
        _open = True


def end_line() -> None:
    """Finish the progress line, if one is showing."""
    global _open
    with _lock:
        if _open:
            sys.stderr.write("\n")
            sys.stderr.flush()
            _open = False


def note(message: str) -> None:
    """Print ``message`` on a line of its own on stderr, below the progress line."""
    with _lock:
        end_line()
        print(message, file=sys.stderr, flush=True)


def eta_seconds(walls: list[float], left: int) -> float | None:
    """Seconds left for ``left`` more steps of equal work, from the wall times ``walls`` (s) of
    those done in this process: their mean, leaving out the first (which also loaded, and on
    a first run compiled, the kernels) once there are others; None before any is done."""
    if not walls:
        return None
    done = walls[1:] if len(walls) > 1 else walls
    return sum(done) / len(done) * left


def duration(seconds: float | None) -> str:
    """``seconds`` as the progress lines print it: ``45s``, ``12m05s``, ``3h20m``, ``4.2d``."""
    if seconds is None:
        return "--"
    s = max(0.0, float(seconds))
    if s < 100:
        return f"{s:.0f}s"
    if s < 3600:
        return f"{int(s // 60)}m{int(s % 60):02d}s"
    if s < 86400 * 2:
        return f"{int(s // 3600)}h{int(s % 3600 // 60):02d}m"
    return f"{s / 86400:,.1f}d"


class Ticker:
    """Rewrites the progress line with ``text() + elapsed`` every ``interval`` seconds from a
    background thread, once ``delay`` seconds have passed, while it runs (``with Ticker(...)``,
    or :meth:`start` / :meth:`stop`); ``elapsed`` counts from the last :meth:`phase` (or the
    start). Silent if ``enabled`` is false. ``delay`` and ``interval`` default to :attr:`DELAY`
    and :attr:`INTERVAL`."""

    DELAY = 1.0
    INTERVAL = 1.0

    def __init__(self, text: Callable[[], str], *, delay: float | None = None, interval: float | None = None,
                 enabled: bool = True):  # fmt: skip
        self.text, self.enabled = text, enabled
        self.delay = self.DELAY if delay is None else float(delay)
        self.interval = self.INTERVAL if interval is None else float(interval)
        self.since = time.perf_counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def phase(self) -> None:
        """Count ``elapsed`` from now (a new step has begun)."""
        self.since = time.perf_counter()

    def _run(self) -> None:
        if self._stop.wait(self.delay):
            return
        while not self._stop.is_set():
            try:
                show(f"{self.text()} {duration(time.perf_counter() - self.since)} ")
            except Exception:  # noqa: BLE001 -- a progress line must never stop the work
                return
            if self._stop.wait(self.interval):
                return

    def start(self) -> Ticker:
        if self.enabled and self._thread is None:
            self._thread = threading.Thread(target=self._run, name="warpfish-progress", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def __enter__(self) -> Ticker:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class SimulationProgress:
    """``progress(done, total)`` for :func:`warpfish.simulate.simulate`: substeps done of the
    total, fish-substeps per second and the time left (both from the frames after the first,
    which also loaded the kernels); silent for the first ``DELAY`` seconds
    (a short run prints nothing), then at most every ``INTERVAL`` seconds. Until the first
    frame is done (the kernels loading, compiled on a first run, or one long frame) a
    :class:`Ticker` says so once ``DELAY`` has passed."""

    DELAY = 2.0
    INTERVAL = 0.5

    def __init__(self, fish: int):
        self.fish = int(fish)
        self.delay, self.interval = self.DELAY, self.INTERVAL
        self.t0 = time.perf_counter()
        self.last = -float("inf")
        self.first: tuple[float, int] | None = None
        self.ticker = Ticker(lambda: f"simulating {self.fish:,} fish: {COMPILING}...", delay=self.delay).start()

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self.first is None:  # the first frame: the kernels are loaded; rates count from here
            self.ticker.stop()
            self.first = (now, done)
        elapsed = now - self.t0
        if done < total and (elapsed < self.delay or now - self.last < self.interval):
            return
        if done >= total and not _open:
            return
        self.last = now
        width = 24
        filled = int(width * done / max(total, 1))
        t1, d1 = self.first
        if done > d1 and now > t1:
            rate_steps = (done - d1) / (now - t1)
        else:
            rate_steps = done / max(elapsed, 1e-9)
        eta = (total - done) / max(rate_steps, 1e-12)
        show(f"[{'#' * filled}{'.' * (width - filled)}] substep {done:,}/{total:,} "
             f"{rate_steps * self.fish:,.0f} fish-substeps/s eta {duration(eta):>6} ")  # fmt: skip
        if done >= total:
            end_line()

    def close(self) -> None:
        """Stop the ticker (the run ended, or failed, before its first frame) and end the line."""
        self.ticker.stop()
        end_line()
