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


# -- tanks -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_model():
    """The paper's scene and its model (the fish description and rest poses of the tank tests)."""
    from warpfish.fish import build_model
    from warpfish.scene import load_scene

    scene = load_scene("scenes/fukumoto2009.toml")
    return scene, build_model(scene, "cpu")


def _tank_traj(paper_model, frames: int = 3, **tank) -> Trajectory:
    """Rigid rest-pose fish at ``tank_origins`` in the tanks of the paper's scene with ``[tank]``
    keys ``tank``, held still for ``frames`` frames at 50 fps."""
    from warpfish.tank import tank_layout, tank_origins

    scene, model = paper_model
    scene = scene.replace("tank", **tank)
    layout = tank_layout(scene)
    poses = model.rest_poses(layout.fish_count, tank_origins(scene, layout, model.description.body_length))
    return Trajectory(
        time=np.arange(frames) * 0.02,
        plate_pos=np.repeat(poses[None, ..., :3], frames, axis=0),
        plate_quat=np.repeat(poses[None, ..., 3:], frames, axis=0),
        fish=model.description,
        dt=scene.solver.dt,
        scene_json=scene.to_json(),
        tank=layout,
    )


BOX_TANKS = dict(fish=4, tanks=4, walls="box", size=[2.0, 1.5, 0.5], region=[1.4, 1.0, 0.2], random_cylinders=1,
                 cylinders=[[0.6, 0.45, 0.05]], spheres=[[-0.6, 0.4, 0.05, 0.08]])  # fmt: skip


def _rel(a, b, rel: float = 1e-9) -> None:
    np.testing.assert_allclose(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), rtol=rel, atol=0)


def _world_translation(prim, t: int = 0) -> np.ndarray:
    return np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t).ExtractTranslation())


def _world_box(prim, t: int = 0) -> np.ndarray:
    """[2, 3] (min, max) world box of a boundable prim (m), from its authored extent."""
    cache = UsdGeom.BBoxCache(t, [UsdGeom.Tokens.default_], useExtentsHint=False)
    r = cache.ComputeWorldBound(prim).ComputeAlignedRange()
    return np.array([r.GetMin(), r.GetMax()])


