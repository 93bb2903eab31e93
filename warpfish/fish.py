"""The paper's fish (Fukumoto et al. 2009) from a scene: 2 x n plates in one closed loop, as a
builder and a model. Its layout (plate, joint and muscle names and indices, numpy only) is
:mod:`warpfish.layout`, whose names this module exports too.
"""

from __future__ import annotations

import json

import numpy as np
import warp as wp

from .builder import ModelBuilder
from .layout import fish_joints, fish_muscles, fish_plates, plate_mesh, scene_outline
from .model import Model, placement_origins
from .scene import Scene

__all__ = ["MODEL_TABLES", "build_model", "fish_builder", "fish_origins", "fish_plates", "model_for", "plate_mesh",
           "scene_outline"]  # fmt: skip


def fish_builder(scene: Scene) -> ModelBuilder:
    """A ``ModelBuilder`` holding one fish of the scene, in its straight rest pose (the
    layout of :mod:`warpfish.layout`)."""
    outline, plates = fish_plates(scene)
    n = len(outline.widths)
    builder = ModelBuilder(gravity=scene.world.gravity, water=scene.water, body_length=outline.body_length)
    for k, pl in enumerate(plates):
        builder.add_plate(pl["name"], pl["size"], scene.body.plate_density, pl["pos"], pl["quat"],
                          mesh=plate_mesh(scene, k))  # fmt: skip
    builder.sides = (list(range(n)), list(range(n, 2 * n)))
    for j in fish_joints(scene, outline):
        builder.add_joint(j["kind"], j["parent"], j["child"], j["anchor"], j["axis"], j["stiffness"], j["damping"])
    for m in fish_muscles(scene, outline):
        builder.add_muscle(m["plate_a"], m["point_a"], m["plate_b"], m["point_b"], m["stiffness"], m["damping"],
                           m["natural_length"], m["pair"], m["sign"])  # fmt: skip
    return builder


def fish_origins(scene: Scene, fish_count: int) -> np.ndarray:
    """World poses [fish_count, 7] of the fish frames of a batch of the scene:
    :func:`warpfish.model.placement_origins` of its ``[fish]``."""
    return placement_origins(scene.fish, fish_count)


def build_model(scene: Scene, device: wp.context.Device | str | None = None) -> Model:
    """The scene's fish on ``device``: one model for a batch of any size, placed by the scene's
    ``[fish]`` (:meth:`warpfish.Model.state`)."""
    return fish_builder(scene).finalize(device, scene.fish)


MODEL_TABLES = ("body", "joints", "muscles", "water", "world", "fish")
"""The scene tables a model depends on: two scenes equal in these have the same model."""


def model_for(scene: Scene, device: wp.context.Device | str | None = None) -> Model:
    """The scene's model on ``device``, built once per process and shared: every evaluation of
    an evolution (training, validation, champion selection, held-out lights) and every scene
    equal to ``scene`` in :data:`MODEL_TABLES` on the same device uses this one model, whatever
    its batch. The model is never changed once built (the kernels only read it)."""
    device = wp.get_device(device)
    key = (json.dumps({t: getattr(scene, t).to_dict() for t in MODEL_TABLES}, sort_keys=True), device.alias)
    model = _MODELS.get(key)
    if model is None:
        model = _MODELS[key] = build_model(scene, device)
    return model


_MODELS: dict[tuple[str, str], Model] = {}
