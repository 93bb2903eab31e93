"""Learning to find the light: the fitness kinds, the baselines' controllers,
the held-out evaluation, the GPU settings of a scene, CMA-ES runs that resume exactly, movies."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import seek

from warpfish.baselines import Gait, best_straight_gait, controller_scene, gait_genome
from warpfish.brain import BrainConfig, numpy_forward
from warpfish.checkpoint import load_checkpoint
from warpfish.evaluate import EpisodeResult, Evaluator, fitness_from
from warpfish.evolve import evolve, scene_for_device
from warpfish.heldout import evaluate_held_out
from warpfish.lights import eye_at_rest, trial_lights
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
    assert gpu.solver == scene.solver  # a GPU changes the batch, never the physics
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


def test_mirrored_training_lights_defeat_a_one_way_turner():
    """A turner that bends one way whatever it sees (the straight gait of the reactive
    controller with every output's bias at +1, or at -1: it turns left, or right) against the
    training lights of one generation (8 lights, 3 s episodes). Mirrored in pairs, as the scene
    draws them, the two turners score the same (the body is symmetric: measured within 0.003 over
    three generations' lights and biases of 1 and 2), so turning one way cannot be selected over
    turning the other, and both stay far below the controller that steers by the bearing
    (measured 0.175 below it on generation 0's lights). The same generation drawn without
    mirroring puts 6 of the 8 lights on one side, and the turner to that side outscores its
    mirror image by 0.158 (measured): what a lopsided draw would select."""
    scene = controller_scene(seek(evolution={"episode_seconds": 3.0}))
    config = BrainConfig.from_scene(scene)
    straight = gait_genome(config, Gait(REACTIVE.frequency, REACTIVE.phase_lag, REACTIVE.gain, 0.0))
    (bias,) = [at for name, _, at in config.layout() if name == "b0"]
    left, right = straight.copy(), straight.copy()
    left[bias : bias + config.pairs], right[bias : bias + config.pairs] = 1.0, -1.0
    genomes = np.stack([gait_genome(config, REACTIVE), left, right])
    K = 8
    scores = {}
    for mirror in (True, False):
        drawn = scene.replace("light", mirror=mirror)
        lights = trial_lights(drawn, 0, 0, K)
        r = Evaluator(drawn, len(genomes), K, "cpu").run(genomes, lights.tile(len(genomes)), np.arange(3 * K))
        scores[mirror] = fitness_from(r, K, drawn.evolution.fitness)[0]
        sides = np.sign((lights.start - eye_at_rest(drawn)[0])[:, 1])
        assert (sides.sum() == 0) if mirror else (abs(sides.sum()) == 4)  # 4 + 4, or 6 on one side and 2
    reactive, to_left, to_right = scores[True]
    assert abs(to_left - to_right) < 0.01  # measured 0.002
    assert reactive > max(to_left, to_right) + 0.1  # measured 0.175
    assert abs(scores[False][1] - scores[False][2]) > 0.1  # measured 0.158


SMALL_EVOLUTION = {"episode_seconds": 5.0, "population": 24, "generations": 12, "trials": 2, "workers": 1}
"""light_seek.toml's CMA-ES and network (49 genes) at CI size: 24 genomes x one mirrored pair of
lights for 12 generations of 5 s episodes, the body at dt 2 ms (cheaper, as in test_evolve.py):
~15 s a run on one core."""


@pytest.fixture(scope="module")
def straight_swimmer() -> float:
    """Held-out success of the straight swimmer (the gait of :data:`~warpfish.baselines.STRAIGHT_GRID`
    that swims farthest straight ahead, no steering) in the scene of :data:`SMALL_EVOLUTION`:
    measured 0.35 (7 of the 20 lights, those nearly ahead)."""
    scene = seek(evolution=SMALL_EVOLUTION, solver={"dt": 0.002})
    gait, _ = best_straight_gait(scene)
    ctrl = controller_scene(scene)
    return float(evaluate_held_out(ctrl, gait_genome(BrainConfig.from_scene(ctrl), gait)).success[0])


@pytest.mark.parametrize("seed", [0, 1])
def test_a_small_evolution_beats_the_straight_swimmer_on_held_out_lights(tmp_path, straight_swimmer, seed):
    """The champion of :data:`SMALL_EVOLUTION` on light_seek.toml's 20 held-out lights (never
    trained on), against the straight swimmer's 7: measured 14 (seed 0) and 12 (seed 1) of 20
    on 2026-12-22 (13 and 15 on seeds 2 and 3); a margin of 3 lights at least. (16 genomes for 10
    generations gave 10, 15, 9 of 20: too little to tell.)"""
    scene = seek(evolution={**SMALL_EVOLUTION, "seed": seed}, solver={"dt": 0.002})
    res = evolve(scene, tmp_path / "run", progress=False, movie=False)
    assert straight_swimmer <= 0.4  # measured 0.35
    assert res.success_rate >= straight_swimmer + 0.15, (res.success_rate, straight_swimmer)
