"""USD export of trajectories, for usdview, Omniverse, Blender and Houdini.

Stage: upAxis Z, metersPerUnit 1, kilogramsPerUnit 1, time code = frame index (0 ..
frames-1), timeCodesPerSecond = framesPerSecond = the export fps exactly (a trajectory's rate
is snapped to a simple fraction where it is one to 1e-6: 100, 50, 12.5, 30000/1001),
defaultPrim ``/World``. Plates are meshes in the plate frame (centred on the centre of mass):
a box plate is 6 quads on 24 vertices with face-varying normals, so that viewers shade it flat;
a plate from a mesh file keeps its vertices, with face-varying normals smoothed only across
edges under 30 degrees. Colours tell fish from fish (hue) and left from right (left lighter):
one ``UsdPreviewSurface`` material per fish and side (``/World/Looks``) bound to the plate
meshes with ``UsdShade.MaterialBindingAPI``, and the same colour as ``displayColor``. Lights
are ``UsdLux.SphereLight`` prims (``/World/Lights``), animated when they move.

Two layouts (``auto`` picks ``prims`` up to 16 fish, else ``instancer``):

- ``prims``: ``/World/Fish_000/L1`` ... one Mesh per plate, named after the plate, with
  time-sampled ``translate`` and ``orient``, for small exports edited plate by plate; a fish
  whose state turns non-finite is made invisible from that frame on (its last finite pose is
  held).
- ``instancer``: one ``UsdGeom.PointInstancer`` ``/World/Fish`` with time-sampled
  ``positions``, ``orientations`` (half precision, the attribute Blender and other readers use)
  and ``orientationsf`` (float, which usd-core prefers when both are there) and ``extent``
  authored from numpy arrays in bulk (``Vt.*Array.FromNumpy``, one frame at a time, so that no
  second copy of the whole trajectory is made), ``invisibleIds`` listing the instances of fish
  that are non-finite. Blender ignores per-instance primvars, so colour lives in the prototypes:
  one set of 12 plate prototypes per colour group (``Prototypes/Colour_000/L1`` ...), one group
  per fish up to :data:`MAX_COLOUR_GROUPS`, beyond that fish ``k`` shares group ``k % 64``.

Tanks (``traj.tank``, :class:`warpfish.tank.TankLayout`): the tanks of a batch share world
coordinates (they overlap; they never interact), so for viewing tank ``k`` of the exported tanks
is moved by an offset on a grid (:func:`tank_offsets`: ``ceil(sqrt(T))`` columns along +X, rows
along -Y, spacing the tank's size plus :data:`TANK_MARGIN` of its larger horizontal extent; one
tank: no offset), its walls, obstacles and fish alike. ``/World/Tanks/tank_0007`` (an Xform
whose translate is the offset, also its ``warpfish:offset`` attribute) holds tank 7's ``Floor``
and ``Walls`` (meshes of a unit box or cylinder, open at the top, scaled to ``size`` about
``centre``), its posts ``Post_000`` ... (``UsdGeom.Cylinder``, axis Z) and spheres
``Sphere_000`` ... (``UsdGeom.Sphere``); their own transforms are world (simulation)
coordinates. Prims layout: ``/World/Fish_012`` carries its tank's offset as its translate;
instancer layout: the offset is added to ``positions``. ``/World``'s customData
``warpfish:tanks`` says the grid; a reader undoes it by subtracting the offset of the fish's
tank (``warpfish:tank`` on the fish prim, ``warpfish:fishTank`` [fish] on the instancer).

An optional physics layer (``<name>.physics.usda`` beside the file) describes one fish with
UsdPhysics (RigidBodyAPI, MassAPI, RevoluteJoint, FixedJoint) for inspection; it is never
mixed into the playback layer. Files are written to a temporary name and renamed, so a failed
export leaves no partial file.
"""

from __future__ import annotations

import colorsys
import json
import math
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from .outputs import atomic_path
from .trajectory import Trajectory

__all__ = [
    "ExportError",
    "ExportInfo",
    "LAYOUTS",
    "MAX_COLOUR_GROUPS",
    "TANK_MARGIN",
    "export_usd",
    "fish_colours",
    "frame_rate",
    "tank_offsets",
]

LAYOUTS = ("auto", "prims", "instancer")
AUTO_PRIMS_MAX_FISH = 16
MAX_COLOUR_GROUPS = 64  # instancer: prototype sets (12 meshes, 2 materials each) with a colour of their own
RATE_DENOMINATORS = (1, 2, 3, 4, 5, 6, 8, 10, 1001)  # frame_rate snaps to n / d for these d
SMOOTH_ANGLE_DEG = 30.0  # mesh-file plates: corner normals average across gentler edges only
TANK_MARGIN = 0.25
"""The gap between neighbouring tanks of the viewing grid, as a fraction of a tank's larger
horizontal extent (``max(size[0], size[1])``)."""
TANK_SEGMENTS = 64  # sides of a cylinder tank's wall and floor
WALL_OPACITY = 0.2  # the walls' UsdPreviewSurface opacity (and displayOpacity): the fish show through
WALL_COLOUR = (0.55, 0.75, 0.85)
FLOOR_COLOUR = (0.72, 0.66, 0.52)
OBSTACLE_COLOUR = (0.42, 0.38, 0.34)


