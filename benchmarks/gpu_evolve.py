"""A large light-seeking evolution on one GPU, reported as a table.

    python benchmarks/gpu_evolve.py --population 4096 --generations 30 --out runs/gpu

Prints population, trials, generations, wall time, generations per hour, fish-substeps/s and
the champion's success rate on the held-out lights. As ``warpfish evolve`` does, a CUDA run
takes the scene's ``[gpu]`` trials and generations (light_seek: 16 lights a genome); the
population is ``--population``. (Until 2026-12-21 the table printed the scene's own trials.)
"""

from __future__ import annotations

import argparse
import datetime
import time

import numpy as np
import warp as wp

import warpfish
from warpfish.evolve import evolve, scene_for_device
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="light_seek.toml")
    p.add_argument("--population", type=int, default=4096)
    p.add_argument("--generations", type=int, default=30)
    p.add_argument("--device", default="cuda")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/gpu")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an [evolution] key, e.g. --set strategy=openai_es --set elite=64")  # fmt: skip
    args = p.parse_args()
    init_warp()
    scene = warpfish.load_scene(args.scene)
    if args.set:
        import json

        overrides = {}
        for item in args.set:
            key, _, val = item.partition("=")
            overrides[key] = json.loads(val) if val[:1].isdigit() or val[:1] in "-[" else val
        scene = scene.replace("evolution", **overrides)
    t0 = time.perf_counter()
    res = evolve(
        scene, args.out, device=args.device, generations=args.generations, population=args.population,
        seed=args.seed, progress=False,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    rows = res.log
    evo_wall = sum(r["wall_s"] for r in rows)
    steps = [r["fish_steps_per_s"] for r in rows[1:]] or [rows[0]["fish_steps_per_s"]]
    e = scene_for_device(scene, args.device).evolution  # on CUDA the [gpu] table's trials, as evolve runs it
    K = e.trials
    print(f"{datetime.date.today().isoformat()}, {wp.get_device(args.device).name}, scene {scene.path}, "
          f"strategy {e.strategy}")  # fmt: skip
    print("| population x trials | generations | wall (s), total / generations | generations/hour | "
          "fish-substeps/s (median) | median fitness first -> last | champion (validation) | "
          "held-out success |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | ---: | --- | ---: | ---: |")
    print(
        f"| {args.population} x {K} | {len(rows)} | {wall:.1f} / {evo_wall:.1f} | {3600 * len(rows) / evo_wall:.0f} | "
        f"{np.median(steps):,.0f} | {rows[0]['median']:.3f} -> {rows[-1]['median']:.3f} | {res.best_fitness:.3f} | "
        f"{100 * res.success_rate:.0f}% |"
    )


if __name__ == "__main__":
    main()
