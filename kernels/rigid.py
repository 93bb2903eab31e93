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


@wp.func
def rotate_by_impulse(q: wp.quat, dphi: wp.vec3) -> wp.quat:
    """Apply a small world-frame rotation vector dphi (rad) to q (XPBD correction)."""
    dq = wp.quat(dphi[0], dphi[1], dphi[2], 0.0) * q
    return wp.normalize(q + dq * 0.5)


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
def generalized_inv_mass(q: wp.quat, inv_mass: wp.vec3, inv_inertia_world: wp.mat33, r: wp.vec3, n: wp.vec3) -> float:
    """w = n . M_w^-1 n + (r x n) . I_w^-1 (r x n) for a world lever r and world direction n
    (``inv_inertia_world`` = R I^-1 R^T)."""
    rn = wp.cross(r, n)
    angular = wp.dot(rn, inv_inertia_world @ rn)
    if inv_mass[0] == inv_mass[1] and inv_mass[1] == inv_mass[2]:
        return inv_mass[0] + angular
    nl = wp.quat_rotate_inv(q, n)
    return wp.dot(nl, wp.cw_mul(inv_mass, nl)) + angular