class ExportError(ValueError):
    """The export cannot be done as asked (bad layout, selection, path...)."""


@dataclass
class ExportInfo:
    path: Path
    layout: str
    frames: int
    fish: int
    physics_path: Path | None = None
    tanks: int = 0  # tanks drawn (0: the trajectory has no tanks)


def fish_colours(n_fish: int, n_plates: int, left: np.ndarray | None = None) -> np.ndarray:
    """[n_fish, n_plates, 3] linear RGB in 0..1: a hue per fish (golden-ratio steps, fish ``k``
    of the export gets hue ``0.618 k mod 1``), left plates lighter than right ones (``left``
    [n_plates] bool, the fish description's ``is_left``; default the first half). These are the
    materials' ``diffuseColor`` and the meshes' ``displayColor``."""
    left = np.arange(n_plates) < n_plates // 2 if left is None else np.asarray(left, dtype=bool)
    out = np.zeros((n_fish, n_plates, 3))
    for f in range(n_fish):
        h = (0.61803398875 * f) % 1.0
        out[f, left] = colorsys.hls_to_rgb(h, 0.65, 0.75)
        out[f, ~left] = colorsys.hls_to_rgb(h, 0.35, 0.75)
    return out


def frame_rate(time: np.ndarray) -> float:
    """Frames per second of frame times ``time`` [F] (s): ``(F - 1) / (t[-1] - t[0])`` when the
    frames are evenly spaced (else ``1 / median(diff(t))``), snapped to the nearest rate
    ``n / d`` with ``d`` in :data:`RATE_DENOMINATORS` (whole rates first, then halves ...,
    then NTSC's n / 1001) that is within 1e-6 of it: 100.0, 50.0 and 30000 / 1001 come out
    exactly, not 99.99999999999991. 30.0 for fewer than two frames."""
    t = np.asarray(time, dtype=np.float64)
    if len(t) < 2:
        return 30.0
    dt = np.diff(t)
    med = float(np.median(dt))
    if not np.isfinite(med) or med <= 0:
        raise ExportError(f"frame times must increase (median step {med} s)")
    even = np.all(np.abs(dt - med) <= 1e-3 * med)
    est = (len(t) - 1) / (t[-1] - t[0]) if even else 1.0 / med
    for d in RATE_DENOMINATORS:
        n = round(est * d)
        if n > 0 and abs(n / d - est) <= 1e-6 * est:
            return n / d
    return float(est)


def _frame_indices(time: np.ndarray, fps: float | None) -> tuple[np.ndarray, float]:
    """Trajectory frame index of each exported frame, and the export rate (frames/s)."""
    if len(time) < 2:
        return np.arange(len(time)), float(fps or 30.0)
    src = frame_rate(time)
    if fps is None:
        return np.arange(len(time)), src
    if fps <= 0 or not np.isfinite(fps):
        raise ExportError(f"--fps must be > 0, got {fps}")
    t = np.arange(0.0, time[-1] - time[0] + 1e-9, 1.0 / fps)
    return np.clip(np.round(t * src).astype(int), 0, len(time) - 1), float(fps)


@contextmanager
def _new_stage(path: Path, root: str):
    """A new stage (Z up, SI units, defaultPrim ``root``) written to a temporary file beside
    ``path`` and renamed onto it when the block ends without an error."""
    from pxr import Usd, UsdGeom, UsdPhysics

    with atomic_path(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
        stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, root).GetPrim())
        yield stage
        stage.GetRootLayer().Save()


@dataclass
class _PlateGeometry:
    """A plate's mesh in the plate frame (m): ``points`` [V, 3], ``counts`` [faces] (vertices
    per face), ``indices`` [sum(counts)] and face-varying ``normals`` [sum(counts), 3]."""

    points: np.ndarray
    counts: np.ndarray
    indices: np.ndarray
    normals: np.ndarray


def _box_geometry(size: np.ndarray) -> _PlateGeometry:
    """A box of extents ``size`` [3] (m) centred on the origin: 6 outward quads on 24 vertices
    (4 per face, none shared), each corner carrying its face's normal."""
    h = 0.5 * np.asarray(size, dtype=np.float64)
    points, normals = [], []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            # (u, v) corners counter-clockwise seen from outside: u x v = +axis
            corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)] if sign > 0 else [(-1, -1), (-1, 1), (1, 1), (1, -1)]
            for cu, cv in corners:
                p = np.zeros(3)
                p[axis], p[u], p[v] = sign * h[axis], cu * h[u], cv * h[v]
                points.append(p)
                normals.append(n)
    return _PlateGeometry(np.array(points), np.full(6, 4), np.arange(24), np.array(normals))


