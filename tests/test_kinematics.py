"""``warpfish analyze``: recovers known kinematics from a synthetic swimmer, and the muscles'
work from a simulated one."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from helpers import BL, synthetic

import warpfish
from warpfish.analysis import joint_errors
from warpfish.cli import main
from warpfish.kinematics import STILL, AnalysisError, _frequency, analyze
from warpfish.trajectory import FishDescription, Trajectory


@pytest.mark.parametrize("f, a_tail, U", [(2.5, 0.03, 0.12), (4.0, 0.02, 0.3), (1.5, 0.025, -0.05)])
def test_analyze_recovers_a_synthetic_swimmer(f, a_tail, U):
    k = analyze(synthetic(f, a_tail, U))
    np.testing.assert_allclose(k.frequency, f, rtol=0.01)
    np.testing.assert_allclose(k.amplitude, 2 * a_tail, rtol=0.02)
    np.testing.assert_allclose(k.speed, U, rtol=0.01)
    np.testing.assert_allclose(k.speed_bl, U / BL, rtol=0.01)
    np.testing.assert_allclose(k.strouhal, f * 2 * a_tail / abs(U), rtol=0.03)
    np.testing.assert_allclose(k.stride_bl, U / f / BL, rtol=0.02)
    assert k.head_amplitude[0] < 0.02 * k.amplitude[0]  # the nose does not swing, y(0, t) = 0: measured 0.5-1.4 %
    assert np.isnan(k.cost_of_transport).all()  # no scene, no rest lengths: no muscle work


def test_a_glide_has_no_tail_beat_and_no_stride():
    """A bent body gliding at 0.12 m/s with no beat (f = 0): frequency 0, Strouhal 0, the stride
    (distance per beat) undefined, and a table prints it as '-', not 'nan'."""
    k = analyze(synthetic(0.0, 0.03, 0.12))
    assert k.frequency[0] == 0.0 and k.strouhal[0] == 0.0
    assert np.isnan(k.stride_bl[0])
    np.testing.assert_allclose(k.speed, 0.12, rtol=0.01)
    assert k.table_cell("stride_bl", 0, ".3f") == "-" and k.table_cell("speed_bl", 0, ".3f") == "0.400"


def test_driven_fish_does_muscle_work_and_a_resting_one_none(make_scene, tmp_path):
    """A 3 Hz sine drive at alpha 0.1, the last second of 2 s at 200 frames/s: the muscles' positive
    work is measured 0.0520 J (its negative part alone, max(0, T dL) summed, is 41x smaller; the
    figure falls with finer frames, 0.064 J at 100 frames/s and 0.046 J at 400, as the midpoint
    tension's error does); an undriven fish's springs do none."""
    scene = make_scene(drive={"waveform": "sine", "frequency": 3.0, "phase_lag": 0.8, "amplitude": 0.1})
    model = warpfish.build_model(scene, "cpu")
    traj = warpfish.simulate(model, scene, 2.0, fish_count=2, amplitude=np.array([0.1, 0.0]), fps=200.0)
    k = analyze(traj)
    np.testing.assert_allclose(k.muscle_work[0], 0.0520, rtol=0.03)  # J: measured 0.05199
    np.testing.assert_allclose(k.cost_of_transport[0], 2.317, rtol=0.03)  # J/(kg m): measured 2.317
    assert k.muscle_work[1] < 1e-9 * k.muscle_work[0]  # alpha 0: the springs stay at rest (measured 1.1e-11 J)
    assert np.isfinite(k.frequency[0]) and abs(k.frequency[0] - 3.0) < 0.1
    # The same motion with the muscles relaxed (rest lengths held at the natural lengths): the
    # springs give back nearly all they take (net work -0.0053 J, the dampers' loss), and the
    # positive work counts only what they give: measured 0.0852 J, never a negative figure.
    natural = np.broadcast_to(traj.fish.muscle_natural_length, traj.muscle_rest_length.shape).copy()
    relaxed = Trajectory(traj.time, traj.plate_pos, traj.plate_quat, traj.fish, traj.dt, traj.scene_json, natural)
    np.testing.assert_allclose(analyze(relaxed).muscle_work[0], 0.0852, rtol=0.03)  # J: measured 0.08521
    # The cost of transport over a window other than 1 s: work / (mass x |U| x the window's duration).
    half = analyze(traj, window=0.5)
    assert half.window == pytest.approx((1.5, 2.0))
    want = half.muscle_work / (traj.fish.mass * np.abs(half.speed) * 0.5)
    np.testing.assert_allclose(half.cost_of_transport, want, rtol=1e-12)
    # The joint error per fish: its largest joint separation over every recorded frame.
    err = joint_errors(traj.fish, traj.plate_pos, traj.plate_quat)  # [frames, fish, joints]
    assert k.joint_error.shape == (2,) and err.shape[1:] == (2, traj.fish.joint_count)
    for i in range(2):
        assert k.joint_error[i] == err[:, i].max()


def test_analyze_command_prints_the_table_and_writes_the_plot(tmp_path, capsys):
    traj = synthetic(2.5, 0.03, 0.12)
    traj.save(tmp_path / "trajectory.npz")
    assert main(["analyze", str(tmp_path / "trajectory.npz"), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "| 0 | 0.400 | 2.50 | 0.197 | 1.23 | 0.160 | - | - |" in out  # 0.2 BL p-p within 2 %
    assert "-: undefined" in out and "no muscle rest lengths" in out  # the synthetic file has none
    assert (tmp_path / "a" / "envelope.png").stat().st_size > 10_000
    doc = json.loads((tmp_path / "a" / "kinematics.json").read_text())
    k = analyze(traj)
    assert doc["window"] == [2.0, 4.0] and len(doc["fish"]) == 1
    row = doc["fish"][0]  # every figure, and null (not NaN) for an undefined one
    assert row["muscle_work"] is None and row["cost_of_transport"] is None
    for name in ("speed", "speed_bl", "heading", "frequency", "amplitude", "amplitude_bl", "head_amplitude",
                 "strouhal", "stride_bl", "joint_error"):  # fmt: skip
        assert row[name] == pytest.approx(float(getattr(k, name)[0]), rel=1e-12, abs=1e-300), name
    assert main(["analyze", str(tmp_path / "missing.npz")]) == 2
    short = synthetic(2.5, 0.03, 0.12, seconds=0.005)  # 2 frames: nothing to analyse
    short.save(tmp_path / "short.npz")
    assert main(["analyze", str(tmp_path / "short.npz")]) == 2
    assert "at least 3 frames" in capsys.readouterr().err
    with pytest.raises(AnalysisError, match="at least 3 frames"):
        analyze(short)


def _rigid_glide(nodes: np.ndarray, velocity, seconds: float = 0.6, fps: float = 100.0) -> Trajectory:
    """A rigid body of plates, the chords between the midline ``nodes`` [n + 1, 2] (m, nose
    first; each plate as long as its chord, so the midline is the nodes), translating at
    ``velocity`` (m/s, horizontal)."""
    t = np.arange(int(round(seconds * fps)) + 1) / fps
    d = np.diff(nodes, axis=0)
    centre = 0.5 * (nodes[1:] + nodes[:-1])
    yaw = np.arctan2(d[:, 1], d[:, 0])
    quat = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)
    pos = np.concatenate([centre, np.zeros((len(centre), 1))], axis=1)
    pos = pos[None] + t[:, None, None] * np.array([velocity[0], velocity[1], 0.0])
    pos = np.concatenate([pos, pos], axis=1)[:, None]
    quat = np.broadcast_to(np.concatenate([quat, quat])[None, None], pos.shape[:3] + (4,))
    n = len(d)
    size = np.stack([np.tile(np.linalg.norm(d, axis=1), 2), np.full(2 * n, 0.005), np.full(2 * n, 0.1)], axis=1)
    names = [f"L{i + 1}" for i in range(n)] + [f"R{i + 1}" for i in range(n)]
    body = np.linalg.norm(d, axis=1).sum()
    return Trajectory(t, pos, quat.copy(), FishDescription.free_plates(names, size, body), 1.0 / fps)


def test_the_heading_is_the_nose_to_tail_tip_chord():
    """A rigid body, its head bent 30 degrees off a straight trunk, gliding at 0.1 m/s along its
    tail-tip-to-nose chord: the heading is that chord's angle (not the trunk's), the speed is
    0.1 m/s, and nothing beats (no amplitude, no frequency, Strouhal 0, a still fish). Gliding
    0.3 rad off that chord (side-slipping), the speed is the velocity along the heading and the
    tail and nose still do not swing about the swimming line. The window (the last 0.3 s of 0.6 s
    at 100 frames/s) is short: sum (t - t_mean)^2 = 0.23 s^2."""
    trunk = np.array([[0.0, 0.0], [-0.09, 0.0], [-0.14, 0.0], [-0.17, 0.0], [-0.19, 0.0], [-0.24, 0.0]])
    nose = 0.06 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6)])
    nodes = np.concatenate([nose[None], trunk])
    chord = nose - trunk[-1]
    heading = np.arctan2(chord[1], chord[0])  # 0.102 rad
    k = analyze(_rigid_glide(nodes, 0.1 * chord / np.linalg.norm(chord)))
    np.testing.assert_allclose(k.heading, heading, rtol=0, atol=1e-9)
    np.testing.assert_allclose(k.speed, 0.1, rtol=1e-9)
    assert k.amplitude[0] < 1e-12 and k.head_amplitude[0] < 1e-12 and k.still[0]
    assert k.frequency[0] == 0.0 and k.strouhal[0] == 0.0 and np.isnan(k.amplitude_ratio[0])
    slip = heading + 0.3
    k = analyze(_rigid_glide(nodes, 0.1 * np.array([np.cos(slip), np.sin(slip)])))
    np.testing.assert_allclose(k.heading, heading, rtol=0, atol=1e-9)
    np.testing.assert_allclose(k.speed, 0.1 * np.cos(0.3), rtol=1e-9)
    assert k.amplitude[0] < 1e-12 and k.head_amplitude[0] < 1e-12


def test_a_swimmer_beats_and_a_straight_glider_is_still():
    """The synthetic swimmer is not still and has a tail/head ratio; a straight body gliding
    (a_tail = 0) is still and has none."""
    k = analyze(synthetic(2.5, 0.03, 0.12))
    assert not k.still[0]
    np.testing.assert_allclose(k.amplitude_ratio, k.amplitude / k.head_amplitude, rtol=1e-12)
    glide = analyze(synthetic(0.0, 0.0, 0.12))
    assert glide.still[0] and np.isnan(glide.amplitude_ratio[0]) and glide.frequency[0] == 0.0
    rest = analyze(synthetic(0.0, 0.0, 0.0))  # a fish that does not move: no Strouhal number
    assert abs(rest.speed[0]) < 1e-12 and rest.strouhal[0] == np.inf and rest.table_cell("strouhal", 0, ".2f") == "-"


def test_a_swing_of_still_or_more_is_a_beat():
    """One threshold, as documented: a swing of exactly STILL beats (the fish is not still, the
    ratio over a head swinging by STILL is defined, a tail swinging by STILL has a frequency);
    a swing just below it does not."""
    k = analyze(synthetic(2.5, 0.03, 0.12))
    below = np.nextafter(STILL, 0.0)
    for tail, head, still in [(STILL, 0.0, False), (0.0, STILL, False), (below, below, True)]:
        s = dataclasses.replace(k, amplitude=np.array([tail]), head_amplitude=np.array([head]))
        assert s.still[0] == still, (tail, head)
        assert np.isnan(s.amplitude_ratio[0]) == (head < STILL), (tail, head)
    t = np.arange(6) * 0.005
    y = 0.5 * STILL * np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0])  # a 100 Hz beat at 200 frames/s
    assert np.ptp(y) == STILL and y.mean() == 0.0
    assert _frequency(t, y) == pytest.approx(100.0, rel=1e-12)
    assert _frequency(t, y * (below / STILL)) == 0.0


def test_the_frequency_is_from_interpolated_zero_crossings():
    """The upward zero crossings, each interpolated between the two frames that straddle it:
    a 2.7 Hz beat at 200 frames/s (no whole number of frames per beat) comes out to 3e-7 (the
    frames of the crossings alone would be 0.1 % off); a beat of 2.5 Hz whose amplitude triples
    over 2 s (a fish starting up) to 0.09 % (the mean removed is not quite zero); a beat about
    an offset, and one sampled on its zeros, come out exact; two crossings are enough."""
    t = np.arange(401) / 200.0
    assert _frequency(t, 0.03 * np.sin(2 * np.pi * 2.7 * t + 0.3)) == pytest.approx(2.7, rel=1e-5)
    assert _frequency(t, 0.01 * (1.0 + t) * np.sin(2 * np.pi * 2.5 * t + 0.3)) == pytest.approx(2.5, rel=3e-3)
    offset = 0.02 + 0.01 * np.sin(2 * np.pi * 2.5 * t)  # a beat to one side: the crossings are about its mean
    assert _frequency(t, offset) == pytest.approx(2.5, rel=1e-9)
    on = 0.01 * np.array([0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, -1.0, 0.0])  # frames on the zeros: each crossing once
    assert _frequency(t[:9], on) == pytest.approx(50.0, rel=1e-12)
    two = 0.01 * np.array([-1.0, 1.0, -1.0, 1.0])  # crossings at 0.0025 s and 0.0125 s
    assert _frequency(t[:4], two) == pytest.approx(100.0, rel=1e-12)
    assert _frequency(t[:3], two[:3]) == 0.0  # one crossing: no frequency


def test_a_slow_beat_has_a_stride():
    """A 0.8 Hz beat (below 1 Hz) over a 4 s window: its frequency, and its stride U / (f L)."""
    k = analyze(synthetic(0.8, 0.03, 0.12, seconds=8.0))
    np.testing.assert_allclose(k.frequency, 0.8, rtol=0.01)
    np.testing.assert_allclose(k.stride_bl, 0.12 / 0.8 / BL, rtol=0.02)


def test_the_window_and_its_checks():
    """The window is the last ``window`` seconds (default: half the recording, which need not
    start at 0), reported as its first and last frame's time; 3 frames are enough; a window
    that is not a finite positive number of seconds, and a fish of no body length, are
    refused."""
    traj = synthetic(2.5, 0.03, 0.12)  # 4 s at 200 frames/s
    assert analyze(traj).window == pytest.approx((2.0, 4.0))
    assert analyze(traj, window=1.0).window == pytest.approx((3.0, 4.0))
    later = Trajectory(traj.time + 10.0, traj.plate_pos, traj.plate_quat, traj.fish, traj.dt)  # from 10 s to 14 s
    assert analyze(later).window == pytest.approx((12.0, 14.0))  # the default: the second half of the recording
    three = synthetic(2.5, 0.03, 0.12, seconds=0.01)
    assert len(three.time) == 3 and analyze(three, window=0.01).window == pytest.approx((0.0, 0.01))
    np.testing.assert_allclose(analyze(three, window=0.01).speed, 0.12, rtol=0.01)  # measured 0.1 % low
    with pytest.raises(AnalysisError, match="window 0.005 s holds 2 frame"):
        analyze(traj, window=0.005)
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(AnalysisError, match="must be a finite number of seconds > 0"):
            analyze(traj, window=bad)
    d = traj.fish
    flat = FishDescription.free_plates(list(d.plate_names), d.plate_size, 0.0)
    with pytest.raises(AnalysisError, match="body length is 0.0 m"):
        analyze(Trajectory(traj.time, traj.plate_pos, traj.plate_quat, flat, traj.dt))
