"""Photosensor against analytic poses, the in-kernel network against numpy, genome checks."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import seek

import warpfish
from warpfish.brain import Brain, GenomeError, numpy_forward
from warpfish.fish import fish_builder
from warpfish.lights import eye_at_rest
from warpfish.simulate import OpenLoopRun

ANGLE_NETWORK = {
    "brain": {"hidden": [12], "proprioception": "hinges", "modulation": False},
    "sensor": {"inputs": ["intensity", "bearing", "elevation", "distance"]},
}
"""light_seek.toml's network with a hidden layer, hinge proprioception and the eye's four angle
inputs, no modulation: every input and layer kind of the kernel in use (the shipped scene has
none of them)."""


def _placed(scene, device, yaws):
    """Fish at the origin's depth with the given headings (rad); returns the model, the fish
    frames' origins [F, 7], the eyes [F, 3] and the headings."""
    n = len(yaws)
    origins = np.zeros((n, 7))
    origins[:, :3] = scene.fish.position
    origins[:, 5] = np.sin(np.asarray(yaws) / 2)
    origins[:, 6] = np.cos(np.asarray(yaws) / 2)
    model = fish_builder(scene).finalize(device)
    heading = np.stack([np.cos(yaws), np.sin(yaws), np.zeros(n)], axis=1)
    eye = np.asarray(scene.fish.position) - heading * scene.sensor.eye_offset
    return model, origins, eye, heading


def test_photosensor_reads_analytic_distance_bearing_elevation(device):
    scene = seek(ANGLE_NETWORK, sensor={"noise": 0.0, "falloff": 0.5, "field_of_view": 2.0, "distance_scale": 2.0})
    yaws = np.array([0.0, 0.7, -2.0, 3.0])
    model, origins, eye, heading = _placed(scene, device, yaws)
    left = np.stack([-heading[:, 1], heading[:, 0], np.zeros(len(yaws))], axis=1)
    dist = np.array([0.5, 1.2, 0.3, 0.8])
    bearing = np.array([0.3, -0.8, 0.9, 1.3])  # the last is outside the 2 rad field of view (cone half-angle 1)
    elev = np.array([0.0, 0.2, -0.4, 0.0])
    d = dist[:, None] * (
        np.cos(elev)[:, None] * (np.cos(bearing)[:, None] * heading + np.sin(bearing)[:, None] * left)
        + np.sin(elev)[:, None] * np.array([0.0, 0.0, 1.0])
    )
    brain = Brain(scene.brain, scene.sensor, model, 1, fish_count=len(yaws))
    brain.reset(eye + d, np.zeros(len(yaws)))
    brain.apply(model.state(len(yaws), origins), model.control(len(yaws)))
    x = brain.inputs()
    seen = np.array([1, 1, 1, 0])
    intensity = seen / (1 + (dist / 0.5) ** 2)
    np.testing.assert_allclose(x[:, 0], intensity, atol=1e-5)
    np.testing.assert_allclose(x[:, 1], seen * bearing / np.pi, atol=1e-5)
    np.testing.assert_allclose(x[:, 2], seen * elev / (np.pi / 2), atol=1e-5)
    np.testing.assert_allclose(x[:, 3], seen * dist / scene.sensor.distance_scale, atol=1e-5)
    np.testing.assert_allclose(brain.distance.numpy(), dist, atol=1e-5)  # distance is known even unseen
    np.testing.assert_allclose(x[:, 4:14], 0.0, atol=1e-5)  # straight body: hinge angles 0