def _vertex_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """[n_vertices, k] the faces at each vertex of triangles ``faces`` [F, 3], padded with -1
    (numpy only: trimesh's ``vertex_faces`` needs scipy)."""
    v = faces.ravel()
    order = np.argsort(v, kind="stable")
    counts = np.bincount(v, minlength=n_vertices)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = np.full((n_vertices, max(int(counts.max(initial=0)), 1)), -1, dtype=np.int64)
    vs = v[order]
    out[vs, np.arange(len(v)) - start[vs]] = order // 3
    return out


def _mesh_geometry(mesh: trimesh.Trimesh) -> _PlateGeometry:
    """A mesh file's triangles with its own vertices; each corner's normal is the area-weighted
    mean of the normals of the faces at that vertex within :data:`SMOOTH_ANGLE_DEG` of the
    corner's face (flat across sharp edges, smooth across gentle ones)."""
    faces = np.asarray(mesh.faces, dtype=np.int64)
    fn = np.asarray(mesh.face_normals, dtype=np.float64)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    vf = _vertex_faces(faces, len(mesh.vertices))  # [V, max faces per vertex], -1 padded
    around = vf[faces]  # [F, 3, k] faces at each corner's vertex
    valid = around >= 0
    nb = fn[np.where(valid, around, 0)]  # [F, 3, k, 3]
    close = valid & (np.einsum("fckd,fd->fck", nb, fn) >= np.cos(np.radians(SMOOTH_ANGLE_DEG)))
    w = np.where(close, area[np.where(valid, around, 0)], 0.0)
    n = np.einsum("fck,fckd->fcd", w, nb)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
    return _PlateGeometry(np.asarray(mesh.vertices), np.full(len(faces), 3), faces.ravel(), n.reshape(-1, 3))


def _plate_meshes(traj: Trajectory) -> list[_PlateGeometry]:
    """Each plate's mesh as the trajectory's fish description stores it (a mesh file's, centred
    on the centre of mass as the simulation's plate frame), else the box of the plate's size."""
    out = []
    for p, mesh in enumerate(traj.fish.plate_mesh):
        if mesh is None:
            out.append(_box_geometry(traj.plate_size[p]))
        else:
            out.append(_mesh_geometry(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)))
    return out


def _define_mesh(stage, path: str, geo: _PlateGeometry, colour=None, material=None):
    """A ``UsdGeom.Mesh`` at ``path`` (no subdivision, face-varying normals, extent), with
    ``displayColor`` ``colour`` [3] and bound to ``material`` (a ``UsdShade.Material``) if given."""
    from pxr import UsdGeom, UsdShade, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    pts = np.asarray(geo.points, dtype=np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(geo.counts, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(geo.indices, dtype=np.int32)))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(geo.normals, dtype=np.float32)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(axis=0), pts.max(axis=0)])))
    if colour is not None:
        mesh.CreateDisplayColorAttr(Vt.Vec3fArray.FromNumpy(np.asarray([colour], dtype=np.float32)))
    if material is not None:
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return mesh


def _define_material(stage, path: str, colour: np.ndarray, opacity: float = 1.0, roughness: float = 0.45):
    """A ``UsdShade.Material`` at ``path`` whose surface is a ``UsdPreviewSurface`` of
    ``diffuseColor`` ``colour`` [3] (linear RGB), ``roughness``, not metallic, of ``opacity``
    (authored only below 1)."""
    from pxr import Gf, Sdf, UsdShade

    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*(float(c) for c in colour)))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(roughness))
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    if opacity < 1.0:
        shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(float(opacity))
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat


def _side_materials(stage, name: str, colours: np.ndarray, is_left: np.ndarray) -> list:
    """The materials of one fish (or colour group) ``name``, one per plate: ``/World/Looks/
    <name>_L`` for the left plates (``is_left`` [plates]) of ``colours`` [plates, 3],
    ``<name>_R`` for the right."""
    first_left, first_right = int(np.argmax(is_left)), int(np.argmax(~is_left))
    left = _define_material(stage, f"/World/Looks/{name}_L", colours[first_left])
    right = _define_material(stage, f"/World/Looks/{name}_R", colours[first_right])
    return [left if is_left[p] else right for p in range(len(colours))]


