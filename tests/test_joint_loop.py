"""The direct joint solve's layout (``warpfish.joint_loop``) and the solve on a chain: the loop
of the paper's fish walked once round, an open chain closed and conserving, and the joint
graphs the solve cannot take refused with one clear message."""

from __future__ import annotations

import numpy as np
import pytest

import warpfish
from warpfish import ModelBuilder, XPBDSolver
from warpfish.analysis import joint_errors
from warpfish.geometry import quat_rotate
from warpfish.scene import WaterSection

IDENT = np.array([0.0, 0.0, 0.0, 1.0])


def test_the_paper_fish_is_walked_once_round_its_loop(make_scene):
    """Every plate once, every joint once; consecutive loop joints share their plate, and each
    loop joint's two anchors, taken to the fish frame from their own plates, meet at rest."""
    model = warpfish.build_model(make_scene(), 1, "cpu")
    loop = model.joint_loop
    assert sorted(loop.plate) == list(range(12)) and sorted(loop.joint) == list(range(12))
    rest = model.plate_rest
    for k in range(12):
        a, b = loop.plate[k], loop.plate[(k + 1) % 12]
        pa = rest[a, :3] + quat_rotate(rest[a, 3:], loop.anchor_a[k])
        pb = rest[b, :3] + quat_rotate(rest[b, 3:], loop.anchor_b[k])
        np.testing.assert_allclose(pa, pb, atol=1e-8)  # m: the anchors are stored in float32
    axes = quat_rotate(rest[:, 3:], loop.plate_axis)
    np.testing.assert_allclose(axes, np.broadcast_to(axes[0], axes.shape), atol=1e-7)


