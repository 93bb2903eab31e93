"""The ``warpfish`` command line: ``warpfish simulate SCENE --out DIR``, ``warpfish evolve SCENE --out DIR``.

Every value is checked before the work starts: a flag that sets a scene key (``--amplitude``
sets ``[drive] amplitude``, ``--population`` ``[evolution] population``, ...) goes through the
scene's own check, the memory the work needs is estimated (work that cannot fit is refused),
and the output places (``--out``, ``--usd``) are tried for writing. A refusal is one line,
``warpfish: ...``, on stderr, naming the flag or the key, with exit status 2; a simulation that
becomes unstable (non-finite) exits with 1 and writes no result; Ctrl-C stops with 130, SIGTERM
with 143 and SIGHUP with 129, each with one line saying what was saved (for evolve, the
checkpoint and the command that resumes it). ``--debug`` (or ``WARPFISH_DEBUG=1``) also prints
the traceback, and Warp's own start-up and module-load lines.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import traceback
from pathlib import Path

from .warp_init import DEVICE_HELP, default_device

__all__ = ["EXIT_ERROR", "EXIT_INTERRUPTED", "EXIT_UNSTABLE", "build_parser", "main", "resolve_device"]

EXIT_UNSTABLE = 1
EXIT_ERROR = 2
EXIT_INTERRUPTED = 130
USD_SUFFIXES = (".usd", ".usda", ".usdc")


class Interrupted(Exception):
    """Ctrl-C (or a :class:`Terminated` signal), with a sentence saying what was saved."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (what batch schedulers send) or SIGHUP (the terminal closed), raised in the main
    thread as Ctrl-C's KeyboardInterrupt is, so that a command stops the way Ctrl-C stops it:
    its ``finally`` blocks run, what it made is tidied, and one line says what was saved."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
_received: list[int] = []  # the stop signals this process received (main's exit status says the first)


def _on_stop_signal(signum, frame) -> None:
    if _received:  # stopping already: a second signal must not break the tidying up
        return
    _received.append(signum)
    raise Terminated(signum)


def _install_signal_handlers() -> dict:
    """SIGTERM and SIGHUP raise :class:`Terminated` (where they are at their default, not
    ignored as under nohup); returns the handlers they replaced."""
    saved = {}
    for sig in STOP_SIGNALS:
        try:
            if signal.getsignal(sig) is signal.SIG_DFL:
                saved[sig] = signal.signal(sig, _on_stop_signal)
        except ValueError:  # not the main thread: leave the signals alone
            pass
    return saved


def plain_text(doc: str) -> str:
    """A docstring as ``--help`` prints it: reST's ``literal`` and :role:`target` markup
    dropped (``--amplitude`` -> --amplitude; a literal with a space in quotes)."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", doc)
    return re.sub(r"``([^`]+)``", lambda m: f'"{m[1]}"' if " " in m[1] else m[1], text)


class _Parser(argparse.ArgumentParser):
    """Argument errors as one ``warpfish: ...`` line (argparse prints the usage and exits)."""

    def error(self, message: str):
        from .errors import UsageError

        command = self.prog.removeprefix("warpfish").strip()
        raise UsageError(f"{command + ': ' if command else ''}{message} (see {self.prog} --help)")


def resolve_device(name: str | None) -> str:
    """The Warp device ``--device name`` asks for (None: :func:`default_device`), refused with
    a :class:`~warpfish.errors.UsageError` if this machine has no such device."""
    import warp as wp

    from .errors import UsageError

    if name is None:
        return default_device()
    gpus = wp.get_cuda_device_count()
    known = ["cpu"] + (["cuda"] + [f"cuda:{i}" for i in range(gpus)] if gpus else [])
    if name in known:
        return name
    if name.startswith("cuda"):
        seen = "Warp sees no GPU on this machine" if not gpus else f"Warp sees {gpus} GPU(s): cuda:0..cuda:{gpus - 1}"
        raise UsageError(f"--device {name}: no such CUDA device ({seen}); use --device cpu")
    raise UsageError(f"--device {name!r}: not a Warp device (this machine has: {', '.join(known)})")


def _drive_scene(args: argparse.Namespace):
    """The scene with the simulate command's drive flags applied, each checked as its key."""
    from .scene import load_scene

    scene = load_scene(args.scene)
    for flag, key, value in (
        ("--drive", "waveform", args.drive),
        ("--frequency", "frequency", args.frequency),
        ("--amplitude", "amplitude", args.amplitude),
        ("--phase-lag", "phase_lag", args.phase_lag),
    ):
        if value is not None:
            scene = scene.override(flag, "drive", key, value)
    return scene


