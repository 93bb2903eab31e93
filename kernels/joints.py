"""XPBD joints (Mueller et al. 2020, "Detailed Rigid Body Simulation with Extended Position
Based Dynamics"): positional and angular constraint projection, then the velocity update.

Why XPBD: the fish is one closed loop of 12 plates (two fixed joints, ten hinges). A reduced-
coordinate solver must cut the loop and add loop-closure constraints; XPBD works in maximal
coordinates, where a closed loop is just more constraints, redundant ones included (the ten
parallel hinge axes over-constrain the out-of-plane motion). With many small substeps and one
Gauss-Seidel pass each, the joint error falls as dt^2 while the cost stays linear in the
joint count; compliance is zero (rigid joints); hinge elasticity is an explicit torque
(:mod:`.hinges`).

:func:`project_joints` walks the joints of one fish (Gauss-Seidel) on its thread's local copy
of the plates, so no two threads ever touch the same plate and the result is deterministic.
Two orders (``[solver] joint_order``): ``loop``, joint by joint round the fish's loop, and
``red_black``, the even joints first, then the odd ones. The joints are numbered round the
loop (joint ``j`` and ``j + 1`` share a plate), so on a loop of even length no two even joints
share a plate, nor do two odd ones: each half-pass is a set of independent projections, which
:mod:`.substep_lanes` runs in parallel. Both orders are Gauss-Seidel, with the same
convergence in dt.
"""

import warp as wp

from .fish_model import JOINT_HINGE, JOINT_ORDER_RED_BLACK, FishModel
from .integrate import PLATE_CAPACITY, PlateQuat, PlateVec
from .rigid import inv_mass_quadratic, turn_by_impulse, world_inv_inertia, world_inv_mass_mul

wp.set_module_options({"enable_backward": False})


@wp.func
def angular_correction(dphi: wp.vec3, inv_Ip: wp.mat33, inv_Ic: wp.mat33):
    """The rotations (world rotation vectors, rad) of the parent and the child that remove the
    child's rotation error ``dphi`` (world, rad), ``inv_I*`` the world inverse inertia tensors.

    The XPBD angular impulse is ``p = -theta / (n.I_p^-1 n + n.I_c^-1 n) n`` with
    ``theta = |dphi|``, ``n = dphi / theta``; it turns the child by ``I_c^-1 p`` and the parent by
    ``-I_p^-1 p``. Written in ``dphi`` itself, ``p = s dphi`` with
    ``s = -|dphi|^2 / (dphi.I_p^-1 dphi + dphi.I_c^-1 dphi)``: the same impulse without the
    square root and with one division (the joint loop is a chain of dependent projections)."""
    dd = wp.dot(dphi, dphi)
    if dd < 1.0e-24:
        return wp.vec3(0.0), wp.vec3(0.0)
    Ip = inv_Ip @ dphi
    Ic = inv_Ic @ dphi
    s = -dd / (wp.dot(dphi, Ip) + wp.dot(dphi, Ic))
    return Ip * (-s), Ic * s


