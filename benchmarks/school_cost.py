"""What a school episode's parts cost: the fish-substeps/s of school.toml's evaluation as
shipped and without the predator, the neighbour sense or the fish-fish contact.

    python benchmarks/school_cost.py --device cpu --genomes 16 --seconds 3

Each variant: ``--genomes`` genomes x one tank of 16 fish (without the predator every fish its
own copy of its tank's genome), random genomes, one warm-up episode, then one timed episode in
this process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import warpfish
from warpfish.baselines import random_genomes
from warpfish.evaluate import Evaluator
from warpfish.trials import fish_per_trial, school_trials
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--genomes", type=int, default=16)
    p.add_argument("--seconds", type=float, default=3.0)
    args = p.parse_args()
    init_warp()
    base = warpfish.load_scene("school.toml").replace("evolution", episode_seconds=args.seconds)
    variants = {
        "as shipped": base,
        "no predator": base.replace("predator", enabled=False),
        "no neighbour sense": base.replace("sensor", neighbours=0),
        "no fish-fish contact": base.replace("tank", contact=False),
        "none of the three": base.replace("predator", enabled=False).replace("sensor", neighbours=0)
        .replace("tank", contact=False),
    }  # fmt: skip
    n = args.genomes
    for name, scene in variants.items():
        copies = scene.tank.fish // fish_per_trial(scene)
        ev = Evaluator(scene, n * copies, 1, args.device)
        trials = school_trials(scene, np.arange(1)).tile(n)
        genomes = np.repeat(random_genomes(scene, n), copies, axis=0)
        seeds = np.arange(ev.fish_count)
        ev.run(genomes, trials, seeds)  # compiles, captures the graph on CUDA
        t0 = time.perf_counter()
        r = ev.run(genomes, trials, seeds)
        wall = time.perf_counter() - t0
        print(f"{name:22s} {r.fish_substeps / wall / 1e3:9.1f} k fish-substeps/s ({wall:.2f} s, {ev.fish_count} fish, "
              f"{args.seconds:g} s episodes, {args.device})")  # fmt: skip


if __name__ == "__main__":
    main()
