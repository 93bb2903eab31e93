"""Yardsticks for evolution: what a fish reaches without a brain, with a random one, and with a
controller written by hand.

The designed controllers are genomes of the *controller network*: no hidden layer, no
proprioception, no modulation, inputs the photosensor (intensity, bearing / pi, elevation,
distance: the eye of the first light-seeking scenes, whatever the scene's ``[sensor] inputs``)
and the clock (sin, cos of 2 pi f t), so that pair ``k`` (head to tail) gets

    u_k = tanh(gain sin(2 pi f t - k phase_lag) + steer bearing / pi)

-- a wave travelling head to tail (``phase_lag`` > 0), squared off by ``gain``, its mean
shifted towards the light by ``steer``: the gait biased by the light's bearing. With
``steer = 0`` it is the brainless straight swimmer, an open-loop gait that never turns. In a
scene with range rays (``[sensor] rays``) the reactive controller also steers away from what
the rays see: ``+ avoid sum_r sin(a_r) ray_r`` inside the tanh, ``a_r`` the ray's angle
(+ left), ``ray_r`` its reading (1: nothing in range), so a near post on the left (a short
ray there) turns the fish right.

- :func:`best_straight_gait`: the gait (frequency, phase lag, gain) of a grid that swims
  farthest straight ahead in one episode (no lights involved, in open water);
- :func:`tune_reactive`: the gait and steering gain of a grid that scores best on the scene's
  validation lights (never on the held-out ones);
- :func:`random_genomes`: genomes of the scene's own network drawn N(0, 1) per gene;
- :func:`embed_genome`: a genome of one network as a genome of another that has more inputs
  (light_seek's champion in obstacle_seek's network, its rays' weights 0: the champion blind
  to the posts).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .brain import BrainConfig
from .evaluate import Evaluator, fitness_from
from .lights import VALIDATION_LIGHTS, eye_at_rest, light_paths
from .scene import SCHEMA, Scene
from .tank import open_water
from .trials import fish_per_trial, validation_count, validation_trials

__all__ = ["Gait", "best_straight_gait", "controller_scene", "embed_genome", "gait_genome", "random_genomes",
           "tune_reactive"]  # fmt: skip

CONTROLLER_BRAIN = {"hidden": [], "proprioception": "none", "recurrence": "none", "clock": True, "modulation": False}
CONTROLLER_EYE = SCHEMA["sensor"]["inputs"].default  # intensity, bearing, elevation, distance


@dataclass(frozen=True)
class Gait:
    """``frequency`` (Hz), ``phase_lag`` (rad between successive pairs), ``gain`` (squaring of
    the wave), ``steer`` (bearing gain; 0 = no steering), ``avoid`` (range-ray gain; 0 = the
    rays ignored)."""

    frequency: float
    phase_lag: float
    gain: float
    steer: float = 0.0
    avoid: float = 0.0


def controller_scene(scene: Scene) -> Scene:
    """``scene`` with the controller network (see the module doc) as its ``[brain]`` and its
    eye's inputs as ``[sensor] inputs``."""
    return scene.replace("brain", **CONTROLLER_BRAIN).replace("sensor", inputs=list(CONTROLLER_EYE))


