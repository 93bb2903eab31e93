"""What the tests share, in one place: single plates and stepping loops, the one builder of
each test scene (light_seek.toml as a scene, as text, as a file; the run budgets the tests give
it), the command-line helpers, a synthetic swimmer, and the wait for a running evolution.
No test module imports another: whatever two of them need lives here."""

from __future__ import annotations

import copy
import json
import os
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpfish import JointLoopSolver, Model, ModelBuilder
from warpfish.scene import Scene, WaterSection, load_scene, resources, scene_from_dict
from warpfish.trajectory import FishDescription, Trajectory

ROOT = Path(__file__).resolve().parents[1]
"""The checkout (the package is imported from here)."""
ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
"""The environment of a ``warpfish`` command started by a test (``WARPFISH_DEBUG`` unset)."""
ENV.pop("WARPFISH_DEBUG", None)


# -- plates and stepping ---------------------------------------------------------------------


def plate_model(
    device: str,
    size=(0.06, 0.005, 0.1),
    density: float = 1000.0,
    quat=(0.0, 0.0, 0.0, 1.0),
    water: dict | None = None,
    gravity=(0.0, 0.0, 0.0),
) -> Model:
    """One free plate at the origin; ``size`` (length, thickness, height; m), ``density``
    (kg/m^3), ``quat`` (x, y, z, w), ``gravity`` (m/s^2); ``water``: the ``[water]`` keys that
    differ from the defaults."""
    b = ModelBuilder(gravity=gravity, water=WaterSection(**(water or {})))
    b.add_plate("P", size, density, np.zeros(3), np.asarray(quat, float))
    return b.finalize(device)


def run(model: Model, state, seconds: float, dt: float, control=None, record=None, iterations: int = 1):
    """Step ``seconds`` (s) in substeps ``dt`` (s); ``record(state, t)`` is called after every
    substep (t in s). Returns the state."""
    solver = JointLoopSolver(model, iterations)
    control = model.control(state.fish_count) if control is None else control
    other = model.state(state.fish_count)
    steps = int(round(seconds / dt))
    for i in range(steps):
        solver.step(state, other, control, dt)
        state, other = other, state
        if record is not None:
            record(state, (i + 1) * dt)
    wp.synchronize_device(model.device)
    return state


def set_velocity(state, v=None, w=None) -> None:
    """Give every plate of every fish the linear ``v`` (m/s) / angular ``w`` (rad/s) velocity,
    each broadcast to [fish, plate, 3]."""
    if v is not None:
        state.plate_v.assign(np.asarray(v, dtype=np.float32).reshape(state.plate_v.shape + (3,)))
    if w is not None:
        state.plate_w.assign(np.asarray(w, dtype=np.float32).reshape(state.plate_w.shape + (3,)))


def ring_down(times: np.ndarray, signal: np.ndarray) -> tuple[float, float, int]:
    """A damped oscillation's decay rate (1/s) and angular frequency (rad/s) from its samples
    ``signal`` [T] at ``times`` [T] (s): the local maxima, each refined by the parabola through
    it and its neighbours, give the frequency (mean interval between them) and the rate (the
    slope of the logarithm of their heights, least squares; 0 for a signal whose peaks do not
    fall). Also the number of peaks found (NaNs with fewer than three)."""
    t, y = np.asarray(times, dtype=np.float64), np.asarray(signal, dtype=np.float64)
    i = np.where((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]))[0] + 1
    if len(i) < 3:
        return float("nan"), float("nan"), len(i)
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    shift = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2)  # in samples, from the sampled maximum
    height = y1 - 0.25 * (y0 - y2) * shift
    at = t[i] + shift * np.diff(t).mean()
    rate = -np.polyfit(at, np.log(height), 1)[0] if np.all(height > 0) else float("nan")
    return float(rate), float(2.0 * np.pi / np.diff(at).mean()), len(i)


# -- the light-seeking test scene ----------------------------------------------------------------

CLI_RUN = {"population": 4, "generations": 2, "trials": 2, "episode_seconds": 0.2, "workers": 1}
"""The ``[evolution]`` table of the smallest run a command needs (seconds on the CPU)."""
RESUMABLE_RUN = {"population": 8, "generations": 6, "trials": 1, "episode_seconds": 0.6, "workers": 1}
"""The ``[evolution]`` table of a run long enough to be stopped in the middle and resumed."""


def seek(*layers: dict, **tables: dict) -> Scene:
    """light_seek.toml with the keys of each of ``layers`` (``{table: {key: value}}``), then of
    ``tables`` (``table={key: value}``), set on top of the shipped ones and checked once."""
    data = load_scene("light_seek.toml").to_dict()
    for layer in (*layers, tables):
        for table, values in layer.items():
            data.setdefault(table, {}).update(copy.deepcopy(values))
    return scene_from_dict(data, "<light_seek test scene>")