def _finite_frames(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """[F, N] True while fish n's state is finite (and stays so from then on it is False)."""
    ok = np.isfinite(pos).all(axis=(2, 3)) & np.isfinite(quat).all(axis=(2, 3))
    return np.logical_and.accumulate(ok, axis=0)


def export_usd(
    traj: Trajectory,
    path: str | Path,
    *,
    fps: float | None = None,
    layout: str = "auto",
    fish: np.ndarray | None = None,
    lights: np.ndarray | None = None,
    physics: bool = False,
    tank_grid: bool = True,
) -> ExportInfo:
    """Write ``traj`` to ``path`` (.usd, .usda or .usdc). ``fps``: export rate (frames/s;
    default the trajectory's own, :func:`frame_rate`); ``fish``: indices to export (default
    all); ``lights`` [L, 3] or [frames_of_traj, L, 3] (m, world; never moved with the tanks);
    ``physics``: also write the UsdPhysics layer ``<stem>.physics.usda``. A trajectory with
    tanks gets the tanks of the exported fish drawn (``/World/Tanks``), each with its fish moved
    by its place on the viewing grid (:func:`tank_offsets`; ``tank_grid=False``: no offsets,
    the tanks overlap as simulated). Returns what was written."""
    from pxr import Gf, UsdLux

    if layout not in LAYOUTS:
        raise ExportError(f"unknown layout {layout!r} (choose from {', '.join(LAYOUTS)})")
    path = Path(path)
    if path.suffix not in (".usd", ".usda", ".usdc"):
        raise ExportError(f"{path}: the file name must end in .usd, .usda or .usdc")
    if not path.parent.exists() or not os.access(path.parent, os.W_OK):
        raise ExportError(f"{path}: cannot write into {path.parent} (missing or not writable)")
    sel = np.arange(traj.fish_count) if fish is None else np.asarray(fish, dtype=np.int64)
    idx, fps = _frame_indices(traj.time, fps)
    n_fish, n_plates, n_frames = len(sel), len(traj.plate_names), len(idx)
    if layout == "auto":
        layout = "prims" if n_fish <= AUTO_PRIMS_MAX_FISH else "instancer"
    if np.array_equal(sel, np.arange(traj.fish_count)):  # every fish: no copy of the trajectory
        alive = _finite_frames(traj.plate_pos, traj.plate_quat)[idx]  # [frames, fish]
    else:
        alive = _finite_frames(traj.plate_pos[:, sel], traj.plate_quat[:, sel])[idx]

    tanks = _exported_tanks(traj.tank, sel, tank_grid)

    with _new_stage(path, "/World") as stage:
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(max(0, n_frames - 1))
        stage.GetDefaultPrim().SetCustomDataByKey("warpfish:scene", traj.scene_json)
        colours = fish_colours(n_fish, n_plates, traj.fish.is_left)
        if tanks is not None:
            _author_tanks(stage, traj.tank, tanks)
        if layout == "prims":
            _author_prims(stage, traj, sel, idx, alive, colours, tanks)
        else:
            _author_instancer(stage, traj, sel, idx, alive, colours, tanks)
        if lights is not None:
            L = np.asarray(lights, dtype=np.float64)
            for k in range(L.shape[-2]):
                light = UsdLux.SphereLight.Define(stage, f"/World/Lights/Light_{k:03d}")
                light.CreateRadiusAttr(0.02)
                light.CreateIntensityAttr(3000.0)
                op = light.AddTranslateOp()
                if L.ndim == 2:
                    op.Set(Gf.Vec3d(*L[k]))
                else:
                    for t, i in enumerate(idx):
                        op.Set(Gf.Vec3d(*L[i, k]), t)
    phys = _write_physics_layer(traj, path) if physics else None
    return ExportInfo(path, layout, n_frames, n_fish, phys, 0 if tanks is None else len(tanks.number))


def tank_offsets(count: int, size) -> np.ndarray:
    """[count, 3] (m) the viewing grid's offset of each of ``count`` tanks of inner extents
    ``size`` [3] (m): ``ceil(sqrt(count))`` columns, tank ``j`` in column ``j % columns``
    (along +X) and row ``j // columns`` (along -Y), neighbours ``size[:2] + TANK_MARGIN *
    max(size[0], size[1])`` apart, no vertical offset; tank 0 (and so a single tank) is not
    moved."""
    columns = max(1, math.ceil(math.sqrt(count)))
    spacing = _grid_spacing(size)
    j = np.arange(count)
    out = np.zeros((count, 3))
    out[:, 0] = (j % columns) * spacing[0]
    out[:, 1] = -(j // columns) * spacing[1]
    return out


def _grid_spacing(size) -> np.ndarray:
    """[2] (m) the viewing grid's spacing along X and Y for tanks of inner extents ``size`` [3]."""
    size = np.asarray(size, dtype=np.float64).reshape(3)
    return size[:2] + TANK_MARGIN * max(size[0], size[1])


@dataclass
class _Tanks:
    """The tanks of an export: ``number`` [T] their places in the batch (``f // fish``),
    ``offset`` [T, 3] (m) their viewing offsets, ``of_fish`` [exported fish] each exported
    fish's row in these, ``columns`` of the grid."""

    number: np.ndarray
    offset: np.ndarray
    of_fish: np.ndarray
    columns: int


def _exported_tanks(tank, sel: np.ndarray, grid: bool) -> _Tanks | None:
    """The tanks holding the fish ``sel`` (in batch order), laid out on the viewing grid."""
    if tank is None:
        return None
    number, of_fish = np.unique(np.asarray(sel) // tank.fish, return_inverse=True)
    offset = tank_offsets(len(number), tank.size)
    if not grid:
        offset[:] = 0.0
    return _Tanks(number, offset, of_fish.reshape(-1), max(1, math.ceil(math.sqrt(len(number)))))


def _oriented_quads(quads: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """``quads`` [Q, 4, 3] with each quad's corners reordered so that it faces ``normals``
    [Q, 3] (counter-clockwise seen from that side, USD's right-handed orientation)."""
    out = quads.copy()
    for q, n in zip(out, normals, strict=True):
        if np.dot(np.cross(q[1] - q[0], q[2] - q[0]), n) < 0:
            q[:] = q[::-1]
    return out


def _wall_meshes(walls: str) -> tuple[_PlateGeometry, _PlateGeometry]:
    """(floor, walls) of a unit tank (box: the cube [-0.5, 0.5]^3; cylinder: diameter 1 and
    height 1 about the origin), facing into the water, open at the top; scaled to the tank's
    size by the prims' own transforms."""
    if walls == "box":
        floor = np.array([[[-0.5, -0.5, -0.5], [0.5, -0.5, -0.5], [0.5, 0.5, -0.5], [-0.5, 0.5, -0.5]]])
        sides, inward = [], []
        for axis in (0, 1):
            other = 1 - axis
            for sign in (-1.0, 1.0):
                corners = np.zeros((4, 3))
                corners[:, axis] = 0.5 * sign
                corners[:, other] = [-0.5, 0.5, 0.5, -0.5]
                corners[:, 2] = [-0.5, -0.5, 0.5, 0.5]
                n = np.zeros(3)
                n[axis] = -sign
                sides.append(corners)
                inward.append(n)
        floor = _oriented_quads(floor, np.array([[0.0, 0.0, 1.0]]))[0]
        quads = _oriented_quads(np.array(sides), np.array(inward))
        fn = np.repeat(np.array(inward), 4, axis=0)
        return (
            _PlateGeometry(floor, np.array([4]), np.arange(4), np.tile([0.0, 0.0, 1.0], (4, 1))),
            _PlateGeometry(quads.reshape(-1, 3), np.full(4, 4), np.arange(16), fn),
        )
    a = 2 * np.pi * np.arange(TANK_SEGMENTS) / TANK_SEGMENTS
    ring = np.stack([0.5 * np.cos(a), 0.5 * np.sin(a)], axis=1)
    floor_pts = np.column_stack([ring, np.full(TANK_SEGMENTS, -0.5)])  # counter-clockwise from above: faces +z
    floor = _PlateGeometry(floor_pts, np.array([TANK_SEGMENTS]), np.arange(TANK_SEGMENTS),
                           np.tile([0.0, 0.0, 1.0], (TANK_SEGMENTS, 1)))  # fmt: skip
    pts = np.concatenate([np.column_stack([ring, np.full(TANK_SEGMENTS, z)]) for z in (-0.5, 0.5)])
    i = np.arange(TANK_SEGMENTS)
    nxt = (i + 1) % TANK_SEGMENTS
    # counter-clockwise seen from the axis: (bottom i, top i, top i+1, bottom i+1)
    indices = np.stack([i, i + TANK_SEGMENTS, nxt + TANK_SEGMENTS, nxt], axis=1).ravel()
    inward = -np.column_stack([np.cos(a), np.sin(a), np.zeros(TANK_SEGMENTS)])
    return floor, _PlateGeometry(pts, np.full(TANK_SEGMENTS, 4), indices, inward[indices % TANK_SEGMENTS])


def _author_tanks(stage, tank, tanks: _Tanks) -> None:
    """``/World/Tanks/tank_NNNN`` for each exported tank: an Xform translated by its viewing
    offset, holding its floor and walls, posts and spheres in world (simulation) coordinates;
    the grid in ``/World``'s customData ``warpfish:tanks``."""
    from pxr import Gf, Sdf, UsdGeom, Vt

    UsdGeom.Xform.Define(stage, "/World/Tanks")
    looks = {
        "walls": _define_material(stage, "/World/Looks/Tank_Walls", np.array(WALL_COLOUR), WALL_OPACITY, 0.1),
        "floor": _define_material(stage, "/World/Looks/Tank_Floor", np.array(FLOOR_COLOUR), 1.0, 0.9),
        "obstacle": _define_material(stage, "/World/Looks/Tank_Obstacle", np.array(OBSTACLE_COLOUR), 1.0, 0.7),
    }
    walls = _wall_meshes(tank.walls) if tank.walls != "none" else None
    bottom, top = tank.post_span
    stage.GetDefaultPrim().SetCustomDataByKey(
        "warpfish:tanks",
        {
            "fishPerTank": int(tank.fish),
            "walls": tank.walls,
            "centre": Gf.Vec3d(*tank.centre),
            "size": Gf.Vec3d(*tank.size),
            "columns": int(tanks.columns),
            "spacing": Gf.Vec2d(*(_grid_spacing(tank.size) if tanks.offset.any() else (0.0, 0.0))),
            "tanks": Vt.IntArray([int(k) for k in tanks.number]),
            "offsets": Vt.Vec3dArray([Gf.Vec3d(*o) for o in tanks.offset]),
            "note": "world = simulation + the offset of the fish's tank (/World/Tanks/tank_NNNN's translate)",
        },
    )
    for j, k in enumerate(tanks.number):
        root = f"/World/Tanks/tank_{k:04d}"
        x = UsdGeom.Xform.Define(stage, root)
        x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*tanks.offset[j]))
        prim = x.GetPrim()
        prim.CreateAttribute("warpfish:offset", Sdf.ValueTypeNames.Double3, custom=True).Set(Gf.Vec3d(*tanks.offset[j]))
        prim.CreateAttribute("warpfish:tank", Sdf.ValueTypeNames.Int, custom=True).Set(int(k))
        prim.CreateAttribute("warpfish:index", Sdf.ValueTypeNames.Int, custom=True).Set(int(tank.index[k]))
        if walls is not None:
            for name, geo, look in (("Floor", walls[0], "floor"), ("Walls", walls[1], "walls")):
                mesh = _define_mesh(stage, f"{root}/{name}", geo, None, looks[look])
                mesh.CreateDoubleSidedAttr(True)
                colour = FLOOR_COLOUR if look == "floor" else WALL_COLOUR
                mesh.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*colour)]))
                if look == "walls":
                    mesh.CreateDisplayOpacityAttr(Vt.FloatArray([WALL_OPACITY]))
                mesh.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*tank.centre))
                mesh.AddScaleOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*tank.size))
        for c, (cx, cy, r) in enumerate(tank.cylinders[k]):
            if r <= 0.0:
                continue  # an unused slot (a trial with fewer posts than the batch's widest)
            post = UsdGeom.Cylinder.Define(stage, f"{root}/Post_{c:03d}")
            post.CreateAxisAttr(UsdGeom.Tokens.z)
            post.CreateRadiusAttr(float(r))
            post.CreateHeightAttr(top - bottom)
            post.CreateExtentAttr([Gf.Vec3f(-r, -r, -0.5 * (top - bottom)), Gf.Vec3f(r, r, 0.5 * (top - bottom))])
            post.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*OBSTACLE_COLOUR)]))
            post.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(cx, cy, 0.5 * (bottom + top)))
            _bind(post, looks["obstacle"])
        for b, (sx, sy, sz, r) in enumerate(tank.spheres[k]):
            ball = UsdGeom.Sphere.Define(stage, f"{root}/Sphere_{b:03d}")
            ball.CreateRadiusAttr(float(r))
            ball.CreateExtentAttr([Gf.Vec3f(-r, -r, -r), Gf.Vec3f(r, r, r)])
            ball.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*OBSTACLE_COLOUR)]))
            ball.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(sx, sy, sz))
            _bind(ball, looks["obstacle"])


