"""The main job: evolve brains that swim to the light (``warpfish evolve``).

Each generation: ``ask()`` the strategy for P genomes, draw K lights (the same for every
genome, new every generation), simulate all P x K fish in one batch (or one batch per
worker), ``tell()`` the fitness (``warpfish.evaluate``), append a row to ``log.csv`` and
write ``checkpoint.npz`` atomically. ``--resume`` continues from the checkpoint and ends
with exactly the genomes an uninterrupted run would have. At the end the champion is chosen
among the best genome ever and the last generation's best (:func:`select_champion`, on
validation lights) and written to ``best.npz``, with ``fitness.png`` and ``champion.png``
(the champion swimming to the held-out lights).
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import progress as progress_line
from .brain import BrainConfig
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint, save_genome
from .errors import UnstableError
from .evaluate import VALIDATION_LIGHTS, Evaluator, fitness_from, trial_lights, validation_lights
from .fish import build_model
from .heldout import evaluate_held_out
from .lock import RunLock
from .outputs import CreatedDirs, atomic_write_text, remove_stale_temp_files
from .scene import Scene, scene_from_dict
from .strategies import Strategy, make_strategy
from .workers import GenerationEvaluator

__all__ = [
    "EvolutionResult",
    "champion_held_out",
    "evolve",
    "make_scene_strategy",
    "replay_champion",
    "scene_for_device",
    "select_champion",
]

CANDIDATES = 8  # best genomes of the last generation considered, besides the best ever

LOG_FIELDS = ["generation", "best", "mean", "median", "unstable", "validation", "wall_s", "fish_steps_per_s",
              "best_ever", "workers", "worker_failures"]  # fmt: skip

_GA_KEYS = ("tournament", "crossover", "crossover_rate", "blx_alpha", "mutation_rate", "mutation_scale",
            "init_scale")  # fmt: skip
_ES_KEYS = ("sigma", "learning_rate", "weight_decay", "init_scale")
_CMA_KEYS = ("sigma", "init_scale", "separable")
RESUME_MAY_CHANGE = ("generations", "workers")
"""``[evolution]`` keys in which a resumed run may differ from the run it continues."""


@dataclass
class EvolutionResult:
    """``best_genome`` [G] and ``best_fitness``: the champion and its validation fitness when
    ``finish``, else the best genome ever and its generation fitness; ``log`` the rows of
    ``log.csv``; ``success_rate`` of the champion on the held-out lights and ``follow``, the
    median over those lights of its mean distance to the light over the second half of the
    episode (body lengths; None if not run)."""

    best_genome: np.ndarray
    best_fitness: float
    log: list[dict]
    success_rate: float | None
    out: Path
    follow: float | None = None


def make_scene_strategy(scene: Scene, genome_size: int) -> Strategy:
    """The strategy of the scene's ``[evolution]`` table."""
    e = scene["evolution"]
    keys = {"ga": _GA_KEYS, "openai_es": _ES_KEYS, "cma_es": _CMA_KEYS}[e["strategy"]]
    if e["strategy"] == "openai_es" and e["population"] % 2:
        raise scene.error("evolution", "population", "openai_es needs an even population")
    params = {k: e[k] for k in keys}
    if e["strategy"] == "ga":
        # elitism in proportion to the population: 2 of 48 on a CPU, 64 of 4096 on a GPU
        n = e["population"] // e["islands"]
        params["elite"] = min(n - 1, max(2, round(e["elite_fraction"] * n)))
    if e["islands"] > 1:
        if e["strategy"] != "ga":
            raise scene.error("evolution", "islands", 'the island model runs GA islands; set strategy = "ga"')
        if e["population"] % e["islands"]:
            raise scene.error("evolution", "islands", f"{e['islands']} islands must divide the population")
        if e["migrants"] >= e["population"] // e["islands"]:
            raise scene.error("evolution", "migrants", "must be smaller than an island's population")
        isl = {"islands": e["islands"], "interval": e["migration_interval"], "migrants": e["migrants"]}
        return make_strategy("islands", genome_size, e["population"], e["seed"], **params, **isl)
    return make_strategy(e["strategy"], genome_size, e["population"], e["seed"], **params)


