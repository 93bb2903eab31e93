"""Render an exported stage with Blender: ``warpfish render RUN_OR_USD --out frame.png``.

Blender runs headless as a Python module (``bpy``, the ``blender`` extra: ``pip install
'warpfish[blender]'``; its 4.5 wheels are for CPython 3.11) in this process: the stage is
imported with Blender's own USD importer (``bpy.ops.wm.usd_import``, the path a Blender user
takes), then a camera, a sun, a sky and a ground plane are added around what was imported and
Cycles renders on the CPU. A run directory is first exported (its champion replayed to the
held-out lights, as ``warpfish export`` does) to a temporary USD file.

The camera looks down at 60 degrees from the -y side and is fitted (``camera_fit_coords``) to
the world boxes of every drawn mesh and light at the frame rendered (for a movie, at every
frame rendered): the plates, and a tank export's floors, walls, posts and spheres (the
translucent walls show the fish inside; the posts and spheres, which Blender imports without
their material, get one of their ``displayColor``). The stage's lights (``UsdLux.SphereLight``,
the fish's targets) are drawn as small glowing spheres of their radius; they cast no light of
their own. Colours are shown with Blender's ``Standard`` view transform, so a plate's colour is
its material's.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .outputs import atomic_path
from .usd import ExportError

__all__ = [
    "RenderError",
    "RenderInfo",
    "StageInfo",
    "USD_SUFFIXES",
    "DrawnMesh",
    "drawn_meshes",
    "import_bpy",
    "load_stage",
    "render",
    "stage_info",
]

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
IMAGE_SUFFIXES = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}
BPY_HINT = "pip install 'warpfish[blender]' (Blender 4.5 as a Python module; its wheels are for CPython 3.11)"


RENDER_BYTES_PER_PIXEL = 256
"""Bytes of memory Cycles takes per pixel of the image, counted generously: its combined,
denoising albedo and normal passes (float32 RGBA, 16 bytes each), the denoiser's copies and the
tiles in flight. Only for refusing a ``--size`` that cannot fit."""


class RenderError(ExportError):
    """The render cannot be done as asked (missing input, no Blender, bad frame...)."""


@dataclass
class StageInfo:
    """What the renderer needs of a stage: time codes ``start`` .. ``end`` (= frames) and the
    rate ``fps`` (time codes per second)."""

    path: Path
    start: int
    end: int
    fps: float


@dataclass
class RenderInfo:
    """What :func:`render` wrote: the still ``out`` at time code ``frame``, the optional movie
    (``movie_frames`` frames at ``movie_fps`` frames/s), wall-clock seconds of each."""

    out: Path
    frame: int
    size: tuple[int, int]
    samples: int
    seconds: float
    movie: Path | None = None
    movie_frames: int = 0
    movie_fps: float = 0.0
    movie_seconds: float = 0.0


def import_bpy():
    """Blender's ``bpy`` module, or a :class:`RenderError` saying how to install it."""
    try:
        import bpy
    except ImportError as exc:
        raise RenderError(
            f"render needs Blender's bpy module, which is not importable here ({exc}): {BPY_HINT}"
        ) from None
    return bpy


def stage_info(path: str | Path) -> StageInfo:
    """Time code range and rate of the USD file ``path``, read with usd-core; a
    :class:`RenderError` if it is missing or not a stage."""
    from pxr import Tf, Usd

    path = Path(path)
    if not path.is_file():
        raise RenderError(f"{path}: no such file")
    if path.suffix not in USD_SUFFIXES:
        raise RenderError(f"{path}: not a USD file (expected {', '.join(USD_SUFFIXES)}) or a run directory")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        why = re.sub(r"^.*? : ", "", str(exc).strip().splitlines()[-1]).strip("'")
        raise RenderError(f"{path}: not a readable USD stage ({why})") from None
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    if not stage.HasAuthoredTimeCodeRange():
        start = end = 0.0
    return StageInfo(path, int(round(start)), int(round(end)), float(stage.GetTimeCodesPerSecond()))