def _bind(gprim, material) -> None:
    from pxr import UsdShade

    UsdShade.MaterialBindingAPI.Apply(gprim.GetPrim()).Bind(material)


def _author_prims(stage, traj, sel, idx, alive, colours, tanks: _Tanks | None = None) -> None:
    from pxr import Gf, Sdf, UsdGeom

    meshes = _plate_meshes(traj)
    for j, f in enumerate(sel):
        root = UsdGeom.Xform.Define(stage, f"/World/Fish_{f:03d}")
        if tanks is not None:  # the fish's tank's viewing offset; its plates keep world poses
            t = tanks.of_fish[j]
            root.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*tanks.offset[t]))
            tank_attr = root.GetPrim().CreateAttribute("warpfish:tank", Sdf.ValueTypeNames.Int, custom=True)
            tank_attr.Set(int(tanks.number[t]))
        vis = root.CreateVisibilityAttr()
        dead = np.where(~alive[:, j])[0]
        vis.Set(UsdGeom.Tokens.inherited, 0)
        if dead.size:
            vis.Set(UsdGeom.Tokens.invisible, int(dead[0]))
        mats = _side_materials(stage, f"Fish_{f:03d}", colours[j], traj.fish.is_left)
        for p, name in enumerate(traj.plate_names):
            # the mesh itself carries the plate's name and pose: readers that merge a
            # transform into its only child (Blender) would otherwise lose the name
            x = _define_mesh(stage, f"/World/Fish_{f:03d}/{name}", meshes[p], colours[j, p], mats[p])
            t_op = x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
            q_op = x.AddOrientOp(UsdGeom.XformOp.PrecisionFloat)
            last = 0
            for t, i in enumerate(idx):
                if alive[t, j]:
                    last = i
                pos, q = traj.plate_pos[last, f, p], traj.plate_quat[last, f, p]
                t_op.Set(Gf.Vec3d(*pos), t)
                q_op.Set(Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])), t)