def scene_for_device(scene: Scene, device: str) -> Scene:
    """The scene an evolution on ``device`` runs: on a GPU the ``[gpu]`` table's population,
    trials, generations (where not 0) and solver kernel replace the scene's; on the CPU the
    scene itself. A GPU evaluates thousands of fish in the time a CPU core takes for a few
    dozen, so a GPU run spends that width on more genomes and more lights per genome."""
    if not device.startswith("cuda"):
        return scene
    from .solver import scene_for_kernel

    gpu = scene["gpu"]
    changes = {k: gpu[k] for k in ("population", "trials", "generations") if gpu[k]}
    out = scene.replace("evolution", **changes) if changes else scene
    return scene_for_kernel(out, gpu["kernel"])


def _default_workers(device: str) -> int:
    """One worker per GPU on CUDA, one per core on the CPU."""
    if device.startswith("cuda"):
        import warp as wp

        return 1 if ":" in device else max(1, wp.get_cuda_device_count())
    return max(1, os.cpu_count() or 1)


def _progress(gen: int, total: int, row: dict, t0: float) -> None:
    width = 24
    done = int(width * gen / total)
    eta = (time.perf_counter() - t0) / max(gen, 1) * (total - gen)
    progress_line.show(
        f"[{'#' * done}{'.' * (width - done)}] gen {gen}/{total} best {row['best']:+.3f} "
        f"mean {row['mean']:+.3f} unstable {row['unstable']} {row['fish_steps_per_s']:,.0f} fish-steps/s "
        f"eta {eta:5.0f}s "
    )


def _note(message: str) -> None:
    """A line on stderr below the progress line."""
    progress_line.end_line()
    print(message, file=sys.stderr)