def _expected_offsets(n: int, size) -> np.ndarray:
    """The viewing grid as docs/usd.md states it: ceil(sqrt(n)) columns along +X, rows along
    -Y, spacing the size plus a quarter of the larger horizontal extent; tank 0 not moved."""
    cols = int(np.ceil(np.sqrt(n)))
    gap = 0.25 * max(size[0], size[1])
    return np.array([[(j % cols) * (size[0] + gap), -(j // cols) * (size[1] + gap), 0.0] for j in range(n)])


@pytest.mark.parametrize("layout", ["prims", "instancer"])
def test_tank_walls_and_obstacles_are_prims_on_the_viewing_grid(paper_model, tmp_path, layout):
    """4 box tanks of 4 fish, a fixed post, a drawn post and a sphere each: /World/Tanks/tank_000k
    is translated by its grid offset (also its warpfish:offset and /World's customData), its
    Floor and Walls meshes span the box about the (offset) centre, each post is a Cylinder
    (axis Z) of the post's radius and the tank's height at the post's (offset) axis, each sphere
    a Sphere, all to 1e-9 relative; materials as the fish's (UsdPreviewSurface), the walls
    translucent; every plate of every fish lies inside its own tank's offset walls in frame 0,
    and its world pose is its simulated one plus its tank's offset."""
    from warpfish.geometry import quat_rotate

    traj = _tank_traj(paper_model, **BOX_TANKS)
    tank = traj.tank
    path = tmp_path / f"tanks_{layout}.usda"
    info = export_usd(traj, path, layout=layout)
    assert info.tanks == 4 and info.fish == 16
    assert _errors(path) == []
    stage = Usd.Stage.Open(str(path))
    offsets = _expected_offsets(4, tank.size)
    assert offsets[1, 0] == 2.5 and offsets[2, 1] == -2.0  # 2 + 0.5, 1.5 + 0.5
    grid = stage.GetDefaultPrim().GetCustomDataByKey("warpfish:tanks")
    assert grid["columns"] == 2 and grid["fishPerTank"] == 4 and grid["walls"] == "box"
    assert list(grid["tanks"]) == [0, 1, 2, 3]
    _rel(np.array(grid["offsets"]), offsets)
    centre, half = tank.centre, 0.5 * tank.size
    bottom, top = tank.post_span
    for k in range(4):
        root = stage.GetPrimAtPath(f"/World/Tanks/tank_{k:04d}")
        assert root.IsA(UsdGeom.Xform)
        _rel(_world_translation(root), offsets[k])
        _rel(root.GetAttribute("warpfish:offset").Get(), offsets[k])
        assert root.GetAttribute("warpfish:tank").Get() == k
        names = sorted(c.GetName() for c in root.GetChildren())
        assert names == ["Floor", "Post_000", "Post_001", "Sphere_000", "Walls"]
        walls, floor = root.GetChild("Walls"), root.GetChild("Floor")
        assert walls.IsA(UsdGeom.Mesh) and floor.IsA(UsdGeom.Mesh)
        _rel(_world_box(walls), [centre - half + offsets[k], centre + half + offsets[k]])
        lo = centre - half + offsets[k]
        _rel(_world_box(floor), [lo, [*(centre + half + offsets[k])[:2], lo[2]]])
        assert UsdGeom.Mesh(walls).GetFaceVertexCountsAttr().Get() == [4] * 4  # open at the top
        assert UsdGeom.Mesh(walls).GetDoubleSidedAttr().Get()
        for c, (x, y, r) in enumerate(tank.cylinders[k]):
            post = root.GetChild(f"Post_{c:03d}")
            assert post.IsA(UsdGeom.Cylinder)
            cyl = UsdGeom.Cylinder(post)
            assert cyl.GetAxisAttr().Get() == UsdGeom.Tokens.z
            _rel(cyl.GetRadiusAttr().Get(), r)
            _rel(cyl.GetHeightAttr().Get(), top - bottom)
            _rel(_world_translation(post), [x + offsets[k, 0], y + offsets[k, 1], 0.5 * (bottom + top)])
            np.testing.assert_allclose(cyl.GetExtentAttr().Get(), [[-r, -r, -0.25], [r, r, 0.25]], rtol=1e-6)
        x, y, z, r = tank.spheres[k, 0]
        ball = root.GetChild("Sphere_000")
        assert ball.IsA(UsdGeom.Sphere)
        _rel(UsdGeom.Sphere(ball).GetRadiusAttr().Get(), r)
        _rel(_world_translation(ball), [x, y, z] + offsets[k])
        for prim, look in ((walls, "Walls"), (floor, "Floor"), (post, "Obstacle"), (ball, "Obstacle")):
            mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
            assert mat.GetPath() == f"/World/Looks/Tank_{look}"
            assert mat.ComputeSurfaceSource()[0].GetIdAttr().Get() == "UsdPreviewSurface"
    walls_mat = UsdShade.Material(stage.GetPrimAtPath("/World/Looks/Tank_Walls"))
    assert walls_mat.ComputeSurfaceSource()[0].GetInput("opacity").Get() == pytest.approx(0.2)

    # the fish: inside their own tank's offset walls, at their simulated pose + the offset
    pos, quat = _read_back(stage, layout, 0, 16, traj.plate_names)
    tank_of = np.arange(16) // 4
    np.testing.assert_allclose(pos, traj.plate_pos[0] + offsets[tank_of][:, None], atol=1e-5)
    assert _quat_angle_deg(quat, traj.plate_quat[0]).max() < 1e-3
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    corners = pos[:, :, None] + quat_rotate(quat[:, :, None], 0.5 * traj.plate_size[None, :, None] * signs)
    for f in range(16):
        own = offsets[tank_of[f]]
        assert (corners[f] > centre - half + own).all() and (corners[f] < centre + half + own).all(), f
    if layout == "prims":
        for f in range(16):
            fish = stage.GetPrimAtPath(f"/World/Fish_{f:03d}")
            assert fish.GetAttribute("warpfish:tank").Get() == tank_of[f]
            _rel(_world_translation(fish), offsets[tank_of[f]])
    else:
        inst = stage.GetPrimAtPath("/World/Fish")
        assert list(inst.GetAttribute("warpfish:fishTank").Get()) == list(tank_of)
        ext = np.array(UsdGeom.PointInstancer(inst).GetExtentAttr().Get(0))
        np.testing.assert_allclose(ext, np.array(UsdGeom.PointInstancer(inst).ComputeExtentAtTime(0, 0)), atol=1e-5)


def test_cylinder_tank_alone_is_not_moved(paper_model, tmp_path):
    """One cylinder tank (diameter 2.4 m, height 0.6 m): no offset; its Walls are a tube of 64
    quads of radius 1.2 m and its Floor a disc at the bottom, both about the centre; its posts
    span the tank's height; the fish stay where they swam."""
    traj = _tank_traj(paper_model, fish=6, walls="cylinder", size=[2.4, 2.4, 0.6], region=[1.2, 1.2, 0.3],
                      cylinders=[[0.5, -0.3, 0.07]])  # fmt: skip
    path = tmp_path / "cylinder.usdc"
    export_usd(traj, path)
    assert _errors(path) == []
    stage = Usd.Stage.Open(str(path))
    root = stage.GetPrimAtPath("/World/Tanks/tank_0000")
    _rel(_world_translation(root), [0.0, 0.0, 0.0])
    _rel(root.GetAttribute("warpfish:offset").Get(), [0.0, 0.0, 0.0])
    c = traj.tank.centre
    walls = UsdGeom.Mesh(root.GetChild("Walls"))
    assert list(walls.GetFaceVertexCountsAttr().Get()) == [4] * 64
    m = np.array(walls.ComputeLocalToWorldTransform(0))  # row vectors
    pts = np.c_[np.array(walls.GetPointsAttr().Get()), np.ones(128)] @ m
    np.testing.assert_allclose(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]), 1.2, rtol=1e-6)
    assert sorted(set(np.round(pts[:, 2] - c[2], 9))) == [-0.3, 0.3]
    _rel(_world_box(root.GetChild("Walls")), [c - [1.2, 1.2, 0.3], c + [1.2, 1.2, 0.3]])
    floor = UsdGeom.Mesh(root.GetChild("Floor"))
    assert list(floor.GetFaceVertexCountsAttr().Get()) == [64]
    _rel(_world_box(floor.GetPrim())[:, 2], [c[2] - 0.3, c[2] - 0.3])
    post = UsdGeom.Cylinder(root.GetChild("Post_000"))
    _rel([post.GetRadiusAttr().Get(), post.GetHeightAttr().Get()], [0.07, 0.6])
    _rel(_world_translation(post.GetPrim()), [0.5 + c[0], -0.3 + c[1], c[2]])
    pos, _ = _read_back(stage, "prims", 0, 6, traj.plate_names)
    np.testing.assert_allclose(pos, traj.plate_pos[0], atol=1e-6)
    r = np.hypot(pos[..., 0] - c[0], pos[..., 1] - c[1])
    assert r.max() < 1.2 and (np.abs(pos[..., 2] - c[2]) < 0.3).all()


def test_tank_selection_and_no_grid(paper_model, tmp_path):
    """``fish`` 4-7 and 12-15 (tanks 1 and 3 of 4): only those tanks are drawn, laid out as a
    grid of two; ``tank_grid=False`` leaves every tank where it was simulated; a trajectory
    without tanks has no /World/Tanks."""
    traj = _tank_traj(paper_model, **BOX_TANKS)
    sel = np.r_[4:8, 12:16]
    path = tmp_path / "sel.usda"
    export_usd(traj, path, fish=sel, layout="instancer")
    stage = Usd.Stage.Open(str(path))
    assert [p.GetName() for p in stage.GetPrimAtPath("/World/Tanks").GetChildren()] == ["tank_0001", "tank_0003"]
    offsets = _expected_offsets(2, traj.tank.size)
    _rel(_world_translation(stage.GetPrimAtPath("/World/Tanks/tank_0003")), offsets[1])
    pos, _ = _read_back(stage, "instancer", 0, 8, traj.plate_names)
    np.testing.assert_allclose(pos[4:], traj.plate_pos[0, 12:] + offsets[1], atol=1e-5)
    np.testing.assert_allclose(pos[:4], traj.plate_pos[0, 4:8], atol=1e-6)
    export_usd(traj, tmp_path / "flat.usda", layout="prims", tank_grid=False)
    flat = Usd.Stage.Open(str(tmp_path / "flat.usda"))
    for k in range(4):
        _rel(_world_translation(flat.GetPrimAtPath(f"/World/Tanks/tank_{k:04d}")), [0.0, 0.0, 0.0])
    pos, _ = _read_back(flat, "prims", 0, 16, traj.plate_names)
    np.testing.assert_allclose(pos, traj.plate_pos[0], atol=1e-6)
    plain = Trajectory(time=traj.time, plate_pos=traj.plate_pos, plate_quat=traj.plate_quat, fish=traj.fish, dt=traj.dt)
    export_usd(plain, tmp_path / "plain.usda")
    assert not Usd.Stage.Open(str(tmp_path / "plain.usda")).GetPrimAtPath("/World/Tanks")


@pytest.mark.parametrize(
    ("tank", "fish", "tanks"),
    [
        (dict(fish=256, walls="box", size=[8.0, 8.0, 1.0], region=[7.0, 7.0, 0.6], random_cylinders=6), 256, 1),
        (dict(fish=16, tanks=64, walls="cylinder", size=[2.4, 2.4, 0.6], region=[1.5, 1.5, 0.4], random_cylinders=2,
              spheres=[[0.0, 0.0, 0.0, 0.06]]), 1024, 64),
    ],
    ids=["one_tank_of_256", "64_tanks_of_16"],
)  # fmt: skip
def test_large_tank_batches_export(paper_model, tmp_path, tank, fish, tanks):
    """A tank of 256 fish and a batch of 64 tanks x 16 fish export in the instancer layout (20
    frames: about a second, a few MB); every tank is drawn with its posts, and the instances
    sit in their tanks' offset boxes."""
    import time

    traj = _tank_traj(paper_model, frames=20, **tank)
    path = tmp_path / "big.usdc"
    t0 = time.perf_counter()
    info = export_usd(traj, path)
    seconds = time.perf_counter() - t0
    mb = path.stat().st_size / 1e6
    print(f"{fish} fish in {tanks} tanks x 20 frames: export {seconds:.2f} s, {mb:.1f} MB")
    assert (info.layout, info.fish, info.tanks) == ("instancer", fish, tanks)
    assert seconds < 30 and mb < 60
    stage = Usd.Stage.Open(str(path))
    kids = stage.GetPrimAtPath("/World/Tanks").GetChildren()
    assert [p.GetName() for p in kids] == [f"tank_{k:04d}" for k in range(tanks)]
    assert all(sum(c.IsA(UsdGeom.Cylinder) for c in k.GetChildren()) == traj.tank.cylinders.shape[1] for k in kids)
    offsets = _expected_offsets(tanks, traj.tank.size)
    pos, _ = _read_back(stage, "instancer", 19, fish, traj.plate_names)
    own = offsets[np.arange(fish) // traj.tank.fish][:, None]
    half = 0.5 * traj.tank.size
    assert (np.abs(pos - own - traj.tank.centre) < half).all()