@wp.func
def positional_correction(
    d: wp.vec3,
    qp: wp.quat,
    qc: wp.quat,
    rp: wp.vec3,
    rc: wp.vec3,
    inv_mp: wp.vec3,
    inv_mc: wp.vec3,
    inv_Ip: wp.mat33,
    inv_Ic: wp.mat33,
):
    """The positional impulse ``p`` (world, kg m) that closes the anchor gap ``d`` (world, m,
    child's anchor minus parent's; ``rp``, ``rc`` the world levers, ``inv_I*`` the world inverse
    inertia tensors), and the rotations (world rotation vectors, rad) it gives the parent and the
    child: the child moves by ``+p`` and turns by ``I_c^-1 (r_c x p)``, the parent by ``-p`` and
    ``-I_p^-1 (r_p x p)``.

    The XPBD impulse is ``p = -c / w n`` with ``c = |d|``, ``n = d / c`` and ``w`` the sum of the
    two generalized inverse masses along ``n``; written in ``d`` itself, ``p = s d`` with
    ``s = -|d|^2 / (d.M_p^-1 d + (r_p x d).I_p^-1 (r_p x d) + the child's terms)``, the same
    impulse without the square root and with one division. ``I^-1 (r x d)`` serves both the
    inverse mass and the rotation."""
    dd = wp.dot(d, d)
    if dd < 1.0e-24:
        return wp.vec3(0.0), wp.vec3(0.0), wp.vec3(0.0)
    rdp = wp.cross(rp, d)
    rdc = wp.cross(rc, d)
    Irp = inv_Ip @ rdp
    Irc = inv_Ic @ rdc
    w = inv_mass_quadratic(qp, inv_mp, d) + inv_mass_quadratic(qc, inv_mc, d) + wp.dot(rdp, Irp) + wp.dot(rdc, Irc)
    s = -dd / w
    return d * s, Irp * (-s), Irc * s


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
def project_joint(
    m: FishModel,
    j: int,
    inv_dt: float,
    xp: wp.vec3,
    qp: wp.quat,
    xc: wp.vec3,
    qc: wp.quat,
    inv_Ip: wp.mat33,
    inv_Ic: wp.mat33,
):
    """One XPBD projection of joint ``j`` between its parent (pose ``xp, qp``) and child
    (``xc, qc``), ``inv_I*`` their world inverse inertia tensors: the anchors are brought
    together, then the orientations (hinge: axes aligned; fixed: relative rotation at rest).

    Returns the corrected poses ``xp, qp, xc, qc`` and the velocity corrections
    ``dvp, dvc, dwp, dwc`` (m/s, rad/s, world): each correction's displacement / dt."""
    # anchors coincide
    rp = wp.quat_rotate(qp, m.joint_anchor_parent[j])
    rc = wp.quat_rotate(qc, m.joint_anchor_child[j])
    inv_mp = m.plate_inv_mass[m.joint_parent[j]]
    inv_mc = m.plate_inv_mass[m.joint_child[j]]
    p, dphip, dphic = positional_correction((xc + rc) - (xp + rp), qp, qc, rp, rc, inv_mp, inv_mc, inv_Ip, inv_Ic)
    dxc = world_inv_mass_mul(qc, inv_mc, p)
    dxp = -world_inv_mass_mul(qp, inv_mp, p)
    xc = xc + dxc
    xp = xp + dxp
    qc = turn_by_impulse(qc, dphic)
    qp = turn_by_impulse(qp, dphip)
    # orientations
    dphi = rotation_error(qp, qc, m.joint_type[j], m.joint_rel_rest[j], m.joint_axis_parent[j], m.joint_axis_child[j])
    dap, dac = angular_correction(dphi, inv_Ip, inv_Ic)
    qc = turn_by_impulse(qc, dac)
    qp = turn_by_impulse(qp, dap)
    # XPBD velocity update v = (x - x_prev) / dt, accumulated correction by correction
    # (the same in exact arithmetic, but free of the float32 rounding of x / dt)
    return xp, qp, xc, qc, dxp * inv_dt, dxc * inv_dt, (dphip + dap) * inv_dt, (dphic + dac) * inv_dt


@wp.func
def joint_in_order(k: int, n_joints: int, joint_order: int) -> int:
    """The joint projected ``k``-th in a pass: ``k`` itself (``JOINT_ORDER_LOOP``), or, for
    ``JOINT_ORDER_RED_BLACK``, the even joints first (0, 2, 4, ...), then the odd ones."""
    if joint_order == JOINT_ORDER_RED_BLACK:
        half = (n_joints + 1) // 2
        if k < half:
            return 2 * k
        return 2 * (k - half) + 1
    return k


@wp.func
def project_joints(
    m: FishModel,
    iterations: int,
    joint_order: int,
    dt: float,
    x: PlateVec,
    q: PlateQuat,
    v: PlateVec,
    w: PlateVec,
):
    """``iterations`` Gauss-Seidel passes over the joints of one fish, in ``joint_order``
    (:func:`joint_in_order`): predicted poses ``x, q`` in, projected ones out; each correction
    also corrects ``v, w`` by its displacement / dt (the XPBD velocity update).

    The world inverse inertia tensors ``R I^-1 R^T`` are taken at the predicted orientations,
    once per substep, and held through the passes (the corrections turn a plate by far less
    than a degree per substep), which saves 14 of the 18 quaternion rotations of a joint. For
    the same reason the corrections turn the orientations without renormalising them
    (:func:`.rigid.turn_by_impulse`); they are renormalised once, after the passes."""
    inv_dt = 1.0 / dt
    inv_I_world = wp.zeros(shape=PLATE_CAPACITY, dtype=wp.mat33)
    for i in range(m.plate_inv_inertia.shape[0]):
        inv_I_world[i] = world_inv_inertia(q[i], m.plate_inv_inertia[i])
    n_joints = m.joint_type.shape[0]
    for _it in range(iterations):
        for k in range(n_joints):
            j = joint_in_order(k, n_joints, joint_order)
            par = m.joint_parent[j]
            chi = m.joint_child[j]
            xp, qp, xc, qc, dvp, dvc, dwp, dwc = project_joint(
                m, j, inv_dt, x[par], q[par], x[chi], q[chi], inv_I_world[par], inv_I_world[chi]
            )
            x[par] = xp
            q[par] = qp
            x[chi] = xc
            q[chi] = qc
            v[par] = v[par] + dvp
            v[chi] = v[chi] + dvc
            w[par] = w[par] + dwp
            w[chi] = w[chi] + dwc
    for i in range(m.plate_inv_inertia.shape[0]):  # renormalise (see above)
        q[i] = wp.normalize(q[i])
