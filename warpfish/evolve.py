"""The main job: evolve brains that swim to the light (``warpfish evolve``).

Each generation: ``ask()`` the strategy for P genomes, draw K lights (the same for every
genome, new every generation), simulate all P x K fish in one batch (or one batch per
worker), ``tell()`` the fitness (``warpfish.evaluate``), append a row to ``log.csv`` and
write ``checkpoint.npz`` atomically. ``--resume`` continues from the checkpoint and ends
with exactly the genomes an uninterrupted run would have. At the end the champion is chosen
among the best genome ever and the last generation's best (:func:`select_champion`, on
validation lights) and written to ``best.npz``, with ``fitness.png`` and ``champion.png``
(the champion swimming to the held-out lights).

The pieces: :class:`RunDirectory` (the run's folder: lock, stale temporary files, scene,
log, checkpoint, champion, and what a failed fresh run takes back), :class:`RunState` (the
strategy, log rows and each generation's best: what a checkpoint holds),
:func:`run_generations` (the generation loop) and :func:`finish_run` (the champion, chosen,
saved and replayed to the held-out lights, with the figures); :func:`evolve` puts them
together.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import progress as progress_line
from .brain import BrainConfig
from .budget import evolution_need
from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint, save_genome
from .errors import UnstableError, UsageError
from .evaluate import Evaluator, fitness_from
from .heldout import HeldOut, evaluate_held_out
from .lock import RunLock
from .outputs import CreatedDirs, atomic_write_text, remove_stale_temp_files
from .scene import Scene, scene_from_dict, without_removed_keys
from .strategies import Strategy, from_section
from .tank import uses_tanks
from .trials import check_trials, fish_per_trial, training_trials, validation_count, validation_trials
from .workers import GenerationEvaluator

__all__ = [
    "EvolutionResult",
    "RunDirectory",
    "RunState",
    "champion_held_out",
    "check_can_learn",
    "check_run_directory",
    "evolve",
    "finish_run",
    "load_champion",
    "replay_champion",
    "run_generations",
    "scene_for_device",
    "select_champion",
]

CANDIDATES = 8  # best genomes of the last generation considered, besides the best ever

LOG_FIELDS = ["generation", "best", "mean", "median", "unstable", "validation", "wall_s", "fish_steps_per_s",
              "best_ever", "workers", "worker_failures"]  # fmt: skip

RESUME_MAY_CHANGE = ("generations", "workers")
"""``[evolution]`` keys in which a resumed run may differ from the run it continues."""

RUN_RECORD = ("checkpoint.npz", "best.npz", "log.csv", "fitness.png", "champion.png", "champion.gif")
"""The files that make a run's record: a fresh run refuses a directory that holds any of them
(``scene.json`` alone is what a run killed before its first generation leaves: it is
overwritten)."""

TIE = 1.0e-6
"""Fitness spread (a fraction of the start distance) within which every genome of a generation
counts as tied: then the fish's behaviour does not depend on the genome, and the run says so."""


@dataclass
class EvolutionResult:
    """``best_genome`` [G] and ``best_fitness``: the champion and its validation fitness when
    ``finish``, else the best genome ever and its generation fitness; ``log`` the rows of
    ``log.csv``; of the champion on the held-out lights (None if not run): ``success_rate``
    (the share reached within one body length), ``arrival`` (the share arrived at, within
    :data:`~warpfish.heldout.ARRIVED` body lengths), ``closest`` (the median closest approach,
    body lengths) and ``follow``, the median over those lights of its mean distance to the
    light over the second half of the episode (body lengths). Of a school scene's champion in
    its held-out tanks: ``success_rate`` the share whose school ends milling or polarised with
    its fish 0.5-2 body lengths apart (:func:`warpfish.school.schooled`), ``survival`` the mean
    survival, ``states`` the count of each end state."""

    best_genome: np.ndarray
    best_fitness: float
    log: list[dict]
    success_rate: float | None
    out: Path
    follow: float | None = None
    arrival: float | None = None
    closest: float | None = None
    survival: float | None = None
    states: dict[str, int] | None = None


