"""Checkpoints and genome files: plain npz (numbers and strings, never pickles), written
atomically (temporary file in the same folder, fsync, rename), validated on load.

``checkpoint.npz``: ``format`` ("warpfish-checkpoint-1"), ``generation``, ``seed``,
``scene`` (the scene as JSON), ``log`` (the CSV rows so far, JSON), and the strategy state as
``strategy.*`` keys (population or search distribution, the numpy generator state as JSON,
``strategy.best_genome``, ``strategy.best_fitness``).

``best.npz``: ``format`` ("warpfish-genome-1"), ``genome`` [G] float32, ``fitness``,
``genome_layout`` (JSON: name, shape, offset of every block), ``scene`` (JSON).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .outputs import atomic_write

__all__ = ["CheckpointError", "atomic_write_npz", "load_checkpoint", "save_checkpoint", "load_genome", "save_genome"]

CHECKPOINT_FORMAT = "warpfish-checkpoint-1"
GENOME_FORMAT = "warpfish-genome-1"


class CheckpointError(ValueError):
    """A checkpoint or genome file is unreadable, truncated or inconsistent."""


def atomic_write_npz(path: str | Path, **arrays: Any) -> None:
    """Write ``path`` so that it is either the old file or the complete new one, durably
    (:func:`warpfish.outputs.atomic_path` with ``durable``)."""

    def write(tmp: Path) -> None:
        # np.savez's format (one uncompressed .npy per array), written through a ZipFile that is
        # closed however the write ends: np.savez leaves its ZipFile open when a signal (SIGTERM,
        # Ctrl-C) is raised inside it, and once this file is closed the garbage collector's
        # ZipFile.__del__ prints "Exception ignored ... seek of closed file" after the stop line.
        with open(tmp, "wb") as fh, zipfile.ZipFile(fh, mode="w", allowZip64=True) as zf:
            for name, value in arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)

    atomic_write(path, write, durable=True)


def _read(path: Path, required: list[str]) -> dict[str, np.ndarray]:
    from .budget import check_npz

    if not path.exists():
        raise CheckpointError(f"{path}: no such file")
    if path.is_dir():
        raise CheckpointError(f"{path}: is a directory, not a file")
    if not path.is_file():  # a device or a pipe: reading it might never end
        raise CheckpointError(f"{path}: not a regular file")
    check_npz(path, CheckpointError)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise CheckpointError(f"{path}: unreadable or truncated ({exc})") from exc
    missing = [k for k in required if k not in data]
    if missing:
        raise CheckpointError(f"{path}: missing field(s) {', '.join(missing)}")
    return data


def save_checkpoint(path: str | Path, *, generation: int, seed: int, scene_json: str, log_rows: list[dict],
                    strategy_state: dict[str, Any], history: np.ndarray | None = None) -> None:  # fmt: skip
    """Write the run's state after ``generation`` generations; ``history`` [generation, G]: each
    generation's best genome (for learning curves, :mod:`benchmarks.learning`)."""
    arrays: dict[str, Any] = {
        "format": np.asarray(CHECKPOINT_FORMAT),
        "generation": np.asarray(generation),
        "seed": np.asarray(seed),
        "scene": np.asarray(scene_json),
        "log": np.asarray(json.dumps(log_rows)),
    }
    if history is not None:
        arrays["history"] = np.asarray(history, dtype=np.float32)
    for k, v in strategy_state.items():
        arrays[f"strategy.{k}"] = np.asarray(v)
    atomic_write_npz(path, **arrays)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and validate a checkpoint; :class:`CheckpointError` names the file and field."""
    path = Path(path)
    d = _read(path, ["format", "generation", "seed", "scene", "log", "strategy.strategy"])
    if str(d["format"]) != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: field format: expected {CHECKPOINT_FORMAT!r}, got {str(d['format'])!r}")
    state: dict[str, Any] = {}
    for k, v in d.items():
        if k.startswith("strategy."):
            key = k.split(".", 1)[1]
            state[key] = v.item() if v.ndim == 0 else v
            if v.dtype.kind == "f" and np.isnan(v).any():
                raise CheckpointError(f"{path}: field strategy.{key}: contains NaN")
    try:
        log = json.loads(str(d["log"]))
        scene = json.loads(str(d["scene"]))
        json.loads(str(state.get("rng", "{}")))
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: a JSON field is corrupt ({exc})") from exc
    if not isinstance(scene, dict) or not isinstance(scene.get("evolution"), dict):
        raise CheckpointError(f"{path}: field scene: expected the run's scene tables, got {type(scene).__name__}")
    if not isinstance(log, list) or not all(isinstance(row, dict) for row in log):
        raise CheckpointError(f"{path}: field log: expected one row (a table) per generation")
    generation, seed = _integer(path, d, "generation"), _integer(path, d, "seed")
    if generation != int(state.get("generation", -1)) or len(log) != generation:
        raise CheckpointError(
            f"{path}: field generation: {generation} disagrees with the strategy ({state.get('generation')}) "
            f"or the log ({len(log)} rows)"
        )
    history = d.get("history")
    if history is not None and (history.ndim != 2 or len(history) != generation or not np.isfinite(history).all()):
        raise CheckpointError(f"{path}: field history: expected {generation} finite genomes, got shape {history.shape}")
    return {"generation": generation, "seed": seed, "scene": scene, "log": log, "strategy": state,
            "history": history}  # fmt: skip


def save_genome(path: str | Path, genome: np.ndarray, fitness: float, layout: list, scene_json: str) -> None:
    atomic_write_npz(
        path,
        format=np.asarray(GENOME_FORMAT),
        genome=np.asarray(genome, dtype=np.float32),
        fitness=np.asarray(fitness, dtype=np.float64),
        genome_layout=np.asarray(json.dumps([[n, list(s), o] for n, s, o in layout])),
        scene=np.asarray(scene_json),
    )


def load_genome(path: str | Path) -> dict[str, Any]:
    """Read a genome file: {"genome", "fitness", "layout", "scene"}; checks the format."""
    path = Path(path)
    d = _read(path, ["format", "genome", "fitness", "genome_layout", "scene"])
    if str(d["format"]) != GENOME_FORMAT:
        raise CheckpointError(f"{path}: field format: expected {GENOME_FORMAT!r}, got {str(d['format'])!r}")
    g = d["genome"]
    if g.dtype.kind not in "fiu" or g.ndim != 1 or not np.isfinite(g).all():
        raise CheckpointError(f"{path}: field genome: must be a finite 1-D vector")
    fitness = d["fitness"]
    if fitness.dtype.kind not in "fiu" or fitness.size != 1:
        raise CheckpointError(f"{path}: field fitness: expected one number, got {fitness.dtype} {fitness.shape}")
    try:
        layout = json.loads(str(d["genome_layout"]))
        scene = json.loads(str(d["scene"]))
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: a JSON field is corrupt ({exc})") from exc
    if not isinstance(scene, dict):
        raise CheckpointError(f"{path}: field scene: expected the run's scene tables, got {type(scene).__name__}")
    return {"genome": g.astype(np.float32), "fitness": float(fitness.reshape(())), "layout": layout, "scene": scene}


def _integer(path: Path, d: dict[str, np.ndarray], key: str) -> int:
    """Field ``key`` of a checkpoint as one integer, else a :class:`CheckpointError`."""
    v = d[key]
    if v.dtype.kind not in "iu" or v.size != 1:
        raise CheckpointError(f"{path}: field {key}: expected one integer, got {v.dtype} {v.shape}")
    return int(v.reshape(()))
