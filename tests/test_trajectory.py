"""The trajectory file carries its fish: the description made once by the builder, read back
with numpy alone; one definition of every swimming figure, printed alike by ``warpfish
simulate`` and ``warpfish analyze``."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest
from helpers import BL, ROOT, synthetic

import warpfish
import warpfish.cli
from warpfish.analysis import joint_errors, mechanical_energy, muscle_lengths
from warpfish.geometry import quat_mul, quat_rotate
from warpfish.kinematics import analyze, summarize
from warpfish.trajectory import FORMAT, FishDescription, Trajectory, TrajectoryError


@pytest.fixture(scope="module")
def swim():
    """2 fish of the paper's scene, sine drive with phase lags 0 and 1 rad, 1.5 s at 100 fps."""
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = warpfish.build_model(scene, "cpu")
    return model, warpfish.simulate(model, scene, 1.5, fish_count=2, waveform="sine", phase_lag=np.array([0.0, 1.0]))


def _same(a: FishDescription, b: FishDescription) -> None:
    for f in fields(FishDescription):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "plate_mesh":
            assert len(x) == len(y) and all((m is None) == (n is None) for m, n in zip(x, y, strict=True))
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


def test_the_description_is_the_models_fish(swim):
    """What the builder describes is what the model holds (float32 there, float64 here), and
    the sides, head and tail are those of warpfish.fish's layout."""
    model, traj = swim
    d = model.description
    assert traj.fish is d and d.plate_names == tuple(model.plate_names)
    assert d.side_count == 6 and d.head == (0, 6) and d.tail == (5, 11)
    assert list(d.left) == list(range(6)) and list(d.right) == list(range(6, 12))
    assert d.joint_type.count("fixed") == 2 and d.hinge.sum() == 10
    for j in np.flatnonzero(~d.hinge):  # the fixed joints close the loop at the nose and the tail tip
        assert {int(d.joint_parent[j]), int(d.joint_child[j])} in ({0, 6}, {5, 11})
    assert d.mass == pytest.approx(0.30, rel=1e-6)
    np.testing.assert_allclose(d.plate_mass, model.plate_mass.numpy(), rtol=1e-7)
    np.testing.assert_allclose(d.plate_inertia, model.plate_inertia.numpy(), rtol=1e-6, atol=1e-12)
    joint = ("joint_anchor_parent", "joint_anchor_child", "joint_axis_child", "joint_rel_rest")
    muscle = ("muscle_anchor_a", "muscle_anchor_b", "muscle_natural_length", "muscle_stiffness", "muscle_sign")
    for name in joint + muscle:
        np.testing.assert_allclose(getattr(d, name), getattr(model, name).numpy(), atol=1e-7, err_msg=name)
    np.testing.assert_array_equal(d.muscle_pair, model.muscle_pair.numpy())
    np.testing.assert_array_equal(d.plate_rest, model.plate_rest)
    assert d.body_length == model.body_length and all(m is None for m in d.plate_mesh)  # box plates


def test_a_trajectory_round_trips_with_its_fish(swim, tmp_path):
    _, traj = swim
    traj.save(tmp_path / "t.npz")
    with np.load(tmp_path / "t.npz", allow_pickle=False) as z:
        assert str(z["format"]) == FORMAT and z["plate_pos"].dtype == np.float64
    back = Trajectory.load(tmp_path / "t.npz")
    _same(back.fish, traj.fish)
    np.testing.assert_array_equal(back.plate_pos, traj.plate_pos)
    np.testing.assert_array_equal(back.plate_quat, traj.plate_quat)
    np.testing.assert_array_equal(back.muscle_rest_length, traj.muscle_rest_length)
    assert back.dt == traj.dt and back.scene_json == traj.scene_json
    np.testing.assert_equal(analyze(back).rows(), analyze(traj).rows())  # the file's figures are the run's


