"""Open-loop fish-substeps/s of the fused kernel for several CUDA launch shapes, same run.

    python benchmarks/launch_config.py --fish 65536 --block-dim 64 128 256 --max-blocks 0 264
    python benchmarks/launch_config.py --fish 65536 --block-dim 128 --max-registers 0 168 128

``--block-dim``: threads per block (each value is its own module variant, compiled once on
first use). ``--max-blocks``: blocks in the grid (0: one thread per fish; fewer: a smaller,
persistent grid in which each thread loops over several fish, which keeps fewer fishes' local
arrays resident at a time). ``--max-registers``: the kernel variant whose threads use at most
that many registers (0: ptxas's choice, 255 on sm_90; fewer raise the occupancy, 128 to 25 %,
and move what does not fit to local memory: ``flops.py --ptx --max-registers``). The
trajectories depend on none of them (one thread per fish, the same arithmetic): the script
checks that every variant ends in the same state as the first, bit for bit.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp
from common import (
    NON_FINITE,
    batch_scene,
    finite_state,
    timed,
    version_line,
)  # benchmarks/common.py

import warpfish
from warpfish.simulate import OpenLoopRun
from warpfish.solver import JointLoopSolver
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--fish", type=int, nargs="+", default=[65536])
    p.add_argument("--block-dim", type=int, nargs="+", default=[32, 64, 128, 256])
    p.add_argument("--max-blocks", type=int, nargs="+", default=[0])
    p.add_argument("--max-registers", type=int, nargs="+", default=[0], help="0: ptxas's choice")
    p.add_argument("--block", type=int, default=100, help="substeps per launch")
    p.add_argument("--seconds", type=float, default=1.0)
    args = p.parse_args()
    init_warp()
    device = wp.get_device(args.device)
    scene = batch_scene()
    print(version_line(device))
    print("| fish | block_dim | max_blocks | max_registers | fish-substeps/s | same final state as the first |")
    print("| ---: | ---: | ---: | ---: | ---: | --- |")
    for n in args.fish:
        reference = None
        for bd in args.block_dim:
            for mb in args.max_blocks:
                for mr in args.max_registers:
                    run = OpenLoopRun(warpfish.build_model(scene, device), scene, fish_count=n)
                    launch = {"block_dim": bd, "max_blocks": mb, "max_registers": mr or None}
                    run.solver = JointLoopSolver.from_scene(run.model, scene, **launch)
                    run.advance(args.block)
                    final = run.state.plate_q.numpy().copy()
                    same = "-" if reference is None else str(bool(np.array_equal(final, reference)))
                    reference = final if reference is None else reference
                    rate = n * timed(lambda run=run: run.advance(args.block), args.block, args.seconds, device)
                    bad = "" if finite_state(run.state) else NON_FINITE
                    print(f"| {n} | {bd} | {mb or '-'} | {mr or '-'} | {rate:,.0f}{bad} | {same} |", flush=True)


if __name__ == "__main__":
    main()