def _write_log(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=LOG_FIELDS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def _run_scene(scene: Scene, overrides: dict[str, int | None]) -> Scene:
    """``scene`` with the ``[evolution]`` overrides given (None: keep), each validated as the
    command-line flag ``--KEY`` would be."""
    for key, val in overrides.items():
        if val is not None:
            scene = scene.override(f"--{key}", "evolution", key, val)
    return scene


def _comparable(values: dict) -> dict:
    """A run's scene as compared on resume: the keys a resumed run may change left out."""
    v = json.loads(json.dumps(values))
    for key in RESUME_MAY_CHANGE:
        v["evolution"].pop(key, None)
    return v


def _differences(given: dict, saved: dict) -> list[str]:
    out = []
    for section in sorted(set(given) | set(saved)):
        a, b = given.get(section, {}), saved.get(section, {})
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                out.append(f"[{section}] {key} {b.get(key)!r} in the run, {a.get(key)!r} given")
    return out


def evolve(
    scene: Scene,
    out: str | Path,
    *,
    device: str = "cpu",
    generations: int | None = None,
    population: int | None = None,
    seed: int | None = None,
    workers: int | None = None,
    ray: str | None = None,
    resume: bool = False,
    progress: bool = True,
    finish: bool = True,
    movie: bool = True,
) -> EvolutionResult:
    """Run (or resume) an evolution into ``out``; see the module docstring.

    ``generations``, ``population``, ``seed`` and ``workers`` override the scene's
    ``[evolution]`` keys of those names, checked like them (``workers`` 0: one per CPU core,
    one per GPU on CUDA); ``ray`` ("auto" or a cluster address) evaluates on Ray actors (one
    per GPU, or per CPU, of the cluster unless ``workers`` says otherwise). The log and the
    champion do not depend on the number of workers or on the failures they survive.
    ``finish`` writes best.npz and the figures at the end (``movie``: champion.gif too).
    On a GPU the scene's ``[gpu]`` table applies first (:func:`scene_for_device`), then the
    arguments.

    ``out`` is locked for the run (:class:`~warpfish.lock.RunLock`: a second run into it is
    refused while this one lives). On resume the scene given must be the run's own (its
    ``generations`` and ``workers`` may change), else :class:`CheckpointError` lists the
    differences. A fresh run that fails before its first checkpoint takes away what it wrote
    (and ``out``, if it made it). :class:`~warpfish.errors.UnstableError` when every genome of
    a generation went unstable and none ever was stable, or when every champion candidate is
    unstable on the validation lights: no ``best.npz`` is written.
    """
    out = Path(out)
    overrides = {"generations": generations, "population": population, "seed": seed, "workers": workers}
    scene = _run_scene(scene_for_device(scene, device), overrides)
    created = CreatedDirs()
    created.make(out)
    lock = RunLock(out)
    try:
        lock.acquire()
    except BaseException:
        created.remove_empty()
        raise
    fresh = not resume
    wrote: list[Path] = []
    try:
        remove_stale_temp_files(out)
        flags = {"population": population, "seed": seed}
        return _evolve_locked(scene, out, device, ray, resume, progress, finish, movie, flags, wrote)
    except BaseException:
        if fresh and not (out / "checkpoint.npz").exists():
            for p in wrote:
                p.unlink(missing_ok=True)
        raise
    finally:
        lock.release()
        created.remove_empty()


def _evolve_locked(scene: Scene, out: Path, device: str, ray: str | None, resume: bool, progress: bool, finish: bool,
                   movie: bool, flags: dict[str, int | None], wrote: list[Path]) -> EvolutionResult:  # fmt: skip
    ckpt_path = out / "checkpoint.npz"
    if resume:
        if not ckpt_path.exists():
            raise CheckpointError(f"{ckpt_path}: no checkpoint to resume from")
        ck = load_checkpoint(ckpt_path)
        saved = ck["scene"]
        given = scene["evolution"]
        for key, val in flags.items():
            if val is not None and int(val) != saved["evolution"][key]:
                raise CheckpointError(
                    f"{ckpt_path}: the run has {key} {saved['evolution'][key]}; --{key} {val} cannot change on resume"
                )
        diff = _differences(_comparable(scene.values), _comparable(saved))
        if diff:
            more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
            raise CheckpointError(
                f"{ckpt_path}: the scene given is not the run's: {'; '.join(diff[:3])}{more}; "
                f"resume with the run's own scene, {out / 'scene.json'}"
            )
        for key in RESUME_MAY_CHANGE:  # a resumed run may be extended, and run on other workers
            saved["evolution"][key] = given[key]
        values = saved
    elif ckpt_path.exists():
        raise CheckpointError(f"{ckpt_path}: a run is already there; pass --resume or choose another --out")
    else:
        values = json.loads(json.dumps(scene.values))
    scene = scene_from_dict(values, scene.path)
    ev = scene["evolution"]

    config = BrainConfig.from_scene(scene, build_model(scene, 1, "cpu"))
    strategy = make_scene_strategy(scene, config.genome_size)
    rows: list[dict] = []
    history: list[np.ndarray] = []  # each generation's best genome
    if resume:
        try:
            strategy.load_state_dict(ck["strategy"])
        except (KeyError, ValueError) as exc:
            raise CheckpointError(f"{ckpt_path}: strategy state does not fit the scene: {exc}") from exc
        rows = ck["log"]
        if ck["history"] is not None:
            history = list(ck["history"])
    scene_json = json.dumps(scene.values)
    wrote += [out / "scene.json", out / "log.csv"]
    atomic_write_text(out / "scene.json", json.dumps(scene.values, indent=1))

    P, K, total = ev["population"], ev["trials"], ev["generations"]
    n_workers = ev["workers"] or None
    if n_workers is None and not ray:
        n_workers = _default_workers(device)
    t_start = time.perf_counter()
    if strategy.generation < total:
        validator = Validator(scene, 1, device)
        with GenerationEvaluator(scene, P, K, device, n_workers, ray=ray) as gen_eval:
            while strategy.generation < total:
                g = strategy.generation
                t0 = time.perf_counter()
                genomes = strategy.ask()
                evaluation = gen_eval.evaluate(genomes, trial_lights(scene, ev["seed"], g, K), ev["seed"], g)
                result = evaluation.result
                for msg in evaluation.failures:
                    _note(f"generation {g}: {msg}")
                fitness, unstable = fitness_from(result, K, ev["fitness"])
                if unstable.all() and not np.isfinite(strategy.best_fitness):
                    raise UnstableError(
                        f"{out}: every genome of generation {g} became unstable (non-finite) and none ever was "
                        f"stable: the scene cannot be simulated as it is ([solver] dt {scene['solver']['dt']:g} s, "
                        f"[solver] iterations {scene['solver']['iterations']}); no champion written"
                    )
                strategy.tell(fitness)
                best = genomes[int(np.argmax(fitness))]
                history.append(best.copy())
                validation = float(validator.fitness(best[None])[0])
                wall = time.perf_counter() - t0
                ok = fitness[np.isfinite(fitness)]
                row = {
                    "generation": g,
                    "best": float(ok.max()) if ok.size else float("nan"),
                    "mean": float(ok.mean()) if ok.size else float("nan"),
                    "median": float(np.median(ok)) if ok.size else float("nan"),
                    "unstable": int(unstable.sum()),
                    "validation": validation,
                    "wall_s": round(wall, 4),
                    "fish_steps_per_s": round(result.fish_substeps / max(wall, 1e-9), 1),
                    "best_ever": float(strategy.best_fitness),
                    "workers": gen_eval.live_workers,
                    "worker_failures": len(evaluation.failures),
                }
                if row["unstable"]:
                    _note(f"generation {g}: {row['unstable']} genome(s) unstable, given the worst fitness")
                rows.append(row)
                _write_log(out / "log.csv", rows)
                save_checkpoint(ckpt_path, generation=strategy.generation, seed=ev["seed"], scene_json=scene_json,
                                log_rows=rows, strategy_state=strategy.state_dict(),
                                history=np.asarray(history) if len(history) == len(rows) else None)  # fmt: skip
                if progress:
                    _progress(strategy.generation, total, row, t_start)
        progress_line.end_line()
    _write_log(out / "log.csv", rows)
    success = follow = None
    champion, champion_fitness = strategy.best_genome, strategy.best_fitness
    if finish:
        champion, champion_fitness = select_champion(scene, strategy.candidates(CANDIDATES), device)
        if not np.isfinite(champion_fitness):
            raise UnstableError(
                f"{out}: every champion candidate became unstable (non-finite) on the validation lights; no champion "
                f"written (the checkpoint is kept)"
            )
        save_genome(out / "best.npz", champion, champion_fitness, config.layout(), scene_json)
        held = evaluate_held_out(scene, champion, device, record=True)
        try:
            from .movie import write_movie
            from .plots import plot_champion, plot_fitness
        except ImportError as exc:  # a stripped machine: the run's results matter more than its figures
            _note(f"warpfish: no figures ({exc}); best.npz and log.csv are written")
        else:
            plot_fitness(rows, out / "fitness.png", ev["fitness"])
            moving = held.light_path() if held.light_velocity.any() else None
            plot_champion(held.paths[:, 0], held.lights, held.start, held.reached[0], scene, out / "champion.png",
                          light_paths=moving)  # fmt: skip
            if movie:
                write_movie(held, out / "champion.gif")
        success = float(held.success[0])
        follow = float(np.median(held.follow[0]))
    return EvolutionResult(champion, champion_fitness, rows, success, out, follow)


class Validator:
    """Fitness of ``n`` genomes on ``VALIDATION_LIGHTS`` fixed validation lights: drawn like the
    training lights but from their own stream (and disjoint from the held-out set), the same
    every generation, so that it is a fixed yardstick where a generation's fitness depends on
    that generation's lights."""

    def __init__(self, scene: Scene, n: int, device: str):
        self.n, self.V = int(n), VALIDATION_LIGHTS
        self.evaluator = Evaluator(scene, self.n, self.V, device)
        self.lights = np.tile(validation_lights(scene), (self.n, 1))

    def fitness(self, genomes: np.ndarray) -> np.ndarray:
        r = self.evaluator.run(genomes, self.lights, np.arange(self.n * self.V))
        return fitness_from(r, self.V, self.evaluator.scene["evolution"]["fitness"])[0]


def select_champion(scene: Scene, candidates: np.ndarray, device: str = "cpu") -> tuple[np.ndarray, float]:
    """The candidate [G] with the best :class:`Validator` fitness, and that fitness. A
    generation's best is chosen on K lucky or unlucky lights; this choice is not."""
    fitness = Validator(scene, len(candidates), device).fitness(candidates)
    i = int(np.argmax(fitness))
    return np.asarray(candidates[i], dtype=np.float32), float(fitness[i])


def champion_held_out(run_dir: str | Path, device: str = "cpu"):
    """The champion of a run directory (``best.npz``, with its scene) replayed to every
    held-out light, deterministically, recorded: (scene, :class:`~warpfish.heldout.HeldOut`)."""
    from .checkpoint import load_genome

    run_dir = Path(run_dir)
    best = load_genome(run_dir / "best.npz")
    where = str(run_dir / "best.npz")
    scene = scene_from_dict(best["scene"], where)
    return scene, evaluate_held_out(scene, best["genome"], device, record=True, where=where)


def replay_champion(run_dir: str | Path, device: str = "cpu"):
    """Replay the champion of a run directory to every held-out light. Returns (Trajectory of
    H fish, lights [H, 3] (m, world, at time 0))."""
    _, held = champion_held_out(run_dir, device)
    return held.trajectory(0), held.lights
