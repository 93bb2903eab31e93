"""USD export of trajectories, for usdview, Omniverse, Blender and Houdini.

Stage: upAxis Z, metersPerUnit 1, kilogramsPerUnit 1, timeCodesPerSecond = framesPerSecond =
the export fps, time codes 0 .. frames-1, defaultPrim ``/World``. Plates are meshes built with
trimesh from the trajectory's plate shapes; display colours tell fish from fish (hue) and left
from right (left lighter). Lights are ``UsdLux.SphereLight`` prims (``/World/Lights``),
animated when they move.

Two layouts (``auto`` picks ``prims`` up to 16 fish, else ``instancer``):

- ``prims``: ``/World/Fish_000/L1`` ... one Xform per plate with time-sampled ``translate`` and
  ``orient``, for small exports edited plate by plate; a fish whose state turns non-finite is
  made invisible from that frame on (its last finite pose is held).
- ``instancer``: one ``UsdGeom.PointInstancer`` ``/World/Fish`` with the 12 plate meshes as
  prototypes and time-sampled ``positions`` / ``orientationsf`` authored from numpy arrays in
  bulk (``Vt.*Array.FromNumpy``, one frame at a time, so that no second copy of the whole
  trajectory is made), ``invisibleIds`` listing the instances of fish that are non-finite.

An optional physics layer (``<name>.physics.usda`` beside the file) describes one fish with
UsdPhysics (RigidBodyAPI, MassAPI, RevoluteJoint, FixedJoint) for inspection; it is never
mixed into the playback layer. Files are written to a temporary name and renamed, so a failed
export leaves no partial file.
"""

from __future__ import annotations

import colorsys
import json
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from .simulate import Trajectory

__all__ = ["ExportError", "ExportInfo", "LAYOUTS", "export_usd", "parse_fish_selection"]

LAYOUTS = ("auto", "prims", "instancer")
AUTO_PRIMS_MAX_FISH = 16


class ExportError(ValueError):
    """The export cannot be done as asked (bad layout, selection, path...)."""


@dataclass
class ExportInfo:
    path: Path
    layout: str
    frames: int
    fish: int
    physics_path: Path | None = None


def parse_fish_selection(text: str | None, fish_count: int) -> np.ndarray:
    """``"0,2,5-9"`` -> fish indices; None or "all" -> every fish."""
    if text is None or text == "all":
        return np.arange(fish_count)
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
        except ValueError as exc:
            raise ExportError(f"--fish {text!r}: expected indices like 0,2,5-9") from exc
    sel = np.asarray(sorted(set(out)), dtype=np.int64)
    if sel.size == 0 or sel.min() < 0 or sel.max() >= fish_count:
        raise ExportError(f"--fish {text!r}: indices must be in 0..{fish_count - 1}")
    return sel


def _colours(n_fish: int, n_plates: int) -> np.ndarray:
    """[n_fish, n_plates, 3]: a hue per fish, left plates lighter than right ones."""
    out = np.zeros((n_fish, n_plates, 3))
    half = n_plates // 2
    for f in range(n_fish):
        h = (0.61803398875 * f) % 1.0
        out[f, :half] = colorsys.hls_to_rgb(h, 0.65, 0.75)
        out[f, half:] = colorsys.hls_to_rgb(h, 0.35, 0.75)
    return out


def _frame_indices(time: np.ndarray, fps: float | None) -> tuple[np.ndarray, float]:
    if len(time) < 2:
        return np.arange(len(time)), float(fps or 30.0)
    src = float(f"{1.0 / float(np.median(np.diff(time))):.9g}")  # 100, not 99.99999999999991 (float noise)
    if fps is None:
        return np.arange(len(time)), src
    if fps <= 0 or not np.isfinite(fps):
        raise ExportError(f"--fps must be > 0, got {fps}")
    t = np.arange(0.0, time[-1] + 1e-9, 1.0 / fps)
    return np.clip(np.round(t * src).astype(int), 0, len(time) - 1), float(fps)


@contextmanager
def _new_stage(path: Path, root: str):
    """A new stage (Z up, SI units, defaultPrim ``root``) written to a temporary file beside
    ``path`` and renamed onto it when the block ends without an error."""
    from pxr import Usd, UsdGeom, UsdPhysics

    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
        stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, root).GetPrim())
        yield stage
        stage.GetRootLayer().Save()
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _plate_meshes(traj: Trajectory) -> list[trimesh.Trimesh]:
    """Each plate's mesh: the scene's mesh file where one is given, else the plate's box (both
    centred on the centre of mass, as the simulation's plate frame)."""
    from .fish import plate_mesh
    from .scene import SceneError, scene_from_dict

    try:
        scene = scene_from_dict(json.loads(traj.scene_json), "<trajectory scene>")
    except (SceneError, json.JSONDecodeError, KeyError):
        scene = None
    out = []
    for p in range(len(traj.plate_names)):
        mesh = plate_mesh(scene, p) if scene is not None else None
        if mesh is None:
            mesh = trimesh.creation.box(extents=traj.plate_size[p])
        else:
            mesh = mesh.copy()
            mesh.apply_translation(-np.asarray(mesh.center_mass))
        out.append(mesh)
    return out