def test_a_fish_far_from_the_origin_keeps_its_precision_and_its_figures(swim, tmp_path):
    """1,000 km from the origin the file keeps the poses to far better than 0.01 mm, and every
    figure comes out as near the origin."""
    _, traj = swim
    far = Trajectory(traj.time, traj.plate_pos + [1.0e6, -1.0e6, 0.0], traj.plate_quat, traj.fish, traj.dt,
                     traj.scene_json, traj.muscle_rest_length)  # fmt: skip
    far.save(tmp_path / "far.npz")
    back = Trajectory.load(tmp_path / "far.npz")
    assert np.abs(back.plate_pos - [1.0e6, -1.0e6, 0.0] - traj.plate_pos).max() < 1e-8  # m: 0.01 um
    near, there = analyze(traj), analyze(back)
    for name in ("speed", "heading", "frequency", "amplitude", "head_amplitude", "muscle_work", "joint_error"):
        np.testing.assert_allclose(getattr(there, name), getattr(near, name), rtol=1e-6, atol=1e-9, err_msg=name)


def test_reading_and_measuring_need_numpy_alone(swim, tmp_path):
    """A trajectory is loaded, measured and plotted with Warp unimportable."""
    _, traj = swim
    traj.save(tmp_path / "t.npz")
    code = f"""
import sys
sys.modules["warp"] = None  # import warp raises ImportError
import warpfish
from warpfish import Trajectory, summarize
from warpfish.analysis import joint_errors
from warpfish.plots import plot_envelope, plot_midline
t = Trajectory.load({str(tmp_path / "t.npz")!r})
k = summarize(t)
plot_envelope(t, k, {str(tmp_path / "e.png")!r})
plot_midline(t, k, {str(tmp_path / "m.png")!r}, 2.0)
assert joint_errors(t, t.plate_pos, t.plate_quat).max() < 1e-4
assert not any(name == "warp" or name.startswith("warp.") for name in sys.modules if sys.modules[name] is not None)
print(f"{{k.speed_bl[1]:.6f}}")
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"{analyze(traj).speed_bl[1]:.6f}"


def test_simulate_and_analyze_print_the_same_figures(tmp_path, capsys):
    """One trajectory: the speed and tail amplitude of simulate's summary line are analyze's,
    and summarize(traj) of the run is analyze() of the file."""
    out = tmp_path / "o"
    args = ["simulate", "fukumoto2009.toml", "--seconds", "2", "--drive", "sine", "--phase-lag", "1"]
    assert warpfish.cli.main(args + ["--out", str(out), "--device", "cpu", "--quiet"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    m = re.search(r"\(tail ([0-9.]+) mm, head ([0-9.]+) mm\), mean forward speed (-?[0-9.]+) body lengths/s "
                  r"\((-?[0-9.]+) mm/s\)", line)  # fmt: skip
    assert m, line
    tail_mm, head_mm, speed_bl, speed_mm = m.groups()
    assert warpfish.cli.main(["analyze", str(out / "trajectory.npz"), "--out", str(tmp_path / "a")]) == 0
    text = capsys.readouterr().out
    row = re.search(r"^\| 0 \| (-?[0-9.]+) \| [0-9.]+ \| ([0-9.]+) \|", text, re.M)
    assert row, text
    assert row.group(1) == speed_bl  # U (BL/s), printed to 3 decimals by both
    traj = Trajectory.load(out / "trajectory.npz")
    k = analyze(traj)
    assert f"{k.amplitude_bl[0]:.3f}" == row.group(2)
    assert f"{k.tail_amplitude[0] * 1000:.1f}" == tail_mm and f"{k.head_amplitude[0] * 1000:.1f}" == head_mm
    assert f"{k.speed[0] * 1000:.1f}" == speed_mm and f"{k.speed_bl[0]:.3f}" == speed_bl
    assert k.speed_bl[0] > 0.05  # the travelling wave swims forward: the figures are not all zero
    scene = warpfish.load_scene("fukumoto2009.toml").replace("drive", waveform="sine", phase_lag=1.0)
    again = summarize(warpfish.simulate(warpfish.build_model(scene, "cpu"), scene, 2.0))
    np.testing.assert_equal(again.rows(), k.rows())


def test_speed_and_heading_are_along_the_nose():
    """A synthetic swimmer turned by 2 rad: its heading is 2 rad and its speed, amplitude and
    frequency are those of the unturned swimmer (speed along the mean nose direction)."""
    base = synthetic(2.5, 0.03, 0.12)
    yaw = 2.0
    turn = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
    turned = Trajectory(base.time, quat_rotate(turn, base.plate_pos), quat_mul(turn, base.plate_quat), base.fish,
                        base.dt)  # fmt: skip
    a, b = analyze(base), analyze(turned)
    assert abs(a.heading[0]) < 1e-4  # swims along +x (the tail's beat averages out)
    np.testing.assert_allclose(b.heading - a.heading, yaw, atol=1e-9)
    for name in ("speed", "amplitude", "head_amplitude", "frequency"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-9, err_msg=name)
    np.testing.assert_allclose(a.speed, 0.12, rtol=0.01)


def test_the_centre_of_mass_is_weighted_by_mass():
    """Heavier tail plates move the centre of mass tailward: the swimming line, and with it
    the amplitudes about it, follow the masses, not the plate volumes."""
    base = synthetic(2.5, 0.03, 0.12)
    d = base.fish
    mass = d.plate_mass.copy()
    mass[[5, 11]] *= 50.0
    heavy = FishDescription.free_plates(list(d.plate_names), d.plate_size, d.body_length, mass=mass)
    moved = Trajectory(base.time, base.plate_pos, base.plate_quat, heavy, base.dt)
    from warpfish.kinematics import centre_of_mass

    c0, c1 = centre_of_mass(base), centre_of_mass(moved)
    want = np.einsum("fnpc,p->fnc", base.plate_pos, mass) / mass.sum()
    np.testing.assert_allclose(c1, want, rtol=0, atol=1e-12)
    assert (c1[..., 0] - c0[..., 0]).mean() < -0.05 * BL  # tailward (the swimmer heads +x)


def test_the_body_measures_take_the_description_a_model_or_a_trajectory(swim):
    model, traj = swim
    q, p = traj.plate_quat[-1], traj.plate_pos[-1]
    for fish in (model.description, model, traj):
        np.testing.assert_array_equal(joint_errors(fish, p, q), joint_errors(traj.fish, p, q))
        np.testing.assert_array_equal(muscle_lengths(fish, p, q), muscle_lengths(traj.fish, p, q))
    e = mechanical_energy(model, p, q, np.zeros_like(p), np.zeros_like(p), traj.muscle_rest_length[-1])
    assert np.isfinite(e).all() and (e > 0).all()
    with pytest.raises(TypeError, match="no fish description"):
        joint_errors(object(), p, q)
    with pytest.raises(TypeError, match="take no model"):
        summarize(traj, model)


def test_an_old_trajectory_file_is_refused_in_one_line(swim, tmp_path, capsys):
    """A file of the first format (no description): one line saying to record it again, exit 2."""
    _, traj = swim
    old = tmp_path / "old.npz"
    np.savez_compressed(old, time=traj.time, plate_pos=traj.plate_pos, plate_quat=traj.plate_quat,
                        plate_names=np.asarray(traj.plate_names), plate_size=traj.plate_size,
                        body_length=np.float64(traj.body_length), dt=np.float64(traj.dt),
                        scene=np.asarray(traj.scene_json))  # fmt: skip
    with pytest.raises(TrajectoryError, match="older warpfish.*record it again with warpfish simulate"):
        Trajectory.load(old)
    for command in (["analyze", str(old)], ["export", str(old), "--usd", str(tmp_path / "x.usda")]):
        assert warpfish.cli.main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "record it again" in err and "Traceback" not in err, err
    assert not (tmp_path / "x.usda").exists()