def scene_for_device(scene: Scene, device: str) -> Scene:
    """The scene an evolution on ``device`` runs: on a GPU the ``[gpu]`` table's population,
    trials and generations (where not 0) replace the scene's; on the CPU the
    scene itself. A GPU evaluates thousands of fish in the time a CPU core takes for a few
    dozen, so a GPU run spends that width on more genomes and more lights per genome."""
    if not device.startswith("cuda"):
        return scene
    gpu = scene.gpu
    changes = {k: getattr(gpu, k) for k in ("population", "trials", "generations") if getattr(gpu, k)}
    return scene.replace("evolution", **changes) if changes else scene


def _default_workers(device: str) -> int:
    """One worker per GPU on CUDA, one per core on the CPU."""
    if device.startswith("cuda"):
        import warp as wp

        return 1 if ":" in device else max(1, wp.get_cuda_device_count())
    return max(1, os.cpu_count() or 1)


class EvolutionProgress:
    """The progress line of a run: after each generation the bar (best, mean, unstable,
    fish-steps/s and the time left, from the wall times of this process's generations after
    its first, :func:`~warpfish.progress.eta_seconds`); between updates a
    :class:`~warpfish.progress.Ticker` shows what is running and for how long (before the
    first generation, that Warp is loading the kernels, compiled on the first run only).
    Silent when not ``enabled``."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.enabled = int(total), enabled
        self.walls: list[float] = []
        self.bar = ""
        self.label = ""
        self.ticker = progress_line.Ticker(self._text, enabled=enabled)

    def _text(self) -> str:
        return f"{self.bar} {self.label}".strip()

    def running(self, label: str) -> None:
        """``label`` is what runs now (the ticker shows it, with its time so far)."""
        self.label = label
        self.ticker.phase()

    def done(self, gen: int, row: dict) -> None:
        """Generation ``gen`` (1-based count done) ended with log row ``row``."""
        self.walls.append(float(row["wall_s"]))
        width = 24
        filled = int(width * gen / max(self.total, 1))
        eta = progress_line.eta_seconds(self.walls, self.total - gen)
        self.bar = (f"[{'#' * filled}{'.' * (width - filled)}] gen {gen}/{self.total} best {row['best']:+.3f} "
                    f"mean {row['mean']:+.3f} unstable {row['unstable']} {row['fish_steps_per_s']:,.0f} fish-steps/s "
                    f"eta {progress_line.duration(eta)}")  # fmt: skip
        self.label = ""
        if gen >= self.total:  # the last: nothing more to tick for (the workers closing are quick)
            self.ticker.stop()
        if self.enabled:
            progress_line.show(self.bar + " ")

    def __enter__(self) -> EvolutionProgress:
        self.ticker.start()
        return self

    def __exit__(self, *exc) -> None:
        self.ticker.stop()
        progress_line.end_line()


def _note(message: str) -> None:
    """A line on stderr below the progress line."""
    progress_line.note(message)


def _run_scene(scene: Scene, overrides: dict[str, int | None]) -> Scene:
    """``scene`` with the ``[evolution]`` overrides given (None: keep), each validated as the
    command-line flag ``--KEY`` would be."""
    for key, val in overrides.items():
        if val is not None:
            scene = scene.override(f"--{key}", "evolution", key, val)
    return scene


def _comparable(values: dict) -> dict:
    """A run's scene (plain form) as compared on resume: the keys a resumed run may change
    left out."""
    v = without_removed_keys(json.loads(json.dumps(values)))
    for key in RESUME_MAY_CHANGE:
        v["evolution"].pop(key, None)
    return v


def _same_number(a, b) -> bool:
    """Whether a log value read back from ``log.csv`` (text) is the checkpoint's (a number)."""
    try:
        x, y = float(a), float(b)
    except (TypeError, ValueError):
        return a == b
    return x == y or (x != x and y != y)  # NaN == NaN here


