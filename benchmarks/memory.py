"""Device memory per fish: every array warpfish allocates, counted, and fish per 80 GB card.

    python benchmarks/memory.py [--device cpu|cuda] [--fish 4096]

Counts the bytes of the arrays whose first dimension is the fish (or the genome) count, for
the open-loop simulator (state, control, drive) and for an evolution episode (the same plus
the brain: genome, network activations, sensor and fitness state), per fish; the model's own
arrays (one copy for the whole batch) are listed apart. The same arrays are allocated on
every device; ``benchmarks/gpu_peers.py --million`` measures a real GPU's free memory drop.
"""

from __future__ import annotations

import argparse
import datetime

import warp as wp

import warpfish
from warpfish.evaluate import Evaluator
from warpfish.simulate import OpenLoopRun
from warpfish.warp_init import init_warp


def arrays(obj) -> list[tuple[str, wp.array]]:
    """``obj``'s Warp arrays: its attributes, and for a model the arrays it holds by the fish
    table's names (``Model.arrays``)."""
    found = [(k, v) for k, v in vars(obj).items() if isinstance(v, wp.array)]
    table = vars(obj).get("arrays")
    if isinstance(table, dict):
        found += [(k, v) for k, v in table.items() if isinstance(v, wp.array)]
    return found


def per_fish(objs: dict[str, object], n: int, per_genome: int = 1) -> tuple[list[tuple[str, float]], int]:
    rows, shared = [], 0
    for name, obj in objs.items():
        for k, a in arrays(obj):
            lead = a.shape[0]
            if lead == n:
                rows.append((f"{name}.{k} {a.dtype.__name__}{list(a.shape[1:])}", a.capacity / n))
            elif lead * per_genome == n and per_genome > 1:
                rows.append((f"{name}.{k} {a.dtype.__name__}{list(a.shape[1:])} (per genome)", a.capacity / n))
            else:
                shared += a.capacity
    return rows, shared


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--fish", type=int, default=4096)
    args = p.parse_args()
    init_warp()
    n = args.fish
    body = warpfish.load_scene("fukumoto2009.toml").replace("fish", spacing=0.0)
    run = OpenLoopRun(warpfish.build_model(body, args.device), body, fish_count=n)
    ol, ol_shared = per_fish({"model": run.model, "state": run.state, "control": run.control, "drive": run.drive}, n)
    seek = warpfish.load_scene("light_seek.toml")
    trials = seek.evolution.trials
    ev = Evaluator(seek, n // trials, trials, args.device)
    objs = {"model": ev.model, "state": ev.state, "initial": ev.initial, "control": ev.control, "brain": ev.brain}
    evo, evo_shared = per_fish(objs, n, trials)
    print(f"warpfish {warpfish.__version__}, {datetime.date.today().isoformat()}, {n} fish on {args.device}")
    for title, rows, shared in (("open-loop simulation", ol, ol_shared), ("evolution episode", evo, evo_shared)):
        total = sum(b for _, b in rows)
        print(f"\n{title}: {total:,.0f} bytes per fish (+ {shared / 1024:,.0f} KiB shared by the batch); "
              f"{80e9 / total:,.0f} fish per 80 GB")  # fmt: skip
        print("| array [per-fish shape] | bytes per fish |")
        print("| --- | ---: |")
        for k, b in rows:
            print(f"| {k} | {b:,.1f} |")


if __name__ == "__main__":
    main()