def _set_rate(scene, fps: float) -> None:
    """Blender's rate is ``fps / fps_base`` with an integer ``fps``: 50 -> 50 / 1, 29.97 -> 30 / 1.001."""
    n = max(1, int(math.ceil(fps - 1e-9)))
    scene.render.fps = n
    scene.render.fps_base = n / fps


def load_stage(path: str | Path) -> StageInfo:
    """Empty Blender's scene and import the USD file ``path`` into it with Blender's importer
    (metres, Z up, lights and materials on); the scene's frame range becomes the stage's time
    codes and its rate the stage's."""
    bpy = import_bpy()
    info = stage_info(path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with _blender_output_to_log():
        res = bpy.ops.wm.usd_import(filepath=str(info.path), set_frame_range=True, import_lights=True)
    if "FINISHED" not in res:
        raise RenderError(f"{info.path}: Blender could not import it ({res})")
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = info.start, info.end
    _set_rate(scene, info.fps)
    return info


@dataclass
class DrawnMesh:
    """One mesh as Blender draws it: its object ``name`` (Blender adds ``.001`` ... to repeats),
    the name of the object it is parented to or instanced by (``parent``, or None), its material
    names, ``matrix`` [4, 4] world transform (m) and ``corners`` [8, 3] of its local bounding
    box (m)."""

    name: str
    parent: str | None
    materials: list[str]
    matrix: np.ndarray
    corners: np.ndarray


def drawn_meshes(frame: int) -> list[DrawnMesh]:
    """Every mesh Blender draws at ``frame`` (``depsgraph.object_instances``: objects and the
    instances of point instancers alike, in the depsgraph's order), read while the depsgraph
    is iterated (its evaluated objects do not outlive the iteration)."""
    bpy = import_bpy()
    scene = bpy.context.scene
    scene.frame_set(frame)
    dg = bpy.context.evaluated_depsgraph_get()
    out = []
    for inst in dg.object_instances:
        obj = inst.object
        if obj.type != "MESH" or obj.name.startswith("warpfish_"):
            continue
        if inst.is_instance:
            parent = inst.parent.name if inst.parent else None
        else:
            parent = obj.parent.name if obj.parent else None
        mats = [s.material.name for s in obj.material_slots if s.material]
        corners = np.array([tuple(v) for v in obj.bound_box])
        out.append(DrawnMesh(obj.name, parent, mats, np.array(inst.matrix_world), corners))
    return out


def _world_points(frames: list[int]) -> np.ndarray:
    """[N, 3] corners of the world boxes of every drawn mesh (the plates, and a tank export's
    floors, walls, posts and spheres: the camera frames the tanks, not only their fish), and
    the positions of the lights, at ``frames``."""
    bpy = import_bpy()
    pts = []
    for f in frames:
        for d in drawn_meshes(f):
            pts.append(d.corners @ d.matrix[:3, :3].T + d.matrix[:3, 3])
        for obj in bpy.context.scene.objects:
            if obj.type == "LIGHT":
                pts.append(np.array(obj.matrix_world.translation)[None])
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def _material(name: str, colour, *, roughness: float = 0.8, emission: float = 0.0):
    bpy = import_bpy()
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    if emission > 0:
        bsdf.inputs["Emission Color"].default_value = (*colour, 1.0)
        bsdf.inputs["Emission Strength"].default_value = emission
    return mat


def _colour_shapes() -> int:
    """Give every imported mesh that has no material but a ``displayColor`` attribute (Blender
    4.5 imports ``UsdGeom`` shapes, a tank's posts and spheres, as meshes without their bound
    material, their ``displayColor`` as a colour attribute) a material of that colour. Returns
    how many it coloured."""
    bpy = import_bpy()
    mat = None
    done = 0
    for obj in bpy.context.scene.objects:
        if obj.type != "MESH" or obj.name.startswith("warpfish_") or any(s.material for s in obj.material_slots):
            continue
        if "displayColor" not in obj.data.attributes:
            continue
        if mat is None:
            mat = _material("warpfish_displayColor", (0.5, 0.5, 0.5), roughness=0.7)
            nodes = mat.node_tree.nodes
            attr = nodes.new("ShaderNodeAttribute")
            attr.attribute_name = "displayColor"
            mat.node_tree.links.new(attr.outputs["Color"], nodes["Principled BSDF"].inputs["Base Color"])
        obj.data.materials.append(mat)
        done += 1
    return done


def _stage_set(points: np.ndarray, size: tuple[int, int], samples: int) -> None:
    """Camera, sun, sky, ground and render settings around the world points [N, 3] (m)."""
    bpy = import_bpy()
    from mathutils import Vector

    scene = bpy.context.scene
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, span = 0.5 * (lo + hi), float(max(np.max(hi - lo), 0.05))

    # the stage's lights: small glowing spheres that follow them, casting no light themselves
    glow = _material("warpfish_light", (1.0, 0.62, 0.12), emission=1.5)
    for obj in list(scene.objects):
        if obj.type == "LIGHT":
            radius = float(getattr(obj.data, "shadow_soft_size", 0.02) or 0.02)
            obj.data.energy = 0.0
            bpy.ops.mesh.primitive_uv_sphere_add(radius=radius, segments=16, ring_count=8)
            ball = bpy.context.active_object
            ball.name = f"warpfish_marker_{obj.name}"
            ball.data.materials.append(glow)
            ball.parent = obj
            ball.matrix_parent_inverse.identity()
            ball.location = (0.0, 0.0, 0.0)
            ball.visible_shadow = False

    # ground: a matt plane a little below the lowest plate, far larger than the view
    bpy.ops.mesh.primitive_plane_add(size=40.0 * span, location=(centre[0], centre[1], lo[2] - 0.15 * span))
    ground = bpy.context.active_object
    ground.name = "warpfish_ground"
    ground.data.materials.append(_material("warpfish_ground", (0.30, 0.33, 0.36), roughness=0.95))

    world = bpy.data.worlds.new("warpfish_sky")
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.62, 0.68, 0.75, 1.0)
    bg.inputs["Strength"].default_value = 0.5
    scene.world = world

    sun = bpy.data.objects.new("warpfish_sun", bpy.data.lights.new("warpfish_sun", "SUN"))
    sun.data.energy = 2.5
    sun.data.angle = math.radians(8.0)
    sun.rotation_euler = Vector((-0.5, 0.7, -1.0)).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(sun)

    cam = bpy.data.objects.new("warpfish_camera", bpy.data.cameras.new("warpfish_camera"))
    cam.data.lens = 40.0
    cam.data.clip_start, cam.data.clip_end = 0.01 * span, 100.0 * span
    scene.collection.objects.link(cam)
    scene.camera = cam
    el, az = math.radians(60.0), math.radians(-100.0)  # looking down, from -y (a little -x)
    look = Vector((-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el)))
    cam.rotation_euler = look.to_track_quat("-Z", "Y").to_euler()
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    bpy.context.view_layer.update()
    corners = [Vector((x, y, z)) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    loc, _ = cam.camera_fit_coords(bpy.context.evaluated_depsgraph_get(), [c for v in corners for c in v])
    c = Vector(tuple(centre))
    cam.location = c + (loc - c) * 1.15  # a margin around the fitted box

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = True
    scene.cycles.use_denoising = True
    scene.cycles.max_bounces = 4
    scene.view_settings.view_transform = "Standard"
    scene.render.film_transparent = False


@contextmanager
def _blender_output_to_log():
    """Send what Blender prints (C-level stdout/stderr, e.g. a line per sample) to a temporary
    log instead of the terminal; restored afterwards."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile() as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _export_run(run_dir: Path, usd: Path, device: str | None) -> None:
    """Replay the champion of ``run_dir`` to its held-out lights and export it to ``usd``."""
    from .evolve import replay_champion
    from .usd import export_usd

    if device is None:
        from .warp_init import default_device

        device = default_device()
    traj, lights = replay_champion(run_dir, device)
    export_usd(traj, usd, lights=lights)


def _check_frames(info: StageInfo, frame: int | None, text: str | None) -> tuple[int, tuple[int, int]]:
    """The still's time code (default the last) and the movie's range ``"START:END"`` (default
    all), checked against the stage's time codes."""
    f = info.end if frame is None else int(frame)
    if not info.start <= f <= info.end:
        raise RenderError(f"--frame {f}: {info.path} has frames {info.start}..{info.end}")
    if text is None:
        return f, (info.start, info.end)
    try:
        a, b = (int(x) for x in text.split(":", 1))
    except ValueError:
        raise RenderError(f"--frames {text!r}: expected START:END, e.g. 0:120") from None
    if not info.start <= a <= b <= info.end:
        raise RenderError(f"--frames {text!r}: {info.path} has frames {info.start}..{info.end}")
    return f, (a, b)


def render(
    source: str | Path,
    out: str | Path,
    *,
    frame: int | None = None,
    movie: str | Path | None = None,
    size: tuple[int, int] = (640, 360),
    samples: int = 16,
    frames: str | None = None,
    stride: int = 1,
    fps: float | None = None,
    device: str | None = None,
) -> RenderInfo:
    """Render ``source`` (a .usd/.usda/.usdc/.usdz file, or an evolve run directory whose
    champion is exported first) to the image ``out`` (.png or .jpg) at time code ``frame``
    (default the last), ``size`` (width, height) pixels, ``samples`` Cycles samples per pixel.
    ``movie``: also write an MP4 (H.264) of time codes ``frames`` (``"START:END"``, default all)
    every ``stride``-th, played at ``fps`` frames/s (default the stage's rate / stride: real
    time). ``device``: the Warp device of a champion replay. Bad requests raise
    :class:`RenderError` before anything is written."""
    src, out = Path(source), Path(out)
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        raise RenderError(f"--out {out}: the image must end in {', '.join(IMAGE_SUFFIXES)}")
    for p in (out, Path(movie)) if movie else (out,):
        if not p.parent.is_dir() or not os.access(p.parent, os.W_OK):
            raise RenderError(f"{p}: cannot write into {p.parent} (missing or not writable)")
    if movie is not None and Path(movie).suffix.lower() != ".mp4":
        raise RenderError(f"--movie {movie}: the movie must end in .mp4")
    w, h = size
    if w < 16 or h < 16 or (movie is not None and (w % 2 or h % 2)):
        raise RenderError(f"--size {w}x{h}: at least 16x16, and even for a movie (H.264)")
    if samples < 1 or stride < 1 or (fps is not None and not fps > 0):
        raise RenderError("--samples and --stride must be >= 1 and --fps > 0")
    if not src.exists():
        raise RenderError(f"{src}: no such file or run directory")
    from .budget import Need

    # Cycles' buffers: the combined and denoising passes, float32 RGBA each, and the denoiser's
    need = Need(f"rendering {w:,} x {h:,} pixels", "cpu")
    need.add(f"the {w * h:,} pixels' render buffers", RENDER_BYTES_PER_PIXEL * w * h, 0.0, "a smaller --size")
    need.check()
    if src.is_dir():
        from .budget import replay_need
        from .checkpoint import CheckpointError
        from .evolve import check_run_directory, load_champion

        try:
            check_run_directory(src)
        except CheckpointError as exc:
            raise RenderError(str(exc)) from None
        replay_need(load_champion(src)[0], 1, f"the champion of {src}").check()
    if not src.is_dir():
        _check_frames(stage_info(src), frame, frames)  # before Blender is loaded
    bpy = import_bpy()

    with tempfile.TemporaryDirectory(prefix="warpfish_render_") as tmp:
        tmp = Path(tmp)
        if src.is_dir():
            usd = tmp / "champion.usdc"
            _export_run(src, usd, device)
        else:
            usd = src
        info = stage_info(usd)
        f, (a, b) = _check_frames(info, frame, frames)
        load_stage(usd)
        scene = bpy.context.scene
        shown = list(range(a, b + 1, stride)) if movie else [f]
        points = _world_points(shown if f in shown else [*shown, f])
        if len(points) == 0:
            raise RenderError(f"{src}: Blender draws nothing of it (no meshes)")
        _colour_shapes()
        _stage_set(points, (w, h), samples)

        scene.render.image_settings.file_format = IMAGE_SUFFIXES[out.suffix.lower()]
        scene.render.image_settings.color_mode = "RGB"
        scene.render.filepath = str(tmp / f"still{out.suffix.lower()}")
        scene.frame_set(f)
        t0 = time.perf_counter()
        with _blender_output_to_log():
            bpy.ops.render.render(write_still=True)
        result = RenderInfo(out, f, (w, h), samples, time.perf_counter() - t0)
        with atomic_path(out) as dst:  # Blender wrote into the temporary folder: move it into place
            shutil.move(scene.render.filepath, dst)

        if movie is not None:
            movie = Path(movie)
            rate = info.fps / stride if fps is None else float(fps)
            scene.frame_start, scene.frame_end, scene.frame_step = a, b, stride
            _set_rate(scene, rate)
            scene.render.image_settings.file_format = "FFMPEG"
            scene.render.ffmpeg.format = "MPEG4"
            scene.render.ffmpeg.codec = "H264"
            scene.render.ffmpeg.constant_rate_factor = "HIGH"
            scene.render.filepath = str(tmp / "movie_")
            t0 = time.perf_counter()
            with _blender_output_to_log():
                bpy.ops.render.render(animation=True)
            made = sorted(tmp.glob("movie_*"))
            if not made:
                raise RenderError(f"--movie {movie}: Blender wrote no movie")
            with atomic_path(movie) as dst:
                shutil.move(made[0], dst)
            result.movie, result.movie_frames, result.movie_fps = movie, len(shown), rate
            result.movie_seconds = time.perf_counter() - t0
    return result


def add_arguments(p) -> None:
    """The ``warpfish render`` options on the argparse parser ``p``."""
    from .warp_init import DEVICE_HELP

    p.add_argument("source", help="a run directory (its champion is exported first) or a .usd/.usda/.usdc/.usdz file")
    p.add_argument("--out", required=True, help="the image to write (.png or .jpg), with --movie too")
    p.add_argument("--frame", type=int, default=None, help="time code (= frame) of the image, default the last")
    p.add_argument("--movie", default=None, help="also write an MP4 (H.264) of the animation")
    p.add_argument("--frames", default=None, metavar="START:END", help="time codes of the movie, default all")
    p.add_argument("--stride", type=int, default=1, help="render every K-th frame of the movie (default 1)")
    p.add_argument("--fps", type=float, default=None, help="movie frame rate (default the stage's rate / stride)")
    p.add_argument("--size", default="640x360", help="WIDTHxHEIGHT pixels (default 640x360)")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples per pixel (default 16, denoised)")
    p.add_argument("--device", default=None, help="for a champion replay: " + DEVICE_HELP)


def run_command(args) -> int:
    """``warpfish render``: :func:`render` with the parsed ``args``; prints what was written."""
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise RenderError(f"--size {args.size!r}: expected WIDTHxHEIGHT, e.g. 640x360") from None
    info = render(
        args.source,
        args.out,
        frame=args.frame,
        movie=args.movie,
        size=(w, h),
        samples=args.samples,
        frames=args.frames,
        stride=args.stride,
        fps=args.fps,
        device=args.device,
    )
    bpy = import_bpy()
    how = f"Blender {bpy.app.version_string}, Cycles on the CPU, {info.samples} samples"
    print(f"wrote {info.out} (time code {info.frame} of {args.source}, {w}x{h}, {info.seconds:.1f} s; {how})")
    if info.movie is not None:
        each = info.movie_seconds / max(info.movie_frames, 1)
        print(f"wrote {info.movie} ({info.movie_frames} frames at {info.movie_fps:g} frames/s, "
              f"{info.movie_seconds:.1f} s, {each:.1f} s a frame)")  # fmt: skip
    return 0
