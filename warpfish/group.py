"""Group metrics of the fish of a tank (numpy only; no Warp): polarisation, rotation order,
nearest-neighbour distance, fish-fish collisions and the school's state, per tank and frame.

The fish of a batch of ``tanks x fish`` fish swim ``fish`` to a tank, fish ``f`` in tank
``f // fish`` (:class:`warpfish.tank.TankLayout`). A trajectory without a tank
(``traj.tank is None``) is measured as **one tank of all its fish** (``fish_count`` of them).

Per fish and frame (arrays [frames, fish]):

- the **heading** ``h`` (unit, world): minus the normalised sum of the two nose plates' x axes
  (each plate frame's x axis points tailward), the head's heading of the photosensor
  (``head_frame`` in ``kernels/sensor.py``; :func:`headings`); ``u`` is its horizontal part,
  normalised (the metrics below are of the school seen from above);
- the **centre** ``c`` (m, world): the mean of the fish's plate centres (unweighted;
  :func:`fish_centres`).

Per tank and frame (arrays [frames, tanks], float64), over the tank's ``N`` fish:

- **polarisation** P = |(1/N) sum_i u_i| in [0, 1]: 1 when every fish points the same way,
  ~ 1/sqrt(N) for independent random headings;
- **rotation order** M = |(1/N) sum_i (r_i x u_i)_z / |r_i||, r_i the horizontal part of
  c_i minus the tank's centroid (the mean of its fish's centres): 1 when every fish swims
  tangentially round the centroid in the same sense (a mill), ~ 1/sqrt(N) for random
  headings; a fish exactly at the centroid (|r_i| = 0) adds 0. Both after Tunstrom et al.
  2013, "Collective states, multistability and transitional behavior in schooling fish",
  PLoS Comput Biol 9:e1002915;
- **nearest-neighbour distance** (body lengths): each fish's distance from its centre to the
  nearest other centre of its tank (3-D), divided by the fish's body length; its median over
  the tank's fish (``nnd_median``) and its minimum (``nnd_min``); NaN for a tank of one fish;
- **collisions** (count, cumulative to each frame): the fish-fish contact onsets of the
  tank, from the trajectory's ``fish_contact`` record: a fish's 0 -> 1 transitions from one
  frame to the next (a 1 at frame 0 counts as an onset), summed over the tank's fish and
  **halved**, since each contact touches two fish and both record it (a contact of three fish
  at once counts 1.5); None where the trajectory has no ``fish_contact``;
- **contact depth** (m): the deepest penetration of any of the tank's fish into a wall, an
  obstacle or another fish in the interval that ends at the frame (``contact_depth``); None
  where the trajectory has none;
- the **state** (:func:`state_labels`), Tunstrom et al.'s classification: "polarised" if
  P > :data:`HIGH` and M < :data:`LOW`, "milling" if M > :data:`HIGH` and P < :data:`LOW`,
  "swarm" if P < :data:`LOW` and M < :data:`LOW`, otherwise "transitional".

A fish whose poses are non-finite (an unstable simulation) makes its tank's figures NaN at
those frames (and the state "transitional"); the other tanks are unaffected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import head_heading
from .trajectory import Trajectory

__all__ = [
    "HIGH",
    "LOW",
    "STATES",
    "GroupMetrics",
    "collision_onsets",
    "fish_centres",
    "group_metrics",
    "headings",
    "nearest_neighbour",
    "polarisation",
    "report_frames",
    "report_lines",
    "rotation_order",
    "state_labels",
    "state_shares",
    "summary_line",
    "tank_shape",
]

HIGH = 0.65
"""The order parameter (P or M) above which a school is ordered in that sense (Tunstrom et al.
2013, PLoS Comput Biol 9:e1002915: polarised P > 0.65 and M < 0.35; milling M > 0.65 and
P < 0.35)."""
LOW = 0.35
"""The order parameter (P or M) below which a school is disordered in that sense (Tunstrom et
al. 2013: swarm P < 0.35 and M < 0.35)."""
STATES = ("polarised", "milling", "swarm", "transitional")
"""The states :func:`state_labels` gives, in the order tables list them."""

_PAIR_BUDGET = 4_000_000
"""Pairwise distances computed at once (frames x tanks x fish x fish) by
:func:`nearest_neighbour`; more frames are taken in chunks."""


@dataclass(frozen=True, eq=False)
class GroupMetrics:
    """The group metrics of a trajectory (definitions in the module docstring): ``time`` [F]
    (s); every other array [F, tanks] float64: ``polarisation``, ``rotation`` (1), ``nnd_median``,
    ``nnd_min`` (body lengths), ``collisions`` (cumulative count, or None),
    ``contact_depth`` (m, or None); ``fish`` the fish per tank."""

    time: np.ndarray
    fish: int
    polarisation: np.ndarray
    rotation: np.ndarray
    nnd_median: np.ndarray
    nnd_min: np.ndarray
    collisions: np.ndarray | None
    contact_depth: np.ndarray | None

    @property
    def tanks(self) -> int:
        return self.polarisation.shape[1]

    @property
    def state(self) -> np.ndarray:
        """[F, tanks] the state of each tank at each frame (:func:`state_labels`)."""
        return state_labels(self.polarisation, self.rotation)


def tank_shape(traj: Trajectory) -> tuple[int, int]:
    """(tanks, fish per tank) of ``traj``: its tank layout's, or (1, fish_count) without one."""
    if traj.tank is None:
        return 1, traj.fish_count
    return traj.tank.tanks, traj.tank.fish


