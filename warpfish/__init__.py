"""warpfish: artificial fish of rigid plates and crossed spring muscles in NVIDIA Warp.

Quick start::

    import warpfish
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = warpfish.build_model(scene, fish_count=4, device="cpu")
    result = warpfish.simulate(model, scene, seconds=1.0)
"""

from pathlib import Path as _Path

# Installed, ``warpfish.kernels`` and ``warpfish.scenes`` are subpackages (pyproject maps the
# top-level kernels/ and scenes/ folders there). In a source checkout they sit beside this
# folder instead: look there too, so that ``python -c "import warpfish"`` works from the root.
_root = _Path(__file__).resolve().parent.parent
if not (_Path(__file__).parent / "kernels").is_dir() and (_root / "kernels" / "__init__.py").is_file():
    __path__.append(str(_root))  # noqa: F821 (the package's own __path__)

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
