"""Group metrics of a tank's fish (:mod:`warpfish.group`) against schools whose figures are known
in closed form: rigid copies of the fish's rest pose, placed and turned with numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import run_cli

from warpfish.fish import build_model
from warpfish.geometry import quat_mul, quat_rotate
from warpfish.group import (
    HIGH,
    LOW,
    collision_onsets,
    group_metrics,
    headings,
    report_lines,
    state_labels,
    summary_line,
)
from warpfish.scene import load_scene
from warpfish.tank import TankLayout
from warpfish.trajectory import Trajectory


@pytest.fixture(scope="module")
def fish():
    return build_model(load_scene("scenes/fukumoto2009.toml"), "cpu").description


def poses(fish, centre: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plate poses [..., plates, 3] / [..., plates, 4] of rigid copies of the rest pose turned
    by ``yaw`` [...] (rad, about +Z) with their centre (mean plate centre) at ``centre`` [..., 3]."""
    yaw = np.asarray(yaw, dtype=np.float64)
    q = np.zeros(yaw.shape + (4,))
    q[..., 2], q[..., 3] = np.sin(0.5 * yaw), np.cos(0.5 * yaw)
    rest_p, rest_q = fish.plate_rest[:, :3], fish.plate_rest[:, 3:]
    rot = quat_rotate(q[..., None, :], rest_p - rest_p.mean(axis=0))
    pos = np.asarray(centre, dtype=np.float64)[..., None, :] + rot
    quat = quat_mul(
        np.broadcast_to(q[..., None, :], rot.shape[:-1] + (4,)), np.broadcast_to(rest_q, rot.shape[:-1] + (4,))
    )
    return pos, quat


def school(fish, centre, yaw, tank: TankLayout | None = None, **records) -> Trajectory:
    """A trajectory of fish at ``centre`` [F, fish, 3] (m) with headings ``yaw`` [F, fish] (rad)."""
    centre, yaw = np.asarray(centre, dtype=np.float64), np.asarray(yaw, dtype=np.float64)
    pos, quat = poses(fish, centre, yaw)
    t = 0.1 * np.arange(len(yaw))
    return Trajectory(t, pos, quat, fish, 1e-3, tank=tank, **records)


def layout(tanks: int, per_tank: int) -> TankLayout:
    return TankLayout(per_tank, "none", [0, 0, -1], [4, 4, 1], np.zeros((tanks, 0, 3)), np.zeros((tanks, 0, 4)),
                      np.arange(tanks))  # fmt: skip


def still(a: np.ndarray, frames: int) -> np.ndarray:
    """``a`` repeated over ``frames`` frames (a school that does not move)."""
    return np.broadcast_to(a, (frames,) + np.shape(a)).copy()


