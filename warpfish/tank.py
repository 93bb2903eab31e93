"""Tanks: many fish in one water, with walls and obstacles (numpy only; the kernels' view is
:mod:`warpfish.kernels.tank`).

A batch of ``tanks x fish`` fish is ``tanks`` tanks of ``[tank] fish`` fish each: fish ``f``
swims in tank ``f // fish``. Every tank is a world of its own, in the same world coordinates
(as MuJoCo Warp's worlds are): the fish of a tank touch and sense each other, never those of
another tank, so a tank's trajectory is the same alone or in any batch.

:class:`TankLayout` is what a trajectory file carries of the tanks (``tank/*``), so that every
reader (analysis, USD, plots) needs no scene:

- ``fish`` () the fish per tank; ``walls`` () "none", "box" or "cylinder";
- ``centre`` [3] (m, world) the tanks' centre, ``size`` [3] (m) their inner extents (a
  cylinder: diameter, diameter, height), the height the posts span;
- ``cylinders`` [tanks, C, 3] vertical posts (x, y of the axis, m, world; radius, m), from
  ``centre[2] - size[2] / 2`` to ``centre[2] + size[2] / 2``;
- ``spheres`` [tanks, S, 4] (x, y, z, m, world; radius, m);
- ``index`` [tanks] each tank's number in its scene (its random streams: ``(seed, index,
  0)`` its posts, ``(seed, index, 1)`` its fish).

:func:`tank_layout` draws a scene's tanks; :func:`tank_origins` places their fish.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import SceneError

__all__ = ["TankLayout", "open_water", "tank_layout", "tank_origins", "uses_tanks"]

PLACEMENT_TRIES = 200
"""Draws per fish (and per post) before the placement gives up and says the region is too small."""


@dataclass(frozen=True, eq=False)
class TankLayout:
    """The tanks of a batch (see the module docstring for the fields, units and shapes)."""

    fish: int
    walls: str
    centre: np.ndarray
    size: np.ndarray
    cylinders: np.ndarray
    spheres: np.ndarray
    index: np.ndarray

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "fish", int(self.fish))
        set_(self, "walls", str(self.walls))
        set_(self, "centre", np.asarray(self.centre, dtype=np.float64).reshape(3))
        set_(self, "size", np.asarray(self.size, dtype=np.float64).reshape(3))
        set_(self, "index", np.asarray(self.index, dtype=np.int64).reshape(-1))
        T = len(self.index)
        set_(self, "cylinders", np.asarray(self.cylinders, dtype=np.float64).reshape(T, -1, 3))
        set_(self, "spheres", np.asarray(self.spheres, dtype=np.float64).reshape(T, -1, 4))
        if self.fish < 1:
            raise ValueError(f"tank fish: {self.fish}, expected at least 1")
        if self.walls not in ("none", "box", "cylinder"):
            raise ValueError(f"tank walls: {self.walls!r}, expected none, box or cylinder")
        for name in ("centre", "size", "cylinders", "spheres"):
            if not np.isfinite(getattr(self, name)).all():
                raise ValueError(f"tank {name}: not finite")

    @property
    def tanks(self) -> int:
        return len(self.index)

    @property
    def fish_count(self) -> int:
        """The fish of the batch: tanks x fish per tank."""
        return self.tanks * self.fish

    @property
    def post_span(self) -> tuple[float, float]:
        """(bottom, top) z of the vertical posts (m, world)."""
        half = 0.5 * self.size[2]
        return float(self.centre[2] - half), float(self.centre[2] + half)

    def select(self, tanks: Sequence[int]) -> TankLayout:
        """The layout of the batch's tanks ``tanks`` alone (in that order)."""
        k = np.asarray(tanks, dtype=np.int64)
        return TankLayout(self.fish, self.walls, self.centre, self.size, self.cylinders[k], self.spheres[k],
                          self.index[k])  # fmt: skip

    def arrays(self, prefix: str = "tank/") -> dict[str, np.ndarray]:
        """The layout as plain arrays for an npz file, each name under ``prefix``."""
        return {
            f"{prefix}fish": np.int64(self.fish),
            f"{prefix}walls": np.asarray(self.walls),
            f"{prefix}centre": self.centre,
            f"{prefix}size": self.size,
            f"{prefix}cylinders": self.cylinders,
            f"{prefix}spheres": self.spheres,
            f"{prefix}index": self.index,
        }

    @classmethod
    def from_arrays(cls, z, prefix: str = "tank/") -> TankLayout | None:
        """The layout stored by :meth:`arrays` in ``z`` (an npz file or a mapping), or None if
        it holds none; ``KeyError`` / ``ValueError`` for an incomplete or inconsistent one."""
        files = set(z.files) if hasattr(z, "files") else set(z)
        if f"{prefix}fish" not in files:
            return None
        return cls(
            fish=int(z[f"{prefix}fish"]),
            walls=str(z[f"{prefix}walls"]),
            centre=z[f"{prefix}centre"],
            size=z[f"{prefix}size"],
            cylinders=z[f"{prefix}cylinders"],
            spheres=z[f"{prefix}spheres"],
            index=z[f"{prefix}index"],
        )


def uses_tanks(scene) -> bool:
    """Whether the scene's ``[tank]`` makes anything of tanks: more than one fish a tank, walls
    or obstacles. A scene without (every shipped light scene) swims its fish alone, in open water,
    each fish placed by ``[fish]``."""
    t = scene.tank
    return (
        t.fish > 1
        or t.walls != "none"
        or bool(t.cylinders)
        or bool(t.spheres)
        or t.random_cylinders > 0
        or t.obstacles[1] > 0
    )


