"""``JointLoopSolver``: each substep, the loads and a predict step, then a direct Newton solve
of the fish's whole joint loop; all fish in one kernel launch per block of substeps.

``step(state_in, state_out, control, dt)`` is one substep; ``simulate(..., substeps)`` runs
``substeps`` of them in one launch, with the muscle rest lengths either held from ``control``
(the brain's control period) or computed every substep by an open-loop drive. The kernel,
:func:`warpfish.kernels.substep.simulate_fish`, runs one thread per fish with the fish's
plates in registers / local memory throughout; each substep predicts the plates' poses from
the loads and then closes the joints by ``iterations`` Newton steps of the whole loop at once
(:mod:`warpfish.kernels.joints`).
"""

from __future__ import annotations

import warp as wp

from warpfish.kernels.capacity import MUSCLE_CAPACITY, PLATE_CAPACITY
from warpfish.kernels.substep import simulate_fish_kernel

from .drive import OpenLoopDrive
from .model import Control, Model, State
from .scene import Scene, SolverSection

__all__ = ["JointLoopSolver"]


class JointLoopSolver:
    """The fish's substeps with a direct joint solve: ``iterations`` Newton steps of the
    fish's whole joint loop per substep, one thread per fish.

    The kernel holds at most ``PLATE_CAPACITY`` (16) plates and ``MUSCLE_CAPACITY`` (16)
    muscles per fish, and needs the joints to form one loop with parallel hinge axes
    (:mod:`warpfish.joint_loop`).
    """

    def __init__(
        self,
        model: Model,
        iterations: int = 1,
        *,
        block_dim: int | None = None,
        max_blocks: int = 0,
        max_registers: int | None = None,
    ):
        if iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        if (block_dim is not None and block_dim < 1) or max_blocks < 0:
            raise ValueError(f"block_dim must be >= 1 and max_blocks >= 0, got {block_dim} and {max_blocks}")
        if max_registers is not None and not 16 <= max_registers <= 255:
            raise ValueError(f"max_registers must be in 16..255, got {max_registers}")
        if model.plate_count > PLATE_CAPACITY or model.muscle_count > MUSCLE_CAPACITY:
            raise ValueError(
                f"the solver holds at most {PLATE_CAPACITY} plates and {MUSCLE_CAPACITY} muscles per fish; "
                f"this model has {model.plate_count} plates and {model.muscle_count} muscles"
            )
        model.joint_loop  # noqa: B018 (raises ValueError here, not at the first launch, if the joints are no loop)
        model.kernel_model  # noqa: B018 (built here: its host copies would break a CUDA graph capture of the first step)
        self.model = model
        self.iterations = int(iterations)
        # The CUDA launch shape (benchmarks/launch_config.py), ignored on the CPU; it never
        # changes the result. block_dim: threads per block (None: Warp's default, 256; each
        # value compiles its own module variant). max_blocks: blocks in the grid (0: one
        # thread per fish; fewer: each thread loops over several fish). max_registers: the
        # kernel variant whose threads use at most that many registers (None: the kernel as
        # ptxas builds it; each value compiles its own module).
        self.block_dim = block_dim
        self.max_blocks = int(max_blocks)
        self.max_registers = max_registers

    @classmethod
    def from_section(cls, model: Model, solver: SolverSection, **launch: int | None) -> JointLoopSolver:
        """The solver of a scene's ``[solver]`` section (``iterations``; its ``dt``
        is the caller's, handed to :meth:`step` / :meth:`simulate`); ``launch``: ``block_dim``
        / ``max_blocks`` / ``max_registers``."""
        return cls(model, solver.iterations, **launch)

    @classmethod
    def from_scene(cls, model: Model, scene: Scene, **launch: int | None) -> JointLoopSolver:
        """:meth:`from_section` of ``scene.solver``."""
        return cls.from_section(model, scene.solver, **launch)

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
        The batch is the states': ``state_in``, ``state_out``, ``control`` and ``drive`` must
        hold the same number of fish (``ValueError`` otherwise).
        """
        m = self.model
        n = state_in.fish_count
        counts = [state_out.fish_count, control.fish_count] + ([] if drive is None else [drive.fish_count])
        if any(c != n for c in counts):
            raise ValueError(f"the states, the control and the drive must hold the same fish, got {n} and {counts}")
        inputs = [m.kernel_model, float(dt), int(substeps), self.iterations]
        inputs += [OpenLoopDrive.disabled() if drive is None else drive.kernel_drive, control.muscle_rest_length]
        inputs += [state_in.origin, state_in.plate_q, state_in.plate_v, state_in.plate_w]
        outputs = [state_out.origin, state_out.plate_q, state_out.plate_v, state_out.plate_w]
        wp.launch(
            simulate_fish_kernel(self.max_registers if m.device.is_cuda else None),
            dim=state_in.fish_count,
            inputs=inputs,
            outputs=outputs,
            device=m.device,
            block_dim=self.block_dim if m.device.is_cuda else None,
            max_blocks=self.max_blocks if m.device.is_cuda else 0,
        )
        if drive is not None:
            drive.advance(substeps)
