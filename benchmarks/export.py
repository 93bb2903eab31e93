"""Seconds and megabytes to export fish x 12 plates x frames to USD, in each layout.

    python benchmarks/export.py [--fish 1024] [--frames 600] [--prims-fish 1024]

The trajectory is synthetic (every plate on its own smooth random path, unit quaternions), the
size of a long batched run; reopening times ``Usd.Stage.Open`` plus reading one frame.
"""

from __future__ import annotations

import argparse
import datetime
import tempfile
import time
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from warpfish.trajectory import FishDescription, Trajectory
from warpfish.usd import export_usd


def synthetic(fish: int, frames: int, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    base = rng.normal(0, 1, (1, fish, 12, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, fish, 12, 1))
    pos = base + 0.05 * np.sin(2 * np.pi * t[:, None, None, None] + phase)
    ang = 0.3 * np.sin(2 * np.pi * t[:, None, None] + phase[..., 0])
    quat = np.zeros((frames, fish, 12, 4))
    quat[..., 2], quat[..., 3] = np.sin(ang / 2), np.cos(ang / 2)
    names = [f"L{i}" for i in range(1, 7)] + [f"R{i}" for i in range(1, 7)]
    size = np.tile([0.05, 0.005, 0.1], (12, 1))
    return Trajectory(t, pos, quat, FishDescription.free_plates(names, size, 0.3), 1 / 60)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fish", type=int, default=1024)
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--prims-fish", type=int, default=None, help="fish for the prims layout (default --fish)")
    args = p.parse_args()
    print(f"{datetime.date.today().isoformat()}, usd-core {Usd.GetVersion()}, CPU (1 thread)")
    print("| layout | fish x plates x frames | export (s) | file (MB) | reopen + read a frame (s) |")
    print("| --- | --- | ---: | ---: | ---: |")
    with tempfile.TemporaryDirectory() as tmp:
        for layout, n in (("instancer", args.fish), ("prims", args.prims_fish or args.fish)):
            traj = synthetic(n, args.frames)
            path = Path(tmp) / f"{layout}.usdc"
            t0 = time.perf_counter()
            export_usd(traj, path, layout=layout, fps=60.0)
            t_export = time.perf_counter() - t0
            t0 = time.perf_counter()
            stage = Usd.Stage.Open(str(path))
            if layout == "instancer":
                UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Fish")).GetPositionsAttr().Get(args.frames // 2)
            else:
                stage.GetPrimAtPath("/World/Fish_000/L1").GetAttribute("xformOp:translate").Get(args.frames // 2)
            t_open = time.perf_counter() - t0
            mb = path.stat().st_size / 1e6
            print(f"| {layout} | {n} x 12 x {args.frames} | {t_export:.2f} | {mb:.1f} | {t_open:.3f} |", flush=True)
            del stage


if __name__ == "__main__":
    main()
