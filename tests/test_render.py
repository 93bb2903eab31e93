"""``warpfish render`` refuses bad requests with one line and exit status 2, before Blender is
loaded where it can, and writes nothing (the renders themselves: test_blender.py)."""

from __future__ import annotations

import sys

import pytest

import warpfish
import warpfish.cli
from warpfish.usd import export_usd


@pytest.fixture(scope="module")
def stage_path(tmp_path_factory):
    """A 1-fish export of 0.2 s at 50 fps: time codes 0..10."""
    scene = warpfish.load_scene("fukumoto2009.toml")
    traj = warpfish.simulate(warpfish.build_model(scene, "cpu"), scene, 0.2, fps=50.0)
    path = tmp_path_factory.mktemp("render") / "fish.usda"
    export_usd(traj, path)
    return path


def _refused(capsys, args: list[str], match: str) -> None:
    assert warpfish.cli.main(["render", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpfish: ") and match in err[0], err


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--frame", "11"], "--frame 11: "),
        (["--frame", "-1"], "has frames 0..10"),
        (["--frames", "4:20", "--movie", "m.mp4"], "--frames '4:20'"),
        (["--frames", "four", "--movie", "m.mp4"], "expected START:END"),
        (["--size", "10x10"], "at least 16x16"),
        (["--size", "640by360"], "expected WIDTHxHEIGHT"),
        (["--size", "65x36", "--movie", "m.mp4"], "even for a movie"),
        (["--movie", "m.avi"], "must end in .mp4"),
        (["--samples", "0"], "--samples"),
    ],
)
def test_bad_options_are_refused(stage_path, tmp_path, capsys, extra, match):
    args = [str(stage_path), "--out", str(tmp_path / "f.png")]
    _refused(capsys, [*args, *[str(tmp_path / e) if e.endswith((".mp4", ".avi")) else e for e in extra]], match)
    assert list(tmp_path.iterdir()) == []


def test_bad_sources_are_refused(stage_path, tmp_path, capsys):
    out = ["--out", str(tmp_path / "f.png")]
    _refused(capsys, [str(tmp_path / "missing.usdc"), *out], "no such file or run directory")
    (tmp_path / "traj.npz").write_bytes(b"")
    _refused(capsys, [str(tmp_path / "traj.npz"), *out], "not a USD file")
    (tmp_path / "junk.usda").write_text("not usd at all\n")
    _refused(capsys, [str(tmp_path / "junk.usda"), *out], "not a readable USD stage")
    (tmp_path / "run").mkdir()
    _refused(capsys, [str(tmp_path / "run"), *out], "not a warpfish run directory (no best.npz")
    _refused(capsys, [str(stage_path), "--out", str(tmp_path / "f.gif")], "must end in .png")
    _refused(capsys, [str(stage_path), "--out", str(tmp_path / "nowhere" / "f.png")], "cannot write into")
    _refused(
        capsys, [str(stage_path), *out, "--size", "100000x100000"], "render buffers, is 2,560.0 GB: a smaller --size"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.usda", "run", "traj.npz"]


def test_missing_blender_is_one_line_saying_how_to_install_it(stage_path, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "bpy", None)  # import bpy raises ImportError, as where it is not installed
    _refused(capsys, [str(stage_path), "--out", str(tmp_path / "f.png")], "pip install 'warpfish[blender]'")
    assert not (tmp_path / "f.png").exists()


def test_stage_info_reads_range_and_rate(stage_path):
    from warpfish.render import stage_info

    info = stage_info(stage_path)
    assert (info.start, info.end, info.fps) == (0, 10, 50.0)
