"""Every physical constant of the paper's scene at the strength the scene gives it: the path
from the scene file to the model's arrays against closed forms, and the dynamics each constant
sets (a damped spring's and a damped hinge's ring-down, a fish's first fall) against their
closed forms, so that a constant zeroed or doubled anywhere on its way fails here. The water's
own constants (drag and friction coefficients, the current, added mass) have their closed-form
dynamics in test_water.py and test_added_mass.py, the eye's and the brain's in test_brain.py."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ring_down, run

import warpfish
from warpfish import ModelBuilder
from warpfish.geometry import quat_rotate
from warpfish.scene import WaterSection

IDENT = np.array([0.0, 0.0, 0.0, 1.0])


def test_the_scene_s_constants_reach_the_model(make_scene):
    """The paper's fish (with added mass and a current switched on, at the scenes' C_a = 0.5):
    every plate's mass is its density times its box, every hinge and muscle carries the
    scene's stiffness and damping, and the kernel's drag, friction and added-mass arrays are
    the closed forms 1/2 rho C_D w_a w_b L h / 4 at the Gauss points, 1/2 rho C_f (2 L h) and
    C_a rho pi (h/2)^2 L, computed here from the scene's numbers alone."""
    current = [0.03, -0.02, 0.01]
    scene = make_scene(water={"added_mass": True, "current": current})
    b, jt, mu, w = scene.body, scene.joints, scene.muscles, scene.water
    model = warpfish.build_model(scene, "cpu")
    length = np.concatenate([b.plate_widths, b.plate_widths])  # left side, then the right
    h, t = b.plate_height, b.plate_thickness
    np.testing.assert_allclose(model.plate_mass.numpy(), b.plate_density * length * t * h, rtol=1e-6)
    np.testing.assert_allclose(model.plate_volume.numpy(), length * t * h, rtol=1e-6)
    hinge = model.joint_type.numpy() == warpfish.model.JOINT_HINGE
    assert hinge.sum() == 10
    np.testing.assert_array_equal(model.joint_stiffness.numpy()[hinge], np.float32(jt.hinge_stiffness))
    np.testing.assert_array_equal(model.joint_damping.numpy()[hinge], np.float32(jt.hinge_damping))
    np.testing.assert_array_equal(model.muscle_stiffness.numpy(), np.float32(mu.stiffness))
    np.testing.assert_array_equal(model.muscle_damping.numpy(), np.float32(mu.damping))
    assert model.gravity == tuple(scene.world.gravity) == (0.0, 0.0, -9.81)
    k = model.kernel_model
    np.testing.assert_allclose(np.array(k.water_current), current, rtol=1e-7)
    gl, wl = np.polynomial.legendre.leggauss(w.quadrature[0])
    gh, wh = np.polynomial.legendre.leggauss(w.quadrature[1])
    drag = 0.5 * w.density * w.drag_coefficient * 0.25 * np.einsum("a,b,p->pab", wl, wh, length * h)
    np.testing.assert_allclose(k.drag_coefficient.numpy(), drag, rtol=1e-6)
    np.testing.assert_allclose(k.drag_length.numpy(), 0.5 * np.outer(length, gl), rtol=1e-6)
    np.testing.assert_allclose(k.drag_height.numpy(), np.tile(0.5 * h * gh, (12, 1)), rtol=1e-6)
    friction = 0.5 * w.density * w.friction_coefficient * 2 * length * h
    np.testing.assert_allclose(k.friction_coefficient.numpy(), friction, rtol=1e-6)
    assert w.added_mass_coefficient == 0.5
    np.testing.assert_allclose(model.plate_added_mass, 0.5 * w.density * np.pi * (h / 2) ** 2 * length, rtol=1e-12)
    assert k.water_density == w.density == 1000.0


