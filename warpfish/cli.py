"""The ``warpfish`` command line: ``warpfish simulate SCENE --out DIR``, ``warpfish evolve SCENE --out DIR``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def default_device() -> str:
    """``cuda`` when Warp sees a GPU, else ``cpu``."""
    import warp as wp

    return "cuda" if wp.get_cuda_device_count() > 0 else "cpu"


def _simulate(args: argparse.Namespace) -> int:
    import warp as wp

    from .analysis import summarize
    from .fish import build_model
    from .plots import plot_midline
    from .scene import SceneError, load_scene
    from .simulate import simulate

    if args.fish < 1:
        raise SceneError(f"--fish must be >= 1, got {args.fish}")
    scene = load_scene(args.scene)
    device = args.device or default_device()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = build_model(scene, args.fish, device)
    d = scene["drive"]
    freq = d["frequency"] if args.frequency is None else args.frequency
    traj = simulate(
        model,
        scene,
        args.seconds,
        waveform=args.drive,
        frequency=freq,
        amplitude=args.amplitude,
        phase_lag=args.phase_lag,
        fps=args.fps,
    )
    wp.synchronize()
    traj.save(out / "trajectory.npz")
    summary = summarize(traj, model)
    plot_midline(traj, summary, out / "midline.png", freq)
    if args.usd:
        from .usd import export_usd

        info = export_usd(traj, args.usd, layout=args.layout, physics=args.physics)
        print(f"wrote {info.path} ({info.layout} layout, {info.frames} frames, {info.fish} fish)")
    f = 0
    print(
        f"tail/head amplitude ratio {summary.amplitude_ratio[f]:.2f} "
        f"(tail {summary.tail_amplitude[f] * 1000:.1f} mm, head {summary.head_amplitude[f] * 1000:.1f} mm), "
        f"mean forward speed {summary.speed_bl[f]:.3f} body lengths/s ({summary.speed[f] * 1000:.1f} mm/s), "
        f"constraint error {summary.joint_error.max() * 1000:.4f} mm "
        f"[{args.fish} fish, {args.seconds:g} s, {device}; wrote {out}/trajectory.npz, {out}/midline.png]"
    )
    return 0


def _evolve(args: argparse.Namespace) -> int:
    from .evolve import evolve
    from .scene import load_scene

    scene = load_scene(args.scene)
    device = args.device or default_device()
    res = evolve(
        scene,
        args.out,
        device=device,
        generations=args.generations,
        population=args.population,
        seed=args.seed,
        workers=args.workers,
        ray=args.ray,
        resume=args.resume,
        progress=not args.quiet,
    )
    last = res.log[-1] if res.log else {}
    print(
        f"champion fitness {res.best_fitness:.3f} on the validation lights after {len(res.log)} generations "
        f"(last generation: best {last.get('best', float('nan')):.3f}, mean {last.get('mean', float('nan')):.3f}); "
        f"champion reached {res.success_rate * 100:.0f}% of the held-out lights within one body length "
        f"[{device}; wrote {res.out}/log.csv, checkpoint.npz, best.npz, fitness.png, champion.png]"
    )
    if args.usd:
        _export_run(res.out, args.usd, device, args.layout, None, None, args.physics)
    return 0


def _export_run(run_dir, usd, device, layout, fps, fish, physics) -> None:
    from .evolve import replay_champion
    from .usd import export_usd, parse_fish_selection

    traj, lights = replay_champion(run_dir, device)
    sel = parse_fish_selection(fish, traj.fish_count)
    info = export_usd(traj, usd, fps=fps, layout=layout, fish=sel, lights=lights[sel], physics=physics)
    print(f"wrote {info.path}: the champion of {run_dir} swimming to {info.fish} held-out lights "
          f"({info.layout} layout, {info.frames} frames)")  # fmt: skip


def _export(args: argparse.Namespace) -> int:
    from .simulate import Trajectory
    from .usd import ExportError, export_usd, parse_fish_selection

    src = Path(args.source)
    device = args.device or default_device()
    if src.is_dir():
        if not (src / "best.npz").exists():
            raise ExportError(f"{src}: a run directory needs best.npz (the run has not finished)")
        _export_run(src, args.usd, device, args.layout, args.fps, args.fish, args.physics)
        return 0
    try:
        traj = Trajectory.load(src)
    except (OSError, ValueError) as exc:
        raise ExportError(f"{src}: not a readable trajectory ({exc})") from exc
    sel = parse_fish_selection(args.fish, traj.fish_count)
    info = export_usd(traj, args.usd, fps=args.fps, layout=args.layout, fish=sel, physics=args.physics)
    print(f"wrote {info.path} ({info.layout} layout, {info.frames} frames, {info.fish} fish)")
    return 0


def _analyze(args: argparse.Namespace) -> int:
    import json

    from .kinematics import analyze
    from .plots import plot_envelope
    from .simulate import Trajectory
    from .usd import ExportError

    src = Path(args.trajectory)
    try:
        traj = Trajectory.load(src)
    except (OSError, ValueError) as exc:
        raise ExportError(f"{src}: not a readable trajectory ({exc})") from exc
    try:
        kin = analyze(traj, args.window)
    except ValueError as exc:
        raise ExportError(f"{src}: {exc}") from exc
    rows = kin.rows()
    print(f"{src}: {traj.fish_count} fish, window {kin.window[0]:.2f}-{kin.window[1]:.2f} s, "
          f"body length {traj.body_length * 1000:.0f} mm")  # fmt: skip
    print("| fish | U (BL/s) | f (Hz) | A tail p-p (BL) | St | stride (BL) | muscle work (J) | CoT (J/(kg m)) |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for i, r in enumerate(rows):
        print(f"| {i} | {r['speed_bl']:.3f} | {r['frequency']:.2f} | {r['amplitude_bl']:.3f} | {r['strouhal']:.2f} "
              f"| {r['stride_bl']:.3f} | {r['muscle_work']:.4f} | {r['cost_of_transport']:.2f} |")  # fmt: skip
    out = Path(args.out) if args.out else src.parent
    out.mkdir(parents=True, exist_ok=True)
    plot_envelope(traj, kin, out / "envelope.png", fish=args.plot_fish)
    tmp = out / "kinematics.json.tmp"
    tmp.write_text(json.dumps({"source": str(src), "window": kin.window, "fish": rows}, indent=1))
    tmp.replace(out / "kinematics.json")
    print(f"wrote {out}/envelope.png (fish {args.plot_fish}), {out}/kinematics.json")
    return 0


def _schema(args: argparse.Namespace) -> int:
    from .scene import schema_markdown

    print(schema_markdown())
    return 0


def _usd_arguments(p: argparse.ArgumentParser, usd_help: str) -> None:
    p.add_argument("--usd", default=None, help=usd_help)
    p.add_argument("--layout", choices=("auto", "prims", "instancer"), default="auto", help="USD layout")
    p.add_argument("--physics", action="store_true", help="also write the UsdPhysics layer beside --usd")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="warpfish", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="the paper's open-loop experiment: drive the muscles, record the swim")
    s.add_argument("scene", help="scene TOML file (a bare name is looked up among the installed scenes)")
    s.add_argument("--out", required=True, help="output directory (trajectory.npz, midline.png)")
    s.add_argument("--seconds", type=float, default=4.0, help="simulated time (s), default 4")
    s.add_argument("--frequency", type=float, default=None, help="drive frequency (Hz), default [drive] frequency")
    s.add_argument("--phase-lag", type=float, default=None, help="phase lag between pairs (rad); 0 = synchronous")
    s.add_argument("--amplitude", type=float, default=None, help="alpha, fraction of the natural length")
    s.add_argument("--drive", choices=("square", "sine"), default=None, help="drive waveform")
    s.add_argument("--fish", type=int, default=1, help="number of fish simulated together (same drive)")
    s.add_argument("--fps", type=float, default=100.0, help="recorded frames per second")
    s.add_argument("--device", default=None, help="Warp device (cpu, cuda, cuda:0); default: cuda if present")
    _usd_arguments(s, "also write the trajectory to this USD file (.usdc/.usda)")
    s.set_defaults(func=_simulate)

    e = sub.add_parser("evolve", help="evolve brains that swim to the light (GA or ES over network genomes)")
    e.add_argument("scene", help="scene TOML file, e.g. scenes/light_seek.toml")
    e.add_argument("--out", required=True, help="run directory (log.csv, checkpoint.npz, best.npz, *.png)")
    e.add_argument("--generations", type=int, default=None, help="default [evolution] generations")
    e.add_argument("--population", type=int, default=None, help="default [evolution] population")
    e.add_argument("--seed", type=int, default=None, help="default [evolution] seed")
    e.add_argument("--workers", type=int, default=None,
                   help="evaluation workers (default: one per GPU on CUDA, one per core on the CPU)")  # fmt: skip
    e.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="evaluate on Ray actors: auto (a running cluster, else a local one) or a cluster address; "
                        "pip install 'warpfish[ray]'")  # fmt: skip
    e.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    e.add_argument("--device", default=None, help="Warp device; default: cuda if present")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    _usd_arguments(e, "at the end, export the champion's replay to this USD file")
    e.set_defaults(func=_evolve)

    x = sub.add_parser("export", help="write a trajectory.npz, or a run's champion replay, to USD")
    x.add_argument("source", help="trajectory.npz, or an evolve run directory (its champion is replayed)")
    x.add_argument("--usd", required=True, help="output file (.usdc binary, .usda text, .usd)")
    x.add_argument("--fps", type=float, default=None, help="export frame rate (default: the trajectory's)")
    x.add_argument("--layout", default="auto", help="auto (prims up to 16 fish, else instancer), prims, instancer")
    x.add_argument("--fish", default=None, help="fish to export, e.g. 0,2,5-9 (default all)")
    x.add_argument("--physics", action="store_true", help="also write the UsdPhysics layer <name>.physics.usda")
    x.add_argument("--device", default=None, help="Warp device for a champion replay")
    x.set_defaults(func=_export)

    a = sub.add_parser("analyze", help="swimming kinematics of a trajectory: speed, tail beat, Strouhal, stride, CoT")
    a.add_argument("trajectory", help="trajectory.npz (from simulate, or export of a run)")
    a.add_argument("--window", type=float, default=None, help="analyse the last S seconds (default: half the run)")
    a.add_argument("--out", default=None, help="directory for envelope.png and kinematics.json (default: beside it)")
    a.add_argument("--plot-fish", type=int, default=0, help="fish drawn in envelope.png")
    a.set_defaults(func=_analyze)

    from .render import add_arguments as render_arguments
    from .render import run_command as render_command

    r = sub.add_parser("render", help="render a run's champion or a USD file with Blender (bpy; Cycles on the CPU)")
    render_arguments(r)
    r.set_defaults(func=render_command)

    c = sub.add_parser("schema", help="print every scene key, its unit and default (the README's table)")
    c.set_defaults(func=_schema)
    return p


def main(argv: list[str] | None = None) -> int:
    from .brain import GenomeError
    from .checkpoint import CheckpointError
    from .scene import SceneError
    from .usd import ExportError
    from .workers import WorkerError

    args = build_parser().parse_args(argv)
    import warp as wp

    wp.config.quiet = True  # no per-module load messages on the command line
    try:
        return args.func(args)
    except (SceneError, CheckpointError, GenomeError, ExportError, WorkerError) as exc:
        print(f"warpfish: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
