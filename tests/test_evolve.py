"""Evolution runs: improvement over random search, kill-and-resume, checkpoints, instability."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest
from helpers import RESUMABLE_RUN, seek_file, wait_for_generation

import warpfish
from warpfish.checkpoint import CheckpointError, load_checkpoint, load_genome
from warpfish.evaluate import Evaluator, fish_seeds, fitness_from
from warpfish.evolve import evolve, load_champion, select_champion
from warpfish.lights import trial_lights
from warpfish.strategies import from_section
from warpfish.workers import GenerationEvaluator


def test_evolution_beats_random_search_of_the_same_budget(tmp_path):
    """32 genomes x 20 generations x 4 trials of the shipped strategy (CMA-ES, initial mean 0,
    step size 1). Random search gets the same budget: the strategy's own generation 0, then 19
    more batches from the same initial distribution N(0, 1), each batch evaluated on that
    generation's lights. Both champions are chosen the same way (the best ever and the best of
    the rest, on the validation lights). The evolved one must be better on the validation
    lights by a margin, and its validation curve must rise (measured 2026-12-15: 0.552 against
    0.126, validation 0.124 -> 0.547). The body is made cheaper for this test (dt 2 ms)."""
    P, G, K = 32, 20, 4
    path = seek_file(tmp_path, population=P, generations=G, trials=K, episode_seconds=5.0, workers=2, seed=1,
                      strategy="cma_es", sigma=1.0, init_scale=0.0)  # fmt: skip
    path.write_text(path.read_text().replace("dt = 0.001", "dt = 0.002"))
    scene = warpfish.load_scene(path)
    res = evolve(scene, tmp_path / "run", progress=False, movie=False)
    strategy = from_section(scene.evolution, res.best_genome.shape[0])
    rng = np.random.default_rng(123)
    batches = [strategy.ask()] + [
        rng.normal(0.0, scene.evolution.sigma, (P, res.best_genome.shape[0])).astype(np.float32) for _ in range(G - 1)
    ]
    with GenerationEvaluator(scene, P, K, "cpu", workers=2) as gen_eval:
        fit = [fitness_from(gen_eval.evaluate(x, trial_lights(scene, 1, g, K), 1, g).result, K)[0]
               for g, x in enumerate(batches)]  # fmt: skip
    allx, allf = np.concatenate(batches), np.concatenate(fit)
    _, random_val = select_champion(scene, allx[np.argsort(-allf)[:9]])
    assert res.best_fitness > random_val + 0.1, (res.best_fitness, random_val)
    assert res.log[-1]["validation"] > res.log[0]["validation"] + 0.1


def _run_cli(args, cwd, **kw):
    return subprocess.Popen([sys.executable, "-m", "warpfish.cli", *args], cwd=cwd, **kw)


def test_killed_run_resumes_to_the_same_final_genome(tmp_path):
    path = seek_file(tmp_path, RESUMABLE_RUN, seed=3)
    reference = evolve(warpfish.load_scene(path), tmp_path / "ref", progress=False)

    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = _run_cli(["evolve", str(path), "--out", str(out), "--device", "cpu", "--quiet"], tmp_path, env=env)
    ckpt = out / "checkpoint.npz"
    wait_for_generation(proc, ckpt, 2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = load_checkpoint(ckpt)["generation"]
    assert 2 <= done < RESUMABLE_RUN["generations"]
    # resume with two workers: a different split of the population must not change anything
    resumed = _run_cli(["evolve", str(path), "--out", str(out), "--resume", "--workers", "2", "--quiet"], tmp_path)
    assert resumed.wait(timeout=300) == 0
    best = load_genome(out / "best.npz")
    np.testing.assert_array_equal(best["genome"], reference.best_genome)
    assert best["fitness"] == reference.best_fitness
    rows = (out / "log.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + RESUMABLE_RUN["generations"]
    for name in ("fitness.png", "champion.png", "scene.json"):
        assert (out / name).stat().st_size > 0


@pytest.mark.parametrize("damage", ["truncate", "garbage", "field"])
def test_corrupt_checkpoint_is_refused_and_kept(tmp_path, damage):
    path = seek_file(tmp_path, RESUMABLE_RUN, generations=2)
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


def test_an_evolve_run_builds_one_model_per_device(tmp_path, monkeypatch):
    """A whole run on one device (training, validation, champion selection, held-out lights and
    the baselines of the finish) builds one model and one fish builder: the model serves every
    batch; the brain's shape comes from the scene's layout, without a builder."""
    from warpfish.fish import model_for
    from warpfish.model import Model

    built, builders = [], []
    original, original_builder = Model.from_description.__func__, warpfish.fish.fish_builder

    def counting(cls, *args, **kwargs):
        built.append(kwargs.get("placement"))
        return original(cls, *args, **kwargs)

    def counting_builder(scene):
        builders.append(scene.path)
        return original_builder(scene)

    monkeypatch.setattr(Model, "from_description", classmethod(counting))
    monkeypatch.setattr(warpfish.fish, "fish_builder", counting_builder)
    monkeypatch.setattr(warpfish.fish, "_MODELS", {})  # none built yet in this process
    path = seek_file(tmp_path, RESUMABLE_RUN, generations=2)
    scene = warpfish.load_scene(path)
    res = evolve(scene, tmp_path / "run", device="cpu", progress=False, movie=False)
    assert len(res.log) == 2 and np.isfinite(res.best_fitness)
    assert len(built) == 1 and len(builders) == 1, (built, builders)
    assert built[0].spacing == 0.0  # the evolution's placement: every fish at one start
    model = model_for(warpfish.evaluate.evolution_scene(scene), "cpu")
    assert len(built) == 1 and model.description.plate_count == 12  # the same model, not built again
    other = scene.replace("muscles", stiffness=2.0 * scene.muscles.stiffness)  # another fish: another model
    assert model_for(other, "cpu") is not model and len(built) == 2


def _with_kernel_keys(scene: dict) -> dict:
    """A scene mapping as versions before the solver's kernel choice went wrote it."""
    old = json.loads(json.dumps(scene))
    old["solver"]["kernel"] = "fish"
    old.setdefault("gpu", {})["kernel"] = "fish"
    return old


