"""``Model`` (static arrays), ``State`` (what changes), ``Control`` (what the brain sets).

All fish of a model share one morphology: per-plate, per-joint and per-muscle arrays have
no fish dimension, and a model serves a batch of any size: the batch is the state's and the
control's, whose arrays are ``[fish_count, ...]`` (as MuJoCo Warp's ``nworld`` is its
``Data``'s). Frames: world Z up;
each plate's frame sits at its centre of mass with x along the plate length, y along its
normal and z along its height (the hinge axis). Quaternions are (x, y, z, w).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import warp as wp

from warpfish.kernels.enums import JointType

from .fish_fields import fields_of, plate_arrays

if TYPE_CHECKING:
    from .trajectory import FishDescription

__all__ = ["Control", "Model", "State", "JOINT_FIXED", "JOINT_HINGE", "placement_origins"]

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

    @property
    def fish_count(self) -> int:
        """The fish of this state (the batch)."""
        return self.origin.shape[0]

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

    @property
    def fish_count(self) -> int:
        """The fish of this control (the batch)."""
        return self.muscle_rest_length.shape[0]


@dataclass(eq=False)
class Model:
    """Static description of the fish (device arrays, SI units) that any number of identical
    fish share: the batch is given to :meth:`state` and :meth:`control`. Made by
    :meth:`from_description` (``ModelBuilder.finalize``); one model per scene and device.

    Its arrays are the rows of :data:`warpfish.fish_fields.FISH_FIELDS` that the model holds,
    each an attribute of the row's name (``model.plate_mass``, ``model.joint_parent``,
    ``model.drag_area``, ...): a Warp array on ``device`` (float32 or int32, ``[count, *dims]``
    of the row's element, its dtype the row's) for a ``"device"`` row, the host value for a
    ``"host"`` row (``plate_size`` [P, 3], ``plate_rest`` [P, 7], ``plate_added_mass`` [P],
    ``plate_added_inertia`` [P, 3], float64; ``plate_names``, ``body_length`` (m), ``gravity``
    (m/s^2), ``water_enabled``, ``water_density``, ``water_current``). The table gives each
    one's unit and the function that derives it.

    The fish: ``description``, one fish on the host, float64, as a trajectory file stores it
    (:class:`~warpfish.trajectory.FishDescription`); ``water`` the scene's ``[water]``
    (:class:`~warpfish.scene.WaterSection`) it swims in; ``placement`` the scene's ``[fish]``
    (:class:`~warpfish.scene.FishSection`: where fish ``k`` of a batch starts, :meth:`origins`;
    None: every fish at the world origin).
    """

    device: wp.context.Device
    description: FishDescription
    water: Any
    placement: Any
    arrays: dict[str, Any] = field(repr=False)

    def __getattr__(self, name: str) -> Any:
        # only reached where normal lookup fails: the table's arrays by name
        arrays = self.__dict__.get("arrays")
        if arrays is not None and name in arrays:
            return arrays[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @classmethod
    def from_description(
        cls,
        description: FishDescription,
        device: wp.context.Device | str | None,
        water: Any,
        gravity: tuple[float, float, float],
        plate_volume: np.ndarray,
        placement: Any = None,
    ) -> Model:
        """The model of the fish ``description`` in ``water`` (a
        scene's ``[water]``) under ``gravity`` (m/s^2), its plates of ``plate_volume`` [P]
        (m^3, from their meshes): the description's fields and the derived ones of
        :func:`warpfish.fish_fields.plate_arrays` uploaded to ``device`` as the table says;
        ``placement`` the scene's ``[fish]`` (where a batch starts; None: at the origin)."""
        from warpfish.kernels.fish_model import WARP_DTYPES

        device = wp.get_device(device)
        d = description
        values = plate_arrays(d, water.quadrature, plate_volume)
        world = {"gravity": tuple(float(g) for g in gravity), "water_enabled": water.enabled,
                 "water_density": water.density, "water_current": water.current}  # fmt: skip
        arrays: dict[str, Any] = {}
        for f in fields_of(model=True):
            if f.element == "world":
                arrays[f.name] = world[f.name]
                continue
            value = getattr(d, f.name) if f.stored else values[f.name]
            if f.model == "host":
                arrays[f.name] = list(value) if f.dtype == "str" else value
                continue
            if f.dtype == "label":
                value = [JointType.parse(v) for v in value]
            a = np.asarray(value, dtype=np.int32 if f.dtype in ("int", "label") else np.float32)
            if a.size == 0:
                arrays[f.name] = wp.zeros(0, dtype=WARP_DTYPES[f.dtype], device=device)
                continue
            arrays[f.name] = wp.array(a, dtype=WARP_DTYPES[f.dtype], device=device)
        return cls(device=device, description=d, water=water, placement=placement, arrays=arrays)

    @property
    def plate_count(self) -> int:
        return self.description.plate_count

    @property
    def joint_count(self) -> int:
        return self.description.joint_count

    @property
    def muscle_count(self) -> int:
        return self.description.muscle_count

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
        first use): each of its fields is the table row that names it, the model's own device
        array where the model holds the row, else the joint loop's or
        :func:`kernel_constants`' values uploaded, or a ``world`` / ``fish`` value."""
        from warpfish.kernels.fish_model import WARP_DTYPES, FishModel

        k = FishModel()
        loop = self.joint_loop
        computed = {
            "loop_plate": loop.plate,
            "loop_joint_type": loop.joint_type,
            "loop_anchor_a": loop.anchor_a,
            "loop_anchor_b": loop.anchor_b,
            "loop_rel_rest": loop.rel_rest,
            "plate_axis": loop.plate_axis,
        }
        held = {f.name: self.arrays[f.name].numpy() for f in fields_of(model="device")}
        computed.update(kernel_constants(held, self.water, loop.plate_axis))
        for f in fields_of(kernel=True):
            if f.model == "device":
                value = self.arrays[f.name]
            elif f.element == "world":
                value = self.arrays[f.name]
                value = wp.vec3(*value) if f.dtype == "vec3" else int(value) if f.dtype == "int" else value
            elif f.name == "loop_reference":
                value = wp.vec3(*loop.reference)
            else:
                data = np.asarray(computed[f.name])
                value = wp.array(data.astype(np.int32 if f.dtype == "int" else np.float32), dtype=WARP_DTYPES[f.dtype],
                                 device=self.device)  # fmt: skip
            setattr(k, f.kernel, value)
        return k

    def origins(self, fish_count: int) -> np.ndarray:
        """World poses [fish_count, 7] (position m, quaternion xyzw; float64) of the fish frames
        of a batch: fish ``k`` at the placement's ``position + k spacing Y``, turned by its
        ``heading`` about +Z; every fish at the world origin without a placement."""
        return placement_origins(self.placement, fish_count)

    def _origins(self, fish_count: int, fish_origin: np.ndarray | None) -> np.ndarray:
        if fish_origin is None:
            return self.origins(fish_count)
        return np.asarray(fish_origin, dtype=np.float64).reshape(fish_count, 7)

    def rest_poses(self, fish_count: int = 1, fish_origin: np.ndarray | None = None) -> np.ndarray:
        """Plate poses [fish, plate, 7] (world) of ``fish_count`` fish in their rest pose, each
        fish frame at ``fish_origin`` [fish_count, 7] (default: :meth:`origins`)."""
        from .geometry import quat_mul, quat_rotate

        fish_origin = self._origins(fish_count, fish_origin)
        shape = (fish_count, self.plate_count)
        oq = np.broadcast_to(fish_origin[:, None, 3:], shape + (4,))
        rp = np.broadcast_to(self.plate_rest[None, :, :3], shape + (3,))
        rq = np.broadcast_to(self.plate_rest[None, :, 3:], shape + (4,))
        pos = fish_origin[:, None, :3] + quat_rotate(oq, rp)
        quat = quat_mul(oq, rq)
        return np.concatenate([pos, quat], axis=-1)

    def state(
        self, fish_count: int = 1, fish_origin: np.ndarray | None = None, plate_q: np.ndarray | None = None
    ) -> State:
        """A new ``State`` of ``fish_count`` fish at rest: the rest pose with each fish frame at
        ``fish_origin`` [fish_count, 7] (default: :meth:`origins`), or the world poses
        ``plate_q`` [fish, plate, 7] (which then give the fish count); each fish's origin at its
        first plate.

        The rest pose's relative positions come from the fish frame alone (``plate_rest``
        turned by the fish's heading), never from world coordinates, so they are the same bits
        wherever the fish starts."""
        if plate_q is None:
            from .geometry import quat_mul, quat_rotate

            fish_origin = self._origins(fish_count, fish_origin)
            shape = (fish_count, self.plate_count)
            oq = np.broadcast_to(fish_origin[:, None, 3:], shape + (4,))
            rel = self.plate_rest[None, :, :3] - self.plate_rest[None, :1, :3]
            pos = quat_rotate(oq, np.broadcast_to(rel, shape + (3,)))
            q = np.concatenate([pos, quat_mul(oq, self.plate_rest[None, :, 3:])], axis=-1)
            first = np.broadcast_to(self.plate_rest[:1, :3], (fish_count, 3))
            origin = fish_origin[:, :3] + quat_rotate(fish_origin[:, 3:], first)
        else:
            q = np.array(plate_q, dtype=np.float64)
            shape = q.shape[:2]
            origin = q[:, 0, :3].copy()
            q[..., :3] -= origin[:, None, :]
        return State(
            plate_q=wp.array(q.astype(np.float32), dtype=wp.transform, device=self.device),
            plate_v=wp.zeros(shape, dtype=wp.vec3, device=self.device),
            plate_w=wp.zeros(shape, dtype=wp.vec3, device=self.device),
            origin=wp.array(origin, dtype=wp.vec3d, device=self.device),
        )

    def control(self, fish_count: int = 1) -> Control:
        """A new ``Control`` of ``fish_count`` fish with every muscle at its natural length."""
        rest = np.tile(self.muscle_natural_length.numpy(), (fish_count, 1))
        return Control(muscle_rest_length=wp.array(rest.astype(np.float32), dtype=float, device=self.device))


