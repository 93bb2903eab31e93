"""What a CUDA graph capture allows, enforced on the CPU.

On CUDA, :class:`warpfish.graphs.GraphCache` captures each loop body (an evaluator's control
period, an open-loop block of substeps) as a graph: inside it only device work may run. A host
copy there (``array.numpy()``, an array built from host data, ``assign`` from numpy, a
synchronize) fails with CUDA error 906, which the CPU, running the body eagerly, never shows:
that is how ``warpfish evolve --device cuda`` came to fail at its first generation while every
CPU test passed (fixed in c4cf17a). Here every body runs under a guard that raises on each of
those, so the CPU suite catches the fault.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import warp as wp
from warp._src import context as wp_context
from warp._src import types as wp_types

import warpfish
import warpfish.graphs
from warpfish.evaluate import Evaluator, fish_seeds
from warpfish.fish import fish_builder
from warpfish.lights import trial_lights
from warpfish.simulate import OpenLoopRun


class HostTransferInCapture(AssertionError):
    pass


@contextlib.contextmanager
def _no_host_transfers(key):
    def refuse(what):
        def f(*args, **kwargs):
            raise HostTransferInCapture(f"{what} inside the captured body {key!r}")

        return f

    def assign(self, src):
        if not isinstance(src, wp.array):
            raise HostTransferInCapture(f"array.assign from host data inside the captured body {key!r}")
        return original_assign(self, src)

    original_assign = wp_types.array.assign
    patches = [
        (wp_types.array, "numpy", refuse("array.numpy()")),
        (wp_types.array, "list", refuse("array.list()")),
        (wp_types.array, "_init_from_data", refuse("an array built from host data")),
        (wp_types.array, "assign", assign),
    ]
    for module in (wp, wp_context):  # `wp.synchronize` is a name of its own: patch it where it is called from
        patches += [
            (module, "synchronize", refuse("synchronize()")),
            (module, "synchronize_device", refuse("synchronize_device()")),
        ]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in patches]
    try:
        for obj, name, fn in patches:
            setattr(obj, name, fn)
        yield
    finally:
        for obj, name, fn in saved:
            setattr(obj, name, fn)


@pytest.fixture
def strict_capture(monkeypatch):
    """Every GraphCache body runs as if captured: host transfers inside it raise. Counts the runs."""
    runs = []

    def run(self, key, body):
        with _no_host_transfers(key):
            body()
        runs.append(key)

    monkeypatch.setattr(warpfish.graphs.GraphCache, "run", run)
    return runs


def test_the_guard_catches_a_host_copy(strict_capture):
    """The guard itself: a body that reads an array back to the host is refused."""
    cache = warpfish.graphs.GraphCache(wp.get_device("cpu"))
    a = wp.zeros(3, dtype=float, device="cpu")
    with pytest.raises(HostTransferInCapture, match="numpy"):
        cache.run("read", lambda: a.numpy())
    with pytest.raises(HostTransferInCapture, match="host data"):
        cache.run("build", lambda: wp.array(np.ones(3, np.float32), dtype=float, device="cpu"))
    with pytest.raises(HostTransferInCapture, match="synchronize_device"):
        cache.run("sync", lambda: wp.synchronize_device("cpu"))
    with pytest.raises(HostTransferInCapture, match="assign from host data"):
        cache.run("upload", lambda: a.assign(np.ones(3, np.float32)))
    cache.run("device work", lambda: a.fill_(2.0))
    assert a.numpy().tolist() == [2.0, 2.0, 2.0]


def test_an_evaluator_episode_is_device_work_only(strict_capture):
    """An evolution's episode (the brain, its clock and the fused simulation a control period),
    its first period included, where the model's kernel struct used to be built."""
    P, K = 3, 2
    scene = warpfish.load_scene("light_seek.toml").replace("evolution", episode_seconds=0.1, trials=K)
    ev = Evaluator(scene, P, K, "cpu")
    genomes = np.random.default_rng(0).normal(0, 0.5, (P, ev.config.genome_size)).astype(np.float32)
    lights = trial_lights(scene, 0, 0, K).tile(P)
    result = ev.run(genomes, lights, fish_seeds(0, 0, np.arange(P), K), record="path")
    assert strict_capture == ["period"] * ev.control_steps
    assert np.isfinite(result.final_distance).all()
    assert np.abs(result.final_distance - result.start_distance).max() > 1e-4  # the fish moved


def test_an_open_loop_block_is_device_work_only(strict_capture):
    """`warpfish simulate`'s blocks of substeps with the drive inside the kernel."""
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = fish_builder(scene).finalize("cpu")
    run = OpenLoopRun(model, scene, fish_count=2)
    start = run.state.world_poses().copy()
    run.advance(40)
    run.advance(40)
    assert strict_capture == [40, 40]
    moved = np.abs(run.state.world_poses() - start).max()
    assert np.isfinite(moved) and moved > 1e-5