def _age(path) -> None:
    """Rewrite the scene in a run's ``checkpoint.npz`` or ``best.npz`` with the kernel keys."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["scene"] = np.asarray(json.dumps(_with_kernel_keys(json.loads(str(arrays["scene"])))))
    np.savez(path, **arrays)


def test_a_run_of_an_earlier_version_resumes_and_its_champion_loads(tmp_path):
    """A run written while scenes had ``[solver] kernel`` and ``[gpu] kernel`` (always "fish",
    the one kernel left) holds them in scene.json, its checkpoint and best.npz. It resumes from
    its scene.json, as the interrupted run's message says, to the genomes of a run that never
    had them, and its champion loads; the keys in a hand-written TOML scene are refused
    (tests/test_scene.py)."""
    scene = warpfish.load_scene(seek_file(tmp_path, RESUMABLE_RUN, generations=1))
    new, old = tmp_path / "new", tmp_path / "old"
    evolve(scene, new, progress=False, finish=False)
    evolve(scene, old, progress=False, finish=False)  # interrupted after its first generation
    record = old / "scene.json"
    record.write_text(json.dumps(_with_kernel_keys(json.loads(record.read_text()))))
    _age(old / "checkpoint.npz")
    assert "kernel" in load_checkpoint(old / "checkpoint.npz")["scene"]["solver"]
    resumed = evolve(warpfish.load_scene(record), old, resume=True, generations=2, progress=False, movie=False)
    fresh = evolve(scene, new, resume=True, generations=2, progress=False, movie=False)
    assert len(resumed.log) == 2
    np.testing.assert_array_equal(resumed.best_genome, fresh.best_genome)
    _age(old / "best.npz")
    champion_scene, genome, _ = load_champion(old)
    assert "kernel" not in champion_scene.to_dict()["solver"]
    np.testing.assert_array_equal(genome, resumed.best_genome)
    assert resumed.best_fitness == fresh.best_fitness


def test_a_checkpoint_write_stopped_by_a_signal_leaves_the_old_file_and_nothing_to_print(tmp_path, monkeypatch):
    """SIGTERM or Ctrl-C raised while a checkpoint is being written (the stop's exception comes
    out of the middle of the zip): the old checkpoint is kept whole, and no half-open ZipFile is
    left for the garbage collector, whose ZipFile.__del__ would print "Exception ignored ...
    seek of closed file" after the one stop line (seen once in CI's SIGTERM test)."""
    import gc

    from warpfish.checkpoint import atomic_write_npz

    path = tmp_path / "checkpoint.npz"
    atomic_write_npz(path, a=np.arange(3), b=np.ones(2))
    before = path.read_bytes()
    written = []
    original = np.lib.format.write_array

    def stopped(fp, array, *args, **kwargs):
        if written:
            raise KeyboardInterrupt  # what the stop handlers raise, in the middle of the write
        written.append(array)
        return original(fp, array, *args, **kwargs)

    unraisable = []
    monkeypatch.setattr(np.lib.format, "write_array", stopped)
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_npz(path, a=np.arange(4), b=np.zeros(2))
    gc.collect()
    assert unraisable == [], [u.exc_value for u in unraisable]
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.npz"]  # no temporary left
    monkeypatch.undo()
    with np.load(path) as z:
        np.testing.assert_array_equal(z["a"], np.arange(3))


