"""Blender (bpy 4.5, the ``blender`` extra) imports both USD layouts as usd-core reads them:
every plate's world transform at several frames, the frame range, names, colours and flat
normals; and ``warpfish render`` draws the fish in their colours, as a still and as a movie."""

from __future__ import annotations

import colorsys
import platform
import re
import sys

import numpy as np
import pytest
from helpers import seek_file, shipped_evolution
from pxr import Usd, UsdGeom, UsdShade

import warpfish
import warpfish.cli
from warpfish.usd import export_usd, fish_colours

# the bpy wheels on the package registry: CPython 3.11 on these platforms (bpy 4.5)
BPY_PLATFORMS = {("Linux", "x86_64"), ("Windows", "AMD64"), ("Darwin", "arm64"), ("Darwin", "x86_64")}


@pytest.fixture(scope="module")
def bpy():
    """Blender's module. Where a bpy wheel exists and bpy is missing the test fails (the install
    step is broken); it is skipped only where bpy cannot be installed."""
    try:
        import bpy
    except ImportError as exc:
        where = (platform.system(), platform.machine())
        if sys.version_info[:2] == (3, 11) and where in BPY_PLATFORMS:
            pytest.fail(
                f"bpy is installable here (CPython 3.11, {where}) but not installed ({exc}): pip install '.[blender]'"
            )
        pytest.skip(
            f"bpy cannot be installed here: its wheels are for CPython 3.11 on {sorted(BPY_PLATFORMS)}, "
            f"this is Python {platform.python_version()} on {where}"
        )
    return bpy


