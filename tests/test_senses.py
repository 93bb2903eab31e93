"""The brain's tank senses against hand-placed scenes: the neighbour sectors and the range rays.

Each fish is placed straight (its rest pose, turned about +Z) so that its eye sits where the
test wants it: a straight fish's eye is ``eye_offset`` behind its nose along its heading.
"""

from __future__ import annotations

import math

import numpy as np
from helpers import ROOT

from warpfish.brain import Brain
from warpfish.fish import build_model
from warpfish.geometry import quat_rotate
from warpfish.scene import load_scene
from warpfish.tank import tank_layout
from warpfish.tank_device import DeviceTanks

BASE = load_scene(ROOT / "scenes" / "fukumoto2009.toml")


def pose_with_eye(eye, heading: float, eye_offset: float) -> np.ndarray:
    """The fish frame's world pose [7] that puts a straight fish's eye at ``eye`` (m)."""
    forward = np.array([math.cos(heading), math.sin(heading), 0.0])
    nose = np.asarray(eye, dtype=np.float64) + eye_offset * forward
    return np.array([*nose, 0.0, 0.0, math.sin(0.5 * heading), math.cos(0.5 * heading)])


def senses(scene, poses: np.ndarray, tanks_of: int, device: str = "cpu"):
    """The tank-sense inputs [fish, 2 K + R] of fish placed at ``poses`` [fish, 7], in tanks
    of ``tanks_of`` fish, and the model."""
    model = build_model(scene, device)
    n = len(poses)
    layout = tank_layout(scene.replace("tank", fish=tanks_of), n // tanks_of)
    tanks = DeviceTanks(layout, scene.tank, model)
    brain = Brain(scene.brain, scene.sensor, model, fish_count=n, tanks=tanks)
    brain.set_genomes(np.zeros((n, brain.config.genome_size), dtype=np.float32))
    brain.reset(np.zeros((n, 3)) + 10.0, np.zeros(n, dtype=np.int64))
    state = model.state(n, fish_origin=poses)
    brain.apply(state, model.control(n))
    first = len(brain.config.sensor_inputs)
    names = brain.config.input_names()
    width = 2 * scene.sensor.neighbours + scene.sensor.rays
    assert names[first].startswith("neighbour") or names[first].startswith("ray")
    return brain.inputs()[:, first : first + width], model


def test_the_neighbour_sectors_hold_the_nearest_tank_mate_its_distance_and_heading(device):
    scene = BASE.replace("sensor", neighbours=4, neighbour_range=2.0)
    eo = scene.sensor.eye_offset
    poses = np.stack([
        pose_with_eye((0.0, 0.0, 0.0), 0.0, eo),  # the observer
        pose_with_eye((0.5, 0.0, 0.0), 0.5 * math.pi, eo),  # ahead (sector 0), heading to its left
        pose_with_eye((0.0, 0.4, 0.0), math.pi, eo),  # to its left (sector 1), heading the other way
        pose_with_eye((0.0, -0.45, 0.0), -0.25 * math.pi, eo),  # to its right (sector 3)
        pose_with_eye((-0.3, -0.3, 0.0), 0.0, eo),  # also to the right, but 0.42 m: not the nearest
        # tank 1: a fish where tank 0's observer would see it behind (sector 2), never seen by it
        pose_with_eye((-0.3, 0.0, 0.0), 0.0, eo),
        pose_with_eye((3.0, 3.0, 0.0), 0.0, eo),
        pose_with_eye((-3.0, 3.0, 0.0), 0.0, eo),
        pose_with_eye((3.0, -3.0, 0.0), 0.0, eo),
        pose_with_eye((-3.0, -3.0, 0.0), 0.0, eo),
    ])  # fmt: skip
    x, model = senses(scene, poses, tanks_of=5, device=device)
    reach = 2.0 * model.body_length
    # fish 3 at 0.45 m is farther than fish 4 at 0.42 m: fish 4 holds sector 3
    expect = [0.5 / reach, 0.5, 0.4 / reach, 1.0, 1.0, 0.0, math.hypot(0.3, 0.3) / reach, 0.0]
    np.testing.assert_allclose(x[0], expect, atol=2e-6)
    # tank 1's first fish has tank 0's fish all round it and its own tank mates out of range
    np.testing.assert_array_equal(x[5], [1.0, 0.0] * 4)


def test_a_neighbour_beyond_the_range_is_not_seen():
    scene = BASE.replace("sensor", neighbours=2, neighbour_range=1.0)
    eo = scene.sensor.eye_offset
    model_length = build_model(scene, "cpu").body_length
    poses = np.stack([pose_with_eye((0.0, 0.0, 0.0), 0.0, eo), pose_with_eye((1.01 * model_length, 0.0, 0.0), 0.0, eo)])
    x, _ = senses(scene, poses, tanks_of=2)
    np.testing.assert_array_equal(x[0], [1.0, 0.0, 1.0, 0.0])


def ray_rectangle(p, d, pose, size) -> float:
    """numpy: the distance along the ray ``p + t d`` to the plate of world pose ``pose`` [7]
    and size [3] (its mid-plane rectangle), inf if it misses."""
    c, q = pose[:3], pose[3:]
    n = quat_rotate(q, np.array([0.0, 1.0, 0.0]))
    dn = d @ n
    if abs(dn) < 1e-12:
        return np.inf
    t = (c - p) @ n / dn
    hit = p + t * d - c
    ok = abs(hit @ quat_rotate(q, np.array([1.0, 0.0, 0.0]))) <= size[0] / 2
    ok = ok and abs(hit @ quat_rotate(q, np.array([0.0, 0.0, 1.0]))) <= size[2] / 2
    return t if ok and t > 0 else np.inf


def test_the_range_rays_stop_at_walls_posts_spheres_and_other_fish(device):
    scene = BASE.replace("sensor", rays=3, ray_spread=math.pi, ray_range=1.5)
    scene = scene.replace("tank", walls="box", size=(2.0, 2.0, 0.4), centre=(0.0, 0.0, 0.0))
    eo = scene.sensor.eye_offset
    observer = pose_with_eye((0.0, 0.0, 0.0), 0.0, eo)
    far = pose_with_eye((0.7, -0.7, 0.0), 0.0, eo)  # a tank mate off every ray
    # rays right (-y), ahead (+x), left (+y): the walls at 1 m
    x, _ = senses(scene, np.stack([observer, far]), tanks_of=2, device=device)
    np.testing.assert_allclose(x[0], [1.0 / 1.5, 1.0 / 1.5, 1.0 / 1.5], rtol=1e-6)
    # a post ahead, a sphere to the right, a fish across the left ray
    scene = scene.replace("tank", cylinders=((0.5, 0.0, 0.1),), spheres=((0.0, -0.5, 0.0, 0.1),))
    crossing = pose_with_eye((-0.12, 0.3, 0.0), math.pi, eo)  # heading -x, its body across x = 0 at y ~ 0.3
    x, model = senses(scene, np.stack([observer, crossing]), tanks_of=2, device=device)
    state = model.state(2, fish_origin=np.stack([observer, crossing]))
    poses = state.world_poses()[1]
    p, d = np.zeros(3), np.array([0.0, 1.0, 0.0])
    fish_hit = min(ray_rectangle(p, d, poses[b], model.description.plate_size[b]) for b in range(model.plate_count))
    assert 0.25 < fish_hit < 0.35
    np.testing.assert_allclose(x[0], [0.4 / 1.5, 0.4 / 1.5, fish_hit / 1.5], rtol=1e-5)


def test_a_fish_alone_in_open_water_senses_nothing():
    scene = BASE.replace("sensor", neighbours=3, rays=2)
    eo = scene.sensor.eye_offset
    x, _ = senses(scene, pose_with_eye((0.0, 0.0, 0.0), 0.3, eo)[None], tanks_of=1)
    np.testing.assert_array_equal(x[0], [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0])