def placement_origins(placement: Any, fish_count: int) -> np.ndarray:
    """World poses [fish_count, 7] of the fish frames of a batch placed by ``placement`` (a
    scene's ``[fish]``: fish ``k`` at ``position + k spacing Y``, turned by ``heading`` about
    +Z; None: every fish at the world origin), float64: each fish is then simulated in its own
    frame (:class:`State`), so a start may lie anywhere."""
    out = np.zeros((fish_count, 7))
    if placement is None:
        out[:, 6] = 1.0
        return out
    half = 0.5 * placement.heading
    quat = np.array([0.0, 0.0, np.sin(half), np.cos(half)])
    out[:, :3] = np.asarray(placement.position) + np.outer(np.arange(fish_count) * placement.spacing, [0.0, 1.0, 0.0])
    out[:, 3:] = quat
    return out


def _axis_column(axes: np.ndarray) -> np.ndarray:
    """The unit vector of the plate frame each axis [n, 3] is (0, 1, 2), else -1."""
    axes = np.asarray(axes).reshape(-1, 3)
    unit = np.eye(3, dtype=axes.dtype)
    hit = np.all(axes[:, None, :] == unit[None, :, :], axis=2)  # [n, 3]
    return np.where(hit.any(axis=1), hit.argmax(axis=1), -1).astype(np.int32)