def _unstable_fish(traj) -> tuple[list[int], float] | None:
    """(fish whose state became non-finite, the first time it happened) or None."""
    import numpy as np

    ok = np.isfinite(traj.plate_pos).all(axis=(2, 3)) & np.isfinite(traj.plate_quat).all(axis=(2, 3))
    if ok.all():
        return None
    bad = np.flatnonzero(~ok.all(axis=0))
    first = int(np.flatnonzero(~ok.all(axis=1))[0])
    return [int(f) for f in bad], float(traj.time[first])


def _simulate(args: argparse.Namespace) -> int:
    import warp as wp

    from .errors import UnstableError, UsageError
    from .fish import build_model
    from .kinematics import summarize
    from .outputs import CreatedDirs, check_dir, check_file, remove_stale_temp_files
    from .plots import plot_midline
    from .progress import SimulationProgress, note
    from .scene import MAX_POSITION
    from .simulate import Recording, simulate
    from .tank import uses_tanks

    scene = _drive_scene(args)
    tanked = uses_tanks(scene)
    if args.fish is None:
        args.fish = scene.tank.tanks * scene.tank.fish if tanked else 1
    if args.fish < 1:
        raise UsageError(f"--fish {args.fish}: must be >= 1")
    if tanked and args.fish % scene.tank.fish:
        raise UsageError(f"--fish {args.fish}: tanks of [tank] fish = {scene.tank.fish} take a multiple of "
                         f"{scene.tank.fish}")  # fmt: skip
    plan = Recording.plan(args.seconds, scene.solver.dt, args.fps, prefix="--")
    far = math.hypot(*scene.fish.position) + (args.fish - 1) * scene.fish.spacing
    if not tanked and far > MAX_POSITION:
        raise UsageError(f"--fish {args.fish}: the last fish would start {far:.3g} m from the origin ([fish] spacing "
                         f"{scene.fish.spacing:g} m), beyond {MAX_POSITION:g} m, as far as warpfish keeps positions "
                         f"exact")  # fmt: skip
    device = resolve_device(args.device)
    n_plates, n_muscles = 2 * len(scene.body.plate_widths), 2 * len(scene.muscles.pair_plates)
    plan.check_memory(args.fish, n_plates, n_muscles, prefix="--", device=device)
    out = check_dir(args.out, "--out")
    usd = check_file(args.usd, "--usd", USD_SUFFIXES) if args.usd else None
    still = _still_drive(scene, args)
    if still:
        note(f"warpfish: note: {still}")
    written: list[Path] = []
    progress = None
    try:
        with CreatedDirs() as made:
            for folder in [out] + ([usd.parent] if usd else []):
                made.make(folder)
                remove_stale_temp_files(folder)
            model = build_model(scene, device)
            progress = None if args.quiet else SimulationProgress(args.fish)
            try:
                traj = simulate(model, scene, args.seconds, fish_count=args.fish, fps=args.fps, progress=progress)
            finally:
                if progress is not None:
                    progress.close()
            wp.synchronize()
            bad = _unstable_fish(traj)
            if bad is not None:
                fish, t = bad
                names = ", ".join(map(str, fish[:8])) + (f" and {len(fish) - 8} more" if len(fish) > 8 else "")
                raise UnstableError(
                    f"fish {names} became unstable (non-finite) at t = {t:.4g} s; nothing written "
                    f"([solver] dt {scene.solver.dt:g} s, iterations {scene.solver.iterations})"
                )
            traj.save(out / "trajectory.npz")
            written.append(out / "trajectory.npz")
            summary = summarize(traj)
            plot_midline(traj, summary, out / "midline.png", scene.drive.frequency)
            written.append(out / "midline.png")
            if usd:
                from .usd import export_usd

                info = export_usd(traj, usd, layout=args.layout, physics=args.physics)
                written.append(info.path)
                tanks = _tanks_drawn(info)
                print(f"wrote {info.path} ({info.layout} layout, {info.frames} frames, {info.fish} fish{tanks})")
    except KeyboardInterrupt:
        raise Interrupted(f"wrote {', '.join(map(str, written))}" if written else "nothing was written") from None
    f = 0
    ratio = summary.amplitude_ratio[f]
    why = ""  # a ratio of two swings of rounding noise is no measurement: "-", and why
    if summary.still[f]:
        why = ": the fish does not beat"
    elif not math.isfinite(ratio):
        why = ": the head does not swing"
    print(
        f"tail/head amplitude ratio {f'{ratio:.2f}' if math.isfinite(ratio) else '-'} "
        f"(tail {summary.tail_amplitude[f] * 1000:.1f} mm, head {summary.head_amplitude[f] * 1000:.1f} mm{why}), "
        f"mean forward speed {summary.speed_bl[f]:.3f} body lengths/s ({summary.speed[f] * 1000:.1f} mm/s), "
        f"constraint error {summary.joint_error.max() * 1000:.4f} mm "
        f"[{args.fish} fish, {args.seconds:g} s, {device}; wrote {out}/trajectory.npz, {out}/midline.png]"
    )
    if traj.tank is not None:
        from .group import summary_line

        print(summary_line(traj))
    return 0