def _differences(given: dict, saved: dict) -> list[str]:
    out = []
    for section in sorted(set(given) | set(saved)):
        a, b = given.get(section, {}), saved.get(section, {})
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                out.append(f"[{section}] {key} {b.get(key)!r} in the run, {a.get(key)!r} given")
    return out


@dataclass
class RunState:
    """What a run carries from one generation to the next, and its checkpoint holds: the
    ``strategy``, the ``rows`` of ``log.csv`` and ``history``, each generation's best genome."""

    strategy: Strategy
    rows: list[dict] = field(default_factory=list)
    history: list[np.ndarray] = field(default_factory=list)
    tied: int = 0  # generations of this process whose genomes all tied (reported once)

    def restore(self, checkpoint: dict, where: Path) -> None:
        """Continue from a loaded checkpoint (:func:`~warpfish.checkpoint.load_checkpoint`)."""
        try:
            self.strategy.load_state_dict(checkpoint["strategy"])
        except (KeyError, ValueError) as exc:
            raise CheckpointError(f"{where}: strategy state does not fit the scene: {exc}") from exc
        self.rows = checkpoint["log"]
        if checkpoint["history"] is not None:
            self.history = list(checkpoint["history"])


class RunDirectory:
    """The folder ``out`` of one run, held while the run lives (``with RunDirectory(out,
    fresh) as run``): made if need be, locked (:class:`~warpfish.lock.RunLock`: a second run
    into it is refused while this one lives), its stale temporary files removed. Every file of
    the run is written through it, atomically: ``scene.json``, ``log.csv``,
    ``checkpoint.npz``, ``best.npz``. A ``fresh`` run that fails before its first checkpoint
    takes back what it wrote (and ``out``, if it made it); on leaving, the lock is released."""

    def __init__(self, out: str | Path, fresh: bool):
        self.out = Path(out)
        self.fresh = fresh
        self.checkpoint = self.out / "checkpoint.npz"
        self._created = CreatedDirs()
        self._lock = RunLock(self.out)
        self._wrote: list[Path] = []

    def __enter__(self) -> RunDirectory:
        self._created.make(self.out)
        try:
            self._lock.acquire()
        except BaseException:
            self._created.remove_empty()
            raise
        try:
            remove_stale_temp_files(self.out)
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is not None and self.fresh and not self.checkpoint.exists():
                for p in self._wrote:
                    p.unlink(missing_ok=True)
        finally:
            self._release()

    def _release(self) -> None:
        self._lock.release()
        self._created.remove_empty()

    def resume_checkpoint(self, scene: Scene, flags: dict[str, int | None]) -> dict:
        """The checkpoint to resume, checked against the run: ``scene`` must be the run's own
        (bar :data:`RESUME_MAY_CHANGE`) and the ``flags`` given (``--population``,
        ``--seed``) the run's values; else :class:`CheckpointError` lists the differences.
        The checkpoint must be this run's (:meth:`check_own`), and ``scene``'s generations
        no fewer than it holds (a resume never rewrites a run to say fewer)."""
        path = self.checkpoint
        if not path.exists():
            raise CheckpointError(f"{path}: no checkpoint to resume from")
        ck = load_checkpoint(path)
        saved = ck["scene"]
        for key, val in flags.items():
            if key != "generations" and val is not None and int(val) != saved["evolution"][key]:
                raise CheckpointError(
                    f"{path}: the run has {key} {saved['evolution'][key]}; --{key} {val} cannot change on resume"
                )
        diff = _differences(_comparable(scene.to_dict()), _comparable(saved))
        if diff:
            more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
            raise CheckpointError(
                f"{path}: the scene given is not the run's: {'; '.join(diff[:3])}{more}; "
                f"resume with the run's own scene, {self.out / 'scene.json'}"
            )
        self.check_own(ck)
        done, want = ck["generation"], scene.evolution.generations
        if want < done:
            given = flags.get("generations")
            where = f"--generations {given}" if given is not None else f"[evolution] generations {want} (the scene's)"
            raise UsageError(
                f"{where}: the run in {self.out} has done {done} generations already, and a resume does not "
                f"shorten it; resume with --generations {done} or more"
            )
        if want == done and self._finished_at(done):
            raise CheckpointError(
                f"{self.out}: the run is complete ({done} generations, its champion in best.npz): nothing to resume; "
                f"pass --generations N above {done} to extend it"
            )
        return ck  # the scene given is then the run's, with its generations and workers

    def _finished_at(self, generations: int) -> bool:
        """Whether ``best.npz`` holds the champion of a run of ``generations`` generations (a
        damaged one, or one of fewer generations, is to be written again)."""
        from .checkpoint import load_genome

        try:
            best = load_genome(self.out / "best.npz")
        except CheckpointError:
            return False
        return best["scene"].get("evolution", {}).get("generations") == generations

    def check_own(self, ck: dict) -> None:
        """The checkpoint belongs to the run in this directory: its scene is ``scene.json``'s
        (bar :data:`RESUME_MAY_CHANGE`) and its log is ``log.csv``'s (which may hold one row
        more: a run stopped between writing the two), where those files exist; else a
        :class:`CheckpointError` (a checkpoint copied from another run would replace this
        run's record)."""
        path, scene_json, log_csv = self.checkpoint, self.out / "scene.json", self.out / "log.csv"
        hint = "put this run's own checkpoint back, or resume that run in its own directory"
        if scene_json.exists():
            try:
                own = json.loads(scene_json.read_text())
            except (OSError, ValueError) as exc:
                raise CheckpointError(f"{scene_json}: unreadable ({exc}); it is the run's record of its scene") from exc
            diff = _differences(_comparable(ck["scene"]), _comparable(own)) if isinstance(own, dict) else ["?"]
            if diff:
                shown = "; ".join(d.replace(" in the run, ", " in scene.json, ").replace(" given", " in the checkpoint")
                                  for d in diff[:2])  # fmt: skip
                raise CheckpointError(f"{path}: not this run's checkpoint: its scene differs from {scene_json} "
                                      f"({shown}); {hint}")  # fmt: skip
        if log_csv.exists():
            try:
                with open(log_csv, newline="") as fh:
                    rows = list(csv.DictReader(fh))
            except (OSError, ValueError, csv.Error) as exc:
                raise CheckpointError(f"{log_csv}: unreadable ({exc})") from exc
            saved = ck["log"]
            if not len(saved) <= len(rows) <= len(saved) + 1:
                raise CheckpointError(f"{path}: not this run's checkpoint: it holds {len(saved)} generations, "
                                      f"{log_csv} {len(rows)}; {hint}")  # fmt: skip
            for g, (mine, theirs) in enumerate(zip(rows, saved, strict=False)):
                same = all(_same_number(mine.get(k), theirs.get(k)) for k in ("generation", "best", "mean"))
                if not same:
                    raise CheckpointError(
                        f"{path}: not this run's checkpoint: generation {g} has best {theirs.get('best')} in it, "
                        f"{mine.get('best')} in {log_csv}; {hint}"
                    )

    def refuse_existing(self) -> None:
        """A fresh run does not start over an earlier run's record (:data:`RUN_RECORD`)."""
        if self.checkpoint.exists():
            raise CheckpointError(f"{self.checkpoint}: a run is already there; pass --resume or choose another --out")
        found = [name for name in RUN_RECORD if (self.out / name).exists()]
        if found:
            what = "a finished run" if "best.npz" in found else "an earlier run's record"
            raise CheckpointError(
                f"{self.out}: holds {what} ({', '.join(found)}), which a fresh run would overwrite; choose another "
                f"--out (or move those files away)"
            )

    def write_scene(self, scene: Scene) -> None:
        """``scene.json``: the run's scene (``log.csv`` is counted among the run's files from
        here on)."""
        self._wrote += [self.out / "scene.json", self.out / "log.csv"]
        atomic_write_text(self.out / "scene.json", scene.to_json(indent=1))

    def write_log(self, rows: list[dict]) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=LOG_FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(self.out / "log.csv", buf.getvalue())

    def write_checkpoint(self, state: RunState, scene: Scene) -> None:
        history = np.asarray(state.history) if len(state.history) == len(state.rows) else None
        save_checkpoint(self.checkpoint, generation=state.strategy.generation, seed=scene.evolution.seed,
                        scene_json=scene.to_json(), log_rows=state.rows, strategy_state=state.strategy.state_dict(),
                        history=history)  # fmt: skip

    def write_champion(self, genome: np.ndarray, fitness: float, config: BrainConfig, scene: Scene) -> None:
        save_genome(self.out / "best.npz", genome, fitness, config.layout(), scene.to_json())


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

    ``out`` is locked for the run (:class:`RunDirectory`: a second run into it is refused
    while this one lives). On resume the scene given must be the run's own (its
    ``generations`` and ``workers`` may change), else :class:`CheckpointError` lists the
    differences. A fresh run that fails before its first checkpoint takes away what it wrote
    (and ``out``, if it made it). :class:`~warpfish.errors.UnstableError` when every genome of
    a generation went unstable and none ever was stable, or when every champion candidate is
    unstable on the validation lights: no ``best.npz`` is written.
    """
    out = Path(out)
    overrides = {"generations": generations, "population": population, "seed": seed, "workers": workers}
    scene = _run_scene(scene_for_device(scene, device), overrides)
    check_can_learn(scene)
    if ray:
        from .workers import check_ray_address

        check_ray_address(ray)
    n_workers = _worker_count(scene, device, ray)
    local = 1 if ray or not n_workers else min(n_workers, scene.evolution.population)
    evolution_need(scene, device, local).check()
    with RunDirectory(out, fresh=not resume) as run:
        checkpoint = None
        if resume:
            checkpoint = run.resume_checkpoint(scene, {"population": population, "seed": seed,
                                                       "generations": generations})  # fmt: skip
        else:
            run.refuse_existing()
        config = BrainConfig.from_scene(scene)
        state = RunState(from_section(scene.evolution, config.genome_size))
        if checkpoint is not None:
            state.restore(checkpoint, run.checkpoint)
        run.write_scene(scene)
        run_generations(scene, state, run, device, ray, progress)
        run.write_log(state.rows)
        if not finish:
            return EvolutionResult(state.strategy.best_genome, state.strategy.best_fitness, state.rows, None, out)
        where = "tanks" if scene.predator.enabled else "lights"
        label = f"choosing the champion, replaying it to the {scene.light.held_out} held-out {where}, drawing:"
        with progress_line.Ticker(lambda: label, enabled=progress):
            champion, fitness, held = finish_run(scene, state, run, config, device, movie)
        progress_line.end_line()
        if scene.predator.enabled:
            from .school import schooled

            states = held.end_state()[0]
            return EvolutionResult(champion, fitness, state.rows, float(schooled(held)[0].mean()), out,
                                   survival=float(held.survival[0].mean()),
                                   states={k: int((states == k).sum()) for k in np.unique(states)})  # fmt: skip
        return EvolutionResult(champion, fitness, state.rows, float(held.success[0]), out,
                               float(np.median(held.follow[0])), float(held.arrival[0]),
                               float(np.median(held.closest[0])))  # fmt: skip


def check_can_learn(scene: Scene) -> None:
    """Refuse (:class:`~warpfish.scene.SceneError`) an evolution in which no genome can move the
    fish, so that every genome would score the same: a brain whose outputs change no rest length
    (``[brain] amplitude = 0``) or muscles that pull with no force (``[muscles] stiffness = 0``);
    tanks of more than one fish; lights outside the tank's walls (:func:`~warpfish.trials.check_trials`)."""
    if scene.brain.amplitude == 0:
        raise scene.error(
            "brain",
            "amplitude",
            "0: the brain's outputs would change no muscle's rest length, so no genome could move the fish and "
            "every genome would score the same: nothing to evolve",
        )
    if scene.muscles.stiffness == 0:
        raise scene.error(
            "muscles",
            "stiffness",
            "0 N/m: the muscles would pull with no force, so no genome could move the fish and every genome "
            "would score the same: nothing to evolve",
        )
    if scene.tank.fish > 1 and not scene.predator.enabled:
        raise scene.error(
            "tank",
            "fish",
            f"{scene.tank.fish}: an evolution's tanks of several fish (sharing a genome) are hunted by a predator; "
            f"set [predator] enabled = true (fitness survival), or [tank] fish = 1 (each fish in a tank of its own)",
        )
    if scene.predator.enabled and not uses_tanks(scene):
        raise scene.error("predator", "enabled", "a predator hunts fish in tanks: give the scene a [tank] (fish > 1 "
                          "sharing the genome, or walls)")  # fmt: skip
    if scene.predator.enabled != (scene.evolution.fitness == "survival"):
        raise scene.error("evolution", "fitness", f"{scene.evolution.fitness!r}: the fitness survival goes with a "
                          f"[predator] (enabled {scene.predator.enabled}), and a predator with it")  # fmt: skip
    check_trials(scene)


