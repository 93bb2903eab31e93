"""``FishModel``: the device view of a :class:`warpfish.Model` that the kernels read, one
``wp.struct`` (as MuJoCo Warp passes its ``Model``), shared by every fish of the batch.

Fields, SI units, shapes per the model (``P`` plates, ``Q`` drag points, ``M`` muscles, ``J``
joints); every field is the :class:`warpfish.Model` attribute of the same name (the ``loop_*`` and
``plate_axis`` fields: those of ``Model.joint_loop``, :mod:`warpfish.joint_loop`), except that
``plate_inv_mass`` / ``plate_inertia`` / ``plate_inv_inertia`` are the body's (the plate plus
the water's added mass and inertia: ``Model.plate_body_*``), while ``plate_mass`` is the
plate's own (it feels gravity), and except the fields marked *derived*, which
:attr:`warpfish.Model.kernel_model` computes once from the model's (in float64, stored as
float32) so that no substep recomputes them:

- ``plate_principal`` [P]: 1 where the body's inertia and inverse inertia have no
  off-diagonal entry (the plate's axes are principal), 0 elsewhere
  (:func:`.rigid.inertia_mul`);
- ``drag_coefficient`` [P, L, H] (kg/m): ``1/2 rho C_D`` times ``drag_area``, the pressure
  drag's ``c_ab`` (:mod:`.hydrodynamics`);
- ``drag_mass`` [P] ``(m_n, M11, M12, M22)`` (kg; kg m^2): the body's generalised mass in the
  normal velocity and the angular velocities about the length and height axes, the inverse of
  its inverse mass there; ``drag_spin`` [P]: the angular velocity about the normal's response
  to those two (:func:`.hydrodynamics.implicit_plate_drag`);
- ``friction_coefficient`` [P] (kg/m): ``1/2 rho C_f`` times ``plate_friction_area``;
- ``joint_axis_column`` [J] / ``plate_axis_column`` [P]: which unit vector of the plate frame
  ``joint_axis_child`` / ``plate_axis`` is (0, 1, 2), -1 if none (:func:`.rigid.rotate_axis`);
- ``joint_angle_sin`` / ``joint_angle_cos`` [J]: the two rows that take the hinge angle's
  half-angle sine and cosine from ``q_parent^-1 q_child`` (:func:`.hinges.hinge_angle`).
"""

import warp as wp

from .enums import JointType

wp.set_module_options({"enable_backward": False})

# Module-level names of :class:`.enums.JointType` members, for the kernels that import them
# from here (a bare ``IntEnum`` member bound to a module name is not an ``int`` constant to
# Warp; ``JointType.HINGE`` spelled in a kernel is).
JOINT_FIXED = wp.constant(int(JointType.FIXED))
JOINT_HINGE = wp.constant(int(JointType.HINGE))


@wp.struct
class FishModel:
    plate_mass: wp.array(dtype=float)  # [P] kg
    plate_inv_mass: wp.array(dtype=wp.vec3)  # [P] 1/kg along the plate axes
    plate_inertia: wp.array(dtype=wp.mat33)  # [P] kg m^2, plate frame
    plate_inv_inertia: wp.array(dtype=wp.mat33)  # [P]
    plate_principal: wp.array(dtype=int)  # [P] derived
    plate_volume: wp.array(dtype=float)  # [P] m^3
    plate_cob: wp.array(dtype=wp.vec3)  # [P] m, plate frame
    drag_length: wp.array2d(dtype=float)  # [P, L] m, plate frame x of the drag points
    drag_height: wp.array2d(dtype=float)  # [P, H] m, plate frame z of the drag points
    drag_coefficient: wp.array3d(dtype=float)  # [P, L, H] kg/m, derived
    drag_mass: wp.array(dtype=wp.vec4)  # [P] kg, kg m^2, derived
    drag_spin: wp.array(dtype=wp.vec2)  # [P] derived
    friction_coefficient: wp.array(dtype=float)  # [P] kg/m, derived
    muscle_plate_a: wp.array(dtype=int)  # [M]
    muscle_plate_b: wp.array(dtype=int)  # [M]
    muscle_anchor_a: wp.array(dtype=wp.vec3)  # [M] m, plate frame
    muscle_anchor_b: wp.array(dtype=wp.vec3)  # [M]
    muscle_stiffness: wp.array(dtype=float)  # [M] N/m
    muscle_damping: wp.array(dtype=float)  # [M] N s/m
    muscle_pair: wp.array(dtype=int)  # [M]
    muscle_sign: wp.array(dtype=float)  # [M] +1 a-b, -1 c-d
    muscle_natural_length: wp.array(dtype=float)  # [M] m
    joint_type: wp.array(dtype=int)  # [J] JointType
    joint_parent: wp.array(dtype=int)  # [J]
    joint_child: wp.array(dtype=int)  # [J]
    joint_anchor_parent: wp.array(dtype=wp.vec3)  # [J] m, parent frame
    joint_anchor_child: wp.array(dtype=wp.vec3)  # [J] m, child frame
    joint_angle_sin: wp.array(dtype=wp.vec4)  # [J] derived
    joint_angle_cos: wp.array(dtype=wp.vec4)  # [J] derived
    joint_axis_parent: wp.array(dtype=wp.vec3)  # [J]
    joint_axis_child: wp.array(dtype=wp.vec3)  # [J]
    joint_axis_column: wp.array(dtype=int)  # [J] derived
    joint_stiffness: wp.array(dtype=float)  # [J] N m/rad
    joint_damping: wp.array(dtype=float)  # [J] N m s/rad
    loop_plate: wp.array(dtype=int)  # [P] plate at each loop position (warpfish.joint_loop)
    loop_joint_type: wp.array(dtype=int)  # [J] type of loop joint k (plate k to plate k + 1)
    loop_anchor_a: wp.array(dtype=wp.vec3)  # [J] m, frame of plate k
    loop_anchor_b: wp.array(dtype=wp.vec3)  # [J] m, frame of plate k + 1
    loop_rel_rest: wp.array(dtype=wp.quat)  # [J] q_a^-1 q_b at rest
    plate_axis: wp.array(dtype=wp.vec3)  # [P] the hinge axis in each plate's frame
    plate_axis_column: wp.array(dtype=int)  # [P] derived
    loop_reference: wp.vec3  # frame of plate loop_plate[0]: the in-plane basis's first direction
    gravity: wp.vec3  # m/s^2
    water_enabled: int
    water_density: float  # kg/m^3
    water_current: wp.vec3  # m/s, world
