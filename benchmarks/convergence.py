"""The dt each simulator needs for the swimming speed within 1 % of its own dt -> 0 limit: the
"equal accuracy" of the per-simulated-second speed ratios (issue 19).

    python benchmarks/convergence.py                 # warpfish and MuJoCo C, travelling wave
    python benchmarks/convergence.py --no-mujoco

The same fish and gait in both (the paper's scene with a travelling-wave drive: sine,
phase lag 1 rad, alpha 0.15, 2 Hz: it swims ~0.25 body lengths/s; the paper's synchronous
square drive barely moves, so its speed has no relative error to speak of). For each dt in
``--dts`` the mean forward speed over the last ``--window`` s of ``--seconds``, by the one
definition of :mod:`warpfish.kinematics` for both simulators (the slope of the line fitted to
the centre of mass at 50 frames/s, along the fish's heading; MuJoCo's plate poses go into a
trajectory of the same fish for it); the limit is the first-order Richardson extrapolation from the two finest dts
(warpfish converges at first order, ``tests/test_accuracy.py``; the script prints the observed
ratios of successive differences so that the order can be checked for MuJoCo too). The
largest dt within 1 % of the limit is the one each needs.

MuJoCo C: ``benchmarks/mujoco_fish.py``'s model (free root, hinges, tail weld, tendons, fluid
on), ``implicitfast`` (the integrator the CPU comparison uses) and ``Euler`` (the GPU one's);
its water is MuJoCo's ellipsoid model, not warpfish's flat-plate drag, so the two speeds differ:
only each one's convergence is compared.

Then warpfish's accuracy at the scene's settings (the figures the README and
docs/performance.md quote; ``tests/test_accuracy.py`` asserts them): the energy an undamped,
undriven free fish in air keeps over 1 s after release from a bent pose (two muscles
shortened), and the largest joint separation after every substep of 2 s of swimming.
"""

from __future__ import annotations

import argparse
import datetime

import numpy as np

import warpfish
from warpfish.analysis import joint_errors, mechanical_energy
from warpfish.kinematics import summarize
from warpfish.simulate import OpenLoopRun
from warpfish.solver import JointLoopSolver
from warpfish.trajectory import Trajectory
from warpfish.warp_init import init_warp

GAIT = {"waveform": "sine", "phase_lag": 1.0, "amplitude": 0.15}
DTS = [2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5]
FPS = 50.0
"""Frames per second recorded for the speed, in both simulators."""


def warpfish_speed(dt: float, seconds: float, window: float) -> float:
    scene = warpfish.load_scene("fukumoto2009.toml").replace("solver", dt=dt).replace("drive", **GAIT)
    model = warpfish.build_model(scene, "cpu")
    traj = warpfish.simulate(model, scene, seconds=seconds, fps=FPS)
    return float(summarize(traj, window=window).speed[0])


def mujoco_speed(dt: float, seconds: float, window: float, integrator: str) -> float:
    """MuJoCo's speed by warpfish's definition: its plates' poses recorded at warpfish's 50
    frames/s into a :class:`~warpfish.trajectory.Trajectory` of the same fish, then
    :func:`~warpfish.kinematics.summarize` over the same window (NaN if MuJoCo went non-finite)."""
    import mujoco
    import mujoco_fish  # benchmarks/mujoco_fish.py

    scene = warpfish.load_scene("fukumoto2009.toml").replace("drive", **GAIT)
    m = mujoco.MjModel.from_xml_string(mujoco_fish.mjcf_from_scene(scene, integrator, dt, True))
    d = mujoco.MjData(m)
    drv = mujoco_fish.Drive.from_scene(scene)
    model = warpfish.build_model(scene, "cpu")
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in model.plate_names]
    every = max(1, round(1.0 / (FPS * dt)))  # substeps per frame
    time, pos, quat = [], [], []
    for k in range(round(seconds / dt) + 1):
        if k % every == 0:  # a MuJoCo body's frame is its plate's (mujoco_fish.mjcf_from_scene)
            mujoco.mj_kinematics(m, d)  # the poses of the current qpos (mj_step leaves those before it)
            time.append(d.time)
            pos.append(d.xpos[ids].copy())
            quat.append(d.xquat[ids][:, [1, 2, 3, 0]])  # wxyz -> xyzw
        if k * dt >= seconds - 1e-12:
            break
        drv.write(m.tendon_lengthspring, d.time)
        mujoco.mj_step(m, d)
    if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(pos))):
        return float("nan")
    traj = Trajectory(np.asarray(time), np.asarray(pos)[:, None], np.asarray(quat)[:, None], model.description, dt)
    return float(summarize(traj, window=window).speed[0])


