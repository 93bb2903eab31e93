"""Scale-out: the same log and champion whatever the number of workers (local processes or
Ray actors), an island model, and a worker killed in the middle of a generation."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import RESUMABLE_RUN, seek_file

import warpfish
from warpfish.evolve import evolve
from warpfish.workers import KILL_ENV

DETERMINISTIC = ("generation", "best", "mean", "median", "unstable", "validation", "best_ever")
SMALL = {**RESUMABLE_RUN, "population": 12, "generations": 4, "workers": 0}  # 0: Ray counts its CPUs


def _log(out) -> list[dict]:
    with open(out / "log.csv") as f:
        return list(csv.DictReader(f))


def _same_run(a, b) -> None:
    ra, rb = _log(a.out), _log(b.out)
    assert [{k: r[k] for k in DETERMINISTIC} for r in ra] == [{k: r[k] for k in DETERMINISTIC} for r in rb]
    np.testing.assert_array_equal(a.best_genome, b.best_genome)
    assert a.best_fitness == b.best_fitness


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One undisturbed single-worker run every other run must reproduce."""
    tmp = tmp_path_factory.mktemp("ref")
    scene = warpfish.load_scene(seek_file(tmp, **SMALL))
    return scene, evolve(scene, tmp / "run", workers=1, progress=False)


def test_two_local_workers_give_the_same_log_and_champion(reference, tmp_path):
    scene, ref = reference
    two = evolve(scene, tmp_path / "two", workers=2, progress=False)
    _same_run(ref, two)
    assert {r["workers"] for r in _log(two.out)} == {"2"}


def test_a_worker_killed_mid_generation_changes_nothing_but_the_log(reference, tmp_path, monkeypatch):
    scene, ref = reference
    monkeypatch.setenv(KILL_ENV, "1:0")  # SIGKILL worker 0 once it holds its shard of generation 1
    hurt = evolve(scene, tmp_path / "hurt", workers=2, progress=False)
    _same_run(ref, hurt)
    rows = _log(hurt.out)
    assert [int(r["worker_failures"]) for r in rows] == [0, 1, 0, 0]
    assert [int(r["workers"]) for r in rows] == [2, 1, 1, 1]


def test_ray_cluster_of_two_cpu_workers_gives_the_same_run(reference, tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    from warpfish.workers import ray_connect

    scene, ref = reference
    assert ray_connect("auto", num_cpus=2)  # started here: a local cluster, token auth on
    try:
        # a client without the cluster's token is refused
        addr = ray.get_runtime_context().gcs_address
        env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
        probe = subprocess.run([sys.executable, "-c", f"import ray; ray.init(address={addr!r})"], env=env,
                               capture_output=True, text=True, timeout=120)  # fmt: skip
        assert probe.returncode != 0 and "token" in probe.stderr.lower()
        run = evolve(scene, tmp_path / "ray", ray="auto", progress=False)
        _same_run(ref, run)
        assert {r["workers"] for r in _log(run.out)} == {"2"}
        monkeypatch.setenv(KILL_ENV, "2:1")  # and a Ray actor killed mid-generation
        hurt = evolve(scene, tmp_path / "ray-hurt", ray="auto", progress=False)
        _same_run(ref, hurt)
        assert [int(r["worker_failures"]) for r in _log(hurt.out)] == [0, 0, 1, 0]
    finally:
        ray.shutdown()


def test_island_model_runs_and_resumes_to_the_same_champion(tmp_path):
    islands = {**SMALL, "population": 12, "generations": 4, "islands": 3, "migration_interval": 2, "migrants": 1}
    scene = warpfish.load_scene(seek_file(tmp_path, **islands))
    one = evolve(scene, tmp_path / "one", workers=1, progress=False)
    # one worker per island, and a resume half way
    evolve(scene, tmp_path / "three", workers=3, generations=2, progress=False, finish=False)
    three = evolve(scene, tmp_path / "three", workers=3, resume=True, progress=False)
    _same_run(one, three)


def test_bad_island_settings_name_the_field(tmp_path):
    from warpfish.scene import SceneError

    path = seek_file(tmp_path, **{**SMALL, "islands": 5})
    with pytest.raises(SceneError, match=r"seek.toml: \[evolution\] islands: 5 islands must divide"):
        warpfish.load_scene(path)  # refused as the scene is read, before any run
    scene = warpfish.load_scene(seek_file(tmp_path, **SMALL))
    with pytest.raises(SceneError, match=r"--population 10: \[evolution\] islands"):
        evolve(scene.replace("evolution", islands=4), tmp_path / "run", population=10, progress=False)
    assert not (tmp_path / "run").exists()
