"""``ModelBuilder``: collect plates, joints and muscles of one fish, then ``finalize()`` the
model of ``fish_count`` copies into device arrays. The world it swims in: ``gravity`` (m/s^2)
and ``water``, a scene's ``[water]`` section (:class:`~warpfish.scene.WaterSection`; the
defaults are the scene's, e.g. ``ModelBuilder(water=WaterSection(enabled=False))``).

Positions given to ``add_*`` are in the fish frame (m); the builder converts them to plate
frames. Mass properties come from the plate's mesh (trimesh), so a plate of any shape gets
its full inertia tensor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh
import warp as wp

from .geometry import quat_conj, quat_mul, quat_rotate
from .kernels.enums import JointType
from .mass import body_inertia, body_mass, water_added_mass
from .model import JOINT_FIXED, JOINT_HINGE, Model
from .scene import WaterSection, WorldSection
from .trajectory import FishDescription, PlateMesh, halves

__all__ = ["ModelBuilder"]


@dataclass
class _Plate:
    name: str
    mesh: trimesh.Trimesh
    density: float
    pos: np.ndarray  # centre of mass, fish frame
    quat: np.ndarray  # plate frame -> fish frame
    size: np.ndarray  # length, thickness, height
    box: bool = False  # the mesh is the box of ``size`` (no mesh was given)

    def mass_properties(self) -> tuple[float, np.ndarray, float]:
        """(mass kg, inertia [3, 3] kg m^2 about the centre of mass in the plate frame, volume m^3)."""
        mesh = self.mesh.copy()
        mesh.density = self.density
        return float(mesh.mass), np.asarray(mesh.moment_inertia, dtype=np.float64), float(mesh.volume)


@dataclass
class ModelBuilder:
    """Accumulates one fish; ``finalize`` replicates it ``fish_count`` times."""

    plates: list[_Plate] = field(default_factory=list)
    joints: list[dict] = field(default_factory=list)
    muscles: list[dict] = field(default_factory=list)
    gravity: tuple[float, float, float] = WorldSection().gravity
    water: WaterSection = field(default_factory=WaterSection)
    body_length: float = 0.0
    sides: tuple[list[int], list[int]] | None = None  # plate indices (left, right), nose to tail

    # -- plates --------------------------------------------------------------------------
    def add_plate(
        self,
        name: str,
        size: tuple[float, float, float],
        density: float,
        pos: np.ndarray,
        quat: np.ndarray,
        mesh: trimesh.Trimesh | None = None,
    ) -> int:
        """Add a plate; returns its index.

        ``size`` (length, thickness, height) in m, along the plate frame's x, y, z; ``density``
        kg/m^3; ``pos`` (m) its centre in the fish frame, ``quat`` (x, y, z, w) its frame's
        orientation. ``mesh`` (plate frame, m) defaults to the box of ``size``; the drag model
        always treats the plate as a flat plate of ``size``.
        """
        if density <= 0:
            raise ValueError(f"plate {name}: density must be > 0, got {density}")
        box = mesh is None
        if mesh is None:
            mesh = trimesh.creation.box(extents=size)
        if not mesh.is_volume:
            raise ValueError(f"plate {name}: mesh is not a closed volume")
        # the plate frame sits at the centre of mass
        mesh = mesh.copy()
        com = np.asarray(mesh.center_mass, float)
        mesh.apply_translation(-com)
        quat = np.asarray(quat, float) / np.linalg.norm(quat)
        pos = np.asarray(pos, float) + quat_rotate(quat, com)
        self.plates.append(_Plate(name, mesh, float(density), pos, quat, np.asarray(size, float), box))
        return len(self.plates) - 1

    def _to_plate(self, plate: int, point: np.ndarray) -> np.ndarray:
        pl = self.plates[plate]
        return quat_rotate(quat_conj(pl.quat), np.asarray(point, float) - pl.pos)

    # -- joints --------------------------------------------------------------------------
    def add_joint(
        self,
        kind: str,
        parent: int,
        child: int,
        anchor: np.ndarray,
        axis: np.ndarray = (0.0, 0.0, 1.0),
        stiffness: float = 0.0,
        damping: float = 0.0,
    ) -> int:
        """Join two plates at ``anchor`` (m, fish frame). ``kind`` "fixed" or "hinge" (about
        ``axis``, fish frame, with ``stiffness`` N m/rad and ``damping`` N m s/rad)."""
        if kind not in ("fixed", "hinge"):
            raise ValueError(f"unknown joint kind {kind!r}")
        qp, qc = self.plates[parent].quat, self.plates[child].quat
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        self.joints.append(
            {
                "type": JOINT_HINGE if kind == "hinge" else JOINT_FIXED,
                "parent": parent,
                "child": child,
                "anchor_parent": self._to_plate(parent, anchor),
                "anchor_child": self._to_plate(child, anchor),
                "rel_rest": quat_mul(quat_conj(qp), qc),
                "axis_parent": quat_rotate(quat_conj(qp), axis),
                "axis_child": quat_rotate(quat_conj(qc), axis),
                "stiffness": float(stiffness),
                "damping": float(damping),
            }
        )
        return len(self.joints) - 1

    # -- muscles -------------------------------------------------------------------------
    def add_muscle(
        self,
        plate_a: int,
        point_a: np.ndarray,
        plate_b: int,
        point_b: np.ndarray,
        stiffness: float,
        damping: float,
        natural_length: float | None = None,
        pair: int = 0,
        sign: float = 1.0,
    ) -> int:
        """A damped spring from ``point_a`` on ``plate_a`` to ``point_b`` on ``plate_b`` (m, fish
        frame). ``natural_length`` defaults to the current distance. ``pair`` and ``sign``
        (+1 a-b, -1 c-d) tell the drive how to alternate it."""
        length = float(np.linalg.norm(np.asarray(point_b, float) - np.asarray(point_a, float)))
        self.muscles.append(
            {
                "plate_a": plate_a,
                "plate_b": plate_b,
                "anchor_a": self._to_plate(plate_a, point_a),
                "anchor_b": self._to_plate(plate_b, point_b),
                "natural_length": length if natural_length is None else float(natural_length),
                "stiffness": float(stiffness),
                "damping": float(damping),
                "pair": int(pair),
                "sign": float(sign),
            }
        )
        return len(self.muscles) - 1

    # -- description ---------------------------------------------------------------------
    def describe(self, props: list[tuple[float, np.ndarray, float]] | None = None) -> FishDescription:
        """The fish as the file of a trajectory stores it (:class:`~warpfish.trajectory.FishDescription`,
        float64, numpy only): ``finalize`` puts it on the model as ``model.description``.

        ``sides`` (left, right plate indices, nose to tail) default to
        :func:`~warpfish.trajectory.halves` (the first and second half of the plates).
        ``props``: the plates' :meth:`_Plate.mass_properties`, if already computed."""
        P = len(self.plates)
        left, right = halves(P) if self.sides is None else self.sides
        if props is None:
            props = [pl.mass_properties() for pl in self.plates]
        added_mass, added_inertia = water_added_mass([pl.size for pl in self.plates], self.water)
        jt, mu = self.joints, self.muscles

        def col(items, key, width=None):
            shape = (len(items), width) if width else (len(items),)
            return np.array([it[key] for it in items], dtype=np.float64).reshape(shape)

        return FishDescription(
            plate_names=[pl.name for pl in self.plates],
            plate_mass=[p[0] for p in props],
            plate_inertia=np.array([p[1] for p in props]).reshape(P, 3, 3),
            plate_added_mass=added_mass,
            plate_added_inertia=added_inertia,
            plate_size=[pl.size for pl in self.plates],
            plate_rest=[np.concatenate([pl.pos, pl.quat]) for pl in self.plates],
            plate_mesh=[None if pl.box else PlateMesh(pl.mesh.vertices, pl.mesh.faces) for pl in self.plates],
            left=list(left),
            right=list(right),
            joint_type=[JointType(j["type"]).label for j in jt],
            joint_parent=col(jt, "parent"),
            joint_child=col(jt, "child"),
            joint_anchor_parent=col(jt, "anchor_parent", 3),
            joint_anchor_child=col(jt, "anchor_child", 3),
            joint_axis_parent=col(jt, "axis_parent", 3),
            joint_axis_child=col(jt, "axis_child", 3),
            joint_rel_rest=col(jt, "rel_rest", 4),
            joint_stiffness=col(jt, "stiffness"),
            joint_damping=col(jt, "damping"),
            muscle_plate_a=col(mu, "plate_a"),
            muscle_plate_b=col(mu, "plate_b"),
            muscle_anchor_a=col(mu, "anchor_a", 3),
            muscle_anchor_b=col(mu, "anchor_b", 3),
            muscle_natural_length=col(mu, "natural_length"),
            muscle_stiffness=col(mu, "stiffness"),
            muscle_damping=col(mu, "damping"),
            muscle_pair=col(mu, "pair"),
            muscle_sign=col(mu, "sign"),
            body_length=self.body_length,
        )

    # -- finalize ------------------------------------------------------------------------
    def finalize(
        self,
        device: wp.context.Device | str | None = None,
        fish_count: int = 1,
        fish_origin: np.ndarray | None = None,
    ) -> Model:
        """Upload ``fish_count`` copies of the fish. ``fish_origin`` [fish_count, 7] places
        each fish frame in the world (position m, quaternion xyzw); default: all at the origin."""
        device = wp.get_device(device)
        P, J, M = len(self.plates), len(self.joints), len(self.muscles)
        if P == 0:
            raise ValueError("a fish needs at least one plate")
        if fish_origin is None:
            fish_origin = np.tile([0, 0, 0, 0, 0, 0, 1.0], (fish_count, 1))
        fish_origin = np.asarray(fish_origin, dtype=np.float64).reshape(fish_count, 7)

        props = [pl.mass_properties() for pl in self.plates]  # once: the description takes them too
        mass, inertia, volume, cob, rest, size = [], [], [], [], [], []
        for pl, (m_i, inertia_i, volume_i) in zip(self.plates, props, strict=True):
            mass.append(m_i)
            inertia.append(inertia_i)  # about the centre of mass
            volume.append(volume_i)
            # centre of buoyancy = centroid of the displaced volume, which for a uniform plate is
            # its centre of mass, the plate frame's origin (the kernel takes any offset)
            cob.append(np.zeros(3))
            rest.append(np.concatenate([pl.pos, pl.quat]))
            size.append(pl.size)
        inertia = np.asarray(inertia)

        nl, nh = self.water.quadrature
        gl, wl = np.polynomial.legendre.leggauss(nl)
        gh, wh = np.polynomial.legendre.leggauss(nh)
        drag_length = np.zeros((P, nl))
        drag_height = np.zeros((P, nh))
        drag_area = np.zeros((P, nl, nh))
        for i, s in enumerate(size):
            length, _, height = s
            drag_length[i] = 0.5 * length * gl
            drag_height[i] = 0.5 * height * gh
            drag_area[i] = 0.25 * np.outer(wl, wh) * length * height
        friction_area = np.array([2.0 * s[0] * s[2] for s in size])

        added_mass, added_inertia = water_added_mass(size, self.water)
        m32 = np.asarray(mass, dtype=np.float32)  # 1 / m in float32, as the kernels would divide
        body_inv_mass = np.float32(1.0) / body_mass(m32, added_mass).astype(np.float32)
        plate_body_inertia = body_inertia(inertia, added_inertia)

        def arr(values, dtype, shape=None):
            a = np.asarray(values, dtype=np.float32 if dtype is not int else np.int32)
            if shape is not None:
                a = a.reshape(shape)
            return wp.array(a, dtype=dtype, device=device)

        def col(items, key, dtype, width=None):
            shape = (len(items),) if width is None else (len(items), width)
            if not items:
                return wp.zeros(len(items), dtype=dtype, device=device)
            return arr([it[key] for it in items], dtype, shape)

        w = self.water
        return Model(
            device=device,
            fish_count=fish_count,
            plate_count=P,
            joint_count=J,
            muscle_count=M,
            plate_names=[pl.name for pl in self.plates],
            plate_mass=arr(mass, float),
            plate_inertia=arr(inertia, wp.mat33),
            plate_volume=arr(volume, float),
            plate_cob=arr(cob, wp.vec3),
            plate_friction_area=arr(friction_area, float),
            plate_added_mass=added_mass,
            plate_added_inertia=added_inertia,
            plate_body_inv_mass=arr(body_inv_mass, wp.vec3),
            plate_body_inertia=arr(plate_body_inertia, wp.mat33),
            plate_body_inv_inertia=arr(np.linalg.inv(plate_body_inertia), wp.mat33),
            plate_size=np.asarray(size),
            plate_rest=np.asarray(rest),
            drag_length=arr(drag_length, float),
            drag_height=arr(drag_height, float),
            drag_area=arr(drag_area, float),
            joint_type=col(self.joints, "type", int),
            joint_parent=col(self.joints, "parent", int),
            joint_child=col(self.joints, "child", int),
            joint_anchor_parent=col(self.joints, "anchor_parent", wp.vec3, 3),
            joint_anchor_child=col(self.joints, "anchor_child", wp.vec3, 3),
            joint_rel_rest=col(self.joints, "rel_rest", wp.quat, 4),
            joint_axis_parent=col(self.joints, "axis_parent", wp.vec3, 3),
            joint_axis_child=col(self.joints, "axis_child", wp.vec3, 3),
            joint_stiffness=col(self.joints, "stiffness", float),
            joint_damping=col(self.joints, "damping", float),
            muscle_plate_a=col(self.muscles, "plate_a", int),
            muscle_plate_b=col(self.muscles, "plate_b", int),
            muscle_anchor_a=col(self.muscles, "anchor_a", wp.vec3, 3),
            muscle_anchor_b=col(self.muscles, "anchor_b", wp.vec3, 3),
            muscle_natural_length=col(self.muscles, "natural_length", float),
            muscle_stiffness=col(self.muscles, "stiffness", float),
            muscle_damping=col(self.muscles, "damping", float),
            muscle_pair=col(self.muscles, "pair", int),
            muscle_sign=col(self.muscles, "sign", float),
            fish_origin=fish_origin,
            gravity=tuple(float(g) for g in self.gravity),
            water_enabled=w.enabled,
            water_density=w.density,
            water_drag_coefficient=w.drag_coefficient,
            water_friction_coefficient=w.friction_coefficient,
            water_current=w.current,
            body_length=float(self.body_length),
            description=self.describe(props),
        )
