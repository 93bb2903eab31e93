"""Contact in tanks: momentum, energy, walls and obstacles, and tanks that never interact.

Each test asserts a conservation law, a bound or a bit-identity that a wrong contact would
break: two fish meeting head-on in air (no gravity, no water) keep the pair's momentum and
angular momentum to float32 rounding and leave with no more energy than they brought; a fish
thrown at a wall at 0.5 m/s stays within 1 mm of it at every substep and comes back; a fish
driven into a wall or a post for 10 s stays outside it at every substep; a tank's trajectory
is the same bits alone or in a batch of tanks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import ROOT, set_velocity

from warpfish import JointLoopSolver
from warpfish.analysis import mechanical_energy
from warpfish.fish import build_model
from warpfish.geometry import quat_rotate
from warpfish.scene import load_scene
from warpfish.simulate import scene_tanks, simulate
from warpfish.tank import tank_layout, tank_origins
from warpfish.tank_device import DeviceTanks

BASE = load_scene(ROOT / "scenes" / "fukumoto2009.toml")
AIR = BASE.replace("water", enabled=False).replace("world", gravity=(0.0, 0.0, 0.0))
THROWS = (0.0, math.pi / 4, math.pi / 2, math.pi)
"""rad: the headings at which a fish is thrown at a wall (head first, at 45 degrees, side on,
tail first)."""
SPEEDS = (0.1, 0.3, 0.5)
"""m/s: each fish's speed in the head-on collisions."""


def yaw_pose(nose, heading: float) -> np.ndarray:
    """A fish frame's world pose [7]: nose at ``nose`` (m), heading ``heading`` (rad) about +Z."""
    return np.array([*nose, 0.0, 0.0, math.sin(0.5 * heading), math.cos(0.5 * heading)])


def run_substeps(model, scene, state, tanks, seconds: float, every: int = 1):
    """Step ``state`` for ``seconds`` one substep at a time with ``tanks``; returns the world
    poses, velocities and angular velocities [substeps + 1, fish, plates, ...] and the contact
    depth [substeps + 1, fish] (m), sampled every ``every`` substeps."""
    solver = JointLoopSolver.from_scene(model, scene)
    control = model.control(state.fish_count)
    dt = scene.solver.dt
    # (on the CPU .numpy() is a view of the state: copy each sample)
    poses, vs, ws = (
        [state.world_poses()],
        [state.plate_v.numpy().astype(np.float64)],
        [state.plate_w.numpy().astype(np.float64)],
    )
    depth = [np.zeros(state.fish_count)]
    for _ in range(int(round(seconds / dt / every))):
        tanks.clear()
        solver.simulate(state, state, control, dt, every, tanks=tanks)
        poses.append(state.world_poses())
        vs.append(state.plate_v.numpy().astype(np.float64))
        ws.append(state.plate_w.numpy().astype(np.float64))
        depth.append(tanks.contact_depth.numpy().astype(np.float64))
    return np.stack(poses), np.stack(vs), np.stack(ws), np.stack(depth)


def head_on(scene, device: str = "cpu", speed: float = 0.3, gap: float = 0.03, seconds: float = 0.25, section=None):
    """Two fish nose to nose ``gap`` (m) apart, swimming at each other at ``speed`` (m/s) each;
    ``section``: the contact constants (default the scene's ``[tank]``)."""
    model = build_model(scene, device)
    origins = np.stack([yaw_pose((-0.5 * gap, 0.0, 0.0), 0.0), yaw_pose((0.5 * gap, 0.0, 0.0), math.pi)])
    state = model.state(2, fish_origin=origins)
    v = np.zeros((2, model.plate_count, 3), dtype=np.float32)
    v[0, :, 0], v[1, :, 0] = speed, -speed
    set_velocity(state, v=v)
    layout = tank_layout(scene.replace("tank", fish=2), 1)
    tanks = DeviceTanks(layout, scene.tank if section is None else section, model)
    return model, run_substeps(model, scene, state, tanks, seconds)


def momenta(model, pose, v, w):
    """Linear (kg m/s) and angular momentum about the world origin (kg m^2/s) [frames, 3] of
    every plate of every fish together."""
    d = model.description
    m = d.plate_mass[None, None, :, None]
    x = pose[..., :3]
    p = (m * v).sum((1, 2))
    # the body's inertia in the world frame: R I R^T w, by rotating w into the plate frame and back
    quat = pose[..., 3:]
    conj = quat * np.array([-1.0, -1.0, -1.0, 1.0])
    wl = quat_rotate(conj, w)
    Iw = quat_rotate(quat, np.einsum("pij,...pj->...pi", d.plate_inertia, wl))
    L = (np.cross(x, m * v) + Iw).sum((1, 2))
    return p, L


