"""Crafted and damaged input files: trajectories whose values are no trajectory's (a NaN frame,
a zero quaternion, a zero body length, negative masses, time running backwards), npz files too
large to read, genome files with broken fields. Each is refused in one line naming the file
and the rule, before a number is computed from it; nothing is written."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from helpers import CLI_RUN, assert_one_line, listing, run_cli, seek_text

import warpfish
from warpfish.kinematics import AnalysisError, analyze
from warpfish.trajectory import Trajectory


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A 2-fish, 0.6 s trajectory of the paper's scene (31 frames at 50 frames/s)."""
    d = tmp_path_factory.mktemp("traj")
    scene = warpfish.load_scene("fukumoto2009.toml")
    traj = warpfish.simulate(warpfish.build_model(scene, "cpu"), scene, 0.6, fish_count=2, fps=50.0)
    traj.save(d / "good.npz")
    return d / "good.npz"


def _edited(src, dst, **changes) -> None:
    """``src`` written to ``dst`` with arrays replaced (a value, or a function of the old one)."""
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        arrays[k.replace("__", "/")] = v(arrays[k.replace("__", "/")]) if callable(v) else v
    np.savez(dst, **arrays)


def _set(a, index, value):
    a = a.copy()
    a[index] = value
    return a


def _bomb(path) -> None:
    """An npz of one float64 array of 1e11 entries by its header (800 GB), a few bytes on disk."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**11,)})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("time.npy", buf.getvalue() + bytes(64))


CRAFTED = [
    ("nan_frame", {"plate_pos": lambda a: _set(a, (10, 1, 3), np.nan)},
     ["fish 1 is non-finite from frame 10 (t = 0.2 s)", "became unstable"]),
    ("zero_quaternion", {"plate_quat": lambda a: _set(a, (5, 0, 2), 0.0)},
     ["plate_quat: frame 5, fish 0, plate 2", "not a unit quaternion"]),
    ("zero_body_length", {"fish__body_length": np.float64(0.0)}, ["body length is 0.0 m", "no figures in body"]),
    ("negative_body_length", {"fish__body_length": np.float64(-0.3)}, ["body_length: must be a finite length >= 0"]),
    ("negative_mass", {"fish__plate_mass": lambda a: _set(a, 3, -0.03)}, ["plate_mass", "> 0", "-0.03 at [3]"]),
    ("reversed_time", {"time": lambda a: a[::-1].copy()}, ["time: must increase", "frame 1 is at 0.58 s"]),
    ("nan_time", {"time": lambda a: _set(a, 4, np.nan)}, ["time: frame 4 is nan"]),
    ("rest_length_shape", {"muscle_rest_length": lambda a: a[:, :, :3].copy()},
     ["muscle_rest_length: shape (31, 2, 3), expected (31, 2, 8)"]),
    ("dt_array", {"dt": np.array([1.0, 2.0])}, ["dt: expected one number"]),
    ("string_time", {"time": np.array(["a", "b"])}, ["time: expected numbers"]),
    ("no_frames", {"time": lambda a: a[:0], "plate_pos": lambda a: a[:0], "plate_quat": lambda a: a[:0],
                   "muscle_rest_length": lambda a: a[:0]}, ["time: no frames"]),
]  # fmt: skip


@pytest.mark.parametrize("name, changes, words", CRAFTED, ids=[c[0] for c in CRAFTED])
def test_analyze_and_export_refuse_a_crafted_trajectory(good, tmp_path, capsys, monkeypatch, name, changes, words):
    bad = tmp_path / f"{name}.npz"
    _edited(good, bad, **changes)
    before = listing(tmp_path)
    rc, out, err = run_cli(["analyze", bad.name, "--out", "kin"], tmp_path, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, f"{bad.name}: ", *words)
    if name not in ("nan_frame", "zero_body_length"):  # export draws an unstable fish hidden, needs no body length
        rc, out, err = run_cli(["export", bad.name, "--usd", "u/x.usda"], tmp_path, capsys, monkeypatch)
        assert rc == 2 and out == ""
        assert_one_line(err, f"{bad.name}: ", *words)
    assert listing(tmp_path) == before


@pytest.mark.parametrize(
    "name, make, words",
    [
        ("bomb.npz", _bomb, ["bomb.npz: its arrays take 800.0 GB once read", "available"]),
        ("text.npz", lambda p: p.write_text("hello"), ["text.npz: not a readable trajectory (not an npz archive"]),
        ("cut.npz", None, ["cut.npz: not a readable trajectory (not an npz archive, or a truncated one)"]),
    ],
)
def test_an_unreadable_or_too_large_file_is_refused_before_it_is_read(good, tmp_path, capsys, monkeypatch, name,
                                                                       make, words):  # fmt: skip
    path = tmp_path / name
    if make is None:
        path.write_bytes(good.read_bytes()[:3000])
    else:
        make(path)
    rc, out, err = run_cli(["analyze", name, "--out", "kin"], tmp_path, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert not (tmp_path / "kin").exists()


def test_analyze_of_an_unstable_fish_is_refused_not_measured(good):
    """The API too: a NaN frame is no tail beat of frequency 0 (what analyze printed before)."""
    traj = Trajectory.load(good)
    traj.plate_pos = traj.plate_pos.copy()
    traj.plate_pos[20:, 0, 4] = np.nan
    with pytest.raises(AnalysisError, match=r"fish 0 is non-finite from frame 20"):
        analyze(traj)


def test_a_still_fish_has_no_amplitude_ratio(make_scene):
    """A fish whose drive has amplitude 0 (or whose muscles have no stiffness) does not beat:
    its tail/head ratio is undefined (NaN), not a ratio of float32 rounding noise."""
    scene = make_scene()
    traj = warpfish.simulate(
        warpfish.build_model(scene, "cpu"), scene, 0.3, fish_count=2, amplitude=np.array([0.0, 0.1])
    )
    kin = analyze(traj)
    assert kin.still.tolist() == [True, False]
    assert np.isnan(kin.amplitude_ratio[0]) and np.isfinite(kin.amplitude_ratio[1]) and kin.amplitude_ratio[1] > 0
    limp = make_scene(muscles={"stiffness": 0.0})
    assert analyze(warpfish.simulate(warpfish.build_model(limp, "cpu"), limp, 0.3)).still.all()


def test_simulate_says_when_the_fish_cannot_move(tmp_path, capsys, monkeypatch):
    """Not refused (a passive run is an experiment), but said before the run, in one line; the
    summary gives no ratio for a fish that does not beat."""
    rc, out, err = run_cli(["simulate", "fukumoto2009.toml", "--out", "o", "--seconds", "0.1", "--amplitude", "0",
                            "--quiet"], tmp_path, capsys, monkeypatch)  # fmt: skip
    assert rc == 0
    assert_one_line(err, "warpfish: note: [drive] amplitude = 0 (--amplitude 0)", "will not swim")
    assert out.startswith("tail/head amplitude ratio - (tail 0.0 mm, head 0.0 mm: the fish does not beat)")


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("genome_layout", np.asarray("{not json"), ["a JSON field is corrupt"]),
        ("fitness", np.arange(3.0), ["field fitness: expected one number"]),
        ("scene", np.asarray("[1, 2]"), ["field scene: expected the run's scene tables"]),
        ("genome", np.asarray(["a", "b"]), ["field genome: must be a finite 1-D vector"]),
    ],
)
def test_a_damaged_genome_file_is_refused_in_one_line(place, tmp_path, capsys, monkeypatch, field, value, words):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(place / "run", run)
    _edited(run / "best.npz", run / "best.npz", **{field: value})
    before = listing(tmp_path)
    rc, out, err = run_cli(["movie", "run", "--out", "m.gif"], tmp_path, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, "run/best.npz: ", *words)
    assert listing(tmp_path) == before


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    from warpfish.evolve import evolve

    d = tmp_path_factory.mktemp("runs")
    (d / "seek.toml").write_text(seek_text(CLI_RUN))
    evolve(warpfish.load_scene(d / "seek.toml"), d / "run", progress=False, movie=False)
    return d
