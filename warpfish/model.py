"""``Model`` (static arrays), ``State`` (what changes), ``Control`` (what the brain sets).

All fish of a model share one morphology: per-plate, per-joint and per-muscle arrays have
no fish dimension; state and control arrays are ``[fish_count, ...]``. Frames: world Z up;
each plate's frame sits at its centre of mass with x along the plate length, y along its
normal and z along its height (the hinge axis). Quaternions are (x, y, z, w).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import warp as wp

from warpfish.kernels.enums import JointType

if TYPE_CHECKING:
    from .trajectory import FishDescription

__all__ = ["Control", "Model", "State", "JOINT_FIXED", "JOINT_HINGE"]

JOINT_FIXED = JointType.FIXED
"""``joint_type`` of a fixed joint (:class:`warpfish.kernels.enums.JointType`)."""
JOINT_HINGE = JointType.HINGE
"""``joint_type`` of a hinge."""


@dataclass
class State:
    """Time-varying state of every plate of every fish.

    - ``origin`` [fish] ``wp.vec3d``: where each fish's own frame sits in the world (m,
      float64); the solver moves it to the fish's first plate whenever that has swum 1 m from
      it, so that ``plate_q`` stays within ~1.3 m of zero.
    - ``plate_q`` [fish, plate] ``wp.transform``: pose of the plate frame, its translation
      relative to ``origin`` (m; the orientation is the world's).
    - ``plate_v`` [fish, plate] ``wp.vec3``: centre-of-mass velocity (m/s, world).
    - ``plate_w`` [fish, plate] ``wp.vec3``: angular velocity (rad/s, world).

    Use :meth:`world_poses` / :meth:`positions` for world positions: ``plate_q`` alone is
    relative to the fish's origin. Why: in float32 world coordinates a fish 8 m from the origin
    swam 1.6 % faster than at it (positions resolved to 1 um there, 0.06 m at 1,000 km); in its
    own frame nothing the physics computes depends on where the fish is (``tests/test_frame.py``).
    """

    plate_q: wp.array
    plate_v: wp.array
    plate_w: wp.array
    origin: wp.array

    def assign(self, other: State) -> None:
        """Copy ``other`` into this state (device to device)."""
        self.plate_q.assign(other.plate_q)
        self.plate_v.assign(other.plate_v)
        self.plate_w.assign(other.plate_w)
        self.origin.assign(other.origin)

    def world_poses(self) -> np.ndarray:
        """Plate poses [fish, plate, 7] (m, world; quaternion x, y, z, w), float64 host copy."""
        q = self.plate_q.numpy().astype(np.float64)
        q[..., :3] += self.origin.numpy()[:, None, :]
        return q

    def positions(self) -> np.ndarray:
        """Plate centres [fish, plate, 3] (m, world), float64 host copy."""
        return self.world_poses()[..., :3]

    def quaternions(self) -> np.ndarray:
        """Plate orientations [fish, plate, 4] (x, y, z, w), host copy."""
        return self.plate_q.numpy()[..., 3:].copy()


@dataclass
class Control:
    """What the controller sets: ``muscle_rest_length`` [fish, muscle] (m)."""

    muscle_rest_length: wp.array


@dataclass
class Model:
    """Static description of ``fish_count`` identical fish (device arrays, SI units).

    Plates [plate_count]: ``plate_mass`` (kg), ``plate_inertia`` (``wp.mat33``, kg m^2,
    about the centre of mass, plate frame),
    ``plate_volume`` (m^3), ``plate_cob`` (``vec3``, m: centre of buoyancy, plate frame),
    ``plate_size`` (host ``[P, 3]``: length, thickness, height, m), ``plate_friction_area``
    (m^2, wetted area of both faces), ``plate_rest`` (host ``[P, 7]``: pose in the fish frame).
    Added mass (``[water] added_mass``, zero when off): ``plate_added_mass`` (host [P], kg,
    motion along the plate normal) and ``plate_added_inertia`` (host [P, 3], kg m^2, about the
    plate axes); the dynamics use the plate's mass plus the water's:
    ``plate_body_inv_mass`` (``vec3``, 1/kg: inverse translational mass along the plate axes
    x, y (normal), z), ``plate_body_inertia`` / ``plate_body_inv_inertia`` (``mat33``: inertia
    plus added inertia, plate frame). Gravity and buoyancy act on ``plate_mass`` alone.

    Drag quadrature, a tensor Gauss-Legendre rule over each plate's mid-plane (``[water]
    quadrature`` = L, H points): ``drag_length`` [plate_count, L] (m, the points' plate-frame
    x), ``drag_height`` [plate_count, H] (m, their z), ``drag_area`` [plate_count, L, H] (m^2:
    plate area times the product of the normalised Gauss weights).

    Joints [joint_count]: ``joint_type`` (:data:`JOINT_FIXED`, :data:`JOINT_HINGE`), ``joint_parent``,
    ``joint_child``, ``joint_anchor_parent`` / ``joint_anchor_child`` (m, plate frames),
    ``joint_rel_rest`` (quat: q_parent^-1 q_child at rest), ``joint_axis_parent`` /
    ``joint_axis_child`` (hinge axis, plate frames), ``joint_stiffness`` (N m/rad),
    ``joint_damping`` (N m s/rad).

    Muscles [muscle_count]: ``muscle_plate_a`` / ``muscle_plate_b``, ``muscle_anchor_a`` /
    ``muscle_anchor_b`` (m, plate frames), ``muscle_natural_length`` (m),
    ``muscle_stiffness`` (N/m), ``muscle_damping`` (N s/m), ``muscle_pair`` (pair index,
    head to tail), ``muscle_sign`` (+1 a-b, -1 c-d).

    Fish [fish_count]: ``fish_origin`` (host ``[N, 7]``: pose of each fish frame in the world).
    World: ``gravity`` (m/s^2), ``water_*`` (from the builder's ``[water]`` section; no
    defaults here: :class:`~warpfish.builder.ModelBuilder` takes the scene's).

    ``description``: one fish on the host, float64, as a trajectory file stores it
    (:class:`~warpfish.trajectory.FishDescription`, made by ``ModelBuilder.describe``).
    """

    device: wp.context.Device
    fish_count: int
    plate_count: int
    joint_count: int
    muscle_count: int
    plate_names: list[str]
    plate_mass: wp.array
    plate_inertia: wp.array
    plate_volume: wp.array
    plate_cob: wp.array
    plate_friction_area: wp.array
    plate_added_mass: np.ndarray
    plate_added_inertia: np.ndarray
    plate_body_inv_mass: wp.array
    plate_body_inertia: wp.array
    plate_body_inv_inertia: wp.array
    plate_size: np.ndarray
    plate_rest: np.ndarray
    drag_length: wp.array
    drag_height: wp.array
    drag_area: wp.array
    joint_type: wp.array
    joint_parent: wp.array
    joint_child: wp.array
    joint_anchor_parent: wp.array
    joint_anchor_child: wp.array
    joint_rel_rest: wp.array
    joint_axis_parent: wp.array
    joint_axis_child: wp.array
    joint_stiffness: wp.array
    joint_damping: wp.array
    muscle_plate_a: wp.array
    muscle_plate_b: wp.array
    muscle_anchor_a: wp.array
    muscle_anchor_b: wp.array
    muscle_natural_length: wp.array
    muscle_stiffness: wp.array
    muscle_damping: wp.array
    muscle_pair: wp.array
    muscle_sign: wp.array
    fish_origin: np.ndarray
    gravity: tuple[float, float, float]
    water_enabled: bool
    water_density: float
    water_drag_coefficient: float
    water_friction_coefficient: float
    water_current: tuple[float, float, float]
    body_length: float = 0.0
    description: FishDescription | None = None

    @functools.cached_property
    def joint_loop(self):
        """The joints walked round the fish's loop (:class:`warpfish.joint_loop.JointLoop`), the
        layout of the direct joint solve; ``ValueError`` if the joints are not one loop with
        parallel axes."""
        from .joint_loop import joint_loop

        return joint_loop(
            self.joint_parent.numpy(),
            self.joint_child.numpy(),
            self.joint_type.numpy(),
            self.joint_anchor_parent.numpy().astype(np.float64),
            self.joint_anchor_child.numpy().astype(np.float64),
            self.joint_rel_rest.numpy().astype(np.float64),
            self.joint_axis_parent.numpy().astype(np.float64),
            np.asarray(self.plate_rest, dtype=np.float64)[:, 3:],
        )

    @functools.cached_property
    def kernel_model(self):
        """The :class:`warpfish.kernels.fish_model.FishModel` struct the kernels read (built on
        first use; the body's mass and inertia, added mass included, as ``plate_inv_mass``,
        ``plate_inertia`` and ``plate_inv_inertia``)."""
        from warpfish.kernels.fish_model import FishModel

        k = FishModel()
        loop = self.joint_loop
        loop_arrays = {
            "loop_plate": (loop.plate, int),
            "loop_joint_type": (loop.joint_type, int),
            "loop_anchor_a": (loop.anchor_a, wp.vec3),
            "loop_anchor_b": (loop.anchor_b, wp.vec3),
            "loop_rel_rest": (loop.rel_rest, wp.quat),
            "plate_axis": (loop.plate_axis, wp.vec3),
        }
        derived = self._kernel_derived()
        for name in FishModel.vars:
            if name in derived:
                data, dtype = derived[name]
                np_dtype = np.int32 if dtype is int else np.float32
                setattr(k, name, wp.array(data.astype(np_dtype), dtype=dtype, device=self.device))
            elif name in loop_arrays:
                data, dtype = loop_arrays[name]
                np_dtype = np.int32 if dtype is int else np.float32
                setattr(k, name, wp.array(data.astype(np_dtype), dtype=dtype, device=self.device))
            elif name in ("plate_inv_mass", "plate_inertia", "plate_inv_inertia"):
                setattr(k, name, getattr(self, name.replace("plate_", "plate_body_")))
            elif name == "loop_reference":
                k.loop_reference = wp.vec3(*loop.reference)
            elif name in ("gravity", "water_current"):
                setattr(k, name, wp.vec3(*getattr(self, name)))
            elif name == "water_enabled":
                k.water_enabled = int(self.water_enabled)
            else:
                setattr(k, name, getattr(self, name))
        return k

    def _kernel_derived(self) -> dict[str, tuple[np.ndarray, Any]]:
        """The kernel model's derived fields (:mod:`warpfish.kernels.fish_model`), computed in
        float64 from this model's arrays: name -> (values, Warp dtype)."""
        from warpfish.kernels.hinges import hinge_angle_rows

        half_rho = 0.5 * float(self.water_density)
        area = self.drag_area.numpy().astype(np.float64)
        drag_coefficient = half_rho * float(self.water_drag_coefficient) * area
        wetted = self.plate_friction_area.numpy().astype(np.float64)
        friction = half_rho * float(self.water_friction_coefficient) * wetted
        inv_m = self.plate_body_inv_mass.numpy().astype(np.float64)  # [P, 3]
        inv_I = self.plate_body_inv_inertia.numpy().astype(np.float64)  # [P, 3, 3]
        # the inverse inertia's block about the length (x) and height (z) axes, inverted
        block = inv_I[:, [0, 2]][:, :, [0, 2]]
        m_block = np.linalg.inv(block)
        drag_mass = np.stack([1.0 / inv_m[:, 1], m_block[:, 0, 0], m_block[:, 0, 1], m_block[:, 1, 1]], axis=1)
        drag_spin = np.einsum("pi,pij->pj", inv_I[:, 1, [0, 2]], m_block)
        off_diagonal = ~np.eye(3, dtype=bool)
        body_inertia = self.plate_body_inertia.numpy()
        principal = np.all(body_inertia[:, off_diagonal] == 0.0, axis=1) & np.all(inv_I[:, off_diagonal] == 0.0, axis=1)

        def axis_column(axes: np.ndarray) -> np.ndarray:
            """The unit vector of the plate frame each axis is (0, 1, 2), else -1."""
            axes = np.asarray(axes).reshape(-1, 3)
            unit = np.eye(3, dtype=axes.dtype)
            hit = np.all(axes[:, None, :] == unit[None, :, :], axis=2)  # [n, 3]
            return np.where(hit.any(axis=1), hit.argmax(axis=1), -1).astype(np.int32)

        angle_sin, angle_cos = hinge_angle_rows(self.joint_rel_rest.numpy(), self.joint_axis_child.numpy())
        return {
            "plate_principal": (principal.astype(np.int32), int),
            "joint_axis_column": (axis_column(self.joint_axis_child.numpy()), int),
            "plate_axis_column": (axis_column(self.joint_loop.plate_axis.astype(np.float32)), int),
            "drag_coefficient": (drag_coefficient, float),
            "friction_coefficient": (friction, float),
            "drag_mass": (drag_mass, wp.vec4),
            "drag_spin": (drag_spin, wp.vec2),
            "joint_angle_sin": (angle_sin, wp.vec4),
            "joint_angle_cos": (angle_cos, wp.vec4),
        }

    def rest_poses(self) -> np.ndarray:
        """Plate poses [fish, plate, 7] (world) of every fish in its rest pose."""
        from .geometry import quat_mul, quat_rotate

        shape = (self.fish_count, self.plate_count)
        oq = np.broadcast_to(self.fish_origin[:, None, 3:], shape + (4,))
        rp = np.broadcast_to(self.plate_rest[None, :, :3], shape + (3,))
        rq = np.broadcast_to(self.plate_rest[None, :, 3:], shape + (4,))
        pos = self.fish_origin[:, None, :3] + quat_rotate(oq, rp)
        quat = quat_mul(oq, rq)
        return np.concatenate([pos, quat], axis=-1)

    def state(self, plate_q: np.ndarray | None = None) -> State:
        """A new ``State`` at rest: the rest pose, or world poses ``plate_q`` [fish, plate, 7];
        each fish's origin at its first plate.

        The rest pose's relative positions come from the fish frame alone (``plate_rest``
        turned by the fish's heading), never from world coordinates, so they are the same bits
        wherever the fish starts."""
        shape = (self.fish_count, self.plate_count)
        if plate_q is None:
            from .geometry import quat_mul, quat_rotate

            oq = np.broadcast_to(self.fish_origin[:, None, 3:], shape + (4,))
            rel = self.plate_rest[None, :, :3] - self.plate_rest[None, :1, :3]
            pos = quat_rotate(oq, np.broadcast_to(rel, shape + (3,)))
            q = np.concatenate([pos, quat_mul(oq, self.plate_rest[None, :, 3:])], axis=-1)
            first = np.broadcast_to(self.plate_rest[:1, :3], (self.fish_count, 3))
            origin = self.fish_origin[:, :3] + quat_rotate(self.fish_origin[:, 3:], first)
        else:
            q = np.array(plate_q, dtype=np.float64)
            origin = q[:, 0, :3].copy()
            q[..., :3] -= origin[:, None, :]
        return State(
            plate_q=wp.array(q.astype(np.float32), dtype=wp.transform, device=self.device),
            plate_v=wp.zeros(shape, dtype=wp.vec3, device=self.device),
            plate_w=wp.zeros(shape, dtype=wp.vec3, device=self.device),
            origin=wp.array(origin, dtype=wp.vec3d, device=self.device),
        )

    def control(self) -> Control:
        """A new ``Control`` with every muscle at its natural length."""
        rest = np.tile(self.muscle_natural_length.numpy(), (self.fish_count, 1))
        return Control(muscle_rest_length=wp.array(rest.astype(np.float32), dtype=float, device=self.device))
