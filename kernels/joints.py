"""XPBD joints (Mueller et al. 2020, "Detailed Rigid Body Simulation with Extended Position
Based Dynamics"): positional and angular constraint projection, then the velocity update.

Why XPBD: the fish is one closed loop of 12 plates (two fixed joints, ten hinges). A reduced-
coordinate solver must cut the loop and add loop-closure constraints; XPBD works in maximal
coordinates, where a closed loop is just more constraints, redundant ones included (the ten
parallel hinge axes over-constrain the out-of-plane motion). With many small substeps and one
Gauss-Seidel pass each, the joint error falls as dt^2 while the cost stays linear in the
joint count; compliance is zero (rigid joints); hinge elasticity is an explicit torque
(:mod:`.hinges`).

:func:`project_joints` walks the joints of one fish in order (Gauss-Seidel round the loop) on
its thread's local copy of the plates, so no two threads ever touch the same plate and the
result is deterministic.
"""

import warp as wp

from .fish_model import JOINT_HINGE, FishModel
from .integrate import PLATE_CAPACITY, PlateQuat, PlateVec
from .rigid import generalized_inv_mass, rotate_by_impulse, world_inv_inertia, world_inv_mass_mul

wp.set_module_options({"enable_backward": False})


@wp.func
def angular_impulse(dphi: wp.vec3, inv_Ip: wp.mat33, inv_Ic: wp.mat33) -> wp.vec3:
    """Angular impulse-like correction (world) that removes the child's rotation error ``dphi``
    (world, rad); the child turns by ``I_c^-1 p``, the parent by ``-I_p^-1 p`` (world inverse
    inertia tensors)."""
    theta = wp.length(dphi)
    if theta < 1.0e-12:
        return wp.vec3(0.0)
    n = dphi / theta
    wp_ = wp.dot(n, inv_Ip @ n)
    wc = wp.dot(n, inv_Ic @ n)
    return n * (-theta / (wp_ + wc))


@wp.func
def positional_impulse(
    xp: wp.vec3,
    qp: wp.quat,
    xc: wp.vec3,
    qc: wp.quat,
    rp: wp.vec3,
    rc: wp.vec3,
    inv_mp: wp.vec3,
    inv_mc: wp.vec3,
    inv_Ip: wp.mat33,
    inv_Ic: wp.mat33,
) -> wp.vec3:
    """Positional correction (world, kg m) that brings the anchor ``xc + rc`` onto ``xp + rp``
    (``rp``, ``rc`` world levers, ``inv_I*`` world inverse inertia tensors); the child moves by
    ``+p``, the parent by ``-p``."""
    d = (xc + rc) - (xp + rp)
    c = wp.length(d)
    if c < 1.0e-12:
        return wp.vec3(0.0)
    n = d / c
    wsum = generalized_inv_mass(qp, inv_mp, inv_Ip, rp, n) + generalized_inv_mass(qc, inv_mc, inv_Ic, rc, n)
    return n * (-c / wsum)


@wp.func
def rotation_error(qp: wp.quat, qc: wp.quat, joint_type: int, rel_rest: wp.quat, axis_p: wp.vec3, axis_c: wp.vec3):
    """World rotation vector (rad) by which the child is off its constrained orientation."""
    if joint_type == JOINT_HINGE:
        return wp.cross(wp.quat_rotate(qp, axis_p), wp.quat_rotate(qc, axis_c))
    qe = qc * wp.quat_inverse(qp * rel_rest)
    dphi = wp.vec3(qe[0], qe[1], qe[2]) * 2.0
    if qe[3] < 0.0:
        dphi = -dphi
    return dphi


@wp.func
def project_joints(
    m: FishModel,
    iterations: int,
    dt: float,
    x: PlateVec,
    q: PlateQuat,
    v: PlateVec,
    w: PlateVec,
):
    """``iterations`` Gauss-Seidel passes over the joints of one fish: predicted poses
    ``x, q`` in, projected ones out; each correction also corrects ``v, w`` by its
    displacement / dt (the XPBD velocity update).

    The world inverse inertia tensors ``R I^-1 R^T`` are taken at the predicted orientations,
    once per substep, and held through the passes (the corrections turn a plate by far less
    than a degree per substep), which saves 14 of the 18 quaternion rotations of a joint."""
    inv_dt = 1.0 / dt
    inv_I_world = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.mat33)
    for i in range(m.plate_inv_inertia.shape[0]):
        inv_I_world[i] = world_inv_inertia(q[i], m.plate_inv_inertia[i])
    for _it in range(iterations):
        for j in range(m.joint_type.shape[0]):
            par = m.joint_parent[j]
            chi = m.joint_child[j]
            xp = x[par]
            qp = q[par]
            xc = x[chi]
            qc = q[chi]
            inv_mp = m.plate_inv_mass[par]
            inv_mc = m.plate_inv_mass[chi]
            inv_Ip = inv_I_world[par]
            inv_Ic = inv_I_world[chi]

            # anchors coincide
            rp = wp.quat_rotate(qp, m.joint_anchor_parent[j])
            rc = wp.quat_rotate(qc, m.joint_anchor_child[j])
            p = positional_impulse(xp, qp, xc, qc, rp, rc, inv_mp, inv_mc, inv_Ip, inv_Ic)
            dxc = world_inv_mass_mul(qc, inv_mc, p)
            dxp = -world_inv_mass_mul(qp, inv_mp, p)
            dphic = inv_Ic @ wp.cross(rc, p)
            dphip = -(inv_Ip @ wp.cross(rp, p))
            xc = xc + dxc
            xp = xp + dxp
            qc = rotate_by_impulse(qc, dphic)
            qp = rotate_by_impulse(qp, dphip)
            # orientations (hinge: axes aligned; fixed: relative rotation at rest)
            dphi = rotation_error(
                qp, qc, m.joint_type[j], m.joint_rel_rest[j], m.joint_axis_parent[j], m.joint_axis_child[j]
            )
            pa = angular_impulse(dphi, inv_Ip, inv_Ic)
            dac = inv_Ic @ pa
            dap = -(inv_Ip @ pa)
            qc = rotate_by_impulse(qc, dac)
            qp = rotate_by_impulse(qp, dap)

            # XPBD velocity update v = (x - x_prev) / dt, accumulated correction by correction
            # (the same in exact arithmetic, but free of the float32 rounding of x / dt)
            x[par] = xp
            q[par] = qp
            x[chi] = xc
            q[chi] = qc
            v[par] = v[par] + dxp * inv_dt
            v[chi] = v[chi] + dxc * inv_dt
            w[par] = w[par] + (dphip + dap) * inv_dt
            w[chi] = w[chi] + (dphic + dac) * inv_dt
