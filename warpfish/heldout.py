"""Held-out evaluation: any set of genomes swimming to the scene's held-out lights.

The held-out lights (:func:`warpfish.evaluate.held_out_lights`, 20 by default) are never drawn
in training. For every genome and light, one deterministic episode (noise seed = the light's
index) gives

- ``reached`` [N, H]: the eye came within one body length of the light at some control step
  (the success rule, for still and moving lights alike);
- ``closest`` [N, H]: the closest approach of the eye to the light, in body lengths, and
  ``arrived``, whether it was within :data:`ARRIVED` (a quarter) body length: a fish that
  arrives, not one that passes by at a body length;
- ``follow`` [N, H]: the mean eye-to-light distance over the episode's second half, in body
  lengths (how closely the fish follows a moving light; Sims 1994 scored following so).

:func:`evaluate_held_out` runs all N x H fish as one batch; with ``record`` it keeps the eye
paths and plate poses for figures, movies and USD export.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .evaluate import Evaluator
from .lights import LightPaths
from .scene import Scene
from .tank import TankLayout
from .trials import held_out_trials

__all__ = ["ARRIVED", "HeldOut", "evaluate_held_out"]

ARRIVED = 0.25
"""Body lengths: a light is *arrived* at when the eye comes this close (7.4 cm on the paper's fish)."""


@dataclass
class HeldOut:
    """Results of N genomes on H held-out lights (see the module doc). ``light_paths`` the H
    lights (:class:`~warpfish.lights.LightPaths`; ``lights`` [H, 3], m, world, where they are at
    time 0); ``start`` [3] the eye at rest (m); ``time`` [T + 1] (s) the control steps; with
    ``record``: ``paths`` [T + 1, N, H, 3] (m) the eye, ``poses`` [T + 1, N, H, plates, 7] the
    plates (position, quaternion xyzw). In a scene with tanks: ``tanks`` the H trials' tanks
    (:class:`~warpfish.tank.TankLayout`, one fish each), ``collisions`` [N, H] each episode's
    collisions with walls and posts (:mod:`warpfish.evaluate`), ``contact`` [N, H] the
    share of it spent touching them, ``deepest`` [N, H] (m) its deepest overlap."""

    reached: np.ndarray
    closest: np.ndarray
    follow: np.ndarray
    unstable: np.ndarray
    light_paths: LightPaths
    start: np.ndarray
    time: np.ndarray
    body_length: float
    paths: np.ndarray | None = None
    poses: np.ndarray | None = None
    rest_lengths: np.ndarray | None = None
    trajectory_info: dict | None = None
    tanks: TankLayout | None = None
    collisions: np.ndarray | None = None
    contact: np.ndarray | None = None
    deepest: np.ndarray | None = None

    @property
    def success(self) -> np.ndarray:
        """Share of the held-out lights reached [N]."""
        return self.reached.mean(axis=1)

    @property
    def arrived(self) -> np.ndarray:
        """[N, H]: the eye came within :data:`ARRIVED` body lengths of the light."""
        return self.closest <= ARRIVED

    @property
    def arrival(self) -> np.ndarray:
        """Share of the held-out lights arrived at [N]."""
        return self.arrived.mean(axis=1)

    @property
    def lights(self) -> np.ndarray:
        """Where the H lights are at time 0 [H, 3] (m, world)."""
        return self.light_paths.start

    @property
    def moving(self) -> bool:
        return self.light_paths.moving

    def light_path(self) -> np.ndarray:
        """Light positions [T + 1, H, 3] (m) at every control step."""
        return self.light_paths.at(self.time)

    def reached_at(self) -> np.ndarray:
        """First control step [N, H] at which the eye was within one body length (-1: never);
        needs ``record``."""
        d = np.linalg.norm(self.paths - self.light_path()[:, None], axis=-1) <= self.body_length  # [T + 1, N, H]
        return np.where(d.any(axis=0), d.argmax(axis=0), -1)

    def trajectory(self, n: int = 0):
        """Genome ``n``'s swims to the H lights as a :class:`~warpfish.trajectory.Trajectory` of H
        fish, one frame per control step (needs ``record``)."""
        from .trajectory import Trajectory

        q = self.poses[:, n].astype(np.float64)
        return Trajectory(
            time=self.time.copy(),
            plate_pos=q[..., :3],
            plate_quat=q[..., 3:],
            muscle_rest_length=self.rest_lengths[:, n],
            tank=self.tanks,
            **self.trajectory_info,
        )


def evaluate_held_out(
    scene: Scene, genomes: np.ndarray, device: str = "cpu", record: bool = False, where: str = "genomes"
) -> HeldOut:
    """Every genome of ``genomes`` [N, G] (or [G]) to every held-out light of ``scene``; a genome
    that does not fit the scene's brain raises :class:`~warpfish.brain.GenomeError` naming
    ``where``."""
    genomes = np.asarray(genomes, dtype=np.float32)
    genomes = genomes[None] if genomes.ndim == 1 else genomes
    trials = held_out_trials(scene)
    lights = trials.lights
    N, H = len(genomes), len(lights)
    ev = Evaluator(scene, N * H, 1, device)
    genomes = ev.config.check_genomes(genomes, where)
    fish_lights = lights.tile(N)
    # the eye path is needed for the follow distance; the whole state only for ``record``
    seeds = np.tile(np.arange(H), N)
    r = ev.run(np.repeat(genomes, H, axis=0), trials.tile(N), seeds, record=True if record else "path")
    steps = ev.control_steps
    time = np.arange(steps + 1) * ev.brain.control_dt
    eye = np.concatenate([np.broadcast_to(ev.eye0, (1, N * H, 3)), r.path], axis=0)  # [T + 1, N H, 3]
    dist = np.linalg.norm(eye - fish_lights.at(time), axis=2)  # [T + 1, N H]
    bl = ev.model.body_length
    unstable = r.unstable.reshape(N, H)
    reached = (r.min_distance <= bl).reshape(N, H) & ~unstable
    closest = np.where(unstable, np.inf, r.min_distance.reshape(N, H) / bl)
    follow = dist[steps // 2 :].mean(axis=0).reshape(N, H) / bl
    follow = np.where(unstable, np.inf, follow)
    out = HeldOut(reached, closest, follow, unstable, lights, ev.eye0.copy(), time, bl, tanks=trials.tanks)
    if r.collisions is not None:
        out.collisions = r.collisions.reshape(N, H)
        out.contact = r.contact_share.reshape(N, H)
        out.deepest = r.deepest.reshape(N, H)
    if record:
        out.paths = eye.reshape(steps + 1, N, H, 3)
        out.poses = r.poses.reshape(steps + 1, N, H, *r.poses.shape[2:])
        out.rest_lengths = r.rest_lengths.reshape(steps + 1, N, H, -1)
        out.trajectory_info = {
            "fish": ev.model.description,
            "dt": ev.dt,
            "scene_json": ev.scene.to_json(),
        }
    return out
