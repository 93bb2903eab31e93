"""The one table of the fish's fields, numpy only: :data:`FISH_FIELDS`, as
:data:`warpfish.scene.SCHEMA` is for scenes.

Each :class:`FishField` says what one column of the fish is: its element (``plate``,
``joint``, ``muscle``, ``side``: a plate index of one side, nose to tail; ``fish``: one value
for the whole fish; ``world``: the water and gravity it swims in), its Warp dtype and the
extra dimensions of its array, its unit, and where it comes from:

- ``stored``: the fish as built, float64 on the host: a field of
  :class:`~warpfish.trajectory.FishDescription`, and so of the trajectory file (``fish/NAME``);
- otherwise ``derived_by`` names the one function that derives it (from the description, the
  scene's ``[water]``, the builder's meshes or the model's float32 arrays).

``model`` says how :class:`warpfish.Model` holds it (``"device"``: a Warp array on the
model's device; ``"host"``: a numpy array; ``None``: not at all), ``kernel`` the name of its
field in the kernels' :class:`warpfish.kernels.fish_model.FishModel` struct (``None``: the
kernels do not read it). From this table come the description's fields and checks
(:mod:`warpfish.trajectory`), the model's arrays (:meth:`warpfish.Model.from_description`),
the kernel struct (:mod:`warpfish.kernels.fish_model`) and its upload
(:attr:`warpfish.Model.kernel_model`).

Adding a per-plate quantity (for example a contact radius) is one row here, the builder's
value for it (:meth:`warpfish.builder.ModelBuilder.describe`) and the kernel code that reads
it.

The derivations reproduce the model's float32 arithmetic to the bit: the kernel constants
(:func:`warpfish.model.kernel_constants`, which needs Warp's hinge rows) are computed in
float64 from the float32 values the kernels hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .mass import body_inertia, body_mass

__all__ = [
    "ELEMENTS",
    "FISH_FIELDS",
    "FishField",
    "body_inverse_inertia",
    "body_inverse_mass",
    "drag_quadrature",
    "field",
    "fields_of",
    "friction_area",
    "plate_arrays",
]

ELEMENTS = ("plate", "joint", "muscle", "side", "fish", "world")
"""What a field has one entry per: a plate, a joint, a muscle, a plate of one side (``left``,
``right``), the fish (one value), the world (one value for every fish)."""

VECTOR_SHAPES = {"float": (), "int": (), "vec2": (2,), "vec3": (3,), "vec4": (4,), "quat": (4,), "mat33": (3, 3),
                 "transform": (7,), "str": (), "label": (), "mesh": ()}  # fmt: skip
"""A dtype's shape per entry on the host (numpy). ``label``: a joint type's name on the host
(``"fixed"``, ``"hinge"``), its :class:`~warpfish.kernels.enums.JointType` value on a device;
``mesh``: a :class:`~warpfish.trajectory.PlateMesh` or None."""


@dataclass(frozen=True)
class FishField:
    """One column of the fish (see the module docstring)."""

    name: str
    element: str
    dtype: str  # a key of VECTOR_SHAPES
    unit: str
    doc: str
    stored: bool = False  # a field of the description (and of the trajectory file)
    derived_by: str | None = None  # the dotted name of the function that derives it
    model: str | None = "device"  # "device", "host" or None
    kernel: str | None = None  # its FishModel field's name
    dims: tuple[str, ...] = ()  # extra array dimensions per entry: "L", "H" (drag points)

    def host_shape(self, count: int, sizes: dict[str, int] | None = None) -> tuple[int, ...]:
        """The numpy shape of ``count`` entries (``sizes``: the extent of each of ``dims``)."""
        extra = tuple((sizes or {})[d] for d in self.dims)
        return (count, *extra, *VECTOR_SHAPES[self.dtype])


def _f(name, element, dtype, unit, doc, **kw) -> FishField:
    return FishField(name, element, dtype, unit, doc, **kw)


_ADDED = "warpfish.mass.water_added_mass"
_PLATE_ARRAYS = "warpfish.fish_fields.plate_arrays"
_KERNEL = "warpfish.model.kernel_constants"
_LOOP = "warpfish.joint_loop.joint_loop"

FISH_FIELDS: tuple[FishField, ...] = (
    # -- plates ----------------------------------------------------------------------------
    _f("plate_names", "plate", "str", "-", "the plate's name", stored=True, model="host"),
    _f("plate_mass", "plate", "float", "kg", "the plate's own mass (gravity acts on it alone)", stored=True,
       kernel="plate_mass"),
    _f("plate_body_inv_mass", "plate", "vec3", "1/kg",
       "inverse translational mass of the plate plus the water's added mass, along the plate axes x, y (normal), z",
       derived_by="warpfish.fish_fields.body_inverse_mass", kernel="plate_inv_mass"),
    _f("plate_inertia", "plate", "mat33", "kg m^2", "the plate's own inertia about its centre of mass, plate frame",
       stored=True),
    _f("plate_body_inertia", "plate", "mat33", "kg m^2", "inertia plus the water's added inertia, plate frame",
       derived_by="warpfish.mass.body_inertia", kernel="plate_inertia"),
    _f("plate_body_inv_inertia", "plate", "mat33", "1/(kg m^2)", "the inverse of plate_body_inertia",
       derived_by="warpfish.fish_fields.body_inverse_inertia", kernel="plate_inv_inertia"),
    _f("plate_principal", "plate", "int", "-",
       "1 where the body's inertia and inverse inertia have no off-diagonal entry (principal axes), else 0",
       derived_by=_KERNEL, model=None, kernel="plate_principal"),
    _f("plate_volume", "plate", "float", "m^3", "the plate's volume (buoyancy)",
       derived_by="warpfish.builder._Plate.mass_properties", kernel="plate_volume"),
    _f("plate_cob", "plate", "vec3", "m",
       "centre of buoyancy, plate frame (the centroid of a uniform plate: its centre of mass, the origin)",
       derived_by=_PLATE_ARRAYS, kernel="plate_cob"),
    _f("drag_length", "plate", "float", "m", "plate-frame x of the drag's Gauss-Legendre points", dims=("L",),
       derived_by="warpfish.fish_fields.drag_quadrature", kernel="drag_length"),
    _f("drag_height", "plate", "float", "m", "plate-frame z of the drag's Gauss-Legendre points", dims=("H",),
       derived_by="warpfish.fish_fields.drag_quadrature", kernel="drag_height"),
    _f("drag_area", "plate", "float", "m^2", "plate area times the product of the normalised Gauss weights",
       dims=("L", "H"), derived_by="warpfish.fish_fields.drag_quadrature"),
    _f("drag_coefficient", "plate", "float", "kg/m", "1/2 rho C_D times drag_area: the pressure drag's c_ab",
       dims=("L", "H"), derived_by=_KERNEL, model=None, kernel="drag_coefficient"),
    _f("drag_mass", "plate", "vec4", "kg, kg m^2",
       "(m_n, M11, M12, M22): the body's generalised mass in the normal velocity and the angular velocities about "
       "the length and height axes", derived_by=_KERNEL, model=None, kernel="drag_mass"),
    _f("drag_spin", "plate", "vec2", "-", "the angular velocity about the normal's response to those two",
       derived_by=_KERNEL, model=None, kernel="drag_spin"),
    _f("plate_friction_area", "plate", "float", "m^2", "wetted area of both faces", derived_by=_PLATE_ARRAYS),
    _f("plate_half_extent", "plate", "vec3", "m",
       "half the plate's length, thickness and height: the contact shape, the mid-plane rectangle swept by half "
       "the thickness (kernels/tank.py)", derived_by=_PLATE_ARRAYS, kernel="plate_half_extent"),
    _f("plate_reach", "plate", "float", "m",
       "the radius about the plate's centre within which its contact shape lies, hypot(half length, half height) "
       "+ half thickness, one part in a million over (the contact tests' early-outs)", derived_by=_PLATE_ARRAYS,
       kernel="plate_reach"),
    _f("friction_coefficient", "plate", "float", "kg/m", "1/2 rho C_f times plate_friction_area",
       derived_by=_KERNEL, model=None, kernel="friction_coefficient"),
    _f("plate_added_mass", "plate", "float", "kg",
       "the water's added mass for motion along the plate normal (0 when [water] added_mass is off)",
       stored=True, derived_by=_ADDED, model="host"),
    _f("plate_added_inertia", "plate", "vec3", "kg m^2", "the water's added moments of inertia about the plate axes",
       stored=True, derived_by=_ADDED, model="host"),
    _f("plate_size", "plate", "vec3", "m", "length, thickness, height along the plate frame's x, y, z",
       stored=True, model="host"),
    _f("plate_rest", "plate", "transform", "m, -", "rest pose in the fish frame: position, quaternion xyzw",
       stored=True, model="host"),
    _f("plate_mesh", "plate", "mesh", "m", "the plate's mesh in its frame, or None for the box of plate_size",
       stored=True, model=None),
    # -- muscles ---------------------------------------------------------------------------
    _f("muscle_plate_a", "muscle", "int", "-", "plate of anchor a", stored=True, kernel="muscle_plate_a"),
    _f("muscle_plate_b", "muscle", "int", "-", "plate of anchor b", stored=True, kernel="muscle_plate_b"),
    _f("muscle_anchor_a", "muscle", "vec3", "m", "anchor a, frame of plate a", stored=True, kernel="muscle_anchor_a"),
    _f("muscle_anchor_b", "muscle", "vec3", "m", "anchor b, frame of plate b", stored=True, kernel="muscle_anchor_b"),
    _f("muscle_stiffness", "muscle", "float", "N/m", "spring stiffness", stored=True, kernel="muscle_stiffness"),
    _f("muscle_damping", "muscle", "float", "N s/m", "spring damping", stored=True, kernel="muscle_damping"),
    _f("muscle_pair", "muscle", "int", "-", "pair index, head to tail", stored=True, kernel="muscle_pair"),
    _f("muscle_sign", "muscle", "float", "-", "+1 for a-b, -1 for c-d", stored=True, kernel="muscle_sign"),
    _f("muscle_natural_length", "muscle", "float", "m", "natural length", stored=True,
       kernel="muscle_natural_length"),
    # -- joints ----------------------------------------------------------------------------
    _f("joint_type", "joint", "label", "-", "fixed or hinge (JointType)", stored=True, kernel="joint_type"),
    _f("joint_parent", "joint", "int", "-", "parent plate", stored=True, kernel="joint_parent"),
    _f("joint_child", "joint", "int", "-", "child plate", stored=True, kernel="joint_child"),
    _f("joint_anchor_parent", "joint", "vec3", "m", "anchor, parent frame", stored=True,
       kernel="joint_anchor_parent"),
    _f("joint_anchor_child", "joint", "vec3", "m", "anchor, child frame", stored=True, kernel="joint_anchor_child"),
    _f("joint_angle_sin", "joint", "vec4", "-",
       "the row that takes the hinge angle's half-angle sine from q_parent^-1 q_child", derived_by=_KERNEL,
       model=None, kernel="joint_angle_sin"),
    _f("joint_angle_cos", "joint", "vec4", "-", "the row for its cosine", derived_by=_KERNEL, model=None,
       kernel="joint_angle_cos"),
    _f("joint_axis_parent", "joint", "vec3", "-", "hinge axis (unit), parent frame", stored=True,
       kernel="joint_axis_parent"),
    _f("joint_axis_child", "joint", "vec3", "-", "hinge axis (unit), child frame", stored=True,
       kernel="joint_axis_child"),
    _f("joint_axis_column", "joint", "int", "-", "which unit vector of the plate frame joint_axis_child is, or -1",
       derived_by=_KERNEL, model=None, kernel="joint_axis_column"),
    _f("joint_stiffness", "joint", "float", "N m/rad", "hinge stiffness", stored=True, kernel="joint_stiffness"),
    _f("joint_damping", "joint", "float", "N m s/rad", "hinge damping", stored=True, kernel="joint_damping"),
    _f("joint_rel_rest", "joint", "quat", "-", "q_parent^-1 q_child at rest", stored=True),
    # -- the joint loop (warpfish.joint_loop: the layout of the direct joint solve) ---------
    _f("loop_plate", "plate", "int", "-", "the plate at each loop position", derived_by=_LOOP, model=None,
       kernel="loop_plate"),
    _f("loop_joint_type", "joint", "int", "-", "type of loop joint k (plate k to plate k + 1)", derived_by=_LOOP,
       model=None, kernel="loop_joint_type"),
    _f("loop_anchor_a", "joint", "vec3", "m", "loop joint k's anchor, frame of plate k", derived_by=_LOOP,
       model=None, kernel="loop_anchor_a"),
    _f("loop_anchor_b", "joint", "vec3", "m", "its anchor, frame of plate k + 1", derived_by=_LOOP, model=None,
       kernel="loop_anchor_b"),
    _f("loop_rel_rest", "joint", "quat", "-", "q_a^-1 q_b at rest", derived_by=_LOOP, model=None,
       kernel="loop_rel_rest"),
    _f("plate_axis", "plate", "vec3", "-", "the hinge axis in each plate's frame", derived_by=_LOOP, model=None,
       kernel="plate_axis"),
    _f("plate_axis_column", "plate", "int", "-", "which unit vector of the plate frame plate_axis is, or -1",
       derived_by=_KERNEL, model=None, kernel="plate_axis_column"),
    _f("loop_reference", "fish", "vec3", "-",
       "frame of plate loop_plate[0]: the in-plane basis's first direction", derived_by=_LOOP, model=None,
       kernel="loop_reference"),
    # -- the world -------------------------------------------------------------------------
    _f("gravity", "world", "vec3", "m/s^2", "gravitational acceleration ([world] gravity)", model="host",
       derived_by="warpfish.builder.ModelBuilder", kernel="gravity"),
    _f("water_enabled", "world", "int", "-", "1: buoyancy and drag ([water] enabled)", model="host",
       derived_by="warpfish.builder.ModelBuilder", kernel="water_enabled"),
    _f("water_density", "world", "float", "kg/m^3", "[water] density", model="host",
       derived_by="warpfish.builder.ModelBuilder", kernel="water_density"),
    _f("water_current", "world", "vec3", "m/s", "[water] current, world frame", model="host",
       derived_by="warpfish.builder.ModelBuilder", kernel="water_current"),
    # -- sides and the whole fish (the description's) ---------------------------------------
    _f("left", "side", "int", "-", "the left side's plates, nose to tail", stored=True, model=None),
    _f("right", "side", "int", "-", "the right side's plates, nose to tail", stored=True, model=None),
    _f("body_length", "fish", "float", "m", "nose to tail tip in the rest pose", stored=True, model="host"),
)  # fmt: skip
"""Every field of the fish, in the kernel struct's order where the kernels read it."""

