"""Forces on the plates of one fish and their predicted poses (the XPBD predict step).

``wp.func``s over one fish's plates, held in fixed-size local arrays (``PLATE_CAPACITY``):

- :func:`accumulate_loads` gathers the explicit forces and torques of a substep from the
  poses and velocities at its start: gravity at the centre of mass, buoyancy at the centre of
  buoyancy, the spring muscles (equal and opposite on their two anchors), hinge elasticity and
  damping (equal and opposite on the two plates);
- :func:`predict_plate` applies them over ``dt`` in the plate frame (the plate's mass and
  inertia plus the water's added mass and inertia; gyroscopic torque included), then the
  implicit water drag (:mod:`.hydrodynamics`), and predicts the pose ``x' = x + dt v'``, ``q' = q + dt/2 [w', 0] q``.

One thread owns the whole fish, so the sums need no atomics and are bit-deterministic.
"""

import warp as wp

from .fish_model import JOINT_HINGE, FishModel
from .hinges import hinge_torque
from .hydrodynamics import buoyancy_force, implicit_plate_drag
from .muscles import muscle_force
from .rigid import integrate_rotation, world_inv_mass_mul

wp.set_module_options({"enable_backward": False})

PLATE_CAPACITY = 16
"""Most plates per fish the fused kernel holds in local arrays (the paper's fish has 12)."""
MUSCLE_CAPACITY = 16
"""Most muscles per fish (the paper's fish has 8)."""

PlateVec = wp.fixedarray(dtype=wp.vec3, shape=(PLATE_CAPACITY,))
PlateQuat = wp.fixedarray(dtype=wp.quat, shape=(PLATE_CAPACITY,))
MuscleScalar = wp.fixedarray(dtype=float, shape=(MUSCLE_CAPACITY,))


@wp.func
def accumulate_loads(
    m: FishModel,
    rest_length: MuscleScalar,
    x: PlateVec,
    q: PlateQuat,
    v: PlateVec,
    w: PlateVec,
    force: PlateVec,
    torque: PlateVec,
):
    """Force (N) and torque about the centre of mass (N m), world frame, on every plate."""
    for i in range(m.plate_mass.shape[0]):
        fi = m.gravity * m.plate_mass[i]
        ti = wp.vec3(0.0)
        if m.water_enabled != 0:
            fb = buoyancy_force(m.plate_volume[i], m.water_density, m.gravity)
            fi += fb
            ti += wp.cross(wp.quat_rotate(q[i], m.plate_cob[i]), fb)
        force[i] = fi
        torque[i] = ti
    for mu in range(m.muscle_plate_a.shape[0]):
        a = m.muscle_plate_a[mu]
        b = m.muscle_plate_b[mu]
        ra = wp.quat_rotate(q[a], m.muscle_anchor_a[mu])
        rb = wp.quat_rotate(q[b], m.muscle_anchor_b[mu])
        fa = muscle_force(
            x[a] + ra,
            v[a] + wp.cross(w[a], ra),
            x[b] + rb,
            v[b] + wp.cross(w[b], rb),
            rest_length[mu],
            m.muscle_stiffness[mu],
            m.muscle_damping[mu],
        )
        force[a] = force[a] + fa
        torque[a] = torque[a] + wp.cross(ra, fa)
        force[b] = force[b] - fa
        torque[b] = torque[b] - wp.cross(rb, fa)
    for j in range(m.joint_type.shape[0]):
        if m.joint_type[j] == JOINT_HINGE:
            par = m.joint_parent[j]
            chi = m.joint_child[j]
            rest_j = m.joint_rel_rest[j]
            tau = hinge_torque(
                q[par], q[chi], w[par], w[chi], rest_j, m.joint_axis_child[j], m.joint_stiffness[j], m.joint_damping[j]
            )
            torque[chi] = torque[chi] + tau
            torque[par] = torque[par] - tau


@wp.func
def predict_plate(
    i: int,
    m: FishModel,
    dt: float,
    force: wp.vec3,
    torque: wp.vec3,
    x: PlateVec,
    q: PlateQuat,
    v: PlateVec,
    w: PlateVec,
):
    """Velocity update of plate ``i`` under ``force`` / ``torque`` and the water, then its
    predicted pose; overwrites ``x, q, v, w`` [i].

    ``m.plate_inv_mass`` / ``m.plate_inertia`` / ``m.plate_inv_inertia`` are the body's (added
    mass included): the added mass is part of the mass matrix the update divides by, which is the
    implicit treatment of the reaction ``-m_a dv_n/dt`` (stable however large ``m_a / m``).
    """
    qi = q[i]
    inv_m = m.plate_inv_mass[i]
    inv_I = m.plate_inv_inertia[i]
    vi = v[i] + world_inv_mass_mul(qi, inv_m * dt, force)
    wl = wp.quat_rotate_inv(qi, w[i])
    tl = wp.quat_rotate_inv(qi, torque)
    wl = wl + inv_I @ (tl - wp.cross(wl, m.plate_inertia[i] @ wl)) * dt
    if m.water_enabled != 0:  # implicit drag in the plate frame, relative to the current
        vl = wp.quat_rotate_inv(qi, vi - m.water_current)
        fc = 0.5 * m.water_density * m.water_friction_coefficient * m.plate_friction_area[i]
        pc = 0.5 * m.water_density * m.water_drag_coefficient
        vl, wl = implicit_plate_drag(vl, wl, inv_m, inv_I, m.drag_point, m.drag_area, i, pc, fc, dt)
        vi = wp.quat_rotate(qi, vl) + m.water_current
    wi = wp.quat_rotate(qi, wl)
    x[i] = x[i] + vi * dt
    q[i] = integrate_rotation(qi, wi, dt)
    v[i] = vi
    w[i] = wi