def gait_genome(config: BrainConfig, gait: Gait) -> np.ndarray:
    """The controller-network genome [G] (float32) of ``gait``; ``config`` must be the
    controller network's (:func:`controller_scene`)."""
    names = config.input_names()
    if config.hidden or config.proprio or not config.clock or config.modulation or "bearing" not in names:
        raise ValueError("gait genomes need the controller network (controller_scene)")
    lo, hi = config.clock_frequency
    if not lo < gait.frequency < hi:
        raise ValueError(f"gait frequency {gait.frequency} Hz outside the clock's range ({lo}, {hi})")
    n_in, pairs = config.n_inputs, config.pairs
    genome = np.zeros(config.genome_size, dtype=np.float64)
    W = genome[: pairs * n_in].reshape(pairs, n_in)
    k = np.arange(pairs)
    W[:, names.index("bearing")] = gait.steer  # bearing / pi
    if config.rays:
        spread = config.ray_spread
        for r in range(config.rays):
            angle = 0.0 if config.rays == 1 else -0.5 * spread + spread * r / (config.rays - 1)
            W[:, names.index(f"ray{r}")] = gait.avoid * np.sin(angle)
    elif gait.avoid:
        raise ValueError("an avoiding gait needs range rays ([sensor] rays)")
    # sin(wt - k lag) = sin wt cos(k lag) - cos wt sin(k lag)
    W[:, names.index("clock_sin")] = gait.gain * np.cos(k * gait.phase_lag)
    W[:, names.index("clock_cos")] = -gait.gain * np.sin(k * gait.phase_lag)
    s = (gait.frequency - lo) / (hi - lo)
    genome[-1] = np.log(s / (1.0 - s))  # the clock gene: f = lo + (hi - lo) sigmoid(c)
    return genome.astype(np.float32)


def _grid(**axes) -> list[Gait]:
    keys = list(axes)
    return [Gait(**dict(zip(keys, vals, strict=True))) for vals in itertools.product(*axes.values())]


STRAIGHT_GRID = {"frequency": [2.0, 3.0, 3.5, 3.9], "phase_lag": [0.25, 0.5, 0.75, 1.0], "gain": [1.0, 2.0, 4.0, 8.0]}
REACTIVE_GRID = {
    "frequency": [3.0, 3.5, 3.9],
    "phase_lag": [0.3, 0.5, 0.7],
    "gain": [2.0, 4.0],
    "steer": [2.0, 3.0, 4.5],
}
AVOID_GRID = [0.0, 2.0, 4.0, 8.0]
"""The range-ray gains :func:`tune_reactive` tries in a scene with rays (with every gait above)."""


def best_straight_gait(scene: Scene, device: str = "cpu") -> tuple[Gait, float]:
    """The gait of :data:`STRAIGHT_GRID` whose eye gets farthest along the start heading in one
    episode (all gaits one batch), and that distance (m). The light, 100 m ahead, is never
    used: ``steer`` is 0."""
    ctrl = controller_scene(open_water(scene))
    gaits = _grid(**STRAIGHT_GRID)
    ev = Evaluator(ctrl, len(gaits), 1, device)
    eye, heading = eye_at_rest(ev.scene)
    far = light_paths(ev.scene, np.tile(eye + 100.0 * heading, (len(gaits), 1)))
    genomes = np.stack([gait_genome(ev.config, g) for g in gaits])
    r = ev.run(genomes, far, np.arange(len(gaits)))
    gain = np.where(r.unstable, -np.inf, r.start_distance - r.final_distance)
    i = int(np.argmax(gain))
    return gaits[i], float(gain[i])


def tune_reactive(scene: Scene, device: str = "cpu") -> tuple[Gait, float]:
    """The gait and steering gain of :data:`REACTIVE_GRID` (and with range rays the ray gain of
    :data:`AVOID_GRID`) with the best fitness (the scene's ``[evolution] fitness``) on the
    validation trials, and that fitness."""
    ctrl = controller_scene(scene)
    axes = dict(REACTIVE_GRID, avoid=AVOID_GRID) if ctrl.sensor.rays else REACTIVE_GRID
    gaits = _grid(**axes)
    V = VALIDATION_LIGHTS
    ev = Evaluator(ctrl, len(gaits), V, device)
    lights = validation_trials(ctrl).tile(len(gaits))
    genomes = np.stack([gait_genome(ev.config, g) for g in gaits])
    r = ev.run(genomes, lights, np.arange(len(gaits) * V))
    fitness = fitness_from(r, V, ctrl.evolution.fitness, ctrl.evolution.contact_penalty)[0]
    i = int(np.argmax(fitness))
    return gaits[i], float(fitness[i])


