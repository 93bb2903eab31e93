"""An evolution's trials: each fish's light and, in a scene with tanks, its tank, with the
posts between its eye and its light (``[tank] obstacles``), or a school's tank with its
predator.

A :class:`Trials` is what one episode gives each fish to swim in: its light
(:class:`~warpfish.lights.LightPaths`) and, where the scene uses tanks
(:func:`warpfish.tank.uses_tanks`), a tank of its own (a :class:`~warpfish.tank.TankLayout` of
one fish a tank): the scene's walls, its fixed posts and spheres, and the posts drawn for that
trial between the eye's start and the light:

- ``[tank] obstacles`` = [lo, hi]: each trial draws lo..hi posts (uniformly), radius
  U(``obstacle_radius``); the first post's axis on the straight line from the eye to the light
  (within half its radius of it), at a fraction U(``obstacle_span``) of the way; every other
  post at such a fraction too, within 1.5 body lengths either side of the line; every post
  5 cm clear of the others and its surface 10 cm clear of the eye (a post that finds no such
  place in 200 draws is left out). Unused slots are posts of radius 0, which the kernels skip
  (:func:`warpfish.kernels.tank.world_loads`);
- posts drawn per tank (``[tank] random_cylinders``) come after, in ``[tank] region``, from the
  same stream.

The streams: the training trials of generation ``g`` from ``[seed, g, 0x0B57 + stream]``
(stream 1: the validation trials), the held-out trials from ``[7, 0x0B57 + 0x7A7]``, so the
held-out layouts are never drawn in training. Lights mirrored across the start heading
(``[light] mirror``) get their posts mirrored too.

With a ``[predator]`` a trial is a tank of ``[tank] fish`` fish sharing the genome
(:func:`school_trials`): its posts from :func:`warpfish.tank.tank_layout`, its fish's start
poses from :func:`warpfish.tank.tank_origins` (each tank number's own streams), its predator's
start on the edge of ``[tank] region``. Generation ``g``'s tanks are numbered
``TRAINING_TANKS + g K + k``, the validation tanks from ``VALIDATION_TANKS``, the held-out ones
from ``HELD_OUT_TANKS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lights import VALIDATION_LIGHTS, LightPaths, eye_at_rest, held_out_lights, trial_lights
from .scene import Scene
from .tank import PLACEMENT_TRIES, TankLayout, _clearance, _draw_post, tank_layout, tank_origins, uses_tanks

__all__ = [
    "Trials",
    "check_trials",
    "fish_per_trial",
    "held_out_trials",
    "school_trials",
    "training_trials",
    "validation_count",
    "validation_trials",
]

POST_STREAM = 0x0B57
"""The random streams of the trials' posts: ``[seed, generation, POST_STREAM + stream]``."""
HELD_OUT_POST_STREAM = POST_STREAM + 0x7A7
POST_GAP = 0.05
"""m: the least gap between two posts of a trial."""
EYE_CLEARANCE = 0.10
"""m: the least gap between a post's surface and the eye's start."""
TRAINING_TANKS = 1_000
"""The number of generation 0's first training tank (a school's trials: tank ``TRAINING_TANKS +
g K + k``), then :data:`VALIDATION_TANKS` and :data:`HELD_OUT_TANKS`: the three never meet for
fewer than 10^7 tank-trials of training."""
VALIDATION_TANKS = 10**8
VALIDATION_SCHOOLS = 4
"""The validation tanks of a school scene (a tank of 16 fish costs what 16 validation lights do)."""
HELD_OUT_TANKS = 2 * 10**8
LATERAL = 1.5
"""Body lengths: how far either side of the eye-to-light line the posts after the first lie."""


