"""Water: pressure drag against closed forms, terminal velocity, neutral buoyancy."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import plate_model, run, set_velocity

import warpfish


def test_plate_moving_normal_decelerates_as_closed_form(device):
    """v(t) = v0 / (1 + k v0 t), k = rho C_D S / (2 m), for a plate moving along its normal."""
    rho, cd = 1000.0, 1.98
    size = (0.06, 0.005, 0.1)
    model = plate_model(device, size, water={"density": rho, "drag_coefficient": cd, "friction_coefficient": 0.0})
    m = float(model.plate_mass.numpy()[0])
    S = size[0] * size[2]
    k = rho * cd * S / (2.0 * m)
    v0 = 0.2
    state = model.state()
    set_velocity(state, v=[0.0, v0, 0.0])  # plate normal = plate-frame y = world y here
    times, speeds = [], []
    run(model, state, 0.5, 1e-3, record=lambda s, t: (times.append(t), speeds.append(s.plate_v.numpy()[0, 0].copy())))
    speeds = np.asarray(speeds)
    expected = v0 / (1.0 + k * v0 * np.asarray(times))
    assert k * v0 * times[-1] > 5  # decelerated to a sixth: the drag really acted
    np.testing.assert_allclose(speeds[:, 1], expected, rtol=0.01)
    assert np.abs(speeds[:, [0, 2]]).max() < 1e-6  # no sideways force


def test_edgewise_plate_feels_only_skin_friction(device):
    """Moving along its length a plate feels 1/2 rho C_f (2 S) v^2, ~100x less than face-on."""
    rho, cf = 1000.0, 0.02
    size = (0.06, 0.005, 0.1)
    model = plate_model(device, size, water={"density": rho, "friction_coefficient": cf})
    m = float(model.plate_mass.numpy()[0])
    k = rho * cf * (2 * size[0] * size[2]) / (2.0 * m)
    v0 = 0.2
    state = model.state()
    set_velocity(state, v=[v0, 0.0, 0.0])
    state = run(model, state, 0.5, 1e-3)
    v = state.plate_v.numpy()[0, 0]
    np.testing.assert_allclose(v[0], v0 / (1 + k * v0 * 0.5), rtol=0.01)


def test_rotating_plate_is_resisted(device):
    """Spinning about its height axis the plate's angular velocity decays (drag torque)."""
    model = plate_model(device)
    state = model.state()
    set_velocity(state, w=[0.0, 0.0, 10.0])
    state = run(model, state, 0.2, 1e-3)
    w = state.plate_w.numpy()[0, 0]
    assert 0.0 < w[2] < 5.0
    np.testing.assert_allclose(state.plate_v.numpy()[0, 0], 0.0, atol=1e-6)  # a pure torque


def test_dense_plate_sinks_at_terminal_velocity(device):
    """A horizontal plate of density 1500 sinks at v_t = sqrt(2 (m - rho V) g / (rho C_D S)).

    At the scene's default substep (0.5 ms) the first-order splitting (gravity, then implicit
    drag) settles dt g' / 2 = 0.8 mm/s (0.5 %) under v_t; 1 % bounds it.
    """
    rho, cd, g = 1000.0, 1.98, 9.81
    size = (0.06, 0.005, 0.1)
    # plate normal (plate-frame y) turned onto world z: rotate +90 deg about x
    quat = (np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4))
    model = plate_model(
        device, size, density=1500.0, quat=quat, gravity=(0, 0, -g), water={"density": rho, "drag_coefficient": cd}
    )
    m = float(model.plate_mass.numpy()[0])
    V = float(model.plate_volume.numpy()[0])
    S = size[0] * size[2]
    vt = np.sqrt(2 * (m - rho * V) * g / (rho * cd * S))
    state = run(model, model.state(), 2.0, 5e-4)
    v = state.plate_v.numpy()[0, 0]
    np.testing.assert_allclose(-v[2], vt, rtol=0.01)
    assert abs(v[0]) < 1e-5 and abs(v[1]) < 1e-5


def test_neutral_fish_keeps_its_depth(device, make_scene):
    """The paper's fish (density = water) at rest keeps its depth to < 1 mm over 10 s."""
    scene = make_scene()
    model = warpfish.build_model(scene, 1, device)
    state = run(model, model.state(), 10.0, scene.solver.dt, iterations=scene.solver.iterations)
    z0 = model.rest_poses()[0, :, 2]
    z = state.positions()[0, :, 2]
    assert np.abs(z - z0).max() < 1e-3


