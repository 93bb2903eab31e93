"""warpfish: artificial fish of rigid plates and crossed spring muscles in NVIDIA Warp.

Quick start::

    import warpfish
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = warpfish.build_model(scene, device="cpu")  # one model for any number of fish
    result = warpfish.simulate(model, scene, seconds=1.0, fish_count=4)
"""

import sys as _sys
from pathlib import Path as _Path
from types import ModuleType as _ModuleType

# Installed, ``warpfish.kernels`` and ``warpfish.scenes`` are subpackages (pyproject maps the
# top-level kernels/ and scenes/ folders there). In a source checkout they sit beside this
# folder instead: look there too, so that ``python -c "import warpfish"`` works from the root.
_root = _Path(__file__).resolve().parent.parent
if not (_Path(__file__).parent / "kernels").is_dir() and (_root / "kernels" / "__init__.py").is_file():
    __path__.append(str(_root))  # noqa: F821 (the package's own __path__)

# The names below load their modules on first use (PEP 562), so that ``import warpfish`` (and
# reading a trajectory, :mod:`warpfish.trajectory`) needs numpy alone: Warp is imported by
# the modules that simulate, when one of them is first used.
_EXPORTS = {
    "Control": "model",
    "FishDescription": "trajectory",
    "JointLoopSolver": "solver",
    "Model": "model",
    "ModelBuilder": "builder",
    "OpenLoopDrive": "drive",
    "Scene": "scene",
    "SceneError": "scene",
    "State": "model",
    "SwimKinematics": "kinematics",
    "SwimSummary": "kinematics",
    "Trajectory": "trajectory",
    "analyze": "kinematics",
    "build_model": "fish",
    "fish_builder": "fish",
    "load_scene": "scene",
    "scene_from_dict": "scene",
    "simulate": "simulate",
    "summarize": "kinematics",
}
__all__ = sorted(_EXPORTS)
__version__ = "0.1.0"


def __getattr__(name: str):
    import importlib

    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    else:  # a submodule (``warpfish.fish``), as an eager package would have had it imported
        try:
            value = importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


class _Package(_ModuleType):
    """``warpfish.simulate`` is the function, though a submodule has that name too: the import
    system binds a submodule to its package's attribute when it first loads it, which here would
    replace the function with the module; this keeps the function."""

    def __setattr__(self, name: str, value) -> None:
        if name in _EXPORTS and isinstance(value, _ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