_BY_NAME = {f.name: f for f in FISH_FIELDS}
assert len(_BY_NAME) == len(FISH_FIELDS), "field names must be unique"
assert all(f.element in ELEMENTS and f.dtype in VECTOR_SHAPES for f in FISH_FIELDS)
assert all(f.stored or f.derived_by for f in FISH_FIELDS), "a field is stored or derived"


def field(name: str) -> FishField:
    """The field called ``name`` (``KeyError`` if none)."""
    return _BY_NAME[name]


def fields_of(*, stored: bool | None = None, model: str | None | bool = False, kernel: bool = False,
              element: str | None = None) -> tuple[FishField, ...]:  # fmt: skip
    """The fields, in table order, that are ``stored`` (or not; None: either), held by the
    model as ``model`` ("device", "host"; True: either; False: whatever), read by the kernels
    (``kernel``) and of ``element``."""
    out = []
    for f in FISH_FIELDS:
        if stored is not None and f.stored != stored:
            continue
        if model is True and f.model is None or isinstance(model, str) and f.model != model:
            continue
        if kernel and f.kernel is None:
            continue
        if element is not None and f.element != element:
            continue
        out.append(f)
    return tuple(out)


# -- derivations (numpy) ------------------------------------------------------------------
def drag_quadrature(size: np.ndarray, quadrature: tuple[int, int]) -> dict[str, np.ndarray]:
    """The drag's tensor Gauss-Legendre rule over each plate's mid-plane, for plates of ``size``
    [P, 3] (m) and ``quadrature`` = (L, H) points: ``drag_length`` [P, L] (m, plate-frame x),
    ``drag_height`` [P, H] (m, z), ``drag_area`` [P, L, H] (m^2), float64."""
    size = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    nl, nh = quadrature
    gl, wl = np.polynomial.legendre.leggauss(nl)
    gh, wh = np.polynomial.legendre.leggauss(nh)
    P = len(size)
    drag_length, drag_height, drag_area = np.zeros((P, nl)), np.zeros((P, nh)), np.zeros((P, nl, nh))
    for i, (length, _, height) in enumerate(size):
        drag_length[i] = 0.5 * length * gl
        drag_height[i] = 0.5 * height * gh
        drag_area[i] = 0.25 * np.outer(wl, wh) * length * height
    return {"drag_length": drag_length, "drag_height": drag_height, "drag_area": drag_area}


