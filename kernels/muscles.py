"""Spring muscles: damped linear springs between two plate anchors (``wp.func``)."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def muscle_force(
    pa: wp.vec3, va: wp.vec3, pb: wp.vec3, vb: wp.vec3, rest_length: float, stiffness: float, damping: float
) -> wp.vec3:
    """Force (N, world) on the anchor ``a``; the anchor ``b`` receives its negative.

    ``pa, pb`` anchor positions (m), ``va, vb`` anchor velocities (m/s). Tension
    ``k (L - L0) + c dL/dt`` pulls a toward b when positive.
    """
    d = pb - pa
    length = wp.length(d)
    if length < 1.0e-9:
        return wp.vec3(0.0)
    n = d / length
    tension = stiffness * (length - rest_length) + damping * wp.dot(vb - va, n)
    return n * tension
