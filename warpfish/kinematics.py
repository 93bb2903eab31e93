"""Swimming kinematics of a recorded trajectory: the one definition of every swimming figure
that warpfish prints (``warpfish simulate``'s summary line, ``warpfish analyze``'s table and
``kinematics.json``, the figures, :func:`warpfish.summarize`, the benchmarks).

Per fish, over an analysis window, the last ``window`` seconds of the recording (default: the
second half, ``(t[-1] - t[0]) / 2``); arrays [fish], SI units:

- **centre of mass** r_c(t) = sum_p m_p x_p(t) / sum_p m_p (m, world), ``m_p`` the plates' own
  masses from the trajectory's fish description (the centre of mass is mass-weighted by
  definition; the water the plates carry is not part of the body);
- **swimming line**: the straight line fitted by least squares to r_c(t) over the window,
  r_c(t) ~ r0 + (t - t_mean) V; ``V`` [fish, 3] (m/s) the mean velocity. The fitted slope,
  not the displacement between the window's ends, because the centre of mass oscillates
  within a beat (recoil): the end-to-end displacement depends on where in the beat the window
  starts and ends, the slope averages over every frame;
- ``heading`` (rad, yaw about +Z from +X): of the unit vector ``h``, the horizontal part of the
  mean over the window of (nose - tail tip) along the midline (:func:`warpfish.analysis.midline`),
  the direction the fish points while it is measured (the rest pose's heading at t = 0 lies
  outside the window and is wrong for a fish that has turned); ``lateral`` = +Z x ``h``;
- ``speed`` (m/s; ``speed_bl`` body lengths/s) = V . h: the mean forward speed, negative for a
  fish that swims tail first;
- ``amplitude`` (m; ``amplitude_bl``; also ``tail_amplitude``) and ``head_amplitude`` (m): the
  peak-to-peak lateral excursion, along ``lateral``, of the tail tip and of the nose (midline
  nodes) about the swimming line: the tail-beat amplitude as biologists measure it, about the
  path of progression (Bainbridge 1958), so that the Strouhal number compares with theirs;
  ``amplitude_ratio`` = tail / head (NaN where the head swings by less than ``STILL``: a fish
  that does not beat has no ratio, only rounding noise over rounding noise);
- ``frequency`` (Hz): tail-beat frequency, from the upward zero crossings of the tail tip's
  lateral excursion (0 with fewer than two);
- ``strouhal`` = f A / |U| (A the peak-to-peak tail amplitude; Triantafyllou et al. 1991;
  infinite for a fish that does not move);
- ``stride_bl`` = U / (f L): distance per tail beat in body lengths (NaN where no tail beat
  was found, f = 0);
- ``muscle_work`` (J): positive work of the muscle forces on the body, the sum over the window
  of max(0, -T dL) per muscle and frame interval, with the tension T = k (L - L0) + c dL/dt at
  the interval's midpoint; needs the recorded rest lengths (NaN without);
- ``cost_of_transport`` (J / (kg m)) = muscle work / (body mass x |U| x the window's duration);
- ``joint_error`` (m): the largest joint separation over every recorded frame (not the window;
  the substeps between frames are not looked at).

A trajectory with a non-finite pose (a fish that became unstable) or without a body length
(plates without a fish's outline) is refused (:class:`AnalysisError`): no figure is computed
from it.

Everything comes from the trajectory file itself (poses and the fish's description): no model
is built and Warp is not imported.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

import numpy as np

from .analysis import joint_errors, midline, muscle_lengths
from .trajectory import Trajectory

__all__ = ["AnalysisError", "SwimKinematics", "SwimSummary", "analyze", "summarize", "swimming_frame"]


class AnalysisError(ValueError):
    """A trajectory cannot be analyzed (unreadable, too short, or a bad window); the message
    names the file or the value."""


@dataclass
class SwimKinematics:
    """Per-fish arrays [fish]; definitions and units in the module docstring. ``window``:
    (first, last) frame time of the analysis window (s)."""

    speed: np.ndarray
    speed_bl: np.ndarray
    heading: np.ndarray
    frequency: np.ndarray
    amplitude: np.ndarray
    amplitude_bl: np.ndarray
    head_amplitude: np.ndarray
    strouhal: np.ndarray
    stride_bl: np.ndarray
    muscle_work: np.ndarray
    cost_of_transport: np.ndarray
    joint_error: np.ndarray
    window: tuple[float, float]

    @property
    def tail_amplitude(self) -> np.ndarray:
        """The tail tip's peak-to-peak lateral excursion (m): ``amplitude``."""
        return self.amplitude

    @property
    def amplitude_ratio(self) -> np.ndarray:
        """Tail over head peak-to-peak excursion [fish]; NaN (undefined) where the head swings
        by less than :data:`STILL`: a ratio of rounding noise is no measurement."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.head_amplitude >= STILL, self.amplitude / self.head_amplitude, np.nan)

    @property
    def still(self) -> np.ndarray:
        """[fish] True where neither the tail nor the head swings by :data:`STILL` or more: a
        fish that does not beat (its muscles hold it, or cannot move it)."""
        return (self.amplitude < STILL) & (self.head_amplitude < STILL)

    def rows(self) -> list[dict]:
        """One dict per fish (for tables); a figure that is undefined is NaN or infinite."""
        names = [f.name for f in fields(self) if f.name != "window"]
        return [{k: float(getattr(self, k)[i]) for k in names} for i in range(len(self.speed))]

    def table_cell(self, name: str, i: int, spec: str) -> str:
        """Figure ``name`` of fish ``i`` formatted with ``spec`` for a table; ``-`` where it is
        undefined (NaN or infinite: see :data:`UNDEFINED`)."""
        v = float(getattr(self, name)[i])
        return format(v, spec) if math.isfinite(v) else "-"

    def json_rows(self) -> list[dict]:
        """:meth:`rows` for JSON: an undefined figure (NaN, infinite) is ``None`` (``null``)."""
        return [{k: v if math.isfinite(v) else None for k, v in row.items()} for row in self.rows()]


UNDEFINED = (
    "-: undefined (stride: no tail beat; St: a fish that does not move; muscle work and CoT: no "
    "muscle rest lengths recorded, or no distance swum)"
)
"""The footnote of a table whose cells :meth:`SwimKinematics.table_cell` wrote."""

SwimSummary = SwimKinematics
"""The name :func:`summarize` and ``warpfish.SwimSummary`` give :class:`SwimKinematics`."""


def centre_of_mass(traj: Trajectory) -> np.ndarray:
    """[F, fish, 3] (m, world): the plates' centres weighted by their own masses."""
    mass = traj.fish.plate_mass
    return np.einsum("fnpc,p->fnc", traj.plate_pos, mass) / mass.sum()


