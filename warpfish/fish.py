"""The paper's fish (Fukumoto et al. 2009) from a scene: 2 x n plates in one closed loop.

Plate ``i`` of the left side is named ``L{i+1}``, of the right side ``R{i+1}`` (head to tail);
plate indices are ``0..n-1`` left, ``n..2n-1`` right. Joints (the solve walks them round
the loop, :mod:`warpfish.joint_loop`): fixed nose (L1-R1), left hinges (L_i-L_{i+1}), fixed
tail tip (Ln-Rn), right hinges.
Muscles: for each pair on plate ``p``, ``a-b`` from the front end of the left plate to the
rear end of the right plate, ``c-d`` from the front end of the right plate to the rear end of
the left plate, attached on the plates' mid-planes at mid-height.
"""

from __future__ import annotations

import numpy as np
import trimesh
import warp as wp

from .builder import ModelBuilder
from .geometry import Outline, fish_outline, quat_from_matrix
from .model import Model
from .scene import Scene, SceneError

__all__ = ["fish_builder", "build_model", "fish_origins", "fish_plates", "plate_mesh", "scene_outline"]


def scene_outline(scene: Scene) -> Outline:
    """The outline of the scene's fish (see :mod:`warpfish.geometry`)."""
    b, m = scene.body, scene.muscles
    try:
        return fish_outline(list(b.plate_widths), list(m.pair_plates), list(m.natural_lengths), b.head_half_width)
    except ValueError as exc:
        raise SceneError(f"{scene.path}: [body]/[muscles]: {exc}") from exc


def fish_plates(scene: Scene) -> tuple[Outline, list[dict]]:
    """The scene's outline and its fish's plates in the straight rest pose, left side (head to
    tail) then right: each ``{"side": +1 / -1, "i": position on its side, "name", "size"
    (length, thickness, height; m), "pos" (m, fish frame), "quat"}``, the arguments of
    :meth:`ModelBuilder.add_plate`."""
    b = scene.body
    outline = scene_outline(scene)
    z = np.array([0.0, 0.0, 1.0])
    plates = []
    for side, tag in ((+1, "L"), (-1, "R")):
        nd = outline.nodes(side)
        for i, width in enumerate(outline.widths):
            a = (nd[i + 1] - nd[i]) / width  # along the plate, tailward
            quat = quat_from_matrix(np.stack([a, np.cross(z, a), z], axis=1))
            size = (width, b.plate_thickness, b.plate_height)
            plates.append({"side": side, "i": i, "name": f"{tag}{i + 1}", "size": size,
                           "pos": 0.5 * (nd[i] + nd[i + 1]), "quat": quat})  # fmt: skip
    return outline, plates


def fish_builder(scene: Scene) -> ModelBuilder:
    """A ``ModelBuilder`` holding one fish of the scene, in its straight rest pose."""
    b, jt, mu = scene.body, scene.joints, scene.muscles
    outline, plates = fish_plates(scene)
    n = len(outline.widths)
    builder = ModelBuilder(gravity=scene.world.gravity, water=scene.water, body_length=outline.body_length)
    z = np.array([0.0, 0.0, 1.0])
    nodes = {+1: outline.nodes(+1), -1: outline.nodes(-1)}
    for k, pl in enumerate(plates):
        builder.add_plate(pl["name"], pl["size"], b.plate_density, pl["pos"], pl["quat"], mesh=plate_mesh(scene, k))
    left = list(range(n))
    right = list(range(n, 2 * n))
    builder.sides = (left, right)
    k, c = jt.hinge_stiffness, jt.hinge_damping
    builder.add_joint("fixed", left[0], right[0], nodes[+1][0])
    for i in range(n - 1):
        builder.add_joint("hinge", left[i], left[i + 1], nodes[+1][i + 1], z, k, c)
    builder.add_joint("fixed", left[-1], right[-1], nodes[+1][n])
    for i in reversed(range(n - 1)):
        builder.add_joint("hinge", right[i], right[i + 1], nodes[-1][i + 1], z, k, c)
    ks, cs = mu.stiffness, mu.damping
    for pair, (p, L0) in enumerate(zip(mu.pair_plates, mu.natural_lengths, strict=True)):
        builder.add_muscle(left[p], nodes[+1][p], right[p], nodes[-1][p + 1], ks, cs, L0, pair, +1.0)  # a-b
        builder.add_muscle(right[p], nodes[-1][p], left[p], nodes[+1][p + 1], ks, cs, L0, pair, -1.0)  # c-d
    return builder


def plate_mesh(scene: Scene, plate: int) -> trimesh.Trimesh | None:
    """The mesh file of plate ``plate`` (``[body] plate_meshes``), or None for the box."""
    meshes = scene.body.plate_meshes
    if not meshes or not meshes[plate]:
        return None
    try:
        mesh = trimesh.load(meshes[plate], force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise scene.error("body", "plate_meshes", f"entry {plate}: cannot read {meshes[plate]}: {exc}") from exc
    if not mesh.is_volume:
        raise scene.error("body", "plate_meshes", f"entry {plate}: {meshes[plate]} is not a closed volume")
    return mesh


def fish_origins(scene: Scene, fish_count: int) -> np.ndarray:
    """World poses [fish_count, 7] of the fish frames: fish ``k`` at ``position + k spacing Y``,
    turned by ``heading`` about +Z (float64: each fish is then simulated in its own frame,
    :class:`warpfish.State`, so a start may lie anywhere)."""
    f = scene.fish
    half = 0.5 * f.heading
    quat = np.array([0.0, 0.0, np.sin(half), np.cos(half)])
    out = np.zeros((fish_count, 7))
    out[:, :3] = np.asarray(f.position) + np.outer(np.arange(fish_count) * f.spacing, [0.0, 1.0, 0.0])
    out[:, 3:] = quat
    return out


def build_model(scene: Scene, fish_count: int = 1, device: wp.context.Device | str | None = None) -> Model:
    """The scene's fish, ``fish_count`` of them, on ``device``."""
    return fish_builder(scene).finalize(device, fish_count, fish_origins(scene, fish_count))
