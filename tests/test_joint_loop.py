"""The direct joint solve's layout (``warpfish.joint_loop``) and the solve on a chain: the loop
of the paper's fish walked once round, an open chain closed and conserving, the joint graphs
the solve cannot take refused with one clear message, and one Newton step of the kernel
against the same step built from dense float64 matrices."""

from __future__ import annotations

import numpy as np
import pytest

import warpfish
from warpfish import JointLoopSolver, ModelBuilder
from warpfish.analysis import joint_errors
from warpfish.geometry import quat_conj, quat_mul, quat_rotate
from warpfish.kernels.enums import JointType
from warpfish.kernels.rigid import TURN_RENORMALISE
from warpfish.scene import WaterSection

IDENT = np.array([0.0, 0.0, 0.0, 1.0])


def test_the_paper_fish_is_walked_once_round_its_loop(make_scene):
    """Every plate once, every joint once; consecutive loop joints share their plate, and each
    loop joint's two anchors, taken to the fish frame from their own plates, meet at rest."""
    model = warpfish.build_model(make_scene(), "cpu")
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
    return b.finalize(device)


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
    solver = JointLoopSolver(model, 1)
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
        JointLoopSolver(b.finalize(device))
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))  # a chain and a loop apart
    for i in range(5):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array([i * 0.06, 0.0, 0.0]), IDENT)
    for a, c in ((0, 1), (1, 2), (3, 4), (3, 4)):
        b.add_joint("hinge", a, c, np.array([(a + 0.5) * 0.06, 0.0, 0.0]))
    with pytest.raises(ValueError, match="one loop or chain"):
        JointLoopSolver(b.finalize(device))
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    for i in range(3):
        b.add_plate(f"P{i}", (0.06, 0.005, 0.1), 1000.0, np.array([i * 0.06, 0.0, 0.0]), IDENT)
    b.add_joint("hinge", 0, 1, np.array([0.03, 0.0, 0.0]), (0.0, 0.0, 1.0))
    b.add_joint("hinge", 1, 2, np.array([0.09, 0.0, 0.0]), (0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="parallel hinge axes; joint 1's axis is 45 degrees off joint 0's"):
        JointLoopSolver(b.finalize(device))


def _closed_after_kick(model, kick_plate: int, seconds: float = 0.1) -> float:
    """Largest joint separation (m) over ``seconds`` after plate ``kick_plate`` is pushed at
    0.2 m/s along y."""
    state = model.state()
    v = np.zeros((1, model.plate_count, 3), np.float32)
    v[0, kick_plate, 1] = 0.2
    state.plate_v.assign(v)
    solver = JointLoopSolver(model, 1)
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
    assert _closed_after_kick(b.finalize(device), 2) < 2e-6


def _rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of the unit quaternion q (x, y, z, w)."""
    return np.stack([quat_rotate(q, e) for e in np.eye(3)], axis=-1)


def _dense_newton_step(model, x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One Newton step of the joint solve in float64 with dense matrices: the reference for
    ``kernels/joints.py``, from the formulas of its docstrings (not its code). Poses ``x``
    [P, 3], ``q`` [P, 4] at rest velocity (the substep's start and its prediction coincide),
    so the Jacobians are taken at ``q``. The in-plane and the out-of-plane rows each from the
    same poses, ``J W J^T lam = -C`` solved as one matrix per plane, every plate moved by the
    sum of the two planes' ``W J^T lam``."""
    loop = model.joint_loop
    P = len(loop.plate)
    J_ = len(loop.joint_type)
    q0 = q.copy()
    n = sum(quat_rotate(q0[i], loop.plate_axis[i]) for i in range(P))
    n /= np.linalg.norm(n)
    r0 = quat_rotate(q0[loop.plate[0]], loop.reference)
    e1 = r0 - n * (r0 @ n)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    inv_m = model.plate_body_inv_mass.numpy().astype(np.float64)
    inv_I = model.plate_body_inv_inertia.numpy().astype(np.float64)
    fixed = int(JointType.FIXED)

    def levers(k):
        a, b = loop.plate[k], loop.plate[(k + 1) % P]
        return quat_rotate(q0[a], loop.anchor_a[k]), quat_rotate(q0[b], loop.anchor_b[k])

    def errors(k, x, q):
        a, b = loop.plate[k], loop.plate[(k + 1) % P]
        g = (x[b] + quat_rotate(q[b], loop.anchor_b[k])) - (x[a] + quat_rotate(q[a], loop.anchor_a[k]))
        if loop.joint_type[k] == fixed:
            qe = quat_mul(q[b], quat_conj(quat_mul(q[a], loop.rel_rest[k])))
            dphi = 2.0 * qe[:3] * (1.0 if qe[3] >= 0.0 else -1.0)
        else:
            dphi = np.cross(quat_rotate(q[a], loop.plate_axis[a]), quat_rotate(q[b], loop.plate_axis[b]))
        return g, dphi

    x, q = x.copy(), q.copy()
    dx_sum, dth_sum = np.zeros((P, 3)), np.zeros((P, 3))
    for plane in ("in", "out"):
        # per plate: three coordinates (in: translation along e1, e2, rotation about n; out:
        # translation along n, rotation about e1, e2), their inverse mass, and the rows
        t_axes, r_axes = ((e1, e2), (n,)) if plane == "in" else ((n,), (e1, e2))
        W = np.zeros((3 * P, 3 * P))
        for k in range(P):
            i = loop.plate[k]
            R = _rot(q0[i])
            Mw = R @ np.diag(inv_m[i]) @ R.T
            Iw = R @ inv_I[i] @ R.T
            basis = list(t_axes) + list(r_axes)
            for u in range(3):
                for v in range(3):
                    tu, tv = u < len(t_axes), v < len(t_axes)
                    if tu and tv:
                        W[3 * k + u, 3 * k + v] = basis[u] @ Mw @ basis[v]
                    elif not tu and not tv:
                        W[3 * k + u, 3 * k + v] = basis[u] @ Iw @ basis[v]
        rows, rhs = [], []
        joints = range(J_) if (plane == "in" or J_ < P) else range(P - 1)  # the closing joint is redundant out of plane
        for k in joints:
            ra, rb = levers(k)
            g, dphi = errors(k, x, q)
            a_pos, b_pos = k, (k + 1) % P
            # the gap's rows: translation of b minus a, plus each plate's turn about its lever
            for d in t_axes if plane == "in" else (n,):
                row = np.zeros(3 * P)
                for pos, r, sign in ((a_pos, ra, -1.0), (b_pos, rb, 1.0)):
                    for u, t in enumerate(t_axes):
                        row[3 * pos + u] += sign * (t @ d)
                    for u, w in enumerate(r_axes):
                        row[3 * pos + len(t_axes) + u] += sign * (np.cross(w, r) @ d)
                rows.append(row)
                rhs.append(-(g @ d))
            # the rotation rows: a fixed joint's angle about n in-plane; every joint's tilt out of plane
            ang = (n,) if plane == "in" and loop.joint_type[k] == fixed else (() if plane == "in" else (e1, e2))
            for d in ang:
                row = np.zeros(3 * P)
                for pos, sign in ((a_pos, -1.0), (b_pos, 1.0)):
                    for u, w in enumerate(r_axes):
                        row[3 * pos + len(t_axes) + u] += sign * (w @ d)
                rows.append(row)
                rhs.append(-(dphi @ d))
        Jm = np.array(rows)
        lam = np.linalg.solve(Jm @ W @ Jm.T, np.array(rhs))
        delta = W @ Jm.T @ lam
        for k in range(P):
            dk = delta[3 * k : 3 * k + 3]
            dx_sum[k] += sum(dk[u] * t for u, t in enumerate(t_axes))
            dth_sum[k] += sum(dk[len(t_axes) + u] * w for u, w in enumerate(r_axes))
    for k in range(P):
        i, dth = loop.plate[k], dth_sum[k]
        x[i] = x[i] + dx_sum[k]
        qn = q[i] + 0.5 * quat_mul(np.array([*dth, 0.0]), q[i])
        q[i] = qn / np.linalg.norm(qn) if dth @ dth > TURN_RENORMALISE else qn
    return x, q / np.linalg.norm(q, axis=1, keepdims=True)


def _displaced(model, rng) -> tuple[object, np.ndarray]:
    """A state of ``model`` with every plate displaced ~0.1 mm and turned ~1 mrad off its rest
    pose, and its poses relative to the fish's own origin (float32-rounded, float64)."""
    poses = model.rest_poses()[0].astype(np.float64)
    poses[:, :3] += rng.normal(0.0, 1e-4, (len(poses), 3))
    for i in range(len(poses)):
        turn = rng.normal(0.0, 1e-3, 3)
        qn = poses[i, 3:] + 0.5 * quat_mul(np.array([*turn, 0.0]), poses[i, 3:])
        poses[i, 3:] = qn / np.linalg.norm(qn)
    state = model.state(plate_q=poses[None].astype(np.float32))
    return state, state.plate_q.numpy()[0].astype(np.float64)


def _newton_step_against_the_dense_reference(model, rng) -> tuple[float, float]:
    """One substep of 1 ns, so short that the loads move nothing (dt^2 F / m < 1e-14 m) and the
    substep is the joint solve alone, against :func:`_dense_newton_step` from the same displaced
    poses (:func:`_displaced`): positions asserted to 0.1 um, quaternions to 2e-6. Returns the
    largest joint separation (m) before and after."""
    state, rel = _displaced(model, rng)
    before = joint_errors(model, rel[:, :3], rel[:, 3:]).max()
    JointLoopSolver(model, 1).simulate(state, state, model.control(), 1e-9, 1)
    got = state.plate_q.numpy()[0].astype(np.float64)
    x_ref, q_ref = _dense_newton_step(model, rel[:, :3], rel[:, 3:])
    np.testing.assert_allclose(got[:, :3], x_ref, rtol=0, atol=1e-7)  # m
    same_sign = np.sign(np.sum(got[:, 3:] * q_ref, axis=1, keepdims=True))  # q and -q are one rotation
    np.testing.assert_allclose(got[:, 3:] * same_sign, q_ref, rtol=0, atol=2e-6)
    return before, joint_errors(model, got[:, :3], got[:, 3:]).max()


def test_one_newton_step_matches_a_dense_reference(device, make_scene):
    """The kernel's joint solve (the in-plane block system with its Jacobian products written
    out for their sparsity, a hinge's padded row skipped, and its cyclic border; the
    out-of-plane chain reduced to the first plate's correction) against the same Newton step
    built as dense float64 matrices from the documented formulas: the paper's fish, every plate
    displaced ~0.1 mm and turned ~1 mrad off its rest pose, no water, gravity or velocity. The
    poses agree to float32 rounding (positions to 0.02 um: the out-of-plane step taken from the
    in-plane step's poses instead, as an earlier kernel did, is 0.21 um off; quaternions to
    2.9e-7), and the step closes the joints from 0.54 mm to 0.26 um, what a Newton step leaves
    (second order in the offsets)."""
    scene = make_scene(water={"enabled": False}, world={"gravity": [0.0, 0.0, 0.0]})
    model = warpfish.build_model(scene, device)
    before, after = _newton_step_against_the_dense_reference(model, np.random.default_rng(3))
    assert before > 1e-4  # m: the joints start open by 0.1 mm or more (0.54 mm)
    assert after < before * 0.01 and after < 2e-6  # m: closed by one Newton step (0.26 um left)


def test_a_loop_closed_by_a_fixed_joint_matches_the_dense_reference(device):
    """The paper's fish closes its loop with a hinge. A ring of four plates (the walls of a 60
    mm square, hinged about the vertical at three corners and welded at the fourth) is walked
    from plate 0 along a hinge and closed by the weld, so the cyclic border is a full 3-row
    block that the hinges' padded rows meet in the elimination: the same Newton step as the
    dense float64 reference, to float32 rounding, and the joints closed by it."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0), water=WaterSection(enabled=False))
    side = 0.06
    quarter = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])  # 90 degrees about z
    b.add_plate("S", (side, 0.005, 0.1), 1000.0, np.array([side / 2, 0.0, 0.0]), IDENT)
    b.add_plate("E", (side, 0.005, 0.1), 1000.0, np.array([side, side / 2, 0.0]), quarter)
    b.add_plate("N", (side, 0.005, 0.1), 1000.0, np.array([side / 2, side, 0.0]), IDENT)
    b.add_plate("W", (side, 0.005, 0.1), 1000.0, np.array([0.0, side / 2, 0.0]), quarter)
    b.add_joint("hinge", 0, 1, np.array([side, 0.0, 0.0]), (0.0, 0.0, 1.0), 0.005, 0.0)
    b.add_joint("hinge", 1, 2, np.array([side, side, 0.0]), (0.0, 0.0, 1.0), 0.005, 0.0)
    b.add_joint("hinge", 2, 3, np.array([0.0, side, 0.0]), (0.0, 0.0, 1.0), 0.005, 0.0)
    b.add_joint("fixed", 3, 0, np.array([0.0, 0.0, 0.0]))
    model = b.finalize(device)
    assert list(model.joint_loop.joint_type) == [int(JointType.HINGE)] * 3 + [int(JointType.FIXED)]
    before, after = _newton_step_against_the_dense_reference(model, np.random.default_rng(5))
    assert before > 1e-4  # m
    assert after < before * 0.01 and after < 2e-6  # m
