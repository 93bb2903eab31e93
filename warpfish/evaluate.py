"""Episodes of brain-driven fish: every genome x trial fish of a generation in one batched run.

Fitness of a genome, averaged over its ``K`` trials (each with its own light), with ``d`` the
distance from the eye to that trial's light (``[evolution] fitness``):

- ``final``:   (d(0) - d(T)) / d(0): 1 = ended at the light, 0 = as far as it started;
- ``closest``: (d(0) - min_t d(t)) / d(0): the closest approach;
- ``mean``:    (d(0) - mean_t d(t)) / d(0), ``d`` averaged over every control step: rewards
  getting close early and staying close (the moving light's fitness, as Sims 1994 scored
  following);
- ``survival``: 1 - the times a fish was caught, averaged over the genome's fish (tanks of
  ``[tank] fish`` fish sharing the genome, a ``[predator]`` in each: :mod:`warpfish.predator`).
  Nothing in it rewards the fish's spacing, alignment or polarisation: what schooling there is
  pays through the predator's confusion alone.

In a scene with tanks (``[tank]``: walls, posts, the posts between the eye and the light of
``[tank] obstacles``) every fish swims in a tank of its own, its trial's
(:class:`~warpfish.trials.Trials`); an episode then also counts each fish's *collisions* (control
periods in which it touched a wall or a post after one in which it did not) and keeps its deepest
overlap.

A genome any of whose trial fish became non-finite gets the worst fitness (-inf: never
selected, never the best) and is counted as unstable. Success (for held-out evaluations): the
eye came within one body length of the light at some control step of the episode.

The lights (where they start, how they move, which are drawn for training, validation and the
held-out set) are :mod:`warpfish.lights`'.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from warpfish.kernels.brain import episode_contacts

from .brain import Brain
from .fish import model_for
from .geometry import head_heading, quat_rotate
from .graphs import GraphCache
from .lights import LightPaths, arc_count, eye_at_rest
from .scene import FITNESS_KINDS, Scene
from .seeding import seed_sequence_words
from .solver import JointLoopSolver
from .tank import TankLayout, uses_tanks
from .tank_device import DeviceTanks
from .trials import Trials, fish_per_trial

__all__ = [
    "FITNESS_KINDS",
    "EpisodeResult",
    "Evaluator",
    "fish_seeds",
    "fitness_from",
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
    collisions: np.ndarray | None = None
    contact_share: np.ndarray | None = None
    fish_touches: np.ndarray | None = None
    deepest: np.ndarray | None = None
    attacks: np.ndarray | None = None
    catches: np.ndarray | None = None
    predator_path: np.ndarray | None = None


def fitness_from(
    result: EpisodeResult, trials: int, kind: str = "final", contact_penalty: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(fitness [P], unstable [P]) from an episode of P x trials fish; ``kind`` one of
    :data:`FITNESS_KINDS` (see the module doc); in tanks each trial's progress less
    ``contact_penalty`` if the fish touched a wall or a post during it."""
    if kind == "survival":
        if result.catches is None:
            raise ValueError("fitness survival needs a predator ([predator] enabled)")
        progress = 1.0 - result.catches.astype(np.float64)
        unstable = result.unstable.reshape(-1, trials).any(axis=1)
        return np.where(unstable, -np.inf, progress.reshape(-1, trials).mean(axis=1)), unstable
    reached = {"final": result.final_distance, "closest": result.min_distance, "mean": result.mean_distance}[kind]
    progress = (result.start_distance - reached) / result.start_distance
    if contact_penalty and result.collisions is not None:
        progress = progress - contact_penalty * (result.collisions > 0)
    progress = progress.reshape(-1, trials)
    unstable = result.unstable.reshape(-1, trials).any(axis=1) | ~np.isfinite(progress).all(axis=1)
    fitness = np.where(unstable, -np.inf, progress.mean(axis=1))
    return fitness, unstable


