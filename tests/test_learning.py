"""Learning to find the light: the fitness kinds, the baselines' controllers,
the held-out evaluation, the GPU settings of a scene, CMA-ES runs that resume exactly, movies."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import seek

from warpfish.baselines import Gait, controller_scene, gait_genome
from warpfish.brain import BrainConfig, numpy_forward
from warpfish.checkpoint import load_checkpoint
from warpfish.evaluate import EpisodeResult, fitness_from
from warpfish.evolve import evolve, scene_for_device
from warpfish.heldout import evaluate_held_out
from warpfish.movie import MovieError, write_movie

REACTIVE = Gait(frequency=3.9, phase_lag=0.5, gain=4.0, steer=3.0)  # tune_reactive's choice on light_seek.toml


def test_fitness_kinds_use_their_distance():
    r = EpisodeResult(
        start_distance=np.array([1.0, 2.0, 1.0, 1.0]),
        final_distance=np.array([0.5, 1.0, 1.5, 0.2]),
        min_distance=np.array([0.25, 0.5, 0.9, 0.1]),
        mean_distance=np.array([0.75, 1.5, 1.2, 0.6]),
        unstable=np.array([False, False, False, True]),
        fish_substeps=0,
        wall_seconds=0.0,
    )
    np.testing.assert_allclose(fitness_from(r, 2, "final")[0], [0.5, -np.inf])
    np.testing.assert_allclose(fitness_from(r, 2, "closest")[0], [0.75, -np.inf])
    np.testing.assert_allclose(fitness_from(r, 2, "mean")[0], [0.25, -np.inf])
    np.testing.assert_allclose(fitness_from(r, 1, "final")[0], [0.5, 0.5, -0.5, -np.inf])


def test_gait_genome_is_the_documented_controller():
    """u_k = tanh(gain sin(2 pi f t - k lag) + steer bearing / pi), through the network's own
    numpy forward pass, and the clock gene decodes to the gait's frequency."""
    scene = controller_scene(seek())
    config = BrainConfig.from_scene(scene)
    gait = Gait(frequency=2.7, phase_lag=0.6, gain=3.0, steer=2.5)
    genome = gait_genome(config, gait)
    assert config.genome_size == 29 and config.clock_hz(genome) == pytest.approx(2.7, rel=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(20):
        phase, bearing = rng.uniform(0, 2 * np.pi), rng.uniform(-np.pi, np.pi)
        x = np.array([1.0, bearing / np.pi, rng.normal(), rng.uniform(0, 1), np.sin(phase), np.cos(phase)])
        u, _ = numpy_forward(config, genome, x)
        k = np.arange(4)
        np.testing.assert_allclose(u, np.tanh(3.0 * np.sin(phase - 0.6 * k) + 2.5 * bearing / np.pi), atol=1e-6)
    with pytest.raises(ValueError, match="controller network"):
        gait_genome(BrainConfig.from_scene(seek(brain={"hidden": [4]})), gait)


def test_steering_by_the_bearing_reaches_lights_a_straight_gait_misses():
    """On the held-out lights of light_seek.toml the reactive controller (the gait biased by the
    light's bearing) reaches far more lights than the same gait without steering (measured
    2026-12-15: 19 of 20 against 7 of 20, in the 5 s episodes of that day's scene); and the
    fish steers towards the light, not away."""
    scene = controller_scene(seek(evolution={"episode_seconds": 5.0}))
    config = BrainConfig.from_scene(scene)
    gaits = [REACTIVE, Gait(REACTIVE.frequency, REACTIVE.phase_lag, REACTIVE.gain, 0.0),
             Gait(REACTIVE.frequency, REACTIVE.phase_lag, REACTIVE.gain, -REACTIVE.steer)]  # fmt: skip
    held = evaluate_held_out(scene, np.stack([gait_genome(config, g) for g in gaits]))
    reactive, straight, contrary = held.reached.sum(axis=1)
    assert reactive >= 16 and straight <= 9 and contrary < straight, held.reached.sum(axis=1)
    assert np.median(held.follow[0]) < np.median(held.follow[1])


def test_scene_for_device_uses_the_gpu_table_only_on_cuda():
    scene = seek()
    assert scene_for_device(scene, "cpu") is scene
    gpu = scene_for_device(scene, "cuda:0")
    assert gpu.evolution.population == scene.gpu.population == 1024
    assert gpu.evolution.trials == scene.gpu.trials == 16
    assert gpu.evolution.generations == scene.gpu.generations == 25
    assert scene_for_device(seek(gpu={"generations": 0}), "cuda").evolution.generations == 50  # 0: unchanged
    assert gpu.solver.kernel == scene.gpu.kernel == "fish"
    same = scene_for_device(seek(gpu={"population": 0, "trials": 0, "generations": 0}), "cuda")
    assert same.evolution == scene.evolution and same.solver == scene.solver


def test_cma_es_run_resumes_to_the_same_genomes_and_history(tmp_path):
    """A CMA-ES evolution of 3 generations, and the same run stopped after 2 and resumed: the
    same champion, log fitness and per-generation best genomes (the checkpoint's history)."""
    scene = seek(evolution={"population": 8, "generations": 3, "trials": 2, "episode_seconds": 0.4, "workers": 1})
    ref = evolve(scene, tmp_path / "ref", progress=False, movie=False)
    evolve(scene, tmp_path / "part", generations=2, progress=False, finish=False)
    res = evolve(scene, tmp_path / "part", generations=3, resume=True, progress=False, movie=False)
    np.testing.assert_array_equal(res.best_genome, ref.best_genome)
    assert [r["best"] for r in res.log] == [r["best"] for r in ref.log]
    a, b = load_checkpoint(tmp_path / "ref" / "checkpoint.npz"), load_checkpoint(tmp_path / "part" / "checkpoint.npz")
    assert a["history"].shape == (3, BrainConfig.from_scene(scene).genome_size)
    np.testing.assert_array_equal(a["history"], b["history"])


def test_movie_shows_every_light_and_marks_the_reached_ones(tmp_path):
    from PIL import Image

    scene = controller_scene(seek(evolution={"episode_seconds": 0.8}, light={"held_out": 4}))
    config = BrainConfig.from_scene(scene)
    held = evaluate_held_out(scene, gait_genome(config, REACTIVE), record=True)
    assert held.paths.shape == (41, 1, 4, 3) and held.poses.shape == (41, 1, 4, 12, 7)
    first = held.reached_at()[0]
    np.testing.assert_array_equal(first >= 0, held.reached[0])  # the same rule as the success rate
    path = write_movie(held, tmp_path / "m.gif", fps=10.0)
    with Image.open(path) as im:
        assert im.n_frames == 9  # 0.8 s at 10 frames per second, both ends included
        assert im.size == (360, 360)
    with pytest.raises(MovieError, match="gif or .mp4"):
        write_movie(held, tmp_path / "m.txt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.gif"]