@dataclass(frozen=True)
class Trials:
    """The trials of F fish: ``lights`` (F lights); ``tanks`` (T tanks of ``tanks.fish`` fish
    each, T x fish = F; None: every fish alone in open water); ``starts`` [F, 7] (m, world;
    quaternion xyzw) each fish frame's start pose (None: the scene's ``[fish]`` start, every
    fish at the same); ``predators`` [T, 3] (m, world) where each tank's predator starts (None:
    no predator)."""

    lights: LightPaths
    tanks: TankLayout | None = None
    starts: np.ndarray | None = None
    predators: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.tanks is not None and self.tanks.fish_count != len(self.lights):
            raise ValueError(f"trials of {len(self.lights)} lights in tanks of {self.tanks.fish_count} fish")
        if self.starts is not None and self.starts.shape != (len(self.lights), 7):
            raise ValueError(f"start poses {self.starts.shape} for {len(self.lights)} fish")
        if self.predators is not None and (self.tanks is None or len(self.predators) != self.tanks.tanks):
            raise ValueError("predators need one tank each")

    def __len__(self) -> int:
        return len(self.lights)

    @property
    def fish_per_tank(self) -> int:
        return 1 if self.tanks is None else self.tanks.fish

    def __getitem__(self, index) -> Trials:
        """The trials of the fish ``index`` selects (an index array), whole tanks in order."""
        k = np.arange(len(self))[index]
        per = self.fish_per_tank
        tanks = k[::per] // per
        if len(k) % per or not np.array_equal(k, (tanks[:, None] * per + np.arange(per)).ravel()):
            raise ValueError(f"trials are taken in whole tanks of {per} fish")
        return Trials(
            self.lights[k],
            None if self.tanks is None else self.tanks.select(tanks),
            None if self.starts is None else self.starts[k],
            None if self.predators is None else self.predators[tanks],
        )

    def tile(self, n: int) -> Trials:
        """The F trials repeated ``n`` times (every genome of a batch the same trials)."""
        return self[np.tile(np.arange(len(self)), n)]

    @property
    def posts(self) -> np.ndarray:
        """[T, C, 3] each tank's posts (x, y, m, world; radius, m; radius 0: none), [F, 0, 3]
        without tanks."""
        return np.zeros((len(self), 0, 3)) if self.tanks is None else self.tanks.cylinders


def fish_per_trial(scene: Scene) -> int:
    """The fish of one trial of a genome: ``[tank] fish`` where a ``[predator]`` hunts tanks of
    fish sharing the genome (a school), else 1 (a fish alone, or in a tank of its own)."""
    return int(scene.tank.fish) if scene.predator.enabled else 1


def _body_length(scene: Scene) -> float:
    from .layout import fish_plates

    return fish_plates(scene)[0].body_length


def _between_posts(scene: Scene, lights: LightPaths, rng: np.random.Generator, mirror: bool) -> np.ndarray:
    """[F, hi, 3] the posts between the eye and each light (see the module doc), radius-0 slots
    unused; with ``mirror`` trial 2i+1 gets trial 2i's posts mirrored across the start heading."""
    t = scene.tank
    lo, hi = t.obstacles
    F = len(lights)
    out = np.zeros((F, hi, 3))
    if hi == 0:
        return out
    eye, heading = eye_at_rest(scene)
    left = np.array([-heading[1], heading[0], 0.0])
    bl = _body_length(scene)
    for f in range(F):
        if mirror and f % 2 == 1:
            prev = out[f - 1].copy()
            rel = prev[:, :2] - eye[:2]
            along, side = rel @ heading[:2], rel @ left[:2]
            xy = eye[:2] + along[:, None] * heading[:2] - side[:, None] * left[:2]
            out[f] = np.concatenate([xy, prev[:, 2:]], axis=1)
            out[f, prev[:, 2] == 0.0] = 0.0
            continue
        light = lights.start[f]
        d = light[:2] - eye[:2]
        D = float(np.hypot(*d))
        u = d / D
        n = np.array([-u[1], u[0]])
        posts: list[np.ndarray] = []
        for j in range(int(rng.integers(lo, hi + 1))):
            for _ in range(PLACEMENT_TRIES):
                r = rng.uniform(*t.obstacle_radius)
                a = rng.uniform(*t.obstacle_span) * D
                lateral = rng.uniform(-0.5, 0.5) * r if j == 0 else rng.uniform(-1.0, 1.0) * LATERAL * bl
                xy = eye[:2] + a * u + lateral * n
                clear = all(math.hypot(*(xy - p[:2])) > r + p[2] + POST_GAP for p in posts)
                if clear and math.hypot(*(xy - eye[:2])) > r + EYE_CLEARANCE:
                    posts.append(np.array([xy[0], xy[1], r]))
                    break
            # a post that finds no place is left out (check_trials makes sure the first always does)
        if posts:
            out[f, : len(posts)] = np.asarray(posts)
    return out