def _instances_extent(pos: np.ndarray, quat: np.ndarray, box_c: np.ndarray, box_h: np.ndarray) -> np.ndarray:
    """[2, 3] (min, max) world box (m) of instances at ``pos`` [N, 3] turned by ``quat`` [N, 4]
    (x, y, z, w) whose prototypes' boxes have centres ``box_c`` [N, 3] and half extents
    ``box_h`` [N, 3] in the plate frame: per axis i, centre ``pos_i + R_i . c`` and half extent
    ``|R_i| . h``, the exact box of the turned boxes (as ``ComputeExtentAtTime``), row by row of
    the rotation matrix R (no [N, 3, 3] array)."""
    x, y, z, w = quat.T
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz, wx, wy, wz = s * x * y, s * x * z, s * y * z, s * w * x, s * w * y, s * w * z
    rows = (
        (1 - yy - zz, xy - wz, xz + wy),
        (xy + wz, 1 - xx - zz, yz - wx),
        (xz - wy, yz + wx, 1 - xx - yy),
    )
    out = np.empty((2, 3), dtype=np.float64)
    centred = not box_c.any()  # box plates: the prototype box is centred on the plate frame
    for i, (r0, r1, r2) in enumerate(rows):
        centre = pos[:, i] if centred else pos[:, i] + r0 * box_c[:, 0] + r1 * box_c[:, 1] + r2 * box_c[:, 2]
        half = np.abs(r0) * box_h[:, 0] + np.abs(r1) * box_h[:, 1] + np.abs(r2) * box_h[:, 2]
        out[0, i], out[1, i] = (centre - half).min(), (centre + half).max()
    return out


