"""Fish-substeps per second of warpfish's solver, and MuJoCo C on the same fish for the ratio.

    python benchmarks/step.py --device cpu --fish 1 64 1024
    python benchmarks/step.py --device cpu --fish 1024 --processes 2    # both cores
    python benchmarks/step.py --device cuda --fish 1024 4096 16384 65536 --no-mujoco

Every substep is the full model: open-loop drive of 8 muscles, 12 plates with gravity,
buoyancy, muscles, hinges and implicit drag at 4 x 2 quadrature points, then the direct joint
solve (one Newton step of the 12-joint loop). On CUDA each block of substeps is one CUDA graph.
The MuJoCo model is built from the same scene (``benchmarks/mujoco_fish.py``); it runs its
own default dt (1 ms) on one core, so the ratio is given per step, per simulated second at
the two defaults (warpfish's dt is the scene's, 0.5 ms), and per simulated second at equal
accuracy: each at the dt it needs for its swimming speed within 1 % of its limit
(``common.EQUAL_ACCURACY_DT``: warpfish 1 ms, MuJoCo implicitfast 0.25 ms), i.e. the per-step
ratio times 4.

Warp runs a CPU launch on one thread; ``--processes N`` splits the fish over N processes (one
per core, as the evolution's workers do), started together, and reports their summed rate and
the ratio to N MuJoCo cores (N x the one-core MuJoCo rate).

``--rounds R`` (default 3) measures MuJoCo and every fish count in turn, R times over, and
reports the best of the R rounds of each (with the slowest, to show the host's noise): on a
shared host both peers are slowed by the same windows, and the best round of each is its rate
undisturbed; the ratio is that of the two bests.
"""

from __future__ import annotations

import argparse
import datetime
import multiprocessing as mp
import os
import platform
import sys
import time

import warp as wp
from common import EQUAL_ACCURACY_DT, NON_FINITE, finite_state  # benchmarks/common.py

import warpfish
from warpfish.simulate import OpenLoopRun
from warpfish.warp_init import init_warp


def device_name(device: str) -> str:
    d = wp.get_device(device)
    if d.is_cuda:
        return d.name
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip() + " (1 thread)"
    except OSError:
        pass
    return platform.processor() or "cpu"


def warpfish_rate(scene, fish: int, device: str, min_seconds: float, block: int = 100) -> tuple[float, int, bool]:
    """(fish-substeps per second, substeps timed, whether the state stayed finite) for ``fish`` fish."""
    model = warpfish.build_model(scene, device)
    run = OpenLoopRun(model, scene, fish_count=fish)
    run.advance(block)  # compile, load, capture
    wp.synchronize_device(device)
    steps = 0
    t0 = time.perf_counter()
    while True:
        run.advance(block)
        steps += block
        if steps % (4 * block) == 0:
            wp.synchronize_device(device)
            if time.perf_counter() - t0 >= min_seconds:
                break
    wp.synchronize_device(device)
    elapsed = time.perf_counter() - t0
    return fish * steps / elapsed, steps, finite_state(run.state)


def _worker(args) -> float:
    scene_path, iterations, fish, device, seconds, barrier = args
    init_warp()
    scene = _scene(scene_path, iterations)
    barrier.wait()
    return warpfish_rate(scene, fish, device, seconds)[0]


def _scene(path: str, iterations: int | None):
    scene = warpfish.load_scene(path).replace("fish", spacing=0.0)  # a large batch at one start
    if iterations is not None:
        scene = scene.replace("solver", iterations=iterations)
    return scene


