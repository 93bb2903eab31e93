"""Yardsticks for evolution: what a fish reaches without a brain, with a random one, and with a
controller written by hand.

The designed controllers are genomes of the *controller network*: no hidden layer, no
proprioception, no modulation, inputs the photosensor (intensity, bearing / pi, elevation,
distance: the eye of the first light-seeking scenes, whatever the scene's ``[sensor] inputs``)
and the clock (sin, cos of 2 pi f t), so that pair ``k`` (head to tail) gets

    u_k = tanh(gain sin(2 pi f t - k phase_lag) + steer bearing / pi)

-- a wave travelling head to tail (``phase_lag`` > 0), squared off by ``gain``, its mean
shifted towards the light by ``steer``: the gait biased by the light's bearing. With
``steer = 0`` it is the brainless straight swimmer, an open-loop gait that never turns.

- :func:`best_straight_gait`: the gait (frequency, phase lag, gain) of a grid that swims
  farthest straight ahead in one episode (no lights involved);
- :func:`tune_reactive`: the gait and steering gain of a grid that scores best on the scene's
  validation lights (never on the held-out ones);
- :func:`random_genomes`: genomes of the scene's own network drawn N(0, 1) per gene.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .brain import BrainConfig
from .evaluate import Evaluator, fitness_from
from .lights import VALIDATION_LIGHTS, eye_at_rest, light_paths, validation_lights
from .scene import SCHEMA, Scene

__all__ = ["Gait", "best_straight_gait", "controller_scene", "gait_genome", "random_genomes", "tune_reactive"]

CONTROLLER_BRAIN = {"hidden": [], "proprioception": "none", "recurrence": "none", "clock": True, "modulation": False}
CONTROLLER_EYE = SCHEMA["sensor"]["inputs"].default  # intensity, bearing, elevation, distance


@dataclass(frozen=True)
class Gait:
    """``frequency`` (Hz), ``phase_lag`` (rad between successive pairs), ``gain`` (squaring of
    the wave), ``steer`` (bearing gain; 0 = no steering)."""

    frequency: float
    phase_lag: float
    gain: float
    steer: float = 0.0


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


def best_straight_gait(scene: Scene, device: str = "cpu") -> tuple[Gait, float]:
    """The gait of :data:`STRAIGHT_GRID` whose eye gets farthest along the start heading in one
    episode (all gaits one batch), and that distance (m). The light, 100 m ahead, is never
    used: ``steer`` is 0."""
    ctrl = controller_scene(scene)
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
    """The gait and steering gain of :data:`REACTIVE_GRID` with the best fitness (the scene's
    ``[evolution] fitness``) on the validation lights, and that fitness."""
    ctrl = controller_scene(scene)
    gaits = _grid(**REACTIVE_GRID)
    V = VALIDATION_LIGHTS
    ev = Evaluator(ctrl, len(gaits), V, device)
    lights = validation_lights(ctrl).tile(len(gaits))
    genomes = np.stack([gait_genome(ev.config, g) for g in gaits])
    r = ev.run(genomes, lights, np.arange(len(gaits) * V))
    fitness = fitness_from(r, V, ctrl.evolution.fitness)[0]
    i = int(np.argmax(fitness))
    return gaits[i], float(fitness[i])


def random_genomes(scene: Scene, n: int, seed: int = 0) -> np.ndarray:
    """``n`` genomes [n, G] of the scene's own network, every gene N(0, 1)."""
    config = BrainConfig.from_scene(scene)
    return np.random.default_rng([seed, 0xBA5E]).normal(0.0, 1.0, (n, config.genome_size)).astype(np.float32)
