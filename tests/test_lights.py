"""The lights: where they start, the paths of moving and turning lights against their closed
form and a fine integration, mirrored pairs, the held-out paths, and the brain kernel's light
against the host's."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import seek

from warpfish.evaluate import Evaluator
from warpfish.lights import eye_at_rest, held_out_lights, light_paths, trial_lights, validation_lights


def test_a_moving_light_crosses_the_line_of_sight_away_from_the_heading():
    scene = seek(light={"speed": 0.04})
    eye, heading = eye_at_rest(scene)
    left = np.array([-heading[1], heading[0], 0.0])
    paths = held_out_lights(scene)
    t = np.array([0.0, 1.0, 2.5])
    p = paths.at(t)  # [3, H, 3]
    v = (p[2] - p[0]) / 2.5
    d = paths.start - eye
    np.testing.assert_allclose(p[0], paths.start)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.04, rtol=1e-12)
    np.testing.assert_allclose(p[1], paths.start + v * 1.0, atol=1e-15)  # a straight line at constant speed
    np.testing.assert_allclose((v * d).sum(axis=1), 0.0, atol=1e-12)  # perpendicular to the line of sight
    np.testing.assert_allclose(v[:, 2], 0.0)
    assert np.all(np.sign(v @ left) == np.sign(d @ left))  # a light on the left moves further left, and so on
    mirrored = light_paths(scene, paths.start - 2 * np.outer(d @ left, left))  # mirrored across the start heading
    w = (mirrored.at([1.0])[0] - mirrored.start) / 1.0
    np.testing.assert_allclose(w @ left, -(v @ left), atol=1e-12)
    still = held_out_lights(seek())
    assert not still.moving and np.array_equal(still.at([0.0, 3.0])[1], still.start)


def test_a_turning_light_follows_its_arcs_at_its_speed():
    """A turning path against a fine Euler integration of its heading (piecewise constant turn
    rates): positions to 1e-6 m, speed along the path, a continuous heading, turn rates within
    the scene's bound; its mirror image turns the other way."""
    scene = seek(light={"speed": 0.08, "turn_rate": 0.8, "turn_interval": 1.0, "bearing": 3.14159},
                 evolution={"episode_seconds": 6.0})  # fmt: skip
    paths = trial_lights(scene, 3, 5, 4)
    assert paths.arcs.shape == (4, 6, 4)
    turns = paths.arcs[:, :, 3]
    assert np.abs(turns).max() <= 0.8 and np.abs(turns).min() > 0.0
    np.testing.assert_array_equal(turns[1], -turns[0])  # the mirrored twin turns mirrored
    dt = 1e-4
    t = np.arange(0.0, 7.0, dt)  # beyond the last arc's end: it goes on
    k = np.minimum((t / 1.0).astype(int), 5)
    heading = paths.arcs[:, 0, 2][:, None] + np.cumsum(np.concatenate([np.zeros((4, 1)), turns[:, k[:-1]] * dt], 1), 1)
    mid = heading[:, :-1] + 0.5 * np.diff(heading, axis=1)  # midpoint rule
    xy = paths.start[:, None, :2] + np.concatenate(
        [np.zeros((4, 1, 2)), np.cumsum(0.08 * dt * np.stack([np.cos(mid), np.sin(mid)], -1), axis=1)], axis=1
    )
    sample = np.arange(0, len(t), 2500)
    exact = paths.at(t[sample])
    np.testing.assert_allclose(exact[..., :2], xy[:, sample].transpose(1, 0, 2), atol=1e-6)
    np.testing.assert_allclose(exact[..., 2], np.broadcast_to(paths.start[:, 2], exact.shape[:2]))
    step = np.linalg.norm(np.diff(paths.at(np.arange(0.0, 6.0, 0.01)), axis=0), axis=-1)
    np.testing.assert_allclose(step, 0.0008, rtol=1e-3)  # 8 cm/s
    np.testing.assert_allclose(paths.with_arcs(9).at(t[sample]), exact, atol=1e-12)  # more arcs, the same path


def test_held_out_and_training_paths_differ():
    scene = seek(light={"speed": 0.08, "turn_rate": 0.6, "bearing": 3.14159})
    held = held_out_lights(scene)
    turns = held.arcs[:, :, 3]
    assert len({tuple(r) for r in np.round(turns, 12)}) == len(turns)  # every held-out light its own path
    np.testing.assert_array_equal(held_out_lights(scene).arcs, held.arcs)  # fixed
    for paths in (trial_lights(scene, 0, g, 4) for g in range(5)):
        assert not np.isin(np.round(paths.arcs[:, :, 3], 12), np.round(turns, 12)).any()
    assert not np.isin(np.round(validation_lights(scene).arcs[:, :, 3], 12), np.round(turns, 12)).any()
    still = seek()  # a still scene's lights do not change with the new keys: no draws are added
    np.testing.assert_array_equal(trial_lights(still, 0, 3, 4).start, trial_lights(still, 0, 3, 4).start)


@pytest.mark.parametrize("turn_rate", [0.0, 0.9])
def test_the_kernel_follows_the_light_and_averages_the_distance(turn_rate):
    """The brain kernel's distances (final, closest, mean over the control steps) against the
    recorded eye path and the host's light path (straight or turning)."""
    scene = seek(light={"speed": 0.1, "turn_rate": turn_rate, "turn_interval": 0.2},
                 evolution={"episode_seconds": 0.6})  # fmt: skip
    ev = Evaluator(scene, 2, 1, "cpu")
    lights = held_out_lights(scene)[[3, 15]]
    genomes = np.zeros((2, ev.config.genome_size), np.float32)
    r = ev.run(genomes, lights, np.arange(2), record=True)
    t = np.arange(ev.control_steps + 1) * ev.brain.control_dt
    eye = np.concatenate([ev.eye0[None, None].repeat(2, axis=1), r.path])  # [T + 1, 2, 3]
    d = np.linalg.norm(lights.at(t) - eye, axis=2)
    still = np.linalg.norm(lights.start[None] - eye, axis=2)
    assert np.abs(d - still).max(axis=0).min() > 1e-3  # 500 times the tolerance below: the light moved
    np.testing.assert_allclose(r.final_distance, d[-1], atol=2e-6)
    np.testing.assert_allclose(r.min_distance, d.min(axis=0), atol=2e-6)
    np.testing.assert_allclose(r.mean_distance, d.mean(axis=0), atol=2e-6)
