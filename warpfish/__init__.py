"""warpfish: artificial fish of rigid plates and crossed spring muscles in NVIDIA Warp.

Quick start::

    import warpfish
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = warpfish.build_model(scene, fish_count=4, device="cpu")
    result = warpfish.simulate(model, scene, seconds=1.0)
"""

from .analysis import SwimSummary, summarize
from .builder import ModelBuilder
from .drive import OpenLoopDrive
from .fish import build_model, fish_builder
from .model import Control, Model, State
from .scene import Scene, SceneError, load_scene, scene_from_dict
from .simulate import Trajectory, simulate
from .solver import XPBDSolver

__all__ = [
    "Control",
    "Model",
    "ModelBuilder",
    "OpenLoopDrive",
    "Scene",
    "SceneError",
    "State",
    "SwimSummary",
    "Trajectory",
    "XPBDSolver",
    "build_model",
    "fish_builder",
    "load_scene",
    "scene_from_dict",
    "simulate",
    "summarize",
]
__version__ = "0.1.0"
