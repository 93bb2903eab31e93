"""``integrate_plates``: forces on every plate and its predicted pose (XPBD predict step).

Threads ``fish_id, plate_id``. Reads ``state_in`` only and writes ``state_out``, so every
plate sees its neighbours at the start of the substep (no atomics: each plate gathers the
muscle and hinge forces acting on it, which keeps the result bit-identical from run to run).

Order within one substep of length ``dt``:
1. explicit forces: gravity at the centre of mass, buoyancy at the centre of buoyancy,
   spring muscles, hinge elasticity and damping, gyroscopic torque;
2. implicit water drag (:mod:`.hydrodynamics`);
3. position and orientation prediction ``x' = x + dt v'``, ``q' = q + dt/2 [w', 0] q``.
"""

import warp as wp

from .hinges import hinge_torque
from .hydrodynamics import buoyancy_force, implicit_plate_drag
from .muscles import muscle_force
from .rigid import integrate_rotation

wp.set_module_options({"enable_backward": False})

JOINT_FIXED = wp.constant(0)
JOINT_HINGE = wp.constant(1)


@wp.kernel
def integrate_plates(
    # model in
    plate_mass: wp.array(dtype=float),
    plate_inertia: wp.array(dtype=wp.mat33),
    plate_inv_inertia: wp.array(dtype=wp.mat33),
    plate_volume: wp.array(dtype=float),
    plate_cob: wp.array(dtype=wp.vec3),
    plate_friction_area: wp.array(dtype=float),
    plate_muscles: wp.array2d(dtype=int),
    plate_joints: wp.array2d(dtype=int),
    drag_point: wp.array2d(dtype=wp.vec3),
    drag_area: wp.array2d(dtype=float),
    muscle_plate_a: wp.array(dtype=int),
    muscle_plate_b: wp.array(dtype=int),
    muscle_anchor_a: wp.array(dtype=wp.vec3),
    muscle_anchor_b: wp.array(dtype=wp.vec3),
    muscle_stiffness: wp.array(dtype=float),
    muscle_damping: wp.array(dtype=float),
    joint_type: wp.array(dtype=int),
    joint_parent: wp.array(dtype=int),
    joint_child: wp.array(dtype=int),
    joint_rel_rest: wp.array(dtype=wp.quat),
    joint_axis_child: wp.array(dtype=wp.vec3),
    joint_stiffness: wp.array(dtype=float),
    joint_damping: wp.array(dtype=float),
    gravity: wp.vec3,
    water_enabled: int,
    water_density: float,
    water_drag_coefficient: float,
    water_friction_coefficient: float,
    water_current: wp.vec3,
    dt: float,
    # state in
    plate_q_in: wp.array2d(dtype=wp.transform),
    plate_v_in: wp.array2d(dtype=wp.vec3),
    plate_w_in: wp.array2d(dtype=wp.vec3),
    # control in
    muscle_rest_length: wp.array2d(dtype=float),
    # state out
    plate_q_out: wp.array2d(dtype=wp.transform),
    plate_v_out: wp.array2d(dtype=wp.vec3),
    plate_w_out: wp.array2d(dtype=wp.vec3),
):
    fish_id, plate_id = wp.tid()
    X = plate_q_in[fish_id, plate_id]
    x = wp.transform_get_translation(X)
    q = wp.transform_get_rotation(X)
    v = plate_v_in[fish_id, plate_id]
    w = plate_w_in[fish_id, plate_id]
    m = plate_mass[plate_id]

    # 1. explicit forces (world frame; torques about the centre of mass)
    force = gravity * m
    torque = wp.vec3(0.0)
    if water_enabled != 0:
        fb = buoyancy_force(plate_volume[plate_id], water_density, gravity)
        force += fb
        torque += wp.cross(wp.quat_rotate(q, plate_cob[plate_id]), fb)

    for k in range(plate_muscles.shape[1]):
        mu = plate_muscles[plate_id, k]
        if mu >= 0:
            pa_id = muscle_plate_a[mu]
            pb_id = muscle_plate_b[mu]
            Xa = plate_q_in[fish_id, pa_id]
            Xb = plate_q_in[fish_id, pb_id]
            ra = wp.quat_rotate(wp.transform_get_rotation(Xa), muscle_anchor_a[mu])
            rb = wp.quat_rotate(wp.transform_get_rotation(Xb), muscle_anchor_b[mu])
            va = plate_v_in[fish_id, pa_id] + wp.cross(plate_w_in[fish_id, pa_id], ra)
            vb = plate_v_in[fish_id, pb_id] + wp.cross(plate_w_in[fish_id, pb_id], rb)
            fa = muscle_force(
                wp.transform_get_translation(Xa) + ra,
                va,
                wp.transform_get_translation(Xb) + rb,
                vb,
                muscle_rest_length[fish_id, mu],
                muscle_stiffness[mu],
                muscle_damping[mu],
            )
            if pa_id == plate_id:
                force += fa
                torque += wp.cross(ra, fa)
            else:
                force -= fa
                torque -= wp.cross(rb, fa)

    for k in range(plate_joints.shape[1]):
        j = plate_joints[plate_id, k]
        if j >= 0:
            if joint_type[j] == JOINT_HINGE:
                par = joint_parent[j]
                chi = joint_child[j]
                tau = hinge_torque(
                    wp.transform_get_rotation(plate_q_in[fish_id, par]),
                    wp.transform_get_rotation(plate_q_in[fish_id, chi]),
                    plate_w_in[fish_id, par],
                    plate_w_in[fish_id, chi],
                    joint_rel_rest[j],
                    joint_axis_child[j],
                    joint_stiffness[j],
                    joint_damping[j],
                )
                if chi == plate_id:
                    torque += tau
                else:
                    torque -= tau

    # explicit velocity update, angular part in the plate frame (gyroscopic term included)
    inv_m = 1.0 / m
    inv_I = plate_inv_inertia[plate_id]
    v = v + force * (inv_m * dt)
    wl = wp.quat_rotate_inv(q, w)
    tl = wp.quat_rotate_inv(q, torque)
    wl = wl + inv_I @ (tl - wp.cross(wl, plate_inertia[plate_id] @ wl)) * dt

    # 2. implicit water drag in the plate frame, relative to the current
    if water_enabled != 0:
        vl = wp.quat_rotate_inv(q, v - water_current)
        fc = 0.5 * water_density * water_friction_coefficient * plate_friction_area[plate_id]
        pc = 0.5 * water_density * water_drag_coefficient
        vl, wl = implicit_plate_drag(vl, wl, inv_m, inv_I, drag_point, drag_area, plate_id, pc, fc, dt)
        v = wp.quat_rotate(q, vl) + water_current
    w = wp.quat_rotate(q, wl)

    # 3. predicted pose
    plate_q_out[fish_id, plate_id] = wp.transform(x + v * dt, integrate_rotation(q, w, dt))
    plate_v_out[fish_id, plate_id] = v
    plate_w_out[fish_id, plate_id] = w
