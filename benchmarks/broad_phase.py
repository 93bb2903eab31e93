"""The tank's broad phase: every fish against every tank mate's bounding sphere (the
solver's, kernels/tank.py) against Warp's ``wp.HashGrid`` (a build and a radius query per
substep), on the same fish, counting the same near pairs.

    python benchmarks/broad_phase.py --device cpu --fish 1024
    python benchmarks/broad_phase.py --device cuda --fish 65536

The fish are the body centres of scenes/tank.toml's placement in tanks of 4 to 256 fish (the
tank's side growing with the square root of its fish, as in benchmarks/tank.py); a pair is
near when the centres are closer than two bounding radii (0.45 m, the paper's fish). All
tanks share world coordinates (each is a world of its own), so the hash grid holds each
tank's fish shifted by the tank's index along x (20 m a tank), and a query keeps the tank
mates it finds. Both count every near pair twice (once from each fish).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import warp as wp
from common import timed, version_line  # benchmarks/common.py

import warpfish
from warpfish.tank import tank_layout, tank_origins
from warpfish.warp_init import init_warp

REACH = 0.45  # m: two bounding radii of the paper's fish (centroid to the farthest plate corner, twice)
SHIFT = 20.0  # m between tanks in the hash grid's space


@wp.kernel
def pairs_by_loop(centres: wp.array(dtype=wp.vec3), per_tank: int, reach: float, count: wp.array(dtype=int)):
    fish = wp.tid()
    first = (fish / per_tank) * per_tank
    c = centres[fish]
    n = wp.int32(0)
    for k in range(per_tank):
        other = first + k
        if other != fish:
            d = centres[other] - c
            if wp.dot(d, d) < reach * reach:
                n += 1
    count[fish] = n


@wp.kernel
def pairs_by_grid(grid: wp.uint64, shifted: wp.array(dtype=wp.vec3), per_tank: int, reach: float,
                  count: wp.array(dtype=int)):  # fmt: skip
    fish = wp.tid()
    c = shifted[fish]
    tank = fish / per_tank
    n = wp.int32(0)
    query = wp.hash_grid_query(grid, c, reach)
    other = wp.int32(0)
    while wp.hash_grid_query_next(query, other):
        if other != fish and other / per_tank == tank:
            d = shifted[other] - c
            if wp.dot(d, d) < reach * reach:
                n += 1
    count[fish] = n


def row(base, model, per: int, fish: int, device, seconds: float) -> str:
    """The table row of tanks of ``per`` fish."""
    side = max(2.0, 3.0 * math.sqrt(per / 16.0))
    scene = base.replace("tank", fish=per, tanks=fish // per, size=(side, side, 0.5),
                         region=(side - 0.6, side - 0.6, 0.0), cylinders=((0.3, -0.2, 0.08),))  # fmt: skip
    layout = tank_layout(scene)
    origins = tank_origins(scene, layout, model.body_length)
    heading = 2.0 * np.arctan2(origins[:, 5], origins[:, 6])
    body = origins[:, :3] - 0.5 * model.body_length * np.stack([np.cos(heading), np.sin(heading), 0 * heading], 1)
    shifted = body.copy()
    shifted[:, 0] += SHIFT * (np.arange(len(body)) // per)
    centres = wp.array(body.astype(np.float32), dtype=wp.vec3, device=device)
    moved = wp.array(shifted.astype(np.float32), dtype=wp.vec3, device=device)
    loop_count = wp.zeros(len(body), dtype=int, device=device)
    grid_count = wp.zeros(len(body), dtype=int, device=device)
    grid = wp.HashGrid(128, 128, 1, device=device)  # the fish swim at one depth: one cell deep

    def loop():
        wp.launch(pairs_by_loop, dim=len(body), inputs=[centres, per, REACH, loop_count], device=device)

    def build():
        grid.build(moved, REACH)

    def grid_pairs():
        build()
        wp.launch(pairs_by_grid, dim=len(body), inputs=[grid.id, moved, per, REACH, grid_count], device=device)

    t_loop = 1.0 / timed(loop, 1, seconds, device)  # s a call
    t_grid = 1.0 / timed(grid_pairs, 1, seconds, device)
    t_build = 1.0 / timed(build, 1, seconds, device)
    n_loop, n_grid = int(loop_count.numpy().sum()), int(grid_count.numpy().sum())
    same = "" if n_loop == n_grid else f" (the grid found {n_grid}!)"
    return f"| {per} | {n_loop}{same} | {t_loop * 1e6:,.1f} | {t_grid * 1e6:,.1f} | {t_build * 1e6:,.1f} |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--fish", type=int, default=1024)
    p.add_argument("--per-tank", type=int, nargs="+", default=[4, 16, 64, 256])
    p.add_argument("--seconds", type=float, default=1.0)
    args = p.parse_args(argv)
    init_warp(quiet=True)
    device = wp.get_device(args.device)
    base = warpfish.load_scene("tank.toml")
    model = warpfish.build_model(base, "cpu")
    print(version_line(device))
    print(f"{args.fish} fish; near pairs: centres within {REACH} m")
    print(
        "| fish per tank | near pairs | loop over tank mates (us) | HashGrid build + query (us) | of which build (us) |"
    )
    print("| ---: | ---: | ---: | ---: | ---: |")
    for per in args.per_tank:
        print(row(base, model, per, args.fish, device, args.seconds))
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
