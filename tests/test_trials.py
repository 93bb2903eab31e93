"""An evolution's trials in tanks: the posts between the eye and the light, collisions counted,
and the predator of the school scenes.

The posts are checked against their placement rules (on the line, within the span, apart,
clear of the eye, mirrored with mirrored lights, the held-out layouts never trained on); the
collision record against a fish driven into a post and the same fish with no post; the
predator's pursuit against the closed form of a point moving at its speed, and its attacks'
success against the confusion effect's 1 / n, measured over many tanks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from warpfish.baselines import Gait, controller_scene, gait_genome
from warpfish.brain import BrainConfig
from warpfish.errors import SceneError
from warpfish.evaluate import Evaluator, fitness_from
from warpfish.evolve import check_can_learn
from warpfish.lights import eye_at_rest, light_paths
from warpfish.scene import load_scene
from warpfish.tank import TankLayout
from warpfish.trials import (
    EYE_CLEARANCE,
    POST_GAP,
    Trials,
    held_out_trials,
    school_trials,
    training_trials,
    validation_trials,
)

OBSTACLES = load_scene("obstacle_seek.toml")
SCHOOL = load_scene("school.toml")
STRAIGHT = Gait(3.5, 1.0, 8.0)  # best_straight_gait's choice: 2.14 m in 12 s


def _line_frame(scene, light):
    eye, _ = eye_at_rest(scene)
    d = light[:2] - eye[:2]
    D = float(np.hypot(*d))
    return eye, d / D, D


def test_posts_lie_across_the_line_to_the_light_apart_and_clear_of_the_eye():
    t = OBSTACLES.tank
    for trials in [training_trials(OBSTACLES, 0, g, 4) for g in range(5)] + [held_out_trials(OBSTACLES)]:
        for light, posts in zip(trials.lights.start, trials.posts, strict=True):
            real = posts[posts[:, 2] > 0]
            assert t.obstacles[0] <= len(real) <= t.obstacles[1]
            eye, u, D = _line_frame(OBSTACLES, light)
            rel = real[:, :2] - eye[:2]
            along = rel @ u / D
            across = rel @ np.array([-u[1], u[0]])
            assert abs(across[0]) <= 0.5 * real[0, 2] + 1e-12  # the first on the line
            assert ((along >= t.obstacle_span[0]) & (along <= t.obstacle_span[1])).all()
            assert (real[:, 2] >= t.obstacle_radius[0]).all() and (real[:, 2] <= t.obstacle_radius[1]).all()
            assert (np.hypot(*rel.T) > real[:, 2] + EYE_CLEARANCE).all()
            for i in range(len(real)):
                for j in range(i):
                    assert math.dist(real[i, :2], real[j, :2]) > real[i, 2] + real[j, 2] + POST_GAP


def test_mirrored_lights_get_mirrored_posts_and_draws_are_reproducible():
    a, b = training_trials(OBSTACLES, 3, 7, 4), training_trials(OBSTACLES, 3, 7, 4)
    np.testing.assert_array_equal(a.posts, b.posts)
    assert not np.array_equal(a.posts, training_trials(OBSTACLES, 3, 8, 4).posts)
    eye, heading = eye_at_rest(OBSTACLES)
    for k in (0, 2):
        p, q = a.posts[k], a.posts[k + 1]
        mirrored = p.copy()
        mirrored[:, 1] = 2 * eye[1] - p[:, 1]  # the start heading is +X: mirror y about the eye's
        mirrored[p[:, 2] == 0] = 0.0
        np.testing.assert_allclose(q, mirrored, atol=1e-12)


def test_held_out_layouts_are_never_trained_on():
    held = {tuple(np.round(p.ravel(), 9)) for p in held_out_trials(OBSTACLES).posts}
    for g in range(40):
        for p in training_trials(OBSTACLES, 0, g, 4).posts:
            assert tuple(np.round(p.ravel(), 9)) not in held
    for p in validation_trials(OBSTACLES).posts:
        assert tuple(np.round(p.ravel(), 9)) not in held


def test_trials_refuse_a_light_outside_the_walls_and_a_post_on_the_eye():
    far = OBSTACLES.replace("light", distance=(0.9, 1.9))
    with pytest.raises(SceneError, match=r"\[light\] distance"):
        check_can_learn(far)
    near = OBSTACLES.replace("tank", obstacle_span=(0.1, 0.65))
    with pytest.raises(SceneError, match=r"\[tank\] obstacle_span"):
        check_can_learn(near)
    with pytest.raises(SceneError, match=r"\[tank\] fish"):
        check_can_learn(OBSTACLES.replace("tank", fish=4))


def _ahead_trials(scene, posts: list[list[float]]) -> Trials:
    """Two trials with the light 1 m straight ahead: the first with ``posts`` (x, y, r
    relative to the eye), the second with none."""
    eye, _ = eye_at_rest(scene)
    light = eye + [1.0, 0.0, 0.0]
    lights = light_paths(scene, np.tile(light, (2, 1)))
    t = scene.tank
    cyl = np.zeros((2, 3, 3))
    for i, (x, y, r) in enumerate(posts):
        cyl[0, i] = [eye[0] + x, eye[1] + y, r]
    return Trials(lights, TankLayout(1, t.walls, t.centre, t.size, cyl, np.zeros((2, 0, 4)), [0, 1]))


def test_a_fish_swimming_into_a_post_collides_and_one_with_none_does_not(device):
    ctrl = controller_scene(OBSTACLES).replace("evolution", episode_seconds=6.0)  # 1.1 m: short of the wall
    config = BrainConfig.from_scene(ctrl)
    ev = Evaluator(ctrl, 1, 2, device)
    genome = gait_genome(config, STRAIGHT)[None]
    r = ev.run(genome, _ahead_trials(ctrl, [[0.45, 0.0, 0.1]]), np.arange(2))
    assert r.collisions[0] >= 1 and r.contact_share[0] > 0.0
    assert 0.0 < r.deepest[0] < 2e-3  # m: the post pushes the fish out within 2 mm
    assert r.collisions[1] == 0 and r.contact_share[1] == 0.0 and r.deepest[1] == 0.0
    # the post cost it the light: the fish alone gets closer
    assert r.min_distance[1] < r.min_distance[0]
    # the penalty takes exactly its weight off the trial that collided, nothing off the other
    base = fitness_from(r, 1, "closest", 0.0)[0]
    pen = fitness_from(r, 1, "closest", 0.5)[0]
    np.testing.assert_allclose(base - pen, [0.5, 0.0])


def test_a_trials_result_does_not_depend_on_its_place_in_the_batch(device):
    ctrl = controller_scene(OBSTACLES)
    config = BrainConfig.from_scene(ctrl)
    genome = gait_genome(config, Gait(3.5, 0.7, 4.0, steer=4.5, avoid=4.0))[None]
    trials = held_out_trials(ctrl)[np.arange(4)]
    ev = Evaluator(ctrl, 1, 4, device)
    a = ev.run(genome, trials, np.arange(4))
    order = np.array([2, 0, 3, 1])
    b = ev.run(genome, trials[order], np.arange(4)[order])
    for key in ("min_distance", "collisions", "contact_share", "deepest"):
        np.testing.assert_array_equal(getattr(a, key)[order], getattr(b, key))


def test_the_rays_of_the_reactive_controller_steer_it_away_from_a_post(device):
    """A post just left of the line: the ray gain turns the fish right, off the post, where
    the same gait without it runs into the post."""
    ctrl = controller_scene(OBSTACLES)
    config = BrainConfig.from_scene(ctrl)
    ev = Evaluator(ctrl, 2, 1, device)
    genomes = np.stack([gait_genome(config, Gait(3.5, 0.7, 4.0, steer=0.0, avoid=a)) for a in (0.0, 8.0)])
    trials = _ahead_trials(ctrl, [[0.5, 0.04, 0.1]])
    r = ev.run(genomes, trials[np.array([0, 0])], np.arange(2))
    assert r.contact_share[1] < r.contact_share[0]


# -- the predator ---------------------------------------------------------------------------------
def _still_school(scene, tanks: int, starts: np.ndarray, predators: np.ndarray, seconds: float, device: str):
    """``tanks`` tanks of ``scene``'s fish held still (the zero genome, no drive, no water, no
    gravity: nothing moves them), fish frames at ``starts`` [tanks x fish, 7], the predators
    starting at ``predators`` [tanks, 3]: the Evaluator's result."""
    scene = scene.replace("water", enabled=False).replace("world", gravity=(0.0, 0.0, 0.0))
    scene = scene.replace("evolution", episode_seconds=seconds).replace("sensor", noise=0.0)
    per = scene.tank.fish
    layout = school_trials(scene, np.arange(tanks)).tanks
    lights = light_paths(scene, np.repeat(predators, per, axis=0))
    trials = Trials(lights, layout, starts, predators)
    ev = Evaluator(scene, 1, tanks, device)
    return ev, ev.run(np.zeros((1, ev.config.genome_size), np.float32), trials, np.arange(tanks * per), record=True)


