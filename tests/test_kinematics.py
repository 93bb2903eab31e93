"""``warpfish analyze``: recovers known kinematics from a synthetic swimmer, and the muscles'
work from a simulated one."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import BL, synthetic

import warpfish
from warpfish.cli import main
from warpfish.kinematics import AnalysisError, analyze


@pytest.mark.parametrize("f, a_tail, U", [(2.5, 0.03, 0.12), (4.0, 0.02, 0.3), (1.5, 0.025, -0.05)])
def test_analyze_recovers_a_synthetic_swimmer(f, a_tail, U):
    k = analyze(synthetic(f, a_tail, U))
    np.testing.assert_allclose(k.frequency, f, rtol=0.01)
    np.testing.assert_allclose(k.amplitude, 2 * a_tail, rtol=0.02)
    np.testing.assert_allclose(k.speed, U, rtol=0.01)
    np.testing.assert_allclose(k.speed_bl, U / BL, rtol=0.01)
    np.testing.assert_allclose(k.strouhal, f * 2 * a_tail / abs(U), rtol=0.03)
    np.testing.assert_allclose(k.stride_bl, U / f / BL, rtol=0.02)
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


def test_analyze_command_prints_the_table_and_writes_the_plot(tmp_path, capsys):
    traj = synthetic(2.5, 0.03, 0.12)
    traj.save(tmp_path / "trajectory.npz")
    assert main(["analyze", str(tmp_path / "trajectory.npz"), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "| 0 | 0.400 | 2.50 | 0.197 | 1.23 | 0.160 | - | - |" in out  # 0.2 BL p-p within 2 %
    assert "-: undefined" in out and "no muscle rest lengths" in out  # the synthetic file has none
    assert (tmp_path / "a" / "envelope.png").stat().st_size > 10_000
    assert (tmp_path / "a" / "kinematics.json").exists()
    assert main(["analyze", str(tmp_path / "missing.npz")]) == 2
    short = synthetic(2.5, 0.03, 0.12, seconds=0.005)  # 2 frames: nothing to analyse
    short.save(tmp_path / "short.npz")
    assert main(["analyze", str(tmp_path / "short.npz")]) == 2
    assert "at least 3 frames" in capsys.readouterr().err
    with pytest.raises(AnalysisError, match="at least 3 frames"):
        analyze(short)
