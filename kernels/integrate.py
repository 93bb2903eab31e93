"""Forces on the plates of one fish and their predicted poses (the substep's predict step, before the joint solve).

``wp.func``s over one fish's plates, held in fixed-size local arrays (``PLATE_CAPACITY``,
:mod:`.capacity`):

- :func:`accumulate_loads` gathers the explicit forces and torques of a substep from the
  poses and velocities at its start: gravity at the centre of mass, buoyancy at the centre of
  buoyancy, the spring muscles (equal and opposite on their two anchors), hinge elasticity and
  damping (equal and opposite on the two plates);
- :func:`predict_plate` applies them to one plate over ``dt`` in the plate frame (the plate's mass and
  inertia plus the water's added mass and inertia; gyroscopic torque included), then the
  implicit water drag (:mod:`.hydrodynamics`), and predicts the pose ``x' = x + dt v'``, ``q' = q + dt/2 [w', 0] q``.

One thread owns the whole fish, so the sums need no atomics and are bit-deterministic.
"""

import warp as wp

from .fish_model import JOINT_HINGE, FishModel
from .hinges import hinge_torque
from .hydrodynamics import buoyancy_force, implicit_plate_drag
from .muscles import muscle_force
from .rigid import inertia_mul, integrate_rotation, world_inv_mass_mul

wp.set_module_options({"enable_backward": False})


# Parameter types of the ``wp.func``s that take one fish's local arrays. The kernel allocates
# them as fixed-size local arrays (``wp.zeros(shape=PLATE_CAPACITY, ...)``); a function taking
# them as plain arrays receives a view of the caller's storage (by reference), where a
# ``wp.fixedarray`` parameter would be a by-value copy of the whole storage at every call.
PlateVec = wp.array(dtype=wp.vec3)
PlateQuat = wp.array(dtype=wp.quat)
PlateMat = wp.array(dtype=wp.mat33)
MuscleScalar = wp.array(dtype=float)


@wp.func
def plate_weight(m: FishModel, i: int, ri: wp.mat33):
    """Gravity and buoyancy on plate ``i`` at orientation ``ri`` (its rotation matrix): force
    (N) and torque about the centre of mass (N m), world frame."""
    fi = m.gravity * m.plate_mass[i]
    ti = wp.vec3(0.0)
    if m.water_enabled != 0:
        fb = buoyancy_force(m.plate_volume[i], m.water_density, m.gravity)
        fi += fb
        cob = m.plate_cob[i]
        if cob[0] != 0.0 or cob[1] != 0.0 or cob[2] != 0.0:  # at the centre of mass (uniform plates): no torque
            ti += wp.cross(ri @ cob, fb)
    return fi, ti


@wp.func
def muscle_load(
    m: FishModel,
    mu: int,
    rest_length: float,
    xa: wp.vec3,
    ra_mat: wp.mat33,
    va: wp.vec3,
    wa: wp.vec3,
    xb: wp.vec3,
    rb_mat: wp.mat33,
    vb: wp.vec3,
    wb: wp.vec3,
):
    """Muscle ``mu`` between its plates ``a`` and ``b`` (positions, rotation matrices and
    velocities given): the force ``fa`` (N, world) on its anchor on ``a`` (``b``'s is ``-fa``)
    and the two world levers ``ra``, ``rb`` (m) from the plates' centres of mass to the
    anchors."""
    ra = ra_mat @ m.muscle_anchor_a[mu]
    rb = rb_mat @ m.muscle_anchor_b[mu]
    fa = muscle_force(
        xa + ra,
        va + wp.cross(wa, ra),
        xb + rb,
        vb + wp.cross(wb, rb),
        rest_length,
        m.muscle_stiffness[mu],
        m.muscle_damping[mu],
    )
    return fa, ra, rb


@wp.func
def accumulate_loads(
    m: FishModel,
    rest_length: MuscleScalar,
    x: PlateVec,
    q: PlateQuat,
    rot: PlateMat,
    v: PlateVec,
    w: PlateVec,
    force: PlateVec,
    torque: PlateVec,
):
    """Force (N) and torque about the centre of mass (N m), world frame, on every plate, at the
    poses ``x``, ``q`` (``rot``: the rotation matrices of ``q``, :func:`.rigid.rotation_matrix`).

    Each plate's sum runs in a fixed order (its weight, then the muscles, then the hinges, each
    in index order)."""
    for i in range(m.plate_mass.shape[0]):
        fi, ti = plate_weight(m, i, rot[i])
        force[i] = fi
        torque[i] = ti
    for mu in range(m.muscle_plate_a.shape[0]):
        a = m.muscle_plate_a[mu]
        b = m.muscle_plate_b[mu]
        fa, ra, rb = muscle_load(m, mu, rest_length[mu], x[a], rot[a], v[a], w[a], x[b], rot[b], v[b], w[b])
        force[a] = force[a] + fa
        torque[a] = torque[a] + wp.cross(ra, fa)
        force[b] = force[b] - fa
        torque[b] = torque[b] - wp.cross(rb, fa)
    for j in range(m.joint_type.shape[0]):
        if m.joint_type[j] == JOINT_HINGE:
            par = m.joint_parent[j]
            chi = m.joint_child[j]
            tau = hinge_torque(
                q[par],
                q[chi],
                rot[chi],
                w[par],
                w[chi],
                m.joint_angle_sin[j],
                m.joint_angle_cos[j],
                m.joint_axis_child[j],
                m.joint_axis_column[j],
                m.joint_stiffness[j],
                m.joint_damping[j],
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
    xi: wp.vec3,
    qi: wp.quat,
    r: wp.mat33,
    vi: wp.vec3,
    wi: wp.vec3,
):
    """Velocity update of plate ``i`` (pose ``xi, qi``, ``r`` the rotation matrix of ``qi``,
    velocities ``vi, wi``) under ``force`` / ``torque`` and the water, then its predicted pose;
    returns the new ``x, q, v, w``.

    ``m.plate_inv_mass`` / ``m.plate_inertia`` / ``m.plate_inv_inertia`` are the body's (added
    mass included): the added mass is part of the mass matrix the update divides by, which is the
    implicit treatment of the reaction ``-m_a dv_n/dt`` (stable however large ``m_a / m``).
    """
    inv_m = m.plate_inv_mass[i]
    rt = wp.transpose(r)
    vn = vi + world_inv_mass_mul(r, inv_m * dt, force)
    wl = rt @ wi
    tl = rt @ torque
    pa = m.plate_principal[i]
    wl = wl + inertia_mul(m.plate_inv_inertia[i], pa, tl - wp.cross(wl, inertia_mul(m.plate_inertia[i], pa, wl))) * dt
    if m.water_enabled != 0:  # implicit drag in the plate frame, relative to the current
        vl = rt @ (vn - m.water_current)
        vl, wl = implicit_plate_drag(
            vl,
            wl,
            m.drag_length,
            m.drag_height,
            m.drag_coefficient,
            m.drag_mass[i],
            m.drag_spin[i],
            m.friction_coefficient[i],
            inv_m,
            i,
            dt,
        )
        vn = r @ vl + m.water_current
    wn = r @ wl
    return xi + vn * dt, integrate_rotation(qi, wn, dt), vn, wn
