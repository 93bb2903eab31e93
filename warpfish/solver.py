"""``XPBDSolver``: one substep ``step(state_in, state_out, control, dt)`` for all fish.

A substep is two launches: ``integrate_plates`` (forces, implicit drag, predicted poses;
threads ``fish, plate``) and ``solve_joints`` (XPBD joint projection and the velocity update;
threads ``fish``). See :mod:`warpfish.kernels` for the physics.
"""

from __future__ import annotations

import warp as wp

from warpfish.kernels.integrate import integrate_plates
from warpfish.kernels.joints import solve_joints

from .model import Control, Model, State

__all__ = ["XPBDSolver", "run_substeps"]


def run_substeps(state: State, scratch: State, n: int, substep) -> None:
    """Run ``n`` substeps ``substep(src, dst)``, ping-ponging between ``state`` and
    ``scratch``; the result ends in ``state`` (one device copy when ``n`` is odd)."""
    a, b = state, scratch
    for _ in range(n):
        substep(a, b)
        a, b = b, a
    if a is not state:
        state.assign(a)


class XPBDSolver:
    """Substepped XPBD (one Gauss-Seidel pass over the joints per substep by default)."""

    def __init__(self, model: Model, iterations: int = 1):
        if iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        self.model = model
        self.iterations = int(iterations)

    def step(self, state_in: State, state_out: State, control: Control, dt: float) -> None:
        """Advance every fish by ``dt`` (s) from ``state_in`` into ``state_out``."""
        m = self.model
        wp.launch(
            integrate_plates,
            dim=(m.fish_count, m.plate_count),
            inputs=[
                m.plate_mass,
                m.plate_inertia,
                m.plate_inv_inertia,
                m.plate_volume,
                m.plate_cob,
                m.plate_friction_area,
                m.plate_muscles,
                m.plate_joints,
                m.drag_point,
                m.drag_area,
                m.muscle_plate_a,
                m.muscle_plate_b,
                m.muscle_anchor_a,
                m.muscle_anchor_b,
                m.muscle_stiffness,
                m.muscle_damping,
                m.joint_type,
                m.joint_parent,
                m.joint_child,
                m.joint_rel_rest,
                m.joint_axis_child,
                m.joint_stiffness,
                m.joint_damping,
                wp.vec3(*m.gravity),
                int(m.water_enabled),
                m.water_density,
                m.water_drag_coefficient,
                m.water_friction_coefficient,
                wp.vec3(*m.water_current),
                float(dt),
                state_in.plate_q,
                state_in.plate_v,
                state_in.plate_w,
                control.muscle_rest_length,
            ],
            outputs=[state_out.plate_q, state_out.plate_v, state_out.plate_w],
            device=m.device,
        )
        wp.launch(
            solve_joints,
            dim=m.fish_count,
            inputs=[
                m.plate_mass,
                m.plate_inv_inertia,
                m.joint_type,
                m.joint_parent,
                m.joint_child,
                m.joint_anchor_parent,
                m.joint_anchor_child,
                m.joint_rel_rest,
                m.joint_axis_parent,
                m.joint_axis_child,
                self.iterations,
                float(dt),
            ],
            outputs=[state_out.plate_q, state_out.plate_v, state_out.plate_w],
            device=m.device,
        )