def _spring_pair(device: str, stiffness: float, damping: float):
    """Plates A (60 mm) and B (90 mm) of 0.5 x 10 cm in air, without gravity, their centres
    joined by one muscle of natural length 90 mm, B released 1 cm beyond it along y; returns
    the model and the reduced mass (kg) from the plates' dimensions."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    a = b.add_plate("A", (0.06, 0.005, 0.1), 1000.0, np.zeros(3), IDENT)
    c = b.add_plate("B", (0.09, 0.005, 0.1), 1000.0, np.array([0.0, 0.1, 0.0]), IDENT)
    b.add_muscle(a, np.zeros(3), c, np.array([0.0, 0.1, 0.0]), stiffness, damping, natural_length=0.09)
    m1, m2 = 1000.0 * 0.06 * 0.005 * 0.1, 1000.0 * 0.09 * 0.005 * 0.1
    return b.finalize(device), m1 * m2 / (m1 + m2)


def test_a_damped_muscle_spring_rings_down_at_the_closed_form_rate(device, paper_raw):
    """The paper's muscle (k = 100 N/m, c = 0.1 N s/m) between two free plates: the gap obeys
    mu x'' + c x' + k x = 0, so its peaks fall as exp(-c t / (2 mu)) (2.778 /s) and it rings at
    sqrt(k / mu - (c / 2 mu)^2) (74.48 rad/s), mu = m1 m2 / (m1 + m2) = 18 g. At the scene's dt
    (0.5 ms) the rate is measured 0.14 % over, the frequency 0.08 % over (first order in dt:
    0.03 % and 0.01 % at 0.1 ms)."""
    k, c = paper_raw["muscles"]["stiffness"], paper_raw["muscles"]["damping"]
    assert (k, c) == (100.0, 0.1)
    model, mu = _spring_pair(device, k, c)
    gaps, times = [], []

    def record(s, t):
        p = s.plate_q.numpy()[0, :, :3]
        gaps.append(p[1, 1] - p[0, 1] - 0.09)
        times.append(t)

    run(model, model.state(), 1.0, paper_raw["solver"]["dt"], record=record)
    rate, omega, peaks = ring_down(np.asarray(times), np.asarray(gaps))
    gamma = c / (2.0 * mu)
    assert peaks >= 10
    np.testing.assert_allclose(rate, gamma, rtol=5e-3)  # measured +0.14 %
    np.testing.assert_allclose(omega, np.sqrt(k / mu - gamma**2), rtol=3e-3)  # measured +0.08 %


def _hinge_pair(device: str, stiffness: float, damping: float, opening: float = 1.0):
    """Two equal plates (60 x 5 x 100 mm) end to end along x in air, without gravity, joined
    at the origin by a hinge about z; set opening symmetrically at ``opening`` rad/s (each
    plate turning about the hinge at half of it, in opposite senses). Returns the model, the
    state, and the moment of inertia (kg m^2) of one plate about its own z axis."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    length = 0.06
    b.add_plate("A", (length, 0.005, 0.1), 1000.0, np.array([-length / 2, 0.0, 0.0]), IDENT)
    b.add_plate("B", (length, 0.005, 0.1), 1000.0, np.array([length / 2, 0.0, 0.0]), IDENT)
    b.add_joint("hinge", 0, 1, np.zeros(3), (0.0, 0.0, 1.0), stiffness, damping)
    model = b.finalize(device)
    state = model.state()
    w = np.array([[0.0, 0.0, -opening / 2], [0.0, 0.0, opening / 2]])
    r = np.array([[-length / 2, 0.0, 0.0], [length / 2, 0.0, 0.0]])
    state.plate_w.assign(w[None].astype(np.float32))
    state.plate_v.assign(np.cross(w, r)[None].astype(np.float32))
    m = 1000.0 * length * 0.005 * 0.1
    return model, state, m * (length**2 + 0.005**2) / 12.0


def test_a_damped_hinge_rings_down_at_the_closed_form_rate(device, paper_raw):
    """The paper's hinge (k = 0.005 N m/rad, c = 5e-5 N m s/rad) between two equal free plates
    opened symmetrically: the centres stay put and each plate turns by theta / 2 about its own,
    so (I / 2) theta'' + c theta' + k theta = 0 (I one plate's moment about its centre): the
    peaks of the angle fall as exp(-c t / I) (5.517 /s) and it rings at sqrt(2 k / I - (c /
    I)^2) (32.76 rad/s). At the scene's dt the rate is measured 0.28 % over, the frequency
    0.13 % over (first order in dt: 0.05 % and 0.03 % at 0.1 ms)."""
    k, c = paper_raw["joints"]["hinge_stiffness"], paper_raw["joints"]["hinge_damping"]
    assert (k, c) == (0.005, 5e-5)
    model, state, inertia = _hinge_pair(device, k, c)
    angles, times = [], []

    def record(s, t):
        x = quat_rotate(s.plate_q.numpy()[0, :, 3:].astype(np.float64), np.array([1.0, 0.0, 0.0]))
        yaw = np.arctan2(x[:, 1], x[:, 0])
        angles.append(yaw[1] - yaw[0])
        times.append(t)

    run(model, state, 1.0, paper_raw["solver"]["dt"], record=record)
    rate, omega, peaks = ring_down(np.asarray(times), np.asarray(angles))
    assert peaks >= 4 and max(angles) > 0.02  # rad: it swings
    np.testing.assert_allclose(rate, c / inertia, rtol=1e-2)  # measured +0.28 %
    np.testing.assert_allclose(omega, np.sqrt(2 * k / inertia - (c / inertia) ** 2), rtol=5e-3)  # measured +0.13 %