def swimming_frame(traj: Trajectory, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(swimming line at each frame [T, fish, 3] (m), mean velocity V [fish, 3] (m/s), heading
    ``h`` [fish, 3], lateral axis [fish, 3]) over the frames ``sel`` (the module docstring);
    ``h`` and the lateral axis are horizontal unit vectors."""
    t = traj.time[sel]
    com = centre_of_mass(traj)[sel]
    tc = t - t.mean()
    vel = np.einsum("t,tnc->nc", tc, com - com.mean(0)) / max((tc**2).sum(), 1e-30)
    path = com.mean(0)[None] + tc[:, None, None] * vel[None]
    mid = midline(traj)[sel]
    head = (mid[:, :, 0] - mid[:, :, -1]).mean(0)
    head[:, 2] = 0.0
    head /= np.maximum(np.linalg.norm(head, axis=-1, keepdims=True), 1e-30)
    lateral = np.stack([-head[:, 1], head[:, 0], np.zeros(len(head))], axis=-1)
    return path, vel, head, lateral


STILL = 1.0e-6
"""m: the peak-to-peak swing below which a tail does not beat (a still fish's tail moves by
float32 rounding, ~1e-9 m; the slowest beat of any scene swings by millimetres)."""


def _frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Frequency (Hz) of ``y(t)`` (m) from its upward zero crossings about the mean (0 if < 2,
    or if ``y`` swings by less than ``STILL`` peak to peak: rounding noise, not a beat)."""
    y = y - y.mean()
    if np.ptp(y) < STILL:
        return 0.0
    i = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    if len(i) < 2:
        return 0.0
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    return (len(tc) - 1) / (tc[-1] - tc[0])


def _muscle_work(traj: Trajectory, sel: np.ndarray) -> np.ndarray:
    """Positive muscle work [fish] (J) over the frames ``sel``; NaN without rest lengths."""
    if traj.muscle_rest_length is None:
        return np.full(traj.fish_count, np.nan)
    fish = traj.fish
    length = muscle_lengths(fish, traj.plate_pos[sel], traj.plate_quat[sel])  # [T, fish, M]
    rest = traj.muscle_rest_length[sel]
    dt = np.diff(traj.time[sel])[:, None, None]
    dl = np.diff(length, axis=0)
    tension = fish.muscle_stiffness * (0.5 * (length[1:] + length[:-1]) - rest[1:]) + fish.muscle_damping * dl / dt
    return np.maximum(0.0, -tension * dl).sum(axis=(0, 2))


def analyze(traj: Trajectory, window: float | None = None) -> SwimKinematics:
    """Kinematics of every fish over the last ``window`` seconds (default: half the run); an
    :class:`AnalysisError` for fewer than 3 frames in the window or a bad ``window``."""
    if window is not None and (isinstance(window, bool) or not isinstance(window, numbers.Real)):
        raise TypeError(
            f"window: seconds, got a {type(window).__name__} (the trajectory carries its fish: "
            f"summarize(traj) and analyze(traj) take no model)"
        )
    t = traj.time
    if len(t) < 3:
        raise AnalysisError("a trajectory needs at least 3 frames to analyze")
    if not traj.body_length > 0:
        raise AnalysisError(
            f"the fish's body length is {traj.body_length!r} m: a trajectory of plates without a fish's outline "
            f"has no figures in body lengths"
        )
    bad = traj.first_nonfinite()
    if bad is not None:
        fish, frame = bad
        raise AnalysisError(
            f"fish {fish} is non-finite from frame {frame} (t = {t[frame]:.4g} s) on: a fish that became unstable "
            f"has no kinematics (the file holds {traj.fish_count} fish; every one must be finite)"
        )
    if window is not None and not (math.isfinite(window) and window > 0):
        raise AnalysisError(f"window {window!r}: must be a finite number of seconds > 0")
    window = 0.5 * (t[-1] - t[0]) if window is None else float(window)
    sel = t >= t[-1] - window - 1e-12
    if sel.sum() < 3:
        held = f"window {window:g} s holds {int(sel.sum())} frame(s) of the trajectory"
        raise AnalysisError(f"{held}; it needs at least 3")
    path, vel, head, lateral = swimming_frame(traj, sel)
    mid = midline(traj)[sel]
    y_tail = np.einsum("tnc,nc->tn", mid[:, :, -1] - path, lateral)
    y_head = np.einsum("tnc,nc->tn", mid[:, :, 0] - path, lateral)
    amp = y_tail.max(axis=0) - y_tail.min(axis=0)
    freq = np.array([_frequency(t[sel], y_tail[:, i]) for i in range(traj.fish_count)])
    speed = np.einsum("nc,nc->n", vel, head)
    bl = traj.body_length
    err = joint_errors(traj.fish, traj.plate_pos, traj.plate_quat)
    with np.errstate(divide="ignore", invalid="ignore"):
        strouhal = np.where(np.abs(speed) > 1e-9, freq * amp / np.abs(speed), np.inf)
        stride = np.where(freq > 0, speed / freq / bl, np.nan)
        work = _muscle_work(traj, sel)
        dist = np.abs(speed) * (t[sel][-1] - t[sel][0])
        cot = work / (traj.fish.mass * dist)
    return SwimKinematics(
        speed=speed,
        speed_bl=speed / bl,
        heading=np.arctan2(head[:, 1], head[:, 0]),
        frequency=freq,
        amplitude=amp,
        amplitude_bl=amp / bl,
        head_amplitude=y_head.max(axis=0) - y_head.min(axis=0),
        strouhal=strouhal,
        stride_bl=stride,
        muscle_work=work,
        cost_of_transport=cot,
        joint_error=err.max(axis=(0, 2)) if err.size else np.zeros(traj.fish_count),
        window=(float(t[sel][0]), float(t[sel][-1])),
    )


summarize = analyze
"""``warpfish.summarize(traj)``: :func:`analyze` (the name ``warpfish simulate``'s summary and
the README use)."""
