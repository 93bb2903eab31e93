"""Draw a top view of an exported USD file from the file itself (what a viewer would load).

    python benchmarks/usd_topview.py runs/first/champion.usdc docs/usd_topview.png

Reads the PointInstancer (or the per-plate Xforms) and the lights back through usd-core and
draws every plate as a segment along its length at several time codes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib
import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdLux

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plates_at(stage: Usd.Stage, t: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(centre, direction of the plate's length) of every visible plate at time code t."""
    out = []
    inst_prim = stage.GetPrimAtPath("/World/Fish")
    if inst_prim and inst_prim.IsA(UsdGeom.PointInstancer):
        inst = UsdGeom.PointInstancer(inst_prim)
        for m in inst.ComputeInstanceTransformsAtTime(t, t):
            out.append((np.array(m.ExtractTranslation()), np.array(m.TransformDir(Gf.Vec3d(1, 0, 0)))))
        return out
    for prim in stage.Traverse():  # prims layout: the plate meshes /World/Fish_000/L1 ...
        if prim.IsA(UsdGeom.Mesh) and UsdGeom.Imageable(prim).ComputeVisibility(t) != UsdGeom.Tokens.invisible:
            m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)
            out.append((np.array(m.ExtractTranslation()), np.array(m.TransformDir(Gf.Vec3d(1, 0, 0)))))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description="Top view of an exported USD file, read back through usd-core.")
    p.add_argument("usd", help="the .usd/.usda/.usdc file (warpfish export / simulate --usd)")
    p.add_argument("png", help="where to write the figure")
    args = p.parse_args()
    src, dst = args.usd, args.png
    if not Path(src).is_file():
        p.error(f"{src}: no such file")
    try:
        stage = Usd.Stage.Open(src)
    except Exception:  # usd-core raises a Tf error for a file it cannot read
        stage = None
    if stage is None:
        p.error(f"{src}: not a USD file usd-core can open")
    t0, t1 = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    fig, ax = plt.subplots(figsize=(7, 7))
    cmap = plt.get_cmap("viridis")
    for k, t in enumerate(np.linspace(t0, t1, 6)):
        for c, d in plates_at(stage, t):
            half = 0.5 * 0.05 * d  # plates are drawn 5 cm long, along their length axis
            ax.plot([c[0] - half[0], c[0] + half[0]], [c[1] - half[1], c[1] + half[1]], color=cmap(k / 5), lw=1)
    for prim in stage.Traverse():
        if prim.IsA(UsdLux.SphereLight):
            p = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t0).ExtractTranslation()
            ax.plot(p[0], p[1], "*", color="orange", ms=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{src}: top view at 6 time codes (dark = early), lights as stars")
    fig.tight_layout()
    fig.savefig(dst, dpi=100)


if __name__ == "__main__":
    main()
