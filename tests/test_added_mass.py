"""Added mass: the first response to a force along and across the plate, the model's values,
and stability when the water carried outweighs the plate a hundredfold."""

from __future__ import annotations

import numpy as np
from helpers import plate_model, run, set_velocity

import warpfish
from warpfish.analysis import mechanical_energy
from warpfish.simulate import OpenLoopRun

SIZE = (0.06, 0.005, 0.1)  # length, thickness, height (m)
RHO = 1000.0
FLAT = (np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4))  # plate normal (plate y) onto world z
CA = 0.5  # the scenes' added-mass coefficient (fukumoto2009.toml: each of a section's two walls carries half)
ADDED = {"density": RHO, "added_mass": True, "added_mass_coefficient": CA}


def _early_acceleration(device, quat, water, density=1500.0, g=9.81, dt=5e-4, steps=4) -> tuple[float, float, float]:
    """(measured vertical acceleration, net force (m - rho V) g, plate mass) after ``steps``
    substeps from rest: gravity minus buoyancy is the known force."""
    model = plate_model(device, SIZE, density=density, quat=quat, gravity=(0, 0, -g), water=water)
    m = float(model.plate_mass.numpy()[0])
    force = (m - RHO * float(model.plate_volume.numpy()[0])) * g
    state = run(model, model.state(), steps * dt, dt)
    return -float(state.plate_v.numpy()[0, 0, 2]) / (steps * dt), force, m


def test_model_carries_the_strip_theory_added_mass(device):
    model = plate_model(device, SIZE, water=ADDED)
    a, L = 0.5 * SIZE[2], SIZE[0]
    m_a = CA * RHO * np.pi * a**2 * L
    np.testing.assert_allclose(model.plate_added_mass, [m_a], rtol=1e-12)
    np.testing.assert_allclose(model.plate_added_inertia[0], [CA * RHO * np.pi * a**4 * L / 8, 0.0, m_a * L**2 / 12])
    m = float(model.plate_mass.numpy()[0])
    np.testing.assert_allclose(model.plate_body_inv_mass.numpy()[0], [1 / m, 1 / (m + m_a), 1 / m], rtol=1e-6)
    off = plate_model(device, SIZE, water={"added_mass": False})
    assert off.plate_added_mass[0] == 0.0
    np.testing.assert_allclose(off.plate_body_inertia.numpy(), off.plate_inertia.numpy())


def test_pushed_along_its_normal_a_plate_accelerates_as_m_plus_added_mass(device):
    """(m + m_a) a = F at first (drag ~ v^2 is still negligible after 2 ms)."""
    a, F, m = _early_acceleration(device, FLAT, ADDED)
    m_a = CA * RHO * np.pi * (0.5 * SIZE[2]) ** 2 * SIZE[0]
    assert m_a > 5 * m
    np.testing.assert_allclose(a, F / (m + m_a), rtol=0.01)
    # without added mass the same plate accelerates ~6x faster
    a_off, _, _ = _early_acceleration(device, FLAT, {"density": RHO, "added_mass": False})
    np.testing.assert_allclose(a_off, F / m, rtol=0.01)


def test_pushed_along_its_height_a_plate_accelerates_as_its_own_mass(device):
    """Tangential motion carries no added mass: m a = F (the plate stands upright, falls edgewise)."""
    a, F, m = _early_acceleration(device, (0.0, 0.0, 0.0, 1.0), ADDED)
    np.testing.assert_allclose(a, F / m, rtol=0.01)


def test_added_mass_slows_the_decay_of_normal_motion(device):
    """Drag on a plate moving normal to itself: v(t) = v0 / (1 + k v0 t) with k = rho C_D S /
    (2 (m + m_a)): the carried water makes the plate coast ~9x longer."""
    water = dict(ADDED, drag_coefficient=1.98, friction_coefficient=0.0)
    model = plate_model(device, SIZE, water=water)
    m = float(model.plate_mass.numpy()[0]) + float(model.plate_added_mass[0])
    k = RHO * 1.98 * SIZE[0] * SIZE[2] / (2.0 * m)
    state = model.state()
    set_velocity(state, v=[0.0, 0.2, 0.0])
    state = run(model, state, 2.0, 1e-3)
    np.testing.assert_allclose(state.plate_v.numpy()[0, 0, 1], 0.2 / (1 + k * 0.2 * 2.0), rtol=0.01)


def test_fish_100x_lighter_than_its_added_mass_loses_energy_steadily(device, make_scene):
    """Plates of density 157 kg/m^3 (m_a / m = 100), no gravity, at the scene's dt: after the
    drive stops, the mechanical energy (plates + carried water + springs) never grows."""
    density = np.pi * SIZE[2] * RHO / (4 * SIZE[1]) / 100.0
    scene = make_scene(
        body={"plate_density": density},
        water={"added_mass": True, "added_mass_coefficient": 1.0},
        world={"gravity": [0.0, 0.0, 0.0]},
        drive={"waveform": "sine", "frequency": 3.0, "phase_lag": 0.8},
    )
    model = warpfish.build_model(scene, device)
    ratio = model.plate_added_mass / model.plate_mass.numpy()
    np.testing.assert_allclose(ratio, 100.0, rtol=1e-3)
    run_ = OpenLoopRun(model, scene)
    run_.advance(int(0.5 / run_.dt))  # 0.5 s of drive puts energy in
    state = run_.state
    dt, it = scene.solver.dt, scene.solver.iterations

    def energy(s) -> float:
        q = s.plate_q.numpy().astype(np.float64)[0]
        v, w = s.plate_v.numpy().astype(np.float64)[0], s.plate_w.numpy().astype(np.float64)[0]
        return float(mechanical_energy(model, q[:, :3], q[:, 3:], v, w))

    energies = [energy(state)]
    run(model, state, 1.5, dt, record=lambda s, t: energies.append(energy(s)), iterations=it)
    e = np.asarray(energies)
    assert np.isfinite(e).all() and e[0] > 1e-3
    # the explicit spring step lets the energy wobble by O(dt) (0.1 % here), never grow:
    assert e.max() <= 1.005 * e[0], e.max() / e[0]
    windows = e[1:].reshape(15, -1).max(axis=1)  # the peak of every 0.1 s falls
    assert (np.diff(windows) < 0).all(), windows
    assert e[-1] < 0.1 * e[0]  # and the water does take it out
