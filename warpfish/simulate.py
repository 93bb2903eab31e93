"""Run the open-loop experiment and record a trajectory.

Trajectory file (``trajectory.npz``, plain arrays, no pickles):

- ``time`` [F] (s) frame times;
- ``plate_pos`` [F, fish, plates, 3] (m) plate centres of mass, world frame;
- ``plate_quat`` [F, fish, plates, 4] (x, y, z, w) plate orientations, world frame;
- ``plate_names`` [plates] (str) ``L1..L6, R1..R6``;
- ``plate_size`` [plates, 3] (m) length, thickness, height of each plate (plate frame x, y, z);
- ``body_length`` () (m); ``dt`` () (s) the substep;
- ``scene`` () (str) the scene as TOML-equivalent JSON, so the run can be replayed;
- ``muscle_rest_length`` [F, fish, muscles] (m, optional) the rest lengths the drive or the
  brain applied over the interval that ends at each frame (frame 0: the natural lengths), for
  the muscles' work.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from .drive import OpenLoopDrive
from .graphs import GraphCache
from .model import Model
from .scene import Scene
from .solver import XPBDSolver

__all__ = ["OpenLoopRun", "Trajectory", "simulate"]


@dataclass
class Trajectory:
    """Recorded frames; arrays as in the module docstring."""

    time: np.ndarray
    plate_pos: np.ndarray
    plate_quat: np.ndarray
    plate_names: list[str]
    plate_size: np.ndarray
    body_length: float
    dt: float
    scene_json: str = "{}"
    muscle_rest_length: np.ndarray | None = None

    @property
    def fish_count(self) -> int:
        return self.plate_pos.shape[1]

    def save(self, path: str | Path) -> None:
        """Write ``path`` (npz) atomically (temporary file, then rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(
            tmp,
            time=self.time,
            plate_pos=self.plate_pos,
            plate_quat=self.plate_quat,
            plate_names=np.asarray(self.plate_names),
            plate_size=self.plate_size,
            body_length=np.float64(self.body_length),
            dt=np.float64(self.dt),
            scene=np.asarray(self.scene_json),
            **({} if self.muscle_rest_length is None else {"muscle_rest_length": self.muscle_rest_length}),
        )
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save` (``allow_pickle=False``)."""
        with np.load(path, allow_pickle=False) as z:
            missing = {"time", "plate_pos", "plate_quat", "plate_names"} - set(z.files)
            if missing:
                raise ValueError(f"{path}: not a warpfish trajectory (missing {', '.join(sorted(missing))})")
            return cls(
                time=z["time"],
                plate_pos=z["plate_pos"],
                plate_quat=z["plate_quat"],
                plate_names=[str(s) for s in z["plate_names"]],
                plate_size=z["plate_size"] if "plate_size" in z.files else np.zeros((len(z["plate_names"]), 3)),
                body_length=float(z["body_length"]) if "body_length" in z.files else 0.0,
                dt=float(z["dt"]) if "dt" in z.files else 0.0,
                scene_json=str(z["scene"]) if "scene" in z.files else "{}",
                muscle_rest_length=z["muscle_rest_length"] if "muscle_rest_length" in z.files else None,
            )


class OpenLoopRun:
    """The open-loop experiment as a stepper: drive, solver and a double-buffered state.

    ``advance(n)`` runs ``n`` substeps (drive, solver step, clock) and leaves the result in
    ``self.state``; on CUDA the ``n``-substep block is captured once as a CUDA graph and
    replayed (``use_graph=False`` turns that off). Drive parameters default to the scene's
    ``[drive]`` table; each may be a scalar or an array [fish_count].
    """

    def __init__(
        self,
        model: Model,
        scene: Scene,
        *,
        waveform: str | None = None,
        frequency: float | np.ndarray | None = None,
        amplitude: float | np.ndarray | None = None,
        phase_lag: float | np.ndarray | None = None,
        dt: float | None = None,
        state=None,
        use_graph: bool | None = None,
    ):
        d = scene["drive"]
        self.model = model
        self.dt = float(scene["solver"]["dt"] if dt is None else dt)
        self.drive = OpenLoopDrive(
            model,
            d["waveform"] if waveform is None else waveform,
            d["frequency"] if frequency is None else frequency,
            d["amplitude"] if amplitude is None else amplitude,
            d["phase_lag"] if phase_lag is None else phase_lag,
            self.dt,
        )
        self.solver = XPBDSolver.from_scene(model, scene)
        self.state = model.state() if state is None else state
        self.control = model.control()
        self.graphs = GraphCache(model.device, use_graph)

    def advance(self, n: int) -> None:
        """Run ``n`` substeps (asynchronous on CUDA)."""
        if n > 0:
            s = self.state
            self.graphs.run(n, lambda: self.solver.simulate(s, s, self.control, self.dt, n, self.drive))


def simulate(
    model: Model,
    scene: Scene,
    seconds: float,
    *,
    waveform: str | None = None,
    frequency: float | np.ndarray | None = None,
    amplitude: float | np.ndarray | None = None,
    phase_lag: float | np.ndarray | None = None,
    dt: float | None = None,
    fps: float = 100.0,
    state=None,
) -> Trajectory:
    """Drive every fish of ``model`` open-loop for ``seconds`` (s) and record ``fps`` frames/s.

    Drive parameters default to the scene's ``[drive]`` table; each may be a scalar or an
    array [fish_count]. ``dt`` defaults to ``[solver] dt``. Frame 0 is the initial state.
    """
    run = OpenLoopRun(
        model, scene, waveform=waveform, frequency=frequency, amplitude=amplitude, phase_lag=phase_lag, dt=dt,
        state=state,
    )  # fmt: skip
    steps = int(round(seconds / run.dt))
    every = max(1, int(round(1.0 / (fps * run.dt))))
    frames_q = [run.state.plate_q.numpy().copy()]
    frames_rest = [run.control.muscle_rest_length.numpy().copy()]
    times = [0.0]
    done = 0
    while done < steps:
        n = min(every, steps - done)
        run.advance(n)
        done += n
        frames_q.append(run.state.plate_q.numpy().copy())
        frames_rest.append(run.control.muscle_rest_length.numpy().copy())
        times.append(done * run.dt)
    wp.synchronize_device(model.device)
    q = np.stack(frames_q).astype(np.float64)
    return Trajectory(
        time=np.asarray(times),
        plate_pos=q[..., :3],
        plate_quat=q[..., 3:],
        plate_names=list(model.plate_names),
        plate_size=np.asarray(model.plate_size),
        body_length=model.body_length,
        dt=run.dt,
        scene_json=json.dumps(scene.values),
        muscle_rest_length=np.stack(frames_rest).astype(np.float64),
    )