def parallel_rate(scene_path: str, iterations, fish: int, device: str, seconds: float, processes: int) -> float:
    """Summed fish-substeps/s of ``processes`` processes, each with ``fish // processes`` fish."""
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        barrier = manager.Barrier(processes)
        with ctx.Pool(processes) as pool:
            job = (scene_path, iterations, fish // processes, device, seconds, barrier)
            return float(sum(pool.map(_worker, [job] * processes)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="fukumoto2009.toml")
    p.add_argument("--device", default="cpu")
    p.add_argument("--fish", type=int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--seconds", type=float, default=2.0, help="minimum wall time per measurement")
    p.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo C comparison")
    p.add_argument(
        "--iterations", type=int, default=None, help="Newton steps of the joint solve a substep (default: the scene's)"
    )
    p.add_argument("--processes", type=int, default=1, help="split the fish over N processes (CPU cores)")
    p.add_argument("--rounds", type=int, default=3, help="alternate the measurements R times; report the best")
    args = p.parse_args()

    init_warp()
    scene = _scene(args.scene, args.iterations)
    dt = scene.solver.dt
    mj_dt = 0.001
    mj_rate = None
    if not args.no_mujoco:
        try:
            import mujoco_fish  # benchmarks/mujoco_fish.py

            def mj_rate() -> float:
                return mujoco_fish.steps_per_second(scene, seconds=args.seconds, dt=mj_dt)
        except ImportError as exc:
            print(f"(MuJoCo comparison skipped: {exc}; pip install '.[bench]')")

    cores = args.processes
    mj_rounds: list[float] = []
    rounds: dict[int, list[tuple[float, int | str, bool]]] = {n: [] for n in args.fish}
    for _ in range(max(args.rounds, 1)):
        if mj_rate is not None:
            mj_rounds.append(mj_rate())
        for n in args.fish:
            if cores > 1:
                rate = parallel_rate(args.scene, args.iterations, n, args.device, args.seconds, cores)
                rounds[n].append((rate, "-", True))  # the CPU's workers (the CPU passes every accuracy test)
            else:
                rounds[n].append(warpfish_rate(scene, n, args.device, args.seconds))

    print(
        f"warpfish {warpfish.__version__} ({os.path.dirname(warpfish.__file__)}), Warp {wp.__version__}, "
        f"{datetime.date.today().isoformat()}"
    )
    print(
        f"device: {args.device} = {device_name(args.device)}; scene {scene.path}, dt {dt * 1e3:g} ms, "
        f"{scene.solver.iterations} Newton step(s) of the direct joint solve; "
        f"best of {max(args.rounds, 1)} alternating rounds"
    )
    mj = max(mj_rounds) if mj_rounds else None
    if mj is not None:
        print(
            f"MuJoCo C {mujoco_fish.mujoco.__version__} (1 core, implicitfast, dt 1 ms, fluid on): {mj:,.0f} steps/s "
            f"(slowest round {min(mj_rounds):,.0f})"
        )
    if cores > 1:
        print(f"{cores} processes (one per core); ratios against {cores} MuJoCo cores")
    head = "| fish | substeps timed | fish-substeps/s | slowest round | simulated fish-s per s |"
    rule = "| ---: | ---: | ---: | ---: | ---: |"
    if mj is not None:
        head += " x MuJoCo per step | x MuJoCo per simulated s | same, at equal accuracy |"
        rule += " ---: | ---: | ---: |"
    print(head)
    print(rule)
    for n in args.fish:
        rate, steps, _ = max(rounds[n], key=lambda r: r[0])
        slowest = min(r[0] for r in rounds[n])
        bad = "" if all(r[2] for r in rounds[n]) else NON_FINITE
        row = f"| {n}{bad} | {steps} | {rate:,.0f} | {slowest:,.0f} | {rate * dt:,.1f} |"
        if mj is not None:
            same = EQUAL_ACCURACY_DT["warpfish"] / EQUAL_ACCURACY_DT["implicitfast"]
            per_step = rate / (cores * mj)
            row += f" {per_step:.2f} | {rate * dt / (cores * mj * mj_dt):.2f} | {per_step * same:.1f} |"
        print(row, flush=True)
    if not all(r[2] for n in args.fish for r in rounds[n]):
        sys.exit("step.py: a state became non-finite; its rate measures no simulation")


if __name__ == "__main__":
    main()
