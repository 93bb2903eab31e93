"""Swimming kinematics of a recorded trajectory, the figures biologists report (``warpfish analyze``).

Per fish, over an analysis window (default: the second half of the run):

- ``speed`` (m/s; ``speed_bl`` body lengths/s): the mean velocity of the centre of mass (a
  straight line fitted to its path), signed along the fish's mean heading (nose direction);
- ``frequency`` (Hz): tail-beat frequency, from the upward zero crossings of the tail tip's
  lateral excursion;
- ``amplitude`` (m; ``amplitude_bl``): peak-to-peak lateral excursion of the tail tip about
  the swimming line (the fitted centre-of-mass path), across the mean heading;
- ``strouhal`` = f A / U (A the peak-to-peak amplitude; Triantafyllou et al. 1991);
- ``stride_bl`` = U / (f L): distance per tail beat in body lengths;
- ``muscle_work`` (J): positive work of the muscle forces on the body, sum over the window of
  max(0, -T dL) per muscle and frame interval, with the tension T = k (L - L0) + c dL/dt at
  the interval's midpoint; needs the recorded rest lengths and the scene (NaN otherwise);
- ``cost_of_transport`` (J / (kg m)) = muscle work / (body mass x distance travelled).

Centre of mass: plate centres weighted by plate volume (the paper's plates share one
density). Body length and plate sizes come from the trajectory file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields

import numpy as np

from .analysis import muscle_lengths, outline_nodes
from .simulate import Trajectory

__all__ = ["AnalysisError", "SwimKinematics", "analyze", "midline", "swimming_frame"]


class AnalysisError(ValueError):
    """A trajectory cannot be analyzed (unreadable, too short, or a bad window); the message
    names the file or the value."""


@dataclass
class SwimKinematics:
    """Per-fish arrays [fish]; units in the module docstring."""

    speed: np.ndarray
    speed_bl: np.ndarray
    frequency: np.ndarray
    amplitude: np.ndarray
    amplitude_bl: np.ndarray
    strouhal: np.ndarray
    stride_bl: np.ndarray
    muscle_work: np.ndarray
    cost_of_transport: np.ndarray
    window: tuple[float, float]

    def rows(self) -> list[dict]:
        """One dict per fish (for tables); a figure that is undefined is NaN or infinite."""
        names = [f.name for f in fields(self) if f.name != "window"]
        return [{k: float(getattr(self, k)[i]) for k in names} for i in range(len(self.speed))]

    def json_rows(self) -> list[dict]:
        """:meth:`rows` for JSON: an undefined figure (NaN, infinite) is ``None`` (``null``)."""
        return [{k: v if math.isfinite(v) else None for k, v in row.items()} for row in self.rows()]


def midline(traj: Trajectory) -> np.ndarray:
    """Midline nodes [F, fish, n + 1, 3] (m): nose to tail tip, halfway between the left and
    right outline nodes."""
    nodes = outline_nodes(traj)
    n = len(traj.plate_names) // 2
    left = nodes[:, :, : n + 1]
    right = nodes[:, :, n:][:, :, ::-1]  # tail tip back to the nose, reversed: nose to tail
    return 0.5 * (left + right)


def _com(traj: Trajectory) -> np.ndarray:
    vol = np.prod(np.asarray(traj.plate_size, dtype=np.float64), axis=1)
    vol = np.where(vol > 0, vol, 1.0)
    return np.einsum("fnpc,p->fnc", traj.plate_pos, vol) / vol.sum()


def swimming_frame(traj: Trajectory, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(fitted centre-of-mass path [T, fish, 3], mean velocity [fish, 3], heading [fish, 3],
    lateral axis [fish, 3]) over the frames ``sel``; horizontal unit axes."""
    t = traj.time[sel]
    com = _com(traj)[sel]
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


def _muscle_work(traj: Trajectory, sel: np.ndarray) -> tuple[np.ndarray, float]:
    """(positive muscle work [fish] (J), body mass (kg)); NaN without rest lengths or scene."""
    nan = np.full(traj.fish_count, np.nan)
    if traj.muscle_rest_length is None or traj.scene_json in ("", "{}"):
        return nan, np.nan
    from .fish import build_model
    from .scene import scene_from_dict

    model = build_model(scene_from_dict(json.loads(traj.scene_json), "<trajectory>"), 1, "cpu")
    length = muscle_lengths(model, traj.plate_pos[sel], traj.plate_quat[sel])  # [T, fish, M]
    rest = traj.muscle_rest_length[sel]
    t = traj.time[sel]
    dt = np.diff(t)[:, None, None]
    dl = np.diff(length, axis=0)
    k = model.muscle_stiffness.numpy().astype(np.float64)
    c = model.muscle_damping.numpy().astype(np.float64)
    tension = k * (0.5 * (length[1:] + length[:-1]) - rest[1:]) + c * dl / dt
    work = np.maximum(0.0, -tension * dl).sum(axis=(0, 2))
    return work, float(model.plate_mass.numpy().astype(np.float64).sum())


def analyze(traj: Trajectory, window: float | None = None) -> SwimKinematics:
    """Kinematics of every fish over the last ``window`` seconds (default: half the run)."""
    t = traj.time
    if len(t) < 3:
        raise AnalysisError("a trajectory needs at least 3 frames to analyze")
    if window is not None and not (math.isfinite(window) and window > 0):
        raise AnalysisError(f"window {window!r}: must be a finite number of seconds > 0")
    window = 0.5 * (t[-1] - t[0]) if window is None else float(window)
    sel = t >= t[-1] - window - 1e-12
    if sel.sum() < 3:
        held = f"window {window:g} s holds {int(sel.sum())} frame(s) of the trajectory"
        raise AnalysisError(f"{held}; it needs at least 3")
    path, vel, head, lateral = swimming_frame(traj, sel)
    tail = midline(traj)[sel][:, :, -1]
    y = np.einsum("tnc,nc->tn", tail - path, lateral)
    amp = y.max(axis=0) - y.min(axis=0)
    freq = np.array([_frequency(t[sel], y[:, i]) for i in range(traj.fish_count)])
    speed = np.einsum("nc,nc->n", vel, head)
    bl = traj.body_length if traj.body_length > 0 else 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        strouhal = np.where(np.abs(speed) > 1e-9, freq * amp / np.abs(speed), np.inf)
        stride = np.where(freq > 0, speed / freq / bl, np.nan)
        work, mass = _muscle_work(traj, sel)
        dist = np.abs(speed) * (t[sel][-1] - t[sel][0])
        cot = work / (mass * dist)
    return SwimKinematics(
        speed=speed,
        speed_bl=speed / bl,
        frequency=freq,
        amplitude=amp,
        amplitude_bl=amp / bl,
        strouhal=strouhal,
        stride_bl=stride,
        muscle_work=work,
        cost_of_transport=cot,
        window=(float(t[sel][0]), float(t[sel][-1])),
    )
