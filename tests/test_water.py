"""Water: pressure drag against closed forms, terminal velocity, neutral buoyancy."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import plate_model, run, set_velocity

import warpfish
from warpfish import ModelBuilder
from warpfish.geometry import quat_rotate
from warpfish.scene import WaterSection

IDENT = np.array([0.0, 0.0, 0.0, 1.0])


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


def _gauss_drag(size, water: dict | None = None) -> np.ndarray:
    """c_ab = 1/2 rho C_D w_a w_b L h / 4 [L, H] (kg/m) and the points x_a [L] (m) of the
    pressure drag's quadrature over a plate of ``size`` (length, thickness, height), from the
    ``[water]`` defaults (and ``water``), written out here."""
    from warpfish.scene import WaterSection

    w = WaterSection(**(water or {}))
    gl, wl = np.polynomial.legendre.leggauss(w.quadrature[0])
    _, wh = np.polynomial.legendre.leggauss(w.quadrature[1])
    c = 0.5 * w.density * w.drag_coefficient * 0.25 * np.outer(wl, wh) * size[0] * size[2]
    return c, 0.5 * size[0] * gl


def test_rotating_plate_decays_as_closed_form(device):
    """Spinning about its height axis the plate meets the drag -c_ab |x_a w| x_a w at each
    Gauss point, a torque -w |w| sum c_ab |x_a|^3 and no net force (the points are
    symmetric), so w(t) = w0 / (1 + k w0 t), k = sum c_ab |x_a|^3 / I_z: the closed form of the
    model's quadrature (the integral over the plate, rho C_D h (L/2)^4 / 4, is 0.9 % larger with
    4 points). The implicit step samples it exactly: measured to float32 rounding (8.5e-7)."""
    size = (0.06, 0.005, 0.1)
    model = plate_model(device, size)
    m = float(model.plate_mass.numpy()[0])
    inertia = m * (size[0] ** 2 + size[1] ** 2) / 12.0
    c, x = _gauss_drag(size)
    k = float((c * np.abs(x)[:, None] ** 3).sum()) / inertia
    w0 = 10.0
    state = model.state()
    set_velocity(state, w=[0.0, 0.0, w0])
    times, spins = [], []
    state = run(
        model, state, 0.2, 1e-3, record=lambda s, t: (times.append(t), spins.append(s.plate_w.numpy()[0, 0].copy()))
    )
    spins = np.asarray(spins)
    assert k * w0 * times[-1] > 1.0  # slowed to under half
    np.testing.assert_allclose(spins[:, 2], w0 / (1.0 + k * w0 * np.asarray(times)), rtol=2e-6)  # measured 8.5e-7
    np.testing.assert_allclose(spins[:, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(state.plate_v.numpy()[0, 0], 0.0, atol=1e-6)  # a pure torque: the centre stays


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
    model = warpfish.build_model(scene, device)
    state = run(model, model.state(), 10.0, scene.solver.dt, iterations=scene.solver.iterations)
    z0 = model.rest_poses()[0, :, 2]
    z = state.positions()[0, :, 2]
    assert np.abs(z - z0).max() < 1e-3


@pytest.mark.parametrize("density", [900.0, 1100.0])
def test_fish_of_other_density_leaves_its_depth(make_scene, density):
    """Control for the test above: a fish lighter or heavier than water does move (by > 1 cm)."""
    scene = make_scene(body={"plate_density": density})
    model = warpfish.build_model(scene, "cpu")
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
    model = b.finalize(device)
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


def test_a_plate_is_carried_up_to_the_current_s_speed(device):
    """A plate at rest face-on to a current U along its normal: the drag acts on the velocity
    relative to the water, u = v - U, u' = -k |u| u from u(0) = -U, so v(t) = U k U t / (1 + k U
    t) (k = rho C_D S / 2m) -- 94 % of U after 0.5 s -- and nothing moves it across the current.
    Measured to 4.7e-7 of U (float32)."""
    rho, cd, U = 1000.0, 1.98, 0.15
    size = (0.06, 0.005, 0.1)
    model = plate_model(device, size, water={"density": rho, "drag_coefficient": cd, "current": [0.0, U, 0.0]})
    k = rho * cd * size[0] * size[2] / (2.0 * float(model.plate_mass.numpy()[0]))
    times, speeds = [], []
    run(
        model,
        model.state(),
        0.5,
        1e-3,
        record=lambda s, t: (times.append(t), speeds.append(s.plate_v.numpy()[0, 0].copy())),
    )
    speeds, t = np.asarray(speeds), np.asarray(times)
    assert k * U * t[-1] > 10  # carried most of the way: 94 %
    np.testing.assert_allclose(
        speeds[:, 1], U * k * U * t / (1.0 + k * U * t), rtol=0, atol=2e-6 * U
    )  # measured 4.7e-7 U
    assert np.abs(speeds[:, [0, 2]]).max() < 1e-9


def test_a_swimmer_in_a_current_is_the_still_water_swimmer_carried_along(make_scene):
    """Galilean invariance of the water: the paper's fish swimming a travelling wave for 2 s in
    a current U (0.05, -0.03, 0) m/s, started moving with the water, is the fish swimming in
    still water from rest shifted by U t (0.12 m here, while it swims 0.11 m itself), to float32
    rounding (measured 1.3e-6 m; the orientations 6e-7)."""
    from warpfish.simulate import OpenLoopRun

    U = np.array([0.05, -0.03, 0.0])
    seconds = 2.0
    poses = []
    for current in (np.zeros(3), U):
        scene = make_scene(water={"current": current.tolist()},
                           drive={"waveform": "sine", "phase_lag": 1.0, "amplitude": 0.15})  # fmt: skip
        model = warpfish.build_model(scene, "cpu")
        swim = OpenLoopRun(model, scene, use_graph=False)
        set_velocity(swim.state, v=np.tile(current, (1, 12, 1)))
        swim.advance(int(round(seconds / swim.dt)))
        poses.append(swim.state.world_poses()[0])
    still, carried = poses
    assert np.abs(still[:, :3] - model.rest_poses()[0, :, :3]).max() > 0.1  # it swam
    np.testing.assert_allclose(carried[:, :3], still[:, :3] + U * seconds, rtol=0, atol=5e-6)  # measured 1.3e-6 m
    np.testing.assert_allclose(carried[:, 3:], still[:, 3:], rtol=0, atol=3e-6)  # measured 6.4e-7


def test_the_implicit_drag_is_stable_at_any_step(device):
    """The drag's backward-Euler step at dt = 0.5 s, 1,000 times the scene's: a plate moving
    along its normal at 0.2 m/s (dt k v = 3.3, where an explicit step would reverse the flow
    and diverge) follows v_n = v0 / (1 + k v0 n dt), the closed form sampled at the steps
    (1/v grows by dt k each step; measured to float32 rounding, 2e-7); a plate spinning about
    its height axis at 10 rad/s follows w_n = w0 / (1 + k_r w0 n dt) likewise, never turning
    back. (A tumbling plate's spin about its normal, which no drag resists, is the explicit
    gyroscopic step's at such a dt: not the drag's, not checked here.)"""
    size = (0.06, 0.005, 0.1)
    dt, steps = 0.5, 20
    model = plate_model(device, size, water={"friction_coefficient": 0.0})
    m = float(model.plate_mass.numpy()[0])
    k = 1000.0 * 1.98 * size[0] * size[2] / (2.0 * m)
    c, x = _gauss_drag(size)
    k_spin = float((c * np.abs(x)[:, None] ** 3).sum()) / (m * (size[0] ** 2 + size[1] ** 2) / 12.0)
    n = np.arange(1, steps + 1)
    for v0, w0, axis, k_axis, x0 in (([0.0, 0.2, 0.0], [0.0, 0.0, 0.0], 1, k, 0.2),
                                     ([0.0, 0.0, 0.0], [0.0, 0.0, 10.0], 2, k_spin, 10.0)):  # fmt: skip
        assert dt * k_axis * x0 > 3.0
        state = model.state()
        set_velocity(state, v=v0, w=w0)
        seen: list[np.ndarray] = []

        def record(s, t, seen=seen):
            seen.append(np.concatenate([s.plate_v.numpy()[0, 0], s.plate_w.numpy()[0, 0]]).astype(np.float64))

        run(model, state, steps * dt, dt, record=record)
        seen = np.asarray(seen)
        moving = seen[:, axis] if w0[2] == 0.0 else seen[:, 3 + axis]
        np.testing.assert_allclose(moving, x0 / (1.0 + k_axis * x0 * n * dt), rtol=1e-6)  # measured 2e-7, 3.7e-7
        others = np.delete(seen, axis if w0[2] == 0.0 else 3 + axis, axis=1)
        assert np.abs(others).max() < 1e-8  # measured 6e-10


def test_with_the_water_off_a_plate_falls_freely(device):
    """``[water] enabled = false`` (the paper's in-air experiment) takes the buoyancy and the
    drag away: a plate of the water's density, which floats in water (measured 0 m/s), falls
    at g, v = g t (the substeps integrate a constant force exactly: measured to 6.6e-7, the
    float32 sum of 200 steps)."""
    g, seconds = 9.81, 0.1
    speeds = []
    for water in ({"enabled": False}, {}):
        model = plate_model(device, density=1000.0, gravity=(0.0, 0.0, -g), water=water)
        speeds.append(run(model, model.state(), seconds, 5e-4).plate_v.numpy()[0, 0].astype(np.float64))
    in_air, in_water = speeds
    np.testing.assert_allclose(in_air, [0.0, 0.0, -g * seconds], rtol=2e-6, atol=1e-12)
    assert np.abs(in_water).max() < 1e-6


def test_buoyancy_off_the_centre_of_mass_turns_a_plate(device):
    """The kernel applies the buoyancy at each plate's centre of buoyancy (``plate_cob``, plate
    frame; the builder's uniform plates have it at the centre of mass, so set here by hand): a
    neutral plate (no net force: it stays put, measured 0 m/s) with its centre of buoyancy 1 cm
    off along its length, its normal, or (turned on its side) its height axis, feels the torque
    R c x rho V g and spins up at I_world^-1 tau t from rest: about its normal, which no drag
    resists, exactly (measured 1.8e-7 after 2 ms); about its length axis 0.13 % slower
    (measured: the pressure drag on the roll, ~w^2)."""
    g, seconds = 9.81, 0.002
    b = ModelBuilder(gravity=(0.0, 0.0, -g), water=WaterSection())
    on_side = np.array([np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)])  # +90 deg about x
    for i, q in enumerate((IDENT, IDENT, on_side)):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array([0.2 * i, 0.0, 0.0]), q)
    model = b.finalize(device)
    cob = 0.01 * np.eye(3)
    model.plate_cob.assign(cob.astype(np.float32))
    quat = model.state().plate_q.numpy()[0, :, 3:].astype(np.float64)
    lift = np.outer(1000.0 * g * model.plate_volume.numpy().astype(np.float64), [0.0, 0.0, 1.0])
    torque = np.cross(quat_rotate(quat, cob), lift)  # N m, world
    rot = np.stack([np.column_stack([quat_rotate(q, e) for e in np.eye(3)]) for q in quat])
    inertia = rot @ model.plate_inertia.numpy().astype(np.float64) @ np.transpose(rot, (0, 2, 1))
    expected = np.linalg.solve(inertia, torque[..., None])[..., 0] * seconds
    state = run(model, model.state(), seconds, 5e-4)
    w = state.plate_w.numpy()[0].astype(np.float64)
    assert np.all(np.abs(expected).max(axis=1) > 0.05)  # rad/s: every plate is turned
    np.testing.assert_allclose(w[0], expected[0], rtol=1e-5, atol=1e-9)  # about the normal: measured 1.8e-7
    np.testing.assert_allclose(w[1:], expected[1:], rtol=3e-3, atol=1e-9)  # the roll: measured -1.25e-3
    assert np.abs(state.plate_v.numpy()).max() < 1e-9  # neutral: no net force (measured 0)
