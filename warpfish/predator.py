"""The predators of an evolution's tanks on a device: :class:`DevicePredators`, the kernel's
``Predator`` struct (:mod:`warpfish.kernels.predator`, which says what the predator does) with
its arrays, made once, reset each episode."""

from __future__ import annotations

import numpy as np
import warp as wp

from warpfish.kernels.predator import Predator, predator_step

__all__ = ["DevicePredators"]


class DevicePredators:
    """One predator in each of ``tanks`` tanks of ``fish`` fish on ``device``, with the scene's
    ``[predator]`` (``section``), hunting at ``height`` (m, world z). ``attacks`` and
    ``catches`` [tanks x fish] (int): the attacks on and the catches of each fish since
    :meth:`reset`."""

    def __init__(self, section, tanks: int, fish: int, height: float, device):
        self.tanks, self.fish, self.device = int(tanks), int(fish), device
        n = self.tanks * self.fish
        k = Predator()
        k.fish = self.fish
        k.speed, k.reach = float(section.speed), float(section.reach)
        k.confusion_radius, k.rest, k.delay = float(section.confusion_radius), float(section.rest), float(section.delay)
        k.height = float(height)
        k.position = wp.zeros(self.tanks, dtype=wp.vec3d, device=device)
        k.resting = wp.zeros(self.tanks, dtype=float, device=device)
        k.seed = wp.zeros(self.tanks, dtype=int, device=device)
        k.attacks = wp.zeros(n, dtype=int, device=device)
        k.catches = wp.zeros(n, dtype=int, device=device)
        self.kernel_predator = k
        self.height = float(height)

    @property
    def attacks(self) -> wp.array:
        return self.kernel_predator.attacks

    @property
    def catches(self) -> wp.array:
        return self.kernel_predator.catches

    def reset(self, start: np.ndarray, seeds: np.ndarray) -> None:
        """Start an episode: each predator at ``start`` [tanks, 2 or 3] (x, y, m, world; at the
        hunting height), its attack draws seeded by ``seeds`` [tanks]; no attack yet."""
        k = self.kernel_predator
        xy = np.asarray(start, dtype=np.float64).reshape(self.tanks, -1)[:, :2]
        k.position.assign(np.concatenate([xy, np.full((self.tanks, 1), self.height)], axis=1))
        k.seed.assign(np.asarray(seeds, np.int64).astype(np.int32))
        k.resting.zero_()
        k.attacks.zero_()
        k.catches.zero_()

    def step(self, brain, state) -> None:
        """Move every predator one control period on ``state`` and show it to every fish as its
        light (``brain``: the :class:`~warpfish.brain.Brain` whose sensor and clock it uses)."""
        wp.launch(
            predator_step,
            dim=self.tanks,
            inputs=[
                brain.kernel_sensor,
                float(brain.control_dt),
                brain.control_step,
                state.plate_q,
                state.origin,
                self.kernel_predator,
            ],  # fmt: skip
            outputs=[brain.fish_light],
            device=self.device,
        )

    def positions(self) -> np.ndarray:
        """[tanks, 3] (m, world) where the predators are now (host copy)."""
        return self.kernel_predator.position.numpy().copy()