def _worker_count(scene: Scene, device: str, ray: str | None) -> int | None:
    """The evaluation workers of a run: ``[evolution] workers``, or where 0 one per core on the
    CPU, one per GPU on CUDA (None with Ray: one per GPU or CPU of its cluster)."""
    n = scene.evolution.workers or None
    if n is None and not ray:
        n = _default_workers(device)
    return n


def run_generations(scene: Scene, state: RunState, run: RunDirectory, device: str, ray: str | None = None,
                    progress: bool = True) -> None:  # fmt: skip
    """The generation loop: from the strategy's generation to ``[evolution] generations``,
    each generation asked, evaluated (on the workers of ``[evolution] workers``, or Ray),
    told, validated, logged and checkpointed into ``run``; ``progress``: the progress line
    (:class:`EvolutionProgress`) on stderr."""
    ev = scene.evolution
    strategy = state.strategy
    P, K, total = ev.population, ev.trials, ev.generations
    n_workers = _worker_count(scene, device, ray)
    if strategy.generation >= total:
        return
    with EvolutionProgress(total, progress) as line:
        starting = f"starting {n_workers} workers, " if n_workers and n_workers > 1 else ""
        line.bar = f"gen {strategy.generation}/{total}:"
        line.running(f"{starting}{progress_line.COMPILING}:")
        validator = Validator(scene, 1, device)
        with GenerationEvaluator(scene, P, K, device, n_workers, ray=ray) as gen_eval:
            while strategy.generation < total:
                if line.walls:
                    line.running(f"| gen {strategy.generation + 1}:")
                row = _generation(scene, state, gen_eval, validator, run.out)
                run.write_log(state.rows)
                run.write_checkpoint(state, scene)
                line.done(strategy.generation, row)


