"""Episodes of brain-driven fish: every genome x trial fish of a generation in one batched run.

Fitness of a genome, averaged over its ``K`` trials (each with its own light), with ``d`` the
distance from the eye to that trial's light (``[evolution] fitness``):

- ``final``:   (d(0) - d(T)) / d(0): 1 = ended at the light, 0 = as far as it started;
- ``closest``: (d(0) - min_t d(t)) / d(0): the closest approach;
- ``mean``:    (d(0) - mean_t d(t)) / d(0), ``d`` averaged over every control step: rewards
  getting close early and staying close (the moving light's fitness, as Sims 1994 scored
  following).

A genome any of whose trial fish became non-finite gets the worst fitness (-inf: never
selected, never the best) and is counted as unstable. Success (for held-out evaluations): the
eye came within one body length of the light at some control step of the episode.

A light moves (``[light] speed`` > 0) at constant velocity along the horizontal line through
its start perpendicular to the eye's start line of sight, away from the start heading (so a
mirrored light moves mirrored): :func:`light_velocities`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from .brain import Brain
from .fish import build_model
from .geometry import quat_rotate
from .graphs import GraphCache
from .scene import FITNESS_KINDS, Scene
from .seeding import seed_sequence_words
from .solver import XPBDSolver

__all__ = [
    "FITNESS_KINDS",
    "EpisodeResult",
    "Evaluator",
    "eye_at_rest",
    "fish_seeds",
    "fitness_from",
    "held_out_lights",
    "light_velocities",
    "trial_lights",
    "validation_lights",
    "VALIDATION_LIGHTS",
]


@dataclass
class EpisodeResult:
    """Per fish [F]: distances (m) at the start, the end, the closest approach and the mean over
    the episode's control steps; whether the fish became unstable. ``path`` [T, F, 3] (m): the
    eye at every control step, ``poses`` [T + 1, F, plates, 7]: every plate's pose at the start
    and after every control step, ``rest_lengths`` [T + 1, F, muscles] (m): the natural
    lengths, then the brain's rest lengths of every control step (all three only if recorded)."""

    start_distance: np.ndarray
    final_distance: np.ndarray
    min_distance: np.ndarray
    mean_distance: np.ndarray
    unstable: np.ndarray
    fish_substeps: int
    wall_seconds: float
    path: np.ndarray | None = None
    poses: np.ndarray | None = None
    rest_lengths: np.ndarray | None = None


def fitness_from(result: EpisodeResult, trials: int, kind: str = "final") -> tuple[np.ndarray, np.ndarray]:
    """(fitness [P], unstable [P]) from an episode of P x trials fish; ``kind`` one of
    :data:`FITNESS_KINDS` (see the module doc)."""
    reached = {"final": result.final_distance, "closest": result.min_distance, "mean": result.mean_distance}[kind]
    progress = (result.start_distance - reached) / result.start_distance
    progress = progress.reshape(-1, trials)
    unstable = result.unstable.reshape(-1, trials).any(axis=1) | ~np.isfinite(progress).all(axis=1)
    fitness = np.where(unstable, -np.inf, progress.mean(axis=1))
    return fitness, unstable


def evolution_scene(scene: Scene) -> Scene:
    """The scene with every fish of a batch at the same start (``[fish] spacing = 0``), so a
    fish's result does not depend on its place in the batch or on the worker that ran it;
    ``scene`` itself if that is so already (a worker's scene is: nothing is checked again)."""
    return scene.replace("fish", spacing=0.0)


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


def trial_lights(scene: Scene, seed: int, generation: int, trials: int, stream: int = 0) -> np.ndarray:
    """World positions [trials, 3] (m) of generation ``generation``'s lights (Sims 1994: drawn
    anew every generation, the same for every genome). From ``[light] positions`` if given,
    else at distance U(d_lo, d_hi) and bearing U(-b, b) from the eye, height U(-z, z); with
    ``[light] mirror`` trial 2i+1 is trial 2i mirrored across the start heading. ``stream`` 1
    gives the validation lights on which the champion is chosen (see ``warpfish.evolve``)."""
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
    if mirror:  # each light and its mirror image across the start heading
        offsets = np.stack([offsets, offsets * [1.0, -1.0, 1.0]], axis=1).reshape(-1, 3)[:trials]
    return _to_world(scene, offsets)


def light_velocities(scene: Scene, lights: np.ndarray) -> np.ndarray:
    """Velocities [F, 3] (m/s, world) of lights that start at ``lights`` [F, 3] (see the module
    doc): ``[light] speed`` along the horizontal perpendicular to the eye's start line of
    sight, on the side away from the start heading (a light dead ahead moves to the left)."""
    eye, heading = eye_at_rest(scene)
    d = np.asarray(lights, dtype=np.float64).reshape(-1, 3) - eye
    d[:, 2] = 0.0
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    perp = np.stack([-d[:, 1], d[:, 0], np.zeros(len(d))], axis=1)  # d turned 90 degrees left
    left = np.array([-heading[1], heading[0], 0.0])
    side = np.where(d @ left < -1e-9, -1.0, 1.0)  # away from the heading: a light on the right turns right
    return scene.light.speed * side[:, None] * perp


VALIDATION_LIGHTS = 8
"""Lights (4 mirrored pairs) of :func:`validation_lights`, on which the champion is chosen."""


def validation_lights(scene: Scene) -> np.ndarray:
    """World positions [VALIDATION_LIGHTS, 3] (m) of the fixed validation lights: drawn like
    the training lights but from their own stream, the same every generation."""
    return trial_lights(scene, scene.evolution.seed, 0, VALIDATION_LIGHTS, stream=1)


