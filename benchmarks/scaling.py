"""Generations per hour of the light-seeking evolution against the number of workers.

    python benchmarks/scaling.py --workers 1 2                      # local processes (CPU cores)
    python benchmarks/scaling.py --workers 1 2 --ray                # Ray actors on a local cluster
    python benchmarks/scaling.py --device cuda --workers 1 2 4 8 --population 16384

Each row is one ``warpfish.evolve`` run of the scene (default ``light_seek.toml``) with
``--generations`` generations; generations per hour come from the median wall time of the
generations after the first (which includes the workers' start and compilation), so that
they measure steady state including the manager's own work (selection, validation, logging,
checkpoint). Parallel efficiency = rate(n) / (n rate(1)). Every run must give the same
champion: the script checks it.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import tempfile
from pathlib import Path

import numpy as np
import warp as wp

import warpfish
from warpfish.evolve import evolve
from warpfish.warp_init import init_warp


def rate(scene, out: Path, device: str, workers: int, ray: bool, generations: int) -> tuple[float, np.ndarray]:
    res = evolve(scene, out, device=device, workers=workers, ray="auto" if ray else None, progress=False,
                 generations=generations, finish=False)  # fmt: skip
    with open(out / "log.csv") as f:
        walls = [float(r["wall_s"]) for r in csv.DictReader(f)][1:]
    return 3600.0 / float(np.median(walls)), res.best_genome


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="light_seek.toml")
    p.add_argument("--device", default="cpu")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--population", type=int, default=None)
    p.add_argument("--trials", type=int, default=None)
    p.add_argument("--generations", type=int, default=4)
    p.add_argument("--ray", action="store_true", help="Ray actors instead of local processes")
    args = p.parse_args()
    init_warp()
    scene = warpfish.load_scene(args.scene)
    sizes = {key: getattr(args, key) for key in ("population", "trials") if getattr(args, key) is not None}
    scene = scene.replace("evolution", **sizes) if sizes else scene
    e = scene.evolution
    name = wp.get_device(args.device).name if args.device.startswith("cuda") else "CPU"
    print(f"warpfish {warpfish.__version__}, {datetime.date.today().isoformat()}, device {args.device} ({name}), "
          f"{'Ray actors' if args.ray else 'local processes'}; {scene.path}: population {e.population} x "
          f"{e.trials} trials, {e.episode_seconds:g} s episodes")  # fmt: skip
    print("| workers | generations/hour | speed-up | parallel efficiency |")
    print("| ---: | ---: | ---: | ---: |")
    base, champion = None, None
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.workers:
            gph, best = rate(scene, Path(tmp) / f"w{n}", args.device, n, args.ray, args.generations)
            if base is None:
                base, champion = gph, best
            elif not np.array_equal(best, champion):
                raise SystemExit(f"{n} workers gave a different best genome: determinism broken")
            print(f"| {n} | {gph:,.0f} | {gph / base:.2f} | {gph / base / n:.2f} |", flush=True)
    print("same best genome for every worker count: yes")


if __name__ == "__main__":
    main()