def _pose(nose, heading=0.0):
    return [*nose, 0.0, 0.0, math.sin(0.5 * heading), math.cos(0.5 * heading)]


def test_the_predator_closes_in_at_its_speed_and_attacks_at_its_reach(device):
    scene = SCHOOL.replace("tank", fish=2).replace("predator", delay=0.5, rest=100.0, reach=0.1025)  # off the 5 mm grid
    eye_offset = scene.sensor.eye_offset
    starts = np.array([_pose([0.0, 0.0, -1.0]), _pose([0.0, 1.0, -1.0])])  # two fish facing +X
    start = np.array([[1.0, 0.0, -1.0]])  # 1.02 m from fish 0's eye (2 cm behind its nose)
    seconds = 6.0  # it reaches its target 4.6 s in
    ev, r = _still_school(scene, 1, starts, start, seconds, device)
    gap0 = 1.0 + eye_offset
    v, dt = scene.predator.speed, ev.brain.control_dt
    path = r.predator_path[:, 0]  # [steps + 1, 3]
    steps = np.arange(len(path))
    hunt = np.clip(steps - round(scene.predator.delay / dt), 0, None)
    # along -X at speed v from the delay on, until it reaches its target and attacks (then rests)
    near = gap0 - v * dt * hunt <= scene.predator.reach
    assert near.any()
    attack = int(np.argmax(near))
    expected = start[0, 0] - v * dt * hunt[: attack + 1]
    np.testing.assert_allclose(path[: attack + 1, 0], expected, atol=1e-5)
    np.testing.assert_allclose(path[:, 1:], np.tile(start[0, 1:], (len(path), 1)), atol=1e-6)
    np.testing.assert_allclose(path[attack:, 0], path[attack, 0], atol=1e-9)  # resting
    assert r.attacks.tolist() == [1, 0]  # one attack, on the nearest fish
    assert r.catches[0] == 1  # no tank mate within the confusion radius: caught for sure