def test_photosensor_gives_the_light_direction_as_a_unit_vector(device):
    """``[sensor] inputs`` in any order: the unit vector of the light in the head frame
    (forward, left, up: continuous through the bearing's jump behind the fish), the distance,
    the bearing and the intensity (1 for a seen light without falloff, the scenes' setting),
    each as the analytic value; outside the field of view all 0."""
    inputs = ["left", "forward", "distance", "up", "bearing", "intensity"]
    scene = seek(ANGLE_NETWORK, sensor={"noise": 0.0, "field_of_view": 6.25, "inputs": inputs})
    yaws = np.array([0.0, 0.7, -2.0, 3.0, 1.0])
    model, origins, eye, heading = _placed(scene, device, yaws)
    left = np.stack([-heading[:, 1], heading[:, 0], np.zeros(len(yaws))], axis=1)
    dist = np.array([0.5, 1.2, 0.3, 0.8, 0.6])
    bearing = np.array([3.1, -3.1, 0.9, -1.3, 0.0])  # the last is behind...
    bearing[-1] = np.pi  # ...dead behind, outside the 6.25 rad field of view (half-angle 3.125)
    elev = np.array([0.0, 0.2, -0.4, 0.6, 0.0])
    unit = np.cos(elev)[:, None] * (np.cos(bearing)[:, None] * heading + np.sin(bearing)[:, None] * left)
    unit += np.sin(elev)[:, None] * np.array([0.0, 0.0, 1.0])
    brain = Brain(scene.brain, scene.sensor, model, 1, fish_count=len(yaws))
    assert brain.config.input_names()[:6] == inputs and scene.sensor.falloff == 0.0
    brain.reset(eye + dist[:, None] * unit, np.zeros(len(yaws)))
    brain.apply(model.state(len(yaws), origins), model.control(len(yaws)))
    x = brain.inputs()
    seen = np.array([1, 1, 1, 1, 0])
    expect = {"forward": np.cos(elev) * np.cos(bearing), "left": np.cos(elev) * np.sin(bearing), "up": np.sin(elev),
              "distance": dist, "bearing": bearing / np.pi, "intensity": np.ones(len(yaws))}  # fmt: skip
    for i, name in enumerate(inputs):
        np.testing.assert_allclose(x[:, i], seen * expect[name], atol=1e-5, err_msg=name)
    assert abs(x[0, 4] - x[1, 4]) > 1.9 and abs(x[0, 0] - x[1, 0]) < 0.1  # the bearing jumps, the vector does not


def _random_genomes(config, n, seed=0):
    return np.random.default_rng(seed).normal(0.0, 0.8, (n, config.genome_size)).astype(np.float32)


@pytest.mark.parametrize(
    ("brain_table", "inputs"),
    [
        ({}, None),
        ({"hidden": [8, 6], "activation": "relu", "proprioception": "muscles"}, None),
        ({"hidden": [], "clock": False, "proprioception": "none"}, None),
        ({"hidden": [7], "recurrence": "elman"}, None),
        ({"hidden": [], "proprioception": "none", "modulation": True}, ["forward", "left", "distance"]),
        ({"hidden": [5], "proprioception": "hinges", "modulation": True}, ["left", "intensity"]),
    ],
)
def test_kernel_network_matches_numpy(device, brain_table, inputs):
    sensor = {"noise": 0.0} if inputs is None else {"noise": 0.0, "inputs": inputs}
    scene = seek(ANGLE_NETWORK, brain=brain_table, sensor=sensor)
    n = 5
    model = warpfish.build_model(warpfish.evaluate.evolution_scene(scene), device)
    run = OpenLoopRun(model, scene, fish_count=n, waveform="sine", frequency=2.0, phase_lag=0.8, amplitude=0.2)
    run.advance(150)  # a bent body: the hinge and muscle inputs are not zero
    brain = Brain(scene.brain, scene.sensor, model, 1, fish_count=n)
    cfg = brain.config
    genomes = _random_genomes(cfg, n)
    brain.set_genomes(genomes)
    eye, heading = eye_at_rest(scene)
    lights = eye + np.random.default_rng(1).normal(0, 0.5, (n, 3))
    brain.reset(lights, np.arange(n))
    control = model.control(n)
    contexts = [None] * n
    L0 = model.muscle_natural_length.numpy()
    pair, sign = model.muscle_pair.numpy(), model.muscle_sign.numpy()
    for _ in range(2):  # twice: the Elman context must carry over
        brain.apply(run.state, control)
        x = brain.inputs()
        n = len(cfg.sensor_inputs)
        assert cfg.proprio == 0 or np.abs(x[:, n : n + cfg.proprio]).max() > 1e-3
        if cfg.modulation:  # the products: each photosensor input times sin, times cos of the clock
            clock = x[:, n + cfg.proprio : n + cfg.proprio + 2]
            products = (x[:, :n, None] * clock[:, None, :]).reshape(len(x), -1)
            np.testing.assert_allclose(x[:, n + cfg.proprio + 2 :], products, rtol=1e-6, atol=1e-7)
            assert np.abs(products).max() > 0.1
        rest = control.muscle_rest_length.numpy()
        for f in range(n):
            u, contexts[f] = numpy_forward(cfg, genomes[f], x[f], contexts[f])
            np.testing.assert_allclose(rest[f], L0 * (1 + cfg.amplitude * sign * u[pair]), rtol=1e-5, atol=1e-7)


