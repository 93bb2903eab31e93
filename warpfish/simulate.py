"""Run the open-loop experiment and record a trajectory (:class:`~warpfish.trajectory.Trajectory`:
the file format, and the fish's description it carries, live in :mod:`warpfish.trajectory`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import warp as wp

from .budget import RECORDING_PEAK, Need, available_memory, simulate_fish_bytes
from .drive import OpenLoopDrive
from .errors import UsageError, check_positive
from .graphs import GraphCache
from .model import Model
from .scene import Scene
from .solver import JointLoopSolver
from .tank import uses_tanks
from .trajectory import Trajectory

__all__ = [
    "RECORDING_PEAK",
    "OpenLoopRun",
    "Recording",
    "Trajectory",
    "available_memory",
    "batch_size",
    "scene_tanks",
    "simulate",
]


class OpenLoopRun:
    """The open-loop experiment as a stepper: drive, solver and a double-buffered state.

    ``advance(n)`` runs ``n`` substeps (drive, solver step, clock) and leaves the result in
    ``self.state``; on CUDA the ``n``-substep block is captured once as a CUDA graph and
    replayed (``use_graph=False`` turns that off). The batch: ``fish_count`` fish (default 1)
    placed by the model (:meth:`warpfish.Model.state`), or those of ``state``. Drive parameters
    default to the scene's ``[drive]`` table; each may be a scalar or an array [fish_count].
    """

    def __init__(
        self,
        model: Model,
        scene: Scene,
        *,
        fish_count: int | None = None,
        waveform: str | None = None,
        frequency: float | np.ndarray | None = None,
        amplitude: float | np.ndarray | None = None,
        phase_lag: float | np.ndarray | None = None,
        dt: float | None = None,
        state=None,
        tanks=None,
        use_graph: bool | None = None,
    ):
        if dt is not None and float(dt) != scene.solver.dt:
            scene = scene.replace("solver", dt=float(dt))  # checked as [solver] dt would be
        d = scene.drive
        self.model = model
        self.dt = scene.solver.dt
        self.fish_count = batch_size(fish_count, state)
        self.drive = OpenLoopDrive(
            model,
            d.waveform if waveform is None else waveform,
            d.frequency if frequency is None else frequency,
            d.amplitude if amplitude is None else amplitude,
            d.phase_lag if phase_lag is None else phase_lag,
            self.dt,
            fish_count=self.fish_count,
        )
        self.solver = JointLoopSolver.from_section(model, scene.solver)
        self.state = model.state(self.fish_count) if state is None else state
        self.control = model.control(self.fish_count)
        self.tanks = tanks
        self.graphs = GraphCache(model.device, use_graph)

    def advance(self, n: int) -> None:
        """Run ``n`` substeps (asynchronous on CUDA)."""
        if n > 0:
            s = self.state
            self.graphs.run(n, lambda: self.solver.simulate(s, s, self.control, self.dt, n, self.drive, self.tanks))


def batch_size(fish_count: int | None, state=None) -> int:
    """The fish of a run: ``state``'s where one is given (``fish_count``, if given too, must
    agree), else ``fish_count`` (default 1); ``ValueError`` if it is not >= 1."""
    if state is not None:
        if fish_count is not None and int(fish_count) != state.fish_count:
            raise ValueError(f"fish_count {fish_count} but the state holds {state.fish_count} fish")
        return state.fish_count
    n = 1 if fish_count is None else int(fish_count)
    if n < 1:
        raise ValueError(f"fish_count must be >= 1, got {fish_count}")
    return n


@dataclass(frozen=True)
class Recording:
    """The frames ``simulate`` records: ``steps`` substeps, a frame every ``every`` of them
    (the nearest whole number to ``1 / (fps dt)``), ``frames`` in all (frame 0 included)."""

    steps: int
    every: int
    frames: int

    @classmethod
    def plan(cls, seconds: float, dt: float, fps: float, prefix: str = "") -> Recording:
        """The recording of ``seconds`` (s) at ``fps`` frames/s of substeps ``dt`` (s); a
        :class:`~warpfish.errors.UsageError` naming ``seconds`` or ``fps`` (after ``prefix``,
        "--" for the command line) if either cannot be recorded: not finite and > 0, shorter
        than a substep, or more frames per second than substeps."""
        sec_name, fps_name = f"{prefix}seconds", f"{prefix}fps"
        seconds, fps = check_positive(sec_name, seconds), check_positive(fps_name, fps)
        if seconds < dt:
            raise UsageError(f"{sec_name} {seconds!r}: shorter than one substep ([solver] dt = {dt:g} s)")
        if fps > 1.0 / dt * (1 + 1e-9):
            raise UsageError(f"{fps_name} {fps!r}: faster than the substeps (1 / dt = {1.0 / dt:g} frames/s at most)")
        from .scene import MAX_CLOCK_STEPS

        if seconds / dt > MAX_CLOCK_STEPS:
            raise UsageError(
                f"{sec_name} {seconds!r}: {seconds / dt:.3g} substeps of [solver] dt {dt:g} s, more than the drive's "
                f"float32 clock tells apart ({MAX_CLOCK_STEPS:,} substeps, {MAX_CLOCK_STEPS * dt:,.0f} s at this dt)"
            )
        steps = int(round(seconds / dt))
        every = max(1, int(round(1.0 / (fps * dt))))
        return cls(steps, every, 1 + -(-steps // every))

    def bytes(self, fish: int, plates: int, muscles: int) -> int:
        """Bytes of the recorded trajectory (float64 poses and rest lengths)."""
        return self.frames * fish * (7 * plates + muscles) * 8

    def check_memory(self, fish: int, plates: int, muscles: int, prefix: str = "", device: str = "cpu") -> None:
        """Refuse (:class:`~warpfish.errors.UsageError`) a run whose batch and recording
        (:data:`~warpfish.budget.RECORDING_PEAK` times its size) need more memory than this
        machine has available (on a GPU, the batch also against the device's free memory)."""
        need = Need(f"recording {self.frames:,} frames of {fish:,} fish", device)
        per_fish = simulate_fish_bytes(plates, muscles)
        on_gpu = device.startswith("cuda")
        batch = fish * per_fish
        need.add(f"the batch of {fish:,} fish", 0.0 if on_gpu else 2.0 * batch, batch if on_gpu else 0.0,
                 f"fewer fish ({prefix}fish)")  # fmt: skip
        size = self.bytes(fish, plates, muscles)
        need.add(f"the recorded trajectory ({size / 1e9:,.1f} GB of float64 poses, about {RECORDING_PEAK:g} times "
                 f"that while it is summarised)", RECORDING_PEAK * size, 0.0,
                 f"record fewer frames ({prefix}fps), fewer fish ({prefix}fish) or fewer {prefix}seconds")  # fmt: skip
        need.check()


def simulate(
    model: Model,
    scene: Scene,
    seconds: float,
    *,
    fish_count: int | None = None,
    waveform: str | None = None,
    frequency: float | np.ndarray | None = None,
    amplitude: float | np.ndarray | None = None,
    phase_lag: float | np.ndarray | None = None,
    dt: float | None = None,
    fps: float = 100.0,
    state=None,
    tanks=None,
    progress: Callable[[int, int], None] | None = None,
) -> Trajectory:
    """Drive ``fish_count`` fish of ``model`` (default 1, or those of ``state``) open-loop for
    ``seconds`` (s) and record ``fps`` frames/s.

    Drive parameters default to the scene's ``[drive]`` table; each may be a scalar or an
    array [fish_count]. ``dt`` defaults to ``[solver] dt`` (another is checked as that key
    would be). Frame 0 is the initial state. ``seconds`` and ``fps`` are checked first
    (:meth:`Recording.plan`), then that the recording fits in memory
    (:meth:`Recording.check_memory`). ``progress(done, total)`` is called with the substeps
    done after every frame.

    Tanks: a scene whose ``[tank]`` has more than one fish a tank, walls or obstacles
    (:func:`warpfish.tank.uses_tanks`) runs ``fish_count`` fish (default ``[tank] tanks x
    fish``; a multiple of ``[tank] fish``) in tanks, placed by :func:`warpfish.tank.tank_origins`
    unless ``state`` is given; ``tanks`` (a :class:`~warpfish.tank_device.DeviceTanks`) gives
    them explicitly. The trajectory then carries the layout and the contact records.
    """
    if tanks is None and uses_tanks(scene):
        tanks, state = scene_tanks(model, scene, fish_count, state)
    if tanks is not None:
        fish_count = tanks.fish_count
    run = OpenLoopRun(
        model, scene, fish_count=fish_count, waveform=waveform, frequency=frequency, amplitude=amplitude,
        phase_lag=phase_lag, dt=dt, state=state, tanks=tanks,
    )  # fmt: skip
    plan = Recording.plan(seconds, run.dt, fps)
    plan.check_memory(run.fish_count, model.plate_count, model.muscle_count)
    steps, every = plan.steps, plan.every
    frames_q = [run.state.world_poses()]
    frames_rest = [run.control.muscle_rest_length.numpy().copy()]
    depth = [np.zeros(run.fish_count)]
    touch = [np.zeros(run.fish_count, dtype=np.int8)]
    times = [0.0]
    done = 0
    while done < steps:
        n = min(every, steps - done)
        if tanks is not None:
            tanks.clear()
        run.advance(n)
        done += n
        frames_q.append(run.state.world_poses())
        frames_rest.append(run.control.muscle_rest_length.numpy().copy())
        if tanks is not None:
            depth.append(tanks.contact_depth.numpy().astype(np.float64))
            touch.append(tanks.fish_contact.numpy().astype(np.int8))
        times.append(done * run.dt)
        if progress is not None:
            progress(done, steps)
    wp.synchronize_device(model.device)
    q = np.stack(frames_q).astype(np.float64)
    return Trajectory(
        time=np.asarray(times),
        plate_pos=q[..., :3],
        plate_quat=q[..., 3:],
        fish=model.description,
        dt=run.dt,
        scene_json=scene.to_json(),
        muscle_rest_length=np.stack(frames_rest).astype(np.float64),
        tank=None if tanks is None else tanks.layout,
        contact_depth=None if tanks is None else np.stack(depth),
        fish_contact=None if tanks is None else np.stack(touch),
    )


def scene_tanks(model: Model, scene: Scene, fish_count: int | None = None, state=None):
    """(tanks, state): the scene's tanks on the model's device (``fish_count`` fish, default
    ``[tank] tanks x fish``, a multiple of ``[tank] fish``; ``ValueError`` otherwise) and their
    fish placed in them (``state``, if given, is kept)."""
    from .tank import tank_layout, tank_origins
    from .tank_device import DeviceTanks

    per = scene.tank.fish
    n = scene.tank.tanks * per if fish_count is None else int(fish_count)
    if n < per or n % per:
        raise ValueError(f"{n} fish do not fill tanks of [tank] fish = {per}: use a multiple of {per}")
    layout = tank_layout(scene, n // per)
    if state is None:
        state = model.state(n, fish_origin=tank_origins(scene, layout, model.body_length))
    return DeviceTanks(layout, scene.tank, model), state
