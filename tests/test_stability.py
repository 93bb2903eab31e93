"""The explicit spring step's stability bound (warpfish.stability): the closed form where there
is one, refused at the scene check, and real: inside it the fish stays finite, at twice the
substep (five times the stiffness) it blows up."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import run, set_velocity

import warpfish
from warpfish.analysis import joint_errors
from warpfish.builder import ModelBuilder
from warpfish.scene import SceneError, WaterSection
from warpfish.stability import spring_system

AIR = {"water": {"enabled": False}, "world": {"gravity": [0.0, 0.0, 0.0]}}  # the least damped case


def test_two_masses_and_a_spring_match_omega_dt_equals_two():
    """Two free plates joined at their centres by one undamped spring: omega = sqrt(k / mu),
    mu = m1 m2 / (m1 + m2), and symplectic Euler is stable exactly for omega dt < 2; with
    damping c the limit is the root of (omega dt)^2 + 2 (c / mu) dt = 4."""
    for c in (0.0, 0.5):
        b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
        a = b.add_plate("A", (0.06, 0.005, 0.1), 1000.0, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
        d = b.add_plate("B", (0.02, 0.005, 0.1), 1000.0, np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]))
        b.add_muscle(a, np.zeros(3), d, np.array([0.1, 0.0, 0.0]), 100.0, c)
        m1, m2 = 0.06 * 0.005 * 0.1 * 1000.0, 0.02 * 0.005 * 0.1 * 1000.0
        mu = m1 * m2 / (m1 + m2)
        w2, g = 100.0 / mu, c / mu
        expected = (-g + np.sqrt(g * g + 4.0 * w2)) / w2  # (w dt)^2 + 2 g dt = 4
        assert spring_system(b).max_dt() == pytest.approx(expected, rel=2e-3)


def test_the_paper_fish_bound_and_its_refusals(make_scene):
    scene = make_scene()
    system = spring_system(warpfish.fish_builder(scene))
    limit = system.max_dt()
    assert 4.0e-3 < limit < 4.25e-3  # 4.12 ms
    k_limit = system.max_scale(5e-4, "muscles", 0) * 100.0
    assert 25_000 < k_limit < 27_000  # 25,900 N/m at dt 0.5 ms
    make_scene(solver={"dt": 0.98 * limit})
    with pytest.raises(SceneError, match=rf"\[solver\] dt: .* stable only for dt < {limit * 1e3:.3g} ms"):
        make_scene(solver={"dt": 1.02 * limit})
    make_scene(muscles={"stiffness": 0.98 * k_limit})
    stiff = r"\[muscles\] stiffness: .* stable up to " + re.escape(f"{k_limit:.3g} N/m at this dt")
    with pytest.raises(SceneError, match=stiff):
        make_scene(muscles={"stiffness": 1.02 * k_limit})
    with pytest.raises(SceneError, match=r"\[joints\] hinge_stiffness: 10 N m/rad cannot be integrated"):
        make_scene(joints={"hinge_stiffness": 10.0})
    with pytest.raises(SceneError, match=r"\[solver\] dt"):  # simulate(dt=...) goes through the same check
        warpfish.simulate(warpfish.build_model(scene, "cpu"), scene, 0.1, dt=1.02 * limit)


def _kicked(scene, dt: float, seconds: float = 1.0, builder=None) -> tuple[float, float]:
    """(largest plate speed at the end, largest joint separation) after ``seconds`` of substeps
    ``dt`` from the rest pose with every plate kicked (0.1 m/s, 1 rad/s at most)."""
    model = (builder or warpfish.fish_builder(scene)).finalize("cpu")
    state = model.state()
    rng = np.random.default_rng(0)
    set_velocity(state, v=rng.uniform(-0.1, 0.1, (1, 12, 3)), w=rng.uniform(-1.0, 1.0, (1, 12, 3)))
    state = run(model, state, seconds, dt, iterations=scene.solver.iterations)
    q = state.plate_q.numpy().astype(np.float64)
    speed = float(np.linalg.norm(state.plate_v.numpy(), axis=-1).max())
    return speed, float(joint_errors(model, q[..., :3], q[..., 3:]).max())


def test_inside_the_dt_bound_the_fish_is_stable_and_at_twice_it_blows_up(make_scene):
    scene = make_scene(**AIR)
    limit = spring_system(warpfish.fish_builder(scene)).max_dt()
    speed, err = _kicked(make_scene(**AIR, solver={"dt": 0.98 * limit}), 0.98 * limit)
    # the kick's vibrations die away (what is left is the rigid motion it gave: 0.067 m/s at the
    # fastest plate after the first substep, 0.039 m/s measured after 1 s, 0.052 m/s with every
    # damping off), and the loop stays closed (measured 2.2e-8 m; 2.1e-6 m undamped)
    assert speed < 0.05 and err < 1e-7
    # driven, the square wave's jumps at every half beat at 8 times the scene's substep: still
    # finite, the joints open by 2.25 mm at most (measured) where they hold 1 um at 0.5 ms
    inside = make_scene(**AIR, solver={"dt": 0.98 * limit})
    traj = warpfish.simulate(warpfish.build_model(inside, "cpu"), inside, 1.0, fps=50.0)
    model = warpfish.build_model(inside, "cpu")
    assert np.isfinite(traj.plate_pos).all() and joint_errors(model, traj.plate_pos, traj.plate_quat).max() < 3e-3
    speed, _ = _kicked(scene, 2.0 * limit)  # the scene's own dt for the model; the step forced to 2x
    assert not np.isfinite(speed) or speed > 1e3


def test_inside_the_stiffness_bound_the_fish_is_stable_and_at_five_times_it_blows_up(make_scene):
    scene = make_scene(**AIR)
    k_limit = spring_system(warpfish.fish_builder(scene)).max_scale(5e-4, "muscles", 0) * 100.0
    inside = make_scene(**AIR, muscles={"stiffness": 0.98 * k_limit})
    speed, err = _kicked(inside, 5e-4)
    assert speed < 0.05 and err < 1e-7  # measured 0.038 m/s and 2.4e-8 m (the dt bound's test above)
    builder = warpfish.fish_builder(scene)  # beyond the scene check: the builder's springs set directly
    for mu in builder.muscles:
        mu["muscle_stiffness"] = 5.0 * k_limit
    speed, _ = _kicked(scene, 5e-4, builder=builder)
    assert not np.isfinite(speed) or speed > 1e3