def test_sensor_noise_is_seeded():
    scene = seek(ANGLE_NETWORK, sensor={"noise": 0.1})
    model = warpfish.build_model(warpfish.evaluate.evolution_scene(scene), "cpu")
    brain = Brain(scene.brain, scene.sensor, model, 1, fish_count=3)
    eye, _ = eye_at_rest(scene)
    reads = []
    for seeds in ([5, 5, 6], [5, 5, 6]):
        brain.reset(np.tile(eye + [0.5, 0.1, 0.0], (3, 1)), np.array(seeds))
        brain.apply(model.state(3), model.control(3))
        reads.append(brain.inputs()[:, :4])
    np.testing.assert_array_equal(reads[0], reads[1])  # same seeds, same noise
    np.testing.assert_array_equal(reads[0][0], reads[0][1])
    assert np.abs(reads[0][0] - reads[0][2]).max() > 1e-3  # another seed, other noise


def test_bad_genomes_are_refused():
    scene = seek(ANGLE_NETWORK)
    model = warpfish.build_model(scene, "cpu")
    brain = Brain(scene.brain, scene.sensor, model, 1, fish_count=2)
    G = brain.config.genome_size
    assert G == 16 * 12 + 12 + 12 * 4 + 4 + 1  # documented layout: W0, b0, W1, b1, clock gene
    with pytest.raises(GenomeError, match=f"length {G - 1} does not match"):
        brain.set_genomes(np.zeros((2, G - 1)))
    bad = np.zeros((2, G))
    bad[1, 7] = np.nan
    with pytest.raises(GenomeError, match="genome 1 contains NaN"):
        brain.set_genomes(bad)


def test_sensor_noise_has_the_scene_s_standard_deviation():
    """light_seek.toml's eye (noise 0.02 on each of its 3 inputs), 2,000 fish with their own
    seeds: the noisy inputs less the noiseless ones have mean 0 and standard deviation 0.02
    (measured 0.0198 over the 6,000 draws, whose standard error is 0.9 %), uncorrelated between
    the inputs (|r| <= 0.015 measured)."""
    scene = seek()
    assert scene.sensor.noise == 0.02 and len(scene.sensor.inputs) == 3
    n = 2000
    model = warpfish.build_model(warpfish.evaluate.evolution_scene(scene), "cpu")
    eye, _ = eye_at_rest(scene)
    reads = []
    for noise in (scene.sensor.noise, 0.0):
        sensor = scene.replace("sensor", noise=noise).sensor
        brain = Brain(scene.brain, sensor, model, 1, fish_count=n)
        brain.reset(np.tile(eye + [0.5, 0.1, 0.0], (n, 1)), np.arange(n))
        brain.apply(model.state(n), model.control(n))
        reads.append(brain.inputs()[:, :3].astype(np.float64))
    draws = reads[0] - reads[1]
    np.testing.assert_allclose(draws.std(), scene.sensor.noise, rtol=0.04)  # measured -1.0 %
    assert abs(draws.mean()) < 2e-3 * 3  # 3 standard errors of the mean (measured 1.1e-4)
    np.testing.assert_allclose(draws.std(axis=0), scene.sensor.noise, rtol=0.06)  # measured -3.3 .. +0.5 %
    assert np.abs(np.corrcoef(draws.T)[np.triu_indices(3, 1)]).max() < 0.05  # measured 0.015


def test_saturated_outputs_move_the_rest_lengths_by_the_amplitude():
    """light_seek.toml's network (no hidden layer: the output layer's biases follow its
    weights) with every weight 0 and the output biases +-20 (tanh = +-1): each muscle's rest
    length is L0 (1 + alpha sign u) with the scene's alpha = 0.2, the a-b spring of a pair at
    u = +1 at 1.2 L0 and its c-d at 0.8 L0."""
    scene = seek()
    assert scene.brain.amplitude == 0.2 and scene.brain.hidden == ()
    model = warpfish.build_model(warpfish.evaluate.evolution_scene(scene), "cpu")
    brain = Brain(scene.brain, scene.sensor, model, 1, fish_count=1)
    cfg = brain.config
    genome = np.zeros(cfg.genome_size, np.float32)
    u = np.array([1.0, -1.0, 1.0, -1.0])
    (offset,) = [at for name, _, at in cfg.layout() if name == "b0"]  # the output layer's biases
    genome[offset : offset + cfg.pairs] = 20.0 * u
    brain.set_genomes(genome[None])
    eye, _ = eye_at_rest(scene)
    brain.reset(eye[None] + [0.5, 0.0, 0.0], np.zeros(1))
    control = model.control()
    brain.apply(model.state(), control)
    pair, sign = model.muscle_pair.numpy(), model.muscle_sign.numpy()
    expected = model.muscle_natural_length.numpy() * (1.0 + 0.2 * sign * u[pair])
    np.testing.assert_allclose(control.muscle_rest_length.numpy()[0], expected, rtol=1e-6)