def _define_mesh(stage, path: str, box: trimesh.Trimesh, colour=None):
    from pxr import UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(box.vertices, dtype=np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(box.faces), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(box.faces, dtype=np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr("none")
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.asarray(box.bounds, dtype=np.float32)))
    if colour is not None:
        mesh.CreateDisplayColorAttr(Vt.Vec3fArray.FromNumpy(np.asarray([colour], dtype=np.float32)))
    return mesh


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
) -> ExportInfo:
    """Write ``traj`` to ``path`` (.usd, .usda or .usdc). ``fish``: indices to export (default
    all); ``lights`` [L, 3] or [frames_of_traj, L, 3] (m, world); ``physics``: also write the
    UsdPhysics layer ``<stem>.physics.usda``. Returns what was written."""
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
    alive = _finite_frames(traj.plate_pos[:, sel], traj.plate_quat[:, sel])[idx]  # [frames, fish]

    with _new_stage(path, "/World") as stage:
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(max(0, n_frames - 1))
        stage.GetDefaultPrim().SetCustomDataByKey("warpfish:scene", traj.scene_json)
        colours = _colours(n_fish, n_plates)
        if layout == "prims":
            _author_prims(stage, traj, sel, idx, alive, colours)
        else:
            _author_instancer(stage, traj, sel, idx, alive, colours)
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
    return ExportInfo(path, layout, n_frames, n_fish, phys)


def _author_prims(stage, traj, sel, idx, alive, colours) -> None:
    from pxr import Gf, UsdGeom

    meshes = _plate_meshes(traj)
    for j, f in enumerate(sel):
        root = UsdGeom.Xform.Define(stage, f"/World/Fish_{f:03d}")
        vis = root.CreateVisibilityAttr()
        dead = np.where(~alive[:, j])[0]
        vis.Set(UsdGeom.Tokens.inherited, 0)
        if dead.size:
            vis.Set(UsdGeom.Tokens.invisible, int(dead[0]))
        for p, name in enumerate(traj.plate_names):
            x = UsdGeom.Xform.Define(stage, f"/World/Fish_{f:03d}/{name}")
            t_op = x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
            q_op = x.AddOrientOp(UsdGeom.XformOp.PrecisionFloat)
            _define_mesh(stage, f"/World/Fish_{f:03d}/{name}/geom", meshes[p], colours[j, p])
            last = 0
            for t, i in enumerate(idx):
                if alive[t, j]:
                    last = i
                pos, q = traj.plate_pos[last, f, p], traj.plate_quat[last, f, p]
                t_op.Set(Gf.Vec3d(*pos), t)
                q_op.Set(Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])), t)


def _author_instancer(stage, traj, sel, idx, alive, colours) -> None:
    from pxr import Sdf, UsdGeom, Vt

    n_fish, n_plates = len(sel), len(traj.plate_names)
    inst = UsdGeom.PointInstancer.Define(stage, "/World/Fish")
    protos = []
    for name, mesh in zip(traj.plate_names, _plate_meshes(traj), strict=True):
        # no prototype colour: the per-instance colours below tell fish and sides apart
        protos.append(_define_mesh(stage, f"/World/Fish/Prototypes/{name}", mesh).GetPath())
    inst.CreatePrototypesRel().SetTargets(protos)
    inst.CreateProtoIndicesAttr(Vt.IntArray.FromNumpy(np.tile(np.arange(n_plates, dtype=np.int32), n_fish)))
    inst.CreateIdsAttr(Vt.Int64Array.FromNumpy(np.arange(n_fish * n_plates, dtype=np.int64)))
    pv = UsdGeom.PrimvarsAPI(inst).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex)
    pv.Set(Vt.Vec3fArray.FromNumpy(colours.reshape(-1, 3).astype(np.float32)))
    pos_attr = inst.CreatePositionsAttr()
    rot_attr = inst.CreateOrientationsfAttr()
    inv_attr = inst.CreateInvisibleIdsAttr()
    ids = np.arange(n_fish * n_plates, dtype=np.int64).reshape(n_fish, n_plates)
    last_dead = None
    for t, i in enumerate(idx):
        pos = np.asarray(traj.plate_pos[i, sel], dtype=np.float32).reshape(-1, 3)
        quat = np.asarray(traj.plate_quat[i, sel], dtype=np.float32).reshape(-1, 4)
        dead = ~alive[t]
        if dead.any():  # hidden instances still need finite values
            bad = np.repeat(dead, n_plates)
            pos[bad] = 0.0
            quat[bad] = (0.0, 0.0, 0.0, 1.0)
        pos_attr.Set(Vt.Vec3fArray.FromNumpy(pos), t)
        rot_attr.Set(Vt.QuatfArray.FromNumpy(quat), t)
        key = tuple(np.where(dead)[0])
        if key != last_dead:
            inv_attr.Set(Vt.Int64Array.FromNumpy(ids[dead].ravel()), t)
            last_dead = key


