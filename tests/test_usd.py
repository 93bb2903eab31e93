"""USD export: validators, metadata, transforms read back, hidden non-finite fish, errors."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdLux, UsdPhysics, UsdValidation

import warpfish
import warpfish.cli
from warpfish.usd import ExportError, export_usd


@pytest.fixture(scope="module")
def traj():
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = warpfish.build_model(scene, 3, "cpu")
    t = warpfish.simulate(model, scene, 0.6, waveform="sine", phase_lag=[0.0, 0.6, 1.2], fps=50.0)
    t.plate_pos = t.plate_pos.copy()
    t.plate_pos[20:, 1, 4] = np.nan  # fish 1 blows up at frame 20
    return t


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
    assert stage.GetTimeCodesPerSecond() == pytest.approx(50.0) == stage.GetFramesPerSecond()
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
    model = warpfish.build_model(scene, 2, "cpu")
    mass = model.plate_mass.numpy()
    assert mass[5] == pytest.approx(fin.volume * 1000.0, rel=1e-5) and mass[11] == mass[5]
    assert mass[5] != pytest.approx(0.050 * 0.1 * 0.005 * 1000.0, rel=0.01)  # not the box
    traj = warpfish.simulate(model, scene, 0.2, fps=50.0)
    for layout in ("prims", "instancer"):
        path = tmp_path / f"fin_{layout}.usda"
        export_usd(traj, path, layout=layout)
        assert _errors(path) == []
        stage = Usd.Stage.Open(str(path))
        where = "/World/Fish_000/L6/geom" if layout == "prims" else "/World/Fish/Prototypes/L6"
        points = UsdGeom.Mesh(stage.GetPrimAtPath(where)).GetPointsAttr().Get()
        assert len(points) == len(fin.vertices) and len(points) != 8
    bad = text.replace('"fin.stl"', '"nowhere.stl"', 1)
    scene_path.write_text(bad)
    with pytest.raises(warpfish.SceneError, match=r"\[body\] plate_meshes: entry 5: no such file"):
        warpfish.load_scene(scene_path)
