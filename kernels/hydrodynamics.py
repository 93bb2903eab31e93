"""Water forces on one plate: buoyancy, pressure drag and skin friction (``wp.func``).

Plate frame: x along the plate length, y its normal, z its height (hinge axis).

Pressure drag acts against the normal velocity at ``Q`` quadrature points of the plate's
mid-plane, each carrying ``c_q = 1/2 rho C_D S w_q`` (``w_q`` the normalised Gauss weight), so
the force ``-c_q |u_q| u_q`` at point ``r_q`` both resists translation and, through its lever,
rotation about the plate's length and height axes. The normal velocity at a point is
``u_q = j_q . (v_n, omega_x, omega_z)`` with ``j_q = (1, -z_q, x_q)``.

The drag is integrated implicitly (linearised backward Euler, the drag coefficient
``b_q = c_q |u_q|`` frozen at the start of the substep): with ``K = sum_q b_q j_q j_q^T`` and
``A`` the inverse generalised mass in the same three coordinates,

    (I + dt K A) y = dt K x,        x' = x - M^-1 B y,

which never reverses the flow at a point and is stable however large ``dt b / m`` is. For a
plate translating normal to itself this is exact: ``v' = v / (1 + dt k |v|)`` is the closed
form ``v(t) = v0 / (1 + k v0 t)`` sampled at the substeps.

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
def implicit_plate_drag(
    v: wp.vec3,
    w: wp.vec3,
    inv_mass: wp.vec3,
    inv_inertia: wp.mat33,
    drag_point: wp.array2d(dtype=wp.vec3),
    drag_area: wp.array2d(dtype=float),
    plate: int,
    pressure_coeff: float,
    friction_coeff: float,
    dt: float,
):
    """Velocities after one substep of drag.

    ``v`` (m/s) plate velocity relative to the water, ``w`` (rad/s) angular velocity, both in
    the plate frame; ``inv_mass`` (1/kg) and ``inv_inertia`` the plate's inverse mass along its
    axes and inverse inertia, added mass included. ``drag_point`` [P, Q] (m, plate frame) and
    ``drag_area`` [P, Q] (m^2, S w_q): the quadrature.
    ``pressure_coeff`` (kg/m^3) 1/2 rho C_D; ``friction_coeff`` (kg/m) 1/2 rho C_f S_wet.
    Returns (v', w').
    """
    x = wp.vec3(v[1], w[0], w[2])
    # K = sum_q b_q j_q j_q^T with j_q = (1, -z_q, x_q): its six distinct entries
    k00 = wp.float32(0.0)
    k01 = wp.float32(0.0)
    k02 = wp.float32(0.0)
    k11 = wp.float32(0.0)
    k12 = wp.float32(0.0)
    k22 = wp.float32(0.0)
    for q in range(drag_point.shape[1]):
        r = drag_point[plate, q]
        u = x[0] - r[2] * x[1] + r[0] * x[2]
        b = pressure_coeff * drag_area[plate, q] * wp.abs(u)
        bz = b * r[2]
        bx = b * r[0]
        k00 += b
        k01 -= bz
        k02 += bx
        k11 += bz * r[2]
        k12 -= bz * r[0]
        k22 += bx * r[0]
    K = wp.mat33(k00, k01, k02, k01, k11, k12, k02, k12, k22)
    # S = I + K A dt, with A = [[m, 0, 0], [0, I00, I02], [0, I20, I22]] (inverse mass along the
    # normal, inverse inertia about the length and height axes) written out: 29 FLOPs, where
    # the general product with the identity added was 63
    a0 = inv_mass[1] * dt
    i00 = inv_inertia[0, 0] * dt
    i02 = inv_inertia[0, 2] * dt
    i20 = inv_inertia[2, 0] * dt
    i22 = inv_inertia[2, 2] * dt
    S = wp.mat33(
        1.0 + k00 * a0, k01 * i00 + k02 * i20, k01 * i02 + k02 * i22,
        k01 * a0, 1.0 + (k11 * i00 + k12 * i20), k11 * i02 + k12 * i22,
        k02 * a0, k12 * i00 + k22 * i20, 1.0 + (k12 * i02 + k22 * i22),
    )  # fmt: skip
    y = wp.inverse(S) @ (K @ x) * dt
    v_new = v - wp.vec3(0.0, y[0] * inv_mass[1], 0.0)
    # inverse inertia times (y1, 0, y2): its first and last columns
    w_new = w - wp.vec3(
        inv_inertia[0, 0] * y[1] + inv_inertia[0, 2] * y[2],
        inv_inertia[1, 0] * y[1] + inv_inertia[1, 2] * y[2],
        inv_inertia[2, 0] * y[1] + inv_inertia[2, 2] * y[2],
    )
    # skin friction on the tangential (in-plane) velocity of the centre
    ut = wp.vec3(v_new[0], 0.0, v_new[2])
    k = dt * friction_coeff * wp.length(ut)
    shrink_x = 1.0 / (1.0 + k * inv_mass[0])
    shrink_z = 1.0 / (1.0 + k * inv_mass[2])
    v_new = wp.vec3(v_new[0] * shrink_x, v_new[1], v_new[2] * shrink_z)
    return v_new, w_new
