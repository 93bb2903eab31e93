"""The paper's fish (Fukumoto et al. 2009) as a scene lays it out, numpy only: its plates,
joints and muscles in the straight rest pose, in the fish frame.

One definition of the fish's topology, for the builder (:func:`warpfish.fish.fish_builder`,
which makes the model the kernels integrate) and for the scene's spring check
(:mod:`warpfish.stability`, which runs when a scene is made and so builds no model).

Plate ``i`` of the left side is named ``L{i+1}``, of the right side ``R{i+1}`` (head to tail);
plate indices are ``0..n-1`` left, ``n..2n-1`` right. Joints (the solve walks them round
the loop, :mod:`warpfish.joint_loop`): fixed nose (L1-R1), left hinges (L_i-L_{i+1}), fixed
tail tip (Ln-Rn), right hinges.
Muscles: for each pair on plate ``p``, ``a-b`` from the front end of the left plate to the
rear end of the right plate, ``c-d`` from the front end of the right plate to the rear end of
the left plate, attached on the plates' mid-planes at mid-height.

``scene`` is a :class:`warpfish.scene.Scene` (this module sits below it and reads its
sections). A plate given as a mesh file (``[body] plate_meshes``) is read with trimesh, imported
only then: a scene of box plates, as every shipped one, needs numpy alone.
"""

from __future__ import annotations

import numpy as np

from .errors import SceneError
from .geometry import Outline, fish_outline, quat_from_matrix

__all__ = ["fish_joints", "fish_muscles", "fish_plates", "plate_mesh", "scene_outline"]


def scene_outline(scene) -> Outline:
    """The outline of the scene's fish (see :mod:`warpfish.geometry`)."""
    b, m = scene.body, scene.muscles
    try:
        return fish_outline(list(b.plate_widths), list(m.pair_plates), list(m.natural_lengths), b.head_half_width)
    except ValueError as exc:
        raise SceneError(f"{scene.path}: [body]/[muscles]: {exc}") from exc


def fish_plates(scene) -> tuple[Outline, list[dict]]:
    """The scene's outline and its fish's plates in the straight rest pose, left side (head to
    tail) then right: each ``{"side": +1 / -1, "i": position on its side, "name", "size"
    (length, thickness, height; m), "pos" (m, fish frame), "quat"}``, the arguments of
    :meth:`~warpfish.builder.ModelBuilder.add_plate`."""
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


def fish_joints(scene, outline: Outline) -> list[dict]:
    """The joints round the loop, in order: each ``{"kind": "fixed" / "hinge", "parent",
    "child", "anchor" (m, fish frame), "axis", "stiffness", "damping"}``, the arguments of
    :meth:`~warpfish.builder.ModelBuilder.add_joint`."""
    jt = scene.joints
    n = len(outline.widths)
    left, right = list(range(n)), list(range(n, 2 * n))
    z = np.array([0.0, 0.0, 1.0])
    nodes = {+1: outline.nodes(+1), -1: outline.nodes(-1)}
    k, c = jt.hinge_stiffness, jt.hinge_damping

    def joint(kind, parent, child, anchor, axis=(0.0, 0.0, 1.0), stiffness=0.0, damping=0.0):
        return {"kind": kind, "parent": parent, "child": child, "anchor": anchor, "axis": axis,
                "stiffness": stiffness, "damping": damping}  # fmt: skip

    joints = [joint("fixed", left[0], right[0], nodes[+1][0])]
    joints += [joint("hinge", left[i], left[i + 1], nodes[+1][i + 1], z, k, c) for i in range(n - 1)]
    joints.append(joint("fixed", left[-1], right[-1], nodes[+1][n]))
    joints += [joint("hinge", right[i], right[i + 1], nodes[-1][i + 1], z, k, c) for i in reversed(range(n - 1))]
    return joints


def fish_muscles(scene, outline: Outline) -> list[dict]:
    """The muscles, two per pair (a-b, then c-d): each ``{"plate_a", "point_a" (m, fish
    frame), "plate_b", "point_b", "stiffness", "damping", "natural_length", "pair", "sign"}``,
    the arguments of :meth:`~warpfish.builder.ModelBuilder.add_muscle`."""
    mu = scene.muscles
    n = len(outline.widths)
    left, right = list(range(n)), list(range(n, 2 * n))
    nodes = {+1: outline.nodes(+1), -1: outline.nodes(-1)}
    ks, cs = mu.stiffness, mu.damping
    muscles = []
    for pair, (p, L0) in enumerate(zip(mu.pair_plates, mu.natural_lengths, strict=True)):
        for a, point_a, b, point_b, sign in (
            (left[p], nodes[+1][p], right[p], nodes[-1][p + 1], +1.0),  # a-b
            (right[p], nodes[-1][p], left[p], nodes[+1][p + 1], -1.0),  # c-d
        ):
            muscles.append({"plate_a": a, "point_a": point_a, "plate_b": b, "point_b": point_b, "stiffness": ks,
                            "damping": cs, "natural_length": L0, "pair": pair, "sign": sign})  # fmt: skip
    return muscles


def plate_mesh(scene, plate: int):
    """The mesh file of plate ``plate`` (``[body] plate_meshes``) as a ``trimesh.Trimesh``, or
    None for the box."""
    meshes = scene.body.plate_meshes
    if not meshes or not meshes[plate]:
        return None
    import trimesh  # only for a plate given as a mesh file (see the module docstring)

    try:
        mesh = trimesh.load(meshes[plate], force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise scene.error("body", "plate_meshes", f"entry {plate}: cannot read {meshes[plate]}: {exc}") from exc
    if not mesh.is_volume:
        raise scene.error("body", "plate_meshes", f"entry {plate}: {meshes[plate]} is not a closed volume")
    return mesh