def headings(traj: Trajectory) -> np.ndarray:
    """[F, fish, 3] unit headings (world): :func:`warpfish.geometry.head_heading` of the nose
    plates."""
    return head_heading(traj.plate_quat[:, :, list(traj.fish.head)])


def fish_centres(traj: Trajectory) -> np.ndarray:
    """[F, fish, 3] (m, world): the mean of each fish's plate centres."""
    return traj.plate_pos.mean(axis=2)


def _by_tank(a: np.ndarray, tanks: int, fish: int) -> np.ndarray:
    """[F, tanks x fish, ...] -> [F, tanks, fish, ...]."""
    return a.reshape(a.shape[0], tanks, fish, *a.shape[2:])


def _horizontal_unit(v: np.ndarray) -> np.ndarray:
    """[..., 3] -> [..., 2]: the x, y part normalised (NaN where it vanishes)."""
    xy = np.asarray(v, dtype=np.float64)[..., :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return xy / np.linalg.norm(xy, axis=-1, keepdims=True)


def polarisation(heading: np.ndarray) -> np.ndarray:
    """P [F, tanks] (1) from the headings [F, tanks, fish, 3] (or [..., 2]; any length, the
    horizontal direction is used): |mean over the tank's fish of the unit horizontal headings|."""
    u = _horizontal_unit(heading)
    return np.linalg.norm(u.mean(axis=-2), axis=-1)


def rotation_order(centre: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """M [F, tanks] (1) from the centres [F, tanks, fish, 3] (m) and headings [F, tanks, fish,
    3]: |mean over the tank's fish of (r_i x u_i)_z / |r_i||, r_i the horizontal offset of the
    fish's centre from the tank's centroid, u_i its unit horizontal heading; a fish at the
    centroid adds 0."""
    c = np.asarray(centre, dtype=np.float64)[..., :2]
    r = c - c.mean(axis=-2, keepdims=True)
    norm = np.linalg.norm(r, axis=-1)
    u = _horizontal_unit(heading)
    cross = r[..., 0] * u[..., 1] - r[..., 1] * u[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.where(norm > 0, cross / np.where(norm > 0, norm, 1.0), 0.0)
    term = np.where(np.isfinite(norm), term, np.nan)
    return np.abs(term.mean(axis=-1))


def nearest_neighbour(centre: np.ndarray) -> np.ndarray:
    """[F, tanks, fish] (m): each fish's distance to the nearest other fish of its tank, centre
    to centre, from the centres [F, tanks, fish, 3]; NaN for a tank of one fish."""
    c = np.asarray(centre, dtype=np.float64)
    F, T, N = c.shape[:3]
    out = np.full((F, T, N), np.nan)
    if N < 2:
        return out
    step = max(1, _PAIR_BUDGET // max(1, T * N * N))
    eye = np.eye(N, dtype=bool)
    for f0 in range(0, F, step):
        x = c[f0 : f0 + step]
        d = np.linalg.norm(x[:, :, :, None, :] - x[:, :, None, :, :], axis=-1)
        d[:, :, eye] = np.inf
        out[f0 : f0 + step] = d.min(axis=-1)
    return out


def collision_onsets(fish_contact: np.ndarray, fish: int) -> np.ndarray:
    """[F, tanks] float64: the cumulative fish-fish contact onsets of each tank up to each frame
    from ``fish_contact`` [F, tanks x fish] (0/1): every fish's 0 -> 1 transitions (a 1 at frame
    0 counts), summed over the tank's fish and halved (each contact is recorded by both fish)."""
    c = np.asarray(fish_contact, dtype=np.int64)
    before = np.concatenate([np.zeros_like(c[:1]), c[:-1]], axis=0)
    onsets = ((c == 1) & (before == 0)).astype(np.float64)
    per_tank = _by_tank(onsets, c.shape[1] // fish, fish).sum(axis=2)
    return 0.5 * np.cumsum(per_tank, axis=0)


def state_labels(P: np.ndarray, M: np.ndarray) -> np.ndarray:
    """The state of each entry of P and M (arrays of one shape): "polarised" if P > HIGH and
    M < LOW, "milling" if M > HIGH and P < LOW, "swarm" if P < LOW and M < LOW, otherwise
    "transitional" (NaN included). Returns a str array of that shape."""
    P, M = np.asarray(P, dtype=np.float64), np.asarray(M, dtype=np.float64)
    out = np.full(np.broadcast(P, M).shape, STATES[3], dtype="<U12")
    out[(P > HIGH) & (M < LOW)] = STATES[0]
    out[(M > HIGH) & (P < LOW)] = STATES[1]
    out[(P < LOW) & (M < LOW)] = STATES[2]
    return out


def group_metrics(traj: Trajectory) -> GroupMetrics:
    """The group metrics of every tank of ``traj`` at every frame (see the module docstring; a
    trajectory without a tank is one tank of all its fish). Raises ``ValueError`` for a fish
    without a body length (no figures in body lengths) or without a nose pair."""
    if not traj.body_length > 0:
        raise ValueError(f"the fish's body length is {traj.body_length!r} m: no distances in body lengths")
    T, N = tank_shape(traj)
    c = _by_tank(fish_centres(traj), T, N)
    h = _by_tank(headings(traj), T, N)
    nnd = nearest_neighbour(c) / traj.body_length
    with np.errstate(all="ignore"):
        median = np.median(nnd, axis=-1) if N > 1 else np.full(nnd.shape[:2], np.nan)
        low = nnd.min(axis=-1) if N > 1 else np.full(nnd.shape[:2], np.nan)
    depth = None
    if traj.contact_depth is not None:
        depth = _by_tank(np.asarray(traj.contact_depth, dtype=np.float64), T, N).max(axis=2)
    return GroupMetrics(
        time=np.asarray(traj.time, dtype=np.float64),
        fish=N,
        polarisation=polarisation(h),
        rotation=rotation_order(c, h),
        nnd_median=median,
        nnd_min=low,
        collisions=None if traj.fish_contact is None else collision_onsets(traj.fish_contact, N),
        contact_depth=depth,
    )


def state_shares(states: np.ndarray) -> dict[str, float]:
    """The share (0..1) of the entries of ``states`` (any shape) in each of :data:`STATES`."""
    s = np.asarray(states).reshape(-1)
    return {k: float(np.mean(s == k)) if s.size else 0.0 for k in STATES}


def summary_line(traj: Trajectory, g: GroupMetrics | None = None) -> str:
    """One line: tanks and fish per tank; at the final frame the median over the tanks of P,
    M and the tanks' median nearest-neighbour distance (body lengths); the share of the tanks
    in each state at the final frame; the fish-fish collisions over the run (all tanks); the
    deepest penetration (mm) over the run, where the trajectory records it. ``g``: the
    metrics if already computed (:func:`group_metrics`)."""
    g = group_metrics(traj) if g is None else g
    with np.errstate(all="ignore"):
        p, m = np.median(g.polarisation[-1]), np.median(g.rotation[-1])
        nnd = np.median(g.nnd_median[-1])
    shares = state_shares(g.state[-1])
    share = ", ".join(f"{k} {100 * v:.0f}%" for k, v in shares.items())
    coll = "collisions not recorded" if g.collisions is None else f"{g.collisions[-1].sum():g} fish-fish collisions"
    parts = [
        f"{g.tanks} tank{'s' if g.tanks != 1 else ''} x {g.fish} fish",
        f"final (median over tanks) P {p:.3f}, M {m:.3f}, NND {nnd:.2f} BL",
        share,
        coll,
    ]
    if g.contact_depth is not None:
        parts.append(f"deepest penetration {1000 * float(np.max(g.contact_depth)):.2f} mm")
    return "; ".join(parts)


def report_frames(frame_count: int, count: int = 5) -> np.ndarray:
    """``count`` frame indices evenly spaced from the first frame to the last (fewer for a
    shorter trajectory, each frame once)."""
    return np.unique(np.linspace(0, frame_count - 1, count).round().astype(np.int64))


def _cell(v: float, spec: str) -> str:
    return format(v, spec) if np.isfinite(v) else "-"


def report_lines(g: GroupMetrics, frames: int = 5, rows: int = 16) -> list[str]:
    """The tables ``warpfish analyze`` prints for a trajectory with tanks (Markdown): over the
    run, at ``frames`` evenly spaced frames, the median over the tanks of P, M and the tanks'
    median nearest-neighbour distance, the smallest distance of any tank, the share of tanks in
    each state and the collisions so far (all tanks); then, at the final frame, one row per
    tank (the first ``rows`` tanks), with its collisions and deepest penetration over the run."""
    with np.errstate(all="ignore"):
        P, M = np.median(g.polarisation, axis=1), np.median(g.rotation, axis=1)
        nnd = np.median(g.nnd_median, axis=1)
        low = np.min(g.nnd_min, axis=1)
    state = g.state
    out = [
        f"over the run (median over the {g.tanks} tanks; NND min: the closest pair of any tank; shares of the tanks "
        f"per state; collisions so far, all tanks):",
        "| t (s) | P | M | NND (BL) | NND min (BL) | " + " | ".join(STATES) + " | collisions |",
        "| ---: | ---: | ---: | ---: | ---: | " + " | ".join("---:" for _ in STATES) + " | ---: |",
    ]
    for f in report_frames(len(g.time), frames):
        shares = state_shares(state[f])
        coll = "-" if g.collisions is None else f"{g.collisions[f].sum():g}"
        out.append(
            f"| {g.time[f]:.2f} | {_cell(P[f], '.3f')} | {_cell(M[f], '.3f')} | {_cell(nnd[f], '.2f')} | "
            f"{_cell(low[f], '.2f')} | " + " | ".join(f"{100 * shares[k]:.0f}%" for k in STATES) + f" | {coll} |"
        )
    out += [
        f"per tank at t = {g.time[-1]:.2f} s (collisions and deepest penetration: over the run):",
        "| tank | P | M | state | NND (BL) | NND min (BL) | collisions | deepest (mm) |",
        "| ---: | ---: | ---: | :--- | ---: | ---: | ---: | ---: |",
    ]
    for k in range(min(g.tanks, rows)):
        coll = "-" if g.collisions is None else f"{g.collisions[-1, k]:g}"
        depth = "-" if g.contact_depth is None else f"{1000 * g.contact_depth[:, k].max():.2f}"
        out.append(
            f"| {k} | {_cell(g.polarisation[-1, k], '.3f')} | {_cell(g.rotation[-1, k], '.3f')} | {state[-1, k]} | "
            f"{_cell(g.nnd_median[-1, k], '.2f')} | {_cell(g.nnd_min[-1, k], '.2f')} | {coll} | {depth} |"
        )
    if g.tanks > rows:
        out.append(f"(the first {rows} of {g.tanks} tanks; the line above and group.png cover every tank)")
    if g.collisions is None or g.contact_depth is None:
        out.append("-: not recorded in the trajectory (fish_contact, contact_depth) or undefined")
    return out
