"""Every fish is simulated in its own frame (issue 19): a result does not depend on where the
fish is in the world or in the batch. Before, plate positions were float32 world coordinates:
the same fish swam 1.6 % faster 8 m from the origin and 4 % at 63 m, and in a batch of 129
fish 0.5 m apart the last swam 7 % faster than the first."""

from __future__ import annotations

import numpy as np

import warpfish
from warpfish.brain import BrainConfig
from warpfish.evaluate import Evaluator
from warpfish.kinematics import summarize
from warpfish.lights import trial_lights

FAR = 1.0e6  # m: 1,000 km, where float32 resolves 6 cm
SWIM = {"waveform": "sine", "phase_lag": 1.0, "amplitude": 0.15}


def _relative(traj: warpfish.Trajectory) -> np.ndarray:
    """Plate positions [F, fish, P, 3] (m) relative to each fish's own first frame."""
    return traj.plate_pos - traj.plate_pos[:1, :, :1]


def test_a_fish_1000_km_out_swims_as_at_the_origin(device, make_scene):
    """The travelling-wave swimmer, 2 s, at the scene's start and 1,000 km away along x and y:
    its path and shape relative to its start agree to float64 rounding of the origin (~1e-10
    m; issue 19's target is 0.01 mm), its speed to 1e-8 (target 1e-4), and its orientations
    are the same bits."""
    runs = []
    for x0 in (0.0, FAR):
        scene = make_scene(drive=SWIM, fish={"position": [x0, -x0, -1.0]})
        model = warpfish.build_model(scene, device)
        runs.append((model, warpfish.simulate(model, scene, seconds=2.0, fps=50.0)))
    (m0, t0), (m1, t1) = runs
    assert t1.plate_pos[0, 0, 0, 0] > 0.99 * FAR  # really out there
    shape = np.abs(_relative(t1) - _relative(t0)).max()
    assert shape <= 1e-9
    v0, v1 = summarize(t0).speed[0], summarize(t1).speed[0]
    assert v0 > 0.05  # m/s: it swims
    assert abs(v1 - v0) <= 1e-8 * v0  # float64 at 1e6 m resolves 1.2e-10 m of a 0.14 m swim
    np.testing.assert_array_equal(t1.plate_quat, t0.plate_quat)


def test_the_last_fish_of_a_spread_batch_swims_as_the_first(device, make_scene):
    """129 fish 0.5 m apart (the last 64 m out) under one drive: every fish's state in its own
    frame is the same bits (the solver never sees the offset), and its world motion relative
    to its start agrees to float64 rounding."""
    from warpfish.simulate import OpenLoopRun

    scene = make_scene(drive=SWIM, fish={"spacing": 0.5})
    model = warpfish.build_model(scene, device)
    run = OpenLoopRun(model, scene, fish_count=129)
    start = run.state.world_poses()
    assert start[-1, 0, 1] - start[0, 0, 1] == 64.0
    run.advance(1000)
    q, v = run.state.plate_q.numpy(), run.state.plate_v.numpy()
    world = run.state.world_poses()
    moved = world[:, :, :3] - start[:, :1, :3]
    assert np.abs(moved[0] - (start[0, :, :3] - start[0, :1, :3])).max() > 1e-3  # it moved (m)
    for k in (1, 64, 128):
        np.testing.assert_array_equal(q[k], q[0])
        np.testing.assert_array_equal(v[k], v[0])
        np.testing.assert_allclose(moved[k], moved[0], rtol=0, atol=1e-12)


def test_a_brain_1000_km_out_sees_and_scores_as_at_the_origin(device):
    """The light-seeking evaluation (photosensor, network, fitness) of 4 random genomes on 4
    lights, at the scene's start and 1,000 km away: the same distances to the light to 1e-6
    relative (the light's offset from the fish's origin is taken in float64)."""
    base = warpfish.load_scene("light_seek.toml").replace("evolution", episode_seconds=1.0)
    size = BrainConfig.from_scene(base).genome_size
    genomes = np.random.default_rng(3).normal(0.0, 1.0, (4, size)).astype(np.float32)
    out = []
    for x0 in (0.0, FAR):
        scene = base.replace("fish", position=[x0, x0, -1.0])
        ev = Evaluator(scene, 4, 4, device)
        lights = trial_lights(ev.scene, 7, 0, 4).tile(4)
        res = ev.run(genomes, lights, np.arange(16))
        out.append((res.final_distance, res.min_distance, res.start_distance))
    for a, b in zip(out[0], out[1], strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-6)
    assert np.ptp(out[0][0]) > 1e-3  # the genomes and lights differ (m)


def test_the_origin_follows_a_fish_that_swims_away_from_it(device, make_scene):
    """A fish whose first plate starts 1.2 m from its origin (as after a long swim): within
    the first substep the origin moves to that plate (the relative positions come back within
    the body), and its world motion matches the same fish started at its origin to float32
    rounding at 1.2 m (0.1 um), not 1 % off as a far float32 position would make it."""
    from warpfish.simulate import OpenLoopRun

    scene = make_scene(drive=SWIM)
    model = warpfish.build_model(scene, device)
    near = OpenLoopRun(model, scene)
    away = OpenLoopRun(model, scene)
    shift = np.array([0.9, -0.72, 0.0])  # |shift| = 1.15 m
    q = away.state.plate_q.numpy()
    q[..., :3] += shift
    away.state.plate_q.assign(q)
    away.state.origin.assign(away.state.origin.numpy() - shift)
    np.testing.assert_allclose(away.state.world_poses(), near.state.world_poses(), atol=1e-7)
    near.advance(1000)
    away.advance(1000)
    assert np.abs(away.state.plate_q.numpy()[0, 0, :3]).max() < 0.1  # re-centred (m)
    np.testing.assert_allclose(away.state.world_poses()[..., :3], near.state.world_poses()[..., :3], atol=2e-7)
    assert np.abs(near.state.world_poses()[0, :, 0] - model.rest_poses()[0, :, 0]).max() > 1e-3  # it swam (m)