def evolution_scene(scene: Scene) -> Scene:
    """The scene with every fish of a batch at the same start (``[fish] spacing = 0``), so a
    fish's result does not depend on its place in the batch or on the worker that ran it;
    ``scene`` itself if that is so already (a worker's scene is: nothing is checked again)."""
    return scene.replace("fish", spacing=0.0)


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
    """Runs episodes of ``genomes x trials`` trials on ``device`` (a trial is one fish, or with a
    predator a tank of ``[tank] fish`` fish: :func:`fish_per_trial`); keeps the compiled simulator
    (and on CUDA the captured control-period graph) between generations. The model is the
    scene's one model on the device (:func:`warpfish.fish.model_for`), whatever the batch, so
    the evaluators of one evolution (training, validation, champion selection, held-out lights)
    share it. In a scene with tanks every fish has a tank of its own (``tanks``, a
    :class:`~warpfish.tank_device.DeviceTanks` whose posts each episode's trials load)."""

    def __init__(self, scene: Scene, genomes: int, trials: int, device: str | None = None):
        self.scene = evolution_scene(scene)
        self.trials = int(trials)
        self.fish_per_genome = self.trials * fish_per_trial(self.scene)
        self.model = model_for(self.scene, device)
        self._fish_count = F = int(genomes) * self.fish_per_genome
        self.tanks = _episode_tanks(self.scene, F, self.model)
        self.brain = Brain(self.scene.brain, self.scene.sensor, self.model, self.fish_per_genome, self.scene.light,
                           arc_count(self.scene), fish_count=F, tanks=self.tanks)  # fmt: skip
        self.config = self.brain.config
        self.dt = self.scene.solver.dt
        self.solver = JointLoopSolver.from_section(self.model, self.scene.solver)
        self.substeps = max(1, int(round(self.brain.control_dt / self.dt)))
        self.control_steps = int(round(self.scene.evolution.episode_seconds * self.config.control_rate))
        self.initial = self.model.state(F)
        self.state = self.model.state(F)
        self.control = self.model.control(F)
        self.graphs = GraphCache(self.model.device)
        self.eye0, _ = eye_at_rest(self.scene)
        dev = self.model.device
        self.rest = self.model.state(F)  # every fish at the scene's [fish] start
        self._placed = False  # whether ``initial`` holds start poses of the last trials
        self.predators = None
        if self.scene.predator.enabled:
            from .predator import DevicePredators

            per = self.scene.tank.fish
            self.predators = DevicePredators(self.scene.predator, F // per, per, self.scene.tank.centre[2], dev)
        self.touching, self.collisions, self.contact_steps, self.fish_touches = (
            wp.zeros(F, dtype=int, device=dev) for _ in range(4)
        )
        self.deepest = wp.zeros(F, dtype=float, device=dev)

    @property
    def fish_count(self) -> int:
        """The fish of an episode: genomes times trials."""
        return self._fish_count

    def _period(self) -> None:
        if self.predators is not None:
            self.predators.step(self.brain, self.state)
        self.brain.apply(self.state, self.control)
        self.brain.advance()
        self.solver.simulate(self.state, self.state, self.control, self.dt, self.substeps, tanks=self.tanks)
        if self.tanks is not None:
            t = self.tanks
            wp.launch(episode_contacts, dim=self.fish_count, inputs=[t.contact_depth, t.fish_contact],
                      outputs=[self.touching, self.collisions, self.contact_steps, self.fish_touches, self.deepest],
                      device=self.model.device)  # fmt: skip

    def _advance(self) -> None:
        self.graphs.run("period", self._period)

    def _load(self, trials: Trials | LightPaths, seeds: np.ndarray) -> LightPaths:
        """Each fish's tank, start pose and predator from ``trials`` onto the device (in a scene
        with tanks); its lights."""
        trials = trials if isinstance(trials, Trials) else Trials(trials)
        if trials.starts is not None:
            self.initial.assign(self.model.state(self.fish_count, fish_origin=trials.starts))
        elif self._placed:  # back to the scene's start after trials of their own
            self.initial.assign(self.rest)
        self._placed = trials.starts is not None
        if self.predators is not None:
            if trials.predators is None:
                raise ValueError("this evaluator's scene has a predator in every tank: give their starts")
            self.predators.reset(trials.predators, np.asarray(seeds)[:: self.predators.fish])
        if len(trials) != self.fish_count:
            raise ValueError(f"{len(trials)} trials for {self.fish_count} fish")
        if (trials.tanks is None) != (self.tanks is None):
            need = "a tank for every fish (warpfish.trials)" if self.tanks is not None else "no tanks"
            raise ValueError(f"this evaluator's scene needs {need}")
        if self.tanks is not None:
            self.tanks.load(trials.tanks)
            self.tanks.clear()
            for a in (self.touching, self.collisions, self.contact_steps, self.fish_touches, self.deepest):
                a.zero_()
        return trials.lights

    def run(
        self,
        genomes: np.ndarray,
        trials: Trials | LightPaths,
        seeds: np.ndarray,
        record: bool | str = False,
        every: int = 1,
    ) -> EpisodeResult:
        """One episode. ``genomes`` [P, G]; ``trials`` the F fish's trials
        (:class:`~warpfish.trials.Trials`; in a scene without tanks their lights alone will do,
        :class:`~warpfish.lights.LightPaths`); ``seeds`` [F]; ``record``: True keeps the eye
        path, the plate poses and the rest lengths (and the predators' positions) of every
        ``every``-th control step (and the last); ``"path"`` the eye path alone (no copies of
        the whole state kept), of every control step."""
        t0 = time.perf_counter()
        self.brain.set_genomes(genomes)
        lights = self._load(trials, seeds)
        self.brain.reset(lights, seeds)
        self.state.assign(self.initial)
        keep_all = record is True
        path, poses = [], [self.state.world_poses()] if keep_all else []
        rests = [np.tile(self.model.muscle_natural_length.numpy(), (self.fish_count, 1))] if keep_all else []
        hunters = self.predators is not None and keep_all
        hunt = [self.predators.positions()] if hunters else []  # where they start (reset by _load)
        for step in range(1, self.control_steps + 1):
            self._advance()
            kept = step % every == 0 or step == self.control_steps
            if record and (kept or record == "path"):
                path.append(self.eye_positions())
            if keep_all and kept:
                poses.append(self.state.world_poses())
                rests.append(self.control.muscle_rest_length.numpy().copy())
                if hunters:
                    hunt.append(self.predators.positions())
        self.brain.apply(self.state, self.control)  # final sensor reading
        wp.synchronize_device(self.model.device)
        start = np.linalg.norm(lights.start - self.eye0, axis=1)
        tanked = self.tanks is not None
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
            collisions=self.collisions.numpy().astype(np.int64) if tanked else None,
            contact_share=self.contact_steps.numpy() / self.control_steps if tanked else None,
            fish_touches=self.fish_touches.numpy().astype(np.int64) if tanked else None,
            deepest=self.deepest.numpy().astype(np.float64) if tanked else None,
            attacks=None if self.predators is None else self.predators.attacks.numpy().astype(np.int64),
            catches=None if self.predators is None else self.predators.catches.numpy().astype(np.int64),
            predator_path=np.stack(hunt) if hunters else None,
        )

    def eye_positions(self) -> np.ndarray:
        """Eye positions [F, 3] (m, world) of the current state (host side, numpy)."""
        q = self.state.world_poses()
        head = list(self.model.description.head)
        half = self.brain.head_half_length
        pos, quat = q[:, head, :3], q[:, head, 3:]
        heading = head_heading(quat)
        nose = (pos - quat_rotate(quat, np.array([half, 0.0, 0.0]))).mean(axis=1)
        return nose - heading * self.scene.sensor.eye_offset


def _episode_tanks(scene: Scene, fish: int, model) -> DeviceTanks | None:
    """A tank for each of ``fish`` fish on the model's device where the scene uses tanks (room
    for the scene's fixed posts, its posts between the eye and the light and its drawn posts;
    each episode loads its trials' own), else None."""
    if not uses_tanks(scene):
        return None
    t = scene.tank
    if fish % t.fish:
        raise ValueError(f"{fish} fish do not fill tanks of [tank] fish = {t.fish}")
    posts = len(t.cylinders) + t.obstacles[1] + t.random_cylinders
    T = fish // t.fish
    layout = TankLayout(t.fish, t.walls, t.centre, t.size, np.zeros((T, posts, 3)), np.zeros((T, len(t.spheres), 4)),
                        np.arange(T))  # fmt: skip
    return DeviceTanks(layout, t, model)
