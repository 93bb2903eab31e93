"""Where the lights are and how they move: the training, validation and held-out lights of an
evolution, and their paths.

A light starts at a point (m, world). With ``[light] speed`` > 0 it moves at that speed, at
the start's height, along a path of circular arcs (:class:`LightPaths`): it sets off along the
horizontal perpendicular to the eye's start line of sight to it, on the side away from the
start heading (a light dead ahead sets off to the left), so that the fish has to chase it; with
``[light] turn_rate`` > 0 the path turns, each arc ``[light] turn_interval`` s long at a turn
rate drawn U(-turn_rate, turn_rate) for that light (a smooth path: its heading is continuous);
else it is one straight line. A mirrored light (bearing -b for b) starts mirrored and turns
mirrored. The kernel evaluates the same closed form (:func:`warpfish.kernels.brain.light_position`).

- :func:`trial_lights`: generation ``g``'s lights, drawn anew every generation, the same for
  every genome (Sims 1994); stream 1 gives the fixed :func:`validation_lights`;
- :func:`held_out_lights`: the held-out set, bearings evenly over the scene's range, never
  drawn by the other streams, each with its own path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene import Scene

__all__ = [
    "VALIDATION_LIGHTS",
    "LightPaths",
    "eye_at_rest",
    "held_out_lights",
    "light_paths",
    "trial_lights",
    "validation_lights",
]

VALIDATION_LIGHTS = 8
"""Lights (4 mirrored pairs) of :func:`validation_lights`, on which the champion is chosen."""

HELD_OUT_STREAM = 0x7A7
"""The random stream of the held-out lights' turns (the training lights' streams are
``[seed, generation, 0x11647 + stream]``)."""


@dataclass(frozen=True)
class LightPaths:
    """The lights of F fish: ``start`` [F, 3] (m, world, float64) at time 0; ``arcs`` [F, S, 4]
    (float64): each arc's start x, y (m, world), heading (rad, about +Z from +X) and turn rate
    (rad/s, + to the left), arc ``k`` beginning at ``k * interval`` s (the last one goes on);
    ``speed`` (m/s) along the path, 0 for still lights."""

    start: np.ndarray
    arcs: np.ndarray
    speed: float
    interval: float

    def __len__(self) -> int:
        return len(self.start)

    @property
    def moving(self) -> bool:
        return self.speed > 0.0

    def __getitem__(self, index) -> LightPaths:
        """The lights of the fish ``index`` selects (a slice or an index array)."""
        return LightPaths(self.start[index], self.arcs[index], self.speed, self.interval)

    def tile(self, n: int) -> LightPaths:
        """The F lights repeated ``n`` times (n F fish: every genome of a batch the same lights)."""
        return LightPaths(np.tile(self.start, (n, 1)), np.tile(self.arcs, (n, 1, 1)), self.speed, self.interval)

    def with_arcs(self, n: int) -> LightPaths:
        """The same paths as ``n`` arcs (at least as many as they have): a path's last arc
        goes on at its turn rate, cut into arcs of ``interval`` s."""
        arcs = [self.arcs[:, k] for k in range(self.arcs.shape[1])]
        while len(arcs) < n:
            x, y, h, w = arcs[-1].T
            dx, dy = _arc_offset(self.speed, h, w, np.float64(self.interval))
            arcs.append(np.stack([x + dx, y + dy, h + w * self.interval, w], axis=1))
        return LightPaths(self.start, np.stack(arcs, axis=1), self.speed, self.interval)

    def at(self, time: np.ndarray) -> np.ndarray:
        """Positions [len(time), F, 3] (m, world) at the episode times ``time`` (s)."""
        t = np.asarray(time, dtype=np.float64).reshape(-1, 1)
        if not self.moving:
            return np.broadcast_to(self.start, (len(t), *self.start.shape)).copy()
        k = np.minimum((t / self.interval).astype(np.int64), self.arcs.shape[1] - 1)  # [T, 1]
        arc = self.arcs[np.arange(len(self))[None], k]  # [T, F, 4]
        s = t - k * self.interval
        x, y, heading, turn = arc[..., 0], arc[..., 1], arc[..., 2], arc[..., 3]
        dx, dy = _arc_offset(self.speed, heading, turn, s)
        z = np.broadcast_to(self.start[None, :, 2], x.shape)
        return np.stack([x + dx, y + dy, z], axis=-1)


def _arc_offset(speed: float, heading: np.ndarray, turn: np.ndarray, s: np.ndarray):
    """(dx, dy) (m) along an arc of ``speed`` m/s, start ``heading`` (rad) and ``turn`` rate
    (rad/s) after ``s`` s: a straight line where the turn rate is 0 (as the kernel)."""
    straight = np.abs(turn) <= 1e-9
    w = np.where(straight, 1.0, turn)
    dx = np.where(straight, speed * s * np.cos(heading), speed / w * (np.sin(heading + w * s) - np.sin(heading)))
    dy = np.where(straight, speed * s * np.sin(heading), speed / w * (np.cos(heading) - np.cos(heading + w * s)))
    return dx, dy


def eye_at_rest(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(eye position [3], heading [3]) of the scene's fish at its start (m, world): the fish
    frame's origin is the nose (``[fish] position``), its x axis the heading."""
    yaw = scene.fish.heading
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    nose = np.asarray(scene.fish.position, dtype=np.float64)
    return nose - heading * scene.sensor.eye_offset, heading