@pytest.mark.parametrize("mates", [0, 1, 3])
def test_an_attack_succeeds_one_time_in_n_for_n_fish_round_the_target(mates):
    """200 tanks, the target with ``mates`` tank mates within the confusion radius: the share of
    attacks that catch is 1 / (mates + 1), within three binomial standard deviations."""
    tanks, per = 200, 4
    scene = SCHOOL.replace("tank", fish=per).replace("predator", delay=0.0, rest=100.0, reach=0.5)
    starts = []
    for _ in range(tanks):
        starts.append(_pose([0.0, 0.0, -1.0]))  # the target (all eyes 2 cm behind their noses)
        for j, angle in enumerate((math.pi / 2, -math.pi / 2, 0.75 * math.pi)):
            gap = 0.2 if j < mates else 0.6  # eye to eye: inside (0.2 m) or outside the 0.3 m radius
            starts.append(_pose([gap * math.cos(angle), gap * math.sin(angle), -1.0]))  # all facing +X
    predators = np.tile([[0.3, 0.0, -1.0]], (tanks, 1))
    _, r = _still_school(scene, tanks, np.array(starts), predators, 0.1, "cpu")
    attacks = r.attacks.reshape(tanks, per)
    assert (attacks[:, 0] == 1).all() and (attacks[:, 1:] == 0).all()
    rate = r.catches.reshape(tanks, per)[:, 0].mean()
    p = 1.0 / (mates + 1)
    assert abs(rate - p) <= 3.0 * math.sqrt(p * (1 - p) / tanks) + 1e-9


