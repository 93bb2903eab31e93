"""Small helpers for the physics tests: single plates and stepping loops."""

from __future__ import annotations

import numpy as np
import warp as wp

from warpfish import Model, ModelBuilder, XPBDSolver
from warpfish.scene import WaterSection


def plate_model(
    device: str,
    size=(0.06, 0.005, 0.1),
    density: float = 1000.0,
    quat=(0.0, 0.0, 0.0, 1.0),
    water: dict | None = None,
    gravity=(0.0, 0.0, 0.0),
) -> Model:
    """One free plate at the origin; ``water``: the ``[water]`` keys that differ from the defaults."""
    b = ModelBuilder(gravity=gravity, water=WaterSection(**(water or {})))
    b.add_plate("P", size, density, np.zeros(3), np.asarray(quat, float))
    return b.finalize(device, 1)


def run(model: Model, state, seconds: float, dt: float, control=None, record=None, iterations: int = 1):
    """Step ``seconds``; ``record(state, t)`` is called after every substep. Returns the state."""
    solver = XPBDSolver(model, iterations)
    control = model.control() if control is None else control
    other = model.state()
    steps = int(round(seconds / dt))
    for i in range(steps):
        solver.step(state, other, control, dt)
        state, other = other, state
        if record is not None:
            record(state, (i + 1) * dt)
    wp.synchronize_device(model.device)
    return state


def set_velocity(state, v=None, w=None) -> None:
    """Give every plate of every fish the linear ``v`` [fish, plate, 3] / angular ``w`` velocity."""
    if v is not None:
        state.plate_v.assign(np.asarray(v, dtype=np.float32).reshape(state.plate_v.shape + (3,)))
    if w is not None:
        state.plate_w.assign(np.asarray(w, dtype=np.float32).reshape(state.plate_w.shape + (3,)))


def wait_for_generation(proc, ckpt, generation: int, timeout: float = 240.0) -> None:
    """Wait until the run of process ``proc`` has checkpointed ``generation`` generations into
    ``ckpt``; assert that the process is still running then (so that it can be stopped)."""
    import time

    from warpfish.checkpoint import CheckpointError, load_checkpoint

    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        try:
            if ckpt.exists() and load_checkpoint(ckpt)["generation"] >= generation:
                break
        except CheckpointError:
            pass  # being replaced right now: atomic rename, try again
        time.sleep(0.05)
    assert proc.poll() is None, f"the run ended before generation {generation}: {proc.communicate()}"