def _tanks_drawn(info) -> str:
    """ ", in N tanks" of an export that drew tanks (their walls and obstacles), else ""."""
    return f" in {info.tanks} tank{'s' if info.tanks != 1 else ''}" if info.tanks else ""


def _still_drive(scene, args: argparse.Namespace) -> str | None:
    """Why the drive of ``simulate`` cannot move the fish (None if it can): an amplitude of 0
    keeps every rest length at its natural length; muscles of stiffness 0 pull with no force."""
    if scene.drive.amplitude == 0:
        by = " (--amplitude 0)" if args.amplitude is not None else ""
        return (f"[drive] amplitude = 0{by}: the muscles keep their natural lengths, so the fish will not swim "
                f"(a passive run: its figures are those of a still fish)")  # fmt: skip
    if scene.muscles.stiffness == 0:
        return (
            "[muscles] stiffness = 0: the muscles pull with no force, so the drive cannot move the fish "
            "(a passive run: its figures are those of a still fish)"
        )
    return None


def _resume_command(args: argparse.Namespace, total: int) -> str:
    """The command that resumes the run ``args`` started: its scene and --out, the flags that
    fix what the run is (--population, --seed, --device), and the generations to reach."""
    given = [k for k in ("population", "seed", "device") if getattr(args, k) is not None]
    flags = "".join(f" --{k} {getattr(args, k)}" for k in given)
    return f"warpfish evolve {args.scene} --out {args.out}{flags} --resume --generations {total}"


def _saved_evolution(out: Path, args: argparse.Namespace) -> str:
    """What the run in ``out`` has saved: its checkpoint's generation and the command that
    resumes it (or that nothing was)."""
    from .checkpoint import CheckpointError, load_checkpoint

    ckpt = out / "checkpoint.npz"
    try:
        ck = load_checkpoint(ckpt)
    except CheckpointError:
        return "no generation had finished: nothing was saved"
    total = ck["scene"]["evolution"]["generations"]
    resume = _resume_command(args, total)
    return f"the checkpoint {ckpt} holds generation {ck['generation']} of {total}; continue with: {resume}"