def open_water(scene):
    """``scene`` with its fish alone in open water: ``[tank]`` as if absent (no walls, no posts,
    one fish a tank); ``scene`` itself where it uses no tanks."""
    if not uses_tanks(scene):
        return scene
    return scene.replace("tank", fish=1, walls="none", cylinders=[], spheres=[], random_cylinders=0, obstacles=[0, 0])


def _rng(seed: int, tank: int, stream: int) -> np.random.Generator:
    """Tank ``tank``'s random stream ``stream`` (0: its posts, 1: its fish)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(tank), int(stream)]))


def tank_layout(scene, tanks: int | Sequence[int] | None = None) -> TankLayout:
    """The scene's tanks: ``tanks`` (default ``[tank] tanks``) tanks numbered 0..tanks-1, or
    the tanks of those numbers; each tank's drawn posts come from its own stream ``(seed,
    number, 0)``, so tank ``k`` is the same in any batch. Raises :class:`SceneError` if the posts
    do not fit in the region."""
    t = scene.tank
    index = np.arange(t.tanks if tanks is None else tanks) if tanks is None or isinstance(tanks, int) else tanks
    index = np.asarray(index, dtype=np.int64).reshape(-1)
    centre = np.asarray(t.centre, dtype=np.float64)
    fixed_c = np.array([[c[0] + centre[0], c[1] + centre[1], c[2]] for c in t.cylinders]).reshape(-1, 3)
    fixed_s = np.array([[s[0] + centre[0], s[1] + centre[1], s[2] + centre[2], s[3]] for s in t.spheres])
    fixed_s = fixed_s.reshape(-1, 4)
    cylinders = np.zeros((len(index), len(fixed_c) + t.random_cylinders, 3))
    for k, number in enumerate(index):
        rng = _rng(t.seed, number, 0)
        posts = list(fixed_c)
        for _ in range(t.random_cylinders):
            posts.append(_draw_post(rng, t, centre, posts, fixed_s))
        cylinders[k] = np.asarray(posts).reshape(-1, 3)
    spheres = np.broadcast_to(fixed_s, (len(index),) + fixed_s.shape).copy()
    return TankLayout(t.fish, t.walls, centre, t.size, cylinders, spheres, index)


def _draw_post(rng: np.random.Generator, t, centre: np.ndarray, posts: list, spheres: np.ndarray) -> np.ndarray:
    lo, hi = t.random_radius
    for _ in range(PLACEMENT_TRIES):
        r = rng.uniform(lo, hi)
        xy = centre[:2] + rng.uniform(-0.5, 0.5, 2) * np.asarray(t.region[:2])
        clear = all(math.hypot(*(xy - p[:2])) > r + p[2] + 0.05 for p in posts)
        clear = clear and all(math.hypot(*(xy - s[:2])) > r + s[3] + 0.05 for s in spheres)
        if clear:
            return np.array([xy[0], xy[1], r])
    raise SceneError(f"[tank] random_cylinders: {t.random_cylinders} posts of radius {lo:g}..{hi:g} m do not fit "
                     f"apart in [tank] region {list(t.region)} m")  # fmt: skip


def _clearance(layout: TankLayout, k: int, p: np.ndarray) -> float:
    """m: how far the point ``p`` [3] (world) is from tank ``k``'s walls and obstacles (its
    surfaces; negative inside one)."""
    c, half = layout.centre, 0.5 * layout.size
    d = np.inf
    if layout.walls == "box":
        d = float(np.min(half - np.abs(p - c)))
    elif layout.walls == "cylinder":
        d = min(half[0] - math.hypot(*(p[:2] - c[:2])), half[2] - abs(p[2] - c[2]))
    for x, y, r in layout.cylinders[k]:
        d = min(d, math.hypot(p[0] - x, p[1] - y) - r)
    for x, y, z, r in layout.spheres[k]:
        d = min(d, math.dist(p, (x, y, z)) - r)
    return d


def tank_origins(scene, layout: TankLayout, body_length: float) -> np.ndarray:
    """World poses [tanks x fish, 7] (position m, quaternion xyzw; float64) of the fish frames
    (nose at the origin, +X the heading) of ``layout``'s tanks: in tank ``k``, from its stream
    ``(seed, number, 1)``, each fish's body centre (half a body length behind its nose) drawn in
    ``[tank] region`` about the centre, its heading within ``[fish] heading +- [tank]
    heading_spread / 2``, every body centre at least ``body_length`` (m) from every other and
    half a body length clear of the walls and obstacles. Raises :class:`SceneError` if the
    fish do not fit."""
    t = scene.tank
    region = np.asarray(t.region, dtype=np.float64)
    out = np.zeros((layout.fish_count, 7))
    for k, number in enumerate(layout.index):
        rng = _rng(t.seed, number, 1)
        centres: list[np.ndarray] = []
        for f in range(layout.fish):
            for _ in range(PLACEMENT_TRIES):
                body = layout.centre + rng.uniform(-0.5, 0.5, 3) * region
                heading = scene.fish.heading + rng.uniform(-0.5, 0.5) * t.heading_spread
                ok = all(np.linalg.norm(body - b) >= body_length for b in centres)
                if ok and _clearance(layout, k, body) >= 0.5 * body_length:
                    break
            else:
                raise SceneError(
                    f"[tank] region: {layout.fish} fish at least one body length ({body_length:.3g} m) apart and "
                    f"half a body length clear of the walls and obstacles do not fit in {list(t.region)} m"
                )
            centres.append(body)
            forward = np.array([math.cos(heading), math.sin(heading), 0.0])
            row = k * layout.fish + f
            out[row, :3] = body + 0.5 * body_length * forward
            out[row, 3:] = [0.0, 0.0, math.sin(0.5 * heading), math.cos(0.5 * heading)]
    return out