def _trial_tanks(scene: Scene, lights: LightPaths, rng: np.random.Generator, mirror: bool) -> TankLayout | None:
    """One tank a light: the scene's walls, fixed posts and spheres, the posts between the eye
    and the light, then ``[tank] random_cylinders`` posts, all from ``rng``."""
    if not uses_tanks(scene):
        return None
    t = scene.tank
    F = len(lights)
    centre = np.asarray(t.centre, dtype=np.float64)
    fixed = np.array([[c[0] + centre[0], c[1] + centre[1], c[2]] for c in t.cylinders]).reshape(-1, 3)
    spheres = np.array([[s[0] + centre[0], s[1] + centre[1], s[2] + centre[2], s[3]] for s in t.spheres])
    spheres = spheres.reshape(-1, 4)
    between = _between_posts(scene, lights, rng, mirror)
    cylinders = np.zeros((F, len(fixed) + between.shape[1] + t.random_cylinders, 3))
    for f in range(F):
        posts = list(fixed) + [p for p in between[f] if p[2] > 0.0]
        for _ in range(t.random_cylinders):
            posts.append(_draw_post(rng, t, centre, posts, spheres))
        if posts:
            cylinders[f, : len(posts)] = np.asarray(posts)
    return TankLayout(1, t.walls, centre, t.size, cylinders, np.broadcast_to(spheres, (F, *spheres.shape)),
                      np.arange(F))  # fmt: skip


def training_trials(scene: Scene, seed: int, generation: int, trials: int, stream: int = 0) -> Trials:
    """Generation ``generation``'s ``trials`` trials, the same for every genome: its lights
    (:func:`~warpfish.lights.trial_lights`) and, in a scene with tanks, their tanks (see the
    module doc); ``stream`` 1 gives the validation trials. With a ``[predator]`` a trial is a
    tank of ``[tank] fish`` fish (:func:`school_trials`), numbered from the generation."""
    if scene.predator.enabled:
        base = VALIDATION_TANKS if stream else TRAINING_TANKS
        return school_trials(scene, base + int(generation) * int(trials) + np.arange(int(trials)))
    lights = trial_lights(scene, seed, generation, trials, stream)
    rng = np.random.default_rng([int(seed), int(generation), POST_STREAM + int(stream)])
    return Trials(lights, _trial_tanks(scene, lights, rng, scene.light.mirror and trials > 1))


def validation_count(scene: Scene) -> int:
    """The validation trials of a scene: :data:`~warpfish.lights.VALIDATION_LIGHTS` lights, or
    with a predator :data:`VALIDATION_SCHOOLS` tanks."""
    return VALIDATION_SCHOOLS if scene.predator.enabled else VALIDATION_LIGHTS


def validation_trials(scene: Scene) -> Trials:
    """The fixed validation trials, the same every generation: the training trials' draw from
    stream 1 (:func:`~warpfish.lights.validation_lights` and their tanks; with a predator,
    :data:`VALIDATION_SCHOOLS` tanks)."""
    return training_trials(scene, scene.evolution.seed, 0, validation_count(scene), stream=1)


def held_out_trials(scene: Scene) -> Trials:
    """The held-out trials: :func:`~warpfish.lights.held_out_lights` and, in a scene with tanks,
    their tanks, from a stream no training or validation trial draws from; with a
    ``[predator]``, ``[light] held_out`` tanks numbered from :data:`HELD_OUT_TANKS`."""
    if scene.predator.enabled:
        return school_trials(scene, HELD_OUT_TANKS + np.arange(scene.light.held_out))
    lights = held_out_lights(scene)
    rng = np.random.default_rng([7, HELD_OUT_POST_STREAM])
    return Trials(lights, _trial_tanks(scene, lights, rng, False))