def _chain(device, n: int = 3, stiffness: float = 0.005, axis=(0.0, 0.0, 1.0)):
    """``n`` plates end to end along x, joined by hinges at their touching ends (no water, no
    gravity, no damping)."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    length = 0.06
    for i in range(n):
        b.add_plate(f"P{i}", (length, 0.005, 0.1), 1000.0, np.array([i * length, 0.0, 0.0]), IDENT)
    for i in range(n - 1):
        b.add_joint("hinge", i, i + 1, np.array([(i + 0.5) * length, 0.0, 0.0]), axis, stiffness, 0.0)
    return b.finalize(device, 1)


def test_a_hinged_chain_stays_closed_and_keeps_its_energy_and_momentum(device):
    """Three plates hinged end to end, the outer two spun in opposite senses (unequally) about the hinge
    axis: over 1 s at dt 0.5 ms the hinges stay closed to float32 rounding, and the energy
    (kinetic + hinge springs) and angular momentum that the first substep leaves are kept."""
    model = _chain(device)
    assert list(model.joint_loop.plate) == [0, 1, 2]  # walked from the lower end
    state = model.state()
    w = np.zeros((1, 3, 3))
    w[0, 0, 2], w[0, 2, 2] = 3.0, -1.0
    state.plate_w.assign(w.astype(np.float32))
    solver = XPBDSolver(model, 1)
    dt = 5e-4
    solver.simulate(state, state, model.control(), dt, 1)  # the first substep projects onto the joints

    def energy_and_momentum():
        p = state.world_poses()[0]
        v = state.plate_v.numpy()[0].astype(np.float64)
        omega = state.plate_w.numpy()[0].astype(np.float64)
        mass = model.plate_mass.numpy().astype(np.float64)
        inertia = model.plate_inertia.numpy().astype(np.float64)  # plate frames = world at rest (about z)
        spin = np.einsum("pij,pj->pi", inertia, omega)  # the plates turn about z only
        kinetic = 0.5 * (mass * (v**2).sum(1)).sum() + 0.5 * (omega * spin).sum()
        angle = np.arctan2(
            quat_rotate(p[:, 3:], np.array([1.0, 0.0, 0.0]))[:, 1],
            quat_rotate(p[:, 3:], np.array([1.0, 0.0, 0.0]))[:, 0],
        )
        springs = 0.5 * 0.005 * (np.diff(angle) ** 2).sum()
        momentum = (np.cross(p[:, :3], mass[:, None] * v) + spin).sum(0)
        return kinetic + springs, momentum

    e0, l0 = energy_and_momentum()
    worst = 0.0
    for _ in range(20):
        solver.simulate(state, state, model.control(), dt, 100)
        p = state.world_poses()
        worst = max(worst, float(joint_errors(model, p[..., :3], p[..., 3:]).max()))
    e1, l1 = energy_and_momentum()
    assert worst < 1e-6
    assert e0 > 1e-5  # J: the spin the first substep leaves (~half of the 8e-5 J given)
    assert abs(e1 - e0) < 0.02 * e0
    np.testing.assert_allclose(l1, l0, atol=1e-3 * np.abs(l0).max() + 1e-12)
    turned = quat_rotate(state.world_poses()[0, 0, 3:], np.array([1.0, 0.0, 0.0]))
    assert abs(turned[1]) > 0.02  # the outer plate really turned (> 1 degree)


def test_joint_graphs_the_direct_solve_cannot_take_are_refused(device):
    """A plate in three joints, and hinge axes that are not parallel: one ValueError naming
    the plate or the angle, when the solver is made (not at the first launch)."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    for i, pos in enumerate(([0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.0, 0.06, 0.0], [-0.06, 0.0, 0.0])):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array(pos), IDENT)
    for i in (1, 2, 3):
        b.add_joint("hinge", 0, i, np.array([0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="one loop or one chain"):
        XPBDSolver(b.finalize(device, 1))
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))  # a chain and a loop apart
    for i in range(5):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array([i * 0.06, 0.0, 0.0]), IDENT)
    for a, c in ((0, 1), (1, 2), (3, 4), (3, 4)):
        b.add_joint("hinge", a, c, np.array([(a + 0.5) * 0.06, 0.0, 0.0]))
    with pytest.raises(ValueError, match="one loop or chain"):
        XPBDSolver(b.finalize(device, 1))
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    for i in range(3):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array([i * 0.06, 0.0, 0.0]), IDENT)
    b.add_joint("hinge", 0, 1, np.array([0.03, 0.0, 0.0]), (0.0, 0.0, 1.0))
    b.add_joint("hinge", 1, 2, np.array([0.09, 0.0, 0.0]), (0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="parallel hinge axes; joint 1's axis is 45 degrees off joint 0's"):
        XPBDSolver(b.finalize(device, 1))


def _closed_after_kick(model, kick_plate: int, seconds: float = 0.1) -> float:
    """Largest joint separation (m) over ``seconds`` after plate ``kick_plate`` is pushed at
    0.2 m/s along y."""
    state = model.state()
    v = np.zeros((1, model.plate_count, 3), np.float32)
    v[0, kick_plate, 1] = 0.2
    state.plate_v.assign(v)
    solver = XPBDSolver(model, 1)
    worst = 0.0
    for _ in range(10):
        solver.simulate(state, state, model.control(), 5e-4, int(round(seconds / 5e-4)) // 10)
        p = state.world_poses()
        worst = max(worst, float(joint_errors(model, p[..., :3], p[..., 3:]).max()))
    assert np.abs(state.world_poses()[0, kick_plate, :3] - model.rest_poses()[0, kick_plate, :3]).max() > 1e-3
    return worst


def test_hinges_along_the_plates_and_a_fixed_joint_beside_a_hinge_stay_closed(device):
    """Two layouts the in-plane basis and the axis check must not assume away: hinges about
    the plates' own length (the first plate's length is then the hinge axis, so the basis is
    taken from another axis of its frame), and a fixed joint beside a hinge about y (a fixed
    joint's stored axis means nothing and is not checked). Both stay closed to ~1 um."""
    along = _chain(device, n=3, axis=(1.0, 0.0, 0.0))
    assert np.abs(along.joint_loop.reference @ np.array([1.0, 0.0, 0.0])) == 0.0  # not the length
    assert _closed_after_kick(along, 1) < 2e-6
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    for i in range(3):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array([i * 0.06, 0.0, 0.0]), IDENT)
    b.add_joint("fixed", 0, 1, np.array([0.03, 0.0, 0.0]))
    b.add_joint("hinge", 1, 2, np.array([0.09, 0.0, 0.0]), (0.0, 1.0, 0.0), 0.005, 0.0)
    assert _closed_after_kick(b.finalize(device, 1), 2) < 2e-6
