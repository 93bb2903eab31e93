"""Elastic hinges: angle about the hinge axis and the spring-damper torque (``wp.func``)."""

import numpy as np
import warp as wp

from .rigid import rotate_axis

wp.set_module_options({"enable_backward": False})


@wp.func
def hinge_angle(q_parent: wp.quat, q_child: wp.quat, angle_sin: wp.vec4, angle_cos: wp.vec4) -> float:
    """Signed rotation (rad) of the child relative to its rest pose, about the hinge axis.

    With ``r`` = q_parent^-1 q_child in the rest pose and ``a`` the hinge axis in the child
    frame, the relative rotation from rest is ``e = r^-1 (q_parent^-1 q_child)``, and the angle
    is ``2 atan2(a . e_v, e_w)``. Both are linear in ``p = q_parent^-1 q_child``: ``a . e_v =
    angle_sin . p`` with ``angle_sin = (r_w a - a x r_v, -a . r_v)`` and ``e_w = angle_cos . p``
    with ``angle_cos = r`` (``FishModel``'s derived rows, :func:`hinge_angle_rows`), one
    quaternion product and two dot products where the product with ``r^-1`` took a second
    product (``benchmarks/flops_cpu.py``). Swing about other axes is ignored (the joint
    constraint removes it).
    """
    p = wp.quat_inverse(q_parent) * q_child
    pv = wp.vec4(p[0], p[1], p[2], p[3])
    return 2.0 * wp.atan2(wp.dot(angle_sin, pv), wp.dot(angle_cos, pv))


@wp.func
def hinge_torque(
    q_parent: wp.quat,
    q_child: wp.quat,
    r_child: wp.mat33,
    w_parent: wp.vec3,
    w_child: wp.vec3,
    angle_sin: wp.vec4,
    angle_cos: wp.vec4,
    axis_child: wp.vec3,
    axis_column: int,
    stiffness: float,
    damping: float,
) -> wp.vec3:
    """Torque (N m, world) on the child (``r_child`` the rotation matrix of ``q_child``;
    ``angle_sin``, ``angle_cos``: :func:`hinge_angle`; ``axis_child`` the hinge axis, child
    frame, ``axis_column`` as in :func:`.rigid.rotate_axis`); the parent receives its negative."""
    axis = rotate_axis(r_child, axis_child, axis_column)
    theta = hinge_angle(q_parent, q_child, angle_sin, angle_cos)
    rate = wp.dot(w_child - w_parent, axis)
    return axis * (-(stiffness * theta + damping * rate))


def hinge_angle_rows(rel_rest: np.ndarray, axis_child: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows ``angle_sin``, ``angle_cos`` [J, 4] of :func:`hinge_angle` (host, float64) from
    ``rel_rest`` [J, 4] (quaternions x, y, z, w: q_parent^-1 q_child at rest) and
    ``axis_child`` [J, 3] (the hinge axes, child frames)."""
    r = np.asarray(rel_rest, dtype=np.float64).reshape(-1, 4)
    a = np.asarray(axis_child, dtype=np.float64).reshape(-1, 3)
    rv, rw = r[:, :3], r[:, 3:]
    angle_sin = np.concatenate([rw * a - np.cross(a, rv), -np.sum(a * rv, axis=1, keepdims=True)], axis=1)
    return angle_sin, r.copy()