def school_trials(scene: Scene, numbers: np.ndarray) -> Trials:
    """Tanks of ``[tank] fish`` fish with a predator each, the tanks numbered ``numbers`` (each
    number's streams, :func:`warpfish.tank.tank_layout`: ``(seed, number, 0)`` its posts,
    ``(seed, number, 1)`` its fish's start poses, ``(seed, number, 2)`` its predator's start, a
    point on the edge of ``[tank] region`` at a uniform angle about the centre). Every fish's
    light is its predator (where it starts)."""
    layout = tank_layout(scene, np.asarray(numbers, dtype=np.int64))
    starts = tank_origins(scene, layout, _body_length(scene))
    t = scene.tank
    half = 0.5 * np.asarray(t.region[:2], dtype=np.float64)
    predators = np.zeros((layout.tanks, 3))
    for k, number in enumerate(layout.index):
        angle = np.random.default_rng(np.random.SeedSequence([int(t.seed), int(number), 2])).uniform(0, 2 * np.pi)
        c, s_ = math.cos(angle), math.sin(angle)
        r = min(half[0] / max(abs(c), 1e-12), half[1] / max(abs(s_), 1e-12))
        predators[k] = layout.centre + np.array([r * c, r * s_, 0.0])
    lights = LightPaths(np.repeat(predators, layout.fish, axis=0), np.zeros((layout.fish_count, 1, 4)), 0.0, 1.0)
    return Trials(lights, layout, starts, predators)


def check_trials(scene: Scene) -> None:
    """In a scene with tanks, every light an evolution may draw must lie inside the walls, half a
    body length clear of them, the fish's start inside too, and the first post between the eye
    and the light must fit clear of the eye: a :class:`SceneError` naming the key otherwise.
    The lights' region (``[light] distance``, ``bearing``, ``depth`` about the eye, or
    ``positions``) is tested at its edges and on a grid of bearings."""
    if not uses_tanks(scene):
        return
    t, L = scene.tank, scene.light
    if t.obstacles[1] > 0 and not L.positions:
        near = t.obstacle_span[0] * L.distance[0]
        if near <= t.obstacle_radius[1] + EYE_CLEARANCE:
            raise scene.error(
                "tank",
                "obstacle_span",
                f"{list(t.obstacle_span)}: a post of radius {t.obstacle_radius[1]:g} m {near:.3g} m along the line to "
                f"a light {L.distance[0]:g} m away would not be {EYE_CLEARANCE:g} m clear of the eye",
            )
    if t.walls == "none":
        return
    bl = _body_length(scene)
    eye, heading = eye_at_rest(scene)
    left = np.array([-heading[1], heading[0], 0.0])
    empty = TankLayout(1, t.walls, t.centre, t.size, np.zeros((1, 0, 3)), np.zeros((1, 0, 4)), [0])
    if _clearance(empty, 0, eye) < 0.5 * bl:
        raise scene.error("fish", "position", f"the eye's start {eye.round(3).tolist()} m is not half a body length "
                                              f"({0.5 * bl:.3g} m) inside the [tank] walls")  # fmt: skip
    if L.positions:
        pts = np.asarray(L.positions, dtype=np.float64)
    else:
        b = np.linspace(-L.bearing, L.bearing, 73)
        r = np.asarray(L.distance, dtype=np.float64)
        z = np.array([-L.depth, L.depth])
        bb, rr, zz = (a.ravel() for a in np.meshgrid(b, r, z))
        pts = np.stack([rr * np.cos(bb), rr * np.sin(bb), zz], axis=1)
    world = eye + pts[:, :1] * heading + pts[:, 1:2] * left + pts[:, 2:3] * np.array([0.0, 0.0, 1.0])
    gaps = np.array([_clearance(empty, 0, p) for p in world])
    if (gaps < 0.5 * bl).any():
        p = world[int(np.argmin(gaps))]
        raise scene.error(
            "light",
            "positions" if L.positions else "distance",
            f"a light at {p.round(3).tolist()} m (world) is not half a body length ({0.5 * bl:.3g} m) inside the "
            f"[tank] walls (size {list(t.size)} m about {list(t.centre)})",
        )