def grid(n: int, spacing: float, yaw: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """n x n centres spacing ``spacing`` apart (m) about (1, -2, -1), all heading ``yaw``."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    xy = spacing * np.stack([i.ravel() - (n - 1) / 2, j.ravel() - (n - 1) / 2], axis=1)
    return np.column_stack([xy + [1.0, -2.0], np.full(n * n, -1.0)]), np.full(n * n, yaw)


def mill(n: int, radius: float, sense: float = 1.0, at=(0.0, 0.0, -1.0)) -> tuple[np.ndarray, np.ndarray]:
    """n centres evenly spaced on a circle about ``at``, each heading along the tangent
    (counter-clockwise for ``sense`` +1)."""
    theta = 2 * np.pi * np.arange(n) / n + 0.1
    c = np.asarray(at) + radius * np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)
    return c, theta + sense * 0.5 * np.pi


def test_the_heading_is_the_yaw_of_the_rest_pose(fish):
    yaw = np.array([[0.0, 0.7, -2.5, np.pi]])
    h = headings(school(fish, np.zeros((1, 4, 3)), yaw))
    want = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    np.testing.assert_allclose(h, want, atol=1e-12)


def test_aligned_fish_are_polarised(fish):
    c, yaw = grid(4, 0.5, yaw=0.9)
    g = group_metrics(school(fish, still(c, 3), still(yaw, 3), layout(1, 16)))
    np.testing.assert_allclose(g.polarisation, 1.0, atol=1e-12)
    np.testing.assert_allclose(g.rotation, 0.0, atol=1e-12)  # a symmetric grid: sum of r_i / |r_i| = 0
    assert (g.state == "polarised").all()


@pytest.mark.parametrize("sense", [1.0, -1.0])
def test_fish_round_a_circle_mill(fish, sense):
    c, yaw = mill(12, 0.8, sense)
    g = group_metrics(school(fish, still(c, 2), still(yaw, 2)))  # no tank: all fish one tank
    assert g.polarisation.shape == (2, 1)
    np.testing.assert_allclose(g.rotation, 1.0, atol=1e-12)
    np.testing.assert_allclose(g.polarisation, 0.0, atol=1e-12)
    assert (g.state == "milling").all()


def test_fish_heading_outward_do_not_mill(fish):
    """Radial headings: (r x u)_z = 0 for every fish, so M = 0 (and P = 0: a swarm by the
    thresholds, though no swarm to the eye)."""
    c, yaw = mill(12, 0.8)
    g = group_metrics(school(fish, c[None], yaw[None] - 0.5 * np.pi))
    np.testing.assert_allclose(g.rotation, 0.0, atol=1e-12)
    np.testing.assert_allclose(g.polarisation, 0.0, atol=1e-12)


def test_random_headings_are_a_swarm(fish):
    rng = np.random.default_rng(34)
    n = 256
    c = np.column_stack([rng.uniform(-3, 3, (n, 2)), np.full(n, -1.0)])
    g = group_metrics(school(fish, c[None], rng.uniform(-np.pi, np.pi, (1, n))))
    # independent headings: E|mean u| = sqrt(pi) / 2 / sqrt(N) = 0.055 for both P and M
    assert g.polarisation[0, 0] < 0.15
    assert g.rotation[0, 0] < 0.15
    assert g.state[0, 0] == "swarm"


def test_tanks_are_measured_apart(fish):
    """Tank 0 a polarised grid, tank 1 a mill far from it; each about its own centroid (about
    the batch's centroid the mill would not be one)."""
    c0, y0 = grid(3, 0.5)
    c1, y1 = mill(9, 0.6, at=(20.0, 5.0, -1.0))
    c, yaw = np.concatenate([c0, c1]), np.concatenate([y0, y1])
    g = group_metrics(school(fish, still(c, 2), still(yaw, 2), layout(2, 9)))
    assert g.tanks == 2 and g.fish == 9
    np.testing.assert_allclose(g.polarisation[:, 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(g.rotation[:, 1], 1.0, atol=1e-12)
    assert g.state[-1].tolist() == ["polarised", "milling"]
    np.testing.assert_allclose(g.nnd_median[:, 0], 0.5 / fish.body_length, rtol=1e-12)
    chord = 2 * 0.6 * math.sin(math.pi / 9)
    np.testing.assert_allclose(g.nnd_median[:, 1], chord / fish.body_length, rtol=1e-12)


def test_nearest_neighbour_distance_of_a_grid(fish):
    s = 0.37
    c, yaw = grid(4, s)
    g = group_metrics(school(fish, c[None], yaw[None]))
    np.testing.assert_allclose(g.nnd_median, s / fish.body_length, rtol=1e-12)
    np.testing.assert_allclose(g.nnd_min, s / fish.body_length, rtol=1e-12)
    c[0, 0] += 0.12  # the corner fish moves 0.12 m towards its neighbour along x
    g = group_metrics(school(fish, c[None], yaw[None]))
    np.testing.assert_allclose(g.nnd_min, (s - 0.12) / fish.body_length, rtol=1e-12)
    np.testing.assert_allclose(g.nnd_median, s / fish.body_length, rtol=1e-12)


def test_collisions_are_contact_onsets_halved(fish):
    contact = np.zeros((6, 6), dtype=np.int8)  # 2 tanks of 3 fish
    contact[:, 0] = [0, 1, 1, 0, 1, 0]  # two onsets
    contact[:, 1] = [0, 1, 1, 0, 0, 0]  # one, with fish 0
    contact[:, 2] = [0, 0, 0, 0, 1, 0]  # one, with fish 0
    contact[:, 3] = [1, 1, 0, 0, 0, 0]  # tank 1: a contact already at frame 0 counts
    contact[:, 4] = [1, 1, 0, 0, 0, 0]
    want = [[0, 1], [1, 1], [1, 1], [1, 1], [2, 1], [2, 1]]
    np.testing.assert_array_equal(collision_onsets(contact, 3), want)
    c, yaw = grid(1, 1.0)
    centres = np.tile(c, (6, 1)) + 0.5 * np.arange(6)[:, None] * [1, 0, 0]
    traj = school(fish, still(centres, 6), still(np.tile(yaw, 6), 6), layout(2, 3), fish_contact=contact)
    np.testing.assert_array_equal(group_metrics(traj).collisions, want)
    traj.fish_contact = None
    assert group_metrics(traj).collisions is None
    assert "collisions not recorded" in summary_line(traj)


def test_state_thresholds():
    P = np.array([0.9, 0.1, 0.1, 0.5, HIGH, 0.9, LOW, np.nan])
    M = np.array([0.1, 0.9, 0.1, 0.5, 0.1, LOW, 0.1, 0.1])
    want = ["polarised", "milling", "swarm", "transitional", "transitional", "transitional", "transitional",
            "transitional"]  # fmt: skip
    assert state_labels(P, M).tolist() == want
    assert state_labels(P.reshape(2, 4), M.reshape(2, 4)).shape == (2, 4)


def test_summary_line_and_report(fish):
    c0, y0 = grid(2, 0.5)
    c1, y1 = mill(4, 0.6, at=(9.0, 0.0, -1.0))
    c, yaw = np.concatenate([c0, c1]), np.concatenate([y0, y1])
    F = 7
    contact = np.zeros((F, 8), dtype=np.int8)
    contact[2:4, [0, 1]] = 1
    contact[5, [4, 5]] = 1
    contact[5:, [6, 7]] = 1
    depth = np.zeros((F, 8))
    depth[3, 6] = 0.0015
    traj = school(fish, still(c, F), still(yaw, F), layout(2, 4), fish_contact=contact, contact_depth=depth)
    line = summary_line(traj)
    nnd = 0.5 * (0.5 + 0.6 * math.sqrt(2)) / fish.body_length  # the median of the two tanks' NND
    for words in ("2 tanks x 4 fish", "P 0.500", "M 0.500", f"NND {nnd:.2f} BL",
                  "polarised 50%", "milling 50%", "swarm 0%", "3 fish-fish collisions",
                  "deepest penetration 1.50 mm"):  # fmt: skip
        assert words in line, (words, line)
    lines = report_lines(group_metrics(traj))
    rows = [r for r in lines if r.startswith("| 1 |")]
    assert rows and "milling" in rows[-1] and "| 2 | 1.50 |" in rows[-1], lines


def test_analyze_prints_the_group_table(fish, tmp_path, capsys, monkeypatch):
    c0, y0 = grid(2, 0.5)
    c1, y1 = mill(4, 0.6, at=(9.0, 0.0, -1.0))
    F = 9
    contact = np.zeros((F, 8), dtype=np.int8)
    contact[3:5, [0, 1]] = 1
    traj = school(fish, still(np.concatenate([c0, c1]), F), still(np.concatenate([y0, y1]), F), layout(2, 4),
                  fish_contact=contact, contact_depth=np.zeros((F, 8)))  # fmt: skip
    traj.save(tmp_path / "tank.npz")
    rc, out, err = run_cli(["analyze", "tank.npz", "--out", "kin"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    assert "group metrics (warpfish.group): 2 tanks x 4 fish" in out
    assert "| t (s) | P | M | NND (BL) |" in out
    assert "| 0 | 1.000 | 0.000 | polarised |" in out
    assert "| 1 | 0.000 | 1.000 | milling |" in out
    assert "| 0.80 |" in out and "| 0.00 |" in out  # first and last frame in the table over the run
    assert "| fish | U (BL/s) |" in out  # the kinematics table as before
    assert (tmp_path / "kin" / "group.png").stat().st_size > 0
    assert (tmp_path / "kin" / "kinematics.json").is_file()

    traj.tank = None  # no tank: no group metrics, no group.png
    traj.save(tmp_path / "open.npz")
    rc, out, err = run_cli(["analyze", "open.npz", "--out", "kin2"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    assert "group metrics" not in out
    assert not (tmp_path / "kin2" / "group.png").exists()


def test_group_imports_no_warp():
    import subprocess
    import sys

    code = "import sys, warpfish.group; sys.exit('warp' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
