"""Schools under a predator: genomes evaluated in held-out tanks, and the school's state.

A school scene (``[predator] enabled``, ``[evolution] fitness = "survival"``; scenes/school.toml)
evolves one genome for every fish of a tank. :func:`evaluate_school` runs N genomes in the
scene's H held-out tanks (:func:`warpfish.trials.held_out_trials`: fish placements and predator
starts never drawn in training), each tank one episode, and measures

- the task: ``survival`` [N, H] = 1 - the times a fish of the tank was caught, averaged over its
  fish (the fitness, on tanks it never saw), ``attacks`` and ``catches`` [N, H] per tank;
- the school, every ``every``-th control step (:mod:`warpfish.group`, after Tunstrom et al.
  2013): polarisation, rotation order, the median nearest-neighbour distance (body lengths) and
  the state (swarm, milling, polarised, transitional), [frames, N, H]; the *end* is the last
  quarter of the episode (its frames' median P, M and NND, and the state of those medians).

:data:`SCHOOLED` is the issue's target test: an end state milling or polarised with the median
nearest-neighbour distance within 0.5-2 body lengths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .evaluate import Evaluator
from .group import group_metrics, state_labels
from .scene import Scene
from .trajectory import Trajectory
from .trials import Trials, held_out_trials

__all__ = ["NND_RANGE", "SchoolResult", "evaluate_school", "schooled"]

NND_RANGE = (0.5, 2.0)
"""Body lengths: a school's nearest-neighbour distance (median over its fish) of real schools
(about one body length, Partridge 1980) that the target asks for."""
RECORD_EVERY = 10
"""Control steps between the frames whose group metrics are measured (0.2 s at 50 Hz)."""


@dataclass
class SchoolResult:
    """N genomes in H tanks (see the module doc). ``time`` [frames] (s); ``polarisation``,
    ``rotation``, ``nnd`` [frames, N, H]; ``survival``, ``attacks``, ``catches`` [N, H];
    ``trials`` the tanks (:class:`~warpfish.trials.Trials`); with ``record``: ``poses``
    [frames, N, H * fish, plates, 7] and ``predators`` [frames, N, H, 3] (m, world)."""

    time: np.ndarray
    polarisation: np.ndarray
    rotation: np.ndarray
    nnd: np.ndarray
    survival: np.ndarray
    attacks: np.ndarray
    catches: np.ndarray
    unstable: np.ndarray
    trials: Trials
    fish: int
    poses: np.ndarray | None = None
    predators: np.ndarray | None = None
    trajectory_info: dict | None = None

    def end(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P, M, NND) [N, H]: each tank's medians over the last quarter of the episode."""
        k = max(1, len(self.time) // 4)
        return tuple(np.median(a[-k:], axis=0) for a in (self.polarisation, self.rotation, self.nnd))

    def end_state(self) -> np.ndarray:
        """[N, H] the state of each tank's end medians (:func:`warpfish.group.state_labels`)."""
        P, M, _ = self.end()
        return state_labels(P, M)

    def states(self) -> np.ndarray:
        """[frames, N, H] the state at every frame."""
        return state_labels(self.polarisation, self.rotation)

    def trajectory(self, n: int = 0) -> Trajectory:
        """Genome ``n``'s H tanks as a :class:`~warpfish.trajectory.Trajectory` (needs ``record``)."""
        q = self.poses[:, n].astype(np.float64)
        return Trajectory(time=self.time.copy(), plate_pos=q[..., :3], plate_quat=q[..., 3:], tank=self.trials.tanks,
                          **self.trajectory_info)  # fmt: skip


def schooled(result: SchoolResult) -> np.ndarray:
    """[N, H]: the tank ends milling or polarised with its median nearest-neighbour distance in
    :data:`NND_RANGE` body lengths."""
    _, _, nnd = result.end()
    state = result.end_state()
    lo, hi = NND_RANGE
    return np.isin(state, ("milling", "polarised")) & (nnd >= lo) & (nnd <= hi)


def evaluate_school(
    scene: Scene,
    genomes: np.ndarray,
    device: str = "cpu",
    record: bool = False,
    trials: Trials | None = None,
    where: str = "genomes",
    every: int = RECORD_EVERY,
) -> SchoolResult:
    """Every genome of ``genomes`` [N, G] (or [G]) in every tank of ``trials`` (default the
    scene's held-out tanks), one deterministic episode each (noise seeds: the fish's index in
    its tanks), its frames every ``every`` control steps; see the module doc. A genome that
    does not fit the scene's brain raises :class:`~warpfish.brain.GenomeError` naming
    ``where``."""
    genomes = np.asarray(genomes, dtype=np.float32)
    genomes = genomes[None] if genomes.ndim == 1 else genomes
    trials = held_out_trials(scene) if trials is None else trials
    per = trials.fish_per_tank
    N, H = len(genomes), len(trials) // per
    ev = Evaluator(scene, N, H, device)
    genomes = ev.config.check_genomes(genomes, where)
    r = ev.run(genomes, trials.tile(N), np.tile(np.arange(H * per), N), record=True, every=every)
    steps = np.unique(np.r_[np.arange(0, ev.control_steps + 1, every), ev.control_steps])
    time = steps * ev.brain.control_dt
    info = {"fish": ev.model.description, "dt": ev.dt, "scene_json": ev.scene.to_json()}
    q = r.poses.astype(np.float64)  # [frames, N H per, plates, 7]
    layout = trials.tile(N).tanks
    traj = Trajectory(time=time, plate_pos=q[..., :3], plate_quat=q[..., 3:], tank=layout, **info)
    g = group_metrics(traj)

    def by(a: np.ndarray) -> np.ndarray:
        return a.reshape(len(time), N, H)

    def per_tank(a: np.ndarray) -> np.ndarray:
        return a.reshape(N, H, per).astype(np.float64)

    unstable = per_tank(r.unstable).any(axis=2)
    out = SchoolResult(
        time=time,
        polarisation=by(g.polarisation),
        rotation=by(g.rotation),
        nnd=by(g.nnd_median),
        survival=np.where(unstable, -np.inf, 1.0 - per_tank(r.catches).mean(axis=2)),
        attacks=per_tank(r.attacks).sum(axis=2),
        catches=per_tank(r.catches).sum(axis=2),
        unstable=unstable,
        trials=trials,
        fish=per,
    )
    if record:
        out.poses = q.reshape(len(time), N, H * per, *q.shape[2:])
        out.predators = r.predator_path.reshape(len(time), N, H, 3)
        out.trajectory_info = info
    return out