def test_resume_refuses_to_change_the_population(tmp_path):
    path = seek_file(tmp_path, RESUMABLE_RUN, generations=1)
    scene = warpfish.load_scene(path)
    evolve(scene, tmp_path / "run", progress=False, finish=False)
    with pytest.raises(CheckpointError, match="population 8"):
        evolve(scene, tmp_path / "run", resume=True, population=16, progress=False, finish=False)


def test_new_run_refuses_to_overwrite_a_checkpoint(tmp_path):
    path = seek_file(tmp_path, RESUMABLE_RUN, generations=1)
    scene = warpfish.load_scene(path)
    evolve(scene, tmp_path / "run", progress=False, finish=False)
    before = (tmp_path / "run" / "checkpoint.npz").read_bytes()
    with pytest.raises(CheckpointError, match="--resume"):
        evolve(scene, tmp_path / "run", progress=False, finish=False)
    assert (tmp_path / "run" / "checkpoint.npz").read_bytes() == before
    shutil.rmtree(tmp_path / "run")


def test_unstable_fish_gets_the_worst_fitness_and_harms_no_other(tmp_path):
    path = seek_file(tmp_path, RESUMABLE_RUN)
    scene = warpfish.load_scene(path)
    P = 4
    ev = Evaluator(scene, P, 1, "cpu")
    genomes = np.random.default_rng(0).normal(0, 0.5, (P, ev.config.genome_size)).astype(np.float32)
    lights = trial_lights(scene, 0, 0, 1).tile(P)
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
    s = from_section(scene.evolution, ev.config.genome_size)
    s.ask()
    s.tell(np.concatenate([fit, fit])[: scene.evolution.population])
    assert np.isfinite(s.best_fitness)


def test_episodes_are_deterministic_and_batch_independent(device, tmp_path):
    """The same genomes give the same episode twice (graph replay on CUDA), and genome k of a
    batch swims as it does alone with the same light and noise seed."""
    path = seek_file(tmp_path, RESUMABLE_RUN)
    scene = warpfish.load_scene(path)
    P, K = 4, 2
    ev = Evaluator(scene, P, K, device)
    genomes = np.random.default_rng(5).normal(0, 0.5, (P, ev.config.genome_size)).astype(np.float32)
    lights = trial_lights(scene, 0, 0, K).tile(P)
    seeds = fish_seeds(0, 0, np.arange(P), K)
    a = ev.run(genomes, lights, seeds)
    b = ev.run(genomes, lights, seeds)
    np.testing.assert_array_equal(a.final_distance, b.final_distance)
    np.testing.assert_array_equal(a.min_distance, b.min_distance)
    alone = Evaluator(scene, 1, K, device)
    k = 2
    c = alone.run(genomes[k : k + 1], lights[k * K : (k + 1) * K], seeds[k * K : (k + 1) * K])
    np.testing.assert_array_equal(c.final_distance, a.final_distance[k * K : (k + 1) * K])
    assert np.abs(a.final_distance - a.start_distance).max() > 1e-3  # they did swim