def _generation(scene: Scene, state: RunState, gen_eval: GenerationEvaluator, validator: Validator,
                out: Path) -> dict:  # fmt: skip
    """One generation: ask, evaluate, tell, validate the best; its log row (appended)."""
    ev, strategy = scene.evolution, state.strategy
    K, g = ev.trials, strategy.generation
    t0 = time.perf_counter()
    genomes = strategy.ask()
    evaluation = gen_eval.evaluate(genomes, training_trials(scene, ev.seed, g, K), ev.seed, g)
    result = evaluation.result
    for msg in evaluation.failures:
        _note(f"generation {g}: {msg}")
    fitness, unstable = fitness_from(result, K * fish_per_trial(scene), ev.fitness, ev.contact_penalty)
    if unstable.all() and not np.isfinite(strategy.best_fitness):
        raise UnstableError(
            f"{out}: every genome of generation {g} became unstable (non-finite) and none ever was "
            f"stable: the scene cannot be simulated as it is ([solver] dt {scene.solver.dt:g} s, "
            f"[solver] iterations {scene.solver.iterations}); no champion written"
        )
    strategy.tell(fitness)
    best = genomes[int(np.argmax(fitness))]
    state.history.append(best.copy())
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
    if ok.size > 1 and float(np.ptp(ok)) <= TIE:
        state.tied += 1
        if state.tied == 1:
            _note(
                f"warpfish: note: generation {g}: every genome scored the same fitness ({row['best']:.3g}, to within "
                f"{TIE:g}): "
                f"what the fish does does not depend on its genome, so selection has nothing to choose from "
                f"(look at the scene's [brain], [sensor], [muscles] and [light]); later ties are not reported"
            )
    state.rows.append(row)
    return row