def _to_world(scene: Scene, offsets: np.ndarray) -> np.ndarray:
    eye, heading = eye_at_rest(scene)
    left = np.array([-heading[1], heading[0], 0.0])
    o = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    return eye + o[:, :1] * heading + o[:, 1:2] * left + o[:, 2:3] * np.array([0.0, 0.0, 1.0])


def arc_count(scene: Scene) -> int:
    """Arcs of a turning light's path that an episode reaches (1 for a straight path)."""
    L = scene.light
    if L.speed == 0.0 or L.turn_rate == 0.0:
        return 1
    return max(1, math.ceil(scene.evolution.episode_seconds / L.turn_interval))


def light_paths(scene: Scene, starts: np.ndarray, turns: np.ndarray | None = None) -> LightPaths:
    """The paths of lights that start at ``starts`` [F, 3] (m, world), their arcs' turn rates
    ``turns`` [F, S] (rad/s; None: straight paths): see the module doc."""
    L = scene.light
    start = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
    F = len(start)
    turns = np.zeros((F, 1)) if turns is None else np.asarray(turns, dtype=np.float64).reshape(F, -1)
    eye, heading = eye_at_rest(scene)
    d = start - eye
    d[:, 2] = 0.0
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    perp = np.stack([-d[:, 1], d[:, 0]], axis=1)  # d turned 90 degrees left
    left = np.array([-heading[1], heading[0], 0.0])
    side = np.where(d @ left < -1e-9, -1.0, 1.0)  # away from the heading: a light on the right turns right
    v = side[:, None] * perp
    arcs = np.zeros((F, turns.shape[1], 4))
    x, y, h = start[:, 0].copy(), start[:, 1].copy(), np.arctan2(v[:, 1], v[:, 0])
    for k in range(turns.shape[1]):
        arcs[:, k] = np.stack([x, y, h, turns[:, k]], axis=1)
        dx, dy = _arc_offset(L.speed, h, turns[:, k], np.float64(L.turn_interval))
        x, y, h = x + dx, y + dy, h + turns[:, k] * L.turn_interval
    return LightPaths(start, arcs, float(L.speed), float(L.turn_interval))


def _draw_turns(scene: Scene, rng: np.random.Generator, n: int) -> np.ndarray | None:
    L = scene.light
    if L.speed == 0.0 or L.turn_rate == 0.0:
        return None
    return rng.uniform(-L.turn_rate, L.turn_rate, (n, arc_count(scene)))


def trial_lights(scene: Scene, seed: int, generation: int, trials: int, stream: int = 0) -> LightPaths:
    """Generation ``generation``'s ``trials`` lights (Sims 1994: drawn anew every generation,
    the same for every genome). From ``[light] positions`` if given, else at distance
    U(d_lo, d_hi) and bearing U(-b, b) from the eye, height U(-z, z); with ``[light] mirror``
    trial 2i+1 is trial 2i mirrored across the start heading (its path mirrored too). A turning
    path's turn rates are drawn after the positions from the same stream. ``stream`` 1 gives
    the validation lights on which the champion is chosen (see ``warpfish.evolve``)."""
    L = scene.light
    rng = np.random.default_rng([seed, generation, 0x11647 + stream])
    mirror = L.mirror and trials > 1
    n = (trials + 1) // 2 if mirror else trials
    if L.positions:
        pts = np.asarray(L.positions, dtype=np.float64)
        offsets = pts[np.resize(rng.permutation(len(pts)), n)]
    else:
        lo, hi = L.distance
        r = rng.uniform(lo, hi, n)
        b = rng.uniform(-L.bearing, L.bearing, n)
        z = rng.uniform(-L.depth, L.depth, n)
        offsets = np.stack([r * np.cos(b), r * np.sin(b), z], axis=1)
    turns = _draw_turns(scene, rng, n)
    if mirror:  # each light and its mirror image across the start heading
        offsets = np.stack([offsets, offsets * [1.0, -1.0, 1.0]], axis=1).reshape(-1, 3)[:trials]
        if turns is not None:
            turns = np.stack([turns, -turns], axis=1).reshape(-1, turns.shape[1])[:trials]
    return light_paths(scene, _to_world(scene, offsets), turns)


def validation_lights(scene: Scene) -> LightPaths:
    """The :data:`VALIDATION_LIGHTS` fixed validation lights: drawn like the training lights but
    from their own stream, the same every generation."""
    return trial_lights(scene, scene.evolution.seed, 0, VALIDATION_LIGHTS, stream=1)


def held_out_lights(scene: Scene) -> LightPaths:
    """The H held-out lights: bearings evenly over [-b, b], distances spread evenly over
    [d_lo, d_hi] in a fixed shuffled order, at the eye's height, each turning path its own
    (drawn from :data:`HELD_OUT_STREAM`); never drawn by :func:`trial_lights`' streams."""
    L = scene.light
    H = L.held_out
    lo, hi = L.distance
    bear = -L.bearing + 2 * L.bearing * (np.arange(H) + 0.5) / H
    r = lo + (hi - lo) * np.random.default_rng(7).permutation(H) / max(1, H - 1)
    starts = _to_world(scene, np.stack([r * np.cos(bear), r * np.sin(bear), np.zeros(H)], axis=1))
    turns = _draw_turns(scene, np.random.default_rng([7, HELD_OUT_STREAM]), H)
    return light_paths(scene, starts, turns)