def _evolve(args: argparse.Namespace) -> int:
    from .evolve import evolve
    from .outputs import OutputError, check_dir, check_file
    from .scene import load_scene

    scene = load_scene(args.scene)
    device = resolve_device(args.device)
    out = check_dir(args.out, "--out")
    usd = check_file(args.usd, "--usd", USD_SUFFIXES) if args.usd else None
    try:
        res = evolve(
            scene,
            out,
            device=device,
            generations=args.generations,
            population=args.population,
            seed=args.seed,
            workers=args.workers,
            ray=args.ray,
            resume=args.resume,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        raise Interrupted(_saved_evolution(out, args)) from None
    except (OutputError, OSError) as exc:  # a write that failed mid-run: say what the checkpoint still holds
        if (out / "checkpoint.npz").exists():
            raise OutputError(f"{_one_line(exc, False)}; {_saved_evolution(out, args)}") from exc
        raise
    last = res.log[-1] if res.log else {}
    if res.survival is not None:
        states = ", ".join(f"{v} {k}" for k, v in sorted(res.states.items()))
        print(
            f"champion fitness (survival) {res.best_fitness:.3f} on the validation tanks after {len(res.log)} "
            f"generations (last generation: best {last.get('best', float('nan')):.3f}, mean "
            f"{last.get('mean', float('nan')):.3f}); in the {scene.light.held_out} held-out tanks: survival "
            f"{res.survival:.3f}, the school ends {states}; {res.success_rate * 100:.0f}% milling or polarised with "
            f"its fish 0.5-2 body lengths apart [{device}; wrote {res.out}/log.csv, checkpoint.npz, best.npz, "
            f"fitness.png, champion.png, champion.gif]"
        )
    else:
        _print_light_result(res, scene, last, device)
    if usd:
        try:
            _export_run(res.out, usd, device, args.layout, None, None, args.physics)
        except KeyboardInterrupt:
            raise Interrupted(f"the run in {res.out} is complete; {usd} was not written") from None
    return 0


def _print_light_result(res, scene, last: dict, device: str) -> None:
    print(
        f"champion fitness {res.best_fitness:.3f} on the validation lights after {len(res.log)} generations "
        f"(last generation: best {last.get('best', float('nan')):.3f}, mean {last.get('mean', float('nan')):.3f}); "
        f"champion reached {res.success_rate * 100:.0f}% of the held-out lights within one body length "
        f"and arrived at {res.arrival * 100:.0f}% (within a quarter), closest approach {res.closest:.2f} body lengths "
        f"(median)"
        + (f", following them at {res.follow:.2f} body lengths (median)" if scene.light.speed > 0 else "")
        + f" [{device}; wrote {res.out}/log.csv, checkpoint.npz, best.npz, fitness.png, champion.png, champion.gif]"
    )


def _export_run(run_dir: Path, usd: Path, device: str, layout: str, fps: float | None, fish: str | None,
                physics: bool) -> None:  # fmt: skip
    from .budget import export_need, replay_need
    from .evolve import check_run_directory, load_champion, replay_champion
    from .outputs import CreatedDirs, remove_stale_temp_files
    from .selection import parse_fish_selection
    from .usd import export_usd

    check_run_directory(run_dir)
    champion = load_champion(run_dir)
    scene = champion[0]
    if scene.predator.enabled:
        _export_school(run_dir, champion, usd, device, layout, fps, fish, physics)
        return
    sel = parse_fish_selection(fish, scene.light.held_out)
    rate = scene.brain.control_rate  # a replay records every control step
    _check_export_rate(fps, rate, f"the replay of {run_dir}'s champion")
    steps = int(round(scene.evolution.episode_seconds * rate)) + 1
    replay_need(scene, 1, f"the champion of {run_dir}", device=device).check()
    frames = steps if fps is None else int(steps * fps / rate) + 1
    export_need(frames, len(sel), 2 * len(scene.body.plate_widths), f"{run_dir}'s champion", rate).check()
    with CreatedDirs() as made:
        made.make(usd.parent)
        remove_stale_temp_files(usd.parent)
        traj, lights = replay_champion(run_dir, device, champion)
        info = export_usd(traj, usd, fps=fps, layout=layout, fish=sel, lights=lights[..., sel, :], physics=physics)
    print(f"wrote {info.path}: the champion of {run_dir} swimming to {info.fish} held-out lights "
          f"({info.layout} layout, {info.frames} frames)")  # fmt: skip


def _export_school(run_dir: Path, champion, usd: Path, device: str, layout: str, fps: float | None, fish: str | None,
                   physics: bool) -> None:  # fmt: skip
    """The champion of a school run in its held-out tanks (every tank on the USD grid; the
    predators are not drawn), one frame every other control step."""
    from .budget import export_need, replay_need
    from .errors import UsageError
    from .outputs import CreatedDirs, remove_stale_temp_files
    from .school import evaluate_school
    from .usd import export_usd

    scene, genome, where = champion
    if fish is not None:
        raise UsageError(f"--fish {fish}: a school's export holds every held-out tank (select none)")
    every = 2
    rate = scene.brain.control_rate / every
    _check_export_rate(fps, rate, f"the replay of {run_dir}'s champion")
    replay_need(scene, 1, f"the champion of {run_dir}", device=device).check()
    frames = int(round(scene.evolution.episode_seconds * rate)) + 1
    frames = frames if fps is None else int(frames * fps / rate) + 1
    fish_count = scene.light.held_out * scene.tank.fish
    export_need(frames, fish_count, 2 * len(scene.body.plate_widths), f"{run_dir}'s champion", rate).check()
    with CreatedDirs() as made:
        made.make(usd.parent)
        remove_stale_temp_files(usd.parent)
        school = evaluate_school(scene, genome, device, record=True, where=where, every=every)
        info = export_usd(school.trajectory(0), usd, fps=fps, layout=layout, physics=physics)
    print(f"wrote {info.path}: the champion of {run_dir} in {school.trials.tanks.tanks} held-out tanks of "
          f"{school.fish} fish ({info.layout} layout, {info.frames} frames)")  # fmt: skip


def _check_export_rate(fps: float | None, rate: float, source: str) -> None:
    """``--fps`` no faster than the ``rate`` (frames/s) of the frames there are: an export
    repeats no frame (a faster rate would only multiply the file)."""
    from .errors import UsageError

    if fps is not None and fps > rate * (1 + 1e-6):
        raise UsageError(f"--fps {fps!r}: faster than the {rate:g} frames/s of {source}; an export repeats no "
                         f"frame, so at most {rate:g}")  # fmt: skip


def _export(args: argparse.Namespace) -> int:
    from .budget import export_need
    from .errors import check_positive
    from .outputs import CreatedDirs, check_file, remove_stale_temp_files
    from .selection import parse_fish_selection
    from .usd import ExportError, export_usd, frame_rate

    src = Path(args.source)
    usd = check_file(args.usd, "--usd", USD_SUFFIXES)
    fps = None if args.fps is None else check_positive("--fps", args.fps)
    try:
        if src.is_dir():
            _export_run(src, usd, resolve_device(args.device), args.layout, fps, args.fish, args.physics)
            return 0
        traj = _read_trajectory(src, ExportError)
        sel = parse_fish_selection(args.fish, traj.fish_count)
        rate = frame_rate(traj.time)
        if len(traj.time) > 1:
            _check_export_rate(fps, rate, str(src))
        span = float(traj.time[-1] - traj.time[0])
        frames = len(traj.time) if fps is None else int(span * fps) + 1
        export_need(frames, len(sel), traj.fish.plate_count, str(src), rate).check()
        with CreatedDirs() as made:
            made.make(usd.parent)
            remove_stale_temp_files(usd.parent)
            info = export_usd(traj, usd, fps=fps, layout=args.layout, fish=sel, physics=args.physics)
    except KeyboardInterrupt:
        raise Interrupted(f"nothing was written ({usd} not begun or its temporary file removed)") from None
    print(f"wrote {info.path} ({info.layout} layout, {info.frames} frames, {info.fish} fish{_tanks_drawn(info)})")
    return 0


def _read_trajectory(src: Path, error: type[Exception]):
    """``Trajectory.load(src)``; a file that is no trajectory, an older one, an unreadable
    one, one whose values are no trajectory's (:class:`~warpfish.trajectory.TrajectoryError`)
    or one too large to read raises ``error`` (the command's one-line error) naming it."""
    import zipfile

    from .budget import check_npz
    from .trajectory import Trajectory, TrajectoryError

    if not src.exists():
        raise error(f"{src}: not a readable trajectory (no such file)")
    if src.is_dir():
        raise error(f"{src}: is a directory, not a trajectory file")
    if not src.is_file():  # a device or a pipe: reading it might never end
        raise error(f"{src}: not a readable trajectory (not a regular file)")
    check_npz(src, error)
    try:
        return Trajectory.load(src)
    except TrajectoryError as exc:
        raise error(str(exc)) from exc
    except (OSError, ValueError, TypeError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise error(f"{src}: not a readable trajectory ({type(exc).__name__}: {exc})") from exc


def _analyze(args: argparse.Namespace) -> int:
    import json

    from .errors import UsageError, check_positive
    from .group import group_metrics, report_lines, summary_line
    from .kinematics import UNDEFINED, AnalysisError, analyze
    from .outputs import CreatedDirs, atomic_write_text, check_dir, remove_stale_temp_files
    from .plots import plot_envelope, plot_group

    src = Path(args.trajectory)
    window = None if args.window is None else check_positive("--window", args.window)
    out = check_dir(args.out if args.out else src.parent, "--out")
    traj = _read_trajectory(src, AnalysisError)
    if not 0 <= args.plot_fish < traj.fish_count:
        raise UsageError(f"--plot-fish {args.plot_fish}: {src} holds fish 0..{traj.fish_count - 1}")
    try:
        kin = analyze(traj, window)
    except ValueError as exc:
        if window is not None and str(exc).startswith("window"):
            raise UsageError(f"--window {args.window!r}: {exc}") from exc
        raise AnalysisError(f"{src}: {exc}") from exc
    print(f"{src}: {traj.fish_count} fish, window {kin.window[0]:.2f}-{kin.window[1]:.2f} s, "
          f"body length {traj.body_length * 1000:.0f} mm")  # fmt: skip
    print("| fish | U (BL/s) | f (Hz) | A tail p-p (BL) | St | stride (BL) | muscle work (J) | CoT (J/(kg m)) |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    cols = (("speed_bl", ".3f"), ("frequency", ".2f"), ("amplitude_bl", ".3f"), ("strouhal", ".2f"),
            ("stride_bl", ".3f"), ("muscle_work", ".4f"), ("cost_of_transport", ".2f"))  # fmt: skip
    cells = [[kin.table_cell(name, i, spec) for name, spec in cols] for i in range(traj.fish_count)]
    for i, row in enumerate(cells):
        print(f"| {i} | " + " | ".join(row) + " |")
    if any("-" in row for row in cells):
        print(UNDEFINED)
    group = None
    if traj.tank is not None and traj.tank.fish < 2:
        print(f"group metrics: none ({traj.tank.tanks} tanks of one fish each)")
    elif traj.tank is not None:
        group = group_metrics(traj)
        print(f"group metrics (warpfish.group): {summary_line(traj, group)}")
        for line in report_lines(group):
            print(line)
    try:
        with CreatedDirs() as made:
            made.make(out)
            remove_stale_temp_files(out)
            plot_envelope(traj, kin, out / "envelope.png", fish=args.plot_fish)
            if group is not None:
                plot_group(group, out / "group.png")
            doc = {"source": str(src), "window": list(kin.window), "fish": kin.json_rows()}
            atomic_write_text(out / "kinematics.json", json.dumps(doc, indent=1, allow_nan=False))
    except KeyboardInterrupt:
        raise Interrupted(f"{out}/kinematics.json was not written") from None
    also = "" if group is None else f", {out}/group.png"
    print(f"wrote {out}/envelope.png (fish {args.plot_fish}){also}, {out}/kinematics.json")
    return 0


def _movie(args: argparse.Namespace) -> int:
    from .budget import replay_need
    from .errors import UsageError
    from .evolve import champion_held_out, check_run_directory, load_champion
    from .movie import write_movie
    from .outputs import check_file

    run = check_run_directory(args.run)
    if not (math.isfinite(args.fps) and args.fps > 0):
        raise UsageError(f"--fps: must be a finite number > 0, got {args.fps}")
    out = check_file(args.out if args.out else run / "champion.gif", "--out", (".gif", ".mp4"))
    device = resolve_device(args.device)
    champion = load_champion(run)
    rate = champion[0].brain.control_rate
    if args.fps > rate * (1 + 1e-6):
        raise UsageError(f"--fps {args.fps!r}: faster than the {rate:g} frames/s of the champion's replay (one frame "
                         f"a control step); a movie repeats no frame, so at most {rate:g}")  # fmt: skip
    replay_need(champion[0], 1, f"the champion of {run}", device=device).check()
    if champion[0].predator.enabled:
        from .movie import write_school_movie
        from .school import evaluate_school

        every = max(1, int(round(rate / args.fps)))  # a frame recorded for each of the movie's
        school = evaluate_school(champion[0], champion[1], device, record=True, where=champion[2], every=every)
        out = write_school_movie(school, out, fps=args.fps)
        print(f"wrote {out}: the champion of {run} in held-out tank 0 of {school.trials.tanks.tanks}")
        return 0
    _, held = champion_held_out(run, device, champion)
    out = write_movie(held, out, fps=args.fps)
    print(f"wrote {out}: the champion of {run} swimming to {held.lights.shape[0]} held-out lights, "
          f"{int(held.reached[0].sum())} reached")  # fmt: skip
    return 0


def _schema(args: argparse.Namespace) -> int:
    from .scene import schema_markdown

    print(schema_markdown())
    return 0


def _usd_arguments(p: argparse.ArgumentParser, usd_help: str) -> None:
    p.add_argument("--usd", default=None, help=usd_help)
    p.add_argument("--layout", choices=("auto", "prims", "instancer"), default="auto", help="USD layout")
    p.add_argument("--physics", action="store_true", help="also write the UsdPhysics layer beside --usd")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="on an error, also print the traceback (or WARPFISH_DEBUG=1); show Warp's own log")  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="warpfish", description=plain_text(__doc__), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="on an error, also print the traceback")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("simulate", help="the paper's open-loop experiment: drive the muscles, record the swim")
    s.add_argument("scene", help="scene TOML file (a bare name is looked up among the installed scenes)")
    s.add_argument("--out", required=True, help="output directory (trajectory.npz, midline.png)")
    s.add_argument("--seconds", type=float, default=4.0, help="simulated time (s), default 4")
    s.add_argument("--frequency", type=float, default=None, help="drive frequency (Hz); sets [drive] frequency")
    s.add_argument("--phase-lag", type=float, default=None,
                   help="phase lag between pairs (rad), 0 = synchronous; sets [drive] phase_lag")  # fmt: skip
    s.add_argument("--amplitude", type=float, default=None,
                   help="alpha, fraction of the natural length, in [0, 1); sets [drive] amplitude")  # fmt: skip
    s.add_argument("--drive", choices=("square", "sine"), default=None, help="drive waveform; sets [drive] waveform")
    s.add_argument("--fish", type=int, default=None,
                   help="fish simulated together (same drive); default 1, or [tank] tanks x fish")  # fmt: skip
    s.add_argument("--fps", type=float, default=100.0,
                   help="recorded frames per second (at most 1 / [solver] dt), default 100")  # fmt: skip
    s.add_argument("--device", default=None, help=DEVICE_HELP)
    s.add_argument("--quiet", action="store_true", help="no progress line")
    _usd_arguments(s, "also write the trajectory to this USD file (.usdc/.usda)")
    _common(s)
    s.set_defaults(func=_simulate)

    e = sub.add_parser("evolve", help="evolve brains that swim to the light (CMA-ES, GA or ES over network genomes)")
    e.add_argument("scene", help="scene TOML file, e.g. scenes/light_seek.toml (or a run's scene.json)")
    e.add_argument("--out", required=True, help="run directory (log.csv, checkpoint.npz, best.npz, *.png)")
    e.add_argument("--generations", type=int, default=None, help="sets [evolution] generations")
    e.add_argument("--population", type=int, default=None, help="sets [evolution] population")
    e.add_argument("--seed", type=int, default=None, help="sets [evolution] seed")
    e.add_argument("--workers", type=int, default=None,
                   help="evaluation workers; sets [evolution] workers (0: one per GPU on CUDA, one per core on the "
                        "CPU, the default)")  # fmt: skip
    e.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="evaluate on Ray actors: auto (a running cluster, else a local one) or a cluster address; "
                        "pip install 'warpfish[ray]'")  # fmt: skip
    e.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    e.add_argument("--device", default=None, help=DEVICE_HELP)
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    _usd_arguments(e, "at the end, export the champion's replay to this USD file")
    _common(e)
    e.set_defaults(func=_evolve)

    x = sub.add_parser("export", help="write a trajectory.npz, or a run's champion replay, to USD")
    x.add_argument("source", help="trajectory.npz, or an evolve run directory (its champion is replayed)")
    x.add_argument("--usd", required=True, help="output file (.usdc binary, .usda text, .usd)")
    x.add_argument("--fps", type=float, default=None, help="export frame rate (default: the trajectory's)")
    x.add_argument("--layout", choices=("auto", "prims", "instancer"), default="auto",
                   help="auto (prims up to 16 fish, else instancer), prims, instancer")  # fmt: skip
    x.add_argument("--fish", default=None, help="fish to export, e.g. 0,2,5-9 (default all)")
    x.add_argument("--physics", action="store_true", help="also write the UsdPhysics layer <name>.physics.usda")
    x.add_argument("--device", default=None, help="Warp device for a champion replay")
    _common(x)
    x.set_defaults(func=_export)

    a = sub.add_parser("analyze", help="swimming kinematics of a trajectory: speed, tail beat, Strouhal, stride, "
                       "CoT; with tanks also polarisation, milling, neighbour distance, collisions")  # fmt: skip
    a.add_argument("trajectory", help="trajectory.npz (from simulate, or export of a run)")
    a.add_argument("--window", type=float, default=None, help="analyse the last S seconds (default: half the run)")
    a.add_argument("--out", default=None, help="directory for envelope.png, kinematics.json and, with tanks, group.png "
                   "(default: beside it)")  # fmt: skip
    a.add_argument("--plot-fish", type=int, default=0, help="fish drawn in envelope.png")
    _common(a)
    a.set_defaults(func=_analyze)

    m = sub.add_parser("movie", help="an animated top view (GIF or MP4) of a run's champion swimming to the lights")
    m.add_argument("run", help="an evolve run directory (its best.npz is replayed)")
    m.add_argument("--out", default=None, help="the movie file, .gif or .mp4 (default: RUN/champion.gif)")
    m.add_argument("--fps", type=float, default=12.5, help="frames per second of simulated time (real-time playback)")
    m.add_argument("--device", default=None, help="for the replay: " + DEVICE_HELP)
    _common(m)
    m.set_defaults(func=_movie)

    from .render import add_arguments as render_arguments
    from .render import run_command as render_command

    r = sub.add_parser("render", help="render a run's champion or a USD file with Blender (bpy; Cycles on the CPU)")
    render_arguments(r)
    _common(r)
    r.set_defaults(func=render_command)

    c = sub.add_parser("schema", help="print every scene key, its unit and default (the table of docs/scene.md)")
    _common(c)
    c.set_defaults(func=_schema)
    return p


