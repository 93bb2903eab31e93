"""USD export: validators, metadata, transforms read back, hidden non-finite fish, errors; what
viewers need beyond validity (both orientation attributes, extent, materials, flat normals,
plate names, exact rates)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdLux, UsdPhysics, UsdShade, UsdValidation

import warpfish
import warpfish.cli
from warpfish.trajectory import Trajectory
from warpfish.usd import MAX_COLOUR_GROUPS, ExportError, export_usd, fish_colours, frame_rate


def _errors(path) -> list[str]:
    stage = Usd.Stage.Open(str(path))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errs = UsdValidation.ValidationContext(validators).Validate(stage)
    return [e.GetMessage() for e in errs if e.GetType() == UsdValidation.ValidationErrorType.Error]


def _quat_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.abs(np.sum(a * b, axis=-1)) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(2 * np.arccos(np.clip(d, -1, 1)))


def _read_back(stage, layout: str, t: int, n_fish: int, names: list[str]):
    """Plate positions [fish, plates, 3] and quaternions (xyzw) at time code t."""
    pos = np.zeros((n_fish, len(names), 3))
    quat = np.zeros((n_fish, len(names), 4))
    if layout == "prims":
        for f in range(n_fish):
            for p, name in enumerate(names):
                prim = stage.GetPrimAtPath(f"/World/Fish_{f:03d}/{name}")
                m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)
                pos[f, p] = m.ExtractTranslation()
                q = m.ExtractRotationQuat()
                quat[f, p] = [*q.GetImaginary(), q.GetReal()]
    else:
        inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish"))
        PI = UsdGeom.PointInstancer
        mats = inst.ComputeInstanceTransformsAtTime(t, t, PI.IncludeProtoXform, PI.IgnoreMask)
        for k, m in enumerate(mats):
            q = m.ExtractRotationQuat()
            pos[k // len(names), k % len(names)] = m.ExtractTranslation()
            quat[k // len(names), k % len(names)] = [*q.GetImaginary(), q.GetReal()]
    return pos, quat


@pytest.mark.parametrize("layout", ["prims", "instancer"])
def test_export_validates_and_reads_back(traj, tmp_path, layout):
    path = tmp_path / "fish.usdc"
    lights = np.array([[1.0, 0.5, -1.0]])
    info = export_usd(traj, path, layout=layout, lights=lights, physics=True)
    assert info.layout == layout and info.frames == len(traj.time)
    assert _errors(path) == [] and _errors(info.physics_path) == []
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdPhysics.GetStageKilogramsPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 50.0 == stage.GetFramesPerSecond()  # exactly, not 49.99999999999996
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == len(traj.time) - 1
    assert stage.GetDefaultPrim().GetPath() == "/World"
    light = UsdLux.SphereLight(stage.GetPrimAtPath("/World/Lights/Light_000"))
    np.testing.assert_allclose(light.ComputeLocalToWorldTransform(0).ExtractTranslation(), lights[0])
    for t in (0, 7, 19, len(traj.time) - 1):
        pos, quat = _read_back(stage, layout, t, 3, traj.plate_names)
        for f in (0, 2) if t >= 20 else (0, 1, 2):
            np.testing.assert_allclose(pos[f], traj.plate_pos[t, f], atol=1e-5)
            assert _quat_angle_deg(quat[f], traj.plate_quat[t, f]).max() < 0.1
    # the fish that blew up is hidden, not a failure
    if layout == "prims":
        vis = UsdGeom.Imageable(stage.GetPrimAtPath("/World/Fish_001"))
        assert vis.ComputeVisibility(19) == UsdGeom.Tokens.inherited
        assert vis.ComputeVisibility(25) == UsdGeom.Tokens.invisible
    else:
        inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish"))
        assert list(inst.GetInvisibleIdsAttr().Get(19) or []) == []
        assert sorted(inst.GetInvisibleIdsAttr().Get(25)) == list(range(12, 24))
    phys = Usd.Stage.Open(str(info.physics_path))
    joints = [p for p in phys.Traverse() if p.IsA(UsdPhysics.Joint)]
    assert sum(p.IsA(UsdPhysics.RevoluteJoint) for p in joints) == 10
    assert sum(p.IsA(UsdPhysics.FixedJoint) for p in joints) == 2
    assert not stage.GetPrimAtPath("/Physics")  # never mixed into the playback layer


def test_bad_requests_leave_no_file(traj, tmp_path):
    with pytest.raises(ExportError, match="unknown layout"):
        export_usd(traj, tmp_path / "a.usdc", layout="voxels")
    with pytest.raises(ExportError, match="not writable|missing"):
        export_usd(traj, tmp_path / "missing" / "a.usdc")
    with pytest.raises(ExportError, match=r"\.usd"):
        export_usd(traj, tmp_path / "a.obj")
    assert list(tmp_path.iterdir()) == []


def test_export_command_selects_fish_and_frames(traj, tmp_path, capsys):
    src = tmp_path / "trajectory.npz"
    traj.save(src)
    out = tmp_path / "sel.usda"
    args = ["export", str(src), "--usd", str(out), "--fish", "0,2", "--fps", "25", "--layout", "instancer"]
    assert warpfish.cli.main(args) == 0
    stage = Usd.Stage.Open(str(out))
    inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish"))
    assert len(inst.GetPositionsAttr().Get(0)) == 24
    assert stage.GetEndTimeCode() == 15  # 0.6 s at 25 fps
    pos, _ = _read_back(stage, "instancer", 5, 2, traj.plate_names)
    np.testing.assert_allclose(pos[1], traj.plate_pos[10, 2], atol=1e-5)  # frame 5 at 25 fps = 0.2 s
    assert warpfish.cli.main(["export", str(src), "--usd", str(tmp_path / "x.usdc"), "--fish", "7"]) == 2
    assert "--fish" in capsys.readouterr().err


def test_plate_given_as_a_mesh_file_is_simulated_and_exported_as_that_mesh(tmp_path):
    """A tail fin from a mesh file: its mass comes from the mesh, and USD gets the mesh itself."""
    import trimesh

    fin = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24)  # axis z = plate height
    fin.apply_scale([0.8, 0.08, 1.0])  # a flattened elliptic cylinder, 48 x 4.8 x 100 mm
    fin.export(tmp_path / "fin.stl")
    text = (warpfish.scene.default_scene_path()).read_text()
    meshes = ['""'] * 5 + ['"fin.stl"'] + ['""'] * 5 + ['"fin.stl"']
    text = text.replace("head_half_width = 0.014", f"head_half_width = 0.014\nplate_meshes = [{', '.join(meshes)}]")
    scene_path = tmp_path / "finned.toml"
    scene_path.write_text(text)
    scene = warpfish.load_scene(scene_path)
    model = warpfish.build_model(scene, "cpu")
    mass = model.plate_mass.numpy()
    assert mass[5] == pytest.approx(fin.volume * 1000.0, rel=1e-5) and mass[11] == mass[5]
    assert mass[5] != pytest.approx(0.050 * 0.1 * 0.005 * 1000.0, rel=0.01)  # not the box
    traj = warpfish.simulate(model, scene, 0.2, fish_count=2, fps=50.0)
    for layout in ("prims", "instancer"):
        path = tmp_path / f"fin_{layout}.usda"
        export_usd(traj, path, layout=layout)
        assert _errors(path) == []
        stage = Usd.Stage.Open(str(path))
        where = "/World/Fish_000/L6" if layout == "prims" else "/World/Fish/Prototypes/Colour_000/L6"
        points = UsdGeom.Mesh(stage.GetPrimAtPath(where)).GetPointsAttr().Get()
        assert len(points) == len(fin.vertices) and len(points) != 8
        if layout == "prims":  # normals: flat across the 90-degree rim, smooth round the sides
            mesh = UsdGeom.Mesh(stage.GetPrimAtPath(where))
            pts = np.array(points)
            tri = pts[np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)]
            face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            face /= np.linalg.norm(face, axis=1, keepdims=True)
            nrm = np.array(mesh.GetNormalsAttr().Get()).reshape(-1, 3, 3)
            cap = np.abs(face[:, 2]) > 0.99
            np.testing.assert_allclose(nrm[cap], np.repeat(face[cap, None], 3, 1), atol=1e-6)
            side = nrm[~cap]
            assert np.abs(side[..., 2]).max() < 1e-6  # no cap normal mixed in
            assert np.degrees(np.arccos(np.clip(np.sum(side * face[~cap, None], -1), -1, 1))).max() > 3
    bad = text.replace('"fin.stl"', '"nowhere.stl"', 1)
    scene_path.write_text(bad)
    with pytest.raises(warpfish.SceneError, match=r"\[body\] plate_meshes: entry 5: no such file"):
        warpfish.load_scene(scene_path)


def test_frame_rate_is_the_exact_rational_rate():
    """Rates from frame times come out exact where the frames are a simple rational rate apart
    (accumulated steps and float32 times included), else as measured."""
    assert frame_rate(np.arange(401) * 0.01) == 100.0
    assert frame_rate(np.cumsum(np.full(250, 0.02)) - 0.02) == 50.0  # 49.99999999999996 as 1 / median(diff)
    assert frame_rate((np.arange(300) / 50.0).astype(np.float32)) == 50.0
    assert frame_rate(np.arange(100) * 1001 / 30000) == 30000 / 1001  # NTSC 29.97
    assert frame_rate(np.arange(100) / 24.0 + 3.0) == 24.0  # not starting at 0
    assert frame_rate(np.arange(100) * 0.0123456) == pytest.approx(1 / 0.0123456, rel=1e-12)  # no near fraction
    dropped = np.delete(np.arange(200) * 0.02, [50, 120, 121])  # uneven: the median step
    assert frame_rate(dropped) == 50.0
    assert frame_rate(np.array([0.0])) == 30.0


def test_instancer_carries_what_viewers_read(traj, tmp_path):
    """Half-precision ``orientations`` beside ``orientationsf`` (usd-core keeps using the float
    ones: its poses agree with the simulation to 0.001 degree, finer than half precision
    allows), an authored extent per frame equal to usd-core's own computation, one prototype set
    and material pair per fish, flat box plates named after the plates."""
    path = tmp_path / "inst.usdc"
    export_usd(traj, path, layout="instancer")
    stage = Usd.Stage.Open(str(path))
    inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish"))
    for t in (0, 13, 30):
        half = np.array([[*q.GetImaginary(), q.GetReal()] for q in inst.GetOrientationsAttr().Get(t)])
        full = np.array([[*q.GetImaginary(), q.GetReal()] for q in inst.GetOrientationsfAttr().Get(t)])
        alive = [0, 2] if t >= 20 else [0, 1, 2]
        want = traj.plate_quat[t][alive].reshape(-1, 4)
        rows = np.concatenate([np.arange(12) + 12 * f for f in alive])
        assert _quat_angle_deg(half[rows], want).max() < 0.1  # half precision: ~0.03 degree
        assert _quat_angle_deg(full[rows], want).max() < 1e-3
        _, quat = _read_back(stage, "instancer", t, 3, traj.plate_names)
        assert _quat_angle_deg(quat[alive].reshape(-1, 4), want).max() < 1e-3  # read from orientationsf
        ext = np.array(inst.GetExtentAttr().Get(t))
        np.testing.assert_allclose(ext, np.array(inst.ComputeExtentAtTime(t, t)), atol=1e-5)
    assert len(inst.GetExtentAttr().GetTimeSamples()) == 31
    assert len(inst.GetPrototypesRel().GetTargets()) == 3 * 12
    colours = fish_colours(3, 12)
    for f in range(3):
        for p, name in enumerate(traj.plate_names):
            mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/World/Fish/Prototypes/Colour_{f:03d}/{name}"))
            mat, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
            assert mat.GetPath() == f"/World/Looks/Colour_{f:03d}_{name[0]}"
            shader = mat.ComputeSurfaceSource()[0]
            np.testing.assert_allclose(shader.GetInput("diffuseColor").Get(), colours[f, p], atol=1e-6)
            assert len(mesh.GetPointsAttr().Get()) == 24 and list(mesh.GetFaceVertexCountsAttr().Get()) == [4] * 6
            assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.faceVarying
    idx = np.array(inst.GetProtoIndicesAttr().Get())
    assert list(idx[:12]) == list(range(12)) and list(idx[24:]) == list(range(24, 36))


def _flat_box_check(mesh) -> None:
    """Each face's normals point out of the box, perpendicular to the face."""
    pts = np.array(mesh.GetPointsAttr().Get())
    idx = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(6, 4)
    nrm = np.array(mesh.GetNormalsAttr().Get()).reshape(6, 4, 3)
    for face, n in zip(idx, nrm, strict=True):
        corners = pts[face]
        geo = np.cross(corners[1] - corners[0], corners[2] - corners[0])
        geo /= np.linalg.norm(geo)
        np.testing.assert_allclose(n, np.repeat(geo[None], 4, 0), atol=1e-6)  # counter-clockwise from outside
        assert np.dot(geo, corners.mean(0)) > 0  # outward


