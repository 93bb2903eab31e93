"""The trajectory file (``trajectory.npz``) and the static description of the fish it carries.

This module needs numpy alone: a trajectory is read, measured and exported without Warp and
without building a model. :class:`FishDescription` is made once, by
:meth:`warpfish.builder.ModelBuilder.describe` (from the builder's float64 host data, when the
model is finalized: ``model.description``), and every writer of a :class:`Trajectory` stores it.

File (npz, plain arrays, loadable with ``allow_pickle=False``; :data:`FORMAT` in ``format``):

- ``time`` [F] (s) frame times, frame 0 the initial state;
- ``plate_pos`` [F, fish, plates, 3] (m) plate centres of mass, world frame, float64 (a fish
  1,000 km from the origin keeps them to better than a nanometre);
- ``plate_quat`` [F, fish, plates, 4] (x, y, z, w) plate orientations, world frame;
- ``dt`` () (s) the substep; ``scene`` () (str) the validated scene as JSON (for replays);
- ``muscle_rest_length`` [F, fish, muscles] (m, optional) the rest lengths the drive or the
  brain applied over the interval that ends at each frame (frame 0: the natural lengths);
- ``fish/*`` the fish, one description shared by every fish of the file
  (:class:`FishDescription`'s fields under their own names); the plate meshes as
  ``fish/mesh_vertices`` [sum V, 3] (m, plate frame) and ``fish/mesh_faces`` [sum T, 3]
  (vertex indices within the plate's own mesh), with the per-plate counts
  ``fish/mesh_vertex_count`` / ``fish/mesh_face_count`` [plates], 0 for a box plate;
- ``tank/*`` (optional) the tanks the fish swim in, their walls and obstacles and which fish
  share one (:class:`warpfish.tank.TankLayout`; absent: every fish alone in open water);
- ``contact_depth`` [F, fish] (m, optional) the deepest penetration of any of the fish's
  plates into a wall, an obstacle or another fish over the interval that ends at each frame
  (0: no contact; frame 0: 0);
- ``fish_contact`` [F, fish] (int, optional) 1 where the fish touched another fish of its
  tank in that interval.

Frames: world Z up; each plate's frame sits at its centre of mass with x along the plate
length (nose to tail), y along its normal and z along its height (the hinge axis). The fish
frame: +X from tail to nose, +Y to the fish's left, +Z up; the nose at its origin.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .fish_fields import fields_of
from .kernels.enums import JointType
from .mass import body_inertia, body_mass
from .outputs import atomic_write
from .tank import TankLayout

__all__ = ["FORMAT", "FishDescription", "PlateMesh", "Trajectory", "TrajectoryError", "halves"]

FORMAT = "warpfish-trajectory-2"
"""The ``format`` of the files this module writes. Files of the first format (no ``format``
key, no ``fish/*`` description) are refused with a :class:`TrajectoryError` that says to
record them again."""

JOINT_TYPES = JointType.labels()
"""``FishDescription.joint_type`` values, as the file spells them: the labels of
:class:`warpfish.kernels.enums.JointType` ("fixed", "hinge")."""


class TrajectoryError(ValueError):
    """A file is not a trajectory this version can read; the message names the file and what
    to do."""


class PlateMesh(NamedTuple):
    """A plate's mesh in its plate frame (centred on its centre of mass): ``vertices`` [V, 3]
    (m), ``faces`` [T, 3] (int, triangles, outward)."""

    vertices: np.ndarray
    faces: np.ndarray


_COUNTED = tuple(
    f
    for element in ("side", "plate", "joint", "muscle")
    for f in fields_of(stored=True, element=element)
    if f.dtype not in ("str", "label", "mesh")
)
"""The description's numeric arrays of one entry per side plate, plate, joint or muscle (the
table's stored rows), in the order they are normalised and checked."""
_HOST_TYPES = {"str": tuple[str, ...], "label": tuple[str, ...], "mesh": tuple[PlateMesh | None, ...]}
"""The description's type of a stored row by dtype (every other one: ``np.ndarray``; the
``fish`` rows: ``float``)."""


@dataclass(frozen=True, eq=False, kw_only=True)
class FishDescription:
    """One fish as the simulator built it (every fish of a model is a copy), float64, SI units:
    the stored rows of :data:`warpfish.fish_fields.FISH_FIELDS`, one field each, in the table's
    order (each row's element, unit and meaning are the table's).

    Sides: ``left`` / ``right`` [n] plate indices of each side, nose to tail; the head (nose
    pair) is ``(left[0], right[0])``, the tail ``(left[-1], right[-1])``. ``joint_type`` holds
    labels ("fixed", "hinge"), ``plate_mesh`` a :class:`PlateMesh` or None a plate.
    """

    __annotations__ = {
        f.name: _HOST_TYPES.get(f.dtype, float if f.element == "fish" else np.ndarray) for f in fields_of(stored=True)
    }

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalise the arrays once, here
        set_(self, "plate_names", tuple(str(s) for s in self.plate_names))
        set_(self, "joint_type", tuple(str(s) for s in self.joint_type))
        set_(self, "body_length", float(self.body_length))
        P, J, M = len(self.plate_names), len(self.joint_type), len(self.muscle_plate_a)
        counts = {"plate": P, "joint": J, "muscle": M, "side": len(self.left)}
        for f in _COUNTED:
            a = np.array(getattr(self, f.name), dtype=np.int64 if f.dtype == "int" else np.float64)
            a = a.reshape(f.host_shape(counts[f.element]))
            a.setflags(write=False)
            set_(self, f.name, a)
        set_(self, "plate_mesh", tuple(None if m is None else _plate_mesh(*m) for m in self.plate_mesh))
        if len(self.plate_mesh) != P:
            raise ValueError(f"plate_mesh: {len(self.plate_mesh)} entries for {P} plates")
        bad = set(self.joint_type) - set(JOINT_TYPES)
        if bad:
            raise ValueError(f"joint_type: unknown {sorted(bad)} (known: {', '.join(JOINT_TYPES)})")
        if len(self.right) != len(self.left):
            raise ValueError(f"left and right sides differ in length ({len(self.left)}, {len(self.right)})")
        for name in ("left", "right", "joint_parent", "joint_child", "muscle_plate_a", "muscle_plate_b"):
            a = getattr(self, name)
            if a.size and (a.min() < 0 or a.max() >= P):
                raise ValueError(f"{name}: plate indices must be in 0..{P - 1}")
        self._check_values()

    def _check_values(self) -> None:
        """The physical values a measurement divides by or sums over: every float finite;
        masses, sizes and natural lengths > 0; the body length, moments, added masses,
        stiffnesses and dampings >= 0 (``ValueError`` naming the field and the first entry). A
        body length of 0 is a model of plates without a fish's outline (a bare
        :class:`~warpfish.builder.ModelBuilder`): it has no figures in body lengths, and
        :func:`warpfish.kinematics.analyze` refuses it."""
        if not (np.isfinite(self.body_length) and self.body_length >= 0):
            raise ValueError(f"body_length: must be a finite length >= 0 (m), got {self.body_length!r}")
        positive = ("plate_mass", "plate_size", "muscle_natural_length")
        nonneg = ("plate_added_mass", "plate_added_inertia", "joint_stiffness", "joint_damping", "muscle_stiffness",
                  "muscle_damping")  # fmt: skip
        for f in _COUNTED:
            name, a = f.name, getattr(self, f.name)
            if f.element == "side" or f.dtype == "int" or a.size == 0:
                continue
            bad = ~np.isfinite(a)
            rule = "finite"
            if name in positive:
                bad |= ~(a > 0)
                rule = "finite and > 0"
            elif name in nonneg:
                bad |= ~(a >= 0)
                rule = "finite and >= 0"
            if bad.any():
                at = np.unravel_index(int(np.argmax(bad)), a.shape)
                raise ValueError(f"{name}: must be {rule}, got {a[at]!r} at {list(map(int, at))}")
        diag = np.diagonal(self.plate_inertia, axis1=1, axis2=2)
        if not (diag > 0).all():
            p = int(np.argmax(~(diag > 0).all(axis=1)))
            raise ValueError(f"plate_inertia: plate {p}'s moments must be > 0, got {diag[p].tolist()}")

    @classmethod
    def free_plates(
        cls,
        names: list[str],
        size: np.ndarray,
        body_length: float,
        mass: np.ndarray | None = None,
        sides: tuple[list[int], list[int]] | None = None,
    ) -> FishDescription:
        """A fish of plates alone (no joints, no muscles, no added mass), for trajectories made
        without the simulator (synthetic swimmers, tests): ``size`` [P, 3] (m), ``mass`` [P]
        (kg; default the box's volume at 1000 kg/m^3), ``sides`` default :func:`halves`; rest
        poses at the origin, box meshes."""
        size = np.asarray(size, dtype=np.float64).reshape(-1, 3)
        P = len(size)
        mass = np.prod(size, axis=1) * 1000.0 if mass is None else np.asarray(mass, dtype=np.float64)
        ell, r = halves(P) if sides is None else sides
        a, b, c = size.T
        inertia = np.zeros((P, 3, 3))
        inertia[:, [0, 1, 2], [0, 1, 2]] = (mass / 12.0)[:, None] * np.stack([b**2 + c**2, a**2 + c**2, a**2 + b**2], 1)
        rest = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (P, 1))
        empty3, empty4 = np.zeros((0, 3)), np.zeros((0, 4))
        return cls(
            plate_names=names, plate_mass=mass, plate_inertia=inertia, plate_added_mass=np.zeros(P),
            plate_added_inertia=np.zeros((P, 3)), plate_size=size, plate_rest=rest, plate_mesh=(None,) * P,
            left=ell, right=r, joint_type=(), joint_parent=[], joint_child=[], joint_anchor_parent=empty3,
            joint_anchor_child=empty3, joint_axis_parent=empty3, joint_axis_child=empty3, joint_rel_rest=empty4,
            joint_stiffness=[], joint_damping=[], muscle_plate_a=[], muscle_plate_b=[], muscle_anchor_a=empty3,
            muscle_anchor_b=empty3, muscle_natural_length=[], muscle_stiffness=[], muscle_damping=[],
            muscle_pair=[], muscle_sign=[], body_length=body_length,
        )  # fmt: skip

    # -- counts and the sides ------------------------------------------------------------
    @property
    def plate_count(self) -> int:
        return len(self.plate_names)

    @property
    def joint_count(self) -> int:
        return len(self.joint_type)

    @property
    def muscle_count(self) -> int:
        return len(self.muscle_plate_a)

    @property
    def side_count(self) -> int:
        """Plates per side (n)."""
        return len(self.left)

    def _need_sides(self) -> None:
        if self.side_count == 0:
            raise ValueError("this fish has no left and right sides (ModelBuilder.sides), so no nose or tail")

    @property
    def head(self) -> tuple[int, int]:
        """The nose pair: the first plate of each side (left, right)."""
        self._need_sides()
        return int(self.left[0]), int(self.right[0])

    @property
    def tail(self) -> tuple[int, int]:
        """The tail-tip pair: the last plate of each side (left, right)."""
        self._need_sides()
        return int(self.left[-1]), int(self.right[-1])

    @property
    def is_left(self) -> np.ndarray:
        """[P] True for the plates of the left side."""
        out = np.zeros(self.plate_count, dtype=bool)
        out[self.left] = True
        return out

    @property
    def hinge(self) -> np.ndarray:
        """[J] True for the hinges (the elastic one-degree-of-freedom joints)."""
        return np.array([t == JointType.HINGE.label for t in self.joint_type], dtype=bool)

    @property
    def mass(self) -> float:
        """The body's own mass (kg), the water it carries not included."""
        return float(self.plate_mass.sum())

    @property
    def plate_body_mass(self) -> np.ndarray:
        """[P, 3] (kg) the plate's mass plus the water's along the plate axes x, y (normal), z."""
        return body_mass(self.plate_mass, self.plate_added_mass)

    @property
    def plate_body_inertia(self) -> np.ndarray:
        """[P, 3, 3] (kg m^2, plate frame) the plate's inertia plus the water's."""
        return body_inertia(self.plate_inertia, self.plate_added_inertia)

    # -- file ----------------------------------------------------------------------------
    def arrays(self, prefix: str = "fish/") -> dict[str, np.ndarray]:
        """The description as plain arrays (no objects), keys ``prefix + name``."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "plate_mesh":
                continue
            out[prefix + f.name] = np.float64(v) if f.name == "body_length" else np.asarray(v)
        meshes = [m or PlateMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)) for m in self.plate_mesh]
        out[prefix + "mesh_vertices"] = np.concatenate([m.vertices for m in meshes]).reshape(-1, 3)
        out[prefix + "mesh_faces"] = np.concatenate([m.faces for m in meshes]).reshape(-1, 3).astype(np.int64)
        out[prefix + "mesh_vertex_count"] = np.array([len(m.vertices) for m in meshes], dtype=np.int64)
        out[prefix + "mesh_face_count"] = np.array([len(m.faces) for m in meshes], dtype=np.int64)
        return out

    @classmethod
    def from_arrays(cls, z, prefix: str = "fish/") -> FishDescription:
        """The description from :meth:`arrays`' keys in ``z`` (a dict or an open npz file);
        ``KeyError`` naming the first key missing."""
        names = [f.name for f in fields(cls) if f.name != "plate_mesh"]
        missing = [prefix + n for n in names if prefix + n not in z]
        if missing:
            raise KeyError(missing[0])
        values = {n: z[prefix + n] for n in names}
        values["body_length"] = float(values["body_length"])
        nv, nf = z[prefix + "mesh_vertex_count"], z[prefix + "mesh_face_count"]
        verts, faces = z[prefix + "mesh_vertices"], z[prefix + "mesh_faces"]
        ov, of = np.concatenate([[0], np.cumsum(nv)]), np.concatenate([[0], np.cumsum(nf)])
        values["plate_mesh"] = tuple(
            PlateMesh(verts[ov[p] : ov[p + 1]], faces[of[p] : of[p + 1]]) if nv[p] else None for p in range(len(nv))
        )
        return cls(**values)


def halves(plate_count: int) -> tuple[list[int], list[int]]:
    """The sides of a fish laid out as :mod:`warpfish.fish` lays it out: the first half of the
    plates the left side, the second half the right, each nose to tail; none (two empty
    sides) for an odd plate count."""
    if plate_count % 2:
        return [], []
    n = plate_count // 2
    return list(range(n)), list(range(n, 2 * n))


def _plate_mesh(vertices, faces) -> PlateMesh:
    v = np.array(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError("plate_mesh: a face refers to a vertex the mesh does not have")
    v.setflags(write=False)
    f.setflags(write=False)
    return PlateMesh(v, f)


def _read_part(path, what: str, read, z):
    """``read(z)``, or a :class:`TrajectoryError` naming ``path`` and ``what`` it lacks or that is
    inconsistent."""
    try:
        return read(z)
    except KeyError as exc:
        raise TrajectoryError(f"{path}: {what} lacks {exc.args[0]}") from None
    except ValueError as exc:
        raise TrajectoryError(f"{path}: {what} is inconsistent ({exc})") from None


def _numbers(name: str, values, dtype=None) -> np.ndarray:
    """``values`` as a numeric array (float64 with ``dtype``, else float as given), or a
    ``ValueError`` naming ``name``."""
    try:
        a = np.asarray(values, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers ({exc})") from None
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{name}: expected numbers, got {a.dtype}")
    return a


@dataclass
class Trajectory:
    """Recorded frames of ``fish_count`` copies of the fish ``fish``; arrays as in the module
    docstring (``plate_pos`` is kept float64)."""

    time: np.ndarray
    plate_pos: np.ndarray
    plate_quat: np.ndarray
    fish: FishDescription
    dt: float
    scene_json: str = "{}"
    muscle_rest_length: np.ndarray | None = None
    tank: TankLayout | None = None
    contact_depth: np.ndarray | None = None
    fish_contact: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.time = _numbers("time", self.time, np.float64)
        self.plate_pos = _numbers("plate_pos", self.plate_pos, np.float64)
        self.plate_quat = _numbers("plate_quat", self.plate_quat)
        dt = _numbers("dt", self.dt, np.float64)
        if dt.size != 1:
            raise ValueError(f"dt: expected one number (s), got shape {dt.shape}")
        self.dt = float(dt.reshape(()))
        if not isinstance(self.fish, FishDescription):
            raise TypeError(f"fish: a FishDescription, got {type(self.fish).__name__}")
        F, P = len(self.time), self.fish.plate_count
        if self.plate_pos.ndim != 4 or self.plate_pos.shape[0] != F or self.plate_pos.shape[2:] != (P, 3):
            raise ValueError(f"plate_pos: shape {self.plate_pos.shape}, expected [{F} frames, fish, {P} plates, 3]")
        if self.plate_quat.shape != self.plate_pos.shape[:3] + (4,):
            raise ValueError(f"plate_quat: shape {self.plate_quat.shape}, expected {self.plate_pos.shape[:3] + (4,)}")
        M = self.fish.muscle_count
        if self.muscle_rest_length is not None:
            self.muscle_rest_length = np.asarray(self.muscle_rest_length, dtype=np.float64)
            want = self.plate_pos.shape[:2] + (M,)
            if self.muscle_rest_length.shape != want:
                raise ValueError(f"muscle_rest_length: shape {self.muscle_rest_length.shape}, expected {want}")
        self._check_tank()
        self._check_time()
        self._check_quaternions()

    def _check_tank(self) -> None:
        """The tanks hold the fish (tanks x fish per tank of them); the contact records have one
        entry per frame and fish, finite and >= 0 (``fish_contact``: 0 or 1)."""
        shape = self.plate_pos.shape[:2]
        if self.tank is not None:
            if not isinstance(self.tank, TankLayout):
                raise TypeError(f"tank: a TankLayout, got {type(self.tank).__name__}")
            if self.tank.fish_count != shape[1]:
                raise ValueError(f"tank: {self.tank.tanks} tanks of {self.tank.fish} fish hold {self.tank.fish_count} "
                                 f"fish, the frames {shape[1]}")  # fmt: skip
        for name in ("contact_depth", "fish_contact"):
            a = getattr(self, name)
            if a is None:
                continue
            a = _numbers(name, a, np.float64 if name == "contact_depth" else None)
            if a.shape != shape:
                raise ValueError(f"{name}: shape {a.shape}, expected {shape} (frames, fish)")
            if not np.isfinite(a).all() or (a < 0).any():
                raise ValueError(f"{name}: every entry must be finite and >= 0")
            if name == "fish_contact":
                if not np.isin(a, (0, 1)).all():
                    raise ValueError("fish_contact: every entry must be 0 or 1")
                a = a.astype(np.int8)
            setattr(self, name, a)

    def _check_time(self) -> None:
        """``time``: one finite value per frame, strictly increasing; ``dt`` finite and >= 0."""
        t = self.time
        if t.ndim != 1:
            raise ValueError(f"time: expected one value per frame, got shape {t.shape}")
        if len(t) == 0:
            raise ValueError("time: no frames (a trajectory holds at least its initial state)")
        if not np.isfinite(t).all():
            raise ValueError(f"time: frame {int(np.argmax(~np.isfinite(t)))} is {t[~np.isfinite(t)][0]!r}")
        steps = np.diff(t)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise ValueError(f"time: must increase from frame to frame; frame {i + 1} is at {t[i + 1]!r} s, "
                             f"frame {i} at {t[i]!r} s")  # fmt: skip
        if not (np.isfinite(self.dt) and self.dt >= 0):
            raise ValueError(f"dt: must be a finite substep >= 0 (s), got {self.dt!r}")

    QUAT_TOLERANCE = 1e-3
    """How far from 1 the norm of a recorded quaternion may be (the kernels renormalise in
    float32: ~1e-7); farther, it is no rotation."""

    def _check_quaternions(self) -> None:
        """Every finite orientation is a unit quaternion (a non-finite one is a fish that went
        unstable: allowed here, refused by :func:`warpfish.kinematics.analyze`)."""
        norm = np.linalg.norm(self.plate_quat, axis=-1)
        bad = np.isfinite(norm) & (np.abs(norm - 1.0) > self.QUAT_TOLERANCE)
        if bad.any():
            f, n, p = np.unravel_index(int(np.argmax(bad)), bad.shape)
            raise ValueError(f"plate_quat: frame {f}, fish {n}, plate {p} is {self.plate_quat[f, n, p].tolist()} "
                             f"(norm {norm[f, n, p]:.6g}), not a unit quaternion (x, y, z, w)")  # fmt: skip

    def first_nonfinite(self) -> tuple[int, int] | None:
        """(fish, frame) of the first fish whose poses turn non-finite (by fish, then frame),
        or None if every pose is finite."""
        ok = np.isfinite(self.plate_pos).all(axis=(2, 3)) & np.isfinite(self.plate_quat).all(axis=(2, 3))  # [F, n]
        if ok.all():
            return None
        fish = int(np.argmax(~ok.all(axis=0)))
        return fish, int(np.argmax(~ok[:, fish]))

    @property
    def fish_count(self) -> int:
        return self.plate_pos.shape[1]

    @property
    def plate_names(self) -> list[str]:
        return list(self.fish.plate_names)

    @property
    def plate_size(self) -> np.ndarray:
        return self.fish.plate_size

    @property
    def body_length(self) -> float:
        return self.fish.body_length

    def save(self, path: str | Path) -> None:
        """Write ``path`` (npz) atomically (a hidden temporary file beside it, then a rename)."""
        atomic_write(path, self._write)

    def _write(self, tmp: Path) -> None:
        np.savez_compressed(
            tmp,
            format=np.asarray(FORMAT),
            time=self.time,
            plate_pos=self.plate_pos,
            plate_quat=self.plate_quat,
            dt=np.float64(self.dt),
            scene=np.asarray(self.scene_json),
            **({} if self.muscle_rest_length is None else {"muscle_rest_length": self.muscle_rest_length}),
            **({} if self.contact_depth is None else {"contact_depth": self.contact_depth}),
            **({} if self.fish_contact is None else {"fish_contact": self.fish_contact}),
            **self.fish.arrays(),
            **({} if self.tank is None else self.tank.arrays()),
        )

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save` (``allow_pickle=False``); a
        :class:`TrajectoryError` for a file that is not one, or of an older format."""
        import zipfile

        if not Path(path).is_file():  # a device or a pipe: reading it might never end
            raise TrajectoryError(f"{path}: not a readable trajectory (not a regular file)")
        if not zipfile.is_zipfile(path):
            raise TrajectoryError(f"{path}: not a readable trajectory (not an npz archive, or a truncated one)")
        with np.load(path, allow_pickle=False) as z:
            files = set(z.files)
            missing = {"time", "plate_pos", "plate_quat"} - files
            if missing:
                raise TrajectoryError(f"{path}: not a warpfish trajectory (missing {', '.join(sorted(missing))})")
            fmt = str(z["format"]) if "format" in files else None
            if fmt is None:
                raise TrajectoryError(
                    f"{path}: written by an older warpfish, without the fish's description (masses, joints, "
                    f"muscles) that this one reads; record it again with warpfish simulate"
                )
            if fmt != FORMAT:
                raise TrajectoryError(f"{path}: format {fmt!r}, this warpfish reads {FORMAT!r}")
            fish = _read_part(path, "the fish's description", FishDescription.from_arrays, z)
            tank = _read_part(path, "the tanks' layout", TankLayout.from_arrays, z)
            try:
                return cls(
                    time=z["time"],
                    plate_pos=z["plate_pos"],
                    plate_quat=z["plate_quat"],
                    fish=fish,
                    dt=z["dt"] if "dt" in files else 0.0,
                    scene_json=str(z["scene"]) if "scene" in files else "{}",
                    muscle_rest_length=z["muscle_rest_length"] if "muscle_rest_length" in files else None,
                    tank=tank,
                    contact_depth=z["contact_depth"] if "contact_depth" in files else None,
                    fish_contact=z["fish_contact"] if "fish_contact" in files else None,
                )
            except ValueError as exc:
                raise TrajectoryError(f"{path}: {exc}") from None