def shipped_evolution() -> dict:
    """light_seek.toml's own ``[evolution]`` table, every key spelt out."""
    return load_scene("light_seek.toml").to_dict()["evolution"]


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value) if isinstance(value, str) else repr(value)


def seek_text(budget: dict | None = None, /, **evolution) -> str:
    """light_seek.toml's text with its ``[evolution]`` table replaced by the keys of ``budget``
    (e.g. :data:`CLI_RUN`, or :func:`shipped_evolution` to keep the shipped ones), then of
    ``evolution``; every key not given takes the schema's default (e.g. strategy ga)."""
    text = Path(resources.files("warpfish.scenes").joinpath("light_seek.toml")).read_text()
    head, _, tail = text.partition("[evolution]")
    body = "\n".join(f"{k} = {_toml(v)}" for k, v in {**(budget or {}), **evolution}.items())
    return f"{head}[evolution]\n{body}\n\n{tail[tail.index('[fish]') :]}"


def seek_file(folder: Path, budget: dict | None = None, /, **evolution) -> Path:
    """:func:`seek_text` written to ``folder``/seek.toml; returns the path."""
    path = Path(folder) / "seek.toml"
    path.write_text(seek_text(budget, **evolution))
    return path


# -- commands --------------------------------------------------------------------------------


def run_cli(args: list[str], cwd: Path, capsys, monkeypatch) -> tuple[int, str, str]:
    """``warpfish ARGS`` in this process, from ``cwd``: (exit status, stdout, stderr)."""
    import warpfish.cli

    monkeypatch.chdir(cwd)
    rc = warpfish.cli.main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def assert_one_line(err: str, *words: str) -> str:
    """``err`` is one ``warpfish: ...`` line with every one of ``words`` and no traceback; returns it."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("warpfish: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def listing(folder: Path) -> list[str]:
    """Every path under ``folder``, relative to it, sorted."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# -- a synthetic swimmer -----------------------------------------------------------------------

BL = 0.3
"""m: the synthetic swimmer's body length."""
SEGMENTS = np.array([0.06, 0.09, 0.05, 0.03, 0.02, 0.05]) / 0.3 * BL
"""m: its plates' lengths, nose to tail (the paper's, scaled to :data:`BL`)."""


def synthetic(f: float, a_tail: float, U: float, seconds: float = 4.0, fps: float = 200.0) -> Trajectory:
    """A zero-width swimmer: its midline y(s, t) = a_tail (s/L)^2 sin(2 pi f t - 2 pi s / L)
    (s from the nose; ``f`` Hz, ``a_tail`` m), the body advancing at ``U`` (m/s) along +x; each
    side's plate i is the chord from midline node i to node i+1."""
    t = np.arange(int(seconds * fps) + 1) / fps
    s = np.concatenate([[0.0], np.cumsum(SEGMENTS)])
    x = U * t[:, None] - s[None, :]
    y = a_tail * (s / BL) ** 2 * np.sin(2 * np.pi * f * t[:, None] - 2 * np.pi * s[None, :] / BL)
    nodes = np.stack([x, y, np.zeros_like(x)], axis=-1)  # [T, 7, 3]
    centre = 0.5 * (nodes[:, :-1] + nodes[:, 1:])
    d = nodes[:, 1:] - nodes[:, :-1]  # plate x axis: front (nose side) to rear
    yaw = np.arctan2(d[..., 1], d[..., 0])
    quat = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)
    pos = np.concatenate([centre, centre], axis=1)[:, None]  # L1..L6 then R1..R6, one fish
    quat = np.concatenate([quat, quat], axis=1)[:, None]
    size = np.stack([np.tile(SEGMENTS, 2), np.full(12, 0.005), np.full(12, 0.1)], axis=1)
    names = [f"L{i + 1}" for i in range(6)] + [f"R{i + 1}" for i in range(6)]
    return Trajectory(t, pos, quat, FishDescription.free_plates(names, size, BL), 1.0 / fps)


# -- a running evolution -----------------------------------------------------------------------


def wait_for_generation(proc, ckpt: Path, generation: int, timeout: float = 240.0) -> None:
    """Wait until the run of process ``proc`` has checkpointed ``generation`` generations into
    ``ckpt``, and assert that it is still running then (so that it can be stopped). Fails,
    naming what it saw, if the run ends first or ``timeout`` (s) passes."""
    from warpfish.checkpoint import CheckpointError, load_checkpoint

    deadline = time.time() + timeout
    done = -1
    while proc.poll() is None:
        try:
            if ckpt.exists():
                done = int(load_checkpoint(ckpt)["generation"])
        except CheckpointError:
            pass  # being replaced right now: atomic rename, try again
        if done >= generation:
            break
        if time.time() > deadline:
            raise AssertionError(
                f"no checkpoint of generation {generation} in {ckpt} after {timeout:g} s "
                f"(the last seen: {done if done >= 0 else 'none'}); the run is still going"
            )
        time.sleep(0.05)
    assert proc.poll() is None, f"the run ended before generation {generation}: {proc.communicate()}"
