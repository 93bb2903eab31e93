"""A school run's champion replayed in its held-out tanks: the figures of all of them, or one
tank as a USD stage (for a Blender render of a school).

    python benchmarks/school_replay.py RUN                        # every held-out tank: one line
    python benchmarks/school_replay.py RUN --tank 0 --usd school.usdc
    warpfish render school.usdc --out docs/render_school.png --size 960x540 --samples 16

Prints the survival (1 - catches per fish), the share *schooled* (milling or polarised with the
median nearest-neighbour distance 0.5-2 body lengths), the end states and the median end P, M
and NND, as replayed on ``--device`` (a champion evolved on a GPU replayed on the CPU compares
with the CPU's baselines: the same device, the same held-out tanks). ``warpfish export RUN
--usd`` and ``warpfish render RUN`` take all of a school run's held-out tanks (on the USD grid);
``--tank`` takes one, so a render shows its fish large.
"""

from __future__ import annotations

import argparse

import numpy as np

from warpfish.evolve import load_champion
from warpfish.school import evaluate_school, schooled
from warpfish.trials import held_out_trials
from warpfish.usd import export_usd
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a finished school run (its best.npz)")
    p.add_argument("--tank", type=int, default=None, help="one held-out tank (0-based); default all")
    p.add_argument("--usd", default=None, help="with --tank: write that tank's replay here")
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    init_warp()
    scene, genome, where = load_champion(args.run)
    trials = held_out_trials(scene)
    per = scene.tank.fish
    which = "all held-out tanks"
    if args.tank is not None:
        trials = trials[np.arange(args.tank * per, (args.tank + 1) * per)]
        which = f"held-out tank {args.tank}"
    r = evaluate_school(scene, genome, args.device, record=args.usd is not None, trials=trials, where=where, every=2)
    P, M, nnd = (float(np.median(a[0])) for a in r.end())
    states = r.end_state()[0]
    counts = ", ".join(f"{int((states == k).sum())} {k}" for k in np.unique(states))
    print(f"{args.run}, {which}: survival {np.mean(r.survival[0]):.3f} ({int(r.catches.sum())} of "
          f"{int(r.attacks.sum())} attacks caught a fish), schooled {100 * schooled(r)[0].mean():.0f} %, ends "
          f"{counts} (median P {P:.2f}, M {M:.2f}, NND {nnd:.2f} BL) [{args.device}]")  # fmt: skip
    if args.usd:
        info = export_usd(r.trajectory(0), args.usd)
        print(f"wrote {info.path} ({info.frames} frames, {info.fish} fish)")


if __name__ == "__main__":
    main()