def kernel_constants(held: dict[str, np.ndarray], water: Any, plate_axis: np.ndarray) -> dict[str, np.ndarray]:
    """The kernel struct's derived rows of :data:`warpfish.fish_fields.FISH_FIELDS`, computed
    once in float64 from the float32 values the kernels hold: ``held`` the model's device
    arrays as host copies, by row name; ``water`` a scene's ``[water]``; ``plate_axis`` [P, 3]
    the joint loop's hinge axis per plate. Returns name -> values: ``plate_principal`` [P]
    (:func:`warpfish.kernels.rigid.inertia_mul`), ``drag_coefficient`` [P, L, H] (kg/m),
    ``drag_mass`` [P, 4] (kg; kg m^2), ``drag_spin`` [P, 2]
    (:func:`warpfish.kernels.hydrodynamics.implicit_plate_drag`), ``friction_coefficient`` [P]
    (kg/m), ``joint_angle_sin`` / ``joint_angle_cos`` [J, 4]
    (:func:`warpfish.kernels.hinges.hinge_angle`), ``joint_axis_column`` [J] and
    ``plate_axis_column`` [P] (:func:`warpfish.kernels.rigid.rotate_axis`)."""
    from warpfish.kernels.hinges import hinge_angle_rows

    half_rho = 0.5 * float(water.density)
    area = held["drag_area"].astype(np.float64)
    drag_coefficient = half_rho * float(water.drag_coefficient) * area
    wetted = held["plate_friction_area"].astype(np.float64)
    friction = half_rho * float(water.friction_coefficient) * wetted
    inv_m = held["plate_body_inv_mass"].astype(np.float64)  # [P, 3]
    inv_I = held["plate_body_inv_inertia"].astype(np.float64)  # [P, 3, 3]
    # the inverse inertia's block about the length (x) and height (z) axes, inverted
    block = inv_I[:, [0, 2]][:, :, [0, 2]]
    m_block = np.linalg.inv(block)
    drag_mass = np.stack([1.0 / inv_m[:, 1], m_block[:, 0, 0], m_block[:, 0, 1], m_block[:, 1, 1]], axis=1)
    drag_spin = np.einsum("pi,pij->pj", inv_I[:, 1, [0, 2]], m_block)
    off_diagonal = ~np.eye(3, dtype=bool)
    body_inertia = held["plate_body_inertia"]
    principal = np.all(body_inertia[:, off_diagonal] == 0.0, axis=1) & np.all(inv_I[:, off_diagonal] == 0.0, axis=1)
    angle_sin, angle_cos = hinge_angle_rows(held["joint_rel_rest"], held["joint_axis_child"])
    return {
        "plate_principal": principal.astype(np.int32),
        "joint_axis_column": _axis_column(held["joint_axis_child"]),
        "plate_axis_column": _axis_column(np.asarray(plate_axis).astype(np.float32)),
        "drag_coefficient": drag_coefficient,
        "friction_coefficient": friction,
        "drag_mass": drag_mass,
        "drag_spin": drag_spin,
        "joint_angle_sin": angle_sin,
        "joint_angle_cos": angle_cos,
    }