def _one_line(exc: BaseException, debug: bool) -> str:
    text = str(exc).strip() or type(exc).__name__
    first, _, rest = text.partition("\n")
    if rest and not debug:
        first += " (more with --debug)"
    return first


def _report(message: str) -> None:
    from . import progress

    progress.end_line()
    print(f"warpfish: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (see the module docstring)."""
    saved = _install_signal_handlers()
    _received.clear()
    try:
        return _main(argv)
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _main(argv: list[str] | None) -> int:
    from .brain import GenomeError
    from .checkpoint import CheckpointError
    from .errors import UnstableError, UsageError
    from .kinematics import AnalysisError
    from .lock import RunLockedError
    from .movie import MovieError
    from .outputs import OutputError
    from .scene import SceneError
    from .trajectory import TrajectoryError
    from .usd import ExportError
    from .warp_init import init_warp
    from .workers import WorkerError

    debug = os.environ.get("WARPFISH_DEBUG", "").strip() not in ("", "0")
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        _report(str(exc))
        return EXIT_ERROR
    debug = debug or getattr(args, "debug", False)
    refusals = (SceneError, CheckpointError, GenomeError, ExportError, AnalysisError, MovieError, WorkerError,
                UsageError, OutputError, RunLockedError, TrajectoryError)  # fmt: skip
    try:
        init_warp(quiet=not debug)
        return args.func(args)
    except (Interrupted, KeyboardInterrupt) as exc:
        if debug:
            traceback.print_exc()
        said = str(exc) if isinstance(exc, Interrupted) else "nothing was written"
        if _received:
            sig = signal.Signals(_received[0])
            _report(f"stopped by {sig.name}; {said}")
            return 128 + int(sig)
        _report(f"interrupted; {said}")
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 -- every failure becomes one line (the traceback with --debug)
        if debug:
            traceback.print_exc()
        if isinstance(exc, UnstableError):
            _report(f"unstable: {_one_line(exc, debug)}")
            return EXIT_UNSTABLE
        if isinstance(exc, refusals):
            _report(_one_line(exc, debug))
        elif isinstance(exc, OSError):
            where = f"{exc.filename}: " if exc.filename else ""
            _report(f"{where}{exc.strerror or exc}")
        elif isinstance(exc, MemoryError):
            _report("out of memory (ask for fewer fish, frames or genomes)")
        else:
            _report(f"unexpected error ({type(exc).__name__}: {_one_line(exc, debug)}); "
                    f"run again with --debug (or WARPFISH_DEBUG=1) for the traceback")  # fmt: skip
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
