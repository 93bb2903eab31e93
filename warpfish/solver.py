"""``XPBDSolver``: substepped XPBD for all fish, one kernel launch per block of substeps.

``step(state_in, state_out, control, dt)`` is one substep; ``simulate(..., substeps)`` runs
``substeps`` of them in one launch, with the muscle rest lengths either held from ``control``
(the brain's control period) or computed every substep by an open-loop drive. Two kernels
compute the same substep (see :mod:`warpfish.kernels` for the physics):

- ``kernel="fish"``: :func:`warpfish.kernels.substep.simulate_fish`, one thread per fish, the
  fish's plates in registers / local memory throughout, either joint order;
- ``kernel="lanes"``: :func:`warpfish.kernels.substep_lanes.simulate_fish_lanes`, a block of
  threads per 16 fish, the plates in shared memory, each half of a red-black joint pass spread
  over the threads (``joint_order="red_black"`` only; the same result as ``"fish"`` with that
  order, bit for bit on the CPU).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from warpfish.kernels.integrate import MUSCLE_CAPACITY, PLATE_CAPACITY
from warpfish.kernels.substep import simulate_fish
from warpfish.kernels.substep_lanes import FISH_PER_BLOCK, LANES_BLOCK_DIM, simulate_fish_lanes

from .model import Control, Model, State
from .scene import JOINT_ORDERS, SOLVER_KERNELS, Scene

if TYPE_CHECKING:
    from .drive import OpenLoopDrive

__all__ = ["JOINT_ORDERS", "XPBDSolver", "scene_for_kernel"]


def scene_for_kernel(scene: Scene, kernel: str) -> Scene:
    """``scene`` with ``[solver] kernel = kernel`` and the joint order that kernel needs
    (``lanes``: red-black; ``fish`` keeps the scene's); ``scene`` itself if nothing changes."""
    order = "red_black" if kernel == "lanes" else scene["solver"]["joint_order"]
    if (kernel, order) == (scene["solver"]["kernel"], scene["solver"]["joint_order"]):
        return scene
    return scene.replace("solver", kernel=kernel, joint_order=order)


def red_black_conflict(joint_parent: np.ndarray, joint_child: np.ndarray) -> tuple[int, int] | None:
    """Two joints of the same parity that share a plate, or None if the numbering is red-black
    colourable (``joint_parent``, ``joint_child`` [joint_count] plate indices)."""
    for colour in (0, 1):
        seen: dict[int, int] = {}
        for j in range(colour, len(joint_parent), 2):
            for plate in (int(joint_parent[j]), int(joint_child[j])):
                if plate in seen:
                    return seen[plate], j
                seen[plate] = j
    return None


class XPBDSolver:
    """Substepped XPBD: ``iterations`` Gauss-Seidel passes over the joints per substep, in
    ``joint_order`` (:data:`JOINT_ORDERS`), computed by ``kernel`` (:data:`warpfish.scene.SOLVER_KERNELS`).

    Both kernels hold at most ``PLATE_CAPACITY`` (16) plates and ``MUSCLE_CAPACITY`` (16)
    muscles per fish.
    """

    def __init__(
        self,
        model: Model,
        iterations: int = 1,
        *,
        joint_order: str = "loop",
        kernel: str = "fish",
        block_dim: int | None = None,
        max_blocks: int = 0,
    ):
        if iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        if (block_dim is not None and block_dim < 1) or max_blocks < 0:
            raise ValueError(f"block_dim must be >= 1 and max_blocks >= 0, got {block_dim} and {max_blocks}")
        if joint_order not in JOINT_ORDERS or kernel not in SOLVER_KERNELS:
            raise ValueError(
                f"joint_order must be one of {JOINT_ORDERS} and kernel one of {SOLVER_KERNELS}, "
                f"got {joint_order!r} and {kernel!r}"
            )
        if kernel == "lanes" and joint_order != "red_black":
            raise ValueError("kernel 'lanes' projects the joints in red-black order: it needs joint_order 'red_black'")
        if kernel == "lanes" and max_blocks:
            raise ValueError("max_blocks applies to kernel 'fish' only (the lanes kernel has one block per 16 fish)")
        if model.plate_count > PLATE_CAPACITY or model.muscle_count > MUSCLE_CAPACITY:
            raise ValueError(
                f"the solver holds at most {PLATE_CAPACITY} plates and {MUSCLE_CAPACITY} muscles per fish; "
                f"this model has {model.plate_count} plates and {model.muscle_count} muscles"
            )
        if joint_order == "red_black":
            conflict = red_black_conflict(model.joint_parent.numpy(), model.joint_child.numpy())
            if conflict is not None:
                raise ValueError(
                    f"joint_order 'red_black' needs joints of the same parity to share no plate; "
                    f"joints {conflict[0]} and {conflict[1]} do"
                )
        self.model = model
        self.iterations = int(iterations)
        self.joint_order = joint_order
        self.kernel = kernel
        # The CUDA launch shape (benchmarks/launch_config.py), ignored on the CPU; it never
        # changes the result. block_dim: threads per block (None: Warp's default, 256, for
        # "fish"; 96 for "lanes"; each value compiles its own module variant). max_blocks
        # ("fish" only): blocks in the grid (0: one thread per fish; fewer: each thread loops
        # over several fish).
        self.block_dim = block_dim
        self.max_blocks = int(max_blocks)
        d = model.device
        self._no_step = wp.zeros(1, dtype=int, device=d)
        self._no_fish = wp.zeros(1, dtype=float, device=d)

    @classmethod
    def from_scene(cls, model: Model, scene: Scene, **launch: int | None) -> XPBDSolver:
        """The solver of ``scene``'s ``[solver]`` table (``iterations``, ``joint_order``,
        ``kernel``); ``launch``: ``block_dim`` / ``max_blocks``."""
        sol = scene["solver"]
        return cls(model, sol["iterations"], joint_order=sol["joint_order"], kernel=sol["kernel"], **launch)

    def step(self, state_in: State, state_out: State, control: Control, dt: float) -> None:
        """Advance every fish by one substep ``dt`` (s) from ``state_in`` into ``state_out``."""
        self.simulate(state_in, state_out, control, dt, 1)

    def simulate(
        self,
        state_in: State,
        state_out: State,
        control: Control,
        dt: float,
        substeps: int,
        drive: OpenLoopDrive | None = None,
    ) -> None:
        """Advance every fish by ``substeps`` substeps of ``dt`` (s) in one launch.

        ``state_out`` may be ``state_in`` (each thread reads its fish before writing it).
        Rest lengths come from ``control.muscle_rest_length`` [fish, muscle] (m), held for the
        whole launch, or with ``drive`` from the drive at each substep's time (the control then
        receives those of the last substep); the drive's clock then moves on by ``substeps``.
        """
        m = self.model
        if drive is None:
            wave, step, freq, amp, lag = -1, self._no_step, self._no_fish, self._no_fish, self._no_fish
        else:
            wave, step, freq, amp, lag = drive.waveform, drive.step, drive.frequency, drive.amplitude, drive.phase_lag
        inputs = [m.kernel_model, float(dt), int(substeps), self.iterations]
        if self.kernel == "fish":
            inputs.append(JOINT_ORDERS.index(self.joint_order))
        inputs += [wave, step, freq, amp, lag, control.muscle_rest_length]
        inputs += [state_in.plate_q, state_in.plate_v, state_in.plate_w]
        outputs = [state_out.plate_q, state_out.plate_v, state_out.plate_w]
        if self.kernel == "fish":
            wp.launch(
                simulate_fish,
                dim=m.fish_count,
                inputs=inputs,
                outputs=outputs,
                device=m.device,
                block_dim=self.block_dim if m.device.is_cuda else None,
                max_blocks=self.max_blocks if m.device.is_cuda else 0,
            )
        else:
            blocks = (m.fish_count + FISH_PER_BLOCK - 1) // FISH_PER_BLOCK
            block_dim = self.block_dim or LANES_BLOCK_DIM
            wp.launch_tiled(
                simulate_fish_lanes,
                dim=[blocks],
                inputs=inputs,
                outputs=outputs,
                device=m.device,
                block_dim=block_dim if (m.device.is_cuda or wp.config.enable_cpu_blocks) else 1,
            )
        if drive is not None:
            drive.advance(substeps)
