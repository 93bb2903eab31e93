"""Elastic hinges: angle about the hinge axis and the spring-damper torque (``wp.func``)."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def hinge_angle(q_parent: wp.quat, q_child: wp.quat, rel_rest: wp.quat, axis_child: wp.vec3) -> float:
    """Signed rotation (rad) of the child relative to its rest pose, about the hinge axis.

    ``rel_rest`` = q_parent^-1 q_child in the rest pose; ``axis_child`` the hinge axis in the
    child frame. Swing about other axes is ignored (the joint constraint removes it).
    """
    q_err = wp.quat_inverse(rel_rest) * (wp.quat_inverse(q_parent) * q_child)
    s = wp.dot(wp.vec3(q_err[0], q_err[1], q_err[2]), axis_child)
    return 2.0 * wp.atan2(s, q_err[3])


@wp.func
def hinge_torque(
    q_parent: wp.quat,
    q_child: wp.quat,
    r_child: wp.mat33,
    w_parent: wp.vec3,
    w_child: wp.vec3,
    rel_rest: wp.quat,
    axis_child: wp.vec3,
    stiffness: float,
    damping: float,
) -> wp.vec3:
    """Torque (N m, world) on the child (``r_child`` the rotation matrix of ``q_child``); the
    parent receives its negative."""
    axis = r_child @ axis_child
    theta = hinge_angle(q_parent, q_child, rel_rest, axis_child)
    rate = wp.dot(w_child - w_parent, axis)
    return axis * (-(stiffness * theta + damping * rate))
