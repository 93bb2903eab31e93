"""Open-loop fish-substeps/s of the fused kernel for several CUDA launch shapes, same run.

    python benchmarks/launch_config.py --fish 65536 --block-dim 64 128 256 --max-blocks 0 264

``--block-dim``: threads per block (each value is its own module variant, compiled once on
first use). ``--max-blocks``: blocks in the grid (0: one thread per fish; fewer: a smaller,
persistent grid in which each thread loops over several fish, which keeps fewer fishes' local
arrays resident at a time). The trajectories do not depend on either (one thread per fish):
the script checks that every variant ends in the same state as the first, bit for bit.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp
from common import add_kernel_argument, batch_scene, timed, version_line  # benchmarks/common.py

import warpfish
from warpfish.simulate import OpenLoopRun
from warpfish.solver import XPBDSolver
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--fish", type=int, nargs="+", default=[65536])
    p.add_argument("--block-dim", type=int, nargs="+", default=[32, 64, 128, 256])
    p.add_argument("--max-blocks", type=int, nargs="+", default=[0])
    p.add_argument("--block", type=int, default=100, help="substeps per launch")
    p.add_argument("--seconds", type=float, default=1.0)
    add_kernel_argument(p, " (max_blocks: fish only)")
    args = p.parse_args()
    init_warp()
    device = wp.get_device(args.device)
    scene = batch_scene(args.kernel)
    print(version_line(device))
    print(f"kernel {args.kernel}")
    print("| fish | block_dim | max_blocks | fish-substeps/s | same final state as the first |")
    print("| ---: | ---: | ---: | ---: | --- |")
    for n in args.fish:
        reference = None
        for bd in args.block_dim:
            for mb in args.max_blocks:
                run = OpenLoopRun(warpfish.build_model(scene, n, device), scene)
                run.solver = XPBDSolver.from_scene(run.model, scene, block_dim=bd, max_blocks=mb)
                run.advance(args.block)
                final = run.state.plate_q.numpy().copy()
                same = "-" if reference is None else str(bool(np.array_equal(final, reference)))
                reference = final if reference is None else reference
                rate = n * timed(lambda run=run: run.advance(args.block), args.block, args.seconds, device)
                print(f"| {n} | {bd} | {mb or '-'} | {rate:,.0f} | {same} |", flush=True)


if __name__ == "__main__":
    main()