def finish_run(scene: Scene, state: RunState, run: RunDirectory, config: BrainConfig, device: str,
               movie: bool = True) -> tuple[np.ndarray, float, HeldOut]:  # fmt: skip
    """The end of a run: the champion chosen among the strategy's candidates on the validation
    lights (:func:`select_champion`), written to ``best.npz``, replayed to the held-out lights,
    and the figures (``fitness.png``, ``champion.png``, with ``movie`` ``champion.gif``).
    Returns (champion [G], its validation fitness, its held-out results)."""
    champion, champion_fitness = select_champion(scene, state.strategy.candidates(CANDIDATES), device)
    if not np.isfinite(champion_fitness):
        raise UnstableError(
            f"{run.out}: every champion candidate became unstable (non-finite) on the validation lights; no champion "
            f"written (the checkpoint is kept)"
        )
    run.write_champion(champion, champion_fitness, config, scene)
    if scene.predator.enabled:
        from .school import evaluate_school

        school = evaluate_school(scene, champion, device, record=True)
        _school_figures(scene, school, state.rows, run.out, movie)
        return champion, champion_fitness, school
    held = evaluate_held_out(scene, champion, device, record=True)
    _figures(scene, held, state.rows, run.out, movie)
    return champion, champion_fitness, held


def _school_figures(scene: Scene, school, rows: list[dict], out: Path, movie: bool) -> None:
    try:
        from .movie import write_school_movie
        from .plots import plot_fitness, plot_school
    except ImportError as exc:
        _note(f"warpfish: no figures ({exc}); best.npz and log.csv are written")
        return
    plot_fitness(rows, out / "fitness.png", scene.evolution.fitness)
    plot_school(school, out / "champion.png")
    if movie:
        write_school_movie(school, out / "champion.gif")