@pytest.mark.parametrize("density", [900.0, 1100.0])
def test_fish_of_other_density_leaves_its_depth(make_scene, density):
    """Control for the test above: a fish lighter or heavier than water does move (by > 1 cm)."""
    scene = make_scene(body={"plate_density": density})
    model = warpfish.build_model(scene, 1, "cpu")
    state = run(model, model.state(), 2.0, scene.solver.dt, iterations=scene.solver.iterations)
    dz = state.positions()[0, :, 2].mean() - model.rest_poses()[0, :, 2].mean()
    assert abs(dz) > 0.01 and np.sign(dz) == (1 if density < 1000 else -1)


@pytest.mark.parametrize("added_mass", [False, True])
def test_a_plate_whose_axes_are_not_principal_takes_the_implicit_drag_step(device, added_mass):
    """One substep of a spinning, tumbling plate whose mesh is turned in its frame (its inertia
    has every off-diagonal entry, so the kernels take the general products and the drag's
    ``omega_y`` coupling): the velocities match a float64 reference of the step written the other
    way, ``(I + dt K A) y = dt K x``, ``x' = x - A y`` (the kernel solves ``(M + dt K) x' = M x``),
    after the explicit gyroscopic update, with skin friction on the tangential velocity, to
    float32 rounding (2e-6 relative)."""
    import trimesh

    from warpfish.scene import WaterSection

    size = np.array([0.06, 0.005, 0.1])
    axis = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    mesh = trimesh.creation.box(extents=size)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(0.4, axis))
    water = WaterSection(added_mass=added_mass)
    b = warpfish.ModelBuilder(gravity=(0.0, 0.0, 0.0), water=water)
    b.add_plate("P", tuple(size), 1000.0, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), mesh=mesh)
    model = b.finalize(device, 1)
    assert model.kernel_model.plate_principal.numpy()[0] == 0
    inertia = model.plate_body_inertia.numpy()[0].astype(np.float64)
    assert np.abs(inertia[0, 1]) > 1e-3 * inertia[0, 0] and np.abs(inertia[1, 2]) > 1e-3 * inertia[0, 0]
    inv_inertia = model.plate_body_inv_inertia.numpy()[0].astype(np.float64)
    inv_mass = model.plate_body_inv_mass.numpy()[0].astype(np.float64)
    v0 = np.array([0.05, 0.2, -0.03])
    w0 = np.array([3.0, -2.0, 6.0])
    state = model.state()
    set_velocity(state, v=v0, w=w0)
    dt = 1e-3
    state = run(model, state, dt, dt)

    # the reference: plate frame = world frame here; the explicit (gyroscopic) update, then the drag
    w = w0 + inv_inertia @ (-np.cross(w0, inertia @ w0)) * dt
    x = np.array([v0[1], w[0], w[2]])
    gl, wl = np.polynomial.legendre.leggauss(water.quadrature[0])
    gh, wh = np.polynomial.legendre.leggauss(water.quadrature[1])
    K = np.zeros((3, 3))
    for xa, wa in zip(0.5 * size[0] * gl, wl, strict=True):
        for zb, wb in zip(0.5 * size[2] * gh, wh, strict=True):
            c = 0.5 * water.density * water.drag_coefficient * 0.25 * wa * wb * size[0] * size[2]
            j = np.array([1.0, -zb, xa])
            K += c * abs(j @ x) * np.outer(j, j)
    A = np.zeros((3, 3))
    A[0, 0] = inv_mass[1]
    A[1:, 1:] = inv_inertia[np.ix_([0, 2], [0, 2])]
    y = np.linalg.solve(np.eye(3) + dt * K @ A, dt * K @ x)
    v = v0 - np.array([0.0, y[0] * inv_mass[1], 0.0])
    turn = inv_inertia[:, [0, 2]] @ y[1:]  # the drag's change of the spin, omega_y's through the couplings
    w = w - turn
    fc = 0.5 * water.density * water.friction_coefficient * 2.0 * size[0] * size[2]
    k = dt * fc * np.hypot(v[0], v[2])
    v = np.array([v[0] / (1.0 + k * inv_mass[0]), v[1], v[2] / (1.0 + k * inv_mass[2])])
    assert np.abs(turn[1]) > 1e-4 * np.abs(w).max()  # 50x the tolerance: the coupling is tested
    np.testing.assert_allclose(state.plate_v.numpy()[0, 0], v, rtol=2e-6, atol=1e-9)
    np.testing.assert_allclose(state.plate_w.numpy()[0, 0], w, rtol=2e-6, atol=1e-7)