def report(name: str, speeds: dict[float, float]) -> None:
    dts = sorted(speeds, reverse=True)
    v = np.array([speeds[k] for k in dts])
    diffs = np.diff(v)
    limit = v[-1] + (v[-1] - v[-2]) * (dts[-1] / (dts[-2] - dts[-1]))  # first order
    print(f"\n{name}: limit (first-order Richardson from the two finest) {limit * 1e3:.4f} mm/s")
    print("| dt (ms) | speed (mm/s) | off the limit | ratio of successive differences |")
    print("| ---: | ---: | ---: | ---: |")
    for i, dt in enumerate(dts):
        ratio = f"{diffs[i - 1] / diffs[i]:.2f}" if 0 < i < len(diffs) and diffs[i] != 0 else "-"
        print(f"| {dt * 1e3:g} | {v[i] * 1e3:.4f} | {(v[i] - limit) / limit * 100:+.3f} % | {ratio} |")
    ok = [dt for dt in dts if np.isfinite(speeds[dt]) and abs(speeds[dt] - limit) <= 0.01 * abs(limit)]
    print(f"largest dt within 1 %: {max(ok) * 1e3:g} ms" if ok else "no dt within 1 %")


def energy_kept(dt: float, seconds: float = 1.0) -> tuple[float, float, float]:
    """(E(seconds) / E0, min, max over 20 samples) of the undamped fish released bent."""
    scene = warpfish.load_scene("fukumoto2009.toml").replace("water", enabled=False)
    scene = scene.replace("world", gravity=[0.0, 0.0, 0.0]).replace("joints", hinge_damping=0.0)
    scene = scene.replace("muscles", damping=0.0).replace("solver", dt=dt)
    model = warpfish.build_model(scene, "cpu")
    state, control = model.state(), model.control()
    rest = control.muscle_rest_length.numpy()
    rest[0, 0] *= 0.85
    rest[0, 2] *= 0.9
    control.muscle_rest_length.assign(rest)
    solver = JointLoopSolver.from_section(model, scene.solver)

    def energy() -> float:
        p = state.world_poses()
        v, w = state.plate_v.numpy().astype(np.float64), state.plate_w.numpy().astype(np.float64)
        return float(mechanical_energy(model, p[..., :3], p[..., 3:], v, w, rest)[0])

    e0, kept = energy(), []
    for _ in range(20):
        solver.simulate(state, state, control, dt, round(seconds / dt) // 20)
        kept.append(energy() / e0)
    return kept[-1], min(kept), max(kept)


def worst_joint_gap(drive: dict, seconds: float = 2.0) -> float:
    """Largest joint separation (m) after every substep of ``seconds`` of the paper's scene."""
    scene = warpfish.load_scene("fukumoto2009.toml")
    if drive:
        scene = scene.replace("drive", **drive)
    model = warpfish.build_model(scene, "cpu")
    run = OpenLoopRun(model, scene, use_graph=False)
    worst = 0.0
    for _ in range(round(seconds / run.dt)):
        run.advance(1)
        p = run.state.world_poses()
        worst = max(worst, float(joint_errors(model, p[..., :3], p[..., 3:]).max()))
    return worst


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dts", type=float, nargs="+", default=DTS, help="timesteps (s)")
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--window", type=float, default=2.0)
    p.add_argument("--no-mujoco", action="store_true")
    args = p.parse_args()
    init_warp()
    day = datetime.date.today().isoformat()
    print(f"{day}, CPU; gait {GAIT}, speed over the last {args.window:g} of {args.seconds:g} s")
    report("warpfish", {dt: warpfish_speed(dt, args.seconds, args.window) for dt in args.dts})
    print("\nwarpfish at the scene's settings:")
    for dt in (5e-4, 1e-3):
        last, lo, hi = energy_kept(dt)
        kept = f"{last * 100:.1f} % of its energy after 1 s ({lo * 100:.1f}-{hi * 100:.1f} %)"
        print(f"- undamped fish, dt {dt * 1e3:g} ms: {kept}")
    for name, drive in (("square (the paper's)", {}), ("sine, lag 1, alpha 0.15", GAIT)):
        gap = worst_joint_gap(drive) * 1e6
        print(f"- largest joint separation after every substep of 2 s, {name} drive: {gap:.2f} um")
    if not args.no_mujoco:
        for integrator in ("implicitfast", "Euler"):
            report(
                f"MuJoCo C ({integrator})",
                {dt: mujoco_speed(dt, args.seconds, args.window, integrator) for dt in args.dts},
            )


if __name__ == "__main__":
    main()
