"""Evaluation of a generation, in this process or spread over local worker processes.

Warp runs a CPU launch on one thread, so on a CPU-only machine the population is split into
one contiguous shard per core, each evaluated by a persistent worker process that keeps its
compiled simulator between generations. Every fish's result depends only on its genome, its
light and its noise seed (all derived from the seed, the generation and the genome index),
never on the shard or the worker, so any number of workers gives the same fitness.
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Any

import numpy as np

from .evaluate import EpisodeResult, Evaluator, fish_seeds
from .scene import Scene, scene_from_dict

__all__ = ["GenerationEvaluator"]

_worker: Evaluator | None = None


def _init_worker(scene_values: dict, path: str, genomes: int, trials: int, device: str) -> None:
    global _worker
    import warp as wp

    wp.config.quiet = True
    _worker = Evaluator(scene_from_dict(scene_values, path), genomes, trials, device)


def _run_shard(args: tuple) -> dict[str, Any]:
    genomes, lights, seeds = args
    r = _worker.run(genomes, lights, seeds)
    return r.__dict__


def _merge(parts: list[EpisodeResult], keep: int) -> EpisodeResult:
    cat = {k: np.concatenate([getattr(p, k) for p in parts])[:keep] for k in
           ("start_distance", "final_distance", "min_distance", "unstable")}  # fmt: skip
    per_fish = parts[0].fish_substeps // len(parts[0].unstable)  # every fish runs the same episode
    return EpisodeResult(**cat, fish_substeps=per_fish * keep, wall_seconds=max(p.wall_seconds for p in parts))


class GenerationEvaluator:
    """Evaluates ``population`` genomes x ``trials`` lights on ``workers`` processes (1: here)."""

    def __init__(self, scene: Scene, population: int, trials: int, device: str, workers: int = 1):
        self.population, self.trials, self.workers = int(population), int(trials), max(1, int(workers))
        self.shard = -(-self.population // self.workers)  # ceil
        self._pool = None
        self._local: Evaluator | None = None
        if self.workers == 1:
            self._local = Evaluator(scene, self.population, self.trials, device)
        else:
            ctx = mp.get_context("spawn")
            self._pool = ctx.Pool(
                self.workers,
                initializer=_init_worker,
                initargs=(scene.values, scene.path, self.shard, self.trials, device),
            )

    def evaluate(self, genomes: np.ndarray, lights: np.ndarray, seed: int, generation: int) -> EpisodeResult:
        """Genomes [P, G]; ``lights`` [trials, 3] (m, world), the same for every genome."""
        P, K = self.population, self.trials
        index = np.arange(P)
        seeds = fish_seeds(seed, generation, index, K)
        fish_lights = np.tile(np.asarray(lights), (P, 1))
        if self._local is not None:
            return self._local.run(genomes, fish_lights, seeds)
        jobs = []
        for w in range(self.workers):
            sl = np.arange(w * self.shard, (w + 1) * self.shard).clip(max=P - 1)  # last shard padded
            fish = (sl[:, None] * K + np.arange(K)).ravel()
            jobs.append((genomes[sl], fish_lights[fish], seeds[fish]))
        parts = [EpisodeResult(**d) for d in self._pool.map(_run_shard, jobs)]
        return _merge(parts, P * K)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def __enter__(self) -> GenerationEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