def test_a_head_on_collision_conserves_the_pairs_momentum_and_angular_momentum(device):
    model, (pose, v, w, depth) = head_on(AIR, device)
    assert depth.max() > 1e-4, "the fish never touched"
    p, L = momenta(model, pose, v, w)
    scale = model.description.plate_mass.sum() * 0.3  # one fish's momentum, kg m/s
    assert np.abs(p - p[0]).max() < 1e-5 * scale
    arm = scale * 0.3  # one fish's momentum times a body length
    assert np.abs(L - L[0]).max() < 1e-5 * arm
    # and they bounced: each fish's centre of mass now moves away from the other
    vx = (model.description.plate_mass[None, :] * v[-1, :, :, 0]).sum(-1) / model.description.plate_mass.sum()
    assert vx[0] < -0.02 and vx[1] > 0.02


def test_fish_without_fish_contact_pass_through_each_other():
    _, (pose, *_rest) = head_on(AIR.replace("tank", contact=False))
    noses = pose[:, :, 0, 0]  # x of plate L1 of each fish
    assert noses[-1, 0] > noses[-1, 1] + 0.05  # fish 0 (from -x) ends up well beyond fish 1


@pytest.mark.parametrize("zeta", [0.05, 0.5])
def test_a_collision_leaves_no_more_energy_than_it_found(zeta, device):
    # no internal damping, so that only the contact can change the energy
    scene = AIR.replace("muscles", damping=0.0).replace("joints", hinge_damping=0.0)
    scene = scene.replace("tank", contact_damping=zeta)
    model, (pose, v, w, depth) = head_on(scene, device)
    assert depth[-1].max() == 0.0 and depth.max() > 1e-4, "the collision must be over, and have happened"
    d = model.description
    energy = mechanical_energy(d, pose[..., :3], pose[..., 3:], v, w).sum(-1)
    assert energy[-1] < energy[0]
    # the centres of mass: restitution e = -(relative velocity after) / (before) <= 1
    com_v = (d.plate_mass[None, None, :] * v[..., 0]).sum(-1) / d.plate_mass.sum()
    e = -(com_v[-1, 0] - com_v[-1, 1]) / (com_v[0, 0] - com_v[0, 1])
    assert 0.0 < e < 1.0


def plate_corners(model, pose: np.ndarray) -> np.ndarray:
    """The four corners [..., plates, 4, 3] (m, world) of each plate's mid-plane rectangle."""
    he = 0.5 * np.asarray(model.description.plate_size)
    signs = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype=np.float64)
    local = np.zeros((len(he), 4, 3))
    local[:, :, 0] = signs[None, :, 0] * he[:, None, 0]
    local[:, :, 2] = signs[None, :, 1] * he[:, None, 2]
    quat = np.broadcast_to(pose[..., None, 3:], pose.shape[:-1] + (4, 4))
    return pose[..., None, :3] + quat_rotate(quat, np.broadcast_to(local, pose.shape[:-2] + local.shape))


def thrown_at_wall(heading: float, device: str = "cpu", seconds: float = 1.0):
    """A fish in air flying at 0.5 m/s along +x at the +x wall of a 1 m box (x = 0.5), its body
    centre 0.3 m from it, heading ``heading`` (rad): (model, poses, velocities, contact depth)
    every substep."""
    scene = AIR.replace("tank", walls="box", size=(1.0, 1.0, 0.4), centre=(0.0, 0.0, 0.0))
    model = build_model(scene, device)
    forward = np.array([math.cos(heading), math.sin(heading), 0.0])
    nose = np.array([0.2, 0.0, 0.0]) + 0.5 * model.body_length * forward
    state = model.state(1, fish_origin=yaw_pose(nose, heading)[None])
    v = np.zeros((1, model.plate_count, 3), dtype=np.float32)
    v[..., 0] = 0.5
    set_velocity(state, v=v)
    tanks = DeviceTanks(tank_layout(scene, 1), scene.tank, model)
    pose, vel, _, depth = run_substeps(model, scene, state, tanks, seconds)
    return model, pose, vel, depth


@pytest.mark.parametrize("heading", THROWS)
def test_a_fish_thrown_at_a_wall_at_half_a_metre_per_second_never_passes_it(heading, device):
    model, pose, vel, depth = thrown_at_wall(heading, device)
    half_thickness = 0.5 * model.description.plate_size[:, 1]
    reach = plate_corners(model, pose)[..., 0] + half_thickness[None, None, :, None]  # [steps, 1, P, 4]
    assert reach.max() <= 0.5 + 1e-3  # the rounded plates never pass the wall by more than 1 mm
    assert depth.max() <= 1e-3 and depth.max() > 0.0
    com_vx = (model.description.plate_mass * vel[-1, 0, :, 0]).sum() / model.description.plate_mass.sum()
    assert com_vx < 0.0  # it came back