def held_out_lights(scene: Scene) -> np.ndarray:
    """World positions [H, 3] of the held-out lights: bearings evenly over [-b, b], distances
    spread evenly over [d_lo, d_hi] in a fixed shuffled order, at the eye's height; never
    drawn by :func:`trial_lights`' stream."""
    L = scene.light
    H = L.held_out
    lo, hi = L.distance
    bear = -L.bearing + 2 * L.bearing * (np.arange(H) + 0.5) / H
    r = lo + (hi - lo) * np.random.default_rng(7).permutation(H) / max(1, H - 1)
    return _to_world(scene, np.stack([r * np.cos(bear), r * np.sin(bear), np.zeros(H)], axis=1))


def fish_seeds(seed: int, generation: int, genome_index: np.ndarray, trials: int) -> np.ndarray:
    """Noise seeds [len(genome_index) * trials] from (seed, generation, genome, trial) alone:
    ``SeedSequence([seed, generation, genome, trial]).generate_state(1)[0] & 0x7FFFFFFF``,
    computed for the whole batch at once (:mod:`warpfish.seeding`)."""
    genomes = np.asarray(genome_index).ravel().astype(np.int64)
    g = np.repeat(genomes, trials)
    k = np.tile(np.arange(trials, dtype=np.int64), len(genomes))
    words = seed_sequence_words([int(seed), int(generation)], g, k)[:, 0]
    return (words & 0x7FFFFFFF).astype(np.int64)


class Evaluator:
    """Runs episodes of ``genomes x trials`` fish on ``device``; keeps the compiled simulator
    (and on CUDA the captured control-period graph) between generations."""

    def __init__(self, scene: Scene, genomes: int, trials: int, device: str | None = None):
        self.scene = evolution_scene(scene)
        self.trials = int(trials)
        self.model = build_model(self.scene, genomes * trials, device)
        self.brain = Brain(self.scene.brain, self.scene.sensor, self.model, trials)
        self.config = self.brain.config
        self.dt = self.scene.solver.dt
        self.solver = XPBDSolver.from_section(self.model, self.scene.solver)
        self.substeps = max(1, int(round(self.brain.control_dt / self.dt)))
        self.control_steps = int(round(self.scene.evolution.episode_seconds * self.config.control_rate))
        self.initial = self.model.state()
        self.state = self.model.state()
        self.control = self.model.control()
        self.graphs = GraphCache(self.model.device)
        self.eye0, _ = eye_at_rest(self.scene)

    @property
    def fish_count(self) -> int:
        return self.model.fish_count

    def _period(self) -> None:
        self.brain.apply(self.state, self.control)
        self.brain.advance()
        self.solver.simulate(self.state, self.state, self.control, self.dt, self.substeps)

    def _advance(self) -> None:
        self.graphs.run("period", self._period)

    def run(
        self, genomes: np.ndarray, lights: np.ndarray, seeds: np.ndarray, record: bool | str = False
    ) -> EpisodeResult:
        """One episode. ``genomes`` [P, G]; ``lights`` [F, 3] (m, world); ``seeds`` [F];
        ``record``: True keeps the eye path, the plate poses and the rest lengths of every
        control step; ``"path"`` the eye path alone (no copies of the whole state kept)."""
        t0 = time.perf_counter()
        self.brain.set_genomes(genomes)
        lights = np.asarray(lights, dtype=np.float64).reshape(self.fish_count, 3)
        self.brain.reset(lights, seeds, light_velocities(self.scene, lights))
        self.state.assign(self.initial)
        keep_all = record is True
        path, poses = [], [self.state.world_poses()] if keep_all else []
        rests = [np.tile(self.model.muscle_natural_length.numpy(), (self.fish_count, 1))] if keep_all else []
        for _ in range(self.control_steps):
            self._advance()
            if record:
                path.append(self.eye_positions())
            if keep_all:
                poses.append(self.state.world_poses())
                rests.append(self.control.muscle_rest_length.numpy().copy())
        self.brain.apply(self.state, self.control)  # final sensor reading
        wp.synchronize_device(self.model.device)
        start = np.linalg.norm(lights - self.eye0, axis=1)
        return EpisodeResult(
            start_distance=start,
            final_distance=self.brain.distance.numpy().astype(np.float64).copy(),
            min_distance=np.minimum(self.brain.min_distance.numpy().astype(np.float64), start),
            mean_distance=self.brain.distance_sum.numpy().astype(np.float64) / (self.control_steps + 1),
            unstable=self.brain.unstable.numpy().astype(bool).copy(),
            fish_substeps=self.fish_count * self.control_steps * self.substeps,
            wall_seconds=time.perf_counter() - t0,
            path=np.stack(path) if record else None,
            poses=np.stack(poses) if keep_all else None,
            rest_lengths=np.stack(rests).astype(np.float64) if keep_all else None,
        )

    def eye_positions(self) -> np.ndarray:
        """Eye positions [F, 3] (m, world) of the current state (host side, numpy)."""
        q = self.state.world_poses()
        head = list(self.model.description.head)
        half = self.brain.head_half_length
        pos, quat = q[:, head, :3], q[:, head, 3:]
        ax = quat_rotate(quat, np.array([1.0, 0.0, 0.0])).sum(axis=1)
        heading = -ax / np.linalg.norm(ax, axis=1, keepdims=True)
        nose = (pos - quat_rotate(quat, np.array([half, 0.0, 0.0]))).mean(axis=1)
        return nose - heading * self.scene.sensor.eye_offset