def _author_instancer(stage, traj, sel, idx, alive, colours, tanks: _Tanks | None = None) -> None:
    from pxr import Sdf, UsdGeom, Vt

    n_fish, n_plates = len(sel), len(traj.plate_names)
    n_groups = min(n_fish, MAX_COLOUR_GROUPS)
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Fish")
    meshes = _plate_meshes(traj)
    protos = []
    for g in range(n_groups):
        mats = _side_materials(stage, f"Colour_{g:03d}", colours[g], traj.fish.is_left)
        for p, name in enumerate(traj.plate_names):
            path = f"/World/Fish/Prototypes/Colour_{g:03d}/{name}"
            protos.append(_define_mesh(stage, path, meshes[p], colours[g, p], mats[p]).GetPath())
    inst.CreatePrototypesRel().SetTargets(protos)
    group = np.arange(n_fish, dtype=np.int32) % n_groups
    proto_idx = (group[:, None] * n_plates + np.arange(n_plates, dtype=np.int32)[None, :]).ravel()
    inst.CreateProtoIndicesAttr(Vt.IntArray.FromNumpy(proto_idx.astype(np.int32)))
    inst.CreateIdsAttr(Vt.Int64Array.FromNumpy(np.arange(n_fish * n_plates, dtype=np.int64)))
    # the exact per-fish colour, for readers that take instance primvars (Hydra); the bound
    # prototype materials carry it (to MAX_COLOUR_GROUPS fish) for the readers that do not
    pv = UsdGeom.PrimvarsAPI(inst).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex)
    pv.Set(Vt.Vec3fArray.FromNumpy(colours.reshape(-1, 3).astype(np.float32)))
    # each instance's prototype box (centre and half extents in the plate frame) for the extent
    lo = np.array([np.asarray(m.points).min(axis=0) for m in meshes])
    hi = np.array([np.asarray(m.points).max(axis=0) for m in meshes])
    box_c = np.tile(0.5 * (lo + hi), (n_fish, 1)).astype(np.float32)
    box_h = np.tile(0.5 * (hi - lo), (n_fish, 1)).astype(np.float32)
    pos_attr = inst.CreatePositionsAttr()
    rot_attr = inst.CreateOrientationsAttr()
    rotf_attr = inst.CreateOrientationsfAttr()
    ext_attr = inst.CreateExtentAttr()
    inv_attr = inst.CreateInvisibleIdsAttr()
    ids = np.arange(n_fish * n_plates, dtype=np.int64).reshape(n_fish, n_plates)
    shift = None  # [fish x plates, 3] the tanks' viewing offsets, added to the positions
    if tanks is not None:
        attr = inst.GetPrim().CreateAttribute("warpfish:fishTank", Sdf.ValueTypeNames.IntArray, custom=True)
        attr.Set(Vt.IntArray.FromNumpy(tanks.number[tanks.of_fish].astype(np.int32)))
        if tanks.offset.any():
            shift = np.repeat(tanks.offset[tanks.of_fish], n_plates, axis=0)
    last_dead = None
    for t, i in enumerate(idx):
        if shift is None:
            pos = np.asarray(traj.plate_pos[i, sel], dtype=np.float32).reshape(-1, 3)
        else:  # the offset in float64, then rounded once
            pos = (np.asarray(traj.plate_pos[i, sel]).reshape(-1, 3) + shift).astype(np.float32)
        quat = np.asarray(traj.plate_quat[i, sel], dtype=np.float32).reshape(-1, 4)
        dead = ~alive[t]
        bad = np.repeat(dead, n_plates)
        if dead.any():  # hidden instances still need finite values
            pos[bad] = 0.0
            quat[bad] = (0.0, 0.0, 0.0, 1.0)
        pos_attr.Set(Vt.Vec3fArray.FromNumpy(pos), t)
        rotf_attr.Set(Vt.QuatfArray.FromNumpy(quat), t)
        rot_attr.Set(Vt.QuathArray.FromNumpy(quat.astype(np.float16)), t)
        if not dead.any():
            ext = _instances_extent(pos, quat, box_c, box_h)
        elif not dead.all():
            ok = ~bad
            ext = _instances_extent(pos[ok], quat[ok], box_c[ok], box_h[ok])
        else:
            ext = np.zeros((2, 3))
        ext_attr.Set(Vt.Vec3fArray.FromNumpy(ext.astype(np.float32)), t)
        key = tuple(np.where(dead)[0])
        if key != last_dead:
            inv_attr.Set(Vt.Int64Array.FromNumpy(ids[dead].ravel()), t)
            last_dead = key