def friction_area(size: np.ndarray) -> np.ndarray:
    """[P] (m^2) the wetted area of both faces of plates of ``size`` [P, 3] (m)."""
    return np.array([2.0 * s[0] * s[2] for s in np.asarray(size, dtype=np.float64).reshape(-1, 3)])


def body_inverse_mass(mass: np.ndarray, added_mass: np.ndarray) -> np.ndarray:
    """[P, 3] (1/kg, float32) the inverse of :func:`warpfish.mass.body_mass` of the plates'
    ``mass`` [P] (kg) as the kernels hold it (float32) and the water's ``added_mass`` [P] (kg):
    ``1 / m`` in float32, as the kernels would divide."""
    m32 = np.asarray(mass, dtype=np.float32)
    return np.float32(1.0) / body_mass(m32, added_mass).astype(np.float32)


def body_inverse_inertia(body_inertia: np.ndarray) -> np.ndarray:
    """[P, 3, 3] (1/(kg m^2), float64) the inverse of each plate's ``body_inertia`` [P, 3, 3]."""
    return np.linalg.inv(np.asarray(body_inertia, dtype=np.float64))


def plate_arrays(description: Any, quadrature: tuple[int, int], volume: np.ndarray) -> dict[str, np.ndarray]:
    """The model's derived per-plate arrays (host, float64 unless noted) of the fish
    ``description`` (a :class:`~warpfish.trajectory.FishDescription`), the drag's
    ``quadrature`` (``[water] quadrature``) and the plates' ``volume`` [P] (m^3, from their
    meshes): the body's inverse mass (float32) and inertia with the description's added mass,
    the drag quadrature, the wetted area and the centre of buoyancy (the plate frame's origin:
    the centroid of a uniform plate's displaced volume is its centre of mass)."""
    d = description
    inertia = body_inertia(d.plate_inertia, d.plate_added_inertia)
    half = 0.5 * np.asarray(d.plate_size, dtype=np.float64).reshape(-1, 3)
    out = {
        "plate_body_inv_mass": body_inverse_mass(d.plate_mass, d.plate_added_mass),
        "plate_body_inertia": inertia,
        "plate_body_inv_inertia": body_inverse_inertia(inertia),
        "plate_volume": np.asarray(volume, dtype=np.float64),
        "plate_cob": np.zeros((d.plate_count, 3)),
        "plate_friction_area": friction_area(d.plate_size),
        "plate_half_extent": half,
        "plate_reach": (np.hypot(half[:, 0], half[:, 2]) + half[:, 1]) * (1.0 + 1e-6),
    }
    out.update(drag_quadrature(d.plate_size, quadrature))
    return out
