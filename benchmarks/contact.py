"""The contact figures of docs/model.md ("Tanks: contact and senses"): the scenarios of
``tests/test_tank.py`` (whose functions this imports) at the speeds, headings and damping
ratios the tests bound, printed as tables.

    python benchmarks/contact.py [--device cpu]

- two fish in air (no gravity, no water) meeting head-on at each of ``SPEEDS``: the deepest
  overlap, the pair's momentum and angular momentum drift (relative to one fish's momentum,
  and that times a body length);
- the same collisions with the body's own damping off, at contact damping ratios 0 (which the
  scene refuses, measured here through the contact constants directly), 0.05 and 0.5: the
  energy after over before and the centres of mass' restitution;
- a fish thrown at a box wall at 0.5 m/s at each of ``THROWS``: the deepest overlap and the
  speed it comes back at.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from common import version_line  # benchmarks/common.py

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import warp as wp  # noqa: E402
from test_tank import AIR, SPEEDS, THROWS, head_on, momenta, thrown_at_wall  # noqa: E402  (tests/test_tank.py)

from warpfish.analysis import mechanical_energy  # noqa: E402
from warpfish.warp_init import init_warp  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    init_warp(quiet=True)
    print(version_line(wp.get_device(args.device)))
    print("| head-on, each fish at (m/s) | deepest overlap (mm) | momentum drift / (m v) | "
          "angular momentum drift / (m v L) |")  # fmt: skip
    print("| ---: | ---: | ---: | ---: |")
    for speed in SPEEDS:
        model, (pose, v, w, depth) = head_on(AIR, args.device, speed=speed)
        p_lin, p_ang = momenta(model, pose, v, w)
        scale = model.description.plate_mass.sum() * speed
        drift = np.abs(p_lin - p_lin[0]).max() / scale
        drift_ang = np.abs(p_ang - p_ang[0]).max() / (scale * model.body_length)
        print(f"| {speed} | {1e3 * depth.max():.2f} | {drift:.2e} | {drift_ang:.2e} |")
    print()
    print("| contact damping ratio | each fish at (m/s) | energy after / before | restitution |")
    print("| ---: | ---: | ---: | ---: |")
    undamped = AIR.replace("muscles", damping=0.0).replace("joints", hinge_damping=0.0)
    for zeta in (0.0, 0.05, 0.5):
        section = SimpleNamespace(contact=True, contact_frequency=undamped.tank.contact_frequency, contact_damping=zeta)
        for speed in SPEEDS:
            model, (pose, v, w, _) = head_on(undamped, args.device, speed=speed, seconds=0.3, section=section)
            d = model.description
            energy = mechanical_energy(d, pose[..., :3], pose[..., 3:], v, w).sum(-1)
            com = (d.plate_mass[None, None, :] * v[..., 0]).sum(-1) / d.plate_mass.sum()
            e = -(com[-1, 0] - com[-1, 1]) / (com[0, 0] - com[0, 1])
            print(f"| {zeta} | {speed} | {energy[-1] / energy[0]:.4f} | {e:.2f} |")
    print()
    print("| thrown at the wall at 0.5 m/s, heading (degrees) | deepest overlap (mm) | back at (m/s) |")
    print("| ---: | ---: | ---: |")
    for heading in THROWS:
        model, pose, vel, depth = thrown_at_wall(heading, args.device)
        mass = model.description.plate_mass
        back = (mass * vel[-1, 0, :, 0]).sum() / mass.sum()
        print(f"| {math.degrees(heading):.0f} | {1e3 * depth.max():.2f} | {-back:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