def _gravity(scene_json: str) -> float:
    """|g| (m/s^2) of the trajectory's scene (``[world] gravity``), 9.81 where it has none."""
    try:
        g = json.loads(scene_json)["world"]["gravity"]
        return float(np.linalg.norm(np.asarray(g, dtype=np.float64)))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        return 9.81


def _write_physics_layer(traj: Trajectory, path: Path) -> Path:
    """``<stem>.physics.usda``: one fish of the trajectory (its description) in its rest pose,
    described with UsdPhysics (bodies, masses, inertias, revolute and fixed joints)."""
    from pxr import Gf, Sdf, UsdGeom, UsdPhysics

    from .geometry import quat_from_matrix

    fish = traj.fish
    meshes = _plate_meshes(traj)
    out = path.with_name(path.stem + ".physics.usda")
    with _new_stage(out, "/Physics") as stage:
        UsdPhysics.Scene.Define(stage, "/Physics/scene").CreateGravityMagnitudeAttr(_gravity(traj.scene_json))
        rest, names = fish.plate_rest, fish.plate_names
        for p, name in enumerate(names):
            body = UsdGeom.Xform.Define(stage, f"/Physics/Fish/{name}")
            body.AddTranslateOp().Set(Gf.Vec3d(*rest[p, :3]))
            q = rest[p, 3:]
            body.AddOrientOp().Set(Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])))
            UsdPhysics.RigidBodyAPI.Apply(body.GetPrim())
            m = UsdPhysics.MassAPI.Apply(body.GetPrim())
            m.CreateMassAttr(float(fish.plate_mass[p]))
            moments, axes = np.linalg.eigh(fish.plate_inertia[p])
            if np.linalg.det(axes) < 0:
                axes[:, 2] *= -1
            pa = quat_from_matrix(axes)
            m.CreateDiagonalInertiaAttr(Gf.Vec3f(*moments))
            m.CreatePrincipalAxesAttr(Gf.Quatf(float(pa[3]), float(pa[0]), float(pa[1]), float(pa[2])))
            m.CreateCenterOfMassAttr(Gf.Vec3f(0.0, 0.0, 0.0))
            _define_mesh(stage, f"/Physics/Fish/{name}/geom", meshes[p])
        par, chi = fish.joint_parent, fish.joint_child
        for j in range(fish.joint_count):
            jp = f"/Physics/Fish/joint_{names[par[j]]}_{names[chi[j]]}"
            if fish.hinge[j]:
                joint = UsdPhysics.RevoluteJoint.Define(stage, jp)
                joint.CreateAxisAttr("Z")
            else:
                joint = UsdPhysics.FixedJoint.Define(stage, jp)
            joint.CreateBody0Rel().SetTargets([Sdf.Path(f"/Physics/Fish/{names[par[j]]}")])
            joint.CreateBody1Rel().SetTargets([Sdf.Path(f"/Physics/Fish/{names[chi[j]]}")])
            joint.CreateLocalPos0Attr(Gf.Vec3f(*fish.joint_anchor_parent[j]))
            joint.CreateLocalPos1Attr(Gf.Vec3f(*fish.joint_anchor_child[j]))
            # joint frame = the parent plate frame: identity in the parent, rel^-1 in the child
            r = fish.joint_rel_rest[j]
            joint.CreateLocalRot0Attr(Gf.Quatf(1.0, 0.0, 0.0, 0.0))
            joint.CreateLocalRot1Attr(Gf.Quatf(float(r[3]), float(-r[0]), float(-r[1]), float(-r[2])))
    return out
