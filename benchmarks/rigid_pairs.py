"""What issue 19's "rigid nose and tail pairs" lever would buy, measured on a cost proxy.

    python benchmarks/rigid_pairs.py --fish 128 --seconds 2 --rounds 4
    python benchmarks/flops_cpu.py --body rigid-pairs-proxy      # its FLOPs per fish-substep

The lever: the nose pair (L1, R1) and the tail pair (Ln, Rn) are joined by fixed joints, so
they move as two rigid bodies; simulated as such, the joint loop has 10 bodies and 10 hinges
instead of 12 plates and 12 joints, the water still integrated per plate. Building that means
bodies of one or two plates in the kernel (a plate's drag, buoyancy and muscle anchors at an
offset in its body); before doing so, this script measures what the smaller loop costs.

The proxy (:func:`rigid_pair_proxy`) is the paper's fish without R1 and Rn: L1 and Ln stand
for the two bodies and take their hinges and muscles (at the same points), so the loop is 10
plates and 10 hinges. It is not the same body (R1's and Rn's mass and water are gone, and a
muscle of R1 now pulls L1 on itself); it is a cost model, not a swimmer. The lever's cost is
the proxy's plus two plates' water (``flops_cpu.py --no-water``: the water is 2,686 of 13,339
FLOPs for 12 plates, 224 a plate). The rates are the best of ``--rounds`` rounds, the two
bodies in turn, one Newton step, the open-loop drive, every fish at one start, on one core.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp
from common import batch_scene, timed, version_line  # benchmarks/common.py

import warpfish
from warpfish.builder import ModelBuilder
from warpfish.fish import fish_plates
from warpfish.scene import Scene
from warpfish.simulate import OpenLoopRun
from warpfish.warp_init import init_warp


def rigid_pair_proxy(scene: Scene) -> ModelBuilder:
    """The cost proxy of the rigid pairs: :func:`warpfish.fish.fish_builder`'s fish with the
    right nose and tail plates removed, their joints and muscles moved to L1 and Ln (the same
    points); 2 n - 2 plates in one loop of 2 n - 2 hinges."""
    jt, mu = scene.joints, scene.muscles
    outline, plates = fish_plates(scene)
    n = len(outline.widths)
    builder = ModelBuilder(gravity=scene.world.gravity, water=scene.water, body_length=outline.body_length)
    z = np.array([0.0, 0.0, 1.0])
    nodes = {+1: outline.nodes(+1), -1: outline.nodes(-1)}
    index = {}
    for pl in plates:  # left first, so a removed right plate's body is known
        key = (pl["side"], pl["i"])
        if pl["side"] < 0 and pl["i"] in (0, n - 1):
            index[key] = index[(+1, pl["i"])]  # the pair's body: the left plate
        else:
            index[key] = builder.add_plate(pl["name"], pl["size"], scene.body.plate_density, pl["pos"], pl["quat"])
    left = [index[(+1, i)] for i in range(n)]
    right = [index[(-1, i)] for i in range(n)]
    k, c = jt.hinge_stiffness, jt.hinge_damping
    for i in range(n - 1):
        builder.add_joint("hinge", left[i], left[i + 1], nodes[+1][i + 1], z, k, c)
    for i in reversed(range(n - 1)):
        builder.add_joint("hinge", right[i], right[i + 1], nodes[-1][i + 1], z, k, c)
    for pair, (p, L0) in enumerate(zip(mu.pair_plates, mu.natural_lengths, strict=True)):
        builder.add_muscle(left[p], nodes[+1][p], right[p], nodes[-1][p + 1], mu.stiffness, mu.damping, L0, pair, +1.0)
        builder.add_muscle(right[p], nodes[-1][p], left[p], nodes[+1][p + 1], mu.stiffness, mu.damping, L0, pair, -1.0)
    return builder


def body_model(body: str, scene: Scene, device: str) -> warpfish.Model:
    """The model of the paper's fish (``body`` "fish") or of the proxy ("rigid-pairs-proxy"),
    placed by the scene's ``[fish]``."""
    if body == "fish":
        return warpfish.build_model(scene, device)
    return rigid_pair_proxy(scene).finalize(device, scene.fish)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--fish", type=int, default=128)
    p.add_argument("--seconds", type=float, default=2.0, help="minimum wall time per measurement")
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--block", type=int, default=100, help="substeps per launch")
    args = p.parse_args()
    init_warp()
    device = wp.get_device(args.device)
    scene = batch_scene()
    runs = {}
    for body in ("fish", "rigid-pairs-proxy"):
        model = body_model(body, scene, args.device)
        runs[body] = (model, OpenLoopRun(model, scene, fish_count=args.fish))
    rates: dict[str, list[float]] = {body: [] for body in runs}
    for _ in range(args.rounds):
        for body, (_, run) in runs.items():
            rates[body].append(
                args.fish * timed(lambda run=run: run.advance(args.block), args.block, args.seconds, device)
            )
    print(version_line(device))
    print(f"{args.fish} fish, best of {args.rounds} rounds of >= {args.seconds:g} s, one Newton step, open-loop drive")
    print("| body | plates | joints | fish-substeps/s (best) | slowest round | relative to the fish |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    base = max(rates["fish"])
    for body, (model, run) in runs.items():
        finite = bool(np.isfinite(run.state.plate_q.numpy()).all())
        note = "" if finite else " (non-finite state)"
        print(f"| {body}{note} | {model.plate_count} | {model.joint_count} | {max(rates[body]):,.0f} | "
              f"{min(rates[body]):,.0f} | {max(rates[body]) / base:.3f} |")  # fmt: skip


if __name__ == "__main__":
    main()
