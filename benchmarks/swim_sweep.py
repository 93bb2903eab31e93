"""Forward speed and tail/head amplitude ratio against drive frequency and phase lag.

    python benchmarks/swim_sweep.py [--drive sine|square] [--seconds 6] [--device cpu]

All (frequency, phase lag) combinations run as one batch, one fish each; the figures are
taken over the second half of the run (:func:`warpfish.kinematics.analyze`, the definitions
of ``warpfish simulate`` and ``warpfish analyze``).
"""

from __future__ import annotations

import argparse
import datetime

import numpy as np

import warpfish
from warpfish.warp_init import init_warp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="fukumoto2009.toml")
    p.add_argument("--drive", default="sine", choices=("sine", "square"))
    p.add_argument("--amplitude", type=float, default=None)
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--frequencies", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0])
    p.add_argument("--lags", type=float, nargs="+", default=[-0.5, 0.0, 0.5, 1.0, 1.5, 2.0])
    args = p.parse_args()
    init_warp()
    scene = warpfish.load_scene(args.scene)
    f, lag = np.meshgrid(args.frequencies, args.lags, indexing="ij")
    model = warpfish.build_model(scene, args.device)
    traj = warpfish.simulate(
        model, scene, args.seconds, fish_count=f.size, waveform=args.drive, frequency=f.ravel(), phase_lag=lag.ravel(),
        amplitude=args.amplitude, fps=50.0,
    )  # fmt: skip
    s = warpfish.summarize(traj)
    amp = scene.drive.amplitude if args.amplitude is None else args.amplitude
    print(
        f"{datetime.date.today().isoformat()}, device {args.device}, {args.drive} drive, alpha {amp}, "
        f"{args.seconds:g} s (figures over the last half); body length {model.body_length * 1000:.1f} mm"
    )
    for title, values, fmt in (
        ("mean forward speed (body lengths/s)", s.speed_bl, "{:+.3f}"),
        ("tail/head amplitude ratio", s.amplitude_ratio, "{:.2f}"),
        ("tail-tip amplitude, peak-to-peak (body lengths)", s.tail_amplitude / model.body_length, "{:.3f}"),
    ):
        v = values.reshape(f.shape)
        print(f"\n{title}")
        print("| f (Hz) \\ phase lag (rad) | " + " | ".join(f"{x:g}" for x in args.lags) + " |")
        print("| ---: |" + " ---: |" * len(args.lags))
        for i, fr in enumerate(args.frequencies):
            print(f"| {fr:g} | " + " | ".join(fmt.format(x) for x in v[i]) + " |")
    print(f"\nlargest joint separation: {s.joint_error.max() * 1000:.4f} mm")


if __name__ == "__main__":
    main()