def random_genomes(scene: Scene, n: int, seed: int = 0) -> np.ndarray:
    """``n`` genomes [n, G] of the scene's own network, every gene N(0, 1)."""
    config = BrainConfig.from_scene(scene)
    return np.random.default_rng([seed, 0xBA5E]).normal(0.0, 1.0, (n, config.genome_size)).astype(np.float32)


def embed_genome(genome: np.ndarray, source: BrainConfig, target: BrainConfig) -> np.ndarray:
    """``genome`` [G] of the network ``source`` as a genome of ``target`` that behaves the same
    on the inputs they share: the first layer's weights moved to the inputs of the same names,
    0 on the inputs ``source`` lacks; every other block (biases, deeper layers, recurrence, the
    clock gene) copied. ``ValueError`` where ``source`` has an input ``target`` lacks or another
    block differs in shape."""
    src = {name: (shape, off) for name, shape, off in source.layout()}
    dst = {name: (shape, off) for name, shape, off in target.layout()}
    if set(src) != set(dst):
        raise ValueError(f"networks of other blocks: {sorted(src)} and {sorted(dst)}")
    g = np.asarray(genome, dtype=np.float64)
    out = np.zeros(target.genome_size)
    names_in, names_out = source.input_names(), target.input_names()
    missing = [n for n in names_in if n not in names_out]
    if missing:
        raise ValueError(f"the target network lacks the inputs {missing}")
    for name, (shape, off) in src.items():
        block = g[off : off + int(np.prod(shape))].reshape(shape)
        t_shape, t_off = dst[name]
        if name == "W0":
            W = np.zeros(t_shape)
            W[:, [names_out.index(n) for n in names_in]] = block
            block = W
        elif t_shape != shape:
            raise ValueError(f"block {name}: {shape} and {t_shape}")
        out[t_off : t_off + block.size] = block.ravel()
    return out.astype(np.float32)


@dataclass(frozen=True)
class Zones:
    """A Couzin et al. 2002 zone controller for the school's fish (:func:`couzin_genome`): a
    tank mate closer than ``repulsion`` (a fraction of ``[sensor] neighbour_range``) on one side
    turns the fish away (gain ``repel``, from 0 at the zone's edge to ``repel`` at contact), one
    within range attracts it (``attract``, stronger the closer), the sum of the relative headings
    of the neighbours aligns it (``align``), the predator on one side turns it the other way
    (``flee``); the gait is ``gait``'s."""

    repulsion: float
    repel: float
    attract: float
    align: float
    flee: float
    gait: Gait = Gait(3.5, 0.7, 4.0)


COUZIN_BRAIN = {"hidden": [12], "activation": "relu", "proprioception": "none", "recurrence": "none", "clock": True,
                "modulation": False}  # fmt: skip
COUZIN_GRID = {"repulsion": [0.15, 0.3], "repel": [4.0, 8.0], "attract": [0.5, 1.5], "align": [0.0, 2.0],
               "flee": [0.0, 3.0]}  # fmt: skip
"""The zone controllers :func:`tune_couzin` tries (32), on the validation tanks: repel at least
2.7 times attract, so that within the repulsion zone (half of it in: the repulsion neuron at
0.5, the attraction one near 1) the fish turns away, as Couzin's zones rank repulsion first."""


def couzin_scene(scene: Scene) -> Scene:
    """``scene`` with the zone controller's network: one hidden layer of 12 ReLU neurons over the
    eye (the predator's forward, left, distance), the neighbour sectors and the clock."""
    return scene.replace("brain", **COUZIN_BRAIN).replace("sensor", inputs=["forward", "left", "distance"])


