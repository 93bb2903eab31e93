"""Accuracy of the solver at the scene's settings (issue 19): energy of an undamped body,
joint separation at every substep, and the swimming speed's convergence in dt."""

from __future__ import annotations

import numpy as np
import pytest

import warpfish
from warpfish.analysis import joint_errors, mechanical_energy
from warpfish.kinematics import summarize
from warpfish.solver import JointLoopSolver


def _undamped(make_scene):
    """The paper's fish in air without gravity, every damping off: only the joints, the
    muscles' springs and the hinges' elasticity act, so its mechanical energy is conserved."""
    return make_scene(
        water={"enabled": False},
        world={"gravity": [0.0, 0.0, 0.0]},
        joints={"hinge_damping": 0.0},
        muscles={"damping": 0.0},
    )


@pytest.mark.parametrize("dt", [5e-4, 1e-3])
def test_undamped_free_fish_keeps_its_energy(device, make_scene, dt):
    """Released from a bent pose (two muscles shortened), the free fish swings for 1 s with
    no damping: it must keep >= 90 % of its energy (issue 19's target) -- and it keeps it to 2 %
    throughout. The projection along the end-of-step gradients that the solver used before lost
    37 % in that second at 0.5 ms (benchmarks/NOTES.md), so this fails for a dissipative scheme."""
    scene = _undamped(make_scene).replace("solver", dt=dt)
    model = warpfish.build_model(scene, device)
    state, control = model.state(), model.control()
    rest = control.muscle_rest_length.numpy()
    rest[0, 0] *= 0.85
    rest[0, 2] *= 0.9
    control.muscle_rest_length.assign(rest)
    solver = JointLoopSolver.from_scene(model, scene)

    def energy() -> float:
        p = state.world_poses()
        v, w = state.plate_v.numpy().astype(np.float64), state.plate_w.numpy().astype(np.float64)
        return float(mechanical_energy(model, p[..., :3], p[..., 3:], v, w, rest)[0])

    e0 = energy()
    chunks = 20
    steps = int(round(1.0 / dt)) // chunks
    energies, kinetic_seen = [], False
    for _ in range(chunks):
        solver.simulate(state, state, control, dt, steps)
        energies.append(energy())
        kinetic_seen |= float(np.abs(state.plate_w.numpy()).max()) > 0.5  # it really swings (rad/s)
    assert kinetic_seen
    assert e0 > 1e-3  # J: the bent pose stores energy
    assert energies[-1] >= 0.9 * e0
    np.testing.assert_allclose(energies, e0, rtol=0.02)


@pytest.mark.parametrize("drive", ["square", "sine"])
def test_joints_stay_closed_at_every_substep(device, make_scene, drive):
    """The paper's scene at its dt, 2 s of swimming, looked at after every substep: the
    largest joint separation stays <= 0.05 mm (issue 19's target; the Gauss-Seidel passes it
    replaces reached 0.044 mm at the recorded frames and more between them), and in fact
    <= 2 um (measured: 0.7 um square, 0.14 um sine: one Newton step leaves the square of the
    predict step's drift)."""
    drives = {"square": {}, "sine": {"waveform": "sine", "phase_lag": 1.0, "amplitude": 0.15}}
    scene = make_scene(drive=drives[drive])
    model = warpfish.build_model(scene, device)
    from warpfish.simulate import OpenLoopRun

    run = OpenLoopRun(model, scene, use_graph=False)
    worst = 0.0
    for _ in range(int(round(2.0 / run.dt))):
        run.advance(1)
        p = run.state.world_poses()
        worst = max(worst, float(joint_errors(model, p[..., :3], p[..., 3:]).max()))
    assert worst <= 2e-6
    assert np.abs(run.state.world_poses()[0, :, :3] - model.rest_poses()[0, :, :3]).max() > 1e-3  # it moved


def test_swimming_speed_is_within_one_percent_of_its_converged_value(device, make_scene):
    """Travelling-wave gait (it swims ~0.25 body lengths/s), speed over the last 2 of 4 s at
    dt = 1, 0.5, 0.25, 0.125 ms: the differences shrink at first order (ratio ~2), and the
    Richardson limit from the two finest lies within 1 % of the speed at the scene's dt (0.5
    ms) -- issue 19's accuracy target -- and within 1 % at 1 ms too."""
    speeds = {}
    for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        scene = make_scene(solver={"dt": dt}, drive={"waveform": "sine", "phase_lag": 1.0, "amplitude": 0.15})
        model = warpfish.build_model(scene, device)
        traj = warpfish.simulate(model, scene, seconds=4.0, fps=50.0)
        speeds[dt] = float(summarize(traj, window=2.0).speed[0])
    d = np.diff([speeds[k] for k in sorted(speeds, reverse=True)])  # 1 -> 0.5, 0.5 -> 0.25, ...
    assert np.all(d > 0)  # monotone convergence
    ratio = d[:-1] / d[1:]
    assert np.all((ratio > 1.5) & (ratio < 3.0)), ratio  # first order
    limit = speeds[1.25e-4] + (speeds[1.25e-4] - speeds[2.5e-4])  # first-order Richardson
    assert speeds[5e-4] > 0.05  # m/s: it swims
    assert abs(speeds[5e-4] - limit) < 0.01 * limit
    assert abs(speeds[1e-3] - limit) < 0.01 * limit
