"""Water forces on one plate: buoyancy, pressure drag and skin friction (``wp.func``).

Plate frame: x along the plate length, y its normal, z its height (hinge axis).

Pressure drag acts against the normal velocity at the points ``r_ab = (x_a, 0, z_b)`` of a
tensor Gauss-Legendre rule over the plate's mid-plane (``x_a`` along the length, ``z_b`` along
the height), each carrying ``c_ab = 1/2 rho C_D S w_a w_b`` (``w`` the normalised Gauss
weights), so the force ``-c_ab |u_ab| u_ab`` at ``r_ab`` both resists translation and, through
its lever, rotation about the plate's length and height axes. The normal velocity at a point is
``u = j . x`` with ``x = (v_n, omega_x, omega_z)`` and ``j = (1, -z_b, x_a)``.

The drag is integrated implicitly (linearised backward Euler, the drag coefficient
``b = c |u|`` frozen at the start of the substep): with ``K = sum b j j^T`` and ``M`` the
plate's generalised mass in the same three coordinates (the inverse of its inverse mass there,
added mass included), the velocity after the substep solves

    (M + dt K) x' = M x,

the momentum balance ``M (x' - x) = -dt K x'``. It never reverses the flow at a point and is
stable however large ``dt b / m`` is. For a plate translating normal to itself it is exact:
``v' = v / (1 + dt k |v|)`` is the closed form ``v(t) = v0 / (1 + k v0 t)`` sampled at the
substeps. (The same ``x'`` as ``x - A y`` with ``(I + dt K A) y = dt K x``, ``A = M^-1``: the
momentum form is one symmetric 3 x 3 solve where that one took a general inverse and two
products, ``benchmarks/NOTES.md``.)

Skin friction ``-1/2 rho C_f S_wet |u_t| u_t`` (``S_wet`` both faces) acts on the tangential
velocity of the plate centre, implicitly in the same way.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def buoyancy_force(volume: float, density: float, gravity: wp.vec3) -> wp.vec3:
    """Archimedes: -rho V g (N, world), applied at the centre of buoyancy."""
    return gravity * (-density * volume)


@wp.func
def drag_matrix(
    x: wp.vec3,
    drag_length: wp.array2d(dtype=float),
    drag_height: wp.array2d(dtype=float),
    drag_coefficient: wp.array3d(dtype=float),
    plate: int,
):
    """The six distinct entries ``(k00, k01, k02, k11, k12, k22)`` of ``K = sum_ab b_ab j j^T``
    (kg/s, kg m/s, kg m^2/s) at the generalised normal velocity ``x`` (m/s, rad/s), ``b_ab =
    c_ab |u_ab|``; ``drag_length`` [P, L] (m, ``x_a``), ``drag_height`` [P, H] (m, ``z_b``),
    ``drag_coefficient`` [P, L, H] (kg/m, ``c_ab``). Summed along each length position first,
    so that ``x_a``'s products are taken once per position, not once per point (8 FLOPs a point
    and 11 a position where the sum over points took 16 a point)."""
    k00 = wp.float32(0.0)
    k01 = wp.float32(0.0)
    k02 = wp.float32(0.0)
    k11 = wp.float32(0.0)
    k12 = wp.float32(0.0)
    k22 = wp.float32(0.0)
    for a in range(drag_length.shape[1]):
        xa = drag_length[plate, a]
        t = x[0] + xa * x[2]
        s0 = wp.float32(0.0)  # sum_b b, sum_b b z_b, sum_b b z_b^2 at this length position
        s1 = wp.float32(0.0)
        s2 = wp.float32(0.0)
        for h in range(drag_height.shape[1]):
            zb = drag_height[plate, h]
            b = drag_coefficient[plate, a, h] * wp.abs(t - zb * x[1])
            bz = b * zb
            s0 += b
            s1 += bz
            s2 += bz * zb
        xs0 = xa * s0
        k00 += s0
        k01 -= s1
        k02 += xs0
        k11 += s2
        k12 -= xa * s1
        k22 += xa * xs0
    return k00, k01, k02, k11, k12, k22


@wp.func
def implicit_plate_drag(
    v: wp.vec3,
    w: wp.vec3,
    drag_length: wp.array2d(dtype=float),
    drag_height: wp.array2d(dtype=float),
    drag_coefficient: wp.array3d(dtype=float),
    drag_mass: wp.vec4,
    drag_spin: wp.vec2,
    friction_coefficient: float,
    inv_mass: wp.vec3,
    plate: int,
    dt: float,
):
    """Velocities after one substep of drag.

    ``v`` (m/s) plate velocity relative to the water, ``w`` (rad/s) angular velocity, both in
    the plate frame. The quadrature: ``drag_length``, ``drag_height``, ``drag_coefficient``
    (:func:`drag_matrix`). ``drag_mass`` ``(m_n, M11, M12, M22)``: the generalised mass in
    ``(v_n, omega_x, omega_z)``, ``[[m_n, 0, 0], [0, M11, M12], [0, M12, M22]]`` (kg; kg m^2),
    the inverse of the inverse mass along the normal and the inverse inertia's block about the
    length and height axes, added mass included; ``drag_spin`` ``(g1, g2)``: ``omega_y``'s
    change per unit change of ``omega_x``, ``omega_z`` under the drag (the inverse inertia's
    couplings of y to x and z times ``M``'s block: zero for a plate whose axes are principal). ``friction_coefficient``
    (kg/m) ``1/2 rho C_f S_wet``; ``inv_mass`` (1/kg) the inverse mass along the plate axes.
    Returns (v', w')."""
    xdt = wp.vec3(v[1], w[0], w[2]) * dt
    # dt K, from the velocities times dt
    k00, k01, k02, k11, k12, k22 = drag_matrix(xdt, drag_length, drag_height, drag_coefficient, plate)
    mn = drag_mass[0]
    m11 = drag_mass[1]
    m12 = drag_mass[2]
    m22 = drag_mass[3]
    # (M + dt K) x' = M x by its cofactors
    h00 = mn + k00
    h11 = m11 + k11
    h12 = m12 + k12
    h22 = m22 + k22
    c00 = h11 * h22 - h12 * h12
    c01 = k02 * h12 - k01 * h22
    c02 = k01 * h12 - k02 * h11
    c11 = h00 * h22 - k02 * k02
    c12 = k01 * k02 - h00 * h12
    c22 = h00 * h11 - k01 * k01
    r = 1.0 / (h00 * c00 + k01 * c01 + k02 * c02)
    p0 = mn * v[1]
    p1 = m11 * w[0] + m12 * w[2]
    p2 = m12 * w[0] + m22 * w[2]
    vn = (c00 * p0 + c01 * p1 + c02 * p2) * r
    wx = (c01 * p0 + c11 * p1 + c12 * p2) * r
    wz = (c02 * p0 + c12 * p1 + c22 * p2) * r
    # omega_y follows the momentum change about x and z through the inverse inertia's couplings
    wy = w[1] - (drag_spin[0] * (w[0] - wx) + drag_spin[1] * (w[2] - wz))
    # skin friction on the tangential (in-plane) velocity of the centre
    k = dt * friction_coefficient * wp.sqrt(v[0] * v[0] + v[2] * v[2])
    shrink_x = 1.0 / (1.0 + k * inv_mass[0])
    shrink_z = 1.0 / (1.0 + k * inv_mass[2])
    return wp.vec3(v[0] * shrink_x, vn, v[2] * shrink_z), wp.vec3(wx, wy, wz)
