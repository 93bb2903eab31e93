"""Rigid-body kinematics of one plate (pure ``wp.func``s).

Conventions: quaternions are (x, y, z, w); angular velocities are world-frame (rad/s);
``inv_inertia`` is the inverse inertia tensor about the centre of mass in the plate frame
(1/(kg m^2)); ``inv_mass`` the inverse translational mass along the plate axes (1/kg, a vec3:
with added mass a plate is heavier along its normal than along its length).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def vector_times_quat(u: wp.vec3, q: wp.quat) -> wp.quat:
    """The quaternion product ``[u, 0] q`` of a pure vector ``u`` and ``q``: ``(q_w u + u x
    q_v, -u . q_v)``, 20 FLOPs where the general product with the literal 0 costs 28 (a product
    with a literal 0 is not folded away; ``benchmarks/flops_cpu.py``)."""
    qv = wp.vec3(q[0], q[1], q[2])
    r = u * q[3] + wp.cross(u, qv)
    return wp.quat(r[0], r[1], r[2], -wp.dot(u, qv))


@wp.func
def integrate_rotation(q: wp.quat, omega: wp.vec3, dt: float) -> wp.quat:
    """q + dt/2 [omega, 0] q, renormalised (world-frame omega, rad/s)."""
    return wp.normalize(q + vector_times_quat(omega, q) * (0.5 * dt))


TURN_RENORMALISE = wp.constant(1.0e-6)
"""|dphi|^2 (rad^2) above which :func:`turn_by_impulse` renormalises: ``|q|^2`` grows by
``|dphi|^2 / 4`` per turn, so below this the growth is under 2.5e-7, about 2 float32 ulps of 1."""


@wp.func
def turn_by_impulse(q: wp.quat, dphi: wp.vec3) -> wp.quat:
    """Apply a small world-frame rotation vector dphi (rad) to q (a joint correction):
    ``q + 1/2 [dphi, 0] q``, renormalised only when ``|dphi|^2 > TURN_RENORMALISE``.

    The joint loop's corrections are far below a degree, so the quaternion drifts off unit
    length by a few ulps over a substep; :func:`.joints.solve_joints` renormalises once,
    after its Newton steps, instead of after each turn (the square root and division of each
    were ~8 % of a CPU substep with the earlier Gauss-Seidel passes, ``benchmarks/NOTES.md``). A large correction
    (a scene that starts far from closed joints) still renormalises at once."""
    qn = q + vector_times_quat(dphi, q) * 0.5
    if wp.dot(dphi, dphi) > TURN_RENORMALISE:
        qn = wp.normalize(qn)
    return qn


@wp.func
def rotation_matrix(q: wp.quat) -> wp.mat33:
    """The rotation matrix of a quaternion, 31 FLOPs and a division: ``wp.quat_to_matrix``
    rotates the three unit vectors (~100 FLOPs, since a product with a literal 0 or 1 is not
    folded away), and one ``wp.quat_rotate`` costs ~33, so two or more rotations by the same
    ``q`` are cheaper as this matrix and its products (15 each; ``benchmarks/flops_cpu.py``).

    Scaled by ``2 / |q|^2``, so that it is a rotation whatever ``q``'s length. A renormalised
    float32 quaternion is still a few ulps off unit length, and the unit-quaternion formula
    (``1 - 2 (y^2 + z^2)``, ...) then gives ``R R^T`` off the identity by as much: taking the
    plates' angular velocities into their frames and back with it every substep added a bias
    that grew with the number of substeps (+0.14 % swimming speed at dt 0.125 ms; ``NOTES.md``)."""
    s = 2.0 / wp.dot(q, q)
    x2 = q[0] * s
    y2 = q[1] * s
    z2 = q[2] * s
    xx = q[0] * x2
    yy = q[1] * y2
    zz = q[2] * z2
    xy = q[0] * y2
    xz = q[0] * z2
    yz = q[1] * z2
    wx = q[3] * x2
    wy = q[3] * y2
    wz = q[3] * z2
    return wp.mat33(
        1.0 - (yy + zz), xy - wz, xz + wy,
        xy + wz, 1.0 - (xx + zz), yz - wx,
        xz - wy, yz + wx, 1.0 - (xx + yy),
    )  # fmt: skip


@wp.func
def inertia_mul(inertia: wp.mat33, principal: int, v: wp.vec3) -> wp.vec3:
    """``inertia @ v`` for a plate-frame inertia or inverse inertia; ``principal`` = 1 when
    every off-diagonal entry of it is zero (the plate's axes are principal, as for every box
    plate: ``FishModel.plate_principal``): three products in place of the general product's 15
    FLOPs, the same bits (a product with an exact zero adds nothing)."""
    if principal != 0:
        return wp.vec3(inertia[0, 0] * v[0], inertia[1, 1] * v[1], inertia[2, 2] * v[2])
    return inertia @ v


@wp.func
def rotate_axis(r: wp.mat33, axis: wp.vec3, column: int) -> wp.vec3:
    """``r @ axis`` for a plate-frame axis; ``column`` = 0, 1 or 2 when ``axis`` is that unit
    vector of the plate frame (every hinge axis of the paper's fish is its plates' z:
    ``FishModel.plate_axis_column``, ``joint_axis_column``), -1 for any other: the matrix's
    column, the same bits as the product's 15 FLOPs. Each column is read at a constant index
    (a run-time index would make CUDA store the matrix to local memory to read it back)."""
    if column == 0:
        return wp.vec3(r[0, 0], r[1, 0], r[2, 0])
    if column == 1:
        return wp.vec3(r[0, 1], r[1, 1], r[2, 1])
    if column == 2:
        return wp.vec3(r[0, 2], r[1, 2], r[2, 2])
    return r @ axis


@wp.func
def world_inv_mass_mul(r: wp.mat33, inv_mass: wp.vec3, v: wp.vec3) -> wp.vec3:
    """(R M^-1 R^T) v for a world vector v, ``r`` the plate's rotation matrix
    (:func:`rotation_matrix`); ``inv_mass`` the diagonal inverse translational mass along the
    plate axes (1/kg; anisotropic with added mass). An isotropic mass skips the rotations, so
    equal and opposite impulses stay exactly opposite (momentum to the last bit)."""
    if inv_mass[0] == inv_mass[1] and inv_mass[1] == inv_mass[2]:
        return v * inv_mass[0]
    return r @ wp.cw_mul(inv_mass, wp.transpose(r) @ v)
