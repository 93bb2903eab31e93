"""Rigid-body kinematics of one plate (pure ``wp.func``s).

Conventions: quaternions are (x, y, z, w); angular velocities are world-frame (rad/s);
``inv_inertia`` is the inverse inertia tensor about the centre of mass in the plate frame
(1/(kg m^2)); ``inv_mass`` the inverse translational mass along the plate axes (1/kg, a vec3:
with added mass a plate is heavier along its normal than along its length).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def integrate_rotation(q: wp.quat, omega: wp.vec3, dt: float) -> wp.quat:
    """q + dt/2 [omega, 0] q, renormalised (world-frame omega, rad/s)."""
    dq = wp.quat(omega[0], omega[1], omega[2], 0.0) * q
    return wp.normalize(q + dq * (0.5 * dt))


TURN_RENORMALISE = wp.constant(1.0e-6)
"""|dphi|^2 (rad^2) above which :func:`turn_by_impulse` renormalises: ``|q|^2`` grows by
``|dphi|^2 / 4`` per turn, so below this the growth is under 2.5e-7, about 2 float32 ulps of 1."""


@wp.func
def turn_by_impulse(q: wp.quat, dphi: wp.vec3) -> wp.quat:
    """Apply a small world-frame rotation vector dphi (rad) to q (an XPBD correction):
    ``q + 1/2 [dphi, 0] q``, renormalised only when ``|dphi|^2 > TURN_RENORMALISE``.

    The joint loop's corrections are far below a degree, so the quaternion drifts off unit
    length by a few ulps over a substep; :func:`.joints.solve_joints` renormalises once,
    after its Newton steps, instead of after each turn (the square root and division of each
    were ~8 % of a CPU substep with the earlier Gauss-Seidel passes, ``benchmarks/NOTES.md``). A large correction
    (a scene that starts far from closed joints) still renormalises at once."""
    dq = wp.quat(dphi[0], dphi[1], dphi[2], 0.0) * q
    qn = q + dq * 0.5
    if wp.dot(dphi, dphi) > TURN_RENORMALISE:
        qn = wp.normalize(qn)
    return qn


@wp.func
def world_inv_inertia(q: wp.quat, inv_inertia: wp.mat33) -> wp.mat33:
    """R I^-1 R^T: the inverse inertia tensor in the world frame."""
    r = wp.quat_to_matrix(q)
    return r @ inv_inertia @ wp.transpose(r)


@wp.func
def world_inv_mass_mul(q: wp.quat, inv_mass: wp.vec3, v: wp.vec3) -> wp.vec3:
    """(R M^-1 R^T) v for a world vector v; ``inv_mass`` the diagonal inverse translational
    mass along the plate axes (1/kg; anisotropic with added mass). An isotropic mass skips the
    rotations, so equal and opposite impulses stay exactly opposite (momentum to the last bit)."""
    if inv_mass[0] == inv_mass[1] and inv_mass[1] == inv_mass[2]:
        return v * inv_mass[0]
    return wp.quat_rotate(q, wp.cw_mul(inv_mass, wp.quat_rotate_inv(q, v)))


@wp.func
def inv_mass_quadratic(q: wp.quat, inv_mass: wp.vec3, d: wp.vec3) -> float:
    """d . (R M^-1 R^T) d (m^2/kg) for a world vector d; ``inv_mass`` as in
    :func:`world_inv_mass_mul` (an isotropic mass skips the rotation)."""
    if inv_mass[0] == inv_mass[1] and inv_mass[1] == inv_mass[2]:
        return inv_mass[0] * wp.dot(d, d)
    dl = wp.quat_rotate_inv(q, d)
    return wp.dot(dl, wp.cw_mul(inv_mass, dl))