def clear_of(model, pose: np.ndarray, kind: str) -> np.ndarray:
    """How far [steps, fish] (m) the plates' contact shapes stay from the +x wall at x = 0.5
    (``kind`` "wall") or outside the post of radius 0.05 at (0.4, 0) ("post"); < 0: inside."""
    corners = plate_corners(model, pose)  # [S, F, P, 4, 3]
    r = 0.5 * model.description.plate_size[:, 1][None, None, :, None]
    if kind == "wall":
        return (0.5 - corners[..., 0] - r).min((-1, -2))
    # the distance from the post's axis to each plate's rectangle, densely sampled
    he = 0.5 * np.asarray(model.description.plate_size)
    s = np.linspace(-1.0, 1.0, 21)
    local = np.zeros((len(he), 21, 21, 3))
    local[..., 0] = s[None, :, None] * he[:, None, None, 0]
    local[..., 2] = s[None, None, :] * he[:, None, None, 2]
    local = local.reshape(len(he), -1, 3)
    quat = np.broadcast_to(pose[..., None, 3:], pose.shape[:-1] + (local.shape[1], 4))
    pts = pose[..., None, :3] + quat_rotate(quat, np.broadcast_to(local, pose.shape[:-2] + local.shape))
    rho = np.hypot(pts[..., 0] - 0.4, pts[..., 1])
    return (rho - 0.05 - r).min((-1, -2))


@pytest.mark.parametrize("kind", ["wall", "post"])
def test_a_fish_driven_into_a_wall_or_a_post_for_ten_seconds_stays_outside_it(kind, device):
    tank = {"walls": "box", "size": (1.0, 1.0, 0.4), "centre": (0.0, 0.0, 0.0)}
    if kind == "post":
        tank["cylinders"] = ((0.4, 0.0, 0.05),)
    scene = BASE.replace("tank", **tank).replace("drive", waveform="sine", frequency=2.0, amplitude=0.3,
                                                    phase_lag=0.8)  # fmt: skip
    model = build_model(scene, device)
    layout = tank_layout(scene, 1)
    # nose 5 cm from the wall (or the post), heading straight at it: the drive swims it forward
    nose = (0.45 if kind == "wall" else 0.3, 0.0, 0.0)
    state = model.state(1, fish_origin=yaw_pose(nose, 0.0)[None])
    tanks = DeviceTanks(layout, scene.tank, model)
    from warpfish.drive import OpenLoopDrive

    d = scene.drive
    drive = OpenLoopDrive(model, d.waveform, d.frequency, d.amplitude, d.phase_lag, scene.solver.dt, fish_count=1)
    solver = JointLoopSolver.from_scene(model, scene)
    control = model.control(1)
    worst = np.inf
    touched = 0.0
    for _ in range(int(round(10.0 / scene.solver.dt))):
        tanks.clear()
        solver.simulate(state, state, control, scene.solver.dt, 1, drive, tanks)
        worst = min(worst, float(clear_of(model, state.world_poses()[None], kind).min()))
        touched = max(touched, float(tanks.contact_depth.numpy().max()))
    assert touched > 0.0, "the fish never reached the wall"
    assert worst >= -1e-3


def test_a_tank_is_the_same_bits_alone_or_in_a_batch(device):
    scene = BASE.replace("tank", fish=4, tanks=3, walls="box", size=(0.9, 0.9, 0.4), region=(0.6, 0.6, 0.0),
                         random_cylinders=1, seed=5)  # fmt: skip
    scene = scene.replace("drive", phase_lag=0.8, amplitude=0.3)
    model = build_model(scene, device)
    batch = simulate(model, scene, 1.0, fps=50)
    assert batch.fish_contact.any() or batch.contact_depth.max() > 0.0, "no contact: the test would show nothing"
    layout = tank_layout(scene, 3).select([1])
    origins = tank_origins(scene, layout, model.body_length)
    alone_tanks = DeviceTanks(layout, scene.tank, model)
    alone = simulate(model, scene, 1.0, fps=50, state=model.state(4, fish_origin=origins), tanks=alone_tanks)
    assert np.array_equal(alone.plate_pos, batch.plate_pos[:, 4:8])
    assert np.array_equal(alone.plate_quat, batch.plate_quat[:, 4:8])
    assert np.array_equal(alone.contact_depth, batch.contact_depth[:, 4:8])


