"""The photosensor ("eye" on the head): distance, bearing and elevation of a light (``wp.func``).

The head is the rigid pair of nose plates (left and right plate 1, joined by the fixed nose
joint). Its heading is the mean of their forward directions (each plate frame's x axis points
tailward), its up axis the mean of their z axes, its left axis ``up x heading``. The eye sits
``eye_offset`` behind the nose along the heading.

Outputs: ``bearing`` (rad, + to the left, in (-pi, pi]) = atan2(d . left, d . heading);
``elevation`` (rad, + up) = atan2(d . up, |horizontal part|); ``distance`` (m); the light is
seen when the angle between ``d`` and the heading is at most ``field_of_view / 2``, with
``intensity`` 1 / (1 + (d / falloff)^2) (1 when ``falloff`` is 0), else intensity 0.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def head_frame(X_left: wp.transform, X_right: wp.transform, half_length: float):
    """(nose point, heading, left, up) of the head from the two nose plates' poses."""
    ql = wp.transform_get_rotation(X_left)
    qr = wp.transform_get_rotation(X_right)
    ax = wp.quat_rotate(ql, wp.vec3(1.0, 0.0, 0.0)) + wp.quat_rotate(qr, wp.vec3(1.0, 0.0, 0.0))
    heading = -wp.normalize(ax)
    up = wp.normalize(wp.quat_rotate(ql, wp.vec3(0.0, 0.0, 1.0)) + wp.quat_rotate(qr, wp.vec3(0.0, 0.0, 1.0)))
    left = wp.normalize(wp.cross(up, heading))
    up = wp.cross(heading, left)
    nose_l = wp.transform_point(X_left, wp.vec3(-half_length, 0.0, 0.0))
    nose_r = wp.transform_point(X_right, wp.vec3(-half_length, 0.0, 0.0))
    return (nose_l + nose_r) * 0.5, heading, left, up


@wp.func
def photosensor(
    eye: wp.vec3, heading: wp.vec3, left: wp.vec3, up: wp.vec3, light: wp.vec3, field_of_view: float, falloff: float
):
    """(intensity, bearing, elevation, distance) of ``light`` seen from ``eye``."""
    d = light - eye
    dist = wp.length(d)
    fwd = wp.dot(d, heading)
    lat = wp.dot(d, left)
    vert = wp.dot(d, up)
    bearing = wp.atan2(lat, fwd)
    elevation = wp.atan2(vert, wp.sqrt(fwd * fwd + lat * lat))
    off_axis = wp.acos(wp.clamp(fwd / wp.max(dist, 1.0e-9), -1.0, 1.0))
    intensity = 0.0
    if off_axis <= 0.5 * field_of_view:
        intensity = 1.0
        if falloff > 0.0:
            r = dist / falloff
            intensity = 1.0 / (1.0 + r * r)
    return intensity, bearing, elevation, dist
