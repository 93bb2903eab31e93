"""The import graph of warpfish, read statically: no circles, and a scene layer without Warp.

Every ``import`` and ``from ... import`` in ``warpfish/`` and ``kernels/`` (installed as
``warpfish.kernels``) is an edge, at module level or inside a function alike (an import in a
function runs when it is called, and a circle through it is a circle all the same); imports
under ``if TYPE_CHECKING:`` count too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"warpfish": ROOT / "warpfish", "warpfish.kernels": ROOT / "kernels"}


def _modules() -> dict[str, Path]:
    """Module name -> file, for every module of warpfish and warpfish.kernels."""
    out = {}
    for package, folder in PACKAGES.items():
        for path in sorted(folder.glob("*.py")):
            out[package if path.stem == "__init__" else f"{package}.{path.stem}"] = path
    return out


def _imported(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The warpfish modules that the module ``name`` (file ``path``) imports."""
    package = name if path.stem == "__init__" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            # ``from . import progress`` imports the submodule; ``from .scene import SCHEMA`` the module
            targets = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in modules]
            targets = targets or [base]
        else:
            continue
        for target in targets:
            while target and target not in modules:  # ``import warpfish.kernels.x`` names x's module
                target = target.rpartition(".")[0]
            if target and target != name and target in modules:
                found.add(target)
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the warpfish modules it imports. The packages' ``__init__`` are left out as
    targets: ``warpfish/__init__.py`` imports nothing of its own at import time (its names load
    lazily), and every module is reached through its package anyway."""
    modules = _modules()
    graph = {name: _imported(name, path, modules) for name, path in modules.items()}
    return {name: {t for t in targets if t not in PACKAGES} for name, targets in graph.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of ``graph`` (its modules in order, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_graph_is_read():
    """The reader sees the edges it must (so that an empty graph cannot pass for a clean one)."""
    graph = import_graph()
    assert "warpfish.scene" in graph["warpfish.cli"]  # a function-level import
    assert "warpfish.builder" in graph["warpfish.fish"]  # a module-level relative import
    assert "warpfish.kernels.enums" in graph["warpfish.model"]
    assert "warpfish.fish_fields" in graph["warpfish.kernels.fish_model"]  # kernels -> warpfish, absolute
    assert "warpfish.kernels.fish_model" in graph["warpfish.kernels.integrate"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_warpfish_imports_no_circle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_the_scene_layer_imports_neither_warp_nor_the_fish():
    """Statically: nothing that ``warpfish.scene`` reaches imports the builder, the fish or
    Warp's modules; and in a fresh interpreter, importing the scene and loading and checking
    the shipped scenes (the spring check included) loads neither ``warp`` nor ``trimesh``."""
    graph = import_graph()
    reached, todo = set(), ["warpfish.scene"]
    while todo:
        for nxt in graph[todo.pop()] - reached:
            reached.add(nxt)
            todo.append(nxt)
    forbidden = {"warpfish.builder", "warpfish.fish", "warpfish.model", "warpfish.solver", "warpfish.simulate"}
    assert not reached & forbidden, sorted(reached & forbidden)
    kernels = {m for m in reached if m.startswith("warpfish.kernels.")}
    for module in kernels:  # the kernel modules it may use are those without Warp
        assert "import warp" not in _modules()[module].read_text(), module
    code = (
        "import sys\n"
        "from importlib import resources\n"
        "import warpfish.scene as s\n"
        "loaded = sorted(m for m in ('warp', 'trimesh') if m in sys.modules)\n"
        "names = [f.name for f in resources.files('warpfish.scenes').iterdir() if f.name.endswith('.toml')]\n"
        "assert len(names) >= 5, names\n"
        "for name in names:\n"
        "    s.load_scene(name)\n"
        "loaded += sorted(m + ' (after loading the scenes)' for m in ('warp', 'trimesh') if m in sys.modules)\n"
        "print(loaded)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