def test_the_scene_places_fish_apart_and_clear_of_the_obstacles():
    scene = BASE.replace("tank", fish=16, tanks=2, walls="cylinder", size=(3.0, 3.0, 0.4), region=(2.0, 2.0, 0.0),
                         cylinders=((0.0, 0.0, 0.1),), random_cylinders=2)  # fmt: skip
    model = build_model(scene, "cpu")
    tanks, state = scene_tanks(model, scene)
    pos = state.positions()  # [32, P, 3]
    centres = pos.mean(1)
    for k in range(2):
        c = centres[16 * k : 16 * (k + 1), :2]
        gaps = np.linalg.norm(c[:, None] - c[None], axis=-1) + np.eye(16) * 9.0
        assert gaps.min() >= 0.9 * model.body_length
        for x, y, r in tanks.layout.cylinders[k]:
            assert (np.hypot(c[:, 0] - x, c[:, 1] - y) - r).min() > 0.4 * model.body_length
    assert not np.array_equal(tanks.layout.cylinders[0], tanks.layout.cylinders[1])  # drawn per tank


def test_a_tank_scene_refuses_a_contact_its_explicit_step_cannot_hold():
    from warpfish.errors import SceneError

    walled = BASE.replace("tank", walls="box")
    with pytest.raises(SceneError, match=r"\[tank\] contact_frequency: 150 Hz is not below"):
        walled.replace("solver", dt=0.002)
    with pytest.raises(SceneError, match=r"\[tank\] contact_damping: must be in \[0.05, 1\)"):
        walled.replace("tank", contact_damping=0.0)
    assert BASE.replace("solver", dt=0.002).solver.dt == 0.002  # without a tank nothing touches: no limit


def test_evolve_refuses_tanks_of_fish_without_a_predator_in_one_line(tmp_path, capsys, monkeypatch):
    from helpers import assert_one_line, run_cli

    scene = tmp_path / "tank.toml"
    scene.write_text((ROOT / "scenes" / "tank.toml").read_text())
    code, _, err = run_cli(["evolve", str(scene), "--out", str(tmp_path / "run")], tmp_path, capsys, monkeypatch)
    assert code == 2
    assert_one_line(err, "[tank] fish", "[predator] enabled")
    assert not (tmp_path / "run" / "log.csv").exists()


def test_whole_tanks_in_a_thread_block_give_the_bits_of_one_launch_a_substep(device):
    """Tank mates share their poses through a block's shared memory, a control period a launch,
    or through global memory, one launch a substep: the same arithmetic, the same bits, whatever
    the block (4, 8 or 16 fish: one, two or four tanks)."""
    scene = BASE.replace("tank", fish=4, tanks=4, walls="box", size=(2.0, 2.0, 0.4), centre=(0.0, 0.0, 0.0))
    model = build_model(scene, device)
    from warpfish.drive import OpenLoopDrive

    # in each tank two pairs of fish nose to nose, 3 cm apart, flying at each other
    poses, speeds = [], []
    for tank in range(4):
        for y in (0.0, 0.2 + 0.05 * tank):
            poses += [yaw_pose((-0.015 - 0.01 * tank, y, 0.0), 0.0), yaw_pose((0.015, y, 0.0), math.pi)]
            speeds += [0.3, -0.3]
    d, dt = scene.drive, scene.solver.dt
    runs = {}
    for block in (0, 4, 8, 16):
        tanks = DeviceTanks(tank_layout(scene), scene.tank, model)
        state = model.state(16, fish_origin=np.stack(poses))
        v = np.zeros((16, model.plate_count, 3), dtype=np.float32)
        v[..., 0] = np.asarray(speeds)[:, None]
        set_velocity(state, v=v)
        drive = OpenLoopDrive(model, d.waveform, d.frequency, d.amplitude, d.phase_lag, dt, fish_count=16)
        solver = JointLoopSolver.from_scene(model, scene, tank_block=block)
        control = model.control(16)
        for _ in range(12):
            solver.simulate(state, state, control, dt, 50, drive, tanks)
        runs[block] = (state.world_poses(), tanks.contact_depth.numpy().copy(), tanks.fish_contact.numpy().copy())
    assert runs[0][2].all(), "every fish touched its partner"
    for block in (4, 8, 16):
        for a, b in zip(runs[0], runs[block], strict=True):
            assert np.array_equal(a, b), f"tank_block {block}"


def test_simulate_of_the_tank_scene_writes_its_tanks_and_says_so(tmp_path, capsys, monkeypatch):
    from helpers import run_cli

    from warpfish.trajectory import Trajectory

    out = tmp_path / "o"
    args = ["simulate", "tank.toml", "--out", str(out), "--seconds", "0.2", "--quiet", "--usd", str(out / "t.usda")]
    code, printed, _ = run_cli(args, tmp_path, capsys, monkeypatch)
    assert code == 0
    assert "16 fish in 1 tank)" in printed  # the export's line
    assert "1 tank x 16 fish; final (median over tanks) P" in printed and "deepest penetration" in printed
    traj = Trajectory.load(out / "trajectory.npz")
    assert traj.tank is not None and traj.tank.fish == 16 and traj.tank.cylinders.shape == (1, 2, 3)
    assert traj.contact_depth.shape == traj.plate_pos.shape[:2]
