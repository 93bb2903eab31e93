"""Swimming kinematics against biology, with and without added mass (``warpfish analyze``'s figures).

    python benchmarks/validation.py [--seconds 6] [--device cpu] [--champions RUN_DIR ...]

Every (regime, frequency, phase lag) runs as one fish of one batch per regime (sine drive,
the scene's alpha); the figures come from :func:`warpfish.kinematics.analyze` over the last
half of the run. Regimes: ``resistive`` (the paper's water: buoyancy and drag) and
``reactive`` (plus added mass, ``[water] added_mass = true`` with the scene's coefficient).
``--champions DIR ...`` also replays evolved champions (``best.npz`` of evolve runs) to their
held-out lights, each in the water it evolved in, and reports the medians over those fish
(their swims turn toward lights, so their figures describe manoeuvring, not steady cruising).

Biological ranges printed beside (steady cruising of fish): Strouhal number 0.2-0.4
(Triantafyllou et al. 1991; Taylor et al. 2003), tail-beat amplitude ~0.2 body lengths
peak-to-peak (Bainbridge 1958), stride length 0.5-0.8 body lengths per beat (Bainbridge 1958;
Videler 1993; Eloy 2012).
"""

from __future__ import annotations

import argparse
import datetime

import numpy as np

import warpfish
from warpfish.kinematics import UNDEFINED, analyze
from warpfish.warp_init import init_warp

BIOLOGY = "| fish (biology) | cruising | | 0.2 (p-p) | 0.2-0.4 | 0.5-0.8 | |"


def regime(scene, added: bool):
    return scene.replace("water", added_mass=bool(added))


COLUMNS = (
    ("speed_bl", "+.3f"),
    ("frequency", ".2f"),
    ("amplitude_bl", ".3f"),
    ("strouhal", ".2f"),
    ("stride_bl", ".3f"),
    ("cost_of_transport", ".2f"),
)
"""The driven rows' figures (``SwimKinematics`` fields) and their formats."""


def row_cells(k, i: int) -> list[str]:
    """Fish ``i``'s figures for a row; ``-`` where one is undefined (``SwimKinematics.table_cell``)."""
    return [k.table_cell(name, i, spec) for name, spec in COLUMNS]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="fukumoto2009.toml")
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--frequencies", type=float, nargs="+", default=[2.0, 3.0, 4.0])
    p.add_argument("--lags", type=float, nargs="+", default=[0.5, 1.0, 1.5])
    p.add_argument("--champions", nargs="*", default=[], help="evolve run directories: also analyse their champions")
    args = p.parse_args()
    init_warp()
    base = warpfish.load_scene(args.scene)
    f, lag = np.meshgrid(args.frequencies, args.lags, indexing="ij")
    amp = base.drive.amplitude
    print(
        f"{datetime.date.today().isoformat()}, device {args.device}, sine drive, alpha {amp}, {args.seconds:g} s "
        f"(figures over the last half); added-mass coefficient {base.water.added_mass_coefficient}"
    )
    print("| regime | drive f (Hz) | lag (rad) | U (BL/s) | tail-beat f (Hz) | A tail (BL, p-p) | St | stride (BL) "
          "| CoT (J/(kg m)) |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    undefined = False
    for added in (False, True):
        scene = regime(base, added)
        model = warpfish.build_model(scene, args.device)
        traj = warpfish.simulate(
            model,
            scene,
            args.seconds,
            fish_count=f.size,
            waveform="sine",
            frequency=f.ravel(),
            phase_lag=lag.ravel(),
            fps=100.0,
        )
        k = analyze(traj)
        name = "reactive (added mass)" if added else "resistive (paper)"
        for i, (fi, li) in enumerate(zip(f.ravel(), lag.ravel(), strict=True)):
            cells = row_cells(k, i)
            undefined |= "-" in cells
            print(f"| {name} | {fi:g} | {li:g} | " + " | ".join(cells) + " |")
    for run_dir in args.champions:
        from warpfish.evolve import champion_held_out

        run_scene, held = champion_held_out(run_dir, args.device)  # in the water it evolved in
        traj = held.trajectory(0)
        added = run_scene.water.added_mass
        k = analyze(traj)
        med = {n: float(np.nanmedian(getattr(k, n))) for n in ("speed_bl", "frequency", "amplitude_bl", "strouhal")}
        name = "reactive (added mass)" if added else "resistive (paper)"
        cells = " | ".join(
            [
                f"{med['speed_bl']:+.3f}",
                f"{med['frequency']:.2f}",
                f"{med['amplitude_bl']:.3f}",
                f"{med['strouhal']:.2f}",
            ]
        )
        print(f"| evolved champion, {name}: median of {traj.fish_count} replays | brain | - | {cells} | - | - |")
    print(BIOLOGY)
    if undefined:
        print(UNDEFINED)


if __name__ == "__main__":
    main()