def _write_physics_layer(traj: Trajectory, path: Path) -> Path:
    """``<stem>.physics.usda``: one fish of the trajectory's scene in its rest pose, described
    with UsdPhysics (bodies, masses, inertias, revolute and fixed joints)."""
    from pxr import Gf, Sdf, UsdGeom, UsdPhysics

    from .fish import build_model
    from .geometry import quat_from_matrix
    from .model import JOINT_HINGE
    from .scene import scene_from_dict

    scene = scene_from_dict(json.loads(traj.scene_json), f"{path} (scene)")
    model = build_model(scene, 1, "cpu")
    meshes = _plate_meshes(traj)
    out = path.with_name(path.stem + ".physics.usda")
    with _new_stage(out, "/Physics") as stage:
        UsdPhysics.Scene.Define(stage, "/Physics/scene").CreateGravityMagnitudeAttr(
            float(np.linalg.norm(model.gravity))
        )
        rest = model.plate_rest
        mass = model.plate_mass.numpy()
        inertia = model.plate_inertia.numpy()
        names = model.plate_names
        for p, name in enumerate(names):
            body = UsdGeom.Xform.Define(stage, f"/Physics/Fish/{name}")
            body.AddTranslateOp().Set(Gf.Vec3d(*rest[p, :3]))
            q = rest[p, 3:]
            body.AddOrientOp().Set(Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])))
            UsdPhysics.RigidBodyAPI.Apply(body.GetPrim())
            m = UsdPhysics.MassAPI.Apply(body.GetPrim())
            m.CreateMassAttr(float(mass[p]))
            moments, axes = np.linalg.eigh(inertia[p].astype(np.float64))
            if np.linalg.det(axes) < 0:
                axes[:, 2] *= -1
            pa = quat_from_matrix(axes)
            m.CreateDiagonalInertiaAttr(Gf.Vec3f(*moments))
            m.CreatePrincipalAxesAttr(Gf.Quatf(float(pa[3]), float(pa[0]), float(pa[1]), float(pa[2])))
            m.CreateCenterOfMassAttr(Gf.Vec3f(0.0, 0.0, 0.0))
            _define_mesh(stage, f"/Physics/Fish/{name}/geom", meshes[p])
        jt = model.joint_type.numpy()
        par, chi = model.joint_parent.numpy(), model.joint_child.numpy()
        ap, ac = model.joint_anchor_parent.numpy(), model.joint_anchor_child.numpy()
        rel = model.joint_rel_rest.numpy()
        for j in range(model.joint_count):
            jp = f"/Physics/Fish/joint_{names[par[j]]}_{names[chi[j]]}"
            if jt[j] == JOINT_HINGE:
                joint = UsdPhysics.RevoluteJoint.Define(stage, jp)
                joint.CreateAxisAttr("Z")
            else:
                joint = UsdPhysics.FixedJoint.Define(stage, jp)
            joint.CreateBody0Rel().SetTargets([Sdf.Path(f"/Physics/Fish/{names[par[j]]}")])
            joint.CreateBody1Rel().SetTargets([Sdf.Path(f"/Physics/Fish/{names[chi[j]]}")])
            joint.CreateLocalPos0Attr(Gf.Vec3f(*ap[j].astype(float)))
            joint.CreateLocalPos1Attr(Gf.Vec3f(*ac[j].astype(float)))
            # joint frame = the parent plate frame: identity in the parent, rel^-1 in the child
            r = rel[j]
            joint.CreateLocalRot0Attr(Gf.Quatf(1.0, 0.0, 0.0, 0.0))
            joint.CreateLocalRot1Attr(Gf.Quatf(float(r[3]), float(-r[0]), float(-r[1]), float(-r[2])))
    return out