def test_school_trials_come_in_whole_tanks_and_held_out_tanks_are_their_own():
    t = training_trials(SCHOOL, 0, 0, 3)
    per = SCHOOL.tank.fish
    assert len(t) == 3 * per and t.tanks.tanks == 3 and t.predators.shape == (3, 3)
    two = t[np.arange(per, 3 * per)]
    np.testing.assert_array_equal(two.starts, t.starts[per:])
    with pytest.raises(ValueError, match="whole tanks"):
        t[np.arange(per + 1)]
    held = held_out_trials(SCHOOL)
    assert held.tanks.tanks == SCHOOL.light.held_out
    assert not set(held.tanks.index) & set(training_trials(SCHOOL, 0, 5, 4).tanks.index)
    # the predators start on the edge of the start region
    half = 0.5 * np.asarray(SCHOOL.tank.region[:2])
    rel = np.abs(held.predators[:, :2] - np.asarray(SCHOOL.tank.centre[:2]))
    np.testing.assert_allclose(np.max(rel / half, axis=1), 1.0)


def test_survival_is_one_less_the_catches_per_fish():
    from warpfish.evaluate import EpisodeResult

    z = np.zeros(8)
    r = EpisodeResult(z, z, z, z, np.zeros(8, bool), 0, 0.0, catches=np.array([0, 1, 0, 0, 2, 0, 0, 2]))
    f, unstable = fitness_from(r, 4, "survival")
    np.testing.assert_allclose(f, [0.75, 0.0])
    assert not unstable.any()


# -- the school's baselines and evaluation ---------------------------------------------------------
def test_the_zone_controller_turns_away_close_towards_far_and_away_from_the_predator():
    """numpy_forward of the zone genome: with nothing sensed it is the gait alone; a tank mate on
    the left inside the repulsion zone turns the fish right (every pair's output lower), one
    farther out turns it left, the predator on the left turns it right."""
    from warpfish.baselines import Zones, couzin_genome, couzin_scene
    from warpfish.brain import numpy_forward

    ctrl = couzin_scene(SCHOOL)
    config = BrainConfig.from_scene(ctrl)
    z = Zones(repulsion=0.2, repel=8.0, attract=1.5, align=2.0, flee=3.0)
    genome = couzin_genome(config, z)
    names = config.input_names()

    def out(**values) -> np.ndarray:
        x = np.zeros(config.n_inputs)
        for k in range(4):
            x[names.index(f"neighbour{k}_distance")] = 1.0  # none in range
        x[names.index("clock_sin")], x[names.index("clock_cos")] = 0.3, -0.95
        for name, v in values.items():
            x[names.index(name)] = v
        return numpy_forward(config, genome, x)[0]

    g = z.gait
    k = np.arange(config.pairs)
    gait = g.gain * (0.3 * np.cos(k * g.phase_lag) + 0.95 * np.sin(k * g.phase_lag))
    np.testing.assert_allclose(out(), np.tanh(gait), rtol=1e-6)  # the genome is float32
    assert (out(neighbour1_distance=0.05) < out()).all()  # close on the left: away (right)
    assert (out(neighbour3_distance=0.05) > out()).all()  # close on the right: away (left)
    assert (out(neighbour1_distance=0.6) > out()).all()  # farther on the left: towards it
    assert (out(left=0.8) < out()).all()  # the predator on the left: away from it
    assert (out(neighbour0_heading=0.5) > out()).all()  # a mate heading more to the left: align


def test_a_school_evaluation_measures_its_held_out_tanks(device):
    from warpfish.school import evaluate_school

    scene = SCHOOL.replace("evolution", episode_seconds=3.0).replace("light", held_out=2)
    genome = np.zeros(BrainConfig.from_scene(scene).genome_size, np.float32)
    r = evaluate_school(scene, genome, device, record=True)
    np.testing.assert_allclose(np.diff(r.time), 0.2)  # a frame every 10 control steps
    assert r.polarisation.shape == (len(r.time), 1, 2) and r.poses.shape[2] == 2 * scene.tank.fish
    assert (r.nnd[0] >= 0.9).all()  # the fish start one body length apart (body centres)
    assert (r.catches <= r.attacks).all()
    np.testing.assert_allclose(r.survival, 1.0 - r.catches / scene.tank.fish)


