"""``ModelBuilder``: collect plates, joints and muscles of one fish, then ``finalize()`` its
model into device arrays (one model serves any number of copies of the fish). The world it swims in: ``gravity`` (m/s^2)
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

from .fish_fields import fields_of
from .geometry import quat_conj, quat_mul, quat_rotate
from .mass import water_added_mass
from .model import JOINT_FIXED, JOINT_HINGE, Model
from .scene import FishSection, WaterSection, WorldSection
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
    """Accumulates one fish; ``finalize`` uploads it."""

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
                "joint_type": (JOINT_HINGE if kind == "hinge" else JOINT_FIXED).label,
                "joint_parent": parent,
                "joint_child": child,
                "joint_anchor_parent": self._to_plate(parent, anchor),
                "joint_anchor_child": self._to_plate(child, anchor),
                "joint_rel_rest": quat_mul(quat_conj(qp), qc),
                "joint_axis_parent": quat_rotate(quat_conj(qp), axis),
                "joint_axis_child": quat_rotate(quat_conj(qc), axis),
                "joint_stiffness": float(stiffness),
                "joint_damping": float(damping),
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
                "muscle_plate_a": plate_a,
                "muscle_plate_b": plate_b,
                "muscle_anchor_a": self._to_plate(plate_a, point_a),
                "muscle_anchor_b": self._to_plate(plate_b, point_b),
                "muscle_natural_length": length if natural_length is None else float(natural_length),
                "muscle_stiffness": float(stiffness),
                "muscle_damping": float(damping),
                "muscle_pair": int(pair),
                "muscle_sign": float(sign),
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
        columns = {f.name: [it[f.name] for it in items] for element, items in (("joint", self.joints),
                   ("muscle", self.muscles)) for f in fields_of(stored=True, element=element)}  # fmt: skip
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
            body_length=self.body_length,
            **columns,
        )

    # -- finalize ------------------------------------------------------------------------
    def finalize(
        self,
        device: wp.context.Device | str | None = None,
        placement: FishSection | None = None,
    ) -> Model:
        """Upload the fish to ``device``: a model that serves any number of copies of it (the
        batch is the state's, :meth:`warpfish.Model.state`). ``placement`` (a scene's
        ``[fish]``) says where fish ``k`` of a batch starts by default; None: every fish at the
        world origin."""
        if not self.plates:
            raise ValueError("a fish needs at least one plate")
        props = [pl.mass_properties() for pl in self.plates]  # once: the description takes them too
        return Model.from_description(
            self.describe(props),
            device,
            self.water,
            self.gravity,
            plate_volume=[p[2] for p in props],
            placement=placement,
        )