def _usd_plates(stage, layout: str, t: int, names: list[str]) -> dict[tuple[int, str], np.ndarray]:
    """(fish, plate name) -> world matrix [4, 4] (column vectors, as Blender's) of every plate
    usd-core draws at time code t (the instancer's hidden instances left out)."""
    out = {}
    if layout == "prims":
        for prim in stage.Traverse():
            if prim.IsA(UsdGeom.Mesh):
                fish = int(prim.GetParent().GetName().split("_")[1])
                out[fish, prim.GetName()] = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)).T
    else:
        inst = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish"))
        hidden = set(inst.GetInvisibleIdsAttr().Get(t) or [])
        mats = iter(inst.ComputeInstanceTransformsAtTime(t, t))  # visible instances, in order
        for k in range(len(inst.GetIdsAttr().Get())):
            if k not in hidden:
                out[k // len(names), names[k % len(names)]] = np.array(next(mats)).T
    return out


def _blender_plates(layout: str, t: int, names: list[str]):
    """(fish, plate name) -> (world matrix [4, 4], material names) of every mesh Blender draws
    at frame t. Blender suffixes repeated object names (L1, L1.001 ...): the base name must be
    a plate's. Prims: the fish is the parent object; instancer: the instance's place among the
    drawn instances (fish after fish, plate after plate, hidden fish left out)."""
    from warpfish.render import drawn_meshes

    drawn = drawn_meshes(t)
    base = [re.sub(r"\.\d{3}$", "", d.name) for d in drawn]
    assert set(base) <= set(names), base
    if layout == "prims":
        return {(int(d.parent.split("_")[1]), b): (d.matrix, d.materials) for d, b in zip(drawn, base, strict=True)}
    assert {d.parent for d in drawn} == {"Fish"}
    return drawn, base


def _compare(usd: np.ndarray, blender: np.ndarray) -> tuple[float, float, float]:
    """(position error in m, rotation error in degrees, largest scale error) between two world
    matrices [4, 4]. The rotations are the matrices' nearest rotations (polar decomposition):
    a reader that builds the matrix from a not quite unit half-precision quaternion, as Blender
    does, scales the plate by its squared norm (1 +- 1e-3) without turning it."""
    u, s, vt = np.linalg.svd(blender[:3, :3])
    r_usd, r_bl = usd[:3, :3], u @ vt
    dp = float(np.linalg.norm(usd[:3, 3] - blender[:3, 3]))
    dr = float(np.degrees(np.arccos(np.clip((np.trace(r_usd.T @ r_bl) - 1) / 2, -1, 1))))
    return dp, dr, float(np.abs(s - 1).max())


@pytest.mark.parametrize("layout", ["prims", "instancer"])
def test_blender_imports_the_export_as_usd_core_reads_it(bpy, traj, tmp_path, layout):
    """Every plate's world transform in Blender equals usd-core's to 1 mm and 1 degree at frames
    0, 7, 19 and 25 (fish 1 is hidden from frame 20: usd-core hides it in both layouts; Blender
    hides the instancer's hidden instances, but not the prims layout's animated visibility, and
    draws it frozen at its last finite pose, which is what the file holds). Blender's frame N
    is time code N; its frame range is the stage's; the plates keep their names L1..R6; each
    fish's left and right materials have the colours exported, different from fish to fish;
    each box plate is 24 vertices and 6 faces with its faces' normals (flat shading)."""
    from warpfish.render import load_stage

    path = tmp_path / f"fish_{layout}.usdc"
    export_usd(traj, path, layout=layout)
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == 50.0 == stage.GetFramesPerSecond()  # exactly

    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert "FINISHED" in bpy.ops.wm.usd_import(filepath=str(path))
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (0, 30)
    names = traj.plate_names
    worst = [0.0, 0.0, 0.0]
    for t in (0, 7, 19, 25):
        usd = _usd_plates(stage, layout, t, names)
        assert len(usd) == (24 if t >= 20 and layout == "instancer" else 36)
        got = _blender_plates(layout, t, names)
        if layout == "instancer":
            drawn, base = got
            assert base == [name for (_, name) in usd]  # the same plates, in order
            got = {key: (d.matrix, d.materials) for key, d in zip(usd, drawn, strict=True)}
        assert set(got) == set(usd)
        for key, (m, mats) in got.items():
            dp, dr, ds = _compare(usd[key], m)
            worst = [max(worst[0], dp), max(worst[1], dr), max(worst[2], ds)]
            assert dp <= 1e-3 and dr <= 1.0 and ds <= 2e-3, (t, key, dp, dr, ds)
            fish, side = key[0], "L" if key[1].startswith("L") else "R"
            group = "Fish" if layout == "prims" else "Colour"
            assert mats == [f"{group}_{fish:03d}_{side}"]
    print(f"{layout}: worst position error {worst[0] * 1000:.4f} mm, rotation {worst[1]:.4f} deg, scale {worst[2]:.1e}")
    if layout == "instancer":
        assert worst[1] < 0.1  # the half-precision orientations (about 0.03 deg), not none

    # colours: the material Blender made from each fish's UsdPreviewSurface has its colour
    want = fish_colours(3, len(names))
    seen = []
    for fish in range(3):
        for side, plate in (("L", 0), ("R", len(names) // 2)):
            name = f"{'Fish' if layout == 'prims' else 'Colour'}_{fish:03d}_{side}"
            bsdf = bpy.data.materials[name].node_tree.nodes["Principled BSDF"]
            colour = np.array(bsdf.inputs["Base Color"].default_value)[:3]
            np.testing.assert_allclose(colour, want[fish, plate], atol=1e-6)
            shader = UsdShade.Material(stage.GetPrimAtPath(f"/World/Looks/{name}")).ComputeSurfaceSource()[0]
            np.testing.assert_allclose(shader.GetInput("diffuseColor").Get(), colour, atol=1e-6)
            seen.append(colour)
    assert min(np.abs(a - b).max() for i, a in enumerate(seen) for b in seen[i + 1 :]) > 0.05

    # flat shading: every corner normal is its face's normal
    for obj in bpy.data.objects:
        if obj.type == "MESH":
            me = obj.data
            assert (len(me.vertices), len(me.polygons)) == (24, 6)
            corner = np.array([tuple(n.vector) for n in me.corner_normals])
            face = np.array([tuple(p.normal) for p in me.polygons for _ in range(p.loop_total)])
            np.testing.assert_allclose(corner, face, atol=1e-5)

    info = load_stage(path)  # warpfish's own loading sets the rate too (Blender's importer does not)
    assert (info.start, info.end, info.fps) == (0, 30, 50.0)
    scene = bpy.context.scene  # a new one
    assert scene.render.fps / scene.render.fps_base == 50.0 and scene.frame_end == 30


def _hue_pixels(png, colour: np.ndarray) -> int:
    """Pixels of the image file ``png`` of the hue of ``colour`` [3] (within 0.04), saturated."""
    import matplotlib.image

    img = matplotlib.image.imread(str(png))[..., :3].reshape(-1, 3)
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in img[:: max(1, len(img) // 40000)]])
    h = colorsys.rgb_to_hsv(*colour)[0]
    dh = np.abs((hsv[:, 0] - h + 0.5) % 1.0 - 0.5)
    return int(np.sum((dh < 0.04) & (hsv[:, 1] > 0.3) & (hsv[:, 2] > 0.1)))


def test_render_draws_each_fish_in_its_colour(bpy, traj, tmp_path, capsys):
    """``warpfish render`` of a prims export: each of the 3 fish shows as many pixels of its
    hue; the ground and sky are grey (the corners of the picture are unsaturated)."""
    import matplotlib.image

    path = tmp_path / "fish.usda"
    export_usd(traj, path, layout="prims")
    out = tmp_path / "frame.png"
    args = ["render", str(path), "--out", str(out), "--frame", "10", "--size", "240x136", "--samples", "8"]
    assert warpfish.cli.main(args) == 0
    assert re.search(r"wrote .*frame\.png \(time code 10 of .*240x136", capsys.readouterr().out)
    img = matplotlib.image.imread(str(out))
    assert img.shape[:2] == (136, 240)
    colours = fish_colours(3, 12)
    counts = [_hue_pixels(out, colours[f, 6]) for f in range(3)]
    assert min(counts) > 40, counts
    for corner in (img[0, 0, :3], img[-1, -1, :3], img[0, -1, :3]):
        assert colorsys.rgb_to_hsv(*corner)[1] < 0.25


def test_render_writes_a_movie(bpy, traj, tmp_path, capsys):
    """``--movie`` of the instancer layout every 10th frame: an MP4 that Blender reads back as
    4 frames (time codes 0, 10, 20, 30) played at 50 / 10 = 5 frames/s."""
    path = tmp_path / "fish.usdc"
    export_usd(traj, path, layout="instancer")
    movie = tmp_path / "swim.mp4"
    args = ["render", str(path), "--out", str(tmp_path / "f.png"), "--movie", str(movie), "--stride", "10"]
    assert warpfish.cli.main([*args, "--size", "96x54", "--samples", "2"]) == 0
    assert "swim.mp4 (4 frames at 5 frames/s" in capsys.readouterr().out
    assert movie.read_bytes()[4:8] == b"ftyp"
    clip = bpy.data.movieclips.load(str(movie))
    assert clip.frame_duration == 4 and tuple(clip.size) == (96, 54)
    assert clip.fps == pytest.approx(5.0)


def test_render_of_a_run_directory_exports_its_champion_first(bpy, tmp_path, capsys):
    """A run directory renders its champion's replay to the 20 held-out lights (as ``warpfish
    export`` writes it): the image shows the 20 lights' glowing markers and fish."""
    import matplotlib.image

    from warpfish.evolve import evolve

    seek_file(tmp_path, shipped_evolution(), population=4, generations=1, trials=1, episode_seconds=0.4, workers=1)
    evolve(warpfish.load_scene(tmp_path / "seek.toml"), tmp_path / "run", progress=False)
    out = tmp_path / "champion.png"
    args = ["render", str(tmp_path / "run"), "--out", str(out), "--size", "320x180", "--samples", "4"]
    assert warpfish.cli.main(args) == 0
    assert re.search(r"wrote .*champion\.png \(time code 20 of ", capsys.readouterr().out)  # 0.4 s at 50 fps
    img = matplotlib.image.imread(str(out))[..., :3]
    assert img.shape == (180, 320, 3)
    marker = np.array([1.0, 0.62, 0.12])  # the lights' orange-yellow markers (hue 0.1)
    assert _hue_pixels(out, marker) > 20
    # the 20 fish start together (their pile is small here): several of their hues show, counting
    # only hues far from the markers'. Cycles' noise moves a hue's count by a pixel or two from
    # run to run (at 160 x 90 a hue of 4 pixels came and went), so 320 x 180 and 10 pixels: the
    # hues that show have 20-55 (measured 2026-12-15, six renders), the others at most 4
    colours = fish_colours(20, 12)[:, 6]
    far = [c for c in colours if abs((colorsys.rgb_to_hsv(*c)[0] - 0.1 + 0.5) % 1.0 - 0.5) > 0.15]
    assert sum(_hue_pixels(out, c) >= 10 for c in far) >= 4
    assert not (tmp_path / "run" / "champion.usdc").exists()  # the export was temporary


# -- tanks -------------------------------------------------------------------------------------


def _tank_traj(frames: int = 3):
    """4 box tanks (2 x 1.5 x 0.5 m) of 4 rigid rest-pose fish each at ``tank_origins``, a fixed
    post, a drawn post and a sphere per tank, held still ``frames`` frames at 50 fps (built as
    test_usd.py's tank trajectories are)."""
    from warpfish.fish import build_model
    from warpfish.scene import load_scene
    from warpfish.tank import tank_layout, tank_origins
    from warpfish.trajectory import Trajectory

    scene = load_scene("scenes/fukumoto2009.toml")
    model = build_model(scene, "cpu")
    tank = dict(fish=4, tanks=4, walls="box", size=[2.0, 1.5, 0.5], region=[1.4, 1.0, 0.2], random_cylinders=1,
                cylinders=[[0.6, 0.45, 0.05]], spheres=[[-0.6, 0.4, 0.05, 0.08]])  # fmt: skip
    scene = scene.replace("tank", **tank)
    layout = tank_layout(scene)
    poses = model.rest_poses(layout.fish_count, tank_origins(scene, layout, model.description.body_length))
    return Trajectory(time=np.arange(frames) * 0.02, plate_pos=np.repeat(poses[None, ..., :3], frames, axis=0),
                      plate_quat=np.repeat(poses[None, ..., 3:], frames, axis=0), fish=model.description,
                      dt=scene.solver.dt, scene_json=scene.to_json(), tank=layout)  # fmt: skip


@pytest.fixture(scope="module")
def tank_traj():
    return _tank_traj()


def _children(bpy, parent: str) -> dict[str, object]:
    """Base name (Blender's ``.001`` suffix dropped) -> object, of the objects parented to
    ``parent``."""
    return {re.sub(r"\.\d{3}$", "", o.name): o for o in bpy.data.objects if o.parent and o.parent.name == parent}


@pytest.mark.parametrize("layout", ["prims", "instancer"])
def test_blender_imports_tanks_where_usd_core_puts_them(bpy, tank_traj, tmp_path, layout):
    """Each tank arrives as an empty ``tank_000k`` at its grid offset holding its Floor and
    Walls (the box's size, about its offset centre, the walls' material translucent), its posts
    (2 r across, the tank's height tall, on the post's offset axis) and its sphere (2 r across)
    as meshes; the fish are offset with their tanks; and the render's framing
    (``_world_points``) is the four tanks' walls, fish inside."""
    from warpfish.render import _world_points, load_stage
    from warpfish.usd import tank_offsets

    tank = tank_traj.tank
    path = tmp_path / f"tanks_{layout}.usdc"
    export_usd(tank_traj, path, layout=layout)
    load_stage(path)
    offsets = tank_offsets(4, tank.size)
    centre, size = tank.centre, tank.size
    bottom, top = tank.post_span
    for k in range(4):
        root = bpy.data.objects[f"tank_{k:04d}"]
        assert root.type == "EMPTY"
        np.testing.assert_allclose(root.matrix_world.translation, offsets[k], atol=1e-6)
        kids = _children(bpy, root.name)
        assert sorted(kids) == ["Floor", "Post_000", "Post_001", "Sphere_000", "Walls"]
        assert all(o.type == "MESH" for o in kids.values())
        np.testing.assert_allclose(kids["Walls"].dimensions, size, rtol=1e-6)
        np.testing.assert_allclose(kids["Walls"].matrix_world.translation, centre + offsets[k], atol=1e-6)
        np.testing.assert_allclose(kids["Floor"].dimensions[:2], size[:2], rtol=1e-6)
        assert [s.material.name for s in kids["Walls"].material_slots] == ["Tank_Walls"]
        for c, (x, y, r) in enumerate(tank.cylinders[k]):
            post = kids[f"Post_{c:03d}"]
            dims = np.array(post.dimensions)
            assert dims[0] == pytest.approx(2 * r, rel=1e-6) and dims[2] == pytest.approx(top - bottom, rel=1e-6)
            assert dims[1] == pytest.approx(2 * r, rel=0.06)  # Blender's tessellation of the round side
            want = [x + offsets[k, 0], y + offsets[k, 1], 0.5 * (bottom + top)]
            np.testing.assert_allclose(post.matrix_world.translation, want, atol=1e-6)
        x, y, z, r = tank.spheres[k, 0]
        ball = kids["Sphere_000"]
        assert ball.dimensions[0] == pytest.approx(2 * r, rel=1e-6)
        np.testing.assert_allclose(ball.matrix_world.translation, [x, y, z] + offsets[k], atol=1e-6)
    bsdf = bpy.data.materials["Tank_Walls"].node_tree.nodes["Principled BSDF"]
    assert bsdf.inputs["Alpha"].default_value == pytest.approx(0.2)
    pts = _world_points([0])
    np.testing.assert_allclose(pts.min(axis=0), centre - 0.5 * size + offsets.min(axis=0), atol=1e-5)
    np.testing.assert_allclose(pts.max(axis=0), centre + 0.5 * size + offsets.max(axis=0), atol=1e-5)
    if layout == "prims":
        for f in range(16):
            np.testing.assert_allclose(bpy.data.objects[f"Fish_{f:03d}"].matrix_world.translation, offsets[f // 4])


def test_render_frames_the_tanks(bpy, tank_traj, tmp_path, capsys):
    """``warpfish render`` of a 4-tank export: every corner of every tank's walls is in the
    camera's view, the posts and spheres (imported without their material) get one of their
    displayColor, and the floors' sand colour shows over a tenth of the picture."""
    import matplotlib.image
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    from warpfish.usd import FLOOR_COLOUR, tank_offsets

    path = tmp_path / "tanks.usdc"
    export_usd(tank_traj, path)
    out = tmp_path / "tanks.png"
    assert warpfish.cli.main(["render", str(path), "--out", str(out), "--size", "160x90", "--samples", "4"]) == 0
    assert "tanks.png" in capsys.readouterr().out
    scene = bpy.context.scene
    tank = tank_traj.tank
    for off in tank_offsets(4, tank.size):
        for sign in np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]):
            p = world_to_camera_view(scene, scene.camera, Vector(tank.centre + off + 0.5 * sign * tank.size))
            assert 0.0 < p.x < 1.0 and 0.0 < p.y < 1.0 and p.z > 0, (off, sign, tuple(p))
    posts = [o for o in bpy.data.objects if re.match(r"(Post|Sphere)_\d{3}", o.name)]
    assert len(posts) == 12 and all(o.material_slots[0].material.name == "warpfish_displayColor" for o in posts)
    img = matplotlib.image.imread(str(out))[..., :3]
    assert img.shape == (90, 160, 3)
    sand = colorsys.rgb_to_hsv(*FLOOR_COLOUR)[0]
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in img.reshape(-1, 3)])
    # the sand colour in the picture (sRGB, sunlit: saturation about 0.1) covers 22 % of it (measured
    # 2026-12-22); the sky and ground are grey-blue (hue 0.55-0.6)
    floor = (np.abs(hsv[:, 0] - sand) < 0.06) & (hsv[:, 1] > 0.04) & (hsv[:, 2] > 0.6)
    assert floor.mean() > 0.1, floor.mean()
