"""Evolution runs: improvement over random search, kill-and-resume, checkpoints, instability."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import warpfish
from warpfish.checkpoint import CheckpointError, load_checkpoint, load_genome
from warpfish.evaluate import Evaluator, fish_seeds, fitness_from, trial_lights
from warpfish.evolve import evolve

TINY = {"population": 8, "generations": 6, "trials": 1, "episode_seconds": 0.6, "workers": 1}


def seek_scene(tmp_path: Path, **evolution) -> Path:
    """light_seek.toml with a small [evolution] table, written to a file."""
    text = Path(warpfish.scene.resources.files("warpfish.scenes").joinpath("light_seek.toml")).read_text()
    head, _, tail = text.partition("[evolution]")
    body = "\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in evolution.items())
    rest = tail[tail.index("[fish]") :]
    path = tmp_path / "seek.toml"
    path.write_text(f"{head}[evolution]\n{body}\n\n{rest}")
    return path


def test_evolution_beats_random_search_of_the_same_budget(tmp_path):
    """Same number of genome evaluations on the same lights (generation g's lights for the g-th
    batch of random genomes, drawn from the GA's own initial distribution): evolution's best
    fitness beats random search's by more than 0.1 (measured margin 0.15 for seeds 1 and 2)."""
    P, G, K = 16, 12, 2
    path = seek_scene(tmp_path, population=P, generations=G, trials=K, episode_seconds=4.0, workers=1, seed=1)
    scene = warpfish.load_scene(path)
    res = evolve(scene, tmp_path / "run", progress=False, finish=False)
    ev = Evaluator(scene, P * G, K, "cpu")
    rng = np.random.default_rng(123)
    cand = rng.normal(0.0, scene["evolution"]["init_scale"], (P * G, ev.config.genome_size)).astype(np.float32)
    lights = np.concatenate([np.tile(trial_lights(scene, 1, g, K), (P, 1)) for g in range(G)])
    seeds = np.concatenate([fish_seeds(1, g, np.arange(P), K) for g in range(G)])
    random_fit, _ = fitness_from(ev.run(cand, lights, seeds), K)
    assert res.best_fitness > random_fit.max() + 0.1, (res.best_fitness, random_fit.max())
    assert res.log[-1]["median"] > res.log[0]["median"] + 0.05  # the whole population improved


def _run_cli(args, cwd, **kw):
    return subprocess.Popen([sys.executable, "-m", "warpfish.cli", *args], cwd=cwd, **kw)


def test_killed_run_resumes_to_the_same_final_genome(tmp_path):
    path = seek_scene(tmp_path, seed=3, **TINY)
    reference = evolve(warpfish.load_scene(path), tmp_path / "ref", progress=False)

    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = _run_cli(["evolve", str(path), "--out", str(out), "--device", "cpu", "--quiet"], tmp_path, env=env)
    ckpt = out / "checkpoint.npz"
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        try:
            if ckpt.exists() and load_checkpoint(ckpt)["generation"] >= 2:
                break
        except CheckpointError:
            pass  # being replaced right now: atomic rename, try again
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = load_checkpoint(ckpt)["generation"]
    assert 2 <= done < TINY["generations"]
    # resume with two workers: a different split of the population must not change anything
    resumed = _run_cli(["evolve", str(path), "--out", str(out), "--resume", "--workers", "2", "--quiet"], tmp_path)
    assert resumed.wait(timeout=300) == 0
    best = load_genome(out / "best.npz")
    np.testing.assert_array_equal(best["genome"], reference.best_genome)
    assert best["fitness"] == reference.best_fitness
    rows = (out / "log.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + TINY["generations"]
    for name in ("fitness.png", "champion.png", "scene.json"):
        assert (out / name).stat().st_size > 0


@pytest.mark.parametrize("damage", ["truncate", "garbage", "field"])
def test_corrupt_checkpoint_is_refused_and_kept(tmp_path, damage):
    path = seek_scene(tmp_path, **{**TINY, "generations": 2})
    scene = warpfish.load_scene(path)
    out = tmp_path / "run"
    evolve(scene, out, progress=False, finish=False)
    ckpt = out / "checkpoint.npz"
    raw = ckpt.read_bytes()
    if damage == "truncate":
        ckpt.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        ckpt.write_bytes(b"not a checkpoint" * 10)
    else:
        with np.load(ckpt, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        d["generation"] = np.asarray(7)
        np.savez(ckpt, **d)
    before = ckpt.read_bytes()
    with pytest.raises(CheckpointError) as info:
        evolve(scene, out, resume=True, generations=4, progress=False, finish=False)
    assert str(ckpt) in str(info.value)
    assert ckpt.read_bytes() == before  # never overwritten


def test_new_run_refuses_to_overwrite_a_checkpoint(tmp_path):
    path = seek_scene(tmp_path, **{**TINY, "generations": 1})
    scene = warpfish.load_scene(path)
    evolve(scene, tmp_path / "run", progress=False, finish=False)
    before = (tmp_path / "run" / "checkpoint.npz").read_bytes()
    with pytest.raises(CheckpointError, match="--resume"):
        evolve(scene, tmp_path / "run", progress=False, finish=False)
    assert (tmp_path / "run" / "checkpoint.npz").read_bytes() == before
    shutil.rmtree(tmp_path / "run")


def test_unstable_fish_gets_the_worst_fitness_and_harms_no_other(tmp_path):
    path = seek_scene(tmp_path, **TINY)
    scene = warpfish.load_scene(path)
    P = 4
    ev = Evaluator(scene, P, 1, "cpu")
    genomes = np.random.default_rng(0).normal(0, 0.5, (P, ev.config.genome_size)).astype(np.float32)
    lights = trial_lights(scene, 0, 0, 1).repeat(P, axis=0)
    clean = ev.run(genomes, lights, np.arange(P))
    q = ev.initial.plate_q.numpy().copy()
    q[2, 5, 0] = np.nan  # fish 2 starts broken
    ev.initial.plate_q.assign(q)
    broken = ev.run(genomes, lights, np.arange(P))
    fit, unstable = fitness_from(broken, 1)
    assert unstable.tolist() == [False, False, True, False]
    assert fit[2] == -np.inf and np.isfinite(fit[[0, 1, 3]]).all()
    keep = [0, 1, 3]
    np.testing.assert_array_equal(broken.final_distance[keep], clean.final_distance[keep])
    s = warpfish.evolve.make_scene_strategy(scene, ev.config.genome_size)
    s.ask()
    s.tell(np.concatenate([fit, fit])[: scene["evolution"]["population"]])
    assert np.isfinite(s.best_fitness)
