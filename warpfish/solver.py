"""``JointLoopSolver``: each substep, the loads and a predict step, then a direct Newton solve
of the fish's whole joint loop; all fish in one kernel launch per block of substeps.

``step(state_in, state_out, control, dt)`` is one substep; ``simulate(..., substeps)`` runs
``substeps`` of them in one launch, with the muscle rest lengths either held from ``control``
(the brain's control period) or computed every substep by an open-loop drive. The kernel,
:func:`warpfish.kernels.substep.simulate_fish`, runs one thread per fish with the fish's
plates in registers / local memory throughout; each substep predicts the plates' poses from
the loads and then closes the joints by ``iterations`` Newton steps of the whole loop at once
(:mod:`warpfish.kernels.joints`). In tanks (``simulate(..., tanks=)``) the fish also touch walls,
obstacles and their tank mates: tank mates that touch run whole tanks a thread block on CUDA
(their poses shared through shared memory, a block of substeps one launch) and one launch a
substep on the CPU, the same bits either way.
"""

from __future__ import annotations

import warp as wp

from warpfish.kernels.capacity import MUSCLE_CAPACITY, PLATE_CAPACITY
from warpfish.kernels.substep import fish_bounds, simulate_fish_kernel, tank_block_kernel

from .drive import OpenLoopDrive
from .model import Control, Model, State
from .scene import Scene, SolverSection
from .tank_device import DeviceTanks, alone

__all__ = ["TANK_BLOCK", "JointLoopSolver"]

TANK_BLOCK = 32
"""The most threads a block of whole tanks (a coupled tank's launch): 32 fish x 0.9 KB of shared
poses and velocities, 28 KB, within the 48 KB a block may use without asking for more; tanks of
more fish run one launch a substep."""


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
        tank_block: int | None = None,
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
        alone(model.device)  # the open water's tank struct, made here for the same reason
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
        # tanks whose fish touch each other: tank_block threads a block, whole tanks in each, their
        # poses shared each substep through the block's shared memory (any number of substeps a
        # launch); None: on CUDA the widest block of whole tanks up to TANK_BLOCK threads that
        # divides the batch, on the CPU 0 (benchmarks/tank.py: with its cooperative fibers a tank of
        # 16 runs no faster there, 0.65-0.73 of the fish alone either way); 0: one launch a substep, the
        # tank mates read from global memory. The same bits either way (tests/test_tank.py).
        if tank_block is not None and tank_block < 0:
            raise ValueError(f"tank_block must be >= 0, got {tank_block}")
        self.tank_block = tank_block

    @classmethod
    def from_section(cls, model: Model, solver: SolverSection, **launch: int | None) -> JointLoopSolver:
        """The solver of a scene's ``[solver]`` section (``iterations``; its ``dt``
        is the caller's, handed to :meth:`step` / :meth:`simulate`); ``launch``: ``block_dim``
        / ``max_blocks`` / ``max_registers`` / ``tank_block``."""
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
        tanks: DeviceTanks | None = None,
    ) -> None:
        """Advance every fish by ``substeps`` substeps of ``dt`` (s) in one launch (with
        ``tanks`` whose fish touch each other: one launch a substep).

        ``state_out`` may be ``state_in`` (each thread reads its fish before writing it).
        Rest lengths come from ``control.muscle_rest_length`` [fish, muscle] (m), held for the
        whole launch, or with ``drive`` from the drive at each substep's time (the control then
        receives those of the last substep); the drive's clock then moves on by ``substeps``.
        The batch is the states': ``state_in``, ``state_out``, ``control``, ``drive`` and
        ``tanks`` must hold the same number of fish (``ValueError`` otherwise). ``tanks``
        (:class:`~warpfish.tank_device.DeviceTanks`): the walls, obstacles and tank mates the
        fish touch, whose contact records (``tanks.contact_depth``, ``tanks.fish_contact``) then
        keep the most since ``tanks.clear()``; None: every fish alone in open water.
        """
        m = self.model
        n = state_in.fish_count
        counts = [state_out.fish_count, control.fish_count] + ([] if drive is None else [drive.fish_count])
        counts += [] if tanks is None else [tanks.fish_count]
        if any(c != n for c in counts):
            raise ValueError(
                f"the states, the control, the drive and the tanks must hold the same fish, got {n} and {counts}"
            )
        kernel_drive = OpenLoopDrive.disabled() if drive is None else drive.kernel_drive
        if tanks is None:
            kernel_tank, depth, touch = alone(m.device)
        else:
            kernel_tank, depth, touch = tanks.kernel_tank, tanks.contact_depth, tanks.fish_contact
        block = 0 if tanks is None or not tanks.couples else self._tank_block(tanks)
        if tanks is None or not tanks.couples:
            self._launch(dt, kernel_drive, 0, substeps, kernel_tank, control, state_in, state_out, depth, touch)
        elif block:
            self._launch(dt, kernel_drive, 0, substeps, kernel_tank, control, state_in, state_out, depth, touch, block)
        else:
            # one substep a launch, each reading every fish's poses at its start: ping-pong
            # between state_out and a scratch state, ending in state_out
            scratch = tanks.scratch
            src = state_in
            for s in range(substeps):
                dst = state_out if (substeps - s) % 2 == 1 else scratch
                if dst is src:  # state_in is state_out: the other buffer takes this substep
                    dst = scratch if dst is state_out else state_out
                wp.launch(fish_bounds, dim=n, inputs=[m.kernel_model, src.plate_q], outputs=[kernel_tank.bound],
                          device=m.device)  # fmt: skip
                self._launch(dt, kernel_drive, s, 1, kernel_tank, control, src, dst, depth, touch)
                src = dst
            if src is not state_out:
                state_out.assign(src)
        if drive is not None:
            drive.advance(substeps)

    def _tank_block(self, tanks: DeviceTanks) -> int:
        """Threads a block for ``tanks``' coupled launch (0: one launch a substep)."""
        per, count = tanks.layout.fish, tanks.layout.tanks
        if self.tank_block is not None:
            if self.tank_block and (self.tank_block % per or (per * count) % self.tank_block):
                raise ValueError(f"tank_block {self.tank_block} must hold whole tanks of {per} fish and divide the "
                                 f"batch of {per * count}")  # fmt: skip
            return self.tank_block
        if not self.model.device.is_cuda:
            return 0  # the CPU's fibers gain nothing there over a launch a substep
        for k in (8, 4, 2, 1):
            if per * k <= TANK_BLOCK and count % k == 0:
                return per * k
        return 0

    def _launch(self, dt, kernel_drive, substep0, substeps, kernel_tank, control, state_in, state_out, depth, touch,
                block: int = 0):  # fmt: skip
        m = self.model
        inputs = [m.kernel_model, float(dt), int(substeps), self.iterations]
        inputs += [kernel_drive, int(substep0), kernel_tank, control.muscle_rest_length]
        inputs += [state_in.origin, state_in.plate_q, state_in.plate_v, state_in.plate_w]
        outputs = [state_out.origin, state_out.plate_q, state_out.plate_v, state_out.plate_w, depth, touch]
        if block:
            wp.launch(tank_block_kernel(block), dim=state_in.fish_count, inputs=inputs, outputs=outputs,
                      device=m.device, block_dim=block)  # fmt: skip
            return
        wp.launch(
            simulate_fish_kernel(self.max_registers if m.device.is_cuda else None),
            dim=state_in.fish_count,
            inputs=inputs,
            outputs=outputs,
            device=m.device,
            block_dim=self.block_dim if m.device.is_cuda else None,
            max_blocks=self.max_blocks if m.device.is_cuda else 0,
        )