def test_prims_plates_are_named_flat_meshes_with_their_fish_colour(traj, tmp_path):
    """The plate meshes themselves are /World/Fish_00k/L1 ... (readers that merge a lone child
    into its transform keep the name), flat-shaded boxes bound to their fish's side material."""
    path = tmp_path / "prims.usda"
    export_usd(traj, path, layout="prims")
    stage = Usd.Stage.Open(str(path))
    colours = fish_colours(3, 12)
    for f in range(3):
        kids = stage.GetPrimAtPath(f"/World/Fish_{f:03d}").GetChildren()
        assert [k.GetName() for k in kids] == traj.plate_names and all(k.IsA(UsdGeom.Mesh) for k in kids)
        for p, k in enumerate(kids):
            assert not k.GetChildren()
            _flat_box_check(UsdGeom.Mesh(k))
            mat, _ = UsdShade.MaterialBindingAPI(k).ComputeBoundMaterial()
            side = "L" if p < 6 else "R"
            assert mat.GetPath() == f"/World/Looks/Fish_{f:03d}_{side}"
            np.testing.assert_allclose(mat.ComputeSurfaceSource()[0].GetInput("diffuseColor").Get(), colours[f, p])
    distinct = {tuple(np.round(colours[f, p], 6)) for f in range(3) for p in (0, 6)}
    assert len(distinct) == 6


def test_many_fish_share_colour_groups(traj, tmp_path):
    """Beyond MAX_COLOUR_GROUPS fish the instancer's prototype sets are shared: fish k uses set
    k % 64, so the file holds 64 x 12 prototypes, not one set per fish."""
    n = MAX_COLOUR_GROUPS + 6
    many = Trajectory(
        time=traj.time[:3],
        plate_pos=np.tile(traj.plate_pos[:3, :1], (1, n, 1, 1)),
        plate_quat=np.tile(traj.plate_quat[:3, :1], (1, n, 1, 1)),
        fish=traj.fish,
        dt=traj.dt,
        scene_json=traj.scene_json,
    )
    path = tmp_path / "many.usdc"
    export_usd(many, path)
    assert _errors(path) == []
    stage = Usd.Stage.Open(str(path))
    inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish"))
    assert len(inst.GetPrototypesRel().GetTargets()) == MAX_COLOUR_GROUPS * 12
    idx = np.array(inst.GetProtoIndicesAttr().Get()).reshape(n, 12)
    np.testing.assert_array_equal(idx[MAX_COLOUR_GROUPS + 2], idx[2])
    assert len(set(idx[:, 0])) == MAX_COLOUR_GROUPS