def test_schooled_is_an_ordered_end_at_a_real_schools_spacing():
    """Four tanks of known metrics: polarised at 1 BL, milling at 1.5 BL (schooled); polarised
    but packed at 0.3 BL, and polarised early but a swarm over the last quarter (not)."""
    from warpfish.school import NND_RANGE, SchoolResult, schooled

    frames = 12
    P, M, nnd = (np.zeros((frames, 1, 4)) for _ in range(3))
    P[:, 0] = [0.9, 0.1, 0.9, 0.9]
    M[:, 0] = [0.1, 0.9, 0.1, 0.1]
    nnd[:, 0] = [1.0, 1.5, 0.3, 1.0]
    P[-3:, 0, 3] = 0.1  # the last quarter: a swarm
    z = np.zeros((1, 4))
    r = SchoolResult(np.arange(frames) * 0.2, P, M, nnd, z, z, z, z.astype(bool), trials=None, fish=16)
    assert r.end_state()[0].tolist() == ["polarised", "milling", "polarised", "swarm"]
    assert schooled(r)[0].tolist() == [True, True, False, False]
    assert NND_RANGE == (0.5, 2.0)


def test_evolve_refuses_tanks_of_fish_without_a_predator_and_survival_without_one():
    with pytest.raises(SceneError, match=r"\[tank\] fish"):
        check_can_learn(SCHOOL.replace("predator", enabled=False).replace("evolution", fitness="closest"))
    with pytest.raises(SceneError, match=r"\[evolution\] fitness"):
        check_can_learn(SCHOOL.replace("evolution", fitness="closest"))
    with pytest.raises(SceneError, match=r"\[predator\] enabled"):
        check_can_learn(SCHOOL.replace("tank", fish=1, walls="none"))
    check_can_learn(SCHOOL)


@pytest.mark.parametrize(
    ("table", "values", "words"),
    [
        ("tank", {"obstacles": [3, 1]}, "[tank] obstacles"),
        ("tank", {"obstacles": [1, 9]}, "at most 8"),
        ("tank", {"obstacle_span": [0.2, 1.2]}, "[tank] obstacle_span"),
        ("tank", {"obstacle_radius": [0.1, 0.05]}, "[tank] obstacle_radius"),
        ("predator", {"speed": -0.1}, "[predator] speed"),
        ("evolution", {"contact_penalty": -1.0}, "[evolution] contact_penalty"),
    ],
)
def test_bad_tank_and_predator_keys_get_one_line(tmp_path, capsys, monkeypatch, table, values, words):
    import tomllib

    from helpers import ROOT, assert_one_line, run_cli

    data = tomllib.loads((ROOT / "scenes" / "school.toml").read_text())
    data[table].update(values)
    lines = []
    for t, keys in data.items():
        lines.append(f"[{t}]")
        lines += [f"{k} = {str(v).lower() if isinstance(v, bool) else repr(v).replace(chr(39), chr(34))}"
                  for k, v in keys.items()]  # fmt: skip
    (tmp_path / "bad.toml").write_text("\n".join(lines) + "\n")
    code, _, err = run_cli(["evolve", "bad.toml", "--out", "run"], tmp_path, capsys, monkeypatch)
    assert code == 2
    assert_one_line(err, words)
    assert not (tmp_path / "run").exists()


def test_a_schools_budget_counts_every_fish_of_its_tanks():
    """The memory check of an evolution and of a replay counts a school's tanks of fish, not
    one fish a trial: 16 times the episode's and the replay's fish of the same scene with one
    fish a trial (the genomes, the strategy and the record are the same)."""
    from warpfish.budget import evolution_need, replay_need

    school = SCHOOL.replace("evolution", population=64, trials=4)
    lone = school.replace("predator", enabled=False).replace("evolution", fitness="closest")
    per = school.tank.fish
    assert replay_need(school).host == pytest.approx(per * replay_need(lone).host, rel=1e-9)
    grown = evolution_need(school, "cpu", 1).host - replay_need(school).host
    alone = evolution_need(lone, "cpu", 1).host - replay_need(lone).host
    assert grown > 4 * alone  # the episode's fish dominate: 64 x 4 x 16 of them against 64 x 4
