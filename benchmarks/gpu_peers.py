"""warpfish against MuJoCo Warp on one GPU, the same fish, in the same process.

    python benchmarks/gpu_peers.py --fish 4096 65536 262144
    python benchmarks/gpu_peers.py --fish 65536 --no-mujoco-warp --million   # memory check

Columns (all measured in this run, on this device):

- ``warpfish open-loop``: the paper's drive computed inside the fused kernel, blocks of
  ``--block`` substeps (one launch each, captured in a CUDA graph), the scene's dt (0.5 ms)
  and one Newton step of the joint solve;
- ``warpfish brain``: the full evolution model: photosensor and ANN at the control rate
  (light_seek.toml: 50 Hz, dt 1 ms, 20 substeps per control period), one brain launch, one
  clock launch and one fused simulation launch per control period, in a CUDA graph;
- ``MuJoCo Warp``: the same fish as MJCF (``benchmarks/mujoco_fish.py``: free root, 10 hinges,
  tail weld, 8 spatial tendons, fluid on), Euler, dt 1 ms, ``mjw.step`` captured in a CUDA
  graph, tendon spring lengths fixed (no drive: that only favours MuJoCo Warp).

Ratios are per step, per simulated second at the defaults (warpfish 0.5 ms vs MuJoCo Warp 1
ms) and per simulated second at equal accuracy (each at the dt it needs for the swimming speed
within 1 % of its limit, ``common.EQUAL_ACCURACY_DT``: warpfish 1 ms, MuJoCo Euler 0.5 ms; the
MuJoCo figure was measured with MuJoCo C's Euler on the same model, ``benchmarks/convergence.py``,
and is taken for MuJoCo Warp, which implements the same integrator).
``--million`` also builds 1,048,576 fish, runs one block and reports the device memory used.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp
from common import (  # benchmarks/common.py
    EQUAL_ACCURACY_DT,
    NON_FINITE,
    batch_scene,
    finite_state,
    timed,
    version_line,
)

import warpfish
from warpfish.evaluate import Evaluator
from warpfish.lights import trial_lights
from warpfish.simulate import OpenLoopRun
from warpfish.warp_init import init_warp


def warpfish_open_loop(scene, fish: int, device, block: int, seconds: float) -> tuple[float, bool]:
    """(fish-substeps/s, whether the state stayed finite)."""
    model = warpfish.build_model(scene, device)
    run = OpenLoopRun(model, scene, fish_count=fish)
    return fish * timed(lambda: run.advance(block), block, seconds, device), finite_state(run.state)


def warpfish_brain(scene, fish: int, device, seconds: float) -> tuple[float, bool]:
    """(fish-substeps/s, whether the state stayed finite) of the evolution's model."""
    ev = Evaluator(scene, fish, 1, device)
    genomes = np.random.default_rng(0).normal(0.0, 0.5, (fish, ev.config.genome_size)).astype(np.float32)
    lights = trial_lights(ev.scene, 0, 0, 1).tile(fish)
    ev.brain.set_genomes(genomes)
    ev.brain.reset(lights, np.arange(fish))
    return fish * timed(ev._advance, ev.substeps, seconds, device), finite_state(ev.state)


def mujoco_warp_rate(scene, fish: int, device, seconds: float) -> float:
    import mujoco
    import mujoco_fish  # benchmarks/mujoco_fish.py
    import mujoco_warp as mjw

    mjm = mujoco.MjModel.from_xml_string(mujoco_fish.mjcf_from_scene(scene, "Euler", 0.001, True))
    with wp.ScopedDevice(device):
        m = mjw.put_model(mjm)
        d = mjw.make_data(mjm, nworld=fish)
        mjw.step(m, d)  # compile
        with wp.ScopedCapture() as cap:
            for _ in range(10):
                mjw.step(m, d)
        rate = fish * timed(lambda: wp.capture_launch(cap.graph), 10, seconds, device)
        if not np.isfinite(d.qpos.numpy()).all():
            raise RuntimeError("MuJoCo Warp state became non-finite")
    return rate


def million(scene, device, block: int) -> tuple[int, float]:
    """(bytes per fish of device memory, fish-substeps/s) for 2^20 open-loop fish."""
    wp.synchronize_device(device)
    free0 = wp.get_device(device).free_memory
    n = 1 << 20
    model = warpfish.build_model(scene, device)
    run = OpenLoopRun(model, scene, fish_count=n)
    rate = n * timed(lambda: run.advance(block), block, 1.0, device)
    used = free0 - wp.get_device(device).free_memory
    if not np.isfinite(run.state.plate_q.numpy()).all():
        raise RuntimeError("non-finite state at 2^20 fish")
    return used // n, rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--fish", type=int, nargs="+", default=[4096, 65536])
    p.add_argument("--block", type=int, default=100, help="open-loop substeps per launch")
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--no-mujoco-warp", action="store_true")
    p.add_argument("--million", action="store_true", help="also run 2^20 fish and report bytes per fish")
    args = p.parse_args()
    init_warp()
    device = wp.get_device(args.device)
    body = batch_scene()
    evo = warpfish.load_scene("light_seek.toml")
    print(version_line(device))
    print(
        f"open-loop: {body.path}, dt {body.solver.dt * 1e3:g} ms, "
        f"{body.solver.iterations} Newton step(s); "
        f"brain: {evo.path}, dt {evo.solver.dt * 1e3:g} ms, {evo.solver.iterations} Newton step(s)"
    )
    print("| fish | warpfish open-loop fish-substeps/s | warpfish brain fish-substeps/s | MuJoCo Warp fish-steps/s "
          "| x per step | x per simulated s | same, at equal accuracy |")  # fmt: skip
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for n in args.fish:
        ol, ol_ok = warpfish_open_loop(body, n, device, args.block, args.seconds)
        br, br_ok = warpfish_brain(evo, n, device, args.seconds)
        row = f"| {n} | {ol:,.0f}{'' if ol_ok else NON_FINITE} | {br:,.0f}{'' if br_ok else NON_FINITE} |"
        if args.no_mujoco_warp:
            row += " - | - | - | - |"
        else:
            mj = mujoco_warp_rate(body, n, device, args.seconds)
            same = EQUAL_ACCURACY_DT["warpfish"] / EQUAL_ACCURACY_DT["Euler"]
            row += f" {mj:,.0f} | {ol / mj:.1f} | {ol * body.solver.dt / (mj * 0.001):.1f} | {ol / mj * same:.1f} |"
        print(row, flush=True)
    if args.million:
        per_fish, rate = million(body, device, args.block)
        print(f"2^20 fish: {per_fish:,} bytes of device memory per fish (model + state + control + drive), "
              f"{rate:,.0f} fish-substeps/s; fish per 80 GB: {80e9 / max(per_fish, 1):,.0f}")  # fmt: skip


if __name__ == "__main__":
    main()