def _figures(scene: Scene, held, rows: list[dict], out: Path, movie: bool) -> None:
    try:
        from .movie import write_movie
        from .plots import plot_champion, plot_fitness
    except ImportError as exc:  # a stripped machine: the run's results matter more than its figures
        _note(f"warpfish: no figures ({exc}); best.npz and log.csv are written")
        return
    plot_fitness(rows, out / "fitness.png", scene.evolution.fitness)
    moving = held.light_path() if held.moving else None
    posts = None if held.tanks is None else held.tanks.cylinders
    plot_champion(held.paths[:, 0], held.lights, held.start, held.reached[0], scene, out / "champion.png",
                  light_paths=moving, posts=posts)  # fmt: skip
    if movie:
        write_movie(held, out / "champion.gif")


class Validator:
    """Fitness of ``n`` genomes on the fixed validation trials (:func:`~warpfish.trials.validation_count`:
    ``VALIDATION_LIGHTS`` lights, or a school's tanks): drawn like the
    training lights but from their own stream (and disjoint from the held-out set), the same
    every generation, so that it is a fixed yardstick where a generation's fitness depends on
    that generation's lights."""

    def __init__(self, scene: Scene, n: int, device: str):
        self.n, self.V = int(n), validation_count(scene)
        self.evaluator = Evaluator(scene, self.n, self.V, device)
        self.trials = validation_trials(scene).tile(self.n)

    def fitness(self, genomes: np.ndarray) -> np.ndarray:
        r = self.evaluator.run(genomes, self.trials, np.arange(self.evaluator.fish_count))
        ev = self.evaluator.scene.evolution
        return fitness_from(r, self.evaluator.fish_per_genome, ev.fitness, ev.contact_penalty)[0]