@pytest.mark.parametrize("density", [900.0, 1100.0])
def test_a_fish_denser_or_lighter_than_water_starts_to_sink_or_rise_as_the_closed_form(make_scene, density):
    """The paper's fish (upright plates: vertical motion is edgewise, drag-free but for skin
    friction) released from rest with plates of another density: for its first 10 ms it
    accelerates at g (rho_p - rho_w) / rho_p (-0.892 m/s^2 at 1100 kg/m^3, +1.090 at 900):
    gravity (the scene's), the plates' density and the water's through the buoyancy. Measured
    within 1.7e-4 of it (skin friction's share at 9 mm/s)."""
    scene = make_scene(body={"plate_density": density})
    model = warpfish.build_model(scene, "cpu")
    seconds = 0.01
    state = run(model, model.state(), seconds, scene.solver.dt, iterations=scene.solver.iterations)
    mass = model.plate_mass.numpy().astype(np.float64)
    vz = (mass * state.plate_v.numpy()[0, :, 2]).sum() / mass.sum()
    g, rho = scene.world.gravity[2], scene.water.density
    np.testing.assert_allclose(vz / seconds, g * (density - rho) / density, rtol=5e-4)


def test_muscle_damping_dissipates_c_times_the_squared_rate_of_stretch(make_scene):
    """The paper's fish in air, without gravity or hinge damping, released from a bent pose
    (two muscles shortened): only the muscles' dampers take energy out, at the rate c sum_i
    (dL_i/dt)^2, L_i each muscle's anchor-to-anchor length. Over 1 s the mechanical energy
    falls by that integral (from the lengths at every substep) to 1.3e-4 of it (measured: 8.001
    mJ against 8.000 mJ dissipated, two thirds of the 12.2 mJ stored), and within 0.73 % of the
    stored energy at every substep (the explicit step's wobble, halved at half the dt). It
    holds only if the damper acts on the true rate of stretch, the anchors' velocities
    included."""
    from warpfish.analysis import mechanical_energy, muscle_lengths

    scene = make_scene(water={"enabled": False}, world={"gravity": [0.0, 0.0, 0.0]}, joints={"hinge_damping": 0.0})
    model = warpfish.build_model(scene, "cpu")
    state, control = model.state(), model.control()
    rest = control.muscle_rest_length.numpy()
    rest[0, 0] *= 0.85
    rest[0, 2] *= 0.9
    control.muscle_rest_length.assign(rest)
    dt = scene.solver.dt
    energies, lengths = [], []

    def record(s, t=0.0):
        p = s.world_poses()
        v, w = s.plate_v.numpy().astype(np.float64), s.plate_w.numpy().astype(np.float64)
        energies.append(float(mechanical_energy(model, p[..., :3], p[..., 3:], v, w, rest)[0]))
        lengths.append(muscle_lengths(model, p[..., :3], p[..., 3:])[0])

    record(state)
    run(model, state, 1.0, dt, control=control, record=record, iterations=scene.solver.iterations)
    energy, rate = np.asarray(energies), np.diff(np.asarray(lengths), axis=0) / dt
    dissipated = np.cumsum(scene.muscles.damping * (rate**2).sum(axis=1) * dt)
    assert dissipated[-1] > 0.5 * energy[0] > 5e-3  # J: most of the 12.2 mJ stored goes
    np.testing.assert_allclose(energy[0] - energy[-1], dissipated[-1], rtol=2e-3)  # measured 1.3e-4
    assert np.abs(energy[0] - energy[1:] - dissipated).max() < 0.015 * energy[0]  # measured 0.73 %