def couzin_genome(config: BrainConfig, zones: Zones) -> np.ndarray:
    """The genome [G] of ``zones`` in :func:`couzin_scene`'s network (4 neighbour sectors: ahead,
    left, behind, right). Hidden neurons: relu(+-sin), relu(+-cos) of the clock (the gait passed
    through), relu(1 - d_left / r), relu(1 - d_right / r) (repulsion), relu(1 - d_left),
    relu(1 - d_right) (attraction), relu(+-sum of the relative headings) (alignment),
    relu(+-the predator's left component) (flight); each output pair k gets the gait's
    sin(2 pi f t - k lag) plus the turn (+ left) repel (rep_right - rep_left) + attract
    (att_left - att_right) + align (sum) - flee (predator left). (Couzin's zones rank repulsion
    first; here the gains do: the grid's repel is at least 2.7 times its attract.)"""
    names = config.input_names()
    if config.hidden != (12,) or config.activation != "relu" or config.neighbours != 4 or config.modulation:
        raise ValueError("zone genomes need the zone controller's network (couzin_scene) with 4 neighbour sectors")
    blocks = {name: (shape, off) for name, shape, off in config.layout()}
    genome = np.zeros(config.genome_size)

    def block(name: str) -> np.ndarray:
        shape, off = blocks[name]
        return genome[off : off + int(np.prod(shape))].reshape(shape)

    W0, b0, W1 = block("W0"), block("b0"), block("W1")
    i = names.index
    r = zones.repulsion
    W0[0, i("clock_sin")], W0[1, i("clock_sin")] = 1.0, -1.0
    W0[2, i("clock_cos")], W0[3, i("clock_cos")] = 1.0, -1.0
    for h, sector in ((4, 1), (5, 3)):  # repulsion left, right: relu(1 - d / r), 1 at contact, 0 from r out
        W0[h, i(f"neighbour{sector}_distance")], b0[h] = -1.0 / r, 1.0
    for h, sector in ((6, 1), (7, 3)):  # attraction left, right: relu(1 - d)
        W0[h, i(f"neighbour{sector}_distance")], b0[h] = -1.0, 1.0
    for k in range(4):
        W0[8, i(f"neighbour{k}_heading")], W0[9, i(f"neighbour{k}_heading")] = 1.0, -1.0
    W0[10, i("left")], W0[11, i("left")] = 1.0, -1.0
    g = zones.gait
    for k in range(config.pairs):
        W1[k, 0:2] = g.gain * np.cos(k * g.phase_lag) * np.array([1.0, -1.0])
        W1[k, 2:4] = -g.gain * np.sin(k * g.phase_lag) * np.array([1.0, -1.0])
        W1[k, 4], W1[k, 5] = -zones.repel, zones.repel
        W1[k, 6], W1[k, 7] = zones.attract, -zones.attract
        W1[k, 8], W1[k, 9] = zones.align, -zones.align
        W1[k, 10], W1[k, 11] = -zones.flee, zones.flee
    lo, hi = config.clock_frequency
    s = (g.frequency - lo) / (hi - lo)
    genome[-1] = np.log(s / (1.0 - s))
    return genome.astype(np.float32)


def tune_couzin(scene: Scene, device: str = "cpu") -> tuple[Zones, float]:
    """The zone controller of :data:`COUZIN_GRID` with the best survival on the scene's
    validation tanks (never the held-out ones), and that survival."""
    ctrl = couzin_scene(scene)
    config = BrainConfig.from_scene(ctrl)
    keys = list(COUZIN_GRID)
    grid = [Zones(**dict(zip(keys, v, strict=True))) for v in itertools.product(*COUZIN_GRID.values())]
    V = validation_count(ctrl)
    ev = Evaluator(ctrl, len(grid), V, device)
    trials = validation_trials(ctrl).tile(len(grid))
    r = ev.run(np.stack([couzin_genome(config, z) for z in grid]), trials, np.arange(ev.fish_count))
    fitness = fitness_from(r, V * fish_per_trial(ctrl), "survival")[0]
    i = int(np.argmax(fitness))
    return grid[i], float(fitness[i])
