"""One held-out tank of a school run's champion as a USD stage (for a Blender render of a school).

    python benchmarks/school_tank_usd.py RUN --tank 0 --out school.usdc
    warpfish render school.usdc --out docs/render_school.png --size 960x540 --samples 16

``warpfish export RUN --usd`` and ``warpfish render RUN`` take all of a school run's held-out
tanks (on the USD grid); this takes one, so the render shows its fish large. Prints the tank's
survival, catches, end state and end P, M and NND (body lengths) as replayed on ``--device``.
"""

from __future__ import annotations

import argparse

import numpy as np

from warpfish.evolve import load_champion
from warpfish.school import evaluate_school
from warpfish.trials import held_out_trials
from warpfish.usd import export_usd
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a finished school run (its best.npz)")
    p.add_argument("--tank", type=int, default=0, help="the held-out tank (0-based)")
    p.add_argument("--out", default="school.usdc")
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    init_warp()
    scene, genome, where = load_champion(args.run)
    per = scene.tank.fish
    trials = held_out_trials(scene)[np.arange(args.tank * per, (args.tank + 1) * per)]
    r = evaluate_school(scene, genome, args.device, record=True, trials=trials, where=where, every=2)
    P, M, nnd = (float(a[0, 0]) for a in r.end())
    print(f"held-out tank {args.tank}: survival {r.survival[0, 0]:.3f} ({int(r.catches[0, 0])} of "
          f"{int(r.attacks[0, 0])} attacks caught a fish), ends {r.end_state()[0, 0]} (P {P:.2f}, M {M:.2f}, "
          f"NND {nnd:.2f} BL) [{args.device}]")  # fmt: skip
    info = export_usd(r.trajectory(0), args.out)
    print(f"wrote {info.path} ({info.frames} frames, {info.fish} fish)")


if __name__ == "__main__":
    main()
