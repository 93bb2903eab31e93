"""Fish-substeps per second in tanks, with contact and the neighbour and range senses on,
against the same batch of fish swimming alone; and the device memory per fish.

    python benchmarks/tank.py --device cpu --fish 1024
    python benchmarks/tank.py --device cuda --fish 65536

Each row runs ``--fish`` fish (the paper's body, scenes/tank.toml's contact constants) in
tanks of 1, 4, 16, 64 and 256 fish (``--per-tank``): box walls, two posts, every fish's brain
evaluated at 50 Hz with 4 neighbour sectors and 4 range rays (random genomes, so the fish
swim, turn and meet), the physics at dt 0.5 ms. A tank's side grows with the square root of
its fish (3 m for 16, at least 2 m), so the tanks of 16 or more fish are as crowded. The
baseline ("alone") is the same batch of fish in open water, no tank, no contact, the brain
without the tank senses: today's solo fish. One control period (brain, then 20 substeps) is one CUDA graph on a GPU.

A tank of more than one fish reads its tank mates' poses at every substep's start: tanks of
up to 32 fish run whole tanks in a thread block, sharing the poses through the block's shared
memory, one launch a control period (``JointLoopSolver(tank_block=None)``); larger tanks (or
``tank_block=0``) run one launch a substep, reading global memory, with a bounds launch before
it. A tank of one fish with walls keeps the fused launch of the whole control period.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import warp as wp
from common import timed, version_line  # benchmarks/common.py

import warpfish
from warpfish.brain import Brain
from warpfish.graphs import GraphCache
from warpfish.simulate import scene_tanks
from warpfish.solver import JointLoopSolver
from warpfish.warp_init import init_warp

SUBSTEPS = 20  # a control period of 50 Hz at dt 0.5 ms


def scene_for(per_tank: int | None, fish: int, contact: bool = True):
    """scenes/tank.toml with tanks of ``per_tank`` fish and senses on (None: the fish alone);
    ``contact`` False: tank mates pass through each other."""
    base = warpfish.load_scene("tank.toml")
    if per_tank is None:
        return base.replace("tank", fish=1, tanks=fish, walls="none", cylinders=(), random_cylinders=0)
    side = max(2.0, 3.0 * math.sqrt(per_tank / 16.0))
    scene = base.replace("tank", fish=per_tank, tanks=fish // per_tank, size=(side, side, 0.5),
                         region=(side - 0.6, side - 0.6, 0.0), cylinders=((0.3, -0.2, 0.08),),
                         contact=contact)  # fmt: skip
    return scene.replace("sensor", neighbours=4, rays=4)


def nbytes(*arrays) -> int:
    return sum(a.capacity for a in arrays if isinstance(a, wp.array))


def measure(per_tank: int | None, fish: int, device, seconds: float, contact: bool = True,
            split: bool = False, tank_block: int | None = None) -> tuple[float, float, bool]:  # fmt: skip
    """(fish-substeps/s, device bytes per fish, whether the state stayed finite); ``split``:
    one launch a substep (with a bounds launch) even where no tank mate touches;
    ``tank_block``: the solver's (None: its choice; 0: one launch a substep)."""
    scene = scene_for(per_tank, fish, contact)
    model = warpfish.build_model(scene, device)
    if per_tank is None:
        tanks, state = None, model.state(fish, fish_origin=np.tile([0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0], (fish, 1)))
    else:
        tanks, state = scene_tanks(model, scene, fish)
        if split and not tanks.couples:  # one launch a substep for fish that touch no tank mate
            tanks.couples, tanks.scratch = True, model.state(fish)
    control = model.control(fish)
    brain = Brain(scene.brain, scene.sensor, model, 1, scene.light, fish_count=fish, tanks=tanks)
    rng = np.random.default_rng(0)
    brain.set_genomes(rng.normal(0.0, 0.5, (fish, brain.config.genome_size)).astype(np.float32))
    brain.reset(state.positions()[:, 0] + np.array([1.0, 0.0, 0.0]), np.arange(fish))
    solver = JointLoopSolver.from_scene(model, scene, tank_block=0 if split else tank_block)
    graphs = GraphCache(model.device)
    dt = scene.solver.dt

    def period():
        brain.apply(state, control)
        brain.advance()
        solver.simulate(state, state, control, dt, SUBSTEPS, tanks=tanks)

    def block():
        graphs.run("period", period)

    rate = fish * SUBSTEPS * timed(block, 1, seconds, device)  # control periods a second
    held = nbytes(state.plate_q, state.plate_v, state.plate_w, state.origin, control.muscle_rest_length)
    held += sum(nbytes(getattr(brain, a)) for a in vars(brain) if isinstance(getattr(brain, a), wp.array))
    if tanks is not None:
        k = tanks.kernel_tank
        held += nbytes(k.cylinders, k.spheres, k.bound, tanks.contact_depth, tanks.fish_contact)
        if tanks.scratch is not None:  # the solver's second state, for tanks whose fish touch
            s = tanks.scratch
            held += nbytes(s.plate_q, s.plate_v, s.plate_w, s.origin)
    finite = all(np.isfinite(a.numpy()).all() for a in (state.plate_q, state.plate_v))
    return rate, held / fish, finite


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--fish", type=int, default=1024, help="fish in the batch (a multiple of every --per-tank)")
    p.add_argument("--per-tank", type=int, nargs="+", default=[1, 4, 16, 64, 256])
    p.add_argument("--seconds", type=float, default=3.0, help="least time each row is timed")
    p.add_argument("--breakdown", type=int, default=0, metavar="N",
                   help="also time tanks of N fish with no fish-fish contact (one launch a control period), and "
                        "tanks of one fish run one launch a substep: where the time goes")  # fmt: skip
    args = p.parse_args(argv)
    init_warp(quiet=True)
    device = wp.get_device(args.device)
    for n in args.per_tank:
        if args.fish % n:
            print(f"tank.py: --fish {args.fish} is not a multiple of --per-tank {n}", file=sys.stderr)
            return 2
    print(version_line(device))
    print(f"{args.fish} fish; tanks with box walls, two posts, contact, 4 neighbour sectors and 4 range rays; "
          f"brain at 50 Hz, dt 0.5 ms")  # fmt: skip
    print("| fish per tank | tanks | fish-substeps/s | of the fish alone | device bytes per fish | of the fish alone |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    solo_rate, solo_bytes, ok = measure(None, args.fish, device, args.seconds)
    print(f"| alone (no tank) | - | {solo_rate:,.0f} | 1.00 | {solo_bytes:,.0f} | 1.00 |{'' if ok else ' non-finite!'}")
    for n in args.per_tank:
        rate, per_fish, ok = measure(n, args.fish, device, args.seconds)
        print(f"| {n} | {args.fish // n} | {rate:,.0f} | {rate / solo_rate:.2f} | {per_fish:,.0f} | "
              f"{per_fish / solo_bytes:.2f} |{'' if ok else ' non-finite!'}")  # fmt: skip
        sys.stdout.flush()
    if args.breakdown:
        n = args.breakdown
        print()
        print("| tanks | launches | fish-substeps/s | of the fish alone |")
        print("| --- | --- | ---: | ---: |")
        for label, per, contact, split, block, launches in (
            (f"{n} fish, no fish-fish contact", n, False, False, None, "one a control period"),
            ("1 fish (walls, posts)", 1, True, False, None, "one a control period"),
            ("1 fish (walls, posts)", 1, True, True, None, "two a substep (bounds, substep)"),
            (f"{n} fish, contact", n, True, False, 0, "two a substep (bounds, substep)"),
            (f"{n} fish, contact, whole tanks a block", n, True, False, None, "one a control period"),
        ):
            rate, _, ok = measure(per, args.fish, device, args.seconds, contact, split, block)
            print(f"| {label} | {launches} | {rate:,.0f} | {rate / solo_rate:.2f} |{'' if ok else ' non-finite!'}")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