def select_champion(scene: Scene, candidates: np.ndarray, device: str = "cpu") -> tuple[np.ndarray, float]:
    """The candidate [G] with the best :class:`Validator` fitness, and that fitness. A
    generation's best is chosen on K lucky or unlucky lights; this choice is not."""
    fitness = Validator(scene, len(candidates), device).fitness(candidates)
    i = int(np.argmax(fitness))
    return np.asarray(candidates[i], dtype=np.float32), float(fitness[i])


def check_run_directory(run_dir: str | Path) -> Path:
    """``run_dir`` as a finished run's directory (one that holds ``best.npz``), else a
    :class:`CheckpointError` that says what it is: missing, a file, a run that has not finished
    (with its checkpoint's generation and the command that finishes it), or no run at all.
    ``flag`` (e.g. ``--usd``) is not used; the path is named as given."""
    run = Path(run_dir)
    if not run.exists():
        raise CheckpointError(f"{run}: no such run directory" + (" (a dangling symlink)" if run.is_symlink() else ""))
    if not run.is_dir():
        raise CheckpointError(f"{run}: is a file, not a run directory")
    if (run / "best.npz").is_file():
        return run
    ckpt = run / "checkpoint.npz"
    if ckpt.is_file():
        try:
            ck = load_checkpoint(ckpt)
        except CheckpointError as exc:
            raise CheckpointError(f"{run}: the run has not finished (no best.npz), and its checkpoint is damaged: "
                                  f"{exc}") from exc  # fmt: skip
        total = ck["scene"].get("evolution", {}).get("generations", "?")
        raise CheckpointError(
            f"{run}: the run has not finished (no best.npz; its checkpoint holds generation {ck['generation']} of "
            f"{total}); finish it with: warpfish evolve {run / 'scene.json'} --out {run} --resume"
        )
    raise CheckpointError(f"{run}: not a warpfish run directory (no best.npz, no checkpoint.npz)")


def load_champion(run_dir: str | Path) -> tuple[Scene, np.ndarray, str]:
    """(scene, genome [G], where) of a run directory's champion: its ``best.npz``, whose
    scene is loaded (validated) from it; ``where`` names the file for error messages."""
    from .checkpoint import load_genome

    where = str(Path(run_dir) / "best.npz")
    best = load_genome(where)
    return scene_from_dict(without_removed_keys(best["scene"]), where), best["genome"], where


def champion_held_out(run_dir: str | Path, device: str = "cpu", champion=None):
    """The champion of a run directory (``best.npz``, with its scene; or ``champion``, what
    :func:`load_champion` returned for it) replayed to every held-out light,
    deterministically, recorded: (scene, :class:`~warpfish.heldout.HeldOut`)."""
    scene, genome, where = load_champion(run_dir) if champion is None else champion
    return scene, evaluate_held_out(scene, genome, device, record=True, where=where)


def replay_champion(run_dir: str | Path, device: str = "cpu", champion=None):
    """Replay the champion of a run directory (or ``champion``, as :func:`champion_held_out`)
    to every held-out light. Returns (Trajectory of H fish, lights: [H, 3] (m, world) still
    lights, or [T + 1, H, 3] where they move, at the trajectory's frames); of a school's
    champion (Trajectory of its H held-out tanks, every other control step, None)."""
    scene, genome, where = load_champion(run_dir) if champion is None else champion
    if scene.predator.enabled:  # a school: its held-out tanks, a frame every other control step
        from .school import evaluate_school

        school = evaluate_school(scene, genome, device, record=True, where=where, every=2)
        return school.trajectory(0), None
    _, held = champion_held_out(run_dir, device, (scene, genome, where))
    return held.trajectory(0), (held.light_path() if held.moving else held.lights)
